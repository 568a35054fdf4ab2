"""aidnav_navlog: reading mission and NAV logs for the report and Monte Carlo tools.

Shared by aidnav-report and aidnav-montecarlo:
  1. read_logs(): a resynchronising LCM event-log reader (the rules of
     src/common/lcmlog.h, in Python: the lcm module's EventLog stops at the first
     damaged byte, FIELD-NOTES.md) that keeps the events of the channels asked
     for and reports every damaged span as "file: byte offset: reason";
  2. decoding of the fixed-size aidnav types into numpy structured arrays
     (dtype derived from the lcm-gen class, fingerprint checked per message);
  3. the local frame of docs/MODEL.md §8 (WGS-84 radii at the origin, pymap3d),
     truth interpolation to solution epochs (positions linear in the
     solution's own frame, heading along the unwrapped angle) and the
     consistency statistics (RMS, fraction within 1 sigma, z^2 = NEES per axis).

Why the truth is compared in latitude/longitude: a solution's north/east are
metres from *its* origin (the first accepted fix, which is noisy); the truth's
north/east are from the simulator's start point.  Comparing north_m/east_m of
the two frames adds the first fix's error as a constant offset.  So the
truth's latitude/longitude are put into the solution's frame with the
solution's origin_latitude_deg/origin_longitude_deg (to_local).
"""
from __future__ import annotations

import math
import mmap
import os
import struct
from dataclasses import dataclass, field

import numpy as np
import pymap3d.rcurve as rcurve

SYNC = 0xEDA1DA01
HEADER = 28                      # bytes before the channel name
CHANNEL_MAX = 255
DATA_MAX = 256 << 20
_HDR = struct.Struct(">IqqII")
_SYNC_BYTES = SYNC.to_bytes(4, "big")

NAV_CHANNELS = ("NAV_DEADRECKON", "NAV_FILTERED", "NAV_SMOOTHED", "NAV_TRUTH")

# lib/aidnav.h AIDNAV_F_* (the bits nav_t.flags carries)
F_NO_BOTTOM_LOCK = 1 << 0
F_FIX_USED = 1 << 1
F_FIX_REJECTED = 1 << 2
F_RECOVERY = 1 << 3
F_HEADING_USED = 1 << 4
F_NO_FIX = 1 << 5
F_PROPAGATE_ONLY = 1 << 7
F_SMOOTHED = 1 << 8


class LogError(Exception):
    """Bad input: the message is one line naming the file and the reason."""


# ---------------------------------------------------------------------------
# 1. the event-log reader
# ---------------------------------------------------------------------------
@dataclass
class BadSpan:
    path: str
    offset: int
    length: int
    reason: str

    def __str__(self):
        return f"{self.path}: byte offset {self.offset}: {self.reason} ({self.length} bytes skipped)"


@dataclass
class LogData:
    """Events of the wanted channels, over one or more logs."""
    data: dict = field(default_factory=dict)        # channel -> [bytes]
    where: dict = field(default_factory=dict)       # channel -> [(path, offset)]
    bad: list = field(default_factory=list)         # [BadSpan]
    refused: list = field(default_factory=list)     # [str] messages that did not decode
    events: int = 0
    other: int = 0                                  # events of other channels

    def count(self, ch):
        return len(self.data.get(ch, ()))


def _header_ok(buf, off, size):
    """(reason or None, channel, data_len, end) of a header at off."""
    if off + HEADER > size:
        return "truncated event header", None, 0, 0
    sync, _num, _ts, cl, dl = _HDR.unpack_from(buf, off)
    if sync != SYNC:
        return "no sync word", None, 0, 0
    if cl < 1 or cl > CHANNEL_MAX:
        return f"implausible channel length {cl}", None, 0, 0
    if dl > DATA_MAX:
        return f"implausible data length {dl}", None, 0, 0
    end = off + HEADER + cl + dl
    if end > size:
        return f"event runs past the end of the file (data length {dl})", None, 0, 0
    ch = bytes(buf[off + HEADER:off + HEADER + cl])
    if not all(32 < c < 127 for c in ch):
        return "channel name not printable", None, 0, 0
    return None, ch.decode("ascii"), dl, end


def _event_at(buf, off, size):
    """(reason or None, channel, data_start, end): rule 1 of src/common/lcmlog.h."""
    reason, ch, dl, end = _header_ok(buf, off, size)
    if reason:
        return reason, None, 0, 0
    if end == size or buf[end:end + 4] == _SYNC_BYTES:
        return None, ch, end - dl, end
    # followed by garbage: is the length field corrupt (a plausible header
    # inside the claimed data), or is the event good with garbage after it?
    p = buf.find(_SYNC_BYTES, off + HEADER + len(ch), end)
    while p != -1:
        if _header_ok(buf, p, size)[0] is None:
            return f"corrupt data length {dl} (an event header lies inside its data)", None, 0, 0
        p = buf.find(_SYNC_BYTES, p + 1, end)
    return None, ch, end - dl, end


