#!/usr/bin/env python3
"""aidnav-montecarlo: filter and smoother consistency over many simulated seeds.

    aidnav-montecarlo --scenario NAME --runs N [--seed0 S] [--duration S] [--out DIR]

For each seed: aidnav-sim (scenario NAME) -> the smoother -> errors of
NAV_FILTERED and NAV_SMOOTHED against NAV_TRUTH (truth interpolated to the
solution epochs and compared in the solution's own frame, aidnav_navlog).
Per axis (north, east, heading) and solution it reports:

  RMS error        over every epoch of every run
  RMS sigma        sqrt(mean sigma^2), what the filter claims the RMS is
  within 1 sigma   fraction of epochs with |error| <= sigma (68.3 % expected)
  mean NEES        z^2 = (error/sigma)^2 averaged over runs at each epoch and
                   then over the epochs; for a consistent filter the run
                   average of one epoch is chi^2(N)/N distributed, so its
                   two-sided 95 % band is [chi2(0.025, N)/N, chi2(0.975, N)/N]
                   (Bar-Shalom, Li & Kirubarajan 2001, §5.4); also the
                   fraction of epochs whose run average lies in that band.

The paper's simulated claims (Gade & Jalving, Section V; issue 12) follow,
pooled over the runs, each with "yes"/"NO": filtered north/east 1-sigma below
2 m from 120 s after the first epoch; smoothed sigma never above the filtered
one; smoothed heading sigma (worst run) and RMS more than 10x below the
compass's; RMS error / RMS sigma per solution and axis within 1 +- 2.64
standard errors (jackknife over the runs; the six at 95 % family-wise).
The JSON has them ("paper_claims") and each run's figures
("paper_claims_runs").

NEES is per axis (1 degree of freedom): nav_t carries the three sigmas but
not the covariances between them, so a joint 3-dof NEES cannot be formed
from the published solution.

Cores: "c" is aidnav-smooth (lib/, the allocation-free C core); "oracle" is
aidnav-smooth-oracle, the same log reader, merge and configuration code
driving the independent C++/Eigen filter and RTS smoother of tests/oracle/
(--oracle-smooth PROGRAM, same command line).  --core both runs every seed
through both on the same simulated log, reports both in the table, the JSON
and the plot, and their agreement: per solution the largest difference
between the cores over every epoch of every run (north/east in m, heading in
rad, sigmas relative; the epochs must be the same).  --core auto (default)
is both when the oracle program exists and the C core alone otherwise, and
then says so in the table and the JSON; --core oracle / both without the
program is a usage error.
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
import time

import numpy as np
from scipy import stats

from aidnav.batch import dask_run
from aidnav.cli import positive_int, tool_path
from aidnav.report import navlog as nl


def _prog(name):
    return pathlib.Path(tool_path(name))


AXES = ("north", "east", "heading")
SOLUTIONS = ("filtered", "smoothed")
ORACLE_DEFAULT = _prog("aidnav-smooth-oracle")

EPILOG = f"""\
outputs in DIR (default aidnav-montecarlo/NAME in the current directory): montecarlo.json,
montecarlo.md (the table, also printed), montecarlo.png (RMS error and RMS
sigma against time; run-averaged z^2 against time with its 95 % band; with
both cores also their largest difference over the runs against time).

The second core: {ORACLE_DEFAULT.name} (tests/oracle/, C++/Eigen; make
build/bin/aidnav-smooth-oracle).  --core auto runs it when it exists.

