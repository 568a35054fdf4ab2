"""aidnav.binding: the C core (lib/) from Python, through the cffi extension
aidnav._core (src/binding/: API mode, compiled with the core's own flags).
The C core stays the only implementation of the filter: nothing here
computes a filter number.  The names below are also attributes of the
package (aidnav.Navigator, aidnav.run_batch, ...).

Units are the core's (lib/aidnav.h): SI, angles and latitude/longitude in
radians, time as int64 microseconds (utime); a compass heading is magnetic
(the configured declination is added by the core).

Configuration -- Config(config)
    config is None (the defaults of docs/MODEL.md §9), a path to an INI file
    as `aidnav-smooth --print-config` writes it (read by the C loader of
    src/common/smooth_config.c: same keys, units, ranges and one-line
    errors), a dict, or a Config.  A dict uses the INI's key names and file
    units (deg where the key says deg), flat {"compass_white_sigma_deg": 0.5}
    or by section {"model": {...}, "navigator": {...}}; a value is a number,
    a string as the INI would hold it, a 3-sequence for lever_*_m, "first_fix"
    or (lat_deg, lon_deg) for origin_deg.  Each key goes through the same C
    parser as a file line.  [smooth] keys are accepted (so an aidnav-smooth
    INI loads) but the binding has no output grid (rate_hz) and no second
    pass: fix_step_split = 1 is refused.  Config.ini() is the complete INI
    (the text of --print-config with these values); Config.keys() lists
    (section, key, description).  A bad value, key or combination raises
    ConfigError (ValueError) with the C loader's one-line message.

Per sample -- Navigator(config=None, *, store=None)
    store None: lib's memory store (grown between calls); a path: lib's file
    store (aidnav_store_file.h) at that path (truncated).
        nav.attitude(utime, roll, pitch, rate)                  -> None
        nav.heading(utime, heading)                             -> HeadingResult
        nav.dvl(utime, velocity, bottom_lock=True)              -> None
        nav.depth(utime, depth)                                 -> None
        nav.fix(utime, latitude, longitude, depth=0.0, slant_range=0.0,
                sigma_north=0.0, sigma_east=0.0)                -> FixResult
        nav.solution()      -> the latest filtered epoch (a record of EPOCH_DTYPE)
        nav.finish()        -> filtered epochs, numpy array of EPOCH_DTYPE
        nav.smooth()        -> smoothed epochs (after finish), EPOCH_DTYPE
        nav.loglik          -> LogLik so far;  nav.counters -> dict (aidnav_counters_t)
        nav.epochs          -> epochs so far;  nav.close() (also a context manager)
    Epochs are what aidnav-smooth writes: one per filter epoch, the filtered
    solution as it stood after the last sample of the epoch's time (its
    NAV_FILTERED), the smoothed one (NAV_SMOOTHED), with the held depth,
    roll and pitch.  aidnav-smooth holds out the epochs before the first
    DEPTH sample; here they are kept, with depth_known = 0.
    A sample the core refuses raises CoreError (state unchanged, as the core
    guarantees; the caller may go on with the next sample).  A sample more
    than max_gap after the previous one raises SegmentEnd (a CoreError):
    finish/smooth this navigator and start a new one with that sample.

Batch -- run_batch(config, samples, *, smooth=False, epochs=True, filtered=True,
                   store=None, errors="raise") -> BatchResult
    The whole mission through the forward pass in one C loop (no Python call
    per sample): samples (a Samples, or a dict of its keyword arguments) is
    merged by (utime, kind, index) in aidnav-smooth's tie order at equal
    utime: attitude, depth, DVL, heading, fix (src/common/smooth_merge.c).
    A gap longer than max_gap ends the segment and starts a new navigator
    with the sample after it, as aidnav-smooth does (epochs carry `segment`).
    smooth=True also runs the RTS pass of each segment (needs epochs=True);
    with filtered=False the smoothed epochs are written over the filtered
    ones (one array, BatchResult.filtered None: half the memory).
    epochs=False keeps no epoch arrays and writes the records to a sink
    (constant memory: for evaluating the likelihood many times).  store: as
    for Navigator (None: memory when smoothing, else the sink).
    errors="raise": the first refused sample raises CoreError naming its
    array, its index there (as the caller gave it), its index in the merged
    stream, its utime and the core's status; errors="skip": refused samples
    are skipped and counted (BatchResult.refused), as aidnav-smooth does.
    The per-sample Navigator and run_batch run the same C code per sample
    (src/binding/binding.c) and give the same bits.

    BatchResult: filtered, smoothed (EPOCH_DTYPE arrays or None), loglik
    (LogLik), counters (dict, summed over segments), segments (int), samples
    (fed), refused ({kind: (count, first_index, status string)}).

The innovation log-likelihood -- LogLik
    total = heading + fix, with
      heading = sum over compass heading updates of
                -1/2 (log(2 pi S) + nu^2 / S),  nu = the wrapped innovation,
                S = h P h' + sigma_cw^2 (P before the update);
      fix     = sum over position fixes that pass the gate of
                -1/2 (2 log(2 pi) + log det S + nu' S^-1 nu),  S = H P H' + R
                the gate's 2 x 2 (P after any heading update of the same step).
    Fixes the gate rejects are not summed (n_fix_gated counts them, the ones
    a gate recovery then applied included; n_recoveries counts those); the
    fix that initialises a segment is not summed either (n_fix_init).  The
    sum is the log-likelihood of the summed innovations under the model
    given the data before each; a change of the model that changes which
    fixes are gated changes the number of terms (compare n_fix_gated between
    evaluations).  Fields: total, heading, fix, n_heading, n_fix,
    n_fix_gated, n_recoveries, n_fix_init.

Samples(attitude=None, heading=None, dvl=None, depth=None, fix=None)
    Each a structured array of its dtype (ATTITUDE_DTYPE ...: the core's
    sample structs, laid out as C lays them out, so they go to C uncopied) or
    a dict of arrays by field name:
        attitude: utime, roll, pitch, rate (n x 3)
        heading:  utime, heading
        dvl:      utime, velocity (n x 3), bottom_lock (default 1)
        depth:    utime, depth
        fix:      utime, latitude, longitude, depth, slant_range, sigma_north,
                  sigma_east (all but utime/latitude/longitude default 0:
                  unknown, the model's sigma)
    An array not in time order is sorted stably (errors still name the
    caller's index).  Samples.from_logs(paths) reads LCM logs (the channels
    ATTITUDE, DEPTH, DVL, HEADING, POSITION_FIX of lcmtypes/*.lcm), messages
    of another fingerprint or length skipped and counted in .skipped.  It
    orders the samples as aidnav-smooth does for logs its merge accepts
    whole; it has no reorder window and no time-stamp judge (aidnav-smooth's
    summary says what those refused).

Also: the errors CoreError (.status, .status_str, .kind, .index, .sample,
.utime), SegmentEnd and NotInitialised (CoreError), ConfigError; lkf_init(x0,
P0) (the generic filter's initialisation, for a P0 computed in numpy:
symmetric to LKF_SYM_TOL relative is accepted, more asymmetry raises
CoreError "matrix not symmetric"); KINDS (the kinds in tie order).
"""
import collections
import math
import numbers
import os
import struct

