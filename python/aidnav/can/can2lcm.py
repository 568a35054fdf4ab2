#!/usr/bin/env python3
"""aidnav-can2lcm: vehicle CAN dumps or a live CAN bus -> LCM event log.

  aidnav-can2lcm INPUT... -o OUT.lcmlog [--dbc F]
  aidnav-can2lcm --interface socketcan --channel can0 -o OUT.lcmlog [--duration S]

Inputs are python-can dumps picked by suffix: .log (candump -L), .asc,
.blf, .trc, .csv (also .mf4/.db when python-can supports them).  Several
inputs are merged by bus time.  Frames are decoded with cantools per the
DBC and written as the LCM channels DVL, DEPTH, HEADING, ATTITUDE with
event time = bus time and utime = the sensor time of validity (the DBC's
SensorTime signal, else bus time - --latency).  Unknown IDs, error/remote
frames, undecodable frames and incomplete MRU samples are counted and
reported (the first few with file and line); nothing stops the log.
Frames with an impossible timestamp (nan, inf, 1e308, >= 9.2e12 s, or
before 2000 such as candump's "(0)") are bad records: counted, reported,
not written.  The output is written to a temporary beside it and renamed
when the run succeeded; an input without one decoded frame is an error.

{EXIT}
"""
import argparse
import heapq
import os
import signal
import struct
import sys
import time

import lcm

from aidnav import cli
from aidnav.can import dumpio
from aidnav.can.codec import CanCodecError, SampleAssembler, VehicleBus, DEFAULT_DBC

PROG = "aidnav-can2lcm"
MAX_REPORTED = 5


class Stats:
    def __init__(self, quiet):
        self.quiet = quiet
        self.frames = 0
        self.written = {}
        self.unknown = {}
        self.skipped_frames = 0   # error and remote frames
        self.decode_errors = 0
        self.read_errors = 0
        self.reported = 0

    def error(self, where, reason, kind="decode"):
        if kind == "decode":
            self.decode_errors += 1
        else:
            self.read_errors += 1
        if self.reported < MAX_REPORTED and not self.quiet:
            print(f"{PROG}: {where}: {reason}", file=sys.stderr)
        self.reported += 1

    def summary(self, asm):
        parts = [f"{self.frames} frames"]
        parts.append("written " + (", ".join(f"{c} {n}" for c, n in sorted(self.written.items())) or "nothing"))
        if self.unknown:
            ids = ", ".join(f"0x{i:X} x{n}" for i, n in sorted(self.unknown.items())[:8])
            parts.append(f"unknown IDs {sum(self.unknown.values())} ({ids})")
        if self.skipped_frames:
            parts.append(f"error/remote frames {self.skipped_frames}")
        parts.append(f"decode errors {self.decode_errors}")
        if self.read_errors:
            parts.append(f"bad dump records {self.read_errors}")
        if asm.incomplete:
            parts.append(f"incomplete samples {asm.incomplete}")
        return f"{PROG}: " + "; ".join(parts)


class Converter:
    def __init__(self, bus, out_path, stats):
        self.bus = bus
        self.asm = SampleAssembler(bus)
        self.stats = stats
        self.log = lcm.EventLog(out_path, "w", overwrite=True)
        self.nwritten = 0

    def frame(self, msg, where):
        st = self.stats
        st.frames += 1
        if msg.is_error_frame or msg.is_remote_frame:
            st.skipped_frames += 1
            return
        hit = self.bus.lookup(msg.arbitration_id, msg.is_extended_id)
        if hit is None:
            st.unknown[msg.arbitration_id] = st.unknown.get(msg.arbitration_id, 0) + 1
            return
        chan, name = hit
        bad = cli.time_problem(msg.timestamp)
        if bad:       # a live bus; dump records are checked by read_dump
            st.error(where, bad, kind="read")
            return
        bus_utime = int(round(msg.timestamp * 1e6))
        try:
            phys, raw = self.bus.decode_frame(name, msg.data)
        except CanCodecError as e:
            st.error(where, str(e))
            return
        for chan_out, _utime, m in self.asm.add(chan, name, phys, raw, bus_utime):
            try:
                data = m.encode()
            except (struct.error, ValueError, OverflowError) as e:
                st.error(where, f"{chan_out}: value out of range of its LCM type ({e})")
                continue
            self.log.write_event(bus_utime, chan_out, data)
            st.written[chan_out] = st.written.get(chan_out, 0) + 1
            self.nwritten += 1

    def close(self):
        self.asm.finish()
        self.log.close()


