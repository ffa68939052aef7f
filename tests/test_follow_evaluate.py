"""evaluate(): output keys and values on tiny scenarios with in-test policies (no planner compile)."""

from typing import Any, Callable

import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from jaxfollow.eval.follow import to_markdown
from jaxfollow.follow import episodes, policies, scenarios
from jaxfollow.follow import world
from jaxfollow.follow.world import actions

REQUIRED = ("distance_mean", "distance_std", "angle_mean", "angle_std", "reward", "in_band",
            "collisions", "lost", "min_distance", "jerk")
FAST = dict(goal_controller="pursuit", noise_pos=0.0, noise_heading=0.0, noise_vel=0.0)


@struct.dataclass
class _Policy:
    act: Callable = struct.field(pytree_node=False)
    init_state: Callable = struct.field(pytree_node=False)
    params: Any = None
    action_type: str = struct.field(pytree_node=False, default="goal")
    name: str = struct.field(pytree_node=False, default="")


def _ahead(params, state, obs, key):
    h = obs.person_heading
    g = obs.person_xy + 1.5 * jnp.stack([jnp.cos(h), jnp.sin(h)])
    return actions.world_goal_to_action(g, obs), state + 1


def _straight(start, steps=10, speed=0.6, name=""):
    tab = np.zeros((steps + 1, 5), np.float32)
    tab[:, 0] = np.arange(steps + 1) * 0.2 * speed
    tab[:, 3] = speed
    return scenarios.make(tab, start, name=name)


def test_evaluate_keys_and_values():
    pol = _Policy(act=_ahead, init_state=lambda k, o: jnp.zeros((), jnp.int32))
    sc = {"ahead": _straight((1.5, 0.0)), "side": _straight((1.5, 60.0), steps=8)}
    res = episodes.evaluate(pol, sc, n_episodes=2, seed=0, env_config=FAST)
    assert set(res) == {"ahead", "side"}
    for m in res.values():
        assert set(REQUIRED) <= set(m)
        assert all(np.isfinite(m[k]) for k in REQUIRED)
        assert 0.0 <= m["in_band"] <= 1.0 and m["min_distance"] <= m["distance_mean"]
    assert res["ahead"]["steps"] == 10 and res["side"]["steps"] == 8  # each truncated at its own length
    assert abs(res["ahead"]["angle_mean"]) < 5.0 and res["side"]["angle_mean"] > 10.0
    assert res["ahead"]["reward"] > res["side"]["reward"]
    md = to_markdown(res, "t")
    assert "| ahead |" in md and "| side |" in md
    assert "ang. jerk (rad/s³)" in md and "spin (rad)" in md and f"{res['ahead']['path_length']:.2f}" in md


def test_evaluate_counts_collisions_and_stops_episodes():
    drive = _Policy(act=lambda p, s, o, k: (jnp.array([1.0, 0.0]), s), init_state=lambda k, o: (), action_type="velocity")
    sc = [_straight((1.5, 180.0), steps=20, name="behind")]
    res, roll = episodes.evaluate(drive, sc, n_episodes=1, env_config=FAST, return_rollouts=True)
    m = res["behind"]
    assert m["collisions"] == 1.0 and m["steps"] < 20
    r = roll["behind"]
    n = int(r["valid"].sum())
    assert r["distance"][0, n - 1] < 0.5 and (r["valid"][0, n:] == 0).all()
    # the reward sums only the steps before the end
    np.testing.assert_allclose(m["reward"], r["reward"][0, :n].sum(), rtol=1e-6)


def test_evaluate_rejects_bad_input():
    pol = _Policy(act=_ahead, init_state=lambda k, o: jnp.zeros(()))
    with pytest.raises(ValueError, match="suite"):
        episodes.evaluate(pol, "table9")
    with pytest.raises(ValueError):
        episodes.evaluate(pol, {"x": 3})
    with pytest.raises(ValueError):
        episodes.evaluate(object(), "table3_1")


