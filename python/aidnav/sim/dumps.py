#!/usr/bin/env python3
"""Raw dumps of a simulated mission: the vehicle's sensors as a CAN dump
(per the DBC, the format aidnav-can2lcm reads) and the vessel's telegrams
as a serial dump (GGA, HDT, $PSIMSSB; the format aidnav-serial2lcm reads),
so the whole chain can be tested from raw dumps.

  python -m aidnav.sim.dumps MISSION.lcmlog [--vessel-log F] --can-dump F.log --serial-dump F.dump

Library use (what `aidnav-sim --can-dump F --serial-dump F` calls after it
has written its LCM log(s)):

  from aidnav.sim import dumps
  dumps.write_can_dump(vehicle_lcmlog, can_dump_path)
  dumps.write_serial_dump(log_with_POSITION_FIX, serial_dump_path)

The vessel is placed so that aidnav-fixcombine (default config: zero lever
arms, HiPAP H frame x starboard / y forward, alignment 0) reconstructs each
POSITION_FIX: the vessel keeps a constant true heading (VESSEL_HEADING_DEG)
and sits at the horizontal range implied by the fix's slant range and depth
(50 m when the slant range is unknown), bearing VESSEL_BEARING_DEG from the
transponder.  The HiPAP accuracy is chosen so that fixcombine's sigma
(accuracy, DGPS quality 2 and heading terms) equals the fix's sigma_north_m.
Ports are named after their roles, so aidnav-serial2lcm needs no config.
"""
import argparse
import math
import sys
import time

import pymap3d

import aidnav
from aidnav import lcmio
from aidnav.can import lcm2can
from aidnav.serial import parsers as P
from aidnav.can.codec import VehicleBus

VESSEL_HEADING_DEG = 30.0
VESSEL_BEARING_DEG = 200.0
GPS_QUALITY = 2
GPS_SIGMA_Q2 = 0.5            # fixcombine.DEFAULT_GPS_SIGMA[2]
HEADING_SIGMA_DEG = 0.05      # aidnav_fixcombine default vessel_heading_sigma_deg


def write_can_dump(lcm_path, dump_path, latency_s=0.002, dbc=None, on_error=None):
    """Vehicle sensors (ATTITUDE, HEADING, DVL, DEPTH) of an LCM log -> CAN
    dump (format by suffix), bus time = utime + latency_s.  Returns the
    number of frames."""
    errors = []
    bus = VehicleBus(dbc)
    frames = lcm2can.frames_from_log(lcm_path, bus, "utime", latency_s,
                                            on_error or (lambda w, r: errors.append(f"{w}: {r}")))
    if errors:
        raise ValueError(f"{len(errors)} samples the DBC cannot carry, first: {errors[0]}")
    lcm2can.write_dump(frames, dump_path)
    return len(frames)


