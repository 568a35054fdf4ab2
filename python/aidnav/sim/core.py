"""aidnav.sim.core: the mission simulator's engine (truth, sensor models, LCM packing).

This module is the *test* of the C filter, so nothing here is taken from
lib/: the trajectory, the earth-rate projection and the sensor error models
are written from DESIGN.md and docs/MODEL.md §8-§9 on their own.

Layers (each usable on its own from tests and other tools):
  1. signal primitives: exact discrete first-order Markov noise, smooth ramps
     with analytic derivatives, WGS-84 radii (pymap3d);
  2. scenarios: a plan (speed, heading ramps, depth profile, motion, events);
  3. SimStream: truth on a 50 Hz grid, integrated vectorised, and every
     sensor's samples as numpy structured arrays in the LCM wire format, in
     chunks of CHUNK_S seconds with every random stream and recursive state
     carried across them (simulate(): the chunks concatenated); FaultStream:
     the fault options, planned up front and applied chunk by chunk;
  4. LcmPacker / LogWriter / run_to_logs(): byte-exact LCM encoding (checked
     against the generated encode() in the tests) and event-log writing in
     timestamp order as the chunks are made, so memory stays flat whatever
     the duration.

Conventions: NED navigation frame, body x forward, y starboard, z down;
R_nb = Rz(psi) Ry(theta) Rx(phi); angles in radians inside, degrees only in
parameter names ending in _deg; time t in seconds from the mission start,
utime in int64 microseconds.
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field

import numpy as np
import pymap3d.rcurve as rcurve

# ---------------------------------------------------------------------------
# constants and grids
# ---------------------------------------------------------------------------
OMEGA_E = 7.292115e-5          # rad/s, WGS-84 earth rate
GRAVITY = 9.81                 # m/s^2, only for the coordinated-turn bank angle
SOUND_SPEED = 1500.0           # m/s (documentation only: delays are drawn, see fix_delay_*)

BASE_US = 20_000               # 50 Hz base grid: every truth quantity lives here
# Sensor sampling on the base grid: (period in base steps, phase in base steps).
# All but ATTITUDE fall on the 10 Hz NAV_TRUTH grid, so tests compare exactly.
SCHEDULE = {
    "ATTITUDE": (1, 0),        # 50 Hz
    "HEADING": (5, 0),         # 10 Hz, t = 0.0, 0.1, ...
    "NAV_TRUTH": (5, 0),       # 10 Hz
    "DVL": (10, 5),            # 5 Hz, t = 0.1, 0.3, ...
    "DEPTH": (50, 15),         # 1 Hz, t = 0.3, 1.3, ...
    "POSITION_FIX": (50, 0),   # 1 Hz, on whole seconds
}
# Order of channels with equal event timestamps in the log.
CHANNEL_ORDER = ["NAV_TRUTH", "ATTITUDE", "DVL", "DEPTH", "HEADING", "POSITION_FIX"]

# NAV_TRUTH flags (same bits as lib/aidnav.h AIDNAV_F_*, meaning "in truth"):
TRUTH_F_NO_BOTTOM_LOCK = 1 << 0   # the DVL has no bottom lock at this time (--dvl-loss)
TRUTH_F_NO_FIX = 1 << 5           # inside a position-fix dropout (--fix-dropout)


def wgs84_radii(lat_rad):
    """Meridian R_M and prime-vertical R_N radii of curvature (m) at zero height."""
    return (rcurve.meridian(lat_rad, deg=False), rcurve.transverse(lat_rad, deg=False))


def wrap_2pi(a):
    return np.mod(a, 2.0 * np.pi)


def wrap_pi(a):
    """Map to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


# ---------------------------------------------------------------------------
# error model (defaults = docs/MODEL.md §9, so a Monte Carlo of the filter is
# consistent; every value can be changed with --set KEY=VALUE)
# ---------------------------------------------------------------------------
@dataclass
class ErrorModel:
    fix_white_m: float = 1.0            # a_fix: white sigma at zero slant range, per axis
    fix_slant_k: float = 0.006          # k_fix: white sigma grows by k * slant range
    fix_colored_m: float = 1.5          # colored fix error sigma per axis
    fix_tau_s: float = 600.0
    fix_delay_min_s: float = 2.0        # fix reaches the log this long after its utime ...
    fix_delay_max_s: float = 4.0        # ... uniformly up to this (kept in utime order)
    compass_white_deg: float = 1.0      # per 10 Hz sample
    compass_colored_deg: float = 2.0
    compass_tau_s: float = 1200.0
    gyro_colored_deg_h: float = 10.0    # colored error of the heading rate
    gyro_tau_s: float = 3600.0
    gyro_arw_deg_rth: float = 0.05      # angle random walk of the heading rate, deg/sqrt(h)
    rp_white_deg: float = 0.07          # MRU roll and pitch, per 50 Hz sample
    dvl_white_m_s: float = 0.015        # per axis, per 5 Hz sample
    depth_white_m: float = 0.1          # per 1 Hz sample
    outlier_min_m: float = 20.0         # gross fix outliers: horizontal size uniform in
    outlier_max_m: float = 50.0         #   [min, max], direction uniform
    dvl_garbage_m_s: float = 3.0        # without bottom lock the DVL reports N(0, this^2) garbage
    vessel_range_min_m: float = 80.0    # vessel-to-vehicle horizontal distance varies
    vessel_range_max_m: float = 150.0   #   slowly between these
    transducer_depth_m: float = 6.0     # HiPAP transducer below the sea surface
    roll_amp_deg: float = 1.0           # sea-state-like roll oscillation (rms of a 3-tone sum)
    pitch_amp_deg: float = 0.5          # pitch oscillation (rms)
    yaw_amp_deg: float = 0.2            # autopilot heading oscillation (rms)
    turn_rate_deg_s: float = 2.0        # steady turn rate of every planned turn
    turn_blend_s: float = 5.0           # time to reach (and leave) the steady turn rate

    @classmethod
    def keys(cls):
        return [f.name for f in dataclasses.fields(cls)]

    def fix_white_sigma(self, slant_m):
        """What the HiPAP reports (and draws): sqrt(a^2 + (k * slant)^2) per axis."""
        return np.sqrt(self.fix_white_m ** 2 + (self.fix_slant_k * slant_m) ** 2)


# ---------------------------------------------------------------------------
# signal primitives
# ---------------------------------------------------------------------------
def markov1(rng: np.random.Generator, n: int, dt: float, sigma: float, tau: float,
            size=None) -> np.ndarray:
    """Exact discrete first-order Gauss-Markov process, stationary from the start.

    c_0 ~ N(0, sigma^2), c_{k+1} = a c_k + sqrt(1 - a^2) sigma w_k, a = exp(-dt/tau),
    w_k ~ N(0, 1).  This is the exact sampling of dc/dt = -c/tau + w (white
    density 2 sigma^2 / tau) at interval dt, whatever dt is.  Returns shape
    (n,) or (size, n) for `size` independent processes.
    """
    shape = (n,) if size is None else (size, n)
    if n == 0:
        return np.zeros(shape)
    if sigma == 0.0:
        return np.zeros(shape)
    a = math.exp(-dt / tau)
    b = sigma * math.sqrt(-math.expm1(-2.0 * dt / tau))      # sqrt(1 - a^2) sigma
    x = rng.standard_normal(shape)
    x[..., 1:] *= b
    x[..., 0] *= sigma
    from scipy.signal import lfilter
    return lfilter([1.0], [1.0, -a], x, axis=-1)


