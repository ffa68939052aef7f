"""Prediction-driven following (thesis §3.3.1): goal geometry, history resampling, the policy
in the world with a predictor whose future is known, and the world's pose-estimator noise."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow import follow, skeleton
from jaxfollow.data.clip import MotionClip
from jaxfollow.follow import scenarios, world
from jaxfollow.follow.policies import predictive
from jaxfollow.follow.world.actions import GoalAction
from jaxfollow.follow.world.obs import VEL_SCALE, Observation
from jaxfollow.predictor import load_predictor

from conftest import standing_pose, walking_joints
from test_predict import AheadTask
from test_training import tiny_config

FAST = dict(goal_controller="pursuit", noise_pos=0.0, noise_heading=0.0, noise_vel=0.0)


def _future(frames=20, speed=1.0, dt=0.1):
    """The standing pose (facing +x) moving along +x: hip x = speed * dt * k, k = 1..frames."""
    f = np.repeat(standing_pose()[None], frames, 0)
    f[..., 0] += speed * dt * np.arange(1, frames + 1)[:, None]
    return jnp.asarray(f)


@pytest.mark.parametrize("mode,side,expect", [
    ("ahead", 1.0, (3.5, 0.0)), ("beside", 1.0, (2.0, 1.5)), ("beside", -1.0, (2.0, -1.5)),
    ("variable", 1.0, (4.5, 0.0)),  # speed 1 m/s: 1.5 + 1.0 * 1 = 2.5 m (max_distance)
])
def test_goal_from_the_predicted_hip_line(mode, side, expect):
    s = predictive.PredictiveSettings(mode=mode, side=side)
    goal, heading = predictive.goal_from_future(_future(), 19, s)
    np.testing.assert_allclose(np.asarray(goal), expect, atol=1e-5)
    assert abs(float(heading)) < 1e-6
    # a person turned by 90 degrees: the goal turns with the hip line
    turned = skeleton.rotate_yaw(np.asarray(_future()), np.full((20, 1), np.pi / 2))
    goal_t, heading_t = predictive.goal_from_future(jnp.asarray(turned), 19, s)
    np.testing.assert_allclose(np.asarray(goal_t), (-expect[1], expect[0]), atol=1e-5)
    assert abs(float(heading_t) - np.pi / 2) < 1e-5


def test_history_and_prediction_resampling():
    geo = predictive._geometry(5, 20, predictive.PredictiveSettings())
    assert geo.n_frames == 3 and geo.goal_frame == 4  # 0.4 s of history at 5 Hz; 0.5 s ahead = frame 5
    np.testing.assert_allclose(geo.past_w.sum(1), 1.0, atol=1e-6)
    np.testing.assert_allclose(geo.past_w[1], [0.5, 0.5, 0.0], atol=1e-6)  # -0.3 s between -0.4 and -0.2
    np.testing.assert_allclose(geo.past_w[-1], [0.0, 0.0, 1.0], atol=1e-6)
    assert geo.pred_w.shape == (6, 20)
    np.testing.assert_allclose(geo.pred_w[0, 2], 1.0)  # 0.3 s ahead = the third predicted frame
    assert predictive._geometry(5, 20, predictive.PredictiveSettings(goal_horizon=2.0)).goal_frame == 19


def _ahead_predictor():
    cfg = tiny_config(**{"data.canonical": "facing"})
    return load_predictor(config=cfg, random_init=True, task=AheadTask(cfg))


def _walker(steps=30, speed=1.0, robot_start=(1.5, 0.0)):
    clip = MotionClip(joints=walking_joints(int(steps * 2 + 20), speed=speed), fps=10.0, name="walk")
    return scenarios.from_clip(clip, robot_start=robot_start, max_steps=steps)


def test_policy_goal_and_person_pred_follow_the_prediction():
    """AheadTask predicts the hip moving on at 1 m/s along the facing direction: the policy's goal is
    2 s + 1.5 m ahead of the hip and its person_pred is the hip at 0.3 s steps."""
    pol = predictive.prediction_policy(_ahead_predictor(), goal_horizon=2.0)
    cfg = world.EnvConfig(**FAST)
    sc = _walker()
    st = world.reset(jax.random.PRNGKey(0), sc, cfg)
    ps = pol.init_state(jax.random.PRNGKey(1), st.obs)
    for _ in range(4):  # fill the history with the walk
        st = world.step(st, jnp.zeros(2), cfg)
        action, ps = pol.act(pol.params, ps, st.obs, jax.random.PRNGKey(2))
    assert isinstance(action, GoalAction) and action.person_pred.shape == (6, 2)
    assert abs(float(action.heading)) < 0.05  # the goal pose faces the predicted walking direction (+x)
    hip = np.asarray(st.obs.person_joints[skeleton.ROOT, :2])
    np.testing.assert_allclose(np.asarray(ps.goal), hip + [2.0 + 1.5, 0.0], atol=0.05)
    np.testing.assert_allclose(np.asarray(action.person_pred), hip + np.outer(0.3 * np.arange(1, 7), [1.0, 0.0]),
                               atol=0.05)
    goal_world = follow.actions.action_to_world_goal(action.action, st.obs)
    np.testing.assert_allclose(np.asarray(goal_world)[:2], np.asarray(ps.goal), atol=1e-4)


def test_recorded_prediction_is_not_planned_against_unless_asked():
    """The policy's GoalAction carries its path with plan=False (the optimiser keeps its constant
    velocity); evaluate(pass_prediction=True) plans against it and changes the robot's path."""
    pol = predictive.prediction_policy(_ahead_predictor(), goal_horizon=2.0)
    cfg = world.EnvConfig(action="goal", planner={"n_poses": 4, "iterations": 1}, noise_pos=0.0, noise_heading=0.0,
                          noise_vel=0.0)
    st = world.reset(jax.random.PRNGKey(0), _walker(steps=8), cfg)
    action, _ = pol.act(pol.params, pol.init_state(jax.random.PRNGKey(1), st.obs), st.obs, jax.random.PRNGKey(2))
    assert action.plan is False and action.person_pred.shape == (6, 2)
    kw = dict(n_episodes=1, env_config=cfg, return_rollouts=True)
    _, kept = follow.evaluate(pol, {"walk": _walker(steps=8)}, **kw)
    _, planned = follow.evaluate(pol, {"walk": _walker(steps=8)}, pass_prediction=True, **kw)
    # recorded either way, and the same at the first step (same observation)
    np.testing.assert_allclose(kept["walk"]["pred"][:, 0], planned["walk"]["pred"][:, 0], atol=1e-5)
    assert np.abs(kept["walk"]["robot"] - planned["walk"]["robot"]).max() > 1e-3


