"""Orbax checkpoints of a training run.

Layout of a run directory ``OUT``::

    OUT/config.yaml            the full config (defaults and overrides applied)
    OUT/norm_stats.json        normalisation statistics of the training windows
    OUT/checkpoints/<step>/    latest checkpoints (orbax CheckpointManager, keep k)
        state/                 the train state pytree (StandardSave)
        meta/                  JSON: step, PRNG key, best validation metric, ...
    OUT/best/<step>/           the best-by-validation checkpoint (same items, keep 1)
    OUT/metrics.csv            logged metrics (see ``logging.py``)
    OUT/tb/                    TensorBoard event files

Orbax writes each step to a temporary directory and renames it when complete,
so a run killed mid-save (``kill -9``) leaves at worst a temporary directory,
which is ignored and cleaned on the next start; the latest *complete* step is
what a rerun resumes from.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

CHECKPOINTS = "checkpoints"
BEST = "best"
CONFIG = "config.yaml"


def _manager(directory: Path, keep: int | None, read_only: bool = False) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(
        max_to_keep=keep,
        create=not read_only,
        read_only=read_only,
        cleanup_tmp_directories=not read_only,
        enable_async_checkpointing=False,
    )
    return ocp.CheckpointManager(directory.absolute(), options=options, item_names=("state", "meta"))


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

    def _save(self, mngr: ocp.CheckpointManager, step: int, state: Any, meta: dict) -> bool:
        if step in mngr.all_steps():
            return False  # already written by an interrupted earlier run at this very step
        saved = mngr.save(
            int(step),
            args=ocp.args.Composite(state=ocp.args.StandardSave(state), meta=ocp.args.JsonSave(meta)),
            force=True,
        )
        mngr.wait_until_finished()
        return bool(saved)

    def save_latest(self, step: int, state: Any, meta: dict) -> bool:
        return self._save(self.latest, step, state, meta)

    def save_best(self, step: int, state: Any, meta: dict) -> bool:
        return self._save(self.best, step, state, meta)

    def restore(self, abstract_state: Any, step: int | None = None, which: str = "latest") -> tuple[Any, dict]:
        """Restore ``(state, meta)`` from ``which`` (``"latest"``/``"best"``) at ``step`` (default newest).

        Raises:
          ValueError: no checkpoint there, or it cannot be read (corrupt,
            truncated, or from a model of another shape).
        """
        mngr = {"latest": self.latest, "best": self.best}[which]
        step = mngr.latest_step() if step is None else step
        where = self.out_dir / (CHECKPOINTS if which == "latest" else BEST)
        if step is None:
            raise ValueError(f"no checkpoint in {where}")
        try:
            out = mngr.restore(
                int(step),
                args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract_state), meta=ocp.args.JsonRestore()),
            )
        except Exception as e:  # orbax/tensorstore raise many types for damaged files
            detail = str(e)
            if len(detail) > 400:
                detail = detail[:400] + " ..."
            raise ValueError(f"checkpoint {where / str(step)} is corrupt or does not match the model: {type(e).__name__}: {detail}") from None
        return out["state"], dict(out["meta"])

    def close(self) -> None:
        self.latest.close()
        self.best.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