import numpy as np

try:
    from . import _core
except ImportError as e:  # pragma: no cover - depends on the build
    raise ImportError("aidnav._core, the binding's extension, is not built: `make` in a "
                      "checkout (build/pyext/aidnav), or `pip install .`") from e

ffi, lib = _core.ffi, _core.lib

KINDS = ("attitude", "depth", "dvl", "heading", "fix")
_KIND_CTYPE = {"attitude": "aidnav_attitude_in_t", "depth": "aidnav_depth_in_t",
               "dvl": "aidnav_dvl_in_t", "heading": "aidnav_heading_in_t",
               "fix": "aidnav_fix_in_t"}


def _struct_dtype(ctype, fields):
    """numpy dtype with the C struct's offsets and size: fields = [(name, np
    type, shape)]."""
    names, formats, offsets = [], [], []
    for name, t, shape in fields:
        names.append(name)
        formats.append((t, shape) if shape else t)
        offsets.append(ffi.offsetof(ctype, name))
    return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                     "itemsize": ffi.sizeof(ctype)})


ATTITUDE_DTYPE = _struct_dtype("aidnav_attitude_in_t", [
    ("utime", np.int64, None), ("roll", np.float64, None), ("pitch", np.float64, None),
    ("rate", np.float64, (3,))])
