"""Allan variance of white noise + first-order Gauss-Markov, its fit, and the
parametric bootstrap that gives the confidence intervals.

The error of a sensor at rest, sampled every tau0 seconds, is modelled as
    e_k = w_k + g_k,  w_k ~ N(0, sigma_w^2) white,
    g_k first-order Gauss-Markov: std s, time constant T, g_{k+1} = a g_k + ...,
    a = exp(-tau0 / T)
(exactly what the simulator draws and the filter assumes, docs/MODEL.md §5).
The Allan variance of a sequence averaged over m samples (tau = m tau0) is
then exactly (for the *sampled* process, not the continuous-time one)
    AVAR(m) = sigma_w^2 / m + s^2 (4 V(m) - V(2m)) / (2 m^2),
    V(k) = k + 2 a h(k) / b^2,   b = 1 - a,   h(k) = k b - 1 + a^k,
V(k) s^2 being the variance of a sum of k consecutive samples of g.  h is
evaluated as phi(k lam) - k phi(lam), phi(x) = e^-x - 1 + x, lam = tau0/T,
without cancellation (tested against the direct double sum).

The series may be block-averaged by `block` samples before the Allan
variance is taken (the gyro's 50 Hz rate): the Allan variance of the block
means at m' is the Allan variance of the original at m = block m', so the
model is evaluated at the original tau0 with m = block m'.

Depends on numpy, scipy and allantools only.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np


# ---------------------------------------------------------------------------
# the model
# ---------------------------------------------------------------------------
def _phi(x):
    """e^-x - 1 + x for x >= 0, accurate for small x."""
    x = np.asarray(x, dtype=float)
    small = x < 1e-2
    xs = np.where(small, x, 0.0)
    series = xs * xs * (0.5 - xs * (1 / 6 - xs * (1 / 24 - xs * (1 / 120 - xs / 720))))
    return np.where(small, series, np.expm1(-np.where(small, 1.0, x)) + np.where(small, 1.0, x))


def gm_sum_var(k, lam):
    """V(k): variance of the sum of k consecutive samples of a unit-variance
    sampled Gauss-Markov process with a = exp(-lam)."""
    k = np.asarray(k, dtype=float)
    a = math.exp(-lam)
    b = -math.expm1(-lam)
    h = _phi(k * lam) - k * _phi(lam)
    return k + 2.0 * a * h / (b * b)


def gm_avar(m, lam):
    """Allan variance at m samples of a unit-variance sampled Gauss-Markov
    process (a = exp(-lam))."""
    m = np.asarray(m, dtype=float)
    return (4.0 * gm_sum_var(m, lam) - gm_sum_var(2.0 * m, lam)) / (2.0 * m * m)


def model_avar(m, tau0, sigma_w, s=0.0, T=None):
    """Allan variance at m samples (tau = m tau0): white (per-sample sigma_w)
    plus Gauss-Markov (s, T).  Returns (total, white part, GM part)."""
    m = np.asarray(m, dtype=float)
    white = sigma_w * sigma_w / m
    gm = np.zeros_like(white) if (T is None or s == 0.0) else s * s * gm_avar(m, tau0 / T)
    return white + gm, white, gm


def direct_avar(m, tau0, sigma_w, s, T):
    """The same from the definition (double sum of the autocovariance); for tests."""
    a = math.exp(-tau0 / T)
    out = []
    for mm in np.atleast_1d(m).astype(int):
        j = np.arange(-(mm - 1), mm)
        wts = (mm - np.abs(j)).astype(float)
        var = (wts * a ** np.abs(j)).sum() / mm ** 2
        cov = (wts * a ** (mm + j)).sum() / mm ** 2
        out.append(sigma_w ** 2 / mm + s * s * (var - cov))
    return np.array(out)


# ---------------------------------------------------------------------------
# the estimate
# ---------------------------------------------------------------------------
def octave_m(n, block=1, min_pairs=8):
    """Averaging lengths m (original samples): block * 2^j while the block
    series of n // block samples holds at least min_pairs independent pairs."""
    nb = n // block
    out, mm = [], 1
    while mm * 2 * min_pairs <= nb:
        out.append(block * mm)
        mm *= 2
    return np.array(out, dtype=np.int64)


def block_mean(x, block):
    """Means of consecutive blocks along the last axis (a partial block dropped)."""
    if block == 1:
        return x
    n = x.shape[-1] // block
    return x[..., :n * block].reshape(x.shape[:-1] + (n, block)).mean(axis=-1)


