"""The one supervised training loop every motion model uses (:func:`fit`).

The loop knows nothing about any model.  A model supplies a *Task*
(:class:`jaxfollow.training.task.Task`: ``init`` with its own optimisers,
``train_step``, ``eval_step``, ``select_metric``, ``inference_params``;
DESIGN.md "Two seams"), the data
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
from typing import Any, Callable, Mapping, Protocol, Sequence

import jax
import numpy as np

from jaxfollow.training import checkpoint as ckpt_lib, sharding as shd
from jaxfollow.training.config import load_config, save_config, to_plain
from jaxfollow.training.datasets import load_data
from jaxfollow.training.logging import RunLogger
from jaxfollow.training.task import select_metric, Task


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

    def summary(self) -> dict:
        """The run in one JSON-able dict (what the training scripts print)."""
        return {"out": str(self.out_dir), "step": self.step, "resumed_from": self.start_step,
                "final_loss": float(self.losses[-1]) if len(self.losses) else None,
                "best_step": self.best_step, "best_val": self.best_metric,
                "samples_per_s": self.samples_per_s, "stopped_early": self.stopped_early}


@dataclasses.dataclass
class Selection:
    """Validation-based model selection (lower ``metric`` is better), checkpointed in ``meta``."""

    metric: str
    patience: int | None = None
    best_metric: float | None = None
    best_step: int | None = None
    evals_since_best: int = 0
    stopped_early: bool = False

    def update(self, step: int, val_metrics: Mapping[str, float]) -> bool:
        """Record an evaluation; ``True`` when it is the best so far (strictly lower)."""
        if self.metric not in val_metrics:
            raise ValueError(f"select_metric {self.metric!r} (the Task's, else train.select_metric) is not among the eval metrics {sorted(val_metrics)}")
        v = val_metrics[self.metric]
        improved = math.isfinite(v) and (self.best_metric is None or v < self.best_metric)
        if improved:
            self.best_metric, self.best_step, self.evals_since_best = v, step, 0
        else:
            self.evals_since_best += 1
        if self.patience and self.evals_since_best >= int(self.patience):
            self.stopped_early = True
        return improved

    def restore(self, meta: Mapping) -> None:
        """Take the bookkeeping of a checkpoint's ``meta``."""
        self.best_metric, self.best_step = meta.get("best_metric"), meta.get("best_step")
        self.evals_since_best = int(meta.get("evals_since_best", 0))
        self.stopped_early = bool(meta.get("stopped_early", False))

    def meta(self) -> dict:
        return {"best_metric": self.best_metric, "best_step": self.best_step,
                "evals_since_best": self.evals_since_best, "select_metric": self.metric,
                "stopped_early": self.stopped_early}


@dataclasses.dataclass(frozen=True)
class _Schedule:
    """When the loop logs, evaluates and checkpoints (every ``n`` steps and at the last step)."""

    total: int
    log_every: int
    eval_every: int
    ckpt_every: int
    evaluate: bool

    def log(self, done: int) -> bool:
        return done % self.log_every == 0 or done == self.total

    def eval(self, done: int) -> bool:
        return self.evaluate and (done % self.eval_every == 0 or done == self.total)

    def ckpt(self, done: int) -> bool:
        return done % self.ckpt_every == 0 or done == self.total

    def boundary(self, done: int) -> bool:
        """Host sync points: the only steps whose losses are read back before the next step runs."""
        return self.log(done) or self.eval(done) or self.ckpt(done)


def _key_data(key: jax.Array) -> list[int]:
    return np.asarray(jax.random.key_data(key) if jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key) else key).astype(np.int64).tolist()


def _mean_metrics(ms: list[dict]) -> dict[str, float]:
    if not ms:
        return {}
    keys = [k for k in ms[0] if np.ndim(ms[0][k]) == 0]
    return {k: float(np.mean([float(m[k]) for m in ms])) for k in keys}


