"""Prediction windows, the model frame, augmentation, normalisation and batching.

A window is 5 observed frames (0.5 s) and 20 predicted frames (2 s) at 10 Hz
(thesis §2.3.2.1, following DLow).  Models see the motion split into the hip
*trajectory* and the hip-relative *pose* (thesis §2.3.1), both expressed
relative to the hip at the last observed frame (``reference="last"``) or, as
the published STPOTR did, at the first observed frame (``reference="first"``).

Flow::

    clips --windows()--> past (W, 5, 17, 3), future (W, 20, 17, 3)   world frame
          --augment()--> same, randomly yawed / mirrored about the reference hip
          --to_model_frame()--> WindowBatch (trajectory + pose, reference hip at 0,
                                 optionally turned so the heading is +x: data.canonical)
          --NormStats.normalize()--> normalised WindowBatch for the network
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterator, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxfollow import skeleton
from jaxfollow.data.clip import MotionClip
from jaxfollow.data.tracker import tracker_faults

PAST: int = 5
FUTURE: int = 20


def window_starts(num_frames: int, length: int, stride: int = 1) -> np.ndarray:
    """First frames of every window of ``length`` frames in a clip of ``num_frames`` (empty if too short)."""
    return np.arange(0, max(num_frames - length + 1, 0), stride)


def count_windows(clips: Sequence[MotionClip], past: int = PAST, future: int = FUTURE, stride: int = 1) -> int:
    """How many windows :func:`windows` would cut (clips too short count 0), without cutting them."""
    return int(sum(window_starts(c.num_frames, past + future, stride).shape[0] for c in clips))


def windows(
    clips: Sequence[MotionClip] | MotionClip,
    past: int = PAST,
    future: int = FUTURE,
    stride: int = 1,
    skip_short: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Cut every clip into overlapping (past, future) windows.

    Args:
      clips: clips at one frame rate (10 Hz).
      past, future: window lengths in frames.
      stride: frames between the starts of consecutive windows.
      skip_short: drop clips shorter than ``past + future`` instead of raising.
    Returns:
      past ``(W, past, 17, 3)`` and future ``(W, future, 17, 3)`` float32,
      world frame, metres.
    Raises:
      ValueError: a clip too short for one window (unless ``skip_short``), no
        windows at all, mixed frame rates, bad lengths.
    """
    if isinstance(clips, MotionClip):
        clips = [clips]
    if past < 1 or future < 1 or stride < 1:
        raise ValueError(f"past, future and stride must be >= 1, got {past}, {future}, {stride}")
    clips = list(clips)
    if not clips:
        raise ValueError("no clips given")
    rates = {c.fps for c in clips}
    if len(rates) > 1:
        raise ValueError(f"clips have different frame rates {sorted(rates)}; resample first")
    length = past + future
    pasts, futures = [], []
    for clip in clips:
        if clip.num_frames < length:
            if skip_short:
                continue
            raise ValueError(
                f"clip {clip.name!r} has {clip.num_frames} frames, too short for one window of "
                f"{past}+{future}={length} frames ({length / clip.fps:.1f} s at {clip.fps:g} Hz)"
            )
        starts = window_starts(clip.num_frames, length, stride)
        idx = starts[:, None] + np.arange(length)[None, :]
        win = clip.joints[idx]  # (W, L, 17, 3)
        pasts.append(win[:, :past])
        futures.append(win[:, past:])
    if not pasts:
        raise ValueError(f"no clip is long enough for one window of {length} frames")
    return np.concatenate(pasts).astype(np.float32), np.concatenate(futures).astype(np.float32)