def test_first_history_walks_back_at_the_observed_speed():
    """Before the first detection the kept frames are the first body moved back along the observed
    heading by speed x dt per world step; the guard's tracker starts at that speed."""
    pol = predictive.prediction_policy(_ahead_predictor(), guard=True)
    j = jnp.asarray(standing_pose(), jnp.float32)
    vec = jnp.zeros(100).at[8].set(1.2 / VEL_SCALE)  # newest frame: person speed 1.2 m/s
    o = Observation(vector=vec, robot_pose=jnp.zeros(3), robot_vel=jnp.zeros(2), person_xy=j[skeleton.ROOT, :2],
                    person_heading=jnp.asarray(np.pi / 2), person_joints=j, t=jnp.asarray(0.0))
    ps = pol.init_state(jax.random.PRNGKey(0), o)
    k = ps.frames.shape[0]
    assert k == 3
    for i in range(k):  # frame i is (k - 1 - i) world steps (0.2 s) before the detection, walked along +y
        np.testing.assert_allclose(np.asarray(ps.frames[i]), np.asarray(j) - [0.0, 1.2 * 0.2 * (k - 1 - i), 0.0],
                                   atol=1e-5)
    assert abs(float(ps.guard.ekf.mean[3]) - 1.2) < 1e-6


def test_policy_runs_jitted_in_evaluate_and_keeps_ahead(tmp_path):
    pol = predictive.prediction_policy(_ahead_predictor(), goal_horizon=0.5)
    res, rolls = follow.evaluate(pol, {"walk": _walker(steps=25)}, n_episodes=2, env_config=FAST, return_rollouts=True)
    m = res["walk"]
    assert np.isfinite(m["reward"]) and m["collisions"] == 0.0
    assert 0.5 < m["distance_mean"] < 3.0 and abs(m["angle_mean"]) < 45.0  # the robot ends up in front
    # the predicted hips are recorded (Fig. 3.11-3.13): AheadTask's hip runs on along +x from the person
    pred, person = rolls["walk"]["pred"], rolls["walk"]["person"]
    assert pred.shape == (2, 25, 6, 2)
    lead = pred[:, 5:, -1, 0] - person[:, 5:-1, 0]  # the last predicted hip (1.8 s ahead) against the person then
    assert np.all(lead > 1.0) and np.abs(pred[:, 5:, -1, 1] - person[:, 5:-1, 1]).max() < 0.3
    from jaxfollow.viz.follow import plot_rollouts

    out = plot_rollouts(rolls, str(tmp_path / "walk.png"), suptitle="stpotr")
    assert open(out, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    # the replay: one GIF frame per step the episode lasted, the goal of each action recorded beside it
    from PIL import Image

    from jaxfollow.viz.follow import replay_gif

    ro = rolls["walk"]
    assert ro["goal"].shape == (2, 25, 2) and "band" not in ro  # pursuit controller: no optimiser band
    np.testing.assert_allclose(ro["goal"][:, 4:], ro["person"][:, 4:-1, :2] + [0.5 + 1.5, 0.0], atol=0.35)
    gif = replay_gif(ro, str(tmp_path / "walk.gif"), episode=1, joints=np.asarray(_walker(steps=25).joints))
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == int(ro["valid"][1].sum()) == 25
        im.seek(12)
        px = np.asarray(im.convert("RGB")).reshape(-1, 3).astype(int)
    for colour in ((255, 127, 14), (31, 119, 180), (44, 160, 44)):  # person, robot, predicted path (tab: colours)
        assert (np.abs(px - colour).sum(1) < 60).sum() > 5, colour
    # the HTML replay: the episode as JSON in the page, one entry per step; drawn by headless Chromium if present
    import json
    import re

    from jaxfollow.viz.follow import replay_html

    page = replay_html(ro, str(tmp_path / "walk.html"), episode=1, joints=np.asarray(_walker(steps=25).joints))
    text = open(page, encoding="utf-8").read()
    ep = json.loads(re.search(r'<script id="episode" type="application/json">(.*?)</script>', text, re.S).group(1))
    assert ep["n"] == 25 and len(ep["robot"]) == len(ep["pred"]) == len(ep["goal"]) == len(ep["joints"]) == 25
    np.testing.assert_allclose(ep["person"], ro["person"][1, :25, :3], atol=1e-3)


def test_html_replay_draws_in_headless_chromium(tmp_path):
    """A hand-made 10-step episode (person walking +x, robot 1.5 m ahead): the page's canvas, screenshot by
    headless Chromium, shows the person's and the robot's colours (skipped where no Chromium is installed)."""
    import shutil
    import subprocess

    from PIL import Image

    from jaxfollow.viz.follow import replay_html

    browser = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if browser is None:
        pytest.skip("no headless Chromium on this machine")
    x = 0.2 * np.arange(11)
    person = np.stack([x, np.zeros(11), np.zeros(11)], 1)[None]
    ro = {"robot": person + [1.5, 0.0, 0.0], "person": person, "valid": np.ones((1, 10)),
          "distance": np.full((1, 10), 1.5), "goal": (person[:, 1:, :2] + [1.5, 0.0])}
    page = replay_html(ro, str(tmp_path / "ep.html"))
    shot = tmp_path / "ep.png"
    subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", f"--screenshot={shot}",
                    "--window-size=600,700", "--virtual-time-budget=2000", f"file://{page}"],
                   capture_output=True, timeout=120, check=False)
    with Image.open(shot) as im:
        px = np.asarray(im.convert("RGB")).reshape(-1, 3).astype(int)
    for colour in ((255, 127, 14), (31, 119, 180)):  # person, robot (the page text is black, its slider another blue)
        assert (np.abs(px - colour).sum(1) < 60).sum() > 5, colour