class RampSet:
    """A sum of non-overlapping smooth ramps: value, first and second derivative.

    Each ramp goes from 0 to `delta` between t0 and t0 + length with a
    trapezoidal rate profile whose corners are cosine blends of duration b:
    rate rises as V (1 - cos(pi s / b)) / 2, stays V, falls symmetrically;
    V = delta / (length - b).  Evaluated for all t at once (searchsorted), so a
    day of turns costs the same as one.
    """

    def __init__(self):
        self.t0, self.length, self.delta, self.blend = [], [], [], []

    def add(self, t0: float, delta: float, rate: float, blend: float) -> float:
        """Add a ramp of `delta` at steady `rate` (>0), starting at t0; returns its end time."""
        if delta == 0.0:
            return t0
        core = abs(delta) / rate
        b = min(blend, core)            # a short ramp has no steady part
        length = core + b
        if self.t0 and t0 < self.t0[-1] + self.length[-1] - 1e-9:
            raise ValueError("ramps overlap")
        self.t0.append(t0); self.length.append(length)
        self.delta.append(delta); self.blend.append(b)
        return t0 + length

    def eval(self, t: np.ndarray):
        t = np.asarray(t, dtype=float)
        x = np.zeros_like(t); v = np.zeros_like(t); acc = np.zeros_like(t)
        if not self.t0:
            return x, v, acc
        t0 = np.array(self.t0); L = np.array(self.length)
        D = np.array(self.delta); B = np.array(self.blend)
        done = np.concatenate(([0.0], np.cumsum(D)))          # sum of ramps before index i
        i = np.searchsorted(t0, t, side="right") - 1
        before = i < 0
        i = np.clip(i, 0, None)
        s = t - t0[i]
        Li, Di, Bi = L[i], D[i], B[i]
        V = Di / (Li - Bi)
        # rising corner, steady part, falling corner (falling = mirror of rising)
        def rise(u):
            w = np.pi * u / Bi
            return (V * (u / 2.0 - Bi / (2.0 * np.pi) * np.sin(w)),
                    V * (1.0 - np.cos(w)) / 2.0,
                    V * np.pi / (2.0 * Bi) * np.sin(w))
        xr, vr, ar = rise(np.clip(s, 0.0, Bi))
        u = np.clip(Li - s, 0.0, Bi)
        xf, vf, af = rise(u)
        inside = s < Li
        x_in = np.where(s <= Bi, xr,
                        np.where(s < Li - Bi, V * (Bi / 2.0 + (s - Bi)), Di - xf))
        v_in = np.where(s <= Bi, vr, np.where(s < Li - Bi, V, vf))
        a_in = np.where(s <= Bi, ar, np.where(s < Li - Bi, 0.0, -af))
        x = done[i] + np.where(inside, x_in, Di)
        v = np.where(inside, v_in, 0.0)
        acc = np.where(inside, a_in, 0.0)
        x[before] = 0.0; v[before] = 0.0; acc[before] = 0.0
        return x, v, acc


def tones(rng: np.random.Generator, t: np.ndarray, rms: float, periods):
    """Sea-state-like oscillation: a sum of sines with random phases and
    periods drawn around `periods`, scaled to the given rms.  Returns value
    and its analytic derivative."""
    return tones_eval(tones_draw(rng, rms, periods), t)


def tones_draw(rng: np.random.Generator, rms: float, periods):
    """The random part of tones(): (amplitude, [(omega, phase), ...]), drawn
    once, so that tones_eval() can be evaluated on any piece of the time axis."""
    if rms == 0.0:
        return 0.0, []
    amp = rms * math.sqrt(2.0 / len(periods))
    out = []
    for p in periods:
        w = 2.0 * np.pi / (p * rng.uniform(0.85, 1.15))
        ph = rng.uniform(0.0, 2.0 * np.pi)
        out.append((w, ph))
    return amp, out


def tones_eval(params, t: np.ndarray):
    amp, wph = params
    x = np.zeros_like(t); xd = np.zeros_like(t)
    for w, ph in wph:
        x += amp * np.sin(w * t + ph)
        xd += amp * w * np.cos(w * t + ph)
    return x, xd


def ned_to_body(vn, ve, vd, roll, pitch, yaw):
    """R_nb^T v for R_nb = Rz(yaw) Ry(pitch) Rx(roll), vectorised."""
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    # Rz^T
    x1 = cy * vn + sy * ve
    y1 = -sy * vn + cy * ve
    z1 = vd
    # Ry^T
    x2 = cp * x1 - sp * z1
    z2 = sp * x1 + cp * z1
    # Rx^T
    y3 = cr * y1 + sr * z2
    z3 = -sr * y1 + cr * z2
    return x2, y3, z3


# ---------------------------------------------------------------------------
# scenarios
# ---------------------------------------------------------------------------
@dataclass
class Plan:
    """What a scenario prescribes; simulate() turns it into truth and sensors."""
    name: str
    duration_s: float
    speed_m_s: float
    heading0_rad: float
    heading: RampSet
    depth0_m: float
    depth: RampSet
    depth_wave_m: float = 0.0          # slow terrain-following depth variation (amplitude)
    depth_wave_period_s: float = 2400.0
    fix_dropouts: list = field(default_factory=list)     # [(start_s, duration_s)]
    dvl_losses: list = field(default_factory=list)       # [(start_s, duration_s)]
    compass_steps: list = field(default_factory=list)    # [(time_s, step_rad)]
    outlier_fraction: float = 0.0
    lines: list = field(default_factory=list)            # survey: planned lines (dicts)


def _paper(model: ErrorModel, duration: float | None) -> Plan:
    # The paper (Section V.B, Figs. 3-7): 2.1 m/s due east, a 45 deg turn at
    # t = 800 s, depth increasing so the HiPAP accuracy degrades.  The paper
    # gives no duration; we run 1600 s so the turn sits in the middle and the
    # filter has as long a leg after it as before (3.4 km of track).
    # The turn is to port (heading 090 -> 045, towards north-east).
    d = 1600.0 if duration is None else duration
    hd = RampSet()
    hd.add(800.0, -math.radians(45.0), math.radians(model.turn_rate_deg_s), model.turn_blend_s)
    dp = RampSet()
    dp.add(0.0, 300.0, 300.0 / 1400.0, 200.0)        # 100 m -> 400 m over 0..1600 s
    return Plan("paper", d, 2.1, math.radians(90.0), hd, 100.0, dp)


def _dropout(model: ErrorModel, duration: float | None) -> Plan:
    p = _paper(model, duration)
    p.name = "dropout"
    p.fix_dropouts = [(850.0, 600.0)]                # 10 min after the turn, 150 s before the end
    p.outlier_fraction = 0.03
    return p


SURVEY_BLOCK = [0, 5, 2, 7, 4, 1, 6, 3]   # line order inside each block of 8 lines


def survey_order(n_lines: int):
    """Interleaved line order: block b runs lines 8b + SURVEY_BLOCK.  Even lines
    run east, odd lines west; consecutive lines in the order are >= 3 spacings
    apart and spatial neighbours are >= 3 positions apart in the order, so they
    are run in opposite directions more than 30 min apart."""
    out = []
    b = 0
    while len(out) < n_lines:
        out.extend(8 * b + k for k in SURVEY_BLOCK)
        b += 1
    return out[:n_lines]


def turn_displacement(speed, rate, blend, delta=math.pi / 2, step=1e-3):
    """Forward and lateral displacement (m) of one planned turn of `delta` rad,
    integrated finely from the same ramp profile the heading uses."""
    r = RampSet()
    end = r.add(0.0, delta, rate, blend)
    t = np.arange(0.0, end + step, step)
    psi, _, _ = r.eval(t)
    fwd = np.trapezoid(speed * np.cos(psi), t)
    lat = np.trapezoid(speed * np.sin(psi), t)
    return fwd, lat, end


