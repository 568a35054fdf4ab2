#!/usr/bin/env python3
"""Benchmark of the Dask engine (issue 16), measured, never asserted.

    bench_batch.py --seeds N [--duration S] --bin DIR --out build/bench/batch.json

The work item is aidnav-montecarlo's own (aidnav.report.montecarlo.one_run:
aidnav-sim on the `paper` scenario, aidnav-smooth, errors against the
truth), run on the same seeds
  1. directly: one after the other in this process, no Dask (the tools as a
     user would run them, plus the same reading of their logs);
  2. on a LocalCluster of 1 worker process, then of 2 (aidnav.batch.dask_run,
     as aidnav-montecarlo and aidnav-batch run them);
and the results of the three are compared (they must be identical).
Reported: wall times, speed-up of 2 workers over 1 and over the direct run,
the cluster's start-up and close, the overhead per task (1 worker against
direct, start-up excluded) in wall time and in CPU seconds (user + system
of the processes doing the work, less sensitive to a loaded machine) and
the round trip of an empty task.
"""
import argparse
import functools
import importlib
import json
import os
import platform
import sys
import tempfile
import time
import types

import numpy as np


def empty(x):
    return x


def own_cpu_s():
    """CPU seconds of this process and of its children that have ended (the
    tools a task ran), user + system."""
    import resource
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def cluster_cpu_s(client):
    """CPU seconds so far of every worker process (with its ended children)
    and of this process (the client, and the LocalCluster's scheduler and
    nannies, which run in it)."""
    return sum(client.run(own_cpu_s).values()) + own_cpu_s()


def same(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b, equal_nan=True)
    return a == b


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--seeds", type=int, default=100)
    p.add_argument("--duration", type=float, default=None, help="mission length (default: paper's 1600 s)")
    p.add_argument("--bin", required=True)
    p.add_argument("--out", required=True)
    a = p.parse_args()
    os.environ["AIDNAV_BIN"] = a.bin
    from aidnav.batch import dask_run
    from aidnav.report import montecarlo as mc

    seeds = list(range(1, a.seeds + 1))
    args = types.SimpleNamespace(scenario="paper", duration=a.duration, sim_arg=[], config=None, keep=False)
    cores = {"c": mc._prog("aidnav-smooth")}
    res = {"scenario": "paper", "seeds": len(seeds), "duration_s": a.duration or 1600.0,
           "cpus": os.cpu_count(), "load_avg_at_start": list(os.getloadavg()),
           "python": platform.python_version()}
    with tempfile.TemporaryDirectory(prefix="aidnav-bench-batch-") as work:
        fn = functools.partial(mc.one_run, args=args, cores=cores, work=work)
        t0, c0 = time.perf_counter(), own_cpu_s()
        direct = [fn(s) for s in seeds]
        res["direct_s"] = round(time.perf_counter() - t0, 2)
        res["direct_cpu_s"] = round(own_cpu_s() - c0, 2)
        print(f"bench-batch: {len(seeds)} seeds directly (no Dask): {res['direct_s']:.1f} s", file=sys.stderr)
        results = {}
        for n in (1, 2):
            t0 = time.perf_counter()
            with dask_run.open_client(workers=n, dashboard=None, prog="bench-batch", quiet=True) as client:
                t_up = time.perf_counter() - t0
                # the work item's modules imported on every worker once (numpy, scipy, the
                # package), timed apart: a cost per worker, not per task
                t1 = time.perf_counter()
                client.run(importlib.import_module, "aidnav.report.montecarlo")
                t_import = time.perf_counter() - t1
                t1 = time.perf_counter()
                dask_run.map_ordered(client, empty, list(range(200)), progress=False)
                t_empty = (time.perf_counter() - t1) / 200
                t1, c1 = time.perf_counter(), cluster_cpu_s(client)
                done = dask_run.map_ordered(client, fn, seeds, progress=False, key_prefix="seed")
                t_run = time.perf_counter() - t1
                cpu_run = cluster_cpu_s(client) - c1
                t_close0 = time.perf_counter()
            t_close = time.perf_counter() - t_close0
            bad = [d.error for d in done if not d.ok]
            if bad:
                raise SystemExit(f"bench-batch: a seed failed: {bad[0]}")
            results[n] = [d.value for d in done]
            res[f"workers_{n}"] = {"run_s": round(t_run, 2), "cpu_s": round(cpu_run, 2),
                                   "cpu_overhead_per_task_s": round((cpu_run - res["direct_cpu_s"]) / len(seeds), 4),
                                   "startup_s": round(t_up, 2), "worker_imports_s": round(t_import, 2),
                                   "close_s": round(t_close, 2), "empty_task_ms": round(1e3 * t_empty, 2)}
            print(f"bench-batch: {n} worker(s): {t_run:.1f} s (+ {t_up:.1f} s start-up, {t_close:.1f} s close; "
                  f"empty task {1e3 * t_empty:.1f} ms)", file=sys.stderr)
    r1, r2 = res["workers_1"]["run_s"], res["workers_2"]["run_s"]
    res["speedup_2_over_1"] = round(r1 / r2, 3)
    res["speedup_2_over_direct"] = round(res["direct_s"] / r2, 3)
    res["overhead_per_task_s"] = round((r1 - res["direct_s"]) / len(seeds), 4)
    res["overhead_per_task_fraction"] = round((r1 - res["direct_s"]) / res["direct_s"], 4)
    res["identical_results"] = bool(same(direct, results[1]) and same(direct, results[2]))
    res["cpu_overhead_per_task_s"] = res["workers_1"]["cpu_overhead_per_task_s"]
    res["load_avg_at_end"] = list(os.getloadavg())
    res["note"] = ("wall times depend on what else runs on the machine (load_avg_*); the CPU seconds "
                   "(user + system of the processes doing the work) much less")
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(res, f, indent=1)
        f.write("\n")
    print(f"bench-batch: {len(seeds)} seeds of paper ({res['duration_s']:.0f} s): direct {res['direct_s']:.1f} s, "
          f"1 worker {r1:.1f} s, 2 workers {r2:.1f} s: speed-up {res['speedup_2_over_1']:.2f}x over 1 worker, "
          f"{res['speedup_2_over_direct']:.2f}x over direct; overhead per task {res['overhead_per_task_s']:+.3f} s "
          f"({100 * res['overhead_per_task_fraction']:+.1f} %), CPU {res['direct_cpu_s']:.1f} s direct, "
          f"{res['workers_1']['cpu_s']:.1f} s on 1 worker ({res['cpu_overhead_per_task_s']:+.3f} s a task); "
          f"results identical: {res['identical_results']}; "
          f"load average {res['load_avg_at_start'][0]:.1f} -> {res['load_avg_at_end'][0]:.1f} -> {a.out}")


if __name__ == "__main__":
    main()
