#!/usr/bin/env python3
"""aidnav-report: the paper's figures and a summary of one smoothed mission.

    aidnav-report MISSION.lcmlog [VESSEL.lcmlog ...] NAV.lcmlog --out DIR

Reads the mission's sensor logs (POSITION_FIX, HEADING, ATTITUDE and, from
the simulator, NAV_TRUTH) and the output of aidnav-smooth (NAV_DEADRECKON,
NAV_FILTERED, NAV_SMOOTHED); channels are collected from every log given, so
the order of the logs does not matter.  Writes to DIR:

  fig4_trajectory.png      horizontal trajectory: true, measured, dead-reckoned,
                           filtered, smoothed (Gade & Jalving Fig. 4 / Fig. 8)
  fig5_position_sigma.png  north and east 1-sigma against time: filtered
                           (dashed), smoothed (solid), measurement (dash-dot)
  fig6_heading.png         heading: true, measured, computed, filtered,
                           smoothed, and each minus the reference (Fig. 6 / 9)
  fig7_heading_sigma.png   heading 1-sigma: filtered, smoothed, compass (Fig. 7)
  sensor_errors.png        estimated colored compass, gyro and fix errors
                           (and the true ones when NAV_TRUTH is present)
  errors_position.png      position error against truth with the +-1 sigma
  errors_heading.png       heading error against truth      (truth only)
  residuals.png            fix minus smoothed, compass minus smoothed
  summary.json, summary.md the figures of merit (DESIGN.md keys and more)

Without NAV_TRUTH (real data) the truth curves, the error plots and the
statistics that need the truth are left out (JSON null, "-" in the table).
"""
from __future__ import annotations

import argparse
import configparser
import datetime as _dt
import json
import math
import os
import subprocess
import sys

import numpy as np

from aidnav.cli import tool_path
from aidnav.report import navlog as nl


CHANNELS = ("POSITION_FIX", "HEADING", "ATTITUDE", "NAV_TRUTH",
            "NAV_DEADRECKON", "NAV_FILTERED", "NAV_SMOOTHED")
OMEGA_E = 7.292115e-5
DEG = math.pi / 180.0
SETTLE_S = 120.0      # default: filtered statistics "after convergence" skip this much (s)

# The error model the report needs for the measurement curves; defaults are
# docs/MODEL.md §9 and the keys those of `aidnav-smooth --print-config`.
MODEL_KEYS = {
    ("model", "fix_colored_sigma_m"): 1.5,
    ("model", "compass_white_sigma_deg"): 1.0,
    ("model", "compass_colored_sigma_deg"): 2.0,
    ("navigator", "fix_white_a_m"): 1.0,
    ("navigator", "fix_white_k"): 0.006,
    ("navigator", "declination_deg"): 0.0,
}

EPILOG = """\
The measurement curves use the error model of --config (the INI file of
aidnav-smooth, same keys; defaults docs/MODEL.md §9): fix sigma = white (the
message's sigma, else sqrt(a^2 + (k slant)^2)) combined with the colored
fix error; compass sigma = white combined with colored.  Truth is compared
in the solution's own frame (truth latitude/longitude converted with the
solution's origin, docs/MODEL.md §8) at the solution epochs (truth
interpolated: positions linearly, heading along the unwrapped angle).

exit status: 0 success, 2 bad usage, 1 bad input (one line: file, byte
offset, reason) or the output directory cannot be written.
"""


class Usage(Exception):
    pass


class Parser(argparse.ArgumentParser):
    def error(self, message):
        raise Usage(message)


def build_parser():
    p = Parser(prog="aidnav-report", formatter_class=argparse.RawDescriptionHelpFormatter,
               description="The paper's Figs 4-7, error plots and summary.json/summary.md "
                           "of a mission smoothed by aidnav-smooth.", epilog=EPILOG)
    p.add_argument("logs", nargs="+", metavar="LOG",
                   help="MISSION.lcmlog [VESSEL.lcmlog ...] NAV.lcmlog (any order)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--config", metavar="F", help="aidnav-smooth INI file used for the run")
    p.add_argument("--settle", type=float, default=SETTLE_S, metavar="S",
                   help=f"seconds after the first epoch excluded from the 'after convergence' "
                        f"filtered statistics (default {SETTLE_S:.0f})")
    p.add_argument("--title", default=None, help="mission name in the figure titles")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    return p


def read_config(path):
    """The error model of an aidnav-smooth INI file.  The file is checked by
    aidnav-smooth itself (`--config F --print-config`: the one table of keys
    and plausible ranges, src/common/smooth_config.c), so the report refuses
    exactly what the smoother refuses, with its one-line message; the values
    are then read from the normalised print-out."""
    vals = {k[1]: v for k, v in MODEL_KEYS.items()}
    if path is None:
        return vals
    smooth = tool_path("aidnav-smooth")
    try:
        p = subprocess.run([str(smooth), "--config", str(path), "--print-config"],
                           capture_output=True, text=True)
    except OSError as e:
        raise nl.LogError(f"{path}: cannot check the config: {smooth}: {e.strerror}") from None
    if p.returncode != 0:
        msg = (p.stderr.strip().splitlines() or ["(no message)"])[0]
        raise nl.LogError(msg.removeprefix("aidnav-smooth: "))
    cp = configparser.ConfigParser(inline_comment_prefixes=(";", "#"), comment_prefixes=(";", "#"))
    cp.read_string(p.stdout)
    for (sec, key) in MODEL_KEYS:
        vals[key] = float(cp.get(sec, key))
    return vals


