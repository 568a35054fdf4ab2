#!/usr/bin/env python3
"""aidnav-sim: simulated AUV survey mission as LCM event logs, with the truth.

Writes a vehicle log (ATTITUDE, HEADING, DVL, DEPTH, NAV_TRUTH) and the
position fixes (POSITION_FIX, DGPS + HiPAP) either into the same log or, with
--vessel-log, into a separate one as on a real survey.  The sensor error
models are the simulator's own code (python/aidnav/sim/core.py), with defaults
equal to the filter's defaults (docs/MODEL.md §9): it is the filter's test.
See docs/SIM.md.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import math
import os
import sys
import time

from aidnav.sim import core as core

MAX_DURATION_S = 4 * 86400.0

EPILOG_HEAD = """\
scenarios (--list):
{scenarios}

channels and rates: ATTITUDE 50 Hz, HEADING 10 Hz (magnetic), DVL 5 Hz,
DEPTH 1 Hz, POSITION_FIX 1 Hz (logged 2-4 s after its utime), NAV_TRUTH 10 Hz
(nav_t kind 3, with the true colored compass, gyro and fix errors).

error model and motion (--set KEY=VALUE; defaults = docs/MODEL.md §9):
{model}

faults (applied to the written logs, never to NAV_TRUTH; sim time = utime
minus the mission start; every option repeatable; docs/SIM.md):
  --fix-step T,DN,DE          DN m north, DE m east added to every POSITION_FIX
                              from T s on (a transponder re-surveyed, a datum switch)
  --log-gap START,DURATION    every message with sim time in [START, START+DURATION)
                              removed from both logs (a logger outage)
  --bad-utime CHANNEL,T,VALUE the first CHANNEL message at or after T s gets utime
                              VALUE in the message and the event timestamp; VALUE
                              = int64 us, max, min, zero, or an offset added to the
                              true utime: +30d, -2h, +599s (units d h min s ms us)
  --clock-zero-first CHANNEL  the first CHANNEL message has utime 0 (a sensor before
                              its clock is set; the logger's event timestamp is kept)
  The applied faults are listed on stderr (unless --quiet) and in --faults-json F.
  --bad-utime and --clock-zero-first refuse --can-dump/--serial-dump (the
  dumps' own time formats cannot carry such stamps); steps and gaps carry over.

exit status: 0 success, 2 bad usage, 1 the output could not be written,
3 a dump could not be written.
"""


def _pair(text: str, what: str):
    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: expected two numbers A,B, got {text!r}")
    if not (math.isfinite(a) and math.isfinite(b)):
        raise argparse.ArgumentTypeError(f"{what}: not finite: {text!r}")
    return a, b


def _window(text: str):
    s, d = _pair(text, "START,DURATION")
    if s < 0 or d <= 0:
        raise argparse.ArgumentTypeError(f"START,DURATION: need START >= 0 and DURATION > 0, got {text!r}")
    return s, d


def _step(text: str):
    return _pair(text, "TIME,DEG")


def _fix_step(text: str):
    try:
        t, dn, de = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"T,DN,DE: expected three numbers, got {text!r}")
    if not all(math.isfinite(x) for x in (t, dn, de)) or t < 0:
        raise argparse.ArgumentTypeError(f"T,DN,DE: need finite numbers and T >= 0, got {text!r}")
    return t, dn, de


def _fault_channel(text: str):
    if text not in core.FAULT_CHANNELS:
        raise argparse.ArgumentTypeError(
            f"channel {text!r}: one of {', '.join(core.FAULT_CHANNELS)} (NAV_TRUTH is never faulted)")
    return text


def _bad_utime(text: str):
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"CHANNEL,T,VALUE: expected three fields, got {text!r}")
    ch = _fault_channel(parts[0])
    try:
        t = float(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"CHANNEL,T,VALUE: T is not a number: {text!r}")
    if not math.isfinite(t) or t < 0:
        raise argparse.ArgumentTypeError(f"CHANNEL,T,VALUE: need T >= 0, got {text!r}")
    try:
        core.parse_utime_value(parts[2])
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"CHANNEL,T,VALUE: VALUE {e}")
    return ch, t, parts[2]


def _min_max(text: str):
    a, b = _pair(text, "MIN,MAX")
    if not (0 <= a <= b):
        raise argparse.ArgumentTypeError(f"MIN,MAX: need 0 <= MIN <= MAX, got {text!r}")
    return a, b


def _fraction(text: str):
    try:
        f = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}")
    if not 0.0 <= f <= 1.0:
        raise argparse.ArgumentTypeError(f"fraction must be in [0, 1], got {text!r}")
    return f


def _positive(text: str):
    try:
        f = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}")
    if not (math.isfinite(f) and f > 0):
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return f


def _start(text: str):
    try:
        d = _dt.datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an ISO 8601 time: {text!r}")
    if d.tzinfo is None:
        d = d.replace(tzinfo=_dt.timezone.utc)
    return int(round(d.timestamp() * 1e6))


def build_parser() -> argparse.ArgumentParser:
    defaults = core.ErrorModel()
    model_lines = "\n".join(f"  {k:22s} {getattr(defaults, k)}" for k in core.ErrorModel.keys())
    scen_lines = "\n".join(f"  {k:9s} {v[1]}" for k, v in core.SCENARIOS.items())
    p = argparse.ArgumentParser(
        prog="aidnav-sim",
        description="Simulate an AUV mission (truth + MRU, compass, DVL, depth and "
                    "DGPS+HiPAP fixes) as LCM event logs.",
        epilog=EPILOG_HEAD.format(scenarios=scen_lines, model=model_lines),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", metavar="NAME", help="scenario to run (see --list)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0); same seed, same log")
    p.add_argument("-o", "--output", metavar="OUT.lcmlog", help="the vehicle log to write")
    p.add_argument("--vessel-log", metavar="F",
                   help="write POSITION_FIX to this separate log instead of OUT")
    p.add_argument("--duration", type=_positive, metavar="S",
                   help="mission length in seconds (default: the scenario's)")
    p.add_argument("--list", action="store_true", help="list the scenarios and exit")
    p.add_argument("--start", type=_start, metavar="ISO8601",
                   default=_start("2026-06-01T08:00:00Z"),
                   help="UTC time of the mission start (default 2026-06-01T08:00:00Z)")
    p.add_argument("--latitude", type=float, default=59.25, metavar="DEG",
                   help="start latitude, WGS-84 (default 59.25, Boknafjorden)")
    p.add_argument("--longitude", type=float, default=5.60, metavar="DEG",
                   help="start longitude (default 5.60)")
    p.add_argument("--declination", type=float, default=0.0, metavar="DEG",
                   help="magnetic declination, east positive: true = magnetic + declination (default 0)")
    p.add_argument("--geodesy", choices=("plane", "ellipsoid"), default="plane",
                   help="plane: truth lat/lon in the filter's local frame (docs/MODEL.md §8, "
                        "default); ellipsoid: integrated with the radii at the current latitude")
    p.add_argument("--gross-outliers", type=_fraction, metavar="FRACTION",
                   help="this fraction of the fixes gets a gross error (size: --outlier-size)")
    p.add_argument("--outlier-size", type=_min_max, metavar="MIN,MAX",
                   help="gross outlier size in metres, uniform (default 20,50)")
    p.add_argument("--fix-dropout", type=_window, action="append", default=[],
                   metavar="START,DURATION", help="no fixes in [START, START+DURATION) s (repeatable)")
    p.add_argument("--dvl-loss", type=_window, action="append", default=[],
                   metavar="START,DURATION",
                   help="DVL without bottom lock (garbage velocity) in that window (repeatable)")
    p.add_argument("--compass-step", type=_step, action="append", default=[], metavar="TIME,DEG",
                   help="compass bias step of DEG from TIME s on (repeatable)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="change an error-model or motion parameter (list below)")
    p.add_argument("--can-dump", metavar="F",
                   help="also write the vehicle's sensors as a CAN dump per aidnav/can/aidnav_vehicle.dbc "
                        "(format by suffix: .log candump -L, .asc, .blf, .trc, .csv; docs/CAN-SERIAL.md)")
    p.add_argument("--serial-dump", metavar="F",
                   help="also write the vessel's telegrams (GGA, HDT, PSIMSSB) for the fixes as a serial dump "
                        "(docs/CAN-SERIAL.md)")
    p.add_argument("--fix-step", type=_fix_step, action="append", default=[], metavar="T,DN,DE",
                   help="fault: DN m north, DE m east added to every POSITION_FIX from T s on (repeatable)")
    p.add_argument("--log-gap", type=_window, action="append", default=[], metavar="START,DURATION",
                   help="fault: every message (not NAV_TRUTH) with sim time in [START, START+DURATION) "
                        "removed from both logs (repeatable)")
    p.add_argument("--bad-utime", type=_bad_utime, action="append", default=[],
                   metavar="CHANNEL,T,VALUE",
                   help="fault: the first CHANNEL message at or after T s gets utime VALUE "
                        "(int64 us, max, min, zero, +30d, -2h, +599s; repeatable)")
    p.add_argument("--clock-zero-first", type=_fault_channel, action="append", default=[],
                   metavar="CHANNEL", help="fault: the first CHANNEL message has utime 0 (repeatable)")
    p.add_argument("--faults-json", metavar="F",
                   help="write the applied faults (what each did, which messages; an empty list "
                        "without fault options) and the events written per channel as JSON to F")
    p.add_argument("--quiet", action="store_true", help="no progress and no fault list on stderr")
    return p


def parse(argv):
    p = build_parser()
    args = p.parse_args(argv)
    if args.list:
        return p, args, None
    if not args.scenario:
        p.error("--scenario NAME is required (see --list)")
    if args.scenario not in core.SCENARIOS:
        p.error(f"unknown scenario {args.scenario!r} (known: {', '.join(core.SCENARIOS)})")
    if not args.output:
        p.error("-o OUT.lcmlog is required")
    if args.duration is not None and args.duration > MAX_DURATION_S:
        p.error(f"--duration {args.duration:g}: at most {MAX_DURATION_S:.0f} s (4 days)")
    if args.vessel_log and os.path.abspath(args.vessel_log) == os.path.abspath(args.output):
        p.error("--vessel-log must differ from -o")
    if not (-85.0 <= args.latitude <= 85.0):
        p.error(f"--latitude must be within +-85 deg, got {args.latitude}")
    if not (-180.0 <= args.longitude <= 180.0):
        p.error(f"--longitude must be within +-180 deg, got {args.longitude}")
    model = core.ErrorModel()
    for kv in args.set:
        key, sep, val = kv.partition("=")
        if not sep or key not in core.ErrorModel.keys():
            p.error(f"--set {kv!r}: unknown key (known: {', '.join(core.ErrorModel.keys())})")
        try:
            v = float(val)
        except ValueError:
            p.error(f"--set {kv!r}: not a number")
        if not math.isfinite(v) or v < 0:
            p.error(f"--set {kv!r}: must be finite and >= 0")
        setattr(model, key, v)
    if args.outlier_size:
        model.outlier_min_m, model.outlier_max_m = args.outlier_size
    for k in ("fix_tau_s", "compass_tau_s", "gyro_tau_s", "turn_rate_deg_s", "turn_blend_s"):
        if getattr(model, k) <= 0:
            p.error(f"--set {k}: must be > 0")
    if model.fix_delay_min_s > model.fix_delay_max_s:
        p.error("--set fix_delay_min_s must not exceed fix_delay_max_s")
    if model.vessel_range_min_m > model.vessel_range_max_m:
        p.error("--set vessel_range_min_m must not exceed vessel_range_max_m")
    if (args.bad_utime or args.clock_zero_first) and (args.can_dump or args.serial_dump):
        p.error("--bad-utime/--clock-zero-first cannot be combined with --can-dump/--serial-dump "
                "(the dumps' time formats cannot carry such stamps)")
    return p, args, model


def main(argv=None) -> int:
    p, args, model = parse(sys.argv[1:] if argv is None else argv)
    if args.list:
        for k, v in core.SCENARIOS.items():
            print(f"{k:9s} {v[1]}")
        return 0
    show = sys.stderr.isatty() and not args.quiet
    t_start = time.monotonic()

    def progress(msg):
        if show:
            sys.stderr.write(f"\raidnav-sim: {msg:60s}")
            sys.stderr.flush()

    plan = core.make_plan(args.scenario, model, args.duration)
    plan.fix_dropouts += args.fix_dropout
    plan.dvl_losses += args.dvl_loss
    plan.compass_steps += [(t, math.radians(d)) for t, d in args.compass_step]
    if args.gross_outliers is not None:
        plan.outlier_fraction = args.gross_outliers
    faults = core.Faults(fix_steps=args.fix_step, log_gaps=args.log_gap,
                         bad_utimes=args.bad_utime, clock_zero_first=args.clock_zero_first)
    for t, *_ in args.fix_step + [(b[1],) for b in args.bad_utime] + [(g[0],) for g in args.log_gap]:
        if t >= plan.duration_s:
            p.error(f"fault at {t:g} s: after the end of the mission ({plan.duration_s:g} s)")
    outs = [args.output] + [x for x in (args.vessel_log, args.can_dump, args.serial_dump,
                                        args.faults_json) if x]
    for path in outs:
        d = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(d):
            print(f"aidnav-sim: {path}: directory {d} does not exist", file=sys.stderr)
            return 1
    # Generated and written chunk by chunk (memory flat whatever the duration);
    # the faults are planned on the mission's utimes first, so a fault that
    # cannot be applied is a usage error before anything is written.
    try:
        stream = core.SimStream(plan, model, seed=args.seed, start_us=args.start,
                                lat0_deg=args.latitude, lon0_deg=args.longitude,
                                declination_deg=args.declination, geodesy=args.geodesy)
    except ValueError as e:          # a duration below one 50 Hz step
        p.error(str(e))
    fstream = core.FaultStream(faults, args.start)
    try:
        applied = fstream.prepare(stream.utimes())
    except core.FaultError as e:
        p.error(str(e))
    try:
        counts = core.run_to_logs(stream, fstream, args.output, args.vessel_log, progress=progress)
    except (OSError, IOError) as e:
        if show:
            sys.stderr.write("\n")
        print(f"aidnav-sim: cannot write the log: {e}", file=sys.stderr)
        return 1
    if args.can_dump or args.serial_dump:
        from aidnav.sim import dumps   # python-can, cantools: only when asked for
        try:
            if args.can_dump:
                progress("writing the CAN dump")
                dumps.write_can_dump(args.output, args.can_dump)
            if args.serial_dump:
                progress("writing the serial dump")
                dumps.write_serial_dump(args.vessel_log or args.output, args.serial_dump)
        except (ValueError, OSError) as e:
            if show:
                sys.stderr.write("\n")
            print(f"aidnav-sim: cannot write the dump: {e}", file=sys.stderr)
            return 3
    if args.faults_json:
        import json
        try:
            with open(args.faults_json, "w") as f:
                json.dump(dict(scenario=args.scenario, seed=args.seed, duration_s=plan.duration_s,
                               start_utime=args.start, faults=applied,
                               written=counts), f, indent=1)
                f.write("\n")
        except OSError as e:
            print(f"aidnav-sim: {args.faults_json}: cannot write: {e}", file=sys.stderr)
            return 1
    if show:
        total = sum(counts.values())
        sys.stderr.write(f"\raidnav-sim: {args.scenario}, {plan.duration_s:.0f} s, {total} events, "
                         f"{time.monotonic() - t_start:.1f} s{' ' * 20}\n")
    if not args.quiet:
        # always, tty or not: a log with faults must not pass for a clean one
        for f in applied:
            print(f"aidnav-sim: fault {core.describe_fault(f)}", file=sys.stderr)
    return 0


def run():
    """Console-script entry point (pyproject.toml [project.scripts])."""
    sys.exit(main())


if __name__ == "__main__":
    run()
