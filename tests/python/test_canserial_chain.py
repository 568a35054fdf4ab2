"""aidnav-fixcombine geometry and the whole chain from raw dumps:
aidnav-sim -> CAN + serial dumps -> can2lcm / serial2lcm / fixcombine ->
aidnav-smooth, against aidnav-smooth on the simulator's own LCM log."""
import math
import os
import subprocess
import sys

import lcm
import pymap3d
import pytest

from canserial_util import BIN, REPO, decode, read_events, tool

import aidnav
from aidnav.serial import parsers as P

LAT, LON = 59.25, 5.60
T0 = 1_780_300_800_000_000


def vessel_dump(path, hipap_fields, heading_deg=90.0, extra=()):
    lat_m = (LAT - int(LAT)) * 60
    lon_m = (LON - int(LON)) * 60
    lines = [
        (T0 / 1e6, "vessel_gps", P.nmea_sentence(
            f"GPGGA,080000.00,{int(LAT):02d}{lat_m:010.7f},N,{int(LON):03d}{lon_m:010.7f},E,2,10,0.7,0.0,M,0.0,M,1.0,0001")),
        (T0 / 1e6, "vessel_heading", P.nmea_sentence(f"HEHDT,{heading_deg:.2f},T")),
        (T0 / 1e6 + 0.2, "hipap", P.nmea_sentence(f"PSIMSSB,080000.00,B01,{hipap_fields}")),
    ] + list(extra)
    with open(path, "w") as f:
        for t, port, rec in lines:
            f.write(f"{t:.6f} {port} {rec}\n")


def fix_ned(tmp_path, hipap_fields, config=None, heading_deg=90.0):
    dump = tmp_path / "v.dump"
    vessel_dump(dump, hipap_fields, heading_deg)
    ves, fixes = tmp_path / "v.lcmlog", tmp_path / "f.lcmlog"
    tool("serial2lcm", dump, "-o", ves)
    args = [ves, "-o", fixes] + (["--config", config] if config else [])
    r = tool("fixcombine", *args)
    out = decode(read_events(fixes), "POSITION_FIX")
    if not out:
        return None, r.stderr
    f = out[0][1]
    n, e, _ = pymap3d.geodetic2ned(f.latitude_deg, f.longitude_deg, 0.0, LAT, LON, 0.0)
    return (n, e, f), r.stderr


def test_hipap_h_frame_default_axes_x_starboard_y_forward(tmp_path):
    # heading east: 100 m forward = 100 m east, 20 m starboard = 20 m south
    (n, e, f), _ = fix_ned(tmp_path, "A,,C,H,M,20.00,100.00,300.00,1.50,N,,")
    assert n == pytest.approx(-20, abs=1e-3) and e == pytest.approx(100, abs=1e-3)
    assert f.depth_m == 300.0 and f.slant_range_m == pytest.approx(math.sqrt(100 ** 2 + 20 ** 2 + 300 ** 2))
    want = math.sqrt(1.5 ** 2 + 0.5 ** 2 + (math.radians(0.05) * math.hypot(100, 20)) ** 2)
    assert f.sigma_north_m == pytest.approx(want) and f.sigma_east_m == pytest.approx(want)


def test_hipap_axes_alignment_and_lever_arms_are_configurable(tmp_path):
    cfg = tmp_path / "fc.ini"
    cfg.write_text("[fixcombine]\nhipap_h_axes = forward,starboard\nhipap_alignment_deg = 1.0\n"
                   "antenna_lever_arm_m = 0,0,-20\ntransducer_lever_arm_m = 10,0,5\n")
    # x is forward now, the alignment turns it 1 deg clockwise, and the
    # transducer is 10 m forward of the antenna (lever arms need attitude)
    dump = tmp_path / "v2.dump"
    vessel_dump(dump, "A,,C,H,M,100.00,0.00,300.00,1.50,N,,",
                extra=[(T0 / 1e6, "vessel_mru", P.tss1_line(0.0, 0.0, 0.0))])
    tool("serial2lcm", dump, "-o", tmp_path / "v2.lcmlog")
    tool("fixcombine", tmp_path / "v2.lcmlog", "-o", tmp_path / "f2.lcmlog", "--config", cfg)
    (_, f), = decode(read_events(tmp_path / "f2.lcmlog"), "POSITION_FIX")
    n, e, _ = pymap3d.geodetic2ned(f.latitude_deg, f.longitude_deg, 0.0, LAT, LON, 0.0)
    a = math.radians(91.0)
    assert n == pytest.approx(100 * math.cos(a), abs=1e-3)
    assert e == pytest.approx(10 + 100 * math.sin(a), abs=1e-3)