def test_named_policies_resolve():
    policies = pytest.importorskip("jaxfollow.follow.policies")
    for name in ("hc", "heuristic"):
        p = policies.resolve(name)
        assert hasattr(p, "act") and p.action_type in ("goal", "velocity")


def test_plot_rollouts_writes_png(tmp_path):
    from jaxfollow.viz.follow import plot_rollouts

    pol = _Policy(act=_ahead, init_state=lambda k, o: jnp.zeros((), jnp.int32))
    _, rolls = episodes.evaluate(pol, {"a": _straight((1.5, 0.0)), "b": _straight((1.5, 90.0))}, n_episodes=1,
                                   env_config=FAST, return_rollouts=True)
    out = plot_rollouts(rolls, str(tmp_path / "fig.png"), suptitle="t")
    with open(out, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError):
        plot_rollouts({}, str(tmp_path / "x.png"))


@struct.dataclass
class _PredState:
    pred: Any


def test_rollout_compiled_once_and_prediction_handover():
    """Equal fresh policies reuse one compiled rollout; pass_prediction needs a policy returning GoalActions."""
    import dataclasses

    @dataclasses.dataclass(frozen=True)
    class Ahead:
        d: float

        def __call__(self, params, state, obs, key):
            return _ahead(params, state, obs, key)

    def mk():
        return _Policy(act=Ahead(1.5), init_state=_zero_state)

    sc = {"a": _straight((1.5, 0.0)), "b": _straight((1.5, 30.0), steps=7)}
    r1 = episodes.evaluate(mk(), sc, n_episodes=1, env_config=FAST)
    n = episodes._run_cached._cache_size()
    r2 = episodes.evaluate(mk(), {"c": _straight((1.5, 90.0), steps=10)}, n_episodes=2, env_config=FAST)
    assert episodes._run_cached._cache_size() == n  # same padded batch and length: no recompilation
    assert r1["a"]["steps"] == 10 and r2["c"]["steps"] == 10
    with pytest.raises(ValueError, match="pred"):
        episodes.evaluate(mk(), sc, n_episodes=1, env_config=FAST, pass_prediction=True)
    # a prediction in the policy state alone does not reach the world (no duck typing of the state)
    pol = _Policy(act=lambda p, s, o, k: (jnp.zeros(2), s), init_state=lambda k, o: _PredState(pred=jnp.zeros((10, 2))))
    with pytest.raises(ValueError, match="GoalAction"):
        episodes.evaluate(pol, sc, n_episodes=1, env_config=FAST, pass_prediction=True)
    # a policy returning a GoalAction is accepted (pursuit mode ignores its prediction); rollouts log the action
    pol = _Policy(act=lambda p, s, o, k: (actions.GoalAction(jnp.full(2, 0.3), jnp.zeros((10, 2))), s),
                  init_state=_zero_state)
    res, roll = episodes.evaluate(pol, sc, n_episodes=1, env_config=FAST, pass_prediction=True, return_rollouts=True)
    assert set(res) == {"a", "b"}
    np.testing.assert_allclose(roll["a"]["action"], 0.3)
    with pytest.raises(ValueError, match="no person prediction"):
        episodes.evaluate("heuristic", sc, pass_prediction=True)


def _zero_state(k, o):
    return jnp.zeros((), jnp.int32)


