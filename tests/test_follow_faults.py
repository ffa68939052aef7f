"""Tracker faults of the follow-ahead world: latency, lost bursts, jitter, identity jumps, and the
policies and tables through them (follow.world.faults)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow import follow
from jaxfollow.follow import world
from jaxfollow.follow.policies import ekf as ekf_lib, hc_policy
from jaxfollow.follow.world import faults as faults_lib
from jaxfollow.follow.world.obs import Observation

from test_follow_predictive import _ahead_predictor, _walker

QUIET = dict(action="velocity", noise_pos=0.0, noise_heading=0.0, noise_vel=0.0)
DT = 0.2


def _line(steps=40, speed=1.0):
    """A person walking along +x at ``speed`` m/s (x = speed * dt * t)."""
    t = np.arange(steps + 1)
    person = np.stack([speed * DT * t, np.zeros_like(t), 0 * t, speed + 0 * t, 0 * t], -1).astype(np.float32)
    return world.scenario.make(person, robot_start=(1.5, 0.0), name="line")


def _observed(faults, n_episodes=1, steps=40, seed=0):
    """``(xy (B, steps + 1, 2), age, lost (B, steps + 1))`` the observations of a robot standing still."""
    cfg = world.EnvConfig(**QUIET, episode_steps=10_000, faults=faults)
    sc = jax.tree_util.tree_map(lambda x: jnp.stack([x] * n_episodes), _line(steps))

    @jax.jit
    def run(keys):
        st = world.reset_batch(keys, sc, cfg)

        def body(st, _):
            st = world.step_batch(st, jnp.zeros((n_episodes, 2)), cfg)
            return st, (st.obs.person_xy, st.obs.person_age, st.obs.person_lost)

        _, seq = jax.lax.scan(body, st, None, length=steps)
        first = (st.obs.person_xy, st.obs.person_age, st.obs.person_lost)
        return [jnp.concatenate([a[None], b]).swapaxes(0, 1) for a, b in zip(first, seq)]

    return [np.asarray(x) for x in run(jax.random.split(jax.random.PRNGKey(seed), n_episodes))]


def test_delay_shows_the_person_two_steps_late():
    xy, age, lost = _observed({"delay": 0.4}, steps=6)
    # the detection at step t is the person at max(t - 2, 0): x = 0.2 * max(t - 2, 0)
    np.testing.assert_allclose(xy[0, :, 0], 0.2 * np.maximum(np.arange(7) - 2, 0), atol=1e-6)
    np.testing.assert_allclose(age, 0.4, atol=1e-6)  # the detection's time stamp: 0.4 s old
    assert np.all(lost == 0)


def test_lost_bursts_repeat_the_last_detection_and_count_its_age():
    xy, age, lost = _observed({"drop": 0.2}, n_episodes=128, steps=80)
    lost = lost > 0
    np.testing.assert_array_equal(lost, age > 0)  # no latency: the age is the time lost
    assert not lost[:, 0].any()  # the first detection is fresh
    # a lost step repeats the previous observation; a fresh one is the true position
    prev = xy[:, :-1]
    np.testing.assert_array_equal(xy[:, 1:][lost[:, 1:]], prev[lost[:, 1:]])
    np.testing.assert_allclose(xy[..., 0][~lost], (0.2 * np.arange(81))[None].repeat(128, 0)[~lost], atol=1e-5)
    # the age counts the steps since the last fresh detection: 0.2, 0.4, ...
    step_age = np.where(lost[:, 1:], age[:, :-1] + DT, 0.0)
    np.testing.assert_allclose(age[:, 1:], step_age, atol=1e-6)
    assert age.max() <= 1.0 + 1e-6  # bursts of at most 1 s = 5 steps
    assert abs(lost[:, 1:].mean() - 0.2) < 0.02  # the long-run share is the drop share (128 x 80 steps)
    assert np.isclose(age, 1.0, atol=1e-6).any()  # bursts run up to 5 steps


def test_burst_hand_cases():
    key = jax.random.PRNGKey(0)
    on, left = faults_lib._burst(key, jnp.int32(3), 0.0, 5)  # inside a burst: on, one step fewer to come
    assert bool(on) and int(left) == 2
    on, left = faults_lib._burst(key, jnp.int32(1), 0.0, 5)  # its last step: the next one is marked fresh
    assert bool(on) and int(left) == -1
    on, left = faults_lib._burst(key, jnp.int32(-1), 0.999, 5)  # right after a burst: never lost
    assert not bool(on) and int(left) == 0
    ons = [bool(faults_lib._burst(k, jnp.int32(0), 0.0, 5)[0]) for k in jax.random.split(key, 50)]
    assert not any(ons)  # share 0: never starts
    # share 0.5 with bursts of one step: q = f / (1 - f) = 1 -> every free step starts one, of one step
    outs = [faults_lib._burst(k, jnp.int32(0), 0.5, 1) for k in jax.random.split(key, 20)]
    assert all(bool(o) and int(l) == -1 for o, l in outs)


def test_identity_jumps_leap_to_a_nearby_pedestrian_for_a_few_steps():
    xy, age, _ = _observed({"jump": 0.1}, n_episodes=64, steps=80)
    true_x = 0.2 * np.arange(81)
    off = np.linalg.norm(xy - np.stack([true_x, 0 * true_x], -1)[None], axis=-1)
    on = off > 1e-4
    assert abs(on.mean() - 0.1) < 0.02
    assert off[on].min() >= 0.6 - 1e-5 and off[on].max() <= 1.2 + 1e-5
    runs = [len(r) for e in on for r in "".join("1" if v else "0" for v in e).split("0") if r]
    assert max(runs) == faults_lib.JUMP_STEPS  # one jump is 1-3 steps, jumps apart
    assert np.all(age == 0)  # a jump is a wrong detection, not a lost one


def test_jitter_is_the_given_std_on_the_position():
    xy, _, _ = _observed({"jitter": 0.05}, n_episodes=64, steps=40)
    err = xy - np.stack([0.2 * np.arange(41), np.zeros(41)], -1)[None]
    assert abs(err.std() - 0.05) < 0.004 and abs(err.mean()) < 0.005


def test_randomized_levels_are_drawn_per_episode_within_the_given_ones():
    f = faults_lib.Faults(drop=0.3, jitter=0.04, delay=0.6, jump=0.1, randomize=True)
    lv = np.stack([np.asarray(faults_lib.track_init(k, f, DT).levels) for k in jax.random.split(jax.random.PRNGKey(0), 64)])
    top = np.array([0.3, 0.04, 3.0, 0.1])
    assert np.all(lv >= 0) and np.all(lv <= top + 1e-6)
    assert np.all(lv[:, 2] == np.round(lv[:, 2]))  # delay in whole steps
    assert lv[:, 0].std() > 0.05  # they differ between episodes
    fixed = np.asarray(faults_lib.track_init(jax.random.PRNGKey(0), f.__class__(drop=0.3, delay=0.6), DT).levels)
    np.testing.assert_allclose(fixed, [0.3, 0.0, 3.0, 0.0], atol=1e-6)


def test_an_episodes_tracker_scale_multiplies_the_levels_and_zero_is_a_perfect_tracker():
    f = faults_lib.Faults(drop=0.2, jitter=0.04, delay=0.4, jump=0.1)
    lv = faults_lib.track_init(jax.random.PRNGKey(0), f, DT, scale=0.5).levels
    np.testing.assert_allclose(np.asarray(lv), [0.1, 0.02, 1.0, 0.05], rtol=1e-6)  # a 2-step delay -> 1
    assert float(faults_lib.track_init(jax.random.PRNGKey(0), f, DT).levels[2]) == 2.0
    noisy = dict(action="velocity", episode_steps=10_000)  # the world's own observation noise on
    faulty_cfg, clean_cfg = world.EnvConfig(**noisy, faults=f), world.EnvConfig(**noisy)
    reset, step = jax.jit(world.reset, static_argnums=2), jax.jit(world.step, static_argnums=2)
    sc = _line(20)

    def walk(scen, cfg):
        st = reset(jax.random.PRNGKey(3), scen, cfg)
        out = [st]
        for _ in range(12):
            st = step(st, jnp.zeros(2), cfg)
            out.append(st)
        return out

    perfect, clean = walk(sc.replace(tracker=jnp.asarray(0.0)), faulty_cfg), walk(sc, clean_cfg)
    scaled, faulty = walk(sc.replace(tracker=jnp.asarray(1.0)), faulty_cfg), walk(sc, faulty_cfg)
    for a, b in [*zip(perfect, clean), *zip(scaled, faulty)]:  # every draw as in the run it stands for
        np.testing.assert_array_equal(np.asarray(a.key), np.asarray(b.key))
        np.testing.assert_array_equal(np.asarray(a.obs.vector), np.asarray(b.obs.vector))
    assert all(float(p.obs.person_lost) == 0.0 and float(p.obs.person_age) == 0.0 for p in perfect)
    assert not all(np.array_equal(np.asarray(a.obs.vector), np.asarray(c.obs.vector)) for a, c in zip(faulty, clean))
    with pytest.raises(ValueError, match="no tracker faults"):
        follow.episodes.evaluate_tracked("hc", {"walk": sc}, None, n_episodes=1)


def test_bad_fault_settings_are_named():
    with pytest.raises(ValueError, match="unknown keys"):
        faults_lib.Faults.from_dict({"dropout": 0.2})
    with pytest.raises(ValueError, match="drop and jump"):
        faults_lib.Faults(drop=1.0)
    with pytest.raises(ValueError, match="delay"):
        faults_lib.Faults(delay=-0.1)
    assert world.EnvConfig.from_dict({"faults": {"drop": 0.2}}).faults == faults_lib.Faults(drop=0.2)
    assert not faults_lib.Faults().active


def test_hc_only_predicts_through_a_lost_detection():
    pol = hc_policy()
    o = Observation(vector=jnp.zeros(100), robot_pose=jnp.zeros(3), robot_vel=jnp.zeros(2),
                    person_xy=jnp.array([0.0, 0.0]), person_heading=jnp.zeros(()), person_joints=jnp.zeros((17, 3)),
                    t=jnp.zeros(()))
    st = pol.init_state(jax.random.PRNGKey(0), o)
    far = o.replace(person_xy=jnp.array([3.0, 0.0]), t=jnp.asarray(0.2))
    _, fresh = pol.act(None, st, far, None)
    _, blind = pol.act(None, st, far.replace(person_age=jnp.asarray(0.2), person_lost=jnp.asarray(1.0)), None)
    expect = ekf_lib.ekf_predict(st.ekf, 0.2, ekf_lib.EKFParams())
    np.testing.assert_allclose(np.asarray(blind.ekf.mean), np.asarray(expect.mean), atol=1e-6)
    assert float(fresh.ekf.mean[0]) > 1.0  # a fresh detection pulls it


def test_prediction_policy_rolls_its_forecast_on_through_a_lost_detection():
    pol = follow.policies.predictive.prediction_policy(_ahead_predictor())
    cfg = world.EnvConfig(goal_controller="pursuit", noise_pos=0.0, noise_heading=0.0, noise_vel=0.0)
    st = world.reset(jax.random.PRNGKey(0), _walker(), cfg)
    ps = pol.init_state(jax.random.PRNGKey(1), st.obs)
    for _ in range(4):
        st = world.step(st, jnp.zeros(2), cfg)
        _, ps = pol.act(pol.params, ps, st.obs, jax.random.PRNGKey(2))
    _, blind = pol.act(pol.params, ps, st.obs.replace(person_age=jnp.asarray(0.2), person_lost=jnp.asarray(1.0)),
                       jax.random.PRNGKey(2))
    # the newest kept frame is the last forecast 0.2 s on (frame 2 at 10 Hz), not the repeated detection
    np.testing.assert_allclose(np.asarray(blind.frames[-1]), np.asarray(ps.future[1]), atol=1e-6)
    assert float(jnp.abs(blind.frames[-1] - st.obs.person_joints).max()) > 0.05


@pytest.mark.parametrize("policy", ["hc", "heuristic"])
def test_policies_keep_following_through_every_fault_and_say_how_long_they_were_blind(policy):
    suite = {"walk": _line(40, speed=0.8)}
    faults = {"drop": 0.2, "jitter": 0.03, "delay": 0.2, "jump": 0.05}
    compiled = follow.episodes._run_cached._cache_size()
    both = follow.episodes.evaluate_tracked(policy, suite, faults, n_episodes=8)
    assert follow.episodes._run_cached._cache_size() == compiled + 1  # both conditions, one compiled rollout
    clean, hurt = both["clean"]["walk"], both["faults"]["walk"]
    assert clean["blind_steps"] == 0.0 and clean["blind_max_s"] == 0.0
    assert 2.0 < hurt["blind_steps"] < 14.0  # about 20 % of 40 steps
    assert 0.2 <= hurt["blind_max_s"] <= 1.0 + 1e-6
    assert all(np.isfinite(v) for v in hurt.values())
    assert hurt["collisions"] == 0.0


def test_the_clean_half_of_one_rollout_is_the_clean_rollout():
    suite = {"walk": _line(40, speed=0.8)}
    faults = {"drop": 0.2, "jitter": 0.03, "delay": 0.2, "jump": 0.05}
    both = follow.episodes.evaluate_tracked("hc", suite, faults, n_episodes=8)
    assert both["clean"] == follow.evaluate("hc", suite, n_episodes=8)  # draw for draw (the faulty half: the test above)


def test_guarded_policy_hands_the_goal_to_the_tracker_when_the_model_errs():
    """AheadTask's model says the person walks on at 1 m/s; the person stands: the model's forecasts
    miss by 0.6 m, the EKF's do not, so the goal's weight moves to HC's."""
    pol = follow.policies.predictive.prediction_policy(_ahead_predictor(), guard=True)
    cfg = world.EnvConfig(goal_controller="pursuit", noise_pos=0.0, noise_heading=0.0, noise_vel=0.0)
    stand = _walker(speed=0.0)
    st = world.reset(jax.random.PRNGKey(0), stand, cfg)
    ps = pol.init_state(jax.random.PRNGKey(1), st.obs)
    assert abs(float(ps.guard.weight) - 0.5) < 1e-6
    weights = []
    for _ in range(15):
        st = world.step(st, jnp.zeros(2), cfg)
        _, ps = pol.act(pol.params, ps, st.obs, jax.random.PRNGKey(2))
        weights.append(float(ps.guard.weight))
    assert weights[-1] > 0.9 and weights[-1] > weights[3]
    plain = follow.policies.predictive.prediction_policy(_ahead_predictor())
    ps0 = plain.init_state(jax.random.PRNGKey(1), st.obs)
    _, ps0 = plain.act(plain.params, ps0, st.obs, jax.random.PRNGKey(2))
    hip = np.asarray(st.obs.person_joints[0, :2])
    # plain: 0.5 s + 1.5 m ahead of the hip on the walk that does not happen; guarded: near HC's 1.5 m
    assert np.linalg.norm(np.asarray(ps0.goal) - hip) > 1.9
    assert np.linalg.norm(np.asarray(ps.goal) - hip) < 1.65