def read_logs(paths, channels):
    """Read the events of `channels` from every log in `paths` (file order).

    Damaged spans are skipped and listed in LogData.bad; a file that cannot
    be opened raises LogError."""
    out = LogData()
    want = set(channels)
    for path in paths:
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError as e:
            raise LogError(f"{path}: cannot open: {e.strerror}") from None
        try:
            size = os.fstat(fd).st_size
            if size == 0:
                continue
            with mmap.mmap(fd, 0, access=mmap.ACCESS_READ) as buf:
                off = 0
                bad_start, bad_reason = None, None
                while off < size:
                    reason, ch, d0, end = _event_at(buf, off, size)
                    if reason is None:
                        if bad_start is not None:
                            out.bad.append(BadSpan(path, bad_start, off - bad_start, bad_reason))
                            bad_start = None
                        out.events += 1
                        if ch in want:
                            out.data.setdefault(ch, []).append(buf[d0:end])
                            out.where.setdefault(ch, []).append((path, off))
                        else:
                            out.other += 1
                        off = end
                        continue
                    if bad_start is None:
                        bad_start, bad_reason = off, reason
                    nxt = buf.find(_SYNC_BYTES, off + 1)
                    off = size if nxt == -1 else nxt
                if bad_start is not None:
                    out.bad.append(BadSpan(path, bad_start, size - bad_start, bad_reason))
        except (OSError, ValueError) as e:
            raise LogError(f"{path}: cannot read: {e}") from None
        finally:
            os.close(fd)
    return out


# ---------------------------------------------------------------------------
# 2. decoding fixed-size LCM types
# ---------------------------------------------------------------------------
_LCM_NUMPY = {"int8_t": "i1", "boolean": "i1", "byte": "u1", "int16_t": ">i2",
              "int32_t": ">i4", "int64_t": ">i8", "float": ">f4", "double": ">f8"}


def lcm_dtype(cls):
    """Packed big-endian dtype of a fixed-size lcm-gen class (with its fingerprint)."""
    fields = [("_fingerprint", ">u8")]
    for name, tn, dim in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        if tn not in _LCM_NUMPY:
            raise TypeError(f"{cls.__name__}.{name}: type {tn} is not fixed-size")
        fields.append((name, _LCM_NUMPY[tn]) if dim is None else (name, _LCM_NUMPY[tn], tuple(dim)))
    return np.dtype(fields)


def decode(log: LogData, channel: str, cls):
    """Messages of `channel` as a native-endian structured array sorted by utime.

    A message of the wrong size or fingerprint is refused: one line in
    log.refused naming the file and byte offset, and it is left out."""
    dt = lcm_dtype(cls)
    fp = int.from_bytes(cls._get_packed_fingerprint(), "big")
    datas = log.data.get(channel, [])
    good = [d for d in datas if len(d) == dt.itemsize]
    if len(good) != len(datas):
        for d, (p, o) in zip(datas, log.where[channel]):
            if len(d) != dt.itemsize:
                log.refused.append(f"{p}: byte offset {o}: {channel}: {len(d)} bytes, "
                                   f"not a {cls.__name__} ({dt.itemsize} bytes)")
    a = np.frombuffer(b"".join(good), dtype=dt) if good else np.zeros(0, dtype=dt)
    ok = a["_fingerprint"] == fp
    if not ok.all():
        wh = [w for d, w in zip(datas, log.where[channel]) if len(d) == dt.itemsize]
        for i in np.flatnonzero(~ok):
            p, o = wh[i]
            log.refused.append(f"{p}: byte offset {o}: {channel}: fingerprint is not {cls.__name__}'s")
        a = a[ok]
    a = a.astype(dt.newbyteorder("="))
    if "utime" in a.dtype.names:
        a = a[np.argsort(a["utime"], kind="stable")]
    return a


