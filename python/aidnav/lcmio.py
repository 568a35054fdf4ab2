"""LCM event logs read with the project's resynchronising rules (src/common/lcmlog.h):
a corrupt header or truncated event is reported and skipped, never the rest
of the log.  Depends on the standard library only.
"""
import struct


LCM_SYNC = b"\xed\xa1\xda\x01"


def read_lcm_log(path, on_error=None):
    """Yield (eventnum, timestamp_us, channel, data) from an LCM event log.

    Unlike lcm.EventLog iteration (which stops at the first bad spot), a
    corrupt header or truncated event is reported via on_error(path,
    "byte OFFSET", reason) and reading resumes at the next sync word."""
    with open(path, "rb") as f:
        buf = f.read()
    pos, n = 0, len(buf)
    while pos < n:
        if buf[pos:pos + 4] != LCM_SYNC or pos + 28 > n:
            nxt = buf.find(LCM_SYNC, pos + 1)
            if on_error:
                on_error(path, f"byte {pos}", "bad LCM event header"
                         + (f", skipped {nxt - pos} bytes" if nxt > 0 else ", rest of file lost"))
            if nxt < 0:
                return
            pos = nxt
            continue
        eventnum, ts, clen, dlen = struct.unpack(">qqII", buf[pos + 4:pos + 28])
        end = pos + 28 + clen + dlen
        if clen > 256 or end > n:
            nxt = buf.find(LCM_SYNC, pos + 1)
            if on_error:
                on_error(path, f"byte {pos}", "truncated or corrupt LCM event"
                         + (f", skipped {nxt - pos} bytes" if nxt > 0 else ", rest of file lost"))
            if nxt < 0:
                return
            pos = nxt
            continue
        chan = buf[pos + 28:pos + 28 + clen].decode("utf-8", "replace")
        yield eventnum, ts, chan, buf[pos + 28 + clen:end]
        pos = end
