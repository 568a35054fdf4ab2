#!/usr/bin/env python3
"""make bench-core: the core benchmark of the core issue, every figure
measured in this run on one problem (bench_kernel.c: the 7-state model,
0.1 s epochs, a heading update every epoch, a gated fix every 10th epoch,
forward + RTS with smoothed covariances, file storage backend), against the
peers bench_eigen_kernel (fixed-size Eigen) and bench_filterpy (filterpy
batch_filter + rts_smoother), plus the navigator-level pair (bench_core /
bench_eigen: the whole navigator with dead reckoning, through the public
API, against the Eigen oracle).  For scale, not a target: the aidnav run
again on the memory backend with its pages faulted in first (the
computation alone), and the difference, what the file storage costs.

Timings: median of RUNS runs of each program, interleaved so machine noise
hits all alike.  instructions_per_epoch: valgrind callgrind, (Ir(N2) -
Ir(N1)) / (N2 - N1), which removes start-up and is repeatable on a noisy
machine.  Writes build/bench/core.json and prints a table."""
import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile

TARGETS = {"ratio_vs_eigen": (">=", 2.5), "ratio_vs_filterpy": (">=", 100.0),
           "storage_bytes_per_epoch": ("<=", 300), "instructions_per_epoch": ("<=", 4000),
           "rss_growth_1e5_to_1e6": ("<=", 0.10)}