def test_fixes_without_attitude_for_lever_arms_and_status_v_are_skipped_and_counted(tmp_path):
    cfg = tmp_path / "fc.ini"
    cfg.write_text("[fixcombine]\ntransducer_lever_arm_m = 10,0,5\n")
    res, err = fix_ned(tmp_path, "A,,C,H,M,1.00,2.00,300.00,1.50,N,,", config=cfg)
    assert res is None and "no VESSEL_ATTITUDE" in err
    res, err = fix_ned(tmp_path, "V,,C,H,M,,,,,N,,")
    assert res is None and "HiPAP status V: 1" in err


def test_hipap_north_oriented_and_no_accuracy(tmp_path):
    (n, e, f), _ = fix_ned(tmp_path, "A,,C,N,M,30.00,40.00,300.00,,N,,")   # x east, y north
    assert n == pytest.approx(40, abs=1e-3) and e == pytest.approx(30, abs=1e-3)
    assert f.sigma_north_m <= 0    # no APOS accuracy: the smoother's model applies


def _have(*names):
    return [n for n in names if not os.access(os.path.join(BIN, n), os.X_OK)]


def test_end_to_end_from_raw_dumps_gives_the_same_smoothed_track(tmp_path):
    missing = _have("aidnav-sim", "aidnav-smooth")
    if missing:
        pytest.skip(f"{', '.join(missing)} not built: the end-to-end comparison needs them")
    direct = tmp_path / "direct.lcmlog"
    # the simulator writes the raw dumps beside the direct log (issue: aidnav-sim --can-dump --serial-dump)
    tool("sim", "--scenario", "paper", "--seed", "3", "--duration", "400", "-o", direct, "--quiet",
         "--can-dump", tmp_path / "vehicle.blf", "--serial-dump", tmp_path / "vessel.dump")
    tool("can2lcm", tmp_path / "vehicle.blf", "-o", tmp_path / "vehicle.lcmlog")
    tool("serial2lcm", tmp_path / "vessel.dump", "-o", tmp_path / "vessel.lcmlog")
    r = tool("fixcombine", tmp_path / "vessel.lcmlog", "-o", tmp_path / "fixes.lcmlog")
    assert "400 of 400" in r.stderr
    # the fixes: the $PSIMSSB x/y carry centimetres -> <= sqrt(2) * 5 mm
    fa = [m for _, m in decode(read_events(direct), "POSITION_FIX")]
    fb = [m for _, m in decode(read_events(tmp_path / "fixes.lcmlog"), "POSITION_FIX")]
    assert [m.utime for m in fa] == [m.utime for m in fb]
    for a, b in zip(fa, fb):
        n, e, _ = pymap3d.geodetic2ned(b.latitude_deg, b.longitude_deg, 0, a.latitude_deg, a.longitude_deg, 0)
        assert math.hypot(n, e) <= 0.0072
        assert abs(a.sigma_north_m - b.sigma_north_m) <= 0.002
    tool("smooth", direct, "-o", tmp_path / "nav_direct.lcmlog")
    tool("smooth", tmp_path / "vehicle.lcmlog", tmp_path / "fixes.lcmlog", "-o", tmp_path / "nav_raw.lcmlog")
    na = {m.utime: m for m in (aidnav.nav_t.decode(d) for _, c, d in read_events(tmp_path / "nav_direct.lcmlog") if c == "NAV_SMOOTHED")}
    nb = {m.utime: m for m in (aidnav.nav_t.decode(d) for _, c, d in read_events(tmp_path / "nav_raw.lcmlog") if c == "NAV_SMOOTHED")}
    assert len(na) > 1000 and set(na) == set(nb)
    worst_pos = max(math.hypot(na[t].north_m - nb[t].north_m, na[t].east_m - nb[t].east_m) for t in na)
    worst_hdg = max(abs(math.remainder(na[t].heading_rad - nb[t].heading_rad, 2 * math.pi)) for t in na)
    # Bound (docs/CAN-SERIAL.md): fix telegram rounding <= 7.1 mm per fix,
    # CAN LSBs (1 mm/s DVL, 1e-5 rad attitude, 1e-6 rad/s rates, 1e-4 rad
    # compass) add < 5 mm over 400 s; measured 5.3 mm and 0.0003 deg.
    assert worst_pos <= 0.02, worst_pos
    assert math.degrees(worst_hdg) <= 0.005, math.degrees(worst_hdg)