@struct.dataclass
class WindowBatch:
    """Windows in the model frame: the reference hip at the origin.

    Attributes:
      traj_past: ``(B, P, 3)`` hip positions relative to the reference hip, m.
      pose_past: ``(B, P, 16, 3)`` hip-relative joints, m.
      traj_future: ``(B, F, 3)``.
      pose_future: ``(B, F, 16, 3)``.
      origin: ``(B, 3)`` world position of the reference hip, m.
      yaw: ``(B,)`` radians: the model frame is the world frame translated by
        ``-origin`` and then rotated about z by ``-yaw`` (the heading of the
        canonical frame, see :func:`canonical_yaw`; zeros for
        ``canonical="none"``).  ``None`` in hand-built batches means 0.
      scale: ``(B,)`` body sizes the model-frame coordinates were divided by
        (:func:`body_scale`; ``None``: 1, metres).
    """

    traj_past: jax.Array
    pose_past: jax.Array
    traj_future: jax.Array
    pose_future: jax.Array
    origin: jax.Array
    yaw: jax.Array | None = None
    scale: jax.Array | None = None

    @property
    def batch_size(self) -> int:
        return int(self.traj_past.shape[0])


#: Model-frame orientations (``data.canonical``): ``none`` keeps the world axes;
#: ``facing`` turns the body's facing direction at the reference frame
#: (:func:`jaxfollow.skeleton.facing_yaw`) to +x; ``velocity`` turns the hip's
#: horizontal displacement over the observed frames to +x, falling back
#: smoothly to the facing direction when the person barely moves.
CANONICAL = ("none", "facing", "velocity")

#: Body sizes of the model frame (``data.body_scale``): ``none`` keeps metres;
#: ``legs`` divides every model-frame coordinate by the observed leg length over
#: :data:`LEG_REFERENCE_M` (:func:`body_scale`), so that the same motion by a
#: smaller or larger body is the same input and its prediction scales exactly.
BODY_SCALES = ("none", "legs")
#: Leg length (hip joint -> knee -> foot, metres) of body scale 1.
LEG_REFERENCE_M = 0.85
#: Indices into :data:`jaxfollow.skeleton.BONES` of the thighs and shanks (the bones ending at a knee or a foot).
_LEG_BONES = tuple(i for i, (child, _) in enumerate(skeleton.BONES)
                   if child in (skeleton.LEFT_KNEE, skeleton.LEFT_FOOT, skeleton.RIGHT_KNEE, skeleton.RIGHT_FOOT))

#: ``velocity`` canonical frame: below this hip displacement over the history
#: (metres) the facing direction dominates the heading.
_VELOCITY_BLEND_M = 0.05


def _reference_index(reference: str, past_len: int) -> int:
    if reference == "last":
        return past_len - 1
    if reference == "first":
        return 0
    raise ValueError(f"reference must be 'last' or 'first', got {reference!r}")


def canonical_yaw(past, canonical: str = "none", reference: str = "last"):
    """Heading (radians about z) of the model frame for each history.

    Args:
      past: ``(..., P, 17, 3)`` observed joints, world frame, metres.
      canonical: one of :data:`CANONICAL`.
      reference: which observed frame the facing direction is taken at.
    Returns:
      ``(...)`` angles; rotating the history by ``-yaw`` about the reference
      hip puts the heading on +x.  The map is rotation-equivariant: histories
      rotated by ``a`` about z get ``yaw + a`` (mod 2 pi).
    Raises:
      ValueError: unknown ``canonical`` or ``reference``.
    """
    xp = skeleton._namespace(past)
    ref = _reference_index(reference, past.shape[-3])
    if canonical == "none":
        return xp.zeros(past.shape[:-3], past.dtype)
    if canonical not in CANONICAL:
        raise ValueError(f"data.canonical must be one of {CANONICAL}, got {canonical!r}")
    face = skeleton.facing_yaw(past[..., ref, :, :])
    if canonical == "facing":
        return face
    hip = past[..., skeleton.ROOT, :2]
    d = hip[..., -1, :] - hip[..., 0, :]  # (..., 2) displacement over the history
    hx = d[..., 0] + _VELOCITY_BLEND_M * xp.cos(face)
    hy = d[..., 1] + _VELOCITY_BLEND_M * xp.sin(face)
    return xp.arctan2(hy, hx)