def run_json(cmd):
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def callgrind_ir(cmd):
    with tempfile.TemporaryDirectory() as d:
        r = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={d}/cg.out"] + cmd,
                           capture_output=True, text=True, check=True)
        m = re.search(r"refs:\s+([\d,]+)", r.stderr)
        return int(m.group(1).replace(",", ""))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", required=True, help="directory with bench_kernel, bench_eigen_kernel, bench_core, bench_eigen")
    ap.add_argument("--python", default=sys.executable)
    ap.add_argument("--out", required=True)
    ap.add_argument("--epochs", type=int, default=1_000_000)
    ap.add_argument("--filterpy-epochs", type=int, default=20_000)
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args()
    b = lambda name: os.path.join(a.bin, name)
    here = os.path.dirname(os.path.abspath(__file__))
    work = tempfile.mkdtemp(prefix="aidnav-bench-", dir=os.path.dirname(os.path.abspath(a.out)))
    store = os.path.join(work, "bench.store")
    runs = {k: [] for k in ("aidnav", "aidnav_mem", "eigen", "filterpy", "nav", "nav_eigen")}
    for _ in range(a.runs):
        runs["aidnav"].append(run_json([b("bench_kernel"), str(a.epochs), store]))
        runs["aidnav_mem"].append(run_json([b("bench_kernel"), str(a.epochs), "--memory"]))
        runs["eigen"].append(run_json([b("bench_eigen_kernel"), str(a.epochs)]))
        runs["filterpy"].append(run_json([a.python, os.path.join(here, "bench_filterpy.py"), b("bench_kernel"),
                                          str(a.filterpy_epochs)]))
        runs["nav"].append(run_json([b("bench_core"), str(a.epochs), store]))
        runs["nav_eigen"].append(run_json([b("bench_eigen"), str(a.epochs)]))
    med = lambda k, f="epochs_per_s": statistics.median(r[f] for r in runs[k])
    rss_1e5 = run_json([b("bench_kernel"), "100000", store])["peak_rss_kb"]
    rss_1e6 = statistics.median(r["peak_rss_kb"] for r in runs["aidnav"])
    n1, n2 = 20_000, 60_000
    ir = (callgrind_ir([b("bench_kernel"), str(n2), store]) - callgrind_ir([b("bench_kernel"), str(n1), store])) / (n2 - n1)
    os.remove(store)
    os.rmdir(work)
    res = {
        "problem": "7-state model, 0.1 s epochs, heading update every epoch, gated 2-row fix every 10th epoch, "
                   "forward + RTS with smoothed covariances; aidnav: file storage backend",
        "epochs": a.epochs, "runs": a.runs,
        "aidnav_epochs_per_s": round(med("aidnav"), 1),
        "eigen_epochs_per_s": round(med("eigen"), 1),
        "filterpy_epochs_per_s": round(med("filterpy"), 1),
        "filterpy_epochs": a.filterpy_epochs,
        "ratio_vs_eigen": round(med("aidnav") / med("eigen"), 3),
        "ratio_vs_filterpy": round(med("aidnav") / med("filterpy"), 1),
        # for scale, not a target: the same run on the memory backend with its
        # pages faulted in beforehand (the computation alone), and what the
        # file storage adds per 1e6 epochs
        "aidnav_memory_epochs_per_s": round(med("aidnav_mem"), 1),
        "memory_ratio_vs_filterpy": round(med("aidnav_mem") / med("filterpy"), 1),
        "memory_ratio_vs_eigen": round(med("aidnav_mem") / med("eigen"), 3),
        "file_storage_s_per_1e6_epochs": round(1e6 / med("aidnav") - 1e6 / med("aidnav_mem"), 4),
        "storage_bytes_per_epoch": runs["aidnav"][0]["storage_bytes_per_epoch"],
        "eigen_history_bytes_per_epoch": runs["eigen"][0]["history_bytes_per_epoch"],
        "peak_rss_kb_1e5": rss_1e5, "peak_rss_kb_1e6": rss_1e6,
        "eigen_peak_rss_kb_1e6": statistics.median(r["peak_rss_kb"] for r in runs["eigen"]),
        "rss_growth_1e5_to_1e6": round(rss_1e6 / rss_1e5 - 1.0, 3),
        "instructions_per_epoch": round(ir),
        "navigator_epochs_per_s": round(med("nav"), 1),
        "eigen_oracle_navigator_epochs_per_s": round(med("nav_eigen", "eigen_epochs_per_s"), 1),
    }
    res["navigator_ratio_vs_eigen_oracle"] = round(res["navigator_epochs_per_s"] / res["eigen_oracle_navigator_epochs_per_s"], 3)
    res["targets"] = {}
    for k, (op, v) in TARGETS.items():
        ok = res[k] >= v if op == ">=" else res[k] <= v
        res["targets"][k] = {"target": f"{op} {v}", "value": res[k], "met": ok}
    with open(a.out, "w") as f:
        json.dump(res, f, indent=2)
    print(f"\ncore benchmark ({a.epochs} epochs, median of {a.runs}; filterpy on {a.filterpy_epochs})")
    print(f"{'':34}{'epochs/s':>12}")
    for name, k in (("aidnav (lkf+nav7, file storage)", "aidnav_epochs_per_s"),
                    ("  same, memory storage (compute)", "aidnav_memory_epochs_per_s"), ("Eigen fixed-size, in RAM", "eigen_epochs_per_s"),
                    ("filterpy batch+rts, in RAM", "filterpy_epochs_per_s"), ("aidnav navigator (whole API)", "navigator_epochs_per_s"),
                    ("Eigen oracle navigator", "eigen_oracle_navigator_epochs_per_s")):
        print(f"{name:34}{res[k]:>12,.0f}")
    for k, t in res["targets"].items():
        print(f"{k:34}{t['value']:>12}  target {t['target']:>8}  {'met' if t['met'] else 'MISSED'}")
    print(f"peak RSS 1e5 / 1e6 epochs: {rss_1e5} / {rss_1e6} kB (Eigen 1e6: {res['eigen_peak_rss_kb_1e6']} kB)")
    print(f"for scale: memory storage {res['memory_ratio_vs_eigen']}x Eigen, {res['memory_ratio_vs_filterpy']}x filterpy; "
          f"the file storage adds {res['file_storage_s_per_1e6_epochs']} s per 1e6 epochs")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