def test_world_body_noise_and_dropped_frames():
    sc = _walker(steps=10)
    true = np.asarray(sc.joints)
    clean = world.EnvConfig(**FAST)
    st = world.reset(jax.random.PRNGKey(0), sc, clean)
    st = world.step(st, jnp.zeros(2), clean)
    np.testing.assert_array_equal(np.asarray(st.obs.person_joints), true[1])

    noisy = clean.replace(noise_joints=0.05)
    st = world.reset(jax.random.PRNGKey(0), sc, noisy)
    errs = []
    for t in range(1, 6):
        st = world.step(st, jnp.zeros(2), noisy)
        errs.append(np.asarray(st.obs.person_joints) - true[t])
    assert 0.04 < float(np.std(errs)) < 0.06 and abs(float(np.mean(errs))) < 0.01
    np.testing.assert_allclose(np.asarray(st.scenario.joints), true)  # the true body is untouched

    drop = clean.replace(drop_joints=0.999)
    st = world.reset(jax.random.PRNGKey(0), sc, drop)
    for _ in range(3):
        st = world.step(st, jnp.zeros(2), drop)
    np.testing.assert_array_equal(np.asarray(st.obs.person_joints), true[0])  # held at the first frame

    bodiless = scenarios.make(np.asarray(sc.person), (1.5, 0.0))
    st = world.reset(jax.random.PRNGKey(0), bodiless, noisy)
    st = world.step(st, jnp.zeros(2), noisy)
    assert not np.any(np.asarray(st.obs.person_joints))  # no body: nothing to jitter


