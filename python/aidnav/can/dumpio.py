"""CAN dump reading that survives bad records, and the writers and buses of the CAN tools.

python-can's LogReader generators stop at the first line they cannot parse
(candump -L, CSV) or skip it silently (TRC).  `read_dump` feeds the reader
through a line counter; when the reader raises, the bad line is reported
with its number and a fresh reader continues after it (with the file's
header lines replayed, so ASC/TRC keep their base and start time).
Binary formats (BLF) cannot be resynchronised: the error is reported with
the frame index and the rest of that file is lost (said so in the report).
Frames whose timestamp cannot be a bus time (time_problem: nan, inf, out of
int64 microseconds, before 2000) are bad records too.
"""
import datetime
import itertools
import logging
import os

import can

from aidnav.cli import time_problem

TEXT_SUFFIXES = {".log", ".asc", ".trc", ".csv"}
SUFFIXES = TEXT_SUFFIXES | {".blf", ".mf4", ".db"}


class _Lines:
    """A text file-like object over an iterator of lines, counting them."""

    def __init__(self, lines, first_lineno, name):
        self._it = iter(lines)
        self.lineno = first_lineno - 1
        self.name = name
        self.closed = False

    def __iter__(self):
        return self

    def __next__(self):
        line = next(self._it)
        self.lineno += 1
        return line

    def readline(self):
        try:
            return next(self)
        except StopIteration:
            return ""

    def read(self, *_):
        return "".join(self)

    def close(self):
        self.closed = True

    def reconfigure(self, **_):
        pass


class _WarnCounter(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.records = []

    def emit(self, record):
        self.records.append(record.getMessage())


def _reader(suffix, fileobj):
    if suffix == ".asc":
        return can.ASCReader(fileobj, relative_timestamp=False)
    if suffix == ".log":
        return can.CanutilsLogReader(fileobj)
    if suffix == ".csv":
        return can.CSVReader(fileobj)
    if suffix == ".trc":
        return can.TRCReader(fileobj)
    raise AssertionError(suffix)


def read_dump(path, on_error):
    """Yield (record_no, can.Message) from a dump; record_no is the line
    number for text formats and the frame index for binary ones.
    on_error(path, where, reason) is called for each bad record."""
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"{path}: unknown CAN dump format {suffix!r} "
                         f"(use one of {', '.join(sorted(SUFFIXES))})")
    if suffix not in TEXT_SUFFIXES:
        n = 0
        try:
            for msg in can.LogReader(path):
                n += 1
                bad = time_problem(msg.timestamp)
                if bad:
                    on_error(path, f"frame {n}", bad)
                    continue
                yield n, msg
        except Exception as e:
            on_error(path, f"frame {n + 1}", f"{type(e).__name__}: {e} (rest of file lost)")
        return
    warn = _WarnCounter()
    trc_log = logging.getLogger("can.io.trc")
    trc_log.addHandler(warn)
    try:
        with open(path, "r", newline=None, errors="replace") as f:
            header = []
            in_header = True
            src = _Lines(f, 1, path)
            replay = []
            last_fail = None
            while True:
                lines = _Lines(itertools.chain(replay, src), src.lineno + 1 - len(replay), path)
                reader = _reader(suffix, lines)
                try:
                    for msg in reader:
                        if in_header:
                            in_header = False
                            # lines before the first frame are the header
                            header = _header_of(path, suffix, src.lineno)
                        for w in warn.records:
                            on_error(path, f"line {src.lineno}", w)
                        warn.records.clear()
                        bad = time_problem(msg.timestamp)
                        if bad:
                            on_error(path, f"line {src.lineno}", bad)
                            continue
                        yield src.lineno, msg
                    for w in warn.records:
                        on_error(path, f"line {src.lineno}", w)
                    warn.records.clear()
                    return
                except Exception as e:
                    if last_fail == src.lineno:
                        on_error(path, f"line {src.lineno}",
                                 f"{type(e).__name__}: {e} (cannot resynchronise; rest of file lost)")
                        return
                    last_fail = src.lineno
                    on_error(path, f"line {src.lineno}", f"{type(e).__name__}: {e}")
                    if in_header:
                        header = _header_of(path, suffix, src.lineno - 1)
                    replay = header
    finally:
        trc_log.removeHandler(warn)


