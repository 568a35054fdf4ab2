"""The aidnav vehicle CAN bus: LCM sensor samples <-> CAN frames, per a DBC.

Shared by aidnav-can2lcm, aidnav-lcm2can and the simulator's dump writer
(aidnav.sim.dumps).  The DBC (default aidnav_vehicle.dbc beside this module,
installed with the package) defines
the layout and scaling of each signal; this module only knows the *names*
of the messages and signals (a replacement DBC may change IDs, layouts and
scalings but must keep the names; see docs/CAN-SERIAL.md).

One sensor sample is one or more frames (the MRU sample is three) that
carry the same `SensorTime` signal: the time of validity in the signal's
unit (ms, us or s) since 1970-01-01 UTC, modulo 2^length * scale.  The
decoder unwraps it against the bus time (unambiguous while the bus latency
is under half the wrap period, 2 h 19 min for the default DBC).  A message
without a SensorTime signal takes utime = bus time - latency.
"""
import math
import os

import cantools

import aidnav
from aidnav.seawater import depth_from_pressure, pressure_from_depth

DEFAULT_DBC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "aidnav_vehicle.dbc")
TIME_SIGNAL = "SensorTime"
DEPTH_NA_RAW = -(1 << 19)

# LCM channel -> (LCM type, DBC messages that make up one sample)
CHANNELS = {
    "DVL": (aidnav.dvl_t, ("DVL_VELOCITY",)),
    "DEPTH": (aidnav.depth_t, ("DEPTH_PRESSURE",)),
    "HEADING": (aidnav.heading_t, ("COMPASS_HEADING",)),
    "ATTITUDE": (aidnav.attitude_t, ("MRU_ATTITUDE", "MRU_RATE_XY", "MRU_RATE_Z")),
}

_UNIT_US = {"ms": 1000.0, "us": 1.0, "s": 1e6}


class CanCodecError(ValueError):
    """A frame or sample that cannot be decoded/encoded (one-line reason)."""


