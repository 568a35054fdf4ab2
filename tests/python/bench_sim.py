#!/usr/bin/env python3
"""Time a 24-hour `survey` simulation (aidnav-sim), measured, not asserted.
Usage: bench_sim.py AIDNAV_SIM BENCH_DIR.  Prints one line; writes BENCH_DIR/sim.json."""
import json
import os
import resource
import subprocess
import sys
import tempfile
import time


def main(sim, bench_dir):
    with tempfile.TemporaryDirectory() as d:
        out, ves = os.path.join(d, "survey24.lcmlog"), os.path.join(d, "vessel24.lcmlog")
        t0 = time.perf_counter()
        subprocess.run([sim, "--scenario", "survey", "--seed", "1", "--duration", "86400",
                        "-o", out, "--vessel-log", ves, "--quiet"], check=True)
        wall = time.perf_counter() - t0
        rss_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
        size = os.path.getsize(out) + os.path.getsize(ves)
    # events at the fixed rates: 50 + 10 + 10 + 5 + 1 + 1 Hz
    events = 86400 * (50 + 10 + 10 + 5 + 1 + 1)
    res = dict(name="sim_survey_24h", wall_s=round(wall, 2), peak_rss_mb=round(rss_mb, 1),
               events=events, bytes=size, events_per_s=round(events / wall))
    with open(os.path.join(bench_dir, "sim.json"), "w") as f:
        json.dump(res, f, indent=1)
    print(f"bench-sim: 24 h survey, {events} events, {size / 1e6:.0f} MB in {wall:.1f} s "
          f"({events / wall / 1e6:.2f} M events/s), peak RSS {rss_mb:.0f} MB")


if __name__ == "__main__":
    main(*sys.argv[1:3])
