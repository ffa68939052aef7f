"""Control signals per motion kind, at the internal rate (the ground paths and the sit/stand blends).

Each control function ``(rng, t, duration) -> dict`` returns arrays over
``t`` (internal time, seconds, 0 = first output frame, covering the padding):
``v`` (m/s), ``omega`` (yaw rate, rad/s), ``sx``/``sz`` (1 = seated:
horizontal and vertical hip blend), ``lean`` (extra trunk pitch, rad),
``reach`` (arm reach during a transfer, 0..1), and ``speed_req`` (float, the
requested walking speed); :func:`off_axis_episode` adds ``delta`` (the walking
direction in the body frame, rad: 0 forward, pi backward, +pi/2 to the left).
:func:`path_controls` gives the same signals for a given ground path.
"""

from __future__ import annotations

import numpy as np

from jaxfollow.data.procedural.signals import smooth_noise, smoothstep

#: Every motion kind the generator knows, in the order of the default mix.
KINDS: tuple[str, ...] = (
    "straight",
    "circle",
    "s_curve",
    "u_turn",
    "random_curve",
    "start_stop",
    "speed_change",
    "stand",
    "sit_to_stand",
    "stand_to_sit",
)

#: Kinds in which the person walks (most of the time).
WALKING_KINDS: tuple[str, ...] = tuple(k for k in KINDS if k not in ("stand", "sit_to_stand", "stand_to_sit"))

#: Walking speed range, m/s.
SPEED_RANGE: tuple[float, float] = (0.3, 1.8)


def _base(t):
    z = np.zeros_like(t)
    return dict(v=z.copy(), omega=z.copy(), sx=z.copy(), sz=z.copy(), lean=z.copy(), reach=z.copy())


def _walk_speed(rng, t, v0, rel=0.03):
    v = v0 * (1.0 + rel * smooth_noise(rng, t, 2.0))
    return np.clip(v, *SPEED_RANGE)


def _wander(rng, t, v, kappa=0.04):
    """Yaw rate of a gently wandering walker: curvature noise times speed."""
    return v * kappa * smooth_noise(rng, t, 2.5)


def _straight(rng, t, duration):
    c = _base(t)
    v0 = rng.uniform(*SPEED_RANGE)
    c["v"] = _walk_speed(rng, t, v0)
    c["omega"] = _wander(rng, t, c["v"], 0.02)
    c["speed_req"] = v0
    return c


def _circle(rng, t, duration):
    c = _base(t)
    v0 = rng.uniform(0.3, 1.3)
    radius = rng.uniform(max(1.2, v0 / 0.8), 5.0)
    c["v"] = _walk_speed(rng, t, v0)
    c["omega"] = rng.choice([-1.0, 1.0]) * c["v"] / radius
    c["speed_req"] = v0
    return c


def _s_curve(rng, t, duration):
    c = _base(t)
    v0 = rng.uniform(0.4, 1.6)
    kmax = rng.uniform(0.15, 0.5)  # 1/m: tightest radius 2-6.7 m
    period = rng.uniform(6.0, 12.0)
    c["v"] = _walk_speed(rng, t, v0)
    c["omega"] = c["v"] * kmax * np.sin(2.0 * np.pi * t / period + rng.uniform(0, 2 * np.pi))
    c["speed_req"] = v0
    return c


def _u_turn(rng, t, duration):
    c = _base(t)
    v0 = rng.uniform(0.4, 1.5)
    v_turn = min(v0, rng.uniform(0.4, 0.9))
    radius = rng.uniform(0.6, 1.5)
    t_turn = float(np.clip(2.0 * np.pi * radius / v_turn, 2.0, 8.0))
    t0 = rng.uniform(0.25, 0.55) * max(duration - t_turn, 0.0)
    u = (t - t0) / t_turn
    inside = (u >= 0) & (u <= 1)
    # raised-cosine yaw rate, integral = pi (half a turn)
    omega = np.where(inside, (np.pi / t_turn) * (1.0 - np.cos(2.0 * np.pi * u)), 0.0)
    slow = np.clip(1.0 - np.abs(2.0 * (t - t0 - 0.5 * t_turn) / (t_turn + 2.0)), 0.0, 1.0)
    v = _walk_speed(rng, t, v0) - (v0 - v_turn) * smoothstep(slow * 1.5)
    c["v"] = np.clip(v, *SPEED_RANGE)
    c["omega"] = rng.choice([-1.0, 1.0]) * omega
    c["speed_req"] = v0
    return c


def _random_curve(rng, t, duration):
    c = _base(t)
    v0 = rng.uniform(0.3, 1.6)
    kappa = rng.uniform(0.15, 0.4) * smooth_noise(rng, t, rng.uniform(0.8, 1.5))
    c["v"] = _walk_speed(rng, t, v0, rel=0.05)
    c["omega"] = np.clip(c["v"] * kappa, -1.0, 1.0)
    c["speed_req"] = v0
    return c


