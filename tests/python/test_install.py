"""make install into a temporary DESTDIR (issue 13): headers, static and
shared library with its soname, aidnav.pc, the C tools, the Python package in
its own venv with its console scripts linked into bin/; a program built
against it with pkg-config alone; the installed tools (C and Python, nothing
from the checkout on the path) simulating, smoothing and reporting a mission;
no path into the checkout and none into the staging tree anywhere; make
uninstall removing it all again."""
import json
import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(os.environ.get("AIDNAV_ROOT", pathlib.Path(__file__).resolve().parents[2]))
PREFIX = "/opt/aidnav-install-test"
FIXTURE = ROOT / "fixtures" / "mission-small"

APP = r"""
#include <aidnav/aidnav.h>
#include <aidnav/aidnav_store_mem.h>
#include <math.h>
#include <stdio.h>

static aidnav_t nav;
static unsigned char buf[AIDNAV_RECORD_SIZE * 400];
static int n;
static int count(void *ctx, const aidnav_solution_t *s) { (void)ctx; (void)s; n++; return 0; }

int main(void)
{
    aidnav_config_t cfg;
    aidnav_mem_t m;
    lkf_storage_t st;
    aidnav_config_default(&cfg);
    aidnav_mem_init(&m, buf, sizeof buf);
    st = aidnav_mem_storage(&m);
    if (aidnav_init(&nav, &cfg, &st) != AIDNAV_OK) return 1;
    for (int k = 0; k < 300; k++) {
        const long long t = 1780300800000000LL + k * 100000LL;
        aidnav_attitude_in_t a = {t, 0.0, 0.0, {0.0, 0.0, 0.0}};
        aidnav_heading_in_t h = {t, 1.0};
        aidnav_dvl_in_t d = {t, {1.0, 0.0, 0.0}, 1};
        aidnav_fix_in_t f = {t, 1.1, 0.2, 100.0, 0.0, 0.0, 0.0};
        aidnav_attitude(&nav, &a);
        aidnav_heading(&nav, &h);
        aidnav_dvl(&nav, &d);
        if (k % 10 == 0 && aidnav_fix(&nav, &f, NULL) != AIDNAV_OK) return 2;
    }
    if (aidnav_finish(&nav) != AIDNAV_OK || aidnav_smooth(&nav, count, NULL) != AIDNAV_OK) return 3;
    printf("epochs %d records %llu version %u\n", n, (unsigned long long)aidnav_record_count(&nav),
           AIDNAV_RECORD_VERSION);
    return 0;
}
"""


def sh(args, **kw):
    p = subprocess.run([str(a) for a in args], capture_output=True, text=True, **kw)
    assert p.returncode == 0, f"{args}: exit {p.returncode}\n{p.stdout}\n{p.stderr}"
    return p


VENV = "lib/aidnav/venv"
PY_SCRIPTS = re.findall(r'^(aidnav-[a-z0-9-]+)\s*=\s*"[\w.]+:run"', (ROOT / "pyproject.toml").read_text(), re.M)


