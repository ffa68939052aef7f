"""The 17-joint Human3.6M skeleton: the one place that knows joint indices.

Conventions (``DESIGN.md``): metres, z-up world frame, joints in the order of
the common Human3.6M positions files (thesis §2.1.5.1, §2.3.2.1)::

    0 hip (root)   1 right hip   2 right knee   3 right foot
    4 left hip     5 left knee   6 left foot    7 spine
    8 thorax       9 neck/nose  10 head        11 left shoulder
   12 left elbow  13 left wrist 14 right shoulder 15 right elbow 16 right wrist

Motion arrays are ``(..., T, 17, 3)``.  The *trajectory* is joint 0 over time
``(..., T, 3)``; the *pose* is joints 1..16 minus joint 0, ``(..., T, 16, 3)``
(thesis §2.3.1: "the 3D position of all other joints ... with respect to a
fixed hip joint").

All functions here are pure and work on numpy or jax arrays alike (they use
only indexing and arithmetic of the array's own namespace).
"""

from __future__ import annotations

from typing import Any

import numpy as np

NUM_JOINTS: int = 17
ROOT: int = 0

JOINT_NAMES: tuple[str, ...] = (
    "hip",
    "right_hip",
    "right_knee",
    "right_foot",
    "left_hip",
    "left_knee",
    "left_foot",
    "spine",
    "thorax",
    "neck",
    "head",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
)

PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 9, 8, 11, 12, 8, 14, 15)

#: (child, parent) pairs, one per bone, 16 bones.
BONES: tuple[tuple[int, int], ...] = tuple((j, p) for j, p in enumerate(PARENTS) if p >= 0)

#: Left/right joint pairs (left index, right index).
LEFT_RIGHT_PAIRS: tuple[tuple[int, int], ...] = ((4, 1), (5, 2), (6, 3), (11, 14), (12, 15), (13, 16))

#: Permutation that swaps every left joint with its right twin.
MIRROR_PERMUTATION: tuple[int, ...] = tuple(
    {**{l: r for l, r in LEFT_RIGHT_PAIRS}, **{r: l for l, r in LEFT_RIGHT_PAIRS}}.get(j, j)
    for j in range(NUM_JOINTS)
)

LEFT_JOINTS: tuple[int, ...] = tuple(l for l, _ in LEFT_RIGHT_PAIRS)
RIGHT_JOINTS: tuple[int, ...] = tuple(r for _, r in LEFT_RIGHT_PAIRS)

# Named indices other modules need (feet for ground contact, head for height,
# shoulders/hips for the facing direction).  Use these instead of literals.
HIP = ROOT
RIGHT_HIP, RIGHT_KNEE, RIGHT_FOOT = 1, 2, 3
LEFT_HIP, LEFT_KNEE, LEFT_FOOT = 4, 5, 6
SPINE, THORAX, NECK, HEAD = 7, 8, 9, 10
LEFT_SHOULDER, LEFT_ELBOW, LEFT_WRIST = 11, 12, 13
RIGHT_SHOULDER, RIGHT_ELBOW, RIGHT_WRIST = 14, 15, 16

POSE_JOINTS: int = NUM_JOINTS - 1  # 16 hip-relative joints
POSE_DIM: int = POSE_JOINTS * 3  # 48


def joint_index(name: str) -> int:
    """Index of a joint by its name in :data:`JOINT_NAMES`."""
    try:
        return JOINT_NAMES.index(name)
    except ValueError:
        raise ValueError(f"unknown joint {name!r}; known joints: {', '.join(JOINT_NAMES)}") from None


def split_hip(joints: Any) -> tuple[Any, Any]:
    """World joints -> (trajectory, pose).

    Args:
      joints: ``(..., 17, 3)`` world positions, metres.
    Returns:
      trajectory ``(..., 3)`` (the hip), pose ``(..., 16, 3)`` (joints 1..16
      minus the hip).
    """
    if joints.shape[-2:] != (NUM_JOINTS, 3):
        raise ValueError(f"expected (..., {NUM_JOINTS}, 3) joints, got shape {tuple(joints.shape)}")
    traj = joints[..., ROOT, :]
    pose = joints[..., 1:, :] - traj[..., None, :]
    return traj, pose


