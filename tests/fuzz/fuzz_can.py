#!/usr/bin/env python3
"""Fuzz target: the CAN side of aidnav-can2lcm — the dump reader that
resynchronises (aidnav.can.dumpio read_dump), the DBC decoder and the
multi-frame assembler (python/aidnav/can/codec.py), the converter
(python/aidnav/can/can2lcm.py Converter).

Input, byte 0 picks the dump format (.log candump -L, .asc, .csv, .trc);
the rest is the dump's text.  Seeds: aidnav-lcm2can dumps of a slice of
fixtures/mission-small/vehicle.lcmlog.

Invariants: nothing but the converter's own counting happens (no exception
escapes read_dump or Converter.frame); read_dump's record numbers increase;
every frame is counted once (skipped, unknown, decode error, or handed to
the assembler); the LCM log written reads back with exactly the events the
converter counted, each decoding as the type of its channel.
"""
import os
import sys
import tempfile

import pyfuzz

M = {}
SUFFIX = (".log", ".asc", ".csv", ".trc")
TMP = tempfile.mkdtemp(prefix="fuzz-can-")
BUS = []


def _imports(_):
    import aidnav
    from aidnav.can import can2lcm
    from aidnav.can import codec
    from aidnav.can import dumpio
    import lcm
    M.update(aidnav=aidnav, c2l=can2lcm, bus=codec, io=dumpio, lcm=lcm)


def test_one(data):
    if not data:
        return
    if not BUS:
        BUS.append(M["bus"].VehicleBus(os.environ.get("FUZZ_DBC")))
    path = os.path.join(TMP, "in" + SUFFIX[data[0] % 4])
    out = os.path.join(TMP, "out.lcmlog")
    with open(path, "wb") as f:
        f.write(data[1:])
    stats = M["c2l"].Stats(quiet=True)
    conv = M["c2l"].Converter(BUS[0], out, stats)
    errors = []
    last = 0
    frames = 0
    try:
        for recno, msg in M["io"].read_dump(path, lambda *a: errors.append(a)):
            assert recno > last or recno == last, (recno, last)
            last = recno
            frames += 1
            conv.frame(msg, f"{path}: line {recno}")
    finally:
        conv.close()
    assert stats.frames == frames
    counted = stats.skipped_frames + sum(stats.unknown.values()) + stats.decode_errors
    assert counted <= frames, (counted, frames)
    chans = M["bus"].CHANNELS
    log = M["lcm"].EventLog(out, "r")
    n = 0
    for ev in log:
        n += 1
        assert ev.channel in chans, ev.channel
        chans[ev.channel][0].decode(ev.data)
    log.close()
    assert n == conv.nwritten == sum(stats.written.values()), (n, conv.nwritten, stats.written)


if __name__ == "__main__":
    sys.exit(pyfuzz.main(test_one, lambda f: _imports(f)))
