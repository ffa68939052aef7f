"""Smooth random signals of the procedural generator: smoothstep, smooth noise, standing movements."""

from __future__ import annotations

import numpy as np


def smoothstep(x):
    """``3 x^2 - 2 x^3`` of ``x`` clipped to [0, 1]: 0 below 0, 1 above 1, zero slope at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def smooth_noise(rng, t, timescale, n_waves=16):
    """Smooth zero-mean noise with unit variance over time ``t`` ``(n,) -> (n,)``.

    Random Fourier features of a squared-exponential process with length
    ``timescale`` seconds (cheap, vectorised, no filtering); evaluated on a
    grid of ``timescale / 12`` and interpolated linearly when ``t`` is finer.
    """
    w = rng.normal(0.0, 1.0 / timescale, size=n_waves)
    ph = rng.uniform(0.0, 2.0 * np.pi, size=n_waves)
    t = np.asarray(t, dtype=np.float64)
    h = timescale / 12.0
    if t.size > 2 and (t[-1] - t[0]) / h + 2 < t.size:
        grid = np.arange(t[0], t[-1] + h, h)
        vals = np.sqrt(2.0 / n_waves) * np.cos(np.outer(grid, w) + ph).sum(axis=1)
        return np.interp(t, grid, vals)
    return np.sqrt(2.0 / n_waves) * np.cos(np.outer(t, w) + ph).sum(axis=1)


def fidget_signals(rng, t) -> dict:
    """Small standing movements: per signal name, unit-scale smooth noise over ``t`` (weighted
    by the body model), and ``f_amp``, the clip's overall amplitude."""
    names = ("f_sway_y", "f_sway_x", "f_rho", "f_twist", "f_head_yaw", "f_head_pitch",
             "f_arm_r", "f_arm_l", "f_elb_r", "f_elb_l", "f_roll")
    scales = (3.0, 2.5, 3.0, 2.5, 1.8, 2.0, 2.0, 2.0, 1.5, 1.5, 3.0)
    out = {n: smooth_noise(rng, t, s) for n, s in zip(names, scales)}
    out["f_amp"] = rng.uniform(0.6, 1.4)
    return out

