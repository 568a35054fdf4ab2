"""The Python binding of the core (aidnav.binding, aidnav._core; issue 15):
bit-identical to aidnav-smooth on the fixture mission, the batch entry point
equal to the per-sample path, the innovation log-likelihood against an
independent numpy computation, errors as exceptions, P0 asymmetry, and the
header examples of lib/ compiled and run."""
import math
import os
import pathlib
import re
import subprocess

import lcm
import numpy as np
import pytest

import aidnav

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = pathlib.Path(os.environ.get("AIDNAV_BIN", ROOT / "build" / "bin"))
SMOOTH = BIN / "aidnav-smooth"
FIXTURE = ROOT / "fixtures" / "mission-small"
LOGS = [FIXTURE / "vehicle.lcmlog", FIXTURE / "vessel.lcmlog"]
DEG = math.pi / 180.0
T0 = 1780300800000000          # 2026-06-01, us

# aidnav-smooth's NAV_* fields and the epoch's, with the tool's conversion
NAV_FIELDS = [("utime", "utime", None), ("latitude_deg", "latitude", DEG),
              ("longitude_deg", "longitude", DEG), ("depth_m", "depth", None),
              ("north_m", "north", None), ("east_m", "east", None), ("roll_rad", "roll", None),
              ("pitch_rad", "pitch", None), ("heading_rad", "heading", None),
              ("sigma_north_m", "sigma_north", None), ("sigma_east_m", "sigma_east", None),
              ("sigma_heading_rad", "sigma_heading", None),
              ("compass_error_rad", "compass_error", None),
              ("gyro_error_rad_s", "gyro_error", None),
              ("fix_error_north_m", "fix_error_north", None),
              ("fix_error_east_m", "fix_error_east", None), ("flags", "flags", None)]


def merged(samples):
    """(kind, record) in aidnav-smooth's order: (utime, kind, index)."""
    keys = []
    for k, kind in enumerate(aidnav.KINDS):
        a = samples.arrays[kind]
        keys += [(int(t), k, i) for i, t in enumerate(a["utime"])]
    keys.sort()
    for _, k, i in keys:
        kind = aidnav.KINDS[k]
        yield kind, samples.arrays[kind][i]


def feed(nav, kind, r):
    if kind == "attitude":
        return nav.attitude(int(r["utime"]), r["roll"], r["pitch"], r["rate"])
    if kind == "depth":
        return nav.depth(int(r["utime"]), r["depth"])
    if kind == "dvl":
        return nav.dvl(int(r["utime"]), r["velocity"], bool(r["bottom_lock"]))
    if kind == "heading":
        return nav.heading(int(r["utime"]), r["heading"])
    return nav.fix(int(r["utime"]), r["latitude"], r["longitude"], r["depth"], r["slant_range"],
                   r["sigma_north"], r["sigma_east"])


def per_sample(config, samples, store=None):
    nav = aidnav.Navigator(config, store=store)
    for kind, r in merged(samples):
        feed(nav, kind, r)
    filt = nav.finish()
    return nav, filt, nav.smooth()