def _survey(model: ErrorModel, duration: float | None) -> Plan:
    # A lawnmower at about 300 m depth: east-west lines of 1500 m, 100 m apart,
    # sequenced in interleaved blocks (survey_order) so that every pair of
    # neighbouring lines is run in opposite directions at least 30 min apart
    # (the paper's verification: objects seen twice, >= 30 min apart, from
    # opposite directions).  Between lines: two 90 deg turns with a straight
    # transit between them.  Lines are generated until the duration is filled.
    d = 4.0 * 3600.0 if duration is None else duration
    u, line_len, spacing = 2.1, 1500.0, 100.0
    rate = math.radians(model.turn_rate_deg_s)
    fwd, lat, tturn = turn_displacement(u, rate, model.turn_blend_s)
    hd = RampSet()
    lines = []
    t = 0.0
    order = survey_order(int(d / (line_len / u)) + 10)
    for n, li in enumerate(order):
        direction = 1 if li % 2 == 0 else -1          # +1 east, -1 west
        t_end = t + line_len / u
        lines.append(dict(line=li, north_m=li * spacing, direction=direction,
                          t_start_s=t, t_end_s=t_end))
        if t_end >= d or n + 1 == len(order):
            break
        nxt = order[n + 1]
        dy = (nxt - li) * spacing
        transit = abs(dy) - fwd - lat
        if transit < 0:
            raise ValueError("survey lines too close for the turn radius")
        # heading east and going north is a port (negative) turn; west and north starboard
        sgn = -direction * (1 if dy > 0 else -1)
        t = hd.add(t_end, sgn * math.pi / 2, rate, model.turn_blend_s)
        t = hd.add(t + transit / u, sgn * math.pi / 2, rate, model.turn_blend_s)
    p = Plan("survey", d, u, math.radians(90.0), hd, 300.0, RampSet(),
             depth_wave_m=4.0, depth_wave_period_s=2400.0)
    p.lines = lines
    return p


SCENARIOS = {
    "paper": (_paper, "the paper's run: 2.1 m/s due east, 45 deg port turn at 800 s, "
                      "depth 100 -> 400 m, 1600 s"),
    "survey": (_survey, "lawnmower at ~300 m depth: 1500 m E-W lines 100 m apart, "
                        "neighbours opposite and >= 30 min apart, 4 h"),
    "dropout": (_dropout, "paper + a 10 min HiPAP dropout (850-1450 s) + 3 % gross "
                          "fix outliers of 20-50 m"),
}


def make_plan(name: str, model: ErrorModel, duration: float | None = None) -> Plan:
    return SCENARIOS[name][0](model, duration)


# ---------------------------------------------------------------------------
# LCM packing: numpy structured dtypes built from the generated classes
# ---------------------------------------------------------------------------
_LCM_NUMPY = {"int8_t": "i1", "boolean": "i1", "byte": "u1", "int16_t": ">i2",
              "int32_t": ">i4", "int64_t": ">i8", "float": ">f4", "double": ">f8"}


class LcmPacker:
    """Encodes arrays of a fixed-size LCM type in one go.

    The dtype is derived from the lcm-gen Python class (__slots__,
    __typenames__, __dimensions__) plus its 8-byte fingerprint, packed and
    big-endian, so rows are byte-identical to cls.encode() (tested).  Types
    with strings, nested types or variable-length arrays are refused.
    """

    def __init__(self, cls):
        fields = [("_fingerprint", ">u8")]
        for name, tn, dim in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
            if tn not in _LCM_NUMPY:
                raise TypeError(f"{cls.__name__}.{name}: type {tn} is not fixed-size")
            if dim is None:
                fields.append((name, _LCM_NUMPY[tn]))
            else:
                if not all(isinstance(k, int) for k in dim):
                    raise TypeError(f"{cls.__name__}.{name}: variable-length array")
                fields.append((name, _LCM_NUMPY[tn], tuple(dim)))
        self.cls = cls
        self.dtype = np.dtype(fields)
        self.fingerprint = int.from_bytes(cls._get_packed_fingerprint(), "big")

    def empty(self, n: int) -> np.ndarray:
        a = np.zeros(n, dtype=self.dtype)
        a["_fingerprint"] = self.fingerprint
        return a

    def to_bytes_list(self, a: np.ndarray) -> list:
        """One bytes object per row (the encoded message)."""
        return np.ascontiguousarray(a).view(f"V{self.dtype.itemsize}").tolist()


# ---------------------------------------------------------------------------
# the simulation
# ---------------------------------------------------------------------------
@dataclass
class Channel:
    name: str
    event_us: np.ndarray          # int64 event timestamps (reception), non-decreasing
    records: np.ndarray           # structured array in LCM wire format
    packer: LcmPacker
    # Event timestamps actually written, when a fault (--bad-utime) made them
    # differ from event_us; event_us stays the order of the events in the log
    # (a logger writes in arrival order, whatever the stamp says).
    log_us: np.ndarray | None = None


@dataclass
class SimResult:
    plan: Plan
    channels: dict                # name -> Channel
    origin_lat_deg: float
    origin_lon_deg: float
    start_us: int
    info: dict


def _cat_records(parts: list) -> np.ndarray:
    """np.concatenate for LCM records, keeping their (big-endian) dtype: numpy
    promotes structured dtypes to native byte order when it concatenates."""
    out = np.empty(sum(len(p) for p in parts), dtype=parts[0].dtype)
    i = 0
    for p in parts:
        out[i:i + len(p)] = p
        i += len(p)
    return out


def _windows_mask(t, windows):
    m = np.zeros(t.shape, dtype=bool)
    for s, d in windows:
        m |= (t >= s) & (t < s + d)
    return m


# Truth and sensors are generated in chunks of this many seconds (whole
# seconds: every channel's sampling phase is then the same in every chunk) and
# written as they are made, so memory does not grow with the duration.  The
# chunking does not change a byte of the output (tests/python/test_sim.py runs
# the same mission with 1 s chunks); AIDNAV_SIM_CHUNK_S overrides it for that
# test only.
CHUNK_S = 600


def chunk_seconds() -> int:
    v = os.environ.get("AIDNAV_SIM_CHUNK_S")
    if not v:
        return CHUNK_S
    if not v.isdigit() or int(v) < 1:
        raise ValueError(f"AIDNAV_SIM_CHUNK_S={v!r}: a whole number of seconds >= 1")
    return int(v)


def _clone_advanced(rng: np.random.Generator, count: int) -> np.random.Generator:
    """A generator whose stream starts `count` standard normals after rng's.

    One draw of shape (2, n) (or two draws of n in a row) puts the second row
    n normals into the stream; the ziggurat takes a variable number of words
    per normal, so the only way there is to draw them (in blocks, discarded)."""
    g = np.random.Generator(type(rng.bit_generator)())
    g.bit_generator.state = rng.bit_generator.state
    left = count
    buf = np.empty(min(count, 1 << 18))
    while left > 0:
        m = min(left, len(buf))
        g.standard_normal(out=buf[:m])
        left -= m
    return g