def run_files(conv, paths, stats):
    def stream(path):
        def on_error(p, where, reason):
            stats.error(f"{p}: {where}", reason, kind="read")
        for recno, msg in dumpio.read_dump(path, on_error):
            yield msg.timestamp, path, recno, msg
    # Dumps are in bus-time order each; several are merged by bus time.
    merged = heapq.merge(*(stream(p) for p in paths), key=lambda t: t[0])
    kind = "line"
    for _ts, path, recno, msg in merged:
        kind = "frame" if os.path.splitext(path)[1].lower() not in dumpio.TEXT_SUFFIXES else "line"
        conv.frame(msg, f"{path}: {kind} {recno}")


def run_bus(conv, args, stats):
    try:
        bus = dumpio.open_bus(args.interface, args.channel, args.bitrate, args.hop_limit,
                                    receive=True)
    except Exception as e:
        print(f"{PROG}: cannot open bus {args.interface}:{args.channel}: {e}", file=sys.stderr)
        return cli.EXIT_BAD_INPUT
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    t_end = time.monotonic() + args.duration if args.duration else None
    n = 0
    try:
        while not stop:
            if t_end is not None and time.monotonic() >= t_end:
                break
            if args.max_frames and n >= args.max_frames:
                break
            msg = bus.recv(timeout=0.2)
            if msg is None:
                continue
            n += 1
            conv.frame(msg, f"{args.interface}:{args.channel}: frame {n}")
    finally:
        bus.shutdown()
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__.split("\n\n", 2)[2].format(EXIT=cli.EXIT_STATUS_HELP))
    ap.add_argument("inputs", nargs="*", metavar="INPUT", help="CAN dump files")
    ap.add_argument("-o", "--output", required=True, metavar="OUT.lcmlog")
    ap.add_argument("--dbc", default=DEFAULT_DBC, help="DBC file (default %(default)s)")
    ap.add_argument("--interface", help="python-can interface for a live bus (socketcan, virtual, udp_multicast, ...)")
    ap.add_argument("--channel", help="python-can channel (can0, 239.74.163.2, ...)")
    ap.add_argument("--bitrate", type=int, help="bus bitrate, where the interface needs it")
    ap.add_argument("--hop-limit", type=int, default=0, help="udp_multicast hop limit (default 0: this host only)")
    ap.add_argument("--duration", type=float, help="live bus: stop after S seconds")
    ap.add_argument("--max-frames", type=int, help="live bus: stop after N frames")
    ap.add_argument("--latency", type=float, default=0.0, metavar="S",
                    help="bus latency subtracted from bus time for messages without a SensorTime signal (s)")
    ap.add_argument("--latitude", type=float, default=45.0, metavar="DEG",
                    help="latitude for pressure->depth when Depth is not available (default 45)")
    ap.add_argument("--atmosphere", type=float, default=10.1325, metavar="DBAR",
                    help="atmospheric pressure subtracted from PressureAbs (default 10.1325 dbar)")
    ap.add_argument("--quiet", action="store_true", help="no summary or error lines on stderr")
    args = ap.parse_args(argv)
    live = args.interface is not None or args.channel is not None
    if live and (args.interface is None or args.channel is None):
        ap.error("a live bus needs both --interface and --channel")
    if live == bool(args.inputs):
        ap.error("give either dump files or --interface/--channel")
    cli.refuse_overwrite(args.inputs + [args.dbc], [args.output])
    for p in args.inputs:
        if not os.path.isfile(p):
            raise cli.CliError(f"{p}: no such file")
        if os.path.splitext(p)[1].lower() not in dumpio.SUFFIXES:
            raise cli.CliError(f"{p}: unknown dump format (suffix must be one of "
                                        f"{' '.join(sorted(dumpio.SUFFIXES))})", 2)
    try:
        bus = VehicleBus(args.dbc, latency_s=args.latency, latitude_deg=args.latitude,
                         atmosphere_dbar=args.atmosphere)
    except CanCodecError as e:
        raise cli.CliError(str(e)) from None
    if not live:
        cli.install_signal_cleanup()
    out = cli.AtomicOutput(args.output)
    stats = Stats(args.quiet)
    conv = Converter(bus, out.tmp, stats)
    rc = 0
    try:
        if live:
            rc = run_bus(conv, args, stats)
        else:
            run_files(conv, args.inputs, stats)
    finally:
        conv.close()
    if not args.quiet:
        if stats.reported > MAX_REPORTED:
            print(f"{PROG}: ... {stats.reported - MAX_REPORTED} more errors not shown", file=sys.stderr)
        print(stats.summary(conv.asm), file=sys.stderr)
    if rc:
        out.discard()
        return rc
    if not live and conv.nwritten == 0:
        out.discard()
        raise cli.CliError(f"{', '.join(args.inputs)}: no decodable frame "
                                    f"({stats.frames} frames, {stats.read_errors} bad dump records, "
                                    f"{stats.decode_errors} decode errors); {args.output} not written")
    out.commit()
    return 0


def run():
    """Console-script entry point (pyproject.toml [project.scripts])."""
    sys.exit(cli.run_cli(PROG, main))


if __name__ == "__main__":
    run()
