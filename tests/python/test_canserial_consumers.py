"""Defects found by real consumers of the CAN/serial outputs (issue 13,
items 3, 4, 6, 7), each checked with the consumer's own reader where one
is installed: pynmea2 for NMEA, can-utils' asc2log and python-can's
ASCReader for ASC, lcm-gen's own code for the old vessel_heading_t, pyproj
for UTM."""
import datetime
import math
import os
import shutil
import subprocess
import sys
import textwrap

import can
import pymap3d
import pynmea2
import pytest

from canserial_util import BIN, decode, read_events, tool

import aidnav
pass
from aidnav.sim import dumps
from aidnav.can import lcm2can
from aidnav.serial import parsers as P

LAT, LON = 59.25, 5.60
T0 = 1_780_300_800_000_000          # 2026-06-01 08:00:00 UTC


# ------------------------------------------------ 6. NMEA time of day rounding
@pytest.mark.parametrize("utime_s,want", [
    ("2026-06-01T08:00:59.994999", "080059.99"),
    ("2026-06-01T08:00:59.995000", "080100.00"),     # was 080060.00
    ("2026-06-01T08:59:59.995000", "090000.00"),     # end of an hour
    ("2026-06-01T23:59:59.995000", "000000.00"),     # end of the day
    ("2026-06-01T23:59:59.994999", "235959.99"),
    ("2026-06-01T12:34:56.005000", "123456.01"),     # half up
    ("2026-06-01T12:34:56.000000", "123456.00"),
])
def test_nmea_time_is_rounded_as_a_whole_and_reads_back_with_pynmea2(utime_s, want):
    dt = datetime.datetime.fromisoformat(utime_s).replace(tzinfo=datetime.timezone.utc)
    utime = int(dt.timestamp()) * 1_000_000 + dt.microsecond
    hms = dumps._hms(utime)
    assert hms == want
    s = pynmea2.parse(P.nmea_sentence(f"GPGGA,{hms},5915.0000000,N,00536.0000000,E,2,10,0.7,0.0,M,0.0,M,1.0,0001"))
    rounded = dt + datetime.timedelta(microseconds=5_000 - (dt.microsecond + 5_000) % 10_000)
    assert s.timestamp.replace(tzinfo=None) == rounded.time().replace(tzinfo=None)
    assert int(hms[4:6]) < 60 and int(hms[2:4]) < 60 and int(hms[0:2]) < 24


# ------------------------------------------------ 4. ASC date = first frame
def _asc(tmp_path, t0):
    frames = [(t0 + k * 100_000, 0x110, False, bytes([k, 0, 0, 0, 0, 0, 0, 0])) for k in range(5)]
    path = str(tmp_path / "m.asc")
    lcm2can.write_dump(frames, path)
    return frames, path


def test_asc_date_line_is_the_first_frame_not_the_time_of_writing(tmp_path):
    t0 = 1_600_000_000_007_000           # 2020-09-13 12:26:40.007 UTC
    frames, path = _asc(tmp_path, t0)
    lines = open(path).read().splitlines()
    want = datetime.datetime.fromtimestamp(t0 / 1e6).strftime("%a %b %d %H:%M:%S.007 %Y")
    assert lines[0] == f"date {want}"
    assert lines[3] == f"Begin Triggerblock {want}"
    # python-can's reader dates the frames from the `date` line when there
    # is no Begin Triggerblock (older files): drop it to read the date alone
    only_date = tmp_path / "d.asc"
    only_date.write_text("\n".join(l for l in lines if not l.startswith("Begin Triggerblock")) + "\n")
    got = [m.timestamp for m in can.ASCReader(str(only_date), relative_timestamp=False)]
    assert [round(t * 1e6) for t in got] == [f[0] for f in frames]


def test_asc_without_frames_is_still_a_valid_file(tmp_path):
    path = str(tmp_path / "e.asc")
    lcm2can.write_dump([], path)
    text = open(path).read().splitlines()
    assert text[0].startswith("date ") and text[1] == "base hex  timestamps absolute"
    assert list(can.ASCReader(path)) == []


