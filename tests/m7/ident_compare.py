#!/usr/bin/env python3
"""Compare the bit-identity outputs of the host and the Cortex-M7
(tests/m7/ident.c) byte for byte.  For each mission: the forward records
(x[7], P upper triangle, user bytes u[3] float + word) and the smoothed
solutions (124-byte rows).  Identical: one pass.  Different: one failure,
naming the first differing record and field with both values and their
distance in ulps, and how many records/fields differ.

Usage: ident_compare.py [--tag=T] DIR RESULT_FILE MISSION...
T (default m7) names the outputs compared with the host's: T-fwd-*.bin etc.
(scalar: the host's core built with -DLKF_NO_VECTOR, lkf.c's scalar kernels
as the M7 runs them, without QEMU).  Writes RESULT_FILE as "passed N failed M" plus reason lines (the format of
tests/m7/run_m7.sh's .res files)."""
import math
import struct
import sys
from pathlib import Path

N = 7
STATE = ["p_N", "p_E", "psi", "b_g", "c_psi", "c_N", "c_E"]
FWD = ([(f"x[{i}]({STATE[i]})", "d") for i in range(N)]
       + [(f"P[{i}][{j}]", "d") for i in range(N) for j in range(i, N)]
       + [("u[0](dp_N)", "f"), ("u[1](dp_E)", "f"), ("u[2](dpsi_g)", "f"), ("word", "Q")])
SMO = ([("utime", "q")] + [(n, "d") for n in (
    "north", "east", "latitude", "longitude", "heading", "sigma_north", "sigma_east",
    "cov_north_east", "sigma_heading", "compass_error", "gyro_error", "fix_error_north",
    "fix_error_east", "sigma_compass_error")] + [("flags", "I")])


def ulps(a, b, code):
    if code not in "df":
        return None
    fmt, ifmt = ("<d", "<q") if code == "d" else ("<f", "<i")
    ia, ib = (struct.unpack(ifmt, struct.pack(fmt, v))[0] for v in (a, b))
    ia = ia if ia >= 0 else -(ia & ((1 << 63) - 1) if code == "d" else ia & ((1 << 31) - 1))
    ib = ib if ib >= 0 else -(ib & ((1 << 63) - 1) if code == "d" else ib & ((1 << 31) - 1))
    return abs(ia - ib)


TAG = "m7"


def compare(what, host, m7, layout):
    fmt = "<" + "".join(c for _, c in layout)
    size = struct.calcsize(fmt)
    if len(host) % size or len(m7) % size:
        return f"{what}: sizes {len(host)} / {len(m7)} B are not whole {size}-byte records"
    nh, nm = len(host) // size, len(m7) // size
    first = None
    nrec = nfield = 0
    worst = 0
    for k in range(min(nh, nm)):
        a = host[k * size:(k + 1) * size]
        b = m7[k * size:(k + 1) * size]
        if a == b:
            continue
        nrec += 1
        va, vb = struct.unpack(fmt, a), struct.unpack(fmt, b)
        for (name, code), x, y in zip(layout, va, vb):
            if struct.pack("<" + code, x) != struct.pack("<" + code, y):
                nfield += 1
                u = ulps(x, y, code)
                if u is not None and not (math.isnan(x) or math.isnan(y)):
                    worst = max(worst, u)
                if first is None:
                    first = (k, name, x, y, u)
    if nh != nm:
        return f"{what}: host has {nh} records, {TAG} {nm}" + (f"; first difference at record {first[0]}" if first else "")
    if first is None:
        return None
    k, name, x, y, u = first
    ustr = f", {u} ulp" if u is not None else ""
    return (f"{what}: first difference at record {k} field {name}: host {x!r} {TAG} {y!r}{ustr}; "
            f"{nrec} of {nh} records, {nfield} fields differ, worst {worst} ulp")


def main():
    global TAG
    args = sys.argv[1:]
    if args and args[0].startswith("--tag="):
        TAG = args.pop(0)[len("--tag="):]
    d, out, missions = Path(args[0]), Path(args[1]), args[2:]
    passed = failed = 0
    reasons = []
    for m in missions:
        for kind, layout in (("fwd", FWD), ("smo", SMO)):
            what = (f"ident{'' if TAG == 'm7' else '-' + TAG} {m} "
                    f"{'forward records' if kind == 'fwd' else 'smoothed solutions'}")
            ph, pm = d / f"host-{kind}-{m}.bin", d / f"{TAG}-{kind}-{m}.bin"
            if not ph.exists() or not pm.exists():
                failed += 1
                reasons.append(f"{what}: missing {ph if not ph.exists() else pm}")
                continue
            r = compare(what, ph.read_bytes(), pm.read_bytes(), layout)
            if r:
                failed += 1
                reasons.append(r)
            else:
                passed += 1
                print(f"{what}: identical ({ph.stat().st_size} B)")
        sh, sm = d / f"host-sum-{m}.txt", d / f"{TAG}-sum-{m}.txt"
        if sh.exists() and sm.exists() and sh.read_text() != sm.read_text():
            reasons.append(f"ident {m} counters: host '{sh.read_text().strip()}' {TAG} '{sm.read_text().strip()}'")
            failed += 1
    for r in reasons:
        print(r)
    out.write_text(f"passed {passed} failed {failed}\n" + "".join(r + "\n" for r in reasons))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