def merge_hip(trajectory: Any, pose: Any) -> Any:
    """(trajectory ``(..., 3)``, pose ``(..., 16, 3)``) -> world joints ``(..., 17, 3)``."""
    if pose.shape[-2:] != (POSE_JOINTS, 3) or trajectory.shape[-1] != 3:
        raise ValueError(
            f"expected trajectory (..., 3) and pose (..., {POSE_JOINTS}, 3), "
            f"got {tuple(trajectory.shape)} and {tuple(pose.shape)}"
        )
    xp = _namespace(pose)
    hip = trajectory[..., None, :]
    return xp.concatenate([hip, pose + hip], axis=-2)


def bone_lengths(joints: Any) -> Any:
    """Length of each of the 16 bones, ``(..., 17, 3) -> (..., 16)`` metres."""
    xp = _namespace(joints)
    child = np.array([c for c, _ in BONES])
    parent = np.array([p for _, p in BONES])
    return xp.linalg.norm(joints[..., child, :] - joints[..., parent, :], axis=-1)


def mirror(joints: Any, axis: int = 1) -> Any:
    """Reflect through the plane ``axis = 0`` and swap left and right joints.

    Mirroring the y coordinate (``axis=1``) of a person walking along +x turns
    a left turn into a right one; the left/right swap keeps the skeleton
    anatomically valid (the published STPOTR augmentation, prediction notes).

    Args:
      joints: ``(..., 17, 3)``.
      axis: coordinate to negate (0 = x, 1 = y; never z, which is up).
    """
    if axis not in (0, 1):
        raise ValueError(f"mirror axis must be 0 (x) or 1 (y), got {axis}")
    sign = np.ones(3, dtype=np.float32)
    sign[axis] = -1.0
    return joints[..., list(MIRROR_PERMUTATION), :] * sign


def yaw_matrix(angle: Any) -> Any:
    """Rotation matrices about z, ``(...,) -> (..., 3, 3)``, radians."""
    xp = _namespace(angle)
    angle = xp.asarray(angle)
    c, s = xp.cos(angle), xp.sin(angle)
    z, o = xp.zeros_like(c), xp.ones_like(c)
    return xp.stack(
        [xp.stack([c, -s, z], -1), xp.stack([s, c, z], -1), xp.stack([z, z, o], -1)], -2
    )


def rotate_yaw(points: Any, angle: Any, center: Any | None = None) -> Any:
    """Rotate points ``(..., 3)`` about the vertical axis by ``angle`` radians.

    ``angle`` broadcasts against the leading dimensions of ``points`` *before*
    the last two axes are reached, e.g. points ``(B, T, 17, 3)`` with angle
    ``(B, 1, 1)``.  ``center`` (``(..., 3)``, default origin) is the pivot.
    """
    xp = _namespace(points)
    rot = yaw_matrix(angle)
    if center is not None:
        points = points - center
    out = xp.einsum("...ij,...j->...i", rot, points)
    if center is not None:
        out = out + center
    return out


def facing_yaw(joints: Any, shoulders: bool = True) -> Any:
    """Heading of the body (radians, about z) from the hip and shoulder lines.

    The body faces the horizontal direction perpendicular to the left->right
    line of hips and shoulders (hips only with ``shoulders=False``, thesis
    §3.3.1), rotated so that a person whose right side is at -y faces +x.
    ``(..., 17, 3) -> (...)``.
    """
    xp = _namespace(joints)
    across = joints[..., LEFT_HIP, :] - joints[..., RIGHT_HIP, :]
    if shoulders:
        across = across + (joints[..., LEFT_SHOULDER, :] - joints[..., RIGHT_SHOULDER, :])
    # forward = across rotated by -90 degrees about z: (x, y) -> (y, -x)
    return xp.arctan2(-across[..., 0], across[..., 1])


def _namespace(x: Any):
    """numpy or jax.numpy, whichever the array belongs to."""
    mod = type(x).__module__
    if mod.startswith("jax") or "jaxlib" in mod:
        import jax.numpy as jnp

        return jnp
    return np
