#!/usr/bin/env python3
"""aidnav-fixcombine: vessel DGPS + heading + attitude + HiPAP -> POSITION_FIX.

  aidnav-fixcombine VESSEL.lcmlog... -o FIXES.lcmlog [--config F]

For every HIPAP transponder position in Cartesian coordinates (status A,
orientation H, N or E) the vessel's GNSS antenna position (VESSEL_GPS), true heading
(VESSEL_HEADING) and attitude (VESSEL_ATTITUDE) are interpolated to the
acoustic time of validity; the transducer is placed by its lever arm from
the antenna (rotated with roll, pitch and heading), the HiPAP offset is
rotated to north/east (axis convention and alignment from the config) and
added with pymap3d on the WGS-84 ellipsoid.  sigma = sqrt(accuracy^2 +
sigma_gps(quality)^2 + (sigma_heading * horizontal range)^2); without an
APOS accuracy the fix carries sigma <= 0 (the smoother's model applies).
UTM (U, WGS-84, zone from utm_zone or the vessel's GPS position; pyproj)
and geographic-radian (R) telegrams are positions APOS computed itself:
they are taken as they are, sigma = the APOS accuracy.  Skipped fixes are counted by reason.  The output is written to a
temporary beside it and renamed when the run succeeded; inputs without one
readable HIPAP event are an error.  See docs/CAN-SERIAL.md.

{EXIT}
"""
import argparse
import bisect
import configparser
import math
import os
import re
import struct
import sys

import lcm
import numpy as np
import pymap3d

import aidnav
from aidnav import cli
from aidnav import lcmio

PROG = "aidnav-fixcombine"
AXES = {"forward": (1, 0), "aft": (-1, 0), "starboard": (0, 1), "port": (0, -1)}
NAXES = {"north": (1, 0), "south": (-1, 0), "east": (0, 1), "west": (0, -1)}
DEFAULT_GPS_SIGMA = {1: 3.0, 2: 0.5, 4: 0.02, 5: 0.3, 9: 1.0}


class Settings:
    def __init__(self, path=None):
        cp = configparser.ConfigParser(inline_comment_prefixes=(";", "#"))
        if path:
            with open(path) as f:
                cp.read_file(f)
        g = cp["fixcombine"] if cp.has_section("fixcombine") else {}

        def vec(k, d="0,0,0"):
            v = [float(x) for x in g.get(k, d).split(",")]
            if len(v) != 3:
                raise ValueError(f"{k} needs x,y,z")
            return np.array(v)
        self.antenna = vec("antenna_lever_arm_m")
        self.transducer = vec("transducer_lever_arm_m")
        self.alignment = math.radians(float(g.get("hipap_alignment_deg", "0")))
        hx, hy = (s.strip() for s in g.get("hipap_h_axes", "starboard,forward").split(","))
        nx, ny = (s.strip() for s in g.get("hipap_n_axes", "east,north").split(","))
        if hx not in AXES or hy not in AXES or nx not in NAXES or ny not in NAXES:
            raise ValueError("hipap_h_axes takes forward/aft/starboard/port, hipap_n_axes north/south/east/west")
        ex, ey = (s.strip() for s in g.get("hipap_e_axes", "east,north").split(","))
        if ex not in NAXES or ey not in NAXES:
            raise ValueError("hipap_e_axes takes north/south/east/west")
        self.h_axes = (AXES[hx], AXES[hy])
        self.n_axes = (NAXES[nx], NAXES[ny])
        self.e_axes = (NAXES[ex], NAXES[ey])
        self.u_axes = tuple(s.strip() for s in g.get("hipap_u_axes", "northing,easting").split(","))
        if sorted(self.u_axes) != ["easting", "northing"]:
            raise ValueError("hipap_u_axes is northing,easting or easting,northing")
        z = g.get("utm_zone", "").strip().upper()
        if z and not re.fullmatch(r"([1-9]|[1-5][0-9]|60)[NS]", z):
            raise ValueError(f"utm_zone {z!r}: a zone 1..60 and N or S, e.g. 32N")
        self.utm_zone = z or None
        self.max_gap_us = int(float(g.get("max_gap_s", "2.0")) * 1e6)
        self.heading_sigma = math.radians(float(g.get("vessel_heading_sigma_deg", "0.05")))
        self.gps_sigma = dict(DEFAULT_GPS_SIGMA)
        for k, v in g.items():
            if k.startswith("gps_sigma_q"):
                self.gps_sigma[int(k[11:])] = float(v)
        self.transducer_depth = float(g.get("transducer_depth_m", "0"))