HEADING_DTYPE = _struct_dtype("aidnav_heading_in_t", [
    ("utime", np.int64, None), ("heading", np.float64, None)])
DVL_DTYPE = _struct_dtype("aidnav_dvl_in_t", [
    ("utime", np.int64, None), ("velocity", np.float64, (3,)), ("bottom_lock", np.int32, None)])
DEPTH_DTYPE = _struct_dtype("aidnav_depth_in_t", [
    ("utime", np.int64, None), ("depth", np.float64, None)])
FIX_DTYPE = _struct_dtype("aidnav_fix_in_t", [
    ("utime", np.int64, None), ("latitude", np.float64, None), ("longitude", np.float64, None),
    ("depth", np.float64, None), ("slant_range", np.float64, None),
    ("sigma_north", np.float64, None), ("sigma_east", np.float64, None)])
SAMPLE_DTYPES = {"attitude": ATTITUDE_DTYPE, "depth": DEPTH_DTYPE, "dvl": DVL_DTYPE,
                 "heading": HEADING_DTYPE, "fix": FIX_DTYPE}
_EPOCH_FIELDS = ["north", "east", "latitude", "longitude", "heading", "sigma_north",
                 "sigma_east", "cov_north_east", "sigma_heading", "compass_error", "gyro_error",
                 "fix_error_north", "fix_error_east", "sigma_compass_error", "depth", "roll",
                 "pitch"]
EPOCH_DTYPE = _struct_dtype("bnd_epoch_t", [("utime", np.int64, None)]
                            + [(f, np.float64, None) for f in _EPOCH_FIELDS]
                            + [("flags", np.uint32, None), ("segment", np.uint32, None),
                               ("depth_known", np.int32, None),
                               # no gap in the dtype: numpy copies gaps as garbage
                               ("reserved", np.int32, None)])
_EPOCH_SIZE = ffi.sizeof("bnd_epoch_t")

HeadingResult = collections.namedtuple("HeadingResult", "used innovation innovation_var")
FixResult = collections.namedtuple(
    "FixResult", "used_for_init accepted recovery nis threshold innovation sigma innovation_cov")
LogLik = collections.namedtuple(
    "LogLik", "total heading fix n_heading n_fix n_fix_gated n_recoveries n_fix_init")
_COUNTERS = ("attitude", "heading", "dvl", "depth", "fix", "fixes_used", "fixes_rejected",
             "gate_recoveries", "headings_used", "steps", "inflations", "gaps", "gap_time",
             "gap_longest", "nolock_time", "consecutive_rejections")


# ---- errors -----------------------------------------------------------------

def status_str(st):
    return ffi.string(lib.bnd_status_str(st)).decode()


class ConfigError(ValueError):
    """A configuration the C loader refuses (its one-line message)."""


class CoreError(RuntimeError):
    """A sample (or call) the core refused.  status: the aidnav_status_t (or
    binding) code, status_str its text; kind/index: the sample's array and
    index there; sample: its index in the merged stream (batch) or among the
    calls (Navigator); utime: its time."""

    def __init__(self, status, kind=None, index=None, sample=None, utime=None, what=None):
        self.status, self.status_str = status, status_str(status)
        self.kind, self.index, self.sample, self.utime = kind, index, sample, utime
        if what is None:
            where = f"{kind}[{index}]" if kind is not None else "call"
            if sample is not None:
                where += f" (sample {sample}"
                where += f", utime {utime})" if utime is not None else ")"
            what = where
        super().__init__(f"{what}: {self.status_str}")


class SegmentEnd(CoreError):
    """A sample more than max_gap after the previous one: the segment ends."""


