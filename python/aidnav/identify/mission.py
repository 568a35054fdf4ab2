"""The likelihood of `aidnav-identify mission`: missions' innovation
log-likelihood from the binding (aidnav.run_batch, epochs=False), summed
over the missions used jointly, as a function of INI values.

A mission is an item (LOG path, base) where base is the flat dict of every
INI key of the starting configuration (`Config(--config F).ini()`).  What a
process needs of it -- the decoded Samples with the fixes the configured gate
rejects at the starting model removed -- is prepared once per process and
kept (_CACHE, keyed by the file's path, size and mtime and by the base), so
a Dask worker decodes each log once and every later evaluation ships only
the parameter values (a few numbers) and gets back a few numbers.

Why the gate is held: the binding's log-likelihood excludes the fixes the
gate rejects, so a change of the model that moves one fix across the gate
changes the number of terms and makes the likelihood jump by ~10 units: the
numerical gradient and Hessian (steps of 1e-3 in log) would be meaningless.
prepare() runs the mission once with the starting configuration and its
gate, removes the fixes rejected there (n_removed, said in the summary), and
every evaluation runs with gate_probability = OPEN_GATE (the largest the
loader accepts, a chi2_2 threshold of 41.4) so that the same terms are
summed at every parameter vector; n_fix_gated of every evaluation is
returned so that the caller can check it stayed 0.

Depends on numpy, aidnav.binding.  Nothing here knows about Dask: the
functions are module-level so a worker runs them (cli.py maps them).
"""
from __future__ import annotations

import configparser
import os

import numpy as np

from aidnav import binding as B
from aidnav.cli import CliError

DEFAULT_PARAMS = ("fix_colored_sigma_m", "fix_colored_tau_s", "compass_colored_sigma_deg",
                  "compass_colored_tau_s", "compass_white_sigma_deg")
# the error-model scales and time constants the likelihood can see (the
# sampling intervals are no error model; declination and lever arms are
# signed, the gate and the gap handling no model of a sensor)
PARAMS = tuple(k for s, k, _ in B.Config.keys() if s == "model" and not k.endswith("_interval_s")) \
    + ("fix_white_a_m", "fix_white_k")
OPEN_GATE = 0.999999999
F_FIX_REJECTED = 1 << 2            # AIDNAV_F_FIX_REJECTED of lib/aidnav.h (epoch flags)
# a channel each mission needs: the filter starts at a fix after a heading
# and an attitude sample, the DVL carries the dead reckoning
NEEDS = (("attitude", "ATTITUDE"), ("heading", "HEADING"), ("dvl", "DVL"), ("fix", "POSITION_FIX"))

_CACHE = {}


def check_params(names):
    bad = [n for n in names if n not in PARAMS]
    if bad:
        raise CliError(f"--params: {', '.join(bad)}: no such parameter (valid: {', '.join(PARAMS)})",
                       2)
    if len(set(names)) != len(names):
        raise CliError("--params: a parameter given twice", 2)


def flat_ini(text):
    """{key: value string} of an INI text (every section)."""
    cp = configparser.ConfigParser(inline_comment_prefixes=(";", "#"), comment_prefixes=(";", "#"))
    cp.read_string(text)
    return {k: v for s in cp.sections() for k, v in cp.items(s)}


def key_range(key):
    """(lo, hi): the C loader's plausible range of a key (its table, through
    the binding), moved inside by 1e-9 relative: exp(log(30)) is
    30.000000000000004."""
    lo, hi = B.Config.key_range(key)
    return lo * (1 + 1e-9), hi * (1 - 1e-9)


class Prepared:
    def __init__(self, samples, n_removed, n_fix, counts, refused):
        self.samples, self.n_removed, self.n_fix, self.counts = samples, n_removed, n_fix, counts
        self.refused = refused         # {kind: (count, first index, status)} at the start


def _key(path, base):
    st = os.stat(path)
    return (os.path.realpath(path), st.st_size, st.st_mtime_ns, tuple(sorted(base.items())))


