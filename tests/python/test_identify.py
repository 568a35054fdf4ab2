"""Tests of aidnav-identify allan (python/aidnav/identify/).

The acceptance (issue 15): on `aidnav-sim --scenario static` with
non-default sensor parameters set through --set, every fitted sigma and tau
within 20 % of the truth and the truth inside the stated 95 % interval, for
every sensor the tool supports.  The record here is RECORD_S long (what the
time budget of `make test` allows); the time constants are chosen so that
the record is 720 of them long, as in the documented 12 h run
(docs/IDENTIFY.md): the precision of a time constant is set by the record's
length in time constants (std of log T >= sqrt(2 T / L), the Cramer-Rao
bound of a first-order Markov process), not by its length in hours.

Every log is made here by the real launchers (build/bin or $AIDNAV_BIN).
"""
import json
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = pathlib.Path(os.environ.get("AIDNAV_BIN", ROOT / "build" / "bin"))
SIM = BIN / "aidnav-sim"
IDENTIFY = BIN / "aidnav-identify"
SMOOTH = BIN / "aidnav-smooth"
sys.path[:0] = [str(ROOT / "python"), str(ROOT / "build" / "lcmgen" / "python")]

from aidnav.identify import avar as A  # noqa: E402

RECORD_S = 4 * 3600
TAU_S = RECORD_S / 720
# the truth: non-default values of every identified parameter (sim keys)
TRUTH = dict(compass_white_deg=0.5, compass_colored_deg=3.0, compass_tau_s=TAU_S,
             gyro_arw_deg_rth=0.1, gyro_colored_deg_h=20.0, gyro_tau_s=TAU_S,
             fix_white_m=2.0, fix_slant_k=0.002, fix_colored_m=1.0, fix_tau_s=TAU_S,
             dvl_white_m_s=0.03)
# INI key -> the sim key of its truth
EXPECT = {"compass_white_sigma_deg": "compass_white_deg",
          "compass_colored_sigma_deg": "compass_colored_deg",
          "compass_colored_tau_s": "compass_tau_s",
          "gyro_arw_deg_sqrt_h": "gyro_arw_deg_rth",
          "gyro_colored_sigma_deg_h": "gyro_colored_deg_h",
          "gyro_colored_tau_s": "gyro_tau_s",
          "fix_white_a_m": "fix_white_m",
          "fix_colored_sigma_m": "fix_colored_m",
          "fix_colored_tau_s": "fix_tau_s",
          "dvl_white_sigma_m_s": "dvl_white_m_s"}
HEADING_DEG = 30.0                     # the static scenario's true heading
POSITION = "59.25,5.60"                # the simulator's default start = the transponder


def sets(values):
    out = []
    for k, v in values.items():
        out += ["--set", f"{k}={v}"]
    return out


def run(exe, *args, check=True, timeout=600):
    p = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, timeout=timeout)
    if check and p.returncode != 0:
        raise AssertionError(f"{exe.name} {args} exited {p.returncode}: {p.stderr}")
    return p


@pytest.fixture(scope="module")
def static(tmp_path_factory):
    d = tmp_path_factory.mktemp("identify")
    log = d / "static.lcmlog"
    run(SIM, "--scenario", "static", "--duration", RECORD_S, "--seed", 11, *sets(TRUTH),
        "-o", log, "--quiet")
    p = run(IDENTIFY, "allan", log, "--sensor", "compass,gyro,fix,dvl",
            "--reference", HEADING_DEG, "--reference", POSITION, "--fix-k", TRUTH["fix_slant_k"],
            "--json", d / "out.json", "--figure", d / "adev.png", "-o", d / "out.ini", "--quiet")
    log.unlink()                       # 140 MB
    return d, p, json.loads((d / "out.json").read_text())


def test_every_parameter_within_20_percent_and_the_truth_inside_the_95_interval(static):
    _, _, res = static
    seen = set()
    bad = []
    for s in res["sensors"]:
        for p in s["params"]:
            if p["key"] is None:
                continue
            seen.add(p["key"])
            truth = TRUTH[EXPECT[p["key"]]]
            if not (abs(p["value"] / truth - 1) <= 0.2 and p["lo"] <= truth <= p["hi"]):
                bad.append((p["key"], truth, p["value"], p["lo"], p["hi"]))
    assert seen == set(EXPECT), seen ^ set(EXPECT)
    assert not bad, bad


