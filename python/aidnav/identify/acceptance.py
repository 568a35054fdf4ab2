"""The acceptance run of `aidnav-identify mission` (issue 15), on Dask:
`make identify-montecarlo` (mk/identify.mk).

    python -m aidnav.identify.acceptance [--seeds N] [--seed0 S] [--duration S]
           [--json F] [--table F] [--profile-points N] [--scheduler ADDR] [--workers N]

Per seed (a Dask task, one seed per worker at a time): aidnav-sim --scenario
survey with the sensors' non-default parameters (TRUTH: fix colored 1.0 m /
300 s, compass colored 3 deg / 800 s, compass white 0.5 deg), the
identification of the five default keys from the defaults (mission_cli.identify,
in the worker's process), then aidnav-smooth with the identified INI and with
the true one, and the horizontal RMS of each smoothed solution against
NAV_TRUTH.  The figures:
  - coverage: the share of (seed, identifiable parameter) pairs with the
    truth inside the estimate +- 2 standard errors (in log space, as
    estimated) -- the issue asks >= 85 %;
  - RMS ratio: smoothed horizontal RMS with the identified keys over the RMS
    with the true ones, per seed and pooled -- within 5 % asked.
It prints a table and writes the JSON (default build/bench/identify-mission.json).
Results are per seed and independent of the number of workers.

May import what aidnav.identify does, plus aidnav.report.navlog and
aidnav.batch.dask_run; runs aidnav-sim and aidnav-smooth as programs.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

PROG = "identify-montecarlo"
# INI key -> (sim key, true value)
TRUTH = {"fix_colored_sigma_m": ("fix_colored_m", 1.0), "fix_colored_tau_s": ("fix_tau_s", 300.0),
         "compass_colored_sigma_deg": ("compass_colored_deg", 3.0),
         "compass_colored_tau_s": ("compass_tau_s", 800.0),
         "compass_white_sigma_deg": ("compass_white_deg", 0.5)}


def _run(cmd, ok=(0,)):
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    if p.returncode not in ok:
        err = (p.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise RuntimeError(f"{os.path.basename(str(cmd[0]))} exited {p.returncode}: {err}")
    return p


def _smoothed_rms(log, ini, work, tag):
    import aidnav
    from aidnav.cli import tool_path
    from aidnav.report import navlog as nl
    nav = os.path.join(work, f"nav-{tag}.lcmlog")
    # exit 3: written, with faults in the input (a simulated seed can have a gate recovery)
    _run([tool_path("aidnav-smooth"), log, "--config", ini, "-o", nav, "--quiet"], ok=(0, 3))
    lg = nl.read_logs([log], ["NAV_TRUTH"])
    truth = nl.decode(lg, "NAV_TRUTH", aidnav.nav_t)
    nlog = nl.read_logs([nav], ["NAV_SMOOTHED"])
    nv = nl.nav_from(nl.decode(nlog, "NAV_SMOOTHED", aidnav.nav_t), "NAV_SMOOTHED")
    e = nl.errors(nv, truth)
    os.unlink(nav)
    h = np.hypot(e.north, e.east)
    return nl.rms(h), float(np.degrees(nl.rms(e.heading)))


def one_seed(seed, duration, profile_points, workdir):
    """One seed's identification and RMS figures (a dict of numbers)."""
    from aidnav.cli import tool_path
    from aidnav.identify import mission, mission_cli
    from aidnav.identify.cli import replace_keys, smooth_config
    t0 = time.monotonic()
    work = tempfile.mkdtemp(prefix=f"seed{seed}-", dir=workdir)
    log = os.path.join(work, "mission.lcmlog")
    sets = []
    for _, (sk, v) in TRUTH.items():
        sets += ["--set", f"{sk}={v}"]
    _run([tool_path("aidnav-sim"), "--scenario", "survey", "--duration", duration, "--seed", seed,
          "-o", log, "--quiet"] + sets)
    base_text = smooth_config(None)
    base = mission.flat_ini(base_text)
    names = list(mission.DEFAULT_PARAMS)
    ll = mission.SerialLoglik([(log, base)])
    t1 = time.monotonic()
    res = mission_cli.identify(ll.items, names, loglik=ll, profile_points=profile_points, base=base)
    t_fit = time.monotonic() - t1
    ident = [(mission.section_of(k), k, f"{res.values[k]:.6g}", "identified")
             for k in names if res.identifiable[k]]
    true_ini = [(mission.section_of(k), k, f"{v:.6g}", "true") for k, (_, v) in TRUTH.items()]
    ini_id, ini_true = os.path.join(work, "identified.ini"), os.path.join(work, "true.ini")
    with open(ini_id, "w") as f:
        f.write(replace_keys(base_text, ident) if ident else base_text)
    with open(ini_true, "w") as f:
        f.write(replace_keys(base_text, true_ini))
    rms_id, hd_id = _smoothed_rms(log, ini_id, work, "identified")
    rms_true, hd_true = _smoothed_rms(log, ini_true, work, "true")
    os.unlink(log)
    for p in (ini_id, ini_true):
        os.unlink(p)
    os.rmdir(work)
    params = {}
    for k in names:
        v, s = res.values[k], res.se_log[k]
        tv = TRUTH[k][1]
        params[k] = dict(value=v, se_log=s, identifiable=res.identifiable[k], truth=tv,
                         z=(math.log(v / tv) / s) if math.isfinite(s) and s > 0 else None)
    return dict(seed=seed, params=params, loglik=res.loglik, evaluations=ll.evaluations,
                gated_in_evaluations=ll.gated, method=res.method,
                rms_identified_m=rms_id, rms_true_m=rms_true, rms_ratio=rms_id / rms_true,
                heading_rms_identified_deg=hd_id, heading_rms_true_deg=hd_true,
                fit_s=t_fit, wall_s=time.monotonic() - t0)


