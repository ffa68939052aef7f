"""ROS 2 bags in and out (``rosbags``, pure Python; no ROS install): replay a recording through a predictor
and a follower as the robot would have run them.

:func:`replay_bag` reads

* the person's skeleton, ``geometry_msgs/msg/PoseArray`` on ``skeleton_topic``
  (default ``/person/skeleton``): one pose a joint, the 17 Human3.6M joints in
  the order of :mod:`jaxfollow.skeleton`, metres, in the odometry's frame, z up
  — or another tracker's layout (``layout``: ``jaxfollow.data.layouts``; NaN
  positions are lost joints);
* the robot's ``nav_msgs/msg/Odometry`` on ``odom_topic`` (default ``/odom``),

and every control period (0.2 s, the world's) from the first skeleton on runs
:func:`jaxfollow.follow.live.live_step` on the newest of each (the step is
*lost* when no skeleton arrived since the last one), and the predictor on the
last 0.5 s of skeletons resampled to 10 Hz.  It writes an MCAP bag (opened by
Foxglove Studio, or by RViz through ``ros2 bag play``) with the two input topics
and

* ``/person/prediction``: ``geometry_msgs/msg/PoseArray``, the 20 predicted
  frames x 17 joints (frame-major, 0.1 s apart from the message's stamp on);
* ``/follow/goal``: ``geometry_msgs/msg/PoseStamped``, the follower's goal;
* ``/cmd_vel``: ``geometry_msgs/msg/Twist``, the command (``linear.x`` m/s,
  ``angular.z`` rad/s).

A live robot runs the same step in a node::

    class FollowNode(rclpy.node.Node):          # sketch; rclpy is not a dependency
        def __init__(self):
            ...subscribe /person/skeleton (PoseArray) -> self.joints, self.stamp
            ...subscribe /odom (Odometry) -> self.pose, self.vel
            self.step = live_stepper(policy, config)          # jaxfollow.follow.live
            self.timer = self.create_timer(0.2, self.tick)
        def tick(self):
            lost = self.stamp <= self.last_tick
            cmd, goal, pred, self.state = self.step(self.state, self.pose, self.vel, self.joints, now,
                                                    lost, key)
            ...publish Twist(cmd), PoseStamped(goal)

(``live_init`` on the first skeleton; compile once before the robot moves.)
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from jaxfollow import skeleton
from jaxfollow.data.tracker import fill_missing
from jaxfollow.follow.clock import CONTROL_DT

__all__ = ["replay_bag", "read_skeletons", "read_odometry", "write_test_bag", "PREDICTION_TOPIC", "GOAL_TOPIC",
           "CMD_TOPIC"]

PREDICTION_TOPIC = "/person/prediction"
GOAL_TOPIC = "/follow/goal"
CMD_TOPIC = "/cmd_vel"
FILL_WINDOW = 30  # skeleton messages a lost joint is filled from (about 1-2 s of a tracker's stream)


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _stamp(ts, seconds: float):
    sec = int(math.floor(seconds))
    return ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((seconds - sec) * 1e9)) % 1_000_000_000)


def _header(ts, seconds: float, frame: str):
    return ts.types["std_msgs/msg/Header"](stamp=_stamp(ts, seconds), frame_id=frame)


def _pose(ts, xyz, yaw: float = 0.0):
    T = ts.types
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))


def _messages(path: Path, topic: str):
    """``[(t s, message)]`` of one topic (bag time), and the reader's typestore."""
    from rosbags.highlevel import AnyReader

    ts = _typestore()
    if not Path(path).exists():
        raise FileNotFoundError(f"no bag at {path}")
    with AnyReader([Path(path)], default_typestore=ts) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            raise ValueError(f"{path}: no topic {topic!r}; it has {sorted({c.topic for c in reader.connections})}")
        return [(t * 1e-9, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages(connections=conns)]


def read_skeletons(path: Path, topic: str = "/person/skeleton", layout: str = "h36m", frame: str = "z_up",
                   units: str = "m"):
    """``(times (N,) s, joints (N, 17, 3) m, valid (N, 17))`` of the skeleton topic (module docstring)."""
    return _skeletons(_messages(path, topic), topic, layout, frame, units)


def _skeletons(msgs, topic: str, layout: str, frame: str, units: str):
    """:func:`read_skeletons` of messages already read."""
    times = np.array([t for t, _ in msgs], np.float64)
    raw = [np.array([[p.position.x, p.position.y, p.position.z] for p in m.poses], np.float32) for _, m in msgs]
    sizes = {r.shape[0] for r in raw}
    want = skeleton.NUM_JOINTS if layout == "h36m" else None
    if layout != "h36m":
        from jaxfollow.data.layouts import LAYOUTS

        if layout not in LAYOUTS:
            raise ValueError(f"unknown skeleton layout {layout!r}; known: h36m, {', '.join(LAYOUTS)}")
        want = len(LAYOUTS[layout].joints)
    if sizes != {want}:
        raise ValueError(f"{topic}: every PoseArray needs {want} poses ({layout}), got sizes {sorted(sizes)}")
    pts = np.stack(raw)
    if layout == "h36m":
        valid = np.isfinite(pts).all(-1)
        return times, np.where(valid[..., None], pts, np.nan).astype(np.float32), valid
    from jaxfollow.data.layouts import to_h36m

    joints, valid = to_h36m(pts, layout, frame=frame, units=units)
    return times, joints, valid


def read_odometry(path: Path, topic: str = "/odom"):
    """``(times (N,) s, pose (N, 3) x y m and yaw rad, vel (N, 2) v m/s and w rad/s)``."""
    return _odometry(_messages(path, topic))


def _odometry(msgs):
    """:func:`read_odometry` of messages already read."""
    times = np.array([t for t, _ in msgs], np.float64)
    pose = np.array([[m.pose.pose.position.x, m.pose.pose.position.y,
                      2.0 * math.atan2(m.pose.pose.orientation.z, m.pose.pose.orientation.w)] for _, m in msgs])
    vel = np.array([[m.twist.twist.linear.x, m.twist.twist.angular.z] for _, m in msgs])
    return times, pose.astype(np.float32), vel.astype(np.float32)


def _history(times, joints, valid, t: float, past: int, fps: float = 10.0):
    """``(past, 17, 3)`` joints at ``t - (past - 1) / fps .. t`` (linear in time, per joint from its valid samples)
    and their ``(past, 17)`` mask; ``None`` before enough history."""
    want = t - (past - 1) / fps + np.arange(past) / fps
    if want[0] < times[0] - 1e-6:
        return None
    out = np.full((past, skeleton.NUM_JOINTS, 3), np.nan, np.float32)
    ok = np.zeros((past, skeleton.NUM_JOINTS), bool)
    for j in range(skeleton.NUM_JOINTS):
        seen = valid[:, j]
        if seen.sum() < 2:
            continue
        ts = times[seen]
        inside = (want >= ts[0] - 1e-6) & (want <= ts[-1] + 1e-6)
        for d in range(3):
            out[:, j, d] = np.interp(want, ts, joints[seen, j, d])
        ok[:, j] = inside
    out[~ok] = np.nan
    return out, ok


def replay_bag(in_bag, out_bag, policy="hc", predictor=None, skeleton_topic: str = "/person/skeleton",
               odom_topic: str = "/odom", layout: str = "h36m", frame: str = "z_up", units: str = "m",
               config=None, seed: int = 0, progress: bool = False) -> dict:
    """Replay ``in_bag`` through ``predictor`` and the follower ``policy`` into the MCAP bag ``out_bag`` (module docstring).

    Args:
      in_bag: a rosbag2 folder (or any bag ``rosbags`` reads) with the skeleton and odometry topics.
      out_bag: the folder to write (must not exist).
      policy: anything :func:`jaxfollow.follow.policies.resolve` takes (``"hc"``, ``"lbgp"``, ...).
      predictor: a :class:`~jaxfollow.predictor.Predictor`, a model folder, shipped name or ``.onnx`` file
        (:func:`jaxfollow.export.load_model`), or ``None``
        (no ``/person/prediction``).
      skeleton_topic, odom_topic, layout, frame, units: the inputs (:func:`read_skeletons`).
      config: the goal layer's :class:`~jaxfollow.follow.world.EnvConfig` (default: the world's, goal mode).

    Returns:
      ``{"steps": control steps, "lost": steps without a fresh skeleton, "predictions": n, "topics": [...]}``.

    Raises:
      FileNotFoundError: no input bag.  ValueError: a missing topic, a skeleton of the wrong size, an
      existing ``out_bag``.
    """
    import jax
    from rosbags.rosbag2 import StoragePlugin, Writer
    from tqdm.auto import tqdm

    from jaxfollow.follow import policies
    from jaxfollow.follow.live import live_init, live_stepper
    from jaxfollow.follow.world import EnvConfig
    from jaxfollow.export import load_model

    out_bag = Path(out_bag)
    if out_bag.exists():
        raise ValueError(f"{out_bag} exists: give a new folder for the output bag")
    sk_msgs, od_msgs = _messages(Path(in_bag), skeleton_topic), _messages(Path(in_bag), odom_topic)
    st_t, st_j, st_v = _skeletons(sk_msgs, skeleton_topic, layout, frame, units)
    od_t, od_pose, od_vel = _odometry(od_msgs)
    pol = policies.resolve(policy)
    cfg = EnvConfig(action="goal") if config is None else EnvConfig.from_dict(config) if isinstance(config, dict) else config
    pred_model = None if predictor is None else (
        predictor if hasattr(predictor, "predict") and not isinstance(predictor, (str, Path)) else load_model(predictor))
    frame_id = sk_msgs[0][1].header.frame_id or "odom"
    ts = _typestore()
    T = ts.types

    def odom_at(t):
        i = max(int(np.searchsorted(od_t, t, side="right")) - 1, 0)
        return od_pose[i], od_vel[i]

    def complete(i):  # detection i with its lost joints filled by the predictor's rule from the last FILL_WINDOW
        a = max(0, i - FILL_WINDOW + 1)
        return fill_missing(st_j[a:i + 1], st_v[a:i + 1])[-1]

    first = int(np.argmax(st_v.all(-1))) if st_v.all(-1).any() else 0
    t0 = float(st_t[first])
    ticks = t0 + CONTROL_DT * np.arange(1, int((st_t[-1] - t0) / CONTROL_DT) + 1)
    step = live_stepper(pol, cfg)
    p0, v0 = odom_at(t0)
    state = live_init(pol, cfg, p0, v0, complete(first), t0, jax.random.PRNGKey(seed))
    out_bag.parent.mkdir(parents=True, exist_ok=True)
    n_lost = n_pred = 0
    with Writer(out_bag, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        c_sk = w.add_connection(skeleton_topic, "geometry_msgs/msg/PoseArray", typestore=ts)
        c_od = w.add_connection(odom_topic, "nav_msgs/msg/Odometry", typestore=ts)
        c_pr = w.add_connection(PREDICTION_TOPIC, "geometry_msgs/msg/PoseArray", typestore=ts)
        c_goal = w.add_connection(GOAL_TOPIC, "geometry_msgs/msg/PoseStamped", typestore=ts)
        c_cmd = w.add_connection(CMD_TOPIC, "geometry_msgs/msg/Twist", typestore=ts)
        for conn, msgs, msgtype in ((c_sk, sk_msgs, "geometry_msgs/msg/PoseArray"),
                                    (c_od, od_msgs, "nav_msgs/msg/Odometry")):
            for t, m in msgs:
                w.write(conn, int(round(t * 1e9)), ts.serialize_cdr(m, msgtype))
        last = t0
        for k, t in enumerate(tqdm(ticks, desc="replay", disable=not progress)):
            i = int(np.searchsorted(st_t, t, side="right")) - 1
            seen = complete(i)
            lost = not (st_t[i] > last and np.isfinite(seen).all())  # nothing new, or no hip to place it by
            n_lost += int(lost)
            if not lost:
                last = float(st_t[i])
            pose, vel = odom_at(t)
            cmd, goal, _, state = step(state, pose, vel, np.nan_to_num(seen), float(t), lost,
                                       jax.random.PRNGKey(seed + 1 + k))
            stamp = int(round(t * 1e9))
            cmd, goal = np.asarray(cmd, np.float64), np.asarray(goal, np.float64)
            twist = T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=cmd[0], y=0.0, z=0.0),
                                                 angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=cmd[1]))
            w.write(c_cmd, stamp, ts.serialize_cdr(twist, "geometry_msgs/msg/Twist"))
            gmsg = T["geometry_msgs/msg/PoseStamped"](header=_header(ts, t, frame_id),
                                                      pose=_pose(ts, (goal[0], goal[1], 0.0), goal[2]))
            w.write(c_goal, stamp, ts.serialize_cdr(gmsg, "geometry_msgs/msg/PoseStamped"))
            if pred_model is not None:
                hist = _history(st_t, st_j, st_v, float(t), pred_model.past_len)
                if hist is not None and hist[1].any(-1).all():
                    fut = pred_model.predict(hist[0], valid=hist[1]).joints[0]           # (20, 17, 3)
                    pa = T["geometry_msgs/msg/PoseArray"](header=_header(ts, t, frame_id),
                                                          poses=[_pose(ts, p) for p in fut.reshape(-1, 3)])
                    w.write(c_pr, stamp, ts.serialize_cdr(pa, "geometry_msgs/msg/PoseArray"))
                    n_pred += 1
    return {"steps": len(ticks), "lost": n_lost, "predictions": n_pred,
            "topics": [skeleton_topic, odom_topic, PREDICTION_TOPIC, GOAL_TOPIC, CMD_TOPIC]}