def _de_locale(tmp_path):
    """asc2log (can-utils 2020.11) reads a 24-hour `date` line with
    setlocale(LC_TIME, "de_DE"): build that locale in a private LOCPATH."""
    if not shutil.which("localedef") or not os.path.isdir("/usr/share/i18n/locales"):
        return None
    loc = tmp_path / "locale"
    loc.mkdir()
    r = subprocess.run(["localedef", "-i", "de_DE", "-f", "ISO-8859-1", str(loc / "de_DE")],
                       capture_output=True, text=True)
    return str(loc) if (loc / "de_DE").exists() else None


@pytest.mark.skipif(not shutil.which("asc2log"), reason="can-utils not installed (scripts/deps-apt.sh)")
def test_asc2log_keeps_the_mission_date(tmp_path):
    t0 = 1_600_000_000_007_000           # September: the same month abbreviation in de_DE
    frames, path = _asc(tmp_path, t0)
    locpath = _de_locale(tmp_path)
    if locpath is None:
        pytest.skip("no de_DE locale source for asc2log's date parser")
    env = dict(os.environ, LOCPATH=locpath, TZ="UTC")
    r = subprocess.run(["asc2log", "-I", path], capture_output=True, text=True, env=env, timeout=30)
    assert r.returncode == 0, r.stderr
    assert "Not able to determine original log file date" not in r.stderr
    got = [float(l.split()[0].strip("()")) for l in r.stdout.splitlines() if l.startswith("(")]
    assert len(got) == len(frames)
    # asc2log's mktime() runs on an uninitialised struct tm (tm_isdst): its
    # result may be one hour off; the date, and every frame relative to the
    # first to the microsecond, are the mission's
    off = got[0] - t0 / 1e6
    assert abs(off) < 1e-3 or abs(abs(off) - 3600) < 1e-3, off
    assert [round((g - got[0]) * 1e6) for g in got] == [f[0] - t0 for f in frames]


# ------------------------------------------------ 3. vessel_heading_t is its own type
OLD_VESSEL_HEADING = """
package aidnav;
struct vessel_heading_t
{
    int64_t utime;
    double  heading_rad;
}
"""


def _old_type(tmp_path):
    """The vessel_heading_t of before the reference field, as lcm-gen makes it."""
    d = tmp_path / "old"
    d.mkdir()
    (d / "vessel_heading_t.lcm").write_text(OLD_VESSEL_HEADING)
    lcm_gen = os.path.join(os.path.dirname(sys.executable), "lcm-gen")
    subprocess.run([lcm_gen, "-p", "--ppath", str(d / "py"), str(d / "vessel_heading_t.lcm")], check=True)
    src = (d / "py" / "aidnav" / "vessel_heading_t.py").read_text()
    ns = {}
    exec(compile(src, "old_vessel_heading_t.py", "exec"), ns)
    return ns["vessel_heading_t"]


def test_heading_types_have_distinct_fingerprints(tmp_path):
    fps = {n: getattr(aidnav, n)._get_packed_fingerprint() for n in dir(aidnav) if n.endswith("_t")}
    assert len(set(fps.values())) == len(fps), fps
    old = _old_type(tmp_path)
    assert old._get_packed_fingerprint() == aidnav.heading_t._get_packed_fingerprint()
    assert old._get_packed_fingerprint() != aidnav.vessel_heading_t._get_packed_fingerprint()


def vessel_dump(path, hipap_fields, extra=(), gps=True, heading_deg=90.0, tod="080000.00", t0=T0):
    lat_m = (LAT - int(LAT)) * 60
    lon_m = (LON - int(LON)) * 60
    lines = []
    if gps:
        lines.append((t0 / 1e6, "vessel_gps", P.nmea_sentence(
            f"GPGGA,{tod},{int(LAT):02d}{lat_m:010.7f},N,{int(LON):03d}{lon_m:010.7f},E,2,10,0.7,0.0,M,0.0,M,1.0,0001")))
        lines.append((t0 / 1e6, "vessel_heading", P.nmea_sentence(f"HEHDT,{heading_deg:.2f},T")))
    for k, f in enumerate(hipap_fields):
        lines.append((t0 / 1e6 + 0.2 + 0.01 * k, "hipap", P.nmea_sentence(f"PSIMSSB,{tod},B01,{f}")))
    lines += list(extra)
    lines.sort(key=lambda l: l[0])
    with open(path, "w") as f:
        for t, port, rec in lines:
            f.write(f"{t:.6f} {port} {rec}\n")


