"""aidnav-can2lcm / aidnav-lcm2can: DBC, every python-can dump format,
bad records, time unwrap, round trips, and a live udp_multicast bus inside
a private network namespace."""
import math
import os
import random
import shutil
import subprocess
import threading
import time

import can
import cantools
import lcm
import pytest

from canserial_util import BIN, DBC, REPO, decode, read_events, tool

import aidnav
from aidnav.can import dumpio
from aidnav.can.codec import VehicleBus, TimeSignal

FORMATS = ["log", "asc", "blf", "trc", "csv"]
T0 = 1_700_000_000_000_000  # us


def db():
    return cantools.database.load_file(DBC, strict=True)


def lsb(msg_name, sig_name):
    return db().get_message_by_name(msg_name).get_signal_by_name(sig_name).scale


def random_samples(n_mru=300, seed=1, t0=T0):
    """Truth values for each sensor, in SI, as the DBC may carry them."""
    rnd = random.Random(seed)
    s = []
    for i in range(n_mru):
        t = t0 + i * 10_000  # on the 1 ms SensorTime grid
        s.append(("ATTITUDE", t, dict(Roll=rnd.uniform(-3.1, 3.1), Pitch=rnd.uniform(-1.5, 1.5),
                                      RateX=rnd.uniform(-0.5, 0.5), RateY=rnd.uniform(-0.5, 0.5),
                                      RateZ=rnd.uniform(-0.5, 0.5))))
        if i % 5 == 0:
            s.append(("DVL", t + 1000, dict(VelX=rnd.uniform(-4, 4), VelY=rnd.uniform(-4, 4),
                                            VelZ=rnd.uniform(-4, 4), BottomLock=rnd.randint(0, 1))))
            s.append(("HEADING", t + 2000, dict(Heading=rnd.uniform(0, 2 * math.pi - 1e-3))))
            s.append(("DEPTH", t + 3000, dict(Depth=rnd.uniform(-1, 5000), PressureAbs=rnd.uniform(0, 5000))))
    return s


MSGS = {"ATTITUDE": ["MRU_ATTITUDE", "MRU_RATE_XY", "MRU_RATE_Z"], "DVL": ["DVL_VELOCITY"],
        "HEADING": ["COMPASS_HEADING"], "DEPTH": ["DEPTH_PRESSURE"]}


