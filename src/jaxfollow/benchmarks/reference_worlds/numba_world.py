"""The follow-ahead world (velocity mode, noiseless) as compiled loops: what ordinary compiled code reaches here.

A reference for ``benchmarks.world_throughput``: the same world as
:mod:`benchmarks.reference_worlds.numpy_world` (diff-drive robot with
``substeps`` exact-arc sub-steps and acceleration limits, the §3.2.2.2
reward, the 10-frame relative observation scaled to [-1, 1], the action of
``numpy_policy``, which depends on the observation; each step writes every
episode's 100-number observation, as the JAX world does), compiled by numba
over all cores (``prange``), in two forms:

* :func:`run`: one float64 loop per episode with library trigonometry (what
  a straightforward C or numba port would be; equals the numpy world);
* :func:`run_lanes`: float32, the episodes as the innermost loop (vectorised
  by LLVM), polynomial sin/cos/atan2 (``follow.fastmath``'s), the heading
  propagated by small rotations (``robot.robot_step``) and the history as a
  ring buffer: the fastest form written here, a practical ceiling for this
  world on the machine.

``JAX / numba`` says how much of the machine the JAX world uses.  numba is
optional (``pip install -e .[bench]``); without it :func:`available` is False
and the benchmark skips these rows.
"""

from __future__ import annotations

import math

import numpy as np

from jaxfollow.follow import fastmath
from jaxfollow.follow.world import obs

try:
    import numba
except ImportError:  # pragma: no cover - optional
    numba = None

# the observation's scales (follow.obs), as Python floats for numba
POS_SCALE, VEL_SCALE, ANGLE_SCALE = float(obs.POS_SCALE), float(obs.VEL_SCALE), float(obs.ANGLE_SCALE)


def available() -> bool:
    """True when numba is installed (the ``bench`` extra)."""
    return numba is not None


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _clip(x, lo, hi):
    return min(max(x, lo), hi)


