"""Tests of aidnav-sim (python/aidnav/sim/cli.py, python/aidnav/sim/core.py).

Every log is made here, in a temporary directory, by the real launcher
(build/bin/aidnav-sim, or $AIDNAV_BIN).  Statistical checks use bounds derived
from the sample size (chi-square quantiles at a 1e-6 false-alarm level per
check), never a number typed from a run.
"""
import collections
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
SIM = BIN / "aidnav-sim"
VENV_BIN = ROOT / ".venv" / "bin"
sys.path[:0] = [str(ROOT / "python"), str(ROOT / "build" / "lcmgen" / "python")]

import aidnav  # noqa: E402
from aidnav.sim import core as core  # noqa: E402
import lcm  # noqa: E402

TYPES = {"POSITION_FIX": aidnav.position_fix_t, "ATTITUDE": aidnav.attitude_t,
         "HEADING": aidnav.heading_t, "DVL": aidnav.dvl_t, "DEPTH": aidnav.depth_t,
         "NAV_TRUTH": aidnav.nav_t}
RATE_HZ = {"ATTITUDE": 50, "HEADING": 10, "DVL": 5, "DEPTH": 1, "POSITION_FIX": 1, "NAV_TRUTH": 10}
M = core.ErrorModel()          # the defaults the tool uses
ALPHA = 1e-6                   # false-alarm probability of each statistical check


def run_sim(*args, check=True):
    p = subprocess.run([str(SIM), *map(str, args)], capture_output=True, text=True, timeout=300)
    if check and p.returncode != 0:
        raise AssertionError(f"aidnav-sim {args} exited {p.returncode}: {p.stderr}")
    return p


class Log:
    """All events of a log, decoded with the generated classes (the reference)."""

    def __init__(self, path):
        self.path = path
        self.events = []                 # (eventnum, timestamp, channel, data)
        self.msgs = collections.defaultdict(list)
        self.ts = collections.defaultdict(list)
        for ev in lcm.EventLog(str(path), "r"):
            self.events.append((ev.eventnum, ev.timestamp, ev.channel, ev.data))
            self.msgs[ev.channel].append(TYPES[ev.channel].decode(ev.data))
            self.ts[ev.channel].append(ev.timestamp)

    def field(self, ch, name):
        return np.array([getattr(m, name) for m in self.msgs[ch]])

    def utime(self, ch):
        return self.field(ch, "utime").astype(np.int64)


def var_bounds(n, sigma):
    """Two-sided bounds on the sample variance (mean known, zero) of n iid N(0, sigma^2)."""
    lo, hi = stats.chi2.ppf([ALPHA / 2, 1 - ALPHA / 2], n)
    return sigma ** 2 * lo / n, sigma ** 2 * hi / n


def assert_white(x, sigma, what):
    x = np.asarray(x).ravel()
    v = float(np.mean(x ** 2))
    lo, hi = var_bounds(len(x), sigma)
    assert lo <= v <= hi, f"{what}: rms {math.sqrt(v):.6g}, expected {sigma:.6g} " \
                          f"(bounds {math.sqrt(lo):.6g}..{math.sqrt(hi):.6g}, n={len(x)})"
    # mean: |mean| < z * sigma / sqrt(n)
    z = stats.norm.ppf(1 - ALPHA / 2)
    assert abs(np.mean(x)) < z * sigma / math.sqrt(len(x)), f"{what}: mean {np.mean(x):.3g}"


def assert_markov(c, dt, sigma, tau, what):
    """The innovation c[k+1] - a c[k] of an exact first-order Markov process
    sampled every dt is white with std sigma sqrt(1 - a^2)."""
    a = math.exp(-dt / tau)
    inno = c[1:] - a * c[:-1]
    assert_white(inno, sigma * math.sqrt(1 - a * a), what)


def local_ne(lat_deg, lon_deg, lat0_deg, lon0_deg):
    """docs/MODEL.md §8, written independently of the simulator."""
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    l0 = math.radians(lat0_deg)
    s = math.sin(l0)
    RN = a / math.sqrt(1 - e2 * s * s)
    RM = RN * (1 - e2) / (1 - e2 * s * s)
    dlon = np.radians(lon_deg) - math.radians(lon0_deg)
    dlon = (dlon + np.pi) % (2 * np.pi) - np.pi
    return (np.radians(lat_deg) - l0) * RM, dlon * RN * math.cos(l0)


def wrap_pi(a):
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


@pytest.fixture(scope="module")
def tmp(tmp_path_factory):
    return tmp_path_factory.mktemp("sim")


@pytest.fixture(scope="module")
def paper(tmp):
    """The whole paper run (1600 s), with a declination to check the convention."""
    out = tmp / "paper.lcmlog"
    run_sim("--scenario", "paper", "--seed", 7, "-o", out, "--declination", 5.0)
    return Log(out)


@pytest.fixture(scope="module")
def short(tmp):
    out = tmp / "short.lcmlog"
    run_sim("--scenario", "paper", "--seed", 3, "--duration", 120, "-o", out)
    return out


# ---------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------
def test_list_names_every_scenario_on_one_line():
    p = run_sim("--list")
    lines = p.stdout.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == ["paper", "survey", "dropout"]
    assert all(len(ln.split()) > 3 for ln in lines)


def test_help_exits_0_and_documents_the_model():
    p = run_sim("--help")
    assert "--vessel-log" in p.stdout and "compass_white_deg" in p.stdout and "survey" in p.stdout


