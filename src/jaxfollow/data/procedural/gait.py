"""Gait simulation: heading and ground point, gait phase, planted and swinging feet, then the body.

Paths come from speed ``v(t)`` and yaw rate ``omega(t)`` integrated at the
internal rate.  The gait phase advances with cadence ``v / L(v)`` (step
length :func:`step_length`); a step that has begun completes even when the
walker stops.  Each foot is fixed in the world during stance (planted at
touchdown a little ahead of the body), then swings to its next touchdown with
a smooth profile and a lift; the heel rises in late stance.  A walker whose
walking direction in the body frame ``delta`` is not 0 (a control signal, 0
when absent) faces ``psi - delta``: the feet land ahead along the path at the
body's step width, and steps shorten to ``1 - 0.5 |sin delta|`` of their
length (sidesteps are short).  The body model
(:func:`~jaxfollow.data.procedural.body.body_model`) runs only at the output
frames.
"""

from __future__ import annotations

import numpy as np

from jaxfollow.data.procedural.body import body_model
from jaxfollow.data.procedural.signals import smoothstep

_STEP_COEF = 0.55  # step length L = _STEP_COEF * (H / 1.72) * v**0.7 (m, v in m/s)
_MIN_SWING_RATE = 0.45  # strides/s: a started step completes even when stopping


def step_length(v, step_scale, H):
    """Step length (m) for speed ``v`` (m/s): ``0.55 (H/1.72) v^0.7`` times a style factor."""
    return _STEP_COEF * step_scale * (H / 1.72) * np.maximum(v, 0.0) ** 0.7


def _stance_fraction(v):
    return np.clip(0.64 - 0.04 * v, 0.56, 0.64)


def simulate(controls, fidgets, body, dt, n_pre, out_idx) -> np.ndarray:
    """All clips at once: ``(N, T, 17, 3)`` world joints.

    ``controls``: per clip, arrays at the internal rate; ``fidgets``: per clip,
    standing-movement signals at the output frames.
    """
    n = len(controls)
    stack = lambda key: np.stack([c[key] for c in controls])  # noqa: E731
    v = stack("v")  # (N, Ti)
    omega = stack("omega")
    col = lambda key: body[key][:, None]  # noqa: E731  (N, 1)

    # heading and ground point, integrated at the internal rate, 0 at the first frame
    psi = np.cumsum(omega, axis=1) * dt
    psi = psi - psi[:, n_pre : n_pre + 1] + np.array([c["start_heading"] for c in controls])[:, None]
    delta = np.stack([c.get("delta", np.zeros_like(c["v"])) for c in controls])  # (N, Ti) walking dir. in the body
    psi_body = psi - delta  # where the body faces
    step = v * dt
    gx = np.cumsum(step * np.cos(psi), axis=1)
    gy = np.cumsum(step * np.sin(psi), axis=1)
    start = np.array([c["start_xy"] for c in controls])
    gx += start[:, :1] - gx[:, n_pre : n_pre + 1]
    gy += start[:, 1:] - gy[:, n_pre : n_pre + 1]

    # gait phase (strides): rate = cadence / 2 = v / (2 L(v)); a step that has
    # begun is completed even when the walker stops (minimum swing rate)
    H = col("H")
    L = step_length(v, col("step_scale"), H) * (1.0 - 0.5 * np.abs(np.sin(delta)))
    rate = np.where(v > 1e-6, v / np.maximum(2.0 * L, 1e-9), 0.0)
    beta_int = _stance_fraction(v)
    phase = np.empty_like(v)
    p = np.array([c["phase0"] for c in controls], dtype=np.float64)
    for i in range(v.shape[1]):  # sequential in time, vectorised over clips
        phase[:, i] = p
        b = beta_int[:, i]
        swinging = ((p % 1.0) >= b) | (((p + 0.5) % 1.0) >= b)
        r = np.where(swinging, np.maximum(rate[:, i], _MIN_SWING_RATE), rate[:, i])
        p = p + r * dt

    # touchdown points, world frame: foot planted ahead of the ground point by
    # 0.42 * (stance distance) at the instant its stride begins
    D = 2.0 * L
    a_int = smoothstep(v / 0.25)  # how much the person walks, 0..1
    x_td = 0.42 * beta_int * D

    o = out_idx
    ph = phase[:, o]
    beta = beta_int[:, o]
    feet = {}
    for side, offset, sign, stag in (("r", 0.0, -1.0, "stagger_r"), ("l", 0.5, 1.0, "stagger_l")):
        phl = ph + offset
        kk = np.floor(phl)
        q = phl - kk
        idx0 = np.empty(kk.shape, dtype=np.int64)
        idx1 = np.empty(kk.shape, dtype=np.int64)
        for c in range(n):  # phase is non-decreasing: find each stride's start
            pc = phase[c] + offset
            idx0[c] = np.searchsorted(pc, kk[c], side="left")
            idx1[c] = np.searchsorted(pc, kk[c] + 1.0, side="left")
        last = v.shape[1] - 1
        idx0 = np.clip(idx0, 0, last)
        idx1 = np.clip(idx1, 0, last)

        def touchdown(idx):
            rows = np.arange(n)[:, None]
            fwd = x_td[rows, idx] + body[stag][:, None] * (1.0 - a_int[rows, idx])
            lat = sign * body["foot_w"][:, None] * np.ones_like(fwd)
            ps, pb = psi[rows, idx], psi_body[rows, idx]  # ahead along the path, the step width across the body
            x = gx[rows, idx] + np.cos(ps) * fwd - np.sin(pb) * lat
            y = gy[rows, idx] + np.sin(ps) * fwd + np.cos(pb) * lat
            return x, y

        x0, y0 = touchdown(idx0)
        x1, y1 = touchdown(idx1)
        a_o = a_int[:, o]
        hr = (0.05 + 0.04 * v[:, o]) * a_o  # heel rise at the end of stance (ankle lift, m)
        in_stance = q < beta
        s = np.clip((q - beta) / np.maximum(1.0 - beta, 1e-6), 0.0, 1.0)
        m = 0.65 * smoothstep(s) + 0.35 * s  # foot leaves and lands moving; peak 1.3x its mean speed
        dist = np.hypot(x1 - x0, y1 - y0)
        clearance = (0.045 + 0.01 * v[:, o]) * np.minimum(1.0, dist / 0.4) + 0.01 * (dist > 1e-3)
        lift_stance = hr * np.clip((q - 0.55 * beta) / np.maximum(0.45 * beta, 1e-6), 0.0, 1.0) ** 3
        lift_swing = hr * (1.0 - smoothstep(s / 0.6)) + clearance * (27.0 / 4.0) * s * (1.0 - s) ** 2
        fx = np.where(in_stance, x0, x0 + m * (x1 - x0))
        fy = np.where(in_stance, y0, y0 + m * (y1 - y0))
        fz = col("ankle_h") + np.where(in_stance, lift_stance, lift_swing)
        feet[side] = (fx, fy, fz)

    sig = {key: stack(key)[:, o] for key in ("sx", "sz", "lean", "reach")}
    for key in fidgets[0]:
        sig[key] = np.stack([np.broadcast_to(f[key], ph.shape[1:]) for f in fidgets])
    return body_model(
        body=body,
        gx=gx[:, o], gy=gy[:, o], psi=psi_body[:, o], phase=ph, v=v[:, o], D=D[:, o], beta=beta,
        a=a_int[:, o], feet=feet, sig=sig,
    )

