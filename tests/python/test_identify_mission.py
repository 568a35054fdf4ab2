"""Tests of aidnav-identify mission (python/aidnav/identify/mission*.py).

Two short `survey` missions with the acceptance's non-default sensor
parameters (fix colored 1.0 m / 300 s, compass colored 3 deg / 800 s,
compass white 0.5 deg), made here by the real aidnav-sim.  The keys not
identified in a test are given their true values through --config, so the
test checks the estimator, not the effect of a misspecified model.  The
20-seed, 4-hour acceptance is `make identify-montecarlo` (docs/IDENTIFY.md).
"""
import configparser
import json
import math
import os
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = pathlib.Path(os.environ.get("AIDNAV_BIN", ROOT / "build" / "bin"))
SIM = BIN / "aidnav-sim"
IDENTIFY = BIN / "aidnav-identify"
SMOOTH = BIN / "aidnav-smooth"

MISSION_S = 1800
PARAMS = ["compass_colored_sigma_deg", "compass_white_sigma_deg"]
SIM_TRUTH = dict(fix_colored_m=1.0, fix_tau_s=300.0, compass_colored_deg=3.0, compass_tau_s=800.0,
                 compass_white_deg=0.5)
INI_TRUTH = dict(fix_colored_sigma_m=1.0, fix_colored_tau_s=300.0, compass_colored_sigma_deg=3.0,
                 compass_colored_tau_s=800.0, compass_white_sigma_deg=0.5)


def run(exe, *args, check=True, timeout=600):
    p = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, timeout=timeout)
    if check and p.returncode != 0:
        raise AssertionError(f"{exe.name} {args} exited {p.returncode}: {p.stderr}")
    return p


@pytest.fixture(scope="module")
def missions(tmp_path_factory):
    d = tmp_path_factory.mktemp("mission")
    logs = []
    sets = []
    for k, v in SIM_TRUTH.items():
        sets += ["--set", f"{k}={v}"]
    for seed in (21, 22):
        log = d / f"survey{seed}.lcmlog"
        run(SIM, "--scenario", "survey", "--duration", MISSION_S, "--seed", seed, *sets, "-o", log,
            "--quiet")
        logs.append(log)
    # the keys not identified at their true values; the identified ones start at the defaults
    truth_ini = d / "truth.ini"
    truth_ini.write_text("[model]\n" + "".join(f"{k} = {v}\n" for k, v in INI_TRUTH.items()
                                               if k not in PARAMS))
    return d, logs, truth_ini


@pytest.fixture(scope="module")
def serial(missions):
    d, logs, truth_ini = missions
    out = d / "serial"
    out.mkdir()
    p = run(IDENTIFY, "mission", logs[0], "--params", ",".join(PARAMS), "--config", truth_ini,
            "--truth", ",".join(f"{k}={INI_TRUTH[k]}" for k in PARAMS), "--profile-points", 3,
            "-o", out / "id.ini", "--json", out / "id.json", "--figure", out / "prof.png")
    return out, p, json.loads((out / "id.json").read_text())


def test_the_estimates_cover_the_truth_and_are_identifiable(serial):
    out, p, j = serial
    assert j["where"].startswith("in this process")
    assert j["gated_in_evaluations"] == 0
    for k in PARAMS:
        assert j["identifiable"][k], k
        z = math.log(j["values"][k] / INI_TRUTH[k]) / j["se_log"][k]
        assert abs(z) <= 2.0, (k, j["values"][k], j["se_log"][k])
        assert j["se_log"][k] < 0.3, k
        prof = j["profiles"][k]
        assert len(prof["values"]) == 3 and max(prof["loglik"]) == prof["loglik"][1]
    # the table: defaults / identified / true side by side
    row = next(ln for ln in p.stdout.splitlines() if ln.strip().startswith("compass_white_sigma_deg"))
    nums = row.split()
    assert nums[1] == "1" and nums[-1] == "0.5", row
    assert "progress" not in p.stdout and "likelihood evaluations" in p.stderr


def test_a_profile_figure_per_parameter(serial):
    out, _, _ = serial
    for k in PARAMS:
        f = out / f"prof-{k}.png"
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f


def test_the_ini_is_complete_and_aidnav_smooth_reads_it(serial):
    out, _, j = serial
    ours = run(SMOOTH, "--config", out / "id.ini", "--print-config").stdout
    defaults = run(SMOOTH, "--print-config").stdout

    def keys(text):
        cp = configparser.ConfigParser(inline_comment_prefixes=(";",), comment_prefixes=(";",))
        cp.read_string(text)
        return cp

    a, b = keys(ours), keys(defaults)
    assert [(s, list(a[s])) for s in a.sections()] == [(s, list(b[s])) for s in b.sections()]
    written = keys((out / "id.ini").read_text())
    assert [(s, list(written[s])) for s in written.sections()] == [(s, list(b[s])) for s in b.sections()]
    for k in PARAMS:
        assert abs(a.getfloat("model", k) / j["values"][k] - 1) < 1e-5, k
    # the keys not identified come from --config
    assert a.getfloat("model", "compass_colored_tau_s") == 800.0


