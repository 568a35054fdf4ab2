"""Issue 11 items 1 and 5 for the CAN/serial tools: an output that is an
input is refused before anything is written, bad timestamps and values are
counted bad records, bad paths and all-bad inputs give one line and a
non-zero exit, and no partial output is left at the output's name (also
after SIGTERM).  Each reproducer of the issue is one test here."""
import glob
import os
import signal
import subprocess
import time

import pytest

from canserial_util import BIN, DBC, FIX_SERIAL, REPO, read_events, tool

from aidnav.sim import dumps
from aidnav.serial import parsers as P

SERIAL_DUMP = os.path.join(FIX_SERIAL, "vessel_vehicle.dump")
SERIAL_INI = os.path.join(FIX_SERIAL, "vessel_vehicle.ini")
MISSION = os.path.join(REPO, "fixtures", "mission-small", "vehicle.lcmlog")
VESSEL = os.path.join(REPO, "fixtures", "mission-small", "vessel.lcmlog")


@pytest.fixture(scope="module")
def full_can_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("can")
    dumps.write_can_dump(MISSION, str(d / "full.log"))
    return d / "full.log"


@pytest.fixture(scope="module")
def can_log(full_can_log):
    """The first 3 000 frames (a few seconds of the mission): quick runs."""
    p = full_can_log.parent / "can.log"
    with open(full_can_log) as f:
        p.write_text("".join(next(f) for _ in range(3000)))
    return p


def no_traceback(r):
    assert "Traceback" not in r.stderr, r.stderr
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert lines, "no message"
    return lines


def leftovers(d):
    return sorted(os.path.basename(p) for p in glob.glob(os.path.join(str(d), ".*partial*")))


# ---- item 1: an output that is an input ------------------------------------------

def test_can2lcm_output_same_as_input_is_refused_and_the_input_kept(can_log, tmp_path):
    before = can_log.read_bytes()
    r = tool("can2lcm", can_log, "-o", can_log, check=False)
    assert r.returncode == 2 and no_traceback(r)[-1].endswith("give another output name")
    assert "would overwrite the input" in r.stderr
    assert can_log.read_bytes() == before
    # the same inode under another name (hard link) and through a symlink
    os.link(can_log, tmp_path / "hard.log")
    os.symlink(can_log, tmp_path / "sym.lcmlog")
    for out in (tmp_path / "hard.log", tmp_path / "sym.lcmlog"):
        r = tool("can2lcm", can_log, "-o", out, check=False)
        assert r.returncode == 2, r.stderr
    assert can_log.read_bytes() == before


def test_serial2lcm_output_same_as_input_is_refused(tmp_path):
    d = tmp_path / "x.dump"
    d.write_bytes(open(SERIAL_DUMP, "rb").read())
    r = tool("serial2lcm", d, "-o", d, check=False)
    assert r.returncode == 2 and "would overwrite the input" in r.stderr
    assert d.read_bytes() == open(SERIAL_DUMP, "rb").read()
    # the config is an input too; the live raw dump may not be the output
    r = tool("serial2lcm", d, "--config", tmp_path / "c.ini", "-o", tmp_path / "c.ini", check=False)
    assert r.returncode == 2
    r = tool("serial2lcm", "--port", "loop://", "--dump", tmp_path / "a", "-o", tmp_path / "a",
             check=False)
    assert r.returncode == 2 and "given as two outputs" in r.stderr
    assert not (tmp_path / "a").exists()


def test_fixcombine_and_lcm2can_output_same_as_input_are_refused(tmp_path):
    v = tmp_path / "v.lcmlog"
    v.write_bytes(open(VESSEL, "rb").read())
    r = tool("fixcombine", v, "-o", v, check=False)
    assert r.returncode == 2 and "would overwrite the input" in r.stderr
    assert v.read_bytes() == open(VESSEL, "rb").read()
    m = tmp_path / "m.log"            # an LCM log named like a candump file
    m.write_bytes(open(MISSION, "rb").read())
    r = tool("lcm2can", m, "-o", m, check=False)
    assert r.returncode == 2 and m.read_bytes() == open(MISSION, "rb").read()


# ---- item 5: bad timestamps, values, paths; all-bad inputs --------------------------

@pytest.mark.parametrize("stamp", ["nan", "inf", "-inf", "1e308", "9.3e12", "0"])
def test_candump_timestamp_that_cannot_be_a_bus_time_is_a_bad_record(can_log, tmp_path, stamp):
    lines = can_log.read_text().splitlines(True)
    k = 10
    lines[k] = "(" + stamp + ")" + lines[k].split(")", 1)[1]
    bad = tmp_path / "t.log"
    bad.write_text("".join(lines))
    r = tool("can2lcm", bad, "-o", tmp_path / "o.lcmlog", check=False)
    assert r.returncode == 0, r.stderr
    no_traceback(r)
    assert f"t.log: line {k + 1}: timestamp" in r.stderr
    assert "bad dump records 1" in r.stderr
    ts = [t for t, _, _ in read_events(tmp_path / "o.lcmlog")]
    assert ts and min(ts) > 946_684_800 * 10**6
    assert leftovers(tmp_path) == []