@pytest.mark.parametrize("args", [
    [],                                                      # no scenario
    ["--scenario", "nope", "-o", "x.lcmlog"],                # unknown scenario
    ["--scenario", "paper"],                                 # no output
    ["--scenario", "paper", "-o", "x.lcmlog", "--fix-dropout", "10"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--fix-dropout", "10,-5"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--gross-outliers", "1.5"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--set", "nokey=1"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--set", "compass_white_deg=abc"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--duration", "0"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--start", "yesterday"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--seed", "x"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--vessel-log", "x.lcmlog"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--bogus"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--set", "turn_blend_s=0"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--latitude", "91"],
    ["--scenario", "survey", "-o", "x.lcmlog", "--duration", "1e7"],
    # fault options (issue 10)
    ["--scenario", "paper", "-o", "x.lcmlog", "--fix-step", "10,200"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--fix-step", "10,inf,0"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--fix-step", "10,a,0"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--duration", "60", "--fix-step", "60,1,0"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--log-gap", "10,0"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--log-gap", "10"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--duration", "60", "--log-gap", "70,5"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--bad-utime", "NAV_TRUTH,10,max"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--bad-utime", "GYRO,10,max"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--bad-utime", "ATTITUDE,10"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--bad-utime", "ATTITUDE,x,max"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--bad-utime", "ATTITUDE,10,huge"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--bad-utime", "ATTITUDE,10,+30"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--bad-utime", "ATTITUDE,10,+30y"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--bad-utime", "ATTITUDE,10,+0.5us"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--bad-utime", "ATTITUDE,10,9223372036854775808"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--duration", "60", "--bad-utime", "ATTITUDE,1,+106751990d"],   # the sum overflows,
    ["--scenario", "paper", "-o", "x.lcmlog", "--duration", "60", "--log-gap", "40,20",
     "--bad-utime", "DVL,45,max"],                           # nothing left to stamp
    ["--scenario", "paper", "-o", "x.lcmlog", "--duration", "60", "--bad-utime", "DVL,0,max",
     "--clock-zero-first", "DVL"],                            # the same message twice
    ["--scenario", "paper", "-o", "x.lcmlog", "--clock-zero-first", "NAV_TRUTH"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--duration", "0.001"],   # below one 50 Hz step
    ["--scenario", "paper", "-o", "x.lcmlog", "--bad-utime", "DVL,1,max", "--can-dump", "x.log"],
    ["--scenario", "paper", "-o", "x.lcmlog", "--clock-zero-first", "POSITION_FIX",
     "--serial-dump", "x.dump"],
])
def test_bad_usage_exits_2_with_one_line_reason(args, tmp_path):
    p = subprocess.run([str(SIM), *args], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    assert "error:" in p.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "x.lcmlog").exists()


def test_unwritable_output_is_a_one_line_error_not_usage(tmp_path):
    p = run_sim("--scenario", "paper", "--duration", 5, "-o", tmp_path / "no" / "such" / "x.lcmlog",
                check=False)
    assert p.returncode == 1
    assert len(p.stderr.strip().splitlines()) == 1 and "no" in p.stderr


def test_can_and_serial_dumps_are_written_beside_the_log(tmp_path):
    """--can-dump / --serial-dump (the CAN/serial chain's input; the whole
    chain is compared in test_canserial_chain.py): the dumps hold every
    vehicle sample and every fix of the log."""
    log = tmp_path / "m.lcmlog"
    run_sim("--scenario", "paper", "--seed", 2, "--duration", 30, "-o", log, "--quiet",
            "--can-dump", tmp_path / "v.log", "--serial-dump", tmp_path / "s.dump")
    lg = Log(log)
    frames = (tmp_path / "v.log").read_text().splitlines()
    # one frame per heading, DVL and depth sample, three per MRU sample (DBC)
    expect = 3 * len(lg.msgs["ATTITUDE"]) + len(lg.msgs["HEADING"]) + len(lg.msgs["DVL"]) + len(lg.msgs["DEPTH"])
    assert len(frames) == expect
    lines = (tmp_path / "s.dump").read_text().splitlines()
    assert sum(" $PSIMSSB," in ln for ln in lines) == len(lg.msgs["POSITION_FIX"])


def test_a_dump_of_unknown_format_is_a_one_line_error(tmp_path):
    p = run_sim("--scenario", "paper", "--duration", 5, "-o", tmp_path / "m.lcmlog", "--quiet",
                "--can-dump", tmp_path / "v.xyz", check=False)
    assert p.returncode == 3
    assert len(p.stderr.strip().splitlines()) == 1 and "v.xyz" in p.stderr


def test_error_model_defaults_are_those_of_model_md_section_9():
    """The filter's defaults (docs/MODEL.md §9, DESIGN.md's table), so that a
    Monte Carlo of the filter over simulated logs is consistent."""
    assert (M.fix_white_m, M.fix_slant_k, M.fix_colored_m, M.fix_tau_s) == (1.0, 0.006, 1.5, 600.0)
    assert (M.compass_white_deg, M.compass_colored_deg, M.compass_tau_s) == (1.0, 2.0, 1200.0)
    assert (M.gyro_colored_deg_h, M.gyro_tau_s, M.gyro_arw_deg_rth) == (10.0, 3600.0, 0.05)
    assert (M.rp_white_deg, M.dvl_white_m_s, M.depth_white_m) == (0.07, 0.015, 0.1)
    # and the sample intervals the filter's tau_c, tau_mru, tau_dvl assume
    assert {c: 50 // p for c, (p, _) in core.SCHEDULE.items()} == RATE_HZ


# ---------------------------------------------------------------------------
# the log itself
# ---------------------------------------------------------------------------
def test_every_event_decodes_and_counts_match_the_rates(short):
    log = Log(short)
    assert set(log.msgs) == set(TYPES)
    for ch, hz in RATE_HZ.items():
        assert len(log.msgs[ch]) == 120 * hz, ch
        ut = log.utime(ch)
        assert np.all(np.diff(ut) == 1_000_000 // hz), ch          # exact sensor rate
    assert all(m.kind == 3 for m in log.msgs["NAV_TRUTH"])
    start = 1780300800_000_000                                    # 2026-06-01T08:00:00Z
    assert log.utime("NAV_TRUTH")[0] == start


def test_events_are_in_timestamp_order_and_fixes_arrive_late(short):
    log = Log(short)
    ts = np.array([e[1] for e in log.events])
    assert np.all(np.diff(ts) >= 0)
    assert [e[0] for e in log.events] == list(range(len(log.events)))
    for ch in RATE_HZ:
        if ch != "POSITION_FIX":
            assert np.array_equal(np.array(log.ts[ch]), log.utime(ch)), ch   # received at validity
    delay = (np.array(log.ts["POSITION_FIX"]) - log.utime("POSITION_FIX")) * 1e-6
    assert delay.min() >= M.fix_delay_min_s and delay.max() <= M.fix_delay_max_s
    assert np.all(np.diff(np.array(log.ts["POSITION_FIX"])) >= 0)
    # so the log is not in utime order: fix events follow later-utime samples
    ut_in_log_order = np.array([TYPES[e[2]].decode(e[3]).utime for e in log.events])
    assert np.any(np.diff(ut_in_log_order) < -1_500_000)


def test_packer_is_byte_identical_to_generated_encode():
    rng = np.random.default_rng(0)
    for cls in TYPES.values():
        pk = core.LcmPacker(cls)
        a = pk.empty(5)
        for name in cls.__slots__:
            shape = a[name].shape
            if a[name].dtype.kind == "f":
                a[name] = rng.normal(0, 1e3, shape)
            else:
                info = np.iinfo(a[name].dtype)
                hi = 2 if cls.__typenames__[cls.__slots__.index(name)] == "boolean" else info.max
                a[name] = rng.integers(0 if hi == 2 else info.min, hi, shape, dtype=np.int64)
        for row, enc in zip(a, pk.to_bytes_list(a)):
            m = cls()
            for name in cls.__slots__:
                v = row[name]
                setattr(m, name, list(v.tolist()) if np.ndim(v) else v.item())
            if "bottom_lock" in cls.__slots__:
                m.bottom_lock = bool(m.bottom_lock)
            assert m.encode() == enc, cls.__name__


def test_same_seed_same_log_other_seed_other_log(tmp):
    a, b, c = tmp / "d1.lcmlog", tmp / "d2.lcmlog", tmp / "d3.lcmlog"
    run_sim("--scenario", "dropout", "--seed", 11, "--duration", 60, "-o", a)
    run_sim("--scenario", "dropout", "--seed", 11, "--duration", 60, "-o", b)
    run_sim("--scenario", "dropout", "--seed", 12, "--duration", 60, "-o", c)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()


# The simulator generates and writes the mission in chunks (CHUNK_S seconds;
# AIDNAV_SIM_CHUNK_S overrides it for this test).  A mission shorter than the
# default chunk is one chunk, and must give the bytes of the former in-memory
# simulator (STREAM_SHA256); cut into 1 s, 3 s and 7 s chunks (every random
# stream, Gauss-Markov state, integral, delayed fix and fault carried across
# the boundaries) it must give the same bytes again, faults and vessel log
# included.
STREAM_ARGS = ["--scenario", "dropout", "--seed", 21, "--duration", 250.37,
               "--gross-outliers", 0.1, "--fix-dropout", "30.5,12", "--dvl-loss", "100,20.5",
               "--compass-step", "120,3", "--fix-step", "130.5,2,-1", "--log-gap", "40.2,3.3",
               "--log-gap", "41,7", "--bad-utime", "POSITION_FIX,60,+599s",
               "--bad-utime", "ATTITUDE,10,max", "--clock-zero-first", "DVL",
               "--set", "fix_delay_max_s=9", "--quiet"]
# sha256 of (vehicle log, vessel log, faults json) of STREAM_ARGS as written by
# the whole-mission simulator before it streamed (commit 1f61a08): the
# streaming one must write the same bytes.  (A deliberate change of the model
# changes these; say so in its commit.)
STREAM_SHA256 = {
    "plane": ("2c56b22ab3e2a9cef1629628f800316e1c5a3606451841012b51794bddf2adaa",
              "fd6f54954f67d2eefa3943acfaf01d6cde1ff468de457c8072aeaddc5a35830b",
              "b655c9097503d0864bb76480e317ac6dfc0447c3180325784fb420b98e717f72"),
    "ellipsoid": ("0caa5178889d258287998b86e3897b8c47259663c6ecf36af5f49b64d295bcea",
                  "86fb84bdfadb965a1a5016f36f3b6473cc122447870433ab3e345f3fd7c8af1a",
                  "b655c9097503d0864bb76480e317ac6dfc0447c3180325784fb420b98e717f72"),
}


@pytest.mark.parametrize("geodesy,chunks", [("plane", ("1", "7")), ("ellipsoid", ("3",))])
def test_chunked_generation_gives_the_same_bytes_as_one_chunk(tmp_path, monkeypatch, geodesy, chunks):
    from aidnav.sim import cli as aidnav_sim   # in-process: the same main() as the command, without its start-up
    assert 250.37 < core.CHUNK_S
    outs = {}
    for chunk in ("600",) + chunks:
        d = tmp_path / chunk
        d.mkdir()
        files = [d / "veh.lcmlog", d / "ves.lcmlog", d / "faults.json"]
        monkeypatch.setenv("AIDNAV_SIM_CHUNK_S", chunk)
        assert aidnav_sim.main([*map(str, STREAM_ARGS), "--geodesy", geodesy, "-o", str(files[0]),
                                "--vessel-log", str(files[1]), "--faults-json", str(files[2])]) == 0
        outs[chunk] = [f.read_bytes() for f in files]
    import hashlib
    assert tuple(hashlib.sha256(b).hexdigest() for b in outs["600"]) == STREAM_SHA256[geodesy]
    ves = Log(tmp_path / "600" / "ves.lcmlog")
    late = ves.utime("POSITION_FIX") // 10 ** 6 + 1 < np.array(ves.ts["POSITION_FIX"]) // 10 ** 6
    assert late.any()              # fixes that arrive chunks after their own (1 s chunks)
    for chunk in chunks:
        for name, a, b in zip(("vehicle log", "vessel log", "faults json"), outs["600"], outs[chunk]):
            assert a == b, f"{name}: {chunk} s chunks differ from one chunk"


def test_chunk_size_variable_is_checked(tmp_path):
    p = subprocess.run([str(SIM), "--scenario", "paper", "--duration", "5", "-o", str(tmp_path / "x.lcmlog")],
                       capture_output=True, text=True, env=dict(os.environ, AIDNAV_SIM_CHUNK_S="0.5"))
    assert p.returncode == 2 and "AIDNAV_SIM_CHUNK_S" in p.stderr.strip().splitlines()[-1]


def test_a_vessel_log_without_fixes_is_an_empty_log_not_a_traceback(tmp_path):
    # regression: writing the vessel log took min() over no events
    veh, ves, js = tmp_path / "veh.lcmlog", tmp_path / "ves.lcmlog", tmp_path / "f.json"
    run_sim("--scenario", "paper", "--duration", 30, "--fix-dropout", "0,60", "-o", veh,
            "--vessel-log", ves, "--faults-json", js)
    assert ves.exists() and ves.stat().st_size == 0
    assert len(Log(veh).msgs["NAV_TRUTH"]) == 300
    assert json.loads(js.read_text())["written"]["POSITION_FIX"] == 0


def test_vessel_log_takes_exactly_the_fixes(tmp, short):
    main, vessel = tmp / "veh.lcmlog", tmp / "ves.lcmlog"
    run_sim("--scenario", "paper", "--seed", 3, "--duration", 120, "-o", main, "--vessel-log", vessel)
    both, m, v = Log(short), Log(main), Log(vessel)
    assert "POSITION_FIX" not in m.msgs and set(v.msgs) == {"POSITION_FIX"}
    key = lambda log: sorted((e[1], e[2], e[3]) for e in log.events)  # noqa: E731
    assert key(m) + key(v) != [] and sorted(key(m) + key(v)) == key(both)


def test_lcm_logplayer_replays_the_log_onto_a_file_provider(short, tmp):
    """The real lcm-logplayer reads the log and republishes every message (no
    network: the destination is LCM's file:// provider, which writes a log)."""
    out = tmp / "replayed.lcmlog"
    p = subprocess.run([str(VENV_BIN / "lcm-logplayer"), "-s", "50", "-l", f"file://{out}?mode=w",
                        str(short)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    orig = [(e[2], e[3]) for e in Log(short).events]
    again = [(e[2], e[3]) for e in Log(out).events]
    assert again == orig
    # and lcm-logfilter (same tool family) extracts channels from it
    filt = tmp / "fixes_only.lcmlog"
    p = subprocess.run([str(VENV_BIN / "lcm-logfilter"), "-c", "POSITION_FIX", str(short), str(filt)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert len(Log(filt).events) == 120


# ---------------------------------------------------------------------------
# truth versus sensors (the paper run, 1600 s)
# ---------------------------------------------------------------------------
def _truth_at(log, ch, names):
    """Truth fields at the utimes of channel ch (these fall on the truth grid)."""
    ut_t = log.utime("NAV_TRUTH")
    idx = np.searchsorted(ut_t, log.utime(ch))
    assert np.array_equal(ut_t[idx], log.utime(ch)), ch
    return [log.field("NAV_TRUTH", n)[idx] for n in names]


def test_compass_is_magnetic_with_white_plus_colored_error(paper):
    (hdg, cerr) = _truth_at(paper, "HEADING", ["heading_rad", "compass_error_rad"])
    meas_true = paper.field("HEADING", "heading_rad") + math.radians(5.0)  # true = magnetic + decl
    assert np.all((paper.field("HEADING", "heading_rad") >= 0) & (paper.field("HEADING", "heading_rad") < 2 * np.pi))
    err = wrap_pi(meas_true - hdg)
    # the measured minus true heading = colored (in NAV_TRUTH) + white
    assert_white(err - cerr, math.radians(M.compass_white_deg), "compass white")
    assert_markov(cerr, 0.1, math.radians(M.compass_colored_deg), M.compass_tau_s, "compass colored")
    # first differences of the total error: var = 2 s_w^2 + 2 s_c^2 (1 - a); the
    # differences are MA(1) with lag-1 correlation ~ -1/2, so Var(sample var) = 3 var^2 / n
    d = np.diff(err)
    a = math.exp(-0.1 / M.compass_tau_s)
    v = 2 * math.radians(M.compass_white_deg) ** 2 + 2 * math.radians(M.compass_colored_deg) ** 2 * (1 - a)
    z = stats.norm.ppf(1 - ALPHA / 2)
    assert abs(np.mean(d ** 2) - v) < z * v * math.sqrt(3 / len(d))


def test_roll_pitch_and_depth_have_their_white_errors(paper):
    ut_a = paper.utime("ATTITUDE")
    ut_t = paper.utime("NAV_TRUTH")
    idx = np.searchsorted(ut_a, ut_t)
    assert np.array_equal(ut_a[idx], ut_t)
    rp = math.radians(M.rp_white_deg)
    assert_white(paper.field("ATTITUDE", "roll_rad")[idx] - paper.field("NAV_TRUTH", "roll_rad"), rp, "roll")
    assert_white(paper.field("ATTITUDE", "pitch_rad")[idx] - paper.field("NAV_TRUTH", "pitch_rad"), rp, "pitch")
    (d,) = _truth_at(paper, "DEPTH", ["depth_m"])
    assert_white(paper.field("DEPTH", "depth_m") - d, M.depth_white_m, "depth")


def test_dvl_measures_body_velocity_over_ground_with_white_error(paper):
    n, e, dep, r, p, y = (paper.field("NAV_TRUTH", k) for k in
                          ("north_m", "east_m", "depth_m", "roll_rad", "pitch_rad", "heading_rad"))
    ut_t, ut_d = paper.utime("NAV_TRUTH"), paper.utime("DVL")
    i = np.searchsorted(ut_t, ut_d)
    ok = (i > 0) & (i < len(ut_t) - 1)
    i = i[ok]
    dt = (ut_t[i + 1] - ut_t[i - 1]) * 1e-6
    v = [(q[i + 1] - q[i - 1]) / dt for q in (n, e, dep)]     # NED velocity, central differences
    # body = R_nb^T v with R_nb = Rz(y) Ry(p) Rx(r), built as matrices here
    cy, sy, cp, sp, cr, sr = np.cos(y[i]), np.sin(y[i]), np.cos(p[i]), np.sin(p[i]), np.cos(r[i]), np.sin(r[i])
    R = np.empty((len(i), 3, 3))
    R[:, 0] = np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], 1)
    R[:, 1] = np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], 1)
    R[:, 2] = np.stack([-sp, cp * sr, cp * cr], 1)
    vb = np.einsum("kji,kj->ki", R, np.stack(v, 1))
    meas = np.array([m.velocity_m_s for m in paper.msgs["DVL"]])[ok]
    assert all(m.bottom_lock for m in paper.msgs["DVL"])
    assert abs(np.mean(vb[:, 0]) - 2.1) < 0.05                 # forward at the scenario speed
    assert_white(meas - vb, M.dvl_white_m_s, "dvl")


def test_fixes_have_reported_white_sigma_plus_colored_error(paper):
    lat0 = paper.msgs["NAV_TRUTH"][0].origin_latitude_deg
    lon0 = paper.msgs["NAV_TRUTH"][0].origin_longitude_deg
    fn, fe = local_ne(paper.field("POSITION_FIX", "latitude_deg"),
                      paper.field("POSITION_FIX", "longitude_deg"), lat0, lon0)
    tn, te, cn, ce, d = _truth_at(paper, "POSITION_FIX",
                                  ["north_m", "east_m", "fix_error_north_m", "fix_error_east_m", "depth_m"])
    slant = paper.field("POSITION_FIX", "slant_range_m")
    sig_n, sig_e = paper.field("POSITION_FIX", "sigma_north_m"), paper.field("POSITION_FIX", "sigma_east_m")
    expect = np.sqrt(M.fix_white_m ** 2 + (M.fix_slant_k * slant) ** 2)
    assert np.allclose(sig_n, expect, rtol=1e-12) and np.allclose(sig_e, expect, rtol=1e-12)
    assert np.all(slant > d) and np.all(slant >= d - M.transducer_depth_m)
    # vessel within the configured horizontal range of the vehicle
    horiz = np.sqrt(slant ** 2 - (d - M.transducer_depth_m) ** 2)
    assert horiz.min() >= M.vessel_range_min_m - 1e-6 and horiz.max() <= M.vessel_range_max_m + 1e-6
    assert np.allclose(paper.field("POSITION_FIX", "depth_m"), d)
    assert_white(np.concatenate([(fn - tn - cn) / sig_n, (fe - te - ce) / sig_e]), 1.0, "fix white")
    for k in ("fix_error_north_m", "fix_error_east_m"):
        assert_markov(paper.field("NAV_TRUTH", k), 0.1, M.fix_colored_m, M.fix_tau_s, k)


def test_paper_hipap_sigma_grows_with_depth(paper):
    d = paper.field("POSITION_FIX", "depth_m")
    s = paper.field("POSITION_FIX", "sigma_north_m")
    assert d[0] == pytest.approx(100.0, abs=1.0) and d[-1] == pytest.approx(400.0, abs=1.0)
    assert np.all(np.diff(d) >= 0)
    assert s[-100:].mean() > 1.7 * s[:100].mean()              # 0.006 * slant: ~1.3 m -> ~2.6 m
    assert stats.spearmanr(d, s).statistic > 0.9


def test_paper_runs_east_at_2_1_and_turns_45_deg_at_800_s(paper):
    t = (paper.utime("NAV_TRUTH") - paper.utime("NAV_TRUTH")[0]) * 1e-6
    h = np.degrees(np.unwrap(paper.field("NAV_TRUTH", "heading_rad")))
    wobble = M.yaw_amp_deg * math.sqrt(2 * 2)                  # max of the two-tone yaw oscillation
    assert np.all(np.abs(h[t < 800.0] - 90.0) <= wobble + 1e-9)
    t_turn = 800.0 + 45.0 / M.turn_rate_deg_s + M.turn_blend_s
    assert np.all(np.abs(h[t >= t_turn] - 45.0) <= wobble + 1e-9)
    assert h[np.searchsorted(t, 810.0)] < 80.0                # turning, at the finite rate
    rate = np.diff(h) / np.diff(t)
    assert np.max(np.abs(rate)) < M.turn_rate_deg_s + 0.1
    n, e = paper.field("NAV_TRUTH", "north_m"), paper.field("NAV_TRUTH", "east_m")
    i800 = np.searchsorted(t, 800.0)
    assert e[i800] == pytest.approx(2.1 * 800.0, rel=1e-3) and abs(n[i800]) < 2.0
    # local north/east agree with lat/lon by MODEL.md §8 around the stated origin
    m0 = paper.msgs["NAV_TRUTH"][0]
    ln, le = local_ne(paper.field("NAV_TRUTH", "latitude_deg"), paper.field("NAV_TRUTH", "longitude_deg"),
                      m0.origin_latitude_deg, m0.origin_longitude_deg)
    assert np.allclose(ln, n, atol=1e-6) and np.allclose(le, e, atol=1e-6)


def test_mru_rates_include_earth_rate_and_the_gyro_error(paper):
    """Integrate the heading rate from the MRU rates as MODEL.md §3 does; the
    heading change minus the true one must equal the integral of NAV_TRUTH's
    gyro error, up to the angle random walk (and without the earth-rate
    compensation it would be off by degrees)."""
    ut_a = paper.utime("ATTITUDE")
    ut_t = paper.utime("NAV_TRUTH")
    t_a, t_t = (ut_a - ut_a[0]) * 1e-6, (ut_t - ut_a[0]) * 1e-6
    w = np.array([m.rate_rad_s for m in paper.msgs["ATTITUDE"]])
    roll, pitch = paper.field("ATTITUDE", "roll_rad"), paper.field("ATTITUDE", "pitch_rad")
    psi = np.interp(t_a, t_t, np.unwrap(paper.field("NAV_TRUTH", "heading_rad")))
    lat = np.radians(np.interp(t_a, t_t, paper.field("NAV_TRUTH", "latitude_deg")))
    vn = np.interp(t_a, t_t, np.gradient(paper.field("NAV_TRUTH", "north_m"), t_t))
    ve = np.interp(t_a, t_t, np.gradient(paper.field("NAV_TRUTH", "east_m"), t_t))
    h = -np.interp(t_a, t_t, paper.field("NAV_TRUTH", "depth_m"))
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    RN = a / np.sqrt(1 - e2 * np.sin(lat) ** 2)
    RM = RN * (1 - e2) / (1 - e2 * np.sin(lat) ** 2)
    Om = 7.292115e-5

    def psi_dot(with_earth):
        wn = np.stack([Om * np.cos(lat) * with_earth + ve / (RN + h), -vn / (RM + h),
                       -Om * np.sin(lat) * with_earth - ve * np.tan(lat) / (RN + h)], 1)
        cy, sy, cp, sp, cr, sr = np.cos(psi), np.sin(psi), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
        R = np.empty((len(t_a), 3, 3))
        R[:, 0] = np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], 1)
        R[:, 1] = np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], 1)
        R[:, 2] = np.stack([-sp, cp * sr, cp * cr], 1)
        wnb = w - np.einsum("kji,kj->ki", R, wn)
        return (wnb[:, 1] * np.sin(roll) + wnb[:, 2] * np.cos(roll)) / np.cos(pitch)

    true_change = psi[-1] - psi[0]
    bg_int = np.trapezoid(np.interp(t_a, t_t, paper.field("NAV_TRUTH", "gyro_error_rad_s")), t_a)
    resid = np.trapezoid(psi_dot(1.0), t_a) - true_change - bg_int
    T = t_a[-1] - t_a[0]
    q_psi = math.radians(M.gyro_arw_deg_rth) ** 2 / 3600.0
    z = stats.norm.ppf(1 - ALPHA / 2)
    # ARW, plus the roll/pitch white noise entering through the projection
    # (|w| * sigma_rp per sample, integrated as a random walk)
    rp_part = math.radians(M.rp_white_deg) * np.max(np.abs(w)) * (t_a[1] - t_a[0]) * math.sqrt(len(t_a))
    bound = z * (math.sqrt(q_psi * T) + rp_part)
    assert abs(resid) < bound, (resid, bound)
    assert abs(bg_int) > 10 * bound                             # the gyro error is really there
    no_earth = np.trapezoid(psi_dot(0.0), t_a) - true_change - bg_int
    assert abs(no_earth) > 10 * bound                           # ~ Omega sin(L) T = 0.1 rad
    assert_markov(paper.field("NAV_TRUTH", "gyro_error_rad_s"), 0.1,
                  math.radians(M.gyro_colored_deg_h) / 3600, M.gyro_tau_s, "gyro colored")


