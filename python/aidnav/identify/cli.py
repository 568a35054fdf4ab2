"""aidnav-identify: sensor error models for the aidnav filter, identified from data.

    aidnav-identify allan LOG --sensor compass|gyro|fix|dvl[,...] [--reference ...]
                    [--config F] [-o OUT.ini] [--figure F.png] [--json F]
    aidnav-identify mission LOG... [--params KEY,...] [--config F] [-o OUT.ini]
                    [--truth KEY=V,...] [--scheduler ADDR] [--workers N]

`allan`: the Allan deviation of a static record's sensor error, the fit of
white noise + first-order Gauss-Markov with 95 % intervals (parametric
bootstrap), the checks that the record is static, and the INI keys it
implies.  `mission`: maximum-likelihood estimates of error-model keys from
missions (the binding's innovation log-likelihood, several missions
jointly, on Dask when there are several: mission_cli.py).
docs/IDENTIFY.md: the procedure on a real vehicle.
"""
from __future__ import annotations

import argparse
import configparser
import json
import math
import os
import subprocess
import sys

from aidnav import cli
from aidnav.cli import CliError

PROG = "aidnav-identify"

EPILOG = """\
sensors (--sensor, comma-separated or repeated; each needs its channel):
  compass  HEADING: error = heading + declination - the known true heading
           (--reference DEG; else the record's mean); keys compass_white_sigma_deg,
           compass_colored_sigma_deg, compass_colored_tau_s, compass_interval_s
  gyro     ATTITUDE: the heading rate at rest (docs/MODEL.md §3, earth rate removed;
           latitude from --latitude or the fixes, heading from --reference DEG or the
           compass); averaged to <= 10 Hz; keys gyro_arw_deg_sqrt_h,
           gyro_colored_sigma_deg_h, gyro_colored_tau_s
  fix      POSITION_FIX: metres from the surveyed transponder (--reference LAT,LON;
           else the record's mean), both axes; keys fix_colored_sigma_m,
           fix_colored_tau_s and [navigator] fix_white_a_m (k kept: --fix-k or the
           config's fix_white_k)
  dvl      DVL: body velocity at rest, bottom-locked samples (white only: the filter
           has no colored DVL state); keys dvl_white_sigma_m_s, dvl_interval_s

exit status: 0 done; 1 bad input (a log without the channel a sensor needs, a
record that is not static or not continuous, an unreadable file): one line on
stderr; 2 bad usage; 4 done, but a parameter was not identifiable from the
record (said in the summary; the INI keeps the configured value for it).
"""


def _reference(text):
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number or LAT,LON: {text!r}")
    if not vals or len(vals) > 2 or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"expected DEG or LAT,LON, got {text!r}")
    return vals


