"""A training run on disk: chunks of ``make_train(config).run`` vmapped over seeds, orbax checkpoints,
resume, CSV/TensorBoard logs, the exported policy and the learning curve (thesis Fig. 3.9).

Layout of ``out``::

    out/config.yaml           the TrainConfig (a resume must use the same one)
    out/checkpoints/<it>/     the RunnerState of every seed (training.checkpoint.RunCheckpoints)
    out/metrics.csv, out/tb/  per-iteration metrics, split ``seed<i>`` (training.logging.RunLogger)
    out/policy.json, out/actor.msgpack   the policy of the seed with the best final return (follow.load_policy)
    out/seed<i>/              each seed's policy
    out/summary.json          time, env-steps/s, updates/s, final returns
    out/learning_curve.png    discounted return of the exploiting episodes, mean over seeds ± std/2

Each chunk is one jitted call; a run killed at any point resumes from the
last complete checkpoint (``train_run(..., resume=True)``) and gives the same
numbers as an uninterrupted one.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import jax
import numpy as np

from jaxfollow.config import read_yaml, save_config
from jaxfollow.follow.policies.learned import save_policy
from jaxfollow.rl.config import TrainConfig
from jaxfollow.rl.trainers import make_train
from jaxfollow.training.checkpoint import abstract_like, RunCheckpoints
from jaxfollow.training.logging import read_metrics_csv, RunLogger

__all__ = ["train_run", "plot_learning_curve", "curve_from_csv", "checkpoint_due"]

CURVE_METRIC = "exploit_disc_return"


def _seed_keys(seed: int, n: int) -> jax.Array:
    return jax.random.split(jax.random.PRNGKey(int(seed)), int(n))


def train_run(config: TrainConfig, out, seeds: int = 1, seed: int = 0, resume: bool = True, progress: bool = True,
              log=print, max_seconds: float | None = None, checkpoint_seconds: float = 30.0) -> dict:
    """Train ``seeds`` runs of ``config`` at once (vmap) into folder ``out``; returns the summary dict.

    ``max_seconds``: stop after the first chunk that ends past this wall-clock time (checkpoint,
    policy and summary are written; rerunning resumes towards ``config.iterations``).
    ``checkpoint_seconds``: a checkpoint after the first chunk, then after the first chunk that ends at
    least this long after the last one, and after the last chunk (0: after every chunk).  A checkpoint
    holds the replay buffer (about 160 MB a seed at the default size) and costs about 0.25 s on a
    2-core machine; a killed run resumes from the last one and loses at most this much work.

    Raises:
      ValueError: ``out`` holds a run of another config (resume), or ``seeds < 1``.
    """

    if int(seeds) < 1:
        raise ValueError(f"train_run: seeds must be >= 1, got {seeds}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {"config": config.to_dict(), "seeds": int(seeds), "seed": int(seed)}
    cfg_file = out / "config.yaml"
    ckpt = RunCheckpoints(out, keep=2)
    start = 0
    if ckpt.latest_step() is not None and resume:
        old = read_yaml(cfg_file) if cfg_file.exists() else None
        if old != json.loads(json.dumps(meta)):
            raise ValueError(f"train_run: {out} holds a run of another config or seed count; use another --out "
                             "or --no-resume")
        start = int(ckpt.latest_step())
    save_config(meta, cfg_file)

    t = make_train(config)
    keys = _seed_keys(seed, seeds)
    init = t.jitted("init")
    total = int(config.iterations)
    chunk = max(1, min(int(config.chunk), total))
    if start > 0:
        abstract = abstract_like(jax.eval_shape(jax.vmap(t.init), keys))
        rs, _ = ckpt.restore(abstract)
        # restored arrays are committed to a device, a fresh init's are not: uncommitted copies, so the resumed
        # run reuses the chunk a fresh run of this config compiled in this process
        rs = jax.tree_util.tree_map(lambda x: jax.numpy.asarray(np.asarray(x)), rs)
        log(f"resumed {out} at iteration {start}")
    else:
        if not resume and ckpt.latest_step() is not None:
            raise ValueError(f"train_run: {out} already holds checkpoints; remove them to start over")
        rs = init(keys)
    logger = RunLogger(out, start, total, progress=progress)
    t_train, it = 0.0, start
    t_start = time.perf_counter()
    t_saved = None
    steps0, updates0 = None, None
    try:
        while it < total:
            n = min(chunk, total - it)
            f = t.jitted("run", n)
            t0 = time.perf_counter()
            rs, m = f(rs)
            m = jax.tree_util.tree_map(np.asarray, m)
            dt = time.perf_counter() - t0
            if steps0 is None:  # the first chunk includes compilation: rates are timed from the second
                steps0, updates0, t_train = int(np.asarray(rs.env_steps).sum()), int(np.asarray(rs.updates).sum()), 0.0
            else:
                t_train += dt
            for j in range(n):
                for s in range(seeds):
                    logger.log(it + j + 1, f"seed{s}", {k: float(v[s, j]) for k, v in m.items() if np.isfinite(v[s, j])})
            it += n
            stop = max_seconds is not None and time.perf_counter() - t_start > max_seconds
            if checkpoint_due(t_saved, time.perf_counter(), checkpoint_seconds, final=it >= total or stop):
                ckpt.save_latest(it, rs, {"iteration": it})
                t_saved = time.perf_counter()
            curve = np.nanmean(m[CURVE_METRIC][:, -1]) if np.isfinite(m[CURVE_METRIC][:, -1]).any() else float("nan")
            logger.progress(n, disc_return=float(curve), level=int(np.asarray(rs.level).max()))
            if stop and it < total:
                log(f"stopped at iteration {it} of {total} after {time.perf_counter() - t_start:.0f} s (max_seconds)")
                break
    finally:
        logger.close()
    steps = int(np.asarray(rs.env_steps).sum()) - (steps0 or 0)
    updates = int(np.asarray(rs.updates).sum()) - (updates0 or 0)
    final = _final_returns(out / "metrics.csv", seeds)
    best = int(np.nanargmax(final)) if np.isfinite(final).any() else 0
    for s in range(seeds):
        params = jax.tree_util.tree_map(lambda x: x[s], rs.actor)
        save_policy(out / f"seed{s}", t.policy(params), {"variant": config.variant, "seed": s})
    save_policy(out, t.policy(jax.tree_util.tree_map(lambda x: x[best], rs.actor)),
                {"variant": config.variant, "seed": best})
    summary = {
        "variant": config.variant, "seeds": int(seeds), "iterations": it, "iterations_planned": total,
        "wall_seconds": time.perf_counter() - t_start,
        "train_seconds_after_first_chunk": t_train,
        "env_steps_per_s": steps / t_train if t_train > 0 else float("nan"),
        "updates_per_s": updates / t_train if t_train > 0 else float("nan"),
        "env_steps": int(np.asarray(rs.env_steps).sum()), "updates": int(np.asarray(rs.updates).sum()),
        "final_disc_return": [float(x) for x in final], "policy_seed": best,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    fig = plot_learning_curve(curve_from_csv(out / "metrics.csv", seeds), title=f"{config.variant} ({seeds} seeds)")
    fig.savefig(out / "learning_curve.png", dpi=90)
    return summary


def checkpoint_due(last_saved: float | None, now: float, every_s: float, final: bool) -> bool:
    """Whether :func:`train_run` saves after a chunk: the first chunk (``last_saved`` None), the last one
    (``final``), and any that ends at least ``every_s`` seconds after the last save."""
    return last_saved is None or final or now - last_saved >= every_s


def curve_from_csv(path, seeds: int, metric: str = CURVE_METRIC) -> np.ndarray:
    """``(seeds, iterations)`` values of ``metric`` from a run's metrics CSV (NaN where an iteration had none)."""

    rows = [r for r in read_metrics_csv(path) if r["metric"] == metric and r["split"].startswith("seed")]
    n = max((r["step"] for r in read_metrics_csv(path)), default=0)
    out = np.full((int(seeds), n), np.nan)
    for r in rows:
        s = int(r["split"][4:])
        if s < seeds:
            out[s, r["step"] - 1] = r["value"]
    return out


