"""Speed-and-separation safety filter on the optimiser's command (lanes)."""

from __future__ import annotations

import jax.numpy as jnp

from jaxfollow.follow.planner.band import _Ctx
from jaxfollow.follow.planner.params import PlannerParams


def _safety_filter(v, w, rx, ry, rth, v_now, c: _Ctx, params: PlannerParams):
    """Cap ``v`` so the closing speed to the person stays brakeable (lanes ``(N,)``).

    With ``d`` the distance to the person and ``u`` the unit vector to them,
    the robot's closing speed ``v (cos th, sin th) . u - person_vel . u`` must
    not exceed ``sqrt(2 max_acc (d - safety_dist - v_now cmd_dt))`` (zero
    inside the safety distance; one control period of reaction).  Only
    forward (towards the person) commands are capped; the cap may become a
    reverse command, clipped at ``min_v``.
    """
    relx, rely = c.px - rx, c.py - ry
    d = jnp.sqrt(relx**2 + rely**2 + 1e-9)
    ux, uy = relx / d, rely / d
    ch, sh = jnp.cos(rth), jnp.sin(rth)
    cosang = ch * ux + sh * uy  # heading . u
    gap = d - params.safety_dist - jnp.maximum(v_now, 0.0) * params.cmd_dt
    allowed = jnp.sqrt(2.0 * params.max_acc * jnp.maximum(gap, 0.0) + 1e-9)
    vmax_dir = (allowed + c.pvx * ux + c.pvy * uy) / jnp.maximum(cosang, 1e-3)
    capped = jnp.clip(jnp.minimum(v, vmax_dir), params.min_v, params.max_v)
    # only when, at the commanded velocity, the closest approach within the
    # horizon comes inside the safety distance
    vrx, vry = c.pvx - v * ch, c.pvy - v * sh
    t_cpa = jnp.clip(-(relx * vrx + rely * vry) / (vrx**2 + vry**2 + 1e-6), 0.0, params.safety_horizon)
    miss = jnp.sqrt((relx + vrx * t_cpa) ** 2 + (rely + vry * t_cpa) ** 2 + 1e-9)
    return jnp.where((cosang > 0.05) & (miss < params.safety_dist), capped, v)
