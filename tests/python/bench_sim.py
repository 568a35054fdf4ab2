#!/usr/bin/env python3
"""Time 1-hour and 24-hour `survey` simulations (aidnav-sim), measured, not asserted.
Usage: bench_sim.py AIDNAV_SIM BENCH_DIR MAXRSS.  Prints one line per run and the
ratio; writes BENCH_DIR/sim.json, the peak-RSS ratio 24 h / 1 h first (issue 17:
the simulator streams, so it should stay within 1.1x), then per run wall time,
peak RSS (through the MAXRSS launcher: Linux carries ru_maxrss across exec, so
the figure must not come from this Python), CPU time (user + system: the
rate on a loaded machine), events, bytes, events per second of wall and of CPU, the
sha256 of the logs, compared with those the whole-mission simulator wrote for the
same seed before it streamed (so "same bytes" is checked on the 24 h run too)."""
import hashlib
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time

# sha256 of (vehicle log, vessel log) of `--scenario survey --seed 1 --duration
# 86400 --vessel-log` from the whole-mission simulator (commit 1f61a08).
PRE_STREAMING_SHA256_24H = ("f1a01674cd0a6769d63ea0829394716716f32cd3d101d5734afe9668427390ee",
                            "308cd1e7fc606ba641a16e0ee47d06d810483c7320fbe2aa741e55b945b4fbaf")
RATES_HZ = (50, 10, 10, 5, 1, 1)     # ATTITUDE, HEADING, NAV_TRUTH, DVL, DEPTH, POSITION_FIX


def sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()


def run(sim, maxrss, d, hours):
    dur = int(hours * 3600)
    out, ves = os.path.join(d, "survey.lcmlog"), os.path.join(d, "vessel.lcmlog")
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run([maxrss, sim, "--scenario", "survey", "--seed", "1", "--duration", str(dur),
                        "-o", out, "--vessel-log", ves, "--quiet"], stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)   # the waited-for tree
    if p.returncode != 0:
        sys.exit(f"bench-sim: aidnav-sim exited {p.returncode}: {p.stderr.strip()}")
    rss_mb = int(re.search(r"maxrss_kb (\d+)", p.stderr).group(1)) / 1024.0
    events = dur * sum(RATES_HZ)
    res = dict(name=f"sim_survey_{hours}h", duration_s=dur, wall_s=round(wall, 2), cpu_s=round(cpu, 2),
               peak_rss_mb=round(rss_mb, 1), events=events,
               bytes=os.path.getsize(out) + os.path.getsize(ves), events_per_s=round(events / wall),
               events_per_cpu_s=round(events / cpu),
               sha256=[sha256(out), sha256(ves)])
    os.unlink(out)
    os.unlink(ves)
    print(f"bench-sim: {hours} h survey, {events} events, {res['bytes'] / 1e6:.0f} MB in {wall:.1f} s "
          f"({events / wall / 1e6:.2f} M events/s; {cpu:.1f} s CPU), peak RSS {rss_mb:.0f} MB")
    return res


def main(sim, bench_dir, maxrss):
    with tempfile.TemporaryDirectory() as d:
        r1 = run(sim, maxrss, d, 1)
        r24 = run(sim, maxrss, d, 24)
    ratio = r24["peak_rss_mb"] / r1["peak_rss_mb"]
    same = tuple(r24["sha256"]) == PRE_STREAMING_SHA256_24H
    res = dict(peak_rss_ratio_24h_vs_1h=round(ratio, 3), peak_rss_ratio_max=1.1,
               same_bytes_as_whole_mission_simulator_24h=same,
               events_per_s_24h=r24["events_per_s"], events_per_cpu_s_24h=r24["events_per_cpu_s"],
               runs=[r1, r24])
    with open(os.path.join(bench_dir, "sim.json"), "w") as f:
        json.dump(res, f, indent=1)
        f.write("\n")
    print(f"bench-sim: peak RSS 24 h / 1 h = {ratio:.3f} (at most 1.1); 24 h logs "
          f"{'byte-identical to' if same else 'DIFFER from'} the whole-mission simulator's")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__.splitlines()[1])
    main(*sys.argv[1:4])