def test_the_ini_is_complete_and_aidnav_smooth_reads_the_identified_values(static):
    d, p, res = static
    out = run(SMOOTH, "--config", d / "out.ini", "--print-config").stdout
    vals = {}
    for line in out.splitlines():
        if "=" in line and not line.lstrip().startswith(";"):
            k, v = (x.strip() for x in line.split("=", 1))
            vals[k] = v
    default = run(SMOOTH, "--print-config").stdout
    n_default = sum(1 for line in default.splitlines() if "=" in line and not line.lstrip().startswith(";"))
    assert len(vals) == n_default                       # every key, the same sections
    for s in res["sensors"]:
        for k in s["ini"]:
            assert math.isclose(float(vals[k["key"]]), float(k["value"]), rel_tol=1e-5), k
    assert float(vals["compass_interval_s"]) == pytest.approx(0.1)
    assert float(vals["dvl_interval_s"]) == pytest.approx(0.2)
    # stdout has the same keys as an INI fragment
    assert "[model]" in p.stdout and "[navigator]" in p.stdout and "fix_white_a_m = " in p.stdout


def test_a_figure_per_sensor(static):
    d, _, _ = static
    for s in ("compass", "gyro", "fix", "dvl"):
        f = d / f"adev-{s}.png"
        assert f.stat().st_size > 20000 and f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_summary_names_intervals_and_the_hipap_sigma(static):
    _, p, res = static
    assert "95 % interval" in p.stdout and "reported sigma" in p.stdout
    fix = [s for s in res["sensors"] if s["sensor"] == "fix"][0]
    # the HiPAP reports sqrt(a^2 + (k slant)^2); the white fit agrees with it
    w = [q for q in fix["params"] if q["attr"] == "sigma_w"][0]
    assert w["lo"] <= fix["extra"]["reported_sigma_rms_m"] * 1.01 and \
        fix["extra"]["reported_sigma_rms_m"] * 0.99 <= w["hi"]


# ---------------------------------------------------------------------------
# the model and the estimator
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("lam", [1e-7, 1e-4, 0.01, 0.5, 4.0])
def test_the_closed_form_allan_variance_equals_the_double_sum(lam):
    m = np.array([1, 2, 3, 8, 50, 512])
    a = A.model_avar(m, 0.1, 0.3, 1.7, 0.1 / lam)[0]
    b = A.direct_avar(m, 0.1, 0.3, 1.7, 0.1 / lam)
    assert np.max(np.abs(a / b - 1)) < 1e-8


def test_the_bootstrap_estimator_equals_allantools():
    y = np.random.default_rng(3).standard_normal((2, 20000)).cumsum(axis=1) * 0.01
    y += np.random.default_rng(4).standard_normal((2, 20000))
    for block in (1, 5):
        m = A.octave_m(20000, block)
        a, _ = A.oavar_allantools(y, 0.02, m, block)
        b = A.oavar_fast(y, m, block)
        assert np.max(np.abs(a / b - 1)) < 1e-10


def test_the_model_is_the_mean_of_the_estimator_on_simulated_records():
    # 200 records of white + Gauss-Markov: the mean estimate equals the
    # closed form within 5 standard errors at every averaging time
    f = A.Fit(0.5, 1.0, 30.0)
    rng = np.random.default_rng(7)
    m = A.octave_m(4000)
    est = np.array([A.oavar_fast(A.simulate(rng, f, 4000, 1.0, 1), m) for _ in range(200)])
    model = A.model_avar(m, 1.0, 0.5, 1.0, 30.0)[0]
    se = est.std(axis=0, ddof=1) / math.sqrt(len(est))
    assert np.all(np.abs(est.mean(axis=0) - model) < 5 * se)


def test_the_trend_statistic_is_standard_normal_without_a_drift():
    f = A.Fit(1.0, 2.0, 20.0)
    rng = np.random.default_rng(9)
    z = np.concatenate([A.trend_z(A.simulate(rng, f, 20000, 1.0, 2), 1.0, f)[1] for _ in range(100)])
    # 200 values: the mean within 5/sqrt(200), the variance within a chi2 bound (1e-6)
    assert abs(z.mean()) < 5 / math.sqrt(len(z))
    assert 0.55 < z.var(ddof=1) < 1.6


