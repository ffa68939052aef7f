"""A trained run read back: its config, model frame, Task and inference weights.

:func:`load_run` is what :func:`jaxfollow.load_predictor` and a DMMGAN that
refines a trained STPOTR (:func:`jaxfollow.models.train_diverse` with
``base=``) read a run directory with.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Mapping

import jax
import jax.numpy as jnp

from jaxfollow import shipped, skeleton
from jaxfollow.config import read_yaml
from jaxfollow.data.windows import WindowBatch
from jaxfollow.models.registry import build_task
from jaxfollow.training.checkpoint import RunCheckpoints, abstract_like
from jaxfollow.training.config import with_defaults
from jaxfollow.training.preprocess import Preprocessor

__all__ = ["Run", "example_batch", "load_run", "read_run_config"]


@dataclasses.dataclass(frozen=True)
class Run:
    """A trained run: ``task``, ``variables`` (``task.inference_params`` of the weights), ``preprocess``,
    ``config`` (with defaults), ``path``, ``step`` and ``which`` (``"best"`` or ``"latest"``)."""

    task: Any
    variables: Any
    preprocess: Preprocessor
    config: dict
    path: Path
    step: int
    which: str


def read_run_config(path: Path) -> dict:
    """``path/config.yaml`` with the training defaults.

    Raises:
      ValueError: no config.yaml, or one that is not YAML or has no model section.
    """
    cfg_path = path / "config.yaml"
    if not cfg_path.is_file():
        raise ValueError(f"{path} is not a jaxfollow checkpoint directory: no config.yaml")
    try:
        raw = read_yaml(cfg_path)
    except ValueError as e:
        raise ValueError(f"corrupt config {cfg_path}: {e}") from None
    if not isinstance(raw, dict) or not isinstance(raw.get("model"), dict):
        raise ValueError(f"corrupt config {cfg_path}: no model section")
    return with_defaults(raw)


def example_batch(config: Mapping) -> WindowBatch:
    """A zero :class:`WindowBatch` of one window with the config's ``data.past`` / ``data.future``."""
    p, f = int(config["data"]["past"]), int(config["data"]["future"])
    z = jnp.zeros
    return WindowBatch(z((1, p, 3)), z((1, p, skeleton.POSE_JOINTS, 3)), z((1, f, 3)), z((1, f, skeleton.POSE_JOINTS, 3)),
                       z((1, 3)))


def load_run(path: str | Path, which: str | None = None, task: Any = None) -> Run:
    """Read a run directory (or a shipped predictor's name, :mod:`jaxfollow.shipped`).

    ``which``: ``"best"`` or ``"latest"`` (default best if present); ``task`` instead of
    ``build_task(config)``.

    Raises:
      ValueError: missing directory, not a checkpoint directory, missing or corrupt config /
        preprocessor / checkpoint, a preprocessor that disagrees with the config.
    """
    path = shipped.resolve(path, "predictor")
    if not path.is_dir():
        raise ValueError(f"checkpoint directory {path} does not exist")
    cfg = read_run_config(path)
    try:
        pre = Preprocessor.load(path, cfg)
    except FileNotFoundError as e:
        raise ValueError(f"{e}; it is not a complete checkpoint directory") from None
    if task is None:
        task = build_task(cfg)
    # shapes only (eval_shape allocates nothing); the optimiser state is read only from old checkpoints
    abstract_state = jax.eval_shape(lambda k: task.init(k, example_batch(cfg)), jax.random.PRNGKey(0))
    abstract = jax.eval_shape(task.inference_params, abstract_state)
    ckpts = RunCheckpoints(path, read_only=True)
    try:
        if which is None:
            which = "best" if ckpts.best_step() is not None else "latest"
        if which not in ("best", "latest"):
            raise ValueError(f"which must be 'best' or 'latest', got {which!r}")
        step = ckpts.best_step() if which == "best" else ckpts.latest_step()
        if step is None:
            raise ValueError(f"no {which} checkpoint in {path} (looked in {path / ('best' if which == 'best' else 'checkpoints')})")
        if ckpts.has_inference(step, which):
            variables, meta = ckpts.restore_inference(abstract_like(abstract), step=step, which=which)
        else:  # written before checkpoints held the inference item
            state, meta = ckpts.restore(abstract_like(abstract_state), step=step, which=which)
            variables = task.inference_params(state)
    finally:
        ckpts.close()
    return Run(task, variables, pre, cfg, path, int(meta.get("step", step)), which)
