"""The latency suite (jaxfollow.benchmarks.latency): its rows, ratios, missing models and outputs; the plain Flax baseline's size."""

from __future__ import annotations

import sys

import jax
import jax.numpy as jnp
import pytest

from jaxfollow import export
from jaxfollow.benchmarks import harness, latency, latency_cases, machine_limits, plain_flax


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """One --quick run on the small STPOTR config and the two unimplemented models."""
    from jaxfollow import models

    out = tmp_path_factory.mktemp("latency")
    pyplot_before = "matplotlib.pyplot" in sys.modules
    with pytest.MonkeyPatch.context() as mp:  # the missing-model path, whatever the registry holds by now
        for name in ("dmmgan", "hiponly"):
            mp.delitem(models.TASKS, name, raising=False)
        latency.main(["--quick", "--only", "stpotr_small", "--only", "dmmgan", "--only", "hiponly", "--out", str(out)])
    doc, results = harness.read_json(out / "latency.json")
    return out, doc, results, pyplot_before


def _rows(results, name):
    return {r.params["batch"]: r for r in results if r.name == name}


def test_quick_run_rows_and_outputs(quick_run):
    out, doc, results, pyplot_before = quick_run
    assert doc["benchmark"] == "latency" and doc["settings"]["quick"] is True
    batches = latency.settings(True)["batches"]
    names = ["stpotr_small.core", "stpotr_small.joints", "stpotr_small.predict", "plain.forward"]
    if export.available() is None:  # jaxfollow[export] installed (the dev install has it)
        names.append("stpotr_small.onnx")
    for name in names:
        rows = _rows(results, name)
        assert sorted(rows) == batches, name
        for r in rows.values():
            t = r.timing
            assert r.params["status"] == "ok"
            assert 0 < t.p50_s <= t.p90_s <= t.p99_s <= t.max_s
            assert t.first_call_s > 0
        if name not in ("stpotr_small.predict", "stpotr_small.onnx"):  # jitted: compiled ahead of time
            assert all(r.timing.compile_s > 0 for r in rows.values())
    assert {r.name for r in results} >= {"bandwidth", "matmul"}
    md = (out / "latency.md").read_text()
    assert "stpotr_small.core" in md and "dmmgan is missing" in md and "| missing |" in md
    assert (out / "latency.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if not pyplot_before:
        assert "matplotlib.pyplot" not in sys.modules


def test_quick_run_ratios(quick_run):
    _, doc, results, _ = quick_run
    read = max(r.metrics["gb_per_s"] for r in results if r.name == "bandwidth" and r.params["op"] == "read")
    limits = [r for r in results if r.name in ("bandwidth", "matmul")]
    plain = _rows(results, "plain.forward")
    for name in ("stpotr_small.core", "stpotr_small.predict", "stpotr_small.onnx"):
        for b, r in _rows(results, name).items():
            m, t = r.metrics, r.timing
            assert m["budget_frac"] == pytest.approx(t.p99_s / 0.100)
            assert m["thesis_ms"] == 25.0 and m["vs_thesis"] == pytest.approx(t.p50_s * 1e3 / 25.0)
            assert m["x_plain"] == pytest.approx(t.p50_s / plain[b].timing.p50_s)
            mem = m["weight_bytes"] / (read * 1e9)
            comp = m["flops"] / machine_limits.flops_at(limits, 20 * b)
            assert m["bound_ms"] == pytest.approx(1e3 * max(mem, comp))
            assert m["bound_kind"] == ("memory" if mem > comp else "compute")
            assert m["x_bound"] == pytest.approx(t.p50_s / max(mem, comp))
    assert doc["summary"]["param_counts"]["stpotr_small"] == _rows(results, "stpotr_small.core")[1].metrics["params_count"]


def test_quick_run_missing_models(quick_run):
    _, doc, results, _ = quick_run
    assert doc["summary"]["missing"] == ["dmmgan", "hiponly"]
    for model, thesis in (("dmmgan", 100.0), ("hiponly", 18.0)):
        (r,) = [r for r in results if r.params.get("model") == model]
        assert r.params["status"] == "missing" and r.timing is None
        assert model in r.metrics["reason"] and r.metrics["thesis_ms"] == thesis


def test_missing_is_decided_by_the_registry(monkeypatch):
    """A model the registry knows is no longer missing (nothing hard-coded)."""
    from jaxfollow import models

    for name in ("dmmgan", "hiponly"):
        monkeypatch.delitem(models.TASKS, name, raising=False)
        cfg, why = latency_cases.model_config(latency.MODELS[name])
        assert cfg is None and name in why
        monkeypatch.setitem(models.TASKS, name, lambda config: object())
        cfg, why = latency_cases.model_config(latency.MODELS[name])
        assert why is None and cfg["model"]["name"] == name and cfg["model"]["n_samples"] == 10  # dmmgan.yaml's N


def test_bound_is_the_larger_limit():
    assert machine_limits.bound_s(1e9, 1e9, 1e10, 1e11) == (0.1, "memory")
    assert machine_limits.bound_s(1e9, 1e11, 1e10, 1e11) == (1.0, "compute")
    assert machine_limits.bound_s(1e9, None, 1e10, None) == (0.1, "memory")
    assert machine_limits.bound_s(0, None, None, None) == (None, None)
    mm = [harness.Result("matmul", {"m": m, "dtype": "float32"}, {"gflop_per_s": float(m)}) for m in (1, 20, 320)]
    assert machine_limits.flops_at(mm, 16) == 20e9 and machine_limits.flops_at(mm, 5000) == 320e9


def test_matmul_flops_count_scan_bodies_times_their_length():
    a, w = jnp.ones((20, 64)), jnp.ones((64, 128))
    one = 2 * 20 * 64 * 128
    assert latency_cases.count_matmul_flops(lambda a, w: a @ w, a, w) == one

    def layers(a, w):  # 5 layers as a scan: XLA's cost analysis counts the body once
        return jax.lax.scan(lambda c, _: (jnp.tanh(c @ w) @ w.T, None), a, None, length=5)[0]

    assert latency_cases.count_matmul_flops(jax.jit(layers), a, w) == 5 * 2 * one
    # the gradient with respect to w: forward and two products per matmul backward
    assert latency_cases.count_matmul_flops(jax.grad(lambda w: layers(a, w).sum()), w) == 3 * 5 * 2 * one
    branch = lambda p, a, w: jax.lax.cond(p, lambda: (a @ w) @ w.T, lambda: a @ w[:, :64])
    assert latency_cases.count_matmul_flops(branch, True, a, w) == 2 * one  # the larger branch
    assert latency_cases.count_matmul_flops(lambda x: float(x[0, 0]), a) is None  # host code: no jaxpr


def test_effort_rejects_bad_settings():
    with pytest.raises(ValueError, match="min_repeats"):
        latency_cases.Effort(min_repeats=5, max_repeats=2)
    with pytest.raises(ValueError, match="unknown --only"):
        latency.run(("stpotr_tiny",))


def test_plain_transformer_matches_stpotr_size():
    """Paper size: the plain baseline has STPOTR's parameter count within 5 % (shapes only, nothing allocated)."""
    from jaxfollow.configs import config_path
    from jaxfollow.models.stpotr import STPOTR, STPOTRConfig
    from jaxfollow.training.config import load_config

    cfg = load_config(config_path("stpotr.yaml"))
    pc = plain_flax.PlainConfig.from_config(cfg)
    assert (pc.d_pose, pc.d_traj, pc.layers, pc.heads, pc.ffn) == (512, 64, 4, 8, 2048)
    traj, pose = jnp.zeros((1, 5, 3)), jnp.zeros((1, 5, 16, 3))
    st = jax.eval_shape(lambda k: STPOTR(STPOTRConfig.from_config(cfg)).init(k, traj, pose)["params"], jax.random.PRNGKey(0))
    pl = jax.eval_shape(lambda k: plain_flax.PlainTransformer(pc).init(k, traj, pose)["params"], jax.random.PRNGKey(0))
    n_st, n_pl = latency_cases.tree_size(st), plain_flax.param_count(pl)
    assert 0.95 < n_pl / n_st < 1.05, (n_pl, n_st)
    out = jax.eval_shape(plain_flax.forward(pc), pl, traj, pose)
    assert out[0].shape == (1, 20, 3) and out[1].shape == (1, 20, 16, 3)


def test_default_run_leaves_the_slow_cases_to_full():
    """Default: batches 1 and 16, DMMGAN/HipOnly small; --full adds batch 256 and the thesis-size DMMGAN config."""
    assert latency.settings(False)["batches"] == [1, 16]
    assert latency.settings(False, full=True)["batches"] == [1, 16, 256]
    for label in ("dmmgan", "hiponly"):
        assert latency.model_spec(label)["config"] == "dmmgan_small.yaml"
        assert latency.model_spec(label, full=True)["config"] == "dmmgan.yaml"
        assert "full_config" not in latency.model_spec(label, full=True)
    assert latency.model_spec("stpotr", full=True)["config"] == latency.model_spec("stpotr")["config"] == "stpotr.yaml"
    with pytest.raises(ValueError, match="exclude"):
        latency.settings(True, full=True)
    with pytest.raises(ValueError, match="unknown model label"):
        latency.model_spec("stpotr_tiny")
    with pytest.raises(SystemExit):
        latency.main(["--quick", "--full"])


def test_rows_name_their_config(quick_run):
    _, doc, results, _ = quick_run
    assert {r.params["config"] for r in results if r.name.startswith("stpotr_small.")} == {"stpotr_small.yaml"}
    assert [r.params["config"] for r in results if r.params.get("model") == "dmmgan"] == ["dmmgan_small.yaml"]
    assert doc["settings"]["full"] is False and doc["settings"]["configs"]["dmmgan"] == "dmmgan_small.yaml"


def test_report_states_why_the_paper_size_count_differs():
    md = latency.report([], [], {"param_counts": {"stpotr": 38_745_655}})
    assert "stpotr 38.75 M" in md and "48.9 M" in md and "§2.3.2.3" in md


@pytest.mark.slow  # compiles the paper-size control step twice (~70 s): out of CI
def test_fused_control_step_is_the_two_call_step_in_one_jit():
    """control.<model>.fused (Predictor.joints_fn inside the jit) commands what predict + the jitted step command."""
    import numpy as np

    from jaxfollow import load_predictor
    from jaxfollow.configs import config_path
    from jaxfollow.training.config import load_config

    cfg = load_config(config_path("stpotr_small.yaml"), ["model.d_pose=16", "model.d_traj=8", "model.ffn=16",
                                                         "model.layers=1", "model.heads=2", "model.gcn_hidden=16"])
    pred = load_predictor(config=cfg, random_init=True, seed=0)
    wcfg, ws, ps, step = latency_cases._control_setup(1)
    ws1, ps1 = jax.tree_util.tree_map(lambda a: a[0], ws), jax.tree_util.tree_map(lambda a: a[0], ps)
    stride = max(1, int(round(wcfg.planner_params().ref_dt * latency_cases.PRED_HZ)))
    h, key = latency_cases.history(1, pred.past_len), jax.random.PRNGKey(2)
    person_pred = jnp.asarray(pred.predict(h).trajectory[0][stride - 1::stride, :2])
    cmd_two, _, _ = jax.jit(step)(ws1, ps1, key, person_pred)
    fused = jax.jit(lambda v, h, ws, ps, k: latency_cases.fused_control(pred, step, stride, v, h, ws, ps, k))
    cmd_one, _, _ = fused(pred.variables, jnp.asarray(h), ws1, ps1, key)
    np.testing.assert_allclose(np.asarray(cmd_one), np.asarray(cmd_two), atol=1e-4)


def test_policy_rows_time_the_uncertainty_aware_step():
    """control.<model>.policy: the prediction-driven policy (DMMGAN, N = 10, worst-case goal) and the command, one jit."""
    cfg, why = latency_cases.model_config(latency.model_spec("dmmgan", False))
    assert why is None
    pred = latency_cases.load(cfg)
    eff = latency_cases.Effort(budget_s=0.05, warmup=1, min_repeats=2, max_repeats=3)
    (row,) = latency_cases.policy_rows({"dmmgan": pred}, eff)
    assert row.name == "control.dmmgan.policy" and row.params["n_samples"] == min(pred.max_samples, 10) > 1
    t = row.timing
    assert t.compile_s > 0 and 0 < t.p50_s <= t.p99_s
