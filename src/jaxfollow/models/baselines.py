"""Zero-velocity, constant-velocity (thesis §2.2.3, §2.3.2.4) and smoothed constant-velocity predictors.

They appear in every motion table: a learned model is only worth its
compute if it beats them.  Both take world joints and return world joints,
and expose the same ``predict(history) -> Prediction`` interface as the
trained predictors.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxfollow import skeleton
from jaxfollow.training.task import check_n_samples

FUTURE: int = 20


@dataclasses.dataclass(frozen=True)
class Prediction:
    """Output of every predictor.

    Attributes:
      joints: ``(B, T, 17, 3)`` world frame, metres (``(B, N, T, 17, 3)`` for
        N-sample predictors).
      trajectory: hip path ``(B, T, 3)`` world frame.
      pose: hip-relative joints ``(B, T, 16, 3)``.
    """

    joints: np.ndarray
    trajectory: np.ndarray
    pose: np.ndarray

    @classmethod
    def from_joints(cls, joints) -> "Prediction":
        traj, pose = skeleton.split_hip(joints)
        return cls(joints=joints, trajectory=traj, pose=pose)


def _check_history(past) -> np.ndarray:
    past = np.asarray(past, np.float32)
    if past.ndim == 3:
        past = past[None]
    if past.ndim != 4 or past.shape[-2:] != (skeleton.NUM_JOINTS, 3):
        raise ValueError(f"history must be (T, 17, 3) or (B, T, 17, 3), got {tuple(np.shape(past))}")
    if past.shape[1] < 2:
        raise ValueError(f"history needs at least 2 frames, got {past.shape[1]}")
    if not np.isfinite(past).all():
        raise ValueError("history contains NaN/inf")
    return past


def zero_velocity(past, future_len: int = FUTURE) -> np.ndarray:
    """Repeat the last observed frame.  ``(B, P, 17, 3) -> (B, future_len, 17, 3)``."""
    past = _check_history(past)
    return np.repeat(past[:, -1:], future_len, axis=1)


def constant_velocity(past, future_len: int = FUTURE, pose: str = "constant") -> np.ndarray:
    """Extrapolate the last observed velocity.

    Args:
      past: ``(B, P, 17, 3)`` world joints at a fixed rate.
      future_len: frames to predict.
      pose: ``"constant"`` extrapolates every joint at its own last velocity
        (the classic baseline); ``"zero"`` moves the last pose rigidly with the
        hip's velocity (constant-velocity trajectory, zero-velocity pose).
    Returns:
      ``(B, future_len, 17, 3)``.
    """
    past = _check_history(past)
    steps = np.arange(1, future_len + 1, dtype=np.float32)[None, :, None, None]
    vel = past[:, -1] - past[:, -2]  # (B, 17, 3) per frame
    if pose == "zero":
        vel = np.repeat(vel[:, skeleton.ROOT : skeleton.ROOT + 1], skeleton.NUM_JOINTS, axis=1)
    elif pose != "constant":
        raise ValueError(f"pose must be 'constant' or 'zero', got {pose!r}")
    return past[:, -1:] + steps * vel[:, None]


def smoothed_constant_velocity(past, future_len: int = FUTURE) -> np.ndarray:
    """Move the last observed pose rigidly at the hip's least-squares ground velocity.

    The hip's horizontal velocity is the slope of a least-squares line through
    all P observed hips (x and y against the frame index), so one step's sway
    does not set it as it does :func:`constant_velocity`'s last difference;
    the height is kept.  With P = 2 it is the last difference.

    Args:
      past: ``(B, P, 17, 3)`` world joints at a fixed rate, z up.
      future_len: frames to predict.
    Returns:
      ``(B, future_len, 17, 3)``: ``past[:, -1] + t * (vx, vy, 0)``, t = 1..future_len.
    """
    past = _check_history(past)
    t = np.arange(past.shape[1], dtype=np.float32)
    t = t - t.mean()
    hip = past[:, :, skeleton.ROOT, :2]  # (B, P, 2)
    slope = np.einsum("p,bpc->bc", t, hip - hip.mean(1, keepdims=True)) / (t**2).sum()  # metres a frame
    vel = np.concatenate([slope, np.zeros_like(slope[:, :1])], axis=-1)  # (B, 3)
    steps = np.arange(1, future_len + 1, dtype=np.float32)[None, :, None, None]
    return past[:, -1:] + steps * vel[:, None, None, :]


@dataclasses.dataclass(frozen=True)
class BaselinePredictor:
    """A named baseline with the predictor interface: ``predict(history, n_samples=None) -> Prediction``.

    Deterministic (``max_samples`` 1): ``n_samples=1`` adds the samples axis
    (``(B, 1, T, 17, 3)``), more is a ``ValueError``; ``key`` is unused.
    """

    name: str
    future_len: int = FUTURE
    max_samples = 1

    def predict(self, history, n_samples: int | None = None, key=None) -> Prediction:

        fn = BASELINES.get(self.name)
        if fn is None:
            raise ValueError(f"unknown baseline {self.name!r}; known: {', '.join(BASELINES)}")
        check_n_samples(n_samples, self.max_samples, f"baseline {self.name!r}")
        joints = fn(history, self.future_len)
        return Prediction.from_joints(joints if n_samples is None else joints[:, None])


BASELINES = {"zero_velocity": zero_velocity, "constant_velocity": constant_velocity,
             "smoothed_constant_velocity": smoothed_constant_velocity}