class NotInitialised(CoreError):
    """No filter yet (no fix after a heading and an attitude sample)."""


_AIDNAV_E_GAP = 5
_AIDNAV_E_NOT_INIT = 7


def _error(status, **kw):
    cls = SegmentEnd if status == _AIDNAV_E_GAP else (
        NotInitialised if status == _AIDNAV_E_NOT_INIT else CoreError)
    return cls(status, **kw)


# ---- configuration ----------------------------------------------------------

def _errbuf():
    return ffi.new("char[]", 1400)


def _config_keys():
    out, i = [], 0
    sec, key, doc = ffi.new("char **"), ffi.new("char **"), ffi.new("char **")
    while lib.smooth_config_key(i, sec, key, doc):
        out.append((ffi.string(sec[0]).decode(), ffi.string(key[0]).decode(),
                    ffi.string(doc[0]).decode()))
        i += 1
    return out


def _config_ranges():
    out, i = {}, 0
    lo, hi = ffi.new("double *"), ffi.new("double *")
    while lib.smooth_config_key_range(i, lo, hi):
        out[_KEYS[i][1]] = (lo[0], hi[0])
        i += 1
    return out


_KEYS = _config_keys()
_SECTION_OF = {k: s for s, k, _ in _KEYS}
_RANGES = _config_ranges()


def _ini_value(v):
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        raise TypeError("a boolean is no config value (use 0 or 1)")
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        return repr(float(v))
    if isinstance(v, (list, tuple, np.ndarray)):
        return ",".join(_ini_value(x) for x in v)
    raise TypeError(f"{v!r}: not a config value")


class Config:
    """A checked configuration (see the module docstring)."""

    def __init__(self, config=None):
        self._c = ffi.new("smooth_config_t *")
        lib.smooth_config_default(self._c)
        err = _errbuf()
        if isinstance(config, Config):
            ffi.memmove(self._c, config._c, ffi.sizeof("smooth_config_t"))
        elif isinstance(config, (str, bytes, os.PathLike)):
            if lib.smooth_config_load(self._c, os.fsencode(config), err, len(err)) != 0:
                raise ConfigError(ffi.string(err).decode(errors="replace"))
        elif isinstance(config, dict):
            for section, key, value in self._items(config):
                try:
                    text = _ini_value(value)
                except TypeError as e:
                    raise ConfigError(f"config dict: [{section}] {key}: {e}") from None
                if lib.smooth_config_set(self._c, section.encode(), key.encode(),
                                         text.encode(), err, len(err)) != 0:
                    raise ConfigError("config dict: " + ffi.string(err).decode(errors="replace"))
            if lib.smooth_config_check(self._c, b"config dict", err, len(err)) != 0:
                raise ConfigError(ffi.string(err).decode(errors="replace"))
        elif config is not None:
            raise ConfigError(f"config: want None, a dict, an INI path or a Config, not "
                              f"{type(config).__name__}")
        if self._c.fix_step_split:
            raise ConfigError("[smooth] fix_step_split = 1 is aidnav-smooth's second pass; the "
                              "binding runs the plain forward pass (set it to 0)")

    @staticmethod
    def _items(d):
        for k, v in d.items():
            if isinstance(v, dict):
                for kk, vv in v.items():
                    yield k, kk, vv
            else:
                # unknown keys go to the C parser under a section of their own
                # name's guess, which reports them as unknown
                yield _SECTION_OF.get(k, "model"), k, v

    @staticmethod
    def keys():
        """[(section, key, description)] of every INI key."""
        return list(_KEYS)

    @staticmethod
    def key_range(key):
        """(lo, hi): the loader's plausible range of a key in the file's unit,
        ends included (src/common/smooth_config.c's table); KeyError for a
        key it does not have."""
        return _RANGES[key]

    def ini(self):
        """The complete INI text (as --print-config writes it)."""
        buf = ffi.new("char[]", 65536)
        n = lib.bnd_config_ini(self._c, buf, len(buf))
        if n < 0:
            raise RuntimeError("cannot print the configuration")
        return ffi.string(buf, n).decode()

    def _nav(self):
        return ffi.addressof(self._c[0], "nav")

    @property
    def hash(self):
        """The core's hash of the navigator's configuration."""
        return int(lib.aidnav_config_hash(self._nav()))