def test_markov_generator_is_stationary_from_the_start():
    """Many independent chains: the variance at any step is sigma^2."""
    rng = np.random.default_rng(5)
    c = core.markov1(rng, 50, 7.0, 2.0, 30.0, size=20000)
    for k in (0, 10, 49):
        assert_white(c[:, k], 2.0, f"step {k}")
    # lag-one correlation from independent chains: E[c0 c1] = a s^2, Var(c0 c1) = (1 + a^2) s^4
    a = math.exp(-7.0 / 30.0)
    r = np.mean(c[:, 0] * c[:, 1]) / 4.0
    z = stats.norm.ppf(1 - ALPHA / 2)
    assert abs(r - a) < z * math.sqrt((1 + a * a) / 20000)


# ---------------------------------------------------------------------------
# options and scenarios
# ---------------------------------------------------------------------------
def test_dropout_has_no_fixes_in_the_gap_and_3_percent_outliers(tmp, paper):
    out = tmp / "dropout.lcmlog"
    run_sim("--scenario", "dropout", "--seed", 7, "-o", out, "--declination", 5.0)
    d = Log(out)
    t = (d.utime("POSITION_FIX") - d.utime("NAV_TRUTH")[0]) * 1e-6
    assert not np.any((t >= 850.0) & (t < 1450.0))
    assert len(t) == 1600 - 600
    gap = (np.array([(m.flags & core.TRUTH_F_NO_FIX) != 0 for m in d.msgs["NAV_TRUTH"]]))
    tt = (d.utime("NAV_TRUTH") - d.utime("NAV_TRUTH")[0]) * 1e-6
    assert np.array_equal(gap, (tt >= 850.0) & (tt < 1450.0))
    # the random streams are per component: with the same seed the dropout run
    # has the paper run's fixes, except the outliers
    pf = {m.utime: m for m in paper.msgs["POSITION_FIX"]}
    lat0 = d.msgs["NAV_TRUTH"][0].origin_latitude_deg
    lon0 = d.msgs["NAV_TRUTH"][0].origin_longitude_deg
    moved = []
    for m in d.msgs["POSITION_FIX"]:
        p = pf[m.utime]
        n1, e1 = local_ne(np.array(m.latitude_deg), np.array(m.longitude_deg), lat0, lon0)
        n0, e0 = local_ne(np.array(p.latitude_deg), np.array(p.longitude_deg), lat0, lon0)
        dist = float(np.hypot(n1 - n0, e1 - e0))
        if dist > 1e-6:
            moved.append(dist)
    assert len(moved) == round(0.03 * len(t))
    assert min(moved) >= M.outlier_min_m - 1e-6 and max(moved) <= M.outlier_max_m + 1e-6
    for ch in ("ATTITUDE", "HEADING", "DVL", "DEPTH"):
        assert [m.encode() for m in d.msgs[ch]] == [m.encode() for m in paper.msgs[ch]], ch