def test_bad_settings():
    with pytest.raises(ValueError, match="mode"):
        predictive.PredictiveSettings(mode="sideways")
    with pytest.raises(ValueError, match="side"):
        predictive.PredictiveSettings(side=0.5)
    with pytest.raises(ValueError, match="at most 1"):
        predictive.prediction_policy(_ahead_predictor(), n_samples=4)
    with pytest.raises(ValueError, match="drop_joints"):
        world.EnvConfig(drop_joints=1.0)


def test_policy_names_of_motion_models(tmp_path):
    from jaxfollow.eval.follow import policy_label

    assert predictive.parse_spec("stpotr:runs/demo/stpotr") == ("stpotr", "ahead", "mean", False, "runs/demo/stpotr")
    assert predictive.parse_spec("dmmgan-beside:x") == ("dmmgan", "beside", "mean", False, "x")
    assert predictive.parse_spec("dmmgan-worst:x") == ("dmmgan", "ahead", "worst", False, "x")
    assert predictive.parse_spec("stpotr-guarded:x") == ("stpotr", "ahead", "mean", True, "x")
    assert predictive.parse_spec("hc") is None and predictive.parse_spec("lbgp=runs/demo/lbgp") is None
    with pytest.raises(ValueError, match="unknown mode"):
        predictive.parse_spec("stpotr-sideways:x")
    (tmp_path / "stpotr").mkdir()
    assert policy_label("stpotr:stpotr", base_dir=tmp_path) == ("stpotr", f"stpotr:{tmp_path / 'stpotr'}")
    assert policy_label("mine=stpotr-variable:stpotr", base_dir=tmp_path)[0] == "mine"
    with pytest.raises(ValueError, match="no checkpoint folder"):
        policy_label("stpotr:missing", base_dir=tmp_path)
    with pytest.raises(ValueError, match="not a checkpoint|config"):
        follow.policies.resolve(f"stpotr:{tmp_path / 'stpotr'}")  # an empty folder


def test_suites_with_bodies_give_every_person_a_body():
    from jaxfollow.eval.follow import suites_with_paths

    sets = suites_with_paths(["table3_1"], bodies=True)
    assert set(sets["table3_1"]) == set(scenarios.table3_1())
    assert all(sc.has_body for sc in sets["table3_1"].values())
    assert suites_with_paths(["table3_1"]) == {"table3_1": "table3_1"}  # bodiless by default


def test_goal_action_heading_reaches_the_controller():
    """A GoalAction's heading replaces the observed person heading as the goal pose's heading."""
    cfg = world.EnvConfig(**FAST)
    sc = _walker(steps=5, speed=0.0, robot_start=(1.5, 0.0, 0.0))
    st = world.reset(jax.random.PRNGKey(0), sc, cfg)
    a = follow.actions.world_goal_to_action(st.robot.pose[:2], st.obs)  # the goal where the robot stands
    cmd_obs, _ = world.command(st, a, cfg)
    cmd_turn, _ = world.command(st, a, cfg, goal_heading=jnp.asarray(1.0))
    assert abs(float(cmd_obs[1])) < 0.05 and float(cmd_turn[1]) > 0.5  # turns left to the given heading
    nxt = world.step(st, GoalAction(action=a, person_pred=jnp.zeros((6, 2)), heading=jnp.asarray(1.0)), cfg)
    np.testing.assert_allclose(np.asarray(nxt.metrics.cmd), np.asarray(cmd_turn), atol=1e-5)