class TimeSignal:
    """SensorTime of one DBC message: modular time of validity."""

    def __init__(self, msg):
        sig = msg.get_signal_by_name(TIME_SIGNAL)
        unit = (sig.unit or "ms").strip()
        if unit not in _UNIT_US or sig.is_signed or sig.offset != 0:
            raise CanCodecError(f"DBC message {msg.name}: {TIME_SIGNAL} must be unsigned, "
                                f"offset 0, unit ms/us/s (got {sig.unit!r})")
        self.us_per_lsb = _UNIT_US[unit] * sig.scale
        self.modulus = 1 << sig.length
        if abs(self.us_per_lsb - round(self.us_per_lsb)) > 1e-9 or self.us_per_lsb < 1:
            raise CanCodecError(f"DBC message {msg.name}: {TIME_SIGNAL} LSB must be a whole "
                                f"number of microseconds")
        self.us_per_lsb = int(round(self.us_per_lsb))

    def raw_from_utime(self, utime):
        if utime % self.us_per_lsb:
            utime = int(math.floor(utime / self.us_per_lsb + 0.5)) * self.us_per_lsb
        return (utime // self.us_per_lsb) % self.modulus

    def utime_from_raw(self, raw, bus_utime):
        """The utime congruent to raw (mod the wrap) nearest the bus time."""
        bus_lsb = int(math.floor(bus_utime / self.us_per_lsb + 0.5))
        half = self.modulus // 2
        delta = (int(raw) - bus_lsb + half) % self.modulus - half
        return (bus_lsb + delta) * self.us_per_lsb


class VehicleBus:
    """Codec between the LCM sensor types and the frames of a DBC."""

    def __init__(self, dbc_path=None, latency_s=0.0, latitude_deg=45.0,
                 atmosphere_dbar=10.1325):
        self.dbc_path = dbc_path or DEFAULT_DBC
        try:
            self.db = cantools.database.load_file(self.dbc_path, strict=True)
        except Exception as e:  # cantools raises many types
            raise CanCodecError(f"{self.dbc_path}: cannot load DBC: {e}") from None
        self.latency_us = int(round(latency_s * 1e6))
        self.latitude_deg = latitude_deg
        self.atmosphere_dbar = atmosphere_dbar
        self.msgs = {}          # name -> cantools message
        self.by_id = {}         # (frame_id, extended) -> (channel, name)
        self.time = {}          # name -> TimeSignal or None
        for chan, (_, names) in CHANNELS.items():
            for name in names:
                try:
                    m = self.db.get_message_by_name(name)
                except KeyError:
                    raise CanCodecError(f"{self.dbc_path}: DBC has no message {name} "
                                        f"(needed for LCM channel {chan})") from None
                self.msgs[name] = m
                self.by_id[(m.frame_id, m.is_extended_frame)] = (chan, name)
                names_in = {s.name for s in m.signals}
                self.time[name] = TimeSignal(m) if TIME_SIGNAL in names_in else None

    # ---------------------------------------------------------------- encode
    def frames_from_lcm(self, channel, data, bus_utime):
        """LCM message bytes on `channel` -> list of (frame_id, extended, bytes).
        Raises CanCodecError on a value the DBC cannot carry."""
        if channel not in CHANNELS:
            return []
        typ, names = CHANNELS[channel]
        try:
            m = typ.decode(data)
        except Exception as e:
            raise CanCodecError(f"cannot decode {typ.__name__}: {e}") from None
        values = self._signal_values(channel, m)
        out = []
        for name in names:
            msg = self.msgs[name]
            v = {s.name: values[s.name] for s in msg.signals if s.name != TIME_SIGNAL}
            for k, x in v.items():
                if not math.isfinite(x):
                    raise CanCodecError(f"{channel} utime {m.utime}: {k} is not finite")
            if self.time[name] is not None:
                v[TIME_SIGNAL] = self.time[name].raw_from_utime(m.utime)
            try:
                payload = msg.encode(v, strict=True)
            except Exception as e:
                raise CanCodecError(f"{channel} utime {m.utime}: {name}: {e}") from None
            out.append((msg.frame_id, msg.is_extended_frame, bytes(payload)))
        return out

    def _signal_values(self, channel, m):
        if channel == "DVL":
            vx, vy, vz = m.velocity_m_s
            return {"VelX": vx, "VelY": vy, "VelZ": vz, "BottomLock": 1 if m.bottom_lock else 0}
        if channel == "DEPTH":
            p = self.atmosphere_dbar + pressure_from_depth(m.depth_m, self.latitude_deg)
            return {"Depth": m.depth_m, "PressureAbs": max(p, 0.0)}
        if channel == "HEADING":
            return {"Heading": m.heading_rad % (2 * math.pi)}
        if channel == "ATTITUDE":
            r = m.rate_rad_s
            return {"Roll": m.roll_rad, "Pitch": m.pitch_rad,
                    "RateX": r[0], "RateY": r[1], "RateZ": r[2]}
        raise AssertionError(channel)

    # ---------------------------------------------------------------- decode
    def lookup(self, frame_id, extended):
        return self.by_id.get((frame_id, bool(extended)))

    def decode_frame(self, name, payload):
        """Decode one frame's signals (physical values); CanCodecError if bad."""
        msg = self.msgs[name]
        if len(payload) < msg.length:
            raise CanCodecError(f"{name}: frame has {len(payload)} bytes, DBC says {msg.length}")
        try:
            phys = msg.decode(bytes(payload), decode_choices=False)
            raw = msg.decode(bytes(payload), decode_choices=False, scaling=False)
        except Exception as e:
            raise CanCodecError(f"{name}: {e}") from None
        return phys, raw

    def sample_utime(self, name, raw, bus_utime):
        ts = self.time[name]
        if ts is None:
            return bus_utime - self.latency_us
        return ts.utime_from_raw(raw[TIME_SIGNAL], bus_utime)

    def lcm_from_signals(self, channel, utime, sig, raw):
        """Build the LCM message of one complete sample from merged signals."""
        typ, _ = CHANNELS[channel]
        m = typ()
        m.utime = int(utime)
        if channel == "DVL":
            m.velocity_m_s = [sig["VelX"], sig["VelY"], sig["VelZ"]]
            m.bottom_lock = bool(raw["BottomLock"])
        elif channel == "DEPTH":
            if raw["Depth"] == DEPTH_NA_RAW:
                m.depth_m = depth_from_pressure(sig["PressureAbs"] - self.atmosphere_dbar,
                                                self.latitude_deg)
            else:
                m.depth_m = sig["Depth"]
        elif channel == "HEADING":
            m.heading_rad = sig["Heading"]
        elif channel == "ATTITUDE":
            m.roll_rad = sig["Roll"]
            m.pitch_rad = sig["Pitch"]
            m.rate_rad_s = [sig["RateX"], sig["RateY"], sig["RateZ"]]
        return m


class SampleAssembler:
    """Collects the frames of multi-frame samples (same channel, same
    SensorTime) and hands back complete samples.  A sample still incomplete
    when `max_pending` newer ones of its channel are pending, or `timeout_us`
    of bus time after its first frame, is dropped and counted."""

    def __init__(self, bus, timeout_us=1_000_000, max_pending=8):
        self.bus = bus
        self.timeout_us = timeout_us
        self.max_pending = max_pending
        self.pending = {c: {} for c in CHANNELS}   # channel -> key -> [first_bus, sig, raw, names]
        self.incomplete = 0
        self.duplicates = 0

    def add(self, channel, name, phys, raw, bus_utime):
        """Returns a list of (channel, utime, lcm message) completed now."""
        bus = self.bus
        utime = bus.sample_utime(name, raw, bus_utime)
        names = CHANNELS[channel][1]
        done = []
        if len(names) == 1:
            done.append((channel, utime, bus.lcm_from_signals(channel, utime, phys, raw)))
        else:
            pend = self.pending[channel]
            key = utime if bus.time[name] is not None else "bus"
            entry = pend.get(key)
            if entry is None:
                entry = pend[key] = [bus_utime, {}, {}, set()]
            if name in entry[3]:
                # A repeated part: without a time signal this starts a new sample.
                self.duplicates += 1
            entry[1].update(phys)
            entry[2].update(raw)
            entry[3].add(name)
            if entry[3] == set(names):
                del pend[key]
                done.append((channel, utime, bus.lcm_from_signals(channel, utime, entry[1], entry[2])))
        self._expire(bus_utime)
        return done

    def _expire(self, bus_utime):
        for pend in self.pending.values():
            stale = [k for k, e in pend.items() if bus_utime - e[0] > self.timeout_us]
            while len(pend) - len(stale) > self.max_pending:
                oldest = min((k for k in pend if k not in stale), key=lambda k: pend[k][0])
                stale.append(oldest)
            for k in stale:
                del pend[k]
                self.incomplete += 1

    def finish(self):
        n = sum(len(p) for p in self.pending.values())
        self.incomplete += n
        for p in self.pending.values():
            p.clear()
        return n
