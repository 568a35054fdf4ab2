"""aidnav-verify-montecarlo: Table 3's statistics over many simulated surveys.

    aidnav-verify-montecarlo --runs N [--seed0 S] [--duration S] [--objects K]
                             [--jobs J | --workers N | --scheduler ADDR]
                             [--independent] [--out DIR] [--keep]

For each seed S .. S+N-1: aidnav-sim --scenario survey --objects K (picks and
the objects' truth) -> aidnav-smooth (with --picks and --cross-cov: the RTS
cross-covariance of the smoothed errors at the picks) -> aidnav-verify
--cross-cov (Table 3 without coverage), each seed a Dask task (aidnav.batch's
engine, as aidnav-montecarlo: a LocalCluster, or --scheduler's).  Pooled over the runs, per solution
(raw, filtered, smoothed):

  within 1 sigma     axis offsets inside their theoretical 1 sigma, of all
                     (68.27 % expected; issue 12: smoothed within 0.05)
  RMS ratio          sqrt(sum d^2 / sum sigma^2) over every axis offset
  average offset     north/east averaged, and raw / smoothed per run
  truth              RMS of the observations against the true objects over
                     what their covariances predict

The pooled count is not binomial (the offsets of one survey share the slowly
varying fix and compass errors), so the table states the issue's band, not a
binomial one.  --independent: aidnav-verify without the smoothed cross terms
(the paper's assumption; raw keeps its [raw] Markov terms unless a --config
with [raw] cross_cov = 0 is given).

Outputs in DIR (default aidnav-verify-montecarlo here): verify-montecarlo.json
(pooled figures, the claims with pass/fail, every run's), verify-montecarlo.md
(the table, also printed).  Exit status: 0 done (whatever the figures), 2 bad
usage, 1 a run failed (one line: seed, program, its error).
"""
from __future__ import annotations

import argparse
import functools
import json
import math
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

from aidnav import cli
from aidnav.batch import dask_run

PROG = "aidnav-verify-montecarlo"
SOLS = ("raw", "filtered", "smoothed")
P_AXIS = 0.682689492137086
BAND = 0.05                     # issue 12: smoothed within-1-sigma fraction within 0.05 of 0.68


def _tool(name):
    return cli.tool_path(name)