exit status: 0 success (whatever the consistency figures are), 2 bad usage,
1 a run failed (one line: seed, program, its error).
"""


class Usage(Exception):
    pass


class Parser(argparse.ArgumentParser):
    def error(self, message):
        raise Usage(message)


def positive_float(s):
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {s!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be > 0: {s}")
    return v


def build_parser():
    p = Parser(prog="aidnav-montecarlo", formatter_class=argparse.RawDescriptionHelpFormatter,
               description="Monte Carlo consistency of the aided-navigation filter and smoother: N seeds "
               "through aidnav-sim and the smoother; per-axis RMS against sigma, fraction "
               "within 1 sigma, mean NEES with its chi-square 95 % band.", epilog=EPILOG)
    p.add_argument("--scenario", required=True, metavar="NAME", help="aidnav-sim scenario (paper, survey, dropout)")
    p.add_argument("--runs", required=True, type=positive_int, metavar="N", help="number of seeds")
    p.add_argument("--seed0", type=int, default=1, metavar="S", help="first seed (default 1): seeds S .. S+N-1")
    p.add_argument("--duration", type=positive_float, metavar="S", help="mission length (default: the scenario's)")
    p.add_argument("--sim-arg", action="append", default=[], metavar="ARG",
                   help="extra argument for aidnav-sim (repeatable, e.g. --sim-arg=--set=fix_colored_m=1.0)")
    p.add_argument("--config", metavar="F", help="INI configuration for the smoother")
    p.add_argument("--core", choices=("auto", "c", "oracle", "both"), default="auto",
                   help="which smoother core(s) to run: c (aidnav-smooth), oracle (aidnav-smooth-oracle), "
                   "both; default auto: both if the oracle program exists, else c (and the table says so)")
    p.add_argument("--oracle-smooth", default=str(ORACLE_DEFAULT), metavar="PROGRAM",
                   help=f"smoother program on the oracle core (default {ORACLE_DEFAULT})")
    p.add_argument("--jobs", type=positive_int, dest="workers", metavar="J",
                   help="the same as --workers (runs in parallel on a LocalCluster)")
    p.add_argument("--out", metavar="DIR", help="output directory (default aidnav-montecarlo/NAME here)")
    p.add_argument("--keep", action="store_true", help="keep the simulated and smoothed logs in DIR/runs")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    # the seeds are Dask tasks: a LocalCluster of one worker per core, or --scheduler's cluster
    dask_run.add_arguments(p, workers_help="LocalCluster: N worker processes (default: one per core); "
                           "--scheduler: wait until the cluster has N workers")
    return p


class RunError(Exception):
    pass


def _run(cmd, seed, ok=(0,)):
    """Run one program; ok: the exit statuses that mean its outputs were
    written (aidnav-smooth: 3, written with faults in the input, which a
    simulated seed can have: a gate recovery)."""
    try:
        p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    except OSError as e:
        raise RunError(f"seed {seed}: {cmd[0]}: cannot run: {e.strerror}") from None
    if p.returncode not in ok:
        err = (p.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise RunError(f"seed {seed}: {pathlib.Path(cmd[0]).name} exited {p.returncode}: {err}")


def one_run(seed, args, cores, work):
    """Simulate one seed, smooth it with each core; per core and solution the
    error and sigma arrays on the solution epochs."""
    import aidnav
    mission = os.path.join(work, f"mission-{seed}.lcmlog")
    cmd = [_prog("aidnav-sim"), "--scenario", args.scenario, "--seed", seed, "-o", mission, "--quiet"]
    if args.duration:
        cmd += ["--duration", args.duration]
    _run(cmd + list(args.sim_arg), seed)
    log = nl.read_logs([mission], ["NAV_TRUTH", "HEADING"])
    truth = nl.decode(log, "NAV_TRUTH", aidnav.nav_t)
    if len(truth) == 0:
        raise RunError(f"seed {seed}: {mission}: no NAV_TRUTH")
    model = getattr(args, "model", None)
    if model is None:              # a caller of one_run other than main() (aidnav-batch's tests, bench_batch)
        from aidnav.report.cli import read_config
        model = read_config(args.config)
    compass = compass_errors(nl.decode(log, "HEADING", aidnav.heading_t), truth, model)
    out = {}
    for core, prog in cores.items():
        nav = os.path.join(work, f"nav-{seed}-{core}.lcmlog")
        cmd = [prog, mission, "-o", nav, "--quiet"] + (["--config", args.config] if args.config else [])
        _run(cmd, seed, ok=(0, 3))
        nlog = nl.read_logs([nav], ["NAV_FILTERED", "NAV_SMOOTHED"])
        if nlog.bad or nlog.refused:
            raise RunError(f"seed {seed}: {nav}: damaged output ({(nlog.bad + nlog.refused)[0]})")
        res = {}
        for sol, ch in (("filtered", "NAV_FILTERED"), ("smoothed", "NAV_SMOOTHED")):
            nv = nl.nav_from(nl.decode(nlog, ch, aidnav.nav_t), ch)
            if nv is None:
                raise RunError(f"seed {seed}: {nav}: no {ch}")
            e = nl.errors(nv, truth)
            res[sol] = {"utime": e.utime, "north": e.north, "east": e.east, "heading": e.heading,
                        "sigma_north": e.sigma_north, "sigma_east": e.sigma_east,
                        "sigma_heading": e.sigma_heading}
        res["claims"] = run_claims(res, compass)
        out[core] = res
        if not args.keep:
            os.unlink(nav)
    if not args.keep:
        os.unlink(mission)
    return seed, out


# ---------------------------------------------------------------------------
# The paper's simulated claims (Gade & Jalving, Section V; issue 12), per run
# and pooled over the runs
# ---------------------------------------------------------------------------
SETTLE_S = 120.0          # "after convergence": from 120 s after the first solution epoch
# RMS ratio band: the six ratios (2 solutions x 3 axes) at 95 % family-wise
# (Bonferroni, 1 - 0.05/6 each): 1 +- 2.64 jackknife standard errors
CLAIM_Z = float(stats.norm.ppf(1 - 0.05 / 6 / 2))


def compass_errors(heading, truth, model):
    """The compass's error against the truth (declination applied as the
    smoother applies it): sum of squares, count, and the model's sigma."""
    comp = np.mod(heading["heading_rad"] + math.radians(model["declination_deg"]), 2 * np.pi)
    tt = truth["utime"].astype(np.int64)
    ce = nl.wrap_pi(comp - nl.interp_angle(tt, truth["heading_rad"], heading["utime"]))
    ce = ce[np.isfinite(ce)]
    return {"sq": float(np.sum(ce ** 2)), "n": int(len(ce)),
            "sigma_rad": math.radians(math.hypot(model["compass_white_sigma_deg"],
                                                 model["compass_colored_sigma_deg"]))}