def test_summarize_jerk_is_the_second_difference():
    """jerk = mean |second difference of v| / dt^2 (not the first difference)."""
    n, dt = 10, 0.2
    k = np.arange(n + 1, dtype=np.float64)
    robot = np.zeros((1, n + 1, 5))
    robot[0, :, 3] = 0.01 * k**2  # v: constant second difference 0.02 m/s
    robot[0, :, 4] = 0.05 * k  # w: linear, second difference 0
    person = np.zeros((1, n + 1, 5))
    person[0, :, 0] = 1.5 + robot[0, :, 0]  # 1.5 m ahead, standing
    res = dict(robot=robot, person=person, valid=np.ones((1, n)), distance=np.full((1, n), 1.5),
               angle=np.zeros((1, n)), reward=np.zeros((1, n)), collision=np.zeros((1, n)), lost=np.zeros((1, n)))
    m = episodes.summarize(res, dt)
    assert m["jerk"] == pytest.approx(0.02 / dt**2, rel=1e-9)
    assert m["angular_jerk"] == pytest.approx(0.0, abs=1e-9)
    assert m["in_band"] == 1.0 and m["steps"] == n
    cfg = episodes.world.EnvConfig(target_distance=2.5)  # the band follows the config
    assert episodes.summarize(res, dt, config=cfg)["in_band"] == 0.0


def test_time_to_collision_by_hand():
    """Constant velocities until the two are 0.5 m apart; 0 inside; the cap when they never close in."""
    P = lambda x, y, h, v: np.array([x, y, h, v, 0.0])  # noqa: E731
    ttc = episodes.time_to_collision
    assert ttc(P(2, 0, 0, 0), P(0, 0, 0, 1.0)) == pytest.approx(1.5)  # 2 m -> 0.5 m at 1 m/s
    assert ttc(P(3, 0, np.pi, 1.0), P(0, 0, 0, 0.5)) == pytest.approx(2.5 / 1.5)  # head-on at 1.5 m/s
    assert ttc(P(2, 0, 0, 1.0), P(0, 0, 0, 1.0)) == episodes.TTC_CAP_S  # same velocity: never closer
    assert ttc(P(2, 0, 0, 0), P(0, 0, np.pi, 1.0)) == episodes.TTC_CAP_S  # driving away
    assert ttc(P(2, 1.0, 0, 0), P(0, 0, 0, 1.0)) == episodes.TTC_CAP_S  # passes 1 m to the side
    assert ttc(P(2, 0.3, 0, 0), P(0, 0, 0, 1.0)) == pytest.approx(2 - np.sqrt(0.25 - 0.09))  # grazes at 0.3 m
    assert ttc(P(0.3, 0, 0, 0), P(0, 0, 0, 1.0)) == 0.0  # already within 0.5 m
    assert ttc(P(30, 0, 0, 0), P(0, 0, 0, 1.0)) == episodes.TTC_CAP_S  # 29.5 s away: capped
    # batched, as summarize calls it
    np.testing.assert_allclose(ttc(np.stack([P(2, 0, 0, 0), P(0.3, 0, 0, 0)]), np.stack([P(0, 0, 0, 1.0)] * 2)), [1.5, 0.0])


def test_summarize_gives_the_proxemic_shares_and_the_smallest_time_to_collision():
    """Distances 0.4 / 1.0 / 1.5 m on 1 / 3 / 6 of 10 steps: intimate 0.1, personal 0.4; min TTC per episode, meaned."""
    n, dt = 10, 0.2
    d = np.array([[0.4] + [1.0] * 3 + [1.5] * 6, [1.5] * 10])
    robot = np.zeros((2, n + 1, 5))
    robot[0, 3, 3] = 1.0  # episode 0: after step 2 the robot drives at 1 m/s towards a person 2 m ahead
    person = np.zeros((2, n + 1, 5))
    person[:, :, 0] = 2.0
    res = dict(robot=robot, person=person, valid=np.ones((2, n)), distance=d, angle=np.zeros((2, n)),
               reward=np.zeros((2, n)), collision=np.zeros((2, n)), lost=np.zeros((2, n)))
    m = episodes.summarize(res, dt)
    assert m["intimate"] == pytest.approx(1 / 20) and m["personal"] == pytest.approx(4 / 20)
    assert m["min_ttc"] == pytest.approx((1.5 + episodes.TTC_CAP_S) / 2)
    md = to_markdown({"s": m})
    assert "| < 0.45 m | < 1.2 m | min TTC (s) |" in md and "| 0.05 | 0.20 | 5.75 |" in md


