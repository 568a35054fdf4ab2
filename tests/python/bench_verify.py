"""Benchmark of aidnav-verify's coverage/overlap (make bench-verify).

Simulates a 1-hour, a 4-hour and a 24-hour survey (aidnav-sim --scenario survey, 5
objects; not committed, regenerated when missing), smooths them
(aidnav-smooth), then runs aidnav-verify on each three times and records the
coverage stage's own wall and CPU time (coverage.json "seconds" and
"cpu_seconds": segments, passes, footprints, the grid broad phase, libccd's
narrow phase, overlap_pairs.csv, the raster and the GeoJSON files) and the
whole run's wall time (which includes reading the logs), medians.  CPU time
is recorded beside wall time because the build machines are shared (the
load average is in the JSON).
Linear in mission length: the per-segment time of the 24-hour run against
the 1-hour one.  The issue's target: 86 400 one-second segments in under
10 s.  Writes build/bench/verify.json and prints a table."""
import argparse
import os
import json
import pathlib
import statistics
import subprocess
import sys
import time


def prepare(bins, work, seconds):
    d = work / f"survey-{seconds}s"
    d.mkdir(parents=True, exist_ok=True)
    m, nav, picks = d / "m.lcmlog", d / "nav.lcmlog", d / "picks.csv"
    if not nav.exists():
        subprocess.run([str(bins / "aidnav-sim"), "--scenario", "survey", "--duration", str(seconds), "--seed", "1",
                        "--objects", "5", "--picks", str(picks), "-o", str(m), "--quiet"], check=True)
        subprocess.run([str(bins / "aidnav-smooth"), str(m), "-o", str(nav), "--quiet"], check=True)
    return d, m, nav, picks


def run_verify(bins, d, m, nav, picks):
    out = d / "out"
    out.mkdir(exist_ok=True)
    t = time.perf_counter()
    p = subprocess.run([str(bins / "aidnav-verify"), str(nav), str(m), "--picks", str(picks), "--out", str(out),
                        "--quiet"], capture_output=True, text=True)
    wall = time.perf_counter() - t
    if p.returncode not in (0, 3):
        sys.exit(f"bench-verify: aidnav-verify failed: {p.stderr}")
    c = json.loads((out / "coverage.json").read_text())
    return wall, c


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    bins, work = pathlib.Path(a.bin), pathlib.Path(a.work)
    rows = {}
    for seconds in (3600, 14400, 86400):
        d, m, nav, picks = prepare(bins, work, seconds)
        walls, covs, cpus, c = [], [], [], None
        for _ in range(a.repeat):
            w, c = run_verify(bins, d, m, nav, picks)
            walls.append(w)
            covs.append(c["seconds"])
            cpus.append(c["cpu_seconds"]["total"])
        rows[seconds] = dict(mission_s=seconds, segments=c["segments"], footprints=c["footprints"],
                             passes=len(c["passes"]), pass_pairs=len(c["pass_pairs"]),
                             overlapping_segment_pairs=c["overlapping_segment_pairs"],
                             broad_phase_candidates=c["broad_phase_candidates"],
                             narrow_phase_tests=c["narrow_phase_tests"],
                             coverage_s=statistics.median(covs), coverage_runs_s=covs,
                             coverage_cpu_s=statistics.median(cpus), coverage_cpu_runs_s=cpus,
                             coverage_cpu_stages_s=c["cpu_seconds"],
                             coverage_cpu_us_per_segment=1e6 * statistics.median(cpus) / c["segments"],
                             pairs_per_segment=c["overlapping_segment_pairs"] / c["segments"],
                             coverage_cpu_us_per_item=(1e6 * statistics.median(cpus)
                                                       / (c["segments"] + c["overlapping_segment_pairs"])),
                             verify_wall_s=statistics.median(walls),
                             coverage_us_per_segment=1e6 * statistics.median(covs) / c["segments"])
    h1, h4, h24 = rows[3600], rows[14400], rows[86400]
    res = dict(tool="aidnav-verify", what="coverage/overlap of a survey, one-second segments",
               runs=[h1, h4, h24],
               note=("the work grows with segments and with overlapping pairs; a 1-hour survey has few "
                     "neighbouring lines yet (pairs_per_segment), so the per-item time (segment or pair) "
                     "is the linearity measure beside the per-segment one"),
               cpu_per_item_ratio_24h_over_1h=h24["coverage_cpu_us_per_item"] / h1["coverage_cpu_us_per_item"],
               cpu_per_segment_ratio_24h_over_4h=(h24["coverage_cpu_us_per_segment"]
                                                  / h4["coverage_cpu_us_per_segment"]),
               per_segment_ratio_24h_over_1h=h24["coverage_us_per_segment"] / h1["coverage_us_per_segment"],
               cpu_per_segment_ratio_24h_over_1h=(h24["coverage_cpu_us_per_segment"]
                                                  / h1["coverage_cpu_us_per_segment"]),
               load_average=os.getloadavg(), cpus=os.cpu_count(),
               target_s=10.0, under_target_wall=h24["coverage_s"] < 10.0,
               under_target_cpu=h24["coverage_cpu_s"] < 10.0)
    pathlib.Path(a.out).write_text(json.dumps(res, indent=1) + "\n")
    print(f"{'mission':>8} {'segments':>9} {'pairs':>9} {'narrow':>9} {'cov wall s':>11} {'cov cpu s':>10} "
          f"{'cpu us/seg':>11} {'run wall s':>11}")
    for r in (h1, h4, h24):
        print(f"{r['mission_s']:>8} {r['segments']:>9} {r['overlapping_segment_pairs']:>9} "
              f"{r['narrow_phase_tests']:>9} {r['coverage_s']:>11.2f} {r['coverage_cpu_s']:>10.2f} "
              f"{r['coverage_cpu_us_per_segment']:>11.1f} {r['verify_wall_s']:>11.2f}")
    print(f"pairs per segment {h1['pairs_per_segment']:.1f} / {h4['pairs_per_segment']:.1f} / "
          f"{h24['pairs_per_segment']:.1f}; CPU per segment-or-pair 24 h / 1 h: "
          f"{res['cpu_per_item_ratio_24h_over_1h']:.2f}; per segment 24 h / 4 h: "
          f"{res['cpu_per_segment_ratio_24h_over_4h']:.2f}")
    print(f"per-segment CPU time 24 h / 1 h: {res['cpu_per_segment_ratio_24h_over_1h']:.2f} (wall "
          f"{res['per_segment_ratio_24h_over_1h']:.2f}); 24 h under 10 s: CPU {res['under_target_cpu']}, wall "
          f"{res['under_target_wall']} (load average {res['load_average'][0]:.1f} on {res['cpus']} CPUs)  ({a.out})")


if __name__ == "__main__":
    main()
