#!/usr/bin/env python3
"""aidnav-serial2lcm: serial dumps or live serial ports -> LCM event log.

  aidnav-serial2lcm DUMP... -o OUT.lcmlog [--config F]
  aidnav-serial2lcm PLAIN.nmea --start-time T [--as-port NAME] -o OUT.lcmlog
  aidnav-serial2lcm --port /dev/ttyS0=gps --port /dev/ttyS1=hipap --baud 9600 -o OUT.lcmlog [--dump RAW.txt]

Dump format, one line per received record:
  <unix seconds with fraction> <port name> <record as received>
  <unix seconds with fraction> <port name> hex:<bytes>      (binary records)
The config (INI) maps each port to its role and options; a port whose name
is a role name (vessel_gps, vessel_heading, vessel_mru, hipap,
vehicle_compass, vehicle_dvl, vehicle_depth) gets that role by default.
Bad checksums and garbled records are counted and reported with file and
line number; the rest is written.  Receive times that cannot be a
unix time (before 2000, after 2100, too many digits) are bad records too.
The output is written to a temporary beside it and renamed when the run
succeeded; an input without one good record is an error.  See
docs/CAN-SERIAL.md.

{EXIT}
"""
import argparse
import configparser
import datetime
import heapq
import math
import os
import re
import struct
import sys
import threading
import time

import lcm

import aidnav
from aidnav import cli
from aidnav.serial import parsers as P
from aidnav.seawater import depth_from_pressure

PROG = "aidnav-serial2lcm"
MAX_REPORTED = 10
ROLES = ("vessel_gps", "vessel_heading", "vessel_mru", "hipap",
         "vehicle_compass", "vehicle_dvl", "vehicle_depth")
PRESSURE_UNITS = {"psi": 0.6894757293168, "bar": 10.0, "dbar": 1.0, "kpa": 0.1,
                  "hpa": 0.01, "mbar": 0.01, "mpa": 100.0}
DAY_US = 86_400_000_000
USED = object()   # a record consumed without an LCM message of its own (PD6 :TS)


class ConfigError(ValueError):
    pass


class PortConfig:
    def __init__(self, name, sec, general):
        self.name = name
        get = lambda k, d=None: sec.get(k, general.get(k, d)) if sec is not None else general.get(k, d)
        self.role = get("role", name if name in ROLES else None)
        if self.role is not None and self.role not in ROLES:
            raise ConfigError(f"port {name}: unknown role {self.role!r} (one of {', '.join(ROLES)})")
        try:
            self.latency_us = int(round(float(get("latency_s", "0")) * 1e6))
            self.clock = get("clock", "sensor" if self.role in ("vessel_gps", "hipap") else "receive")
            if self.clock not in ("sensor", "receive"):
                raise ConfigError(f"port {name}: clock must be sensor or receive")
            self.latitude_deg = float(get("latitude_deg", "45"))
            self.atmosphere_dbar = float(get("atmosphere_dbar", "10.1325"))
            unit = get("pressure_unit", "psi").lower()
            if unit not in PRESSURE_UNITS:
                raise ConfigError(f"port {name}: pressure_unit {unit!r} (one of {', '.join(PRESSURE_UNITS)})")
            self.dbar_per_unit = PRESSURE_UNITS[unit]
            self.depth_offset_m = float(get("depth_offset_m", "0"))
            self.dvl_frame = get("dvl_frame", "ship")
            if self.dvl_frame not in ("ship", "instrument"):
                raise ConfigError(f"port {name}: dvl_frame must be ship or instrument")
            self.dvl_alignment_rad = math.radians(float(get("dvl_alignment_deg", "0")))
            self.require_checksum = get("require_checksum", "yes").lower() in ("yes", "true", "1", "on")
            d = get("declination_deg", None)
            self.declination_rad = math.radians(float(d)) if d not in (None, "") else None
        except ValueError as e:
            raise ConfigError(f"port {name}: {e}") from None