# ---- epochs -----------------------------------------------------------------

def _epochs_copy(ptr, n):
    if n == 0:
        return np.zeros(0, EPOCH_DTYPE)
    return np.frombuffer(ffi.buffer(ptr, n * _EPOCH_SIZE), EPOCH_DTYPE).copy()


def _epochs_owned(ptr, n):
    """An epoch array taken from C: numpy holds it (freed with the array)."""
    if n == 0 or ptr == ffi.NULL:
        if ptr != ffi.NULL:
            lib.bnd_release(ptr)
        return np.zeros(0, EPOCH_DTYPE)
    owner = ffi.gc(ptr, lib.bnd_release)
    return np.frombuffer(ffi.buffer(owner, n * _EPOCH_SIZE), EPOCH_DTYPE)


def _loglik(b):
    ll = b.ll
    return LogLik(ll.heading + ll.fix, ll.heading, ll.fix, ll.n_heading, ll.n_fix,
                  ll.n_fix_gated, ll.n_recoveries, ll.n_fix_init)


def _counters(b):
    c = ffi.new("aidnav_counters_t *")
    lib.bnd_counters(b, c)
    return {k: getattr(c, k) for k in _COUNTERS}


def _session(config, store, keep_epochs, sink_ok):
    cfg = config if isinstance(config, Config) else Config(config)
    b = ffi.new("bnd_t *")
    if store is None:
        kind, path = (lib.BND_STORE_SINK if sink_ok else lib.BND_STORE_MEMORY), ffi.NULL
    else:
        kind, path = lib.BND_STORE_FILE, os.fsencode(store)
    st = lib.bnd_init(b, cfg._nav(), kind, path, 1 if keep_epochs else 0)
    if st != 0:
        raise CoreError(st, what="starting the navigator"
                        + (f" (storage file {os.fsdecode(store)})" if store is not None else ""))
    return cfg, ffi.gc(b, lib.bnd_free)


# ---- per sample ---------------------------------------------------------------