def run_claims(res, compass):
    """One run's figures for the claims: the filtered sigma's largest value
    after SETTLE_S, the epochs where a smoothed sigma exceeds the filtered
    one, the smoothed heading sigma's mean, the compass's error, and per
    solution and axis the sums of error^2 and sigma^2 (for the pooled RMS
    ratio and its jackknife standard error over runs)."""
    fi, sm = res["filtered"], res["smoothed"]
    late = (fi["utime"] - fi["utime"][0]) * 1e-6 >= SETTLE_S
    out = {"filtered_sigma_max_after_m": float(max(fi["sigma_north"][late].max(), fi["sigma_east"][late].max()))
           if late.any() else None,
           "smoothed_sigma_heading_mean_rad": float(np.mean(sm["sigma_heading"])),
           "compass_sigma_rad": compass["sigma_rad"], "compass_sq": compass["sq"], "compass_n": compass["n"]}
    # sigmas are float64 square roots of P: a relative 1e-12 is rounding
    same = len(fi["utime"]) == len(sm["utime"]) and np.array_equal(fi["utime"], sm["utime"])
    out["smoothed_above_filtered"] = (int(sum(np.count_nonzero(sm[k] > fi[k] * (1 + 1e-12))
                                              for k in ("sigma_north", "sigma_east", "sigma_heading")))
                                      if same else None)
    for sol in SOLUTIONS:
        for ax in AXES:
            err, sig = res[sol][ax], res[sol]["sigma_" + ax]
            ok = np.isfinite(err)
            out[f"{sol}_{ax}_e2"] = float(np.sum(err[ok] ** 2))
            out[f"{sol}_{ax}_s2"] = float(np.sum(sig[ok] ** 2))
            out[f"{sol}_{ax}_n"] = int(ok.sum())
    return out


def rms_ratio(runs, key):
    """RMS error / RMS sigma pooled over the runs, and its standard error
    from the spread between runs (jackknife over runs: the epochs of one run
    are strongly correlated, the runs are independent)."""
    def ratio(rs):
        return math.sqrt(sum(r[key + "_e2"] for r in rs) / sum(r[key + "_s2"] for r in rs))
    full, n = ratio(runs), len(runs)
    if n < 2:
        return full, None
    loo = np.array([ratio(runs[:i] + runs[i + 1:]) for i in range(n)])
    return full, float(math.sqrt((n - 1) / n * np.sum((loo - loo.mean()) ** 2)))