def test_dvl_loss_clears_bottom_lock_in_the_window(tmp):
    out = tmp / "dvlloss.lcmlog"
    run_sim("--scenario", "paper", "--duration", 100, "--dvl-loss", "20,30", "--dvl-loss", "70,5", "-o", out)
    log = Log(out)
    t = (log.utime("DVL") - log.utime("NAV_TRUTH")[0]) * 1e-6
    lost = ((t >= 20) & (t < 50)) | ((t >= 70) & (t < 75))
    lock = log.field("DVL", "bottom_lock").astype(bool)
    assert np.array_equal(lock, ~lost)
    v = np.array([m.velocity_m_s for m in log.msgs["DVL"]])
    assert np.all(np.abs(v[~lost, 0] - 2.1) < 0.2)
    assert np.std(v[lost, 0]) > 10 * M.dvl_white_m_s           # garbage, not a velocity
    tt = (log.utime("NAV_TRUTH") - log.utime("NAV_TRUTH")[0]) * 1e-6
    flag = np.array([(m.flags & core.TRUTH_F_NO_BOTTOM_LOCK) != 0 for m in log.msgs["NAV_TRUTH"]])
    assert np.array_equal(flag, ((tt >= 20) & (tt < 50)) | ((tt >= 70) & (tt < 75)))


