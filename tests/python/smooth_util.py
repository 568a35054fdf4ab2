"""Helpers of the aidnav-smooth tests: run the tool, read and write LCM logs
with the Python lcm module, build small missions, damage logs."""
import os
import pathlib
import random
import struct
import subprocess

import lcm

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = pathlib.Path(os.environ.get("AIDNAV_BIN", ROOT / "build" / "bin"))
SMOOTH = BIN / "aidnav-smooth"
SIM = BIN / "aidnav-sim"
LCMDUMP = pathlib.Path(os.environ.get("AIDNAV_LCMDUMP", ROOT / "build" / "tests" / "aidnav-lcmdump"))
FIXTURE = ROOT / "fixtures" / "mission-small"
SYNC = 0xEDA1DA01


def run(args, check=False, **kw):
    p = subprocess.run([str(a) for a in args], capture_output=True, text=True, **kw)
    if check and p.returncode != 0:
        raise AssertionError(f"{args} exited {p.returncode}: {p.stderr}")
    return p


def smooth(*args, check=True):
    return run([SMOOTH, *args], check=check)


def events(path):
    """Every event of a log as (channel, timestamp, data), via lcm.EventLog."""
    return [(e.channel, e.timestamp, e.data) for e in lcm.EventLog(str(path))]


def write_log(path, evs):
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for ch, ts, data in evs:
        log.write_event(ts, ch, data)
    log.close()


def channel_data(path, channel):
    return [d for ch, _, d in events(path) if ch == channel]


def encode_event(ch, data, eventnum=0, ts=0):
    """One event in the LCM log format (big-endian header)."""
    c = ch.encode()
    return struct.pack(">IqqII", SYNC, eventnum, ts, len(c), len(data)) + c + data


def event_spans(path):
    """[(offset, length, channel)] of every event of a clean log."""
    b = pathlib.Path(path).read_bytes()
    out, off = [], 0
    while off < len(b):
        sync, _, _, cl, dl = struct.unpack_from(">IqqII", b, off)
        assert sync == SYNC
        n = 28 + cl + dl
        out.append((off, n, b[off + 28:off + 28 + cl].decode()))
        off += n
    return out


def dump(path):
    p = run([LCMDUMP, path], check=True)
    return p.stdout.splitlines()


def sim(out, duration=120, seed=1, vessel=None, extra=()):
    args = [SIM, "--scenario", "paper", "--seed", seed, "--duration", duration, "-o", out, "--quiet"]
    if vessel:
        args += ["--vessel-log", vessel]
    run([*args, *extra], check=True)


def shuffle_within(evs, window_us, seed):
    """Reorder events by a random delay of up to window_us (stable, seeded)."""
    rng = random.Random(seed)
    keyed = [(ts + rng.randrange(window_us), i, (ch, ts, d)) for i, (ch, ts, d) in enumerate(evs)]
    keyed.sort()
    return [e for _, _, e in keyed]
