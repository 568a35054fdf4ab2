"""aidnav-smooth-oracle (the C++/Eigen oracle behind aidnav-smooth's own log
reader, merge and configuration code) against aidnav-smooth (the C core),
epoch by epoch on simulated `paper` missions, and aidnav-montecarlo
--core both.

Tolerances (the issue's): same utimes; north/east within 1e-5 m, heading
within 1e-7 rad, sigmas within 1e-6 relative.  Measured on the two 300-s
paper missions below (seeds 3 and 5, the second with gross outliers, a DVL
loss, a fix dropout, two logs, lever arms and declination), filtered and
smoothed:
    north <= 4e-9 m, east <= 2.1e-7 m, heading <= 1.1e-10 rad,
    sigma north <= 3e-10, sigma east <= 1.4e-13, sigma heading <= 2e-9 rel,
    compass error <= 1.1e-10 rad, gyro error <= 1.2e-13 rad/s,
    fix errors <= 1.4e-7 m; depth, roll, pitch, origin: identical;
    latitude/longitude: within the north/east difference.
The along-track (east) difference is the largest; it is already ~1e-8 m at
the second step (before any fix update) and reaches ~1e-7 m by 300 s.  It is not the float32
DR increments of MODEL.md §5 alone: the oracle with --float-increments
moves by <= 1e-8 m (measured below).  The in-process comparison of the two
cores (tests/oracle/test_oracle.cpp, 12 450 steps) shows the same orders
(2.4e-7 m, 5e-8 relative).  The tolerances are >= 45x (position), >= 900x
(heading) and >= 500x (sigmas) above the measured differences.

Flags: equal at every epoch, the initialisation step included (it is no
propagate-only step, lib/aidnav.h).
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
sys.path[:0] = [str(ROOT / "python"), str(ROOT / "build" / "lcmgen" / "python")]

import aidnav  # noqa: E402
from aidnav.report import navlog as nl  # noqa: E402

SMOOTH = BIN / "aidnav-smooth"
ORACLE = BIN / "aidnav-smooth-oracle"
SIM = BIN / "aidnav-sim"

TOL_POS = 1e-5          # m
TOL_HEADING = 1e-7      # rad
TOL_SIGMA_REL = 1e-6
TOL_COMPASS = 1e-7      # rad (as the heading)
TOL_GYRO = 1e-9         # rad/s (a heading of 1e-7 rad over 100 s)
F_PROPAGATE_ONLY = 1 << 7
F_SMOOTHED = 1 << 8
F_NO_BOTTOM_LOCK, F_FIX_REJECTED, F_NO_FIX = 1 << 0, 1 << 2, 1 << 5

CONFIG = """\
[navigator]
declination_deg = 2.5
lever_dvl_m = 0.8,0.1,0.4
lever_transponder_m = -1.2,0.0,-0.6
"""


def run(args, check=True, ok=(0,)):
    """ok: the exit statuses that count as success (aidnav-smooth: 3 when it
    wrote its outputs from an input with faults it lists; the oracle tool has
    no such status)."""
    p = subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=600)
    if check and p.returncode not in ok:
        raise AssertionError(f"{args} exited {p.returncode}: {p.stderr}")
    return p


def read_nav(path):
    log = nl.read_logs([str(path)], ["NAV_FILTERED", "NAV_SMOOTHED"])
    assert not log.bad and not log.refused, (log.bad, log.refused)
    return {ch: nl.decode(log, ch, aidnav.nav_t) for ch in ("NAV_FILTERED", "NAV_SMOOTHED")}


def differences(a, b):
    """Largest per-epoch differences of two programs' NAV_* arrays (same utimes assumed)."""
    d = {}
    for f in ("north_m", "east_m", "depth_m", "roll_rad", "pitch_rad", "fix_error_north_m",
              "fix_error_east_m", "compass_error_rad", "gyro_error_rad_s", "origin_latitude_deg",
              "origin_longitude_deg"):
        d[f] = float(np.max(np.abs(a[f] - b[f])))
    d["heading_rad"] = float(np.max(np.abs(nl.wrap_pi(a["heading_rad"] - b["heading_rad"]))))
    for f in ("sigma_north_m", "sigma_east_m", "sigma_heading_rad"):
        d[f] = float(np.max(np.abs(a[f] - b[f]) / b[f]))
    # latitude/longitude in metres (the conversion of each program, MODEL.md §8)
    lat0 = math.radians(float(b["origin_latitude_deg"][0]))
    rm, rn = nl.radii(lat0)
    d["lat_m"] = float(np.max(np.abs(np.radians(a["latitude_deg"] - b["latitude_deg"])) * rm))
    d["lon_m"] = float(np.max(np.abs(np.radians(a["longitude_deg"] - b["longitude_deg"])) * rn * math.cos(lat0)))
    return d


