"""cffi build of aidnav._core, the Python binding of the C core (API mode).

The extension is three parts:
  - the core, lib/*.c (but the file backend's I/O is in as well: the file
    store), compiled as the Makefile compiles build/libaidnav.a -- the same
    CORE_CFLAGS, plus -fPIC -fno-semantic-interposition so that position
    independence changes no inlining decision -- so the binding computes the
    same bits as the C tools (tests/python/test_binding.py checks it against
    aidnav-smooth);
  - src/common/smooth_config.c: the INI keys, units and ranges of
    `aidnav-smooth --print-config`, used as they are (never restated in
    Python);
  - src/binding/binding.c: snapshots, storage, log-likelihood, the batch
    driver (binding.h).

Two ways in:
  - `make` in a checkout runs this file as a script:
        python src/binding/build_ffi.py OUTDIR
    with AIDNAV_CORE_CFLAGS set to the Makefile's $(CORE_CFLAGS); the module
    lands in OUTDIR/aidnav/_core*.so (build/pyext/aidnav/, joined to the
    package by pkgutil.extend_path like the lcm-gen types).
  - `pip install .` (setup.py: cffi_modules) imports `ffibuilder`; the core
    flags are then the Makefile's defaults, restated in core_cflags() below.
"""
import glob
import os
import shlex
import subprocess
import sys
import sysconfig

from cffi import FFI

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
LIB = os.path.join(ROOT, "lib")
COMMON = os.path.join(ROOT, "src", "common")
# every translation unit of the core (as CORE_SRCS of mk/core.mk)
CORE_SOURCES = sorted(os.path.basename(p) for p in glob.glob(os.path.join(LIB, "*.c")))
# debug information names sources relative to the tree built from (an
# installed module holds no path into the checkout: tests/python/test_install.py)
PREFIX_MAP = f"-ffile-prefix-map={ROOT}=."


def _has_avx2_fma(cc):
    try:
        with open("/proc/cpuinfo") as f:
            info = f.read().split()
    except OSError:
        return False
    if "avx2" not in info or "fma" not in info:
        return False
    p = subprocess.run(shlex.split(cc) + ["-march=x86-64-v3", "-mtune=native", "-E", "-x", "c",
                                          os.devnull], capture_output=True)
    return p.returncode == 0


def core_cflags(cc):
    """The core's flags: $(CORE_CFLAGS) from make, else the Makefile's
    defaults (CORE_ARCH probe included) without its warning set."""
    env = os.environ.get("AIDNAV_CORE_CFLAGS")
    if env:
        flags = shlex.split(env)
    else:
        arch = ["-march=x86-64-v3", "-mtune=native"] if _has_avx2_fma(cc) else []
        flags = ["-O3", *arch, "-ffp-contract=fast", "-fno-tree-loop-vectorize", "-g",
                 PREFIX_MAP, "-std=c99"]
    return flags + ["-fPIC", "-fno-semantic-interposition"]


def compile_core(objdir):
    """lib/*.c -> objdir/*.o with the core's flags; the object paths."""
    cc = os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc"
    cc = cc.split()[0] if cc else "cc"
    flags = core_cflags(cc)
    os.makedirs(objdir, exist_ok=True)
    objs = []
    for src in CORE_SOURCES:
        obj = os.path.join(objdir, src[:-2] + ".o")
        cmd = [cc, *flags, "-I" + LIB, "-c", os.path.join(LIB, src), "-o", obj]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"compiling the core for the binding failed:\n{' '.join(cmd)}\n"
                               f"{p.stderr}")
        objs.append(obj)
    return objs