def test_compass_step_adds_a_bias_from_its_time(tmp):
    a, b = tmp / "nostep.lcmlog", tmp / "step.lcmlog"
    run_sim("--scenario", "paper", "--duration", 60, "--seed", 2, "-o", a)
    run_sim("--scenario", "paper", "--duration", 60, "--seed", 2, "-o", b, "--compass-step", "30,4")
    la, lb = Log(a), Log(b)
    t = (la.utime("HEADING") - la.utime("HEADING")[0]) * 1e-6
    dh = np.degrees(wrap_pi(lb.field("HEADING", "heading_rad") - la.field("HEADING", "heading_rad")))
    assert np.allclose(dh[t < 30], 0.0, atol=1e-9) and np.allclose(dh[t >= 30], 4.0, atol=1e-9)
    ce = np.degrees(lb.field("NAV_TRUTH", "compass_error_rad") - la.field("NAV_TRUTH", "compass_error_rad"))
    tt = (la.utime("NAV_TRUTH") - la.utime("NAV_TRUTH")[0]) * 1e-6
    assert np.allclose(ce[tt >= 30], 4.0) and np.allclose(ce[tt < 30], 0.0)


def test_gross_outliers_and_start_options(tmp):
    out = tmp / "outl.lcmlog"
    run_sim("--scenario", "paper", "--duration", 200, "--gross-outliers", "0.1", "--outlier-size", "60,70",
            "--start", "2025-01-02T03:04:05Z", "--latitude", "10", "--longitude", "-20", "-o", out)
    log = Log(out)
    assert log.utime("NAV_TRUTH")[0] == 1735787045_000_000
    m0 = log.msgs["NAV_TRUTH"][0]
    assert (m0.origin_latitude_deg, m0.origin_longitude_deg, m0.latitude_deg) == (10.0, -20.0, 10.0)
    fn, fe = local_ne(log.field("POSITION_FIX", "latitude_deg"), log.field("POSITION_FIX", "longitude_deg"), 10, -20)
    tn, te, cn, ce = _truth_at(log, "POSITION_FIX", ["north_m", "east_m", "fix_error_north_m", "fix_error_east_m"])
    r = np.hypot(fn - tn - cn, fe - te - ce)
    big = r > 30.0                                              # white sigma here is < 2 m
    assert big.sum() == 20 and np.all(r[big] < 70 + 10)


