"""STPOTR model and task (thesis §2.3): shapes, residual, determinism, training, deep supervision."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from jaxfollow.data.windows import WindowBatch
from jaxfollow.models import build_task
from jaxfollow.models import layers as L
from jaxfollow.models.stpotr import STPOTRConfig, STPOTRTask, param_count, stpotr_loss
from jaxfollow.training.task import Task, TrainState

P, F = 5, 20
# LLVM optimisation dominates XLA:CPU compile time of these graphs; the tiny
# test models run fine without it (a per-function option, no global state).
FAST_COMPILE = {"xla_backend_optimization_level": 0}


def jit(f):
    return jax.jit(f, compiler_options=FAST_COMPILE)


#: the Task builds its optimiser from the config: AdamW 3e-3, no warm-up, no clipping
OPTIM = {"lr": 3e-3, "weight_decay": 1e-5, "warmup_steps": 0, "clip_norm": None}


def tiny_config(**model) -> dict:
    m = dict(name="stpotr", d_pose=16, d_traj=8, gcn_hidden=16, layers=2, heads=2, ffn=32, dropout=0.1)
    m.update(model)
    return {"model": m, "data": {"past": P, "future": F}, "optim": dict(OPTIM)}


def random_batch(key, b: int = 4) -> WindowBatch:
    ks = jax.random.split(key, 4)
    return WindowBatch(
        traj_past=jax.random.normal(ks[0], (b, P, 3)),
        pose_past=jax.random.normal(ks[1], (b, P, 16, 3)),
        traj_future=jax.random.normal(ks[2], (b, F, 3)),
        pose_future=jax.random.normal(ks[3], (b, F, 16, 3)),
        origin=jnp.zeros((b, 3)),
    )


def sinusoid_batch(b: int = 8) -> WindowBatch:
    """Smooth, learnable motion: each window a sinusoid with its own phase.

    The future follows from the past (phase and speed are visible in the 5
    observed frames), so a model can fit it well beyond the last-frame
    residual.
    """
    rng = np.random.default_rng(0)
    t = np.arange(P + F, dtype=np.float32)[None, :, None] * 0.25
    phase = rng.uniform(0, 2 * np.pi, (b, 1, 1)).astype(np.float32)
    joint_phase = np.linspace(0, np.pi, 16, dtype=np.float32)[None, None, :]
    pose = np.sin(t + phase + joint_phase)[..., None] * np.array([1.0, 0.5, -0.5], np.float32)  # (b, T, 16, 3)
    speed = rng.uniform(0.5, 1.5, (b, 1, 1)).astype(np.float32)
    x = speed * (t - t[:, P - 1 : P]) * 0.5
    y = np.sin(t + phase) * 0.3
    traj = np.concatenate([x, y, np.zeros_like(y)], -1)  # (b, T, 3)
    return WindowBatch(
        traj_past=jnp.asarray(traj[:, :P]),
        pose_past=jnp.asarray(pose[:, :P]),
        traj_future=jnp.asarray(traj[:, P:]),
        pose_future=jnp.asarray(pose[:, P:]),
        origin=jnp.zeros((b, 3)),
    )


@pytest.fixture(scope="module")
def task() -> STPOTRTask:
    return build_task(tiny_config())


@pytest.fixture(scope="module")
def state(task) -> TrainState:
    return jit(task.init)(jax.random.PRNGKey(0), random_batch(jax.random.PRNGKey(1)))


@pytest.fixture(scope="module")
def apply_eval(task):
    return jit(lambda params, stats, tp, pp: task.apply(params, stats, tp, pp))


@pytest.fixture(scope="module")
def apply_train(task):
    return jit(lambda params, stats, tp, pp, key: task.apply(params, stats, tp, pp, train=True, key=key))


@pytest.fixture(scope="module")
def eval_step(task):
    return jit(task.eval_step)


@pytest.fixture(scope="module")
def predict(task):
    return jit(task.predict)


# -- config ---------------------------------------------------------------


def test_build_task_and_protocol(task):
    assert isinstance(task, STPOTRTask)
    assert isinstance(task, Task)
    with pytest.raises(ValueError, match="unknown model name"):
        build_task({"model": {"name": "nope"}})
    with pytest.raises(ValueError, match="name"):
        build_task({"model": {"d_pose": 4}})


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"shared_attention": "traj"}, "shared_attention"),
        ({"norm": "middle"}, "norm"),
        ({"d_pose": 15}, "divisible"),
        ({"dropout": 1.5}, "dropout"),
        ({"end_attention": "yes"}, "end_attention"),
        ({"layer": 3}, "unknown STPOTR model option"),
        ({"query_embedding": "tile"}, "query_embedding"),
    ],
)
def test_bad_config_raises(bad, match):
    with pytest.raises(ValueError, match=match):
        STPOTRConfig.from_config(tiny_config(**bad))


def test_yaml_configs_parse():
    from jaxfollow.training import load_config

    for name in ("stpotr.yaml", "stpotr_small.yaml"):
        cfg = load_config(name)  # resolved: stpotr_small is a delta on stpotr.yaml
        c = STPOTRConfig.from_config(cfg)
        assert (c.past, c.future) == (cfg["data"]["past"], cfg["data"]["future"]) == (5, 20)
        assert c.shared_attention == "both" and c.end_attention and c.norm == "pre"
    paper = STPOTRConfig.from_config(load_config("stpotr.yaml"))
    assert (paper.d_pose, paper.d_traj, paper.layers, paper.heads, paper.ffn, paper.dropout) == (512, 64, 4, 8, 2048, 0.3)
    small = STPOTRConfig.from_config(load_config("stpotr_small.yaml"))
    assert (small.d_pose, small.layers, small.heads) == (128, 2, 4)  # the delta applied over the base


# -- layers ---------------------------------------------------------------


def test_sinusoid_encoding_formula():
    pe = np.asarray(L.sinusoid_encoding(7, 6))
    pos, i = 3, 4
    angle = 10.0 * pos / 500.0 ** (2 * (i // 2) / 6)
    np.testing.assert_allclose(pe[pos, i], np.sin(angle), rtol=1e-6)
    np.testing.assert_allclose(pe[pos, i + 1], np.cos(angle), rtol=1e-6)
    np.testing.assert_allclose(pe[0, 1::2], 1.0)


def test_graph_conv_is_A_X_W():
    gc = L.GraphConv(5)
    x = jax.random.normal(jax.random.PRNGKey(0), (2, 4, 3))
    v = gc.init(jax.random.PRNGKey(1), x)
    a, w = v["params"]["adjacency"], v["params"]["kernel"]
    assert a.shape == (4, 4) and w.shape == (3, 5)
    np.testing.assert_allclose(gc.apply(v, x), np.einsum("ij,njf->nif", a, np.asarray(x) @ np.asarray(w)), rtol=1e-5, atol=1e-6)


# -- shapes for every ablation switch -----------------------------------------


@pytest.mark.parametrize(
    "switch",
    [
        {},
        {"shared_attention": "pose_only"},
        {"shared_attention": "none"},
        {"shared_attention": "bidirectional"},
        {"end_attention": False},
        {"norm": "post"},
        {"decoder_norm": "pre"},
        {"decoder_ffn_residual": True},
        {"decoder_norm": "pre", "decoder_ffn_residual": True, "norm": "post"},
        {"query_embedding": "broadcast"},
    ],
)
def test_output_shapes_every_switch(switch):
    """Shapes via abstract evaluation (no compilation), every Table 2.4 switch."""
    task = build_task(tiny_config(**switch))
    b = 3
    batch = random_batch(jax.random.PRNGKey(0), b)
    key = jax.random.PRNGKey(0)
    variables = jax.eval_shape(lambda: task.model.init({"params": key, "dropout": key}, batch.traj_past, batch.pose_past))
    traj, pose = jax.eval_shape(
        lambda v: task.apply(v["params"], v["batch_stats"], batch.traj_past, batch.pose_past), variables
    )
    assert traj.shape == (b, 2, F, 3) and pose.shape == (b, 2, F, 16, 3)
    params = variables["params"]
    has = lambda name: name in params  # noqa: E731
    sa = switch.get("shared_attention", "both")
    assert has("shared_attn_traj") == (sa in ("both", "bidirectional"))
    assert has("shared_attn_pose") == (sa in ("pose_only", "bidirectional"))
    assert has("pose_end_attn") == switch.get("end_attention", True)
    if sa == "pose_only":  # trajectory memory projected up to the pose width
        assert params["shared_attn_pose"]["proj"]["kernel"].shape == (8, 16)
    if sa == "both":  # pose memory projected down to the trajectory width
        assert params["shared_attn_traj"]["proj"]["kernel"].shape == (16, 8)


def test_predict_shapes_and_input_errors(task, state, predict):
    batch = random_batch(jax.random.PRNGKey(2), 4)
    traj, pose = predict(state.params, state.batch_stats, batch.traj_past, batch.pose_past)
    assert traj.shape == (4, F, 3) and pose.shape == (4, F, 16, 3)
    assert np.isfinite(np.asarray(pose)).all()
    with pytest.raises(ValueError, match="pose_past"):
        task.predict(state.params, state.batch_stats, batch.traj_past, batch.pose_past[:, :, :15])
    with pytest.raises(ValueError, match="traj_past"):
        task.predict(state.params, state.batch_stats, batch.traj_past[..., :2], batch.pose_past)
    # the seam's inference: a samples axis of 1 over the same prediction; deterministic
    variables = task.inference_params(state)
    assert set(variables) == {"params", "batch_stats"} and task.max_samples == 1
    infer = jax.jit(task.infer, static_argnums=4)
    ti, pi = infer(variables, batch.traj_past, batch.pose_past, jax.random.PRNGKey(0), 1)
    assert ti.shape == (4, 1, F, 3) and pi.shape == (4, 1, F, 16, 3)
    np.testing.assert_allclose(ti[:, 0], traj, atol=1e-5)
    np.testing.assert_allclose(pi[:, 0], pose, atol=1e-5)
    with pytest.raises(ValueError, match="deterministic.*at most 1"):
        infer(variables, batch.traj_past, batch.pose_past, jax.random.PRNGKey(0), 2)


def test_task_owns_optimiser_and_names_select_metric(state):
    cfg = tiny_config()
    cfg["optim"] = {"lr": 1e-3, "warmup_steps": 3, "clip_norm": 0.1, "schedule": "cosine"}
    cfg["train"] = {"steps": 10, "select_metric": "traj_loss_last"}
    task = build_task(cfg)
    assert task.select_metric == "traj_loss_last"
    assert build_task(tiny_config()).select_metric == "loss"
    # the optimiser task.init puts in the state (a static field, so tracing init gives the real one), run on
    # the module's initial weights (the same model): no second compile of the model
    built = jax.eval_shape(task.init, jax.random.PRNGKey(0), random_batch(jax.random.PRNGKey(1), 2))
    assert jax.tree_util.tree_leaves(built.opt_state)
    grads = jax.tree_util.tree_map(jnp.ones_like, state.params)

    @jax.jit
    def two_updates(params):
        opt = built.tx.init(params)
        out = []
        for _ in range(2):
            upd, opt = built.tx.update(grads, opt, params)
            params = optax.apply_updates(params, upd)
            out.append(params)
        return out

    first, second = two_updates(state.params)
    # the schedule is the config's: warm-up from 0, so the first update is zero, the second not
    leaves = jax.tree_util.tree_leaves
    assert all(float(jnp.abs(a - b).max()) == 0.0 for a, b in zip(leaves(first), leaves(state.params)))
    assert max(float(jnp.abs(a - b).max()) for a, b in zip(leaves(second), leaves(first))) > 0.0
    cfg["train"]["steps"] = 2  # cosine over fewer steps than the warm-up: the config's error
    with pytest.raises(ValueError, match="cosine"):
        jax.eval_shape(build_task(cfg).init, jax.random.PRNGKey(0), random_batch(jax.random.PRNGKey(1), 2))


# -- residual, determinism, deep supervision ----------------------------------------


def test_zero_heads_predict_repeated_last_frame(task, state, apply_eval):
    params = jax.tree_util.tree_map(lambda x: x, state.params)
    params = {**params}
    for head in ("pose_head", "traj_head"):
        params[head] = jax.tree_util.tree_map(jnp.zeros_like, params[head])
    batch = random_batch(jax.random.PRNGKey(3), 4)
    traj, pose = apply_eval(params, state.batch_stats, batch.traj_past, batch.pose_past)
    want_pose = np.broadcast_to(np.asarray(batch.pose_past[:, None, -1:]), pose.shape)
    want_traj = np.broadcast_to(np.asarray(batch.traj_past[:, None, -1:]), traj.shape)
    np.testing.assert_allclose(pose, want_pose, atol=1e-6)
    np.testing.assert_allclose(traj, want_traj, atol=1e-6)
    # with the initialised (non-zero) heads the output differs from the last frame
    traj0, pose0 = apply_eval(state.params, state.batch_stats, batch.traj_past, batch.pose_past)
    assert np.abs(np.asarray(pose0) - want_pose).max() > 1e-3


def test_eval_is_deterministic_train_is_not(state, apply_eval, apply_train, eval_step):
    batch = random_batch(jax.random.PRNGKey(4), 4)
    a = apply_eval(state.params, state.batch_stats, batch.traj_past, batch.pose_past)
    b = apply_eval(state.params, state.batch_stats, batch.traj_past, batch.pose_past)
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[0], b[0])
    m1 = eval_step(state, batch, jax.random.PRNGKey(0))
    m2 = eval_step(state, batch, jax.random.PRNGKey(1))
    assert float(m1["loss"]) == float(m2["loss"])
    # dropout is really there in training mode: two keys, two outputs
    t1 = apply_train(state.params, state.batch_stats, batch.traj_past, batch.pose_past, jax.random.PRNGKey(0))
    t2 = apply_train(state.params, state.batch_stats, batch.traj_past, batch.pose_past, jax.random.PRNGKey(1))
    assert np.abs(np.asarray(t1[1]) - np.asarray(t2[1])).max() > 1e-4


def test_deep_supervision_loss_is_mean_over_layers(state, apply_eval, eval_step, predict):
    batch = random_batch(jax.random.PRNGKey(5), 4)
    traj, pose = (np.asarray(x) for x in apply_eval(state.params, state.batch_stats, batch.traj_past, batch.pose_past))
    pf, tf = np.asarray(batch.pose_future), np.asarray(batch.traj_future)
    per_layer = [np.mean((pose[:, l] - pf) ** 2) + np.mean((traj[:, l] - tf) ** 2) for l in range(pose.shape[1])]
    assert len(per_layer) == 2 and abs(per_layer[0] - per_layer[1]) > 1e-4  # layers really differ
    m = eval_step(state, batch, jax.random.PRNGKey(0))
    np.testing.assert_allclose(float(m["loss"]), np.mean(per_layer), rtol=1e-5)
    np.testing.assert_allclose(float(m["pose_loss_last"]), np.mean((pose[:, -1] - pf) ** 2), rtol=1e-5)
    # predict() is the last layer
    tp, pp = predict(state.params, state.batch_stats, batch.traj_past, batch.pose_past)
    np.testing.assert_allclose(pp, pose[:, -1], atol=1e-5)
    np.testing.assert_allclose(tp, traj[:, -1], atol=1e-5)


def test_loss_weights():
    rng = np.random.default_rng(0)
    tp, pp = rng.normal(size=(2, 3, F, 3)), rng.normal(size=(2, 3, F, 16, 3))
    tt, pt = rng.normal(size=(2, F, 3)), rng.normal(size=(2, F, 16, 3))
    m = stpotr_loss(jnp.asarray(tp), jnp.asarray(pp), jnp.asarray(tt), jnp.asarray(pt), pose_weight=2.0, traj_weight=0.5)
    want = np.mean([2.0 * np.mean((pp[:, l] - pt) ** 2) + 0.5 * np.mean((tp[:, l] - tt) ** 2) for l in range(3)])
    np.testing.assert_allclose(float(m["loss"]), want, rtol=1e-5)


def test_euclidean_trajectory_loss_is_the_mean_distance():
    """Hand-computed: every frame of layer 0 off by (3, 4, 0) -> distance 5 (MSE would be 25/3); layer 1 exact."""
    tt = np.zeros((1, F, 3))
    tp = np.zeros((1, 2, F, 3))
    tp[:, 0] = [3.0, 4.0, 0.0]
    pp, pt = np.zeros((1, 2, F, 16, 3)), np.zeros((1, F, 16, 3))
    m = stpotr_loss(jnp.asarray(tp), jnp.asarray(pp), jnp.asarray(tt), jnp.asarray(pt), traj_loss="euclidean")
    np.testing.assert_allclose(float(m["traj_loss"]), (5.0 + 0.0) / 2, atol=1e-3)
    np.testing.assert_allclose(float(m["traj_loss_last"]), 0.0, atol=1e-3)
    grad = jax.grad(lambda x: stpotr_loss(x, jnp.asarray(pp), jnp.asarray(tt), jnp.asarray(pt),
                                          traj_loss="euclidean")["loss"])(jnp.asarray(tp))
    assert np.all(np.isfinite(np.asarray(grad)))  # finite where the prediction is exact
    with pytest.raises(ValueError, match="traj_loss"):
        stpotr_loss(jnp.asarray(tp), jnp.asarray(pp), jnp.asarray(tt), jnp.asarray(pt), traj_loss="l1")


# -- training -------------------------------------------------------------


def test_train_step_lowers_loss_updates_batch_stats_and_the_weight_average():
    """40 AdamW steps with train.ema 0.9 (one compiled step serves both checks): the loss falls, batch-norm
    statistics move, and the weight average is what validation and inference read."""
    cfg = tiny_config()
    cfg["train"] = {"ema": 0.9}
    task = build_task(cfg)
    batch = sinusoid_batch(4)
    state = jit(task.init)(jax.random.PRNGKey(0), batch)
    evaluate = jit(task.eval_step)
    eval_before = float(evaluate(state, batch, jax.random.PRNGKey(0))["loss"])
    stats0 = state.batch_stats
    step = jit(task.train_step)
    key = jax.random.PRNGKey(7)
    losses = []
    for i in range(40):
        state, m = step(state, batch, key)
        losses.append(float(m["loss"]))
        if i == 0:
            # batch norm running statistics moved after one step
            moved = jax.tree_util.tree_map(lambda a, b: float(jnp.abs(a - b).max()), stats0, state.batch_stats)
            assert max(jax.tree_util.tree_leaves(moved)) > 1e-4
            assert set(m) >= {"loss", "pose_loss", "traj_loss", "grad_norm"}
    assert int(state.step) == 40
    assert np.isfinite(losses).all()
    assert np.mean(losses[-5:]) < 0.6 * np.mean(losses[:5]), losses
    eval_after = float(evaluate(state, batch, jax.random.PRNGKey(0))["loss"])
    assert eval_after < 0.6 * eval_before, (eval_before, eval_after)
    # the weight average lags the raw weights, and validation and inference read it
    ema, raw = state.ema_params, state.params
    diff = jax.tree_util.tree_leaves(jax.tree_util.tree_map(lambda a, b: float(jnp.abs(a - b).max()), ema, raw))
    assert max(diff) > 1e-5
    inf = task.inference_params(state)
    assert all(jax.tree_util.tree_leaves(jax.tree_util.tree_map(lambda a, b: bool((a == b).all()), inf["params"], ema)))
    raw_loss = float(evaluate(state.replace(ema_params=raw), batch)["loss"])
    assert eval_after != raw_loss
    with pytest.raises(ValueError, match="train.ema"):
        build_task({**cfg, "train": {"ema": 1.0}})


@pytest.mark.slow  # compiles the thesis-size (38.7 M) train step, ~55 s: out of CI (run with -m slow)
def test_paper_config_trains_two_steps():
    from jaxfollow.training import load_config

    cfg = load_config("stpotr.yaml")
    task = build_task(cfg)
    batch = random_batch(jax.random.PRNGKey(0), 2)
    state = jit(task.init)(jax.random.PRNGKey(0), batch)
    n = param_count(state.params)
    assert 30e6 < n < 50e6, n  # about 38.7 M parameters
    step = jit(task.train_step)
    for _ in range(2):
        state, m = step(state, batch, jax.random.PRNGKey(1))
        assert np.isfinite(float(m["loss"]))
    assert int(state.step) == 2


def test_gcn_embedding_eval_is_per_frame():
    """In eval the embedding of a frame does not depend on the other frames,
    which lets STPOTR broadcast the last frame's embedding as the query."""
    emb = L.GCNEmbedding(8, hidden=8, dropout=0.3)
    x = jax.random.normal(jax.random.PRNGKey(0), (3, 5, 16, 3))
    v = emb.init({"params": jax.random.PRNGKey(1)}, x, train=False)
    # move the running statistics away from their initial values
    _, upd = emb.apply(v, x * 3.0 + 1.0, train=True, rngs={"dropout": jax.random.PRNGKey(2)}, mutable=["batch_stats"])
    v = {"params": v["params"], **upd}
    full = emb.apply(v, x, train=False)
    last = emb.apply(v, x[:, -1:], train=False)
    assert full.shape == (3, 5, 8)
    np.testing.assert_allclose(full[:, -1:], last, rtol=1e-5, atol=1e-6)


