"""Benchmark of aidnav-navd (make bench-navd): the fixture mission played at
10x real time with the real lcm-logplayer over udpm in a private network
namespace, recorded with the real lcm-logger.  Measures

- cpu_us_per_message: navd's CPU time (user + system, getrusage at exit)
  over the input messages it received;
- latency_ms_median / latency_ms_max: for every input message, the time
  from its arrival at the logger to the arrival of the first NAV_FILTERED
  whose utime is at or after the message's utime (that solution includes
  it), both stamped by the one logger process.

Where namespaces are refused it says so and measures the in-process memq://
variant (navd's own --record stamps), marked in the JSON."""
import argparse
import json
import os
import shutil
import subprocess
import sys

import numpy as np

import navd_util as u
from aidnav import attitude_t, depth_t, dvl_t, heading_t, position_fix_t

DEC = {"ATTITUDE": attitude_t, "DEPTH": depth_t, "DVL": dvl_t, "HEADING": heading_t,
       "POSITION_FIX": position_fix_t}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--speed", type=float, default=10.0)
    a = ap.parse_args()
    shutil.rmtree(a.work, ignore_errors=True)
    os.makedirs(a.work)
    log = os.path.join(a.work, "in.lcmlog")
    events = u.merge_by_receive_time([os.path.join(u.FIXTURE, "vehicle.lcmlog"),
                                      os.path.join(u.FIXTURE, "vessel.lcmlog")], log)
    navd = os.path.join(u.BIN, "aidnav-navd")
    rec, summ = os.path.join(a.work, "rec.lcmlog"), os.path.join(a.work, "summary.json")
    why = u.netns_refused()
    if why is None:
        transport = "udpm in a private network namespace (lcm-logplayer, lcm-logger)"
        script = u.NETNS_SETUP + f"""
URL='{u.URL}'
{u.LCM_BIN}/lcm-logger -q -f -l "$URL" {rec} &
lg=$!
{navd} --lcm-url "$URL" --records {a.work}/records --summary {summ} --quiet &
nv=$!
sleep 1
{u.LCM_BIN}/lcm-logplayer -s {a.speed} -l "$URL" {log} > /dev/null
sleep 1
kill -TERM $nv; wait $nv
sleep 0.5
kill -INT $lg; wait $lg || true
"""
        subprocess.run(["unshare", "-n", "bash", "-c", script], check=True, timeout=600)
    else:
        print(f"bench-navd: {why}; measuring the in-process memq:// variant", file=sys.stderr)
        transport = "memq:// in-process (namespaces refused: " + why + ")"
        subprocess.run([navd, "--lcm-url", "memq://", "--replay", log, "--speed", str(a.speed),
                        "--record", rec, "--records", os.path.join(a.work, "records"),
                        "--summary", summ, "--quiet"], check=True, timeout=600)
    s = json.load(open(summ))
    got = u.read_events(rec)
    nav_t_ = np.array([(ts, u.nav_t.decode(d).utime) for ts, c, d in got if c == "NAV_FILTERED"])
    lat, lat_start = [], []
    t_first = nav_t_[0, 0]
    for ts, c, d in got:
        if c not in DEC:
            continue
        ut = DEC[c].decode(d).utime
        # first NAV_FILTERED received after the message with utime >= its utime
        i = np.searchsorted(nav_t_[:, 0], ts, side="right")
        later = nav_t_[i:]
        j = np.nonzero(later[:, 1] >= ut)[0]
        if len(j):
            (lat if ts >= t_first else lat_start).append((later[j[0], 0] - ts) / 1000.0)
    n_in = sum(s["messages"].values())
    res = {
        "speed": a.speed,
        "transport": transport,
        "input_messages": n_in,
        "played": len(events),
        "nav_filtered": s["published"]["NAV_FILTERED"],
        "cpu_s": s["cpu_s"],
        "cpu_us_per_message": s["cpu_s"] / n_in * 1e6,
        "latency_ms_median": float(np.median(lat)),
        "latency_ms_p99": float(np.percentile(lat, 99)),
        "latency_ms_max": float(np.max(lat)),
        "latency_samples": len(lat),
        "startup_messages": len(lat_start),
        "startup_latency_ms_max": float(np.max(lat_start)) if lat_start else 0.0,
        "note": "latency over the messages received after the first NAV_FILTERED (before it, "
                "messages wait for the first fix: startup_latency_ms_max); it includes waiting for the next 10 Hz (message time) grid point: "
                "at 10x it is bounded by 10 ms of wall time plus processing and transport",
    }
    json.dump(res, open(a.out, "w"), indent=2)
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