class _Markov:
    """markov1() delivered piece by piece: the same numbers as one call of
    markov1(rng, n, dt, sigma, tau, size) for the whole mission (the
    recursion's state is carried by lfilter's zi, each row's normals come from
    its own position in rng's stream)."""

    def __init__(self, rng, n, dt, sigma, tau, size=None):
        self.rows = size
        self.zero = n == 0 or sigma == 0.0
        if self.zero:
            return
        self.a = math.exp(-dt / tau)
        self.b = sigma * math.sqrt(-math.expm1(-2.0 * dt / tau))
        self.sigma = sigma
        self.gens = [rng] if size is None else [rng] + [_clone_advanced(rng, r * n)
                                                      for r in range(1, size)]
        self.zi = np.zeros(1 if size is None else (size, 1))
        self.first = True

    def take(self, m: int) -> np.ndarray:
        shape = (m,) if self.rows is None else (self.rows, m)
        if self.zero:
            return np.zeros(shape)
        if self.rows is None:
            x = self.gens[0].standard_normal(m)
        else:
            x = np.stack([g.standard_normal(m) for g in self.gens])
        if self.first:
            x[..., 1:] *= self.b
            x[..., 0] *= self.sigma
            self.first = False
        else:
            x *= self.b
        from scipy.signal import lfilter
        y, self.zi = lfilter([1.0], [1.0, -self.a], x, axis=-1, zi=self.zi)
        return y


class _Trapz:
    """The running trapezoidal integral concatenate(([0], cumsum(0.5 (x[1:] +
    x[:-1]) dt))) of a whole-mission array, delivered piece by piece with the
    same additions in the same order (cumsum is sequential)."""

    def __init__(self, dt):
        self.dt = dt
        self.last = None        # the previous piece's last x
        self.acc = None         # the sum so far (None: no increment summed yet)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        dt = self.dt
        if self.last is None:
            s = np.concatenate(([0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * dt)))
            summed = len(x) > 1
        else:
            xx = np.concatenate(([self.last], x))
            inc = 0.5 * (xx[1:] + xx[:-1]) * dt
            s = np.cumsum(inc) if self.acc is None else np.cumsum(np.concatenate(([self.acc], inc)))[1:]
            summed = True
        self.last = x[-1]
        if summed:
            self.acc = s[-1]
        return s