def test_velocity_residual_zero_head_is_constant_velocity(state):
    """traj_residual=velocity: with a zero trajectory head the hip follows the last observed velocity.
    (The option adds no weights: the module's initial weights serve.)"""
    t = build_task(tiny_config(traj_residual="velocity"))
    batch = random_batch(jax.random.PRNGKey(7), 3)
    st = state
    params = {**st.params, "traj_head": jax.tree_util.tree_map(jnp.zeros_like, st.params["traj_head"])}
    traj, _ = jit(t.predict)(params, st.batch_stats, batch.traj_past, batch.pose_past)
    last, prev = np.asarray(batch.traj_past[:, -1]), np.asarray(batch.traj_past[:, -2])
    want = last[:, None] + np.arange(1, F + 1)[None, :, None] * (last - prev)[:, None]
    np.testing.assert_allclose(np.asarray(traj), want, atol=1e-5)
    with pytest.raises(ValueError, match="traj_residual"):
        STPOTRConfig.from_config(tiny_config(traj_residual="quadratic"))


def test_retired_option_left_at_its_default_still_loads():
    """Configs of older runs hold model.traj_mix_gate: false (the option has left the code): they load; true is an error."""
    assert STPOTRConfig.from_config(tiny_config(traj_mix_gate=False)) == STPOTRConfig.from_config(tiny_config())
    with pytest.raises(ValueError, match="traj_mix_gate=True is no longer supported"):
        STPOTRConfig.from_config(tiny_config(traj_mix_gate=True))