def _final_returns(path, seeds: int, window: int = 20) -> np.ndarray:
    c = curve_from_csv(path, seeds)[:, -window:]
    with np.errstate(all="ignore"):
        return np.array([np.nanmean(row) if np.isfinite(row).any() else np.nan for row in c])


def _smooth(y: np.ndarray, k: int) -> np.ndarray:
    """Running mean over ``k`` iterations, ignoring NaN."""
    out = np.full_like(y, np.nan)
    for i in range(y.shape[-1]):
        w = y[..., max(0, i - k + 1): i + 1]
        with np.errstate(all="ignore"):
            out[..., i] = np.where(np.isfinite(w).any(-1), np.nanmean(w, -1), np.nan)
    return out


def plot_learning_curve(curves, title: str = "", smooth: int = 10, labels=None):
    """Fig. 3.9: discounted return over iterations, mean over seeds with a half-std band (matplotlib ``Figure``).

    ``curves``: ``(seeds, iterations)`` or ``{label: (seeds, iterations)}`` for several variants.
    """
    from matplotlib.figure import Figure

    if not isinstance(curves, dict):
        curves = {"mean over seeds ± std/2": np.asarray(curves)}
    fig = Figure(figsize=(6, 3.5))
    ax = fig.add_subplot(1, 1, 1)
    for label, c in curves.items():
        c = _smooth(np.asarray(c, float), smooth)
        x = np.arange(1, c.shape[1] + 1)
        with np.errstate(all="ignore"):
            mu, sd = np.nanmean(c, 0), np.nanstd(c, 0)
        ax.plot(x, mu, label=f"{label} (n={c.shape[0]})")
        ax.fill_between(x, mu - sd / 2, mu + sd / 2, alpha=0.25)
    ax.set_xlabel("iteration")
    ax.set_ylabel("discounted return (exploiting agent)")
    if title:
        ax.set_title(title)
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig
