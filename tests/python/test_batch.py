"""Tests of aidnav-batch and the Dask engine (python/aidnav/batch/, issue 16).

Six small missions are simulated here (aidnav-sim, 60 s each, vehicle and
vessel logs apart) into a tree; every output is compared byte for byte with
aidnav-smooth run on the same logs by hand.  Most tests use one 2-worker
LocalCluster (worker processes, every server on 127.0.0.1, no dashboard)
started by this module, with aidnav-batch --scheduler; the fault test runs
the embedded LocalCluster (--workers 2) and SIGKILLs a busy worker; one test
starts `dask scheduler` and `dask worker` as processes of their own.  No
packet leaves the host: every server listens on 127.0.0.1.
"""
import hashlib
import json
import os
import pathlib
import shutil
import signal
import socket
import subprocess
import sys
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = pathlib.Path(os.environ.get("AIDNAV_BIN", ROOT / "build" / "bin"))
sys.path[:0] = [str(ROOT / "python"), str(ROOT / "build" / "lcmgen" / "python")]

from aidnav.batch import missions as ms  # noqa: E402
from aidnav.cli import CliError  # noqa: E402

NAMES = ["season/a/m1", "season/a/m2", "season/a/m3", "season/b/m4", "season/b/m5", "season/m6"]
DURATION = 60
# mission m2 has its own configuration (mission.ini): another gate and lever arm
M2_INI = "[navigator]\ngate_reset = 3\nlever_dvl_m = 0.5,0,1.0\n"
OUTPUTS = {"nav.lcmlog", "summary.json"}


def sh(*args, check=True, timeout=300, env=None, **kw):
    p = subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout,
                       env=env, **kw)
    if check and p.returncode != 0:
        raise AssertionError(f"{args} exited {p.returncode}: {p.stderr}")
    return p


def simulate(dirpath, seed):
    dirpath.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen([str(BIN / "aidnav-sim"), "--scenario", "paper", "--seed", str(seed),
                             "--duration", str(DURATION), "-o", str(dirpath / "vehicle.lcmlog"),
                             "--vessel-log", str(dirpath / "vessel.lcmlog"), "--quiet"])


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    """season/ with six missions (two simulated at a time, the machine's cores)."""
    root = tmp_path_factory.mktemp("missions")
    procs = []
    for i, name in enumerate(NAMES):
        procs.append(simulate(root / name, 100 + i))
        if len(procs) == 2:
            assert all(p.wait(timeout=300) == 0 for p in procs)
            procs = []
    assert all(p.wait(timeout=300) == 0 for p in procs)
    (root / "season/a/m2/mission.ini").write_text(M2_INI)
    return root / "season"


def by_hand(mission_dir, out_dir, config_text=None):
    """aidnav-smooth on a mission's logs as a user would run it."""
    out_dir.mkdir(parents=True, exist_ok=True)
    logs = sorted(str(p) for p in mission_dir.glob("*.lcmlog"))
    cfg = []
    if config_text:
        (out_dir / "config.ini").write_text(config_text)
        cfg = ["--config", out_dir / "config.ini"]
    p = sh(BIN / "aidnav-smooth", *logs, "-o", out_dir / "nav.lcmlog", "--summary-json",
           out_dir / "summary.json", "--quiet", *cfg, check=False)
    assert p.returncode in (0, 3), p.stderr
    return p.returncode


@pytest.fixture(scope="module")
def reference(tree, tmp_path_factory):
    ref = tmp_path_factory.mktemp("byhand")
    codes = {}
    for name in NAMES:
        rel = name.split("/", 1)[1]
        codes[rel] = by_hand(tree / rel, ref / rel, M2_INI if rel == "a/m2" else None)
    return ref, codes


@pytest.fixture(scope="module")
def cluster():
    """A 2-worker LocalCluster (processes, 127.0.0.1) shared by the tests that use --scheduler."""
    import logging
    from distributed import Client, LocalCluster
    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                     dashboard_address=None, silence_logs=logging.CRITICAL)
    client = Client(c)
    yield c.scheduler_address, client
    client.close()
    c.close()


def batch(*args, env=None, check_codes=None, timeout=300):
    p = sh(BIN / "aidnav-batch", *args, check=False, timeout=timeout, env=env)
    if check_codes is not None:
        assert p.returncode in check_codes, (p.returncode, p.stderr)
    return p


def manifest(out):
    return json.loads((out / "batch.json").read_text())


def sha(p):
    return hashlib.sha256(pathlib.Path(p).read_bytes()).hexdigest()