class _Run:
    """One call of :func:`fit`: the compiled steps, the state and the bookkeeping."""

    def __init__(self, task: Task, pipeline: Pipeline, config: dict, out: Path, total: int, progress: bool, resume: bool):
        t = config["train"]
        self.task, self.pipeline, self.config, self.out = task, pipeline, config, out
        self.seed = int(t.get("seed", 0))
        self.mesh = shd.make_mesh()
        shd.check_batch_size(pipeline.batch_size, self.mesh)
        self.rep = shd.replicated(self.mesh)
        self.root = jax.random.PRNGKey(self.seed)
        init_key, self.step_root, self.eval_key = jax.random.split(self.root, 3)
        init_fn = jax.jit(lambda k, hb: task.init(k, pipeline.prepare_eval(hb)), out_shardings=self.rep)
        self.state = init_fn(init_key, pipeline.example())
        self.sel = Selection(select_metric(task, config), t.get("early_stop_patience"))
        out.mkdir(parents=True, exist_ok=True)
        self.ckpts = ckpt_lib.RunCheckpoints(out, keep=int(t.get("keep", 3)))
        self.start = self._resume() if resume else 0
        if self.sel.stopped_early:
            total = self.start  # the run ended by early stopping; a rerun trains no further
        self.val = list(pipeline.val_batches())
        self.when = _Schedule(total, max(1, int(t.get("log_every", 50))), max(1, int(t.get("eval_every", 1000))),
                              max(1, int(t.get("checkpoint_every", 1000))), bool(self.val))
        save_config(config, out / ckpt_lib.CONFIG)
        pipeline.save(out)
        self.train_fn, self.eval_fn = self._compile()
        self.logger = RunLogger(out, self.start, total, progress)
        self.step = self.shown = self.start
        self.losses: list[float] = []
        self.window: list[dict] = []       # host metrics since the last log
        self.pending: list[tuple[int, Any]] = []  # (step, device metrics) not yet read back
        self.synced = self.start           # last step whose loss was checked
        self.val_metrics: dict = {}
        self.t_first, self.n_timed = None, 0
        self.t_interval, self.n_interval, self.sps = time.perf_counter(), 0, float("nan")

    # -- resume ---------------------------------------------------------------
    def _resume(self) -> int:
        """Restore the latest checkpoint's state and selection; its step (0 without one)."""
        if self.ckpts.latest_step() is None:
            return 0
        self.state, meta = self.ckpts.restore(ckpt_lib.abstract_like(self.state, self.rep))
        self.sel.restore(meta)
        return int(meta["step"])

    # -- step -------------------------------------------------------------------
    def _compile(self):
        task, pipeline, eval_key = self.task, self.pipeline, self.eval_key
        donate = (0,) if jax.default_backend() != "cpu" else ()

        def _train(state, host_batch, key):
            k_prep, k_model = jax.random.split(key)
            return task.train_step(state, pipeline.prepare(host_batch, k_prep), k_model)

        def _eval(state, host_batch):
            return task.eval_step(state, pipeline.prepare_eval(host_batch), eval_key)

        train_fn = shd.jit_sharded(_train, self.mesh, batch_argnums=(1,), n_args=3, n_out=2, donate_argnums=donate)
        eval_fn = shd.jit_sharded(_eval, self.mesh, batch_argnums=(1,), n_args=2)
        return train_fn, eval_fn

    def train_step(self, s: int) -> None:
        """Run step ``s`` (batch ``s``, key ``fold_in(step_root, s)``); its metrics stay on the device."""
        hb = shd.shard_batch(self.pipeline.host_batch(s), self.mesh)
        self.state, metrics = self.train_fn(self.state, hb, jax.random.fold_in(self.step_root, s))
        self.step = s + 1
        self.pending.append((self.step, metrics))
        self.n_interval += 1

    def sync(self) -> None:
        """Read back the pending metrics; ``NonFiniteLossError`` at the first NaN/inf loss among them."""
        if not self.pending:
            return
        first = self.synced + 1
        host = jax.device_get([m for _, m in self.pending])
        steps = [done for done, _ in self.pending]
        self.pending = []
        for done, m in zip(steps, host):
            loss = float(m["loss"])
            if not math.isfinite(loss):
                self._non_finite(done, loss, first, steps[-1])
            self.losses.append(loss)
            self.window.append(m)
        self.synced = steps[-1]
        now = time.perf_counter()
        if self.t_first is None:
            self.t_first, self.n_timed = now, len(steps) - 1  # the first step compiles; time from here
        else:
            self.n_timed += len(steps)

    def _non_finite(self, done: int, loss: float, first: int, last: int):
        good = self.ckpts.latest_step()
        where = f"step {good} in {self.out / ckpt_lib.CHECKPOINTS}" if good is not None else "none (no checkpoint was written yet)"
        checked = f" (the first non-finite loss of steps {first}-{last}, read back together)" if last > first else ""
        msg = (f"training stopped: loss is {loss} at step {done}{checked}. The last good checkpoint is {where}"
               f"; nothing after it was saved. Lower optim.lr (now {self.config['optim'].get('lr')}), "
               f"check the data for NaN/inf, or keep optim.clip_norm small.")
        self.logger.log(done, "train", {"loss": loss})
        self.logger.message(msg)
        raise NonFiniteLossError(msg)

    # -- log ------------------------------------------------------------------
    def log(self, done: int) -> None:
        now = time.perf_counter()
        if self.when.log(done):
            dt = now - self.t_interval
            self.sps = self.pipeline.batch_size * self.n_interval / dt if dt > 0 else float("nan")
            self.logger.log(done, "train", {**_mean_metrics(self.window), "samples_per_s": self.sps})
            self.window, self.t_interval, self.n_interval = [], now, 0
        self.logger.progress(done - self.shown, loss=self.losses[-1], samples_s=self.sps)
        self.shown = done

    # -- evaluate / select ------------------------------------------------------
    def evaluate(self, done: int) -> None:
        """Validation metrics; the best checkpoint when ``select_metric`` improved."""
        outs = [self.eval_fn(self.state, shd.shard_batch(b, self.mesh)) for b in self.val]
        self.val_metrics = _mean_metrics(jax.device_get(outs))
        self.logger.log(done, "val", self.val_metrics)
        if self.sel.update(done, self.val_metrics):
            self._save(self.ckpts.save_best, done)

    def checkpoint(self, done: int) -> None:
        self._save(self.ckpts.save_latest, done)

    def _save(self, save, done: int) -> None:
        meta = to_plain({"step": int(done), "seed": self.seed, "key": _key_data(self.root), **self.sel.meta()})
        save(done, self.state, meta, inference=self.task.inference_params(self.state))

    # -- the loop -----------------------------------------------------------------
    def run(self) -> TrainResult:
        total = self.when.total
        if self.start >= total:
            self.logger.message(f"already trained to step {self.start} >= {total} steps in {self.out}; nothing to do")
        try:
            for s in range(self.start, total):
                self.train_step(s)
                done = s + 1
                if s == self.start or self.when.boundary(done):
                    self.sync()  # the first step too: compile time stays out of the throughput
                if not self.when.boundary(done):
                    continue
                self.log(done)
                if self.when.eval(done):
                    self.evaluate(done)
                if self.when.ckpt(done) or self.sel.stopped_early:
                    self.checkpoint(done)
                if self.sel.stopped_early:
                    self.logger.message(f"early stopping at step {done}: {self.sel.evals_since_best} evaluations "
                                        f"without a better val {self.sel.metric}")
                    break
        finally:
            self.logger.close()
            self.ckpts.close()
        elapsed = (time.perf_counter() - self.t_first) if self.t_first is not None else 0.0
        throughput = self.pipeline.batch_size * self.n_timed / elapsed if self.n_timed and elapsed > 0 else float("nan")
        return TrainResult(state=self.state, step=self.step, start_step=self.start,
                           losses=np.asarray(self.losses, np.float64), best_step=self.sel.best_step,
                           best_metric=self.sel.best_metric, val_metrics=self.val_metrics,
                           samples_per_s=throughput, stopped_early=self.sel.stopped_early, out_dir=self.out)