@pytest.mark.parametrize("kind", ["mean_velocity", "mixed_velocity"])
def test_ground_velocity_residuals_with_zero_head(kind, state):
    """mean_velocity / mixed_velocity (at its initial uniform mix): with a zero trajectory
    head the hip moves on at the average ground-plane velocity, its height held.  mean_velocity adds
    no weights (the module's initial weights serve); mixed_velocity adds its mix and is initialised."""
    t = build_task(tiny_config(traj_residual=kind))
    batch = random_batch(jax.random.PRNGKey(8), 3)
    st = state if kind == "mean_velocity" else jit(t.init)(jax.random.PRNGKey(0), batch)
    params = {**st.params, "traj_head": jax.tree_util.tree_map(jnp.zeros_like, st.params["traj_head"])}
    traj, _ = jit(t.predict)(params, st.batch_stats, batch.traj_past, batch.pose_past)
    h = np.asarray(batch.traj_past)
    if kind == "mean_velocity":
        vel = (h[:, -1] - h[:, 0]) / (P - 1)
    else:
        vel = np.mean([(h[:, -1] - h[:, -1 - k]) / k for k in range(1, P)], axis=0)
        assert st.params["traj_velocity_mix"].shape == (P - 1,)
    vel[:, 2] = 0.0
    want = h[:, -1][:, None] + np.arange(1, F + 1)[None, :, None] * vel[:, None]
    np.testing.assert_allclose(np.asarray(traj), want, atol=1e-5)
    np.testing.assert_allclose(np.asarray(traj)[..., 2], np.repeat(h[:, -1:, 2], F, 1), atol=1e-6)


