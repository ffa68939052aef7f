"""Reward, termination and per-step metrics of the follow-ahead world (thesis §3.2.2.2).

Thesis reward (distance ``D`` in m, person-robot angle ``alpha`` in degrees)::

    R_d = -1                      D < 0.5 or D > 5
          -(1 - D)                0.5 <= D < 1
          0.5 (0.5 - |D - 1.5|)   1 <= D <= 2
          -0.25 (D - 1)           2 < D <= 5
    R_o = 0.5 (25 - |alpha|) / 25   |alpha| < 25
          -0.25 |alpha| / 180       |alpha| >= 25
    R   = clip(R_o + R_d, -1, 1)

and the episode terminates when ``D < 0.5`` or ``D > 5``.

The published code's variant (``variant="code"``, follow-notes.md) adds +0.25
when the robot is in the band (:func:`in_band`), adds -0.5 on a collision
(the footprints touch, ``D < collision_dist``), and terminates only when
lost (``D > 5``); ``D < 0.5`` is still penalised by ``R_d``.

:func:`in_band` is the one in-band rule (§3.2.2.2; follow-notes.md):
``|D - target_distance| < band_distance`` and ``|alpha| < band_angle_deg``,
read from an :class:`~jaxfollow.follow.world.EnvConfig` (1.5 m, 0.5 m, 25°
by default); the world's metrics, the code variant's bonus and the
evaluation's ``in_band`` all use it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

TARGET_DISTANCE = 1.5  # m
BAND_DISTANCE = 0.5    # m, |D - 1.5| < 0.5
BAND_ANGLE_DEG = 25.0  # deg
TOO_CLOSE = 0.5        # m
TOO_FAR = 5.0          # m


def distance_reward(d: jax.Array) -> jax.Array:
    """``R_d`` of §3.2.2.2 for distances ``d`` (m), any shape."""
    return jnp.where(
        (d < TOO_CLOSE) | (d > TOO_FAR),
        -1.0,
        jnp.where(d < 1.0, -(1.0 - d), jnp.where(d <= 2.0, 0.5 * (0.5 - jnp.abs(d - 1.5)), -0.25 * (d - 1.0))),
    )


def angle_reward(alpha_deg: jax.Array) -> jax.Array:
    """``R_o`` of §3.2.2.2 for person-robot angles in degrees, any shape."""
    a = jnp.abs(alpha_deg)
    return jnp.where(a < 25.0, 0.5 * (25.0 - a) / 25.0, -0.25 * a / 180.0)


def in_band(d, alpha_deg, config=None):
    """Boolean (shape of ``d``): ``|d - target_distance| < band_distance`` and ``|alpha| < band_angle_deg``.

    Args:
      d: distances, m (jax or numpy arrays).
      alpha_deg: person-robot angles, degrees, same shape.
      config: an :class:`~jaxfollow.follow.world.EnvConfig` (its
        ``target_distance``, ``band_distance``, ``band_angle_deg``); ``None``:
        1.5 m, 0.5 m, 25° (§3.2.2.2).
    """
    if config is None:
        target, width, angle = TARGET_DISTANCE, BAND_DISTANCE, BAND_ANGLE_DEG
    else:
        target, width, angle = config.target_distance, config.band_distance, config.band_angle_deg
    return (abs(d - target) < width) & (abs(alpha_deg) < angle)


def reward_and_done(
    d: jax.Array, alpha_deg: jax.Array, variant: str = "thesis", collision_dist: float = 0.45, config=None
) -> tuple[jax.Array, jax.Array]:
    """Reward and termination flag for distance ``d`` (m) and angle ``alpha_deg``.

    Args:
      variant: ``"thesis"`` (§3.2.2.2) or ``"code"`` (module docstring).
      collision_dist: footprint contact distance for the code variant, m.
      config: the band of the code variant's bonus (:func:`in_band`); ``None``: the defaults.

    Returns:
      ``(reward float32, done bool)`` with the shape of ``d``.
    """
    r = jnp.clip(angle_reward(alpha_deg) + distance_reward(d), -1.0, 1.0)
    if variant == "thesis":
        done = (d < TOO_CLOSE) | (d > TOO_FAR)
    elif variant == "code":
        r = r + 0.25 * in_band(d, alpha_deg, config) - 0.5 * (d < collision_dist)
        done = d > TOO_FAR
    else:
        raise ValueError(f"reward variant must be 'thesis' or 'code', got {variant!r}")
    return r.astype(jnp.float32), done