def fit(task: Task, pipeline: Pipeline, config: Mapping, out_dir: str | Path, steps: int | None = None,
        progress: bool = True, resume: bool = True) -> TrainResult:
    """Train ``task`` on ``pipeline`` into ``out_dir`` (model-agnostic core of :func:`train`).

    The Task builds its own optimiser(s) in ``task.init`` and names the
    validation metric that selects the best checkpoint (``task.select_metric``,
    else ``train.select_metric``).  Config keys read (section ``train``):
    ``steps``, ``batch_size`` (via the pipeline), ``seed``, ``log_every``,
    ``eval_every``, ``checkpoint_every``, ``keep``, ``early_stop_patience``.

    Losses are read back from the device only at log, evaluation and
    checkpoint steps (and after the first step); a NaN/inf loss among them
    stops the run before anything of those steps is saved.

    Raises:
      NonFiniteLossError: a NaN/inf training loss (the last good checkpoint stays).
      ValueError: batch size not divisible by the device count, bad config.
    """
    config = dict(config)
    total = int(config["train"]["steps"] if steps is None else steps)
    if total < 1:
        raise ValueError(f"steps must be >= 1, got {total}")
    config["train"] = {**(config.get("train") or {}), "steps": total}  # the run folder's config.yaml records the steps trained
    return _Run(task, pipeline, config, Path(out_dir), total, progress, resume).run()


def run_training(train_fn: Callable[..., TrainResult], config: Any, overrides: Sequence[str], data: Sequence[str],
                 out: str, steps: int | None = None, progress: bool = True) -> int:
    """A training script's exit status: load ``config`` (a YAML path, with ``overrides``) and the
    ``data`` sources, print the splits, run ``train_fn(config, train, val, out, steps=, progress=)``
    and print its :meth:`TrainResult.summary` as one JSON line.

    Exit 0 on success; 1 when the loss became NaN/inf (:class:`NonFiniteLossError`: the last good
    checkpoint is kept); 2 on bad input (``ValueError`` or a missing file); the error goes to stderr.
    """
    import json
    import sys


    try:
        cfg = load_config(config, list(overrides))
        splits = load_data(list(data), cfg)
        print(splits.describe(), file=sys.stderr)
        res = train_fn(cfg, splits.train, splits.val, out, steps=steps, progress=progress)
    except NonFiniteLossError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(res.summary()))
    return 0