def test_survey_is_a_lawnmower_with_opposite_neighbours_30_min_apart(tmp):
    out = tmp / "survey.lcmlog"
    run_sim("--scenario", "survey", "--seed", 1, "--duration", 10000, "-o", out)
    log = Log(out)
    t = (log.utime("NAV_TRUTH") - log.utime("NAV_TRUTH")[0]) * 1e-6
    h = np.degrees(log.field("NAV_TRUTH", "heading_rad"))
    n, e, d = (log.field("NAV_TRUTH", k) for k in ("north_m", "east_m", "depth_m"))
    assert np.all(np.abs(d - 300.0) < 10.0)
    # straight runs: heading within 1 deg of 090 or 270
    east_w = np.abs(h - 90.0) < 1.0
    west_w = np.abs(h - 270.0) < 1.0
    lines = []
    for mask, direction in ((east_w, 1), (west_w, -1)):
        edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(int), [0]))))
        for s, f in zip(edges[::2], edges[1::2]):
            length = abs(e[f - 1] - e[s])
            if length > 500.0 and f < len(t) - 1:              # skip the unfinished last line
                lines.append(dict(dir=direction, s=s, f=f, north=np.median(n[s:f]), length=length))
    assert len(lines) >= 9
    for ln in lines:
        assert ln["length"] >= 1000.0
        assert np.ptp(n[ln["s"]:ln["f"]]) < 2.0                 # straight
    lines.sort(key=lambda ln: ln["north"])
    gaps = []
    for a, b in zip(lines, lines[1:]):
        if b["north"] - a["north"] > 150.0:                     # not neighbours (line not run yet)
            continue
        assert b["north"] - a["north"] > 50.0
        assert a["dir"] == -b["dir"], "neighbouring lines must run in opposite directions"
        lo = max(e[a["s"]:a["f"]].min(), e[b["s"]:b["f"]].min())
        hi = min(e[a["s"]:a["f"]].max(), e[b["s"]:b["f"]].max())
        assert hi - lo >= 1000.0
        x = np.linspace(lo, hi, 200)

        def t_at(ln):
            ee, tt = e[ln["s"]:ln["f"]], t[ln["s"]:ln["f"]]
            o = np.argsort(ee)
            return np.interp(x, ee[o], tt[o])
        gaps.append(np.min(np.abs(t_at(a) - t_at(b))))
    assert len(gaps) >= 5
    assert min(gaps) >= 1800.0, gaps


