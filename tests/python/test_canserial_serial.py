"""Serial telegram parsers and aidnav-serial2lcm on fixtures in the real formats."""
import math
import os
import pty
import subprocess
import time

import gsw
import pytest

from canserial_util import FIX_SERIAL, read_events, tool

import aidnav
from aidnav.serial import parsers as P
from aidnav.seawater import depth_from_pressure, pressure_from_depth

DUMP = os.path.join(FIX_SERIAL, "vessel_vehicle.dump")
INI = os.path.join(FIX_SERIAL, "vessel_vehicle.ini")
TYPES = {"VESSEL_GPS": aidnav.vessel_gps_t, "VESSEL_HEADING": aidnav.vessel_heading_t,
         "VESSEL_ATTITUDE": aidnav.vessel_attitude_t, "HIPAP": aidnav.hipap_t,
         "HEADING": aidnav.heading_t, "DVL": aidnav.dvl_t, "DEPTH": aidnav.depth_t}


def msgs(path, chan):
    return [(ts, TYPES[chan].decode(d)) for ts, c, d in read_events(path) if c == chan]


# ---------------------------------------------------------------- parsers
def test_gga_is_parsed_with_height_above_ellipsoid():
    r = P.parse_text("$GPGGA,221320.00,6324.123456,N,01023.654321,E,2,09,0.8,12.3,M,39.7,M,1.4,0123*7B")
    assert r.kind == "GGA" and r.quality == 2 and r.sats == 9
    assert r.lat_deg == pytest.approx(63 + 24.123456 / 60, abs=1e-12)
    assert r.lon_deg == pytest.approx(10 + 23.654321 / 60, abs=1e-12)
    assert r.height_m == pytest.approx(52.0) and r.tod_s == 22 * 3600 + 13 * 60 + 20


def test_hdg_applies_deviation_and_variation():
    r = P.parse_text(P.nmea_sentence("HCHDG,098.3,0.5,E,2.6,W"))
    assert math.degrees(r.magnetic_rad) == pytest.approx(98.8)
    assert math.degrees(r.true_rad) == pytest.approx(96.2)


def test_psimssb_is_registered_with_pynmea2():
    import pynmea2
    s = pynmea2.parse("$PSIMSSB,221319.90,B01,A,,C,H,M,12.34,-56.78,345.60,1.25,N,,*45")
    assert isinstance(s, P.SIMSSB)
    r = P.parse_text("$PSIMSSB,221319.90,B01,A,,C,H,M,12.34,-56.78,345.60,1.25,N,,*45")
    assert (r.tp_code, r.status_ok, r.coord, r.orient, r.x, r.y, r.depth_m, r.accuracy_m) == \
        ("B01", True, "C", "H", 12.34, -56.78, 345.6, 1.25)


def test_pd6_ship_frame_and_status():
    r = P.parse_text(":BS,+00015,+02100,-00004,A")
    assert r.vel_body == [2.1, 0.015, 0.004] and r.ok
    assert not P.parse_text(":BS,+00015,+02100,-00004,V").ok
    assert not P.parse_text(":BS,-32768,-32768,-32768,A").ok
    ts = P.parse_text(":TS,23111422132000,35.0,+08.5,0345.0,1487.2,000")
    assert ts.utime == 1_700_000_000_000_000


def test_pd0_bottom_track_sign_is_opposite_to_pd6_and_checksum_checked():
    b = P.pd0_ensemble([0.015, 2.1, 0.004], utime=1_700_000_000_100_000)
    # the raw PD0 bottom velocity is the bottom relative to the DVL: negative forward
    import struct
    off = struct.unpack_from("<3H", b, 6)[2]
    assert struct.unpack_from("<h", b, off + 24 + 2)[0] == -2100
    r = P.parse_binary(b)
    assert r.vel == [0.015, 2.1, 0.004] and r.frame == "ship" and r.utime == 1_700_000_000_100_000
    bad = bytearray(b); bad[40] ^= 1
    with pytest.raises(P.BadRecord, match="checksum"):
        P.parse_binary(bytes(bad))