def test_two_missions_jointly_sum_their_log_likelihoods(missions):
    from aidnav.binding import Config
    from aidnav.identify import mission
    _, logs, truth_ini = missions
    base = mission.flat_ini(Config(str(truth_ini)).ini())
    v = dict(compass_white_sigma_deg=0.55, fix_colored_tau_s=400.0)
    a = mission.SerialLoglik([(str(logs[0]), base)])(v)
    b = mission.SerialLoglik([(str(logs[1]), base)])(v)
    both = mission.SerialLoglik([(str(logs[0]), base), (str(logs[1]), base)])
    assert both(v) == a + b
    assert a != b and both.gated == 0


def test_two_dask_workers_give_the_serial_results_bit_for_bit(missions, tmp_path):
    from aidnav.identify import mission, mission_cli
    from aidnav.identify.cli import smooth_config
    # one key (the fit, its Hessian and the profile points all mapped over the
    # workers; two keys would double the time of the test, not what it checks)
    d, logs, truth_ini = missions
    keys = ["compass_white_sigma_deg"]
    p = run(IDENTIFY, "mission", *logs, "--params", ",".join(keys), "--config", truth_ini,
            "--profile-points", 3, "--workers", 2, "--no-dashboard", "--json", tmp_path / "dask.json")
    j = json.loads((tmp_path / "dask.json").read_text())
    assert j["where"] == "Dask, 2 workers" and "LocalCluster of 2 workers" in p.stderr
    base = mission.flat_ini(smooth_config(str(truth_ini)))
    ll = mission.SerialLoglik([(os.path.abspath(str(x)), base) for x in logs])
    res = mission_cli.identify(ll.items, keys, loglik=ll, profile_points=3, base=base)
    assert j["values"] == res.values
    assert j["se_log"] == res.se_log
    assert j["loglik"] == res.loglik
    assert {k: v["loglik"] for k, v in j["profiles"].items()} == \
        {k: list(map(float, v[1])) for k, v in res.profiles.items()}


def one_line(p, code, *words):
    assert p.returncode == code, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_a_log_without_the_fixes_is_refused_naming_it(tmp_path):
    log = tmp_path / "vehicle.lcmlog"
    run(SIM, "--scenario", "survey", "--duration", 120, "--seed", 3, "-o", log,
        "--vessel-log", tmp_path / "vessel.lcmlog", "--quiet")
    one_line(run(IDENTIFY, "mission", log, "--quiet", check=False), 1, str(log), "POSITION_FIX")


def test_an_unknown_parameter_lists_the_valid_ones(missions):
    _, logs, _ = missions
    p = run(IDENTIFY, "mission", logs[0], "--params", "compass_white_sigma_deg,compass_wite",
            "--quiet", check=False)
    one_line(p, 2, "compass_wite", "no such parameter", "fix_colored_tau_s", "gyro_arw_deg_sqrt_h")


@pytest.mark.parametrize("args,code,words", [
    (["--truth", "fix_colored_tau_s=300"], 2, ["--truth fix_colored_tau_s", "not one of"]),
    (["--truth", "compass_white_sigma_deg=-1"], 2, ["positive"]),
    (["--profile-points", "4"], 2, ["odd"]),
])
def test_usage_errors(missions, args, code, words):
    _, logs, _ = missions
    p = run(IDENTIFY, "mission", logs[0], "--params", "compass_white_sigma_deg", *args, "--quiet",
            check=False)
    one_line(p, code, *words)


def test_a_config_value_the_core_refuses_names_the_file_and_key(missions, tmp_path):
    _, logs, _ = missions
    bad = tmp_path / "bad.ini"
    bad.write_text("[model]\ncompass_colored_tau_s = -5\n")
    one_line(run(IDENTIFY, "mission", logs[0], "--config", bad, "--quiet", check=False), 1,
             "bad.ini", "compass_colored_tau_s")


def test_a_missing_log_and_a_log_given_twice(missions, tmp_path):
    _, logs, _ = missions
    one_line(run(IDENTIFY, "mission", tmp_path / "nope.lcmlog", "--quiet", check=False), 1,
             "nope.lcmlog")
    one_line(run(IDENTIFY, "mission", logs[0], logs[0], "--quiet", check=False), 2, "twice")
