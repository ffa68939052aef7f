"""Training a motion model from its config on clips: the model registry on top of :func:`jaxfollow.training.fit`.

:func:`train` builds the family's Task (:func:`~jaxfollow.models.registry.build_task`), the
:class:`~jaxfollow.training.datasets.MotionPipeline` of the clips and runs the shared loop;
:func:`train_diverse` does the same for the diverse families, giving DMMGAN the training
statistics its joint loss needs (thesis §2.2, eqs. 2.12-2.14).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

from jaxfollow.config import read_yaml
from jaxfollow.models.dmmgan import VARIANTS, DMMGANTask
from jaxfollow.models.registry import build_task
from jaxfollow.models.runs import load_run
from jaxfollow.training.checkpoint import CHECKPOINTS, CONFIG
from jaxfollow.training.config import CONFIG_DEFAULT_EXCLUDE, diff_configs, to_plain, with_defaults
from jaxfollow.training.datasets import MotionPipeline
from jaxfollow.training.loop import TrainResult, fit
from jaxfollow.training.preprocess import Preprocessor
from jaxfollow.training.task import Task

__all__ = ["train", "train_diverse", "training_norm"]


def _has_checkpoints(out: Path, resume: bool) -> bool:
    """Whether a run in ``out`` resumes: ``resume`` and ``out/checkpoints`` not empty."""
    ck = out / CHECKPOINTS
    return bool(resume) and ck.is_dir() and any(ck.iterdir())


def _with_steps(config: dict, steps: int | None) -> dict:
    """``config`` with ``train.steps`` this call's ``steps``: a Task's optimiser schedules run over them."""
    return config if steps is None else {**config, "train": {**config["train"], "steps": int(steps)}}


def train(config: Mapping, clips_train, clips_val, out_dir: str | Path, steps: int | None = None,
          progress: bool = True, task: Task | None = None, resume: bool = True,
          preprocess: Preprocessor | None = None) -> TrainResult:
    """Train a motion model from its config on clips; the entry point scripts call.

    Builds the task with :func:`~jaxfollow.models.registry.build_task` (``config["model"]["name"]``) (or uses
    ``task``), the :class:`~jaxfollow.training.datasets.MotionPipeline` of
    the clips, and runs :func:`fit`.  When ``out_dir`` already holds
    checkpoints the run resumes from the latest one; the saved config must
    then match ``config`` except for ``train.steps`` (``ValueError`` naming
    the differing keys otherwise — use a new ``out_dir`` for a new run).

    Args:
      config: full config (defaults are filled in).
      clips_train, clips_val: lists of :class:`MotionClip`.
      out_dir: run directory (layout in ``checkpoint.py``).
      steps: total steps (default ``train.steps``).
      progress: show the progress bar.
      task: a Task instead of the registry's (its optimiser is its own:
        built from its config, whatever ``steps`` says).
      resume: continue from the latest checkpoint in ``out_dir``.
      preprocess: the model frame and statistics of a new run (default: fitted on ``clips_train``); a run
        that resumes keeps its own.
    """
    config = with_defaults(config)
    out = Path(out_dir)
    pre = preprocess
    if _has_checkpoints(out, resume):
        saved_path = out / CONFIG
        if saved_path.exists():
            saved = read_yaml(saved_path)
            diff = [k for k in diff_configs(saved, to_plain(config)) if k not in CONFIG_DEFAULT_EXCLUDE]
            if diff:
                raise ValueError(
                    f"{out} holds a run with a different config ({', '.join(diff)}); "
                    f"resume with the same config (e.g. --config {saved_path}) or train into a new --out directory"
                )
        try:
            pre = Preprocessor.load(out, config)  # the statistics of the first run (older runs: norm_stats.json)
        except FileNotFoundError:
            pre = None
    if task is None:
        task = build_task(_with_steps(config, steps))
    pipeline = MotionPipeline(config, clips_train, clips_val, preprocess=pre)
    return fit(task, pipeline, config, out, steps=steps, progress=progress, resume=resume)


def training_norm(config: dict, clips_train, out_dir, resume: bool = True):
    """The normalisation statistics :func:`train` will use for ``config`` on ``clips_train`` in ``out_dir``.

    A run that resumes (``out_dir/checkpoints`` not empty) keeps the
    statistics saved beside it (``preprocess.json``); a new run gets those
    of :class:`~jaxfollow.training.MotionPipeline` on the same clips and
    config (deterministic: the pipeline inside ``train`` computes the same).
    Returns a :class:`~jaxfollow.data.windows.NormStats`.
    """
    if _has_checkpoints(Path(out_dir), resume):
        try:
            return Preprocessor.load(out_dir, config).norm
        except FileNotFoundError:
            pass
    return MotionPipeline(config, clips_train).preprocess.norm


def train_diverse(config: dict, clips_train, clips_val, out_dir, steps: int | None = None, progress: bool = True,
                  resume: bool = True, base: str | Path | None = None):
    """Train DMMGAN / MMGAN / HipOnly or the adapted DLow with :func:`train`.

    The DMMGAN variants get their task built with the training statistics
    (:func:`training_norm`) so the joint loss (eqs. 2.12–2.14) compares bone
    lengths in metres; DLow (no joint loss) goes through the registry.
    Checkpoints, resume, logs and the returned ``TrainResult`` are ``train``'s.

    ``base``: a trained STPOTR run (directory or shipped name) whose prediction a DMMGAN
    variant's generators refine: its model and data sections become ``model.base``, its
    inference weights (frozen) part of the state, and its model frame and statistics
    (``preprocess.json``) this run's (``data.reference``, ``canonical`` and ``body_scale``
    are set to the base's).

    Raises:
      ValueError: as ``train`` (bad config, a different config in ``out_dir``, ...); a base
        that is not an STPOTR run or predicts other window lengths; a base with DLow.
    """
    config = with_defaults(config)
    task, pre, base_variables = None, None, None
    if base is not None:
        config, pre, base_variables = _with_base(config, base)
    if (config.get("model") or {}).get("name") in VARIANTS:
        norm = pre.norm if pre is not None else training_norm(config, clips_train, out_dir, resume)
        task = DMMGANTask(_with_steps(config, steps), norm=norm, base_variables=base_variables)
    return train(config, clips_train, clips_val, out_dir, steps=steps, progress=progress, task=task, resume=resume,
                 preprocess=pre)


def _with_base(config: dict, base: str | Path):
    """``(config with model.base and the base's frame keys, the base's Preprocessor, its inference variables)``."""
    if config["model"].get("name") not in VARIANTS:
        raise ValueError(f"a base model is for the DMMGAN variants {VARIANTS}, not {config['model'].get('name')!r}")
    run = load_run(base)
    if run.config["model"].get("name") != "stpotr":
        raise ValueError(f"the base {base} is a {run.config['model'].get('name')!r} run; it must be an STPOTR run")
    data = {**config["data"], **{k: run.config["data"][k] for k in ("reference", "canonical", "body_scale")}}
    model = {**config["model"], "base": {"model": to_plain(run.config["model"]), "data": to_plain(run.config["data"])}}
    out = {**config, "model": model, "data": data}
    run.preprocess.check_config(out, f"this model (base {base})")
    return out, run.preprocess, run.variables