def test_serial2lcm_writes_true_north_reference(tmp_path):
    vessel_dump(tmp_path / "v.dump", ["A,,C,H,M,20.00,100.00,300.00,1.50,N,,"])
    tool("serial2lcm", tmp_path / "v.dump", "-o", tmp_path / "v.lcmlog")
    hd = [aidnav.vessel_heading_t.decode(d) for _, c, d in read_events(tmp_path / "v.lcmlog")
          if c == "VESSEL_HEADING"]
    assert len(hd) == 1 and hd[0].reference == aidnav.vessel_heading_t.TRUE_NORTH
    assert hd[0].heading_rad == pytest.approx(math.pi / 2)


def _rewrite_headings(src, dst, fn):
    import lcm
    out = lcm.EventLog(str(dst), "w", overwrite=True)
    for ts, c, d in read_events(src):
        if c == "VESSEL_HEADING":
            d = fn(aidnav.vessel_heading_t.decode(d))
        out.write_event(ts, c, d)
    out.close()


def test_old_vessel_heading_logs_still_read_with_a_one_line_notice(tmp_path):
    old = _old_type(tmp_path)
    vessel_dump(tmp_path / "v.dump", ["A,,C,H,M,20.00,100.00,300.00,1.50,N,,"])
    tool("serial2lcm", tmp_path / "v.dump", "-o", tmp_path / "new.lcmlog")

    def as_old(m):
        o = old()
        o.utime, o.heading_rad = m.utime, m.heading_rad
        return o.encode()
    _rewrite_headings(tmp_path / "new.lcmlog", tmp_path / "old.lcmlog", as_old)
    r_new = tool("fixcombine", tmp_path / "new.lcmlog", "-o", tmp_path / "f_new.lcmlog")
    r_old = tool("fixcombine", tmp_path / "old.lcmlog", "-o", tmp_path / "f_old.lcmlog")
    assert "old vessel_heading_t" not in r_new.stderr
    notice = [l for l in r_old.stderr.splitlines() if "old vessel_heading_t" in l]
    assert len(notice) == 1 and str(tmp_path / "old.lcmlog") in notice[0]
    assert "0x" + aidnav.heading_t._get_packed_fingerprint().hex() in notice[0]
    a = decode(read_events(tmp_path / "f_new.lcmlog"), "POSITION_FIX")
    b = decode(read_events(tmp_path / "f_old.lcmlog"), "POSITION_FIX")
    assert len(a) == 1 and [m.encode() for _, m in a] == [m.encode() for _, m in b]


def test_heading_not_relative_to_true_north_is_not_used_and_said(tmp_path):
    vessel_dump(tmp_path / "v.dump", ["A,,C,H,M,20.00,100.00,300.00,1.50,N,,"])
    tool("serial2lcm", tmp_path / "v.dump", "-o", tmp_path / "v.lcmlog")

    def grid(m):
        m.reference = aidnav.vessel_heading_t.GRID_NORTH
        return m.encode()
    _rewrite_headings(tmp_path / "v.lcmlog", tmp_path / "g.lcmlog", grid)
    r = tool("fixcombine", tmp_path / "g.lcmlog", "-o", tmp_path / "f.lcmlog")
    assert "0 of 1 HiPAP positions" in r.stderr
    assert "no VESSEL_HEADING around the fix time: 1" in r.stderr
    assert "VESSEL_HEADING not relative to true north, not used: 1" in r.stderr


@pytest.mark.skipif(not os.access(os.path.join(BIN, "aidnav-smooth"), os.X_OK), reason="aidnav-smooth not built")
def test_smoother_refuses_a_vessel_heading_on_the_vehicle_heading_channel(tmp_path):
    """The point of distinct fingerprints: a true vessel heading sent on
    HEADING is refused by the C decoder instead of being read as magnetic."""
    import lcm
    fixture = os.path.join(os.path.dirname(BIN), "..", "fixtures", "mission-small", "vehicle.lcmlog")
    log = lcm.EventLog(str(tmp_path / "veh.lcmlog"), "w", overwrite=True)
    n_bad = 0
    for ts, c, d in read_events(fixture):
        if c == "HEADING" and n_bad < 3:
            h = aidnav.heading_t.decode(d)
            v = aidnav.vessel_heading_t()
            v.utime, v.heading_rad, v.reference = h.utime, h.heading_rad, v.TRUE_NORTH
            d, n_bad = v.encode(), n_bad + 1
        log.write_event(ts, c, d)
    log.close()
    vessel = os.path.join(os.path.dirname(fixture), "vessel.lcmlog")
    r = subprocess.run([os.path.join(BIN, "aidnav-smooth"), str(tmp_path / "veh.lcmlog"), vessel,
                        "-o", str(tmp_path / "out.lcmlog")], capture_output=True, text=True, timeout=300)
    fp = aidnav.vessel_heading_t._get_packed_fingerprint().hex()
    assert f"has fingerprint 0x{fp}, not aidnav.heading_t's" in r.stderr