def write_test_bag(path, times, joints, odom_times, odom_pose, odom_vel, skeleton_topic: str = "/person/skeleton",
                   odom_topic: str = "/odom", frame: str = "odom") -> Path:
    """A rosbag2 (sqlite3, as ``ros2 bag record`` writes by default) of skeletons ``(N, J, 3)`` at ``times`` and
    odometry ``(M, 3)`` / ``(M, 2)`` at ``odom_times``: the input :func:`replay_bag` reads (tests, examples)."""
    from rosbags.rosbag2 import Writer

    ts = _typestore()
    T = ts.types
    path = Path(path)
    with Writer(path, version=8) as w:
        c_sk = w.add_connection(skeleton_topic, "geometry_msgs/msg/PoseArray", typestore=ts)
        c_od = w.add_connection(odom_topic, "nav_msgs/msg/Odometry", typestore=ts)
        for t, j in zip(times, joints):
            m = T["geometry_msgs/msg/PoseArray"](header=_header(ts, float(t), frame), poses=[_pose(ts, p) for p in j])
            w.write(c_sk, int(round(float(t) * 1e9)), ts.serialize_cdr(m, "geometry_msgs/msg/PoseArray"))
        for t, p, v in zip(odom_times, odom_pose, odom_vel):
            cov = np.zeros(36)
            odom = T["nav_msgs/msg/Odometry"](
                header=_header(ts, float(t), frame), child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(ts, (p[0], p[1], 0.0), float(p[2])),
                                                               covariance=cov),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=float(v[0]), y=0.0, z=0.0),
                                                       angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=float(v[1]))),
                    covariance=cov))
            w.write(c_od, int(round(float(t) * 1e9)), ts.serialize_cdr(odom, "nav_msgs/msg/Odometry"))
    return path
