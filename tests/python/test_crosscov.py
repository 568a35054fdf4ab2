"""Tests of the smoothed cross-covariance (issue 12): the core's hook into the
RTS pass (lkf_smooth_hook, aidnav_smooth_hook) and aidnav-smooth --picks /
--cross-cov (src/smooth/smooth_crosscov.c).

- the ORACLE: small random linear-Gaussian systems (n = 3..7, 30-60 steps)
  through lkf (tests/c/xcov_oracle.c: forward filter, lkf_smooth_hook, the
  carry M <- G_k M from P_s(b) back to every a < b) against numpy: the joint
  smoothed covariance of all states is the inverse of the batch information
  matrix, its (a, b) blocks are Cov(err_a, err_b);
- aidnav-smooth on a short simulated survey: the file contract, the pair
  count, the a = b invariant against NAV_SMOOTHED's sigmas, bad pick lines,
  a pick outside the span, NAV output byte-identical with and without
  --cross-cov, retirement of decayed carries.
Every log is made here by the real tools (build/bin or $AIDNAV_BIN).
"""
import csv
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = pathlib.Path(os.environ.get("AIDNAV_BIN", ROOT / "build" / "bin"))
ORACLE = pathlib.Path(os.environ.get("AIDNAV_XCOV_ORACLE", ROOT / "build" / "tests" / "xcov-oracle"))
sys.path[:0] = [str(ROOT / "python"), str(ROOT / "build" / "lcmgen" / "python")]

HEADER = ("utime_a,utime_b,epoch_utime_a,epoch_utime_b,c_nn,c_ne,c_npsi,c_en,c_ee,c_epsi,"
          "c_psin,c_psie,c_psipsi")


def run(tool, *args, check=True, timeout=600):
    p = subprocess.run([str(BIN / tool), *map(str, args)], capture_output=True, text=True, timeout=timeout)
    if check and p.returncode not in (0, 3):
        raise AssertionError(f"{tool} {args} exited {p.returncode}: {p.stderr[-3000:]}")
    return p


# --------------------------------------------------------------------------
# the oracle: lkf's carried G ... G P_s against the batch information matrix
# --------------------------------------------------------------------------
def _spd(rng, n, scale):
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T / n + 0.2 * np.eye(n))


def _system(rng, n, N, m):
    x0 = rng.normal(size=n)
    P0 = _spd(rng, n, 4.0)
    F = [None] + [np.eye(n) + 0.15 * rng.normal(size=(n, n)) / math.sqrt(n) for _ in range(1, N)]
    Q = [None] + [_spd(rng, n, 0.05) for _ in range(1, N)]
    # observe only part of the state at most steps (so that lags correlate)
    H = [rng.normal(size=(m, n)) * (rng.random((m, n)) < 0.5) for _ in range(N)]
    r = [rng.uniform(0.1, 2.0, m) for _ in range(N)]
    z = [rng.normal(size=m) * 3 for _ in range(N)]
    return x0, P0, F, Q, H, r, z


def _oracle_input(n, N, m, mapped, bsel, sysm):
    x0, P0, F, Q, H, r, z = sysm
    out = [f"{n} {N} {m} {mapped} {len(bsel)}", " ".join(map(str, bsel)),
           " ".join(repr(float(v)) for v in x0), " ".join(repr(float(v)) for v in P0.ravel())]
    for k in range(1, N):
        out.append(" ".join(repr(float(v)) for v in F[k].ravel()))
        out.append(" ".join(repr(float(v)) for v in Q[k].ravel()))
    for k in range(N):
        out.append(" ".join(repr(float(v)) for v in H[k].ravel()))
        out.append(" ".join(repr(float(v)) for v in r[k]))
        out.append(" ".join(repr(float(v)) for v in z[k]))
    return "\n".join(out) + "\n"


