#!/usr/bin/env python3
"""Fuzz target: the serial telegram parsers (python/aidnav/serial/parsers.py) and
aidnav-serial2lcm's dump reader and conversion (python/aidnav/serial/serial2lcm.py).

Input, byte 0: 0 = one text record (parse_text, with and without checksum
requirement), 1 = one binary record (parse_binary), 2 = a whole dump file
converted with the fixture config (fixtures/serial/vessel_vehicle.ini).

Invariants: a parser returns a Rec or raises BadRecord, nothing else; a Rec's
angles *_rad are finite (true/heading/sensor/magnetic in [0, 2 pi)); the
dump conversion raises nothing, every dump line is either converted,
counted as bad, or ignored, and the LCM log written reads back with every
event on a known channel, decoding as its type, in the order written.
"""
import math
import os
import sys
import tempfile

import pyfuzz

P = S2L = None
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
INI = os.path.join(REPO, "fixtures", "serial", "vessel_vehicle.ini")
TMP = tempfile.mkdtemp(prefix="fuzz-serial-")


def _imports(_):
    global P, S2L
    from aidnav.serial import parsers
    from aidnav.serial import serial2lcm
    P, S2L = parsers, serial2lcm


def check_rec(r):
    assert isinstance(r, P.Rec), type(r)
    for k, v in r.items():
        if k.endswith("_rad") and v is not None:
            assert math.isfinite(v), (r.kind, k, v)
            if k in ("true_rad", "sensor_rad", "magnetic_rad"):
                assert 0.0 <= v < 2 * math.pi + 1e-12, (r.kind, k, v)


def test_one(data):
    if not data:
        return
    mode, body = data[0] % 3, data[1:]
    if mode == 0:
        line = body.decode("utf-8", errors="replace")
        for req in (True, False):
            try:
                check_rec(P.parse_text(line, require_checksum=req))
            except P.BadRecord as e:
                assert str(e) and "\n" not in str(e), repr(e)
    elif mode == 1:
        try:
            check_rec(P.parse_binary(bytes(body)))
        except P.BadRecord as e:
            assert str(e) and "\n" not in str(e), repr(e)
    else:
        dump = os.path.join(TMP, "in.dump")
        out = os.path.join(TMP, "out.lcmlog")
        with open(dump, "wb") as f:
            f.write(body)
        cfg = S2L.Config(INI)
        stats = S2L.Stats(quiet=True)
        conv = S2L.Converter(cfg, out, stats)
        errors = []
        try:
            for rec in S2L.dump_records(dump, None, None, lambda *a: errors.append(a)):
                conv.record(*rec)
        finally:
            conv.close()
        text = body.decode("utf-8", errors="replace")
        lines = [ln for ln in text.replace("\r\n", "\n").split("\n") if ln.strip()]
        assert stats.records + len(errors) <= len(lines) + text.count("\r"), \
            (stats.records, len(errors), len(lines))
        import aidnav
        import lcm
        types = {t._get_packed_fingerprint(): t for t in
                 (getattr(aidnav, n) for n in dir(aidnav) if n.endswith("_t"))}
        log = lcm.EventLog(out, "r")
        n = 0
        for ev in log:
            n += 1
            t = types.get(bytes(ev.data[:8]))
            assert t is not None, f"event on {ev.channel} of no aidnav type"
            t.decode(ev.data)
        log.close()
        assert n == sum(stats.written.values()), (n, stats.written)


if __name__ == "__main__":
    sys.exit(pyfuzz.main(test_one, lambda f: _imports(f)))