CDEF = r"""
typedef struct { int64_t utime; double roll; double pitch; double rate[3]; } aidnav_attitude_in_t;
typedef struct { int64_t utime; double heading; } aidnav_heading_in_t;
typedef struct { int64_t utime; double velocity[3]; int bottom_lock; } aidnav_dvl_in_t;
typedef struct { int64_t utime; double depth; } aidnav_depth_in_t;
typedef struct { int64_t utime; double latitude; double longitude; double depth;
                 double slant_range; double sigma_north; double sigma_east; } aidnav_fix_in_t;
typedef struct {
    int used_for_init; int accepted; int recovery; double nis; double threshold;
    double innovation[2]; double sigma[2]; double innovation_cov[3];
} aidnav_fix_result_t;
typedef struct { int used; double innovation; double innovation_var; } aidnav_heading_result_t;
typedef struct {
    uint64_t attitude, heading, dvl, depth, fix;
    uint64_t fixes_used, fixes_rejected, gate_recoveries;
    uint64_t headings_used;
    uint64_t steps;
    uint64_t inflations;
    uint64_t gaps;
    double gap_time;
    double gap_longest;
    double nolock_time;
    int consecutive_rejections;
} aidnav_counters_t;
typedef struct { ...; } aidnav_config_t;
typedef struct { aidnav_config_t nav; int fix_step_split; ...; } smooth_config_t;

const char *aidnav_status_str(int s);
void smooth_config_default(smooth_config_t *c);
int smooth_config_load(smooth_config_t *c, const char *path, char *err, size_t errlen);
int smooth_config_check(const smooth_config_t *c, const char *what, char *err, size_t errlen);
int smooth_config_set(smooth_config_t *c, const char *section, const char *key,
                      const char *value, char *err, size_t errlen);
int smooth_config_key(size_t i, const char **section, const char **key, const char **doc);
int smooth_config_key_range(size_t i, double *lo, double *hi);
uint64_t aidnav_config_hash(const aidnav_config_t *cfg);

typedef struct {
    int64_t utime;
    double north, east, latitude, longitude, heading;
    double sigma_north, sigma_east, cov_north_east, sigma_heading;
    double compass_error, gyro_error, fix_error_north, fix_error_east;
    double sigma_compass_error;
    double depth, roll, pitch;
    uint32_t flags;
    uint32_t segment;
    int32_t depth_known;
    int32_t reserved;
} bnd_epoch_t;
typedef struct {
    double heading, fix;
    uint64_t n_heading, n_fix;
    uint64_t n_fix_gated;
    uint64_t n_recoveries;
    uint64_t n_fix_init;
} bnd_loglik_t;
typedef struct {
    int finished, smoothed;
    uint32_t segment;
    size_t nep, nsm;
    uint64_t seg_steps;
    int smooth_in_place;
    bnd_loglik_t ll;
    ...;
} bnd_t;
typedef struct {
    const aidnav_attitude_in_t *attitude; size_t n_attitude;
    const aidnav_depth_in_t *depth; size_t n_depth;
    const aidnav_dvl_in_t *dvl; size_t n_dvl;
    const aidnav_heading_in_t *heading; size_t n_heading;
    const aidnav_fix_in_t *fix; size_t n_fix;
} bnd_inputs_t;
typedef struct {
    int status; int kind; size_t index; uint64_t sample; uint64_t samples;
    uint64_t refused[5]; int first_refused_status[5]; size_t first_refused_index[5];
} bnd_run_t;

#define BND_E_NOMEM ...
#define BND_E_FILE ...
#define BND_E_UNSORTED ...
#define BND_E_STATE ...
#define BND_STORE_MEMORY ...
#define BND_STORE_FILE ...
#define BND_STORE_SINK ...
#define AIDNAV_RECORD_SIZE ...

const char *bnd_status_str(int st);
int bnd_init(bnd_t *b, const aidnav_config_t *cfg, int store_kind, const char *path,
             int keep_epochs);
void bnd_free(bnd_t *b);
int bnd_attitude(bnd_t *b, const aidnav_attitude_in_t *s);
int bnd_depth(bnd_t *b, const aidnav_depth_in_t *s);
int bnd_dvl(bnd_t *b, const aidnav_dvl_in_t *s);
int bnd_heading(bnd_t *b, const aidnav_heading_in_t *s, aidnav_heading_result_t *res);
int bnd_fix(bnd_t *b, const aidnav_fix_in_t *s, aidnav_fix_result_t *res);
int bnd_finish(bnd_t *b);
int bnd_smooth(bnd_t *b);
int bnd_next_segment(bnd_t *b, int smooth);
void bnd_counters(const bnd_t *b, aidnav_counters_t *out);
int bnd_run(bnd_t *b, const bnd_inputs_t *in, int smooth, int skip_errors, bnd_run_t *out);
bnd_epoch_t *bnd_take_filtered(bnd_t *b, size_t *n);
bnd_epoch_t *bnd_take_smoothed(bnd_t *b, size_t *n);
void bnd_release(void *p);
const bnd_epoch_t *bnd_epochs(const bnd_t *b, int smoothed, size_t *n);
int bnd_last_epoch(const bnd_t *b, bnd_epoch_t *out);
long bnd_config_ini(const smooth_config_t *c, char *buf, size_t n);

/* the generic filter, for what Python hands it directly (P0 from numpy) */
typedef struct { int n; double x[8]; double P[8][8]; } lkf_t;
int lkf_init(lkf_t *kf, int n, const double *x0, const double *P0);
const char *lkf_status_str(int s);
#define LKF_E_ASYMMETRIC ...
#define LKF_E_NOT_PD ...
#define LKF_E_NONFINITE ...
#define LKF_E_ARG ...
static const double LKF_SYM_TOL;
"""


def make_builder(objdir):
    ffi = FFI()
    ffi.cdef(CDEF)
    ffi.set_source(
        "aidnav._core",
        '#include "binding.h"\n',
        sources=[os.path.join(HERE, "binding.c"), os.path.join(COMMON, "smooth_config.c")],
        include_dirs=[LIB, COMMON, HERE],
        define_macros=[("_GNU_SOURCE", None)],
        extra_compile_args=["-std=c11", "-O2", PREFIX_MAP],
        extra_objects=compile_core(objdir),
        libraries=["inih", "m"],
    )
    return ffi


# setup.py (cffi_modules) takes this; the objects go under the checkout's
# build/ as setuptools' own scratch does (setup.py).
if __name__ != "__main__":
    ffibuilder = make_builder(os.path.join(ROOT, "build", "pybuild", "core-pic"))


def main(argv):
    if len(argv) != 1:
        print("usage: build_ffi.py OUTDIR   (writes OUTDIR/aidnav/_core*.so)", file=sys.stderr)
        return 2
    out = os.path.abspath(argv[0])
    tmp = os.path.join(out, "tmp")
    ffi = make_builder(os.path.join(tmp, "core-pic"))
    so = ffi.compile(tmpdir=tmp, verbose=False)
    os.makedirs(os.path.join(out, "aidnav"), exist_ok=True)
    dest = os.path.join(out, "aidnav", os.path.basename(so))
    os.replace(so, dest)
    print(f"built {os.path.relpath(dest)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
