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


def _maximise(f, theta0, lb, ub):
    from scipy.optimize import minimize
    res = minimize(f, theta0, method="L-BFGS-B", bounds=list(zip(lb, ub)),
                   options=dict(maxiter=500, ftol=1e-12, gtol=1e-8, eps=1e-5))
    return res.x, -res.fun


def hessian(f, theta, h=1e-3):
    """Central-difference Hessian of f at theta (f(theta) = -loglik)."""
    n = len(theta)
    H = np.zeros((n, n))
    f0 = f(theta)
    for i in range(n):
        ei = np.zeros(n); ei[i] = h
        H[i, i] = (f(theta + ei) - 2 * f0 + f(theta - ei)) / (h * h)
        for j in range(i):
            ej = np.zeros(n); ej[j] = h
            H[i, j] = H[j, i] = (f(theta + ei + ej) - f(theta + ei - ej)
                                 - f(theta - ei + ej) + f(theta - ei - ej)) / (4 * h * h)
    return H


def fit(loglik, start: dict, *, fixed=None, span=100.0, progress=None) -> MLResult:
    """Maximum-likelihood estimates of the keys of `start` (their start
    values), the keys of `fixed` held.  Searched in [start/span, start*span]."""
    names = list(start)
    f = _Counted(loglik, names, fixed)
    theta0 = np.log([start[k] for k in names])
    lb, ub = theta0 - math.log(span), theta0 + math.log(span)
    theta, ll = _maximise(f, theta0, lb, ub)
    if progress:
        progress(f"maximum {ll:.6g} after {f.n} evaluations")
    H = hessian(f, theta)
    # a parameter the likelihood does not see (curvature < FLAT per unit of
    # log) has no standard error (inf); the others' come from the rest of H
    se = np.full(len(names), np.inf)
    keep = np.flatnonzero(np.diag(H) > FLAT)
    if len(keep):
        try:
            cov = np.linalg.inv(H[np.ix_(keep, keep)])
            d = np.diag(cov)
            se[keep] = np.where(d > 0, np.sqrt(np.abs(d)), np.inf)
        except np.linalg.LinAlgError:
            pass
    return MLResult(names, {k: math.exp(t) for k, t in zip(names, theta)}, ll,
                    dict(zip(names, se)), f.n)


def profile(loglik, res: MLResult, *, fixed=None, span=100.0, points=9, progress=None):
    """Profile log-likelihood of each parameter over [est/span^(1/2),
    est*span^(1/2)] (log-spaced, `points` each side included), the others
    re-optimised; sets res.profiles and res.identifiable."""
    names = res.names
    half = math.log(math.sqrt(span))
    for i, name in enumerate(names):
        others = [k for k in names if k != name]
        grid = np.log(res.values[name]) + np.linspace(-half, half, points)
        prof = []
        for g in grid:
            fx = dict(fixed or {})
            fx[name] = math.exp(g)
            if others:
                f = _Counted(loglik, others, fx)
                th0 = np.log([res.values[k] for k in others])
                _, ll = _maximise(f, th0, th0 - math.log(span), th0 + math.log(span))
            else:
                ll = -_Counted(loglik, [], fx)(np.zeros(0))
            prof.append(ll)
        prof = np.array(prof)
        mid = points // 2
        left_ok = np.any(res.loglik - prof[:mid] > DROP_95)
        right_ok = np.any(res.loglik - prof[mid + 1:] > DROP_95)
        res.profiles[name] = (np.exp(grid), prof)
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