def clean_env(**extra):
    """The environment of a user of the installed tree: nothing of the
    checkout (no PYTHONPATH, AIDNAV_BIN, VIRTUAL_ENV; a bare PATH)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "AIDNAV_BIN", "VIRTUAL_ENV", "PYTHONHOME")}
    env["PATH"] = "/usr/bin:/bin"
    env["PYTHONDONTWRITEBYTECODE"] = "1"   # keep the staged tree as installed
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def staged(tmp_path_factory):
    dest = tmp_path_factory.mktemp("destdir")
    env = {k: v for k, v in os.environ.items() if k != "VIRTUAL_ENV"}
    sh(["make", "-C", ROOT, "--no-print-directory", "install", f"DESTDIR={dest}",
        f"PREFIX={PREFIX}"], env=env)
    return dest, dest / PREFIX.lstrip("/")


def test_the_tree_is_what_a_c_library_installs(staged):
    _, root = staged
    got = sorted(str(p.relative_to(root)) for p in root.rglob("*")
                 if not p.is_dir() and not str(p.relative_to(root)).startswith(VENV + "/"))
    assert PY_SCRIPTS and "aidnav-sim" in PY_SCRIPTS and "aidnav-report" in PY_SCRIPTS
    assert "aidnav-verify-figure" in PY_SCRIPTS        # hyphenated names too
    assert got == sorted([
        "bin/aidnav-navd", "bin/aidnav-smooth", "bin/aidnav-verify", *(f"bin/{s}" for s in PY_SCRIPTS),
        "include/aidnav/aidnav.h", "include/aidnav/aidnav_store_file.h",
        "include/aidnav/aidnav_store_mem.h", "include/aidnav/lkf.h", "include/aidnav/nav7.h",
        "lib/libaidnav.a", "lib/libaidnav.so", "lib/libaidnav.so.0", "lib/libaidnav.so.0.2.0",
        "lib/pkgconfig/aidnav.pc"])
    assert os.readlink(root / "lib/libaidnav.so") == "libaidnav.so.0"
    soname = sh(["readelf", "-d", root / "lib/libaidnav.so.0.2.0"]).stdout
    assert "Library soname: [libaidnav.so.0]" in soname


def test_no_path_into_the_checkout_nor_the_staging_tree(staged):
    dest, root = staged
    needles = (str(ROOT).encode(), str(dest).encode())
    files = 0
    for p in root.rglob("*"):
        if p.is_symlink():
            assert not os.readlink(p).startswith(str(dest)) and str(ROOT) not in os.readlink(p), p
        elif p.is_file():
            files += 1
            data = p.read_bytes()
            for n in needles:
                assert n not in data, f"{p} holds {n.decode()}"
            assert p.suffix != ".pyc", f"{p}: compiled in the staging tree"
    assert files > 100       # the venv is there
    for s in PY_SCRIPTS:     # the console scripts, linked into bin/, run the venv's Python
        link = root / "bin" / s
        assert os.readlink(link) == f"../{VENV}/bin/{s}"
        assert link.read_text().splitlines()[0] == f"#!{PREFIX}/{VENV}/bin/python3"


def installed_python(root):
    """The installed venv's Python, run from the staging tree (it finds its
    pyvenv.cfg beside itself; the #! lines name the final PREFIX)."""
    return root / VENV / "bin" / "python"


def test_the_python_package_is_installed_with_its_lcm_types(staged):
    _, root = staged
    code = ("import aidnav, aidnav.sim.cli, aidnav.report.cli, aidnav.can.can2lcm, "
            "aidnav.serial.serial2lcm, json; "
            "print(json.dumps({'file': aidnav.__file__, 'types': list(aidnav.LCM_TYPES), "
            "'fp': {t: getattr(aidnav, t)._get_packed_fingerprint().hex() for t in aidnav.LCM_TYPES}}))")
    got = json.loads(sh([installed_python(root), "-c", code], env=clean_env(), cwd="/").stdout)
    assert got["file"].startswith(str(root / VENV))
    lcm_files = sorted(p.stem for p in (ROOT / "lcmtypes").glob("*.lcm"))
    assert got["types"] == lcm_files
    # generated at build time from the same .lcm files as the checkout's types
    sys.path[:0] = [str(ROOT / "python"), str(ROOT / "build" / "lcmgen" / "python")]
    import aidnav
    assert got["fp"] == {t: getattr(aidnav, t)._get_packed_fingerprint().hex() for t in lcm_files}


def test_the_package_pins_are_requirements_pins():
    """pyproject.toml's dependencies are pinned exactly as requirements.txt pins them."""
    def pins(lines):
        out = {}
        for line in lines:
            m = re.match(r'\s*"?([A-Za-z0-9_.-]+)(\[[^]]*\])?==([^"\s,]+)', line)
            if m:
                out[m.group(1).lower()] = m.group(3)
        return out
    py = (ROOT / "pyproject.toml").read_text()
    deps = py[py.index("dependencies = ["):py.index("]\n", py.index("dependencies = ["))]
    want = pins(deps.splitlines())
    have = pins((ROOT / "requirements.txt").read_text().splitlines())
    assert want and all(have.get(k) == v for k, v in want.items()), (want, have)
    build = py[py.index("requires = ["):py.index("]", py.index("requires = ["))]
    assert pins(build.replace(",", "\n").splitlines())["lcm"] == have["lcm"]


def pkg_env(dest):
    env = dict(os.environ)
    env["PKG_CONFIG_SYSROOT_DIR"] = str(dest)
    env["PKG_CONFIG_LIBDIR"] = str(dest / PREFIX.lstrip("/") / "lib" / "pkgconfig")
    env.pop("PKG_CONFIG_PATH", None)
    return env


