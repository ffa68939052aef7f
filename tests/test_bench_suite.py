"""The one-run benchmark suite (jaxfollow.benchmarks.suite): its headline ratios and the README block it regenerates."""

from __future__ import annotations

import pytest

from jaxfollow.benchmarks import harness, latency, suite, world_throughput


def _timing(p50_s):
    return harness.Timing((p50_s,) * 3, (p50_s,) * 3, None, p50_s, 0)


def _docs():
    """A world and a latency document with hand-set figures (the metadata fixed, no machine read)."""
    meta = {"git_commit": "abcdef0123", "cpu_model": "test CPU", "cpus_usable": 2, "jax": "0.0"}
    world_rows = [
        harness.Result("jax_world", {"mode": "velocity (no optimiser), obs noise", "episodes": 256}, {"steps_per_s": 4e6}),
        harness.Result("jax_world", {"mode": "velocity (no optimiser), obs noise", "episodes": 4096}, {"steps_per_s": 8e6}),
        harness.Result("jax_world", {"mode": "goal + optimiser, obs noise", "episodes": 256}, {"steps_per_s": 2e4}),
        harness.Result("jax_world", {"mode": "goal + optimiser, obs noise", "episodes": 4096}, {"steps_per_s": 1e4}),
    ]
    world = harness.to_document(world_rows, benchmark="world_throughput", meta=meta, summary={
        **world_throughput.goal_summary(world_rows),
        "interleaved_ratios": [{"B": 4096, "jax_noiseless": 6e6, "numba_lanes": 2e7, "jax_vs_numba_lanes": 0.3},
                               {"B": 16384, "jax_noiseless": 9e6, "numba_lanes": 1.8e7, "jax_vs_numba_lanes": 0.5}]})
    lat_rows = [
        harness.Result("stpotr.predict", {"batch": 1, "model": "stpotr"},
                       {"p50_ms": 10.0, "bound_ms": 4.0, "bound_kind": "compute", "x_bound": 2.5}, _timing(0.010)),
        harness.Result("stpotr.predict", {"batch": 16, "model": "stpotr"},
                       {"p50_ms": 50.0, "bound_ms": 40.0, "bound_kind": "compute", "x_bound": 1.25}, _timing(0.050)),
        harness.Result("planner.plan_step", {"batch": 1}, {"p99_ms": 0.5}, _timing(0.0004)),
        harness.Result("train.stpotr.step", {"batch": 16, "model": "stpotr"},
                       {"gflop_per_s": 150.0, "of_peak": 0.3, "matmul_kernel_frac": 0.5, "matmul_only_of_peak": 0.6}),
        harness.Result("train.stpotr", {"batch": 16, "model": "stpotr"}, {"gflop_per_s": 100.0, "of_peak": 0.2}),
    ]
    lat = harness.to_document(lat_rows, benchmark="latency", meta=meta, settings={"configs": {"stpotr": "stpotr.yaml"}})
    return world, lat


def test_headline_holds_each_figure_against_its_limit_from_the_same_run():
    world, lat = _docs()
    rows = {r["what"]: r for r in suite.headline(world, lat)}
    vel = rows["follow-ahead world, velocity mode, 16384 episodes (interleaved)"]  # the largest interleaved size
    assert vel["ratio"] == 0.5 and "18,000,000" in vel["limit"]
    goal = rows["goal mode (trajectory optimiser in the step), best at 256 episodes"]
    assert goal["ratio"] == pytest.approx(2e4 / 8e6)  # against the best velocity-mode rate with noise
    pred = rows["STPOTR paper size, `predict()`, batch 1"]  # batch 1, not 16
    assert pred["ratio"] == 2.5 and pred["limit"] == "compute bound 4.00 ms"
    plan = rows["the trajectory optimiser alone (`plan_step`), batch 1"]
    assert plan["ratio"] == pytest.approx(0.5 / 100.0)
    train = rows["training stpotr: the jitted step alone, batch 16"]
    assert train["ratio"] == 0.3 and "peak 500 GFLOP/s" in train["limit"] and "0.60 with only its matmul" in train["limit"]
    assert rows["training stpotr through the loop (data pipeline included), batch 16"]["limit"] == \
        "float32 matmul peak 500 GFLOP/s"
    assert not any("onnx" in w or "DMMGAN" in w for w in rows)  # cases the run lacks are left out
    md = suite.headline_markdown(suite.headline(world, lat), world, lat)
    assert "| STPOTR paper size, `predict()`, batch 1 | 10.00 ms (p50) | compute bound 4.00 ms | 2.5 |" in md
    assert "| 0.0025 |" in md  # small ratios keep three significant figures
    assert "commit abcdef0" in md