def claims(runs):
    """The paper's simulated claims over the runs of one core: each with its
    measured figure and whether it holds."""
    worst = [r["filtered_sigma_max_after_m"] for r in runs if r["filtered_sigma_max_after_m"] is not None]
    above = [r["smoothed_above_filtered"] for r in runs]
    sig_ratio = min(r["compass_sigma_rad"] / r["smoothed_sigma_heading_mean_rad"] for r in runs)
    compass_rms = math.sqrt(sum(r["compass_sq"] for r in runs) / max(1, sum(r["compass_n"] for r in runs)))
    sm_rms = math.sqrt(sum(r["smoothed_heading_e2"] for r in runs) / max(1, sum(r["smoothed_heading_n"] for r in runs)))
    out = {"filtered_sigma_below_2m_after_convergence":
           {"value_m": max(worst) if worst else None, "holds": bool(worst) and max(worst) < 2.0,
            "settle_s": SETTLE_S},
           "smoothed_sigma_never_above_filtered":
           {"epochs_above": None if None in above else int(sum(above)),
            "holds": None not in above and sum(above) == 0},
           "smoothed_heading_sigma_10x_below_compass_sigma": {"worst_ratio": sig_ratio, "holds": sig_ratio > 10},
           "smoothed_heading_rms_10x_below_compass_rms":
           {"ratio": compass_rms / sm_rms if sm_rms > 0 else None,
            "holds": sm_rms > 0 and compass_rms / sm_rms > 10},
           "rms_error_over_rms_sigma": {}}
    for sol in SOLUTIONS:
        for ax in AXES:
            r, se = rms_ratio(runs, f"{sol}_{ax}")
            out["rms_error_over_rms_sigma"][f"{sol}_{ax}"] = {
                "ratio": r, "se": se, "band_z": CLAIM_Z,
                "holds": se is not None and abs(r - 1) <= CLAIM_Z * se}
    return out


def claims_lines(core_claims, n_runs):
    lines = ["", f"The paper's simulated claims (Section V) over the {n_runs} runs", "",
             "| core | claim | measured | holds |", "|---|---|---|---|"]
    yes = lambda b: "yes" if b else "NO"
    for core, c in core_claims.items():
        a = c["filtered_sigma_below_2m_after_convergence"]
        v = "none" if a["value_m"] is None else f"{a['value_m']:.3f} m"
        lines.append(f"| {core} | filtered sigma < 2 m after {a['settle_s']:.0f} s | largest {v} | {yes(a['holds'])} |")
        a = c["smoothed_sigma_never_above_filtered"]
        v = "different epochs" if a["epochs_above"] is None else f"{a['epochs_above']} epochs above"
        lines.append(f"| {core} | smoothed sigma <= filtered sigma at every epoch | {v} | {yes(a['holds'])} |")
        a = c["smoothed_heading_sigma_10x_below_compass_sigma"]
        lines.append(f"| {core} | smoothed heading sigma > 10x below the compass's | worst run "
                     f"{a['worst_ratio']:.1f}x | {yes(a['holds'])} |")
        a = c["smoothed_heading_rms_10x_below_compass_rms"]
        v = "-" if a["ratio"] is None else f"{a['ratio']:.1f}x"
        lines.append(f"| {core} | smoothed heading RMS > 10x below the compass's | {v} | {yes(a['holds'])} |")
        for k, a in c["rms_error_over_rms_sigma"].items():
            se = "-" if a["se"] is None else f"{a['se']:.3f}"
            lines.append(f"| {core} | {k.replace('_', ' ')}: RMS error / RMS sigma within "
                         f"1 +- {a['band_z']:.2f} s.e. | {a['ratio']:.3f} (s.e. {se}) | {yes(a['holds'])} |")
    return lines


def chi2_band(n_runs, dof=1, p=0.95):
    lo = stats.chi2.ppf((1 - p) / 2, n_runs * dof) / n_runs
    hi = stats.chi2.ppf((1 + p) / 2, n_runs * dof) / n_runs
    return float(lo), float(hi)