class SimStream:
    """Truth on the 50 Hz grid and every sensor's samples, chunk by chunk.

    Iterating yields, per chunk of the mission (chunk_s seconds of the base
    grid, the last one shorter), a dict name -> Channel holding that chunk's
    samples of every channel (POSITION_FIX: the fixes whose utime is in the
    chunk; they arrive later, see event_us).  Every random stream and
    recursive state is carried across chunks, so the concatenated chunks are
    the same numbers whatever chunk_s is.  `info` is complete from the start.

    geodesy "plane": latitude/longitude are the exact inverse of docs/MODEL.md
    §8 (north/east metres from the origin with the WGS-84 radii at the origin),
    so the truth is in the filter's own frame.  "ellipsoid": latitude and
    longitude are integrated with the radii at the current latitude and height
    (h = -depth); north_m/east_m are then §8 of that lat/lon, which reveals the
    flat-frame approximation of the filter on large surveys.
    """

    def __init__(self, plan: Plan, model: ErrorModel, *, seed: int, start_us: int,
                 lat0_deg: float, lon0_deg: float, declination_deg: float = 0.0,
                 geodesy: str = "plane", chunk_s: int | None = None):
        import aidnav
        if geodesy not in ("plane", "ellipsoid"):
            raise ValueError(f"unknown geodesy {geodesy!r}")
        self.plan, self.model, self.start_us = plan, model, start_us
        self.lat0_deg, self.lon0_deg = lat0_deg, lon0_deg
        self.declination_deg, self.geodesy = declination_deg, geodesy
        self.chunk_n = (chunk_seconds() if chunk_s is None else int(chunk_s)) * 1_000_000 // BASE_US
        if self.chunk_n % 50:
            raise ValueError("chunk_s must be a whole number of seconds")
        self.n = n = int(round(plan.duration_s * 1e6 / BASE_US))
        if n < 1:
            raise ValueError("duration shorter than one base step")
        self.P = {name: LcmPacker(cls) for name, cls in (
            ("NAV_TRUTH", aidnav.nav_t), ("ATTITUDE", aidnav.attitude_t),
            ("HEADING", aidnav.heading_t), ("DVL", aidnav.dvl_t),
            ("DEPTH", aidnav.depth_t), ("POSITION_FIX", aidnav.position_fix_t))}
        dt = BASE_US * 1e-6
        # Independent random streams per component: switching one option on does
        # not change the others (same seed -> same errors in paper and dropout).
        ss = np.random.SeedSequence(seed)
        (r_motion, r_vessel, r_fixc, r_fixw, r_compc, r_compw, r_gyro, r_arw, r_rp,
         r_dvl, r_depth, r_outl, r_delay, r_garbage) = [np.random.default_rng(s) for s in ss.spawn(14)]
        self.r_compw, self.r_arw, self.r_dvl, self.r_depth = r_compw, r_arw, r_dvl, r_depth
        self.r_delay, self.r_garbage = r_delay, r_garbage
        # the draws made once (in the order of the whole-mission simulator)
        self.yaw_p = tones_draw(r_motion, math.radians(model.yaw_amp_deg), (40.0, 65.0))
        self.pitch_p = tones_draw(r_motion, math.radians(model.pitch_amp_deg), (9.0, 14.0))
        self.roll_p = tones_draw(r_motion, math.radians(model.roll_amp_deg), (7.0, 10.0, 13.0))
        self.vessel_p = (r_vessel.uniform(900, 1500), r_vessel.uniform(0, 2 * np.pi))
        # (the vessel's bearing draws came next; it is not used and r_vessel is not drawn again)
        # the recursive colored errors
        self.gyro = _Markov(r_gyro, n, dt, math.radians(model.gyro_colored_deg_h) / 3600.0, model.gyro_tau_s)
        self.compass = _Markov(r_compc, n, dt, math.radians(model.compass_colored_deg), model.compass_tau_s)
        self.fixc = _Markov(r_fixc, n, dt, model.fix_colored_m, model.fix_tau_s, size=2)
        # streams drawn as two consecutive blocks: the second block's own generator
        n_att = len(range(*slice(SCHEDULE["ATTITUDE"][1], None, SCHEDULE["ATTITUDE"][0]).indices(n)))
        per, ph = SCHEDULE["POSITION_FIX"]
        n_fix = len(range(ph, n, per))
        self.r_roll, self.r_pitch = r_rp, _clone_advanced(r_rp, n_att)
        self.r_fixwN, self.r_fixwE = r_fixw, _clone_advanced(r_fixw, n_fix)
        # gross outliers: chosen among all the kept fixes of the mission, up front
        kf = np.arange(ph, n, per, dtype=np.int64)
        keep = ~_windows_mask(kf * dt, plan.fix_dropouts)
        n_keep = int(keep.sum())
        n_out = int(round(plan.outlier_fraction * n_keep))
        outlier = np.zeros(n_fix, dtype=bool)
        self.out_idx = np.zeros(0, dtype=np.int64)
        if n_out:
            idx = r_outl.choice(np.flatnonzero(keep), size=n_out, replace=False)
            outlier[idx] = True
            mag = r_outl.uniform(model.outlier_min_m, model.outlier_max_m, n_out)
            ang = r_outl.uniform(0.0, 2.0 * np.pi, n_out)
            order = np.argsort(idx, kind="stable")
            self.out_idx = idx[order]
            self.out_dN = (mag * np.cos(ang))[order]
            self.out_dE = (mag * np.sin(ang))[order]
        self.info = dict(n_base=n, fixes=n_keep, fixes_dropped=n_fix - n_keep, outliers=n_out,
                         outlier_utimes=(start_us + kf * BASE_US)[outlier].tolist())
        self._started = False

    def chunks_k(self):
        """The base-grid index ranges [k0, k1) of the chunks."""
        for k0 in range(0, self.n, self.chunk_n):
            yield k0, min(k0 + self.chunk_n, self.n)

    def utimes(self):
        """Per chunk, name -> the true utimes of every sensor channel (no
        random draws: what the faults are planned on before the run)."""
        dt = BASE_US * 1e-6
        for k0, k1 in self.chunks_k():
            k = np.arange(k0, k1, dtype=np.int64)
            utime = self.start_us + k * BASE_US
            out = {}
            for c in FAULT_CHANNELS:
                per, ph = SCHEDULE[c]
                out[c] = utime[ph::per]
            per, ph = SCHEDULE["POSITION_FIX"]
            out["POSITION_FIX"] = out["POSITION_FIX"][~_windows_mask((k * dt)[ph::per], self.plan.fix_dropouts)]
            yield out

    def __iter__(self):
        if self._started:
            raise RuntimeError("a SimStream runs once")
        self._started = True
        plan, model = self.plan, self.model
        u = plan.speed_m_s
        dt = BASE_US * 1e-6
        lat0, lon0 = math.radians(self.lat0_deg), math.radians(self.lon0_deg)
        RM0, RN0 = wgs84_radii(lat0)
        trap_n, trap_e = _Trapz(dt), _Trapz(dt)
        trap_lat = [_Trapz(dt), _Trapz(dt)]
        trap_lon = _Trapz(dt)
        q_psi = (math.radians(model.gyro_arw_deg_rth)) ** 2 / 3600.0        # rad^2/s
        rp_sigma = math.radians(model.rp_white_deg)
        P = self.P
        sel = {c: slice(ph, None, per) for c, (per, ph) in SCHEDULE.items()}
        fix_pos = 0                   # global index of the chunk's first fix (before dropouts)
        recv_max = None               # the fixes' reception times so far (kept in utime order)
        for k0, k1 in self.chunks_k():
            m = k1 - k0
            k = np.arange(k0, k1, dtype=np.int64)
            t = k * dt

            # --- attitude and heading (analytic derivatives) ---
            h_ramp, h_rate, h_acc = plan.heading.eval(t)
            yaw_w, yaw_wd = tones_eval(self.yaw_p, t)
            psi = plan.heading0_rad + h_ramp + yaw_w
            psid = h_rate + yaw_wd
            del h_ramp, yaw_w, yaw_wd
            # depth profile and its rates
            z_ramp, z_rate, z_acc = plan.depth.eval(t)
            if plan.depth_wave_m:
                w = 2.0 * np.pi / plan.depth_wave_period_s
                z_ramp = z_ramp + plan.depth_wave_m * np.sin(w * t)
                z_rate = z_rate + plan.depth_wave_m * w * np.cos(w * t)
                z_acc = z_acc - plan.depth_wave_m * w * w * np.sin(w * t)
            depth = plan.depth0_m + z_ramp
            del z_ramp
            # pitch: along the flight path (diving = bow down) plus oscillation
            pitch_path = -np.arctan2(z_rate, u)
            pitch_pathd = -(z_acc * u) / (u * u + z_rate * z_rate)
            p_w, p_wd = tones_eval(self.pitch_p, t)
            theta = pitch_path + p_w
            thetad = pitch_pathd + p_wd
            del pitch_path, pitch_pathd, p_w, p_wd, z_acc
            # roll: coordinated-turn bank (into the turn) plus sea-state-like oscillation
            bank = np.arctan(u * h_rate / GRAVITY)
            bankd = (u * h_acc / GRAVITY) / (1.0 + (u * h_rate / GRAVITY) ** 2)
            r_w, r_wd = tones_eval(self.roll_p, t)
            phi = bank + r_w
            phid = bankd + r_wd
            del bank, bankd, r_w, r_wd, h_rate, h_acc

            # --- velocity over ground (NED) and position ---
            vN = u * np.cos(psi)
            vE = u * np.sin(psi)
            vD = z_rate
            north = trap_n(vN)
            east = trap_e(vE)
            h = -depth
            if self.geodesy == "plane":
                lat = lat0 + north / RM0
                lon = lon0 + east / (RN0 * math.cos(lat0))
            else:
                lat = lat0 + north / RM0
                for it in range(2):                 # fixed point: radii at the current latitude
                    RM, RN = wgs84_radii(lat)
                    dlat = vN / (RM + h)
                    lat = lat0 + trap_lat[it](dlat)
                RM, RN = wgs84_radii(lat)
                dlon = vE / ((RN + h) * np.cos(lat))
                lon = lon0 + trap_lon(dlon)
                north = (lat - lat0) * RM0          # MODEL.md §8 of the true lat/lon
                east = wrap_pi(lon - lon0) * RN0 * math.cos(lat0)
            RM, RN = wgs84_radii(lat)

            # --- body rates relative inertial space ---
            # omega_nb^b from the Euler rates (ZYX), then + R_nb^T (w_ie^n + w_en^n)
            sphi, cphi = np.sin(phi), np.cos(phi)
            sth, cth = np.sin(theta), np.cos(theta)
            p_nb = phid - psid * sth
            q_nb = thetad * cphi + psid * sphi * cth
            r_nb = -thetad * sphi + psid * cphi * cth
            del phid, thetad
            wN = OMEGA_E * np.cos(lat) + vE / (RN + h)
            wE = -vN / (RM + h)
            wD = -OMEGA_E * np.sin(lat) - vE * np.tan(lat) / (RN + h)
            ex, ey, ez = ned_to_body(wN, wE, wD, phi, theta, psi)
            del wN, wE, wD
            # gyro error on the Euler heading rate (what the filter models as b_g):
            # e_b = e_psi [-sin(theta), sin(phi) cos(theta), cos(phi) cos(theta)] changes
            # psi_dot = (w_y sin(phi) + w_z cos(phi)) / cos(theta) by exactly e_psi and
            # leaves roll and pitch rates alone.
            b_g = self.gyro.take(m)
            e_psi = b_g + self.r_arw.standard_normal(m) * math.sqrt(q_psi / dt)
            rate_x = p_nb + ex - e_psi * sth
            rate_y = q_nb + ey + e_psi * sphi * cth
            rate_z = r_nb + ez + e_psi * cphi * cth
            del p_nb, q_nb, r_nb, ex, ey, ez, e_psi, sphi, cphi, sth, cth

            # --- colored errors on the base grid ---
            c_psi = self.compass.take(m)
            for ts, step in plan.compass_steps:
                c_psi = c_psi + np.where(t >= ts, step, 0.0)
            c_fix = self.fixc.take(m)

            # --- vessel (follows the vehicle loosely) and slant range ---
            rmid = 0.5 * (model.vessel_range_min_m + model.vessel_range_max_m)
            ramp_ = 0.5 * (model.vessel_range_max_m - model.vessel_range_min_m)
            rng_h = rmid + ramp_ * np.sin(2 * np.pi * t / self.vessel_p[0] + self.vessel_p[1])
            slant = np.sqrt(rng_h ** 2 + (depth - model.transducer_depth_m) ** 2)
            del rng_h

            utime = self.start_us + k * BASE_US
            chans = {}

            # ATTITUDE (50 Hz)
            s = sel["ATTITUDE"]
            a = P["ATTITUDE"].empty(len(utime[s]))
            a["utime"] = utime[s]
            a["roll_rad"] = phi[s] + self.r_roll.standard_normal(len(a)) * rp_sigma
            a["pitch_rad"] = theta[s] + self.r_pitch.standard_normal(len(a)) * rp_sigma
            a["rate_rad_s"] = np.stack([rate_x[s], rate_y[s], rate_z[s]], axis=1)
            chans["ATTITUDE"] = Channel("ATTITUDE", a["utime"].astype(np.int64), a, P["ATTITUDE"])
            del rate_x, rate_y, rate_z

            # HEADING (10 Hz), magnetic: true = magnetic + declination
            s = sel["HEADING"]
            hh = P["HEADING"].empty(len(utime[s]))
            hh["utime"] = utime[s]
            hh["heading_rad"] = wrap_2pi(psi[s] - math.radians(self.declination_deg) + c_psi[s]
                                         + self.r_compw.standard_normal(len(hh))
                                         * math.radians(model.compass_white_deg))
            chans["HEADING"] = Channel("HEADING", hh["utime"].astype(np.int64), hh, P["HEADING"])

            # DVL (5 Hz), body velocity over ground
            s = sel["DVL"]
            td = t[s]
            vb = np.stack(ned_to_body(vN[s], vE[s], vD[s], phi[s], theta[s], psi[s]), axis=1)
            vb += self.r_dvl.standard_normal(vb.shape) * model.dvl_white_m_s
            lost = _windows_mask(td, plan.dvl_losses)
            if lost.any():
                vb[lost] = self.r_garbage.standard_normal((int(lost.sum()), 3)) * model.dvl_garbage_m_s
            dv = P["DVL"].empty(len(td))
            dv["utime"] = utime[s]
            dv["velocity_m_s"] = vb
            dv["bottom_lock"] = (~lost).astype(np.int8)
            chans["DVL"] = Channel("DVL", dv["utime"].astype(np.int64), dv, P["DVL"])

            # DEPTH (1 Hz)
            s = sel["DEPTH"]
            de = P["DEPTH"].empty(len(utime[s]))
            de["utime"] = utime[s]
            de["depth_m"] = depth[s] + self.r_depth.standard_normal(len(de)) * model.depth_white_m
            chans["DEPTH"] = Channel("DEPTH", de["utime"].astype(np.int64), de, P["DEPTH"])

            # POSITION_FIX (1 Hz) minus dropouts, with gross outliers
            s = sel["POSITION_FIX"]
            tf = t[s]
            sig = model.fix_white_sigma(slant[s])
            wN_ = self.r_fixwN.standard_normal(len(tf)) * sig
            wE_ = self.r_fixwE.standard_normal(len(tf)) * sig
            dN = c_fix[0][s] + wN_
            dE = c_fix[1][s] + wE_
            keep = ~_windows_mask(tf, plan.fix_dropouts)
            lo, hi = np.searchsorted(self.out_idx, [fix_pos, fix_pos + len(tf)])
            if hi > lo:
                idx = self.out_idx[lo:hi] - fix_pos
                dN[idx] += self.out_dN[lo:hi]
                dE[idx] += self.out_dE[lo:hi]
            fix_pos += len(tf)
            latf, hf = lat[s], h[s]
            if self.geodesy == "plane":
                fix_lat = lat0 + (north[s] + dN) / RM0
                fix_lon = lon0 + (east[s] + dE) / (RN0 * math.cos(lat0))
            else:
                fix_lat = latf + dN / (RM[s] + hf)
                fix_lon = lon[s] + dE / ((RN[s] + hf) * np.cos(latf))
            fx = P["POSITION_FIX"].empty(int(keep.sum()))
            fx["utime"] = utime[s][keep]
            fx["latitude_deg"] = np.degrees(fix_lat[keep])
            fx["longitude_deg"] = np.degrees(fix_lon[keep])
            fx["depth_m"] = depth[s][keep]
            fx["slant_range_m"] = slant[s][keep]
            fx["sigma_north_m"] = sig[keep]
            fx["sigma_east_m"] = sig[keep]
            # reception = validity + a delay drawn in [min, max], kept in utime order
            delay = self.r_delay.uniform(model.fix_delay_min_s, model.fix_delay_max_s, len(fx))
            recv = fx["utime"].astype(np.int64) + np.round(delay * 1e6).astype(np.int64)
            if recv_max is not None:
                recv = np.maximum.accumulate(np.concatenate(([recv_max], recv)))[1:]
            else:
                recv = np.maximum.accumulate(recv)
            if len(recv):
                recv_max = recv[-1]
            chans["POSITION_FIX"] = Channel("POSITION_FIX", recv, fx, P["POSITION_FIX"])

            # NAV_TRUTH (10 Hz)
            s = sel["NAV_TRUTH"]
            nt = P["NAV_TRUTH"].empty(len(utime[s]))
            nt["utime"] = utime[s]
            nt["kind"] = 3
            nt["latitude_deg"] = np.degrees(lat[s])
            nt["longitude_deg"] = np.degrees(lon[s])
            nt["depth_m"] = depth[s]
            nt["north_m"] = north[s]
            nt["east_m"] = east[s]
            nt["origin_latitude_deg"] = self.lat0_deg
            nt["origin_longitude_deg"] = self.lon0_deg
            nt["roll_rad"] = phi[s]
            nt["pitch_rad"] = theta[s]
            nt["heading_rad"] = wrap_2pi(psi[s])
            nt["compass_error_rad"] = c_psi[s]
            nt["gyro_error_rad_s"] = b_g[s]
            nt["fix_error_north_m"] = c_fix[0][s]
            nt["fix_error_east_m"] = c_fix[1][s]
            tt = t[s]
            nt["flags"] = (np.where(_windows_mask(tt, plan.dvl_losses), TRUTH_F_NO_BOTTOM_LOCK, 0)
                           | np.where(_windows_mask(tt, plan.fix_dropouts), TRUTH_F_NO_FIX, 0))
            chans["NAV_TRUTH"] = Channel("NAV_TRUTH", nt["utime"].astype(np.int64), nt, P["NAV_TRUTH"])
            yield chans

    def end_us(self, k1: int) -> int:
        """Every event of the chunks before base index k1 that is not a fix has
        an event timestamp below this, and every later event one at or above."""
        return self.start_us + k1 * BASE_US