class Navigator:
    """One navigator, fed one sample per call (see the module docstring)."""

    def __init__(self, config=None, *, store=None):
        self.config, self._b = _session(config, store, True, False)
        self._n = 0
        self._nk = dict.fromkeys(KINDS, 0)
        self._att = ffi.new("aidnav_attitude_in_t *")
        self._hd = ffi.new("aidnav_heading_in_t *")
        self._dvl = ffi.new("aidnav_dvl_in_t *")
        self._dep = ffi.new("aidnav_depth_in_t *")
        self._fix = ffi.new("aidnav_fix_in_t *")
        self._hres = ffi.new("aidnav_heading_result_t *")
        self._fres = ffi.new("aidnav_fix_result_t *")

    def _check(self, st, kind, utime):
        i = self._nk[kind]
        n = self._n
        self._n += 1
        self._nk[kind] += 1
        if st != 0:
            raise _error(st, kind=kind, index=i, sample=n, utime=int(utime))

    def attitude(self, utime, roll, pitch, rate):
        s = self._att
        s.utime, s.roll, s.pitch = utime, roll, pitch
        s.rate[0], s.rate[1], s.rate[2] = rate[0], rate[1], rate[2]
        self._check(lib.bnd_attitude(self._live(), s), "attitude", utime)

    def heading(self, utime, heading):
        s = self._hd
        s.utime, s.heading = utime, heading
        self._check(lib.bnd_heading(self._live(), s, self._hres), "heading", utime)
        r = self._hres
        return HeadingResult(bool(r.used), r.innovation, r.innovation_var)

    def dvl(self, utime, velocity, bottom_lock=True):
        s = self._dvl
        s.utime = utime
        s.velocity[0], s.velocity[1], s.velocity[2] = velocity[0], velocity[1], velocity[2]
        s.bottom_lock = 1 if bottom_lock else 0
        self._check(lib.bnd_dvl(self._live(), s), "dvl", utime)

    def depth(self, utime, depth):
        s = self._dep
        s.utime, s.depth = utime, depth
        self._check(lib.bnd_depth(self._live(), s), "depth", utime)

    def fix(self, utime, latitude, longitude, depth=0.0, slant_range=0.0, sigma_north=0.0,
            sigma_east=0.0):
        s = self._fix
        s.utime, s.latitude, s.longitude = utime, latitude, longitude
        s.depth, s.slant_range, s.sigma_north, s.sigma_east = (depth, slant_range, sigma_north,
                                                              sigma_east)
        self._check(lib.bnd_fix(self._live(), s, self._fres), "fix", utime)
        r = self._fres
        return FixResult(bool(r.used_for_init), bool(r.accepted), bool(r.recovery), r.nis,
                         r.threshold, (r.innovation[0], r.innovation[1]),
                         (r.sigma[0], r.sigma[1]),
                         (r.innovation_cov[0], r.innovation_cov[1], r.innovation_cov[2]))

    def solution(self):
        """The latest filtered epoch (a record of EPOCH_DTYPE)."""
        e = ffi.new("bnd_epoch_t *")
        st = lib.bnd_last_epoch(self._live(), e)
        if st != 0:
            raise _error(st, what="solution()")
        return np.frombuffer(ffi.buffer(e), EPOCH_DTYPE).copy()[0]

    def finish(self):
        """End the forward pass; the filtered epochs."""
        st = lib.bnd_finish(self._live())
        if st != 0:
            raise _error(st, what="finish()")
        return self.filtered()

    def filtered(self):
        n = ffi.new("size_t *")
        p = lib.bnd_epochs(self._live(), 0, n)
        return _epochs_copy(p, n[0])

    def smooth(self):
        """The RTS pass (after finish); the smoothed epochs."""
        st = lib.bnd_smooth(self._live())
        if st != 0:
            raise _error(st, what="smooth()" + ("" if self._live().finished else
                                                 " before finish()"))
        n = ffi.new("size_t *")
        p = lib.bnd_epochs(self._live(), 1, n)
        return _epochs_copy(p, n[0])

    @property
    def loglik(self):
        return _loglik(self._live())

    @property
    def counters(self):
        return _counters(self._live())

    @property
    def epochs(self):
        return int(self._live().seg_steps)

    def close(self):
        """Free the navigator's memory now (and close its storage file); any
        later call raises ValueError."""
        if self._b is not None:
            lib.bnd_free(self._b)
        self._b = None

    def _live(self):
        if self._b is None:
            raise ValueError("the Navigator was closed")
        return self._b

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ---- batch ------------------------------------------------------------------

def _as_samples(kind, arr):
    dt = SAMPLE_DTYPES[kind]
    if arr is None:
        return np.zeros(0, dt)
    if isinstance(arr, np.ndarray) and arr.dtype == dt:
        return np.ascontiguousarray(arr)
    if isinstance(arr, np.ndarray) and arr.dtype.names:
        arr = {n: arr[n] for n in arr.dtype.names}
    if not isinstance(arr, dict):
        raise TypeError(f"{kind}: want a structured array of aidnav.{kind.upper()}_DTYPE or a "
                        f"dict of arrays by field name, not {type(arr).__name__}")
    unknown = set(arr) - set(dt.names)
    if unknown:
        raise ValueError(f"{kind}: unknown field(s) {sorted(unknown)} (fields: {dt.names})")
    required = {"utime", "latitude", "longitude"} if kind == "fix" else set(dt.names) - {
        "bottom_lock"}
    missing = required - set(arr)
    if missing:
        raise ValueError(f"{kind}: missing field(s) {sorted(missing)}")
    n = len(np.asarray(arr["utime"]))
    out = np.zeros(n, dt)
    if kind == "dvl":
        out["bottom_lock"] = 1
    for name, col in arr.items():
        col = np.asarray(col)
        want = (n,) + dt[name].shape
        if col.shape != want:
            raise ValueError(f"{kind}.{name}: shape {col.shape}, want {want}")
        if name == "utime" and not np.issubdtype(col.dtype, np.integer):
            raise ValueError(f"{kind}.utime: want integer microseconds, not {col.dtype}")
        out[name] = col
    return out