def test_rounded_episode_length_shares_the_rollout_and_leaves_results_as_they_were(monkeypatch):
    """Suites run for their longest episode rounded up to 100 steps: a 12- and a 60-step suite share one
    compiled rollout, and with observation noise on (per-step keys) every metric equals the unrounded run."""
    assert [episodes._padded_steps(n) for n in (1, 80, 100, 101)] == [100, 100, 100, 200]
    noisy = dict(goal_controller="pursuit")
    sc = {"a": _straight((1.5, 0.0), steps=12), "b": _straight((1.5, 45.0), steps=9)}
    pol = _Policy(act=_ahead, init_state=_zero_state)
    got, roll = episodes.evaluate(pol, sc, n_episodes=2, seed=3, env_config=noisy, return_rollouts=True)
    n = episodes._run_cached._cache_size()
    episodes.evaluate(pol, {"c": _straight((1.5, 90.0), steps=60)}, n_episodes=2, seed=3, env_config=noisy)
    assert episodes._run_cached._cache_size() == n
    assert roll["a"]["robot"].shape[1] == 13 and roll["a"]["reward"].shape[1] == 12  # cut back to the longest
    assert got["a"]["steps"] == 12 and got["b"]["steps"] == 9
    monkeypatch.setattr(episodes, "_padded_steps", lambda steps: steps)
    want, roll_want = episodes.evaluate(pol, sc, n_episodes=2, seed=3, env_config=noisy, return_rollouts=True)
    for k, v in roll_want["a"].items():
        np.testing.assert_array_equal(roll["a"][k], v)
    assert world.EnvConfig(**noisy).noise_pos > 0  # the observations are noisy: each step draws from its key
    for name in sc:
        for k, v in want[name].items():
            assert got[name][k] == v or (np.isnan(v) and np.isnan(got[name][k])), (name, k)


def test_replays_reuse_the_run_episode_which_equals_the_setting_alone(tmp_path, monkeypatch):
    """The first episode of a setting in a large batch (80 episodes, padded to 128) is the episode that setting
    gives alone (padded to 64): each episode's keys do not depend on the batch, observation noise on.  So
    ``write_replays`` replays a kept rollout without running anything again."""
    from PIL import Image

    from jaxfollow.eval import follow

    noisy = dict(goal_controller="pursuit")
    sc = {"a": _straight((1.5, 0.0), steps=12), "b": _straight((1.5, 45.0), steps=9)}
    pol = _Policy(act=_ahead, init_state=_zero_state, name="policy")
    _, many = episodes.evaluate(pol, sc, n_episodes=40, seed=5, env_config=noisy, return_rollouts=True)
    _, alone = episodes.evaluate(pol, {"a": sc["a"]}, n_episodes=1, seed=5, env_config=noisy, return_rollouts=True)
    for k, v in alone["a"].items():
        np.testing.assert_array_equal(many["a"][k][:1], v, err_msg=k)
    assert not np.array_equal(many["a"]["robot"][0], many["a"]["robot"][1])  # the episodes do differ

    def no_run(*a, **kw):
        raise AssertionError("a kept rollout was evaluated again")

    monkeypatch.setattr(episodes, "evaluate", no_run)
    gifs = follow.write_replays([pol], {"s": sc}, tmp_path, per_suite=1, rollouts={"policy": {"s": many}})
    assert [p.relative_to(tmp_path).as_posix() for p in gifs] == ["replays/policy/s__a.gif"]
    with Image.open(gifs[0]) as im:
        assert im.n_frames == 12
    with pytest.raises(AssertionError, match="evaluated again"):  # a setting not kept is run
        follow.write_replays([pol], {"s": sc}, tmp_path, per_suite=2, rollouts={"policy": {"s": {"a": many["a"]}}})