def test_robust_goal_takes_the_best_worst_case():
    """Two futures: the person goes on along +x, or turns to +y. Each sample's own goal is bad for the
    other; the chosen goal has the best worst-case reward of the candidates, and is not a sample's."""
    straight = np.asarray(_future())
    turned = skeleton.rotate_yaw(straight, np.full((20, 1), np.pi / 2), center=straight[0, 0])
    futs = jnp.asarray(np.stack([straight, straight, turned]))
    s = predictive.PredictiveSettings(n_samples=3)
    goal, heading, worst = jax.jit(predictive.robust_goal, static_argnums=(1, 2))(futs, 4, s)  # one compile
    # frame 4: the straight hip at (0.5, 0) facing +x, the turned one at (0.1, 0.4) facing +y; each
    # sample's own goal is 1.5 m ahead of its hip (R = 0.25 + 0.5 there) and, from the other future,
    # 1.9416 m away at 101.89 deg: R_d = 0.5 (0.5 - (d - 1.5)), R_o = -0.25 |alpha| / 180
    d, a = np.hypot(1.9, 0.4), np.degrees(np.arctan2(1.9, -0.4))  # in the other's frame: (-0.4, -+1.9)
    own = 0.5 * (0.5 - (d - 1.5)) - 0.25 * a / 180.0  # -0.1123
    # the mean's hip (0.3667, 0.1333) and hip line (-0.08, 0.16): heading atan2(0.08, 0.16), goal 1.5 m on
    h = np.arctan2(0.08, 0.16)
    g = np.array([1.1 / 3, 0.4 / 3]) + 1.5 * np.array([np.cos(h), np.sin(h)])  # (1.7083, 0.8042)
    da, aa = np.hypot(*(g - [0.5, 0.0])), np.degrees(np.arctan2(g[1], g[0] - 0.5))  # 1.4515 m, 33.6 deg
    db, ab = np.hypot(*(g - [0.1, 0.4])), np.degrees(np.arctan2(g[0] - 0.1, g[1] - 0.4))  # 1.6583 m, 75.9 deg
    mean = min(0.5 * (0.5 - abs(da - 1.5)) - 0.25 * aa / 180.0, 0.5 * (0.5 - abs(db - 1.5)) - 0.25 * ab / 180.0)
    np.testing.assert_allclose(np.asarray(worst), [own, own, own, mean], atol=1e-5)  # mean = 0.0654
    # the mean's goal hedges between the two futures and wins
    np.testing.assert_allclose(np.asarray(goal), g, atol=1e-5)
    assert float(heading) == pytest.approx(h, abs=1e-5)
    with pytest.raises(ValueError, match="follow-ahead reward"):
        predictive.PredictiveSettings(mode="beside", choice="worst")


class _TwoFutures:
    """A predictor stand-in drawing two fixed futures (standing pose, facing +x): sample 0 walks along +x
    at 1 m/s from x = 0, sample 1 stands at x = 1 m."""

    past_len, future_len, max_samples, config, inference_variables = 5, 20, 2, {}, {}

    def __init__(self):
        stand = np.asarray(_future(speed=0.0)) + np.array([1.0, 0.0, 0.0], np.float32)
        self.futures = np.stack([np.asarray(_future(speed=1.0)), stand])[None]  # (1, 2, 20, 17, 3)

    def joints_fn(self, params, hist, key, n):
        return jnp.asarray(self.futures[:, :n])


def test_worst_case_policy_records_the_sample_nearest_its_goal():
    """Goal frame 4 (0.5 s): hips at x = 0.5 and 1.0. Candidates: their goals x = 2.0 and 2.5 (worst R
    0.5 each: 1.5 m from one hip, 1.0 / 2.0 m from the other) and the mean's x = 2.25 (1.75 and 1.25 m:
    R = 0.125 + 0.5 both), which wins. The recorded person path is, at each 0.3 s step, the sample
    nearer x = 2.25: the standing one (x = 1, 1.25 m off) until the walker is at 1.2 m (step 4)."""
    pol = predictive.prediction_policy(_TwoFutures(), goal_horizon=0.5, n_samples=2, choice="worst")
    ob = Observation(vector=jnp.zeros(100), robot_pose=jnp.array([-1.0, 0.0, 0.0]), robot_vel=jnp.zeros(2),
                            person_xy=jnp.zeros(2), person_heading=jnp.float32(0.0),
                            person_joints=jnp.asarray(standing_pose()), t=jnp.float32(0.0))
    ps = pol.init_state(jax.random.PRNGKey(0), ob)
    action, ps = jax.jit(pol.act)(pol.params, ps, ob, jax.random.PRNGKey(1))  # one compile
    np.testing.assert_allclose(np.asarray(ps.goal), [2.25, 0.0], atol=1e-5)
    assert abs(float(action.heading)) < 1e-6
    np.testing.assert_allclose(np.asarray(action.person_pred),
                               [[1.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.2, 0.0], [1.5, 0.0], [1.8, 0.0]], atol=1e-5)