# ------------------------------------------------ 7. PSIMSSB U / R / E and ZDA
# the transponder 100 m north and 40 m east of the antenna (heading 90 deg)
DN, DE, DEPTH = 100.0, 40.0, 300.0


def _target():
    lat, lon, _ = pymap3d.ned2geodetic(DN, DE, 0.0, LAT, LON, 0.0)
    return float(lat), float(lon)


def _forms():
    import pyproj
    lat, lon = _target()
    tr = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True)
    east, north = tr.transform(lon, lat)
    return {
        # heading 90: forward = east, starboard = south (H default x starboard, y forward)
        "C/H": f"A,,C,H,M,{-DN:.3f},{DE:.3f},{DEPTH:.2f},1.50,N,,",
        "C/N": f"A,,C,N,M,{DE:.3f},{DN:.3f},{DEPTH:.2f},1.50,N,,",     # x east, y north
        "C/E": f"A,,C,E,M,{DE:.3f},{DN:.3f},{DEPTH:.2f},1.50,N,,",     # x east, y north
        "U": f"A,,U,N,M,{north:.3f},{east:.3f},{DEPTH:.2f},1.50,N,,",  # x northing, y easting
        "R": f"A,,R,N,M,{math.radians(lat):.12f},{math.radians(lon):.12f},{DEPTH:.2f},1.50,N,,",
    }


def _fixes(tmp_path, fields, config=None, gps=True, name="v"):
    dump = tmp_path / f"{name}.dump"
    vessel_dump(dump, fields, gps=gps)
    tool("serial2lcm", dump, "-o", tmp_path / f"{name}.lcmlog")
    args = [tmp_path / f"{name}.lcmlog", "-o", tmp_path / f"{name}.fix.lcmlog"]
    if config:
        args += ["--config", config]
    r = tool("fixcombine", *args, check=False)
    return r, [m for _, m in decode(read_events(tmp_path / f"{name}.fix.lcmlog"), "POSITION_FIX")] \
        if r.returncode == 0 else []


def test_every_psimssb_form_gives_the_same_position(tmp_path):
    forms = _forms()
    r, fixes = _fixes(tmp_path, list(forms.values()))
    assert r.returncode == 0, r.stderr
    assert f"{len(forms)} of {len(forms)} HiPAP positions" in r.stderr, r.stderr
    lat, lon = _target()
    slant = math.sqrt(DN ** 2 + DE ** 2 + DEPTH ** 2)
    for form, f in zip(forms, fixes):
        n, e, _ = pymap3d.geodetic2ned(f.latitude_deg, f.longitude_deg, 0.0, lat, lon, 0.0)
        # telegram resolution: 1 mm (C, U), 1e-12 rad = 6 um (R)
        assert math.hypot(n, e) < 2e-3, (form, n, e)
        assert f.depth_m == DEPTH
        assert f.slant_range_m == pytest.approx(slant, abs=5e-3), form
    # C: APOS accuracy + GPS + heading terms; U/R: APOS merged the GNSS, its accuracy alone
    c_sig = math.sqrt(1.5 ** 2 + 0.5 ** 2 + (math.radians(0.05) * math.hypot(DN, DE)) ** 2)
    assert [round(f.sigma_north_m, 9) for f in fixes] == [round(c_sig, 9)] * 3 + [1.5, 1.5]


