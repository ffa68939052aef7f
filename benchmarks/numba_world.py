"""The follow-ahead world (velocity mode, noiseless) as a compiled scalar loop: the machine's own limit.

A reference for ``world_throughput.py``: the same world as its numpy
reference (``numpy_world``: diff-drive robot with ``substeps`` exact-arc
sub-steps and acceleration limits, the §3.2.2.2 reward, the 10-frame
relative observation scaled to [-1, 1], an action that depends on the
observation), written as one loop per episode and compiled by numba, with
the episodes spread over all cores (``prange``).  Everything an episode
needs lives in registers or a 100-number history; each step writes the
episode's 100-number observation, as the JAX world does.  This is about as
fast as this world can run on the machine's CPU without hand-written SIMD,
so ``JAX / numba`` says how much of the machine the JAX world uses.

numba is optional (``pip install -e .[bench]``); without it :func:`available`
is False and the benchmark skips this row.
"""

from __future__ import annotations

import math

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - optional
    numba = None

POS_SCALE, VEL_SCALE, ANGLE_SCALE = 6.0, 1.8, math.pi


def available() -> bool:
    return numba is not None


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _clip(x, lo, hi):
    return min(max(x, lo), hi)


def _run(person, start, steps, limits, obs_out):
    """``person (B, T+1, 5)`` (x, y, theta, v, w), ``start (B, 3)`` relative robot start,
    ``limits`` = (max_v, min_v, max_w, max_acc, max_ang_acc, dt, substeps).
    Returns per-episode reward sums ``(B,)``; writes the last observation into ``obs_out (B, 100)``."""
    max_v, min_v, max_w, max_acc, max_ang_acc, dt, substeps = limits
    n_sub = int(substeps)
    h = dt / n_sub
    B = person.shape[0]
    T1 = person.shape[1]
    total = np.zeros(B)
    for b in numba.prange(B):
        hist = np.empty((10, 10))
        vec = obs_out[b]
        px0, py0, pt0 = person[b, 0, 0], person[b, 0, 1], person[b, 0, 2]
        c0, s0 = math.cos(pt0), math.sin(pt0)
        x = px0 + c0 * start[b, 0] - s0 * start[b, 1]
        y = py0 + s0 * start[b, 0] + c0 * start[b, 1]
        th = _wrap(pt0 + start[b, 2])
        v = 0.0
        w = 0.0
        for k in range(10):
            hist[k, 0], hist[k, 1], hist[k, 2], hist[k, 3], hist[k, 4] = x, y, th, v, w
            for j in range(5):
                hist[k, 5 + j] = person[b, 0, j]
        acc = 0.0
        for t in range(steps):
            # observation of the current history, newest first (the numpy reference's _obs_vec)
            rx, ry, rt = hist[0, 5], hist[0, 6], hist[0, 7]
            cr, sr = math.cos(rt), math.sin(rt)
            for k in range(10):
                for who in range(2):
                    o = 5 * who
                    dx = hist[k, o] - rx
                    dy = hist[k, o + 1] - ry
                    base = 10 * k + o
                    vec[base] = _clip((cr * dx + sr * dy) / POS_SCALE, -1.0, 1.0)
                    vec[base + 1] = _clip((-sr * dx + cr * dy) / POS_SCALE, -1.0, 1.0)
                    vec[base + 2] = _clip(_wrap(hist[k, o + 2] - rt) / ANGLE_SCALE, -1.0, 1.0)
                    vec[base + 3] = _clip(hist[k, o + 3] / VEL_SCALE, -1.0, 1.0)
                    vec[base + 4] = _clip(hist[k, o + 4] / VEL_SCALE, -1.0, 1.0)
            a0 = _clip(0.3 + 0.1 * math.tanh(vec[0]), -1.0, 1.0)
            a1 = _clip(0.05 + 0.1 * math.tanh(vec[1]), -1.0, 1.0)
            cv = _clip(a0 * max_v, min_v, max_v)
            cw = _clip(a1 * max_w, -max_w, max_w)
            for _ in range(n_sub):
                nv = v + _clip(cv - v, -max_acc * h, max_acc * h)
                nw = w + _clip(cw - w, -max_ang_acc * h, max_ang_acc * h)
                mv, mw = 0.5 * (v + nv), 0.5 * (w + nw)
                half = 0.5 * mw * h
                sinc = math.sin(half) / half if abs(half) > 1e-9 else 1.0
                chord = mv * h * sinc
                mid = th + half
                x += chord * math.cos(mid)
                y += chord * math.sin(mid)
                th = _wrap(th + 2.0 * half)
                v, w = nv, nw
            tp = min(t + 1, T1 - 1)
            qx, qy, qt = person[b, tp, 0], person[b, tp, 1], person[b, tp, 2]
            dx, dy = x - qx, y - qy
            d = math.sqrt(dx * dx + dy * dy)
            cp, sp = math.cos(qt), math.sin(qt)
            alpha = math.degrees(math.atan2(-sp * dx + cp * dy, cp * dx + sp * dy))
            if d < 0.5 or d > 5.0:
                rd = -1.0
            elif d < 1.0:
                rd = -(1.0 - d)
            elif d <= 2.0:
                rd = 0.5 * (0.5 - abs(d - 1.5))
            else:
                rd = -0.25 * (d - 1.0)
            if abs(alpha) < 25.0:
                ro = 0.5 * (25.0 - abs(alpha)) / 25.0
            else:
                ro = -0.25 * abs(alpha) / 180.0
            acc += _clip(rd + ro, -1.0, 1.0)
            for k in range(9, 0, -1):
                for j in range(10):
                    hist[k, j] = hist[k - 1, j]
            hist[0, 0], hist[0, 1], hist[0, 2], hist[0, 3], hist[0, 4] = x, y, th, v, w
            for j in range(5):
                hist[0, 5 + j] = person[b, tp, j]
        total[b] = acc
    return total


if numba is not None:
    _wrap = numba.njit(inline="always")(_wrap)
    _clip = numba.njit(inline="always")(_clip)
    _run_jit = numba.njit(parallel=True, fastmath=False, cache=False)(_run)
    _run_serial = numba.njit(parallel=False, fastmath=False, cache=False)(_run)


def run(person: np.ndarray, start: np.ndarray, steps: int, cfg, parallel: bool = True):
    """Reward sums ``(B,)`` and the last observations ``(B, 100)`` of ``steps`` steps (compiled on first call)."""
    if numba is None:
        raise RuntimeError("numba is not installed: pip install -e .[bench]")
    rp = cfg.robot
    limits = np.array([rp.max_v, rp.min_v, rp.max_w, rp.max_acc, rp.max_ang_acc, cfg.dt, rp.substeps], np.float64)
    obs = np.zeros((person.shape[0], 100))
    f = _run_jit if parallel else _run_serial
    total = f(np.ascontiguousarray(person, np.float64), np.ascontiguousarray(start, np.float64), int(steps), limits, obs)
    return total, obs
