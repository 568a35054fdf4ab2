"""Tests of aidnav-report, aidnav-montecarlo and their helpers (python/aidnav/report/navlog.py).

Every log is made here, in temporary directories, by the real launchers
(build/bin or $AIDNAV_BIN): aidnav-sim -> aidnav-smooth -> the tool.  The
acceptance tests of issue 4 run on fixed seeds and their bounds are the
issue's, not numbers taken from a run:
  - smoothed heading RMS at least 10x better than the compass (paper Fig. 7);
  - filtered per-axis position RMS <= 2 m after convergence;
  - smoothed equals filtered at the last epoch;
  - Monte Carlo over MC_RUNS seeds: fraction within 1 sigma in [0.60, 0.76]
    for north, east and heading, and the mean NEES inside its chi-square band;
and the paper's simulated claims of issue 12 over PAPER_SEEDS seeds (the first
of the Monte Carlo runs, from aidnav-montecarlo's per-run figures): filtered
1-sigma below 2 m after convergence, smoothed sigma never above filtered,
smoothed heading sigma and RMS more than 10x below the compass's, RMS error
against RMS sigma inside the band the seeds' standard error allows (and
within 10 % over the MC_RUNS seeds, as make montecarlo reports).
"""
import json
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = pathlib.Path(os.environ.get("AIDNAV_BIN", ROOT / "build" / "bin"))
sys.path[:0] = [str(ROOT / "python"), str(ROOT / "build" / "lcmgen" / "python")]

import aidnav  # noqa: E402
from aidnav.report import navlog as nl  # noqa: E402
import lcm  # noqa: E402

SEED = 1                 # the demo's seed
# Monte Carlo size: the acceptance band [0.60, 0.76] is +-0.08 around 0.68, and
# the within-1-sigma fraction of one 1600-s run spreads by 0.25-0.33 (standard
# deviation, measured) between runs (colored fix error with T = 600 s: only a
# few independent samples per run), so its standard error is 0.25-0.33 /
# sqrt(N): 0.06-0.07 for 20 runs (the band is then only 1.1-1.4 standard
# errors wide and a consistent filter fails it by chance: seeds 1-20 give
# 0.595 filtered north and 0.771 smoothed east), 0.025-0.033 for 100 runs
# (about 3 standard errors).  100 runs take about 2 minutes on 2 cores.
MC_RUNS = 100
FIGS_ALWAYS = ["fig4_trajectory.png", "fig5_position_sigma.png", "fig6_heading.png",
               "fig7_heading_sigma.png", "sensor_errors.png", "residuals.png"]
FIGS_TRUTH = ["errors_position.png", "errors_heading.png"]
DESIGN_KEYS = ["rms_north_m", "rms_east_m", "rms_heading_deg", "within_1sigma_north",
               "within_1sigma_east", "within_1sigma_heading"]
TOP_KEYS = ["compass_rms_deg", "fix_rms_north_m", "fix_rms_east_m", "fixes_rejected"]


def run(*args, check=True, timeout=900):
    p = subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout)
    if check and p.returncode != 0:
        raise AssertionError(f"{args} exited {p.returncode}: {p.stderr}")
    return p


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    """The paper run (seed 1, 1600 s), vehicle and vessel logs apart, smoothed and reported."""
    d = tmp_path_factory.mktemp("paper")
    run(BIN / "aidnav-sim", "--scenario", "paper", "--seed", SEED, "-o", d / "mission.lcmlog",
        "--vessel-log", d / "vessel.lcmlog", "--quiet")
    run(BIN / "aidnav-smooth", d / "mission.lcmlog", d / "vessel.lcmlog", "-o", d / "nav.lcmlog", "--quiet")
    p = run(BIN / "aidnav-report", d / "mission.lcmlog", d / "vessel.lcmlog", d / "nav.lcmlog",
            "--out", d / "report", "--quiet")
    assert p.stderr == ""
    return d, json.loads((d / "report" / "summary.json").read_text())


# ---------------------------------------------------------------------------
# the report's outputs
# ---------------------------------------------------------------------------
def test_report_writes_every_figure_as_png(paper):
    d, s = paper
    for f in FIGS_ALWAYS + FIGS_TRUTH:
        b = (d / "report" / f).read_bytes()
        assert b[:8] == b"\x89PNG\r\n\x1a\n", f
        assert len(b) > 20_000, f"{f}: {len(b)} bytes, suspiciously small for a plot"
    assert sorted(s["figures"]) == sorted(FIGS_ALWAYS + FIGS_TRUTH)