# ---------------------------------------------------------------------------
# data
# ---------------------------------------------------------------------------
class Mission:
    """Everything the figures need, in the frame of the smoothed solution."""

    def __init__(self, paths, cfg):
        import aidnav
        self.log = nl.read_logs(paths, CHANNELS)
        log = self.log
        self.nav = {}
        for ch in ("NAV_DEADRECKON", "NAV_FILTERED", "NAV_SMOOTHED"):
            self.nav[ch] = nl.nav_from(nl.decode(log, ch, aidnav.nav_t), ch)
        missing = [ch for ch in ("NAV_FILTERED", "NAV_SMOOTHED") if self.nav[ch] is None]
        if missing:
            raise nl.LogError(f"{' '.join(paths)}: no {' and no '.join(missing)} (nav_t) message: "
                              "give the output of aidnav-smooth")
        self.ref = self.nav["NAV_SMOOTHED"]
        self.origin = self.ref.origin
        for ch, nv in self.nav.items():
            if nv is not None and nv.origin != self.origin:   # another run's frame
                nv.north, nv.east = nl.to_local(nv.lat, nv.lon, *self.origin)
        self.t0 = int(self.nav["NAV_FILTERED"].utime[0])
        tr = nl.decode(log, "NAV_TRUTH", aidnav.nav_t)
        self.truth_arr = tr if len(tr) else None
        self.fix = nl.decode(log, "POSITION_FIX", aidnav.position_fix_t)
        self.heading = nl.decode(log, "HEADING", aidnav.heading_t)
        self.att = nl.decode(log, "ATTITUDE", aidnav.attitude_t)
        self.cfg = cfg
        # measured position (fixes) in the solution frame, and their sigma
        self.fix_n, self.fix_e = nl.to_local(self.fix["latitude_deg"], self.fix["longitude_deg"],
                                             *self.origin)
        slant = np.where(self.fix["slant_range_m"] > 0, self.fix["slant_range_m"],
                         np.maximum(self.fix["depth_m"], 0.0))
        white = np.sqrt(cfg["fix_white_a_m"] ** 2 + (cfg["fix_white_k"] * slant) ** 2)
        self.fix_white_n = np.where(self.fix["sigma_north_m"] > 0, self.fix["sigma_north_m"], white)
        self.fix_white_e = np.where(self.fix["sigma_east_m"] > 0, self.fix["sigma_east_m"], white)
        fc = cfg["fix_colored_sigma_m"]
        self.fix_sig_n = np.hypot(self.fix_white_n, fc)
        self.fix_sig_e = np.hypot(self.fix_white_e, fc)
        # measured true heading (compass + declination)
        self.compass = np.mod(self.heading["heading_rad"] + cfg["declination_deg"] * DEG, 2 * np.pi)
        self.compass_sigma = math.hypot(cfg["compass_white_sigma_deg"],
                                        cfg["compass_colored_sigma_deg"]) * DEG
        self.psi_g = self._computed_heading()
        if self.truth_arr is not None:
            self.truth_ref = nl.truth_at(self.truth_arr, self.ref.utime, self.origin)
            tt = self.truth_arr["utime"].astype(np.int64)
            self.truth_n, self.truth_e = nl.to_local(self.truth_arr["latitude_deg"],
                                                     self.truth_arr["longitude_deg"], *self.origin)
            self.truth_t = tt

    def _computed_heading(self):
        """psi_g, the gyro-integrated heading (docs/MODEL.md §3), re-integrated here
        from ATTITUDE because nav_t carries no computed heading: started from the
        compass at the first filter epoch; earth and transport rate with the
        smoothed latitude, velocity and heading (their errors change psi_dot by
        far less than the gyro error).  None without ATTITUDE."""
        a = self.att
        if len(a) < 2 or len(self.heading) == 0:
            return None
        t = a["utime"].astype(np.int64)
        keep = t >= self.t0
        if keep.sum() < 2:
            return None
        a, t = a[keep], t[keep]
        sm = self.ref
        ts = (sm.utime - self.t0) * 1e-6
        tq = (t - self.t0) * 1e-6
        lat = np.radians(np.interp(tq, ts, sm.lat))
        psi = np.interp(tq, ts, np.unwrap(sm.heading))
        vn = np.interp(tq, ts, np.gradient(sm.north, ts))
        ve = np.interp(tq, ts, np.gradient(sm.east, ts))
        h = -np.interp(tq, ts, sm.depth)
        rm, rn = nl.radii(lat)
        w_n = np.stack([OMEGA_E * np.cos(lat) + ve / (rn + h),
                        -vn / (rm + h),
                        -OMEGA_E * np.sin(lat) - ve * np.tan(lat) / (rn + h)], axis=1)
        phi, th = a["roll_rad"], a["pitch_rad"]
        cps, sps, cth, sth, cph, sph = np.cos(psi), np.sin(psi), np.cos(th), np.sin(th), np.cos(phi), np.sin(phi)
        # R_nb = Rz(psi) Ry(th) Rx(phi); w_b = R_nb^T w_n (rows of R_nb^T = columns of R_nb)
        r00, r10, r20 = cps * cth, sps * cth, -sth
        r01 = cps * sth * sph - sps * cph
        r11 = sps * sth * sph + cps * cph
        r21 = cth * sph
        r02 = cps * sth * cph + sps * sph
        r12 = sps * sth * cph - cps * sph
        r22 = cth * cph
        wb_y = r01 * w_n[:, 0] + r11 * w_n[:, 1] + r21 * w_n[:, 2]
        wb_z = r02 * w_n[:, 0] + r12 * w_n[:, 1] + r22 * w_n[:, 2]
        del r00, r10, r20
        wy = a["rate_rad_s"][:, 1] - wb_y
        wz = a["rate_rad_s"][:, 2] - wb_z
        psi_dot = (wy * sph + wz * cph) / cth
        dt = np.diff(tq)
        psi0 = self.compass[np.searchsorted(self.heading["utime"], self.t0, side="right") - 1] \
            if self.heading["utime"][0] <= self.t0 else self.compass[0]
        g = psi0 + np.concatenate([[0.0], np.cumsum(psi_dot[:-1] * dt)])
        return t, g

    def tsec(self, utime):
        return (np.asarray(utime, dtype=np.int64) - self.t0) * 1e-6


