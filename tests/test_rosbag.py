"""ROS 2 bags in and out (jaxfollow.rosbag, jaxfollow.follow.live): a bag written with rosbags (a person walking
+x at 1 m/s, a robot standing 2 m ahead) replayed by HC and a tiny random-weight predictor into an MCAP bag with
the three output topics; the step's goal and lost-detection counts by hand; a tracker layout; clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from jaxfollow import rosbag, skeleton
from jaxfollow.data.layouts import LAYOUTS
from jaxfollow.predictor import load_predictor

from conftest import walking_joints
from test_predict import AheadTask
from test_training import tiny_config

FPS = 15.0


def _bag(path: Path, gap: tuple[float, float] | None = None, layout: str | None = None,
         lost_joints: tuple[int, ...] = ()) -> Path:
    """6 s of a walk at 15 Hz from t = 100 s (skeletons dropped inside ``gap``, ``lost_joints`` NaN from
    3 s on), odometry at 20 Hz."""
    joints = walking_joints(90, speed=1.0, fps=FPS)
    joints[45:, list(lost_joints)] = np.nan
    t = 100.0 + np.arange(90) / FPS
    if gap is not None:
        keep = (t < 100.0 + gap[0]) | (t >= 100.0 + gap[1])
        t, joints = t[keep], joints[keep]
    if layout == "coco17":  # the same body as COCO-17 joints, z up (ears at the head, nose at the neck/nose)
        names = LAYOUTS["coco17"].joints
        take = {"nose": "neck", "left_eye": "head", "right_eye": "head", "left_ear": "head", "right_ear": "head",
                "left_ankle": "left_foot", "right_ankle": "right_foot"}
        joints = np.stack([joints[:, skeleton.joint_index(take.get(n, n))] for n in names], 1)
    ot = 100.0 + np.arange(0, 6.0, 0.05)
    return rosbag.write_test_bag(path, t, joints, ot, np.tile([2.5, 0.0, 0.0], (len(ot), 1)), np.zeros((len(ot), 2)))


@pytest.fixture(scope="module")
def predictor():
    """A stand-in predictor whose hip walks on at 1 m/s along the facing direction (test_predict.AheadTask)."""
    cfg = tiny_config(**{"data.canonical": "facing"})
    return load_predictor(config=cfg, random_init=True, task=AheadTask(cfg))


def _read(path: Path) -> dict:
    from rosbags.highlevel import AnyReader

    out = {}
    with AnyReader([path], default_typestore=rosbag._typestore()) as r:
        for c, t, raw in r.messages():
            out.setdefault(c.topic, []).append((t * 1e-9, r.deserialize(raw, c.msgtype)))
    return out


def test_replay_writes_the_three_topics(tmp_path, predictor):
    res = rosbag.replay_bag(_bag(tmp_path / "in"), tmp_path / "out", policy="hc", predictor=predictor)
    assert (tmp_path / "out" / "out.mcap").is_file()
    msgs = _read(tmp_path / "out")
    n = int((89 / FPS) / 0.2)  # control steps after the first skeleton
    assert res["steps"] == n and res["lost"] == 0 and len(msgs[rosbag.CMD_TOPIC]) == n
    assert len(msgs["/person/skeleton"]) == 90 and len(msgs["/odom"]) == 120  # the inputs travel along
    # a prediction once 0.4 s of skeletons exist: from the second step on, 20 frames x 17 joints each
    assert res["predictions"] == n - 1 and len(msgs[rosbag.PREDICTION_TOPIC][0][1].poses) == 20 * 17
    t_p, pa = msgs[rosbag.PREDICTION_TOPIC][-1]  # frame-major: the hip of frame k (0.1 (k + 1) s on) is pose 17 k
    hips = np.array([[p.position.x, p.position.y] for p in pa.poses[::17]])
    np.testing.assert_allclose(hips[:, 0], (t_p - 100.0) + 0.1 * np.arange(1, 21), atol=0.1)
    # HC's goal: 1.5 m ahead of where its EKF puts the hip 1 s on; the walker is at x = t - 100 s
    t, goal = msgs[rosbag.GOAL_TOPIC][-1]
    assert goal.pose.position.x == pytest.approx((t - 100.0) + 1.0 + 1.5, abs=0.35)
    assert abs(goal.pose.position.y) < 0.1 and goal.header.frame_id == "odom"
    cmds = np.array([[m.linear.x, m.angular.z] for _, m in msgs[rosbag.CMD_TOPIC]])
    assert np.isfinite(cmds).all() and cmds[-5:, 0].mean() > 0.3  # the robot moves off ahead of the walker


def test_lost_skeletons_and_a_tracker_layout(tmp_path):
    # no skeleton in [2.0 s, 3.0 s): the steps at 2.2, 2.4, 2.6 and 2.8 s see no fresh detection (3.0 s has its own)
    res = rosbag.replay_bag(_bag(tmp_path / "gap", gap=(2.0, 3.0)), tmp_path / "out_gap", policy="hc", predictor=None)
    assert res["lost"] == 4 and res["predictions"] == 0
    assert rosbag.PREDICTION_TOPIC not in _read(tmp_path / "out_gap")
    # a wrist and the pelvis joint lost for the last 3 s: filled by the predictor's rule (the hip from the two
    # hip joints), so every step still has a fresh detection and a finite command
    res = rosbag.replay_bag(_bag(tmp_path / "nan", lost_joints=(skeleton.ROOT, skeleton.LEFT_WRIST)),
                            tmp_path / "out_nan", policy="hc", predictor=None)
    out = _read(tmp_path / "out_nan")
    cmds = np.array([[m.linear.x, m.angular.z] for _, m in out[rosbag.CMD_TOPIC]])
    assert res["lost"] == 0 and np.isfinite(cmds).all()
    t, goal = out[rosbag.GOAL_TOPIC][-1]  # still HC's goal ahead of the walker (x = t - 100 s), not of a zeroed hip
    assert goal.pose.position.x == pytest.approx((t - 100.0) + 1.0 + 1.5, abs=0.35)
    t, j, v = rosbag.read_skeletons(_bag(tmp_path / "coco", layout="coco17"), layout="coco17")
    ref = walking_joints(90, speed=1.0, fps=FPS)
    assert v.all() and j.shape == (90, 17, 3)
    np.testing.assert_allclose(j[:, skeleton.ROOT], ref[:, skeleton.ROOT], atol=1e-5)  # hip: mean of the hips


def test_bad_bags_are_named(tmp_path):
    bag = _bag(tmp_path / "in")
    with pytest.raises(ValueError, match="no topic '/people'"):
        rosbag.replay_bag(bag, tmp_path / "o1", skeleton_topic="/people")
    with pytest.raises(ValueError, match="needs 33 poses"):
        rosbag.read_skeletons(bag, layout="blazepose33")
    (tmp_path / "taken").mkdir()
    with pytest.raises(ValueError, match="exists"):
        rosbag.replay_bag(bag, tmp_path / "taken")
    with pytest.raises(FileNotFoundError, match="no bag"):
        rosbag.read_odometry(tmp_path / "missing")
    from jaxfollow.cli import main

    assert main(["replay", str(tmp_path / "missing"), "--out", str(tmp_path / "o2"), "--model", "none"]) == 2


def test_replay_runs_a_learned_policy_whose_weights_are_arrays(tmp_path):
    """A learned actor (random weights): its parameters travel as an argument of the compiled step."""
    import jax
    import jax.numpy as jnp

    from jaxfollow.follow.policies.actor import Actor
    from jaxfollow.follow.policies.learned import learned_policy

    params = Actor(hidden=(8,), layer_norm=False).init(jax.random.PRNGKey(0), jnp.zeros((1, 100)))
    pol = learned_policy(params, (8,), False, "goal", "tiny")
    res = rosbag.replay_bag(_bag(tmp_path / "in"), tmp_path / "out", policy=pol, predictor=None)
    cmds = np.array([[m.linear.x, m.angular.z] for _, m in _read(tmp_path / "out")[rosbag.CMD_TOPIC]])
    assert res["steps"] == len(cmds) == int((89 / FPS) / 0.2) and np.isfinite(cmds).all()
