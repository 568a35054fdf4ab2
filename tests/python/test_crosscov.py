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


# --------------------------------------------------------------------------
# aidnav-smooth --picks --cross-cov on a short simulated survey
# --------------------------------------------------------------------------
def _read_xcov(path):
    lines = pathlib.Path(path).read_text().splitlines()
    comments = [ln for ln in lines if ln.startswith("#")]
    body = [ln for ln in lines if not ln.startswith("#")]
    rows = {}
    for ln in body[1:]:
        f = ln.split(",")
        assert len(f) == 13, ln
        key = (int(f[0]), int(f[1]))
        assert key not in rows, f"pair {key} twice"
        for s in f[4:]:
            assert "%.17g" % float(s) == s, f"{s!r} is not %.17g"
        rows[key] = ((int(f[2]), int(f[3])), np.array([float(v) for v in f[4:]]).reshape(3, 3))
    return lines, comments, body[0] if body else None, rows


def _picks(path):
    with open(path) as f:
        return [int(r["utime"]) for r in csv.DictReader(ln for ln in f if not ln.startswith("#"))]


def _smoothed(navlog):
    import lcm
    import aidnav
    out = {}
    for e in lcm.EventLog(str(navlog)):
        if e.channel == "NAV_SMOOTHED":
            m = aidnav.nav_t.decode(e.data)
            out[m.utime] = (m.sigma_north_m, m.sigma_east_m, m.sigma_heading_rad)
    return out


def _expected_pairs(utimes, sep_us):
    u = sorted(utimes)
    return {(u[i], u[j]) for i in range(len(u)) for j in range(i + 1, len(u)) if u[j] - u[i] >= sep_us}


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    d = tmp_path_factory.mktemp("xcov")
    run("aidnav-sim", "--scenario", "survey", "--duration", "5400", "--seed", "3", "--objects", "12",
        "--quiet", "-o", d / "m.lcmlog", "--picks", d / "picks.csv")
    run("aidnav-smooth", d / "m.lcmlog", "-o", d / "nav0.lcmlog", "--csv", d / "nav0.csv", "--quiet")
    p = run("aidnav-smooth", d / "m.lcmlog", "-o", d / "nav1.lcmlog", "--csv", d / "nav1.csv",
            "--picks", d / "picks.csv", "--cross-cov", d / "xc.csv")
    return d, p


def test_nav_output_is_byte_identical_with_and_without_cross_cov(survey):
    d, p = survey
    assert p.returncode == 0, p.stderr
    assert (d / "nav0.lcmlog").read_bytes() == (d / "nav1.lcmlog").read_bytes()
    assert (d / "nav0.csv").read_bytes() == (d / "nav1.csv").read_bytes()
    assert not list(d.glob("*.partial"))


def test_file_contract_and_pairs_are_those_at_least_the_separation_apart(survey):
    d, p = survey
    lines, comments, header, rows = _read_xcov(d / "xc.csv")
    assert lines[0].startswith("# aidnav-smooth cross-covariance of smoothed errors (")
    assert header == HEADER and lines[1] == HEADER
    utimes = _picks(d / "picks.csv")
    want = _expected_pairs(utimes, 1800_000_000)
    assert len(want) > 20
    assert set(rows) == want
    assert f"{len(want)} pairs written" in lines[0] and "min separation 1800 s" in lines[0]
    assert f"{len(want)} pairs at least 1800 s apart" in p.stderr
    sm = _smoothed(d / "nav1.lcmlog")
    ep = np.array(sorted(sm))
    corr = []
    for (ua, ub), ((ea, eb), C) in rows.items():
        assert ua < ub
        for u, e in ((ua, ea), (ub, eb)):       # the nearest smoothed epoch
            assert e in sm
            assert abs(u - e) == np.abs(ep - u).min()
        sa, sb = np.array(sm[ea]), np.array(sm[eb])
        R = C / np.outer(sa, sb)                 # Cauchy-Schwarz: correlations
        assert np.abs(R).max() <= 1.0 + 1e-9
        corr.append(R[0, 0])
        corr.append(R[1, 1])
    # the smoothed errors 30-90 min apart are positively correlated (issue 12)
    assert np.mean(corr) > 0.1


def test_pair_with_itself_is_the_smoothed_covariance(survey, tmp_path):
    d, _ = survey
    p = run("aidnav-smooth", d / "m.lcmlog", "-o", tmp_path / "nav.lcmlog", "--picks", d / "picks.csv",
            "--cross-cov", tmp_path / "xc0.csv", "--cross-cov-min-separation", "0", "--quiet")
    assert p.returncode == 0, p.stderr
    _, _, _, rows = _read_xcov(tmp_path / "xc0.csv")
    utimes = sorted(_picks(d / "picks.csv"))
    n = len(utimes)
    assert len(set(utimes)) == n
    assert len(rows) == n * (n + 1) // 2        # every pair, each pick with itself included
    sm = _smoothed(tmp_path / "nav.lcmlog")
    for u in utimes:
        (ea, eb), C = rows[(u, u)]
        assert ea == eb
        sn, se, spsi = sm[ea]
        assert np.array_equal(C, C.T)            # P_s is exactly symmetric
        assert C[0, 0] == pytest.approx(sn ** 2, rel=1e-12)
        assert C[1, 1] == pytest.approx(se ** 2, rel=1e-12)
        assert C[2, 2] == pytest.approx(spsi ** 2, rel=1e-12)
    # the pairs far enough apart are those of the default run
    _, _, _, ref = _read_xcov(d / "xc.csv")
    for k, (e, C) in ref.items():
        assert rows[k][0] == e
        assert np.allclose(rows[k][1], C, rtol=1e-9, atol=1e-12 * np.abs(C).max())


def test_bad_pick_lines_and_a_pick_outside_the_span_are_reported_and_counted(survey, tmp_path):
    d, _ = survey
    text = (d / "picks.csv").read_text().splitlines()
    t0 = min(_picks(d / "picks.csv"))
    bad = text[:3] + ["obj-x,1780301000000000,left,30.0,20.0,0.0", "obj-y,notatime,port,30,20,0"] + text[3:] \
        + [f"obj-z,{t0 - 86_400_000_000},port,30.0,20.0,0.0"]
    (tmp_path / "picks_bad.csv").write_text("\n".join(bad) + "\n")
    p = run("aidnav-smooth", d / "m.lcmlog", "-o", tmp_path / "nav.lcmlog", "--picks", tmp_path / "picks_bad.csv",
            "--cross-cov", tmp_path / "xc.csv", "--quiet")
    assert p.returncode == 3, p.stderr
    assert f"{tmp_path / 'picks_bad.csv'}:4: side 'left': want port or starboard" in p.stderr
    assert f"{tmp_path / 'picks_bad.csv'}:5: utime is not an integer (us)" in p.stderr
    assert "2 bad lines of the picks" in p.stderr and "1 pick outside the smoothed span" in p.stderr
    lines, _, _, rows = _read_xcov(tmp_path / "xc.csv")
    assert "2 bad lines, 1 outside the smoothed span" in lines[0]
    assert set(rows) == _expected_pairs(_picks(d / "picks.csv"), 1800_000_000)
    # nothing usable: a clear error before the smoothing
    (tmp_path / "none.csv").write_text(text[0] + "\nobj,1,left,1,1,0\n")
    p = run("aidnav-smooth", d / "m.lcmlog", "-o", tmp_path / "nav2.lcmlog", "--picks", tmp_path / "none.csv",
            "--cross-cov", tmp_path / "xc2.csv", check=False)
    assert p.returncode == 1 and "none.csv: no pick (1 bad line)" in p.stderr
    assert not (tmp_path / "nav2.lcmlog").exists() and not (tmp_path / "xc2.csv").exists()


