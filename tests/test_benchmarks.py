"""The benchmarks: reference worlds equal the JAX world (so their ratios compare like with like); the shared harness."""

from __future__ import annotations

import itertools
import json
import time

import numpy as np
import pytest

from jaxfollow.benchmarks import harness, world_throughput
from jaxfollow.benchmarks.reference_worlds import numpy_policy, numpy_world, python_loop_world

NOISELESS = world_throughput.NOISELESS


def test_numpy_reference_world_matches_jax():
    assert world_throughput.check_same_world(NOISELESS, steps=12) < 1e-4


def test_python_loop_world_matches_numpy_world():
    person, start = world_throughput.reference_inputs(3, 6)
    rn, _ = numpy_world(person, start, numpy_policy, 6, NOISELESS)
    assert rn.shape == (6, 3)
    np.testing.assert_allclose(python_loop_world(person, start, numpy_policy, 6, NOISELESS), rn, atol=1e-12)


def test_numba_reference_world_matches_numpy():
    pytest.importorskip("numba")
    # float64 scalar form exact; the float32 lanes form to float32 rounding over 12 steps
    assert world_throughput.check_numba_world(NOISELESS, steps=12) < 1e-4


class _Clock:
    """A clock that moves only when told (seconds)."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


class _Pending:
    """A result that takes ``d`` seconds (wall; half that in CPU) to become ready, as an array dispatched asynchronously."""

    def __init__(self, wall, cpu, d):
        self.wall, self.cpu, self.d = wall, cpu, d

    def block_until_ready(self):
        self.wall.now += self.d
        self.cpu.now += 0.5 * self.d
        return self


def test_time_fn_percentiles_on_a_fake_clock():
    wall, cpu = _Clock(), _Clock()
    samples = list(np.random.default_rng(0).permutation(np.arange(1.0, 101.0)))  # 1 .. 100 s, shuffled
    durations = iter([7.0] + [1000.0, 1000.0] + samples)  # first call, 2 warm-up calls, 100 timed calls
    t = harness.time_fn(lambda x: _Pending(wall, cpu, next(durations) * x), 1.0, warmup=2, repeats=100,
                        clock=wall, cpu_clock=cpu)
    assert next(durations, None) is None  # each call made once
    # the time is spent in block_until_ready, so each sample includes it
    assert t.compile_s is None and t.first_call_s == 7.0 and t.warmup == 2 and t.repeats == 100
    assert t.samples_s == tuple(samples)
    assert (t.min_s, t.max_s, t.mean_s) == (1.0, 100.0, 50.5)
    # linear interpolation between order statistics: the p-th percentile of 1..100 is 1 + 0.99 p
    assert t.p50_s == pytest.approx(50.5) and t.p90_s == pytest.approx(90.1) and t.p99_s == pytest.approx(99.01)
    assert t.cpu_min_s == 0.5 and t.cpu_p50_s == pytest.approx(25.25)


def test_time_fn_on_a_jitted_function_compiles_ahead_and_blocks():
    import jax
    import jax.numpy as jnp

    f = jax.jit(lambda x: jnp.sin(x) * 2.0)
    t = harness.time_fn(f, jnp.ones(8), warmup=1, repeats=5)
    assert t.compile_s is not None and t.compile_s > 0 and t.first_call_s > 0 and t.repeats == 5
    assert t.min_s <= t.p50_s <= t.p90_s <= t.p99_s <= t.max_s


def test_time_fn_on_the_real_clocks():
    """Real clocks, a 10 ms sleep: three finite, ordered samples, none shorter than the sleep (no upper
    bound: a loaded machine may take any time)."""
    t = harness.time_fn(time.sleep, 0.01, warmup=0, repeats=3)
    assert t.repeats == 3 and t.warmup == 0 and t.compile_s is None and len(t.samples_s) == 3
    assert np.isfinite(t.samples_s).all() and np.isfinite(t.first_call_s)
    assert 0.009 < t.min_s <= t.p50_s <= t.max_s  # time.sleep waits at least its argument
    assert t.cpu_min_s >= 0.0 and np.isfinite(t.cpu_p50_s)


def test_time_fn_rejects_bad_counts():
    with pytest.raises(ValueError, match="repeats"):
        harness.time_fn(lambda: None, repeats=0)
    with pytest.raises(ValueError, match="warmup"):
        harness.time_fn(lambda: None, warmup=-1)


def test_metadata_keys():
    meta = harness.metadata()
    assert set(meta) == set(harness.METADATA_KEYS)
    assert meta["jax"] and meta["numpy"] == np.__version__ and meta["device_count"] >= 1 and meta["cpu_count"] >= 1


def test_json_round_trip_with_the_schema(tmp_path):
    t = harness.Timing((0.3, 0.1, 0.2), (0.2, 0.1, 0.1), 1.5, 0.4, 2)
    results = [harness.Result("jax_world", {"mode": "velocity", "episodes": 16}, {"steps_per_s": 160.0}, t),
               harness.Result("python_loop_B16", {"episodes": 16}, {"steps_per_s": float("inf")})]
    path = tmp_path / "sub" / "bench.json"
    harness.write_json(path, results, benchmark="unit", settings={"steps": 10}, summary={"ratio": 2.0})
    raw = json.loads(path.read_text())
    assert raw["schema"] == harness.SCHEMA and raw["benchmark"] == "unit" and raw["settings"] == {"steps": 10}
    assert set(raw["metadata"]) == set(harness.METADATA_KEYS)
    rec = raw["results"][0]["timing"]
    assert rec["p50_s"] == pytest.approx(0.2) and rec["min_s"] == 0.1 and rec["repeats"] == 3 and rec["compile_s"] == 1.5
    assert raw["results"][1]["metrics"]["steps_per_s"] is None  # inf is not JSON
    doc, back = harness.read_json(path)
    assert back[0] == results[0] and back[1].timing is None and doc["summary"] == {"ratio": 2.0}
    raw["schema"] = "other/0"
    path.write_text(json.dumps(raw))
    with pytest.raises(ValueError, match="schema"):
        harness.read_json(path)


def test_markdown_table():
    rows = [harness.Result("a", {"mode": "m1", "episodes": 4}, {"steps_per_s": 12345.6}),
            harness.Result("b", {"mode": "m2", "episodes": 16})]
    table = harness.markdown_table(rows, [("mode", "mode", ""), ("B", "episodes", ""), ("env-steps/s", "steps_per_s", ",.0f")])
    assert table.splitlines() == ["| mode | B | env-steps/s |", "|---|---|---|", "| m1 | 4 | 12,346 |", "| m2 | 16 |  |"]
    # an empty format spec is str(value): a float keeps its digits, a list its brackets (not eval.tables.fmt)
    t2 = harness.markdown_table([harness.Result("c", {"x": 0.123456, "l": [1, 2]})], [("x", "x", ""), ("l", "l", "")])
    assert t2.splitlines()[2] == "| 0.123456 | [1, 2] |"


def test_time_fn_budget_sets_repeats_and_the_estimate_is_a_warmup():
    """With budget_s: one warm call sets the repeat count (clamped) and counts as the first warm-up."""
    wall, cpu = _Clock(), _Clock()
    calls = []

    def fn(x):
        calls.append(x)
        return _Pending(wall, cpu, 0.5 if len(calls) == 1 else 0.1)  # first call 0.5 s, then 0.1 s each

    t, exe = harness.time_fn(fn, 1.0, warmup=3, repeats=2, budget_s=1.0, max_repeats=50, return_executable=True,
                             clock=wall, cpu_clock=cpu)
    assert exe is fn and t.compile_s is None and t.first_call_s == 0.5
    # budget 1 s / 0.1 s -> 10 timed calls; warm-ups: those within budget/4 (2), the estimating call one of them
    assert t.repeats == 10 and t.warmup == 2 and len(calls) == 1 + 2 + 10
    wall.now, calls[:] = 0.0, []
    t = harness.time_fn(fn, 1.0, warmup=3, repeats=2, budget_s=0.05, max_repeats=50, clock=wall, cpu_clock=cpu)
    assert t.repeats == 2 and t.warmup == 1 and len(calls) == 1 + 1 + 2  # slow call: at least `repeats`, one warm-up
    wall.now, calls[:] = 0.0, []
    t = harness.time_fn(fn, 1.0, warmup=0, repeats=2, budget_s=100.0, max_repeats=7, clock=wall, cpu_clock=cpu)
    assert t.repeats == 7 and t.warmup == 1  # capped at max_repeats; the estimating call is always made
    with pytest.raises(ValueError, match="budget_s"):
        harness.time_fn(fn, 1.0, budget_s=0.0)
    with pytest.raises(ValueError, match="max_repeats"):
        harness.time_fn(fn, 1.0, repeats=5, budget_s=1.0, max_repeats=2)


def test_time_fn_returns_the_compiled_executable():
    import jax
    import jax.numpy as jnp

    f = jax.jit(lambda x: x * 3.0)
    t, exe = harness.time_fn(f, jnp.ones(4), warmup=0, repeats=2, return_executable=True)
    assert t.compile_s > 0 and exe is not f and not hasattr(exe, "lower")  # the compiled one, not the jit wrapper
    np.testing.assert_allclose(exe(jnp.ones(4)), 3.0)


def test_markdown_table_is_written_by_eval_tables(monkeypatch):
    from jaxfollow.eval import tables

    seen = {}

    def spy(rows, columns, **kw):
        seen.update(rows=rows, columns=columns, **kw)
        return "spy"

    monkeypatch.setattr(tables, "markdown_table", spy)
    rows = [harness.Result("a", {"episodes": 4}, {"steps_per_s": 1.5})]
    assert harness.markdown_table(rows, [("case", "name", ""), ("env-steps/s", "steps_per_s", ".1f")]) == "spy"
    assert seen["rows"] == [{"name": "a", "steps_per_s": 1.5}] and seen["columns"] == ["name", "steps_per_s"]
    assert seen["headers"] == {"name": "case", "steps_per_s": "env-steps/s"}
    with pytest.raises(ValueError, match="more than one column"):
        harness.markdown_table(rows, [("a", "episodes", ""), ("b", "episodes", ".1f")])


def test_interleaved_rotates_the_order_and_times_each_case():
    calls = []
    ticks = iter(range(10_000))

    def clock():
        return float(next(ticks))

    cases = {name: (lambda n=name: calls.append(n), ()) for name in ("a", "b", "c")}
    t = harness.interleaved(cases, rounds=3, warmup=1, clock=clock, cpu_clock=lambda: 0.0)
    assert calls[:3] == ["a", "b", "c"]  # the warm-up round
    assert calls[3:] == ["a", "b", "c", "b", "c", "a", "c", "a", "b"]  # rotated by one each round
    assert set(t) == {"a", "b", "c"} and all(x.repeats == 3 and x.warmup == 1 and x.compile_s is None for x in t.values())
    assert all(x.p50_s == 1.0 and x.first_call_s == 1.0 for x in t.values())  # one tick per call on the fake clock
    with pytest.raises(ValueError, match="at least one case"):
        harness.interleaved({})
    with pytest.raises(ValueError, match="rounds >= 1"):
        harness.interleaved(cases, rounds=0)


def test_interleaved_budget_stops_early():
    ticks = iter(range(10_000))
    t = harness.interleaved({"a": (lambda: None, ())}, rounds=100, warmup=0, budget_s=5.0,
                            clock=lambda: float(next(ticks)), cpu_clock=lambda: 0.0)
    # one tick per clock read: start 0; rounds 0-2 read 1-6; the check after round 2 reads 7 > 5: stop
    assert t["a"].repeats == 3 and t["a"].samples_s == (1.0, 1.0, 1.0)


@pytest.mark.slow  # numba's compile and the goal-mode step and plan compiles, ~50 s: out of CI (run with -m slow)
def test_world_throughput_ratios_and_batch1_on_a_tiny_run():
    """The interleaved ratio run and the batch-1 timings that ``make bench`` prints (tiny sizes)."""
    from jaxfollow.benchmarks.reference_worlds import numba_world

    wt = world_throughput
    q = wt.interleaved_ratios(8, 3, rounds=2)
    assert q["B"] == 8
    assert q["jax_noiseless"] > 0 and q["jax_noisy"] > 0 and q["noise_cost"] > 0
    if numba_world.available():
        assert q["numba_lanes"] > 0
        np.testing.assert_allclose(q["jax_vs_numba_lanes"], q["jax_noiseless"] / q["numba_lanes"])
    else:
        assert q["numba_lanes"] is None and q["jax_vs_numba_lanes"] is None
    b1 = wt.batch1_times(repeats=3)
    assert set(b1) == {"world_step_velocity", "world_step_goal", "plan_step"}
    for v in b1.values():
        assert 0 < v["best_ms"] <= v["p50_ms"] and np.isfinite(v["p50_ms"])