class Samples:
    """A mission's samples, per kind, in time order (see the module docstring)."""

    def __init__(self, attitude=None, heading=None, dvl=None, depth=None, fix=None):
        given = {"attitude": attitude, "heading": heading, "dvl": dvl, "depth": depth,
                 "fix": fix}
        self.arrays, self.order = {}, {}
        self.skipped = {}
        for kind in KINDS:
            a = _as_samples(kind, given[kind])
            u = a["utime"]
            if len(u) > 1 and np.any(u[1:] < u[:-1]):
                o = np.argsort(u, kind="stable")
                a = a[o]
                self.order[kind] = o
            self.arrays[kind] = a

    def __len__(self):
        return sum(len(a) for a in self.arrays.values())

    def caller_index(self, kind, i):
        """The index the caller gave sample i of `kind` (before sorting)."""
        o = self.order.get(kind)
        return int(o[i]) if o is not None else int(i)

    @classmethod
    def from_logs(cls, paths):
        """Samples from LCM logs (see the module docstring)."""
        return _read_logs(paths)


class BatchResult:
    def __init__(self, **kw):
        self.__dict__.update(kw)

    def __repr__(self):
        n = lambda a: "None" if a is None else str(len(a))
        return (f"BatchResult(filtered={n(self.filtered)}, smoothed={n(self.smoothed)}, "
                f"loglik={self.loglik.total:.6g}, segments={self.segments}, "
                f"samples={self.samples})")


def run_batch(config, samples, *, smooth=False, epochs=True, filtered=True, store=None,
              errors="raise"):
    """The mission in samples through the core in one C loop (module docstring)."""
    if errors not in ("raise", "skip"):
        raise ValueError(f"errors: 'raise' or 'skip', not {errors!r}")
    if smooth and not epochs:
        raise ValueError("smooth=True needs epochs=True (the smoothed epochs carry the held "
                         "values of the filtered ones)")
    if isinstance(samples, dict):
        samples = Samples(**samples)
    if not isinstance(samples, Samples):
        raise TypeError("samples: want an aidnav.Samples or a dict of its keyword arguments")
    if not filtered and not smooth:
        raise ValueError("filtered=False is for smooth=True (else use epochs=False)")
    cfg, b = _session(config, store, epochs, not smooth)
    b.smooth_in_place = 0 if filtered else 1
    try:
        inp = ffi.new("bnd_inputs_t *")
        keep = []
        for kind in KINDS:
            a = samples.arrays[kind]
            keep.append(a)
            ptr = ffi.from_buffer(_KIND_CTYPE[kind] + "[]", a) if len(a) else ffi.NULL
            setattr(inp, kind, ptr)
            setattr(inp, "n_" + kind, len(a))
        out = ffi.new("bnd_run_t *")
        st = lib.bnd_run(b, inp, 1 if smooth else 0, 1 if errors == "skip" else 0, out)
        if st != 0:
            if out.kind >= 0:
                kind = KINDS[out.kind]
                utime = int(samples.arrays[kind]["utime"][out.index])
                raise _error(st, kind=kind, index=samples.caller_index(kind, out.index),
                             sample=int(out.sample), utime=utime)
            raise _error(st, what="finishing the run")
        n = ffi.new("size_t *")
        smoothed = None
        want_filtered, filtered = filtered, None
        if epochs and want_filtered:
            p = lib.bnd_take_filtered(b, n)
            filtered = _epochs_owned(p, n[0])
        if smooth:
            p = lib.bnd_take_smoothed(b, n)
            smoothed = _epochs_owned(p, n[0])
        refused = {}
        for k, kind in enumerate(KINDS):
            if out.refused[k]:
                refused[kind] = (int(out.refused[k]),
                                 samples.caller_index(kind, out.first_refused_index[k]),
                                 status_str(out.first_refused_status[k]))
        return BatchResult(filtered=filtered, smoothed=smoothed, loglik=_loglik(b),
                           counters=_counters(b), segments=int(b.segment) + 1,
                           samples=int(out.samples), refused=refused, config=cfg)
    finally:
        lib.bnd_free(b)


