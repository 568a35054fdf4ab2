"""aidnav_simcore: the mission simulator's engine (truth, sensor models, LCM packing).

This module is the *test* of the C filter, so nothing here is taken from
lib/: the trajectory, the earth-rate projection and the sensor error models
are written from DESIGN.md and docs/MODEL.md §8-§9 on their own.

Layers (each usable on its own from tests and other tools):
  1. signal primitives: exact discrete first-order Markov noise, smooth ramps
     with analytic derivatives, WGS-84 radii (pymap3d);
  2. scenarios: a plan (speed, heading ramps, depth profile, motion, events);
  3. simulate(): truth on a 50 Hz grid, integrated vectorised, and every
     sensor's samples as numpy structured arrays in the LCM wire format;
  4. LcmPacker / write_logs(): byte-exact LCM encoding (checked against the
     generated encode() in the tests) and event-log writing in timestamp order.

Conventions: NED navigation frame, body x forward, y starboard, z down;
R_nb = Rz(psi) Ry(theta) Rx(phi); angles in radians inside, degrees only in
parameter names ending in _deg; time t in seconds from the mission start,
utime in int64 microseconds.
"""
from __future__ import annotations

import dataclasses
import math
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
    x = np.zeros_like(t); xd = np.zeros_like(t)
    if rms == 0.0:
        return x, xd
    n = len(periods)
    amp = rms * math.sqrt(2.0 / n)
    for p in periods:
        w = 2.0 * np.pi / (p * rng.uniform(0.85, 1.15))
        ph = rng.uniform(0.0, 2.0 * np.pi)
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


STATIC_DEPTH_M = 100.0          # static: the vehicle rests on a 100 m deep seabed ...
STATIC_HEADING_DEG = 30.0       # ... heading 030 (true), at the start position


def _static(model: ErrorModel, duration: float | None) -> Plan:
    # A static record for sensor identification (aidnav-identify allan,
    # docs/IDENTIFY.md): the vehicle rests on the seabed, a fixed transponder
    # under the vessel's HiPAP, for hours (default 12 h).  Speed zero, constant
    # heading and depth, and no motion: resting on the seabed the vehicle does
    # not roll, pitch or yaw, so the scenario sets the motion amplitudes of the
    # model to zero (roll_amp_deg, pitch_amp_deg, yaw_amp_deg; the turn keys do
    # not apply).  Every sensor error model is the one of the other scenarios.
    # The vessel keeps loosely around the transponder as in the other
    # scenarios (80-150 m horizontal), so the slant range varies slowly.
    d = 12.0 * 3600.0 if duration is None else duration
    model.roll_amp_deg = model.pitch_amp_deg = model.yaw_amp_deg = 0.0
    return Plan("static", d, 0.0, math.radians(STATIC_HEADING_DEG), RampSet(),
                STATIC_DEPTH_M, RampSet())


