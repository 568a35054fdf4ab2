"""aidnav-identify allan: a sensor's error model from a static record.

From an LCM log recorded at rest (vehicle on the seabed, transponder fixed,
docs/IDENTIFY.md), per sensor:
  1. the error series: value minus the reference (compass: heading +
     declination minus the known true heading; fix: the position in metres of
     docs/MODEL.md §8 from the surveyed transponder position; gyro: the heading
     rate of MODEL.md §3 at rest, whose truth is zero once the earth rate is
     removed; DVL: the body velocity, whose truth is zero); without a
     reference, the record's mean (the Allan variance does not depend on it:
     it only sets the reported bias);
  2. its overlapping Allan variance (allantools) at octave averaging times;
  3. the weighted least-squares fit of white noise + first-order
     Gauss-Markov (avar.py; the DVL: white only, the filter has no colored
     DVL state), its 95 % intervals from a parametric bootstrap, and the
     checks that the record is static (the fit's chi2 against the chi2 of
     records simulated from the fit; the time constant inside the record);
  4. the INI keys it implies (the sections and keys of aidnav-smooth
     --print-config, src/common/smooth_config.c), the figure and a JSON file.

May import: numpy, scipy, allantools, matplotlib (the figure), aidnav.cli,
aidnav.report.navlog (the log reader and decoder), the LCM types.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from aidnav.cli import CliError
from aidnav.identify import avar as A

OMEGA_E = 7.292115e-5                       # rad/s, WGS-84 (docs/MODEL.md §3)
DEG = math.pi / 180.0
SENSORS = ("compass", "gyro", "fix", "dvl")
MAX_MISSING = 0.001                         # share of samples that may be filled in
MAX_GAP_SAMPLES = 10                        # a longer gap is refused
GOF_FACTOR = 2.0                            # chi2 above this times the largest simulated one: not static
TREND_Z = 5.0                               # a trend this many standard errors from zero: not static
AXES = {"fix": ("north", "east"), "dvl": ("x", "y", "z")}
SPAN_IDENTIFIABLE = 10.0                    # a 95 % interval wider than this factor: not identifiable


@dataclass
class Series:
    """The error of one sensor, on a regular grid."""
    sensor: str
    channel: str
    y: np.ndarray                  # axes x samples, SI (rad, rad/s, m, m/s)
    tau0: float                    # sample interval (s)
    block: int                     # samples averaged before the Allan variance
    bias: np.ndarray               # mean error per axis (SI)
    reference: str                 # what the error is relative to
    filled: int = 0                # missing samples filled by interpolation
    dropped: int = 0               # duplicate utimes / samples left out
    extra: dict = field(default_factory=dict)


# ---------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------
NEEDS = {"compass": ("HEADING",), "gyro": ("ATTITUDE",), "fix": ("POSITION_FIX",), "dvl": ("DVL",)}
OPTIONAL = {"gyro": ("HEADING", "POSITION_FIX")}


def read(path, sensors):
    """The decoded channels the sensors need (damaged spans and refused
    messages are counted, said in the summary, and left out)."""
    import aidnav
    from aidnav.report import navlog as nl
    chans = set()
    for s in sensors:
        chans.update(NEEDS[s])
        chans.update(OPTIONAL.get(s, ()))
    types = {"HEADING": aidnav.heading_t, "ATTITUDE": aidnav.attitude_t,
             "POSITION_FIX": aidnav.position_fix_t, "DVL": aidnav.dvl_t}
    try:
        log = nl.read_logs([path], sorted(chans))
    except nl.LogError as e:
        raise CliError(str(e)) from None
    out = {c: nl.decode(log, c, types[c]) for c in chans}
    damage = [f"{b.path}: byte {b.offset}: {b.reason}" for b in log.bad] + list(log.refused)
    for s in sensors:
        for c in NEEDS[s]:
            if len(out[c]) == 0:
                raise CliError(f"{path}: no {c} messages: --sensor {s} needs the {c} channel "
                               f"(channels needed: {', '.join(NEEDS[s])})")
    return out, damage


def regular(path, channel, utime, values, valid=None):
    """Put samples on their regular grid: tau0 = the median interval; duplicate
    utimes dropped; missing samples (gaps, invalid samples) filled by linear
    interpolation if few and short, else refused.  values: samples x axes."""
    u = np.asarray(utime, dtype=np.int64)
    v = np.asarray(values, dtype=float)
    keep = np.ones(len(u), dtype=bool)
    keep[1:] = np.diff(u) > 0
    if valid is not None:
        keep &= np.asarray(valid, dtype=bool)
    dropped = int((~keep).sum())
    u, v = u[keep], v[keep]
    if len(u) < 64:
        raise CliError(f"{path}: {channel}: only {len(u)} usable samples; a static record of "
                       "hours is needed")
    d = np.diff(u)
    tau0_us = float(np.median(d))
    k = np.rint(d / tau0_us).astype(np.int64)
    idx = np.concatenate(([0], np.cumsum(k)))
    n = int(idx[-1]) + 1
    missing = n - len(u)
    if missing:
        worst = int(np.argmax(k))
        gap_s = (k[worst] - 1) * tau0_us * 1e-6
        at_s = (u[worst] - u[0] + tau0_us) * 1e-6          # the first missing sample
        if missing > MAX_MISSING * n or k[worst] - 1 > MAX_GAP_SAMPLES:
            raise CliError(f"{path}: {channel}: the record is not continuous: {missing} of {n} samples "
                           f"missing (longest gap {gap_s:.3g} s at {at_s:.1f} s); the Allan variance "
                           "needs a continuous record: cut it at the gaps")
    grid = np.arange(n)
    full = np.empty((n, v.shape[1]))
    for j in range(v.shape[1]):
        full[:, j] = np.interp(grid, idx, v[:, j])
    return full.T, tau0_us * 1e-6, missing, dropped, u[0]


def circ_mean(a):
    return math.atan2(float(np.mean(np.sin(a))), float(np.mean(np.cos(a))))


def wrap_pi(a):
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)


def series(path, sensor, data, *, reference=None, declination_deg=0.0, latitude_deg=None):
    """The error series of `sensor` (see the module docstring)."""
    if sensor == "compass":
        h = data["HEADING"]
        true = h["heading_rad"] + declination_deg * DEG
        if reference is not None:
            ref, what = reference[0] * DEG, f"the known true heading {reference[0]:g} deg"
        else:
            ref, what = circ_mean(true), "the record's mean heading"
        e = wrap_pi(true - ref)
        y, tau0, filled, dropped, _ = regular(path, "HEADING", h["utime"], e[:, None])
        return Series(sensor, "HEADING", y, tau0, 1, y.mean(axis=1), what, filled, dropped,
                      dict(reference_rad=ref, declination_deg=declination_deg))
    if sensor == "fix":
        from aidnav.report import navlog as nl
        f = data["POSITION_FIX"]
        if reference is not None:
            if len(reference) != 2:
                raise CliError("--reference for --sensor fix: LAT,LON of the surveyed transponder in degrees")
            lat0, lon0 = reference
            what = f"the surveyed position {lat0:.8f}, {lon0:.8f}"
        else:
            lat0, lon0 = float(np.mean(f["latitude_deg"])), float(np.mean(f["longitude_deg"]))
            what = "the record's mean position"
        north, east = nl.to_local(f["latitude_deg"], f["longitude_deg"], lat0, lon0)
        slant = np.where(f["slant_range_m"] > 0, f["slant_range_m"], f["depth_m"])
        rep = np.sqrt(0.5 * (f["sigma_north_m"] ** 2 + f["sigma_east_m"] ** 2))
        y, tau0, filled, dropped, _ = regular(path, "POSITION_FIX", f["utime"],
                                              np.stack([north, east], axis=1))
        return Series(sensor, "POSITION_FIX", y, tau0, 1, y.mean(axis=1), what, filled, dropped,
                      dict(slant_rms_m=float(np.sqrt(np.mean(slant ** 2))),
                           reported_sigma_rms_m=float(np.sqrt(np.mean(rep ** 2))) if np.all(rep > 0) else None))
    if sensor == "dvl":
        d = data["DVL"]
        lock = d["bottom_lock"] != 0
        if not lock.any():
            raise CliError(f"{path}: DVL: no sample with bottom lock")
        y, tau0, filled, dropped, _ = regular(path, "DVL", d["utime"], d["velocity_m_s"], valid=lock)
        return Series(sensor, "DVL", y, tau0, 1, y.mean(axis=1),
                      "zero (at rest); samples without bottom lock left out", filled, dropped,
                      dict(no_lock=int((~lock).sum())))
    if sensor == "gyro":
        a = data["ATTITUDE"]
        if latitude_deg is None:
            fx = data.get("POSITION_FIX")
            if fx is None or len(fx) == 0:
                raise CliError(f"{path}: --sensor gyro needs the latitude for the earth rate: "
                               "give --latitude DEG or a log with POSITION_FIX")
            latitude_deg = float(np.mean(fx["latitude_deg"]))
        if reference is not None:
            psi = reference[0] * DEG
            hwhat = f"heading {reference[0]:g} deg (given)"
        else:
            hh = data.get("HEADING")
            if hh is None or len(hh) == 0:
                raise CliError(f"{path}: --sensor gyro needs the heading for the earth rate: "
                               "give --reference DEG (true heading) or a log with HEADING")
            psi = circ_mean(hh["heading_rad"] + declination_deg * DEG)
            hwhat = f"heading {math.degrees(psi) % 360:.1f} deg (the compass' mean)"
        rate = heading_rate_at_rest(a["roll_rad"], a["pitch_rad"], a["rate_rad_s"], psi,
                                    latitude_deg * DEG)
        y, tau0, filled, dropped, _ = regular(path, "ATTITUDE", a["utime"], rate[:, None])
        block = max(1, int(round(0.1 / tau0)))
        return Series(sensor, "ATTITUDE", y, tau0, block, y.mean(axis=1),
                      f"zero (at rest) after the earth rate at latitude {latitude_deg:.4f} deg, {hwhat}",
                      filled, dropped, dict(latitude_deg=latitude_deg, heading_rad=psi))
    raise CliError(f"unknown sensor {sensor!r} (known: {', '.join(SENSORS)})", 2)


def heading_rate_at_rest(roll, pitch, rate_b, psi, lat):
    """docs/MODEL.md §3 with zero velocity: w_nb = w_ib - R_nb^T w_ie^n,
    psi_dot = (w_nb_y sin phi + w_nb_z cos phi) / cos theta."""
    wn, we, wd = OMEGA_E * math.cos(lat), 0.0, -OMEGA_E * math.sin(lat)
    cy, sy = math.cos(psi), math.sin(psi)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    x1 = cy * wn + sy * we
    y1 = -sy * wn + cy * we
    z1 = wd
    x2 = cp * x1 - sp * z1
    z2 = sp * x1 + cp * z1
    by = cr * y1 + sr * z2
    bz = -sr * y1 + cr * z2
    del x2
    wy = rate_b[:, 1] - by
    wz = rate_b[:, 2] - bz
    return (wy * sr + wz * cr) / cp


# ---------------------------------------------------------------------------
# parameters of each sensor: (name, SI -> display, unit, INI section, key)
# ---------------------------------------------------------------------------
def params_of(sensor):
    if sensor == "compass":
        return [("white sigma (per sample)", "sigma_w", 1 / DEG, "deg", "model", "compass_white_sigma_deg"),
                ("colored sigma", "s", 1 / DEG, "deg", "model", "compass_colored_sigma_deg"),
                ("colored tau", "T", 1.0, "s", "model", "compass_colored_tau_s")]
    if sensor == "gyro":
        # white per original sample sigma_w (rad/s): ARW N = sigma_w sqrt(tau0)
        return [("angle random walk", "arw", 60.0 / DEG, "deg/sqrt(h)", "model", "gyro_arw_deg_sqrt_h"),
                ("colored sigma", "s", 3600.0 / DEG, "deg/h", "model", "gyro_colored_sigma_deg_h"),
                ("colored tau", "T", 1.0, "s", "model", "gyro_colored_tau_s")]
    if sensor == "fix":
        return [("white sigma (rms, per axis)", "sigma_w", 1.0, "m", None, None),
                ("white a (k kept)", "a", 1.0, "m", "navigator", "fix_white_a_m"),
                ("colored sigma", "s", 1.0, "m", "model", "fix_colored_sigma_m"),
                ("colored tau", "T", 1.0, "s", "model", "fix_colored_tau_s")]
    return [("white sigma (per sample)", "sigma_w", 1.0, "m/s", "model", "dvl_white_sigma_m_s")]


INTERVAL_KEY = {"compass": "compass_interval_s", "dvl": "dvl_interval_s"}


def derived(sensor, ser: Series, sigma_w, s, T, fix_k):
    """The parameters in SI, by name, from a fit (also applied to each replicate)."""
    out = {"sigma_w": sigma_w, "s": s, "T": T}
    if sensor == "gyro":
        out["arw"] = sigma_w * math.sqrt(ser.tau0)
    if sensor == "fix":
        a2 = sigma_w * sigma_w - (fix_k * ser.extra["slant_rms_m"]) ** 2
        out["a"] = math.sqrt(a2) if a2 > 0 else float("nan")
    return out


# ---------------------------------------------------------------------------
# the analysis of one sensor
# ---------------------------------------------------------------------------
@dataclass
class Result:
    sensor: str
    series: Series
    m: np.ndarray
    avar: np.ndarray
    fit: A.Fit
    boot: A.Bootstrap
    params: list                    # dicts: name, key, section, unit, value, lo, hi (display units)
    not_identifiable: list
    ini: list                       # (section, key, value text, comment)
    chi2_max_sim: float


def analyse(path, ser: Series, *, reps=40, seed=1, fix_k=0.006, progress=None):
    colored = ser.sensor != "dvl"
    n = ser.y.shape[1]
    n_axes = ser.y.shape[0]
    m = A.octave_m(n, ser.block)
    need = 4 if colored else 2
    if len(m) < need:
        raise CliError(f"{path}: {ser.channel}: {n} samples ({n * ser.tau0:.0f} s) give only {len(m)} "
                       "averaging times; a static record of hours is needed")
    av, _ = A.oavar_allantools(ser.y - ser.y.mean(axis=1, keepdims=True), ser.tau0, m, ser.block)
    if not np.all(av > 0):
        raise CliError(f"{path}: {ser.channel}: the error is constant (Allan variance 0): "
                       "not a sensor record")
    L = n * ser.tau0
    f = A.fit(av, m, ser.tau0, n, ser.block, n_axes, colored)
    boot = A.bootstrap(f, m, ser.tau0, n, ser.block, n_axes, colored, reps, seed, progress=progress)
    chi2_max = float(np.max(boot.chi2))
    # static?  A drift: the trend of the record against its standard error
    # under the fitted noise (a slow Gauss-Markov process cannot hide it: its
    # integrated autocovariance enters the standard error).
    slope, z = A.trend_z(ser.y, ser.tau0, f)
    j = int(np.argmax(np.abs(z)))
    if abs(z[j]) > TREND_Z:
        sc, unit = DISPLAY[ser.sensor]
        axis = f" ({AXES[ser.sensor][j]})" if len(z) > 1 else ""
        raise CliError(f"{path}: {ser.channel}: not a static record: the {ser.sensor} error{axis} "
                       f"drifts by {slope[j] * 3600 * sc:.3g} {unit} per hour, {abs(z[j]):.3g} standard "
                       f"errors from zero under the fitted noise model (at most {TREND_Z:g} allowed)")
    # A change of regime (or any motion) shows as Allan variance at long
    # averaging times the model cannot follow, or as a time constant pushed
    # to the end of the search (a random walk looks like T -> infinity).
    if f.chi2 > GOF_FACTOR * chi2_max:
        i = int(np.argmax(np.abs(f.resid)))
        tau = m[i] * ser.tau0
        ratio = math.exp(-f.resid[i])
        model = "white noise + Gauss-Markov" if colored else "white noise (the filter's DVL model)"
        fac = max(ratio, 1.0 / ratio)
        raise CliError(f"{path}: {ser.channel}: not a static record: the Allan variance of the "
                       f"{ser.sensor} error at {tau:.4g} s is {fac:.3g} times "
                       f"{'above' if ratio > 1 else 'below'} the best fit of {model} "
                       f"(fit chi2 {f.chi2:.3g}; at most {chi2_max:.3g} in {reps} records "
                       "simulated from the fit): drift, motion or a change during the record")
    if colored and f.at_bound and f.T > 0.2 * L:
        raise CliError(f"{path}: {ser.channel}: not a static record, or too short: the colored "
                       f"{ser.sensor} error's time constant runs to the end of the search "
                       f"({f.T:.3g} s of a {L:.3g} s record): a drift or random walk; a record of "
                       "at least 100 time constants is needed")
    est = derived(ser.sensor, ser, f.sigma_w, f.s, f.T, fix_k)
    reps_d = [derived(ser.sensor, ser, sw, s_, T_, fix_k)
              for sw, s_, T_ in zip(boot.sigma_w, boot.s, boot.T)]
    params, bad, ini = [], [], []
    for name, attr, scale, unit, sec, key in params_of(ser.sensor):
        v = est[attr]
        r = np.array([d[attr] for d in reps_d])
        if not (np.isfinite(v) and v > 0):
            params.append(dict(name=name, attr=attr, section=sec, key=key, unit=unit,
                               value=None, lo=None, hi=None, identifiable=False))
            bad.append((name, key, "k * slant range alone exceeds the fitted white sigma"))
            continue
        lo, hi, _ = A.interval(v, r)
        ok = bool(np.isfinite(lo) and np.isfinite(hi) and hi / lo <= SPAN_IDENTIFIABLE)
        params.append(dict(name=name, attr=attr, section=sec, key=key, unit=unit,
                           value=v * scale, lo=lo * scale, hi=hi * scale, identifiable=ok))
        if not ok:
            bad.append((name, key, f"95 % interval spans a factor {hi / lo:.3g}"))
    # the colored sigma and tau go together: with one of them unknown, the
    # other alone is no model (at tau << T the data fix only s^2 / T)
    pair = [p for p in params if p["attr"] in ("s", "T")]
    if any(not p["identifiable"] for p in pair):
        for p in pair:
            if p["identifiable"]:
                p["identifiable"] = False
                bad.append((p["name"], p["key"], "its colored partner is not identifiable"))
    for p in params:
        if p["identifiable"] and p["key"]:
            ini.append((p["section"], p["key"], f"{p['value']:.6g}",
                        f"aidnav-identify allan: 95 % interval [{p['lo']:.4g}, {p['hi']:.4g}] {p['unit']}"))
    if ser.sensor in INTERVAL_KEY:
        ini.append(("model", INTERVAL_KEY[ser.sensor], f"{ser.tau0:.6g}",
                    "aidnav-identify allan: the record's median sample interval"))
    return Result(ser.sensor, ser, m, av, f, boot, params, bad, ini, chi2_max)


# ---------------------------------------------------------------------------
# output
# ---------------------------------------------------------------------------
DISPLAY = {"compass": (1 / DEG, "deg"), "gyro": (3600.0 / DEG, "deg/h"), "fix": (1.0, "m"),
           "dvl": (1.0, "m/s")}


def summary(path, r: Result) -> str:
    s = r.series
    n = s.y.shape[1]
    sc, unit = DISPLAY[r.sensor]
    lines = [f"{r.sensor} ({s.channel}): {n} samples every {s.tau0:.4g} s ({n * s.tau0 / 3600:.2f} h)"
             + (f", averaged by {s.block}" if s.block > 1 else "")
             + f"; error relative to {s.reference}"]
    lines.append("  mean error (bias) " + ", ".join(f"{b * sc:.4g}" for b in s.bias) + f" {unit}"
                 + ("  (per axis)" if len(s.bias) > 1 else ""))
    if s.filled or s.dropped:
        lines.append(f"  {s.filled} missing samples filled by interpolation, {s.dropped} left out "
                     "(duplicate times, no bottom lock)")
    if r.sensor == "fix" and s.extra.get("reported_sigma_rms_m"):
        lines.append(f"  rms slant range {s.extra['slant_rms_m']:.1f} m; the HiPAP's reported sigma "
                     f"(rms) {s.extra['reported_sigma_rms_m']:.4g} m, which the filter uses when > 0")
    lines.append(f"  {'parameter':30s} {'estimate':>12s}  {'95 % interval':26s} INI key")
    for p in r.params:
        key = f"[{p['section']}] {p['key']}" if p["key"] else "-"
        if p["value"] is None:
            lines.append(f"  {p['name']:30s} {'-':>12s}  {'-':26s} {key}")
            continue
        iv = f"[{p['lo']:.4g}, {p['hi']:.4g}]"
        flag = "" if p.get("identifiable", True) else "  not identifiable from this record"
        lines.append(f"  {p['name']:30s} {p['value']:12.4g}  {iv:26s} {key} ({p['unit']}){flag}")
    q = np.quantile(r.boot.chi2, 0.5)
    lines.append(f"  fit chi2 {r.fit.chi2:.3g} over {len(r.m)} averaging times (in {r.boot.reps} "
                 f"records simulated from the fit: median {q:.3g}, max {r.chi2_max_sim:.3g})")
    for name, key, why in r.not_identifiable:
        lines.append(f"  not identifiable: {name}" + (f" ({key})" if key else "") + f": {why}; "
                     "the INI keeps the configured value")
    return "\n".join(lines)


def to_json(path, r: Result) -> dict:
    s = r.series
    return dict(log=str(path), sensor=r.sensor, channel=s.channel, samples=int(s.y.shape[1]),
                tau0_s=s.tau0, block=s.block, reference=s.reference, bias=s.bias.tolist(),
                filled=s.filled, dropped=s.dropped, extra={k: v for k, v in s.extra.items()},
                tau_s=(r.m * s.tau0).tolist(), avar=r.avar.tolist(),
                fit=dict(sigma_w=r.fit.sigma_w, s=r.fit.s, T=r.fit.T, chi2=r.fit.chi2),
                bootstrap=dict(reps=r.boot.reps, chi2_median=float(np.median(r.boot.chi2)),
                               chi2_max=r.chi2_max_sim),
                params=r.params, not_identifiable=[list(x) for x in r.not_identifiable],
                ini=[dict(section=a, key=b, value=c) for a, b, c, _ in r.ini])


def figure(path, r: Result, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    s = r.series
    sc, unit = DISPLAY[r.sensor]
    tau = r.m * s.tau0
    tt = np.geomspace(tau[0], tau[-1], 200)
    mm = tt / s.tau0
    tot, wh, gm = A.model_avar(mm, s.tau0, r.fit.sigma_w, r.fit.s, r.fit.T)
    lo, hi = np.quantile(r.boot.avar, [0.025, 0.975], axis=0)
    mod_at, _, _ = A.model_avar(r.m, s.tau0, r.fit.sigma_w, r.fit.s, r.fit.T)
    boot_mean = r.boot.avar.mean(axis=0)
    fig, ax = plt.subplots(figsize=(7.5, 5.2))
    ax.fill_between(tau, np.sqrt(lo / boot_mean * mod_at) * sc, np.sqrt(hi / boot_mean * mod_at) * sc,
                    color="0.85", label="95 % of records simulated from the fit")
    ax.loglog(tau, np.sqrt(r.avar) * sc, "o", color="k", ms=4, label=f"data ({s.channel})")
    ax.loglog(tt, np.sqrt(tot) * sc, "-", color="C0", lw=2, label="fit: white + Gauss-Markov"
              if r.fit.T is not None else "fit: white")
    ax.loglog(tt, np.sqrt(wh) * sc, "--", color="C1", label="white component")
    if r.fit.T is not None:
        ax.loglog(tt, np.sqrt(gm) * sc, ":", color="C2", lw=2,
                  label=f"Gauss-Markov component (T = {r.fit.T:.4g} s)")
        ax.axvline(r.fit.T, color="C2", lw=0.6, alpha=0.6)
    ax.set_xlabel("averaging time tau (s)")
    ax.set_ylabel(f"Allan deviation ({unit})")
    ax.set_title(f"{r.sensor} error, static record {path}", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