def body_scale(past, mode: str = "legs"):
    """Body size of each history, ``(..., P, 17, 3) -> (...)``: 1 for ``mode="none"``; for ``"legs"`` the mean
    over the observed frames and both legs of thigh + shank length, over :data:`LEG_REFERENCE_M`.

    Homogeneous of degree 1: a history scaled by ``s`` about any point gets ``s`` times the size.

    Raises:
      ValueError: unknown ``mode``.
    """
    xp = skeleton._namespace(past)
    if mode == "none":
        return xp.ones(past.shape[:-3], past.dtype)
    if mode not in BODY_SCALES:
        raise ValueError(f"data.body_scale must be one of {BODY_SCALES}, got {mode!r}")
    legs = skeleton.bone_lengths(past)[..., list(_LEG_BONES)].sum(-1) / 2  # (..., P) metres a leg
    return legs.mean(-1) / LEG_REFERENCE_M


def _rotate(points, yaw, xp):
    """Rotate ``(B, ..., 3)`` points about z by ``yaw (B,)`` radians."""
    c, s = xp.cos(yaw), xp.sin(yaw)
    shape = c.shape + (1,) * (points.ndim - 1 - c.ndim)
    c, s = c.reshape(shape), s.reshape(shape)
    x, y = points[..., 0], points[..., 1]
    return xp.stack([c * x - s * y, s * x + c * y, points[..., 2]], axis=-1)


def to_model_frame(past, future=None, reference: str = "last", canonical: str = "none",
                   body: str = "none") -> WindowBatch:
    """World joints -> :class:`WindowBatch` relative to the reference hip.

    Args:
      past: ``(B, P, 17, 3)`` observed joints, world frame.
      future: ``(B, F, 17, 3)`` or ``None`` (prediction time: zeros of shape
        ``(B, 0, ...)`` are stored).
      reference: ``"last"`` (hip at the last observed frame, default) or
        ``"first"`` (first observed frame, as the published STPOTR).
      canonical: orientation of the model frame (:data:`CANONICAL`):
        ``"none"`` keeps the world axes (the published STPOTR); ``"facing"``
        / ``"velocity"`` rotate every window about z so that the person's
        heading is +x (:func:`canonical_yaw`), which removes the walking
        direction from what the network has to learn.  The angle is stored
        in ``WindowBatch.yaw`` for :func:`from_model_frame`.
      body: body size of the model frame (:data:`BODY_SCALES`): ``"legs"``
        divides every coordinate by :func:`body_scale` of the history (stored
        in ``WindowBatch.scale``); ``"none"`` keeps metres (``scale`` None).
    """
    xp = skeleton._namespace(past)
    ref = _reference_index(reference, past.shape[-3])
    origin = past[..., ref, skeleton.ROOT, :]
    yaw = canonical_yaw(past, canonical, reference)
    traj_p, pose_p = skeleton.split_hip(past)
    if future is None:
        shape = past.shape[:-3]
        traj_f = xp.zeros(shape + (0, 3), past.dtype)
        pose_f = xp.zeros(shape + (0, skeleton.POSE_JOINTS, 3), past.dtype)
    else:
        traj_f, pose_f = skeleton.split_hip(future)
        traj_f = traj_f - origin[..., None, :]
    traj_p = traj_p - origin[..., None, :]
    if canonical != "none":
        traj_p, pose_p = _rotate(traj_p, -yaw, xp), _rotate(pose_p, -yaw, xp)
        if future is not None:
            traj_f, pose_f = _rotate(traj_f, -yaw, xp), _rotate(pose_f, -yaw, xp)
    scale = None
    if body != "none":
        scale = body_scale(past, body)
        a, b = scale[..., None, None], scale[..., None, None, None]
        traj_p, pose_p, traj_f, pose_f = traj_p / a, pose_p / b, traj_f / a, pose_f / b
    return WindowBatch(
        traj_past=traj_p,
        pose_past=pose_p,
        traj_future=traj_f,
        pose_future=pose_f,
        origin=origin,
        yaw=yaw,
        scale=scale,
    )