SCENARIOS = {
    "paper": (_paper, "the paper's run: 2.1 m/s due east, 45 deg port turn at 800 s, "
                      "depth 100 -> 400 m, 1600 s"),
    "survey": (_survey, "lawnmower at ~300 m depth: 1500 m E-W lines 100 m apart, "
                        "neighbours opposite and >= 30 min apart, 4 h"),
    "dropout": (_dropout, "paper + a 10 min HiPAP dropout (850-1450 s) + 3 % gross "
                          "fix outliers of 20-50 m"),
    "static": (_static, "at rest on a 100 m seabed under the vessel's HiPAP, heading 030, "
                        "no motion, 12 h (sensor identification: aidnav-identify allan)"),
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


def _windows_mask(t, windows):
    m = np.zeros(t.shape, dtype=bool)
    for s, d in windows:
        m |= (t >= s) & (t < s + d)
    return m


def simulate(plan: Plan, model: ErrorModel, *, seed: int, start_us: int,
             lat0_deg: float, lon0_deg: float, declination_deg: float = 0.0,
             geodesy: str = "plane", progress=None) -> SimResult:
    """Truth on the 50 Hz grid and every sensor's samples.

    geodesy "plane": latitude/longitude are the exact inverse of docs/MODEL.md
    §8 (north/east metres from the origin with the WGS-84 radii at the origin),
    so the truth is in the filter's own frame.  "ellipsoid": latitude and
    longitude are integrated with the radii at the current latitude and height
    (h = -depth); north_m/east_m are then §8 of that lat/lon, which reveals the
    flat-frame approximation of the filter on large surveys.
    """
    import aidnav
    say = progress or (lambda msg: None)
    # Independent random streams per component: switching one option on does
    # not change the others (same seed -> same errors in paper and dropout).
    ss = np.random.SeedSequence(seed)
    (r_motion, r_vessel, r_fixc, r_fixw, r_compc, r_compw, r_gyro, r_arw, r_rp,
     r_dvl, r_depth, r_outl, r_delay, r_garbage) = [np.random.default_rng(s) for s in ss.spawn(14)]

    n = int(round(plan.duration_s * 1e6 / BASE_US))
    if n < 1:
        raise ValueError("duration shorter than one base step")
    dt = BASE_US * 1e-6
    k = np.arange(n, dtype=np.int64)
    t = k * dt
    u = plan.speed_m_s

    say("truth")
    # --- attitude and heading (analytic derivatives) ---
    h_ramp, h_rate, h_acc = plan.heading.eval(t)
    yaw_w, yaw_wd = tones(r_motion, t, math.radians(model.yaw_amp_deg), (40.0, 65.0))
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
    pitch_pathd = -(z_acc * u) / np.maximum(u * u + z_rate * z_rate, 1e-300)   # 0 at rest (static)
    p_w, p_wd = tones(r_motion, t, math.radians(model.pitch_amp_deg), (9.0, 14.0))
    theta = pitch_path + p_w
    thetad = pitch_pathd + p_wd
    del pitch_path, pitch_pathd, p_w, p_wd, z_acc
    # roll: coordinated-turn bank (into the turn) plus sea-state-like oscillation
    bank = np.arctan(u * h_rate / GRAVITY)
    bankd = (u * h_acc / GRAVITY) / (1.0 + (u * h_rate / GRAVITY) ** 2)
    r_w, r_wd = tones(r_motion, t, math.radians(model.roll_amp_deg), (7.0, 10.0, 13.0))
    phi = bank + r_w
    phid = bankd + r_wd
    del bank, bankd, r_w, r_wd, h_rate, h_acc

    # --- velocity over ground (NED) and position ---
    vN = u * np.cos(psi)
    vE = u * np.sin(psi)
    vD = z_rate
    north = np.concatenate(([0.0], np.cumsum(0.5 * (vN[1:] + vN[:-1]) * dt)))
    east = np.concatenate(([0.0], np.cumsum(0.5 * (vE[1:] + vE[:-1]) * dt)))
    lat0, lon0 = math.radians(lat0_deg), math.radians(lon0_deg)
    RM0, RN0 = wgs84_radii(lat0)
    h = -depth
    if geodesy == "plane":
        lat = lat0 + north / RM0
        lon = lon0 + east / (RN0 * math.cos(lat0))
    elif geodesy == "ellipsoid":
        lat = lat0 + north / RM0
        for _ in range(2):                      # fixed point: radii at the current latitude
            RM, RN = wgs84_radii(lat)
            dlat = vN / (RM + h)
            lat = lat0 + np.concatenate(([0.0], np.cumsum(0.5 * (dlat[1:] + dlat[:-1]) * dt)))
        RM, RN = wgs84_radii(lat)
        dlon = vE / ((RN + h) * np.cos(lat))
        lon = lon0 + np.concatenate(([0.0], np.cumsum(0.5 * (dlon[1:] + dlon[:-1]) * dt)))
        north = (lat - lat0) * RM0              # MODEL.md §8 of the true lat/lon
        east = wrap_pi(lon - lon0) * RN0 * math.cos(lat0)
    else:
        raise ValueError(f"unknown geodesy {geodesy!r}")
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
    b_g = markov1(r_gyro, n, dt, math.radians(model.gyro_colored_deg_h) / 3600.0, model.gyro_tau_s)
    q_psi = (math.radians(model.gyro_arw_deg_rth)) ** 2 / 3600.0        # rad^2/s
    e_psi = b_g + r_arw.standard_normal(n) * math.sqrt(q_psi / dt)
    rate_x = p_nb + ex - e_psi * sth
    rate_y = q_nb + ey + e_psi * sphi * cth
    rate_z = r_nb + ez + e_psi * cphi * cth
    del p_nb, q_nb, r_nb, ex, ey, ez, e_psi, sphi, cphi, sth, cth

    # --- colored errors on the base grid ---
    c_psi = markov1(r_compc, n, dt, math.radians(model.compass_colored_deg), model.compass_tau_s)
    for ts, step in plan.compass_steps:
        c_psi = c_psi + np.where(t >= ts, step, 0.0)
    c_fix = markov1(r_fixc, n, dt, model.fix_colored_m, model.fix_tau_s, size=2)

    # --- vessel (follows the vehicle loosely) and slant range ---
    rmid = 0.5 * (model.vessel_range_min_m + model.vessel_range_max_m)
    ramp_ = 0.5 * (model.vessel_range_max_m - model.vessel_range_min_m)
    rng_h = rmid + ramp_ * np.sin(2 * np.pi * t / r_vessel.uniform(900, 1500) + r_vessel.uniform(0, 2 * np.pi))
    brg = r_vessel.uniform(0, 2 * np.pi) + 1.5 * np.sin(2 * np.pi * t / r_vessel.uniform(2500, 3500)
                                                       + r_vessel.uniform(0, 2 * np.pi))
    slant = np.sqrt(rng_h ** 2 + (depth - model.transducer_depth_m) ** 2)
    del rng_h, brg

    utime = start_us + k * BASE_US
    sel = {c: slice(ph, None, per) for c, (per, ph) in SCHEDULE.items()}
    chans = {}
    P = {name: LcmPacker(cls) for name, cls in (
        ("NAV_TRUTH", aidnav.nav_t), ("ATTITUDE", aidnav.attitude_t),
        ("HEADING", aidnav.heading_t), ("DVL", aidnav.dvl_t),
        ("DEPTH", aidnav.depth_t), ("POSITION_FIX", aidnav.position_fix_t))}
    rp_sigma = math.radians(model.rp_white_deg)

    say("sensors")
    # ATTITUDE (50 Hz)
    s = sel["ATTITUDE"]
    a = P["ATTITUDE"].empty(len(utime[s]))
    a["utime"] = utime[s]
    a["roll_rad"] = phi[s] + r_rp.standard_normal(len(a)) * rp_sigma
    a["pitch_rad"] = theta[s] + r_rp.standard_normal(len(a)) * rp_sigma
    a["rate_rad_s"] = np.stack([rate_x[s], rate_y[s], rate_z[s]], axis=1)
    chans["ATTITUDE"] = Channel("ATTITUDE", a["utime"].astype(np.int64), a, P["ATTITUDE"])
    del rate_x, rate_y, rate_z

    # HEADING (10 Hz), magnetic: true = magnetic + declination
    s = sel["HEADING"]
    hh = P["HEADING"].empty(len(utime[s]))
    hh["utime"] = utime[s]
    hh["heading_rad"] = wrap_2pi(psi[s] - math.radians(declination_deg) + c_psi[s]
                                 + r_compw.standard_normal(len(hh)) * math.radians(model.compass_white_deg))
    chans["HEADING"] = Channel("HEADING", hh["utime"].astype(np.int64), hh, P["HEADING"])

    # DVL (5 Hz), body velocity over ground
    s = sel["DVL"]
    td = t[s]
    vb = np.stack(ned_to_body(vN[s], vE[s], vD[s], phi[s], theta[s], psi[s]), axis=1)
    vb += r_dvl.standard_normal(vb.shape) * model.dvl_white_m_s
    lost = _windows_mask(td, plan.dvl_losses)
    if lost.any():
        vb[lost] = r_garbage.standard_normal((int(lost.sum()), 3)) * model.dvl_garbage_m_s
    dv = P["DVL"].empty(len(td))
    dv["utime"] = utime[s]
    dv["velocity_m_s"] = vb
    dv["bottom_lock"] = (~lost).astype(np.int8)
    chans["DVL"] = Channel("DVL", dv["utime"].astype(np.int64), dv, P["DVL"])

    # DEPTH (1 Hz)
    s = sel["DEPTH"]
    de = P["DEPTH"].empty(len(utime[s]))
    de["utime"] = utime[s]
    de["depth_m"] = depth[s] + r_depth.standard_normal(len(de)) * model.depth_white_m
    chans["DEPTH"] = Channel("DEPTH", de["utime"].astype(np.int64), de, P["DEPTH"])

    # POSITION_FIX (1 Hz) minus dropouts, with gross outliers
    s = sel["POSITION_FIX"]
    tf = t[s]
    sig = model.fix_white_sigma(slant[s])
    wN_ = r_fixw.standard_normal(len(tf)) * sig
    wE_ = r_fixw.standard_normal(len(tf)) * sig
    dN = c_fix[0][s] + wN_
    dE = c_fix[1][s] + wE_
    keep = ~_windows_mask(tf, plan.fix_dropouts)
    n_out = int(round(plan.outlier_fraction * int(keep.sum())))
    outlier = np.zeros(len(tf), dtype=bool)
    if n_out:
        idx = r_outl.choice(np.flatnonzero(keep), size=n_out, replace=False)
        outlier[idx] = True
        mag = r_outl.uniform(model.outlier_min_m, model.outlier_max_m, n_out)
        ang = r_outl.uniform(0.0, 2.0 * np.pi, n_out)
        dN[idx] += mag * np.cos(ang)
        dE[idx] += mag * np.sin(ang)
    latf, hf = lat[s], h[s]
    if geodesy == "plane":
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
    delay = r_delay.uniform(model.fix_delay_min_s, model.fix_delay_max_s, len(fx))
    recv = np.maximum.accumulate(fx["utime"].astype(np.int64) + np.round(delay * 1e6).astype(np.int64))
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
    nt["origin_latitude_deg"] = lat0_deg
    nt["origin_longitude_deg"] = lon0_deg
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

    sf = sel["POSITION_FIX"]
    info = dict(n_base=n, fixes=len(fx), fixes_dropped=int((~keep).sum()),
                outliers=n_out, outlier_utimes=utime[sf][outlier].tolist())
    return SimResult(plan, chans, lat0_deg, lon0_deg, start_us, info)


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


def apply_faults(res: SimResult, faults: Faults) -> list:
    """Apply the faults to the sensor channels of a simulation (NAV_TRUTH is
    never touched: it stays complete, the reference).  Sim time is a message's
    time of validity (utime) minus the mission start.  Order: fix steps, log
    gaps, bad utimes, zeroed first clocks; "the first message" is the first one
    left after the gaps.  Returns one dict per applied fault (what it did, for
    the summary and --faults-json); raises FaultError when a fault has nothing
    to act on or two faults hit the same message."""
    import pymap3d
    start = res.start_us
    done = []
    to_us = lambda t_s: start + int(round(t_s * 1e6))       # noqa: E731

    for t_s, dn, de in faults.fix_steps:
        c = res.channels["POSITION_FIX"]
        r = c.records
        sel = r["utime"] >= to_us(t_s)
        if not sel.any():
            raise FaultError(f"--fix-step {t_s:g},{dn:g},{de:g}: no POSITION_FIX at or after {t_s:g} s")
        # north/east metres in the local tangent plane at each fix (WGS-84,
        # h = -depth), back to latitude/longitude; the fix's depth is kept.
        lat, lon, _ = pymap3d.ned2geodetic(np.full(int(sel.sum()), float(dn)),
                                           np.full(int(sel.sum()), float(de)), 0.0,
                                           r["latitude_deg"][sel], r["longitude_deg"][sel],
                                           -r["depth_m"][sel].astype(float))
        r["latitude_deg"][sel] = lat
        r["longitude_deg"][sel] = lon
        done.append(dict(fault="fix-step", t_s=t_s, north_m=dn, east_m=de,
                         channel="POSITION_FIX", messages=int(sel.sum()),
                         first_utime=int(r["utime"][sel][0])))

    for s_s, d_s in faults.log_gaps:
        lo, hi = to_us(s_s), to_us(s_s + d_s)
        removed = {}
        for name, c in res.channels.items():
            if name == "NAV_TRUTH":
                continue
            u = c.records["utime"].astype(np.int64)
            gone = (u >= lo) & (u < hi)
            removed[name] = int(gone.sum())
            if gone.any():
                _take(c, ~gone)
        done.append(dict(fault="log-gap", start_s=s_s, duration_s=d_s,
                         start_utime=lo, end_utime=hi, removed=removed))

    hit = set()
    true_utimes = {}        # after the gaps, before any stamp is changed

    def first_at(name, t_s, what):
        c = res.channels[name]
        if name not in true_utimes:
            true_utimes[name] = c.records["utime"].astype(np.int64)
        idx = np.flatnonzero(true_utimes[name] >= to_us(t_s))
        if not len(idx):
            raise FaultError(f"{what}: no {name} message at or after {t_s:g} s")
        i = int(idx[0])
        if (name, i) in hit:
            raise FaultError(f"{what}: that {name} message is already hit by another fault")
        hit.add((name, i))
        if c.log_us is None:
            c.log_us = c.event_us.copy()
        return c, i

    for name, t_s, text in faults.bad_utimes:
        what = f"--bad-utime {name},{t_s:g},{text}"
        kind, v = parse_utime_value(text)
        c, i = first_at(name, t_s, what)
        true_u = int(c.records["utime"][i])
        new = v if kind == "abs" else true_u + v
        if not INT64_MIN <= new <= INT64_MAX:
            raise FaultError(f"{what}: utime {true_u} + offset overflows int64")
        c.records["utime"][i] = new          # the message ...
        c.log_us[i] = new                    # ... and its event timestamp
        done.append(dict(fault="bad-utime", channel=name, t_s=t_s, value=text,
                         index=i, true_utime=true_u, event_utime=int(c.event_us[i]), utime=new))

    for name in faults.clock_zero_first:
        c, i = first_at(name, 0.0, f"--clock-zero-first {name}")
        true_u = int(c.records["utime"][i])
        c.records["utime"][i] = 0            # the sensor's clock; the logger's stamp stays
        done.append(dict(fault="clock-zero-first", channel=name, index=i,
                         true_utime=true_u, event_utime=int(c.event_us[i]), utime=0))
    res.info["faults"] = done
    return done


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
def write_logs(res: SimResult, path: str, vessel_path: str | None = None,
               chunk_s: float = 600.0, progress=None) -> dict:
    """Write the channels to LCM event logs in non-decreasing event-timestamp
    order (ties in CHANNEL_ORDER).  POSITION_FIX goes to vessel_path if given.
    Written in time chunks so memory stays bounded on day-long missions.
    Returns the number of events per channel."""
    import lcm
    targets = {path: [c for c in CHANNEL_ORDER if c in res.channels]}
    if vessel_path:
        targets[path] = [c for c in targets[path] if c != "POSITION_FIX"]
        targets[vessel_path] = ["POSITION_FIX"]
    counts = {}
    for out, names in targets.items():
        log = lcm.EventLog(out, "w", overwrite=True)
        try:
            chans = [res.channels[c] for c in names]
            if not chans:
                continue
            t_lo = min(int(c.event_us[0]) for c in chans if len(c.event_us))
            t_hi = max(int(c.event_us[-1]) for c in chans if len(c.event_us)) + 1
            step = int(chunk_s * 1e6)
            pos = [0] * len(chans)
            w = log.write_event
            for a in range(t_lo, t_hi, step):
                b = min(a + step, t_hi)
                ts_parts, wts_parts, data, prio = [], [], [], []
                for j, c in enumerate(chans):
                    e = int(np.searchsorted(c.event_us, b, side="left"))
                    if e > pos[j]:
                        ts_parts.append(c.event_us[pos[j]:e])
                        wts_parts.append((c.event_us if c.log_us is None else c.log_us)[pos[j]:e])
                        data.extend(c.packer.to_bytes_list(c.records[pos[j]:e]))
                        prio.append(np.full(e - pos[j], CHANNEL_ORDER.index(c.name), np.int8))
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
                if progress:
                    progress(f"writing {out}: {100.0 * (b - t_lo) / (t_hi - t_lo):5.1f} %")
            for c in chans:
                counts[c.name] = len(c.event_us)
        finally:
            log.close()
    return counts