def files_under(out):
    return sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())


def assert_identical(out, ref, rels):
    for rel in rels:
        for f in OUTPUTS:
            assert (out / rel / f).read_bytes() == (ref / rel / f).read_bytes(), (rel, f)


def copy_tree(tree, dst):
    shutil.copytree(tree, dst)
    return dst


RELS = [n.split("/", 1)[1] for n in NAMES]


# ---- missions: discovery, list files, configuration merge (no cluster) ----

def test_discover_tree_names_and_overrides(tree):
    found = ms.discover([str(tree)])
    assert [m.name for m in found] == sorted(RELS)
    m2 = next(m for m in found if m.name == "a/m2")
    assert [(s, k, v) for s, k, v, _ in m2.overrides] == [("navigator", "gate_reset", "3"),
                                                         ("navigator", "lever_dvl_m", "0.5,0,1.0")]
    assert [os.path.basename(p) for p in m2.logs] == ["vehicle.lcmlog", "vessel.lcmlog"]
    # two inputs: each name starts with its input's folder name
    two = ms.discover([str(tree / "a"), str(tree / "b")])
    assert [m.name for m in two] == ["a/m1", "a/m2", "a/m3", "b/m4", "b/m5"]
    # an output tree inside the input tree is not looked into
    assert [m.name for m in ms.discover([str(tree / "a")], exclude=str(tree / "a/m3"))] == ["m1", "m2"]


def test_list_file_and_its_errors(tmp_path):
    (tmp_path / "x").mkdir()
    for f in ("v.lcmlog", "s.lcmlog"):
        (tmp_path / "x" / f).write_bytes(b"")
    lst = tmp_path / "missions.txt"
    lst.write_text("# season 2026\n2026/m014 x/v.lcmlog 'x/s.lcmlog' navigator.gate_reset=7  # comment\n")
    (m,) = ms.discover([str(lst)])
    assert m.name == "2026/m014" and m.logs == [str(tmp_path / "x/v.lcmlog"), str(tmp_path / "x/s.lcmlog")]
    assert [(s, k, v) for s, k, v, _ in m.overrides] == [("navigator", "gate_reset", "7")]
    for bad, msg in (("../up x/v.lcmlog\n", "mission name"), ("m1\n", "no log"),
                     ("m1 x/v.lcmlog\nm1 x/s.lcmlog\n", "twice"), ("m1 'x/v.lcmlog\n", "missions.txt:1")):
        lst.write_text(bad)
        with pytest.raises(CliError, match=msg):
            ms.discover([str(lst)])
    with pytest.raises(CliError, match="a log, not a mission"):
        ms.discover([str(tmp_path / "x/v.lcmlog")])


def test_config_merge_replaces_and_appends_never_repeats():
    base = "; mine\n[model]\nfix_colored_sigma_m = 1.5 ; inline\n[navigator]\ngate_reset = 5\n"
    out = ms.merge_config(base, [("navigator", "gate_reset", "3", "t"), ("model", "fix_colored_tau_s", "300", "t"),
                                 ("model", "fix_colored_sigma_m", "2.0", "t")])
    assert out == ("; mine\n[model]\nfix_colored_sigma_m = 2.0\n[navigator]\ngate_reset = 3\n"
                   "[model]\nfix_colored_tau_s = 300\n")
    assert ms.merge_config("", []) == ""
    # aidnav-smooth accepts what the merge makes (a section met twice, no key twice)
    p = sh(BIN / "aidnav-smooth", "--print-config")
    assert "[navigator]" in p.stdout


# ---- the batch on the shared 2-worker LocalCluster ----

