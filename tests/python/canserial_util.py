"""Helpers shared by the test_canserial*.py suites (not a test module)."""
import os
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BIN = os.path.join(REPO, "build", "bin")
DBC = os.path.join(REPO, "python", "aidnav", "can", "aidnav_vehicle.dbc")
FIX_SERIAL = os.path.join(REPO, "fixtures", "serial")
for p in (os.path.join(REPO, "build", "lcmgen", "python"), os.path.join(REPO, "python")):
    if p not in sys.path:
        sys.path.insert(0, p)


def tool(name, *args, check=True, timeout=300):
    """Run build/bin/aidnav-NAME; returns CompletedProcess (text)."""
    r = subprocess.run([os.path.join(BIN, "aidnav-" + name), *map(str, args)],
                       capture_output=True, text=True, timeout=timeout)
    if check and r.returncode != 0:
        raise AssertionError(f"aidnav-{name} exited {r.returncode}: {r.stderr}")
    return r


def read_events(path):
    import lcm
    log = lcm.EventLog(str(path), "r")
    out = [(e.timestamp, e.channel, e.data) for e in log]
    log.close()
    return out


def decode(events, channel):
    import aidnav
    typ = {"DVL": aidnav.dvl_t, "DEPTH": aidnav.depth_t, "HEADING": aidnav.heading_t,
           "ATTITUDE": aidnav.attitude_t, "POSITION_FIX": aidnav.position_fix_t}[channel]
    return [(ts, typ.decode(d)) for ts, c, d in events if c == channel]