def _start_stop(rng, t, duration):
    c = _base(t)
    v0 = rng.uniform(0.6, 1.6)
    n_stops = 1 if duration < 14.0 else 2
    seg = max(duration, 1e-3) / n_stops
    m = np.ones_like(t)
    for s in range(n_stops):
        td, ts, ta = rng.uniform(0.8, 1.5), rng.uniform(1.5, 3.5), rng.uniform(0.8, 1.5)
        w = td + ts + ta
        if w > 0.8 * seg:  # short clips: squeeze the stop into its segment
            f = 0.8 * seg / w
            td, ts, ta, w = td * f, ts * f, ta * f, 0.8 * seg
        a = s * seg + rng.uniform(0.05, 0.2) * seg
        a = min(a, s * seg + seg - w)
        stop = smoothstep((t - a) / td) * (1.0 - smoothstep((t - a - td - ts) / ta))
        m *= 1.0 - stop
    v = _walk_speed(rng, t, v0) * m
    c["v"] = v
    c["omega"] = _wander(rng, t, v, 0.08)
    c["speed_req"] = v0
    return c


def _speed_change(rng, t, duration):
    c = _base(t)
    mid, amp = rng.uniform(0.9, 1.2), rng.uniform(0.35, 0.65)
    period = rng.uniform(5.0, 10.0)
    v = mid + amp * np.sin(2.0 * np.pi * t / period + rng.uniform(0, 2 * np.pi))
    v = v + 0.12 * smooth_noise(rng, t, 1.5)
    c["v"] = np.clip(v, 0.35, 1.75)
    c["omega"] = _wander(rng, t, c["v"], 0.08)
    c["speed_req"] = mid
    return c


def _stand(rng, t, duration):
    c = _base(t)
    c["speed_req"] = 0.0
    return c


def _transfer(rng, t, duration, to_stand: bool):
    """Sit-to-stand (``to_stand``) or stand-to-sit: seat blend and trunk lean (§3.3)."""
    c = _base(t)
    t_tr = min(rng.uniform(1.8, 3.0), 0.8 * max(duration, 1e-3))
    t0 = rng.uniform(0.15, 0.5) * max(duration - t_tr, 0.0)
    u = np.clip((t - t0) / max(t_tr, 1e-3), 0.0, 1.0)  # 0 seated .. 1 standing
    if not to_stand:
        u = 1.0 - u
    c["sx"] = 1.0 - smoothstep((u - 0.08) / 0.55)  # hip goes forward over the feet first
    c["sz"] = 1.0 - smoothstep((u - 0.28) / 0.62)  # then up (seat-off), knees extend
    bump = np.sin(np.pi * np.clip(u / 0.78, 0.0, 1.0)) ** 2  # trunk forward, then up
    c["lean"] = rng.uniform(0.45, 0.7) * bump
    c["reach"] = bump
    c["speed_req"] = 0.0
    return c


#: Control function per motion kind (the keys are :data:`KINDS`).
CONTROLS = {
    "straight": _straight,
    "circle": _circle,
    "s_curve": _s_curve,
    "u_turn": _u_turn,
    "random_curve": _random_curve,
    "start_stop": _start_stop,
    "speed_change": _speed_change,
    "stand": _stand,
    "sit_to_stand": lambda rng, t, d: _transfer(rng, t, d, True),
    "stand_to_sit": lambda rng, t, d: _transfer(rng, t, d, False),
}


def off_axis_episode(rng, c: dict, t, duration) -> float:
    """Turn the body away from the walking direction for one episode of a walking clip, in place: ``c["delta"]``.

    Real people step aside, walk diagonally and back up; the generator's walkers otherwise always move the way
    they face.  One episode: the body turns (0.5-1.2 s) until the walking direction is ``delta0`` in the body
    frame (uniform over all directions), holds it 3-8 s and turns back; meanwhile the speed falls to 0.5-0.85 of
    the clip's (people step slower off their axis).  The ground path is unchanged, the body rotates about it.

    Returns:
      ``delta0`` (rad).
    """
    delta0 = rng.uniform(-np.pi, np.pi)
    ramp, hold = rng.uniform(0.5, 1.2), rng.uniform(3.0, 8.0)
    t0 = rng.uniform(0.0, max(duration - 2 * ramp - hold, 0.0) + 1e-9) - 0.5 * ramp
    env = smoothstep((t - t0) / ramp) * (1.0 - smoothstep((t - t0 - ramp - hold) / ramp))
    c["delta"] = delta0 * env
    c["v"] = c["v"] * (1.0 - (1.0 - rng.uniform(0.5, 0.85)) * env)
    return float(delta0)


def path_controls(piece: np.ndarray, path_fps: float, t: np.ndarray, smooth_s: float) -> dict:
    """Speed and yaw rate at internal times ``t`` (s, 0 = first clip frame) following ``piece (n, 2)``.

    Times outside the piece hold its end velocities (the padding simulated
    before and after a clip).
    """
    from scipy.interpolate import CubicSpline
    from scipy.ndimage import gaussian_filter1d

    tp = np.arange(piece.shape[0]) / path_fps
    spline = CubicSpline(tp, piece, axis=0)
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    tc = np.clip(t, 0.0, tp[-1])
    vel = spline(tc, 1)  # (Ti, 2) m/s
    if smooth_s > 0:
        vel = gaussian_filter1d(vel, smooth_s / dt, axis=0, mode="nearest")
    speed = np.hypot(vel[:, 0], vel[:, 1])
    psi = np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]))
    moving = smoothstep(speed / 0.3)
    omega = np.clip(np.gradient(psi, dt) * moving, -1.5, 1.5)
    c = _base(t)
    c["v"] = np.clip(speed, 0.0, SPEED_RANGE[1])
    c["omega"] = omega
    i0 = int(np.argmin(np.abs(t)))
    c["start_xy"] = piece[0].copy()
    c["start_heading"] = float(psi[i0])
    return c