def test_tss1_fixed_columns_and_roll_converted_to_euler():
    # from the TSS1 layout: ':XXAAAA MHHHHQMRRRR MPPPP'
    line = ":0A0FF0 -0012F 0286 -0115"
    r = P.parse_tss1(line)
    pitch = math.radians(-1.15)
    assert r.pitch_rad == pytest.approx(pitch)
    assert math.asin(math.sin(r.roll_rad) * math.cos(pitch)) == pytest.approx(math.radians(2.86))
    assert r.heave_m == pytest.approx(0.12) and r.valid     # TSS heave up -12 cm -> 0.12 m down
    assert not P.parse_tss1(":0A0FF0 -0012f 0286 -0115").valid
    with pytest.raises(P.BadRecord):
        P.parse_tss1(":0A0FF0 -0012F 0286-0115")             # shifted column
    # a large pitch makes the conversion matter
    line = P.tss1_line(math.radians(20), math.radians(30), 0.0)
    assert math.degrees(P.parse_tss1(line).roll_rad) == pytest.approx(20, abs=0.02)
    assert abs(int(line[15:19]) / 100 - 20) > 2


def test_em3000_binary_attitude():
    b = P.em3000_record(math.radians(10), math.radians(-25), 0.5, math.radians(123.45))
    r = P.parse_binary(b)
    assert math.degrees(r.roll_rad) == pytest.approx(10, abs=0.01)
    assert math.degrees(r.pitch_rad) == pytest.approx(-25, abs=0.005)
    assert r.heave_m == pytest.approx(0.5) and math.degrees(r.true_rad) == pytest.approx(123.45)
    assert not P.parse_binary(bytes([0x9A]) + b[1:]).valid
    with pytest.raises(P.BadRecord):
        P.parse_em3000(b[:9])


def test_psxn23_is_euler():
    r = P.parse_text("$PSXN,23,0.30,-0.97,298.57,0.13*1B")
    assert math.degrees(r.roll_rad) == pytest.approx(0.30) and r.heave_m == 0.13


def test_unesco_1983_check_value_and_gsw_oracle():
    assert depth_from_pressure(10000, 30) == pytest.approx(9712.653, abs=5e-4)
    for p, lat in [(10, 0), (500, 45), (3000, 63.4), (6000, 80)]:
        # UNESCO 1983 vs TEOS-10 (gsw): the formulas differ by < 0.02 %
        assert depth_from_pressure(p, lat) == pytest.approx(-gsw.z_from_p(p, lat), rel=2e-4)
        assert pressure_from_depth(depth_from_pressure(p, lat), lat) == pytest.approx(p, abs=1e-6)


def test_bad_checksum_and_missing_checksum_are_errors():
    with pytest.raises(P.BadRecord, match="checksum"):
        P.parse_text("$HEHDT,045.20,T*00")
    with pytest.raises(P.BadRecord, match="without checksum"):
        P.parse_text("$HEHDT,04")
    assert P.parse_text("$HEHDT,045.20,T", require_checksum=False).kind == "HDT"


