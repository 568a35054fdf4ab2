"""Command-line plumbing shared by every aidnav Python tool.

Exit codes, bad timestamps, outputs that never overwrite an input and are
committed all-or-nothing (AtomicOutput), SIGINT/SIGTERM cleanup, one-line
errors instead of tracebacks (run_cli), and where the C tools are (tool_path).
Depends on the standard library only.
"""
import os
import pathlib
import shutil
import sys

# Shared by aidnav-can2lcm, -lcm2can, -serial2lcm and -fixcombine (issue 11):
# exit codes, bad timestamps, outputs that never overwrite an input and are
# committed all-or-nothing.

EXIT_OK, EXIT_BAD_INPUT, EXIT_USAGE = 0, 1, 2
EXIT_STATUS_HELP = ("Exit status: 0 done; 1 bad input or path (one line on stderr naming the\n"
                    "file and the reason; no output is left at the output's name), including an\n"
                    "input without one good record; 2 bad usage, or an output that is one of\n"
                    "the inputs or another output (refused before anything is opened).")

# Bus and receive times are written as int64 microseconds.  Accepted: finite
# and within [2000-01-01, 2100-01-01) UTC; anything else (nan, inf, 1e308,
# (0) = 1970, a clock that was never set) is a bad record, counted and
# reported, never written.
TIME_MIN_S = 946_684_800.0
TIME_MAX_S = 4_102_444_800.0


class CliError(Exception):
    """A one-line error for the user; `code` is the exit status."""

    def __init__(self, msg, code=EXIT_BAD_INPUT):
        super().__init__(msg)
        self.code = code


def time_problem(t_s):
    """None when a unix time in seconds can be written, else the reason."""
    try:
        t = float(t_s)
    except (TypeError, ValueError, OverflowError):
        return f"timestamp {t_s!r} is not a number"
    if t != t or t in (float("inf"), float("-inf")):
        return f"timestamp {t_s!r} is not finite"
    if not TIME_MIN_S <= t < TIME_MAX_S:
        return (f"timestamp {t:.6g} s is outside 2000-01-01..2100-01-01 UTC"
                + (" (1970: the logger's clock was not set?)" if 0 <= t < TIME_MIN_S else ""))
    return None


def _same_file(a, b):
    if os.path.abspath(a) == os.path.abspath(b) or os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def refuse_overwrite(inputs, outputs):
    """Raise CliError (exit 2) when an output is (same path or same inode) an
    input or another output.  Call before opening anything for writing."""
    outs = [str(o) for o in outputs if o is not None]
    for i, o in enumerate(outs):
        for p in inputs:
            if p is not None and _same_file(o, str(p)):
                raise CliError(f"{o}: the output would overwrite the input {p}; "
                               "give another output name", EXIT_USAGE)
        for o2 in outs[:i]:
            if _same_file(o, o2):
                raise CliError(f"{o}: given as two outputs ({o2})", EXIT_USAGE)


_PENDING = set()


class AtomicOutput:
    """An output written to a temporary beside its target (same directory and
    suffix, so writers that pick the format by suffix still work) and renamed
    onto the target only by commit(); discard() (also on SIGINT/SIGTERM, see
    install_signal_cleanup) removes it.  A bad target fails here, before any
    input is read."""

    def __init__(self, target):
        self.target = str(target)
        if os.path.isdir(self.target):
            raise CliError(f"{self.target}: is a directory (give an output file name)")
        d, base = os.path.split(os.path.abspath(self.target))
        stem, suffix = os.path.splitext(base)
        if not os.path.isdir(d):
            raise CliError(f"{self.target}: no such directory {d}")
        self.tmp = os.path.join(d, f".{stem}.partial-{os.getpid()}{suffix}")
        try:
            open(self.tmp, "wb").close()
        except OSError as e:
            raise CliError(f"{self.target}: cannot write: {e.strerror}") from None
        _PENDING.add(self.tmp)

    def commit(self):
        try:
            os.replace(self.tmp, self.target)
        except OSError as e:
            self.discard()
            raise CliError(f"{self.target}: cannot write: {e.strerror}") from None
        _PENDING.discard(self.tmp)

    def discard(self):
        try:
            os.unlink(self.tmp)
        except FileNotFoundError:
            pass
        _PENDING.discard(self.tmp)


def discard_pending():
    for t in list(_PENDING):
        try:
            os.unlink(t)
        except OSError:
            pass
        _PENDING.discard(t)


def install_signal_cleanup():
    """SIGINT/SIGTERM during a file conversion: remove the temporaries and
    exit 130/143 (live recorders install their own stop handlers later)."""
    import signal

    def handler(sig, _frame):
        discard_pending()
        os._exit(128 + sig)
    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def run_cli(prog, main, argv=None):
    """Run main(argv) with one-line errors: CliError with its code, OSError
    and out-of-range values (exit 1) never a traceback; temporaries removed."""
    import struct
    try:
        return main(argv)
    except CliError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return e.code
    except OSError as e:
        where = e.filename if e.filename is not None else ""
        print(f"{prog}: {where}{': ' if where else ''}{e.strerror or e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (struct.error, OverflowError, UnicodeError) as e:
        print(f"{prog}: bad input: {type(e).__name__}: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; no output written", file=sys.stderr)
        return 130
    finally:
        discard_pending()


def positive_int(s):
    """argparse type: an integer >= 1 (aidnav-montecarlo --runs, --workers)."""
    import argparse
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {s!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1: {s}")
    return v


def tool_path(name):
    """Path of the aidnav program `name` (e.g. "aidnav-smooth"): $AIDNAV_BIN/name
    when AIDNAV_BIN is set; else the checkout's build/bin when this package
    runs from a checkout that has it; else the one on PATH; else the one
    installed beside this Python (bin/ of the venv or of PREFIX); else the
    bare name (so running it fails with "No such file" naming the program)."""
    env = os.environ.get("AIDNAV_BIN")
    if env:
        return str(pathlib.Path(env) / name)
    checkout = pathlib.Path(__file__).resolve().parents[2] / "build" / "bin" / name
    if checkout.exists():
        return str(checkout)
    found = shutil.which(name)
    if found:
        return found
    prefix = pathlib.Path(sys.prefix)          # a venv: PREFIX/lib/aidnav/venv (make install)
    for d in (prefix / "bin", prefix.parent.parent.parent / "bin"):
        if (d / name).exists():
            return str(d / name)
    return name