def _run(seed, argv, cwd):
    try:
        p = subprocess.run(argv, cwd=cwd, capture_output=True, text=True)
    except OSError as e:
        raise cli.CliError(f"seed {seed}: {argv[0]}: {e.strerror}") from None
    if p.returncode not in (0, 3):
        last = (p.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise cli.CliError(f"seed {seed}: {pathlib.Path(argv[0]).name} exited {p.returncode}: {last}")
    return p


def one_run(seed, args, workdir):
    """Simulate, smooth and verify one seed in workdir; table3.json's figures."""
    d = pathlib.Path(workdir) / f"seed{seed:04d}"
    d.mkdir(parents=True, exist_ok=True)
    _run(seed, [_tool("aidnav-sim"), "--scenario", "survey", "--duration", f"{args.duration:g}",
                "--objects", str(args.objects), "--seed", str(seed), "--quiet", "-o", "m.lcmlog",
                "--picks", "picks.csv", "--objects-truth", "truth.csv", *args.sim_arg], d)
    smooth = [_tool("aidnav-smooth"), "m.lcmlog", "-o", "nav.lcmlog", "--quiet"]
    verify = [_tool("aidnav-verify"), "nav.lcmlog", "m.lcmlog", "--picks", "picks.csv",
              "--objects-truth", "truth.csv", "--out", "out", "--no-coverage", "--quiet",
              "--min-separation", f"{args.min_separation:g}"]
    if not args.independent:
        smooth += ["--picks", "picks.csv", "--cross-cov", "xcov.csv",
                   "--cross-cov-min-separation", f"{args.min_separation:g}"]
        verify += ["--cross-cov", "xcov.csv"]
    if args.config:
        verify += ["--config", os.path.abspath(args.config)]
    _run(seed, smooth, d)
    (d / "out").mkdir(exist_ok=True)
    _run(seed, verify, d)
    j = json.loads((d / "out" / "table3.json").read_text())
    run = {"seed": seed, "improvement": j.get(f"improvement_raw_over_{j['best_solution']}")}
    for s in SOLS:
        S = j["summary"][s]
        d2 = sig2 = 0.0
        for o in j["objects"]:
            pr = o["pair"] and o["pair"].get(s)
            if not pr:
                continue
            d2 += pr["offset_north_m"] ** 2 + pr["offset_east_m"] ** 2
            sig2 += pr["sigma_north_m"] ** 2 + pr["sigma_east_m"] ** 2
        run[s] = {"pairs": S["pairs"], "within_1sigma": S["within_1sigma"], "axis_offsets": S["axis_offsets"],
                  "sum_d2": d2, "sum_sigma2": sig2,
                  "average_offset_m": (S["average_offset_north_m"] + S["average_offset_east_m"]) / 2,
                  "cross_cov_pairs": S.get("cross_cov_pairs", 0),
                  "cross_cov_missing": S.get("cross_cov_missing", 0)}
        t = S.get("truth")
        if t:
            run[s]["truth_rms_m"] = math.hypot(t["rms_north_m"], t["rms_east_m"])
            run[s]["truth_predicted_m"] = math.hypot(t["predicted_north_m"], t["predicted_east_m"])
    if not args.keep:
        shutil.rmtree(d, ignore_errors=True)
    return run


def pool(runs):
    out = {}
    for s in SOLS:
        rs = [r[s] for r in runs if r[s]["axis_offsets"]]
        w = sum(r["within_1sigma"] for r in rs)
        n = sum(r["axis_offsets"] for r in rs)
        d2 = sum(r["sum_d2"] for r in rs)
        s2 = sum(r["sum_sigma2"] for r in rs)
        tr = [r for r in rs if "truth_rms_m" in r]
        out[s] = {"runs": len(rs), "within_1sigma": w, "axis_offsets": n,
                  "within_fraction": w / n if n else None,
                  "rms_ratio": math.sqrt(d2 / s2) if s2 > 0 else None,
                  "cross_cov_pairs": sum(r["cross_cov_pairs"] for r in rs),
                  "cross_cov_missing": sum(r["cross_cov_missing"] for r in rs),
                  "truth_ratio_mean": (sum(r["truth_rms_m"] / r["truth_predicted_m"] for r in tr) / len(tr)
                                       if tr else None)}
    imp = [r["improvement"] for r in runs if r["improvement"]]
    out["improvement_mean"] = sum(imp) / len(imp) if imp else None
    out["improvement_min"] = min(imp) if imp else None
    f = out["smoothed"]["within_fraction"]
    out["claims"] = [{
        "claim": f"smoothed per-axis within-1-sigma fraction within {BAND} of {P_AXIS:.4f}",
        "value": f, "ok": f is not None and abs(f - P_AXIS) <= BAND}]
    return out


def table(P, runs, args):
    lines = [f"# aidnav-verify over {len(runs)} surveys (seeds {runs[0]['seed']}..{runs[-1]['seed']}, "
             f"{args.duration:g} s, {args.objects} objects; smoothed cross-covariance: "
             f"{'no (independent)' if args.independent else 'aidnav-smooth --cross-cov'})", "",
             "| solution | within 1 sigma | fraction | RMS offset / RMS sigma | truth RMS / predicted (mean) "
             "| pairs with cross terms |", "|---|---:|---:|---:|---:|---:|"]
    for s in SOLS:
        q = P[s]
        if not q["axis_offsets"]:
            continue
        tr = f"{q['truth_ratio_mean']:.3f}" if q["truth_ratio_mean"] is not None else "-"
        lines.append(f"| {s} | {q['within_1sigma']} of {q['axis_offsets']} | {q['within_fraction']:.3f} | "
                     f"{q['rms_ratio']:.3f} | {tr} | {q['cross_cov_pairs']} |")
    lines += ["", f"average offset raw / smoothed: mean {P['improvement_mean']:.2f}, "
              f"smallest {P['improvement_min']:.2f}", ""]
    for c in P["claims"]:
        lines.append(f"- {c['claim']}: {c['value']:.3f}: {'yes' if c['ok'] else 'NO'}")
    lines += ["", "| seed | raw within | smoothed within | raw RMS ratio | smoothed RMS ratio | raw/smoothed |",
              "|---:|---:|---:|---:|---:|---:|"]
    for r in runs:
        def ratio(x):
            return math.sqrt(x["sum_d2"] / x["sum_sigma2"]) if x["sum_sigma2"] > 0 else float("nan")
        lines.append(f"| {r['seed']} | {r['raw']['within_1sigma']}/{r['raw']['axis_offsets']} | "
                     f"{r['smoothed']['within_1sigma']}/{r['smoothed']['axis_offsets']} | {ratio(r['raw']):.3f} | "
                     f"{ratio(r['smoothed']):.3f} | {r['improvement']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = argparse.ArgumentParser(prog=PROG, description="Table 3 (aidnav-verify) pooled over simulated surveys.",
                                epilog=__doc__.split("\n\n", 1)[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=cli.positive_int, required=True, metavar="N", help="number of seeds")
    p.add_argument("--seed0", type=int, default=1, metavar="S", help="first seed (default 1)")
    p.add_argument("--duration", type=float, default=14400.0, metavar="S", help="survey length (default 14400 s)")
    p.add_argument("--objects", type=cli.positive_int, default=30, metavar="K", help="objects (default 30)")
    p.add_argument("--min-separation", type=float, default=1800.0, metavar="S",
                   help="paired observations at least S apart (default 1800)")
    p.add_argument("--config", metavar="F", help="aidnav-verify INI configuration")
    p.add_argument("--sim-arg", action="append", default=[], metavar="ARG",
                   help="extra aidnav-sim argument (repeatable; --sim-arg=--flag)")
    p.add_argument("--independent", action="store_true",
                   help="no smoothed cross-covariance (aidnav-smooth without --cross-cov)")
    p.add_argument("--jobs", type=cli.positive_int, dest="workers", metavar="J",
                   help="the same as --workers (runs in parallel on a LocalCluster)")
    p.add_argument("--out", default="aidnav-verify-montecarlo", metavar="DIR", help="output directory")
    p.add_argument("--keep", action="store_true", help="keep every run's files in DIR/runs")
    p.add_argument("--quiet", action="store_true", help="no table on stdout, no progress on stderr")
    dask_run.add_arguments(p)
    try:
        args = p.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    if not (args.duration > 0 and math.isfinite(args.duration)) or not args.min_separation >= 0:
        p.print_usage(sys.stderr)
        print(f"{PROG}: --duration must be > 0 and --min-separation >= 0", file=sys.stderr)
        return cli.EXIT_USAGE
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    work = out / "runs" if args.keep else pathlib.Path(tempfile.mkdtemp(prefix="verify-mc-", dir=out))
    seeds = list(range(args.seed0, args.seed0 + args.runs))
    try:
        with dask_run.open_client(args, prog=PROG, quiet=args.quiet) as client:
            done = dask_run.map_ordered(client, functools.partial(one_run, args=args, workdir=str(work)), seeds,
                                        prog=PROG, names=[f"seed{s}" for s in seeds], progress=not args.quiet,
                                        key_prefix="verify-montecarlo", on_failure=lambda d: None)
        failed = [d for d in done if not d.ok]
        if failed:
            raise cli.CliError(failed[0].error)
        runs = [d.value for d in done]
    except dask_run.ClusterError as e:
        raise cli.CliError(str(e)) from None
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    P = pool(runs)
    md = table(P, runs, args)
    for name, text in (("verify-montecarlo.json", json.dumps({
            "tool": PROG, "runs": args.runs, "seed0": args.seed0, "duration_s": args.duration,
            "objects": args.objects, "min_separation_s": args.min_separation,
            "smoothed_cross_covariance": not args.independent, "pooled": P, "per_run": runs}, indent=1) + "\n"),
            ("verify-montecarlo.md", md)):
        o = cli.AtomicOutput(out / name)
        with open(o.tmp, "w") as f:
            f.write(text)
        o.commit()
    if not args.quiet:
        sys.stdout.write(md)
    return 0


def run():
    sys.exit(cli.run_cli(PROG, main))


if __name__ == "__main__":
    run()
