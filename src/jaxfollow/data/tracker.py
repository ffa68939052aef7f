"""Body-tracker faults: missing joints filled by one rule, and the tracker's joint jitter for training.

Depth-camera body trackers drop joints and jitter the others by a few
centimetres.  :func:`fill_missing` is the one rule that completes a history
with missing joints, used by :func:`jaxfollow.predict` (``valid=``) and by the
training augmentation :func:`tracker_faults` (``train.augment.missing``), so
training sees what inference sees.  The rule, per window of ``P`` frames:

1. **hip** (joint 0) missing at frame ``t``: the mean of the left and right hip
   joints of frame ``t`` when both are valid there; else the hip of the nearest
   frame where it is valid or was so rebuilt (copied as it is).
2. **any other joint** missing at frame ``t`` but valid in some frame: from the
   nearest frame ``s`` where it is valid, moved with the hip — its offset from
   the hip of frame ``s`` kept, added to the hip of frame ``t``.
3. **a joint missing in every frame**: :data:`STANDING_OFFSETS` (a standing
   body facing +x), turned about z to the body's facing at frame ``t``, added to
   the hip of frame ``t``.  The facing is that of
   :func:`jaxfollow.skeleton.facing_yaw` from the hip and shoulder pairs (after
   rules 1-2), using only the pairs whose two joints are valid in some frame;
   with neither pair, +x.

"Nearest" is in frames; a tie goes to the later frame (closer to the
present).  Valid joints are returned exactly as given.  A window whose hip
can be rebuilt in no frame (the hip, and one of the two hip joints, missing
in every frame) keeps the hip as given (:func:`jaxfollow.predict` rejects such
a history).  All functions are pure and work on numpy or jax arrays alike
(jit-able with jax).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxfollow import skeleton as sk


def standing_offsets(stature: float = 1.73) -> np.ndarray:
    """Hip-relative joints ``(17, 3)`` (metres) of a person of ``stature`` metres standing upright, facing +x.

    Legs straight, arms hanging; the segment lengths are the anthropometric
    fractions of stature of the procedural body
    (:func:`jaxfollow.data.procedural.body.draw_body`, at its mean proportions):
    hip joints 0.058 H to the side and 0.020 H below the root, thigh 0.245 H,
    shank 0.246 H, spine 0.130 H, chest 0.160 H, neck 0.030 H forward and
    0.075 H up, head top 0.088 H above the neck and 0.030 H back, shoulders
    0.095 H to the side and 0.020 H below the thorax, upper arm 0.170 H,
    forearm 0.145 H.  Joint 0 is at the origin.
    """
    h = float(stature)
    p = np.zeros((sk.NUM_JOINTS, 3), np.float64)
    hip_w, hip_d, thigh, shank = 0.058 * h, 0.020 * h, 0.245 * h, 0.246 * h
    thorax_z = (0.130 + 0.160) * h
    sho_w, sho_z = 0.095 * h, thorax_z - 0.020 * h
    upper, fore = 0.170 * h, 0.145 * h
    for side, (hj, kn, ft) in ((-1.0, (sk.RIGHT_HIP, sk.RIGHT_KNEE, sk.RIGHT_FOOT)),
                               (1.0, (sk.LEFT_HIP, sk.LEFT_KNEE, sk.LEFT_FOOT))):
        p[hj] = (0.0, side * hip_w, -hip_d)
        p[kn] = (0.0, side * hip_w, -hip_d - thigh)
        p[ft] = (0.0, side * hip_w, -hip_d - thigh - shank)
    p[sk.SPINE] = (0.0, 0.0, 0.130 * h)
    p[sk.THORAX] = (0.0, 0.0, thorax_z)
    p[sk.NECK] = (0.030 * h, 0.0, thorax_z + 0.075 * h)
    p[sk.HEAD] = (0.0, 0.0, thorax_z + 0.075 * h + 0.088 * h)
    for side, (sh, el, wr) in ((1.0, (sk.LEFT_SHOULDER, sk.LEFT_ELBOW, sk.LEFT_WRIST)),
                               (-1.0, (sk.RIGHT_SHOULDER, sk.RIGHT_ELBOW, sk.RIGHT_WRIST))):
        p[sh] = (0.0, side * sho_w, sho_z)
        p[el] = (0.0, side * sho_w, sho_z - upper)
        p[wr] = (0.0, side * sho_w, sho_z - upper - fore)
    return p.astype(np.float32)


#: The fixed standing pose of rule 3: hip-relative joints ``(17, 3)``, metres, facing +x, 1.73 m tall.
STANDING_OFFSETS: np.ndarray = standing_offsets()


def _nearest(values: Any, ok: Any, xp) -> tuple[Any, Any]:
    """Per frame ``t`` and slot ``k``: ``values`` at the nearest frame ``s`` with ``ok[s, k]`` (ties: later ``s``).

    ``values (..., P, K, C)``, ``ok (..., P, K)`` bool -> (``(..., P, K, C)``, ``any (..., K)``); where
    ``ok`` holds in no frame the value returned is that of frame 0 (meaningless: test ``any``).
    """
    p = values.shape[-3]
    t = np.arange(p)
    cost = 2 * np.abs(t[:, None] - t[None, :]) - (t[None, :] > t[:, None])  # (P_t, P_s), ties -> later
    big = 4 * p + 4
    c = cost[:, :, None] + xp.where(ok[..., None, :, :], 0, big)  # (..., P_t, P_s, K)
    idx = xp.argmin(c, axis=-2)  # (..., P_t, K)
    return xp.take_along_axis(values, idx[..., None], axis=-3), ok.any(axis=-2)


def fill_missing(joints: Any, valid: Any) -> Any:
    """Complete joints where ``valid`` is ``False`` by the rule of this module (its docstring).

    Args:
      joints: ``(..., P, 17, 3)`` world joints, metres; values at missing
        joints are ignored (NaN allowed there).
      valid: ``(..., P, 17)`` booleans, ``False`` where a joint is missing.
    Returns:
      ``(..., P, 17, 3)`` joints of the same array kind (numpy in, numpy out;
      jax in, jax out), valid joints exactly as given.
    """
    xp = sk._namespace(joints)
    valid = xp.asarray(valid).astype(bool)
    if joints.shape[-2:] != (sk.NUM_JOINTS, 3) or valid.shape != joints.shape[:-1]:
        raise ValueError(f"fill_missing: joints (..., P, {sk.NUM_JOINTS}, 3) and valid of their shape less the "
                         f"last axis, got {tuple(joints.shape)} and {tuple(valid.shape)}")
    x = xp.where(valid[..., None], joints, xp.zeros((), joints.dtype))  # NaN-free
    # rule 1: the hip
    pair = valid[..., sk.LEFT_HIP] & valid[..., sk.RIGHT_HIP]  # (..., P)
    mid = 0.5 * (x[..., sk.LEFT_HIP, :] + x[..., sk.RIGHT_HIP, :])
    root_ok = valid[..., sk.ROOT]
    hip = xp.where(root_ok[..., None], x[..., sk.ROOT, :], mid)  # (..., P, 3): right where root_ok | pair
    hip_ok = root_ok | pair
    near, anywhere = _nearest(hip[..., None, :], hip_ok[..., None], xp)
    hip = xp.where(hip_ok[..., None], hip, near[..., 0, :])
    hip = xp.where(anywhere[..., None, :], hip, joints[..., sk.ROOT, :])  # no hip anywhere: as given
    # rule 2: the other joints from their nearest valid frame, moved with the hip
    off = x - hip[..., None, :]
    near, seen = _nearest(off, valid, xp)  # seen (..., 17)
    off = xp.where(valid[..., None], off, near)
    # rule 3: joints never seen, the standing pose turned to the facing
    across = xp.zeros(off.shape[:-2] + (3,), off.dtype)
    for left, right in ((sk.LEFT_HIP, sk.RIGHT_HIP), (sk.LEFT_SHOULDER, sk.RIGHT_SHOULDER)):
        both = (seen[..., left] & seen[..., right])[..., None, None]  # (..., 1, 1)
        across = across + xp.where(both, off[..., left, :] - off[..., right, :], 0)
    yaw = xp.arctan2(-across[..., 0], across[..., 1])  # (..., P); no pair: arctan2(0, 0) = 0, +x
    c, s = xp.cos(yaw)[..., None], xp.sin(yaw)[..., None]
    st = xp.asarray(STANDING_OFFSETS)
    stand = xp.stack([c * st[:, 0] - s * st[:, 1], s * st[:, 0] + c * st[:, 1],
                      xp.broadcast_to(st[:, 2], c.shape[:-1] + st[:, 2].shape)], axis=-1).astype(off.dtype)
    off = xp.where(seen[..., None, :, None], off, stand)
    out = hip[..., None, :] + off
    out = xp.concatenate([hip[..., None, :], out[..., 1:, :]], axis=-2)
    return xp.where(valid[..., None], joints, out)


def tracker_faults(past: Any, key: jax.Array, jitter_m: float = 0.0, missing: float = 0.0) -> tuple[jax.Array, jax.Array]:
    """Training augmentation of observed joints: tracker jitter, then missing joints filled by :func:`fill_missing`.

    Args:
      past: ``(B, P, 17, 3)`` observed world joints, metres.
      key: PRNG key.
      jitter_m: std (metres) of Gaussian noise added to every joint of every frame (0: none).
      missing: probability that a joint of a frame is missing (independent per
        joint and frame); those joints are then filled from the jittered others,
        as :func:`jaxfollow.predict` fills a tracker's missing joints.
    Returns:
      (past ``(B, P, 17, 3)``, valid ``(B, P, 17)`` bool); with both 0 the input
      itself (as a jax array) and an all-true mask.
    Raises:
      ValueError: a negative ``jitter_m``, or ``missing`` outside [0, 1).
    """
    jitter_m, missing = float(jitter_m), float(missing)
    if jitter_m < 0:
        raise ValueError(f"jitter_m must be >= 0 metres, got {jitter_m}")
    if not 0.0 <= missing < 1.0:
        raise ValueError(f"missing must be a probability in [0, 1), got {missing}")
    past = jnp.asarray(past)
    k_jit, k_miss = jax.random.split(key)
    if jitter_m > 0:
        past = past + jitter_m * jax.random.normal(k_jit, past.shape, past.dtype)
    valid = jnp.ones(past.shape[:-1], bool)
    if missing > 0:
        valid = ~jax.random.bernoulli(k_miss, missing, past.shape[:-1])
        past = fill_missing(past, valid)
    return past, valid


__all__ = ["STANDING_OFFSETS", "standing_offsets", "fill_missing", "tracker_faults"]