def aggregate(results, n_runs):
    """results: [ {sol: arrays} ] per run (one core). Statistics per solution and axis."""
    t_common = results[0]["smoothed"]["utime"]
    for r in results[1:]:
        for sol in SOLUTIONS:
            t_common = np.intersect1d(t_common, r[sol]["utime"])
    if len(t_common) == 0:
        raise RunError("the runs share no epoch (different durations?)")
    lo, hi = chi2_band(n_runs)
    stats_out, series = {}, {}
    for sol in SOLUTIONS:
        so, se = {}, {}
        for ax in AXES:
            E, S = [], []
            for r in results:
                idx = np.searchsorted(r[sol]["utime"], t_common)
                E.append(r[sol][ax][idx])
                S.append(r[sol]["sigma_" + ax][idx])
            E, S = np.array(E), np.array(S)
            ok = np.isfinite(E).all(axis=0) & (S > 0).all(axis=0)
            E, S = E[:, ok], S[:, ok]
            z2 = (E / S) ** 2
            z2_run_mean = z2.mean(axis=0)            # per epoch, over runs
            scale = math.degrees(1) if ax == "heading" else 1.0
            unit = "deg" if ax == "heading" else "m"
            mean_nees = float(z2_run_mean.mean())
            # sampling spread: the runs are independent, the epochs of one run are not
            # (colored errors with time constants of 600-3600 s), so the standard
            # error comes from the per-run values
            f_run = np.mean(np.abs(E) <= S, axis=1)
            z_run = z2.mean(axis=1)
            sem = lambda v: float(np.std(v, ddof=1) / math.sqrt(len(v))) if len(v) > 1 else None
            so[ax] = {f"rms_error_{unit}": float(np.sqrt(np.mean(E ** 2))) * scale,
                      f"rms_sigma_{unit}": float(np.sqrt(np.mean(S ** 2))) * scale,
                      f"mean_sigma_{unit}": float(np.mean(S)) * scale,
                      f"mean_error_{unit}": float(np.mean(E)) * scale,
                      "rms_error_over_sigma": float(np.sqrt(np.mean(E ** 2) / np.mean(S ** 2))),
                      "within_1sigma": float(np.mean(np.abs(E) <= S)),
                      "within_1sigma_se": sem(f_run),
                      "mean_nees": mean_nees,
                      "mean_nees_se": sem(z_run),
                      "nees_band_95": [lo, hi],
                      "mean_nees_in_band": bool(lo <= mean_nees <= hi),
                      "epochs_nees_in_band": float(np.mean((z2_run_mean >= lo) & (z2_run_mean <= hi))),
                      "epochs": int(ok.sum())}
            se[ax] = {"t": (t_common[ok] - t_common[0]) * 1e-6,
                      "rms_error": np.sqrt(np.mean(E ** 2, axis=0)) * scale,
                      "rms_sigma": np.sqrt(np.mean(S ** 2, axis=0)) * scale,
                      "z2": z2_run_mean}
        stats_out[sol], series[sol] = so, se
    return stats_out, series


# Agreement expected of the two cores (the C core rounds its DR increments to
# float32 and uses another form of the same filter; measured differences are
# ~1e-7 m, 1e-10 rad, 1e-9 relative: tests/python/test_smooth_oracle.py).
AGREE_TOL = {"north_m": 1e-5, "east_m": 1e-5, "heading_rad": 1e-7, "sigma_north_rel": 1e-6,
             "sigma_east_rel": 1e-6, "sigma_heading_rel": 1e-6}
AGREE_FIELDS = (("north_m", "north", "abs"), ("east_m", "east", "abs"), ("heading_rad", "heading", "angle"),
                ("sigma_north_rel", "sigma_north", "rel"), ("sigma_east_rel", "sigma_east", "rel"),
                ("sigma_heading_rel", "sigma_heading", "rel"))