class Config:
    def __init__(self, path=None):
        self.cp = configparser.ConfigParser(inline_comment_prefixes=(";", "#"))
        if path:
            try:
                with open(path) as f:
                    self.cp.read_file(f)
            except (OSError, configparser.Error) as e:
                raise ConfigError(f"{path}: {e}") from None
        self.general = dict(self.cp["general"]) if self.cp.has_section("general") else {}
        self.ports = {}
        for sec in self.cp.sections():
            if sec.startswith("port "):
                name = sec[5:].strip()
                self.ports[name] = PortConfig(name, self.cp[sec], self.general)

    def port(self, name):
        if name not in self.ports:
            self.ports[name] = PortConfig(name, None, self.general)
        return self.ports[name]


def tod_to_utime(tod_s, recv_us):
    """Time of day (UTC) -> utime on the day nearest the reception time."""
    day0 = (recv_us // DAY_US) * DAY_US
    u = day0 + int(round(tod_s * 1e6))
    if u - recv_us > DAY_US // 2:
        u -= DAY_US
    elif recv_us - u > DAY_US // 2:
        u += DAY_US
    return u


class Stats:
    def __init__(self, quiet):
        self.quiet = quiet
        self.records = 0
        self.written = {}
        self.bad = 0
        self.ignored = {}
        self.unmapped = {}
        self.reported = 0

    def error(self, where, reason):
        self.bad += 1
        if self.reported < MAX_REPORTED and not self.quiet:
            print(f"{PROG}: {where}: {reason}", file=sys.stderr)
        self.reported += 1

    def summary(self):
        w = ", ".join(f"{c} {n}" for c, n in sorted(self.written.items())) or "nothing"
        s = f"{PROG}: {self.records} records; written {w}; bad records {self.bad}"
        if self.ignored:
            s += "; ignored " + ", ".join(f"{k} {n}" for k, n in sorted(self.ignored.items()))
        if self.unmapped:
            s += "; ports without a role " + ", ".join(f"{k} ({n})" for k, n in sorted(self.unmapped.items()))
        return s


class Converter:
    """Turns (receive time, port, record) into LCM events."""

    def __init__(self, cfg, out_path, stats):
        self.cfg = cfg
        self.stats = stats
        self.log = lcm.EventLog(out_path, "w", overwrite=True)
        self.pd6_ts = {}      # port -> (TS utime, receive utime)
        self.zda_offset_us = None   # UTC (last ZDA) - receive time, when a ZDA was read
        self.lock = threading.Lock()

    def close(self):
        self.log.close()

    def _write(self, recv_us, channel, msg):
        try:
            data = msg.encode()
        except (struct.error, ValueError, OverflowError) as e:
            raise P.BadRecord(f"{channel}: value out of range of its LCM type ({e})") from None
        self.log.write_event(recv_us, channel, data)
        self.stats.written[channel] = self.stats.written.get(channel, 0) + 1

    def record(self, recv_us, port, payload, where):
        with self.lock:
            self._record(recv_us, port, payload, where)

    def _record(self, recv_us, port, payload, where):
        st = self.stats
        st.records += 1
        pc = self.cfg.port(port)
        if pc.role is None:
            st.unmapped[port] = st.unmapped.get(port, 0) + 1
            return
        try:
            if isinstance(payload, (bytes, bytearray)):
                rec = P.parse_binary(bytes(payload))
            else:
                rec = P.parse_text(payload, pc.require_checksum)
            out = self._convert(pc, rec, recv_us)
        except P.BadRecord as e:
            st.error(where, str(e))
            return
        if out is USED:
            return
        if out is None:
            st.ignored[f"{rec.kind}@{port}"] = st.ignored.get(f"{rec.kind}@{port}", 0) + 1
            return
        chan, msg = out
        try:
            self._write(recv_us, chan, msg)
        except P.BadRecord as e:
            st.error(where, str(e))

    def _utime(self, pc, recv_us, sensor_us=None):
        if pc.clock == "sensor" and sensor_us is not None:
            return sensor_us
        return recv_us - pc.latency_us

    def _day_ref(self, recv_us):
        """The time whose UTC date a telegram's time of day is placed on:
        the receive time, corrected by the last ZDA when one was read (the
        logger's clock may be off by days; ZDA carries the date)."""
        return recv_us + (self.zda_offset_us or 0)

    def _convert(self, pc, r, recv_us):
        role, k = pc.role, r.kind
        if k == "ZDA":
            # on any port: the UTC date for every telegram with a time of day
            self.zda_offset_us = r.utime - recv_us
            return USED
        if role == "vessel_gps" and k == "GGA":
            if r.quality == 0:
                raise P.BadRecord("GGA fix quality 0 (invalid)")
            m = aidnav.vessel_gps_t()
            m.utime = self._utime(pc, recv_us, tod_to_utime(r.tod_s, self._day_ref(recv_us)))
            m.latitude_deg, m.longitude_deg, m.height_m = r.lat_deg, r.lon_deg, r.height_m
            m.quality, m.satellites, m.hdop, m.diff_age_s = r.quality, r.sats, r.hdop, r.diff_age_s
            return "VESSEL_GPS", m
        if role == "vessel_heading" and k in ("HDT", "HDG", "PSXN23", "EM3000"):
            if k == "HDG" and r.true_rad is None:
                raise P.BadRecord("HDG without variation: cannot give true heading")
            if k == "EM3000" and not r.valid:
                raise P.BadRecord("EM3000 status flags the sample invalid")
            m = aidnav.vessel_heading_t()
            m.utime = self._utime(pc, recv_us)
            m.heading_rad = r.true_rad
            m.reference = aidnav.vessel_heading_t.TRUE_NORTH
            return "VESSEL_HEADING", m
        if role == "vessel_mru" and k in ("TSS1", "EM3000", "PSXN23"):
            m = aidnav.vessel_attitude_t()
            m.utime = self._utime(pc, recv_us)
            m.roll_rad, m.pitch_rad, m.heave_m = r.roll_rad, r.pitch_rad, r.heave_m
            m.valid = bool(r.get("valid", True))
            return "VESSEL_ATTITUDE", m
        if role == "hipap" and k == "PSIMSSB":
            m = aidnav.hipap_t()
            m.utime = self._utime(pc, recv_us, tod_to_utime(r.tod_s, self._day_ref(recv_us)))
            code = r.tp_code.encode("ascii", "replace")[:8]
            m.tp_code = [b if b < 128 else 63 for b in code] + [0] * (8 - len(code))
            m.status_ok = r.status_ok
            m.error_code = r.error_code
            m.coord, m.orient, m.filter = (ord(c[0]) if c else 0 for c in (r.coord, r.orient, r.filter))
            m.x, m.y, m.depth_m, m.accuracy_m = r.x, r.y, r.depth_m, r.accuracy_m
            return "HIPAP", m
        if role == "vehicle_compass" and k in ("HDG", "HDT"):
            m = aidnav.heading_t()
            m.utime = self._utime(pc, recv_us)
            if k == "HDG":
                m.heading_rad = r.magnetic_rad
            else:
                if pc.declination_rad is None:
                    raise P.BadRecord("HDT on a vehicle compass port needs declination_deg in the config")
                m.heading_rad = (r.true_rad - pc.declination_rad) % (2 * math.pi)
            return "HEADING", m
        if role == "vehicle_dvl":
            return self._dvl(pc, r, recv_us)
        if role == "vehicle_depth" and k == "DIGIQUARTZ":
            p_abs = r.value * pc.dbar_per_unit
            m = aidnav.depth_t()
            m.utime = self._utime(pc, recv_us)
            m.depth_m = depth_from_pressure(p_abs - pc.atmosphere_dbar, pc.latitude_deg) + pc.depth_offset_m
            return "DEPTH", m
        return None

    def _dvl(self, pc, r, recv_us):
        k = r.kind
        if k == "PD6_TS":
            self.pd6_ts[pc.name] = (r.utime, recv_us)
            return USED
        if k == "PD6_BS" and pc.dvl_frame == "ship":
            body = r.vel_body
            sensor = self._ts_of_ensemble(pc, recv_us)
        elif k == "PD6_BI" and pc.dvl_frame == "instrument":
            body = self._instrument_to_body(pc, r.vel)
            sensor = self._ts_of_ensemble(pc, recv_us)
        elif k == "PD0":
            if r.frame == "ship":
                v = r.vel
                body = [v[1], v[0], -v[2]]
            elif r.frame == "instrument":
                body = self._instrument_to_body(pc, r.vel)
            else:
                raise P.BadRecord(f"PD0 in {r.frame} coordinates: set the DVL to ship or instrument (EX)")
            sensor = r.utime
        else:
            return None
        m = aidnav.dvl_t()
        m.utime = self._utime(pc, recv_us, sensor)
        m.bottom_lock = bool(r.ok)
        m.velocity_m_s = body if r.ok else [0.0, 0.0, 0.0]
        return "DVL", m

    def _ts_of_ensemble(self, pc, recv_us):
        ts = self.pd6_ts.get(pc.name)
        if ts is None or recv_us - ts[1] > 1_000_000:
            return None
        return ts[0]

    @staticmethod
    def _instrument_to_body(pc, v):
        """Instrument X (stbd), Y (fwd, beam 3), Z (up), rotated by the
        alignment (instrument Y is dvl_alignment_deg clockwise from body x)."""
        a = pc.dvl_alignment_rad
        x, y, z = v
        return [y * math.cos(a) - x * math.sin(a), y * math.sin(a) + x * math.cos(a), -z]


# ------------------------------------------------------------------ inputs
_DUMP_RE = re.compile(r"^(\d+(?:\.\d*)?)\s+(\S+)\s(.*)$")


def dump_records(path, plain_port, start_time, on_error):
    """Yield (recv_us, port, payload, where) from a dump or a plain file.
    A plain file's records get start_time plus the time elapsed in the
    telegrams' own time of day (GGA, PSIMSSB), held between them."""
    first_tod = None
    t_us = int(round(start_time * 1e6)) if start_time is not None else None
    with open(path, "r", newline="", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            line = line.rstrip("\r\n")
            where = f"{path}: line {lineno}"
            if not line.strip():
                continue
            if start_time is not None:
                m = re.match(r"^\$(?:\w\wGGA|PSIMSSB),(\d{6}(?:\.\d+)?)", line)
                if m:
                    g = m.group(1)
                    tod = int(g[0:2]) * 3600 + int(g[2:4]) * 60 + float(g[4:])
                    if first_tod is None:
                        first_tod = tod
                    t_us = int(round(start_time * 1e6)) + int(round(((tod - first_tod) % 86400) * 1e6))
                yield t_us, plain_port, line, where
                continue
            m = _DUMP_RE.match(line)
            if not m:
                on_error(where, "not a dump line (<unix time> <port> <record>)")
                continue
            t, port, rec = m.groups()
            bad = cli.time_problem(t)
            if bad:
                on_error(where, bad)
                continue
            recv_us = int(round(float(t) * 1e6))
            if rec.startswith("hex:"):
                try:
                    payload = bytes.fromhex(rec[4:].strip())
                except ValueError:
                    on_error(where, "bad hex record")
                    continue
                yield recv_us, port, payload, where
            else:
                yield recv_us, port, rec, where


def parse_start_time(s):
    try:
        float(s)
    except ValueError:
        pass
    else:
        bad = cli.time_problem(s)
        if bad:
            raise argparse.ArgumentTypeError(f"--start-time {s!r}: {bad}")
        return float(s)
    try:
        dt = datetime.datetime.fromisoformat(s.replace("Z", "+00:00"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--start-time {s!r}: unix seconds or ISO 8601") from None
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=datetime.timezone.utc)
    return dt.timestamp()


def run_live(conv, args, stats):
    import serial
    ports = []
    for spec in args.port:
        dev, _, name = spec.partition("=")
        name = name or os.path.basename(dev)
        try:
            ser = serial.serial_for_url(dev, baudrate=args.baud, timeout=0.2)
        except (serial.SerialException, ValueError) as e:
            print(f"{PROG}: cannot open {dev}: {e}", file=sys.stderr)
            return cli.EXIT_BAD_INPUT
        ports.append((ser, name, conv.cfg.port(name)))
    dump = open(args.dump, "a") if args.dump else None
    stop = threading.Event()
    dlock = threading.Lock()

    def reader(ser, name, pc):
        n = 0
        buf = bytearray()
        while not stop.is_set():
            chunk = ser.read(ser.in_waiting or 1)
            if not chunk:
                continue
            buf += chunk
            for rec in _frames(buf, pc):
                t_us = int(round(time.time() * 1e6))
                n += 1
                if dump:
                    with dlock:
                        text = ("hex:" + rec.hex()) if isinstance(rec, bytes) else rec
                        # the dump's time is exactly the receive time used below
                        dump.write(f"{t_us // 1_000_000}.{t_us % 1_000_000:06d} {name} {text}\n")
                        dump.flush()
                conv.record(t_us, name, rec, f"{name}: record {n}")

    ths = [threading.Thread(target=reader, args=p, daemon=True) for p in ports]
    for th in ths:
        th.start()
    import signal
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    t_end = time.monotonic() + args.duration if args.duration else None
    while not stop.is_set():
        if t_end is not None and time.monotonic() >= t_end:
            stop.set()
        time.sleep(0.05)
    for th in ths:
        th.join(timeout=2)
    for ser, _, _ in ports:
        ser.close()
    if dump:
        dump.close()
    return 0


def _frames(buf, pc):
    """Cut complete records off a live byte buffer (in place): PD0 ensembles
    and EM3000 attitude records by their binary framing, text by line ends.
    Binary records come back as bytes, text records as str."""
    out = []
    while buf:
        if buf[:2] == b"\x7f\x7f":
            if len(buf) < 4:
                break
            n = int.from_bytes(buf[2:4], "little") + 2
            if len(buf) < n:
                break
            out.append(bytes(buf[:n]))
            del buf[:n]
            continue
        if len(buf) >= 2 and buf[1] == 0x90 and 0x90 <= buf[0] <= 0xAF:
            if len(buf) < 10:
                break
            out.append(bytes(buf[:10]))
            del buf[:10]
            continue
        i = buf.find(b"\n")
        if i < 0:
            break
        line = bytes(buf[:i]).rstrip(b"\r")
        del buf[:i + 1]
        if line.strip():
            out.append(line.decode("ascii", "replace"))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__.split("\n\n", 2)[2].format(EXIT=cli.EXIT_STATUS_HELP))
    ap.add_argument("dumps", nargs="*", metavar="DUMP")
    ap.add_argument("-o", "--output", required=True, metavar="OUT.lcmlog")
    ap.add_argument("--config", metavar="F", help="INI file: [general] and [port NAME] sections")
    ap.add_argument("--start-time", type=parse_start_time, metavar="T",
                    help="inputs are plain telegram files starting at T (unix seconds or ISO 8601 UTC)")
    ap.add_argument("--as-port", metavar="NAME", help="port name of plain files (default: the file name stem)")
    ap.add_argument("--port", action="append", default=[], metavar="DEV[=NAME]",
                    help="live serial port (pyserial device or URL), repeatable")
    ap.add_argument("--baud", type=int, default=9600)
    ap.add_argument("--dump", metavar="F", help="live: also append the raw records to this dump file")
    ap.add_argument("--duration", type=float, help="live: stop after S seconds")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    if bool(args.port) == bool(args.dumps):
        ap.error("give either dump files or --port")
    # the live raw dump is appended to: it may not be the output either
    cli.refuse_overwrite(args.dumps + [args.config], [args.output, args.dump])
    for p in args.dumps:
        if not os.path.isfile(p):
            raise cli.CliError(f"{p}: no such file")
    try:
        cfg = Config(args.config)
    except ConfigError as e:
        raise cli.CliError(str(e)) from None
    if not args.port:
        cli.install_signal_cleanup()
    out = cli.AtomicOutput(args.output)
    stats = Stats(args.quiet)
    conv = Converter(cfg, out.tmp, stats)
    rc = 0
    try:
        if args.port:
            rc = run_live(conv, args, stats)
        else:
            streams = []
            for p in args.dumps:
                port = args.as_port or os.path.splitext(os.path.basename(p))[0]
                streams.append(dump_records(p, port, args.start_time, stats.error))
            for recv_us, port, payload, where in heapq.merge(*streams, key=lambda r: r[0]):
                conv.record(recv_us, port, payload, where)
    finally:
        conv.close()
    if not args.quiet:
        if stats.reported > MAX_REPORTED:
            print(f"{PROG}: ... {stats.reported - MAX_REPORTED} more bad records not shown", file=sys.stderr)
        print(stats.summary(), file=sys.stderr)
    if rc:
        out.discard()
        return rc
    if not args.port and not stats.written:
        out.discard()
        raise cli.CliError(f"{', '.join(args.dumps)}: no good record ({stats.records} "
                                    f"records, {stats.bad} bad); {args.output} not written")
    out.commit()
    return 0


def run():
    """Console-script entry point (pyproject.toml [project.scripts])."""
    sys.exit(cli.run_cli(PROG, main))


if __name__ == "__main__":
    run()
