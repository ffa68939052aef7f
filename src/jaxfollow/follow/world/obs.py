"""Relative coordinates and observations of the follow-ahead world (thesis §3.2.1, §3.2.2.1).

Relative coordinates (§3.2.1): a pose is expressed in the frame of the
person's *current* pose (origin at the person, x along the person's heading).
The thesis prints the rotation as ``R(+Phi_h)``; the transform into the
person's frame is ``R(-Phi_h) (p - p_h)`` (what its Figure 3.5 shows and what
makes ``alpha = atan2(y_r, x_r)`` the person-robot angle), which is what
:func:`relative_pose` computes (defined in :mod:`jaxfollow.follow.geometry`
with :func:`from_relative` and :func:`person_robot_angle`; importable from here).

The network observation (§3.2.2.1) stacks the last 10 relative robot and
person states at 5 Hz, newest first.  Each frame holds ``F = 10`` numbers
``[x_r, y_r, phi_r, v_r, w_r, x_h, y_h, phi_h, v_h, w_h]`` (robot, then person,
both relative to the current measured person pose; ``x_h, y_h, phi_h`` of the
current frame are 0 by construction), scaled as the published code does
(positions / 6 m, velocities / 1.8, angles / pi, follow-notes.md) and clipped
to [-1, 1]: ``vector`` has shape ``(100,)``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxfollow.follow.fastmath import sincos
from jaxfollow.follow.geometry import from_relative, person_robot_angle, relative_pose, to_frame, wrap_angle  # noqa: F401

HISTORY = 10          # frames in the observation (§3.2.2.1)
FRAME_FEATURES = 10   # numbers per frame (see module docstring)
POS_SCALE = 6.0       # m
VEL_SCALE = 1.8       # m/s and rad/s
ANGLE_SCALE = jnp.pi  # rad


@struct.dataclass
class Observation:
    """What a policy sees at one control step (single episode; batch dims lead when batched).

    Attributes:
      vector: ``(HISTORY * FRAME_FEATURES,)`` = ``(100,)`` scaled relative history in [-1, 1].
      robot_pose: ``(3,)`` robot odometry pose, world (x, y m; theta rad).
      robot_vel: ``(2,)`` robot (v m/s, w rad/s).
      person_xy: ``(2,)`` measured (noisy) person position, world, m.
      person_heading: ``()`` measured (noisy) person heading, world, rad.
      person_joints: ``(17, 3)`` person's current body joints, world frame (zeros without a body).
      t: ``()`` seconds since reset.
      person_age: ``()`` seconds since the moment the person's entries show was detected: the
        tracker's latency, plus the time since its last fresh detection while it has lost the
        person (:mod:`jaxfollow.follow.world.faults`; 0 with a perfect tracker).
      person_lost: ``()`` 1.0 when this step brought no fresh detection (the person's entries
        repeat the last one), else 0.0.
    """

    vector: jax.Array
    robot_pose: jax.Array
    robot_vel: jax.Array
    person_xy: jax.Array
    person_heading: jax.Array
    person_joints: jax.Array
    t: jax.Array
    person_age: jax.Array = 0.0
    person_lost: jax.Array = 0.0

    @property
    def person_vel(self) -> jax.Array:
        """``(2,)`` measured person (v, w), read back from the newest frame of ``vector``."""
        return self.vector[8:10] * VEL_SCALE


def history_vector(hist: jax.Array) -> jax.Array:
    """Scaled relative observation vector from a world-frame history.

    Args:
      hist: ``(HISTORY, 10)`` measured world states, newest first; each row is
        ``[rx, ry, rtheta, rv, rw, px, py, ptheta, pv, pw]``.

    Returns:
      ``(HISTORY * 10,)`` float32 in [-1, 1] (module docstring for the layout).
    """
    ref = hist[0, 5:8]
    s, c = sincos(ref[2])
    two_pi = 2.0 * jnp.pi

    def rel(col):  # static column slices, no gathers
        x, y = to_frame(hist[:, col], hist[:, col + 1], ref[0], ref[1], s, c)
        d = hist[:, col + 2] - ref[2]  # both wrapped, so d is in (-2 pi, 2 pi): one conditional turn wraps it
        d = d - two_pi * (d > jnp.pi) + two_pi * (d < -jnp.pi)
        return x / POS_SCALE, y / POS_SCALE, d / ANGLE_SCALE

    rx, ry, rth = rel(0)
    px, py, pth = rel(5)
    inv_v = 1.0 / VEL_SCALE
    out = jnp.stack(
        [rx, ry, rth, hist[:, 3] * inv_v, hist[:, 4] * inv_v, px, py, pth, hist[:, 8] * inv_v, hist[:, 9] * inv_v],
        axis=-1,
    )
    return jnp.clip(out, -1.0, 1.0).reshape(-1)


def push_history(hist: jax.Array, row: jax.Array) -> jax.Array:
    """``(HISTORY, F)`` history with ``row`` ``(F,)`` as the newest frame (the oldest dropped)."""
    return jnp.concatenate([row[None], hist[:-1]], axis=0)


# ----------------------------------------------------------------------------- noise draws
#
# jax.random's threefry on CPU is lowered as a rolled 5-iteration loop, which
# XLA cannot fuse with anything around it.  The helpers below compute the
# *same* numbers as ``jax.random.split`` / ``jax.random.normal`` (threefry-2x32,
# the partitionable counter layout that jax uses by default) as plain unrolled
# uint32 arithmetic, and only for the entries that are needed; with any other
# key type or PRNG setting they fall back to ``jax.random``.  Each entry is
# drawn on per-episode scalars: under vmap every operation then runs along the
# batch, where a small trailing axis of entries vectorises badly (the world's
# noisy step 1.21x the noiseless one against 2.13x; docs/experiments.md).

_THREEFRY_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))


def _threefry2x32(k1, k2, x1, x2):
    """Threefry-2x32 (20 rounds) of counters ``(x1, x2)`` under key ``(k1, k2)``; uint32, broadcasting."""
    ks = (k1, k2, k1 ^ k2 ^ np.uint32(0x1BD11BDA))
    x1, x2 = x1 + ks[0], x2 + ks[1]
    for i in range(5):
        for r in _THREEFRY_ROTATIONS[i % 2]:
            x1 = x1 + x2
            x2 = (x2 << np.uint32(r)) | (x2 >> np.uint32(32 - r))
            x2 = x1 ^ x2
        x1 = x1 + ks[(i + 1) % 3]
        x2 = x2 + ks[(i + 2) % 3] + np.uint32(i + 1)
    return x1, x2


def _uniform01(bits):
    """Uniform float32 in [0, 1) from the top 23 of 32 random bits."""
    one = np.array(1.0, np.float32)
    return jax.lax.bitcast_convert_type((bits >> np.uint32(9)) | one.view(np.uint32), jnp.float32) - one


def _fast_threefry(key) -> bool:
    """Whether ``key`` (one key) can take the unrolled path with jax.random's exact stream."""
    if not (jax.config.jax_threefry_partitionable and jax.config.jax_default_prng_impl == "threefry2x32"):
        return False
    if jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key):
        return key.shape == () and "threefry2x32" in str(jax.random.key_impl(key))
    return key.dtype == jnp.uint32 and key.shape == (2,)