# ---------------------------------------------------------------------------
# 3. frames, truth alignment, statistics
# ---------------------------------------------------------------------------
def wrap_pi(a):
    """Angle(s) wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)


def radii(lat_rad):
    """WGS-84 meridian and prime-vertical radii (m) at zero height."""
    return rcurve.meridian(lat_rad, deg=False), rcurve.transverse(lat_rad, deg=False)


def to_local(lat_deg, lon_deg, lat0_deg, lon0_deg):
    """docs/MODEL.md §8: north, east in metres from (lat0, lon0)."""
    lat0 = math.radians(lat0_deg)
    rm, rn = radii(lat0)
    north = np.radians(np.asarray(lat_deg, dtype=float) - lat0_deg) * rm
    east = wrap_pi(np.radians(np.asarray(lon_deg, dtype=float) - lon0_deg)) * rn * math.cos(lat0)
    return north, east


@dataclass
class Nav:
    """One solution (NAV_* channel) as plain arrays, sorted by utime."""
    channel: str
    utime: np.ndarray
    north: np.ndarray
    east: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    depth: np.ndarray
    heading: np.ndarray            # rad, [0, 2 pi)
    sigma_north: np.ndarray
    sigma_east: np.ndarray
    sigma_heading: np.ndarray
    compass_error: np.ndarray
    gyro_error: np.ndarray
    fix_error_north: np.ndarray
    fix_error_east: np.ndarray
    flags: np.ndarray
    origin: tuple                  # (lat0, lon0) deg of north/east

    def __len__(self):
        return len(self.utime)


def nav_from(a, channel):
    if len(a) == 0:
        return None
    o = (float(a["origin_latitude_deg"][0]), float(a["origin_longitude_deg"][0]))
    return Nav(channel, a["utime"].astype(np.int64), a["north_m"].copy(), a["east_m"].copy(),
               a["latitude_deg"].copy(), a["longitude_deg"].copy(), a["depth_m"].copy(),
               a["heading_rad"].copy(), a["sigma_north_m"].copy(), a["sigma_east_m"].copy(),
               a["sigma_heading_rad"].copy(), a["compass_error_rad"].copy(),
               a["gyro_error_rad_s"].copy(), a["fix_error_north_m"].copy(),
               a["fix_error_east_m"].copy(), a["flags"].astype(np.int64), o)


def interp_at(t_src, y_src, t_dst):
    """Linear interpolation; NaN outside [t_src[0], t_src[-1]]."""
    t_src = np.asarray(t_src, dtype=np.int64)
    if len(t_src) == 0:
        return np.full(len(t_dst), np.nan)
    x0 = t_src[0]
    y = np.interp((np.asarray(t_dst) - x0).astype(float), (t_src - x0).astype(float), y_src)
    y[(t_dst < t_src[0]) | (t_dst > t_src[-1])] = np.nan
    return y


def interp_angle(t_src, a_src, t_dst):
    """Angle interpolated along the unwrapped angle, wrapped to [0, 2 pi)."""
    return np.mod(interp_at(t_src, np.unwrap(a_src), t_dst), 2.0 * np.pi)


@dataclass
class Truth:
    """Truth at given epochs, in a given solution's frame."""
    utime: np.ndarray
    north: np.ndarray
    east: np.ndarray
    heading: np.ndarray
    compass_error: np.ndarray
    gyro_error: np.ndarray
    fix_error_north: np.ndarray
    fix_error_east: np.ndarray


def truth_at(truth_arr, utime, origin):
    """NAV_TRUTH (structured array, >= 10 Hz) interpolated to `utime`, with its
    position put into the frame of `origin` (lat0, lon0 in degrees) from its
    latitude/longitude."""
    tt = truth_arr["utime"].astype(np.int64)
    n, e = to_local(truth_arr["latitude_deg"], truth_arr["longitude_deg"], *origin)
    return Truth(np.asarray(utime), interp_at(tt, n, utime), interp_at(tt, e, utime),
                 interp_angle(tt, truth_arr["heading_rad"], utime),
                 interp_at(tt, truth_arr["compass_error_rad"], utime),
                 interp_at(tt, truth_arr["gyro_error_rad_s"], utime),
                 interp_at(tt, truth_arr["fix_error_north_m"], utime),
                 interp_at(tt, truth_arr["fix_error_east_m"], utime))


@dataclass
class Errors:
    """Solution minus truth, per epoch (NaN where the truth does not cover)."""
    utime: np.ndarray
    north: np.ndarray
    east: np.ndarray
    heading: np.ndarray            # rad, wrapped
    sigma_north: np.ndarray
    sigma_east: np.ndarray
    sigma_heading: np.ndarray


def errors(nav: Nav, truth_arr):
    tr = truth_at(truth_arr, nav.utime, nav.origin)
    return Errors(nav.utime, nav.north - tr.north, nav.east - tr.east,
                  wrap_pi(nav.heading - tr.heading), nav.sigma_north, nav.sigma_east,
                  nav.sigma_heading)


def rms(x):
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if len(x) else None


def within_1sigma(err, sigma):
    """Fraction of epochs with |err| <= sigma (68.3 % for a consistent Gaussian)."""
    m = np.isfinite(err) & (sigma > 0)
    return float(np.mean(np.abs(err[m]) <= sigma[m])) if m.any() else None


def mean_z2(err, sigma):
    """Mean of (err / sigma)^2: the per-axis NEES, 1 for a consistent filter."""
    m = np.isfinite(err) & (sigma > 0)
    return float(np.mean((err[m] / sigma[m]) ** 2)) if m.any() else None