def simulate(plan: Plan, model: ErrorModel, *, seed: int, start_us: int,
             lat0_deg: float, lon0_deg: float, declination_deg: float = 0.0,
             geodesy: str = "plane", progress=None, chunk_s: int | None = None) -> SimResult:
    """The whole mission in memory (SimStream's chunks concatenated): for
    tests and short runs; aidnav-sim itself streams (run_to_logs)."""
    st = SimStream(plan, model, seed=seed, start_us=start_us, lat0_deg=lat0_deg,
                   lon0_deg=lon0_deg, declination_deg=declination_deg, geodesy=geodesy,
                   chunk_s=chunk_s)
    parts = {}
    for chans in st:
        for name, c in chans.items():
            parts.setdefault(name, []).append(c)
    chans = {name: Channel(name, np.concatenate([c.event_us for c in cs]),
                           _cat_records([c.records for c in cs]), cs[0].packer)
             for name, cs in parts.items()}
    return SimResult(plan, chans, lat0_deg, lon0_deg, start_us, st.info)


# ---------------------------------------------------------------------------
# faults: what a hostile (or unlucky) survey does to the logs (docs/SIM.md)
# ---------------------------------------------------------------------------
INT64_MAX = (1 << 63) - 1
INT64_MIN = -(1 << 63)
# Channels a fault may touch: every sensor, never NAV_TRUTH (the reference).
FAULT_CHANNELS = ("ATTITUDE", "HEADING", "DVL", "DEPTH", "POSITION_FIX")
_UNIT_US = {"d": 86_400_000_000, "h": 3_600_000_000, "min": 60_000_000,
            "s": 1_000_000, "ms": 1_000, "us": 1}