class Series:
    """Time series of one vessel channel for interpolation."""

    def __init__(self):
        self.t, self.v = [], []

    def add(self, t, v):
        self.t.append(t)
        self.v.append(v)

    def finish(self):
        order = sorted(range(len(self.t)), key=lambda i: self.t[i])
        self.t = [self.t[i] for i in order]
        self.v = [self.v[i] for i in order]

    def around(self, t, max_gap):
        """(v0, v1, w) with v = v0 + w (v1 - v0), or None when no samples
        bracket t within max_gap (an exact hit needs no bracket)."""
        i = bisect.bisect_left(self.t, t)
        if i < len(self.t) and self.t[i] == t:
            return self.v[i], self.v[i], 0.0
        if i == 0 or i == len(self.t):
            return None
        t0, t1 = self.t[i - 1], self.t[i]
        if t1 - t0 > max_gap:
            return None
        return self.v[i - 1], self.v[i], (t - t0) / (t1 - t0)


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def R_nb(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                              math.sin(pitch), math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


# vessel_heading_t before its `reference` field was identical to heading_t
# (same fields, so the same lcm-gen fingerprint): such a log's VESSEL_HEADING
# events carry heading_t's fingerprint and were true headings by contract.
LEGACY_VESSEL_HEADING_FP = aidnav.heading_t._get_packed_fingerprint()


def vessel_heading(path, data, legacy, on_notice):
    """(utime, true heading) of a VESSEL_HEADING event, or None for a heading
    that is not true (counted by the caller).  Legacy events (the old
    fingerprint) are read as true headings; the first one of a file prints
    a one-line notice.  Anything else raises (a bad event)."""
    if data[:8] == LEGACY_VESSEL_HEADING_FP:
        m = aidnav.heading_t.decode(data)
        if path not in legacy:
            legacy.add(path)
            on_notice(f"{PROG}: {path}: VESSEL_HEADING written with the old vessel_heading_t "
                      f"(fingerprint 0x{LEGACY_VESSEL_HEADING_FP.hex()}, no reference field): "
                      f"read as true headings")
        return m.utime, m.heading_rad
    m = aidnav.vessel_heading_t.decode(data)
    if m.reference != aidnav.vessel_heading_t.TRUE_NORTH:
        return None
    return m.utime, m.heading_rad


def combine(paths, out_path, st, on_error, on_notice=lambda line: print(line, file=sys.stderr)):
    gps, hdg, att, hipap = Series(), Series(), Series(), []
    legacy, skipped_hdg = set(), [0]
    for p in paths:
        for ev, ts, chan, data in lcmio.read_lcm_log(p, on_error):
            try:
                if chan == "VESSEL_GPS":
                    m = aidnav.vessel_gps_t.decode(data)
                    gps.add(m.utime, m)
                elif chan == "VESSEL_HEADING":
                    h = vessel_heading(p, data, legacy, on_notice)
                    if h is None:
                        skipped_hdg[0] += 1
                    else:
                        hdg.add(*h)
                elif chan == "VESSEL_ATTITUDE":
                    m = aidnav.vessel_attitude_t.decode(data)
                    if m.valid:
                        att.add(m.utime, (m.roll_rad, m.pitch_rad))
                elif chan == "HIPAP":
                    hipap.append((ts, aidnav.hipap_t.decode(data), f"{p}: event {ev}"))
            except Exception as e:
                on_error(p, f"event {ev}", f"cannot decode {chan}: {e}")
    for s in (gps, hdg, att):
        s.finish()
    hipap.sort(key=lambda h: h[0])
    skipped = {}
    log = lcm.EventLog(out_path, "w", overwrite=True)
    n = 0
    for ts, h, where in hipap:
        c, o = chr(h.coord), chr(h.orient)
        if not h.status_ok:
            why = "HiPAP status V"
        elif c == "C" and o in "HNE":
            m, why = relative_fix(h, st, gps, hdg, att)
        elif c in "UR":
            m, why = absolute_fix(h, st, gps, hdg, att)
        else:
            why = f"HiPAP coordinates {c}/{o} not supported (C/H, C/N, C/E, U or R)"
        if why:
            skipped[why] = skipped.get(why, 0) + 1
            continue
        try:
            data = m.encode()
        except (struct.error, ValueError, OverflowError) as e:
            on_error(where.split(": event")[0], where.rsplit(": ", 1)[1],
                     f"POSITION_FIX out of range of its LCM type ({e})")
            continue
        log.write_event(ts, "POSITION_FIX", data)
        n += 1
    log.close()
    # headings in another reference than true north (the reference field)
    # cannot be used here: not bad events, but said in the summary
    return n, len(hipap), skipped, skipped_hdg[0]


def transducer(h, st, gps, hdg, att, need_heading):
    """(g, lat, lon, hgt, yaw, d_ned) of the vessel at the HiPAP time: the
    antenna interpolated, the transducer offset d_ned = R_nb (lever
    transducer - lever antenna) from it; or (None, reason)."""
    g = gps.around(h.utime, st.max_gap_us)
    if g is None:
        return None, "no VESSEL_GPS around the fix time"
    if g[0].quality not in st.gps_sigma or g[1].quality not in st.gps_sigma:
        return None, f"GPS quality {g[0].quality} not accepted"
    levers = st.antenna.any() or st.transducer.any()
    hd = None
    if need_heading or levers:
        hd = hdg.around(h.utime, st.max_gap_us)
        if hd is None:
            return None, "no VESSEL_HEADING around the fix time"
    a = None
    if levers:
        a = att.around(h.utime, st.max_gap_us)
        if a is None:
            return None, "no VESSEL_ATTITUDE around the fix time (lever arms need it)"
    g0, g1, w = g
    lat = g0.latitude_deg + w * (g1.latitude_deg - g0.latitude_deg)
    lon = g0.longitude_deg + w * (g1.longitude_deg - g0.longitude_deg)
    hgt = g0.height_m + w * (g1.height_m - g0.height_m)
    if not math.isfinite(hgt):
        hgt = 0.0
    yaw = 0.0
    if hd is not None:
        yaw = hd[0] + w_angle(hd)
    roll = pitch = 0.0
    if a is not None:
        roll = a[0][0] + a[2] * (a[1][0] - a[0][0])
        pitch = a[0][1] + a[2] * (a[1][1] - a[0][1])
    # transducer = antenna + R_nb (lever_transducer - lever_antenna)
    d_ned = R_nb(roll, pitch, yaw) @ (st.transducer - st.antenna)
    return (g, lat, lon, hgt, yaw, d_ned), None


def relative_fix(h, st, gps, hdg, att):
    """C (Cartesian) telegram: offset from the vessel's transducer, axes by
    orientation H (vessel heading), N or E (earth-fixed).  (fix, None) or
    (None, reason)."""
    o = chr(h.orient)
    v, why = transducer(h, st, gps, hdg, att, need_heading=(o == "H"))
    if v is None:
        return None, why
    (g0, g1, w), lat, lon, hgt, yaw, d_ned = v
    # HiPAP offset (x, y) -> north/east
    if o == "H":
        (ax, ay) = st.h_axes
        fwd = ax[0] * h.x + ay[0] * h.y
        stbd = ax[1] * h.x + ay[1] * h.y
        c, s = math.cos(yaw + st.alignment), math.sin(yaw + st.alignment)
        dn, de = c * fwd - s * stbd, s * fwd + c * stbd
    else:
        (ax, ay) = st.n_axes if o == "N" else st.e_axes
        dn = ax[0] * h.x + ay[0] * h.y
        de = ax[1] * h.x + ay[1] * h.y
    n_t, e_t = d_ned[0] + dn, d_ned[1] + de
    plat, plon, _ = pymap3d.ned2geodetic(n_t, e_t, 0.0, lat, lon, hgt)
    td = st.transducer_depth
    rh = math.hypot(dn, de)
    m = aidnav.position_fix_t()
    m.utime = h.utime
    m.latitude_deg, m.longitude_deg = float(plat), float(plon)
    m.depth_m = h.depth_m
    m.slant_range_m = math.sqrt(rh * rh + (h.depth_m - td) ** 2)
    if h.accuracy_m > 0:
        q = g0.quality if w < 0.5 else g1.quality
        sig = math.sqrt(h.accuracy_m ** 2 + st.gps_sigma[q] ** 2 + (st.heading_sigma * rh) ** 2)
        m.sigma_north_m = m.sigma_east_m = sig
    else:
        m.sigma_north_m = m.sigma_east_m = -1.0
    return m, None


_UTM = {}


def utm_to_geodetic(zone, easting, northing):
    """WGS-84 UTM (zone like "32N" / "32S") -> (lat, lon) in degrees (pyproj)."""
    if zone not in _UTM:
        import pyproj
        num, hemi = int(zone[:-1]), zone[-1]
        epsg = (32600 if hemi == "N" else 32700) + num
        _UTM[zone] = pyproj.Transformer.from_crs(f"EPSG:{epsg}", "EPSG:4326", always_xy=True)
    lon, lat = _UTM[zone].transform(easting, northing, errcheck=True)
    return lat, lon


def utm_zone_of(lat, lon):
    """The standard UTM zone of a WGS-84 position (Norway and Svalbard
    exceptions included), as "32N"."""
    z = int((lon + 180.0) // 6.0) % 60 + 1
    if 56.0 <= lat < 64.0 and 3.0 <= lon < 12.0:
        z = 32
    elif 72.0 <= lat < 84.0 and 0.0 <= lon < 42.0:
        z = 31 if lon < 9.0 else 33 if lon < 21.0 else 35 if lon < 33.0 else 37
    return f"{z}{'N' if lat >= 0 else 'S'}"


def absolute_fix(h, st, gps, hdg, att):
    """U (UTM) or R (latitude, longitude in radians) telegram: APOS placed
    the transponder itself (it merged the GNSS).  The fix is that position;
    sigma is APOS's accuracy alone (<= 0: none, the smoother's model); the
    slant range comes from the vessel's transducer when VESSEL_GPS (and,
    with lever arms, heading and attitude) are around, else it is unknown
    (-1: the smoother uses the depth).  (fix, None) or (None, reason)."""
    v, _ = transducer(h, st, gps, hdg, att, need_heading=False)
    if chr(h.coord) == "R":
        plat, plon = math.degrees(h.x), math.degrees(h.y)
    else:
        zone = st.utm_zone
        if zone is None and v is not None:
            zone = utm_zone_of(v[1], v[2])
        if zone is None:
            return None, "UTM telegram without utm_zone in [fixcombine] nor VESSEL_GPS around"
        en = {"northing": h.x, "easting": h.y} if st.u_axes[0] == "northing" else \
             {"easting": h.x, "northing": h.y}
        try:
            plat, plon = utm_to_geodetic(zone, en["easting"], en["northing"])
        except Exception as e:   # pyproj.ProjError: outside the projection
            return None, f"UTM position outside zone {zone} ({type(e).__name__})"
    if not (math.isfinite(plat) and math.isfinite(plon) and abs(plat) <= 90.0 and abs(plon) <= 180.0):
        return None, f"HiPAP {chr(h.coord)} position out of range"
    m = aidnav.position_fix_t()
    m.utime = h.utime
    m.latitude_deg, m.longitude_deg = float(plat), float(plon)
    m.depth_m = h.depth_m
    m.slant_range_m = -1.0
    if v is not None:
        _g, lat, lon, hgt, _yaw, d_ned = v
        n, e, _ = pymap3d.geodetic2ned(plat, plon, 0.0, lat, lon, hgt)
        rh = math.hypot(float(n) - d_ned[0], float(e) - d_ned[1])
        m.slant_range_m = math.sqrt(rh * rh + (h.depth_m - st.transducer_depth) ** 2)
    m.sigma_north_m = m.sigma_east_m = h.accuracy_m if h.accuracy_m > 0 else -1.0
    return m, None


def w_angle(hd):
    h0, h1, w = hd
    return w * wrap(h1 - h0)


def main(argv=None):
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__.split("\n\n", 2)[2].format(EXIT=cli.EXIT_STATUS_HELP))
    ap.add_argument("logs", nargs="+", metavar="VESSEL.lcmlog")
    ap.add_argument("-o", "--output", required=True, metavar="FIXES.lcmlog")
    ap.add_argument("--config", metavar="F", help="INI file with a [fixcombine] section")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    cli.refuse_overwrite(args.logs + [args.config], [args.output])
    for p in args.logs:
        if not os.path.isfile(p):
            raise cli.CliError(f"{p}: no such file")
    if args.config is not None and not os.path.isfile(args.config):
        raise cli.CliError(f"{args.config}: no such file (or not a file)")
    try:
        st = Settings(args.config)
    except (OSError, ValueError, KeyError, configparser.Error) as e:
        raise cli.CliError(f"{args.config}: {e}") from None
    nerr = [0]

    def on_error(p, where, reason):
        nerr[0] += 1
        if nerr[0] <= 5 and not args.quiet:
            print(f"{PROG}: {p}: {where}: {reason}", file=sys.stderr)

    cli.install_signal_cleanup()
    out = cli.AtomicOutput(args.output)
    n, total, skipped, not_true = combine(
        args.logs, out.tmp, st, on_error,
        (lambda line: None) if args.quiet else (lambda line: print(line, file=sys.stderr)))
    if not args.quiet:
        sk = "; ".join(f"{k}: {v}" for k, v in sorted(skipped.items()))
        print(f"{PROG}: {n} of {total} HiPAP positions -> POSITION_FIX"
              + (f"; skipped {sk}" if sk else "") + (f"; bad events {nerr[0]}" if nerr[0] else "")
              + (f"; VESSEL_HEADING not relative to true north, not used: {not_true}" if not_true else ""),
              file=sys.stderr)
    if total == 0:
        # nothing to combine (HiPAP positions all skipped by reason are
        # counted in the summary above and still give a valid, empty log)
        out.discard()
        raise cli.CliError(f"{', '.join(args.logs)}: no readable HIPAP event "
                                    f"({nerr[0]} bad events); {args.output} not written")
    out.commit()
    return 0


def run():
    """Console-script entry point (pyproject.toml [project.scripts])."""
    sys.exit(cli.run_cli(PROG, main))


if __name__ == "__main__":
    run()