def from_model_frame(trajectory, pose, origin, yaw=None, scale=None):
    """Model-frame trajectory ``(..., T, 3)`` and pose ``(..., T, 16, 3)`` -> world joints.

    ``origin`` ``(..., 3)`` is the reference hip the batch was made relative
    to, ``yaw`` ``(...)`` (radians, ``None`` = 0) the heading of its
    canonical frame and ``scale`` ``(...)`` (``None`` = 1) its body size
    (``WindowBatch.origin`` / ``.yaw`` / ``.scale``); extra sample axes
    between batch and time broadcast (``(B, N, T, ...)`` with origin
    ``(B, 1, 3)``, yaw and scale ``(B, 1)``).
    """
    if scale is not None:
        trajectory = trajectory * scale[..., None, None]
        pose = pose * scale[..., None, None, None]
    if yaw is not None:
        xp = skeleton._namespace(pose)
        trajectory = _rotate(trajectory, yaw, xp)
        pose = _rotate(pose, yaw, xp)
    return skeleton.merge_hip(trajectory + origin[..., None, :], pose)


def augment(past, future, key: jax.Array, yaw: bool = True, mirror: bool = True, reference: str = "last",
            jitter_m: float = 0.0, missing: float = 0.0, rig_joint_m: float = 0.0, rig_root_m: float = 0.0):
    """Rig offsets; random rotation about z and left/right mirroring, about the reference hip; tracker faults.

    First (``rig_joint_m`` / ``rig_root_m`` > 0) each window's 16 non-root
    joints move by one offset for all frames of past and future: per joint,
    plus one shared (where a rig puts its root; rigs differ by centimetres,
    docs/experiments.md), so a rig's resting shape is no cue to speed.

    Rotation and mirroring keep the motion physically valid (the published
    STPOTR mirrored; random yaw removes any preferred walking direction in the
    data).  Then, on the observed ``past`` only (the future the model must
    predict stays true), :func:`jaxfollow.data.tracker.tracker_faults`: Gaussian
    jitter of ``jitter_m`` metres on every joint, and each joint of each frame
    missing with probability ``missing``, filled by the rule
    :func:`jaxfollow.predict` uses for a tracker's missing joints.  With both 0
    the result is bit-for-bit that of yaw and mirror alone.

    Args:
      past: ``(B, P, 17, 3)``; future: ``(B, F, 17, 3)``; world frame.
      key: PRNG key.
      yaw: rotate each window by an angle uniform in [-pi, pi).
      mirror: mirror half the windows (y -> -y with left/right swap).
      jitter_m: std of the joint noise on the past, metres (``train.augment.jitter_m``).
      missing: probability a joint of a past frame is missing (``train.augment.missing``).
      rig_joint_m, rig_root_m: std of the per-joint / shared offset, metres (``train.augment``).
    Returns:
      (past, future) with the same shapes, jax arrays.
    """
    past = jnp.asarray(past)
    future = jnp.asarray(future)
    b = past.shape[0]
    if rig_joint_m or rig_root_m:
        k_joint, k_root = jax.random.split(jax.random.fold_in(key, 2))
        offset = (rig_joint_m * jax.random.normal(k_joint, (b, 1, past.shape[2] - 1, 3), past.dtype)
                  + rig_root_m * jax.random.normal(k_root, (b, 1, 1, 3), past.dtype))
        past = past.at[:, :, 1:].add(offset)  # the root (joint 0) stays: it is the trajectory
        future = future.at[:, :, 1:].add(offset)
    ref = _reference_index(reference, past.shape[1])
    center = past[:, ref, skeleton.ROOT][:, None, None, :]  # (B, 1, 1, 3)
    k_yaw, k_mir = jax.random.split(key)
    p, f = past - center, future - center
    if mirror:
        flip = jax.random.bernoulli(k_mir, 0.5, (b,))[:, None, None, None]
        p = jnp.where(flip, skeleton.mirror(p), p)
        f = jnp.where(flip, skeleton.mirror(f), f)
    if yaw:
        angle = jax.random.uniform(k_yaw, (b,), minval=-jnp.pi, maxval=jnp.pi)[:, None, None]
        p = skeleton.rotate_yaw(p, angle)
        f = skeleton.rotate_yaw(f, angle)
    p, f = p + center, f + center
    if jitter_m or missing:
        p, _ = tracker_faults(p, jax.random.fold_in(key, 1), jitter_m, missing)
    return p, f


