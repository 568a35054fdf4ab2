"""Benchmark of aidnav-smooth end to end against its peers (make bench-smooth).

Simulates 1-, 6- and 24-hour missions with aidnav-sim (MRU 50 Hz, compass
10 Hz, DVL 5 Hz, depth 1 Hz, fixes 1 Hz, plus NAV_TRUTH 10 Hz; not
committed, regenerated when missing) and times, in the same run, on each:

  cat          `cat LOG > /dev/null`: the bytes moved, nothing else;
  liblcm_read  tests/bench/lcm_read_peer.c: liblcm's
               lcm_eventlog_read_next_event in a loop and the lcm-gen C
               decoders of the five input channels (what a user would write
               instead of aidnav-smooth merely to read the log);
  smooth       aidnav-smooth LOG -o OUT.lcmlog (every epoch's NAV_DEADRECKON,
               NAV_FILTERED, NAV_SMOOTHED: the forward pass, the smoother);
  smooth_csv_sbet  the same with --csv and --sbet (the SBET's smrmsg, JSON
               sidecar and export log included);
  smooth_threads1  aidnav-smooth --threads 1 LOG -o OUT.lcmlog: the same work
               in one thread (the default runs the input stage and the
               backward pass's outputs in threads of their own: their gain
               is the difference, on a machine with a free core).

The programs are run interleaved, round after round (the order rotated each
round), so that the machine's load falls on all of them alike; each one's
figure is its best (minimum) wall time over the rounds, the median beside
it.  Outputs are removed before every aidnav-smooth run (a fresh output, as
in use: replacing an existing file by rename makes ext4 write the old one
back first, a cost of the benchmark's repetition, not of the tool).  The
page cache is warm for every program (the log was just read by the previous
one).  Peak RSS comes from the small maxrss launcher (getrusage of its
child): memory must not depend on the mission's length.  CPU time (user +
system) is recorded beside the wall time, and its ratio beside the wall
ratio: on a loaded machine the wall ratio carries the load, the CPU ratio
much less of it.  --baseline runs another aidnav-smooth (an earlier build)
in the same rounds: before and after under the same load.

Seven rounds, not five (session 9): this machine's two vCPUs run, for
minutes at a time, in one of two states.  In one, aidnav-smooth's threads
each run at their one-thread speed (6 h mission about 0.30 s, CPU 0.52 s).
In the other its two-thread run takes 0.43-0.50 s with a third more CPU
time: the second vCPU adds about 8 % (all threads on one vCPU 0.50-0.54 s,
--threads 1 0.50-0.53 s), while the one-thread run, the peer, and even two
peers at once, one per vCPU (1.25-1.29 s each), keep their times.  So what
slows is the traffic between the two vCPUs (the rings, the handed-over
blocks); per function (perf, the two states compared) the stages touching
buffers the other thread or the kernel just wrote slow 2-4x (the reader's
header checks, the delivery's build), the arithmetic 1.0-1.3x.  The best of
more rounds is likelier to include the first state for every program; the
medians show the second.

build/bench/smooth.json leads with the ratios of aidnav-smooth's wall time
to its peers' (ratio_vs_liblcm_read, ratio_vs_cat; per mission, without and
with the exports), then the peak RSS, then the absolute times and rates.
A table goes to stdout."""
import argparse
import json
import os
import pathlib
import re
import resource
import statistics
import subprocess
import sys
import time

HOURS = (1, 6, 24)
TARGETS = {"ratio_vs_liblcm_read": {"smooth": 0.25, "smooth_csv_sbet": 0.4},
           "hours": [6, 24]}
OUTPUTS = ("out.lcmlog", "out.csv", "out.sbet", "out.smrmsg", "out.sbet.json", "out.export.log")


def clean(work):
    for f in OUTPUTS:
        (work / f).unlink(missing_ok=True)