def summarise(results):
    names = list(TRUTH)
    pairs = [(r["seed"], k) for r in results for k in names if r["params"][k]["identifiable"]]
    inside = [(s, k) for s, k in pairs
              if abs(next(r for r in results if r["seed"] == s)["params"][k]["z"]) <= 2.0]
    per = {}
    for k in names:
        zs = [r["params"][k]["z"] for r in results if r["params"][k]["identifiable"]]
        per[k] = dict(identifiable=len(zs), inside_2se=sum(abs(z) <= 2 for z in zs),
                      median=float(np.median([r["params"][k]["value"] for r in results
                                              if r["params"][k]["identifiable"]])) if zs else None,
                      rms_z=float(np.sqrt(np.mean(np.square(zs)))) if zs else None)
    ratios = [r["rms_ratio"] for r in results]
    pooled = math.sqrt(sum(r["rms_identified_m"] ** 2 for r in results)
                       / sum(r["rms_true_m"] ** 2 for r in results)) if results else None
    cov = len(inside) / len(pairs) if pairs else None
    return dict(seeds=len(results), pairs=len(pairs), inside_2se=len(inside), coverage=cov,
                coverage_pass=cov is not None and cov >= 0.85, per_param=per,
                rms_ratio_max=max(ratios) if ratios else None,
                rms_ratio_min=min(ratios) if ratios else None, rms_ratio_pooled=pooled,
                rms_pass=bool(ratios) and all(abs(x - 1) <= 0.05 for x in ratios))


def table(results, summ, duration):
    names = list(TRUTH)
    out = [f"# aidnav-identify mission: {summ['seeds']} seeds of survey, {duration:.0f} s",
           "",
           "| parameter | default | true | identified (median) | identifiable | truth inside +-2 SE | rms z |",
           "|---|---|---|---|---|---|---|"]
    from aidnav.identify import mission
    from aidnav.binding import Config
    base = mission.flat_ini(Config(None).ini())
    for k in names:
        p = summ["per_param"][k]
        med = f"{p['median']:.4g}" if p["median"] is not None else "-"
        rz = f"{p['rms_z']:.2f}" if p["rms_z"] is not None else "-"
        out.append(f"| {k} | {float(base[k]):g} | {TRUTH[k][1]:g} | {med} | "
                   f"{p['identifiable']}/{summ['seeds']} | {p['inside_2se']}/{p['identifiable']} | {rz} |")
    out += ["", f"coverage (truth inside +-2 SE, identifiable pairs): {summ['inside_2se']}/{summ['pairs']}"
            f" = {summ['coverage']:.3f} ({'pass' if summ['coverage_pass'] else 'FAIL'}: >= 0.85 asked)"
            if summ["coverage"] is not None else "coverage: no identifiable pair",
            f"smoothed horizontal RMS, identified / true: pooled {summ['rms_ratio_pooled']:.4f}, "
            f"per seed {summ['rms_ratio_min']:.4f} .. {summ['rms_ratio_max']:.4f} "
            f"({'pass' if summ['rms_pass'] else 'FAIL'}: within 5 % asked)", "",
            "| seed | " + " | ".join(names) + " | RMS id / true (m) |",
            "|---|" + "---|" * (len(names) + 1)]
    for r in results:
        cells = []
        for k in names:
            p = r["params"][k]
            cells.append(f"{p['value']:.4g} (z {p['z']:+.2f})" if p["identifiable"] and p["z"] is not None
                         else "not identifiable")
        out.append(f"| {r['seed']} | " + " | ".join(cells)
                   + f" | {r['rms_identified_m']:.3f} / {r['rms_true_m']:.3f} |")
    return "\n".join(out) + "\n"