@struct.dataclass
class NormStats:
    """Per-dimension mean and std of the model-frame pose and trajectory.

    Computed on training windows only (the published code's fault of using
    the test set too is not copied; prediction notes).  Pose stats are per
    48-D coordinate, trajectory stats per axis; both pool past and future
    frames.  A run saves them inside its preprocessor
    (:class:`jaxfollow.training.preprocess.Preprocessor`, ``preprocess.json``);
    ``norm_stats.json`` is the file of older runs.
    """

    pose_mean: jax.Array  # (16, 3)
    pose_std: jax.Array  # (16, 3)
    traj_mean: jax.Array  # (3,)
    traj_std: jax.Array  # (3,)

    FILENAME = "norm_stats.json"

    @classmethod
    def from_batch(cls, batch: WindowBatch, min_std: float = 1e-3) -> "NormStats":
        pose = np.concatenate(
            [np.asarray(batch.pose_past).reshape(-1, skeleton.POSE_JOINTS, 3),
             np.asarray(batch.pose_future).reshape(-1, skeleton.POSE_JOINTS, 3)]
        )
        traj = np.concatenate(
            [np.asarray(batch.traj_past).reshape(-1, 3), np.asarray(batch.traj_future).reshape(-1, 3)]
        )
        if not (np.isfinite(pose).all() and np.isfinite(traj).all()):
            raise ValueError("training windows contain NaN/inf; cannot compute normalisation statistics")
        return cls(
            pose_mean=jnp.asarray(pose.mean(0), jnp.float32),
            pose_std=jnp.asarray(np.maximum(pose.std(0), min_std), jnp.float32),
            traj_mean=jnp.asarray(traj.mean(0), jnp.float32),
            traj_std=jnp.asarray(np.maximum(traj.std(0), min_std), jnp.float32),
        )

    def normalize(self, batch: WindowBatch) -> WindowBatch:
        return batch.replace(
            traj_past=(batch.traj_past - self.traj_mean) / self.traj_std,
            pose_past=(batch.pose_past - self.pose_mean) / self.pose_std,
            traj_future=(batch.traj_future - self.traj_mean) / self.traj_std,
            pose_future=(batch.pose_future - self.pose_mean) / self.pose_std,
        )

    def denormalize_traj(self, traj):
        """``(..., 3)`` normalised -> metres (model frame)."""
        return traj * self.traj_std + self.traj_mean

    def denormalize_pose(self, pose):
        """``(..., 16, 3)`` normalised -> metres (hip-relative)."""
        return pose * self.pose_std + self.pose_mean

    def to_dict(self) -> dict:
        return {k: np.asarray(getattr(self, k)).tolist() for k in ("pose_mean", "pose_std", "traj_mean", "traj_std")}

    @classmethod
    def from_dict(cls, d: dict) -> "NormStats":
        try:
            stats = cls(
                pose_mean=jnp.asarray(d["pose_mean"], jnp.float32).reshape(skeleton.POSE_JOINTS, 3),
                pose_std=jnp.asarray(d["pose_std"], jnp.float32).reshape(skeleton.POSE_JOINTS, 3),
                traj_mean=jnp.asarray(d["traj_mean"], jnp.float32).reshape(3),
                traj_std=jnp.asarray(d["traj_std"], jnp.float32).reshape(3),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"normalisation statistics are malformed: {e}") from None
        if not all(np.isfinite(np.asarray(v)).all() for v in (stats.pose_mean, stats.pose_std, stats.traj_mean, stats.traj_std)):
            raise ValueError("normalisation statistics contain NaN/inf")
        if (np.asarray(stats.pose_std) <= 0).any() or (np.asarray(stats.traj_std) <= 0).any():
            raise ValueError("normalisation statistics have non-positive std")
        return stats

    def save(self, directory: str | Path) -> Path:
        path = Path(directory) / self.FILENAME
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.to_dict()))
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, directory: str | Path) -> "NormStats":
        path = Path(directory)
        if path.is_dir():
            path = path / cls.FILENAME
        if not path.exists():
            raise FileNotFoundError(f"no normalisation statistics at {path}")
        try:
            d = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"corrupt normalisation statistics file {path}: {e}") from None
        return cls.from_dict(d)