def agreement(results, seeds):
    """Largest per-epoch difference between the C core and the oracle, per
    solution, over every run (their errors against the same truth differ by
    exactly the difference of the solutions).  The epochs must be the same."""
    out, series = {}, {}
    for sol in SOLUTIONS:
        t_common = None
        for seed in seeds:
            for core in ("c", "oracle"):
                t = results[seed][core][sol]["utime"]
                t_common = t if t_common is None else np.intersect1d(t_common, t)
        dmax = {ax: np.zeros(len(t_common)) for ax in AXES}
        for seed in seeds:
            a, b = results[seed]["c"][sol], results[seed]["oracle"][sol]
            ia, ib = np.searchsorted(a["utime"], t_common), np.searchsorted(b["utime"], t_common)
            for ax in AXES:
                d = a[ax][ia] - b[ax][ib]
                d = np.abs(nl.wrap_pi(d) if ax == "heading" else d)
                dmax[ax] = np.fmax(dmax[ax], d)
        t0 = t_common[0] if len(t_common) else 0
        series[sol] = {ax: {"t": (t_common - t0) * 1e-6, "d": dmax[ax]} for ax in AXES}
        worst = {k: 0.0 for k, _, _ in AGREE_FIELDS}
        where = {k: None for k, _, _ in AGREE_FIELDS}
        epochs, mismatched = 0, []
        for seed in seeds:
            a, b = results[seed]["c"][sol], results[seed]["oracle"][sol]
            if len(a["utime"]) != len(b["utime"]) or not np.array_equal(a["utime"], b["utime"]):
                mismatched.append(seed)
                continue
            epochs += len(a["utime"])
            for key, f, kind in AGREE_FIELDS:
                d = a[f] - b[f]
                if kind == "angle":
                    d = nl.wrap_pi(d)
                d = np.abs(d)
                if kind == "rel":
                    d = d / np.maximum(np.abs(b[f]), 1e-300)
                d = d[np.isfinite(d)]
                if len(d) and float(d.max()) > worst[key]:
                    worst[key], where[key] = float(d.max()), seed
        out[sol] = {"max_difference": worst, "worst_seed": where, "epochs_compared": epochs,
                    "seeds_with_different_epochs": mismatched, "tolerance": AGREE_TOL,
                    "within_tolerance": not mismatched and all(worst[k] <= AGREE_TOL[k] for k in AGREE_TOL)}
    return out, series


def agreement_lines(agree):
    lines = ["", "C core vs oracle: largest difference at any epoch of any run "
             "(the same simulated log through both programs)", "",
             "| solution | north | east | heading | sigma north | sigma east | sigma heading | epochs | "
             "runs with other epochs | within tolerance |", "|---|---:|---:|---:|---:|---:|---:|---:|---|---|"]
    for sol in SOLUTIONS:
        a, w = agree[sol], agree[sol]["max_difference"]
        lines.append(f"| {sol} | {w['north_m']:.2e} m | {w['east_m']:.2e} m | {w['heading_rad']:.2e} rad | "
                     f"{w['sigma_north_rel']:.2e} rel | {w['sigma_east_rel']:.2e} rel | "
                     f"{w['sigma_heading_rel']:.2e} rel | {a['epochs_compared']} | "
                     f"{', '.join(map(str, a['seeds_with_different_epochs'])) or 'none'} | "
                     f"{'yes' if a['within_tolerance'] else 'NO'} |")
    t = AGREE_TOL
    lines += ["", f"tolerance: {t['north_m']:g} m north/east, {t['heading_rad']:g} rad heading, "
              f"{t['sigma_north_rel']:g} relative for the sigmas, the same epochs"]
    return lines


def table(name, core_stats, n_runs, header):
    lo, hi = chi2_band(n_runs)
    lines = [header, "",
             "s.e.: standard error from the spread between runs (the epochs of one run are "
             "correlated); the NEES band is that of one epoch's run average.", "",
             "| core | solution | axis | RMS error | RMS sigma | RMS error / RMS sigma | within 1 sigma (± s.e.) | "
             "mean NEES (± s.e.) | NEES 95 % band | epochs in band |",
             "|---|---|---|---:|---:|---:|---:|---:|---|---:|"]
    for core, st in core_stats.items():
        for sol in SOLUTIONS:
            for ax in AXES:
                s = st[sol][ax]
                u = "deg" if ax == "heading" else "m"
                lines.append(f"| {core} | {sol} | {ax} | {s[f'rms_error_{u}']:.3f} {u} | "
                             f"{s[f'rms_sigma_{u}']:.3f} {u} | {s['rms_error_over_sigma']:.3f} "
                             f"{'within' if abs(s['rms_error_over_sigma'] - 1) <= 0.10 else 'NOT within'} 10 % | "
                             f"{s['within_1sigma']:.3f} ± {s['within_1sigma_se'] or 0:.3f} | "
                             f"{s['mean_nees']:.3f} ± {s['mean_nees_se'] or 0:.3f} | [{lo:.2f}, {hi:.2f}] "
                             f"{'in' if s['mean_nees_in_band'] else 'OUT'} | "
                             f"{s['epochs_nees_in_band']:.2f} |")
    return "\n".join(lines)


