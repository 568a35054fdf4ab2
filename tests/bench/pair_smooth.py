#!/usr/bin/env python3
"""Before/after on a noisy machine: two aidnav-smooth builds in alternating
back-to-back pairs (session 9, issue 17).

    python3 tests/bench/pair_smooth.py N LOG A B [aidnav-smooth args...]

runs A and B N times each on LOG, one pair per round, the order alternating
(A B, B A, ...), the outputs removed before every run as bench-smooth does;
prints each pair's wall times and B/A, then the median of the ratios, the
best and the median of each.  The median of the per-pair ratios is the
figure to trust on this 2-vCPU VM: it changes state every few minutes
(README, "The core in brief"), so best-of and medians of separate series
drift with it, while the two runs of a pair share their state.  A ratio
below 1: B is faster.
"""
import glob
import os
import statistics
import subprocess
import sys
import tempfile
import time


def main():
    if len(sys.argv) < 5:
        sys.exit(__doc__)
    n, log, a, b = int(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4]
    extra = sys.argv[5:]
    work = tempfile.mkdtemp(prefix="pair-smooth-")
    out = os.path.join(work, "o.lcmlog")

    def run(prog):
        for f in glob.glob(out + "*"):
            os.unlink(f)
        t = time.perf_counter()
        subprocess.run([prog, log, "-o", out, "--quiet", *extra], check=True)
        return time.perf_counter() - t

    ta, tb = [], []
    for i in range(n):
        if i % 2 == 0:
            x = run(a)
            y = run(b)
        else:
            y = run(b)
            x = run(a)
        ta.append(x)
        tb.append(y)
        print(f"{x:.3f} {y:.3f} {y / x:.3f}", flush=True)
    for f in glob.glob(out + "*"):
        os.unlink(f)
    os.rmdir(work)
    q = [y / x for x, y in zip(ta, tb)]
    print(f"median B/A {statistics.median(q):.3f}  best A {min(ta):.3f} B {min(tb):.3f}  "
          f"median A {statistics.median(ta):.3f} B {statistics.median(tb):.3f}")


if __name__ == "__main__":
    main()
