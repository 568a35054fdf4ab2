"""What a Dask worker runs for aidnav-batch: one whole mission.

process_mission(spec) runs aidnav-smooth (and aidnav-report with
spec["report"]) on the mission's logs, where they lie, into a staging
folder of its own under --out (DIR/.batch-staging/, the same filesystem as
the outputs), then renames every output onto its place in the mission's
output folder (os.replace: a reader sees the old file or the new one, never
a part).  A task killed with its worker leaves only its staging folder,
which the next run of the task does not use (one per attempt) and the batch
removes; the retry writes the same bytes.  The result is small: status,
exit status, reason, figures of merit, outputs with sizes and SHA-256, the
tools it ran, wall time.

Statuses: ok (aidnav-smooth exit 0), faults (exit 3: written, the input had
faults the summary lists), untrusted (exit 4: written, not to be trusted),
failed (anything else: nothing of this run put in place).
"""
from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import tempfile
import time

from aidnav.cli import tool_path

OUTPUT_NAV = "nav.lcmlog"
OUTPUT_SUMMARY = "summary.json"
OUTPUT_CONFIG = "config.ini"
OUTPUT_REPORT = "report"
STAGING = ".batch-staging"
STATUS_OF_SMOOTH_EXIT = {0: "ok", 3: "faults", 4: "untrusted"}
# figures of merit copied from aidnav-smooth's --summary-json
SMOOTH_FIGURES = ("exit_status", "faults", "events", "corrupt_spans", "fixes_used", "fixes_rejected",
                  "gate_recoveries", "fixes_corrected", "gaps_total", "nolock_time_s", "depth_held_epochs")
# ... and from aidnav-report's summary.json (those it has: the RMS against
# the truth only for simulated missions); per solution, and top-level
REPORT_SOLUTION_FIGURES = ("rms_north_m", "rms_east_m", "rms_heading_deg", "within_1sigma_north",
                           "within_1sigma_east", "within_1sigma_heading", "mean_sigma_north_m",
                           "mean_sigma_east_m", "mean_sigma_heading_deg")
REPORT_FIGURES = ("compass_rms_deg", "fix_rms_north_m", "fix_rms_east_m",
                  "heading_improvement_smoothed_vs_compass")


def _sha256(path):
    import hashlib
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for b in iter(lambda: f.read(1 << 20), b""):
            h.update(b)
    return h.hexdigest()


def tool_identity(report=False):
    """The versions that make the outputs: the package's version and the
    SHA-256 of the aidnav-smooth program this worker runs (a rebuilt smoother
    with another result is another version)."""
    import aidnav
    ident = {"aidnav": aidnav.__version__}
    smooth = tool_path("aidnav-smooth")
    try:
        ident["aidnav-smooth_sha256"] = _sha256(smooth)
    except OSError as e:
        raise RuntimeError(f"{smooth}: cannot read the smoother on worker {socket.gethostname()}: "
                           f"{e.strerror} (AIDNAV_BIN, PATH: docs/BATCH.md)") from None
    if report:
        ident["aidnav-report"] = aidnav.__version__
    return ident


def _last_line(text):
    lines = [ln.strip() for ln in (text or "").splitlines() if ln.strip()]
    last = lines[-1] if lines else "(no message)"
    for prog in ("aidnav-smooth: ", "aidnav-report: "):
        if last.startswith(prog):
            last = last[len(prog):]
    return last


def _run(cmd):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, stdin=subprocess.DEVNULL)


def process_mission(spec):
    """spec: name, logs, out_dir, staging_root, config_text (or None), report,
    title.  Returns the manifest entry's task part (see the module docstring)."""
    t0 = time.monotonic()
    res = {"status": "failed", "reason": "", "exit_status": None, "figures": {}, "outputs": [],
           "worker": f"{socket.gethostname()}:{os.getpid()}"}
    res["tool"] = tool_identity(spec["report"])
    os.makedirs(spec["staging_root"], exist_ok=True)
    stage = tempfile.mkdtemp(prefix=spec["name"].replace("/", "_") + ".", dir=spec["staging_root"])
    try:
        smooth = tool_path("aidnav-smooth")
        nav, summ = os.path.join(stage, OUTPUT_NAV), os.path.join(stage, OUTPUT_SUMMARY)
        cfg = []
        if spec.get("config_text"):
            cpath = os.path.join(stage, OUTPUT_CONFIG)
            with open(cpath, "w", encoding="utf-8") as f:
                f.write(spec["config_text"])
            cfg = ["--config", cpath]
        p = _run([smooth, *spec["logs"], "-o", nav, "--summary-json", summ, "--quiet", *cfg])
        res["exit_status"] = p.returncode
        status = STATUS_OF_SMOOTH_EXIT.get(p.returncode)
        if status is None or not os.path.exists(nav):
            res["reason"] = f"aidnav-smooth exited {p.returncode}: {_last_line(p.stderr)}"
            return res
        with open(summ, encoding="utf-8") as f:
            s = json.load(f)
        fig = {k: s[k] for k in SMOOTH_FIGURES if k in s}
        fig["segments"] = len(s.get("segments", []))
        fig["epochs"] = sum(seg.get("epochs", 0) for seg in s.get("segments", []))
        if status != "ok":
            res["reason"] = f"aidnav-smooth exited {p.returncode}: " + "; ".join(s.get("faults", [])[:4])
        if spec["report"]:
            rdir = os.path.join(stage, OUTPUT_REPORT)
            r = _run([tool_path("aidnav-report"), *spec["logs"], nav, "--out", rdir, "--quiet",
                      "--title", spec.get("title") or spec["name"], *cfg])
            if r.returncode != 0:
                res["reason"] = f"aidnav-report exited {r.returncode}: {_last_line(r.stderr)}"
                return res
            try:
                with open(os.path.join(rdir, "summary.json"), encoding="utf-8") as f:
                    rs = json.load(f)
                rep = {k: rs[k] for k in REPORT_FIGURES if k in rs}
                for sol in ("filtered", "smoothed"):
                    if isinstance(rs.get(sol), dict):
                        rep[sol] = {k: rs[sol][k] for k in REPORT_SOLUTION_FIGURES if k in rs[sol]}
                fig["report"] = rep
            except (OSError, ValueError):
                pass
        res["figures"] = fig
        # every output, hashed in the staging folder, then renamed into place
        rels = []
        for d, _, files in os.walk(stage):
            for fn in sorted(files):
                rels.append(os.path.relpath(os.path.join(d, fn), stage))
        rels.sort()
        outs = []
        for rel in rels:
            src = os.path.join(stage, rel)
            outs.append({"path": os.path.normpath(os.path.join(spec["name"], rel)).replace(os.sep, "/"),
                         "size": os.path.getsize(src), "sha256": _sha256(src)})
        for rel in rels:
            dst = os.path.join(spec["out_dir"], rel)
            os.makedirs(os.path.dirname(dst), exist_ok=True)
            os.replace(os.path.join(stage, rel), dst)
        res["outputs"] = outs
        res["status"] = status
        return res
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        res["wall_time_s"] = round(time.monotonic() - t0, 3)
