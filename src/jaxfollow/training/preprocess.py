"""The model-frame preprocessor: world joints <-> the normalised windows a model sees.

One object holds the whole map (thesis §2.3.1): the reference hip
(``data.reference``: last or first observed frame), the canonical frame
(``data.canonical``: world axes, or turned so the person's heading is +x,
:func:`jaxfollow.data.windows.canonical_yaw`), the body size
(``data.body_scale``: metres, or divided by the observed leg length,
:func:`jaxfollow.data.windows.body_scale`) and the normalisation
statistics of the training windows.  The training pipeline
(:class:`jaxfollow.training.MotionPipeline`) and :func:`jaxfollow.predict`
use the same object; it is saved as ``preprocess.json`` in the run directory.

Flow::

    world past (B, P, 17, 3) [, future (B, F, 17, 3)]
        --to_model()--> normalised WindowBatch (origin, yaw kept for the way back)
    model output traj (B, N, F, 3), pose (B, N, F, 16, 3) (normalised, N samples)
        --to_world()--> world joints (B, N, F, 17, 3)
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Mapping

import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxfollow import skeleton
from jaxfollow.data.windows import (_reference_index, BODY_SCALES, CANONICAL, from_model_frame, NormStats, to_model_frame,
                                    WindowBatch)
from jaxfollow.training.config import DEFAULTS

FILENAME = "preprocess.json"
_VERSION = 1


@struct.dataclass
class Preprocessor:
    """Reference hip, canonical frame and normalisation of one model.

    Attributes:
      norm: :class:`~jaxfollow.data.windows.NormStats` of the training windows (model frame).
      reference: ``"last"`` or ``"first"`` observed frame's hip is the origin (static).
      canonical: one of :data:`~jaxfollow.data.windows.CANONICAL` (static).
      body_scale: one of :data:`~jaxfollow.data.windows.BODY_SCALES` (static).
      past, future: window lengths in frames (static).
    """

    norm: NormStats
    reference: str = struct.field(pytree_node=False, default="last")
    canonical: str = struct.field(pytree_node=False, default="none")
    body_scale: str = struct.field(pytree_node=False, default="none")
    past: int = struct.field(pytree_node=False, default=5)
    future: int = struct.field(pytree_node=False, default=20)

    FILENAME = FILENAME

    def __post_init__(self):
        _reference_index(self.reference, max(int(self.past), 1))  # ValueError naming a bad reference
        if self.canonical not in CANONICAL:
            raise ValueError(f"data.canonical must be one of {CANONICAL}, got {self.canonical!r}")
        if self.body_scale not in BODY_SCALES:
            raise ValueError(f"data.body_scale must be one of {BODY_SCALES}, got {self.body_scale!r}")
        for name in ("past", "future"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"data.{name} must be a positive integer, got {v!r}")

    # -- building -------------------------------------------------------------
    @staticmethod
    def frame_settings(config: Mapping) -> dict:
        """``{reference, canonical, body_scale, past, future}`` from a config's ``data`` section (training defaults)."""

        d = {**DEFAULTS["data"], **dict(config.get("data") or {})}
        return {"reference": d["reference"] or "last", "canonical": d["canonical"] or "none",
                "body_scale": d["body_scale"] or "none", "past": int(d["past"]), "future": int(d["future"])}

    @classmethod
    def from_config(cls, config: Mapping, norm: NormStats) -> "Preprocessor":
        """The frame of ``config["data"]`` with the given statistics."""
        return cls(norm=norm, **cls.frame_settings(config))

    @classmethod
    def identity(cls, config: Mapping) -> "Preprocessor":
        """The frame of ``config["data"]`` with identity statistics (mean 0, std 1)."""

        j = skeleton.POSE_JOINTS
        norm = NormStats(pose_mean=jnp.zeros((j, 3), jnp.float32), pose_std=jnp.ones((j, 3), jnp.float32),
                         traj_mean=jnp.zeros(3, jnp.float32), traj_std=jnp.ones(3, jnp.float32))
        return cls.from_config(config, norm)

    @classmethod
    def fit(cls, config: Mapping, past: np.ndarray, future: np.ndarray) -> "Preprocessor":
        """Statistics of world windows ``past (W, P, 17, 3)``, ``future (W, F, 17, 3)`` in the config's frame."""
        s = cls.frame_settings(config)
        batch = to_model_frame(np.asarray(past), np.asarray(future), s["reference"], s["canonical"], s["body_scale"])
        return cls(norm=NormStats.from_batch(batch), **s)

    # -- the map --------------------------------------------------------------------
    def to_model(self, past, future=None) -> WindowBatch:
        """World ``past (B, P, 17, 3)`` [, ``future (B, F, 17, 3)``] -> normalised model-frame batch (pure)."""
        return self.norm.normalize(to_model_frame(past, future, self.reference, self.canonical, self.body_scale))

    def to_world(self, traj, pose, batch: WindowBatch):
        """Normalised model output -> world joints.

        Args:
          traj: ``(B, N, T, 3)``; pose: ``(B, N, T, 16, 3)`` (``N`` samples).
          batch: the :meth:`to_model` batch of the history (its ``origin``, ``yaw`` and ``scale``).
        Returns:
          ``(B, N, T, 17, 3)`` world frame, metres.
        """
        yaw = None if batch.yaw is None else batch.yaw[:, None]
        scale = None if batch.scale is None else batch.scale[:, None]
        return from_model_frame(self.norm.denormalize_traj(traj), self.norm.denormalize_pose(pose),
                                batch.origin[:, None], yaw, scale)

    def check_config(self, config: Mapping, where: str = "the config") -> None:
        """``ValueError`` unless ``config["data"]`` describes this frame."""
        s = self.frame_settings(config)
        diff = [f"data.{k}: {getattr(self, k)!r} vs {v!r}" for k, v in s.items() if getattr(self, k) != v]
        if diff:
            raise ValueError(f"the saved preprocessor and {where} disagree ({'; '.join(diff)})")

    # -- saving -----------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {"version": _VERSION, "reference": self.reference, "canonical": self.canonical,
                "body_scale": self.body_scale, "past": int(self.past), "future": int(self.future), "norm": self.norm.to_dict()}

    @classmethod
    def from_dict(cls, d: Mapping) -> "Preprocessor":
        try:
            if d.get("version") != _VERSION:
                raise ValueError(f"unknown version {d.get('version')!r} (this code reads {_VERSION})")
            return cls(norm=NormStats.from_dict(d["norm"]), reference=d["reference"], canonical=d["canonical"],
                       body_scale=d.get("body_scale", "none"), past=d["past"], future=d["future"])
        except (KeyError, TypeError, AttributeError) as e:
            raise ValueError(f"preprocessor is malformed: missing or bad {e}") from None

    def save(self, directory: str | Path) -> Path:
        """Write ``directory/preprocess.json`` (atomically)."""
        path = Path(directory) / FILENAME
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_dict()))
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, directory: str | Path, config: Mapping | None = None) -> "Preprocessor":
        """The preprocessor of a run directory.

        Reads ``preprocess.json``; a run written before it existed has
        ``norm_stats.json`` and takes the frame from ``config`` (its
        ``config.yaml``).  With both a file and ``config`` the two must agree.

        Raises:
          FileNotFoundError: neither file is there.
          ValueError: a corrupt file, an old run without ``config``, or a
            config that disagrees with the saved frame.
        """
        path = Path(directory)
        p = path / FILENAME
        if p.exists():
            try:
                d = json.loads(p.read_text())
            except json.JSONDecodeError as e:
                raise ValueError(f"corrupt preprocessor file {p}: {e}") from None
            try:
                pre = cls.from_dict(d)
            except ValueError as e:
                raise ValueError(f"{p}: {e}") from None
            if config is not None:
                pre.check_config(config, f"{path / 'config.yaml'}")
            return pre
        if (path / NormStats.FILENAME).exists():
            if config is None:
                raise ValueError(f"{path} holds {NormStats.FILENAME} of an older run: its frame comes from its config; pass config=")
            return cls.from_config(config, NormStats.load(path))
        raise FileNotFoundError(f"{path} has no {FILENAME} (nor the {NormStats.FILENAME} of older runs)")


__all__ = ["Preprocessor", "FILENAME"]