def parse_utime_value(text: str):
    """--bad-utime VALUE: ("abs", int64) for an int64 microsecond value or
    max/min/zero; ("rel", int us) for a signed offset with a unit
    (+30d, -2h, +599s, +1.5min, -20ms, +7us).  Raises ValueError."""
    import re
    t = text.strip()
    named = {"max": INT64_MAX, "min": INT64_MIN, "zero": 0}
    if t in named:
        return ("abs", named[t])
    if re.fullmatch(r"-?[0-9]+", t):
        v = int(t)
        if not INT64_MIN <= v <= INT64_MAX:
            raise ValueError(f"{text!r} does not fit in int64")
        return ("abs", v)
    m = re.fullmatch(r"([+-])([0-9]+(?:\.[0-9]*)?)(d|h|min|s|ms|us)", t)
    if not m:
        raise ValueError(f"{text!r} is not an int64 microsecond value, max, min, zero "
                         "or a signed offset with a unit (d, h, min, s, ms, us) such as +30d")
    from fractions import Fraction
    us = Fraction(m.group(2)) * _UNIT_US[m.group(3)]
    if us.denominator != 1:
        raise ValueError(f"{text!r} is not a whole number of microseconds")
    v = int(us) * (1 if m.group(1) == "+" else -1)
    if not INT64_MIN <= v <= INT64_MAX:
        raise ValueError(f"{text!r} does not fit in int64")
    return ("rel", v)


@dataclass
class Faults:
    """The fault options, in the order they are applied (apply_faults)."""
    fix_steps: list = field(default_factory=list)         # [(t_s, dn_m, de_m)]
    log_gaps: list = field(default_factory=list)          # [(start_s, duration_s)]
    bad_utimes: list = field(default_factory=list)        # [(channel, t_s, text)]
    clock_zero_first: list = field(default_factory=list)  # [channel]

    def any(self) -> bool:
        return bool(self.fix_steps or self.log_gaps or self.bad_utimes or self.clock_zero_first)


class FaultError(ValueError):
    """A fault that cannot be applied to this mission (a usage error)."""


def _take(c: Channel, keep: np.ndarray) -> None:
    c.records = c.records[keep]
    c.event_us = c.event_us[keep]
    if c.log_us is not None:
        c.log_us = c.log_us[keep]


class FaultStream:
    """The faults applied chunk by chunk (see apply_faults for what they do).

    prepare() plans them on the true utimes of the whole mission (SimStream.
    utimes(), no random draws), so every FaultError is raised before anything
    is written and "the first message at or after T" is known; apply() then
    changes each chunk in place, in the order fix steps, log gaps, bad utimes,
    zeroed first clocks.  `done` is one dict per fault (complete once every
    chunk went through apply)."""

    def __init__(self, faults: Faults, start_us: int):
        self.faults, self.start = faults, start_us
        self.done = []
        self._post = {c: 0 for c in FAULT_CHANNELS}     # messages left after the gaps so far
        self._hits = []                                 # (channel, index, new utime or None, entry)

    def _us(self, t_s: float) -> int:
        return self.start + int(round(t_s * 1e6))

    def prepare(self, utime_chunks) -> list:
        f = self.faults
        steps = [[0, None] for _ in f.fix_steps]
        gaps = [(self._us(s), self._us(s + d)) for s, d in f.log_gaps]
        removed = [{c: 0 for c in FAULT_CHANNELS} for _ in gaps]
        targets = [(n, t) for n, t, _ in f.bad_utimes] + [(n, 0.0) for n in f.clock_zero_first]
        found = [None] * len(targets)
        post = {c: 0 for c in FAULT_CHANNELS}
        if f.any():
            for ch in utime_chunks:
                pf = ch["POSITION_FIX"]
                for st, (t_s, _, _) in zip(steps, f.fix_steps):
                    sel = pf >= self._us(t_s)
                    if sel.any():
                        if st[1] is None:
                            st[1] = int(pf[sel][0])
                        st[0] += int(sel.sum())
                for c in FAULT_CHANNELS:
                    u = ch[c]
                    alive = np.ones(len(u), dtype=bool)
                    for rm, (lo, hi) in zip(removed, gaps):
                        gone = alive & (u >= lo) & (u < hi)
                        rm[c] += int(gone.sum())
                        alive &= ~gone
                    u = u[alive]
                    for j, (name, t_s) in enumerate(targets):
                        if name == c and found[j] is None:
                            idx = np.flatnonzero(u >= self._us(t_s))
                            if len(idx):
                                found[j] = (post[c] + int(idx[0]), int(u[idx[0]]))
                    post[c] += len(u)
        done = []
        for (n, first), (t_s, dn, de) in zip(steps, f.fix_steps):
            if not n:
                raise FaultError(f"--fix-step {t_s:g},{dn:g},{de:g}: no POSITION_FIX at or after {t_s:g} s")
            done.append(dict(fault="fix-step", t_s=t_s, north_m=dn, east_m=de,
                             channel="POSITION_FIX", messages=n, first_utime=first))
        for rm, (lo, hi), (s_s, d_s) in zip(removed, gaps, f.log_gaps):
            done.append(dict(fault="log-gap", start_s=s_s, duration_s=d_s,
                             start_utime=lo, end_utime=hi, removed=rm))
        hit = set()

        def first_at(j, what):
            name, t_s = targets[j]
            if found[j] is None:
                raise FaultError(f"{what}: no {name} message at or after {t_s:g} s")
            i, true_u = found[j]
            if (name, i) in hit:
                raise FaultError(f"{what}: that {name} message is already hit by another fault")
            hit.add((name, i))
            return i, true_u

        j = 0
        for name, t_s, text in f.bad_utimes:
            what = f"--bad-utime {name},{t_s:g},{text}"
            kind, v = parse_utime_value(text)
            i, true_u = first_at(j, what)
            j += 1
            new = v if kind == "abs" else true_u + v
            if not INT64_MIN <= new <= INT64_MAX:
                raise FaultError(f"{what}: utime {true_u} + offset overflows int64")
            e = dict(fault="bad-utime", channel=name, t_s=t_s, value=text,
                     index=i, true_utime=true_u, event_utime=None, utime=new)
            done.append(e)
            self._hits.append((name, i, new, e))
        for name in f.clock_zero_first:
            i, true_u = first_at(j, f"--clock-zero-first {name}")
            j += 1
            e = dict(fault="clock-zero-first", channel=name, index=i,
                     true_utime=true_u, event_utime=None, utime=0)
            done.append(e)
            self._hits.append((name, i, None, e))
        self.done = done
        return done

    def apply(self, chans: dict) -> None:
        """Apply the planned faults to one chunk (name -> Channel), in place."""
        f = self.faults
        if not f.any():
            return
        import pymap3d
        r = chans["POSITION_FIX"].records
        for t_s, dn, de in f.fix_steps:
            # north/east metres in the local tangent plane at each fix (WGS-84,
            # h = -depth), back to latitude/longitude; the fix's depth is kept.
            sel = r["utime"] >= self._us(t_s)
            n = int(sel.sum())
            if not n:
                continue
            lat, lon, _ = pymap3d.ned2geodetic(np.full(n, float(dn)), np.full(n, float(de)), 0.0,
                                               r["latitude_deg"][sel], r["longitude_deg"][sel],
                                               -r["depth_m"][sel].astype(float))
            r["latitude_deg"][sel] = lat
            r["longitude_deg"][sel] = lon
        for s_s, d_s in f.log_gaps:
            lo, hi = self._us(s_s), self._us(s_s + d_s)
            for name in FAULT_CHANNELS:
                c = chans[name]
                u = c.records["utime"].astype(np.int64)
                gone = (u >= lo) & (u < hi)
                if gone.any():
                    _take(c, ~gone)
        for name, i, new, e in self._hits:
            c = chans[name]
            li = i - self._post[name]
            if not 0 <= li < len(c.records):
                continue
            if new is not None:
                if c.log_us is None:
                    c.log_us = c.event_us.copy()
                c.records["utime"][li] = new     # the message ...
                c.log_us[li] = new               # ... and its event timestamp
            else:
                c.records["utime"][li] = 0       # the sensor's clock; the logger's stamp stays
            e["event_utime"] = int(c.event_us[li])
        for name in FAULT_CHANNELS:
            self._post[name] += len(chans[name].records)


