"""bench-binding: 1e6 epochs of the core benchmark's problem
(tests/bench/bench_core.c: 0.1 s epochs, an attitude, a DVL and a compass
sample per epoch, a fix every 10th; forward pass, RTS pass, the solutions
delivered) through aidnav.run_batch, against bench_core's own rate on the
same machine, interleaved, best of N each (and the median of the N
run-by-run ratios; the load average is recorded: on a shared machine the
figures move with it).

The binding's run is the whole of run_batch(smooth=True, filtered=False,
store=FILE): the same file store as bench_core, the smoothed solutions
handed to numpy as bench_core hands them to its callback, and a little more
work (a filtered snapshot per epoch, the log-likelihood).  Also with both
epoch arrays (filtered=True).  Also measured: the memory store, and the forward pass
alone (run_batch(epochs=False), the likelihood-only path the mission mode of
aidnav-identify uses) against bench_core's forward_s.  The samples are made
before the clock starts (numpy, like the values bench_core draws inline).

    bench_binding.py --bench-core BIN --work DIR --out build/bench/binding.json
"""
import argparse
import json
import math
import os
import pathlib
import platform
import subprocess
import time

# numpy's BLAS threads are not needed here; idle they spin and take the CPU
# the measured single-threaded runs want (2 cores shared by several jobs)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import aidnav  # noqa: E402


def mission(n, seed=1):
    """bench_core's problem in arrays (its constants; numpy's noise)."""
    rng = np.random.default_rng(seed)
    lat0, lon0, RM, RN, v, psi = 1.1, 0.18, 6.36e6, 6.39e6, 2.0, 0.7854
    k = np.arange(n)
    ut = 1780300800000000 + k.astype(np.int64) * 100000
    tt = k * 0.1
    att = np.zeros(n, aidnav.ATTITUDE_DTYPE)
    att["utime"], att["roll"], att["pitch"] = ut, 0.001 * rng.standard_normal(n), \
        0.001 * rng.standard_normal(n)
    att["rate"][:, 2] = 7e-5
    dvl = np.zeros(n, aidnav.DVL_DTYPE)
    dvl["utime"] = ut
    dvl["velocity"] = np.stack([v + 0.015 * rng.standard_normal(n), 0.015 * rng.standard_normal(n),
                                0.015 * rng.standard_normal(n)], 1)
    dvl["bottom_lock"] = 1
    hd = np.zeros(n, aidnav.HEADING_DTYPE)
    hd["utime"], hd["heading"] = ut, psi + 0.0175 * rng.standard_normal(n)
    f = k[::10]
    fix = np.zeros(len(f), aidnav.FIX_DTYPE)
    fix["utime"] = ut[f]
    fix["latitude"] = lat0 + (v * tt[f] * math.cos(psi) + 1.5 * rng.standard_normal(len(f))) / RM
    fix["longitude"] = lon0 + (v * tt[f] * math.sin(psi) + 1.5 * rng.standard_normal(len(f))) / (
        RN * math.cos(lat0))
    fix["depth"], fix["slant_range"] = 100.0, 150.0
    return aidnav.Samples(attitude=att, dvl=dvl, heading=hd, fix=fix)


def core_run(exe, n, store):
    """bench_core's JSON line, plus its whole process's CPU time (user + sys:
    its sample generation included, as in its own forward_s)."""
    p = subprocess.Popen([exe, str(n), str(store)], stdout=subprocess.PIPE, text=True)
    out = p.stdout.read()
    _, status, ru = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        raise RuntimeError(f"{exe} exited {p.returncode}")
    os.unlink(store)
    r = json.loads(out)
    r["cpu_s"] = ru.ru_utime + ru.ru_stime
    return r