def test_survey_plan_keeps_neighbours_30_min_apart_for_a_day():
    """The plan for 24 h (geometry only; the log check above runs on 10000 s)."""
    plan = core.make_plan("survey", core.ErrorModel(), 86400.0)
    by_line = {ln["line"]: ln for ln in plan.lines}
    assert plan.lines[-1]["t_end_s"] >= 86400.0
    line_s = 1500.0 / plan.speed_m_s
    done = [k for k, ln in by_line.items() if ln["t_end_s"] <= 86400.0]
    checked = 0
    for k in done:
        if k + 1 in by_line and by_line[k + 1]["t_end_s"] <= 86400.0:
            a, b = by_line[k], by_line[k + 1]
            assert a["direction"] == -b["direction"]
            # passage times at the same point differ by |t_a - t_b| -/+ up to one line time
            assert abs(a["t_start_s"] - b["t_start_s"]) - line_s >= 1800.0
            checked += 1
    assert checked >= 80


def test_ellipsoid_geodesy_differs_from_the_plane_by_the_flat_frame_error(tmp, paper):
    out = tmp / "ellipsoid.lcmlog"
    run_sim("--scenario", "paper", "--seed", 7, "--declination", 5.0, "--geodesy", "ellipsoid", "-o", out)
    log = Log(out)
    m0 = log.msgs["NAV_TRUTH"][0]
    n, e = log.field("NAV_TRUTH", "north_m"), log.field("NAV_TRUTH", "east_m")
    ln, le = local_ne(log.field("NAV_TRUTH", "latitude_deg"), log.field("NAV_TRUTH", "longitude_deg"),
                      m0.origin_latitude_deg, m0.origin_longitude_deg)
    assert np.allclose(ln, n, atol=1e-6) and np.allclose(le, e, atol=1e-6)
    # Radii at the current latitude and height h = -depth instead of at the
    # origin: to first order the §8 frame stretches each step by
    #   dn = dN depth / R_M,   de = dE (depth / R_N + tan(lat0) north / R_M)
    pn, pe, pd = (paper.field("NAV_TRUTH", k) for k in ("north_m", "east_m", "depth_m"))
    lat0 = math.radians(m0.origin_latitude_deg)
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    RN = a / math.sqrt(1 - e2 * math.sin(lat0) ** 2)
    RM = RN * (1 - e2) / (1 - e2 * math.sin(lat0) ** 2)
    mid = lambda x: 0.5 * (x[1:] + x[:-1])  # noqa: E731
    exp_n = np.sum(np.diff(pn) * mid(pd) / RM)
    exp_e = np.sum(np.diff(pe) * (mid(pd) / RN + math.tan(lat0) * mid(pn) / RM))
    dn, de = n[-1] - pn[-1], e[-1] - pe[-1]
    assert dn == pytest.approx(exp_n, rel=0.05, abs=0.005) and de == pytest.approx(exp_e, rel=0.05, abs=0.005)
    assert math.hypot(dn, de) > 0.1
    assert [m.encode() for m in log.msgs["HEADING"]] == [m.encode() for m in paper.msgs["HEADING"]]


# ---------------------------------------------------------------------------
# faults (issue 10): each option does exactly what it says, NAV_TRUTH intact
# ---------------------------------------------------------------------------
START_US = 1780300800000000          # the default --start, 2026-06-01T08:00:00Z


@pytest.fixture(scope="module")
def clean60(tmp):
    """The no-fault run the fault runs are compared with (seed 4, 60 s)."""
    veh, ves = tmp / "clean60.lcmlog", tmp / "clean60f.lcmlog"
    run_sim("--scenario", "paper", "--seed", 4, "--duration", 60, "-o", veh, "--vessel-log", ves)
    return Log(veh), Log(ves)


def faulted60(tmp, name, *fault):
    veh, ves, js = tmp / f"{name}.lcmlog", tmp / f"{name}f.lcmlog", tmp / f"{name}.json"
    p = run_sim("--scenario", "paper", "--seed", 4, "--duration", 60, "-o", veh, "--vessel-log", ves,
                "--faults-json", js, *fault)
    return Log(veh), Log(ves), json.loads(js.read_text()), p.stderr


def events_of(log, ch):
    """(timestamp, data) of every event of channel ch, in log order."""
    return [(e[1], e[3]) for e in log.events if e[2] == ch]


def assert_truth_intact(veh, clean_veh):
    assert events_of(veh, "NAV_TRUTH") == events_of(clean_veh, "NAV_TRUTH")
    assert len(veh.msgs["NAV_TRUTH"]) == 60 * RATE_HZ["NAV_TRUTH"]


def ne_offset(lat, lon, h, lat_ref, lon_ref):
    """North/east metres from (lat_ref, lon_ref) to (lat, lon), first order with
    the WGS-84 radii at the reference point and height h (independent of the
    simulator's pymap3d conversion)."""
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    s = np.sin(np.radians(lat_ref))
    RN = a / np.sqrt(1 - e2 * s * s)
    RM = RN * (1 - e2) / (1 - e2 * s * s)
    return (np.radians(lat - lat_ref) * (RM + h),
            np.radians(lon - lon_ref) * (RN + h) * np.cos(np.radians(lat_ref)))


def test_fix_step_moves_exactly_the_fixes_from_t_by_the_step_in_metres(tmp, clean60):
    cveh, cves = clean60
    veh, ves, js, err = faulted60(tmp, "step", "--fix-step", "25,200,-30")
    t = (cves.utime("POSITION_FIX") - START_US) / 1e6
    assert np.array_equal(ves.utime("POSITION_FIX"), cves.utime("POSITION_FIX"))
    assert ves.ts["POSITION_FIX"] == cves.ts["POSITION_FIX"]
    before, after = t < 25, t >= 25
    assert before.sum() == 25 and after.sum() == 35
    f = {k: ves.field("POSITION_FIX", k) for k in ("latitude_deg", "longitude_deg", "depth_m")}
    c = {k: cves.field("POSITION_FIX", k) for k in ("latitude_deg", "longitude_deg", "depth_m")}
    assert np.array_equal(f["latitude_deg"][before], c["latitude_deg"][before])
    assert np.array_equal(f["longitude_deg"][before], c["longitude_deg"][before])
    dn, de = ne_offset(f["latitude_deg"][after], f["longitude_deg"][after], -c["depth_m"][after],
                       c["latitude_deg"][after], c["longitude_deg"][after])
    assert np.allclose(dn, 200.0, atol=0.01) and np.allclose(de, -30.0, atol=0.01), (dn, de)
    assert np.array_equal(f["depth_m"], c["depth_m"])
    for k in ("sigma_north_m", "slant_range_m"):
        assert np.array_equal(ves.field("POSITION_FIX", k), cves.field("POSITION_FIX", k))
    assert [e[1:] for e in veh.events] == [e[1:] for e in cveh.events]   # vehicle log untouched
    assert_truth_intact(veh, cveh)
    (fj,) = js["faults"]
    assert fj["fault"] == "fix-step" and fj["messages"] == 35 and fj["first_utime"] == START_US + 25_000_000
    assert "fault fix-step: 200 m north, -30 m east added to 35 POSITION_FIX from 25 s" in err


