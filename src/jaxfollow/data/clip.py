"""The one container every motion source yields, and the checks it enforces.

A :class:`MotionClip` is a named stretch of one person's 3D motion: joints
``(T, 17, 3)`` float32, metres, z-up world frame, at ``fps`` frames a second
(10 Hz everywhere in jaxfollow, thesis §2.3.2.1).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxfollow import skeleton

TARGET_FPS: float = 10.0


@dataclasses.dataclass(frozen=True)
class MotionClip:
    """One clip of 3D human motion.

    Attributes:
      joints: ``(T, 17, 3)`` float32, metres, z-up world frame.
      fps: frames per second (10.0 after loading).
      name: clip name (file stem, or ``subject/action``).
      subject: who moved (``"S9"``, ``"16"`` for CMU subject 16, ``"synthetic_3"``, ...).
      action: what they did, when known (``"Walking 1"``, ``"walk"``, ...).
    """

    joints: np.ndarray
    fps: float = TARGET_FPS
    name: str = ""
    subject: str = ""
    action: str = ""

    def __post_init__(self) -> None:
        joints = np.asarray(self.joints, dtype=np.float32)
        object.__setattr__(self, "joints", joints)
        validate_joints(joints, what=f"clip {self.name!r}")
        if not self.fps > 0:
            raise ValueError(f"clip {self.name!r}: fps must be positive, got {self.fps}")

    @property
    def num_frames(self) -> int:
        return int(self.joints.shape[0])

    @property
    def seconds(self) -> float:
        return self.num_frames / self.fps

    @property
    def trajectory(self) -> np.ndarray:
        """Hip path ``(T, 3)``, metres."""
        return self.joints[:, skeleton.ROOT]

    def replace(self, **changes) -> "MotionClip":
        return dataclasses.replace(self, **changes)


def validate_joints(joints: np.ndarray, what: str = "joints", max_abs_m: float = 1.0e4) -> None:
    """Raise ``ValueError`` naming the problem when ``joints`` is not ``(T, 17, 3)`` finite metres.

    Args:
      joints: array to check.
      what: how to name it in the message.
      max_abs_m: coordinates beyond this many metres are taken as a unit
        error (a clip in millimetres spans thousands of units per body).
    """
    if joints.ndim != 3 or joints.shape[1:] != (skeleton.NUM_JOINTS, 3):
        raise ValueError(
            f"{what}: expected shape (T, {skeleton.NUM_JOINTS}, 3), got {tuple(joints.shape)}"
        )
    if joints.shape[0] == 0:
        raise ValueError(f"{what}: no frames")
    nonfinite = nonfinite_summary(joints)
    if nonfinite:
        raise ValueError(f"{what}: {nonfinite}")
    if np.abs(joints).max() > max_abs_m:
        raise ValueError(f"{what}: coordinates up to {np.abs(joints).max():.1f} — not metres?")
    # A body is 1-2.5 m tall: a median bone far above a metre means mm or cm.
    median_bone = float(np.median(skeleton.bone_lengths(joints)))
    if median_bone > 3.0:
        raise ValueError(
            f"{what}: median bone length {median_bone:.1f} — looks like millimetres or "
            "centimetres, expected metres"
        )


def nonfinite_summary(values: np.ndarray) -> str:
    """``""`` when every value is finite, else where the NaN/inf values are, frames along axis 0:
    ``"3 NaN/inf values in 2 frames (first at frame 7)"``."""
    bad = ~np.isfinite(values)
    if not bad.any():
        return ""
    frames = np.unique(np.nonzero(bad)[0])
    return f"{int(bad.sum())} NaN/inf values in {len(frames)} frames (first at frame {int(frames[0])})"


def resample(joints: np.ndarray, fps_in: float, fps_out: float = TARGET_FPS) -> np.ndarray:
    """Resample a motion ``(T, ...)`` from ``fps_in`` to ``fps_out`` frames a second.

    An integer ratio keeps every k-th frame (the Human3.6M 50 -> 10 Hz of the
    published code); any other ratio interpolates linearly in time.  Frame 0
    is kept in both cases.
    """
    if fps_in <= 0 or fps_out <= 0:
        raise ValueError(f"frame rates must be positive, got {fps_in} -> {fps_out}")
    joints = np.asarray(joints)
    ratio = fps_in / fps_out
    if abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1:
        return joints[:: int(round(ratio))]
    n_in = joints.shape[0]
    duration = (n_in - 1) / fps_in
    n_out = int(np.floor(duration * fps_out + 1e-9)) + 1
    t_out = np.arange(n_out) * (fps_in / fps_out)
    i0 = np.clip(np.floor(t_out).astype(int), 0, n_in - 1)
    i1 = np.clip(i0 + 1, 0, n_in - 1)
    w = (t_out - i0).reshape((-1,) + (1,) * (joints.ndim - 1))
    return ((1.0 - w) * joints[i0] + w * joints[i1]).astype(joints.dtype)


#: A leading T-pose has both arms (shoulder -> wrist) within this many degrees of horizontal.
TPOSE_ARM_DEG: float = 35.0
#: ... and differs from the pose 0.1 s after it by more than this (hip-relative,
#: largest joint distance, metres): the motion starts with a jump.
TPOSE_JUMP_M: float = 0.35


def leading_tpose_frames(joints: np.ndarray, fps: float) -> int:
    """How many leading frames of a motion are a calibration T-pose and its blend into the motion.

    Many CMU BVH conversions start with one T-pose frame (arms horizontal),
    some retargets with a longer stretch of T-pose arms, followed by a few
    frames that blend into the recorded motion within a few hundredths of a
    second.  Detected by pose alone:

    1. the T-pose: the leading frames in which both arms (shoulder -> wrist)
       are within :data:`TPOSE_ARM_DEG` of horizontal — at most 1 s of them,
       and not the whole clip (a person holding the arms out is no T-pose);
    2. "far from the following frames": the first or the last of them
       differs from the pose 0.1 s after the last by more than
       :data:`TPOSE_JUMP_M` (hip-relative, the largest joint distance);
    3. the blend: after them, frames are dropped while the hip-relative pose
       moves faster than 3x the clip's median (at most 0.25 s of them).

    Args:
      joints: ``(F, 17, 3)`` metres, z-up, at the file's frame rate.
      fps: its frame rate.
    Returns:
      the number of frames to drop from the start (0 when there is no T-pose).
    """
    joints = np.asarray(joints, dtype=np.float64)
    n_f = joints.shape[0]
    step = max(1, int(round(0.1 * fps)))

    def elevation(shoulder: int, wrist: int) -> np.ndarray:
        v = joints[:, wrist] - joints[:, shoulder]
        return np.degrees(np.arcsin(np.abs(v[:, 2]) / np.maximum(np.linalg.norm(v, axis=-1), 1e-9)))

    horizontal = np.maximum(
        elevation(skeleton.LEFT_SHOULDER, skeleton.LEFT_WRIST),
        elevation(skeleton.RIGHT_SHOULDER, skeleton.RIGHT_WRIST),
    ) < TPOSE_ARM_DEG
    n = int(np.argmin(horizontal))  # first frame with an arm out of the horizontal; 0: frame 0 or none
    if n == 0 or n > fps or n - 1 + step >= n_f:
        return 0
    rel = joints - joints[:, skeleton.ROOT : skeleton.ROOT + 1]
    after = rel[n - 1 + step]
    jump = max(np.linalg.norm(rel[i] - after, axis=-1).max() for i in (0, n - 1))
    if jump <= TPOSE_JUMP_M:
        return 0
    speed = np.linalg.norm(np.diff(rel, axis=0), axis=-1).max(axis=-1)  # (F-1,) m/frame
    limit = 3.0 * float(np.median(speed))
    last = min(n + int(round(0.25 * fps)), n_f - 1)
    while n < last and speed[n] > limit:
        n += 1
    return n
