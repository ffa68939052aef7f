"""Differential-drive robot for the follow-ahead world (thesis §3.2.1, §3.2.3).

The robot state is a unicycle pose ``(x, y, theta)`` in the world frame
(metres, radians) with actual velocities ``(v, w)`` (m/s, rad/s).  A control
step of ``dt`` seconds (0.2 s = 5 Hz in the world) applies one desired command
``(v, w)``: the command is clipped to the velocity limits, optionally delayed by
``delay_steps`` control steps (actuation delay), then the actual velocity moves
towards it under the acceleration limits while the pose is integrated over
``substeps`` finer steps with the exact-arc (constant-curvature) update.
Optional multiplicative velocity noise models wheel slip.

The defaults let the robot stay ahead of a real walker (a Clearpath Jackal
reaches 2.0 m/s; ETH/UCY pedestrians walk at 1.2 m/s median, up to 1.7 m/s);
:meth:`RobotParams.thesis` gives the settings of the thesis simulation
(follow-notes.md: 1.0 m/s, 2.1 rad/s, 2 m/s², 2 rad/s², 0.2 m footprint).

All functions are pure and jit/vmap-able; batching is by ``jax.vmap``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxfollow.follow import fastmath
from jaxfollow.follow.geometry import wrap_angle


@struct.dataclass
class RobotParams:
    """Limits and dynamics of the differential-drive robot.

    Attributes:
      max_v: forward speed limit, m/s.
      min_v: reverse speed limit (negative), m/s.
      max_w: angular speed limit, rad/s (symmetric).
      max_acc: linear acceleration limit, m/s².
      max_ang_acc: angular acceleration limit, rad/s².
      radius: footprint radius, m (collision checks use it).
      substeps: integration substeps per control step (static).
      delay_steps: actuation delay in control steps (static); 0 = none.
      vel_noise: std of the multiplicative velocity noise (wheel slip); 0 = none.
    """

    max_v: float = 2.0
    min_v: float = -0.5
    max_w: float = 2.0
    max_acc: float = 2.0
    max_ang_acc: float = 3.0
    radius: float = 0.2
    substeps: int = struct.field(pytree_node=False, default=4)
    delay_steps: int = struct.field(pytree_node=False, default=0)
    vel_noise: float = 0.0

    @classmethod
    def thesis(cls, **overrides) -> "RobotParams":
        """The Jackal settings of the thesis simulation (follow-notes.md)."""
        kw = dict(max_v=1.0, min_v=-0.5, max_w=2.1, max_acc=2.0, max_ang_acc=2.0, radius=0.2)
        kw.update(overrides)
        return cls(**kw)

    @classmethod
    def from_dict(cls, d: dict | None) -> "RobotParams":
        """Build from a dict (unknown keys raise ``ValueError``); ``None`` gives defaults."""
        if d is None:
            return cls()
        if isinstance(d, RobotParams):
            return d
        d = dict(d)
        preset = d.pop("preset", None)
        names = {f for f in cls.__dataclass_fields__}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"RobotParams: unknown keys {sorted(unknown)}; known: {sorted(names)}")
        for k in ("substeps", "delay_steps"):
            if k in d:
                d[k] = int(d[k])
                if d[k] < (1 if k == "substeps" else 0):
                    raise ValueError(f"RobotParams: {k} must be >= {1 if k == 'substeps' else 0}, got {d[k]}")
        if preset == "thesis":
            return cls.thesis(**d)
        if preset not in (None, "default"):
            raise ValueError(f"RobotParams: unknown preset {preset!r} (use 'thesis' or 'default')")
        return cls(**d)


@struct.dataclass
class RobotState:
    """Robot state.

    Attributes:
      pose: ``(3,)`` x, y (m), theta (rad, wrapped to [-pi, pi]) in the world frame.
      vel: ``(2,)`` actual linear (m/s) and angular (rad/s) velocity.
      cmd_queue: ``(max(delay_steps, 1), 2)`` commands waiting out the actuation
        delay, oldest first (unused when ``delay_steps == 0``).
    """

    pose: jax.Array
    vel: jax.Array
    cmd_queue: jax.Array


def robot_init(pose: jax.Array, params: RobotParams, vel: jax.Array | None = None) -> RobotState:
    """Robot at rest (or at ``vel`` ``(2,)``) at ``pose`` ``(3,)`` (x, y m; theta rad)."""
    pose = jnp.asarray(pose, jnp.float32)
    if pose.shape[-1:] != (3,):
        raise ValueError(f"robot_init: pose must have shape (3,), got {pose.shape}")
    v = jnp.zeros(pose.shape[:-1] + (2,), jnp.float32) if vel is None else jnp.asarray(vel, jnp.float32)
    q = jnp.zeros(pose.shape[:-1] + (max(int(params.delay_steps), 1), 2), jnp.float32)
    pose = pose.at[..., 2].set(wrap_angle(pose[..., 2]))
    return RobotState(pose=pose, vel=v, cmd_queue=q)


def clip_command(cmd: jax.Array, params: RobotParams) -> jax.Array:
    """Clip a desired command ``(..., 2)`` (v m/s, w rad/s) to the velocity limits."""
    v = jnp.clip(cmd[..., 0], params.min_v, params.max_v)
    w = jnp.clip(cmd[..., 1], -params.max_w, params.max_w)
    return jnp.stack([v, w], axis=-1)


def integrate_arc(pose: jax.Array, v: jax.Array, w: jax.Array, h: float) -> jax.Array:
    """Exact constant-(v, w) arc over ``h`` seconds from ``pose`` ``(3,)``.

    The chord of the arc has length ``v h sinc(w h / 2)`` and direction
    ``theta + w h / 2``, which is exact for any ``w`` (including 0, where it
    reduces to the straight-line update) and has no branch.
    """
    half = 0.5 * w * h
    chord = v * h * jnp.sinc(half / jnp.pi)  # jnp.sinc(x) = sin(pi x)/(pi x)
    mid = pose[2] + half
    return jnp.stack([pose[0] + chord * jnp.cos(mid), pose[1] + chord * jnp.sin(mid), wrap_angle(pose[2] + 2.0 * half)])


def _small_rot(x):
    """``(cos x, sin x, sinc-free sin(x)/x)`` by Taylor series for |x| <= 0.2 rad (error < 1e-8)."""
    x2 = x * x
    c = 1.0 - x2 * (0.5 - x2 * (1.0 / 24.0 - x2 / 720.0))
    sx = 1.0 - x2 * (1.0 / 6.0 - x2 * (1.0 / 120.0 - x2 / 5040.0))  # sin(x)/x
    return c, x * sx, sx


def robot_step(
    state: RobotState,
    cmd: jax.Array,
    dt: float,
    params: RobotParams,
    key: jax.Array | None = None,
) -> RobotState:
    """Advance the robot by one control step of ``dt`` seconds.

    Args:
      state: current :class:`RobotState` (single robot; vmap for batches).
      cmd: ``(2,)`` desired (v m/s, w rad/s); clipped to the limits.
      dt: control step, s.
      params: :class:`RobotParams`.
      key: PRNG key for the velocity noise; ignored (and may be ``None``)
        when ``params.vel_noise`` is the Python constant 0.

    Returns:
      The new state. Within each of ``params.substeps`` substeps of
      ``h = dt / substeps`` the actual velocity moves towards the (delayed)
      command by at most ``max_acc h`` / ``max_ang_acc h``, and the pose
      follows the exact arc of the mean velocity over the substep.
    """
    cmd = clip_command(jnp.asarray(cmd, jnp.float32), params)
    if params.delay_steps > 0:
        applied = state.cmd_queue[0]
        queue = jnp.concatenate([state.cmd_queue[1:], cmd[None]], axis=0)
    else:
        applied = cmd
        queue = state.cmd_queue
    n = int(params.substeps)
    h = dt / n
    dv = params.max_acc * h
    dw = params.max_ang_acc * h
    vel = state.vel
    noisy = not (isinstance(params.vel_noise, (int, float)) and params.vel_noise == 0.0)
    scale = None
    if noisy:
        if key is None:
            raise ValueError("robot_step: params.vel_noise > 0 needs a PRNG key")
        scale = 1.0 + params.vel_noise * jax.random.normal(key, (2,), jnp.float32)
    # Exact arcs per substep; the heading's cos/sin are propagated by rotations of
    # the small substep angles (Taylor series; |w h| <= max_w dt / substeps), so
    # one cos/sin pair per control step is all the trigonometry.
    x, y, th = state.pose[0], state.pose[1], state.pose[2]
    s, c = fastmath.sincos(th)
    big = float(params.max_w) * h > 0.4 if isinstance(params.max_w, (int, float)) else False
    for _ in range(n):
        new_v = vel[0] + jnp.clip(applied[0] - vel[0], -dv, dv)
        new_w = vel[1] + jnp.clip(applied[1] - vel[1], -dw, dw)
        mv, mw = 0.5 * (vel[0] + new_v), 0.5 * (vel[1] + new_w)
        if scale is not None:
            mv, mw = mv * scale[0], mw * scale[1]
        half = 0.5 * mw * h
        if big:  # large substep angles: plain trigonometry
            ch, sh, sinc = jnp.cos(half), jnp.sin(half), jnp.sinc(half / jnp.pi)
        else:
            ch, sh, sinc = _small_rot(half)
        chord = mv * h * sinc
        cm, sm = c * ch - s * sh, s * ch + c * sh  # direction theta + half
        x, y = x + chord * cm, y + chord * sm
        c, s = cm * ch - sm * sh, sm * ch + cm * sh  # theta + 2 half
        th = th + 2.0 * half
        vel = jnp.stack([new_v, new_w])
    pose = jnp.stack([x, y, wrap_angle(th)])
    if scale is not None:
        vel = vel * scale  # the measured (slipping) velocity
    return RobotState(pose=pose, vel=vel, cmd_queue=queue)