def test_train_ratios_use_the_float32_peak_of_the_run():
    limits = [harness.Result("matmul", {"m": 320, "dtype": "float32"}, {"gflop_per_s": 400.0}),
              harness.Result("matmul", {"m": 320, "dtype": "bfloat16"}, {"gflop_per_s": 800.0})]
    rows = [harness.Result("train.stpotr", {"model": "stpotr"}, {"samples_per_s": 20.0, "gflop_per_s": 100.0,
                                                                 "matmul_kernel_frac": 0.4}),
            harness.Result("train.plain", {"model": "plain(stpotr)"}, {"samples_per_s": 80.0, "gflop_per_s": 200.0})]
    latency.add_train_ratios(rows, limits)
    m, p = rows[0].metrics, rows[1].metrics
    assert m["x_plain"] == 0.25 and m["of_peak"] == 0.25 and m["matmul_only_of_peak"] == pytest.approx(0.625)
    assert p["of_peak"] == 0.5 and "matmul_only_of_peak" not in p and "x_plain" not in p


def test_replace_block_keeps_the_rest_and_refuses_bad_markers():
    text = f"intro\n{suite.BEGIN}\nold table\n{suite.END}\nrest\n"
    assert suite.replace_block(text, "new\n") == f"intro\n{suite.BEGIN}\nnew\n{suite.END}\nrest\n"
    with pytest.raises(ValueError, match="appears 0 times"):
        suite.replace_block("no markers", "x", "README.md")
    with pytest.raises(ValueError, match="appears 2 times"):
        suite.replace_block(text + suite.END, "x")
    with pytest.raises(ValueError, match="comes before"):
        suite.replace_block(f"{suite.END}\n{suite.BEGIN}", "x")


def test_kernel_profile_counts_a_loop_body_once_and_the_matmul_share():
    import jax
    import jax.numpy as jnp

    from jaxfollow.benchmarks import latency_cases

    def looped(x):  # the while op's trace event encloses its body's kernels: not counted twice
        return jax.lax.scan(lambda c, _: (jnp.tanh(c @ c) * 0.5, None), x, None, length=8)[0]

    a = jnp.ones((256, 256), jnp.float32)
    names = [n for n, _ in harness.kernel_profile(jax.jit(looped), a, reps=1)]
    assert names and not any(n.startswith(("while", "call", "conditional")) for n in names)
    share_mm = latency_cases.matmul_kernel_share(jax.jit(lambda x: x @ x), a)
    share_ew = latency_cases.matmul_kernel_share(jax.jit(lambda x: jnp.tanh(x) * 2.0 + 1.0), a)
    assert share_mm is not None and share_mm > 0.5
    assert share_ew == 0.0


def test_world_report_states_the_ratios_and_the_missing_numba_reference():
    rows = [harness.Result("jax_world", {"mode": "velocity (no optimiser), noiseless", "episodes": 64},
                           {"steps_per_s": 1e6, "cpu_ns_per_step": 900.0})]
    summary = {"ratio_vs_python_loop": 1500.0, "ratio_vs_numpy_vectorised": 7.31, "numpy_jax_max_reward_diff": 3e-7,
               "ratio_vs_numba_lanes_loop": None, "ratio_vs_numba_scalar_loop": None,
               "numba_numpy_max_reward_sum_diff": None, "goal_mode_steps_per_s": 12345.0, "goal_mode_sizes": [1, 64],
               "interleaved_ratios": [{"B": 64, "numba_lanes": None, "jax_noiseless": 1e6, "noise_cost": 1.25}],
               "batch1": {"plan_step": {"best_ms": 0.25, "p50_ms": 0.3}}}
    md = world_throughput.report(rows, summary, devices="1 x cpu")
    assert "| velocity (no optimiser), noiseless | 64 | 1,000,000 | 900 |" in md
    assert "plain Python loop: 1,500x; / numpy vectorised: 7.3x" in md
    assert "numba not installed (pip install -e .[bench])" in md and "B=64: velocity mode: numba not installed" in md
    assert "12,345 env-steps/s (best of B in [1, 64])" in md and "plan_step 0.250 ms (p50 0.300)" in md