def encode_frames(samples, latency_us=7_000):
    d = db()
    frames = []
    for chan, t, vals in samples:
        for name in MSGS[chan]:
            m = d.get_message_by_name(name)
            v = {s.name: vals[s.name] for s in m.signals if s.name != "SensorTime"}
            v["SensorTime"] = (t // 1000) % (1 << 24)
            frames.append(can.Message(timestamp=(t + latency_us) / 1e6, arbitration_id=m.frame_id,
                                      is_extended_id=False, data=m.encode(v, strict=True),
                                      channel="can0"))
    frames.sort(key=lambda m: m.timestamp)
    return frames


def write(frames, path):
    # aidnav's writer: python-can's own ASCWriter misplaces sub-second start times
    with dumpio.open_writer(path) as lg:
        for f in frames:
            lg.on_message_received(f)


def check_values(samples, out_events, event_tol_us):
    lsbs = {("ATTITUDE", "Roll"): lsb("MRU_ATTITUDE", "Roll"),
            ("ATTITUDE", "Pitch"): lsb("MRU_ATTITUDE", "Pitch"),
            ("ATTITUDE", "RateX"): lsb("MRU_RATE_XY", "RateX"),
            ("DVL", "VelX"): lsb("DVL_VELOCITY", "VelX"),
            ("HEADING", "Heading"): lsb("COMPASS_HEADING", "Heading"),
            ("DEPTH", "Depth"): lsb("DEPTH_PRESSURE", "Depth")}
    for chan in MSGS:
        want = [(t, v) for c, t, v in samples if c == chan]
        got = decode(out_events, chan)
        assert len(got) == len(want), chan
        for (t, v), (ts, m) in zip(want, got):
            assert m.utime == t
            assert abs(ts - (t + 7_000)) <= event_tol_us
            if chan == "ATTITUDE":
                pairs = [(m.roll_rad, v["Roll"], lsbs[(chan, "Roll")]),
                         (m.pitch_rad, v["Pitch"], lsbs[(chan, "Pitch")])]
                pairs += [(m.rate_rad_s[k], v["Rate" + "XYZ"[k]], lsbs[(chan, "RateX")]) for k in range(3)]
            elif chan == "DVL":
                pairs = [(m.velocity_m_s[k], v["Vel" + "XYZ"[k]], lsbs[(chan, "VelX")]) for k in range(3)]
                assert m.bottom_lock == bool(v["BottomLock"])
            elif chan == "HEADING":
                pairs = [(m.heading_rad, v["Heading"], lsbs[(chan, "Heading")])]
            else:
                pairs = [(m.depth_m, v["Depth"], lsbs[(chan, "Depth")])]
            for got_v, want_v, q in pairs:
                # rounding to the nearest LSB: within half an LSB (+ float slack)
                assert abs(got_v - want_v) <= 0.5 * q * (1 + 1e-6), (chan, got_v, want_v, q)


def test_dbc_loads_strict_and_documents_every_signal_resolution():
    d = db()
    names = {m.name for m in d.messages}
    assert names == {"DVL_VELOCITY", "DEPTH_PRESSURE", "COMPASS_HEADING", "MRU_ATTITUDE",
                     "MRU_RATE_XY", "MRU_RATE_Z"}
    for m in d.messages:
        assert m.length == 8 and not m.is_extended_frame
        assert "SensorTime" in [s.name for s in m.signals]
        for s in m.signals:
            assert s.comment, f"{m.name}.{s.name} has no comment"
    # the resolutions keep the paper's accuracies (Table 1) at >= 10x finer
    assert lsb("DVL_VELOCITY", "VelX") <= 0.015 / 10
    assert lsb("MRU_ATTITUDE", "Roll") <= math.radians(0.07) / 10
    assert lsb("MRU_RATE_XY", "RateX") <= math.radians(10 / 3600) / 10
    assert lsb("COMPASS_HEADING", "Heading") <= math.radians(1.0) / 10
    assert lsb("DEPTH_PRESSURE", "Depth") <= 0.1 / 10
    doc = open(os.path.join(REPO, "docs", "CAN-SERIAL.md")).read()
    for m in d.messages:
        for s in m.signals:
            assert s.name in doc, f"{s.name} missing from docs/CAN-SERIAL.md"


@pytest.mark.parametrize("fmt", FORMATS)
def test_can2lcm_decodes_every_dump_format_within_half_an_lsb(tmp_path, fmt):
    samples = random_samples()
    dump = tmp_path / f"bus.{fmt}"
    write(encode_frames(samples), dump)
    out = tmp_path / "out.lcmlog"
    r = tool("can2lcm", dump, "-o", out)
    assert "decode errors 0" in r.stderr
    # ASC stores its start time to the millisecond: bus times shift < 1 ms
    check_values(samples, read_events(out), event_tol_us=1000 if fmt == "asc" else 0)


@pytest.mark.parametrize("fmt", FORMATS)
def test_lcm2can_can2lcm_round_trip_is_bit_identical(tmp_path, fmt):
    dump = tmp_path / "bus.log"
    write(encode_frames(random_samples(seed=2)), dump)
    first = tmp_path / "first.lcmlog"
    tool("can2lcm", dump, "-o", first)
    dump2 = tmp_path / f"again.{fmt}"
    tool("lcm2can", first, "-o", dump2)
    second = tmp_path / "second.lcmlog"
    tool("can2lcm", dump2, "-o", second)
    a, b = read_events(first), read_events(second)
    assert len(a) == len(b) > 0
    if fmt == "asc":
        # payloads identical; event times within the format's 1 ms start time
        assert [(c, d) for _, c, d in a] == [(c, d) for _, c, d in b]
        offs = {tb - ta for (ta, _, _), (tb, _, _) in zip(a, b)}
        assert len(offs) == 1 and abs(offs.pop()) < 1000
    else:
        assert a == b


def test_lcm2can_of_a_simulated_log_keeps_values_within_half_an_lsb(tmp_path):
    # an LCM log whose values are not on the DBC grid
    src = tmp_path / "sim.lcmlog"
    log = lcm.EventLog(str(src), "w", overwrite=True)
    rnd = random.Random(5)
    want = []
    for i in range(100):
        t = T0 + i * 10_000 + 123  # not on the 1 ms SensorTime grid
        a = aidnav.attitude_t(); a.utime = t; a.roll_rad = rnd.uniform(-1, 1)
        a.pitch_rad = rnd.uniform(-1, 1); a.rate_rad_s = [rnd.uniform(-.3, .3) for _ in range(3)]
        log.write_event(t, "ATTITUDE", a.encode()); want.append(a)
    d = aidnav.depth_t(); d.utime = T0; d.depth_m = 1234.5678
    log.write_event(T0, "DEPTH", d.encode())
    log.write_event(T0, "NAV_TRUTH", b"ignored")
    log.close()
    dump = tmp_path / "d.blf"
    tool("lcm2can", src, "-o", dump, "--bus-time", "utime", "--latency", "0.005")
    out = tmp_path / "o.lcmlog"
    tool("can2lcm", dump, "-o", out)
    got = [m for _, m in decode(read_events(out), "ATTITUDE")]
    assert len(got) == 100
    for g, w in zip(got, want):
        assert abs(g.utime - w.utime) <= 500          # 1 ms SensorTime grid
        assert abs(g.roll_rad - w.roll_rad) <= 0.5e-5 + 1e-12
        assert max(abs(x - y) for x, y in zip(g.rate_rad_s, w.rate_rad_s)) <= 0.5e-6 + 1e-12
    dep = [m for _, m in decode(read_events(out), "DEPTH")]
    assert abs(dep[0].depth_m - 1234.5678) <= 0.005 + 1e-9


def test_can2lcm_counts_bad_lines_unknown_ids_and_short_frames_and_keeps_the_rest(tmp_path):
    d = db()
    h = d.get_message_by_name("COMPASS_HEADING")
    good = []
    for i in range(6):
        t = T0 + i * 100_000
        good.append(f"({t / 1e6:.6f}) can0 130#"
                    + h.encode({"Heading": 0.1 * i, "SensorTime": (t // 1000) % (1 << 24)}).hex().upper())
    lines = [good[0], "garbage that is no candump line", good[1],
             f"({(T0 + 150_000) / 1e6:.6f}) can0 7FF#0102",         # unknown ID
             f"({(T0 + 160_000) / 1e6:.6f}) can0 130#0102",         # short frame
             good[2], f"({(T0 + 170_000) / 1e6:.6f}) can0 13Z#00",  # bad hex id
             good[3], "", good[4], good[5]]
    dump = tmp_path / "bad.log"
    dump.write_text("\n".join(lines) + "\n")
    out = tmp_path / "o.lcmlog"
    r = tool("can2lcm", dump, "-o", out)
    got = decode(read_events(out), "HEADING")
    assert [round(m.heading_rad, 4) for _, m in got] == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    assert "line 2" in r.stderr and "line 7" in r.stderr   # bad records named by line
    assert "line 5" in r.stderr                            # short frame: decode error
    assert "unknown IDs 1 (0x7FF x1)" in r.stderr
    assert "decode errors 1" in r.stderr and "bad dump records 2" in r.stderr


def test_can2lcm_bad_csv_line_is_skipped_and_reported(tmp_path):
    frames = encode_frames(random_samples(n_mru=10))
    dump = tmp_path / "a.csv"
    write(frames, dump)
    lines = dump.read_text().splitlines()
    lines.insert(4, "this,is,not,a,frame")
    dump.write_text("\n".join(lines) + "\n")
    out = tmp_path / "o.lcmlog"
    r = tool("can2lcm", dump, "-o", out)
    assert "line 5" in r.stderr
    assert len(decode(read_events(out), "ATTITUDE")) == 10


def test_sensor_time_unwraps_across_the_24_bit_wrap():
    vb = VehicleBus(DBC)
    ts = vb.time["MRU_ATTITUDE"]
    wrap_us = (1 << 24) * 1000
    base = (T0 // wrap_us + 1) * wrap_us           # a wrap instant
    for sensor in (base - 3000, base - 1000, base, base + 2000):
        raw = ts.raw_from_utime(sensor)
        for latency in (0, 5_000, 900_000, -2_000):
            assert ts.utime_from_raw(raw, sensor + latency) == sensor


def test_message_without_time_signal_uses_bus_time_minus_latency(tmp_path):
    text = open(DBC).read()
    # a DBC whose compass frame has no SensorTime
    text = text.replace(' SG_ SensorTime : 40|24@1+ (1,0) [0|16777215] "ms" NAVCOMP\n\nBO_ 320',
                        '\nBO_ 320')
    assert text.count("SensorTime :") == 5
    dbc2 = tmp_path / "notime.dbc"
    dbc2.write_text(text.replace('CM_ SG_ 304 SensorTime "time of validity, ms since epoch modulo 2^24";\n', ""))
    m = cantools.database.load_file(str(dbc2)).get_message_by_name("COMPASS_HEADING")
    dump = tmp_path / "h.log"
    dump.write_text(f"({(T0 + 50_000) / 1e6:.6f}) can0 130#{m.encode({'Heading': 1.0}).hex()}\n")
    out = tmp_path / "o.lcmlog"
    tool("can2lcm", dump, "-o", out, "--dbc", dbc2, "--latency", "0.020")
    (ts, h), = decode(read_events(out), "HEADING")
    assert ts == T0 + 50_000 and h.utime == T0 + 30_000 and abs(h.heading_rad - 1.0) < 1e-9


def test_depth_not_available_falls_back_to_pressure_by_unesco(tmp_path):
    m = db().get_message_by_name("DEPTH_PRESSURE")
    # raw values: Depth "not available", PressureAbs 10010.13 dbar (LSB 0.01)
    payload = m.encode({"Depth": -(1 << 19), "PressureAbs": 1001013,
                        "SensorTime": (T0 // 1000) % (1 << 24)}, scaling=False)
    dump = tmp_path / "d.log"
    dump.write_text(f"({T0 / 1e6:.6f}) can0 120#{payload.hex()}\n")
    out = tmp_path / "o.lcmlog"
    tool("can2lcm", dump, "-o", out, "--latitude", "30")
    (_, d), = decode(read_events(out), "DEPTH")
    assert abs(d.depth_m - 9712.653) < 0.01   # UNESCO 1983 check value, 0.01 dbar LSB


def test_incomplete_mru_sample_is_counted_not_written(tmp_path):
    frames = encode_frames(random_samples(n_mru=20))
    # drop the MRU_RATE_Z frame of the 5th MRU sample
    idx = [i for i, f in enumerate(frames) if f.arbitration_id == 0x142][4]
    del frames[idx]
    dump = tmp_path / "a.log"
    write(frames, dump)
    out = tmp_path / "o.lcmlog"
    r = tool("can2lcm", dump, "-o", out)
    assert len(decode(read_events(out), "ATTITUDE")) == 19
    assert "incomplete samples 1" in r.stderr


def test_lcm2can_reports_values_out_of_dbc_range_and_writes_the_rest(tmp_path):
    src = tmp_path / "s.lcmlog"
    log = lcm.EventLog(str(src), "w", overwrite=True)
    for i, v in enumerate([1.0, 9.0, float("nan"), 2.0]):   # 9 m/s > 4.095 DBC range
        d = aidnav.dvl_t(); d.utime = T0 + i * 1000; d.velocity_m_s = [v, 0, 0]; d.bottom_lock = True
        log.write_event(d.utime, "DVL", d.encode())
    log.close()
    r = tool("lcm2can", src, "-o", tmp_path / "d.log")
    assert "event 1" in r.stderr and "event 2" in r.stderr and "encode/read errors 2" in r.stderr
    out = tmp_path / "o.lcmlog"
    tool("can2lcm", tmp_path / "d.log", "-o", out)
    assert [m.velocity_m_s[0] for _, m in decode(read_events(out), "DVL")] == [1.0, 2.0]


def test_usage_errors_exit_2_and_missing_input_exits_1(tmp_path):
    assert tool("can2lcm", "-o", tmp_path / "x.lcmlog", check=False).returncode == 2
    assert tool("can2lcm", tmp_path / "x.foo", "-o", tmp_path / "x.lcmlog", check=False).returncode == 1
    (tmp_path / "x.foo").write_text("")
    assert tool("can2lcm", tmp_path / "x.foo", "-o", tmp_path / "x.lcmlog", check=False).returncode == 2
    r = tool("lcm2can", tmp_path / "nope.lcmlog", "-o", tmp_path / "d.log", check=False)
    assert r.returncode == 1 and "nope.lcmlog" in r.stderr
    assert tool("lcm2can", "--help").returncode == 0


def test_lcm2can_playback_is_paced_by_bus_time_and_keeps_long_gaps(tmp_path):
    # in-process virtual bus: play at speed 20 and check the arrival spacing
    from aidnav.can import lcm2can
    vb = VehicleBus(DBC)
    src = tmp_path / "s.lcmlog"
    log = lcm.EventLog(str(src), "w", overwrite=True)
    times = [0, 100_000, 200_000, 4_200_000, 4_300_000]      # a 4 s gap
    for t in times:
        h = aidnav.heading_t(); h.utime = T0 + t; h.heading_rad = 1.0
        log.write_event(T0 + t, "HEADING", h.encode())
    log.close()
    frames = lcm2can.frames_from_log(str(src), vb)
    rx = can.Bus(interface="virtual", channel="pace-test")
    tx = can.Bus(interface="virtual", channel="pace-test")
    arrivals = []
    th = threading.Thread(target=lambda: arrivals.extend(
        time.monotonic() for _ in range(len(frames)) if rx.recv(timeout=10) is not None))
    th.start()
    lcm2can.play(frames, tx, speed=20.0, stop=[])
    th.join()
    rx.shutdown(); tx.shutdown()
    assert len(arrivals) == 5
    gaps = [b - a for a, b in zip(arrivals, arrivals[1:])]
    want = [0.005, 0.005, 0.2, 0.005]
    # deadlines are absolute: each gap within 30 ms of bus-time gap / speed
    for g, w in zip(gaps, want):
        assert abs(g - w) < 0.03, gaps


def _netns_ok():
    if shutil.which("unshare") is None:
        return "unshare not installed"
    r = subprocess.run(["unshare", "-n", "sh", "-c", "ip link set lo up"], capture_output=True, text=True)
    if r.returncode != 0:
        return f"private network namespaces refused here: {r.stderr.strip()}"
    return None


def test_cross_process_udp_multicast_bus_in_a_private_network_namespace(tmp_path):
    why = _netns_ok()
    if why:
        pytest.skip(why + " (this test never falls back to the machine's network)")
    dump = tmp_path / "bus.log"
    # live sensor times are near the receive time (the unwrap reference)
    now_ms = int(time.time() * 1000)
    write(encode_frames(random_samples(n_mru=100, seed=3, t0=now_ms * 1000)), dump)
    first = tmp_path / "first.lcmlog"
    tool("can2lcm", dump, "-o", first)
    n_frames = sum(1 for _ in open(dump))
    got = tmp_path / "live.lcmlog"
    script = f"""
set -e
ip link set lo up
ip link set lo multicast on
ip route add 224.0.0.0/4 dev lo
{BIN}/aidnav-can2lcm --interface udp_multicast --channel 239.74.163.2 --hop-limit 0 \\
    --max-frames {n_frames} --duration 60 -o {got} 2> {tmp_path}/rx.err &
rx=$!
sleep 2
{BIN}/aidnav-lcm2can {first} --interface udp_multicast --channel 239.74.163.2 --hop-limit 0 --speed 4
wait $rx
"""
    r = subprocess.run(["unshare", "-n", "bash", "-c", script], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr + open(tmp_path / "rx.err").read()
    a, b = read_events(first), read_events(got)
    # udp_multicast stamps frames with the receive time: event times differ,
    # the messages (utime from SensorTime, values) are bit-identical
    assert sorted((c, d) for _, c, d in a) == sorted((c, d) for _, c, d in b)
    assert len(b) == len(a) == 100 + 3 * 20
