"""Maximum likelihood over error-model parameters, for `aidnav-identify mission`.

The likelihood is passed in: loglik(values) -> float, values a dict
{key: value in the INI unit}, the sum over the missions used jointly.  The
mission mode plugs in the binding's batch innovation log-likelihood
(aidnav.Navigator, issue 15, another branch); the tests use the exact
likelihood of a white + Gauss-Markov series (exact_loglik_white_gm below).

  fit()       maximises over the logs of the parameters (all are positive
              scales and time constants) with scipy.optimize (L-BFGS-B,
              bounded to a factor `span` around the start), standard errors
              from the numerical Hessian of -loglik in log space;
  profile()   the profile log-likelihood of each parameter (the others
              re-optimised at each point); a parameter whose profile does not
              fall by chi2_1(0.95)/2 = 1.92 on both sides inside the search
              range is "not identifiable from these data" (the paper: fix
              errors slower than the DR drift), and gets no number.

Depends on numpy and scipy only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

DROP_95 = 0.5 * 3.841458820694124          # chi2_1(0.95) / 2
FLAT = 1e-6                                # loglik curvature per unit of log: flat below


@dataclass
class MLResult:
    names: list
    values: dict                   # maximum-likelihood estimates (INI units)
    loglik: float
    se_log: dict                   # standard error of log(value) from the Hessian
    evaluations: int
    identifiable: dict = field(default_factory=dict)
    profiles: dict = field(default_factory=dict)   # name -> (values, profile loglik)
    at_bound: list = field(default_factory=list)   # estimates on their search bound
    limits: dict = field(default_factory=dict)     # name -> the search's (lo, hi)

    def interval(self, name, z=1.959963984540054):
        v, s = self.values[name], self.se_log[name]
        return v * math.exp(-z * s), v * math.exp(z * s)


class _Counted:
    def __init__(self, loglik, names, fixed):
        self.loglik, self.names, self.fixed, self.n = loglik, names, dict(fixed or {}), 0

    def __call__(self, theta):
        self.n += 1
        vals = dict(self.fixed)
        vals.update({k: math.exp(t) for k, t in zip(self.names, theta)})
        ll = float(self.loglik(vals))
        if not math.isfinite(ll):
            return 1e300
        return -ll


def _bounds(names, centre, span, limits):
    """log-space bounds: [centre/span, centre*span] within limits[name] =
    (lo, hi) in INI units (the config's plausible range), when given."""
    c = np.log([centre[k] for k in names])
    lb, ub = c - math.log(span), c + math.log(span)
    for i, k in enumerate(names):
        lo, hi = (limits or {}).get(k, (0.0, math.inf))
        if lo > 0:
            lb[i] = max(lb[i], math.log(lo))
        if math.isfinite(hi):
            ub[i] = min(ub[i], math.log(hi))
    return lb, ub


def _curvature(f, theta, lb, ub, h=0.05):
    """Diagonal second differences of f at theta (2n + 1 evaluations),
    steps kept inside the bounds: the scales of the search."""
    f0 = f(theta)
    d = np.zeros(len(theta))
    for i in range(len(theta)):
        hi = min(h, 0.5 * (ub[i] - lb[i]))
        c = min(max(theta[i], lb[i] + hi), ub[i] - hi)
        e = np.zeros(len(theta)); e[i] = hi
        t = theta.copy(); t[i] = c
        ft = f0 if c == theta[i] else f(t)
        d[i] = (f(t + e) - 2 * ft + f(t - e)) / (hi * hi)
    return d


def _maximise(f, theta0, lb, ub, scale=None):
    """L-BFGS-B on -loglik over z = (theta - theta0) / scale: the logs of
    the parameters scaled to unit curvature at the start (the curvatures of
    a mission likelihood span 1e4), which takes the search from hundreds of
    evaluations to tens.  Stops when an iteration gains less than 1e-10
    relative (1e-5 of a loglik of 1e5: far below the 0.5 that one standard
    error is)."""
    from scipy.optimize import minimize
    n = len(theta0)
    if scale is None:
        d = _curvature(f, theta0, lb, ub)
        scale = 1.0 / np.sqrt(np.clip(d, 1.0, None))     # at most 1 (flat: unit log)
    zl, zu = (lb - theta0) / scale, (ub - theta0) / scale
    g = lambda z: f(theta0 + scale * z)
    res = minimize(g, np.zeros(n), method="L-BFGS-B", bounds=list(zip(zl, zu)),
                   options=dict(maxiter=500, ftol=1e-10, gtol=1e-6, eps=1e-4))
    return np.clip(theta0 + scale * res.x, lb, ub), -res.fun


def hessian(f, theta, h=1e-3, gradient=False):
    """Central-difference Hessian of f at theta (f(theta) = -loglik); with
    gradient=True also the central-difference gradient (from the same
    evaluations)."""
    n = len(theta)
    H = np.zeros((n, n))
    g = np.zeros(n)
    f0 = f(theta)
    fp, fm = np.zeros(n), np.zeros(n)
    for i in range(n):
        ei = np.zeros(n); ei[i] = h
        fp[i], fm[i] = f(theta + ei), f(theta - ei)
        H[i, i] = (fp[i] - 2 * f0 + fm[i]) / (h * h)
        g[i] = (fp[i] - fm[i]) / (2 * h)
        for j in range(i):
            ej = np.zeros(n); ej[j] = h
            H[i, j] = H[j, i] = (f(theta + ei + ej) - f(theta + ei - ej)
                                 - f(theta - ei + ej) + f(theta - ei - ej)) / (4 * h * h)
    return (H, g, f0) if gradient else H


def fit(loglik, start: dict, *, fixed=None, span=100.0, limits=None, progress=None,
        h=1e-3) -> MLResult:
    """Maximum-likelihood estimates of the keys of `start` (their start
    values), the keys of `fixed` held.  Searched in [start/span, start*span]
    (within limits[key] = (lo, hi), when given).  After the search one
    Newton step from the Hessian's own evaluations polishes the maximum
    (kept when it gains); the standard errors are those of that Hessian.  A
    parameter whose estimate lies within 2h of its search bound gets no
    standard error (at_bound: it is outside what the search allowed or not
    seen at all)."""
    names = list(start)
    f = _Counted(loglik, names, fixed)
    theta0 = np.log([start[k] for k in names])
    lb, ub = _bounds(names, start, span, limits)
    theta0 = np.clip(theta0, lb, ub)
    theta, ll = _maximise(f, theta0, lb, ub)
    if progress:
        progress(f"search: maximum {ll:.10g} after {f.n} evaluations")
    inner = np.flatnonzero((theta - lb > 2 * h) & (ub - theta > 2 * h))
    se = np.full(len(names), np.inf)
    if len(inner):
        def fi(sub, theta=theta):
            t = theta.copy(); t[inner] = sub
            return f(t)
        H, g, f0 = hessian(fi, theta[inner], h, gradient=True)
        try:
            w, _ = np.linalg.eigh(H)
            if np.all(w > 0):
                step = -np.linalg.solve(H, g)
                t = theta.copy(); t[inner] += step
                t = np.clip(t, lb, ub)
                ft = f(t)
                if ft < f0:
                    theta, ll = t, -ft
                    if progress:
                        progress(f"Newton step: maximum {ll:.10g}")
        except np.linalg.LinAlgError:
            pass
        # a parameter the likelihood does not see (curvature < FLAT per unit
        # of log) has no standard error (inf); the others' from the rest of H
        keep = np.flatnonzero(np.diag(H) > FLAT)
        if len(keep):
            try:
                cov = np.linalg.inv(H[np.ix_(keep, keep)])
                d = np.diag(cov)
                se[inner[keep]] = np.where(d > 0, np.sqrt(np.abs(d)), np.inf)
            except np.linalg.LinAlgError:
                pass
    if progress:
        progress(f"standard errors after {f.n} evaluations")
    r = MLResult(names, {k: math.exp(t) for k, t in zip(names, theta)}, ll,
                 dict(zip(names, se)), f.n)
    r.at_bound = [names[i] for i in range(len(names)) if i not in set(inner.tolist())]
    r.limits = {k: (math.exp(a), math.exp(b)) for k, a, b in zip(names, lb, ub)}
    return r


def profile_point(loglik, values, names, name, value, fixed=None, span=100.0, limits=None):
    """The profile log-likelihood at name = value: the other names
    re-optimised from `values` (a module-level function: a Dask worker runs
    it, the loglik it gets being picklable)."""
    others = [k for k in names if k != name]
    fx = dict(fixed or {})
    fx[name] = value
    if not others:
        return -_Counted(loglik, [], fx)(np.zeros(0))
    f = _Counted(loglik, others, fx)
    start = {k: values[k] for k in others}
    th0 = np.log([start[k] for k in others])
    lb, ub = _bounds(others, start, span, limits)
    _, ll = _maximise(f, np.clip(th0, lb, ub), lb, ub)
    return ll


def profile_grid(res: MLResult, span=100.0, points=9, limits=None):
    """[(name, value)] of every profile point (the estimate itself, the
    middle point, is not re-evaluated: its value is res.loglik)."""
    half = math.log(math.sqrt(span))
    out = []
    for name in res.names:
        grid = np.log(res.values[name]) + np.linspace(-half, half, points)
        lo, hi = (limits or {}).get(name, (0.0, math.inf))
        grid = np.clip(grid, math.log(lo) if lo > 0 else -np.inf,
                       math.log(hi) if math.isfinite(hi) else np.inf)
        out += [(name, float(math.exp(g))) for i, g in enumerate(grid) if i != points // 2]
    return out


def profile(loglik, res: MLResult, *, fixed=None, span=100.0, points=9, limits=None,
            progress=None, mapper=None, point_loglik=None):
    """Profile log-likelihood of each parameter over [est/span^(1/2),
    est*span^(1/2)] (log-spaced, `points` each side included, clipped to
    limits), the others re-optimised; sets res.profiles and res.identifiable.
    mapper(fn, args_list) -> results in order (default: in this process;
    aidnav-identify maps the points over Dask workers: the points are
    independent, so the result does not depend on who computed which); with
    a mapper, point_loglik (default loglik) is the likelihood shipped to it:
    a picklable one that gives the same numbers."""
    if points < 3 or points % 2 == 0:
        raise ValueError("profile points: an odd number >= 3")
    grid = profile_grid(res, span, points, limits)
    shipped = point_loglik if (mapper is not None and point_loglik is not None) else loglik
    args = [(shipped, res.values, res.names, name, v, fixed, span, limits) for name, v in grid]
    if mapper is None:
        lls = []
        for i, a in enumerate(args):
            lls.append(profile_point(*a))
            if progress:
                progress(f"profile point {i + 1}/{len(args)}: {a[3]} = {a[4]:.6g}: {lls[-1]:.10g}")
    else:
        lls = mapper(profile_point, args)
    mid = points // 2
    k = 0
    for name in res.names:
        vals = [v for nm, v in grid if nm == name]
        prof = list(lls[k:k + points - 1])
        k += points - 1
        vals.insert(mid, res.values[name])
        prof.insert(mid, res.loglik)
        vals, prof = np.array(vals), np.array(prof)
        # a point the search found higher than the maximum: the maximum was
        # not the maximum; the drop is measured from the best point seen
        top = max(res.loglik, float(prof.max()))
        left_ok = np.any(top - prof[:mid] > DROP_95)
        right_ok = np.any(top - prof[mid + 1:] > DROP_95)
        res.profiles[name] = (vals, prof)
        res.identifiable[name] = bool(left_ok and right_ok)
        if progress:
            progress(f"profile {name}: {'identifiable' if res.identifiable[name] else 'flat'}")
    return res


def exact_loglik_white_gm(y, tau0, sigma_w, s, T):
    """Exact Gaussian log-likelihood of a series y = white (sigma_w) +
    stationary sampled Gauss-Markov (s, T), by the scalar Kalman filter
    (innovations nu, variances S: -1/2 sum(log 2 pi S + nu^2 / S)).  The
    stand-in likelihood of the tests, and a second opinion on allan fits."""
    from scipy.signal import lfilter
    a = math.exp(-tau0 / T)
    q = s * s * (-math.expm1(-2.0 * tau0 / T))
    r = sigma_w * sigma_w
    y = np.asarray(y, dtype=float)
    x, P = 0.0, s * s
    ll = 0.0
    for k, v in enumerate(y):
        S = P + r
        nu = v - x
        ll -= 0.5 * (math.log(2.0 * math.pi * S) + nu * nu / S)
        K = P / S
        x = a * (x + K * nu)
        P_new = a * a * P * (1.0 - K) + q
        if abs(P_new - P) <= 1e-15 * P:
            # the Riccati recursion has converged: the rest is the
            # time-invariant filter x+ = a(1-K) x + a K y, vectorised
            P = P_new
            rest = y[k + 1:]
            if len(rest):
                S = P + r
                K = P / S
                xp, _ = lfilter([0.0, a * K], [1.0, -a * (1.0 - K)], rest, zi=[x])
                nu = rest - xp
                ll -= 0.5 * (len(rest) * math.log(2.0 * math.pi * S) + float(nu @ nu) / S)
            return ll
        P = P_new
    return ll
