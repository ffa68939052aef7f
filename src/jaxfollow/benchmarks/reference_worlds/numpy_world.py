"""The follow-ahead world (velocity mode, noiseless) in numpy, batched over episodes.

The same world as ``jaxfollow.follow.world`` with ``action="velocity"`` and
no observation noise: the diff-drive robot with ``substeps`` exact-arc
sub-steps and acceleration limits (§3.2.2), the §3.2.2.2 reward (distance and
orientation terms, clipped to [-1, 1]) and the 10-frame relative observation
(``follow.obs``, scaled to [-1, 1]); ``tests/test_benchmarks.py`` checks it
against the JAX world.  :func:`numpy_policy` is the benchmark's action, the
one the JAX runner and the numba world use.
"""

from __future__ import annotations

import numpy as np

from jaxfollow.follow.world.obs import ANGLE_SCALE, POS_SCALE, VEL_SCALE

HISTORY = 10  # frames in the observation


def _wrap(a):
    return np.mod(a + np.pi, 2 * np.pi) - np.pi


def numpy_policy(vec: np.ndarray) -> np.ndarray:
    """The benchmark's action ``(B, 2)`` in [-1, 1] units from the observation ``(B, 100)``.

    ``(0.3, 0.05) + 0.1 tanh(vec[:, :2])``: it depends on the state, so a
    compiler cannot hoist it out of the loop.
    """
    return np.array([[0.3, 0.05]]) + 0.1 * np.tanh(vec[:, :2])


def obs_vector(hist: np.ndarray) -> np.ndarray:
    """The observation ``(B, 100)`` of the history ``hist (B, 10, 10)``, newest frame first.

    A frame is robot (x, y, theta, v, w) then person (x, y, theta, v, w)
    (m, rad, m/s, rad/s); positions and headings are taken relative to the
    newest person pose and scaled by ``follow.obs``'s scales, then clipped to [-1, 1].
    """
    ref = hist[:, 0, 5:8]
    c, s = np.cos(ref[:, 2])[:, None], np.sin(ref[:, 2])[:, None]
    out = []
    for cols in ((0, 1, 2, 3, 4), (5, 6, 7, 8, 9)):
        dx = hist[:, :, cols[0]] - ref[:, 0:1]
        dy = hist[:, :, cols[1]] - ref[:, 1:2]
        out += [(c * dx + s * dy) / POS_SCALE, (-s * dx + c * dy) / POS_SCALE,
                _wrap(hist[:, :, cols[2]] - ref[:, 2:3]) / float(ANGLE_SCALE),
                hist[:, :, cols[3]] / VEL_SCALE, hist[:, :, cols[4]] / VEL_SCALE]
    return np.clip(np.stack(out, -1), -1, 1).reshape(hist.shape[0], -1)


def numpy_world(person, start, actions_fn, steps: int, cfg):
    """Run ``steps`` control steps of B episodes; returns rewards ``(steps, B)`` and the last robot pose ``(B, 3)``.

    ``person (B, T+1, 5)``: the person's (x, y, theta, v, w) per step;
    ``start (B, 3)``: the robot's start relative to the person's first pose
    (m, m, rad); ``actions_fn``: observation ``(B, 100)`` -> action ``(B, 2)``
    (clipped to [-1, 1], scaled by the robot's limits); ``cfg``: a
    ``world.EnvConfig`` (its ``robot`` limits and ``dt``).
    """
    rp = cfg.robot
    B = person.shape[0]
    p0 = person[:, 0]
    c, s = np.cos(p0[:, 2]), np.sin(p0[:, 2])
    pose = np.stack([p0[:, 0] + c * start[:, 0] - s * start[:, 1], p0[:, 1] + s * start[:, 0] + c * start[:, 1],
                     _wrap(p0[:, 2] + start[:, 2])], -1)
    vel = np.zeros((B, 2), np.float32)
    row = np.concatenate([pose, vel, p0], -1)
    hist = np.repeat(row[:, None], HISTORY, 1)
    h = cfg.dt / rp.substeps
    rewards = []
    for t in range(steps):
        vec = obs_vector(hist)
        a = np.clip(actions_fn(vec), -1, 1)
        cmd = a * np.array([rp.max_v, rp.max_w])
        cmd[:, 0] = np.clip(cmd[:, 0], rp.min_v, rp.max_v)
        cmd[:, 1] = np.clip(cmd[:, 1], -rp.max_w, rp.max_w)
        for _ in range(rp.substeps):
            nv = vel[:, 0] + np.clip(cmd[:, 0] - vel[:, 0], -rp.max_acc * h, rp.max_acc * h)
            nw = vel[:, 1] + np.clip(cmd[:, 1] - vel[:, 1], -rp.max_ang_acc * h, rp.max_ang_acc * h)
            mv, mw = 0.5 * (vel[:, 0] + nv), 0.5 * (vel[:, 1] + nw)
            half = 0.5 * mw * h
            chord = mv * h * np.sinc(half / np.pi)
            mid = pose[:, 2] + half
            pose = np.stack([pose[:, 0] + chord * np.cos(mid), pose[:, 1] + chord * np.sin(mid),
                             _wrap(pose[:, 2] + 2 * half)], -1)
            vel = np.stack([nv, nw], -1)
        per = person[:, min(t + 1, person.shape[1] - 1)]
        dx, dy = pose[:, 0] - per[:, 0], pose[:, 1] - per[:, 1]
        d = np.hypot(dx, dy)
        cp, sp = np.cos(per[:, 2]), np.sin(per[:, 2])
        alpha = np.rad2deg(np.arctan2(-sp * dx + cp * dy, cp * dx + sp * dy))
        rd = np.where((d < 0.5) | (d > 5), -1.0,
                      np.where(d < 1, -(1 - d), np.where(d <= 2, 0.5 * (0.5 - np.abs(d - 1.5)), -0.25 * (d - 1))))
        ro = np.where(np.abs(alpha) < 25, 0.5 * (25 - np.abs(alpha)) / 25, -0.25 * np.abs(alpha) / 180)
        rewards.append(np.clip(rd + ro, -1, 1))
        row = np.concatenate([pose, vel, per], -1)
        hist = np.concatenate([row[:, None], hist[:, :-1]], 1)
    return np.array(rewards), pose
