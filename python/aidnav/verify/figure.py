"""aidnav-verify-figure: the figures of an aidnav-verify run.

    aidnav-verify-figure DIR [--solutions raw,smoothed]

reads DIR/table3.json (and, when present, DIR/passes.geojson,
DIR/overlap.geojson, DIR/holidays.geojson) written by aidnav-verify and
writes
- DIR/table3.png: every paired object (its mean position), both observations
  per solution with their 1-sigma ellipses (from each observation's 2x2
  covariance), in metres north/east of the object; one panel per object,
  solutions in colour;
- DIR/coverage.png: the swaths of every pass, the area seen twice or more,
  the holidays and the objects, in the local frame of the run (north/east
  metres from the NAV log's origin).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np

from aidnav import cli

PROG = "aidnav-verify-figure"
COLORS = {"raw": "tab:red", "filtered": "tab:orange", "smoothed": "tab:blue"}


def ellipse(cov, n=72):
    """Points (north, east) of the 1-sigma ellipse of a 2x2 covariance [nn, ne, ee]."""
    C = np.array([[cov[0], cov[1]], [cov[1], cov[2]]])
    w, v = np.linalg.eigh(C)
    t = np.linspace(0, 2 * math.pi, n)
    return (v @ (np.sqrt(np.maximum(w, 0))[:, None] * np.vstack([np.cos(t), np.sin(t)]))).T


def _local(lat0, lon0, lat, lon):
    a, f = 6378137.0, 1.0 / 298.257223563
    e2 = f * (2 - f)
    s = math.sin(math.radians(lat0))
    w = math.sqrt(1 - e2 * s * s)
    rm, rn = a * (1 - e2) / w ** 3, a / w
    lat, lon = np.asarray(lat), np.asarray(lon)
    return np.radians(lat - lat0) * rm, np.radians((lon - lon0 + 180) % 360 - 180) * rn * math.cos(math.radians(lat0))


def table3_figure(j, path, solutions):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    objs = [o for o in j["objects"] if o["pair"]]
    if not objs:
        raise cli.CliError("table3.json: no paired object to draw")
    ncol = min(6, len(objs))
    nrow = math.ceil(len(objs) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(2.6 * ncol, 2.6 * nrow + 0.6), squeeze=False)
    for ax in axes.flat[len(objs):]:
        ax.axis("off")
    for ax, o in zip(axes.flat, objs):
        ut = {o["pair"]["utime_a"], o["pair"]["utime_b"]}
        pair = [ob for ob in o["observations"] if ob["utime"] in ut][:2]
        lim = 0.0
        for sol in solutions:
            for k, ob in enumerate(pair):
                q = ob.get(sol)
                if not q:
                    continue
                dn, de = q["north_m"] - o["north_m"], q["east_m"] - o["east_m"]
                el = ellipse(q["cov_m2"])
                ax.plot(de + el[:, 1], dn + el[:, 0], color=COLORS[sol], lw=0.8,
                        ls="-" if k == 0 else "--")
                ax.plot(de, dn, "o" if k == 0 else "s", color=COLORS[sol], ms=3)
                lim = max(lim, abs(dn) + np.abs(el[:, 0]).max(), abs(de) + np.abs(el[:, 1]).max())
        ax.plot(0, 0, "k+", ms=6)
        lim = max(lim, 1.0) * 1.1
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.set_title(o["id"], fontsize=8)
        ax.tick_params(labelsize=6)
    handles = [plt.Line2D([], [], color=COLORS[s], label=s) for s in solutions]
    handles += [plt.Line2D([], [], color="k", marker="o", ls="-", ms=3, label="first observation"),
                plt.Line2D([], [], color="k", marker="s", ls="--", ms=3, label="second observation")]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8)
    fig.suptitle("Objects mapped twice: observations and 1-sigma ellipses "
                 "(east right, north up, m from the object's mean; + = mean)", fontsize=9)
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def coverage_figure(j, d, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    lat0, lon0 = j["origin"]["latitude_deg"], j["origin"]["longitude_deg"]
    fig, ax = plt.subplots(figsize=(8, 8))
    for name, face, edge, alpha in (("passes.geojson", "none", "0.5", 1.0),
                                    ("overlap.geojson", "tab:green", "none", 0.35),
                                    ("holidays.geojson", "tab:red", "tab:red", 0.9)):
        p = os.path.join(d, name)
        if not os.path.exists(p):
            continue
        with open(p) as f:
            g = json.load(f)
        for feat in g["features"]:
            ring = np.array(feat["geometry"]["coordinates"][0])
            n, e = _local(lat0, lon0, ring[:, 1], ring[:, 0])
            ax.fill(e, n, facecolor=face, edgecolor=edge, alpha=alpha, lw=0.4)
    on = [o["north_m"] for o in j["objects"]]
    oe = [o["east_m"] for o in j["objects"]]
    ax.plot(oe, on, "k*", ms=6, label="objects (mean of the observations)")
    ax.plot([], [], color="0.5", label="swaths (passes)")
    ax.fill([], [], color="tab:green", alpha=0.35, label="seen twice or more")
    ax.fill([], [], color="tab:red", label="holidays")
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("Sidescan coverage and overlap (aidnav-verify, libccd)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description="Figures of an aidnav-verify run (table3.png, coverage.png).")
    p.add_argument("dir", help="aidnav-verify's --out directory")
    p.add_argument("--solutions", default="raw,smoothed",
                   help="solutions drawn in table3.png (default raw,smoothed; also filtered)")
    a = p.parse_args(argv)
    sols = a.solutions.split(",")
    for s in sols:
        if s not in COLORS:
            p.error(f"--solutions: {s!r} is not one of {', '.join(COLORS)}")
    t = os.path.join(a.dir, "table3.json")
    try:
        with open(t) as f:
            j = json.load(f)
    except json.JSONDecodeError as e:
        raise cli.CliError(f"{t}: not JSON: {e}")
    table3_figure(j, os.path.join(a.dir, "table3.png"), sols)
    coverage_figure(j, a.dir, os.path.join(a.dir, "coverage.png"))
    return 0


def run():
    sys.exit(cli.run_cli(PROG, main))


if __name__ == "__main__":
    run()