def tool_nav(tmp, *args):
    out = tmp / "out.lcmlog"
    p = subprocess.run([str(SMOOTH), *map(str, LOGS), "-o", str(out), "--quiet", *map(str, args)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    got = {}
    for ev in lcm.EventLog(str(out)):
        got.setdefault(ev.channel, []).append(aidnav.nav_t.decode(ev.data))
    return got


def assert_same_as_tool(epochs, msgs, what):
    """Every field of every epoch aidnav-smooth wrote, bit for bit (the
    epochs it holds out before the first depth excluded, as it does)."""
    kept = epochs[epochs["depth_known"] == 1]
    assert len(kept) == len(msgs) > 0, (what, len(kept), len(msgs))
    for name, field, scale in NAV_FIELDS:
        mine = kept[field]
        if scale is not None:
            mine = mine / scale
        theirs = np.array([getattr(m, name) for m in msgs], dtype=mine.dtype)
        bad = np.flatnonzero(mine != theirs)
        assert bad.size == 0, (f"{what}.{field}: {bad.size} epochs differ from aidnav-smooth's, "
                               f"first at {bad[0]}: {mine[bad[0]]!r} != {theirs[bad[0]]!r}")
        # bit for bit, not only == (which takes -0.0 for 0.0)
        assert mine.tobytes() == theirs.tobytes(), (what, field)


@pytest.fixture(scope="module")
def fixture_samples():
    s = aidnav.Samples.from_logs(LOGS)
    assert s.skipped == {}
    assert {k: len(a) for k, a in s.arrays.items()} == {
        "attitude": 12000, "depth": 240, "dvl": 1200, "heading": 2400, "fix": 240}
    return s


# ---- bit-identical to aidnav-smooth -------------------------------------------

def test_navigator_is_bit_identical_to_aidnav_smooth_on_the_fixture(tmp_path, fixture_samples):
    got = tool_nav(tmp_path)
    nav, filt, sm = per_sample(None, fixture_samples)
    assert len(filt) == len(sm) == nav.epochs
    assert (filt["depth_known"] == 0).sum() == 3     # held before the first DEPTH sample
    assert_same_as_tool(filt, got["NAV_FILTERED"], "filtered")
    assert_same_as_tool(sm, got["NAV_SMOOTHED"], "smoothed")
    assert np.all(sm["flags"] & 0x100) and not np.any(filt["flags"] & 0x100)


NONDEFAULT = {"model": {"fix_colored_sigma_m": 1.0, "fix_colored_tau_s": 300.0,
                        "compass_colored_sigma_deg": 3.0, "compass_colored_tau_s": 800.0,
                        "compass_white_sigma_deg": 0.5},
              "navigator": {"lever_dvl_m": (0.5, 0.0, 0.3), "gate_reset": 3,
                            "origin_deg": (59.9, 10.7)}}


def test_a_nondefault_config_as_ini_and_as_dict_matches_aidnav_smooth(tmp_path, fixture_samples):
    cfg = aidnav.Config(NONDEFAULT)
    ini = tmp_path / "nav.ini"
    ini.write_text(cfg.ini())
    assert aidnav.Config(ini).ini() == cfg.ini() and aidnav.Config(ini).hash == cfg.hash
    assert cfg.hash != aidnav.Config().hash
    got = tool_nav(tmp_path, "--config", ini)
    r = aidnav.run_batch(ini, fixture_samples, smooth=True)
    assert_same_as_tool(r.filtered, got["NAV_FILTERED"], "filtered")
    assert_same_as_tool(r.smoothed, got["NAV_SMOOTHED"], "smoothed")


def test_print_config_loads_and_prints_back(tmp_path):
    text = subprocess.run([str(SMOOTH), "--print-config"], capture_output=True, text=True,
                          check=True).stdout
    f = tmp_path / "default.ini"
    f.write_text(text)
    assert aidnav.Config(f).ini() == text == aidnav.Config().ini()
    keys = aidnav.Config.keys()
    assert len(keys) == len(re.findall(r"^\w+ = ", text, re.M))
    assert ("model", "compass_white_sigma_deg", "compass white noise, 1 sigma") in keys


# ---- batch = per sample ---------------------------------------------------------

def test_batch_equals_the_per_sample_path(tmp_path, fixture_samples):
    nav, filt, sm = per_sample(NONDEFAULT, fixture_samples)
    r = aidnav.run_batch(NONDEFAULT, fixture_samples, smooth=True)
    assert r.segments == 1 and r.samples == len(fixture_samples) and r.refused == {}
    assert r.filtered.tobytes() == filt.tobytes()
    assert r.smoothed.tobytes() == sm.tobytes()
    assert r.loglik == nav.loglik
    assert r.counters == nav.counters
    # the file store and the likelihood-only sink give the same numbers
    rf = aidnav.run_batch(NONDEFAULT, fixture_samples, smooth=True, store=tmp_path / "st")
    assert rf.smoothed.tobytes() == sm.tobytes() and rf.loglik == nav.loglik
    assert (tmp_path / "st").stat().st_size == 256 + 300 * nav.counters["steps"]
    ri = aidnav.run_batch(NONDEFAULT, fixture_samples, smooth=True, filtered=False)
    assert ri.filtered is None and ri.smoothed.tobytes() == sm.tobytes()
    rl = aidnav.run_batch(NONDEFAULT, fixture_samples, epochs=False)
    assert rl.filtered is None and rl.smoothed is None and rl.loglik == nav.loglik
    # per-sample with the file store too
    nav2, filt2, sm2 = per_sample(NONDEFAULT, fixture_samples, store=tmp_path / "st2")
    assert sm2.tobytes() == sm.tobytes() and nav2.loglik == nav.loglik
    # the last filtered epoch is solution()
    sol = nav.solution()
    assert all(np.asarray(sol[f]).tobytes() == np.asarray(filt[-1][f]).tobytes()
               for f in aidnav.EPOCH_DTYPE.names)


def test_batch_sorts_arrays_out_of_time_order(fixture_samples):
    a = fixture_samples.arrays
    rng = np.random.default_rng(3)
    perm = {k: rng.permutation(len(a[k])) for k in aidnav.KINDS}
    shuffled = aidnav.Samples(**{k: a[k][perm[k]] for k in aidnav.KINDS})
    r0 = aidnav.run_batch(None, fixture_samples, epochs=False)
    r1 = aidnav.run_batch(None, shuffled, epochs=False)
    assert r1.loglik == r0.loglik
    # a dict of columns is taken as well
    cols = {k: {f: a[k][f] for f in a[k].dtype.names} for k in aidnav.KINDS}
    assert aidnav.run_batch(None, cols, epochs=False).loglik == r0.loglik


# ---- log-likelihood -----------------------------------------------------------------

def _g(x):
    """MODEL.md §5: x - 3/2 + 2 exp(-x) - exp(-2x)/2 (series below 0.1)."""
    if x >= 0.1:
        return x - 1.5 + 2 * math.exp(-x) - 0.5 * math.exp(-2 * x)
    return sum((-1) ** n * (2 - 2 ** (n - 1)) * x ** n / math.factorial(n) for n in range(3, 30))


def _model(fk, sig, n_steps):
    """The joint Gaussian of every measurement of the static case below, as
    ONE covariance (no filter): the error states of every step from the model
    of MODEL.md §4-§5 with the defaults of §9, measured as §6 says
    (heading: c_psi - dpsi + w; fix: c - dp + w per axis).  Rows: the
    headings of steps 1..N, then per fix after the first north, east."""
    sfc, tf = 1.5, 600.0
    scw, scc, tc = 1.0 * DEG, 2.0 * DEG, 1200.0
    sg, tg = 10.0 * DEG / 3600.0, 3600.0
    q_psi = (0.05 * DEG / 60.0) ** 2
    q_dp = 0.015 ** 2 * 0.2
    dt = 1.0
    eg, ec, ef = -math.expm1(-dt / tg), -math.expm1(-dt / tc), -math.expm1(-dt / tf)
    F = np.eye(7)
    F[3, 3], F[4, 4], F[5, 5], F[6, 6] = 1 - eg, 1 - ec, 1 - ef, 1 - ef
    F[2, 3] = tg * eg
    Q = np.zeros((7, 7))
    Q[0, 0] = Q[1, 1] = q_dp * dt
    Q[3, 3] = sg ** 2 * eg * (2 - eg)
    Q[2, 3] = Q[3, 2] = sg ** 2 * tg * eg ** 2
    Q[2, 2] = q_psi * dt + 2 * sg ** 2 * tg ** 2 * _g(dt / tg)
    Q[4, 4] = scc ** 2 * ec * (2 - ec)
    Q[5, 5] = Q[6, 6] = sfc ** 2 * ef * (2 - ef)
    P0 = np.zeros((7, 7))
    P0[0, 0], P0[1, 1] = sfc ** 2 + sig[0] ** 2, sfc ** 2 + sig[1] ** 2
    P0[0, 5] = P0[5, 0] = P0[1, 6] = P0[6, 1] = sfc ** 2
    P0[5, 5] = P0[6, 6] = sfc ** 2
    P0[2, 2], P0[2, 4], P0[4, 2], P0[4, 4] = scc ** 2 + scw ** 2, scc ** 2, scc ** 2, scc ** 2
    P0[3, 3] = sg ** 2
    # Cov(X_j, X_i) = F^(j-i) Cov(X_i) for j >= i
    N = n_steps + 1
    C = [P0]
    for _ in range(n_steps):
        C.append(F @ C[-1] @ F.T + Q)
    S = np.zeros((7 * N, 7 * N))
    for i in range(N):
        Fp = np.eye(7)
        for j in range(i, N):
            S[7 * j:7 * j + 7, 7 * i:7 * i + 7] = Fp @ C[i]
            S[7 * i:7 * i + 7, 7 * j:7 * j + 7] = (Fp @ C[i]).T
            Fp = F @ Fp
    rows, r = [], []
    for k in range(1, N):
        h = np.zeros(7 * N)
        h[7 * k + 4], h[7 * k + 2] = 1.0, -1.0
        rows.append(h)
        r.append(scw ** 2)
    for k in fk[1:]:
        for ax in range(2):
            h = np.zeros(7 * N)
            h[7 * k + 5 + ax], h[7 * k + ax] = 1.0, -1.0
            rows.append(h)
            r.append(sig[ax] ** 2)
    H = np.array(rows)
    return H @ S @ H.T + np.diag(r)


def _logpdf(z, Cz):
    sign, logdet = np.linalg.slogdet(Cz)
    assert sign > 0
    return -0.5 * (len(z) * math.log(2 * math.pi) + logdet + z @ np.linalg.solve(Cz, z))


def _static_case(seed, n_steps=40, fix_every=5):
    """A vehicle at rest at the origin, heading 0 at the start, all samples at
    whole seconds: the dead reckoning stands still (v = 0 and psi_dot = 0
    exactly: the gyro reads the earth rate), so the 7 error states follow the
    model's discrete transition with k = 0 and every measurement is linear in
    them; the measurements are drawn from their joint Gaussian (_model).
    Returns the samples, the measurement vector and its covariance."""
    rng = np.random.default_rng(seed)
    lat0, lon0 = 60.0 * DEG, 5.0 * DEG
    om = 7.292115e-5
    rate = (om * math.cos(lat0), 0.0, -om * math.sin(lat0))
    t = T0 + np.arange(n_steps + 1, dtype=np.int64) * 1_000_000
    fk = np.arange(0, n_steps + 1, fix_every)
    sig = (0.8, 1.3)
    Cz = _model(fk, sig, n_steps)
    z = rng.multivariate_normal(np.zeros(len(Cz)), Cz)
    # psi_g = the first compass heading (0), p_DR = the first fix (the origin)
    heading = np.concatenate([[0.0], z[:n_steps]])
    zf = np.concatenate([[[0.0, 0.0]], z[n_steps:].reshape(-1, 2)])
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    w = 1 - e2 * math.sin(lat0) ** 2
    RM, RN = a * (1 - e2) / (w * math.sqrt(w)), a / math.sqrt(w)
    samples = aidnav.Samples(
        attitude={"utime": t, "roll": np.zeros(len(t)), "pitch": np.zeros(len(t)),
                  "rate": np.tile(rate, (len(t), 1))},
        dvl={"utime": t, "velocity": np.zeros((len(t), 3))},
        depth={"utime": t, "depth": np.full(len(t), 50.0)},
        heading={"utime": t, "heading": heading},
        fix={"utime": t[fk], "latitude": lat0 + zf[:, 0] / RM,
             "longitude": lon0 + zf[:, 1] / (RN * math.cos(lat0)),
             "sigma_north": np.full(len(fk), sig[0]), "sigma_east": np.full(len(fk), sig[1])})
    # the fix as the core measures it (MODEL.md §8), after the lat/lon rounding
    fx = samples.arrays["fix"]
    zf = np.stack([(fx["latitude"] - lat0) * RM,
                   (fx["longitude"] - lon0) * RN * math.cos(lat0)], 1)
    z = np.concatenate([heading[1:], (zf[1:] - zf[0]).ravel()])
    return samples, z, Cz, n_steps, len(fk) - 1


@pytest.mark.parametrize("seed", [1, 2])
def test_loglik_matches_an_independent_numpy_computation(seed):
    samples, z, Cz, nh, nf = _static_case(seed)
    r = aidnav.run_batch(None, samples, epochs=False)
    ll = r.loglik
    assert (ll.n_heading, ll.n_fix, ll.n_fix_gated, ll.n_fix_init) == (nh, nf, 0, 1)
    want = _logpdf(z, Cz)
    assert ll.total == pytest.approx(want, rel=1e-12)   # measured: 3e-16, 2e-15
    assert ll.total == ll.heading + ll.fix
    # a wrong model is seen: the same data under another compass white sigma
    other = aidnav.run_batch({"compass_white_sigma_deg": 2.0}, samples, epochs=False).loglik
    assert other.total < ll.total - 1.0
    # and the per-update results the sum is made of
    nav = aidnav.Navigator()
    tot = 0.0
    for kind, rec in merged(samples):
        res = feed(nav, kind, rec)
        if kind == "heading" and res.used:
            tot += -0.5 * (math.log(2 * math.pi * res.innovation_var)
                           + res.innovation ** 2 / res.innovation_var)
        elif kind == "fix" and res.accepted and not res.used_for_init:
            Sf = np.array([[res.innovation_cov[0], res.innovation_cov[1]],
                           [res.innovation_cov[1], res.innovation_cov[2]]])
            nu = np.array(res.innovation)
            tot += -0.5 * (2 * math.log(2 * math.pi) + math.log(np.linalg.det(Sf))
                           + nu @ np.linalg.solve(Sf, nu))
    assert tot == pytest.approx(ll.total, rel=1e-12)


def test_gated_fixes_are_excluded_and_counted():
    samples, *_ = _static_case(1, 60)
    assert aidnav.run_batch(None, samples, epochs=False).loglik.n_fix_gated == 0
    fix = samples.arrays["fix"].copy()
    fix["latitude"][4:] += 200.0 / 6.36e6      # 200 m step: every later fix rejected
    s2 = aidnav.Samples(**{**samples.arrays, "fix": fix})
    r0 = aidnav.run_batch({"gate_reset": 1000}, samples, epochs=False).loglik
    r1 = aidnav.run_batch({"gate_reset": 1000}, s2, epochs=False).loglik
    assert r1.n_fix_gated == len(fix) - 4 and r1.n_fix == 3 and r1.n_recoveries == 0
    assert r1.n_fix + r1.n_fix_gated == r0.n_fix
    assert r1.heading == r0.heading             # heading terms before the fixes' effect
    # with recoveries (gate_reset 2): the recovering fixes are gated, counted
    r2 = aidnav.run_batch({"gate_reset": 2}, s2, epochs=False).loglik
    assert r2.n_recoveries >= 1 and r2.n_fix_gated >= 3 * r2.n_recoveries


# ---- errors --------------------------------------------------------------------------

def test_navigator_errors_name_the_sample_and_the_status():
    nav = aidnav.Navigator()
    nav.attitude(T0, 0.0, 0.0, (0, 0, 0))
    with pytest.raises(aidnav.CoreError) as e:
        nav.heading(T0 + 1000, float("nan"))
    assert e.value.kind == "heading" and e.value.index == 0 and e.value.sample == 1
    assert e.value.status_str == "sample field is NaN or infinite"
    assert str(e.value) == (f"heading[0] (sample 1, utime {T0 + 1000}): "
                            "sample field is NaN or infinite")
    nav.heading(T0 + 2000, 0.1)                 # the state was left as it was
    with pytest.raises(aidnav.CoreError, match=r"attitude\[1\] \(sample 3, .*time went backwards"):
        nav.attitude(T0 - 1, 0.0, 0.0, (0, 0, 0))
    with pytest.raises(aidnav.NotInitialised):
        nav.solution()
    with pytest.raises(aidnav.CoreError, match="out of range"):
        nav.attitude(T0 + 3000, 0.0, 2.0, (0, 0, 0))
    nav.fix(T0 + 4000, 1.0, 0.1)
    nav.dvl(T0 + 5000, (1.0, 0.0, 0.0))
    with pytest.raises(aidnav.SegmentEnd, match="max_gap"):
        nav.dvl(T0 + 5000 + 3601_000_000, (1.0, 0.0, 0.0))
    with pytest.raises(aidnav.CoreError, match="out of order"):
        nav.smooth()                            # before finish()
    assert len(nav.finish()) == 1
    nav.close()
    with pytest.raises(ValueError, match="closed"):
        nav.dvl(T0 + 6000, (1.0, 0.0, 0.0))
    with aidnav.Navigator() as n2:
        n2.attitude(T0, 0.0, 0.0, (0, 0, 0))


def test_batch_errors_name_the_callers_index(fixture_samples):
    a = {k: v.copy() for k, v in fixture_samples.arrays.items()}
    a["dvl"]["velocity"][700, 0] = np.inf
    s = aidnav.Samples(**a)
    with pytest.raises(aidnav.CoreError) as e:
        aidnav.run_batch(None, s)
    assert e.value.kind == "dvl" and e.value.index == 700
    assert e.value.utime == int(a["dvl"]["utime"][700])
    assert "sample field is NaN or infinite" in str(e.value) and "dvl[700]" in str(e.value)
    # the index is the caller's when the array had to be sorted
    rev = {**a, "dvl": a["dvl"][::-1].copy()}
    with pytest.raises(aidnav.CoreError) as e:
        aidnav.run_batch(None, aidnav.Samples(**rev))
    assert e.value.index == len(a["dvl"]) - 1 - 700
    # errors="skip": skipped and counted, as aidnav-smooth does
    r = aidnav.run_batch(None, s, errors="skip")
    assert r.refused == {"dvl": (1, 700, "sample field is NaN or infinite")}
    assert r.samples == len(fixture_samples)
    # duplicates are refused by the core
    d = {**a, "heading": np.concatenate([a["heading"][:10], a["heading"][9:]])}
    with pytest.raises(aidnav.CoreError, match=r"heading\[10\].*duplicate"):
        aidnav.run_batch(None, aidnav.Samples(**d))


def test_batch_crosses_a_gap_longer_than_max_gap_into_a_new_segment(fixture_samples):
    a = {k: v.copy() for k, v in fixture_samples.arrays.items()}
    cut = T0 + 0                               # after 120 s everything moves 2 h later
    mid = int(np.median(a["heading"]["utime"]))
    for v in a.values():
        v["utime"][v["utime"] > mid] += 7200_000_000
    r = aidnav.run_batch(None, aidnav.Samples(**a), smooth=True)
    ri = aidnav.run_batch(None, aidnav.Samples(**a), smooth=True, filtered=False)
    assert ri.smoothed.tobytes() == r.smoothed.tobytes()
    assert r.segments == 2 and cut == T0
    seg = r.smoothed["segment"]
    assert set(seg) == {0, 1} and np.all(np.diff(seg.astype(int)) >= 0)
    assert r.loglik.n_fix_init == 2
    assert np.all(r.smoothed["utime"] == r.filtered["utime"])


def test_config_errors_are_one_line(tmp_path):
    f = tmp_path / "bad.ini"
    f.write_text("[model]\ncompass_white_sigma_deg = 99\n")
    with pytest.raises(aidnav.ConfigError) as e:
        aidnav.Navigator(f)
    assert str(e.value).startswith(f"{f}: line 2: [model] compass_white_sigma_deg = 99: outside")
    assert "\n" not in str(e.value)
    with pytest.raises(aidnav.ConfigError, match="unknown key"):
        aidnav.Config({"navigator": {"no_such_key": 1}})
    with pytest.raises(aidnav.ConfigError, match="refuses the combination"):
        aidnav.Config({"max_step_s": 20.0, "gap_min_s": 10.0})
    with pytest.raises(aidnav.ConfigError, match="fix_step_split"):
        aidnav.Config({"smooth": {"fix_step_split": 1}})


def test_key_range_is_the_loaders_own():
    """Config.key_range (smooth_config_key_range) is the range the loader
    enforces: just outside either end it refuses with that range in its
    message, every key of the table has one."""
    keys = [k for s, k, _ in aidnav.Config.keys()]
    assert keys and all(len(aidnav.Config.key_range(k)) == 2 for k in keys)
    with pytest.raises(KeyError):
        aidnav.Config.key_range("no_such_key")
    rng = re.compile(r"plausible range (\S+) \.\. (\S+)")
    checked = 0
    for sec, k, _ in aidnav.Config.keys():
        lo, hi = aidnav.Config.key_range(k)
        if sec != "model":           # the error-model scales: plain numbers
            continue
        for v in (hi * (1 + 1e-6) + 1e-12, lo * (1 - 1e-6) - 1e-12):
            with pytest.raises(aidnav.ConfigError) as e:
                aidnav.Config({sec: {k: v}})
            m = rng.search(str(e.value))
            assert m and float(m.group(1)) == pytest.approx(lo, rel=1e-9) \
                and float(m.group(2)) == pytest.approx(hi, rel=1e-9), (k, str(e.value))
        checked += 1
    assert checked >= 10


# ---- P0 asymmetry (lkf_init) -------------------------------------------------------------

def test_lkf_init_takes_a_numpy_covariance_symmetric_to_rounding():
    rng = np.random.default_rng(7)
    A = rng.normal(size=(7, 7))
    B = np.diag(rng.uniform(0.5, 3.0, 7))
    P0 = A @ B @ A.T + 0.1 * np.eye(7)           # computed: not exactly symmetric
    asym = np.abs(P0 - P0.T).max()
    if asym == 0.0:                              # make sure the case is exercised
        P0[0, 1] = np.nextafter(P0[0, 1], np.inf)
    x, P = aidnav.lkf_init(np.zeros(7), P0)
    assert np.array_equal(P, P.T)
    assert np.allclose(P, 0.5 * (P0 + P0.T), rtol=0, atol=1e-15 * np.abs(P0).max())
    S = 0.5 * (P0 + P0.T)
    _, Ps = aidnav.lkf_init(np.zeros(7), S)
    assert np.array_equal(Ps, S)                # an exactly symmetric P0 as it is
    bad = S.copy()
    bad[2, 5] += 1e-3 * math.sqrt(S[2, 2] * S[5, 5])
    with pytest.raises(aidnav.CoreError) as e:
        aidnav.lkf_init(np.zeros(7), bad)
    assert "matrix not symmetric" in str(e.value)
    with pytest.raises(aidnav.CoreError, match="not positive definite"):
        aidnav.lkf_init(np.zeros(2), np.array([[1.0, 2.0], [2.0, 1.0]]))


# ---- the header examples of lib/ compile and run -------------------------------------------

EXAMPLE_HARNESS = {
    "lkf_cv": r"""
int main(void)
{
    static uint8_t buf[64 * 80];
    aidnav_mem_t m;
    lkf_storage_t st;
    static lkf_rts_t ws;
    double z[64], xs[128];
    int k;
    lkf_status_t r;
    aidnav_mem_init(&m, buf, sizeof buf);
    st = aidnav_mem_storage(&m);
    for (k = 0; k < 64; k++) z[k] = 0.1 * k + 0.05 * ((k * 7919) % 13 - 6) / 6.0;
    r = cv_example(z, 64, &st, &ws, xs);
    if (r != LKF_OK) { printf("status %s\n", lkf_status_str(r)); return 1; }
    printf("%.6f %.6f %.6f\n", xs[2 * 32], xs[2 * 32 + 1], xs[2 * 63 + 1]);
    return 0;
}
""",
}


def header_examples():
    out = []
    for h in sorted((ROOT / "lib").glob("*.h")):
        lines = [re.sub(r"^ \*( {4})?", "", ln) for ln in h.read_text().splitlines()]
        body = None
        for ln in lines:
            m = re.match(r"\s*// EXAMPLE (\w+)", ln)
            if m:
                name, body = m.group(1), []
            elif body is not None and re.match(r"\s*// END EXAMPLE", ln):
                out.append((h.name, name, "\n".join(body)))
                body = None
            elif body is not None:
                body.append(ln)
    return out


def test_every_header_example_compiles_and_runs(tmp_path):
    examples = header_examples()
    assert [(h, n) for h, n, _ in examples] == [("lkf.h", "lkf_cv")]
    lib = os.environ.get("AIDNAV_LIBAIDNAV", str(ROOT / "build" / "libaidnav.a"))
    cc = os.environ.get("CC", "cc")
    for h, name, code in examples:
        src = tmp_path / f"{name}.c"
        src.write_text(f'#include <stdio.h>\n#include "{h}"\n#include "aidnav_store_mem.h"\n\n'
                       f"{code}\n{EXAMPLE_HARNESS[name]}")
        exe = tmp_path / name
        p = subprocess.run([cc, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror",
                            f"-I{ROOT / 'lib'}", str(src), lib, "-lm", "-o", str(exe)],
                           capture_output=True, text=True)
        assert p.returncode == 0, f"{h} example {name} does not compile:\n{p.stderr}"
        p = subprocess.run([str(exe)], capture_output=True, text=True)
        assert p.returncode == 0, p.stdout + p.stderr
        pos, vel, vel_end = map(float, p.stdout.split())
        # z = 0.1 k + small noise: smoothed position ~3.2 at k = 32, velocity
        # ~1 per unit time (the model's 0.1 s step)
        assert abs(pos - 3.2) < 0.2 and abs(vel - 1.0) < 0.3 and abs(vel_end - 1.0) < 0.3