def test_serial_dump_time_with_too_many_digits_is_a_bad_record(tmp_path):
    lines = open(SERIAL_DUMP).read().splitlines(True)
    lines[0] = "9" * 400 + lines[0][lines[0].index(" "):]
    lines[1] = "0.000000" + lines[1][lines[1].index(" "):]
    d = tmp_path / "x.dump"
    d.write_text("".join(lines))
    r = tool("serial2lcm", d, "--config", SERIAL_INI, "-o", tmp_path / "o.lcmlog", check=False)
    assert r.returncode == 0, r.stderr
    no_traceback(r)
    assert "x.dump: line 1: timestamp" in r.stderr and "x.dump: line 2: timestamp" in r.stderr
    r = tool("serial2lcm", os.path.join(FIX_SERIAL, "plain_gps.nmea"), "--start-time", "nan",
             "-o", tmp_path / "p.lcmlog", check=False)
    assert r.returncode == 2 and "not finite" in r.stderr and "Traceback" not in r.stderr


def test_value_out_of_range_of_its_lcm_type_is_a_bad_record(tmp_path):
    # GGA satellites 99999 does not fit vessel_gps_t's int16 (struct.error before)
    good = P.nmea_sentence("GPGGA,080000.00,5915.0000000,N,00536.0000000,E,2,09,0.7,0.0,M,0.0,M,1.0,0001")
    over = P.nmea_sentence("GPGGA,080001.00,5915.0000000,N,00536.0000000,E,2,99999,0.7,0.0,M,0.0,M,1.0,0001")
    d = tmp_path / "g.dump"
    d.write_text(f"1780300800.0 vessel_gps {good}\n1780300801.0 vessel_gps {over}\n")
    r = tool("serial2lcm", d, "-o", tmp_path / "o.lcmlog", check=False)
    assert r.returncode == 0, r.stderr
    no_traceback(r)
    assert "g.dump: line 2: VESSEL_GPS: value out of range" in r.stderr
    assert "bad records 1" in r.stderr
    assert len(read_events(tmp_path / "o.lcmlog")) == 1


def test_all_bad_input_exits_1_with_the_counts_and_writes_nothing(tmp_path):
    junk = tmp_path / "junk.dump"
    junk.write_text("".join(f"garbage line {i}\n" for i in range(1519)))
    r = tool("serial2lcm", junk, "-o", tmp_path / "o.lcmlog", check=False)
    assert r.returncode == 1
    assert "bad records 1519" in r.stderr and "no good record (0 records, 1519 bad)" in r.stderr
    assert not (tmp_path / "o.lcmlog").exists()
    junk = tmp_path / "junk.log"
    junk.write_text("".join(f"(zz) can0 1FF#{i:04X}\n" for i in range(1519)))
    r = tool("can2lcm", junk, "-o", tmp_path / "c.lcmlog", check=False)
    assert r.returncode == 1 and "no decodable frame" in r.stderr, r.stderr
    no_traceback(r)
    assert not (tmp_path / "c.lcmlog").exists()
    assert leftovers(tmp_path) == []
    e = tmp_path / "empty.lcmlog"
    e.write_bytes(b"\x00" * 100)
    r = tool("fixcombine", e, "-o", tmp_path / "f.lcmlog", check=False)
    assert r.returncode == 1 and "no readable HIPAP event" in r.stderr
    r = tool("lcm2can", e, "-o", tmp_path / "f.log", check=False)
    assert r.returncode == 1 and "no sensor event" in r.stderr
    assert not (tmp_path / "f.lcmlog").exists() and not (tmp_path / "f.log").exists()


@pytest.mark.parametrize("where", ["missing/dir/o.lcmlog", ".", "file/o.lcmlog"])
def test_bad_output_path_is_one_line_exit_1(can_log, tmp_path, where):
    (tmp_path / "file").write_text("x")
    (tmp_path / "d.log").mkdir()
    out = tmp_path / where
    for name, args in (("can2lcm", [can_log]), ("serial2lcm", [SERIAL_DUMP, "--config", SERIAL_INI]),
                       ("fixcombine", [VESSEL]), ("lcm2can", [MISSION])):
        o = out
        if name == "lcm2can":      # a dump's format is its suffix
            o = tmp_path / "d.log" if where == "." else out.with_suffix(".log")
        r = tool(name, *args, "-o", o, check=False)
        assert r.returncode == 1, (name, r.stderr)
        lines = no_traceback(r)
        assert len(lines) == 1 and str(o) in lines[0], (name, r.stderr)


def test_sigterm_during_a_conversion_leaves_no_output(full_can_log, tmp_path):
    big = full_can_log
    out = tmp_path / "o.lcmlog"
    p = subprocess.Popen([os.path.join(BIN, "aidnav-can2lcm"), str(big), "-o", str(out)],
                         stderr=subprocess.PIPE, text=True)
    # wait until it is writing its temporary, then stop it
    t_end = time.monotonic() + 60
    while not leftovers(tmp_path) and time.monotonic() < t_end and p.poll() is None:
        time.sleep(0.05)
    time.sleep(0.3)
    assert p.poll() is None, "finished before the signal: make the input larger"
    p.send_signal(signal.SIGTERM)
    p.wait(timeout=30)
    assert p.returncode == 128 + signal.SIGTERM
    assert not out.exists() and leftovers(tmp_path) == []


def test_help_documents_the_exit_status():
    for name in ("can2lcm", "serial2lcm", "fixcombine", "lcm2can"):
        r = tool(name, "--help")
        assert "Exit status: 0 done; 1 bad input or path" in r.stdout, name
    doc = open(os.path.join(REPO, "docs", "CAN-SERIAL.md")).read()
    assert "exit 0 ok, 2 bad usage (or an output that is an input), 1 bad input" in doc
