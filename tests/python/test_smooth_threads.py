"""aidnav-smooth's speed work (issue 17) changes no result.  Its threads
(src/smooth/smooth_pipe.h): with --threads 2 (the default) and --threads 1 the
outputs are the same bytes and stderr is the same text in the same order,
whatever the input's faults, the merge's messages interleaved with the
navigator's, and a failing output.  The reader's fast path (lcmlog.c): the
same events and bad spans as the reader without it, on damaged logs."""
import os
import pathlib
import random
import subprocess

import pytest

from aidnav import attitude_t, heading_t, position_fix_t

from smooth_util import LCMDUMP, encode_event, event_spans, events, run, sim, write_log, SMOOTH

LCMDUMP_REF = pathlib.Path(os.environ.get("AIDNAV_LCMDUMP_REF", str(LCMDUMP) + "-ref"))


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    d = tmp_path_factory.mktemp("threads")
    sim(d / "m.lcmlog", duration=300, seed=4)
    return d / "m.lcmlog"


def run_both(tmp_path, logs, *extra):
    """Both thread counts on the same input: (returncode, stderr, {name: bytes})."""
    out = []
    for n in (1, 2):
        d = tmp_path / f"t{n}"
        d.mkdir(exist_ok=True)
        p = run([SMOOTH, *logs, "-o", d / "o.lcmlog", "--csv", d / "o.csv", "--sbet", d / "o.sbet",
                 "--summary-json", d / "s.json", "--threads", n, *extra])
        # the timing line differs between any two runs; the output paths by design
        err = [ln.replace(str(d), "D") for ln in p.stderr.splitlines() if " s (" not in ln]
        files = {f.name: f.read_bytes().replace(str(d).encode(), b"D")
                 for f in sorted(d.iterdir())}
        out.append((p.returncode, err, files))
    return out


def damaged(mission):
    """The mission with every kind of fault the reader, the merge and the
    navigator report, interleaved, and more messages close together than one
    chunk of the ring carries (SMOOTH_FEED_MSGS = 64)."""
    rng = random.Random(7)
    evs = events(mission)
    blob = []
    atts = [i for i, e in enumerate(evs) if e[0] == "ATTITUDE"]
    fixes = [i for i, e in enumerate(evs) if e[0] == "POSITION_FIX"]
    bad_roll = set(atts[2000:2050:10])           # refused by the navigator (roll out of range)
    ahead = {atts[3000]}                          # 30 days ahead: an implausible stamp
    wrong = {atts[4000], atts[4500]}              # another message type on ATTITUDE
    late = {fixes[40]}                            # 60 s late: dropped by the merge
    garbage_after = set(range(100, 300))          # 200 garbage spans in the first chunk
    # a garbage span after every event around the refused ones: the reader's
    # messages (printed a reorder window ahead of the samples) at every place
    # of the stream the navigator's come at
    garbage_after |= set(range(atts[1000], atts[4000]))
    for i, (ch, ts, data) in enumerate(evs):
        if i in bad_roll or i in ahead:
            a = attitude_t.decode(data)
            if i in bad_roll:
                a.roll_rad = 3.5
            else:
                a.utime += 30 * 86400 * 10**6
            data = a.encode()
        elif i in wrong:
            h = heading_t()
            h.utime = attitude_t.decode(data).utime
            data = h.encode()
        elif i in late:
            f = position_fix_t.decode(data)
            f.utime -= 60 * 10**6
            data = f.encode()
        blob.append(encode_event(ch, data, eventnum=i, ts=ts))
        if i in garbage_after:
            blob.append(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40))))
    return b"".join(blob)


def test_faulty_log_gives_the_same_bytes_and_messages_with_one_or_two_threads(mission, tmp_path):
    (tmp_path / "d.lcmlog").write_bytes(damaged(mission))
    (r1, e1, f1), (r2, e2, f2) = run_both(tmp_path, [tmp_path / "d.lcmlog"])
    assert r1 == 3, "\n".join(e1)
    # every kind of message is there, and interleaved as the one-thread run has them
    text = "\n".join(e1)
    for what in ("skipped", "refused by the navigator", "implausible time stamp",
                 "another message type", "reorder window"):
        assert what in text, what
    assert sum("skipped" in ln for ln in e1) > 64
    assert e2 == e1
    assert f2 == f1
    assert set(f1) >= {"o.lcmlog", "o.csv", "o.sbet", "s.json"}