def _hms(utime):
    """utime (us) -> NMEA hhmmss.ss, the whole time rounded to the
    centisecond (half up) before it is split: 08:00:59.995 is 080100.00,
    never 080060.00 (rounding only the seconds field would carry into
    nothing).  23:59:59.995 is 000000.00 of the next day."""
    cs = (utime + 5_000) // 10_000
    t = time.gmtime(cs // 100)
    return f"{t.tm_hour:02d}{t.tm_min:02d}{t.tm_sec:02d}.{cs % 100:02d}"


def _ddmm(deg, pos, neg, width):
    h = pos if deg >= 0 else neg
    deg = abs(deg)
    d = int(deg)
    m = (deg - d) * 60.0
    if round(m, 7) >= 60.0:
        d, m = d + 1, 0.0
    return f"{d:0{width}d}{m:010.7f}", h


def write_serial_dump(lcm_path, dump_path, latency_s=0.05):
    """POSITION_FIX of an LCM log -> serial dump of GGA + HDT + PSIMSSB
    telegrams on ports vessel_gps, vessel_heading, hipap.  Returns the
    number of fixes written."""
    lines = []
    psi = math.radians(VESSEL_HEADING_DEG)
    beta = math.radians(VESSEL_BEARING_DEG)
    n = 0
    for _ev, ts, chan, data in lcmio.read_lcm_log(lcm_path):
        if chan != "POSITION_FIX":
            continue
        f = aidnav.position_fix_t.decode(data)
        if f.utime % 10_000:
            raise ValueError(f"fix utime {f.utime} is not on the 10 ms grid of GGA/PSIMSSB times")
        depth = f.depth_m if f.depth_m > 0 else 0.0
        rh = math.sqrt(max(f.slant_range_m ** 2 - depth ** 2, 0.0)) if f.slant_range_m > 0 else 50.0
        vlat, vlon, _ = pymap3d.ned2geodetic(rh * math.cos(beta), rh * math.sin(beta), 0.0,
                                             f.latitude_deg, f.longitude_deg, 0.0)
        lat_s, lat_h = _ddmm(float(vlat), "N", "S", 2)
        lon_s, lon_h = _ddmm(float(vlon), "E", "W", 3)
        # what fixcombine will start from: the vessel position as telegrammed
        glat = P.parse_text(P.nmea_sentence(f"GPGGA,000000.00,{lat_s},{lat_h},{lon_s},{lon_h},2,10,0.7,0.0,M,0.0,M,1.0,0001"))
        dn, de, _ = pymap3d.geodetic2ned(f.latitude_deg, f.longitude_deg, 0.0,
                                         glat.lat_deg, glat.lon_deg, 0.0)
        fwd = math.cos(psi) * dn + math.sin(psi) * de
        stbd = -math.sin(psi) * dn + math.cos(psi) * de
        acc = ""
        if f.sigma_north_m > 0:
            rest = GPS_SIGMA_Q2 ** 2 + (math.radians(HEADING_SIGMA_DEG) * math.hypot(dn, de)) ** 2
            acc = f"{math.sqrt(max(f.sigma_north_m ** 2 - rest, 1e-4)):.3f}"
        hms = _hms(f.utime)
        t_rx = f.utime / 1e6 + latency_s
        lines.append((t_rx, "vessel_gps", P.nmea_sentence(
            f"GPGGA,{hms},{lat_s},{lat_h},{lon_s},{lon_h},{GPS_QUALITY},10,0.7,0.0,M,0.0,M,1.0,0001")))
        # the gyro telegram arrives without latency: its utime is the fix time
        lines.append((f.utime / 1e6, "vessel_heading", P.nmea_sentence(f"HEHDT,{VESSEL_HEADING_DEG:.2f},T")))
        lines.append((max(ts / 1e6, t_rx + 2e-3), "hipap", P.nmea_sentence(
            f"PSIMSSB,{hms},B01,A,,C,H,M,{stbd:.2f},{fwd:.2f},{depth:.2f},{acc},N,,")))
        n += 1
    lines.sort(key=lambda l: l[0])
    with open(dump_path, "w") as out:
        for t, port, rec in lines:
            out.write(f"{t:.6f} {port} {rec}\n")
    return n


def main(argv=None):
    ap = argparse.ArgumentParser(prog="aidnav_dumps", description=__doc__.split("\n\n")[0])
    ap.add_argument("log", metavar="MISSION.lcmlog")
    ap.add_argument("--vessel-log", help="log with POSITION_FIX if not in MISSION.lcmlog")
    ap.add_argument("--can-dump", metavar="F")
    ap.add_argument("--serial-dump", metavar="F")
    args = ap.parse_args(argv)
    if not (args.can_dump or args.serial_dump):
        ap.error("nothing to do: give --can-dump and/or --serial-dump")
    try:
        if args.can_dump:
            write_can_dump(args.log, args.can_dump)
        if args.serial_dump:
            write_serial_dump(args.vessel_log or args.log, args.serial_dump)
    except (OSError, ValueError) as e:
        print(f"aidnav_dumps: {e}", file=sys.stderr)
        return 1
    return 0


def run():
    """Console-script entry point (pyproject.toml [project.scripts])."""
    sys.exit(main())


if __name__ == "__main__":
    run()
