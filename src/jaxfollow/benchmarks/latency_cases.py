"""The cases of the latency suite (:mod:`benchmarks.latency`): what is timed and how.

Every case function returns :class:`benchmarks.harness.Result` rows; the
suite adds the ratios (budget, thesis, bound, plain baseline) afterwards.
Timing (:func:`measure`): :func:`benchmarks.harness.time_fn` with an
:class:`Effort`'s budget: for a jitted function the ahead-of-time compile
(``compile_s``), the first call of the compiled executable
(``first_call_s``), then timed calls of that executable, as many as fit
``budget_s`` (between ``min_repeats`` and ``max_repeats``).  For a plain
Python callable (``predict`` end to end) ``compile_s`` is ``None`` and the
first call includes whatever it compiles.

Cases:

* :func:`model_rows` — a motion model from ``jaxfollow.load_predictor(config=...,
  random_init=True, seed=0)``: ``<model>.predict`` (``Predictor.predict``:
  numpy world history ``(B, 5, 17, 3)`` m in, ``Prediction`` out),
  ``<model>.joints`` (``Predictor.joints_fn`` jitted: the same map on device arrays) and
  ``<model>.core`` (the Task's ``infer`` jitted alone on normalised
  model-frame inputs, ``n_samples`` samples); with ``plain.forward`` of the
  same size (:mod:`benchmarks.plain_flax`).  A model the registry
  (``jaxfollow.models.build_task``) does not know gives a ``missing`` row.
* :func:`planner_rows` — ``follow.planner.plan_step`` (one robot) and
  ``plan_step_batch``.
* :func:`ekf_rows` — ``follow.ekf.ekf_step`` (one person; vmapped for a batch).
* :func:`control_rows` — one follow-ahead control step: observation ->
  prediction -> goal -> optimiser -> command.  ``control.hc``: the HC policy's
  ``act`` (EKF prediction and goal) and the world's goal-mode
  ``follow.world.command`` (trajectory optimiser with the EKF prediction as
  ``person_pred``), jitted as one function.  ``control.<model>``:
  ``Predictor.predict`` on the person's joint history, its hip trajectory at
  the planner's ``ref_dt`` as ``person_pred``, then the same jitted step (two
  calls, a host round trip between); ``control.<model>.fused``: the same in
  one compiled call (:func:`fused_control`, ``Predictor.joints_fn`` inside the jit);
  ``control.<model>.policy`` (:func:`policy_rows`): the prediction-driven
  policy itself (``follow.predictive``; DMMGAN with N = 10 and the
  uncertainty-aware goal) and the same command, one compiled call.
* :func:`train_rows` — STPOTR through ``jaxfollow.models.train`` (samples/s
  of the loop, from its ``metrics.csv`` after the first, compiling, log
  interval and from ``TrainResult.samples_per_s``) and the plain Flax/optax
  step (:func:`benchmarks.plain_flax.train_step`).
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import jax
import jax.extend as jex
import jax.numpy as jnp
import numpy as np

from jaxfollow.benchmarks import harness, plain_flax
from jaxfollow.export import random_history as history

#: Samples per second of the predicted trajectory (``data.windows``: 10 Hz).
PRED_HZ = 10.0


@dataclasses.dataclass(frozen=True)
class Effort:
    """How hard each case is timed: ``budget_s`` of timed calls per case, clamped to ``[min_repeats, max_repeats]``,
    after ``warmup`` untimed calls (fewer, down to none, when they would take over a quarter of ``budget_s``; the
    call that estimates the repeat count is always a warm one)."""

    budget_s: float = 2.0
    min_repeats: int = 5
    max_repeats: int = 200
    warmup: int = 3

    def __post_init__(self):
        if not (self.budget_s > 0 and 1 <= self.min_repeats <= self.max_repeats and self.warmup >= 0):
            raise ValueError(f"Effort: need budget_s > 0, 1 <= min_repeats <= max_repeats, warmup >= 0; got {self}")


_JAXPR_TYPES = (jex.core.Jaxpr, jex.core.ClosedJaxpr)


def _eqn_flops(eqn) -> float:
    """Matmul FLOPs of one jaxpr equation, sub-jaxprs included."""
    name = eqn.primitive.name
    if name == "dot_general":
        (lc, _), _ = eqn.params["dimension_numbers"]
        lhs = eqn.invars[0].aval.shape
        return 2.0 * float(np.prod(eqn.outvars[0].aval.shape)) * float(np.prod([lhs[i] for i in lc]))
    subs = [v for v in eqn.params.values() if isinstance(v, _JAXPR_TYPES)]
    subs += [b for v in eqn.params.values() if isinstance(v, (tuple, list))
             for b in v if isinstance(b, _JAXPR_TYPES)]
    counts = [jaxpr_matmul_flops(j) for j in subs]
    if not counts:
        return 0.0
    if name == "cond":
        return max(counts)  # one branch runs
    return float(sum(counts)) * (float(eqn.params["length"]) if name == "scan" else 1.0)


def jaxpr_matmul_flops(jaxpr) -> float:
    """Matmul FLOPs (``2·M·K·N`` per ``dot_general``) of a (closed) jaxpr: scan bodies count ``length``
    times, a ``cond`` its larger branch, a ``while`` body once (its trip count is not known)."""
    jaxpr = getattr(jaxpr, "jaxpr", jaxpr)
    return float(sum(_eqn_flops(e) for e in jaxpr.eqns))


def count_matmul_flops(fn: Callable, *args) -> float | None:
    """Matmul FLOPs of one call ``fn(*args)`` from its jaxpr (:func:`jaxpr_matmul_flops`), ``None`` if it does
    not trace.  XLA's own ``cost_analysis`` counts a while loop's body once, so it undercounts the layer scans."""
    try:
        return jaxpr_matmul_flops(jax.make_jaxpr(fn)(*args))
    except Exception:  # noqa: BLE001 - a callable that does not trace (host code) has no jaxpr
        return None


def measure(fn: Callable, *args, effort: Effort = Effort(), flops: bool = False) -> tuple[harness.Timing, Any, float | None]:
    """Time ``fn(*args)`` (module docstring); returns ``(timing, executable, matmul flops per call)``.

    The flops (:func:`count_matmul_flops`, one more trace of ``fn``) only with ``flops=True`` and for a
    jitted ``fn``; else ``None``."""
    t, exe = harness.time_fn(fn, *args, warmup=effort.warmup, repeats=effort.min_repeats, budget_s=effort.budget_s,
                             max_repeats=effort.max_repeats, return_executable=True)
    return t, exe, count_matmul_flops(fn, *args) if flops and t.compile_s is not None else None


def tree_bytes(tree: Any) -> int:
    """Bytes of the arrays in a pytree."""
    return int(sum(np.asarray(x).nbytes if not hasattr(x, "nbytes") else x.nbytes for x in jax.tree_util.tree_leaves(tree)))


def tree_size(tree: Any) -> int:
    """Scalars in a pytree."""
    return int(sum(np.size(x) for x in jax.tree_util.tree_leaves(tree)))


# ----------------------------------------------------------------------------- motion models

def model_config(spec: dict) -> tuple[dict | None, str | None]:
    """``(config, None)`` for a model the registry builds, else ``(None, why it is missing)``.

    ``spec``: ``{"model": registry name, "config": shipped config file name}``.
    The config is the shipped file with ``model.name`` set to the registry
    name (a variant such as HipOnly shares DMMGAN's file), or
    ``{"model": {"name": ...}}`` with the defaults when no such file ships;
    the model is missing when ``jaxfollow.models.build_task`` raises
    ``ValueError`` for it.
    """
    from jaxfollow.configs import config_path
    from jaxfollow.models import build_task
    from jaxfollow.training.config import load_config, with_defaults

    try:
        cfg = load_config(config_path(spec["config"]))
        cfg = {**cfg, "model": {**cfg["model"], "name": spec["model"]}}
    except ValueError:
        cfg = with_defaults({"model": {"name": spec["model"]}})
    try:
        build_task(cfg)
    except ValueError as e:
        return None, f"models.build_task: {e}"
    return cfg, None


def load(cfg: dict):
    """``jaxfollow.load_predictor(config=cfg, random_init=True, seed=0)``."""
    import jaxfollow

    return jaxfollow.load_predictor(config=cfg, random_init=True, seed=0)


def core_fn(predictor, n_samples: int):
    """``(jitted (variables, traj_past, pose_past) -> (traj, pose), variables)``: the Task's inference alone."""
    task, key = predictor.task, jax.random.PRNGKey(0)
    if hasattr(task, "infer"):
        return jax.jit(lambda v, t, p: task.infer(v, t, p, key, n_samples)), predictor.inference_variables
    variables = {"params": predictor.params, "batch_stats": predictor.batch_stats}
    return jax.jit(lambda v, t, p: task.predict(v["params"], v["batch_stats"], t, p)), variables


def onnx_predictor(pred):
    """``pred`` exported to ONNX and loaded in onnxruntime (:mod:`jaxfollow.export`; a temporary file), or
    ``None`` for a sampling model or where jax2onnx / onnxruntime are not installed."""
    from jaxfollow import export

    if pred.max_samples != 1 or export.available() is not None:
        return None
    with tempfile.TemporaryDirectory() as d:
        return export.load_onnx(export.export_onnx(pred, Path(d) / "model.onnx"))


def model_rows(label: str, spec: dict, batches, effort: Effort, predictor=None) -> tuple[list[harness.Result], Any]:
    """Rows ``<label>.core``, ``<label>.joints``, ``<label>.predict``, ``<label>.onnx`` and ``plain.forward`` per
    batch, or one ``<label>.core`` ``missing`` row.

    ``joints``: :meth:`jaxfollow.predictor.Predictor.joints_fn` jitted (world
    history -> world joints, device arrays; what a jitted control step runs);
    ``predict``: ``Predictor.predict`` (numpy in and out, the history checked);
    ``onnx``: the same model exported and run by onnxruntime (:func:`onnx_predictor`; deterministic
    models, where ``jaxfollow[export]`` is installed).

    Returns the rows and the predictor (``None`` when missing), for :func:`control_rows`.
    """
    cfg, why = (predictor.config, None) if predictor is not None else model_config(spec)
    n = spec.get("n_samples") or int(((cfg or {}).get("model") or {}).get("n_samples", 1))
    base = {"model": label, "group": label, "config": spec["config"], "n_samples": int(n)}
    if cfg is None:
        return [harness.Result(f"{label}.core", {**base, "batch": 1, "status": "missing"}, {"reason": why})], None
    pred = load(cfg) if predictor is None else predictor
    core, variables = core_fn(pred, base["n_samples"])
    weights = variables.get("params", variables) if isinstance(variables, dict) else variables
    n_params, w_bytes = tree_size(weights), tree_bytes(variables)
    pcfg = plain_flax.PlainConfig.from_config(cfg) if cfg["model"].get("name") == "stpotr" else None
    plain_params = plain_flax.init(pcfg, jax.random.PRNGKey(0)) if pcfg else None
    plain_fwd = plain_flax.forward(pcfg) if pcfg else None
    rows, onnx = [], onnx_predictor(pred)
    for b in batches:
        common = {**base, "batch": int(b), "status": "ok"}
        traj, pose = plain_flax.example_inputs(plain_flax.PlainConfig(past=pred.past_len), b)
        t, _, flops = measure(core, variables, traj, pose, effort=effort, flops=True)
        info = {"params_count": n_params, "weight_bytes": w_bytes, "flops": flops}  # predict runs the same model
        rows.append(harness.Result(f"{label}.core", dict(common), dict(info), t))
        h = history(b, pred.past_len)
        joints = jax.jit(lambda v, h, k, pred=pred: pred.joints_fn(v, h, k, base["n_samples"]))
        t, _, _ = measure(joints, pred.inference_variables, jnp.asarray(h), jax.random.PRNGKey(0), effort=effort)
        rows.append(harness.Result(f"{label}.joints", dict(common), dict(info), t))
        t, _, _ = measure(pred.predict, h, effort=effort)
        rows.append(harness.Result(f"{label}.predict", dict(common), dict(info), t))
        if onnx is not None:
            t, _, _ = measure(onnx.predict, h, effort=effort)
            rows.append(harness.Result(f"{label}.onnx", dict(common), dict(info), t))
        if plain_fwd is not None:
            t, _, flops = measure(plain_fwd, plain_params, traj, pose, effort=effort, flops=True)
            rows.append(harness.Result("plain.forward", {**common, "model": f"plain({label})"},
                                       {"params_count": plain_flax.param_count(plain_params),
                                        "weight_bytes": tree_bytes(plain_params), "flops": flops}, t))
    return rows, pred


# ----------------------------------------------------------------------------- follow-ahead pieces

def planner_rows(batches, effort: Effort) -> list[harness.Result]:
    """``planner.plan_step`` (batch 1) and ``planner.plan_step_batch`` (each batch) on random problems."""
    from jaxfollow.benchmarks.planner_speed import problems
    from jaxfollow.follow.planner import PlannerParams, plan_init_batch, plan_step, plan_step_batch

    p = PlannerParams()
    info = {"group": "planner", "status": "ok", "n_poses": p.n_poses, "iterations": p.iterations}
    rows = []
    pose, vel, goal, person, pvel = problems(1)
    plan = jax.tree_util.tree_map(lambda a: a[0], plan_init_batch(pose, goal, p, person_xy=person))
    one = jax.jit(lambda pl, *a: plan_step(pl, *a, p))
    t, _, _ = measure(one, plan, pose[0], vel[0], goal[0], person[0], pvel[0], effort=effort)
    rows.append(harness.Result("planner.plan_step", {**info, "batch": 1}, {}, t))
    many = jax.jit(lambda pl, *a: plan_step_batch(pl, *a, p))
    for b in batches:
        pose, vel, goal, person, pvel = problems(b)
        plan = plan_init_batch(pose, goal, p, person_xy=person)
        t, _, _ = measure(many, plan, pose, vel, goal, person, pvel, effort=effort)
        rows.append(harness.Result("planner.plan_step_batch", {**info, "batch": int(b)}, {}, t))
    return rows


def ekf_rows(batches, effort: Effort) -> list[harness.Result]:
    """``ekf.ekf_step`` (predict + position and heading update, dt = 0.2 s); vmapped for a batch."""
    from jaxfollow.follow.policies import ekf

    ep = ekf.EKFParams()
    rows = []
    for b in batches:
        k1, k2 = jax.random.split(jax.random.PRNGKey(b))
        xy = jax.random.normal(k1, (b, 2), jnp.float32)
        head = jax.random.uniform(k2, (b,), jnp.float32, -3.0, 3.0)
        state = jax.vmap(lambda p, h: ekf.ekf_init(p, h, ep))(xy, head)
        z = xy + 0.05
        if b == 1:
            fn = jax.jit(lambda s, z, h: ekf.ekf_step(s, z, 0.2, ep, h))
            args = (jax.tree_util.tree_map(lambda a: a[0], state), z[0], head[0])
        else:
            fn = jax.jit(jax.vmap(lambda s, z, h: ekf.ekf_step(s, z, 0.2, ep, h)))
            args = (state, z, head)
        t, _, _ = measure(fn, *args, effort=effort)
        rows.append(harness.Result("ekf.ekf_step", {"group": "ekf", "status": "ok", "batch": int(b)}, {}, t))
    return rows


def _control_setup(b: int):
    """World states (goal mode, trajectory optimiser), HC policy states and the jitted step for ``b`` episodes."""
    from jaxfollow.follow import world
    from jaxfollow.follow.policies import hc_policy

    cfg = world.EnvConfig(action="goal", goal_controller="planner")
    policy = hc_policy()
    keys = jax.random.split(jax.random.PRNGKey(1), 2 * b)
    sc = jax.vmap(lambda k: world.sample_scenario(k, cfg))(keys[:b])
    ws = world.reset_batch(keys[b:], sc, cfg)
    ps = jax.vmap(lambda k, o: policy.init_state(k, o))(keys[:b], ws.obs)

    def step(ws, ps, key, person_pred=None):
        action, ps = policy.act(policy.params, ps, ws.obs, key)
        cmd, plan = world.command(ws, action, cfg, ps.pred if person_pred is None else person_pred)
        return cmd, plan, ps

    return cfg, ws, ps, step


def control_rows(batches, effort: Effort, predictors: dict | None = None) -> list[harness.Result]:
    """``control.hc`` per batch and ``control.<model>`` at batch 1 for each ``predictors`` entry (module docstring)."""
    rows = []
    key = jax.random.PRNGKey(2)
    for b in batches:
        cfg, ws, ps, step = _control_setup(b)
        one = b == 1
        sel = (lambda a: a[0]) if one else (lambda a: a)
        ws1, ps1 = jax.tree_util.tree_map(sel, ws), jax.tree_util.tree_map(sel, ps)
        fn = jax.jit(step) if one else jax.jit(jax.vmap(step, in_axes=(0, 0, None)))
        t, _, _ = measure(fn, ws1, ps1, key, effort=effort)
        rows.append(harness.Result("control.hc", {"group": "control", "model": "ekf", "status": "ok", "batch": int(b)}, {}, t))
    cfg, ws, ps, step = _control_setup(1)
    ws1, ps1 = jax.tree_util.tree_map(lambda a: a[0], ws), jax.tree_util.tree_map(lambda a: a[0], ps)
    stride = max(1, int(round(cfg.planner_params().ref_dt * PRED_HZ)))
    fn = jax.jit(step)
    for label, pred in (predictors or {}).items():
        h = history(1, pred.past_len)

        def full(h, ws=ws1, ps=ps1, pred=pred):
            traj = pred.predict(h).trajectory[0]  # (F, 3) world m, 0.1 s apart
            person_pred = jnp.asarray(traj[stride - 1::stride, :2])
            return fn(ws, ps, key, person_pred)

        t, _, _ = measure(full, h, effort=effort)
        rows.append(harness.Result(f"control.{label}", {"group": "control", "model": label, "status": "ok", "batch": 1}, {}, t))
        fused = jax.jit(lambda v, h, ws, ps, key, pred=pred: fused_control(pred, step, stride, v, h, ws, ps, key))
        t, _, _ = measure(fused, pred.inference_variables, jnp.asarray(h), ws1, ps1, key, effort=effort)
        rows.append(harness.Result(f"control.{label}.fused", {"group": "control", "model": label, "status": "ok", "batch": 1},
                                   {}, t))
    return rows


def policy_rows(predictors: dict, effort: Effort) -> list[harness.Result]:
    """``control.<label>.policy`` at batch 1: the prediction-driven policy's whole control step (thesis §3.3.1).

    ``follow.predictive.prediction_policy`` of each predictor (a diverse model
    draws ``min(N, 10)`` futures and takes the uncertainty-aware ``choice="worst"``
    goal) — its ``act`` (body history -> prediction -> goal) and the
    world's goal-mode ``follow.world.command`` (trajectory optimiser with the
    predicted hips) — as one jitted call with the weights as an argument.
    """
    from jaxfollow.follow import world
    from jaxfollow.follow.policies.predictive import prediction_policy

    cfg = world.EnvConfig(action="goal", goal_controller="planner")
    k1, k2, key = jax.random.split(jax.random.PRNGKey(3), 3)
    ws = world.reset(k1, world.sample_scenario(k2, cfg), cfg)
    joints = jnp.asarray(history(1, 1)[0, 0]) + jnp.concatenate([ws.obs.person_xy, jnp.zeros(1)]) - 1.0
    ws = ws.replace(obs=ws.obs.replace(person_joints=joints))  # a body where the person stands
    rows = []
    for label, pred in predictors.items():
        n = 1 if pred.max_samples == 1 else min(int(pred.max_samples or 10), 10)
        policy = prediction_policy(pred, n_samples=n, choice="worst" if n > 1 else "mean")
        ps = policy.init_state(key, ws.obs)

        def step(params, ws, ps, key, policy=policy):
            action, ps = policy.act(params, ps, ws.obs, key)
            cmd, plan = world.command(ws, action, cfg)
            return cmd, plan, ps

        t, _, _ = measure(jax.jit(step), policy.params, ws, ps, key, effort=effort)
        rows.append(harness.Result(f"control.{label}.policy", {"group": "control", "model": label, "status": "ok",
                                                               "batch": 1, "n_samples": n}, {}, t))
    return rows


def fused_control(pred, step: Callable, stride: int, variables, history, ws, ps, key):
    """One follow-ahead control step in one traceable function (thesis §2.3.2.6: observation -> command).

    ``history (1, P, 17, 3)`` world m -> :meth:`jaxfollow.predictor.Predictor.joints_fn`
    -> the hip path every ``stride`` frames (``(F / stride, 2)`` m, the
    planner's ``ref_dt``) as ``person_pred`` -> ``step(ws, ps, key, person_pred)``
    (policy goal, trajectory optimiser, command).  Jit it with the weights as an argument.
    """
    joints = pred.joints_fn(variables, history, key, 1)  # (1, 1, F, 17, 3)
    person_pred = joints[0, 0, stride - 1::stride, 0, :2]  # the hip (joint 0), 0.1 s * stride apart
    return step(ws, ps, key, person_pred)


# ----------------------------------------------------------------------------- training

def train_rows(label: str, cfg: dict, batch: int, steps: int, log_every: int, effort: Effort) -> list[harness.Result]:
    """``train.<label>`` through ``jaxfollow.models.train``, ``train.<label>.step`` (its jitted
    ``Task.train_step`` alone on one prepared batch) and ``train.plain`` (the plain Flax/optax step), batch ``batch``.

    The loop runs ``steps`` steps on synthetic clips without validation, logging
    every ``log_every`` steps; ``samples_per_s`` is the mean of the logged
    ``samples_per_s`` after the first log (which includes the compile), and
    ``loop_samples_per_s`` the loop's own figure (first step excluded,
    the final checkpoint included).  The two step rows also have ``matmul_kernel_frac``
    (:func:`matmul_kernel_share` of the jitted step): the share of the step's
    kernel time in matmul kernels; :func:`jaxfollow.benchmarks.latency.add_train_ratios`
    turns it into the rate the step would reach with its other kernels gone.
    """
    from jaxfollow import data, models
    from jaxfollow.training.logging import CSV_NAME, read_metrics_csv

    if steps < 2 * log_every:
        raise ValueError(f"train_rows: steps ({steps}) must be >= 2 * log_every ({log_every}) for a log after the compile")
    big = 10 ** 9
    warm = min(int(cfg["optim"].get("warmup_steps", 0)), steps // 2)  # a short run: the schedule's shape costs nothing
    run_cfg = {**cfg, "train": {**cfg["train"], "batch_size": int(batch), "steps": int(steps), "log_every": int(log_every),
                                "eval_every": big, "checkpoint_every": big},
               "optim": {**cfg["optim"], "warmup_steps": warm}}
    clips = data.synthetic(n_clips=4, seconds=20.0, seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = models.train(run_cfg, clips, [], tmp, steps=steps, progress=False)
        wall = time.perf_counter() - t0
        logged = [r for r in read_metrics_csv(f"{tmp}/{CSV_NAME}") if r["split"] == "train" and r["metric"] == "samples_per_s"]
    steady = [r["value"] for r in sorted(logged, key=lambda r: r["step"])[1:]]
    common = {"group": "train", "batch": int(batch), "status": "ok"}
    sps = float(np.mean(steady)) if steady else None
    task, state, example, key = _train_step_inputs(run_cfg, clips)
    flops = count_matmul_flops(task.train_step, state, example, key)
    jstep = jax.jit(task.train_step)
    t, _, _ = measure(jstep, state, example, key, effort=effort)
    share = matmul_kernel_share(jstep, state, example, key)
    del state
    rows = [harness.Result(f"train.{label}", {**common, "model": label, "steps": int(steps)},
                           {"samples_per_s": sps, "loop_samples_per_s": res.samples_per_s, "run_wall_s": wall,
                            **_flop_rate(flops, sps, batch)}),
            harness.Result(f"train.{label}.step", {**common, "model": label},
                           {"samples_per_s": batch / t.p50_s, "matmul_kernel_frac": share,
                            **_flop_rate(flops, batch / t.p50_s, batch)}, t)]
    pcfg = plain_flax.PlainConfig.from_config(cfg)
    step, tx = plain_flax.train_step(pcfg)
    params = plain_flax.init(pcfg, jax.random.PRNGKey(0))
    opt = tx.init(params)
    traj, pose = plain_flax.example_inputs(pcfg, batch)
    ft, fp = jnp.repeat(traj[:, -1:], pcfg.future, 1), jnp.repeat(pose[:, -1:], pcfg.future, 1)
    t, _, pflops = measure(step, params, opt, traj, pose, ft, fp, effort=effort, flops=True)
    rows.append(harness.Result("train.plain", {**common, "model": f"plain({label})"},
                               {"samples_per_s": batch / t.p50_s, **_flop_rate(pflops, batch / t.p50_s, batch),
                                "matmul_kernel_frac": matmul_kernel_share(step, params, opt, traj, pose, ft, fp)}, t))
    return rows


def _train_step_inputs(cfg: dict, clips):
    """``(task, state, batch, key)`` for one ``Task.train_step`` of ``cfg`` at its batch size (state initialised)."""
    from jaxfollow import models
    from jaxfollow.training.datasets import MotionPipeline

    task = models.build_task(cfg)
    pipe = MotionPipeline(cfg, clips, [])
    batch = pipe.prepare_eval(pipe.example())
    key = jax.random.PRNGKey(0)
    return task, task.init(key, batch), batch, key


#: XLA:CPU kernel names of matrix products: YNNPACK/oneDNN fusions, dots and convolutions (the names the profiler shows)
MATMUL_KERNELS = ("ynn_fusion", "onednn", "dot", "convolution")


def matmul_kernel_share(fn: Callable, *args) -> float | None:
    """Share of ``fn(*args)``'s kernel time (:func:`harness.kernel_profile`, summed over threads) in the kernels
    :data:`MATMUL_KERNELS` names; ``None`` when the trace shows no kernels."""
    prof = harness.kernel_profile(fn, *args, reps=2)
    total = sum(ns for _, ns in prof)
    if total <= 0:
        return None
    return sum(ns for name, ns in prof if name.startswith(MATMUL_KERNELS)) / total


def _flop_rate(flops: float | None, samples_per_s: float | None, batch: int) -> dict:
    """``gflop_per_step`` and the achieved ``gflop_per_s`` (empty without a count or a rate)."""
    if flops is None:
        return {}
    out = {"gflop_per_step": flops / 1e9}
    if samples_per_s:
        out["gflop_per_s"] = flops / 1e9 * samples_per_s / batch
    return out


__all__ = ["Effort", "measure", "tree_bytes", "tree_size", "model_config", "load", "core_fn", "history", "model_rows",
           "planner_rows", "ekf_rows", "control_rows", "fused_control", "train_rows", "matmul_kernel_share", "MATMUL_KERNELS", "PRED_HZ"]