def prepare(path, base):
    """The mission's Samples (fixes gated at the base model removed),
    cached per process.  CliError naming the file for a log the likelihood
    cannot use."""
    try:
        k = _key(path, base)
    except OSError as e:
        raise CliError(f"{path}: {e.strerror}") from None
    p = _CACHE.get(k)
    if p is not None:
        return p
    try:
        s = B.Samples.from_logs([path])
    except OSError as e:
        raise CliError(f"{path}: {e.strerror or e}") from None
    counts = {kind: len(a) for kind, a in s.arrays.items()}
    missing = [ch for kind, ch in NEEDS if counts[kind] == 0]
    if missing:
        raise CliError(f"{path}: no {', '.join(missing)} samples: the mission likelihood needs "
                       f"{', '.join(ch for _, ch in NEEDS)}")
    # samples the core refuses are skipped and counted, as aidnav-smooth does
    # (said in the summary); a model value that makes it refuse others is an
    # error (mission_loglik)
    try:
        r = B.run_batch(B.Config(base), s, epochs=True, errors="skip")
    except B.CoreError as e:
        raise CliError(f"{path}: the core refused {e}") from None
    rej = r.filtered["utime"][(r.filtered["flags"] & F_FIX_REJECTED) != 0]
    fix = s.arrays["fix"]
    keep = ~np.isin(fix["utime"], rej)
    arrays = dict(s.arrays)
    arrays["fix"] = fix[keep]
    p = Prepared(B.Samples(**arrays), int((~keep).sum()), int(keep.sum()), counts, r.refused)
    del r, s
    _CACHE[k] = p
    return p


def config_for(base, values):
    cfg = dict(base)
    cfg.update({k: repr(float(v)) for k, v in values.items()})
    cfg["gate_probability"] = repr(OPEN_GATE)
    return cfg


def mission_loglik(item, values):
    """(total, n_heading, n_fix, n_fix_gated) of one mission at `values`."""
    path, base = item
    p = prepare(path, base)
    try:
        cfg = B.Config(config_for(base, values))
    except B.ConfigError as e:
        raise CliError(f"{path}: {e}") from None
    vals = ", ".join(f"{k}={v:.6g}" for k, v in values.items())
    try:
        r = B.run_batch(cfg, p.samples, epochs=False, errors="skip")
    except B.CoreError as e:
        raise CliError(f"{path}: the core refused {e} at {vals}") from None
    for kind in set(r.refused) | set(p.refused):
        n, first, status = r.refused.get(kind, (0, None, "none refused"))
        n0 = p.refused.get(kind, (0,))[0]
        if n != n0:
            raise CliError(f"{path}: at {vals} the core refused {n} {kind} samples ({n0} at the "
                           f"starting model), the first {kind}[{first}]: {status}")
    ll = r.loglik
    return float(ll.total), int(ll.n_heading), int(ll.n_fix), int(ll.n_fix_gated)


def mission_info(item):
    """What prepare() found (counts of samples, fixes removed)."""
    p = prepare(*item)
    return dict(log=item[0], samples=p.counts, fixes_used=p.n_fix, fixes_removed=p.n_removed,
                refused={k: list(v) for k, v in p.refused.items()})


class SerialLoglik:
    """The joint log-likelihood, the missions evaluated one after the other
    in this process and summed in their order (picklable: a Dask worker runs
    the profiles with it)."""

    def __init__(self, items):
        self.items = list(items)
        self.evaluations = 0
        self.gated = 0

    def parts(self, values):
        return [mission_loglik(it, values) for it in self.items]

    def __call__(self, values):
        self.evaluations += 1
        parts = self.parts(values)
        self.gated = max(self.gated, max(p[3] for p in parts))
        total = 0.0
        for p in parts:                # the same order of summation everywhere
            total += p[0]
        return total


def section_of(key):
    return B._SECTION_OF[key]
