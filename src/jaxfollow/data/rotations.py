"""Rotation matrices about one coordinate axis (numpy), for the BVH kinematics and the procedural body."""

from __future__ import annotations

import numpy as np


def axis_rotation(axis: int, angle_rad: np.ndarray) -> np.ndarray:
    """Rotation matrices about x (0), y (1) or z (2), right-handed: ``(...,) -> (..., 3, 3)``, radians."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    o, z = np.ones_like(c), np.zeros_like(c)
    if axis == 0:
        rows = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == 1:
        rows = [[c, z, s], [z, o, z], [-s, z, c]]
    elif axis == 2:
        rows = [[c, -s, z], [s, c, z], [z, z, o]]
    else:
        raise ValueError(f"rotation axis must be 0 (x), 1 (y) or 2 (z), got {axis!r}")
    return np.stack([np.stack(r, -1) for r in rows], -2)