def _run(person, start, steps, limits, obs_out):
    """``person (B, T+1, 5)`` (x, y, theta, v, w), ``start (B, 3)`` relative robot start (m, m, rad),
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
            # observation of the current history, newest first (numpy_world.obs_vector)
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


# ----------------------------------------------------------------------------- lanes (SIMD) form
#
# The same world with the episodes as the innermost loop (float32 "lanes"),
# polynomial sin/cos/atan2 (the coefficients of jaxfollow.follow.fastmath),
# the robot's heading propagated by small rotations (robot.robot_step), and
# the history as a ring buffer: loops LLVM vectorises, the fastest form of
# this world written here.

# the polynomial coefficients of jaxfollow.follow.fastmath (sin, cos, atan)
_S, _C, _A = fastmath.SIN_COEFFS, fastmath.COS_COEFFS, fastmath.ATAN_COEFFS


def _floorf(x):
    """floor (|x| < 2**31) by truncation and a select: branch-free, vectorisable."""
    t = np.float32(np.int32(x))
    return t - np.float32(1.0) if t > x else t


def _sincos(x):
    q = _floorf(x * np.float32(2.0 / math.pi) + np.float32(0.5))
    r = x - q * np.float32(math.pi / 2)
    r2 = r * r
    sp = r + r * r2 * (np.float32(_S[0]) + r2 * (np.float32(_S[1]) + r2 * (np.float32(_S[2]) + r2 * np.float32(_S[3]))))
    cp = np.float32(1.0) - np.float32(0.5) * r2 + r2 * r2 * (
        np.float32(_C[0]) + r2 * (np.float32(_C[1]) + r2 * (np.float32(_C[2]) + r2 * np.float32(_C[3]))))
    k = np.int32(q) & 3  # quadrant (two's complement: -1 & 3 = 3)
    odd = (k & 1) == 1
    sn = cp if odd else sp
    cs = sp if odd else cp
    sn = -sn if k >= 2 else sn
    cs = -cs if (k == 1) | (k == 2) else cs
    return sn, cs


def _atan2(y, x):
    ax, ay = abs(x), abs(y)
    hi, lo = max(ax, ay), min(ax, ay)
    a = lo / max(hi, np.float32(1e-30))
    a2 = a * a
    p = np.float32(_A[7])
    p = p * a2 + np.float32(_A[6])
    p = p * a2 + np.float32(_A[5])
    p = p * a2 + np.float32(_A[4])
    p = p * a2 + np.float32(_A[3])
    p = p * a2 + np.float32(_A[2])
    p = p * a2 + np.float32(_A[1])
    p = p * a2 + np.float32(_A[0])
    t = a + a * a2 * p
    t = np.float32(0.5 * math.pi) - t if ay > ax else t
    t = np.float32(math.pi) - t if x < 0 else t
    return -t if y < 0 else t


def _tanh1(x):
    """tanh on [-1, 1] (the observation is clipped there): the [7/6] Pade form, error < 1e-7."""
    x2 = x * x
    return x * (np.float32(135135.0) + x2 * (np.float32(17325.0) + x2 * (np.float32(378.0) + x2))) / (
        np.float32(135135.0) + x2 * (np.float32(62370.0) + x2 * (np.float32(3150.0) + x2 * np.float32(28.0))))


def _wrapf(a):
    return a - np.float32(2 * math.pi) * _floorf((a + np.float32(math.pi)) * np.float32(0.5 / math.pi))


def _clipf(x, lo, hi):
    return min(max(x, lo), hi)


def _run_lanes_chunk(pers_all, sx_all, sy_all, sth_all, steps, lim, obs_all, tot_all, a0_, L):
    """Lanes ``a0_ .. a0_ + L`` of all episodes: ``pers_all (T1, 5, B)`` float32, starts ``(B,)`` each;
    writes their observations into ``obs_all (100, B)`` and reward sums into ``tot_all (B,)``.

    Every inner loop runs over the lanes and is branch-free (selects), so LLVM vectorises it.
    """
    max_v, min_v, max_w, max_acc, max_ang_acc, dt = lim[0], lim[1], lim[2], lim[3], lim[4], lim[5]
    n_sub = int(lim[6])
    h = np.float32(dt / n_sub)
    dv, dw = max_acc * h, max_ang_acc * h
    T1 = pers_all.shape[0]
    # contiguous copies of this chunk's lanes (slices of the lane axis lose the unit stride LLVM vectorises on)
    pers = np.ascontiguousarray(pers_all[:, :, a0_:a0_ + L])
    obs = np.empty((100, L), np.float32)
    tot = np.zeros(L, np.float32)
    sx, sy, sth = sx_all[a0_:a0_ + L].copy(), sy_all[a0_:a0_ + L].copy(), sth_all[a0_:a0_ + L].copy()
    f32 = np.float32
    one = f32(1.0)
    x = np.empty(L, np.float32)
    y = np.empty(L, np.float32)
    th = np.empty(L, np.float32)
    v = np.zeros(L, np.float32)
    w = np.zeros(L, np.float32)
    cv = np.empty(L, np.float32)
    cw = np.empty(L, np.float32)
    c = np.empty(L, np.float32)
    s = np.empty(L, np.float32)
    hist = np.empty((10, 10, L), np.float32)  # ring buffer over its first axis
    cr = np.empty(L, np.float32)
    sr = np.empty(L, np.float32)
    for l in range(L):
        s0, c0 = _sincos(pers[0, 2, l])
        x[l] = pers[0, 0, l] + c0 * sx[l] - s0 * sy[l]
        y[l] = pers[0, 1, l] + s0 * sx[l] + c0 * sy[l]
        th[l] = _wrapf(pers[0, 2, l] + sth[l])
    for k in range(10):
        for l in range(L):
            hist[k, 0, l] = x[l]
            hist[k, 1, l] = y[l]
            hist[k, 2, l] = th[l]
            hist[k, 3, l] = f32(0.0)
            hist[k, 4, l] = f32(0.0)
        for j in range(5):
            for l in range(L):
                hist[k, 5 + j, l] = pers[0, j, l]
    head = 0
    inv_p, inv_v, inv_a = f32(1.0 / POS_SCALE), f32(1.0 / VEL_SCALE), f32(1.0 / ANGLE_SCALE)
    for t in range(steps):
        for l in range(L):
            sr[l], cr[l] = _sincos(hist[head, 7, l])
        for k in range(10):
            slot = (head - k) % 10
            for who in range(2):
                o = 5 * who
                base = 10 * k + o
                for l in range(L):
                    dx = hist[slot, o, l] - hist[head, 5, l]
                    dy = hist[slot, o + 1, l] - hist[head, 6, l]
                    obs[base, l] = _clipf((cr[l] * dx + sr[l] * dy) * inv_p, -one, one)
                    obs[base + 1, l] = _clipf((-sr[l] * dx + cr[l] * dy) * inv_p, -one, one)
                    obs[base + 2, l] = _clipf(_wrapf(hist[slot, o + 2, l] - hist[head, 7, l]) * inv_a, -one, one)
                    obs[base + 3, l] = _clipf(hist[slot, o + 3, l] * inv_v, -one, one)
                    obs[base + 4, l] = _clipf(hist[slot, o + 4, l] * inv_v, -one, one)
        tp = min(t + 1, T1 - 1)
        head = (head + 1) % 10
        for l in range(L):
            a0 = _clipf(f32(0.3) + f32(0.1) * _tanh1(obs[0, l]), -one, one)
            a1 = _clipf(f32(0.05) + f32(0.1) * _tanh1(obs[1, l]), -one, one)
            cv[l] = _clipf(a0 * max_v, min_v, max_v)
            cw[l] = _clipf(a1 * max_w, -max_w, max_w)
            s[l], c[l] = _sincos(th[l])
        for _ in range(n_sub):
            for l in range(L):
                nv = v[l] + _clipf(cv[l] - v[l], -dv, dv)
                nw = w[l] + _clipf(cw[l] - w[l], -dw, dw)
                mv, mw = f32(0.5) * (v[l] + nv), f32(0.5) * (w[l] + nw)
                half = f32(0.5) * mw * h
                x2 = half * half
                ch = one - x2 * (f32(0.5) - x2 * (f32(1.0 / 24.0) - x2 * f32(1.0 / 720.0)))
                sx_ = one - x2 * (f32(1.0 / 6.0) - x2 * (f32(1.0 / 120.0) - x2 * f32(1.0 / 5040.0)))
                sh = half * sx_
                chord = mv * h * sx_
                cl, sl = c[l], s[l]
                cm, sm = cl * ch - sl * sh, sl * ch + cl * sh
                x[l] += chord * cm
                y[l] += chord * sm
                c[l], s[l] = cm * ch - sm * sh, sm * ch + cm * sh
                th[l] += f32(2.0) * half
                v[l], w[l] = nv, nw
        for l in range(L):
            th[l] = _wrapf(th[l])
            dx, dy = x[l] - pers[tp, 0, l], y[l] - pers[tp, 1, l]
            d = math.sqrt(dx * dx + dy * dy)
            sp_, cp_ = _sincos(pers[tp, 2, l])
            alpha = abs(_atan2(-sp_ * dx + cp_ * dy, cp_ * dx + sp_ * dy)) * f32(180.0 / math.pi)
            rd = f32(0.5) * (f32(0.5) - abs(d - f32(1.5))) if d <= 2.0 else f32(-0.25) * (d - one)
            rd = -(one - d) if d < 1.0 else rd
            rd = -one if (d < 0.5) | (d > 5.0) else rd
            ro = f32(0.5) * (f32(25.0) - alpha) * f32(1.0 / 25.0) if alpha < 25.0 else f32(-0.25 / 180.0) * alpha
            tot[l] += _clipf(rd + ro, -one, one)
            hist[head, 0, l] = x[l]
            hist[head, 1, l] = y[l]
            hist[head, 2, l] = th[l]
            hist[head, 3, l] = v[l]
            hist[head, 4, l] = w[l]
        for j in range(5):
            for l in range(L):
                hist[head, 5 + j, l] = pers[tp, j, l]
    obs_all[:, a0_:a0_ + L] = obs
    tot_all[a0_:a0_ + L] = tot


def _run_lanes(pers, sx, sy, sth, steps, lim, obs, tot, chunk):
    """All episodes, ``chunk`` lanes per task, tasks over the cores (``pers (T1, 5, B)``; ``obs (100, B)``)."""
    B = pers.shape[2]
    n = (B + chunk - 1) // chunk
    for i in numba.prange(n):
        a = i * chunk
        _run_lanes_chunk(pers, sx, sy, sth, steps, lim, obs, tot, a, min(chunk, B - a))


if numba is not None:
    _floorf = numba.njit(inline="always", fastmath=True)(_floorf)
    _tanh1 = numba.njit(inline="always", fastmath=True)(_tanh1)
    _sincos = numba.njit(inline="always", fastmath=True)(_sincos)
    _atan2 = numba.njit(inline="always", fastmath=True)(_atan2)
    _wrapf = numba.njit(inline="always", fastmath=True)(_wrapf)
    _clipf = numba.njit(inline="always", fastmath=True)(_clipf)
    _run_lanes_chunk = numba.njit(fastmath=True)(_run_lanes_chunk)
    _run_lanes = numba.njit(parallel=True, fastmath=True)(_run_lanes)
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


def run_lanes(person: np.ndarray, start: np.ndarray, steps: int, cfg, chunk: int = 256):
    """The lanes form (float32): reward sums ``(B,)`` and last observations ``(B, 100)``."""
    if numba is None:
        raise RuntimeError("numba is not installed: pip install -e .[bench]")
    rp = cfg.robot
    lim = np.array([rp.max_v, rp.min_v, rp.max_w, rp.max_acc, rp.max_ang_acc, cfg.dt, rp.substeps], np.float32)
    pers = np.ascontiguousarray(np.transpose(person, (1, 2, 0)), np.float32)
    st = np.asarray(start, np.float32)
    B = person.shape[0]
    obs = np.zeros((100, B), np.float32)
    tot = np.zeros(B, np.float32)
    _run_lanes(pers, np.ascontiguousarray(st[:, 0]), np.ascontiguousarray(st[:, 1]), np.ascontiguousarray(st[:, 2]),
               int(steps), lim, obs, tot, int(chunk))
    return tot, obs.T