def _batch(n, N, sysm):
    """Joint posterior mean and covariance of x_0..x_{N-1} (dense)."""
    x0, P0, F, Q, H, r, z = sysm
    L = np.zeros((n * N, n * N))
    eta = np.zeros(n * N)
    P0i = np.linalg.inv(P0)
    L[:n, :n] += P0i
    eta[:n] += P0i @ x0
    for k in range(1, N):
        Qi = np.linalg.inv(Q[k])
        A = np.zeros((n, n * N))
        A[:, (k - 1) * n:k * n] = -F[k]
        A[:, k * n:(k + 1) * n] = np.eye(n)
        L += A.T @ Qi @ A
    for k in range(N):
        Ri = np.diag(1.0 / r[k])
        sl = slice(k * n, (k + 1) * n)
        L[sl, sl] += H[k].T @ Ri @ H[k]
        eta[sl] += H[k].T @ Ri @ z[k]
    C = np.linalg.inv(L)
    return C @ eta, C


def _parse_oracle(text, n):
    xs, ps, cc, ident, calls = {}, {}, {}, None, None
    for line in text.splitlines():
        f = line.split()
        if f[0] == "identical":
            ident = int(f[1])
        elif f[0] == "calls":
            calls = (int(f[1]), int(f[3]))
        elif f[0] == "xs":
            xs[int(f[1])] = np.array(list(map(float, f[2:])))
        elif f[0] == "ps":
            ps[int(f[1])] = np.array(list(map(float, f[2:]))).reshape(n, n)
        elif f[0] == "cc":
            cc[(int(f[1]), int(f[2]))] = np.array(list(map(float, f[3:]))).reshape(n, n)
    return xs, ps, cc, ident, calls


ORACLE_CASES = [(3, 30, 1, 1, 11), (5, 45, 2, 0, 12), (7, 60, 2, 1, 13), (7, 40, 3, 0, 14), (4, 50, 1, 1, 15)]


@pytest.mark.parametrize("n,N,m,mapped,seed", ORACLE_CASES)
def test_oracle_carried_gain_products_are_the_joint_smoothed_covariance(n, N, m, mapped, seed):
    rng = np.random.default_rng(seed)
    sysm = _system(rng, n, N, m)
    bsel = sorted({N - 1, N // 2, N // 3, 5})
    p = subprocess.run([str(ORACLE)], input=_oracle_input(n, N, m, mapped, bsel, sysm),
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    xs, ps, cc, ident, calls = _parse_oracle(p.stdout, n)
    assert ident == 1, "smoothed records differ with the hook"
    assert calls == (N, 1), "hook not called once per record in step order N-1..0"
    mean, C = _batch(n, N, sysm)
    worst = 0.0
    lags = set()
    for (a, b), M in cc.items():
        blk = C[a * n:(a + 1) * n, b * n:(b + 1) * n]
        # relative to the scale of the block: sqrt(P_a,ii P_b,jj)
        scale = np.sqrt(np.outer(np.diag(C)[a * n:(a + 1) * n], np.diag(C)[b * n:(b + 1) * n]))
        err = np.abs(M - blk) / scale
        worst = max(worst, err.max())
        lags.add(b - a)
        if a == b:
            assert np.array_equal(M, ps[b]), "the pair with itself is not P_s itself"
    # the smoothed states and covariances too (the hook's P_s is the record's)
    for k in range(N):
        sl = slice(k * n, (k + 1) * n)
        assert np.allclose(xs[k], mean[sl], rtol=1e-9, atol=1e-9 * np.abs(mean).max())
        assert np.abs(ps[k] - C[sl, sl]).max() <= 1e-9 * np.abs(np.diag(C[sl, sl])).max()
    assert len(lags) >= 10 and max(lags) >= N - 6
    print(f"oracle n={n} N={N}: max error {worst:.3g} of sqrt(P_a P_b) over {len(cc)} blocks, lags up to {max(lags)}")
    assert worst < 1e-9
    # the correlation did not vanish over the lags compared (the test could not fail otherwise)
    far = max((b - a, a, b) for (a, b) in cc)
    a, b = far[1], far[2]
    blk = C[a * n:(a + 1) * n, b * n:(b + 1) * n]
    assert np.abs(blk).max() > 1e-6 * math.sqrt(np.abs(np.diag(C)).max() ** 2)