def test_two_segments_and_fix_step_split_give_the_same_bytes(mission, tmp_path):
    # a 2-hour logging gap (longer than max_gap): two segments, the reader
    # running ahead while the first is smoothed; --fix-step split: two passes
    evs = events(mission)
    cut = len(evs) // 2
    gap = 2 * 3600 * 10**6
    moved = []
    for ch, ts, data in evs[cut:]:
        cls = {"ATTITUDE": attitude_t, "HEADING": heading_t, "POSITION_FIX": position_fix_t}.get(ch)
        if cls is None:
            from aidnav import depth_t, dvl_t
            cls = {"DEPTH": depth_t, "DVL": dvl_t}.get(ch)
        if cls is not None:
            m = cls.decode(data)
            m.utime += gap
            data = m.encode()
        moved.append((ch, ts + gap, data))
    write_log(tmp_path / "g.lcmlog", evs[:cut] + moved)
    (r1, e1, f1), (r2, e2, f2) = run_both(tmp_path, [tmp_path / "g.lcmlog"], "--fix-step", "split")
    assert r1 == 3 and "2 segments" in "\n".join(e1), "\n".join(e1)
    assert (r2, e2, f2) == (r1, e1, f1)


def test_read_error_and_bad_threads_value(mission, tmp_path):
    p = run([SMOOTH, mission, "-o", tmp_path / "o.lcmlog", "--threads", "3"])
    assert p.returncode == 2 and "--threads wants 1 or 2" in p.stderr
    # no input sample at all: the same one-line error either way
    (tmp_path / "junk.lcmlog").write_bytes(b"\x00" * 5000)
    errs = []
    for n in (1, 2):
        p = run([SMOOTH, tmp_path / "junk.lcmlog", "-o", tmp_path / f"o{n}.lcmlog", "--threads", n])
        assert p.returncode == 1 and not (tmp_path / f"o{n}.lcmlog").exists()
        errs.append(p.stderr)
    assert errs[0] == errs[1] and "contains no readable LCM event" in errs[0]


def test_write_error_in_the_backward_pass_fails_alike_and_leaves_nothing(mission, tmp_path):
    # a file-size limit the storage and side files stay under but the output
    # log does not: the output thread's write fails half-way through the
    # backward pass (SIGXFSZ ignored: write returns EFBIG)
    import resource
    import signal

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (1_200_000, 1_200_000))

    got = []
    for n in (1, 2):
        d = tmp_path / f"w{n}"
        d.mkdir()
        p = run([SMOOTH, mission, "-o", d / "o.lcmlog", "--csv", d / "o.csv", "--threads", n],
                preexec_fn=limit)
        assert p.returncode == 1, p.stderr
        assert list(d.iterdir()) == []
        got.append(p.stderr.replace(str(d), "D"))
    assert got[0] == got[1]
    assert "o.lcmlog.partial: write error" in got[0], got[0]