def violations(a, b):
    """What breaks the tolerances, as readable lines (empty: the programs agree)."""
    if len(a) != len(b) or not np.array_equal(a["utime"], b["utime"]):
        return [f"epochs differ: {len(a)} vs {len(b)}"]
    d = differences(a, b)
    bounds = {"north_m": TOL_POS, "east_m": TOL_POS, "lat_m": TOL_POS, "lon_m": TOL_POS,
              "fix_error_north_m": TOL_POS, "fix_error_east_m": TOL_POS, "heading_rad": TOL_HEADING,
              "compass_error_rad": TOL_COMPASS, "gyro_error_rad_s": TOL_GYRO,
              "sigma_north_m": TOL_SIGMA_REL, "sigma_east_m": TOL_SIGMA_REL,
              "sigma_heading_rad": TOL_SIGMA_REL, "depth_m": 0.0, "roll_rad": 0.0, "pitch_rad": 0.0,
              "origin_latitude_deg": 0.0, "origin_longitude_deg": 0.0}
    return [f"{k}: {d[k]:.3e} > {v:g}" for k, v in bounds.items() if not d[k] <= v]


@pytest.fixture(scope="module")
def missions(tmp_path_factory):
    """Two 300-s paper missions through both programs: a plain one (one log),
    and one with outliers, a DVL loss, a fix dropout, a separate vessel log
    and a configuration with lever arms and declination."""
    d = tmp_path_factory.mktemp("oracle-smooth")
    out = {}
    run([SIM, "--scenario", "paper", "--seed", 3, "--duration", 300, "-o", d / "plain.lcmlog", "--quiet"])
    (d / "arms.ini").write_text(CONFIG)
    run([SIM, "--scenario", "paper", "--seed", 5, "--duration", 300, "-o", d / "hard.lcmlog",
         "--vessel-log", d / "hard-vessel.lcmlog", "--gross-outliers", 0.05, "--dvl-loss", "100,20",
         "--fix-dropout", "150,30", "--declination", 2.5, "--quiet"])
    cases = {"plain": ([d / "plain.lcmlog"], []),
             "hard": ([d / "hard.lcmlog", d / "hard-vessel.lcmlog"], ["--config", d / "arms.ini"])}
    for name, (logs, extra) in cases.items():
        run([SMOOTH, *logs, "-o", d / f"{name}-c.lcmlog", "--quiet", *extra], ok=(0, 3))
        p = run([ORACLE, *logs, "-o", d / f"{name}-oracle.lcmlog", "--quiet", *extra])
        assert p.stderr == ""
        out[name] = (read_nav(d / f"{name}-c.lcmlog"), read_nav(d / f"{name}-oracle.lcmlog"), logs, extra)
    out["dir"] = d
    return out


@pytest.mark.parametrize("case", ["plain", "hard"])
@pytest.mark.parametrize("channel", ["NAV_FILTERED", "NAV_SMOOTHED"])
def test_c_core_and_oracle_agree_per_epoch(missions, case, channel):
    c, o, _, _ = missions[case]
    a, b = c[channel], o[channel]
    # 300 s of 10 Hz headings, less the 3 before the first DEPTH sample (held out)
    assert len(a) == 2997, f"{len(a)} epochs (300 s of 10 Hz headings expected)"
    assert np.array_equal(a["utime"], b["utime"]), "the epochs differ"
    bad = violations(a, b)
    assert not bad, f"{case} {channel}: " + "; ".join(bad)


@pytest.mark.parametrize("channel", ["NAV_FILTERED", "NAV_SMOOTHED"])
def test_flags_agree_at_every_epoch(missions, channel):
    for case in ("plain", "hard"):
        c, o, _, _ = missions[case]
        a, b = c[channel]["flags"], o[channel]["flags"]
        diff = np.flatnonzero(a != b)
        assert list(diff) == [], f"{case}: flags differ at epochs {diff[:10]}"
        assert not a[0] & F_PROPAGATE_ONLY      # the initialisation is no propagate-only step
        want = F_SMOOTHED if channel == "NAV_SMOOTHED" else 0
        assert np.all(b & F_SMOOTHED == want)


