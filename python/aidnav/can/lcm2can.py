#!/usr/bin/env python3
"""aidnav-lcm2can: LCM sensor log -> CAN dump, or real-time playback onto a CAN bus.

  aidnav-lcm2can LOG -o DUMP [--dbc F]
  aidnav-lcm2can LOG --interface socketcan --channel can0 [--speed X]

Re-encodes the LCM channels DVL, DEPTH, HEADING and ATTITUDE into CAN
frames per the DBC (SensorTime = utime).  Each frame's bus time is the
LCM event time (--bus-time event, the default) or utime + --latency
(--bus-time utime).  A dump's format follows its suffix: .log (candump -L),
.asc, .blf, .trc, .csv.  Playback onto a bus is paced by the frames' bus
times against a monotonic clock (deadline = start + (t - t0) / speed, so
no drift accumulates), keeps long gaps, and reports the worst lateness.
Values the DBC cannot carry (out of range, non-finite) are counted and
reported with their event number; the rest is written.  A dump is written
to a temporary beside it and renamed when the run succeeded; a log without
one sensor event is an error.

{EXIT}
"""
import argparse
import os
import signal
import sys
import time

import can

from aidnav import cli
from aidnav import lcmio
from aidnav.can import dumpio
from aidnav.can.codec import CHANNELS, DEFAULT_DBC, CanCodecError, VehicleBus

PROG = "aidnav-lcm2can"
MAX_REPORTED = 5


def frames_from_log(path, bus, bus_time="event", latency_s=0.0, on_error=None):
    """Yield (bus_utime, frame_id, extended, payload) for the sensor events
    of an LCM log, in bus-time order.  on_error(where, reason) per bad event."""
    lat_us = int(round(latency_s * 1e6))
    out = []
    for ev_no, ts, chan, data in lcmio.read_lcm_log(
            path, (lambda p, w, r: on_error(f"{p}: {w}", r)) if on_error else None):
        if chan not in CHANNELS:
            continue
        try:
            frames = bus.frames_from_lcm(chan, data, ts)
        except CanCodecError as e:
            if on_error:
                on_error(f"{path}: event {ev_no}", str(e))
            continue
        if bus_time == "utime":
            utime = CHANNELS[chan][0].decode(data).utime
            t = utime + lat_us
        else:
            t = ts
        for fid, ext, payload in frames:
            out.append((t, fid, ext, payload))
    # stable: frames of one sample keep their DBC order
    out.sort(key=lambda f: f[0])
    return out


def to_message(frame, channel=None):
    t, fid, ext, payload = frame
    return can.Message(timestamp=t / 1e6, arbitration_id=fid, is_extended_id=ext,
                       data=payload, channel=channel)


def write_dump(frames, out_path, channel="can0"):
    suffix = os.path.splitext(out_path)[1].lower()
    if suffix not in dumpio.SUFFIXES:
        raise ValueError(f"{out_path}: unknown CAN dump format {suffix!r}")
    with dumpio.open_writer(out_path) as logger:
        for f in frames:
            logger.on_message_received(to_message(f, channel if suffix == ".log" else None))


def play(frames, bus, speed, stop):
    """Send frames paced by their bus times; returns the worst lateness (s)."""
    if not frames:
        return 0.0
    t0 = frames[0][0]
    start = time.monotonic()
    worst = 0.0
    for f in frames:
        if stop:
            break
        deadline = start + (f[0] - t0) / 1e6 / speed
        while True:
            now = time.monotonic()
            if now >= deadline or stop:
                break
            time.sleep(min(deadline - now, 0.5))
        worst = max(worst, time.monotonic() - deadline)
        bus.send(to_message(f))
    return worst


def main(argv=None):
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__.split("\n\n", 2)[2].format(EXIT=cli.EXIT_STATUS_HELP))
    ap.add_argument("log", metavar="LOG", help="LCM event log")
    ap.add_argument("-o", "--output", metavar="DUMP", help="write a CAN dump")
    ap.add_argument("--interface", help="python-can interface to play onto")
    ap.add_argument("--channel", help="python-can channel")
    ap.add_argument("--bitrate", type=int)
    ap.add_argument("--hop-limit", type=int, default=0, help="udp_multicast hop limit (default 0)")
    ap.add_argument("--speed", type=float, default=1.0, help="playback speed factor (default 1)")
    ap.add_argument("--dbc", default=DEFAULT_DBC)
    ap.add_argument("--bus-time", choices=("event", "utime"), default="event",
                    help="frame bus time: the LCM event time, or utime + --latency")
    ap.add_argument("--latency", type=float, default=0.0, metavar="S")
    ap.add_argument("--latitude", type=float, default=45.0, metavar="DEG",
                    help="latitude for depth->PressureAbs (default 45)")
    ap.add_argument("--atmosphere", type=float, default=10.1325, metavar="DBAR")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    live = args.interface is not None or args.channel is not None
    if live and (args.interface is None or args.channel is None):
        ap.error("a bus needs both --interface and --channel")
    if live == (args.output is not None):
        ap.error("give either -o DUMP or --interface/--channel")
    if not args.speed > 0:
        ap.error("--speed must be > 0")
    if args.output and os.path.splitext(args.output)[1].lower() not in dumpio.SUFFIXES:
        ap.error(f"{args.output}: unknown dump format (suffix one of {' '.join(sorted(dumpio.SUFFIXES))})")
    cli.refuse_overwrite([args.log, args.dbc], [args.output])
    if not os.path.isfile(args.log):
        raise cli.CliError(f"{args.log}: no such file")
    try:
        vbus = VehicleBus(args.dbc, latitude_deg=args.latitude, atmosphere_dbar=args.atmosphere)
    except CanCodecError as e:
        raise cli.CliError(str(e)) from None
    out = None
    if args.output:
        cli.install_signal_cleanup()
        out = cli.AtomicOutput(args.output)
    nerr = [0]

    def on_error(where, reason):
        if nerr[0] < MAX_REPORTED and not args.quiet:
            print(f"{PROG}: {where}: {reason}", file=sys.stderr)
        nerr[0] += 1

    frames = frames_from_log(args.log, vbus, args.bus_time, args.latency, on_error)
    if args.output:
        if not frames:
            out.discard()
            raise cli.CliError(f"{args.log}: no sensor event to encode ({nerr[0]} errors);"
                                        f" {args.output} not written")
        write_dump(frames, out.tmp)
        out.commit()
        worst = None
    else:
        try:
            bus = dumpio.open_bus(args.interface, args.channel, args.bitrate, args.hop_limit)
        except Exception as e:
            print(f"{PROG}: cannot open bus {args.interface}:{args.channel}: {e}", file=sys.stderr)
            return cli.EXIT_BAD_INPUT
        stop = []
        signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
        signal.signal(signal.SIGINT, lambda *_: stop.append(1))
        try:
            worst = play(frames, bus, args.speed, stop)
        finally:
            bus.shutdown()
    if not args.quiet:
        if nerr[0] > MAX_REPORTED:
            print(f"{PROG}: ... {nerr[0] - MAX_REPORTED} more errors not shown", file=sys.stderr)
        msg = f"{PROG}: {len(frames)} frames; encode/read errors {nerr[0]}"
        if worst is not None:
            msg += f"; worst lateness {worst * 1e3:.1f} ms"
        print(msg, file=sys.stderr)
    return 0


def run():
    """Console-script entry point (pyproject.toml [project.scripts])."""
    sys.exit(cli.run_cli(PROG, main))


if __name__ == "__main__":
    run()