def test_reader_fast_path_reads_damaged_logs_as_the_reader_without_it(mission, tmp_path):
    clean = mission.read_bytes()
    spans = event_spans(mission)
    rng = random.Random(17)
    cases = []
    for n in (1, 10, 300):                     # random bit flips
        b = bytearray(clean)
        for bit in rng.sample(range(len(b) * 8), n):
            b[bit // 8] ^= 1 << (bit % 8)
        cases.append(bytes(b))
    b = bytearray(clean)                        # length fields: larger, smaller, huge
    for k, dl in ((300, 200), (900, 20), (1500, 0x01000000), (2100, 0)):
        b[spans[k][0] + 24:spans[k][0] + 28] = dl.to_bytes(4, "big")
    for k in (2500, 2700):                      # a length that lands on a later event
        dl = int.from_bytes(b[spans[k][0] + 24:spans[k][0] + 28], "big")
        dl += spans[k + 1][1] + spans[k + 2][1]
        b[spans[k][0] + 24:spans[k][0] + 28] = dl.to_bytes(4, "big")
    cases.append(bytes(b))
    out = bytearray()                           # garbage and false sync words between events
    for i, (off, n, _) in enumerate(spans):
        out += clean[off:off + n]
        if i % 97 == 5:
            out += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 60)))
        if i % 131 == 7:
            out += b"\xed\xa1\xda\x01" + bytes(rng.randrange(256) for _ in range(30))
    cases.append(bytes(out))
    cases.append(clean[:len(clean) // 2 + 13])  # cut inside an event
    for i, data in enumerate(cases):
        f = tmp_path / f"c{i}.lcmlog"
        f.write_bytes(data)
        fast = subprocess.run([str(LCMDUMP), str(f)], capture_output=True, text=True)
        ref = subprocess.run([str(LCMDUMP_REF), str(f)], capture_output=True, text=True)
        assert fast.returncode == ref.returncode == 0, (i, fast.stderr, ref.stderr)
        assert fast.stdout == ref.stdout, i
        if i >= 3:                              # the structural damage is seen
            assert "bad " in ref.stdout, i
        # and through a pipe (size unknown: no read-ahead, other rules)
        fast = subprocess.run([str(LCMDUMP), "/dev/stdin"], input=data, capture_output=True)
        ref = subprocess.run([str(LCMDUMP_REF), "/dev/stdin"], input=data, capture_output=True)
        assert fast.stdout == ref.stdout, i


def test_cross_cov_gives_the_same_rows_with_one_or_two_threads(tmp_path):
    # --picks/--cross-cov: its hook runs in the calling thread during the RTS
    # pass, on_smoothed in the output thread after it
    sim(tmp_path / "s.lcmlog", duration=900, seed=5,
        extra=("--scenario", "survey", "--objects", "6", "--picks", tmp_path / "picks.csv"))
    got = []
    for n in (1, 2):
        d = tmp_path / f"x{n}"
        d.mkdir()
        p = run([SMOOTH, tmp_path / "s.lcmlog", "-o", d / "o.lcmlog", "--csv", d / "o.csv",
                 "--picks", tmp_path / "picks.csv", "--cross-cov", d / "xc.csv",
                 "--cross-cov-min-separation", "0", "--threads", n])
        assert p.returncode in (0, 3), p.stderr
        rows = [ln for ln in (d / "xc.csv").read_text().splitlines() if not ln.startswith("#")]
        err = [ln.replace(str(d), "D") for ln in p.stderr.splitlines() if " s (" not in ln]
        got.append((p.returncode, err, rows, (d / "o.lcmlog").read_bytes(), (d / "o.csv").read_bytes()))
    assert len(got[0][2]) > 1, got[0][1]
    assert got[1] == got[0]



def test_side_file_cut_short_and_failing_outputs_fail_in_the_order_of_the_outputs(tmp_path):
    # --records over navd's records whose side file ends early.  The build
    # stage (side record, epochs: the calling thread) fails there, while the
    # emit stage (the output thread: without exports the log's encoding and
    # writes, with exports the exports) may still be far behind it.  The
    # failure reported is the first in the order of the outputs, as with one
    # thread: the side file's when it comes first; a write error of the log
    # (a file-size limit the store copy stays under: at the log's first 1 MB
    # write) or of the GeoJSON's vertices (their temporary on /dev/full: at
    # its first 4 kB) when that comes first, though the build met the end of
    # the side file before the emit reached the write
    import resource
    import signal

    import navd_util as u
    veh, ves = tmp_path / "m.lcmlog", tmp_path / "v.lcmlog"
    sim(veh, duration=240, seed=3, vessel=ves)
    u.merge_by_receive_time([str(veh), str(ves)], tmp_path / "in.lcmlog")
    r = run([SMOOTH.parent / "aidnav-navd", "--lcm-url", "memq://", "--replay", tmp_path / "in.lcmlog",
             "--speed", "100", "--record", tmp_path / "rec.lcmlog", "--summary", tmp_path / "n.json",
             "--records", tmp_path / "records"], timeout=300)
    assert r.returncode == 0, r.stderr
    store = (tmp_path / "records" / "nav.store").stat().st_size
    side = (tmp_path / "records" / "nav.side").read_bytes()
    rec = len(side) // 2400                     # 2400 epochs: 240 s at 10 Hz
    assert rec * 2400 == len(side)
    # 3 nav_t events per epoch of 199 B: the first 1 MB write after ~1756 epochs
    after_first_write = (1 << 20) // (3 * 199) + 50
    limit = store + 100_000
    assert store < limit < 1 << 20

    def limited():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    side_err = "record {}: cannot read the side file"
    cases = [  # (side records kept, output, file-size limit, the error)
        (1000, "log", False, side_err.format(1000)),
        (1000, "log", True, side_err.format(1000)),
        (after_first_write, "log", False, side_err.format(after_first_write)),
        (after_first_write, "log", True, "o.lcmlog.partial: write error: File too large"),
        (after_first_write, "csv", True, "o.lcmlog.partial: write error: File too large"),
        (20, "geojson", False, side_err.format(20)),
        (1000, "geojson", False, "o.geojson.partial: write error (its vertices): No space left on device"),
    ]
    for keep, out, fsize, want in cases:
        rd = tmp_path / f"r{keep}"
        if not rd.exists():
            rd.mkdir()
            for f in ("nav.store", "navd.ckpt"):
                (rd / f).write_bytes((tmp_path / "records" / f).read_bytes())
            (rd / "nav.side").write_bytes(side[:keep * rec])
        got = []
        for n in (1, 2):
            d = tmp_path / f"o{keep}-{out}-{int(fsize)}-{n}"
            d.mkdir()
            args = [SMOOTH, "--records", rd, "-o", d / "o.lcmlog", "--threads", n]
            if out == "csv":
                args += ["--csv", d / "o.csv"]
            if out == "geojson":
                (d / "o.geojson.partial.v").symlink_to("/dev/full")
                args += ["--csv", d / "o.csv", "--geojson", d / "o.geojson"]
            p = run(args, preexec_fn=limited if fsize else None)
            assert p.returncode == 1, p.stderr
            assert list(d.iterdir()) == []
            got.append(p.stderr.replace(str(d), "D"))
        assert got[0] == got[1], (keep, out, fsize)
        assert want in got[0] and len(got[0].splitlines()) == 1, (keep, out, fsize, got[0])


# ---- the forward pass's writer thread (smooth_pipe.h: the store's block
# flushes and the side records); with --threads 1 the same files are
# written by the filter thread itself ----------------------------------------

@pytest.fixture(scope="module")
def mission700(tmp_path_factory):
    """700 s, 7000 epochs: a storage file of five 512 KiB blocks (300-byte
    records), so the forward pass and the RTS pass write blocks back."""
    d = tmp_path_factory.mktemp("writer")
    sim(d / "m.lcmlog", duration=700, seed=4)
    return d / "m.lcmlog"


def run_limited(tmp_path, log, fsize, *extra):
    """Both thread counts under a file-size limit (SIGXFSZ ignored: write
    returns EFBIG): [(returncode, stderr with the directory as D, files)]."""
    import resource
    import signal

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    got = []
    for n in (1, 2):
        d = tmp_path / f"l{n}"
        d.mkdir()
        p = run([SMOOTH, log, "-o", d / "o.lcmlog", "--csv", d / "o.csv", "--threads", n, *extra],
                preexec_fn=limit)
        got.append((p.returncode, p.stderr.replace(str(d), "D"), sorted(f.name for f in d.iterdir())))
    return got


def test_kept_storage_and_side_files_are_the_same_bytes_with_the_writer_thread(mission700, tmp_path):
    (r1, e1, f1), (r2, e2, f2) = run_both(tmp_path, [mission700], "--keep-storage")
    assert r1 == 0, "\n".join(e1)
    assert {"o.lcmlog.store.tmp", "o.lcmlog.side.tmp"} <= set(f1)
    assert len(f1["o.lcmlog.store.tmp"]) == 256 + 7000 * 300 > 4 * 512 * 1024
    assert (r2, e2, f2) == (r1, e1, f1)


def test_side_file_write_error_through_the_writer_thread_fails_alike_and_leaves_nothing(mission, tmp_path):
    # 300 s: the side file (3000 x 264 B) passes the limit in the forward
    # pass; the writer's failure surfaces at the next side record (one
    # thread: at the flush before the backward pass), the same line
    (r1, e1, f1), (r2, e2, f2) = run_limited(tmp_path, mission, 300_000)
    assert r1 == r2 == 1 and f1 == f2 == []
    assert e1 == e2
    assert e2.strip() == "aidnav-smooth: D/o.lcmlog.side.tmp: write error: File too large"


def test_storage_write_error_in_the_rts_pass_names_the_file_and_record_alike(mission700, tmp_path):
    # the side file (1.85 MB) stays under the limit, the storage file's
    # last block (records 6988-6999, beyond 2 096 656 bytes) does not: its
    # write back in the RTS pass fails, in the writer thread with two threads
    (r1, e1, f1), (r2, e2, f2) = run_limited(tmp_path, mission700, 1_900_000)
    assert r1 == r2 == 1 and f1 == f2 == []
    assert e1 == e2
    assert e2.strip() == ("aidnav-smooth: smoothing: storage failure (D/o.lcmlog.store.tmp: "
                          "write failed at record 6988: File too large)")


def test_storage_write_error_in_the_forward_pass_fails_and_keep_storage_keeps_the_files(mission700, tmp_path):
    # the first block of the storage file passes the limit (its end is at
    # 524 356 bytes, the side file's first batch ends at 524 288): one thread
    # reports the storage file when it writes the block back; the writer
    # thread's error comes later, so the side file, which passes the limit a
    # little later, may be the one named.  Either way a storage write error,
    # exit 1, and --keep-storage keeps both files as before.
    for keep in ((), ("--keep-storage",)):
        t = tmp_path / ("k" if keep else "n")
        t.mkdir()
        got = run_limited(t, mission700, 524_320, *keep)
        assert got[0][1].strip() == ("aidnav-smooth: storage: D/o.lcmlog.store.tmp: write failed at "
                                     "record 0: File too large")
        for rc, err, files in got:
            assert rc == 1
            assert err.strip() in (got[0][1].strip(),
                                   "aidnav-smooth: D/o.lcmlog.side.tmp: write error: File too large")
            assert files == (["o.lcmlog.side.tmp", "o.lcmlog.store.tmp"] if keep else [])