@pytest.fixture(scope="module")
def first_run(tree, reference, cluster, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "batch"
    ref, codes = reference
    want = 3 if 3 in codes.values() else 0
    p = batch(tree, "--out", out, "--scheduler", cluster[0], check_codes=(want,))
    return out, p


def test_six_missions_byte_identical_to_smooth_by_hand(tree, reference, first_run):
    out, p = first_run
    ref, codes = reference
    assert_identical(out, ref, RELS)
    assert (out / "a/m2/config.ini").read_text() == M2_INI
    man = manifest(out)
    assert sorted(man["missions"]) == sorted(RELS)
    assert set(man["tool"]) >= {"aidnav", "aidnav-smooth_sha256"}
    assert man["tool"]["aidnav-smooth_sha256"] == sha(BIN / "aidnav-smooth")
    for rel in RELS:
        e = man["missions"][rel]
        assert e["status"] == {0: "ok", 3: "faults"}[codes[rel]] and e["exit_status"] == codes[rel]
        logs = sorted((tree / rel).glob("*.lcmlog"))
        assert e["inputs"] == [{"path": str(lg), "size": lg.stat().st_size, "sha256": sha(lg)} for lg in logs]
        summ = json.loads((ref / rel / "summary.json").read_text())
        assert e["figures"]["fixes_used"] == summ["fixes_used"] and e["figures"]["epochs"] == \
            sum(s["epochs"] for s in summ["segments"])
        assert e["wall_time_s"] > 0 and e["tool"] == man["tool"]
        for o in e["outputs"]:
            assert sha(out / o["path"]) == o["sha256"] and (out / o["path"]).stat().st_size == o["size"]
    assert man["missions"]["a/m2"]["config_sha256"] == hashlib.sha256(M2_INI.encode()).hexdigest()
    assert "6 run, 0 skipped" in p.stderr
    # nothing but the outputs, the manifest and the lock
    assert files_under(out) == sorted([".batch.lock", "batch.json", "a/m2/config.ini"] +
                                      [f"{r}/{f}" for r in RELS for f in OUTPUTS])


def test_second_run_skips_all_six(tree, first_run, cluster):
    out, _ = first_run
    before = manifest(out)
    mtimes = {f: (out / f).stat().st_mtime_ns for f in files_under(out) if f != "batch.json"}
    p = batch(tree, "--out", out, "--scheduler", cluster[0], check_codes=(0, 3))
    assert "0 run, 6 skipped" in p.stderr, p.stderr
    assert manifest(out)["missions"] == before["missions"]
    assert {f: (out / f).stat().st_mtime_ns for f in mtimes} == mtimes


def test_one_input_changed_only_that_one_redone(tree, reference, cluster, tmp_path):
    work = copy_tree(tree, tmp_path / "season")
    out = tmp_path / "out"
    batch(work, "--out", out, "--scheduler", cluster[0], check_codes=(0, 3))
    before = manifest(out)["missions"]
    # m4's vehicle log simulated again with another seed
    assert simulate(work / "b/m4", 999).wait(timeout=300) == 0
    p = batch(work, "--out", out, "--scheduler", cluster[0], check_codes=(0, 3))
    assert "1 run, 5 skipped" in p.stderr, p.stderr
    after = manifest(out)["missions"]
    assert {k for k in RELS if after[k] != before[k]} == {"b/m4"}
    ref = tmp_path / "ref"
    by_hand(work / "b/m4", ref / "b/m4")
    assert_identical(out, ref, ["b/m4"])
    # --force: every mission again, the same bytes
    p = batch(work, "--out", out, "--scheduler", cluster[0], "--force", check_codes=(0, 3))
    assert "6 run, 0 skipped" in p.stderr
    assert [o for k in RELS for o in manifest(out)["missions"][k]["outputs"]] == \
        [o for k in RELS for o in after[k]["outputs"]]


def test_a_corrupt_mission_is_reported_the_other_five_done(tree, reference, cluster, tmp_path):
    work = copy_tree(tree, tmp_path / "season")
    # m3's vehicle log: no LCM event at all (an overwritten file)
    (work / "a/m3/vehicle.lcmlog").write_bytes(os.urandom(40000))
    out = tmp_path / "out"
    p = batch(work, "--out", out, "--scheduler", cluster[0], check_codes=(1,))
    line = [ln for ln in p.stderr.splitlines() if "a/m3" in ln]
    assert line and "failed" in line[0] and "vehicle.lcmlog" in line[0], p.stderr
    man = manifest(out)["missions"]
    assert man["a/m3"]["status"] == "failed" and "aidnav-smooth exited 1" in man["a/m3"]["reason"]
    assert not (out / "a/m3").exists() or not any((out / "a/m3").iterdir())
    ok = [r for r in RELS if r != "a/m3"]
    assert all(man[r]["status"] in ("ok", "faults") for r in ok)
    assert_identical(out, reference[0], ok)
    assert "5 run" not in p.stderr and "1 failed" in p.stderr
    # fixed: the next run redoes only the failed one
    shutil.copy(tree / "a/m3/vehicle.lcmlog", work / "a/m3/vehicle.lcmlog")
    p = batch(work, "--out", out, "--scheduler", cluster[0], check_codes=(0, 3))
    assert "1 run, 5 skipped" in p.stderr
    assert_identical(out, reference[0], RELS)


def test_list_file_with_overrides(tree, cluster, tmp_path):
    lst = tmp_path / "list.txt"
    lst.write_text(f"x/one {tree}/a/m1/vehicle.lcmlog {tree}/a/m1/vessel.lcmlog navigator.gate_reset=2\n"
                   f"two {tree}/b/m5/vehicle.lcmlog {tree}/b/m5/vessel.lcmlog\n")
    base = tmp_path / "base.ini"
    base.write_text("[navigator]\ngate_reset = 4\nfix_white_a_m = 1.2\n")
    out = tmp_path / "out"
    batch(lst, "--out", out, "--config", base, "--scheduler", cluster[0], check_codes=(0, 3))
    ref = tmp_path / "ref"
    by_hand(tree / "a/m1", ref / "x/one", "[navigator]\ngate_reset = 2\nfix_white_a_m = 1.2\n")
    by_hand(tree / "b/m5", ref / "two", base.read_text())
    assert_identical(out, ref, ["x/one", "two"])
    assert (out / "x/one/config.ini").read_text() == (ref / "x/one/config.ini").read_text()
    # a changed --config makes both stale
    base.write_text("[navigator]\ngate_reset = 4\nfix_white_a_m = 1.3\n")
    p = batch(lst, "--out", out, "--config", base, "--scheduler", cluster[0], check_codes=(0, 3))
    assert "2 run, 0 skipped" in p.stderr


# ---- faults: a worker killed; Ctrl-C ----

def slow_bin(tmp_path, seconds):
    """AIDNAV_BIN with an aidnav-smooth that waits before running the real one."""
    d = tmp_path / "slowbin"
    d.mkdir()
    (d / "aidnav-smooth").write_text(f"#!/bin/sh\nsleep {seconds}\nexec {BIN / 'aidnav-smooth'} \"$@\"\n")
    (d / "aidnav-smooth").chmod(0o755)
    return d


def busy_workers(pid):
    """Worker processes of the CLI's LocalCluster that are running a smoother."""
    import psutil
    out = []
    for c in psutil.Process(pid).children():
        try:
            if "spawn_main" in " ".join(c.cmdline()) and c.children():
                out.append(c)
        except psutil.NoSuchProcess:
            pass
    return out


def test_worker_killed_mid_batch_tasks_retried_outputs_identical(tree, reference, tmp_path):
    out = tmp_path / "out"
    env = dict(os.environ, AIDNAV_BIN=str(slow_bin(tmp_path, 2)))
    # the embedded LocalCluster, with its dashboard on a free loopback port
    proc = subprocess.Popen([str(BIN / "aidnav-batch"), str(tree), "--out", str(out), "--workers", "2",
                             "--dashboard", "127.0.0.1:0"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    killed = None
    t0 = time.monotonic()
    while killed is None and time.monotonic() - t0 < 120 and proc.poll() is None:
        busy = busy_workers(proc.pid)
        if busy:
            killed = busy[0].pid
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.2)
    _, err = proc.communicate(timeout=300)
    assert killed is not None, "no busy worker seen"
    assert proc.returncode in (0, 3), err
    assert "LocalCluster of 2 workers on 127.0.0.1" in err
    assert "dashboard http://127.0.0.1:" in err and "/status" in err
    man = manifest(out)["missions"]
    assert all(man[r]["status"] in ("ok", "faults") for r in RELS)
    assert all(not man[r]["worker"].endswith(f":{killed}") for r in RELS)
    assert_identical(out, reference[0], RELS)
    assert files_under(out) == sorted([".batch.lock", "batch.json", "a/m2/config.ini"] +
                                      [f"{r}/{f}" for r in RELS for f in OUTPUTS])


def test_ctrl_c_cancels_and_leaves_the_manifest_consistent(tree, reference, tmp_path):
    """SIGINT to the process group (what Ctrl-C at a terminal sends) while
    missions run: exit 130, batch.json whole, every entry it has matches the
    files, no staging left.  (The next run doing the rest: the skip tests.)"""
    out = tmp_path / "out"
    env = dict(os.environ, AIDNAV_BIN=str(slow_bin(tmp_path, 3)))
    # a cluster of its own (the slow smoother is found through the workers' AIDNAV_BIN)
    # a session of its own: Ctrl-C at a terminal goes to the whole process group
    # (the CLI, its LocalCluster's workers, the smoothers they run)
    # SIGINT's default disposition, as at a terminal: a suite started in the
    # background of a non-interactive shell (`... &`, nohup) inherits it
    # ignored, and the CLI, its workers and smoothers would all ignore it
    proc = subprocess.Popen([str(BIN / "aidnav-batch"), str(tree), "--out", str(out), "--workers", "2",
                             "--no-dashboard"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120 and proc.poll() is None:
        if (out / "batch.json").exists() and manifest(out)["missions"]:
            break
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    man = manifest(out)["missions"]
    assert 0 < len(man) < 6
    for rel, e in man.items():
        for o in e["outputs"]:
            assert sha(out / o["path"]) == o["sha256"]
    assert not (out / ".batch-staging").exists()
    # what it lists is what the smoother makes by hand
    assert_identical(out, reference[0], list(man))


# ---- a real dask scheduler and worker, processes of their own ----

def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_separate_dask_scheduler_and_worker_processes(tree, reference, tmp_path):
    dask = pathlib.Path(sys.executable).parent / "dask"
    port = free_port()
    env = dict(os.environ)
    procs = []
    try:
        procs.append(subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                       "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))
        procs.append(subprocess.Popen([str(dask), "worker", f"tcp://127.0.0.1:{port}", "--host", "127.0.0.1",
                                       "--nthreads", "1", "--nworkers", "2", "--no-dashboard",
                                       "--local-directory", str(tmp_path / "scratch")], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path))
        out = tmp_path / "out"
        # the address through Dask's own environment variable, and --workers: wait for both
        benv = dict(env, DASK_SCHEDULER_ADDRESS=f"tcp://127.0.0.1:{port}")
        p = batch(tree, "--out", out, "--workers", "2", env=benv, check_codes=(0, 3))
        assert f"scheduler tcp://127.0.0.1:{port}" in p.stderr
        assert_identical(out, reference[0], RELS)
        workers = {e["worker"] for e in manifest(out)["missions"].values()}
        assert all(w.rsplit(":", 1)[1] not in (str(pr.pid) for pr in procs) for w in workers)
        # --scheduler names it as well
        p = batch(tree, "--out", out, "--scheduler", f"tcp://127.0.0.1:{port}", "--force", check_codes=(0, 3))
        assert "6 run" in p.stderr
        assert_identical(out, reference[0], RELS)
    finally:
        for pr in reversed(procs):
            pr.send_signal(signal.SIGTERM)
        for pr in procs:
            try:
                pr.wait(timeout=30)
            except subprocess.TimeoutExpired:
                pr.kill()


def test_unreachable_scheduler_is_one_line(tree, tmp_path):
    p = batch(tree, "--out", tmp_path / "out", "--scheduler", f"tcp://127.0.0.1:{free_port()}",
              env=dict(os.environ, DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="2s"), check_codes=(1,))
    assert "cannot reach the scheduler" in p.stderr and "Traceback" not in p.stderr


# ---- aidnav-montecarlo on the same engine ----

def test_montecarlo_seeds_on_the_cluster_equal_the_serial_run(cluster, tmp_path):
    """aidnav-montecarlo's seeds as Dask tasks: each seed's arrays equal the
    same work item run here, one after the other, and the CLI's statistics
    equal those of the serial results (so the same whatever the workers)."""
    import functools
    import types
    import numpy as np
    from aidnav.batch import dask_run
    from aidnav.report import montecarlo as mc
    seeds = [1, 2]
    args = types.SimpleNamespace(scenario="paper", duration=60.0, sim_arg=[], config=None, keep=False)
    work = tmp_path / "work"
    work.mkdir()
    fn = functools.partial(mc.one_run, args=args, cores={"c": BIN / "aidnav-smooth"}, work=str(work))
    serial = [fn(s) for s in seeds]
    done = dask_run.map_ordered(cluster[1], fn, seeds, progress=False)
    assert all(d.ok for d in done), [d.error for d in done]
    for (s1, a), d in zip(serial, done):
        s2, b = d.value
        assert s1 == s2
        for sol in mc.SOLUTIONS:
            for k in a["c"][sol]:
                assert np.array_equal(a["c"][sol][k], b["c"][sol][k], equal_nan=True), (s1, sol, k)
    out = tmp_path / "mc"
    sh(BIN / "aidnav-montecarlo", "--scenario", "paper", "--runs", "2", "--duration", "60", "--core", "c",
       "--out", out, "--quiet", "--scheduler", cluster[0])
    got = json.loads((out / "montecarlo.json").read_text())
    want, _ = mc.aggregate([r["c"] for _, r in serial], len(seeds))
    assert got["stats"]["c"] == json.loads(json.dumps(want))
    # nothing left of the runs' temporary folder, which is inside --out with --scheduler
    assert not [p for p in out.iterdir() if p.name.startswith(".aidnav-mc-")]
