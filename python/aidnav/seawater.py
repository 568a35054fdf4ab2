"""Pressure <-> depth in sea water, UNESCO 1983 (Fofonoff & Millard,
UNESCO technical papers in marine science 44, "Algorithms for computation
of fundamental properties of seawater", depth from pressure, p. 25-28).

Check value from the paper: 10000 dbar at 30 deg latitude -> 9712.653 m
(tests compare against gsw as an independent oracle).  Pressure is *gauge*
(sea) pressure in decibar: subtract the atmosphere from an absolute reading.
"""
import math


def depth_from_pressure(p_dbar, latitude_deg):
    """Depth in metres (positive down) for sea pressure p_dbar at latitude."""
    x = math.sin(math.radians(latitude_deg)) ** 2
    # gravity variation with latitude (Anon. 1970) and pressure
    g = 9.780318 * (1.0 + (5.2788e-3 + 2.36e-5 * x) * x) + 1.092e-6 * p_dbar
    return ((((-1.82e-15 * p_dbar + 2.279e-10) * p_dbar - 2.2512e-5) * p_dbar
             + 9.72659) * p_dbar) / g


def pressure_from_depth(depth_m, latitude_deg):
    """Inverse of depth_from_pressure (Newton iteration to 1e-9 dbar)."""
    p = depth_m * 1.01
    for _ in range(30):
        f = depth_from_pressure(p, latitude_deg) - depth_m
        h = 1e-3
        d = (depth_from_pressure(p + h, latitude_deg) - depth_from_pressure(p - h, latitude_deg)) / (2 * h)
        step = f / d
        p -= step
        if abs(step) < 1e-9:
            break
    return p