def _header_of(path, suffix, upto):
    """The header lines of a text dump (before line `upto`) to replay."""
    if suffix == ".log":
        return []
    out = []
    with open(path, "r", errors="replace") as f:
        for i, line in enumerate(f, 1):
            if i >= upto:
                break
            s = line.strip()
            if suffix == ".csv":
                if i == 1:
                    out.append(line)
                break
            if suffix == ".trc" and s.startswith(";"):
                out.append(line)
            elif suffix == ".asc" and (s.lower().startswith(("date", "base", "internal",
                                                              "no internal", "begin", "//"))):
                out.append(line)
    return out


class PaddedASCWriter(can.ASCWriter):
    """Two fixes to python-can 4.6.1's ASCWriter:

    * it writes the milliseconds of its date lines without zero padding
      ("20.7" for 20.007 s), so a reader puts every frame up to 0.99 s
      late: this writer pads them to 3 digits;
    * it writes the `date` header line when the file is opened, with the
      time of *writing* (datetime.now()); readers that take the recording
      date from it (can-utils' asc2log, python-can's ASCReader for
      absolute times) then put the mission on the day of the conversion.
      This writer holds the header back until the first frame and writes
      that frame's time, the same as its `Begin Triggerblock` line.  A file
      without any frame gets the time of closing (there is nothing to date).

    (ASC dates are local time and stored to the millisecond: bus times
    come back within 1 ms, in the same time zone.)"""

    def __init__(self, file, channel=1):
        # the parent's __init__ writes the header with now(): open the file
        # as it does, but leave the header to the first frame
        can.io.generic.TextIOMessageWriter.__init__(self, file, mode="w")
        self.channel = channel
        self.header_written = False
        self.last_timestamp = 0.0
        self.started = 0.0
        self.date_written = False

    def _write_date(self, timestamp):
        if not self.date_written:
            self.date_written = True
            dt = datetime.datetime.fromtimestamp(timestamp) if timestamp is not None \
                else datetime.datetime.now()
            self.file.write(f"date {self._format_header_datetime(dt)}\n")
            self.file.write("base hex  timestamps absolute\n")
            self.file.write("internal events logged\n")

    def log_event(self, message, timestamp=None):
        if message and not self.header_written:
            self._write_date(timestamp or 0.0)
        super().log_event(message, timestamp)

    def stop(self):
        if not self.file.closed:
            self._write_date(None)
        super().stop()

    def _format_header_datetime(self, dt):
        return dt.strftime(self.FORMAT_DATE.format(f"{dt.microsecond // 1000:03d}"))


def open_writer(path):
    """A python-can writer for `path` by suffix (ASC with the padding fix)."""
    if os.path.splitext(str(path))[1].lower() == ".asc":
        return PaddedASCWriter(str(path))
    return can.Logger(str(path))


def open_bus(interface, channel, bitrate=None, hop_limit=None, receive=False):
    """A live python-can bus, as both CAN tools open it: `bitrate` when given,
    `hop_limit` on udp_multicast (0 keeps it on the host), and, for a
    receiver on the virtual bus, the sender's timestamps kept.  Raises what
    can.Bus raises; the caller reports it in one line."""
    kw = {}
    if bitrate:
        kw["bitrate"] = bitrate
    if receive and interface == "virtual":
        kw["preserve_timestamps"] = True
    if interface == "udp_multicast":
        kw["hop_limit"] = hop_limit
    return can.Bus(interface=interface, channel=channel, **kw)