def test_usage_errors(survey, tmp_path):
    d, _ = survey
    for args in (["--picks", d / "picks.csv"], ["--cross-cov", tmp_path / "x.csv"],
                 ["--picks", d / "picks.csv", "--cross-cov", d / "m.lcmlog"],
                 ["--picks", d / "picks.csv", "--cross-cov", tmp_path / "x.csv", "--cross-cov-retire", "1"],
                 ["--picks", d / "picks.csv", "--cross-cov", tmp_path / "x.csv", "--cross-cov-min-separation", "-1"]):
        p = run("aidnav-smooth", d / "m.lcmlog", "-o", tmp_path / "nav.lcmlog", *args, check=False)
        assert p.returncode == 2, (args, p.stderr)
    assert "--cross-cov" in run("aidnav-smooth", "--help").stdout


def test_retired_carries_leave_out_only_their_later_pairs_and_count_them(survey, tmp_path):
    d, _ = survey
    p = run("aidnav-smooth", d / "m.lcmlog", "-o", tmp_path / "nav.lcmlog", "--picks", d / "picks.csv",
            "--cross-cov", tmp_path / "xr.csv", "--cross-cov-retire", "0.3", "--quiet")
    assert p.returncode == 0, p.stderr
    lines, _, _, rows = _read_xcov(tmp_path / "xr.csv")
    _, _, _, ref = _read_xcov(d / "xc.csv")
    import re
    m = re.search(r"(\d+) carries retired with (\d+) later pairs left out", lines[0])
    retired, left = int(m.group(1)), int(m.group(2))
    assert retired > 0 and left > 0             # the threshold did retire some (else no test)
    assert len(rows) + left == len(ref)
    assert set(rows) <= set(ref)
    for k, (e, C) in rows.items():
        assert e == ref[k][0]
        assert np.allclose(C, ref[k][1], rtol=1e-9, atol=1e-12 * np.abs(ref[k][1]).max())
    # what was left out was small: correlations of the dropped pairs (from the exact run)
    sm = _smoothed(d / "nav1.lcmlog")
    for k in set(ref) - set(rows):
        (ea, eb), C = ref[k]
        assert np.abs(C / np.outer(sm[ea], sm[eb])).max() < 0.9


def test_pairs_across_a_segment_reset_are_not_written(tmp_path):
    # a logging gap longer than max_gap (1 h): two segments, the filter starts anew
    run("aidnav-sim", "--scenario", "survey", "--duration", "9000", "--seed", "5", "--objects", "10",
        "--log-gap", "2400,3700", "--quiet", "-o", tmp_path / "m.lcmlog", "--picks", tmp_path / "picks.csv")
    p = run("aidnav-smooth", tmp_path / "m.lcmlog", "-o", tmp_path / "nav.lcmlog", "--picks", tmp_path / "picks.csv",
            "--cross-cov", tmp_path / "xc.csv", "--cross-cov-min-separation", "600", "--quiet")
    lines, _, _, rows = _read_xcov(tmp_path / "xc.csv")
    assert "2 segments" in lines[0], lines[0]
    sm = _smoothed(tmp_path / "nav.lcmlog")
    ep = np.array(sorted(sm))
    gap = np.argmax(np.diff(ep))
    t_end0, t_start1 = ep[gap], ep[gap + 1]
    assert t_start1 - t_end0 > 3600e6
    utimes = _picks(tmp_path / "picks.csv")
    inside = [u for u in utimes if ep[0] <= u <= t_end0 or t_start1 <= u <= ep[-1]]
    outside = len(utimes) - len(inside)
    assert f"{outside} outside the smoothed span" in lines[0]
    assert p.returncode == (3 if outside else 0), p.stderr
    seg0 = [u for u in inside if u <= t_end0]
    seg1 = [u for u in inside if u >= t_start1]
    assert len(seg0) >= 2 and len(seg1) >= 2
    want = _expected_pairs(seg0, 600_000_000) | _expected_pairs(seg1, 600_000_000)
    assert set(rows) == want
    assert any(a <= t_end0 for a, _ in rows) and any(a >= t_start1 for a, _ in rows)


