"""Helpers of the aidnav-navd tests and benchmark (tests/python/test_navd.py,
bench_navd.py): merging logs by receive time, reading nav_t/navd_status_t,
private network namespaces."""
import os
import shutil
import subprocess

import lcm

from aidnav import nav_t, navd_status_t

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BIN = os.environ.get("AIDNAV_BIN", os.path.join(ROOT, "build", "bin"))
LCM_BIN = os.environ.get("AIDNAV_LCM_BIN") or os.path.realpath(lcm.LCM_BIN_DIR)
FIXTURE = os.path.join(ROOT, "fixtures", "mission-small")


def read_events(path):
    """[(timestamp_us, channel, data)] of an LCM log, in file order."""
    log = lcm.EventLog(str(path), "r")
    out = [(e.timestamp, e.channel, e.data) for e in log]
    log.close()
    return out


def merge_by_receive_time(paths, out, drop=("NAV_TRUTH",)):
    """One log of the events of `paths` in receive-time order (how they reach
    a vehicle: the vessel's fixes seconds after their time of validity).
    Returns the events written."""
    ev = []
    for i, p in enumerate(paths):
        ev += [(t, i, n, c, d) for n, (t, c, d) in enumerate(read_events(p)) if c not in drop]
    ev.sort()
    log = lcm.EventLog(str(out), "w", overwrite=True)
    for t, _, _, c, d in ev:
        log.write_event(t, c, d)
    log.close()
    return [(t, c, d) for t, _, _, c, d in ev]


def write_log(path, events):
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for t, c, d in events:
        log.write_event(t, c, d)
    log.close()


def nav_messages(events, channel):
    return [(t, nav_t.decode(d)) for t, c, d in events if c == channel]


def status_messages(events):
    return [(t, navd_status_t.decode(d)) for t, c, d in events if c == "NAVD_STATUS"]


def netns_refused():
    """None when `unshare -n` gives us a private network namespace with a
    multicast route on lo, else the reason."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip not installed"
    r = subprocess.run(["unshare", "-n", "sh", "-c",
                        "ip link set lo up && ip link set lo multicast on && "
                        "ip route add 224.0.0.0/4 dev lo"],
                       capture_output=True, text=True)
    if r.returncode != 0:
        return "private network namespaces refused here: " + (r.stderr.strip() or "exit %d" % r.returncode)
    return None


NETNS_SETUP = """set -e
ip link set lo up
ip link set lo multicast on
ip route add 224.0.0.0/4 dev lo
"""
URL = "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=8388608"