def test_the_hard_mission_exercises_the_gate_the_lock_loss_and_the_dropout(missions):
    """Otherwise the agreement above would not cover those paths."""
    _, o, _, _ = missions["hard"]
    f = o["NAV_FILTERED"]["flags"]
    assert np.count_nonzero(f & F_FIX_REJECTED) >= 5
    assert np.count_nonzero(f & F_NO_BOTTOM_LOCK) >= 150          # 20 s at 10 Hz
    assert np.count_nonzero(f & F_NO_FIX) >= 150                  # 30 s dropout - 10 s timeout
    c, _, _, _ = missions["hard"]
    n = c["NAV_FILTERED"]
    # held values that change (their equality above is not that of constants)
    # (depth: the dive from 100 m to about 143 m; the bound of 50 m once
    # counted the 0 m written before the first DEPTH sample, now held out)
    assert np.ptp(n["roll_rad"]) > 0.005 and np.ptp(n["depth_m"]) > 20


def test_the_comparison_detects_a_different_model(missions):
    """The check can fail: the oracle with another compass white noise
    (1.0 -> 1.01 deg) breaks the tolerances."""
    d = missions["dir"]
    _, _, logs, _ = missions["plain"]
    (d / "other.ini").write_text("[model]\ncompass_white_sigma_deg = 1.01\n")
    run([ORACLE, *logs, "-o", d / "other.lcmlog", "--quiet", "--config", d / "other.ini"])
    other = read_nav(d / "other.lcmlog")
    c, _, _, _ = missions["plain"]
    bad = violations(c["NAV_SMOOTHED"], other["NAV_SMOOTHED"])
    assert any(b.startswith("sigma_heading_rad") for b in bad), bad
    assert any(b.startswith(("north_m", "east_m")) for b in bad), bad


def test_float_increments_change_the_oracle_by_far_less_than_the_tolerance(missions):
    d = missions["dir"]
    _, o, logs, _ = missions["plain"]
    run([ORACLE, *logs, "-o", d / "float.lcmlog", "--quiet", "--float-increments"])
    f = read_nav(d / "float.lcmlog")
    for ch in ("NAV_FILTERED", "NAV_SMOOTHED"):
        dd = differences(f[ch], o[ch])
        print(ch, {k: dd[k] for k in ("north_m", "east_m", "heading_rad")})
        # measured (filtered): 9.1e-10 m north, 9.9e-9 m east, 9.3e-12 rad.  Until
        # issue 14 it was 6e-12 m: GCC 12.2 had folded the oracle's float round
        # trip away, so --float-increments rounded nothing.
        assert max(dd["north_m"], dd["east_m"]) < 5e-8 and dd["heading_rad"] < 1e-10, dd


# ---------------------------------------------------------------------------
# bad input: the shared code's one-line errors, under the program's name
# ---------------------------------------------------------------------------
def both(args):
    a = run([SMOOTH, *args], check=False)
    b = run([ORACLE, *args], check=False)
    return a, b


def test_missing_log_is_the_same_one_line_error(tmp_path):
    a, b = both([tmp_path / "nope.lcmlog", "-o", tmp_path / "x.lcmlog"])
    assert a.returncode == b.returncode == 1
    assert b.stderr.count("\n") == 1
    assert b.stderr.replace("aidnav-smooth-oracle:", "aidnav-smooth:") == a.stderr
    assert not (tmp_path / "x.lcmlog").exists() and not (tmp_path / "x.lcmlog.partial").exists()


def test_bad_config_is_the_same_one_line_error(missions, tmp_path):
    _, _, logs, _ = missions["plain"]
    (tmp_path / "bad.ini").write_text("[model]\ncompass_white_sigma_deg = 1\nno_such_key = 3\n")
    a, b = both([*logs, "-o", tmp_path / "x.lcmlog", "--config", tmp_path / "bad.ini"])
    assert a.returncode == b.returncode == 1
    assert b.stderr.count("\n") == 1 and "line 3" in b.stderr
    assert b.stderr.replace("aidnav-smooth-oracle:", "aidnav-smooth:") == a.stderr


def test_log_without_fixes_is_the_same_one_line_error(missions, tmp_path):
    d = missions["dir"]
    a, b = both([d / "hard.lcmlog", "-o", tmp_path / "x.lcmlog", "--quiet"])   # vessel log left out
    assert a.returncode == b.returncode == 1
    assert "has no POSITION_FIX" in b.stderr and b.stderr.count("\n") == 1
    assert b.stderr.replace("aidnav-smooth-oracle:", "aidnav-smooth:") == a.stderr


