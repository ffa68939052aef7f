"""The one training loop every model uses (STPOTR now; DMMGAN and D4PG later).

The loop knows nothing about any model.  A model supplies a *Task*
(``init``, ``train_step``, ``eval_step``; DESIGN.md "Two seams"), the data
side supplies a *pipeline* (host batches by step, a pure ``prepare`` run
inside the jitted step, fixed validation batches, anything to save beside
the model).  The loop owns the rest: sharding over devices, ``jit``,
per-step PRNG keys, checkpoints and resume, validation-based model
selection, logging, the progress bar, the NaN/inf guard and early stopping.

Exact resume: batch ``s`` is ``pipeline.host_batch(s)`` (deterministic in
``s``) and its key is ``fold_in(key, s)``; the train state, step and
selection bookkeeping are checkpointed.  A rerun of the same command
restores the latest complete checkpoint and replays the same steps, so it
ends where an uninterrupted run ends.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any, Mapping, Protocol, Sequence

import jax
import numpy as np

from jaxfollow.training import checkpoint as ckpt_lib
from jaxfollow.training import sharding as shd
from jaxfollow.training.config import CONFIG_DEFAULT_EXCLUDE, diff_configs, save_config, to_plain, with_defaults
from jaxfollow.training.logging import RunLogger
from jaxfollow.training.optim import make_optimizer


class Task(Protocol):
    """What a model gives the loop (see ``models/task.py``)."""

    config: dict

    def init(self, key: jax.Array, example: Any, tx: Any) -> Any: ...
    def train_step(self, state: Any, batch: Any, key: jax.Array) -> tuple[Any, dict]: ...
    def eval_step(self, state: Any, batch: Any, key: jax.Array) -> dict: ...


class Pipeline(Protocol):
    """What a data source gives the loop (``datasets.MotionPipeline`` for motion)."""

    batch_size: int

    def host_batch(self, step: int) -> Any: ...          # numpy pytree, leading axis batch_size
    def prepare(self, host_batch: Any, key: jax.Array) -> Any: ...   # pure, runs inside jit
    def prepare_eval(self, host_batch: Any) -> Any: ...  # pure, deterministic
    def val_batches(self) -> Sequence[Any]: ...
    def example(self) -> Any: ...                        # a host batch; prepare_eval(example()) goes to Task.init
    def save(self, out_dir: Path) -> None: ...


class NonFiniteLossError(RuntimeError):
    """Training produced a NaN/inf loss; the last good checkpoint was kept."""


@dataclasses.dataclass
class TrainResult:
    """What :func:`train` / :func:`fit` return.

    Attributes:
      state: final train state (replicated on the mesh).
      step: steps completed in total (including earlier, resumed runs).
      start_step: the step this call started (resumed) from.
      losses: ``(step - start_step,)`` train loss after each step of this call.
      best_step, best_metric: best validation checkpoint (``None`` without validation).
      val_metrics: validation metrics of the last evaluation.
      samples_per_s: training throughput of this call, first (compiling) step excluded.
      stopped_early: early stopping ended the run.
      out_dir: the run directory.
    """

    state: Any
    step: int
    start_step: int
    losses: np.ndarray
    best_step: int | None
    best_metric: float | None
    val_metrics: dict
    samples_per_s: float
    stopped_early: bool
    out_dir: Path


def _key_data(key: jax.Array) -> list[int]:
    return np.asarray(jax.random.key_data(key) if jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key) else key).astype(np.int64).tolist()


def _mean_metrics(ms: list[dict]) -> dict[str, float]:
    if not ms:
        return {}
    keys = [k for k in ms[0] if np.ndim(ms[0][k]) == 0]
    return {k: float(np.mean([float(m[k]) for m in ms])) for k in keys}


def fit(task: Task, pipeline: Pipeline, config: Mapping, out_dir: str | Path, steps: int | None = None,
        progress: bool = True, resume: bool = True) -> TrainResult:
    """Train ``task`` on ``pipeline`` into ``out_dir`` (model-agnostic core of :func:`train`).

    Config keys read (section ``train``): ``steps``, ``batch_size`` (via the
    pipeline), ``seed``, ``log_every``, ``eval_every``, ``checkpoint_every``,
    ``keep``, ``select_metric``, ``early_stop_patience``; section ``optim``
    for :func:`make_optimizer`.

    Raises:
      NonFiniteLossError: a NaN/inf training loss (the last good checkpoint stays).
      ValueError: batch size not divisible by the device count, bad config.
    """
    config = dict(config)
    out = Path(out_dir)
    t = config["train"]
    total = int(t["steps"] if steps is None else steps)
    if total < 1:
        raise ValueError(f"steps must be >= 1, got {total}")
    log_every = max(1, int(t.get("log_every", 50)))
    eval_every = max(1, int(t.get("eval_every", 1000)))
    ckpt_every = max(1, int(t.get("checkpoint_every", 1000)))
    select = t.get("select_metric", "loss")
    patience = t.get("early_stop_patience")
    seed = int(t.get("seed", 0))

    mesh = shd.make_mesh()
    shd.check_batch_size(pipeline.batch_size, mesh)
    rep = shd.replicated(mesh)
    tx = make_optimizer(config["optim"], total)

    root = jax.random.PRNGKey(seed)
    init_key, step_root, eval_key = jax.random.split(root, 3)

    init_fn = jax.jit(lambda k, hb: task.init(k, pipeline.prepare_eval(hb), tx), out_shardings=rep)
    state = init_fn(init_key, pipeline.example())

    out.mkdir(parents=True, exist_ok=True)
    ckpts = ckpt_lib.RunCheckpoints(out, keep=int(t.get("keep", 3)))
    start, best_metric, best_step, since_best, resumed_stopped = 0, None, None, 0, False
    if resume and ckpts.latest_step() is not None:
        state, meta = ckpts.restore(ckpt_lib.abstract_like(state, rep))
        start = int(meta["step"])
        best_metric, best_step = meta.get("best_metric"), meta.get("best_step")
        since_best = int(meta.get("evals_since_best", 0))
        if meta.get("stopped_early"):
            total, resumed_stopped = start, True  # the run ended by early stopping; a rerun trains no further
    save_config(config, out / ckpt_lib.CONFIG)
    pipeline.save(out)

    donate = (0,) if jax.default_backend() != "cpu" else ()

    def _train(state, host_batch, key):
        k_prep, k_model = jax.random.split(key)
        return task.train_step(state, pipeline.prepare(host_batch, k_prep), k_model)

    def _eval(state, host_batch):
        return task.eval_step(state, pipeline.prepare_eval(host_batch), eval_key)

    train_fn = shd.jit_sharded(_train, mesh, batch_argnums=(1,), n_args=3, n_out=2, donate_argnums=donate)
    eval_fn = shd.jit_sharded(_eval, mesh, batch_argnums=(1,), n_args=2)
    val = list(pipeline.val_batches())

    def meta(step):
        return to_plain({"step": int(step), "best_metric": best_metric, "best_step": best_step,
                         "evals_since_best": since_best, "seed": seed, "key": _key_data(root),
                         "select_metric": select, "stopped_early": stopped_early})

    logger = RunLogger(out, start, total, progress)
    losses: list[float] = []
    window: list[dict] = []
    val_metrics: dict = {}
    stopped_early = resumed_stopped
    t_first = None
    n_timed = 0
    t_interval, n_interval = time.perf_counter(), 0
    sps = float("nan")
    step = start
    if start >= total:
        logger.message(f"already trained to step {start} >= {total} steps in {out}; nothing to do")
    try:
        for s in range(start, total):
            hb = shd.shard_batch(pipeline.host_batch(s), mesh)
            new_state, metrics = train_fn(state, hb, jax.random.fold_in(step_root, s))
            loss = float(metrics["loss"])
            done = s + 1
            if not math.isfinite(loss):
                last = ckpts.latest_step()
                msg = (f"training stopped: loss is {loss} at step {done}. The last good checkpoint is "
                       f"{'step ' + str(last) + ' in ' + str(out / ckpt_lib.CHECKPOINTS) if last is not None else 'none (no checkpoint was written yet)'}"
                       f"; nothing after it was saved. Lower optim.lr (now {config['optim'].get('lr')}), "
                       f"check the data for NaN/inf, or keep optim.clip_norm small.")
                logger.log(done, "train", {"loss": loss})
                logger.message(msg)
                raise NonFiniteLossError(msg)
            state = new_state
            step = done
            losses.append(loss)
            window.append(jax.device_get(metrics))
            now = time.perf_counter()
            if t_first is None:
                t_first = now  # first step compiles; time from here
            else:
                n_timed += 1
            n_interval += 1
            if done % log_every == 0 or done == total:
                dt = now - t_interval
                sps = pipeline.batch_size * n_interval / dt if dt > 0 else float("nan")
                logger.log(done, "train", {**_mean_metrics(window), "samples_per_s": sps})
                window, t_interval, n_interval = [], now, 0
            logger.progress(1, loss=loss, samples_s=sps)
            if val and (done % eval_every == 0 or done == total):
                val_metrics = _mean_metrics([jax.device_get(eval_fn(state, shd.shard_batch(b, mesh))) for b in val])
                logger.log(done, "val", val_metrics)
                if select not in val_metrics:
                    raise ValueError(f"train.select_metric {select!r} is not among the eval metrics {sorted(val_metrics)}")
                v = val_metrics[select]
                if math.isfinite(v) and (best_metric is None or v < best_metric):
                    best_metric, best_step, since_best = v, done, 0
                    ckpts.save_best(done, state, meta(done))
                else:
                    since_best += 1
                if patience and since_best >= int(patience):
                    stopped_early = True
            if done % ckpt_every == 0 or done == total or stopped_early:
                ckpts.save_latest(done, state, meta(done))
            if stopped_early:
                logger.message(f"early stopping at step {done}: {since_best} evaluations without a better val {select}")
                break
    finally:
        logger.close()
        ckpts.close()
    elapsed = (time.perf_counter() - t_first) if t_first is not None else 0.0
    throughput = pipeline.batch_size * n_timed / elapsed if n_timed and elapsed > 0 else float("nan")
    return TrainResult(state=state, step=step, start_step=start, losses=np.asarray(losses, np.float64),
                       best_step=best_step, best_metric=best_metric, val_metrics=val_metrics,
                       samples_per_s=throughput, stopped_early=stopped_early, out_dir=out)


def train(config: Mapping, clips_train, clips_val, out_dir: str | Path, steps: int | None = None,
          progress: bool = True, task: Task | None = None, resume: bool = True) -> TrainResult:
    """Train a motion model from its config on clips; the entry point scripts call.

    Builds the task with ``jaxfollow.models.build_task(config)`` (or uses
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
      task: a Task instead of the registry's.
      resume: continue from the latest checkpoint in ``out_dir``.
    """
    from jaxfollow.data.windows import NormStats
    from jaxfollow.training.datasets import MotionPipeline

    config = with_defaults(config)
    out = Path(out_dir)
    norm = None
    if resume and (out / ckpt_lib.CHECKPOINTS).is_dir() and any((out / ckpt_lib.CHECKPOINTS).iterdir()):
        saved_path = out / ckpt_lib.CONFIG
        if saved_path.exists():
            import yaml

            saved = yaml.safe_load(saved_path.read_text()) or {}
            diff = [k for k in diff_configs(saved, to_plain(config)) if k not in CONFIG_DEFAULT_EXCLUDE]
            if diff:
                raise ValueError(
                    f"{out} holds a run with a different config ({', '.join(diff)}); "
                    f"resume with the same config (e.g. --config {saved_path}) or train into a new --out directory"
                )
        if (out / NormStats.FILENAME).exists():
            norm = NormStats.load(out)
    if task is None:
        from jaxfollow import models

        task = models.build_task(config)
    pipeline = MotionPipeline(config, clips_train, clips_val, norm_stats=norm)
    return fit(task, pipeline, config, out, steps=steps, progress=progress, resume=resume)