# ---------------------------------------------------------------------------
# bad input: one line, exit 1 (2 for usage)
# ---------------------------------------------------------------------------
def one_line_error(p, code, *words):
    assert p.returncode == code, (p.returncode, p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aidnav-identify: "), p.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert "Traceback" not in p.stderr


def test_a_log_without_the_channel_the_sensor_needs(tmp_path):
    log, vessel = tmp_path / "v.lcmlog", tmp_path / "fix.lcmlog"
    run(SIM, "--scenario", "static", "--duration", 600, "-o", log, "--vessel-log", vessel, "--quiet")
    p = run(IDENTIFY, "allan", log, "--sensor", "fix", "--quiet", check=False)
    one_line_error(p, 1, str(log), "no POSITION_FIX", "--sensor fix")
    p = run(IDENTIFY, "allan", vessel, "--sensor", "dvl", "--quiet", check=False)
    one_line_error(p, 1, str(vessel), "no DVL")


def test_a_moving_vehicle_is_not_a_static_record(tmp_path):
    log = tmp_path / "paper.lcmlog"
    run(SIM, "--scenario", "paper", "-o", log, "--quiet")
    for sensor in ("compass", "gyro"):
        p = run(IDENTIFY, "allan", log, "--sensor", sensor, "--bootstrap", 10, "--quiet", check=False)
        one_line_error(p, 1, str(log), "not a static record")


def test_a_drifting_compass_is_not_a_static_record(tmp_path):
    # 6 deg/h: a staircase of 0.1 deg compass steps every minute for an hour
    log = tmp_path / "drift.lcmlog"
    steps = []
    for t in range(60, 3600, 60):
        steps += ["--compass-step", f"{t},0.1"]
    run(SIM, "--scenario", "static", "--duration", 3600, "--set", "compass_colored_deg=0.3",
        "--set", "compass_tau_s=20", *steps, "-o", log, "--quiet")
    p = run(IDENTIFY, "allan", log, "--sensor", "compass", "--bootstrap", 10, "--quiet", check=False)
    one_line_error(p, 1, str(log), "HEADING", "not a static record", "drifts by 6.")


def test_a_correlation_slower_than_the_record_is_not_identifiable(tmp_path):
    # a 20 deg Gauss-Markov error of T = 1e5 s in 1 h: a random walk whose T
    # the record cannot tell; both colored keys are withheld, exit 4
    log = tmp_path / "slow.lcmlog"
    run(SIM, "--scenario", "static", "--duration", 3600, "--set", "compass_tau_s=1e5",
        "--set", "compass_colored_deg=20", "-o", log, "--quiet")
    p = run(IDENTIFY, "allan", log, "--sensor", "compass", "--bootstrap", 10, "--quiet",
            "-o", tmp_path / "out.ini", check=False)
    assert p.returncode == 4, (p.returncode, p.stderr)
    assert "not identifiable: colored tau" in p.stdout and "not identifiable: colored sigma" in p.stdout
    ini = (tmp_path / "out.ini").read_text()
    assert "compass_colored_tau_s = 1200" in ini and "compass_colored_sigma_deg = 2\n" in ini
    assert "compass_white_sigma_deg = 1\n" not in ini          # the white one was identified


def test_a_record_with_a_gap_is_refused_naming_it(tmp_path):
    log = tmp_path / "gap.lcmlog"
    run(SIM, "--scenario", "static", "--duration", 1800, "--log-gap", "600,30", "-o", log, "--quiet")
    p = run(IDENTIFY, "allan", log, "--sensor", "compass", "--bootstrap", 10, "--quiet", check=False)
    one_line_error(p, 1, str(log), "HEADING", "not continuous", "600.0 s")


@pytest.mark.parametrize("args,words", [
    (["--sensor", "magnetometer"], ["unknown sensor", "compass, gyro, fix, dvl"]),
    (["--sensor", "dvl", "--reference", "30"], ["--reference"]),
    (["--sensor", "fix", "--reference", "30"], ["--reference DEG"]),
    (["--sensor", "compass", "--reference", "1,2,3"], ["DEG or LAT,LON"]),
    (["--sensor", "compass", "--bootstrap", "3"], ["--bootstrap"]),
])
def test_usage_errors(tmp_path, args, words):
    log = tmp_path / "x.lcmlog"
    log.write_bytes(b"")
    p = run(IDENTIFY, "allan", log, *args, check=False)
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip().splitlines()[-1].startswith(("aidnav-identify", "usage"))
    assert all(w in p.stderr for w in words), p.stderr
    assert "Traceback" not in p.stderr


# ---------------------------------------------------------------------------
# the maximum-likelihood machinery of the mission mode (identify/mle.py),
# with a stand-in likelihood: the exact one of white + Gauss-Markov records
# ---------------------------------------------------------------------------
def test_maximum_likelihood_estimates_standard_errors_and_a_flat_profile():
    from aidnav.identify import mle
    rng = np.random.default_rng(2)
    truth = dict(white=0.5, colored=1.0, tau=20.0)
    f0 = A.Fit(truth["white"], truth["colored"], truth["tau"])
    ys = [A.simulate(rng, f0, 1500, 1.0, 1)[0] for _ in range(2)]     # two "missions", jointly

    def ll(v):
        return sum(mle.exact_loglik_white_gm(y, 1.0, v["white"], v["colored"], v["tau"]) for y in ys)

    def ll_flat(v):                                  # a key the data do not see
        return ll(v) + 0.0 * v["flat"]
    r = mle.fit(ll_flat, dict(white=1.0, colored=2.0, tau=50.0, flat=3.0))
    for k, v in truth.items():                      # within 3 standard errors (log space)
        assert abs(math.log(r.values[k] / v)) < 3 * r.se_log[k], (k, r.values[k], r.se_log[k])
    assert math.isinf(r.se_log["flat"])
    mle.profile(ll_flat, r, points=5)
    assert r.identifiable == dict(white=True, colored=True, tau=True, flat=False)
    vals, prof = r.profiles["tau"]
    assert np.argmax(prof) == 2 and r.loglik >= prof.max() - 1e-6


@pytest.mark.parametrize("sw,s,T", [(0.5, 1.0, 20.0), (0.1, 2.0, 300.0), (2.0, 0.1, 3.0)])
def test_the_steady_state_likelihood_equals_the_full_kalman_recursion(sw, s, T):
    from aidnav.identify import mle
    y = A.simulate(np.random.default_rng(5), A.Fit(0.5, 1.0, 20.0), 3000, 1.0, 1)[0]
    a, q, r = math.exp(-1.0 / T), s * s * -math.expm1(-2.0 / T), sw * sw
    x, P, ll = 0.0, s * s, 0.0
    for v in y:
        S = P + r
        ll -= 0.5 * (math.log(2 * math.pi * S) + (v - x) ** 2 / S)
        K = P / S
        x, P = a * (x + K * (v - x)), a * a * P * (1 - K) + q
    assert mle.exact_loglik_white_gm(y, 1.0, sw, s, T) == pytest.approx(ll, rel=1e-12, abs=1e-9)


def test_the_static_scenario_is_at_rest_under_a_fixed_transponder(tmp_path):
    import aidnav
    from aidnav.report import navlog as nl
    log = tmp_path / "rest.lcmlog"
    run(SIM, "--scenario", "static", "--duration", 120, "--seed", 4, "--set", "gyro_colored_deg_h=0.01",
        "--set", "gyro_arw_deg_rth=0.001", "-o", log, "--quiet")
    d = nl.read_logs([log], ["NAV_TRUTH", "ATTITUDE", "DVL", "POSITION_FIX"])
    truth = nl.decode(d, "NAV_TRUTH", aidnav.nav_t)
    assert len(truth) == 1200
    for k in ("north_m", "east_m", "roll_rad", "pitch_rad"):
        assert np.all(truth[k] == 0.0), k
    assert np.all(truth["heading_rad"] == math.radians(HEADING_DEG))
    assert np.all(truth["depth_m"] == 100.0)
    fix = nl.decode(d, "POSITION_FIX", aidnav.position_fix_t)
    lat0, lon0 = (float(x) for x in POSITION.split(","))
    n, e = nl.to_local(fix["latitude_deg"], fix["longitude_deg"], lat0, lon0)
    assert np.sqrt(np.mean(n ** 2 + e ** 2)) < 10.0           # scattered around the transponder
    assert np.all((fix["slant_range_m"] > 94.0) & (fix["slant_range_m"] < 180.0))
    dvl = nl.decode(d, "DVL", aidnav.dvl_t)
    assert np.all(np.abs(dvl["velocity_m_s"]) < 0.015 * 6)     # zero + white noise
    att = nl.decode(d, "ATTITUDE", aidnav.attitude_t)
    # body rates: the earth rate alone (gyro error made negligible here), level
    lat, psi = math.radians(lat0), math.radians(HEADING_DEG)
    w = 7.292115e-5 * np.array([math.cos(lat) * math.cos(psi), -math.cos(lat) * math.sin(psi),
                                -math.sin(lat)])
    assert np.allclose(att["rate_rad_s"].mean(axis=0), w, rtol=0, atol=2e-7)