def test_a_program_builds_against_it_with_pkg_config_alone(staged, tmp_path):
    dest, root = staged
    env = pkg_env(dest)
    flags = sh(["pkg-config", "--cflags", "--libs", "aidnav"], env=env).stdout.split()
    assert str(ROOT) not in " ".join(flags) and any(f.startswith("-I") for f in flags)
    (tmp_path / "app.c").write_text(APP)
    # shared: the soname is what the program records
    sh(["cc", "-std=c99", "-Wall", "-Werror", tmp_path / "app.c", "-o", tmp_path / "app", *flags,
        "-lm"], cwd=tmp_path)
    needed = sh(["readelf", "-d", tmp_path / "app"]).stdout
    assert "Shared library: [libaidnav.so.0]" in needed
    run_env = dict(os.environ, LD_LIBRARY_PATH=str(root / "lib"))
    out = sh([tmp_path / "app"], env=run_env).stdout
    assert out.startswith("epochs ") and "version 2" in out
    epochs = int(out.split()[1])
    assert 250 <= epochs <= 300
    # static: the archive alone
    static = sh(["pkg-config", "--cflags", "aidnav"], env=env).stdout.split()
    sh(["cc", "-std=c99", tmp_path / "app.c", "-o", tmp_path / "app-static", *static,
        root / "lib" / "libaidnav.a", "-lm"], cwd=tmp_path)
    assert sh([tmp_path / "app-static"]).stdout == out


def test_installed_tools_run_and_smooth_the_fixture_mission(staged, tmp_path):
    _, root = staged
    for tool in ("aidnav-smooth", "aidnav-navd"):
        p = sh([root / "bin" / tool, "--help"])
        assert "usage" in p.stdout.lower()
    sh([root / "bin" / "aidnav-smooth", FIXTURE / "vehicle.lcmlog", FIXTURE / "vessel.lcmlog",
        "-o", tmp_path / "o.lcmlog", "--csv", tmp_path / "o.csv", "--quiet"], cwd=tmp_path)
    assert (tmp_path / "o.csv").read_bytes() == (FIXTURE / "smoothed.csv").read_bytes()


def test_installed_python_tools_run_with_the_installed_c_tools(staged, tmp_path):
    """Everything from the installed tree only: aidnav-sim -> aidnav-smooth
    -> aidnav-report (which finds aidnav-smooth beside itself to check a config)."""
    _, root = staged
    py, env = installed_python(root), clean_env()
    for s in PY_SCRIPTS:
        p = sh([py, root / "bin" / s, "--help"], env=env, cwd=tmp_path)
        assert "usage" in p.stdout.lower(), s
    sh([py, root / "bin" / "aidnav-sim", "--scenario", "paper", "--duration", "300", "--seed", "3",
        "-o", "m.lcmlog", "--quiet"], env=env, cwd=tmp_path)
    sh([root / "bin" / "aidnav-smooth", "m.lcmlog", "-o", "nav.lcmlog", "--quiet"], env=env, cwd=tmp_path)
    cfg = sh([root / "bin" / "aidnav-smooth", "--print-config"], env=env).stdout
    (tmp_path / "c.ini").write_text(cfg)
    sh([py, root / "bin" / "aidnav-report", "m.lcmlog", "nav.lcmlog", "--config", "c.ini", "--out", "rep"],
       env=env, cwd=tmp_path)
    summary = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert summary and (tmp_path / "rep" / "fig4_trajectory.png").stat().st_size > 10000
    # the same mission from the checkout's simulator: the installed one is the same program
    ck = tmp_path / "ck.lcmlog"
    sh([ROOT / "build" / "bin" / "aidnav-sim", "--scenario", "paper", "--duration", "300", "--seed", "3",
        "-o", ck, "--quiet"])
    assert ck.read_bytes() == (tmp_path / "m.lcmlog").read_bytes()


def test_uninstall_removes_it_all(staged):
    """(Last: it removes the staged tree the tests above use.)"""
    dest, _ = staged
    sh(["make", "-C", ROOT, "--no-print-directory", "uninstall", f"DESTDIR={dest}",
        f"PREFIX={PREFIX}"], env={k: v for k, v in os.environ.items() if k != "VIRTUAL_ENV"})
    left = [p for p in dest.rglob("*") if not p.is_dir() or p.is_symlink()]
    assert left == []