def timed(args, **kw):
    """Wall time and CPU time (user + system of the program and its
    children, which the launcher waits for) of one run."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run(args, **kw)
    wall = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    p.cpu_s = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return wall, p


def run_cat(log, work, maxrss):
    with open(os.devnull, "wb") as null:
        wall, p = timed(["cat", str(log)], stdout=null)
    if p.returncode != 0:
        sys.exit(f"bench-smooth: cat {log} failed")
    return wall, None, None, p.cpu_s


def run_peer(peer, maxrss, log):
    # Through the maxrss launcher too (its own few hundred kB are the floor).
    wall, p = timed([str(maxrss), str(peer), str(log)], stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE, text=True)
    if p.returncode != 0:
        sys.exit(f"bench-smooth: {peer} failed: {p.stderr}")
    events = int(re.search(r"events (\d+)", p.stdout).group(1))
    rss = int(re.search(r"maxrss_kb (\d+)", p.stderr).group(1))
    return wall, rss, events, p.cpu_s


def run_smooth(smooth, maxrss, log, work, exports, extra=()):
    # Through the small maxrss launcher: Linux carries ru_maxrss across exec,
    # so a child forked from this Python process would report Python's pages.
    clean(work)
    args = [str(maxrss), str(smooth), str(log), "-o", str(work / "out.lcmlog"), *extra]
    if exports:
        args += ["--csv", str(work / "out.csv"), "--sbet", str(work / "out.sbet")]
    wall, p = timed(args, stderr=subprocess.PIPE, text=True)
    err = p.stderr
    if p.returncode != 0:
        sys.exit(f"bench-smooth: aidnav-smooth failed: {err}")
    events = int(re.search(r"MB, (\d+) events", err).group(1))
    rss = int(re.search(r"maxrss_kb (\d+)", err).group(1))
    return wall, rss, events, p.cpu_s


def mission(sim, work, seconds):
    log = work / f"mission-{seconds}s.lcmlog"
    if not log.exists():
        tmp = log.with_suffix(".partial")
        subprocess.run([str(sim), "--scenario", "paper", "--seed", "1", "--duration", str(seconds),
                        "-o", str(tmp), "--quiet"], check=True)
        tmp.rename(log)
    return log


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--runs", type=int, default=7, help="rounds per mission (best-of-N)")
    ap.add_argument("--hours", default=",".join(map(str, HOURS)), help="missions, comma-separated")
    ap.add_argument("--maxrss", required=True, help="the build/bench/maxrss launcher")
    ap.add_argument("--peer", required=True, help="the build/bench/lcm_read_peer program")
    ap.add_argument("--baseline", help="another aidnav-smooth (e.g. an earlier build) run in the same "
                    "rounds, reported as smooth_baseline and smooth_baseline_csv_sbet")
    a = ap.parse_args()
    b = pathlib.Path(a.bin)
    work = pathlib.Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    hours = [int(h) for h in a.hours.split(",")]
    progs = {
        "cat": lambda log: run_cat(log, work, a.maxrss),
        "liblcm_read": lambda log: run_peer(a.peer, a.maxrss, log),
        "smooth": lambda log: run_smooth(b / "aidnav-smooth", a.maxrss, log, work, False),
        "smooth_csv_sbet": lambda log: run_smooth(b / "aidnav-smooth", a.maxrss, log, work, True),
        "smooth_threads1": lambda log: run_smooth(b / "aidnav-smooth", a.maxrss, log, work, False,
                                                  ("--threads", "1")),
    }
    if a.baseline:
        progs["smooth_baseline"] = lambda log: run_smooth(a.baseline, a.maxrss, log, work, False)
        progs["smooth_baseline_csv_sbet"] = lambda log: run_smooth(a.baseline, a.maxrss, log, work, True)
    smooths = [n for n in progs if n.startswith("smooth")]
    names = list(progs)
    res = {}
    load_start = os.getloadavg()
    for h in hours:
        log = mission(b / "aidnav-sim", work, h * 3600)
        runs = {n: [] for n in names}
        for r in range(a.runs):
            order = names[r % len(names):] + names[:r % len(names)]
            for n in order:
                runs[n].append(progs[n](log))
        ev = {runs[n][0][2] for n in ["liblcm_read"] + smooths}
        if len(ev) != 1:
            sys.exit(f"bench-smooth: {log}: the programs read different event counts {sorted(ev)}")
        res[h] = dict(runs=runs, events=ev.pop(), input_bytes=log.stat().st_size)

    def best(h, n):
        return min(x[0] for x in res[h]["runs"][n])

    def best_cpu(h, n):
        return min(x[3] for x in res[h]["runs"][n])

    def key(h):
        return f"{h}h"

    ratios_lcm, ratios_cat, ratios_cpu, rss, walls, rates, met = {}, {}, {}, {}, {}, {}, {}
    for h in hours:
        ratios_lcm[key(h)] = {n: round(best(h, n) / best(h, "liblcm_read"), 3) for n in smooths}
        ratios_cat[key(h)] = {n: round(best(h, n) / best(h, "cat"), 1) for n in smooths}
        ratios_cpu[key(h)] = {n: round(best_cpu(h, n) / best_cpu(h, "liblcm_read"), 3) for n in smooths}
        rss[key(h)] = {n: max(x[1] for x in res[h]["runs"][n]) for n in ["liblcm_read"] + smooths}
        walls[key(h)] = {n: {"best_s": round(best(h, n), 3),
                             "median_s": round(statistics.median(x[0] for x in res[h]["runs"][n]), 3),
                             "best_cpu_s": round(best_cpu(h, n), 3)}
                         for n in names}
        rates[key(h)] = {n: {"input_messages_per_s": round(res[h]["events"] / best(h, n)),
                             "input_mb_per_s": round(res[h]["input_bytes"] / best(h, n) / 1e6, 1)}
                         for n in names}
        if h in TARGETS["hours"]:
            met[key(h)] = {n: ratios_lcm[key(h)][n] <= lim
                           for n, lim in TARGETS["ratio_vs_liblcm_read"].items()}
    smooth_rss = [rss[key(h)][n] for h in hours for n in ("smooth", "smooth_csv_sbet")]
    out = {
        "ratio_vs_liblcm_read": ratios_lcm,
        "ratio_vs_cat": ratios_cat,
        "cpu_ratio_vs_liblcm_read": ratios_cpu,
        "target_ratio_vs_liblcm_read": {"missions": [key(h) for h in TARGETS["hours"]],
                                        **TARGETS["ratio_vs_liblcm_read"]},
        "target_met": met,
        "peak_rss_kb": rss,
        "peak_rss_kb_smooth_max_over_min": round(max(smooth_rss) / min(smooth_rss), 3),
        "wall_s": walls,
        "rates": rates,
        "missions": {key(h): {"input_messages": res[h]["events"], "input_bytes": res[h]["input_bytes"]}
                     for h in hours},
        "runs": a.runs,
        "method": "interleaved rounds (order rotated), best-of-N wall time; page cache warm; "
                  "outputs removed before each aidnav-smooth run; cpu_ratio: best-of-N user + system "
                  "time, the same ratio less the machine's load",
        "load_average_at_start": load_start,
        "load_average_at_end": os.getloadavg(),
        "cpus": os.cpu_count(),
        "programs": {"cat": "cat LOG > /dev/null",
                     "liblcm_read": "tests/bench/lcm_read_peer.c: lcm_eventlog_read_next_event + "
                                    "lcm-gen C decoders of the 5 input channels",
                     "smooth": "aidnav-smooth LOG -o OUT.lcmlog (DR, filtered, smoothed per epoch)",
                     "smooth_csv_sbet": "the same + --csv + --sbet (smrmsg, sidecar, export log)",
                     "smooth_threads1": "aidnav-smooth --threads 1 LOG -o OUT.lcmlog (the same in one "
                                        "thread; the default: input stage and outputs in threads of "
                                        "their own)"},
    }
    pathlib.Path(a.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"{'mission':>8} {'messages':>10} {'program':>24} {'best s':>8} {'median s':>9} {'cpu s':>7}"
          f" {'M msg/s':>8} {'vs liblcm':>10} {'cpu vs':>7} {'vs cat':>7} {'peak RSS MB':>12}")
    for h in hours:
        for n in names:
            rl = ratios_lcm[key(h)].get(n)
            ru = ratios_cpu[key(h)].get(n)
            rc = ratios_cat[key(h)].get(n)
            r_ = rss[key(h)].get(n)
            print(f"{h:>6} h {res[h]['events']:>10} {n:>24} {walls[key(h)][n]['best_s']:>8.3f}"
                  f" {walls[key(h)][n]['median_s']:>9.3f} {walls[key(h)][n]['best_cpu_s']:>7.3f}"
                  f" {rates[key(h)][n]['input_messages_per_s'] / 1e6:>8.2f}"
                  f" {'' if rl is None else f'{rl:.3f}':>10} {'' if ru is None else f'{ru:.3f}':>7}"
                  f" {'' if rc is None else f'{rc:.1f}':>7}"
                  f" {'' if r_ is None else f'{r_ / 1024:.1f}':>12}")
    print(f"bench-smooth: target ratio_vs_liblcm_read <= {TARGETS['ratio_vs_liblcm_read']['smooth']}"
          f" (no exports), <= {TARGETS['ratio_vs_liblcm_read']['smooth_csv_sbet']} (CSV + SBET) for "
          + ", ".join(key(h) for h in TARGETS["hours"]) + ": "
          + ", ".join(f"{k} {n} {'met' if ok else 'NOT met'}" for k, v in met.items() for n, ok in v.items()))
    print(f"bench-smooth: wrote {a.out}")
    clean(work)


if __name__ == "__main__":
    main()