def build_parser():
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="mode", metavar="MODE")
    a = sub.add_parser("allan", help="Allan deviation fit of a static record",
                       description="White noise + first-order Gauss-Markov fitted to the Allan "
                                   "deviation of a static record's sensor error.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    a.add_argument("log", metavar="LOG", help="the static record (LCM event log)")
    a.add_argument("--sensor", action="append", required=True, metavar="NAME",
                   help="compass, gyro, fix or dvl (comma-separated or repeated)")
    a.add_argument("--reference", type=_reference, action="append", default=[], metavar="DEG|LAT,LON",
                   help="compass/gyro: the known true heading DEG; fix: the surveyed transponder "
                        "position LAT,LON in degrees (default: the record's mean); give both "
                        "kinds (the option twice) when analysing several sensors")
    a.add_argument("--declination", type=float, metavar="DEG",
                   help="magnetic declination, east positive (default: the config's declination_deg)")
    a.add_argument("--latitude", type=float, metavar="DEG",
                   help="gyro: latitude for the earth rate (default: the mean of the fixes)")
    a.add_argument("--fix-k", type=float, metavar="K",
                   help="fix: the slant-range coefficient k kept when a is derived "
                        "(default: the config's fix_white_k)")
    a.add_argument("--config", metavar="F", help="an aidnav-smooth INI file to start from")
    a.add_argument("-o", "--output", metavar="OUT.ini",
                   help="write a complete INI (aidnav-smooth --print-config [--config F] with "
                        "the identified keys replaced), usable by aidnav-smooth and aidnav-navd")
    a.add_argument("--figure", metavar="F",
                   help="the Allan deviation figure (format by suffix); with several sensors "
                        "F's name gets -SENSOR before the suffix")
    a.add_argument("--json", metavar="F", help="every number of the analysis as JSON")
    a.add_argument("--bootstrap", type=int, default=40, metavar="N",
                   help="records simulated from the fit for the intervals and the static check "
                        "(default 40)")
    a.add_argument("--seed", type=int, default=1, help="seed of the bootstrap (default 1)")
    a.add_argument("--quiet", action="store_true", help="no progress on stderr")
    from aidnav.identify import mission_cli
    mission_cli.add_parser(sub, argparse.RawDescriptionHelpFormatter)
    return p


def smooth_config(path):
    """The complete, normalised INI text of aidnav-smooth --print-config
    [--config path] (aidnav-smooth checks the file: the one table of keys)."""
    smooth = cli.tool_path("aidnav-smooth")
    args = [smooth] + (["--config", str(path)] if path else []) + ["--print-config"]
    try:
        p = subprocess.run(args, capture_output=True, text=True)
    except OSError as e:
        raise CliError(f"cannot run {smooth}: {e.strerror}") from None
    if p.returncode != 0:
        msg = (p.stderr.strip().splitlines() or ["(no message)"])[0]
        raise CliError(msg.removeprefix("aidnav-smooth: "))
    return p.stdout


def parse_ini(text):
    cp = configparser.ConfigParser(inline_comment_prefixes=(";", "#"), comment_prefixes=(";", "#"))
    cp.read_string(text)
    return cp


def replace_keys(text, ini):
    """The --print-config text with the identified keys' values replaced
    (each with its comment line before it)."""
    want = {(s, k): (v, c) for s, k, v, c in ini}
    out, sec = [], None
    done = set()
    for line in text.splitlines():
        st = line.strip()
        if st.startswith("[") and st.endswith("]"):
            sec = st[1:-1]
        elif "=" in st and not st.startswith((";", "#")):
            key = st.split("=", 1)[0].strip()
            if (sec, key) in want:
                v, c = want[(sec, key)]
                out.append(f"; {c}")
                out.append(f"{key} = {v}")
                done.add((sec, key))
                continue
        out.append(line)
    missing = set(want) - done
    if missing:
        raise CliError("aidnav-smooth --print-config lacks the keys "
                       + ", ".join(f"[{s}] {k}" for s, k in sorted(missing)))
    return "\n".join(out) + "\n"


def fig_name(base, sensor, several):
    if not several:
        return base
    stem, suf = os.path.splitext(base)
    return f"{stem}-{sensor}{suf}"


def allan_main(args):
    from aidnav.identify import allan
    sensors = []
    for s in args.sensor:
        for x in s.split(","):
            x = x.strip()
            if x not in allan.SENSORS:
                raise CliError(f"--sensor {x!r}: unknown sensor (known: {', '.join(allan.SENSORS)})",
                               cli.EXIT_USAGE)
            if x not in sensors:
                sensors.append(x)
    if args.bootstrap < 10:
        raise CliError("--bootstrap N: at least 10", cli.EXIT_USAGE)
    refs = {1: None, 2: None}
    for r in args.reference:
        if refs[len(r)] is not None:
            raise CliError("--reference: " + ("a heading" if len(r) == 1 else "a position")
                           + " given twice", cli.EXIT_USAGE)
        refs[len(r)] = r
    if refs[1] is not None and not {"compass", "gyro"} & set(sensors):
        raise CliError("--reference DEG (a true heading) applies to --sensor compass or gyro", cli.EXIT_USAGE)
    if refs[2] is not None and "fix" not in sensors:
        raise CliError("--reference LAT,LON (a surveyed position) applies to --sensor fix", cli.EXIT_USAGE)
    several = len(sensors) > 1
    outs = [args.output, args.json] + ([fig_name(args.figure, s, several) for s in sensors]
                                       if args.figure else [])
    cli.refuse_overwrite([args.log, args.config], outs)
    pending = {}
    if args.output:
        pending["ini"] = cli.AtomicOutput(args.output)
    if args.json:
        pending["json"] = cli.AtomicOutput(args.json)
    figs = {}
    if args.figure:
        for s in sensors:
            figs[s] = cli.AtomicOutput(fig_name(args.figure, s, several))
    base = smooth_config(args.config)
    cfg = parse_ini(base)
    decl = args.declination if args.declination is not None else cfg.getfloat("navigator", "declination_deg")
    fix_k = args.fix_k if args.fix_k is not None else cfg.getfloat("navigator", "fix_white_k")
    show = sys.stderr.isatty() and not args.quiet

    def say(msg):
        if not args.quiet:
            print(f"{PROG}: {msg}", file=sys.stderr)

    say(f"reading {args.log}")
    data, damage = allan.read(args.log, sensors)
    results, ini = [], []
    for s in sensors:
        ser = allan.series(args.log, s, data, reference=refs[2] if s == "fix" else refs[1],
                           declination_deg=decl,
                           latitude_deg=args.latitude)
        say(f"{s}: {ser.y.shape[1]} samples; fitting, {args.bootstrap} bootstrap records")

        def prog(i, n, s=s):
            if show:
                sys.stderr.write(f"\r{PROG}: {s}: bootstrap {i}/{n}   ")
                if i == n:
                    sys.stderr.write("\n")
                sys.stderr.flush()
        r = allan.analyse(args.log, ser, reps=args.bootstrap, seed=args.seed, fix_k=fix_k, progress=prog)
        results.append(r)
        ini += r.ini
    print(f"{PROG} allan: {args.log}")
    if damage:
        print(f"  {len(damage)} damaged spans or refused messages left out; first: {damage[0]}")
    for r in results:
        print(allan.summary(args.log, r))
    print("; the INI keys it implies (aidnav-smooth / aidnav-navd --config)")
    sec = None
    for s_, k, v, c in sorted(ini, key=lambda x: (x[0] != "model", x[0])):
        if s_ != sec:
            print(f"[{s_}]")
            sec = s_
        print(f"{k} = {v}")
    if args.output:
        with open(pending["ini"].tmp, "w") as f:
            f.write(f"; aidnav-identify allan {args.log} --sensor {','.join(sensors)}\n")
            f.write(replace_keys(base, ini))
    if args.json:
        with open(pending["json"].tmp, "w") as f:
            json.dump(dict(log=args.log, damaged=damage, sensors=[allan.to_json(args.log, r) for r in results]),
                      f, indent=1, default=float)
            f.write("\n")
    for r in results:
        if r.sensor in figs:
            allan.figure(args.log, r, figs[r.sensor].tmp)
    for o in list(pending.values()) + list(figs.values()):
        o.commit()
    if any(r.not_identifiable for r in results):
        return 4
    return 0


def main(argv=None):
    p = build_parser()
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    if args.mode is None:
        p.error("a MODE is required: allan or mission")
    cli.install_signal_cleanup()
    if args.mode == "mission":
        from aidnav.identify import mission_cli
        return mission_cli.main(args)
    return allan_main(args)


def run():
    """Console-script entry point (pyproject.toml [project.scripts])."""
    sys.exit(cli.run_cli(PROG, main))


if __name__ == "__main__":
    run()