def _words(key):
    typed = jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key)
    data = jax.random.key_data(key) if typed else key
    return data[0], data[1], typed


def split_key(key: jax.Array, num: int, which=None) -> list:
    """``[jax.random.split(key, num)[i] for i in which]`` (all ``num`` by default), one key.

    Same values as ``jax.random.split``; the unused keys are not computed.
    """
    which = range(num) if which is None else which
    if not _fast_threefry(key):
        ks = jax.random.split(key, num)
        return [ks[i] for i in which]
    k1, k2, typed = _words(key)
    out = []
    for i in which:
        if not 0 <= i < num:
            raise ValueError(f"split_key: index {i} outside 0..{num - 1}")
        b1, b2 = _threefry2x32(k1, k2, np.uint32(0), np.uint32(i))
        k = jnp.stack([b1, b2])
        out.append(jax.random.wrap_key_data(k, impl=jax.random.key_impl(key)) if typed else k)
    return out


def normal_entries(key: jax.Array, num: int, which) -> jax.Array:
    """``jax.random.normal(key, (num,), float32)[which]`` ``(len(which),)``, one key.

    Same values as ``jax.random.normal``; only the entries in ``which`` (static) are drawn.
    """
    which = list(which)
    if not _fast_threefry(key):
        return jax.random.normal(key, (num,), jnp.float32)[np.asarray(which, int)]
    if any(not 0 <= i < num for i in which):
        raise ValueError(f"normal_entries: indices {which} outside 0..{num - 1}")
    k1, k2, _ = _words(key)
    # jax.random.uniform on [nextafter(-1, 0), 1), then sqrt(2) erfinv (jax.random.normal),
    # one entry at a time (module comment)
    lo = np.nextafter(np.float32(-1.0), np.float32(0.0), dtype=np.float32)
    one = np.array(1.0, np.float32)
    out = []
    for i in which:
        b1, b2 = _threefry2x32(k1, k2, np.uint32(0), np.uint32(i))
        u = jnp.maximum(lo, _uniform01(b1 ^ b2) * (one - lo) + lo)
        out.append(np.float32(np.sqrt(2)) * jax.lax.erf_inv(u))
    return jnp.stack(out)


def measure(
    key: jax.Array | None,
    robot: jax.Array,
    person: jax.Array,
    noise_pos: float,
    noise_heading: float,
    noise_vel: float,
    noise_on_robot: bool,
) -> jax.Array:
    """One measured history row ``(10,)`` from true robot and person states ``(5,)`` each.

    Gaussian noise (std ``noise_pos`` m on x, y; ``noise_heading`` rad on
    headings; ``noise_vel`` on v, w; §3.2.2.1) is added to the person, and to
    the robot too when ``noise_on_robot``.  With all noise levels the Python
    constant 0 no random numbers are drawn and ``key`` may be ``None``.
    The draws are ``jax.random.normal(key, (10,))`` (:func:`normal_entries`;
    the robot's five are skipped when they are not used).
    """
    row = jnp.concatenate([robot, person]).astype(jnp.float32)
    if noise_pos == 0.0 and noise_heading == 0.0 and noise_vel == 0.0:
        return row
    if key is None:
        raise ValueError("measure: observation noise > 0 needs a PRNG key")
    std = jnp.array([noise_pos, noise_pos, noise_heading, noise_vel, noise_vel], jnp.float32)
    if noise_on_robot:
        row = row + jnp.concatenate([std, std]) * normal_entries(key, 10, range(10))
    else:  # the robot's entries of the draw have std 0: not drawn (the person's are the same numbers)
        row = jnp.concatenate([row[:5], row[5:] + std * normal_entries(key, 10, range(5, 10))])
    return jnp.concatenate([row[:2], wrap_angle(row[2:3]), row[3:7], wrap_angle(row[7:8]), row[8:]])
