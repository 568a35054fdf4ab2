"""Benchmark of aidnav-smooth end to end (make bench-smooth).

Simulates a 6-hour mission and a 1-hour one with aidnav-sim (MRU 50 Hz,
compass 10 Hz, DVL 5 Hz, depth 1 Hz, fixes 1 Hz, plus NAV_TRUTH 10 Hz; not
committed, regenerated when missing), runs aidnav-smooth on each three times
writing the LCM output, the CSV and the SBET, and records the median wall
time and the peak RSS (getrusage of the child).  Peak RSS of the 1-hour run
is recorded beside the 6-hour one: memory must not depend on mission length.
Writes build/bench/smooth.json and prints a table."""
import argparse
import json
import os
import pathlib
import re
import statistics
import subprocess
import sys
import time


def run_once(smooth, log, work, maxrss):
    # Through the small maxrss launcher: Linux carries ru_maxrss across exec,
    # so a child forked from this Python process would report Python's pages.
    args = [str(maxrss), str(smooth), str(log), "-o", str(work / "out.lcmlog"), "--csv", str(work / "out.csv"),
            "--sbet", str(work / "out.sbet")]
    t = time.perf_counter()
    p = subprocess.run(args, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t
    err = p.stderr
    if p.returncode != 0:
        sys.exit(f"bench-smooth: aidnav-smooth failed: {err}")
    events = int(re.search(r"MB, (\d+) events", err).group(1))
    rss = int(re.search(r"maxrss_kb (\d+)", err).group(1))
    return wall, rss, events


def mission(sim, work, seconds):
    log = work / f"mission-{seconds}s.lcmlog"
    if not log.exists():
        subprocess.run([str(sim), "--scenario", "paper", "--seed", "1", "--duration", str(seconds),
                        "-o", str(log), "--quiet"], check=True)
    return log


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--bin", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--maxrss", required=True, help="the build/bench/maxrss launcher")
    a = ap.parse_args()
    b = pathlib.Path(a.bin)
    work = pathlib.Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    res = {}
    for hours in (1, 6):
        log = mission(b / "aidnav-sim", work, hours * 3600)
        runs = [run_once(b / "aidnav-smooth", log, work, a.maxrss) for _ in range(a.runs)]
        wall = statistics.median(r[0] for r in runs)
        res[hours] = dict(wall_s=wall, peak_rss_kb=max(r[1] for r in runs), events=runs[0][2],
                          input_bytes=log.stat().st_size)
    six = res[6]
    out = {
        "hours": 6,
        "input_messages": six["events"],
        "input_bytes": six["input_bytes"],
        "wall_s": round(six["wall_s"], 3),
        "input_messages_per_s": round(six["events"] / six["wall_s"]),
        "peak_rss_kb": six["peak_rss_kb"],
        "peak_rss_kb_1h": res[1]["peak_rss_kb"],
        "wall_s_1h": round(res[1]["wall_s"], 3),
        "runs": a.runs,
        "outputs": "OUT.lcmlog (DR, filtered, smoothed per epoch) + CSV + SBET/smrmsg",
        "targets": {"input_messages_per_s": ">= 1e6", "peak_rss_kb": "< 65536, independent of hours"},
    }
    pathlib.Path(a.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"{'mission':>8} {'messages':>10} {'wall s':>8} {'M msg/s':>8} {'peak RSS MB':>12}")
    for h in (1, 6):
        r = res[h]
        print(f"{h:>6} h {r['events']:>10} {r['wall_s']:>8.2f} {r['events'] / r['wall_s'] / 1e6:>8.2f}"
              f" {r['peak_rss_kb'] / 1024:>12.1f}")
    print(f"bench-smooth: wrote {a.out}")
    for f in ("out.lcmlog", "out.csv", "out.sbet", "out.smrmsg", "out.sbet.json"):
        (work / f).unlink(missing_ok=True)


if __name__ == "__main__":
    main()