def test_ema_update_formula_and_warmup():
    from jaxfollow.training.task import EMATrainState, ema_update

    import optax

    st = EMATrainState.create(apply_fn=None, params={"w": jnp.ones(2)}, tx=optax.sgd(1.0), ema_params={"w": jnp.zeros(2)})
    # step 0: warm-up decay min(0.99, 1/10) = 0.1 -> ema = 0.1*0 + 0.9*1
    np.testing.assert_allclose(ema_update(st, 0.99).ema_params["w"], 0.9, rtol=1e-6)
    late = st.replace(step=jnp.asarray(10_000))
    np.testing.assert_allclose(ema_update(late, 0.99).ema_params["w"], 0.01, rtol=1e-4)


def test_predict_last_layer_only_equals_last_of_all_layers(task, state, apply_eval, predict):
    batch = random_batch(jax.random.PRNGKey(3))
    traj_all, pose_all = apply_eval(state.params, state.batch_stats, batch.traj_past, batch.pose_past)
    traj, pose = predict(state.params, state.batch_stats, batch.traj_past, batch.pose_past)
    np.testing.assert_allclose(traj, traj_all[:, -1], atol=1e-5)
    np.testing.assert_allclose(pose, pose_all[:, -1], atol=1e-5)


def test_pose_mean_blend_residual_with_zero_head():
    """pose_residual=mean_blend: with a zero pose head frame t's pose is last + a_t (mean - last) of the
    observed poses (a_t set by hand: 0 keeps the last pose, 1 gives the mean, 0.5 halfway); the blend
    starts at 0 (the published last-pose residual)."""
    t = build_task(tiny_config(pose_residual="mean_blend"))
    batch = random_batch(jax.random.PRNGKey(9), 3)
    st = jit(t.init)(jax.random.PRNGKey(0), batch)
    np.testing.assert_array_equal(np.asarray(st.params["pose_mean_blend"]), np.zeros(F))
    a = np.zeros(F, np.float32)
    a[1], a[5], a[F - 1] = 1.0, 0.5, -0.25
    params = {**st.params, "pose_mean_blend": jnp.asarray(a),
              "pose_head": jax.tree_util.tree_map(jnp.zeros_like, st.params["pose_head"])}
    _, pose = jit(t.predict)(params, st.batch_stats, batch.traj_past, batch.pose_past)
    h = np.asarray(batch.pose_past)
    last, mean = h[:, -1], h.mean(1)
    np.testing.assert_allclose(np.asarray(pose)[:, 0], last, atol=1e-5)
    np.testing.assert_allclose(np.asarray(pose)[:, 1], mean, atol=1e-5)
    np.testing.assert_allclose(np.asarray(pose)[:, 5], 0.5 * (last + mean), atol=1e-5)
    np.testing.assert_allclose(np.asarray(pose)[:, F - 1], last - 0.25 * (mean - last), atol=1e-5)
    with pytest.raises(ValueError, match="pose_residual"):
        STPOTRConfig.from_config(tiny_config(pose_residual="mean"))