def test_corrupt_span_is_reported_once_skipped_and_the_rest_agrees(missions, tmp_path):
    _, _, logs, _ = missions["plain"]
    raw = bytearray(pathlib.Path(logs[0]).read_bytes())
    raw[1_000_000:1_000_040] = b"\xff" * 40
    bad = tmp_path / "damaged.lcmlog"
    bad.write_bytes(bytes(raw))
    a = run([SMOOTH, bad, "-o", tmp_path / "c.lcmlog", "--quiet"], ok=(3,))
    b = run([ORACLE, bad, "-o", tmp_path / "o.lcmlog", "--quiet"])
    # once, not once per pass; aidnav-smooth adds its one-line verdict (exit 3)
    verdict = [ln for ln in a.stderr.splitlines() if "(exit 3)" in ln]
    assert len(verdict) == 1 and "1 corrupt span skipped" in verdict[0]
    assert b.stderr == "".join(ln + "\n" for ln in a.stderr.splitlines() if ln not in verdict)
    assert b.stderr.count("\n") == 1
    assert "byte " in b.stderr and "skipped" in b.stderr
    c, o = read_nav(tmp_path / "c.lcmlog"), read_nav(tmp_path / "o.lcmlog")
    for ch in ("NAV_FILTERED", "NAV_SMOOTHED"):
        assert len(o[ch]) > 2900
        assert not violations(c[ch], o[ch])


def test_usage(tmp_path):
    p = run([ORACLE, "--help"])
    assert "usage: aidnav-smooth-oracle" in p.stdout and "Exit status" in p.stdout
    for args in ([tmp_path / "x.lcmlog"], ["-o", tmp_path / "x.lcmlog"], ["--bogus"]):
        p = run([ORACLE, *args], check=False)
        assert p.returncode == 2 and p.stderr.startswith("aidnav-smooth-oracle: ")
    assert run([ORACLE, "--print-config"]).stdout == run([SMOOTH, "--print-config"]).stdout


# ---------------------------------------------------------------------------
# aidnav-montecarlo --core both
# ---------------------------------------------------------------------------
def test_montecarlo_core_both_reports_both_cores_and_their_agreement(tmp_path):
    d = tmp_path / "mc"
    p = run([BIN / "aidnav-montecarlo", "--scenario", "paper", "--runs", 3, "--duration", 300,
             "--core", "both", "--out", d, "--quiet"])
    s = json.loads((d / "montecarlo.json").read_text())
    assert s["cores"] == ["c", "oracle"] and s["note"] is None
    md = (d / "montecarlo.md").read_text()
    for core in ("c", "oracle"):
        for sol in ("filtered", "smoothed"):
            for ax in ("north", "east", "heading"):
                row = f"| {core} | {sol} | {ax} |"
                assert row in p.stdout and row in md
    assert (d / "montecarlo.png").read_bytes()[:4] == b"\x89PNG"
    ag = s["core_agreement"]
    for sol in ("filtered", "smoothed"):
        a = ag[sol]
        assert a["epochs_compared"] == 3 * 2997 and a["seeds_with_different_epochs"] == []
        w = a["max_difference"]
        assert w["north_m"] <= TOL_POS and w["east_m"] <= TOL_POS and w["heading_rad"] <= TOL_HEADING, w
        assert max(w["sigma_north_rel"], w["sigma_east_rel"], w["sigma_heading_rel"]) <= TOL_SIGMA_REL, w
        assert w["north_m"] > 0 and w["east_m"] > 0      # two programs really ran
        assert a["within_tolerance"] is True
        # the statistics follow: the same to far better than their standard errors
        for ax, u in (("north", "m"), ("east", "m"), ("heading", "deg")):
            x, y = s["stats"]["c"][sol][ax], s["stats"]["oracle"][sol][ax]
            assert x[f"rms_error_{u}"] == pytest.approx(y[f"rms_error_{u}"], rel=1e-6)
            assert x["mean_nees"] == pytest.approx(y["mean_nees"], rel=1e-4)
    assert "C core vs oracle" in p.stdout


def test_montecarlo_core_oracle_alone(tmp_path):
    d = tmp_path / "mc"
    p = run([BIN / "aidnav-montecarlo", "--scenario", "paper", "--runs", 2, "--duration", 60,
             "--core", "oracle", "--out", d, "--quiet"])
    s = json.loads((d / "montecarlo.json").read_text())
    assert s["cores"] == ["oracle"] and s["core_agreement"] is None
    assert "| oracle | smoothed | north |" in p.stdout and "| c |" not in p.stdout