def test_summary_json_has_the_design_keys(paper):
    _, s = paper
    for sol in ("filtered", "smoothed"):
        for k in DESIGN_KEYS:
            assert isinstance(s[sol][k], float), (sol, k)
    for k in TOP_KEYS:
        assert s[k] is not None, k
    assert s["fixes_rejected"] == 0 and s["fixes_used"] == 1599
    # 1600 s at 10 Hz, less the 3 epochs before the first DEPTH sample (at
    # +0.3 s), which aidnav-smooth holds out of its outputs (docs/EXPORTS.md)
    assert s["mission"]["truth"] is True and s["mission"]["epochs"] == 16000 - 3


def test_summary_md_table_matches_the_json(paper):
    d, s = paper
    md = (d / "report" / "summary.md").read_text()
    assert "| position RMS north (m)" in md
    row = next(line for line in md.splitlines() if line.startswith("| heading RMS (deg)"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert float(cells[1]) == pytest.approx(s["filtered"]["rms_heading_deg"], abs=6e-4)
    assert float(cells[2]) == pytest.approx(s["smoothed"]["rms_heading_deg"], abs=6e-4)
    assert float(cells[3]) == pytest.approx(s["compass_rms_deg"], abs=6e-4)


def test_fix_and_compass_rms_match_the_simulated_error_model(paper):
    """The 'measured' statistics against truth: fix RMS near sqrt(white^2 + 1.5^2)
    (white grows with slant range), compass RMS of the order of sqrt(1^2 + 2^2)."""
    _, s = paper
    ms = s["measurement_sigma"]
    for ax in ("north", "east"):
        assert 0.5 * ms[f"fix_mean_{ax}_m"] < s[f"fix_rms_{ax}_m"] < 1.6 * ms[f"fix_mean_{ax}_m"]
    assert 0.3 < s["compass_rms_deg"] < 5.0


# ---------------------------------------------------------------------------
# acceptance on the paper run (seed 1), the bounds
# ---------------------------------------------------------------------------
def test_acceptance_smoothed_heading_10x_better_than_compass(paper):
    _, s = paper
    assert s["compass_rms_deg"] >= 10.0 * s["smoothed"]["rms_heading_deg"], \
        (s["compass_rms_deg"], s["smoothed"]["rms_heading_deg"])


# The paper's simulated claims over PAPER_SEEDS seeds (issue 12 replaces the
# old "smoothed RMS <= 1.0 m" criterion: with DESIGN.md's colored fix error of
# 1.5 m / 600 s the optimal smoother cannot reach it -- an independent
# reference gets 1.2 m too; the paper's 1 m is a real-data figure).
PAPER_SEEDS = 20
SETTLE_S = 120.0


def _paper_figures(mission_logs, nav_log):
    """One run's figures for the claims, computed here independently of
    aidnav-montecarlo (through aidnav-report's Mission: the solutions and the
    truth in the smoothed frame)."""
    from aidnav.report import cli as report
    m = report.Mission([str(p) for p in mission_logs] + [str(nav_log)], report.read_config(None))
    fi, sm = m.nav["NAV_FILTERED"], m.nav["NAV_SMOOTHED"]
    assert np.array_equal(fi.utime, sm.utime)
    late = m.tsec(fi.utime) >= SETTLE_S
    out = {"filtered_sigma_max_after_m": float(max(fi.sigma_north[late].max(), fi.sigma_east[late].max())),
           "compass_sigma_rad": m.compass_sigma,
           "smoothed_sigma_heading_mean_rad": float(np.mean(sm.sigma_heading))}
    # smoothed sigma <= filtered sigma at every epoch (sigmas are float64 sqrt of P)
    out["smoothed_above_filtered"] = int(sum(np.count_nonzero(getattr(sm, k) > getattr(fi, k) * (1 + 1e-12))
                                             for k in ("sigma_north", "sigma_east", "sigma_heading")))
    tt = m.truth_arr["utime"].astype(np.int64)
    ce = nl.wrap_pi(m.compass - nl.interp_angle(tt, m.truth_arr["heading_rad"], m.heading["utime"]))
    out["compass_sq"], out["compass_n"] = float(np.sum(ce ** 2)), int(len(ce))
    for sol, nv in (("filtered", fi), ("smoothed", sm)):
        e = nl.errors(nv, m.truth_arr)
        for ax in ("north", "east", "heading"):
            err, sig = getattr(e, ax), getattr(e, "sigma_" + ax)
            ok = np.isfinite(err)
            out[f"{sol}_{ax}_e2"] = float(np.sum(err[ok] ** 2))
            out[f"{sol}_{ax}_s2"] = float(np.sum(sig[ok] ** 2))
            out[f"{sol}_{ax}_n"] = int(ok.sum())
    return out


@pytest.fixture(scope="module")
def paper_seeds(mc):
    """aidnav-montecarlo's per-run figures for the first PAPER_SEEDS seeds
    (1-20) of the Monte Carlo fixture below (the same runs; simulating them
    again cost a minute of make test); the figures themselves are checked
    against this file's own computation on seed 1
    (test_montecarlo_claim_figures_equal_an_independent_computation)."""
    _, s, _ = mc
    runs = s["paper_claims_runs"]["c"]
    assert len(runs) == MC_RUNS
    return runs[:PAPER_SEEDS]


def test_montecarlo_claim_figures_equal_an_independent_computation(mc, paper):
    d, _ = paper
    _, s, _ = mc
    assert s["seeds"][0] == SEED
    mine = _paper_figures([d / "mission.lcmlog", d / "vessel.lcmlog"], d / "nav.lcmlog")
    theirs = s["paper_claims_runs"]["c"][0]
    assert set(mine) <= set(theirs)
    for k, v in mine.items():
        assert theirs[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k


def test_montecarlo_states_each_claim_over_its_runs(mc):
    """The tool's verdicts are those of its per-run figures (this file's own
    pooling) over all MC_RUNS runs, and its table says them."""
    _, s, out = mc
    runs = s["paper_claims_runs"]["c"]
    c = s["paper_claims"]["c"]
    worst = max(r["filtered_sigma_max_after_m"] for r in runs)
    assert c["filtered_sigma_below_2m_after_convergence"]["value_m"] == pytest.approx(worst)
    assert c["smoothed_sigma_never_above_filtered"]["epochs_above"] == sum(r["smoothed_above_filtered"] for r in runs)
    for sol in ("filtered", "smoothed"):
        for ax in ("north", "east", "heading"):
            r, se = rms_ratio(runs, f"{sol}_{ax}")
            got = c["rms_error_over_rms_sigma"][f"{sol}_{ax}"]
            assert got["ratio"] == pytest.approx(r, rel=1e-12) and got["se"] == pytest.approx(se, rel=1e-9)
            assert got["band_z"] == pytest.approx(RATIO_Z) and got["holds"] == (abs(r - 1) <= RATIO_Z * se)
            verdict = "yes" if got["holds"] else "NO"
            assert f"| c | {sol} {ax}: RMS error / RMS sigma within 1 +- {got['band_z']:.2f} s.e. | {r:.3f}" in out
            assert any(line.startswith(f"| c | {sol} {ax}: RMS error") and line.endswith(f"| {verdict} |")
                       for line in out.splitlines())
    assert f"The paper's simulated claims (Section V) over the {MC_RUNS} runs" in out


def test_paper_filtered_sigma_below_2m_after_convergence(paper_seeds):
    worst = max(r["filtered_sigma_max_after_m"] for r in paper_seeds)
    assert worst < 2.0, f"largest filtered north/east 1-sigma after {SETTLE_S:.0f} s: {worst:.3f} m"


def test_paper_smoothed_sigma_never_above_filtered(paper_seeds):
    assert [r["smoothed_above_filtered"] for r in paper_seeds] == [0] * PAPER_SEEDS


def test_paper_smoothed_heading_sigma_10x_below_the_compass_sigma(paper_seeds):
    ratios = [r["compass_sigma_rad"] / r["smoothed_sigma_heading_mean_rad"] for r in paper_seeds]
    assert min(ratios) > 10.0, f"compass sigma / mean smoothed heading sigma, worst seed: {min(ratios):.2f}"


def test_paper_smoothed_heading_rms_10x_below_the_compass_rms(paper_seeds):
    compass = math.sqrt(sum(r["compass_sq"] for r in paper_seeds) / sum(r["compass_n"] for r in paper_seeds))
    smoothed = math.sqrt(sum(r["smoothed_heading_e2"] for r in paper_seeds)
                         / sum(r["smoothed_heading_n"] for r in paper_seeds))
    assert compass > 10.0 * smoothed, f"compass RMS {math.degrees(compass):.3f} deg, smoothed " \
                                      f"{math.degrees(smoothed):.4f} deg"


def rms_ratio(runs, key):
    """RMS error / RMS sigma pooled over the runs, and its standard error from
    the spread between runs (jackknife over seeds: the epochs of one run are
    not independent -- colored errors with time constants of 600-3600 s)."""
    def ratio(rs):
        return math.sqrt(sum(r[key + "_e2"] for r in rs) / sum(r[key + "_s2"] for r in rs))
    full, n = ratio(runs), len(runs)
    loo = np.array([ratio(runs[:i] + runs[i + 1:]) for i in range(n)])
    se = math.sqrt((n - 1) / n * float(np.sum((loo - loo.mean()) ** 2)))
    return full, se


# Band: the six ratios (2 solutions x 3 axes) are tested together at 95 %
# family-wise, so each at 1 - 0.05/6 (Bonferroni): 1 +- 2.64 standard errors.
# Measured standard errors over seeds 1-20 (jackknife): north 0.16-0.19,
# east 0.12-0.13, heading 0.04-0.08 -- one 1600-s run holds only two or three
# independent samples of the colored fix error (T = 600 s), so a run's ratio
# spreads from 0.3 to 2.9 and 20 seeds pin the position ratios to +-35 %
# only; the 100-seed check below is the sharper one.
RATIO_Z = float(stats.norm.ppf(1 - 0.05 / 6 / 2))


@pytest.mark.parametrize("solution", ["filtered", "smoothed"])
@pytest.mark.parametrize("axis", ["north", "east", "heading"])
def test_paper_rms_error_matches_rms_sigma_within_the_seeds_error(paper_seeds, solution, axis):
    r, se = rms_ratio(paper_seeds, f"{solution}_{axis}")
    assert np.isfinite(se) and se > 0.0, se
    assert abs(r - 1.0) <= RATIO_Z * se, f"{solution} {axis}: RMS error / RMS sigma {r:.3f} " \
        f"(standard error over {PAPER_SEEDS} seeds {se:.3f}, band +-{RATIO_Z:.2f} se)"


@pytest.mark.parametrize("axis", ["north", "east"])
def test_acceptance_filtered_position_rms_at_most_2m_after_convergence(paper, axis):
    _, s = paper
    ac = s["filtered"]["after_convergence"]
    assert ac["after_s"] == 120.0
    assert ac[f"rms_{axis}_m"] <= 2.0, ac


def test_acceptance_smoothed_equals_filtered_at_the_last_epoch(paper):
    _, s = paper
    le = s["last_epoch"]
    assert le["same_utime"]
    assert abs(le["smoothed_minus_filtered_north_m"]) < 1e-9
    assert abs(le["smoothed_minus_filtered_east_m"]) < 1e-9
    assert abs(le["smoothed_minus_filtered_heading_deg"]) < 1e-9
    assert abs(le["smoothed_minus_filtered_sigma_north_m"]) < 1e-12


# ---------------------------------------------------------------------------
# helpers: frames, interpolation, the reconstructed computed heading
# ---------------------------------------------------------------------------
def _truth(d):
    log = nl.read_logs([d / "mission.lcmlog"], ["NAV_TRUTH"])
    return nl.decode(log, "NAV_TRUTH", aidnav.nav_t)


def test_truth_is_compared_in_the_solution_frame(paper):
    """A 'solution' that is the truth itself but whose north/east are metres
    from another origin (3 m north, 2 m west of the truth's, like a first fix)
    has zero error; the naive north_m difference would show the origin shift."""
    d, _ = paper
    tr = _truth(d)[::10]
    o = tr["origin_latitude_deg"][0] + 3.0 / 111_000.0, tr["origin_longitude_deg"][0] - 2.0 / 57_000.0
    n, e = nl.to_local(tr["latitude_deg"], tr["longitude_deg"], *o)
    nav = nl.Nav("X", tr["utime"].astype(np.int64), n, e, tr["latitude_deg"], tr["longitude_deg"],
                 tr["depth_m"], tr["heading_rad"], *(np.ones(len(tr)),) * 3, *(np.zeros(len(tr)),) * 4,
                 np.zeros(len(tr), np.int64), o)
    err = nl.errors(nav, _truth(d))
    assert np.nanmax(np.abs(err.north)) < 1e-6 and np.nanmax(np.abs(err.east)) < 1e-6
    assert np.nanmax(np.abs(err.heading)) < 1e-9
    assert abs(np.mean(n - tr["north_m"]) + 3.0) < 0.05          # the trap the helper avoids
    assert abs(np.mean(e - tr["east_m"]) - 2.0) < 0.05


def test_local_frame_matches_the_simulators_north_east(paper):
    """docs/MODEL.md §8 of the truth's lat/lon with its own origin gives its north_m/east_m
    (the simulator's plane geodesy is the exact inverse of §8)."""
    d, _ = paper
    tr = _truth(d)
    n, e = nl.to_local(tr["latitude_deg"], tr["longitude_deg"], tr["origin_latitude_deg"][0],
                       tr["origin_longitude_deg"][0])
    assert np.max(np.abs(n - tr["north_m"])) < 1e-6 and np.max(np.abs(e - tr["east_m"])) < 1e-6


def test_heading_interpolates_across_north():
    t = np.array([0, 1_000_000, 2_000_000], dtype=np.int64)
    a = np.radians([358.0, 2.0, 6.0])
    got = np.degrees(nl.interp_angle(t, a, np.array([500_000, 1_500_000, 3_000_000])))
    assert got[0] == pytest.approx(0.0, abs=1e-9) or got[0] == pytest.approx(360.0, abs=1e-9)
    assert got[1] == pytest.approx(4.0, abs=1e-9)
    assert math.isnan(got[2])                     # outside the truth: not extrapolated


def test_computed_heading_drifts_with_the_true_gyro_error(paper):
    """The report re-integrates psi_g (nav_t carries no computed heading); its
    drift against the true heading must equal the integral of the true gyro
    error (earth rate compensated: an uncompensated earth rate would add
    Omega sin(59.25 deg) * 1600 s = 5.7 deg)."""
    from aidnav.report import cli as rep
    d, _ = paper
    m = rep.Mission([d / "mission.lcmlog", d / "vessel.lcmlog", d / "nav.lcmlog"], rep.read_config(None))
    t, g = m.psi_g
    tr = m.truth_arr
    tt = tr["utime"].astype(np.int64)
    inside = t <= tt[-1]                          # ATTITUDE runs 0.08 s past the last truth
    t, g = t[inside], g[inside]
    drift = np.unwrap(nl.wrap_pi(g - nl.interp_angle(tt, tr["heading_rad"], t)))
    sel = (tt >= t[0]) & (tt <= t[-1])
    integral = np.concatenate([[0.0], np.cumsum(tr["gyro_error_rad_s"][sel][:-1] * np.diff(tt[sel]) * 1e-6)])
    pred = np.interp(t, tt[sel], integral)
    resid = np.degrees((drift - drift[0]) - pred)
    assert np.max(np.abs(resid)) < 0.1, np.max(np.abs(resid))


# ---------------------------------------------------------------------------
# real data (no truth), damaged input, bad usage
# ---------------------------------------------------------------------------
def _copy_without(src, dst, channel):
    out = lcm.EventLog(str(dst), "w", overwrite=True)
    for e in lcm.EventLog(str(src)):
        if e.channel != channel:
            out.write_event(e.timestamp, e.channel, e.data)
    out.close()


def test_report_without_truth_plots_what_needs_no_truth(paper, tmp_path):
    d, _ = paper
    _copy_without(d / "mission.lcmlog", tmp_path / "vehicle.lcmlog", "NAV_TRUTH")
    p = run(BIN / "aidnav-report", tmp_path / "vehicle.lcmlog", d / "vessel.lcmlog", d / "nav.lcmlog",
            "--out", tmp_path / "r", "--quiet")
    assert p.stderr == ""
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["mission"]["truth"] is False
    for sol in ("filtered", "smoothed"):
        assert all(s[sol][k] is None for k in DESIGN_KEYS)
        assert s[sol]["mean_sigma_north_m"] > 0
    assert s["compass_rms_deg"] is None and s["fix_rms_north_m"] is None
    assert s["fixes_rejected"] == 0
    assert sorted(s["figures"]) == sorted(FIGS_ALWAYS)
    assert not (tmp_path / "r" / "errors_position.png").exists()
    assert "no NAV_TRUTH" in (tmp_path / "r" / "summary.md").read_text()


def test_damaged_span_is_reported_counted_and_skipped(paper, tmp_path):
    d, s_clean = paper
    b = bytearray((d / "vessel.lcmlog").read_bytes())
    off = len(b) // 2
    b[off:off + 40] = b"\xff" * 40                  # inside one fix event
    (tmp_path / "vessel.lcmlog").write_bytes(bytes(b))
    p = run(BIN / "aidnav-report", d / "mission.lcmlog", tmp_path / "vessel.lcmlog", d / "nav.lcmlog",
            "--out", tmp_path / "r", "--quiet")
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "vessel.lcmlog: byte offset" in lines[0], p.stderr
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["mission"]["damaged_spans"] == 1
    lost = s_clean["mission"]["fixes_in_log"] - s["mission"]["fixes_in_log"]
    assert 1 <= lost <= 2                           # the damaged event (and at most its neighbour)


def test_missing_file_is_one_line_exit_1(tmp_path):
    p = run(BIN / "aidnav-report", tmp_path / "nope.lcmlog", "--out", tmp_path / "r", check=False)
    assert p.returncode == 1
    assert p.stderr.count("\n") == 1 and "nope.lcmlog: cannot open" in p.stderr


def test_log_without_solutions_is_one_line_exit_1(paper, tmp_path):
    d, _ = paper
    p = run(BIN / "aidnav-report", d / "mission.lcmlog", "--out", tmp_path / "r", check=False)
    assert p.returncode == 1
    assert p.stderr.count("\n") == 1 and "no NAV_FILTERED" in p.stderr


def test_bad_usage_exits_2(tmp_path):
    p = run(BIN / "aidnav-report", tmp_path / "x.lcmlog", check=False)      # no --out
    assert p.returncode == 2 and "--out" in p.stderr
    p = run(BIN / "aidnav-montecarlo", "--scenario", "paper", "--runs", "0", check=False)
    assert p.returncode == 2 and "--runs" in p.stderr


@pytest.mark.parametrize("tool", ["aidnav-report", "aidnav-montecarlo"])
def test_help_exits_0(tool):
    p = run(BIN / tool, "--help")
    assert "usage:" in p.stdout and "exit status" in p.stdout


@pytest.mark.parametrize("core", ["both", "oracle"])
def test_montecarlo_refuses_the_second_core_when_its_program_is_missing(tmp_path, core):
    p = run(BIN / "aidnav-montecarlo", "--scenario", "paper", "--runs", "2", "--core", core,
            "--oracle-smooth", tmp_path / "no-such-program", check=False)
    assert p.returncode == 2 and "no-such-program does not exist" in p.stderr
    assert p.stderr.count("\n") == 1


def test_montecarlo_auto_without_the_oracle_says_c_core_only(tmp_path):
    d = tmp_path / "mc"
    p = run(BIN / "aidnav-montecarlo", "--scenario", "paper", "--runs", "2", "--duration", "60",
            "--oracle-smooth", tmp_path / "no-such-program", "--out", d, "--quiet")
    s = json.loads((d / "montecarlo.json").read_text())
    assert s["cores"] == ["c"] and s["core_agreement"] is None
    assert "C core only" in s["note"] and "no-such-program does not exist" in s["note"]
    assert "C core only" in p.stdout and "| oracle |" not in p.stdout


def test_montecarlo_bad_config_is_one_line_exit_1(tmp_path):
    bad = tmp_path / "bad.ini"
    bad.write_text("[model]\nfix_colored_sigma_m = -1\n")
    p = run(BIN / "aidnav-montecarlo", "--scenario", "paper", "--runs", "2", "--config", bad,
            "--out", tmp_path / "mc", "--quiet", check=False)
    assert p.returncode == 1 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert str(bad) in p.stderr and "fix_colored_sigma_m" in p.stderr


def test_montecarlo_failing_run_is_one_line_exit_1(tmp_path):
    p = run(BIN / "aidnav-montecarlo", "--scenario", "no-such-scenario", "--runs", "2",
            "--out", tmp_path / "mc", check=False)
    assert p.returncode == 1
    assert p.stderr.count("\n") == 1 and p.stderr.startswith("aidnav-montecarlo: seed ")


# ---------------------------------------------------------------------------
# Monte Carlo acceptance: MC_RUNS seeds of the paper run (>= 20, see MC_RUNS)
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def mc(tmp_path_factory):
    d = tmp_path_factory.mktemp("mc")
    p = run(BIN / "aidnav-montecarlo", "--scenario", "paper", "--runs", MC_RUNS, "--seed0", 1,
            "--out", d, "--quiet", "--core", "auto", timeout=3600)   # a hang guard: 2 min on 2 free cores
    s = json.loads((d / "montecarlo.json").read_text())
    return d, s, p.stdout


def test_montecarlo_writes_table_plot_and_json(mc):
    d, s, out = mc
    assert s["runs"] == MC_RUNS and s["seeds"] == list(range(1, MC_RUNS + 1))
    assert (d / "montecarlo.png").read_bytes()[:4] == b"\x89PNG"
    assert "| c | smoothed | north |" in out and "| c | smoothed | north |" in (d / "montecarlo.md").read_text()
    if "oracle" not in s["cores"]:
        assert "C core only" in s["note"] and "C core only" in out
    else:
        assert "| oracle | smoothed | north |" in out and s["core_agreement"] is not None
    lo, hi = s["nees_band_95"]
    assert (lo, hi) == pytest.approx((74.222 / 100, 129.561 / 100), abs=1e-4)   # chi2(100) 2.5 %, 97.5 %
    for ax in ("north", "east", "heading"):
        assert 0 < s["stats"]["c"]["smoothed"][ax]["within_1sigma_se"] < 0.05


@pytest.mark.parametrize("solution", ["filtered", "smoothed"])
@pytest.mark.parametrize("axis", ["north", "east", "heading"])
def test_acceptance_montecarlo_within_1sigma_fraction(mc, solution, axis):
    _, s, _ = mc
    for core in s["cores"]:
        f = s["stats"][core][solution][axis]["within_1sigma"]
        assert 0.60 <= f <= 0.76, f"{core} {solution} {axis}: {f:.3f} of the epochs within 1 sigma"


@pytest.mark.parametrize("solution", ["filtered", "smoothed"])
@pytest.mark.parametrize("axis", ["north", "east", "heading"])
def test_acceptance_montecarlo_rms_error_within_10pct_of_rms_sigma(mc, solution, axis):
    """Issue 12: over the MC_RUNS seeds of `paper`, RMS error / RMS sigma within
    10 % of 1 per axis (the table of aidnav-montecarlo says within / NOT within)."""
    d, s, out = mc
    for core in s["cores"]:
        st = s["stats"][core][solution][axis]
        u = "deg" if axis == "heading" else "m"
        r = st["rms_error_over_sigma"]
        assert r == pytest.approx(st[f"rms_error_{u}"] / st[f"rms_sigma_{u}"], rel=1e-3)
        row = next(line for line in out.splitlines() if line.startswith(f"| {core} | {solution} | {axis} |"))
        assert f"{r:.3f} {'within' if abs(r - 1) <= 0.10 else 'NOT within'} 10 %" in row
        assert abs(r - 1.0) <= 0.10, f"{core} {solution} {axis}: RMS error / RMS sigma {r:.3f}"


@pytest.mark.parametrize("solution", ["filtered", "smoothed"])
@pytest.mark.parametrize("axis", ["north", "east", "heading"])
def test_acceptance_montecarlo_mean_nees_in_band(mc, solution, axis):
    _, s, _ = mc
    for core in s["cores"]:
        st = s["stats"][core][solution][axis]
        lo, hi = st["nees_band_95"]
        assert lo <= st["mean_nees"] <= hi, f"{core} {solution} {axis}: mean NEES {st['mean_nees']:.3f}"