def test_utm_and_radian_telegrams_need_no_vessel_gps(tmp_path):
    forms = _forms()
    cfg = tmp_path / "fc.ini"
    cfg.write_text("[fixcombine]\nutm_zone = 32N\n")
    r, fixes = _fixes(tmp_path, [forms["U"], forms["R"], forms["C/N"]], config=cfg, gps=False)
    assert r.returncode == 0, r.stderr
    assert "2 of 3 HiPAP positions" in r.stderr and "no VESSEL_GPS around the fix time: 1" in r.stderr
    lat, lon = _target()
    for f in fixes:
        n, e, _ = pymap3d.geodetic2ned(f.latitude_deg, f.longitude_deg, 0.0, lat, lon, 0.0)
        assert math.hypot(n, e) < 2e-3
        assert f.slant_range_m == -1.0      # unknown without the vessel: the smoother uses depth
    # without utm_zone and without a GPS position the zone is unknown: skipped, said
    r, fixes = _fixes(tmp_path, [forms["U"]], gps=False, name="nz")
    assert r.returncode == 0 and fixes == []
    assert "UTM telegram without utm_zone in [fixcombine] nor VESSEL_GPS around: 1" in r.stderr


def test_utm_axes_zone_and_bad_config(tmp_path):
    import pyproj
    lat, lon = _target()
    # the same point in the neighbouring zone 31 (as a project zone), easting first
    east, north = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32631", always_xy=True).transform(lon, lat)
    cfg = tmp_path / "fc.ini"
    cfg.write_text("[fixcombine]\nutm_zone = 31N\nhipap_u_axes = easting,northing\n")
    r, fixes = _fixes(tmp_path, [f"A,,U,N,M,{east:.3f},{north:.3f},{DEPTH:.2f},,N,,"], config=cfg)
    assert r.returncode == 0, r.stderr
    n, e, _ = pymap3d.geodetic2ned(fixes[0].latitude_deg, fixes[0].longitude_deg, 0.0, lat, lon, 0.0)
    assert math.hypot(n, e) < 2e-3 and fixes[0].sigma_north_m == -1.0
    bad = tmp_path / "bad.ini"
    bad.write_text("[fixcombine]\nutm_zone = 61X\n")
    r, _ = _fixes(tmp_path, [f"A,,U,N,M,{north:.3f},{east:.3f},{DEPTH:.2f},,N,,"], config=bad, name="b")
    assert r.returncode == 1 and "utm_zone '61X'" in r.stderr and "Traceback" not in r.stderr


def test_polar_coordinates_are_still_skipped_and_said(tmp_path):
    r, fixes = _fixes(tmp_path, ["A,,P,H,M,45.0,100.0,300.00,,N,,"])
    assert fixes == [] and "HiPAP coordinates P/H not supported" in r.stderr


def test_zda_gives_the_date_when_the_logger_clock_is_days_off(tmp_path):
    # the logger's clock is 3 days and 2 h behind; the telegrams' times of day
    # are right, and ZDA on the GPS port tells the date
    skew = (3 * 86400 + 7200) * 1_000_000
    recv = T0 - skew
    dump = tmp_path / "z.dump"
    vessel_dump(dump, ["A,,C,N,M,40.000,100.000,300.00,,N,,"], t0=recv,
                extra=[(recv / 1e6 - 0.5, "vessel_gps", P.nmea_sentence("GPZDA,075959.50,01,06,2026,00,00"))])
    tool("serial2lcm", dump, "-o", tmp_path / "z.lcmlog")
    ev = read_events(tmp_path / "z.lcmlog")
    gps = [aidnav.vessel_gps_t.decode(d).utime for _, c, d in ev if c == "VESSEL_GPS"]
    hip = [aidnav.hipap_t.decode(d).utime for _, c, d in ev if c == "HIPAP"]
    assert gps == [T0] and hip == [T0]
    # without the ZDA the same telegrams land on the logger's (wrong) day
    vessel_dump(dump, ["A,,C,N,M,40.000,100.000,300.00,,N,,"], t0=recv)
    tool("serial2lcm", dump, "-o", tmp_path / "n.lcmlog")
    gps = [aidnav.vessel_gps_t.decode(d).utime for _, c, d in read_events(tmp_path / "n.lcmlog")
           if c == "VESSEL_GPS"]
    assert gps == [T0 - 3 * 86400 * 1_000_000]


def test_bad_zda_is_a_counted_bad_record(tmp_path):
    dump = tmp_path / "z.dump"
    vessel_dump(dump, ["A,,C,N,M,40.000,100.000,300.00,,N,,"],
                extra=[(T0 / 1e6 - 0.5, "vessel_gps", P.nmea_sentence("GPZDA,075959.50,31,02,2026,00,00"))])
    r = tool("serial2lcm", dump, "-o", tmp_path / "z.lcmlog")
    assert "line 1: ZDA date 2026-02-31 does not exist" in r.stderr and "bad records 1" in r.stderr
