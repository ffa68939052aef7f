"""Orbax checkpoints of a training run.

Layout of a run directory ``OUT``::

    OUT/config.yaml            the full config (defaults and overrides applied)
    OUT/preprocess.json        the model-frame preprocessor (models/preprocess.py; older runs:
                               norm_stats.json, the frame read from config.yaml)
    OUT/checkpoints/<step>/    latest checkpoints (orbax CheckpointManager, keep k)
        state/                 the train state pytree (StandardSave)
        inference/             Task.inference_params(state): what predict needs (StandardSave)
        meta/                  JSON: step, PRNG key, best validation metric, ...
    OUT/best/<step>/           the best-by-validation checkpoint (same items, keep 1)
    OUT/metrics.csv            logged metrics (see ``logging.py``)
    OUT/tb/                    TensorBoard event files

Orbax writes each step to a temporary directory and renames it when complete,
so a run killed mid-save (``kill -9``) leaves at worst a temporary directory,
which is ignored and cleaned on the next start; the latest *complete* step is
what a rerun resumes from.  :func:`jaxfollow.load_predictor` reads the
``inference`` item alone (no optimiser state); checkpoints written before it
existed hold ``state`` and ``meta`` only and are read through the state.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

CHECKPOINTS = "checkpoints"
BEST = "best"
CONFIG = "config.yaml"
ITEMS = ("state", "meta", "inference")


class _QuietReadOnly(logging.Filter):
    """Drops orbax's notices that a read-only manager keeps nothing (they are what was asked for)."""

    def filter(self, record: logging.LogRecord) -> bool:
        msg = record.getMessage()
        return not ("read_only=True" in msg or "directory is read only" in msg)


def _manager(directory: Path, keep: int | None, read_only: bool = False) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(
        max_to_keep=None if read_only else keep,
        save_interval_steps=0 if read_only else 1,
        create=not read_only,
        read_only=read_only,
        cleanup_tmp_directories=not read_only,
        enable_async_checkpointing=False,
    )
    quiet, log = _QuietReadOnly(), logging.getLogger("absl")
    if read_only:
        log.addFilter(quiet)
    try:
        return ocp.CheckpointManager(directory.absolute(), options=options, item_names=ITEMS)
    finally:
        log.removeFilter(quiet)


def abstract_like(tree: Any, sharding: jax.sharding.Sharding | None = None) -> Any:
    """``ShapeDtypeStruct`` tree (optionally with one sharding for every leaf) to restore into."""

    def leaf(x):
        if not hasattr(x, "shape"):
            x = np.asarray(x)
        return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sharding if sharding is not None else getattr(x, "sharding", None))

    return jax.tree.map(leaf, tree)


class RunCheckpoints:
    """The ``checkpoints/`` (latest, keep ``keep``) and ``best/`` (keep 1) managers of one run.

    Args:
      out_dir: the run directory.
      keep: how many latest checkpoints to keep.
      read_only: open for restoring only (used by ``load_predictor``).
    """

    def __init__(self, out_dir: str | Path, keep: int = 3, read_only: bool = False):
        self.out_dir = Path(out_dir)
        if keep < 1:
            raise ValueError(f"train.keep must be >= 1, got {keep}")
        self.latest = _manager(self.out_dir / CHECKPOINTS, keep, read_only)
        self.best = _manager(self.out_dir / BEST, 1, read_only)

    def latest_step(self) -> int | None:
        return self.latest.latest_step()

    def best_step(self) -> int | None:
        return self.best.latest_step()

    def _save(self, mngr: ocp.CheckpointManager, step: int, state: Any, meta: dict, inference: Any = None,
              max_file_bytes: int | None = None) -> bool:
        if step in mngr.all_steps():
            return False  # already written by an interrupted earlier run at this very step
        items = {"meta": ocp.args.JsonSave(meta)}
        if state is not None:
            items["state"] = ocp.args.StandardSave(state)
        if inference is not None:
            items["inference"] = (ocp.args.StandardSave(inference) if max_file_bytes is None else
                                  ocp.args.PyTreeSave(inference, ocdbt_target_data_file_size=int(max_file_bytes)))
        saved = mngr.save(int(step), args=ocp.args.Composite(**items), force=True)
        mngr.wait_until_finished()
        return bool(saved)

    def save_latest(self, step: int, state: Any, meta: dict, inference: Any = None) -> bool:
        """Write ``checkpoints/<step>``: the train state, ``meta`` and (given) the inference item."""
        return self._save(self.latest, step, state, meta, inference)

    def save_best(self, step: int, state: Any, meta: dict, inference: Any = None) -> bool:
        """Write ``best/<step>`` (the previous best is dropped)."""
        return self._save(self.best, step, state, meta, inference)

    def save_inference_only(self, step: int, inference: Any, meta: dict, max_file_bytes: int | None = None) -> bool:
        """Write ``best/<step>`` with ``meta`` and the inference item alone (no train state: a shipped model),
        in data files of about ``max_file_bytes`` at most (``None``: orbax's default)."""
        return self._save(self.best, step, None, meta, inference, max_file_bytes)

    def has_inference(self, step: int, which: str = "latest") -> bool:
        """Whether checkpoint ``step`` of ``which`` holds the ``inference`` item."""
        return (self._where(which) / str(int(step)) / "inference").is_dir()

    def _where(self, which: str) -> Path:
        if which not in ("latest", "best"):
            raise ValueError(f"which must be 'latest' or 'best', got {which!r}")
        return self.out_dir / (CHECKPOINTS if which == "latest" else BEST)

    def restore(self, abstract_state: Any, step: int | None = None, which: str = "latest") -> tuple[Any, dict]:
        """Restore ``(state, meta)`` from ``which`` (``"latest"``/``"best"``) at ``step`` (default newest).

        Raises:
          ValueError: no checkpoint there, or it cannot be read (corrupt,
            truncated, or from a model of another shape).
        """
        return self._restore("state", abstract_state, step, which)

    def restore_inference(self, abstract: Any, step: int | None = None, which: str = "latest") -> tuple[Any, dict]:
        """Restore ``(inference item, meta)`` alone (see :meth:`has_inference`); errors as :meth:`restore`."""
        return self._restore("inference", abstract, step, which)

    def _restore(self, item: str, abstract: Any, step: int | None, which: str) -> tuple[Any, dict]:
        where = self._where(which)
        mngr = self.latest if which == "latest" else self.best
        step = mngr.latest_step() if step is None else step
        if step is None:
            raise ValueError(f"no checkpoint in {where}")
        try:
            out = mngr.restore(
                int(step),
                args=ocp.args.Composite(**{item: ocp.args.StandardRestore(abstract), "meta": ocp.args.JsonRestore()}),
            )
        except Exception as e:  # orbax/tensorstore raise many types for damaged files
            detail = str(e)
            if len(detail) > 400:
                detail = detail[:400] + " ..."
            raise ValueError(f"checkpoint {where / str(step)} is corrupt or does not match the model: {type(e).__name__}: {detail}") from None
        return out[item], dict(out["meta"])

    def close(self) -> None:
        self.latest.close()
        self.best.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