# ---------------------------------------------------------------- the tool
def test_serial2lcm_fixture_dump_counts_bad_lines_and_keeps_the_good(tmp_path):
    out = tmp_path / "o.lcmlog"
    r = tool("serial2lcm", DUMP, "--config", INI, "-o", out)
    for n in (15, 16, 17, 18, 19, 20, 21):
        assert f"line {n}:" in r.stderr
    assert "bad records 7" in r.stderr
    (ts, g), = msgs(out, "VESSEL_GPS")
    assert g.utime == 1_700_000_000_000_000 and ts == 1_700_000_000_050_000
    assert g.quality == 2 and g.latitude_deg == pytest.approx(63 + 24.123456 / 60)
    hd = msgs(out, "VESSEL_HEADING")
    assert [round(math.degrees(m.heading_rad), 2) for _, m in hd] == [45.2, 45.3]
    assert hd[0][1].utime == 1_700_000_000_050_000       # receive time - 10 ms latency
    (_, h), = msgs(out, "HIPAP")
    assert h.utime == 1_699_999_999_900_000 and bytes(h.tp_code[:3]) == b"B01"
    assert chr(h.coord) == "C" and chr(h.orient) == "H" and h.accuracy_m == 1.25
    (_, c), = msgs(out, "HEADING")
    assert math.degrees(c.heading_rad) == pytest.approx(98.8)   # magnetic: deviation only
    dv = msgs(out, "DVL")
    assert len(dv) == 2
    assert dv[0][1].utime == 1_700_000_000_000_000 and list(dv[0][1].velocity_m_s) == [2.1, 0.015, 0.004]
    assert dv[1][1].utime == 1_700_000_000_100_000 and list(dv[1][1].velocity_m_s) == pytest.approx([2.1, 0.015, -0.004])
    (_, d), = msgs(out, "DEPTH")
    p_dbar = 504.7385 * 0.6894757293168 - 10.1325
    assert d.depth_m == pytest.approx(-gsw.z_from_p(p_dbar, 63.4), rel=2e-4)
    assert d.depth_m == pytest.approx(depth_from_pressure(p_dbar, 63.4), abs=1e-9)
    att = msgs(out, "VESSEL_ATTITUDE")
    assert len(att) == 3


def test_plain_nmea_file_with_start_time(tmp_path):
    out = tmp_path / "o.lcmlog"
    tool("serial2lcm", os.path.join(FIX_SERIAL, "plain_gps.nmea"), "--start-time",
         "2023-11-14T22:13:20Z", "--as-port", "vessel_gps", "-o", out)
    g = msgs(out, "VESSEL_GPS")
    assert [ts for ts, _ in g] == [1_700_000_000_000_000 + i * 1_000_000 for i in range(3)]
    assert [m.utime for _, m in g] == [ts for ts, _ in g]


def test_live_serial_port_over_a_pty_records_a_dump_and_converts(tmp_path):
    master, slave = pty.openpty()
    name = os.ttyname(slave)
    out, dump = tmp_path / "live.lcmlog", tmp_path / "live.dump"
    proc = subprocess.Popen([os.path.join(os.path.dirname(DUMP), "..", "..", "build", "bin", "aidnav-serial2lcm"),
                             "--port", f"{name}=vessel_heading", "--baud", "9600", "--duration", "4",
                             "--dump", str(dump), "-o", str(out)], stderr=subprocess.PIPE, text=True)
    time.sleep(1.5)
    for hdg in (10.0, 20.0, 30.0):
        os.write(master, (P.nmea_sentence(f"HEHDT,{hdg:.2f},T") + "\r\n").encode())
        time.sleep(0.05)
    _, err = proc.communicate(timeout=30)
    os.close(master); os.close(slave)
    assert proc.returncode == 0, err
    got = [round(math.degrees(m.heading_rad), 2) for _, m in msgs(out, "VESSEL_HEADING")]
    assert got == [10.0, 20.0, 30.0]
    # the recorded dump converts to the same messages
    out2 = tmp_path / "again.lcmlog"
    tool("serial2lcm", dump, "-o", out2)
    assert read_events(out2) == read_events(out)


def test_serial2lcm_usage_and_config_errors(tmp_path):
    assert tool("serial2lcm", "-o", tmp_path / "x", check=False).returncode == 2
    bad = tmp_path / "bad.ini"
    bad.write_text("[port gps]\nrole = lighthouse\n")
    r = tool("serial2lcm", DUMP, "--config", bad, "-o", tmp_path / "x", check=False)
    assert r.returncode == 1 and "lighthouse" in r.stderr