def oavar_allantools(y, tau0, m, block=1):
    """Overlapping Allan variance of y (axes x samples) at m original samples,
    by allantools.oadev, averaged over the axes.  Returns (avar, n_terms)."""
    import allantools
    yb = block_mean(np.atleast_2d(y), block)
    rate = 1.0 / (tau0 * block)
    taus = (np.asarray(m) // block) / rate
    res, ns = [], None
    for row in yb:
        t_, ad, _, n_ = allantools.oadev(row, rate=rate, data_type="freq", taus=taus)
        if len(t_) != len(taus) or not np.allclose(t_, taus, rtol=1e-9):
            raise ValueError("allantools returned other averaging times than asked for")
        res.append(ad * ad)
        ns = n_
    return np.mean(res, axis=0), np.asarray(ns, dtype=float)


def oavar_fast(y, m, block=1):
    """The same estimator (overlapping, from the phase = cumulative sum), for
    the bootstrap replicates: numpy only, checked equal to allantools in the
    tests.  y: axes x samples; m in original samples."""
    yb = block_mean(np.atleast_2d(y), block)
    out = np.zeros(len(m))
    for row in yb:
        x = np.concatenate(([0.0], np.cumsum(row)))
        for i, mm in enumerate(int(v) for v in np.asarray(m) // block):
            sums = x[mm:] - x[:-mm]                 # window sums of mm samples
            d = sums[mm:] - sums[:-mm]              # x[k+2m] - 2 x[k+m] + x[k]
            out[i] += np.dot(d, d) / (2.0 * mm * mm * len(d))
    return out / len(yb)


def weights(m, n, block, frac_white, n_axes):
    """Relative weights of log AVAR(m): the equivalent degrees of freedom of
    the overlapping estimator (Greenhall, allantools.edf_greenhall) for the
    noise that dominates at that m: white FM (alpha 0) where the white part
    dominates, random-walk FM (alpha -2) where the Gauss-Markov part does
    (tau < T; beyond T it is white again).  Var(log AVAR) ~ 2/edf.  They make
    the fit efficient; the intervals come from the bootstrap."""
    nb = n // block
    w = []
    for mm, fw in zip(np.asarray(m) // block, frac_white):
        w.append(_edf(0 if fw >= 0.5 else -2, int(mm), int(nb)) * n_axes / 2.0)
    return np.array(w)


@functools.lru_cache(maxsize=4096)
def _edf(alpha, m, n):
    import allantools
    try:
        edf = float(allantools.edf_greenhall(alpha=alpha, d=2, m=m, N=n,
                                             overlapping=True, modified=False))
    except Exception:                                       # outside its tables
        edf = max(n / m - 1.0, 1.0)
    return max(edf, 1.0)


@dataclass
class Fit:
    sigma_w: float                 # white, per original sample
    s: float = 0.0                 # Gauss-Markov std (0: white only)
    T: float | None = None         # Gauss-Markov time constant (s)
    chi2: float = 0.0              # sum of weighted squared log residuals
    at_bound: bool = False         # T at the bound of the search (drift / too short)
    resid: np.ndarray = field(default_factory=lambda: np.zeros(0))


def fit(avar, m, tau0, n, block=1, n_axes=1, colored=True, T_max=None):
    """Weighted least squares of log AVAR: white (+ Gauss-Markov).

    For a fixed T the model is linear in (sigma_w^2, s^2): a grid over T with
    non-negative least squares gives the start, scipy's least_squares on
    (log sigma_w, log s, log T) the optimum; two passes so the weights follow
    the fitted mixture.  T is searched in [2 tau, T_max] (default: a third of
    the record)."""
    from scipy.optimize import least_squares, nnls
    m = np.asarray(m, dtype=float)
    L = n * tau0
    T_lo, T_hi = 2.0 * tau0 * block, (L / 3.0 if T_max is None else T_max)
    ly = np.log(avar)
    fw = np.ones(len(m))
    for _pass in range(2):
        w = weights(m, n, block, fw, n_axes)
        sw = np.sqrt(w)
        if not colored:
            # log-model log(sigma^2) - log m: the weighted mean
            ls2 = np.sum(w * (ly + np.log(m))) / np.sum(w)
            sig = math.exp(0.5 * ls2)
            r = sw * (ly - (ls2 - np.log(m)))
            f = Fit(sig, 0.0, None, float(r @ r), False, r / sw)
            fw = np.ones(len(m))
            continue
        best = None
        grid = np.geomspace(T_lo, T_hi, 40) if _pass == 0 else [math.exp(x[2])]
        for T in grid:
            A = np.stack([1.0 / m, gm_avar(m, tau0 / T)], axis=1) / avar[:, None]
            coef, _ = nnls(A * sw[:, None], sw)
            if coef[0] <= 0:
                coef[0] = 1e-12 * avar[0] * m[0]
            if coef[1] <= 0:
                coef[1] = 1e-12 * np.max(avar)
            mod = A @ coef
            r = sw * np.log(mod)
            c2 = float(r @ r)
            if best is None or c2 < best[0]:
                best = (c2, coef, T)
        _, coef, T0 = best
        x0 = np.array([0.5 * math.log(coef[0]), 0.5 * math.log(coef[1]), math.log(T0)])

        def res(x):
            tot, _, _ = model_avar(m, tau0, math.exp(x[0]), math.exp(x[1]), math.exp(x[2]))
            return sw * (np.log(tot) - ly)
        lb = [-np.inf, -np.inf, math.log(T_lo)]
        ub = [np.inf, np.inf, math.log(T_hi)]
        x0[2] = min(max(x0[2], lb[2] + 1e-9), ub[2] - 1e-9)
        sol = least_squares(res, x0, bounds=(lb, ub), x_scale="jac", xtol=1e-12, ftol=1e-12)
        x = sol.x
        tot, wh, _ = model_avar(m, tau0, math.exp(x[0]), math.exp(x[1]), math.exp(x[2]))
        fw = wh / tot
        r = res(x)
        at_bound = abs(x[2] - ub[2]) < 1e-3 or abs(x[2] - lb[2]) < 1e-3
        f = Fit(math.exp(x[0]), math.exp(x[1]), math.exp(x[2]), float(r @ r), at_bound, r / sw)
    return f


def trend_z(y, tau0, f: Fit):
    """The least-squares slope of each axis (units per second) and its
    distance from zero in standard errors under the fitted noise model:
    Var(slope) = S / sum(t^2) ~ 12 S tau0 / L^3 for a record of length L >> T,
    S = sigma_w^2 + s^2 (1 + a) / (1 - a) the sum of the noise's
    autocovariance over all lags.  A drift
    shows here long before the Allan variance at L/16 can tell it from a
    slow Gauss-Markov process."""
    y = np.atleast_2d(y)
    n = y.shape[1]
    t = (np.arange(n) - (n - 1) / 2.0) * tau0
    slope = (y - y.mean(axis=1, keepdims=True)) @ t / np.dot(t, t)
    S = f.sigma_w ** 2
    if f.T is not None and f.s > 0:
        a = math.exp(-tau0 / f.T)
        S += f.s ** 2 * (1.0 + a) / (-math.expm1(-tau0 / f.T))
    var = S / np.dot(t, t)          # sum_ij t_i t_j R(i-j) / (sum t^2)^2, t slow against R
    return slope, slope / math.sqrt(var)


# ---------------------------------------------------------------------------
# the parametric bootstrap
# ---------------------------------------------------------------------------
def simulate(rng, f: Fit, n, tau0, n_axes):
    """A record of the fitted model: n_axes x n samples at tau0."""
    y = rng.standard_normal((n_axes, n)) * f.sigma_w
    if f.T is not None and f.s > 0.0:
        from scipy.signal import lfilter
        a = math.exp(-tau0 / f.T)
        x = rng.standard_normal((n_axes, n))
        x[:, 1:] *= f.s * math.sqrt(-math.expm1(-2.0 * tau0 / f.T))
        x[:, 0] *= f.s
        y += lfilter([1.0], [1.0, -a], x, axis=-1)
    return y


@dataclass
class Bootstrap:
    reps: int
    sigma_w: np.ndarray
    s: np.ndarray
    T: np.ndarray
    chi2: np.ndarray
    avar: np.ndarray               # reps x len(m)


def bootstrap(f: Fit, m, tau0, n, block, n_axes, colored, reps, seed, T_max=None, progress=None):
    """Refit `reps` records simulated from the fit (same length, rate,
    averaging and axes): the distribution of the estimates and of the fit's
    chi2 under the fitted model."""
    rng = np.random.default_rng(seed)
    out = dict(sigma_w=[], s=[], T=[], chi2=[], avar=[])
    for i in range(reps):
        y = simulate(rng, f, n, tau0, n_axes)
        av = oavar_fast(y, m, block)
        g = fit(av, m, tau0, n, block, n_axes, colored, T_max)
        out["sigma_w"].append(g.sigma_w)
        out["s"].append(g.s)
        out["T"].append(g.T if g.T is not None else np.nan)
        out["chi2"].append(g.chi2)
        out["avar"].append(av)
        if progress:
            progress(i + 1, reps)
    return Bootstrap(reps, *(np.array(out[k]) for k in ("sigma_w", "s", "T", "chi2", "avar")))


def interval(est, reps, level=0.95):
    """The bootstrap interval in log space: the estimator's bias (mean of the
    replicates' log minus the log of the estimate they were simulated from)
    removed, and +-z times the replicates' standard deviation of the log
    (normal approximation, so a few dozen replicates give a usable 95 %
    interval, where percentiles would need thousands).  Returns (lo, hi, bias
    corrected estimate)."""
    from scipy.stats import norm
    r = np.asarray(reps, dtype=float)
    r = r[np.isfinite(r) & (r > 0)]
    lr = np.log(r)
    le = math.log(est)
    centre = 2.0 * le - lr.mean()
    z = norm.ppf(0.5 + level / 2.0)
    sd = lr.std(ddof=1)
    return math.exp(centre - z * sd), math.exp(centre + z * sd), math.exp(centre)