def main(argv=None):
    from aidnav.batch import dask_run
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--seed0", type=int, default=1)
    p.add_argument("--duration", type=float, default=4 * 3600)
    p.add_argument("--profile-points", type=int, default=0,
                   help="0 (default): identifiability from the Hessian (the cost of profiles "
                        "of 20 4-h seeds does not fit this machine); N: profiles")
    p.add_argument("--json", default="build/bench/identify-mission.json")
    p.add_argument("--table", default="build/bench/identify-mission.md")
    p.add_argument("--workdir", default=None)
    p.add_argument("--deadline-s", type=float, default=None,
                   help="after this many seconds, stop at the next finished seed and cancel the "
                        "rest (the JSON and table say so); they are rewritten after every seed")
    dask_run.add_arguments(p)
    args = p.parse_args(argv)
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    work = tempfile.mkdtemp(prefix="identify-mc-", dir=args.workdir)
    seeds = list(range(args.seed0, args.seed0 + args.seeds))
    import functools
    fn = functools.partial(_seed_task, duration=args.duration, profile_points=args.profile_points,
                           workdir=work)
    t0 = time.monotonic()
    results, failed = [], []
    state = dict(stopped=None, nworkers=None)

    def write():
        # after every seed (a run stopped at its deadline, or killed, keeps what it had)
        res = sorted(results, key=lambda r: r["seed"])
        summ = summarise(res)
        wall = time.monotonic() - t0
        txt = table(res, summ, args.duration) if res else "no seed finished\n"
        txt += (f"\n{len(res)} of {len(seeds)} seeds done"
                + (f" ({state['stopped']})" if state["stopped"] else "")
                + f"; wall {wall:.0f} s on {state['nworkers']} Dask workers"
                + (f"; mean per seed {np.mean([r['wall_s'] for r in res]):.0f} s (fit "
                   f"{np.mean([r['fit_s'] for r in res]):.0f} s, "
                   f"{np.mean([r['evaluations'] for r in res]):.0f} likelihood evaluations)"
                   if res else "") + "\n")
        if failed:
            txt += "\nfailed seeds: " + "; ".join(f"{f['seed']}: {f['error']}" for f in failed) + "\n"
        for path, text in ((args.json, json.dumps(dict(
                duration_s=args.duration, truth={k: v for k, (_, v) in TRUTH.items()},
                profile_points=args.profile_points, workers=state["nworkers"], wall_s=wall,
                seeds_asked=len(seeds), seeds_done=len(res), stopped=state["stopped"],
                summary=summ, seeds=res, failed=failed), indent=1, default=float) + "\n"),
                (args.table, txt)):
            with open(path + ".tmp", "w") as f:
                f.write(text)
            os.replace(path + ".tmp", path)
        return txt

    with dask_run.open_client(args, prog=PROG) as client:
        state["nworkers"] = len(client.scheduler_info(n_workers=-1)["workers"])
        gen = dask_run.run_items(client, fn, seeds, prog=PROG, names=[f"seed{s}" for s in seeds])
        for d in gen:
            if d.ok:
                results.append(d.value)
            else:
                failed.append(dict(seed=d.item, error=d.error))
            write()
            if args.deadline_s and time.monotonic() - t0 > args.deadline_s \
                    and len(results) + len(failed) < len(seeds):
                state["stopped"] = (f"stopped at the deadline of {args.deadline_s:.0f} s, "
                                    "the seeds not finished cancelled")
                gen.close()            # cancels the rest (dask_run.run_items)
                break
    txt = write()
    print(txt)
    shutil.rmtree(work, ignore_errors=True)     # the seeds cancelled leave their logs
    return 1 if failed else 0


def _seed_task(seed, duration, profile_points, workdir):
    return one_seed(seed, duration, profile_points, workdir)


if __name__ == "__main__":
    sys.exit(main())