# ---------------------------------------------------------------------------
# faults: a fix step (gate recoveries) and a logger outage (a data gap), the
# inflation records of docs/MODEL.md §5a, through both programs
# ---------------------------------------------------------------------------
F_RECOVERY, F_GAP = 1 << 4, 1 << 9


def edit_log(src, dst, drop=None, fix_step=None):
    """Copy an LCM log: without the events whose message utime is in
    drop = (start, end) s after the first event (every channel: a logger
    outage), and with fix_step = (time, metres) added north to every
    POSITION_FIX from that time on (a re-surveyed transponder)."""
    import lcm
    import struct
    evs = list(lcm.EventLog(str(src), "r"))
    t0 = min(e.timestamp for e in evs)
    out = lcm.EventLog(str(dst), "w", overwrite=True)
    for e in evs:
        data = e.data
        ut = struct.unpack(">q", data[8:16])[0]          # every aidnav message starts with utime
        if drop and t0 + drop[0] * 1e6 <= ut < t0 + drop[1] * 1e6:
            continue
        if fix_step and e.channel == "POSITION_FIX" and ut >= t0 + fix_step[0] * 1e6:
            m = aidnav.position_fix_t.decode(data)
            rm, _ = nl.radii(math.radians(m.latitude_deg))
            m.latitude_deg += math.degrees(fix_step[1] / rm)
            data = m.encode()
        out.write_event(e.timestamp, e.channel, data)
    out.close()


@pytest.fixture(scope="module")
def faults(missions):
    d = missions["dir"]
    plain = d / "plain.lcmlog"
    edit_log(plain, d / "fixstep.lcmlog", fix_step=(150.0, 30.0))
    edit_log(plain, d / "gap.lcmlog", drop=(100.0, 220.0))
    out = {}
    for name in ("fixstep", "gap"):
        run([SMOOTH, d / f"{name}.lcmlog", "-o", d / f"{name}-c.lcmlog", "--quiet"], ok=(3,))
        run([ORACLE, d / f"{name}.lcmlog", "-o", d / f"{name}-oracle.lcmlog", "--quiet"])
        out[name] = (read_nav(d / f"{name}-c.lcmlog"), read_nav(d / f"{name}-oracle.lcmlog"))
    return out


@pytest.mark.parametrize("case", ["fixstep", "gap"])
@pytest.mark.parametrize("channel", ["NAV_FILTERED", "NAV_SMOOTHED"])
def test_c_core_and_oracle_agree_per_epoch_through_faults(faults, case, channel):
    c, o = faults[case]
    a, b = c[channel], o[channel]
    assert len(a) == len(b) and np.array_equal(a["utime"], b["utime"]), \
        f"epochs differ: C {len(a)}, oracle {len(b)}"
    assert np.all(np.diff(b["utime"]) > 0), "the oracle's epochs are not one per time"
    bad = violations(a, b)
    assert not bad, f"{case} {channel}: " + "; ".join(bad)


@pytest.mark.parametrize("case", ["fixstep", "gap"])
def test_flags_agree_through_faults(faults, case):
    """Smoothed and filtered: the core's flags equal everywhere, the union of
    an epoch's records (MODEL.md §5a).  Not compared: bits 10 and 16-23,
    aidnav-smooth's own (fix step judged, segment), and NO_FIX / NO_ATTITUDE
    (0x20, 0x40: status flags from timeouts MODEL.md does not define, which
    the oracle does not make; the step across the gap has both)."""
    c, o = faults[case]
    s = o["NAV_SMOOTHED"]["flags"]
    core = 0x3FF & ~0x60
    assert list(np.flatnonzero((c["NAV_SMOOTHED"]["flags"] & core) != s)) == []
    infl = (s & (F_RECOVERY | F_GAP)) != 0
    if case == "fixstep":
        assert np.count_nonzero(s & F_RECOVERY) >= 1
    else:
        assert np.count_nonzero(s & F_GAP) == 1
        t = o["NAV_SMOOTHED"]["utime"]
        t0 = t[0]
        assert not np.any((t > t0 + 101e6) & (t < t0 + 219e6)), "an epoch inside the outage"
    fa, fb = c["NAV_FILTERED"]["flags"] & core, o["NAV_FILTERED"]["flags"]
    assert np.count_nonzero(infl) >= 1
    assert list(np.flatnonzero(fa != fb)) == []