# ---- the generic filter -------------------------------------------------------

def lkf_init(x0, P0):
    """lkf_init of lib/lkf.h on a new lkf_t: (x, P) as the filter starts from
    them, or CoreError (status: LKF_E_*) with lkf's status text."""
    x0 = np.ascontiguousarray(x0, dtype=np.float64)
    P0 = np.ascontiguousarray(P0, dtype=np.float64)
    n = len(x0)
    if P0.shape != (n, n):
        raise ValueError(f"P0: shape {P0.shape}, want ({n}, {n})")
    kf = ffi.new("lkf_t *")
    st = lib.lkf_init(kf, n, ffi.from_buffer("double[]", x0), ffi.from_buffer("double[]", P0))
    if st != 0:
        err = CoreError.__new__(CoreError)
        err.status, err.status_str = st, ffi.string(lib.lkf_status_str(st)).decode()
        err.kind = err.index = err.sample = err.utime = None
        RuntimeError.__init__(err, f"lkf_init: {err.status_str}")
        raise err
    return (np.array([kf.x[i] for i in range(n)]),
            np.array([[kf.P[i][j] for j in range(n)] for i in range(n)]))


# ---- LCM logs -----------------------------------------------------------------

_CHANNEL_KIND = {"ATTITUDE": "attitude", "DEPTH": "depth", "DVL": "dvl", "HEADING": "heading",
                 "POSITION_FIX": "fix"}
# wire layouts (big-endian, after the 8-byte fingerprint), lcmtypes/*.lcm
_WIRE = {"attitude": ">q5d", "depth": ">qd", "dvl": ">q3db", "heading": ">qd", "fix": ">q6d"}
_LCM_TYPE = {"attitude": "attitude_t", "depth": "depth_t", "dvl": "dvl_t",
             "heading": "heading_t", "fix": "position_fix_t"}
_DEG = math.pi / 180.0


def _read_logs(paths):
    import aidnav
    from aidnav.lcmio import read_lcm_log

    if isinstance(paths, (str, bytes, os.PathLike)):
        paths = [paths]
    rows = {k: [] for k in KINDS}
    skipped = collections.Counter()
    fps = {k: getattr(aidnav, _LCM_TYPE[k])._get_packed_fingerprint() for k in KINDS}
    wire = {k: struct.Struct(_WIRE[k]) for k in KINDS}
    for path in paths:
        for _n, _ts, chan, data in read_lcm_log(os.fspath(path)):
            kind = _CHANNEL_KIND.get(chan)
            if kind is None:
                continue
            w = wire[kind]
            if len(data) != 8 + w.size or data[:8] != fps[kind]:
                skipped[kind] += 1
                continue
            rows[kind].append(w.unpack_from(data, 8))
    arrays = {}
    for kind, r in rows.items():
        a = np.zeros(len(r), SAMPLE_DTYPES[kind])
        if r:
            if kind == "dvl":
                t = np.array([x[:4] for x in r], dtype=np.float64)
                a["utime"] = [x[0] for x in r]
                a["velocity"] = t[:, 1:4]
                a["bottom_lock"] = [1 if x[4] else 0 for x in r]
            else:
                v = np.array([x[1:] for x in r], dtype=np.float64)
                a["utime"] = [x[0] for x in r]
                if kind == "attitude":
                    a["roll"], a["pitch"], a["rate"] = v[:, 0], v[:, 1], v[:, 2:5]
                elif kind == "fix":
                    # degrees to radians as the C merge converts them (x * DEG)
                    a["latitude"], a["longitude"] = v[:, 0] * _DEG, v[:, 1] * _DEG
                    a["depth"], a["slant_range"] = v[:, 2], v[:, 3]
                    a["sigma_north"], a["sigma_east"] = v[:, 4], v[:, 5]
                else:
                    a[kind] = v[:, 0]
        arrays[kind] = a
    s = Samples(**arrays)
    s.skipped = dict(skipped)
    return s