def plot(series_by_core, agree_series, n_runs, title, path):
    """RMS error / RMS sigma and run-averaged z^2 against time per core (C
    core solid, oracle dotted on top of it); with both cores a third column:
    the largest difference between them over the runs at each epoch."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    lo, hi = chi2_band(n_runs)
    ncol = 3 if agree_series else 2
    fig, axes = plt.subplots(3, ncol, figsize=(7 * ncol, 10), sharex=True, squeeze=False)
    colors = {"filtered": "tab:blue", "smoothed": "tab:red"}
    err_style = {"c": "-", "oracle": (0, (1, 2))}
    sig_style = {"c": "--", "oracle": (0, (1, 3))}
    width = {"c": 1.0, "oracle": 2.0}
    for core, series in series_by_core.items():
        for sol in SOLUTIONS:
            for i, ax_name in enumerate(AXES):
                s = series[sol][ax_name]
                u = "deg" if ax_name == "heading" else "m"
                a = axes[i, 0]
                a.plot(s["t"], s["rms_error"], linestyle=err_style[core], color=colors[sol], lw=width[core],
                       label=f"{sol} RMS error ({core})")
                a.plot(s["t"], s["rms_sigma"], linestyle=sig_style[core], color=colors[sol],
                       lw=width[core] + 0.5, label=f"{sol} RMS sigma ({core})")
                a.set_ylabel(f"{ax_name} ({u})")
                a.set_ylim(bottom=0)
                b = axes[i, 1]
                b.plot(s["t"], s["z2"], linestyle=err_style[core], color=colors[sol], lw=0.8 * width[core],
                       label=f"{sol} ({core})")
                b.set_ylabel(f"{ax_name}: mean z^2 over runs")
                b.set_yscale("log")
    if agree_series:
        for sol in SOLUTIONS:
            for i, ax_name in enumerate(AXES):
                s = agree_series[sol][ax_name]
                u = "rad" if ax_name == "heading" else "m"
                c = axes[i, 2]
                c.plot(s["t"], np.maximum(s["d"], 1e-16), color=colors[sol], lw=0.8, label=sol)
                c.set_yscale("log")
                c.set_ylabel(f"{ax_name}: |C - oracle| ({u})")
        axes[0, 2].legend(fontsize=7, loc="upper right")
        axes[0, 2].set_title("C core vs oracle: largest difference over the runs")
    for i in range(3):
        axes[i, 1].axhline(1.0, color="k", lw=0.8)
        axes[i, 1].axhspan(lo, hi, color="0.85", zorder=0, label=f"chi-square 95 % band (N = {n_runs})")
        for a in axes[i]:
            a.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=2, loc="upper right")
    axes[0, 1].legend(fontsize=7, loc="upper right")
    axes[0, 0].set_title("RMS error over runs and RMS of the filter's sigma")
    axes[0, 1].set_title("NEES per axis, averaged over runs, with its 95 % band")
    for a in axes[2]:
        a.set_xlabel("time since the first fix (s)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    except Usage as e:
        print(f"aidnav-montecarlo: {e}\n(aidnav-montecarlo --help for usage)", file=sys.stderr)
        return 2
    show = sys.stderr.isatty() and not args.quiet
    oracle = pathlib.Path(args.oracle_smooth)
    oracle_ok = oracle.is_file() and os.access(oracle, os.X_OK)
    note = None
    if args.core in ("oracle", "both") and not oracle_ok:
        print(f"aidnav-montecarlo: --core {args.core}: the oracle smoother {oracle} does not exist "
              "(make build/bin/aidnav-smooth-oracle)", file=sys.stderr)
        return 2
    cores = {}
    if args.core in ("auto", "c", "both"):
        cores["c"] = _prog("aidnav-smooth")
    if args.core in ("oracle", "both") or (args.core == "auto" and oracle_ok):
        cores["oracle"] = oracle
    if args.core == "auto" and "oracle" not in cores:
        note = (f"C core only: the second core's program {oracle} does not exist "
                "(make build/bin/aidnav-smooth-oracle), so the C++/Eigen oracle did not run")
    elif args.core == "c":
        note = "C core only (--core c)"
    for c, prog in list(cores.items()) + [("sim", _prog("aidnav-sim"))]:
        if not pathlib.Path(prog).is_file():
            print(f"aidnav-montecarlo: {prog}: no such program (run make)", file=sys.stderr)
            return 1
    from aidnav.report.cli import read_config
    try:
        args.model = read_config(args.config)      # the compass's sigma and declination for the claims
    except nl.LogError as e:             # bad input, as when the smoother refused it per seed
        print(f"aidnav-montecarlo: {e}", file=sys.stderr)
        return 1
    out = pathlib.Path(args.out or pathlib.Path("aidnav-montecarlo") / args.scenario)
    try:
        out.mkdir(parents=True, exist_ok=True)
        # workers of another cluster see the output directory (shared), not this host's /tmp
        remote = dask_run.scheduler_address(args.scheduler) is not None
        work = (str(out / "runs") if args.keep else
                tempfile.mkdtemp(prefix=".aidnav-mc-", dir=out if remote else None))
        os.makedirs(work, exist_ok=True)
    except OSError as e:
        print(f"aidnav-montecarlo: {out}: cannot create: {e.strerror}", file=sys.stderr)
        return 1
    seeds = list(range(args.seed0, args.seed0 + args.runs))
    t_start = time.monotonic()
    results = {}
    try:
        with dask_run.open_client(args, prog="aidnav-montecarlo", quiet=not show) as client:
            items = dask_run.run_items(client, functools.partial(one_run, args=args, cores=cores, work=work),
                                       seeds, prog="aidnav-montecarlo", names=[f"seed{s}" for s in seeds],
                                       progress=show, key_prefix="montecarlo", on_failure=lambda d: None)
            for d in items:
                if not d.ok:
                    items.close()          # cancels the seeds not yet run
                    print(f"aidnav-montecarlo: {d.error}", file=sys.stderr)
                    return 1
                seed, r = d.value
                results[seed] = r
    except dask_run.ClusterError as e:
        print(f"aidnav-montecarlo: {e}", file=sys.stderr)
        return 1
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    n = len(seeds)
    core_stats, core_series = {}, {}
    try:
        for core in cores:
            core_stats[core], core_series[core] = aggregate([results[s][core] for s in seeds], n)
    except RunError as e:
        print(f"aidnav-montecarlo: {e}", file=sys.stderr)
        return 1
    dur = core_series["c" if "c" in core_series else "oracle"]["smoothed"]["north"]["t"][-1]
    header = (f"Monte Carlo: scenario {args.scenario}, {n} runs (seeds {seeds[0]}-{seeds[-1]}), "
              f"{dur:.0f} s each, cores: {', '.join(cores)}"
              + (f"\n\nNote: {note}" if note else ""))
    tab = table(args.scenario, core_stats, n, header)
    agree, agree_series = agreement(results, seeds) if len(cores) == 2 else (None, None)
    if agree:
        tab += "\n" + "\n".join(agreement_lines(agree))
    claim_runs = {core: [results[s][core]["claims"] for s in seeds] for core in cores}
    core_claims = {core: claims(claim_runs[core]) for core in cores}
    tab += "\n" + "\n".join(claims_lines(core_claims, n))
    summary = {"scenario": args.scenario, "runs": n, "seeds": seeds, "duration_s": float(dur),
               "sim_args": args.sim_arg, "config": args.config, "cores": list(cores),
               "note": note, "nees_band_95": list(chi2_band(n)),
               "stats": core_stats, "core_agreement": agree,
               "paper_claims": core_claims, "paper_claims_runs": claim_runs,
               "wall_time_s": round(time.monotonic() - t_start, 1)}
    try:
        with open(out / "montecarlo.json", "w", encoding="utf-8") as f:
            json.dump(summary, f, indent=2)
            f.write("\n")
        with open(out / "montecarlo.md", "w", encoding="utf-8") as f:
            f.write(tab + "\n\n![montecarlo.png](montecarlo.png)\n")
        plot(core_series, agree_series, n, f"Monte Carlo, scenario {args.scenario}: {n} runs, cores {', '.join(cores)}",
             out / "montecarlo.png")
    except OSError as e:
        print(f"aidnav-montecarlo: {out}: cannot write: {e.strerror}", file=sys.stderr)
        return 1
    print(tab)
    print(f"\nwrote {out / 'montecarlo.json'}, {out / 'montecarlo.md'}, {out / 'montecarlo.png'}")
    return 0


def run():
    """Console-script entry point (pyproject.toml [project.scripts])."""
    sys.exit(main())


if __name__ == "__main__":
    run()
