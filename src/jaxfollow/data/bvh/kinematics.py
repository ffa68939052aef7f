"""Forward kinematics of a parsed BVH file over all frames at once (numpy).

Conventions (those of the BVH format as written by MotionBuilder, the CMU
conversions and Blender's importer):

* Rotation channels are Euler angles in degrees.  A joint whose channels are
  ``Zrotation Xrotation Yrotation`` has the local rotation
  ``R = Rz(z) @ Rx(x) @ Ry(y)`` (channel order, left to right), and a child's
  position is ``p_child = p_joint + R_global_joint @ offset_child``.
* Position channels *replace* the matching component of the joint's
  ``OFFSET`` (the root's position channels are absolute positions).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from jaxfollow.data.bvh.parse import POS_AXES, ROT_AXES, BvhSkeleton
from jaxfollow.data.rotations import axis_rotation


def forward_kinematics(bvh: BvhSkeleton, joints: Sequence[int] | None = None) -> np.ndarray:
    """Global joint positions of every frame, ``(F, J, 3)`` in file units and axes.

    ``p_j = p_parent + R_parent @ t_j`` and ``R_j = R_parent @ R_local_j`` with
    ``R_local_j`` the product of the joint's rotation channels in channel order
    and ``t_j`` its offset (position channels replacing components).

    Args:
      bvh: parsed file.
      joints: indices whose positions are needed (default all); only they and
        their ancestors are computed, the rest are left NaN.
    """
    return fk_with_rotations(bvh, joints)[0]


def fk_with_rotations(bvh: BvhSkeleton, joints: Sequence[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Positions ``(F, J, 3)`` and global rotations ``(F, J, 3, 3)`` (see :func:`forward_kinematics`)."""
    n_j, n_f = len(bvh.names), bvh.num_frames
    needed = np.zeros(n_j, dtype=bool)
    for j in range(n_j) if joints is None else joints:
        while j >= 0 and not needed[j]:
            needed[j] = True
            j = bvh.parents[j]
    pos = np.full((n_f, n_j, 3), np.nan)
    rot = np.full((n_f, n_j, 3, 3), np.nan)
    for j in range(n_j):
        if not needed[j]:
            continue
        trans = np.broadcast_to(bvh.offsets[j], (n_f, 3)).copy()
        local = np.broadcast_to(np.eye(3), (n_f, 3, 3))
        for k, ch in enumerate(bvh.channels[j]):
            col = bvh.motion[:, bvh.channel_start[j] + k]
            if ch in POS_AXES:
                trans[:, POS_AXES[ch]] = col
            else:
                local = local @ axis_rotation(ROT_AXES[ch], np.deg2rad(col))
        p = bvh.parents[j]
        if p < 0:
            pos[:, j] = trans
            rot[:, j] = local
        else:
            pos[:, j] = pos[:, p] + np.einsum("fij,fj->fi", rot[:, p], trans)
            rot[:, j] = rot[:, p] @ local
    return pos, rot