def test_log_gap_removes_every_message_in_the_window_from_both_logs(tmp, clean60):
    cveh, cves = clean60
    veh, ves, js, err = faulted60(tmp, "gap", "--log-gap", "20.5,10")
    lo, hi = START_US + 20_500_000, START_US + 30_500_000
    removed = {}
    for lg, clg in ((veh, cveh), (ves, cves)):
        for ch in clg.msgs:
            if ch == "NAV_TRUTH":
                continue
            u = clg.utime(ch)
            inside = (u >= lo) & (u < hi)
            kept = [ev for ev, i in zip(events_of(clg, ch), inside) if not i]
            assert events_of(lg, ch) == kept, ch          # exactly the others, in order
            assert not ((lg.utime(ch) >= lo) & (lg.utime(ch) < hi)).any()
            removed[ch] = int(inside.sum())
    # the counts follow from the rates and phases (SCHEDULE): 10 s of each
    assert removed == {"ATTITUDE": 500, "HEADING": 100, "DVL": 50, "DEPTH": 10, "POSITION_FIX": 10}
    assert_truth_intact(veh, cveh)
    (fj,) = js["faults"]
    assert fj["removed"] == removed and (fj["start_utime"], fj["end_utime"]) == (lo, hi)
    assert js["written"]["ATTITUDE"] == 3000 - 500
    assert "fault log-gap: [20.5, 30.5) s, removed 670 messages" in err and "NAV_TRUTH kept" in err


@pytest.mark.parametrize("channel,value,expect", [
    ("ATTITUDE", "+30d", lambda u: u + 30 * 86400 * 10 ** 6),
    ("HEADING", "-2h", lambda u: u - 2 * 3600 * 10 ** 6),
    ("DVL", "+599s", lambda u: u + 599 * 10 ** 6),
    ("POSITION_FIX", "max", lambda u: 2 ** 63 - 1),
    ("DEPTH", "min", lambda u: -2 ** 63),
    ("ATTITUDE", "zero", lambda u: 0),
    ("HEADING", "1234567", lambda u: 1234567),
])
def test_bad_utime_restamps_exactly_one_message_and_its_event(tmp, clean60, channel, value, expect):
    cveh, cves = clean60
    veh, ves, js, err = faulted60(tmp, f"bad-{channel}-{value}", "--bad-utime", f"{channel},10.01,{value}")
    lg, clg = (ves, cves) if channel == "POSITION_FIX" else (veh, cveh)
    cu = clg.utime(channel)
    i = int(np.flatnonzero(cu >= START_US + 10_010_000)[0])     # the first at or after 10.01 s
    new = expect(int(cu[i]))
    u = lg.utime(channel)
    assert len(u) == len(cu)
    diff = np.flatnonzero(u != cu)
    assert diff.tolist() == [i] and u[i] == new
    ts, cts = lg.ts[channel], clg.ts[channel]
    assert [k for k in range(len(ts)) if ts[k] != cts[k]] == [i] and ts[i] == new
    # only the utime differs, and the event stays at its place in the log
    m, cm = lg.msgs[channel][i], clg.msgs[channel][i]
    m.utime = cm.utime
    assert m.encode() == cm.encode()
    assert [e[2] for e in lg.events] == [e[2] for e in clg.events]
    # every other channel of both logs untouched
    for a, b in ((veh, cveh), (ves, cves)):
        for ch in b.msgs:
            if ch != channel:
                assert events_of(a, ch) == events_of(b, ch), ch
    assert_truth_intact(veh, cveh)
    (fj,) = js["faults"]
    assert (fj["channel"], fj["index"], fj["true_utime"], fj["utime"]) == (channel, i, int(cu[i]), new)
    assert f"fault bad-utime: {channel} message {i} " in err


@pytest.mark.parametrize("channel", ["POSITION_FIX", "ATTITUDE", "DVL"])
def test_clock_zero_first_zeroes_the_first_message_only(tmp, clean60, channel):
    cveh, cves = clean60
    veh, ves, js, err = faulted60(tmp, f"zero-{channel}", "--clock-zero-first", channel)
    lg, clg = (ves, cves) if channel == "POSITION_FIX" else (veh, cveh)
    u, cu = lg.utime(channel), clg.utime(channel)
    assert u[0] == 0 and cu[0] > 0 and np.array_equal(u[1:], cu[1:])
    assert lg.ts[channel] == clg.ts[channel]              # the logger's stamps are right
    m = lg.msgs[channel][0]
    m.utime = int(cu[0])
    assert m.encode() == clg.msgs[channel][0].encode()
    for a, b in ((veh, cveh), (ves, cves)):
        for ch in b.msgs:
            if ch != channel:
                assert events_of(a, ch) == events_of(b, ch), ch
    assert_truth_intact(veh, cveh)
    assert js["faults"][0]["fault"] == "clock-zero-first" and js["faults"][0]["index"] == 0
    assert f"fault clock-zero-first: {channel} message 0 " in err


def test_faults_are_reported_unless_quiet_and_a_clean_run_says_none(tmp, clean60):
    out, js = tmp / "q.lcmlog", tmp / "q.json"
    p = run_sim("--scenario", "paper", "--seed", 4, "--duration", 60, "-o", out, "--quiet",
                "--log-gap", "5,5", "--faults-json", js)
    assert p.stderr == "" and json.loads(js.read_text())["faults"][0]["fault"] == "log-gap"
    p = run_sim("--scenario", "paper", "--seed", 4, "--duration", 60, "-o", out, "--faults-json", js)
    assert "fault" not in p.stderr and json.loads(js.read_text())["faults"] == []
    # and a no-fault run is the same log as before the options existed
    assert [e[1:] for e in Log(out).events] == sorted([e[1:] for e in clean60[0].events + clean60[1].events],
                                                      key=lambda e: (e[0], core.CHANNEL_ORDER.index(e[1])))


def test_log_gap_and_fix_step_carry_over_into_the_dumps(tmp_path):
    log = tmp_path / "m.lcmlog"
    run_sim("--scenario", "paper", "--seed", 2, "--duration", 30, "-o", log, "--quiet",
            "--log-gap", "10,5", "--fix-step", "20,50,0",
            "--can-dump", tmp_path / "v.log", "--serial-dump", tmp_path / "s.dump")
    lg = Log(log)
    assert len(lg.msgs["ATTITUDE"]) == 1500 - 250
    frames = (tmp_path / "v.log").read_text().splitlines()
    assert len(frames) == (3 * len(lg.msgs["ATTITUDE"]) + len(lg.msgs["HEADING"]) + len(lg.msgs["DVL"])
                           + len(lg.msgs["DEPTH"]))
    lines = (tmp_path / "s.dump").read_text().splitlines()
    assert sum(" $PSIMSSB," in ln for ln in lines) == len(lg.msgs["POSITION_FIX"]) == 25