def apply_faults(res: SimResult, faults: Faults) -> list:
    """Apply the faults to the sensor channels of a simulation (NAV_TRUTH is
    never touched: it stays complete, the reference).  Sim time is a message's
    time of validity (utime) minus the mission start.  Order: fix steps, log
    gaps, bad utimes, zeroed first clocks; "the first message" is the first one
    left after the gaps.  Returns one dict per applied fault (what it did, for
    the summary and --faults-json); raises FaultError when a fault has nothing
    to act on or two faults hit the same message.  (The whole mission as one
    chunk of FaultStream.)"""
    fs = FaultStream(faults, res.start_us)
    fs.prepare([{n: res.channels[n].records["utime"].astype(np.int64) for n in FAULT_CHANNELS}])
    fs.apply(res.channels)
    res.info["faults"] = fs.done
    return fs.done


def describe_fault(f: dict) -> str:
    """One line of the summary for an applied fault."""
    k = f["fault"]
    if k == "fix-step":
        return (f"fix-step: {f['north_m']:g} m north, {f['east_m']:g} m east added to "
                f"{f['messages']} POSITION_FIX from {f['t_s']:g} s")
    if k == "log-gap":
        rm = ", ".join(f"{n} {v}" for n, v in f["removed"].items())
        return (f"log-gap: [{f['start_s']:g}, {f['start_s'] + f['duration_s']:g}) s, "
                f"removed {sum(f['removed'].values())} messages ({rm}); NAV_TRUTH kept")
    if k == "bad-utime":
        return (f"bad-utime: {f['channel']} message {f['index']} (utime {f['true_utime']}) "
                f"stamped {f['utime']} (message and event timestamp)")
    return (f"clock-zero-first: {f['channel']} message {f['index']} (utime {f['true_utime']}) "
            f"stamped utime 0 (event timestamp kept)")


# ---------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------
class LogWriter:
    """Writes channels to LCM event logs in non-decreasing event-timestamp
    order (ties in CHANNEL_ORDER, then in each channel's own order), the
    channels given piece by piece: write(chans, limit_us) writes every pending
    event below limit_us (every one when None) and keeps the rest (fixes that
    arrive after the chunk) for the next call; the caller promises that no
    later piece has an event below limit_us.  POSITION_FIX goes to vessel_path
    if given.  Events are packed and merged in slices of step_s, so memory stays
    bounded however much is written at once."""

    def __init__(self, path: str, vessel_path: str | None = None, step_s: float = 600.0):
        import lcm
        names = list(CHANNEL_ORDER)
        self.targets = [(path, names)]
        if vessel_path:
            self.targets = [(path, [c for c in names if c != "POSITION_FIX"]),
                            (vessel_path, ["POSITION_FIX"])]
        self.step = int(step_s * 1e6)
        self.pending = {}
        self.written = {c: 0 for _, ns in self.targets for c in ns}
        self.logs = []
        try:
            for out, _ in self.targets:
                self.logs.append(lcm.EventLog(out, "w", overwrite=True))
        except BaseException:
            self.abort()
            raise

    def _append(self, c: Channel) -> None:
        p = self.pending.get(c.name)
        if p is None or not len(p.event_us):
            self.pending[c.name] = Channel(c.name, c.event_us, c.records, c.packer, c.log_us)
            return
        lu = None
        if p.log_us is not None or c.log_us is not None:
            lu = np.concatenate([p.event_us if p.log_us is None else p.log_us,
                                 c.event_us if c.log_us is None else c.log_us])
        self.pending[c.name] = Channel(c.name, np.concatenate([p.event_us, c.event_us]),
                                       _cat_records([p.records, c.records]), c.packer, lu)

    def write(self, chans: dict, limit_us: int | None = None) -> None:
        for c in chans.values():
            self._append(c)
        for log, (out, names) in zip(self.logs, self.targets):
            self._flush(log, [self.pending[n] for n in names if n in self.pending], limit_us)

    def _flush(self, log, chans, limit_us) -> None:
        ends = [len(c.event_us) if limit_us is None else int(np.searchsorted(c.event_us, limit_us, side="left"))
                for c in chans]
        firsts = [int(c.event_us[0]) for c, e in zip(chans, ends) if e]
        if not firsts:
            return
        pos = [0] * len(chans)
        w = log.write_event
        b = min(firsts)
        while pos != ends:
            b += self.step
            ts_parts, wts_parts, data, prio = [], [], [], []
            for j, c in enumerate(chans):
                e = min(ends[j], int(np.searchsorted(c.event_us, b, side="left")))
                if e > pos[j]:
                    ts_parts.append(c.event_us[pos[j]:e])
                    wts_parts.append((c.event_us if c.log_us is None else c.log_us)[pos[j]:e])
                    data.extend(c.packer.to_bytes_list(c.records[pos[j]:e]))
                    prio.append(np.full(e - pos[j], CHANNEL_ORDER.index(c.name), np.int8))
                    self.written[c.name] += e - pos[j]
                pos[j] = e
            if not ts_parts:
                continue
            ts = np.concatenate(ts_parts)
            pr = np.concatenate(prio)
            order = np.lexsort((pr, ts))
            tsl = np.concatenate(wts_parts)[order].tolist()
            chl = [CHANNEL_ORDER[i] for i in pr[order].tolist()]
            for tt_, ch, j in zip(tsl, chl, order.tolist()):
                w(tt_, ch, data[j])
        for j, c in enumerate(chans):
            if ends[j]:
                _take(c, slice(ends[j], None))

    def close(self) -> dict:
        """Write what is pending, close the logs; returns the events written per channel."""
        try:
            for log, (out, names) in zip(self.logs, self.targets):
                self._flush(log, [self.pending[n] for n in names if n in self.pending], None)
        finally:
            self.abort()
        return dict(self.written)

    def abort(self) -> None:
        for log in self.logs:
            log.close()
        self.logs = []


def write_logs(res: SimResult, path: str, vessel_path: str | None = None,
               chunk_s: float = 600.0, progress=None) -> dict:
    """Write a whole simulation (simulate()) to LCM event logs (LogWriter);
    returns the number of events per channel."""
    w = LogWriter(path, vessel_path, step_s=chunk_s)
    try:
        if progress:
            progress(f"writing {path}")
        w.write(res.channels)
    except BaseException:
        w.abort()
        raise
    return w.close()


def run_to_logs(stream: SimStream, faults: FaultStream, path: str, vessel_path: str | None = None,
                progress=None) -> dict:
    """Simulate chunk by chunk, apply the (prepared) faults and write each
    chunk as it is made: memory stays flat whatever the duration.  Returns the
    number of events written per channel."""
    w = LogWriter(path, vessel_path)
    try:
        for (k0, k1), chans in zip(stream.chunks_k(), stream):
            faults.apply(chans)
            w.write(chans, stream.end_us(k1))
            if progress:
                progress(f"simulating and writing: {100.0 * k1 / stream.n:5.1f} %")
    except BaseException:
        w.abort()
        raise
    return w.close()