def test_records_of_navd_give_the_cross_covariance_of_the_logs(tmp_path):
    """--records DIR (the backward pass over aidnav-navd's records, a resumed
    navigator whose last time the core finds from the records) gives the rows
    of the logs' run, across a data gap (an inflation record between pairs)."""
    import navd_util as u
    veh, ves = tmp_path / "m.lcmlog", tmp_path / "v.lcmlog"
    run("aidnav-sim", "--scenario", "paper", "--seed", "3", "--duration", "240", "-o", veh,
        "--vessel-log", ves, "--quiet", "--log-gap", "100,60")
    merged = tmp_path / "in.lcmlog"
    u.merge_by_receive_time([str(veh), str(ves)], merged)
    r = subprocess.run([str(BIN / "aidnav-navd"), "--lcm-url", "memq://", "--replay", merged, "--speed", "40",
                        "--record", tmp_path / "rec.lcmlog", "--summary", tmp_path / "navd.json",
                        "--records", tmp_path / "records"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    t0 = min(m.utime for _, m in u.nav_messages(u.read_events(tmp_path / "rec.lcmlog"), "NAV_FILTERED"))
    # picks every 20 s from 30 s on (some in the crossed gap: nearest epoch on
    # either side of it), one far after the end (outside the span)
    ut = [t0 + int(s * 1e6) + 50_000 for s in range(30, 231, 20)] + [t0 + 4000_000_000]
    rows = ["object_id,utime,side,slant_range_m,altitude_m,along_m"] + \
        [f"p{i},{t},port,40.0,20.0,0.0" for i, t in enumerate(ut)]
    (tmp_path / "picks.csv").write_text("\n".join(rows) + "\n")
    a = run("aidnav-smooth", veh, ves, "-o", tmp_path / "s.lcmlog", "--picks", tmp_path / "picks.csv",
            "--cross-cov", tmp_path / "xs.csv", "--cross-cov-min-separation", "30", "--quiet",
            "--summary-json", tmp_path / "s.json")
    b = run("aidnav-smooth", "--records", tmp_path / "records", "-o", tmp_path / "r.lcmlog",
            "--picks", tmp_path / "picks.csv", "--cross-cov", tmp_path / "xr.csv",
            "--cross-cov-min-separation", "30", "--quiet", "--summary-json", tmp_path / "r.json")
    assert a.returncode == 3 and b.returncode == 3, a.stderr + b.stderr   # the pick after the end, the gap
    assert "1 pick outside the smoothed span" in b.stderr
    la, _, _, ra = _read_xcov(tmp_path / "xs.csv")
    lb, _, _, rb = _read_xcov(tmp_path / "xr.csv")
    assert "1 outside the smoothed span" in la[0] and "1 outside the smoothed span" in lb[0]
    assert set(ra) == set(rb) == _expected_pairs(ut[:-1], 30_000_000)
    for k in ra:
        assert ra[k][0] == rb[k][0]
        assert np.array_equal(ra[k][1], rb[k][1]), k
    # both summaries (--summary-json) say so: the same counts, the same verdict
    import json
    sa, sb = json.load(open(tmp_path / "s.json")), json.load(open(tmp_path / "r.json"))
    assert (sa["source"], sb["source"]) == ("logs", "records")
    assert sa["exit_status"] == sb["exit_status"] == 3
    assert sb["faults"] == ["1 pick outside the smoothed span (no cross-covariance)"]
    assert any("1 pick outside the smoothed span" in f for f in sa["faults"])
    xa, xb = sa["cross_covariance"], sb["cross_covariance"]
    assert (xa.pop("output"), xb.pop("output")) == (str(tmp_path / "xs.csv"), str(tmp_path / "xr.csv"))
    assert xa == xb
    assert xa["pairs"] == len(ra) and xa["picks"] == len(ut) and xa["outside"] == 1
    assert xa["bad_lines"] == 0 and xa["min_separation_s"] == 30
    want = {ch: sum(1 for _ in u.nav_messages(u.read_events(tmp_path / "r.lcmlog"), ch))
            for ch in ("NAV_DEADRECKON", "NAV_FILTERED", "NAV_SMOOTHED")}
    assert sb["written"] == sa["written"] == want and want["NAV_SMOOTHED"] > 1500
    assert sb["records_dir"] == str(tmp_path / "records") and sb["navd_stopped_cleanly"] is True
    assert sb["epochs"] >= want["NAV_SMOOTHED"]