# ---------------------------------------------------------------------------
# statistics
# ---------------------------------------------------------------------------
def _r(x, nd=4):
    return None if x is None or not np.isfinite(x) else round(float(x), nd)


def solution_stats(m: Mission, nav: nl.Nav, settle_s):
    s = {k: None for k in ("rms_north_m", "rms_east_m", "rms_heading_deg", "within_1sigma_north",
                           "within_1sigma_east", "within_1sigma_heading")}
    s["mean_sigma_north_m"] = _r(np.mean(nav.sigma_north))
    s["mean_sigma_east_m"] = _r(np.mean(nav.sigma_east))
    s["mean_sigma_heading_deg"] = _r(np.degrees(np.mean(nav.sigma_heading)))
    if m.truth_arr is None:
        return s, None
    e = nl.errors(nav, m.truth_arr)
    s.update(rms_north_m=_r(nl.rms(e.north)), rms_east_m=_r(nl.rms(e.east)),
             rms_heading_deg=_r(np.degrees(nl.rms(e.heading)) if nl.rms(e.heading) is not None else None),
             within_1sigma_north=_r(nl.within_1sigma(e.north, e.sigma_north)),
             within_1sigma_east=_r(nl.within_1sigma(e.east, e.sigma_east)),
             within_1sigma_heading=_r(nl.within_1sigma(e.heading, e.sigma_heading)),
             mean_z2_north=_r(nl.mean_z2(e.north, e.sigma_north)),
             mean_z2_east=_r(nl.mean_z2(e.east, e.sigma_east)),
             mean_z2_heading=_r(nl.mean_z2(e.heading, e.sigma_heading)),
             max_abs_north_m=_r(np.nanmax(np.abs(e.north))), max_abs_east_m=_r(np.nanmax(np.abs(e.east))),
             max_abs_heading_deg=_r(np.degrees(np.nanmax(np.abs(e.heading)))))
    late = m.tsec(nav.utime) >= settle_s
    if late.any():
        s["after_convergence"] = {
            "after_s": settle_s,
            "rms_north_m": _r(nl.rms(e.north[late])), "rms_east_m": _r(nl.rms(e.east[late])),
            "rms_heading_deg": _r(np.degrees(nl.rms(e.heading[late]))),
            "max_abs_north_m": _r(np.nanmax(np.abs(e.north[late]))),
            "max_abs_east_m": _r(np.nanmax(np.abs(e.east[late])))}
    return s, e


