"""Seabed objects and sidescan target picks for a simulated survey (issue 12).

Works from the truth the simulator wrote: NAV_TRUTH is read back from the
written vehicle log (aidnav.lcmio, the resynchronising reader; decoded in
bulk with a numpy dtype derived from aidnav.nav_t), after the mission is
generated, with its own seeded random stream (the mission's streams are
untouched: the same seed gives the same mission with or without objects).

Model (the simulator's own; aidnav-verify has its own code for the same
geometry, so the two check each other):
- the seabed is flat, SEABED_BELOW_M below the deepest truth depth;
- N objects (sides uniform in 0.5-3 m) are placed uniformly inside the
  bounding box of the straight parts of the track, at least
  MIN_OBJECT_SEPARATION_M apart;
- the sidescan sits at the vehicle's reference point (lever arm zero) and
  images each side from SWATH_MIN_M to SWATH_MAX_M horizontal across-track
  range, on straight track only (heading rate below STRAIGHT_RATE_DEG_S);
- a pass sees an object when the object crosses its beam (the body-frame
  along-track coordinate changes sign between two 10 Hz pings) inside the
  swath; the pick is at the ping of closest approach: utime of that ping,
  side, slant range sqrt(y^2 + altitude^2) + N(0, range_sigma^2), the true
  altitude, along-track offset + N(0, along_sigma^2).

Objects-truth CSV: object_id,latitude_deg,longitude_deg,size_m,north_m,east_m,depth_m
(latitude/longitude from north/east with docs/MODEL.md §8 at the truth's
origin: exact for --geodesy plane).  Picks CSV: the contract of
aidnav-verify (object_id,utime,side,slant_range_m,altitude_m,along_m).
"""
from __future__ import annotations

import csv
import math

import numpy as np

import aidnav
from aidnav import lcmio

SEABED_BELOW_M = 30.0
SWATH_MIN_M = 5.0
SWATH_MAX_M = 110.0
STRAIGHT_RATE_DEG_S = 0.5
MIN_OBJECT_SEPARATION_M = 30.0
SIZE_RANGE_M = (0.5, 3.0)
EDGE_MARGIN_M = 20.0
STREAM_TAG = 0x0B1EC7        # the objects' own random stream: default_rng([seed, STREAM_TAG])

_NUMPY = {"int8_t": "i1", "boolean": "i1", "int32_t": ">i4", "int64_t": ">i8", "double": ">f8"}


def _nav_dtype():
    cls = aidnav.nav_t
    fields = [("_fingerprint", ">u8")]
    for name, tn, dim in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        if dim is not None or tn not in _NUMPY:
            raise TypeError(f"nav_t.{name}: not a fixed-size scalar")
        fields.append((name, _NUMPY[tn]))
    return np.dtype(fields)


def read_truth(path: str, on_error=None) -> np.ndarray:
    """NAV_TRUTH of a log as a structured array (time order)."""
    dt = _nav_dtype()
    fp = int.from_bytes(aidnav.nav_t._get_packed_fingerprint(), "big")
    chunks = [data for _, _, ch, data in lcmio.read_lcm_log(path, on_error)
              if ch == "NAV_TRUTH" and len(data) == dt.itemsize]
    if not chunks:
        raise ValueError(f"{path}: no NAV_TRUTH (aidnav.nav_t) messages")
    a = np.frombuffer(b"".join(chunks), dtype=dt)
    a = a[a["_fingerprint"] == fp]
    return a[np.argsort(a["utime"], kind="stable")]


def _local_to_latlon(lat0, lon0, n, e):
    """docs/MODEL.md §8, inverse."""
    a, f = 6378137.0, 1.0 / 298.257223563
    e2 = f * (2 - f)
    s = math.sin(math.radians(lat0))
    w = math.sqrt(1 - e2 * s * s)
    rm, rn = a * (1 - e2) / w ** 3, a / w
    lat = lat0 + np.degrees(n / rm)
    lon = lon0 + np.degrees(e / (rn * math.cos(math.radians(lat0))))
    return lat, (lon + 180.0) % 360.0 - 180.0


