#!/usr/bin/env python3
"""Benchmark peer: filterpy's KalmanFilter.batch_filter + rts_smoother on the
problem of bench_kernel.c (the same 7-state F, Q, u, x0, P0, printed by
`bench_kernel --model`).

filterpy's batch_filter needs one measurement size for every epoch, so every
epoch carries the 3 rows [heading, fix north, fix east]; at epochs without a
fix the fix rows get R = 1e12 m^2 (no information: the same estimates to
~1e-12).  That makes filterpy do a 3x3 update every epoch where the others
do a scalar one on 9 epochs of 10 - an advantage to the others that is
stated in the report.  Prints one JSON line."""
import json
import subprocess
import sys
import time

import numpy as np
from filterpy.kalman import KalmanFilter


def main():
    kernel, n = sys.argv[1], int(sys.argv[2])
    m = json.loads(subprocess.run([kernel, "--model"], check=True, capture_output=True, text=True).stdout)
    F = np.zeros((7, 7))
    for r, c, v in m["F"]:
        F[r, c] += v
    Q = np.zeros((7, 7))
    q = 0
    for i in range(7):
        for j in range(i, 7):
            Q[i, j] = Q[j, i] = m["Q"][q]
            q += 1
    u = np.array(m["u"]).reshape(7, 1)
    H = np.zeros((3, 7))
    H[0, 2] = H[0, 4] = 1.0
    H[1, 0] = H[1, 5] = 1.0
    H[2, 1] = H[2, 6] = 1.0
    rng = np.random.default_rng(1)
    t = np.arange(n) * m["dt"]
    zs = np.empty((n, 3))
    zs[:, 0] = m["psi"] + 0.0175 * rng.standard_normal(n)
    zs[:, 1] = m["v"] * t * np.cos(m["psi"]) + 1.5 * rng.standard_normal(n)
    zs[:, 2] = m["v"] * t * np.sin(m["psi"]) + 1.5 * rng.standard_normal(n)
    R_fix = np.diag([m["r_heading"], m["r_fix"], m["r_fix"]])
    R_none = np.diag([m["r_heading"], 1e12, 1e12])
    Rs = [R_fix if k % 10 == 0 else R_none for k in range(n)]
    kf = KalmanFilter(dim_x=7, dim_z=3, dim_u=7)
    kf.F, kf.Q, kf.H = F, Q, H
    kf.B = np.eye(7)
    kf.x = np.array(m["x0"]).reshape(7, 1)
    kf.P = np.array(m["P0"]).reshape(7, 7)
    us = [u] * n
    t0 = time.perf_counter()
    xs, ps, _, _ = kf.batch_filter(list(zs.reshape(n, 3, 1)), Rs=Rs, us=us, update_first=True)
    t1 = time.perf_counter()
    xss, pss, _, _ = kf.rts_smoother(xs, ps)
    t2 = time.perf_counter()
    print(json.dumps({"epochs": n, "forward_s": round(t1 - t0, 4), "smooth_s": round(t2 - t1, 4),
                      "epochs_per_s": round(n / (t2 - t0), 1),
                      "history_bytes_per_epoch": int((xs[0].nbytes + ps[0].nbytes) * 2)}))


if __name__ == "__main__":
    main()
