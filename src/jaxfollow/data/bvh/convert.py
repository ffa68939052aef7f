"""Parsed BVH -> 17 joints in metres, z-up (axes and units given or detected, floor, T-pose), and -> a 10 Hz clip.

Joints come out in metres, z-up, right-handed (a proper rotation of the file's
axes, so left stays left): float64 at the file's frame rate from
:func:`convert_bvh`, a float32 clip resampled to 10 Hz from :func:`bvh_to_clip`.  A leading calibration T-pose (and its blend
into the motion), which many CMU conversions start with, is detected by pose
and dropped (:func:`~jaxfollow.data.clip.leading_tpose_frames`;
``drop_tpose=False`` keeps it).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from jaxfollow import skeleton
from jaxfollow.data.bvh.parse import BvhSkeleton
from jaxfollow.data.bvh.rig import map_joints, map_positions, rig_name
from jaxfollow.data.clip import TARGET_FPS, MotionClip, leading_tpose_frames, resample

#: Metres per file unit.  ``inch_cmu``: the CMU ASF length unit (1/0.45 inch,
#: 0.0254 / 0.45 m), used by the cgspeed BVH conversion.
UNIT_SCALES: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch_cmu": 0.0254 / 0.45}

#: Proper rotations taking a file's up axis to +z (right-handedness kept):
#: y-up (x, y, z) -> (x, -z, y); z-up unchanged; the others likewise.
_TO_Z_UP: dict[str, np.ndarray] = {
    "z": np.eye(3),
    "-z": np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]),
    "y": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
    "-y": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
    "x": np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]]),
    "-x": np.array([[0.0, -1, 0], [0, 0, 1], [-1, 0, 0]]),
}

#: Height of the ankle joint over the floor when the foot is flat (the CMU
#: clips whose floor is at 0 have their lowest ankle at 0.08-0.10 m).
ANKLE_HEIGHT_M: float = 0.08

_TYPICAL_HEIGHT_M = 1.5  # head joint over ankle of an adult, for unit detection


def detect_up_axis(joints: np.ndarray) -> str:
    """``"y"``, ``"z"``, ``"-y"``, ... : the file axis along which head is above feet.

    ``joints``: ``(F, 17, 3)`` mapped positions in file axes.
    """
    feet = 0.5 * (joints[:, skeleton.LEFT_FOOT] + joints[:, skeleton.RIGHT_FOOT])
    v = np.median(joints[:, skeleton.HEAD] - feet, axis=0)
    axis = int(np.argmax(np.abs(v)))
    return ("" if v[axis] > 0 else "-") + "xyz"[axis]


def body_height(joints_z_up: np.ndarray) -> float:
    """Median over frames of head z minus the lower foot z, ``(F, 17, 3) -> float``."""
    feet = np.minimum(joints_z_up[:, skeleton.LEFT_FOOT, 2], joints_z_up[:, skeleton.RIGHT_FOOT, 2])
    return float(np.median(joints_z_up[:, skeleton.HEAD, 2] - feet))


def _ground(joints: np.ndarray, ground: bool | str) -> np.ndarray:
    """Shift z of metre-scale z-up joints ``(F, 17, 3)`` per the ``ground`` rule of :func:`load_bvh`."""
    if ground not in (True, False, "auto"):
        raise ValueError(f"ground must be True, False or 'auto', got {ground!r}")
    lowest = float(np.min(joints[:, [skeleton.LEFT_FOOT, skeleton.RIGHT_FOOT], 2]))
    if ground is True or (ground == "auto" and not 0.0 <= lowest <= 0.25):
        joints = joints.copy()
        joints[..., 2] -= lowest - ANKLE_HEIGHT_M
    return joints


def detect_units(height_in_units: float) -> str:
    """Name in :data:`UNIT_SCALES` whose scale brings a body of this height
    (head over feet, file units) nearest a 1.5 m adult, on a log scale.

    Raises ``ValueError`` when even the best candidate gives a body outside
    0.8-2.6 m (pass ``units=``).
    """
    if not height_in_units > 0:
        raise ValueError(f"cannot detect units: body height {height_in_units} <= 0 (is the rig upside down?)")
    best = min(UNIT_SCALES, key=lambda u: abs(np.log(height_in_units * UNIT_SCALES[u] / _TYPICAL_HEIGHT_M)))
    metres = height_in_units * UNIT_SCALES[best]
    if not 0.8 <= metres <= 2.6:
        raise ValueError(
            f"cannot detect units: body is {height_in_units:.3g} file units tall, which is "
            f"{metres:.2f} m at the closest unit {best!r}; pass units= (one of "
            f"{sorted(UNIT_SCALES)} or metres per unit)"
        )
    return best


def convert_bvh(
    bvh: BvhSkeleton,
    mapping: Mapping[str, str] | None = None,
    up_axis: str | None = None,
    units: str | float | None = None,
    ground: bool | str = "auto",
    source: str = "<bvh>",
    drop_tpose: bool = True,
) -> tuple[np.ndarray, dict]:
    """Parsed BVH -> 17 joints in metres, z-up, at the file's frame rate.

    With ``drop_tpose`` the leading calibration T-pose and its blend into the
    motion (:func:`~jaxfollow.data.clip.leading_tpose_frames`) are dropped.

    Returns:
      joints ``(F, 17, 3)`` float64 and a dict ``info`` with ``up_axis`` and
      ``units`` (given or detected), ``scale`` (metres per unit), ``fps_in``,
      ``frames_in`` (in the file), ``tpose_frames`` (leading frames dropped),
      ``rig`` (:func:`rig_name`) and ``mapping`` (per jaxfollow joint, the rig
      joint or derivation).
    """
    if bvh.num_frames == 0:
        raise ValueError(f"{source}: the file has no motion frames")
    jmap = map_joints(bvh, mapping)
    raw, how = map_positions(bvh, jmap)
    if up_axis is None:
        up_axis = detect_up_axis(raw)
    key = up_axis.lower().replace("+", "")
    if key not in _TO_Z_UP:
        raise ValueError(f"up_axis must be one of {sorted(_TO_Z_UP)}, got {up_axis!r}")
    joints = raw @ _TO_Z_UP[key].T
    if units is None:
        try:
            units = detect_units(body_height(joints))
        except ValueError as e:
            raise ValueError(f"{source}: {e}") from None
    if isinstance(units, str):
        if units not in UNIT_SCALES:
            raise ValueError(f"units must be one of {sorted(UNIT_SCALES)} or a float, got {units!r}")
        scale = UNIT_SCALES[units]
    else:
        scale = float(units)
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"units scale must be a positive number of metres per unit, got {units!r}")
    joints = joints * scale
    n_tpose = leading_tpose_frames(joints, bvh.fps) if drop_tpose else 0
    joints = _ground(joints[n_tpose:], ground)
    info = {
        "up_axis": key, "units": units, "scale": scale, "fps_in": bvh.fps,
        "frames_in": bvh.num_frames, "tpose_frames": n_tpose, "rig": rig_name(bvh),
        "mapping": dict(zip(skeleton.JOINT_NAMES, how)),
    }
    return joints, info


def bvh_to_clip(
    bvh: BvhSkeleton,
    mapping: Mapping[str, str] | None = None,
    fps: float = TARGET_FPS,
    up_axis: str | None = None,
    units: str | float | None = None,
    name: str = "",
    subject: str = "",
    action: str = "",
    min_frames: int = 1,
    ground: bool | str = "auto",
    source: str = "<bvh>",
    drop_tpose: bool = True,
) -> MotionClip:
    """Parsed BVH -> :class:`MotionClip` (see :func:`load_bvh` for the arguments)."""
    joints, _ = convert_bvh(bvh, mapping, up_axis, units, ground, source, drop_tpose)
    joints = resample(joints.astype(np.float32), bvh.fps, fps)
    if joints.shape[0] < min_frames:
        raise ValueError(
            f"{source}: clip too short: {joints.shape[0]} frames at {fps:g} Hz "
            f"({bvh.num_frames} at {bvh.fps:g} Hz in the file), need at least {min_frames}"
        )
    return MotionClip(joints=joints, fps=float(fps), name=name, subject=subject, action=action)