def summarize(m: Mission, paths, settle_s):
    fi, sm, dr = m.nav["NAV_FILTERED"], m.nav["NAV_SMOOTHED"], m.nav["NAV_DEADRECKON"]
    out = {}
    iso = lambda u: _dt.datetime.fromtimestamp(u * 1e-6, _dt.timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")
    out["mission"] = {"logs": [os.path.abspath(p) for p in paths],
                      "start_utc": iso(int(fi.utime[0])), "end_utc": iso(int(fi.utime[-1])),
                      "duration_s": _r((fi.utime[-1] - fi.utime[0]) * 1e-6, 3),
                      "epochs": len(fi), "truth": m.truth_arr is not None,
                      "origin_deg": [m.origin[0], m.origin[1]],
                      "fixes_in_log": int(len(m.fix)), "compass_samples": int(len(m.heading)),
                      "damaged_spans": len(m.log.bad), "messages_refused": len(m.log.refused)}
    out["filtered"], efi = solution_stats(m, fi, settle_s)
    out["smoothed"], esm = solution_stats(m, sm, settle_s)
    flags = fi.flags
    out["fixes_used"] = int(np.count_nonzero(flags & nl.F_FIX_USED))
    out["fixes_rejected"] = int(np.count_nonzero(flags & nl.F_FIX_REJECTED))
    out["gate_recoveries"] = int(np.count_nonzero(flags & nl.F_RECOVERY))
    out["compass_rms_deg"] = out["fix_rms_north_m"] = out["fix_rms_east_m"] = None
    if m.truth_arr is not None:
        tt = m.truth_arr["utime"].astype(np.int64)
        th = nl.interp_angle(tt, m.truth_arr["heading_rad"], m.heading["utime"])
        ce = nl.wrap_pi(m.compass - th)
        out["compass_rms_deg"] = _r(np.degrees(nl.rms(ce)))
        tn = nl.interp_at(tt, m.truth_n, m.fix["utime"])
        te = nl.interp_at(tt, m.truth_e, m.fix["utime"])
        out["fix_rms_north_m"] = _r(nl.rms(m.fix_n - tn))
        out["fix_rms_east_m"] = _r(nl.rms(m.fix_e - te))
        if out["smoothed"]["rms_heading_deg"]:
            out["heading_improvement_smoothed_vs_compass"] = _r(
                out["compass_rms_deg"] / out["smoothed"]["rms_heading_deg"], 2)
        if dr is not None:
            de = nl.errors(dr, m.truth_arr)
            out["deadreckoned"] = {"rms_north_m": _r(nl.rms(de.north)), "rms_east_m": _r(nl.rms(de.east)),
                                   "final_error_m": _r(math.hypot(de.north[-1], de.east[-1]))}
    out["last_epoch"] = {
        "smoothed_minus_filtered_north_m": float(sm.north[-1] - fi.north[-1]),
        "smoothed_minus_filtered_east_m": float(sm.east[-1] - fi.east[-1]),
        "smoothed_minus_filtered_heading_deg": float(np.degrees(nl.wrap_pi(sm.heading[-1] - fi.heading[-1]))),
        "smoothed_minus_filtered_sigma_north_m": float(sm.sigma_north[-1] - fi.sigma_north[-1]),
        "same_utime": bool(sm.utime[-1] == fi.utime[-1])}
    out["measurement_sigma"] = {"compass_deg": _r(np.degrees(m.compass_sigma)),
                                "fix_mean_north_m": _r(np.mean(m.fix_sig_n)) if len(m.fix) else None,
                                "fix_mean_east_m": _r(np.mean(m.fix_sig_e)) if len(m.fix) else None}
    ce = np.degrees(sm.compass_error)
    out["estimated_compass_error_deg"] = {"smoothed_mean": _r(np.mean(ce)), "smoothed_min": _r(np.min(ce)),
                                          "smoothed_max": _r(np.max(ce))}
    if m.truth_arr is not None:
        tce = np.degrees(nl.interp_at(m.truth_arr["utime"].astype(np.int64),
                                      m.truth_arr["compass_error_rad"], sm.utime))
        out["estimated_compass_error_deg"]["rms_estimate_minus_true"] = _r(nl.rms(ce - tce))
    out["estimated_gyro_error_deg_h"] = {"smoothed_mean": _r(np.degrees(np.mean(sm.gyro_error)) * 3600)}
    return out, efi, esm


def fmt(x, nd=2):
    return "-" if x is None else f"{x:.{nd}f}"


def summary_table(s):
    f, sm = s["filtered"], s["smoothed"]
    fa = f.get("after_convergence") or {}
    rows = [
        ("position RMS north (m)", fmt(f["rms_north_m"]), fmt(sm["rms_north_m"]), fmt(s["fix_rms_north_m"])),
        ("position RMS east (m)", fmt(f["rms_east_m"]), fmt(sm["rms_east_m"]), fmt(s["fix_rms_east_m"])),
        (f"position RMS north after {fa.get('after_s', 0):.0f} s (m)", fmt(fa.get("rms_north_m")), "", ""),
        (f"position RMS east after {fa.get('after_s', 0):.0f} s (m)", fmt(fa.get("rms_east_m")), "", ""),
        ("heading RMS (deg)", fmt(f["rms_heading_deg"], 3), fmt(sm["rms_heading_deg"], 3), fmt(s["compass_rms_deg"], 3)),
        ("mean 1-sigma north (m)", fmt(f["mean_sigma_north_m"]), fmt(sm["mean_sigma_north_m"]),
         fmt(s["measurement_sigma"]["fix_mean_north_m"])),
        ("mean 1-sigma east (m)", fmt(f["mean_sigma_east_m"]), fmt(sm["mean_sigma_east_m"]),
         fmt(s["measurement_sigma"]["fix_mean_east_m"])),
        ("mean 1-sigma heading (deg)", fmt(f["mean_sigma_heading_deg"], 3), fmt(sm["mean_sigma_heading_deg"], 3),
         fmt(s["measurement_sigma"]["compass_deg"], 3)),
        ("within 1 sigma north", fmt(f["within_1sigma_north"]), fmt(sm["within_1sigma_north"]), ""),
        ("within 1 sigma east", fmt(f["within_1sigma_east"]), fmt(sm["within_1sigma_east"]), ""),
        ("within 1 sigma heading", fmt(f["within_1sigma_heading"]), fmt(sm["within_1sigma_heading"]), ""),
    ]
    w0 = max(len(r[0]) for r in rows)
    lines = [f"| {'':{w0}s} | filtered | smoothed | measured |",
             f"|{'-' * (w0 + 2)}|---------:|---------:|---------:|"]
    lines += [f"| {a:{w0}s} | {b:>8s} | {c:>8s} | {d:>8s} |" for a, b, c, d in rows]
    le = s["last_epoch"]
    ce = s["estimated_compass_error_deg"]
    extra = [f"fixes used {s['fixes_used']}, rejected by the gate {s['fixes_rejected']}, "
             f"gate recoveries {s['gate_recoveries']}",
             f"estimated compass error (smoothed): mean {fmt(ce['smoothed_mean'])} deg, "
             f"range {fmt(ce['smoothed_min'])} to {fmt(ce['smoothed_max'])} deg",
             f"last epoch, smoothed minus filtered: north {le['smoothed_minus_filtered_north_m']:.3g} m, "
             f"east {le['smoothed_minus_filtered_east_m']:.3g} m, heading "
             f"{le['smoothed_minus_filtered_heading_deg']:.3g} deg"]
    if s.get("heading_improvement_smoothed_vs_compass"):
        extra.insert(1, f"smoothed heading is {s['heading_improvement_smoothed_vs_compass']:.1f}x "
                        f"better than the compass (RMS against truth)")
    if not s["mission"]["truth"]:
        extra.insert(0, "no NAV_TRUTH in the logs: the statistics against truth are left out (-)")
    return "\n".join(lines), extra


# ---------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------
C_TRUE, C_MEAS, C_DR, C_FILT, C_SMOOTH, C_COMP = "black", "0.6", "tab:orange", "tab:blue", "tab:red", "tab:green"


def _finish(fig, path):
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path


def fig_trajectory(m, title, path):
    import matplotlib.pyplot as plt
    fi, sm, dr = m.nav["NAV_FILTERED"], m.nav["NAV_SMOOTHED"], m.nav["NAV_DEADRECKON"]
    fig, axes = plt.subplots(1, 2, figsize=(13, 6.2), gridspec_kw={"width_ratios": [1.35, 1]})
    # detail: 60 s around the epoch where filtered and smoothed differ most,
    # away from the start and the end (the measurement noise shows there)
    ts = m.tsec(sm.utime)
    inner = (ts >= 0.1 * ts[-1]) & (ts <= 0.9 * ts[-1])
    dfs = np.hypot(fi.north - sm.north, fi.east - sm.east)
    kz = int(np.flatnonzero(inner)[np.argmax(dfs[inner])]) if inner.any() else len(ts) // 2
    win = (ts[kz] - 30, ts[kz] + 30)
    for ax, sel_s in ((axes[0], None), (axes[1], win)):
        def sel(t):
            tt = m.tsec(t)
            return np.ones(len(tt), bool) if sel_s is None else (tt >= sel_s[0]) & (tt <= sel_s[1])
        if m.truth_arr is not None:
            k = sel(m.truth_t)
            ax.plot(m.truth_e[k], m.truth_n[k], "-", color=C_TRUE, lw=2.2, label="(a) true", zorder=5)
        k = sel(m.fix["utime"])
        ax.plot(m.fix_e[k], m.fix_n[k], ".", color=C_MEAS, ms=3 if sel_s is None else 7,
                label="(b) measured (DGPS+HiPAP fixes)", zorder=1)
        if dr is not None:
            k = sel(dr.utime)
            ax.plot(dr.east[k], dr.north[k], "-", color=C_DR, lw=1.2, label="(c) dead-reckoned", zorder=2)
        k = sel(fi.utime)
        ax.plot(fi.east[k], fi.north[k], "--", color=C_FILT, lw=1.1, label="(d) filtered", zorder=3)
        k = sel(sm.utime)
        ax.plot(sm.east[k], sm.north[k], "-", color=C_SMOOTH, lw=1.6, label="(e) smoothed", zorder=4)
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.grid(True, alpha=0.3)
    axes[0].set_aspect("equal", adjustable="datalim")
    axes[0].plot(sm.east[0], sm.north[0], "o", mfc="none", mec="k", ms=10, label="start")
    axes[0].set_title("whole mission (to scale)")
    # detail limits from the smoothed track and the fixes (DR may be far off)
    kf = sel(m.fix["utime"])
    zoom = (ts >= win[0]) & (ts <= win[1])
    pe = np.concatenate([sm.east[zoom], m.fix_e[kf]])
    pn = np.concatenate([sm.north[zoom], m.fix_n[kf]])
    axes[1].set_xlim(pe.min() - 2, pe.max() + 2)
    axes[1].set_ylim(pn.min() - 2, pn.max() + 2)
    axes[1].set_title(f"detail, t = {win[0]:.0f} to {win[1]:.0f} s (not to scale)")
    axes[0].legend(loc="best", fontsize=8)
    fig.suptitle(f"{title}: horizontal trajectory (Gade & Jalving Fig. 4), metres from the first fix")
    fig.tight_layout()
    return _finish(fig, path)


def fig_position_sigma(m, title, path):
    import matplotlib.pyplot as plt
    fi, sm = m.nav["NAV_FILTERED"], m.nav["NAV_SMOOTHED"]
    fig, axes = plt.subplots(2, 1, figsize=(10, 7.5), sharex=True)
    tf = m.tsec(m.fix["utime"])
    for ax, axis, sf, ss, meas in ((axes[0], "north", fi.sigma_north, sm.sigma_north, m.fix_sig_n),
                                   (axes[1], "east", fi.sigma_east, sm.sigma_east, m.fix_sig_e)):
        ax.plot(m.tsec(fi.utime), sf, "--", color=C_FILT, label="filtered estimate")
        ax.plot(m.tsec(sm.utime), ss, "-", color=C_SMOOTH, label="smoothed estimate")
        if len(tf):
            ax.plot(tf, meas, "-.", color=C_MEAS, label="measurement (fix white + colored)")
        ax.set_ylabel(f"{axis} position 1-sigma (m)")
        ax.set_ylim(bottom=0)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[1].set_xlabel("time since the first fix (s)")
    axes[0].set_title(f"{title}: position estimation uncertainty (Gade & Jalving Fig. 5)")
    fig.tight_layout()
    return _finish(fig, path)


def fig_heading(m, title, path):
    import matplotlib.pyplot as plt
    fi, sm = m.nav["NAV_FILTERED"], m.nav["NAV_SMOOTHED"]
    fig, axes = plt.subplots(2, 1, figsize=(10, 7.5), sharex=True, gridspec_kw={"height_ratios": [1, 1.3]})
    has_truth = m.truth_arr is not None
    th_c = m.tsec(m.heading["utime"])
    if has_truth:
        tt = m.truth_arr["utime"].astype(np.int64)
        ref = lambda t: nl.interp_angle(tt, m.truth_arr["heading_rad"], t)
        ref_name = "true"
    else:
        ref = lambda t: nl.interp_angle(sm.utime, sm.heading, t)
        ref_name = "smoothed"
    d = lambda a, t: np.degrees(nl.wrap_pi(a - ref(t)))
    unw = lambda a: np.degrees(np.unwrap(a))
    ax = axes[0]
    if has_truth:
        ax.plot(m.tsec(tt), unw(m.truth_arr["heading_rad"]), "-", color=C_TRUE, lw=2.2, label="(a) true")
    ax.plot(th_c, unw(m.compass), ".", color=C_MEAS, ms=1, label="(b) measured (compass)")
    if m.psi_g is not None:
        ax.plot(m.tsec(m.psi_g[0]), unw(m.psi_g[1]), "-", color=C_COMP, lw=1, label="(c) computed (gyro)")
    ax.plot(m.tsec(fi.utime), unw(fi.heading), "--", color=C_FILT, lw=1, label="(d) filtered")
    ax.plot(m.tsec(sm.utime), unw(sm.heading), "-", color=C_SMOOTH, lw=1.2, label="(e) smoothed")
    ax.set_ylabel("true heading (deg)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, alpha=0.3)
    ax.set_title(f"{title}: heading (Gade & Jalving Fig. 6)")
    ax = axes[1]
    ax.plot(th_c, d(m.compass, m.heading["utime"]), ".", color=C_MEAS, ms=1, label="measured (compass)")
    if m.psi_g is not None:
        ax.plot(m.tsec(m.psi_g[0]), d(m.psi_g[1], m.psi_g[0]), "-", color=C_COMP, lw=1, label="computed (gyro)")
    ax.plot(m.tsec(fi.utime), d(fi.heading, fi.utime), "--", color=C_FILT, lw=1, label="filtered")
    if has_truth:
        ax.plot(m.tsec(sm.utime), d(sm.heading, sm.utime), "-", color=C_SMOOTH, lw=1.2, label="smoothed")
    ax.axhline(0, color=C_TRUE, lw=1)
    ax.set_ylabel(f"heading minus {ref_name} (deg)")
    ax.set_xlabel("time since the first fix (s)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return _finish(fig, path)


def fig_heading_sigma(m, title, path):
    import matplotlib.pyplot as plt
    fi, sm = m.nav["NAV_FILTERED"], m.nav["NAV_SMOOTHED"]
    fig, ax = plt.subplots(figsize=(10, 5))
    ax.plot(m.tsec(fi.utime), np.degrees(fi.sigma_heading), "--", color=C_FILT, label="filtered estimate")
    ax.plot(m.tsec(sm.utime), np.degrees(sm.sigma_heading), "-", color=C_SMOOTH, label="smoothed estimate")
    ax.plot(m.tsec(fi.utime[[0, -1]]), [np.degrees(m.compass_sigma)] * 2, "-.", color=C_MEAS,
            label="measurement (compass white + colored)")
    ax.set_yscale("log")
    ax.set_ylabel("heading 1-sigma (deg, log scale)")
    ax.set_xlabel("time since the first fix (s)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ratio = np.degrees(m.compass_sigma) / np.degrees(np.mean(sm.sigma_heading))
    ax.set_title(f"{title}: heading estimation uncertainty (Gade & Jalving Fig. 7)\n"
                 f"compass sigma / mean smoothed sigma = {ratio:.1f}", fontsize=10)
    fig.tight_layout()
    return _finish(fig, path)


def fig_sensor_errors(m, title, path):
    import matplotlib.pyplot as plt
    fi, sm = m.nav["NAV_FILTERED"], m.nav["NAV_SMOOTHED"]
    fig, axes = plt.subplots(2, 2, figsize=(13, 7.5), sharex=True)
    tfi, tsm = m.tsec(fi.utime), m.tsec(sm.utime)
    truth = m.truth_arr
    tt = m.tsec(truth["utime"]) if truth is not None else None
    panels = [(axes[0, 0], "compass_error", np.degrees, "colored compass error (deg)", "compass"),
              (axes[0, 1], "gyro_error", lambda x: np.degrees(x) * 3600, "colored gyro heading-rate error (deg/h)", "gyro"),
              (axes[1, 0], "fix_error_north", lambda x: x, "colored fix error north (m)", "fix N"),
              (axes[1, 1], "fix_error_east", lambda x: x, "colored fix error east (m)", "fix E")]
    for ax, attr, conv, ylabel, _ in panels:
        if truth is not None:
            ax.plot(tt, conv(truth[attr + "_rad" if attr == "compass_error" else
                                   attr + "_rad_s" if attr == "gyro_error" else attr + "_m"]),
                    "-", color=C_TRUE, lw=2, label="true")
        ax.plot(tfi, conv(getattr(fi, attr)), "--", color=C_FILT, lw=1, label="filtered estimate")
        ax.plot(tsm, conv(getattr(sm, attr)), "-", color=C_SMOOTH, lw=1.3, label="smoothed estimate")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("time since the first fix (s)")
    ce = np.degrees(np.mean(sm.compass_error))
    fig.suptitle(f"{title}: estimated sensor errors (measured minus true); "
                 f"mean smoothed compass error {ce:+.2f} deg")
    fig.tight_layout()
    return _finish(fig, path)


def fig_errors_position(m, efi, esm, title, path):
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 1, figsize=(10, 7.5), sharex=True)
    tt = m.truth_arr["utime"].astype(np.int64)
    tf = m.tsec(m.fix["utime"])
    for ax, axis, meas, tr in ((axes[0], "north", m.fix_n, m.truth_n), (axes[1], "east", m.fix_e, m.truth_e)):
        if len(tf):
            ax.plot(tf, meas - nl.interp_at(tt, tr, m.fix["utime"]), ".", color=C_MEAS, ms=2,
                    label="measured (fix) error", zorder=1)
        t1 = m.tsec(esm.utime)
        s = getattr(esm, "sigma_" + axis)
        ax.fill_between(t1, -s, s, color=C_SMOOTH, alpha=0.15, label="smoothed +-1 sigma", zorder=2)
        t2 = m.tsec(efi.utime)
        sf = getattr(efi, "sigma_" + axis)
        ax.plot(t2, sf, ":", color=C_FILT, lw=1, zorder=3)
        ax.plot(t2, -sf, ":", color=C_FILT, lw=1, label="filtered +-1 sigma", zorder=3)
        ax.plot(t2, getattr(efi, axis), "--", color=C_FILT, lw=1, label="filtered error", zorder=4)
        ax.plot(t1, getattr(esm, axis), "-", color=C_SMOOTH, lw=1.3, label="smoothed error", zorder=5)
        ax.axhline(0, color="k", lw=0.8)
        lim = 3.5 * max(np.max(sf), np.nanmax(np.abs(getattr(efi, axis))) / 3.5)
        ax.set_ylim(-lim, lim)
        ax.set_ylabel(f"{axis} error (m)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=3)
    axes[1].set_xlabel("time since the first fix (s)")
    axes[0].set_title(f"{title}: position error against truth (solution minus true)")
    fig.tight_layout()
    return _finish(fig, path)


def fig_errors_heading(m, efi, esm, title, path):
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(10, 5))
    tt = m.truth_arr["utime"].astype(np.int64)
    ce = np.degrees(nl.wrap_pi(m.compass - nl.interp_angle(tt, m.truth_arr["heading_rad"], m.heading["utime"])))
    ax.plot(m.tsec(m.heading["utime"]), ce, ".", color=C_MEAS, ms=1, label="compass error", zorder=1)
    t1, t2 = m.tsec(esm.utime), m.tsec(efi.utime)
    s = np.degrees(esm.sigma_heading)
    ax.fill_between(t1, -s, s, color=C_SMOOTH, alpha=0.2, label="smoothed +-1 sigma", zorder=2)
    sf = np.degrees(efi.sigma_heading)
    ax.plot(t2, sf, ":", color=C_FILT, lw=1, zorder=3)
    ax.plot(t2, -sf, ":", color=C_FILT, lw=1, label="filtered +-1 sigma", zorder=3)
    ax.plot(t2, np.degrees(efi.heading), "--", color=C_FILT, lw=1, label="filtered error", zorder=4)
    ax.plot(t1, np.degrees(esm.heading), "-", color=C_SMOOTH, lw=1.3, label="smoothed error", zorder=5)
    ax.axhline(0, color="k", lw=0.8)
    lim = 3.5 * float(np.max(sf[len(sf) // 20:])) if len(sf) > 20 else 3.5 * float(np.max(sf))
    ax.set_ylim(-lim, lim)
    ax.set_ylabel("heading error (deg)")
    ax.set_xlabel("time since the first fix (s)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=7, ncol=3)
    ax.set_title(f"{title}: heading error against truth (compass error mostly off scale)")
    fig.tight_layout()
    return _finish(fig, path)


def fig_residuals(m, title, path):
    import matplotlib.pyplot as plt
    sm = m.nav["NAV_SMOOTHED"]
    fig, axes = plt.subplots(3, 1, figsize=(10, 8.5), sharex=True)
    tf = m.fix["utime"]
    sn, se = nl.interp_at(sm.utime, sm.north, tf), nl.interp_at(sm.utime, sm.east, tf)
    for ax, axis, r, sg in ((axes[0], "north", m.fix_n - sn, m.fix_sig_n), (axes[1], "east", m.fix_e - se, m.fix_sig_e)):
        ax.plot(m.tsec(tf), r, ".", color=C_MEAS, ms=2, label="fix minus smoothed")
        ax.plot(m.tsec(tf), sg, "-.", color="k", lw=1, label="measurement +-1 sigma")
        ax.plot(m.tsec(tf), -sg, "-.", color="k", lw=1)
        ax.set_ylabel(f"{axis} residual (m)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    th = m.heading["utime"]
    r = np.degrees(nl.wrap_pi(m.compass - nl.interp_angle(sm.utime, sm.heading, th)))
    axes[2].plot(m.tsec(th), r, ".", color=C_MEAS, ms=1, label="compass minus smoothed heading")
    axes[2].plot(m.tsec(sm.utime), np.degrees(sm.compass_error), "-", color=C_SMOOTH, lw=1.3,
                 label="smoothed compass error estimate")
    axes[2].set_ylabel("compass residual (deg)")
    axes[2].set_xlabel("time since the first fix (s)")
    axes[2].grid(True, alpha=0.3)
    axes[2].legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"{title}: measurement residuals against the smoothed solution")
    fig.tight_layout()
    return _finish(fig, path)


def make_figures(m, efi, esm, out, title):
    import matplotlib
    matplotlib.use("Agg")
    figs = [fig_trajectory(m, title, os.path.join(out, "fig4_trajectory.png")),
            fig_position_sigma(m, title, os.path.join(out, "fig5_position_sigma.png")),
            fig_heading(m, title, os.path.join(out, "fig6_heading.png")),
            fig_heading_sigma(m, title, os.path.join(out, "fig7_heading_sigma.png")),
            fig_sensor_errors(m, title, os.path.join(out, "sensor_errors.png"))]
    if efi is not None:
        figs.append(fig_errors_position(m, efi, esm, title, os.path.join(out, "errors_position.png")))
        figs.append(fig_errors_heading(m, efi, esm, title, os.path.join(out, "errors_heading.png")))
    if len(m.fix) or len(m.heading):
        figs.append(fig_residuals(m, title, os.path.join(out, "residuals.png")))
    return figs


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    except Usage as e:
        print(f"aidnav-report: {e}\n(aidnav-report --help for usage)", file=sys.stderr)
        return 2
    show = sys.stderr.isatty() and not args.quiet
    try:
        cfg = read_config(args.config)
        if show:
            sys.stderr.write("aidnav-report: reading the logs\r")
        m = Mission(args.logs, cfg)
    except nl.LogError as e:
        print(f"aidnav-report: {e}", file=sys.stderr)
        return 1
    for b in m.log.bad[:20]:
        print(f"aidnav-report: {b}", file=sys.stderr)
    for r in m.log.refused[:20]:
        print(f"aidnav-report: {r}", file=sys.stderr)
    if len(m.log.bad) + len(m.log.refused) > 40:
        print(f"aidnav-report: {len(m.log.bad)} damaged spans and {len(m.log.refused)} refused messages "
              "in all (the first 20 of each listed)", file=sys.stderr)
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as e:
        print(f"aidnav-report: {args.out}: cannot create the directory: {e.strerror}", file=sys.stderr)
        return 1
    title = args.title or os.path.splitext(os.path.basename(args.logs[0]))[0]
    summary, efi, esm = summarize(m, args.logs, args.settle)
    if show:
        sys.stderr.write("aidnav-report: plotting          \r")
    try:
        figs = make_figures(m, efi, esm, args.out, title)
        summary["figures"] = [os.path.basename(f) for f in figs]
        with open(os.path.join(args.out, "summary.json"), "w", encoding="utf-8") as f:
            json.dump(summary, f, indent=2)
            f.write("\n")
        table, extra = summary_table(summary)
        with open(os.path.join(args.out, "summary.md"), "w", encoding="utf-8") as f:
            f.write(f"# {title}: navigation summary\n\n{summary['mission']['start_utc']} to "
                    f"{summary['mission']['end_utc']}, {summary['mission']['duration_s']:.0f} s, "
                    f"{summary['mission']['epochs']} filter epochs\n\n{table}\n\n")
            f.write("".join(f"- {x}\n" for x in extra))
            f.write("\n" + "".join(f"![{os.path.basename(p)}]({os.path.basename(p)})\n" for p in figs))
    except OSError as e:
        print(f"aidnav-report: {args.out}: cannot write: {e.strerror}", file=sys.stderr)
        return 1
    if show:
        sys.stderr.write(" " * 40 + "\r")
    return 0


def run():
    """Console-script entry point (pyproject.toml [project.scripts])."""
    sys.exit(main())


if __name__ == "__main__":
    run()