def timed(fn):
    """(wall s, CPU s of this process, result)."""
    t, c = time.perf_counter(), time.process_time()
    r = fn()
    return time.perf_counter() - t, time.process_time() - c, r


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bench-core", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--epochs", type=int, default=1_000_000)
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args()
    work = pathlib.Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    n = a.epochs
    s = mission(n)
    store = work / "binding.store"
    core, file_, mem, fwd, file_cpu, both = [], [], [], [], [], []
    res = None
    for _ in range(a.runs):
        core.append(core_run(a.bench_core, n, work / "core.store"))
        dt, cpu, res = timed(lambda: aidnav.run_batch(None, s, smooth=True, filtered=False,
                                                      store=store))
        assert len(res.smoothed) == n and res.segments == 1, res
        file_.append(dt)
        file_cpu.append(cpu)
        del res
        os.unlink(store)
        dt, _, res = timed(lambda: aidnav.run_batch(None, s, smooth=True, store=store))
        both.append(dt)
        del res
        os.unlink(store)
        dt, _, res = timed(lambda: aidnav.run_batch(None, s, smooth=True))
        mem.append(dt)
        del res
        dt, _, res = timed(lambda: aidnav.run_batch(None, s, epochs=False))
        fwd.append(dt)
    pair = sorted((c["forward_s"] + c["smooth_s"]) / t for c, t in zip(core, file_))
    core_rate = max(c["epochs_per_s"] for c in core)
    core_fwd_rate = max(c["epochs"] / c["forward_s"] for c in core)
    rate = n / min(file_)
    out = {
        "ratio": rate / core_rate,
        "ratio_cpu": min(c["cpu_s"] for c in core) / min(file_cpu),
        "binding_epochs_per_s": rate,
        "core_epochs_per_s": core_rate,
        "what": "run_batch(smooth=True, filtered=False, file store: the smoothed solutions, as "
                "bench_core delivers them) vs bench_core (forward + RTS + delivery, file store), "
                "best of each, wall clock (bench_core's own rate); ratio_cpu: "
                "the same by CPU time (bench_core's whole process, its sample generation "
                "included; run_batch's), which a loaded machine disturbs less",
        "filtered_and_smoothed": {"ratio": (n / min(both)) / core_rate,
                                  "binding_epochs_per_s": n / min(both),
                                  "what": "run_batch(smooth=True, file store): both epoch arrays"},
        "memory_store": {"ratio": (n / min(mem)) / core_rate, "binding_epochs_per_s": n / min(mem),
                         "what": "run_batch(smooth=True), lib's memory store, both arrays"},
        "forward_only": {"ratio": (n / min(fwd)) / core_fwd_rate,
                         "binding_epochs_per_s": n / min(fwd),
                         "core_epochs_per_s": core_fwd_rate,
                         "what": "run_batch(epochs=False): forward pass + log-likelihood, sink "
                                 "store, vs bench_core's forward_s"},
        "ratio_median_of_pairs": pair[len(pair) // 2],
        "epochs": n,
        "loadavg_1min_at_end": os.getloadavg()[0],
        "cpus": os.cpu_count(),
        "runs": a.runs,
        "times_s": {"binding_file": file_, "binding_file_cpu": file_cpu, "binding_both": both,
                    "core_cpu": [c["cpu_s"] for c in core],
                    "binding_memory": mem, "binding_forward": fwd,
                    "core": [c["forward_s"] + c["smooth_s"] for c in core],
                    "core_forward": [c["forward_s"] for c in core]},
        "loglik": res.loglik.total, "fixes_used": res.counters["fixes_used"],
        "core_fixes_used": core[0]["fixes_used"],
        "host": platform.node(), "python": platform.python_version(),
    }
    pathlib.Path(a.out).write_text(json.dumps(out, indent=2) + "\n")
    print(f"bench-binding: {n} epochs: run_batch {rate:,.0f} epochs/s, bench_core "
          f"{core_rate:,.0f} epochs/s: ratio {out['ratio']:.3f} (by CPU time "
          f"{out['ratio_cpu']:.3f}; filtered + smoothed {out['filtered_and_smoothed']['ratio']:.3f}; memory store "
          f"{out['memory_store']['ratio']:.3f}; forward only {out['forward_only']['ratio']:.3f})"
          f" -> {a.out}")


if __name__ == "__main__":
    main()