class WindowIterator:
    """Shuffled minibatches of world-frame windows, numpy in memory -> device.

    Batch ``i`` is a pure function of ``(key, i)``: epoch ``e = i // steps``
    uses the permutation drawn from ``fold_in(key, e)``.  So a run resumed at
    step ``i`` sees exactly the batches an uninterrupted run would.

    Two ways to build one:

    * ``WindowIterator(past, future, batch_size, key)`` from cut windows;
    * ``WindowIterator.from_clips(clips, past, future, stride, batch_size, key)``
      keeps only the clips' frames and each window's start, and cuts windows
      when a batch is drawn: memory is that of the clips, not of ~25 copies
      of every frame (Human3.6M at stride 1 would need gigabytes otherwise).

    Args:
      past: ``(W, P, 17, 3)``, future: ``(W, F, 17, 3)``, world frame.
      batch_size: windows per batch (``W >= batch_size``).
      key: PRNG key for shuffling.
      shuffle: draw a fresh permutation each epoch (else in order).
    """

    def __init__(self, past: np.ndarray, future: np.ndarray, batch_size: int, key: jax.Array, shuffle: bool = True):
        past = np.asarray(past, np.float32)
        future = np.asarray(future, np.float32)
        if past.shape[0] != future.shape[0]:
            raise ValueError(f"past and future have {past.shape[0]} and {future.shape[0]} windows")
        length = past.shape[1] + future.shape[1]
        frames = np.concatenate([past, future], axis=1).reshape((-1,) + past.shape[2:])
        self._setup(frames, np.arange(past.shape[0]) * length, past.shape[1], future.shape[1], batch_size, key, shuffle)

    @classmethod
    def from_clips(cls, clips: Sequence[MotionClip], past: int, future: int, stride: int, batch_size: int,
                   key: jax.Array, shuffle: bool = True) -> "WindowIterator":
        """Index-based iterator over every ``(past, future)`` window of ``clips`` (clips too short are skipped)."""
        if stride < 1:
            raise ValueError(f"stride must be >= 1, got {stride}")
        length = past + future
        frames, starts, offset = [], [], 0
        for clip in clips:
            if clip.num_frames >= length:
                frames.append(clip.joints)
                starts.append(offset + window_starts(clip.num_frames, length, stride))
            offset += clip.num_frames if clip.num_frames >= length else 0
        if not frames:
            raise ValueError(f"no clip is long enough for one window of {length} frames")
        self = cls.__new__(cls)
        self._setup(np.concatenate(frames).astype(np.float32), np.concatenate(starts), past, future, batch_size, key, shuffle)
        return self

    def _setup(self, frames, starts, past_len, future_len, batch_size, key, shuffle) -> None:
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if starts.shape[0] < batch_size:
            raise ValueError(f"{starts.shape[0]} windows are fewer than one batch of {batch_size}")
        self._frames, self._starts = frames, starts
        self.past_len, self.future_len = past_len, future_len
        self.num_windows = int(starts.shape[0])
        self.batch_size = batch_size
        self.key = key
        self.shuffle = shuffle
        self.steps_per_epoch = self.num_windows // batch_size
        self._epoch = -1
        self._perm = None

    def gather(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Windows ``idx`` as world-frame (past ``(n, P, 17, 3)``, future ``(n, F, 17, 3)``)."""
        win = self._frames[self._starts[np.asarray(idx)][:, None] + np.arange(self.past_len + self.future_len)]
        return win[:, : self.past_len], win[:, self.past_len :]

    def indices(self, step: int) -> np.ndarray:
        epoch, i = divmod(int(step), self.steps_per_epoch)
        if epoch != self._epoch:
            if self.shuffle:
                self._perm = np.asarray(jax.random.permutation(jax.random.fold_in(self.key, epoch), self.num_windows))
            else:
                self._perm = np.arange(self.num_windows)
            self._epoch = epoch
        return self._perm[i * self.batch_size : (i + 1) * self.batch_size]

    def batch(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """World-frame (past, future) numpy arrays of batch ``step``."""
        return self.gather(self.indices(step))

    def __iter__(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        step = 0
        while True:
            yield self.batch(step)
            step += 1