def straight_mask(t_s: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Samples whose heading rate (to the next sample) is below the limit."""
    rate = np.abs(np.angle(np.exp(1j * np.diff(psi)))) / np.maximum(np.diff(t_s), 1e-9)
    ok = rate <= math.radians(STRAIGHT_RATE_DEG_S)
    return np.concatenate([ok, [False]])


def place_objects(rng, truth, straight, n_objects: int):
    """(north, east, size) of n objects inside the straight track's box."""
    nn, ee = truth["north_m"][straight], truth["east_m"][straight]
    n0, n1 = nn.min(), nn.max()
    e0, e1 = ee.min() + EDGE_MARGIN_M, ee.max() - EDGE_MARGIN_M
    if e1 <= e0 or n1 <= n0:
        raise ValueError("the straight track spans no area to place objects in")
    out = []
    tries = 0
    while len(out) < n_objects:
        tries += 1
        if tries > 100000:
            raise ValueError(f"cannot place {n_objects} objects {MIN_OBJECT_SEPARATION_M} m apart "
                             "in the surveyed area")
        n, e = rng.uniform(n0, n1), rng.uniform(e0, e1)
        if all(math.hypot(n - a, e - b) >= MIN_OBJECT_SEPARATION_M for a, b, _ in out):
            out.append((n, e, rng.uniform(*SIZE_RANGE_M)))
    return out


def make_picks(rng, truth, straight, objects, seabed_m, range_sigma, along_sigma):
    """Picks (list of dicts, time order) of every pass that sees an object."""
    t = truth["utime"]
    pn, pe, psi, dep = truth["north_m"], truth["east_m"], truth["heading_rad"], truth["depth_m"]
    c, s = np.cos(psi), np.sin(psi)
    picks = []
    for k, (on, oe, _size) in enumerate(objects):
        dn, de = on - pn, oe - pe
        x = c * dn + s * de             # along track, forward positive
        y = -s * dn + c * de            # across track, starboard positive
        # the beam crosses the object between pings i and i+1, on straight track
        cross = np.nonzero((x[:-1] > 0) & (x[1:] <= 0) & straight[:-1] & straight[1:])[0]
        for i in cross:
            j = i if abs(x[i]) <= abs(x[i + 1]) else i + 1
            ay = abs(y[j])
            if not (SWATH_MIN_M <= ay <= SWATH_MAX_M):
                continue
            alt = seabed_m - dep[j]
            slant = math.hypot(ay, alt) + rng.normal(0.0, range_sigma)
            picks.append(dict(object_id=f"obj-{k + 1:02d}", utime=int(t[j]),
                              side="starboard" if y[j] > 0 else "port",
                              slant_range_m=slant, altitude_m=alt,
                              along_m=x[j] + rng.normal(0.0, along_sigma)))
    picks.sort(key=lambda p: (p["utime"], p["object_id"]))
    return picks


def survey_objects(log_path: str, n_objects: int, seed: int, picks_path: str | None,
                   truth_path: str | None, unlabelled: bool = False,
                   range_sigma: float = 0.1, along_sigma: float = 0.2) -> dict:
    """Place objects, write the picks and the objects truth; a summary dict."""
    rng = np.random.default_rng([seed, STREAM_TAG])
    truth = read_truth(log_path)
    t_s = (truth["utime"] - truth["utime"][0]) * 1e-6
    straight = straight_mask(t_s, truth["heading_rad"])
    seabed = float(truth["depth_m"].max()) + SEABED_BELOW_M
    objects = place_objects(rng, truth, straight, n_objects)
    picks = make_picks(rng, truth, straight, objects, seabed, range_sigma, along_sigma)
    lat0, lon0 = float(truth["origin_latitude_deg"][0]), float(truth["origin_longitude_deg"][0])
    if truth_path:
        with open(truth_path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["object_id", "latitude_deg", "longitude_deg", "size_m", "north_m", "east_m", "depth_m"])
            for k, (n, e, size) in enumerate(objects):
                la, lo = _local_to_latlon(lat0, lon0, n, e)
                w.writerow([f"obj-{k + 1:02d}", f"{la:.10f}", f"{lo:.10f}", f"{size:.3f}",
                            f"{n:.4f}", f"{e:.4f}", f"{seabed:.3f}"])
    if picks_path:
        with open(picks_path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["object_id", "utime", "side", "slant_range_m", "altitude_m", "along_m"])
            for p in picks:
                w.writerow(["" if unlabelled else p["object_id"], p["utime"], p["side"],
                            f"{p['slant_range_m']:.3f}", f"{p['altitude_m']:.3f}", f"{p['along_m']:.3f}"])
    seen = {p["object_id"] for p in picks}
    return dict(objects=len(objects), picks=len(picks), objects_seen=len(seen), seabed_depth_m=seabed)
