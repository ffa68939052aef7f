"""Time-elastic-band trajectory optimiser (the TEB substitute; thesis §3.2.2, §3.2.3).

The thesis drives the robot to a navigational goal with the TEB local planner,
treating the person as a dynamic obstacle (§3.2.2: "A Time Elastic Bands (TEB)
motion planner is used to navigate toward this goal, while treating the person
as a dynamic obstacle"; HC uses the same planner, §3.2.3).  This module is a
small, fixed-size, differentiable re-implementation of the same idea
(follow-notes.md, "The planner the thesis used (TEB) and what replaces it"):

* variables: ``K`` robot poses ``(x, y, theta)`` (``poses[0]`` is fixed to the
  current robot pose) and the ``K - 1`` time intervals between them;
* cost: a sum of squared (hinge) residuals, each weighted like TEB's g2o edges
  (``cost = weight * e**2``): linear / angular velocity limits, linear / angular
  acceleration limits (including the current robot velocity at the start and a
  stop at the goal unless ``free_goal_vel``), nonholonomic kinematics
  ``(cos t1 + cos t2) dy - (sin t1 + sin t2) dx``, forward driving, time
  optimality (``dt``), distance to the person *now* and at its predicted
  position at each pose's time (constant velocity, or a given prediction) with
  a minimum distance plus an inflation zone, checked at the poses and at the
  midpoints of the segments, and the goal pose (position and heading) at the
  end of the band;
* solver: a fixed number of Levenberg–Marquardt iterations in one
  ``lax.scan`` (structured forward-mode Jacobian: each residual touches only
  neighbouring poses / intervals once the pose times are separate variables,
  so 13 coloured ``jvp`` directions replace ``jax.jacfwd``'s 28 at K = 8,
  :func:`_jacobian`; Marquardt-damped normal equations solved by Cholesky, a
  four-point backtracking search along the step), warm-started from the
  previous plan advanced in time by one control period, with a sanity reset
  to a fresh band (bent around the person's current and predicted position
  when the straight line passes close to them) when the warm start is not
  finite, has drifted from the robot or the goal, or costs more than the
  fresh band;
* command: the band's mean ``(v, w)`` over the first control period,
  clipped to the limits, then a speed-and-separation safety filter (the
  robot must be able to brake before ``safety_dist`` from the person).

Follow-ahead goals live in the person's frame, so by default the goal is
taken to move with the person (``goal_follows_person``); set it False for a
fixed world goal.

Everything is pure, ``jit``/``vmap``-able and differentiable (the iterations
are unrolled through ``lax.scan``), so the command's gradient with respect to
the goal and the person's position is available.  Single episode; batch with
``jax.vmap``.
"""

from __future__ import annotations

from typing import Any, Mapping

import jax
import jax.numpy as jnp
from flax import struct

__all__ = [
    "PlannerParams",
    "Plan",
    "plan_init",
    "plan_step",
    "plan_cost",
    "plan_velocities",
    "load_planner_params",
]


def _wrap(a):
    """Wrap angles to (-pi, pi]; derivative 1 almost everywhere."""
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))


@struct.dataclass
class PlannerParams:
    """Limits, weights and solver settings of the optimiser.

    Defaults follow the TEB settings of the published LBGP code
    (follow-notes.md: reference interval 0.3 s, kinematics 1000, forward drive
    3000, optimal time 100, obstacle 150, dynamic obstacle 800, velocity 19 / 5,
    acceleration 100 / 1) with the limits scaled to the faster default robot
    (:class:`jaxfollow.follow.robot.RobotParams`: 2.0 m/s, 2.0 rad/s, 2 m/s²,
    3 rad/s²) and the clearances widened for it (a 2 m/s robot needs more
    room than a 1 m/s one).  All weights multiply squared residuals.

    Attributes:
      max_v, min_v: linear velocity limits, m/s (``min_v`` <= 0 allows reverse).
      max_w: angular velocity limit, rad/s.
      max_acc: linear acceleration limit, m/s².
      max_ang_acc: angular acceleration limit, rad/s².
      penalty_eps: safety margin inside the velocity / acceleration limits (TEB's
        ``penalty_epsilon``), as a fraction of each limit.
      ref_dt: reference time interval of the band, s (initial ``dt``; also the
        sample interval of ``person_pred``).
      min_dt, max_dt: bounds on each interval, s.
      min_person_dist: minimum centre-to-centre distance to the person, m
        (robot radius + person radius + margin); hard-weighted.
      inflation_dist: centre-to-centre distance below which a softer
        inflation penalty starts, m (> ``min_person_dist``).
      w_kinematics: nonholonomic kinematics weight.
      w_forward: forward-driving weight (penalises backward segments).
      w_time: time-optimality weight (penalises each ``dt``).
      w_v, w_w: linear / angular velocity-limit weights.
      w_acc, w_ang_acc: linear / angular acceleration-limit weights.
      w_person: weight of the minimum distance to the person's predicted
        position at each pose's time (TEB dynamic obstacle).
      w_person_inflation: weight of the inflation zone around the predicted person.
      w_person_now: weight of the minimum distance to the person's *current*
        position (TEB static obstacle), same distances.
      w_person_now_inflation: inflation weight for the current position.
      w_goal, w_goal_theta: goal position / heading weights at the band's end.
      free_goal_vel: if False (TEB default) the band ends at the goal's
        velocity (rest for a static goal; see ``goal_follows_person``), a
        penalty on the acceleration to it at the goal, which keeps the
        approach smooth instead of time-optimal bang-bang (static).
      goal_follows_person: if True the goal is taken to move with the person
        (follow-ahead goals are given in the person's frame): the band must end
        where the goal will be at the band's end time (moved by the person's
        predicted displacement) and at the goal's speed.  Without it a goal
        1.5 m ahead of a walking person is, in the planner's view, a point
        the person will walk through, and the band swerves aside (static).
      n_poses: ``K``, poses in the band (static).
      iterations: Levenberg–Marquardt iterations per :func:`plan_step` (static).
      lm_lambda: initial LM damping (relative to ``diag(J^T J)``).
      cmd_dt: the command is the band's mean velocity over its first
        ``cmd_dt`` seconds (the control period, 0.2 s at 5 Hz); when the
        first interval is longer it equals TEB's first-segment velocity, and a
        band collapsed near the goal does not give an overshooting command, s.
      safety_filter: cap the command so that the robot can still brake (at
        ``max_acc``) before coming within ``safety_dist`` of the person, given
        the person's current velocity (speed-and-separation monitoring on top
        of the optimiser; the optimiser's band is not changed) (static).
      safety_dist: centre-to-centre distance the safety filter keeps, m.
      safety_horizon: the filter acts only if, at the commanded velocity and
        the person's velocity, the closest approach within this horizon is
        inside ``safety_dist`` (passing beside the person is not slowed), s.
      reset_start_dist: warm-start sanity threshold: if the old band's second
        pose is further than this from the current robot pose, or the old
        band's end is further than ``reset_goal_dist`` from the new goal, the
        band is re-initialised, m.
      reset_goal_dist: see ``reset_start_dist``, m.
    """

    max_v: float = 2.0
    min_v: float = -0.5
    max_w: float = 2.0
    max_acc: float = 2.0
    max_ang_acc: float = 3.0
    penalty_eps: float = 0.05
    ref_dt: float = 0.3
    min_dt: float = 0.02
    max_dt: float = 2.0
    min_person_dist: float = 0.8
    inflation_dist: float = 1.2
    w_kinematics: float = 1000.0
    w_forward: float = 100.0
    w_time: float = 100.0
    w_v: float = 19.0
    w_w: float = 5.0
    w_acc: float = 100.0
    w_ang_acc: float = 1.0
    w_person: float = 800.0
    w_person_inflation: float = 20.0
    w_person_now: float = 400.0
    w_person_now_inflation: float = 5.0
    w_goal: float = 200.0
    w_goal_theta: float = 10.0
    free_goal_vel: bool = struct.field(pytree_node=False, default=False)
    goal_follows_person: bool = struct.field(pytree_node=False, default=True)
    n_poses: int = struct.field(pytree_node=False, default=8)
    iterations: int = struct.field(pytree_node=False, default=6)
    lm_lambda: float = 0.1
    cmd_dt: float = 0.2
    safety_filter: bool = struct.field(pytree_node=False, default=True)
    safety_dist: float = 0.65
    safety_horizon: float = 2.0
    reset_start_dist: float = 1.0
    reset_goal_dist: float = 1.5

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> "PlannerParams":
        """Build from a mapping (e.g. the YAML config); unknown keys raise ``ValueError``.

        ``None`` gives the defaults; a :class:`PlannerParams` passes through.
        A nested ``planner:`` key (the layout of ``configs/planner.yaml``) is
        unwrapped.
        """
        if d is None:
            return cls()
        if isinstance(d, PlannerParams):
            return d
        d = dict(d)
        if set(d) == {"planner"}:
            d = dict(d["planner"] or {})
        names = set(cls.__dataclass_fields__)
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"PlannerParams: unknown keys {sorted(unknown)}; known: {sorted(names)}")
        for k in ("n_poses", "iterations"):
            if k in d:
                d[k] = int(d[k])
        flags = ("free_goal_vel", "goal_follows_person", "safety_filter")
        for k in flags:
            if k in d:
                d[k] = bool(d[k])
        for k, v in d.items():
            if k not in ("n_poses", "iterations") + flags:
                d[k] = float(v)
        p = cls(**d)
        p.validate()
        return p

    @classmethod
    def for_robot(cls, robot_params, **overrides) -> "PlannerParams":
        """Planner limits copied from a :class:`~jaxfollow.follow.robot.RobotParams`."""
        kw = dict(
            max_v=robot_params.max_v,
            min_v=robot_params.min_v,
            max_w=robot_params.max_w,
            max_acc=robot_params.max_acc,
            max_ang_acc=robot_params.max_ang_acc,
        )
        kw.update(overrides)
        return cls(**kw)

    def validate(self) -> None:
        """Raise ``ValueError`` on inconsistent settings (only on concrete values)."""
        if self.n_poses < 3:
            raise ValueError(f"PlannerParams: n_poses must be >= 3, got {self.n_poses}")
        if self.iterations < 1:
            raise ValueError(f"PlannerParams: iterations must be >= 1, got {self.iterations}")
        try:
            checks = [
                (float(self.max_v) > 0, "max_v must be > 0"),
                (float(self.min_v) <= 0, "min_v must be <= 0"),
                (float(self.max_w) > 0, "max_w must be > 0"),
                (float(self.max_acc) > 0 and float(self.max_ang_acc) > 0, "acceleration limits must be > 0"),
                (0 < float(self.min_dt) < float(self.ref_dt) < float(self.max_dt), "need 0 < min_dt < ref_dt < max_dt (s)"),
                (0 <= float(self.min_person_dist) < float(self.inflation_dist), "need 0 <= min_person_dist < inflation_dist (m)"),
            ]
        except (TypeError, jax.errors.ConcretizationTypeError):
            return
        for ok, msg in checks:
            if not ok:
                raise ValueError(f"PlannerParams: {msg}")


def load_planner_params(path) -> PlannerParams:
    """Read :class:`PlannerParams` from a YAML file (e.g. ``configs/planner.yaml``)."""
    import os

    import yaml

    if not os.path.exists(path):
        raise ValueError(f"load_planner_params: no such file {path!r}")
    with open(path) as f:
        d = yaml.safe_load(f) or {}
    return PlannerParams.from_dict(d)


@struct.dataclass
class Plan:
    """A time elastic band.

    Attributes:
      poses: ``(K, 3)`` robot poses (x, y m; theta rad, unwrapped along the
        band), ``poses[0]`` = the robot pose when the band was optimised.
      dts: ``(K - 1,)`` time intervals between consecutive poses, s.
    """

    poses: jax.Array
    dts: jax.Array


# ----------------------------------------------------------------------------
# band initialisation
# ----------------------------------------------------------------------------


def _check_vec(name, x, n):
    x = jnp.asarray(x)
    if x.shape != (n,):
        raise ValueError(f"planner: {name} must have shape ({n},), got {x.shape}")
    return x.astype(jnp.float32) if not jnp.issubdtype(x.dtype, jnp.floating) else x


def _move_time(dist, vmax, amax):
    """Duration of a rest-to-rest move over ``dist`` (accelerate, cruise, brake), s."""
    return jnp.where(dist < vmax**2 / amax, 2.0 * jnp.sqrt(dist / amax + 1e-12), dist / vmax + vmax / amax)


def _goal_at(t, goal, person_xy, person_vel, person_pred, params: PlannerParams):
    """Goal position ``(2,)`` at time ``t`` s: moved with the person's predicted
    displacement if ``params.goal_follows_person``, else fixed."""
    if not params.goal_follows_person:
        return goal[:2]
    pe = _person_at(jnp.reshape(t, (1,)), person_xy, person_vel, person_pred, params.ref_dt)[0]
    return goal[:2] + pe - person_xy


def _fresh_band(robot_pose, goal, person_xy, params: PlannerParams, person_vel=None, person_pred=None) -> Plan:
    """Straight band robot -> goal, bent around the person when it passes close.

    Interior poses are pushed sideways (to the side of the line away from the
    person at their closest approach) by ``max(0, R - dist)`` with ``R`` the
    inflation distance and ``dist`` the smaller of the distances to the
    person now and to their predicted position at the pose's time (constant
    velocity or ``person_pred``), so that a band through the person starts on
    one side of them instead of in a symmetric dead end.  Headings follow the
    direction of travel; the intervals are equal, summing to the duration of
    a rest-to-rest move (accelerate, cruise, brake) over the band's length
    and turning.
    """
    K = params.n_poses
    s = jnp.linspace(0.0, 1.0, K, dtype=robot_pose.dtype)[:, None]
    if person_vel is None:
        person_vel = jnp.zeros((2,), robot_pose.dtype)
    start = robot_pose[:2]
    # duration of the move (a rest-to-rest move; two fixed-point steps when the
    # goal moves with the person) and the goal at the band's end
    end = goal[:2]
    for _ in range(2 if params.goal_follows_person else 1):
        L = jnp.sqrt(jnp.sum((end - start) ** 2) + 1e-12)
        T0 = _move_time(L, params.max_v, params.max_acc)
        end = _goal_at(T0, goal, person_xy, person_vel, person_pred, params)
    line = start[None] + s * (end - start)[None]  # (K, 2)
    d = end - start
    L = jnp.sqrt(jnp.sum(d**2) + 1e-12)
    u = d / L
    n = jnp.stack([-u[1], u[0]])  # left normal
    # times along the straight band: uniform over the move
    times = s[:, 0] * T0
    pp = _person_at(times, person_xy, person_vel, person_pred, params.ref_dt)
    R = params.inflation_dist
    d_now = jnp.sqrt(jnp.sum((line - person_xy[None]) ** 2, -1) + 1e-12)
    d_pred = jnp.sqrt(jnp.sum((line - pp) ** 2, -1) + 1e-12)
    closest = jnp.where(jnp.min(d_pred) < jnp.min(d_now), pp[jnp.argmin(d_pred)], person_xy)
    side = jnp.cross(d, closest - start)  # > 0: person to the left
    sgn = jnp.where(side > 0, -1.0, 1.0)
    push = jnp.maximum(0.0, R - jnp.minimum(d_now, d_pred))
    interior = (jnp.arange(K) > 0) & (jnp.arange(K) < K - 1)
    xy = line + (sgn * push * interior)[:, None] * n[None]
    seg = xy[1:] - xy[:-1]
    seg_len = jnp.sqrt(jnp.sum(seg**2, -1) + 1e-12)
    travel = jnp.arctan2(seg[:, 1], seg[:, 0])
    # keep headings continuous with the start heading (unwrapped band)
    th0 = robot_pose[2]
    far = L > 0.2
    travel_th = th0 + jnp.cumsum(_wrap(jnp.diff(jnp.concatenate([th0[None], travel]))))
    interp_th = th0 + s[:, 0] * _wrap(goal[2] - th0)
    th_int = jnp.where(far, travel_th[:-1], interp_th[1:-1])
    th_end = th0 + _wrap(goal[2] - th0)
    th_end = th_int[-1] + _wrap(th_end - th_int[-1]) if K > 2 else th_end
    th = jnp.concatenate([th0[None], th_int, th_end[None]])
    # time of a rest-to-rest move over the band (accelerate, cruise, brake),
    # linear and angular, spread uniformly over the intervals
    Ltot = jnp.sum(seg_len)
    Ath = jnp.sum(jnp.abs(jnp.diff(th)))
    T = jnp.maximum(_move_time(Ltot, params.max_v, params.max_acc), _move_time(Ath, params.max_w, params.max_ang_acc))
    dts = jnp.full((K - 1,), 1.0, xy.dtype) * T / (K - 1)
    dts = jnp.clip(dts, params.min_dt, params.max_dt)
    poses = jnp.concatenate([xy, th[:, None]], axis=1)
    poses = poses.at[0].set(robot_pose)
    return Plan(poses=poses, dts=dts)


def plan_init(robot_pose, goal, params: PlannerParams, person_xy=None, person_vel=None) -> Plan:
    """A fresh band from ``robot_pose`` ``(3,)`` to ``goal`` ``(3,)`` (x, y m; theta rad).

    Straight line with headings along the direction of travel (bent around
    ``person_xy`` ``(2,)`` if given and close to the line); ``dt`` from the
    segment length at half speed.
    """
    robot_pose = _check_vec("robot_pose", robot_pose, 3)
    goal = _check_vec("goal", goal, 3).astype(robot_pose.dtype)
    if person_xy is None:
        person_xy = robot_pose[:2] + 1e6  # far away: no bend
    person_xy = _check_vec("person_xy", person_xy, 2).astype(robot_pose.dtype)
    if person_vel is not None:
        person_vel = _check_vec("person_vel", person_vel, 2).astype(robot_pose.dtype)
    return _fresh_band(robot_pose, goal, person_xy, params, person_vel)


# ----------------------------------------------------------------------------
# residuals
# ----------------------------------------------------------------------------


def _person_at(times, person_xy, person_vel, person_pred, ref_dt):
    """Person position at ``times`` ``(N,)`` s: constant velocity or interpolated prediction.

    ``person_pred`` ``(H, 2)``: positions at ``k * ref_dt`` for ``k = 1..H``
    (the current position ``person_xy`` is at ``t = 0``); held constant after
    the last sample.
    """
    if person_pred is None:
        return person_xy[None] + times[:, None] * person_vel[None]
    path = jnp.concatenate([person_xy[None], person_pred], axis=0)  # (H+1, 2)
    H1 = path.shape[0]
    u = jnp.clip(times / ref_dt, 0.0, H1 - 1.0)
    i0 = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, H1 - 2)
    f = (u - i0)[:, None]
    return path[i0] * (1.0 - f) + path[i0 + 1] * f


def _segment_vel(poses, dts):
    """Signed linear (projected on the start heading) and angular velocity per segment."""
    d = poses[1:, :2] - poses[:-1, :2]
    th = poses[:-1, 2]
    proj = d[:, 0] * jnp.cos(th) + d[:, 1] * jnp.sin(th)
    dist = jnp.sqrt(jnp.sum(d**2, -1) + 1e-9)
    # TEB: |ds| / dt with the sign of the projection (smooth sign)
    sign = jnp.tanh(proj / 1e-3)
    v = sign * dist / dts
    w = _wrap(poses[1:, 2] - poses[:-1, 2]) / dts
    return v, w


def _hinge_interval(x, lo, hi):
    return jnp.maximum(0.0, x - hi) + jnp.maximum(0.0, lo - x)


def _residuals(poses, dts, ctx, params: PlannerParams, times=None):
    """All weighted residuals (a flat vector); the cost is their squared sum.

    ``times`` ``(K - 1,)``: the pose times ``t_1..t_{K-1}`` (s); by default
    ``cumsum(dts)``.  Passing them separately makes every residual depend on
    at most a few neighbouring variables (the structured Jacobian,
    :func:`_jacobian`).
    """
    if times is None:
        times = jnp.cumsum(dts)
    robot_vel, goal, person_xy, person_vel, person_pred = ctx
    sq = jnp.sqrt
    eps = params.penalty_eps
    v, w = _segment_vel(poses, dts)
    d = poses[1:, :2] - poses[:-1, :2]
    c1, s1 = jnp.cos(poses[:-1, 2]), jnp.sin(poses[:-1, 2])
    c2, s2 = jnp.cos(poses[1:, 2]), jnp.sin(poses[1:, 2])
    r_kin = sq(params.w_kinematics) * ((c1 + c2) * d[:, 1] - (s1 + s2) * d[:, 0])
    r_fwd = sq(params.w_forward) * jnp.maximum(0.0, -(c1 * d[:, 0] + s1 * d[:, 1]))
    r_time = sq(params.w_time) * dts
    r_v = sq(params.w_v) * _hinge_interval(v, params.min_v * (1 - eps), params.max_v * (1 - eps))
    r_w = sq(params.w_w) * _hinge_interval(w, -params.max_w * (1 - eps), params.max_w * (1 - eps))
    # accelerations: start (from the measured velocity), interior, goal (to rest)
    # the goal moves with the person (follow-ahead goals live in the person's
    # frame): at the band's end time it has moved by the person's predicted
    # displacement, and the band should end at the goal's speed
    t_end = times[-1]
    if params.goal_follows_person:
        tt2 = jnp.stack([t_end, t_end + 0.1])
        pe = _person_at(tt2, person_xy, person_vel, person_pred, params.ref_dt)
        goal_xy = goal[:2] + pe[0] - person_xy
        gvel = (pe[1] - pe[0]) / 0.1
        v_goal = gvel[0] * jnp.cos(poses[-1, 2]) + gvel[1] * jnp.sin(poses[-1, 2])
    else:
        goal_xy = goal[:2]
        v_goal = jnp.zeros((), v.dtype)
    vv = jnp.concatenate([robot_vel[:1], v, v_goal[None]])
    ww = jnp.concatenate([robot_vel[1:2], w, jnp.zeros((1,), w.dtype)])
    tt = jnp.concatenate([dts[:1], 0.5 * (dts[1:] + dts[:-1]), dts[-1:]])
    if params.free_goal_vel:
        vv, ww, tt = vv[:-1], ww[:-1], tt[:-1]
    a = (vv[1:] - vv[:-1]) / tt
    al = (ww[1:] - ww[:-1]) / tt
    amax, almax = params.max_acc * (1 - eps), params.max_ang_acc * (1 - eps)
    r_acc = sq(params.w_acc) * _hinge_interval(a, -amax, amax)
    r_alp = sq(params.w_ang_acc) * _hinge_interval(al, -almax, almax)
    # distance to the person: at the poses 1..K-1 and the segment midpoints
    t = jnp.concatenate([jnp.zeros((1,), dts.dtype), times])
    pts = jnp.concatenate([poses[1:, :2], 0.5 * (poses[1:, :2] + poses[:-1, :2])], axis=0)
    pts_t = jnp.concatenate([t[1:], 0.5 * (t[1:] + t[:-1])])
    pp = _person_at(pts_t, person_xy, person_vel, person_pred, params.ref_dt)
    dist_pred = jnp.sqrt(jnp.sum((pts - pp) ** 2, -1) + 1e-6)
    dist_now = jnp.sqrt(jnp.sum((pts - person_xy[None]) ** 2, -1) + 1e-6)
    dmin, dinf = params.min_person_dist, params.inflation_dist
    r_pp = jnp.sqrt(
        params.w_person * jnp.maximum(0.0, dmin - dist_pred) ** 2
        + params.w_person_inflation * jnp.maximum(0.0, dinf - dist_pred) ** 2
        + 1e-12
    )
    r_pn = jnp.sqrt(
        params.w_person_now * jnp.maximum(0.0, dmin - dist_now) ** 2
        + params.w_person_now_inflation * jnp.maximum(0.0, dinf - dist_now) ** 2
        + 1e-12
    )
    # goal pose at the end of the band
    r_goal = sq(params.w_goal) * (poses[-1, :2] - goal_xy)
    r_gth = sq(params.w_goal_theta) * _wrap(poses[-1, 2] - goal[2])[None]
    return jnp.concatenate([r_kin, r_fwd, r_time, r_v, r_w, r_acc, r_alp, r_pp, r_pn, r_goal, r_gth])


def _unpack(x, pose0, K):
    poses = jnp.concatenate([pose0[None], x[: 3 * (K - 1)].reshape(K - 1, 3)], axis=0)
    return poses, x[3 * (K - 1) :]


def _pack(plan: Plan):
    return jnp.concatenate([plan.poses[1:].reshape(-1), plan.dts])


def plan_cost(plan: Plan, robot_vel, goal, person_xy, person_vel, params: PlannerParams, person_pred=None):
    """Total cost (sum of squared weighted residuals) of ``plan``; scalar."""
    ctx = (robot_vel, goal, person_xy, person_vel, person_pred)
    r = _residuals(plan.poses, plan.dts, ctx, params)
    return jnp.sum(r**2)


def plan_velocities(plan: Plan):
    """Per-segment ``(v, w)`` of a band, ``(K - 1, 2)`` m/s, rad/s."""
    v, w = _segment_vel(plan.poses, plan.dts)
    return jnp.stack([v, w], -1)


# ----------------------------------------------------------------------------
# solver
# ----------------------------------------------------------------------------


def _shift(plan: Plan, robot_pose, goal, params: PlannerParams, person_xy, person_vel, person_pred) -> Plan:
    """Warm start: the old band advanced in time by ``cmd_dt``.

    The old band is resampled at ``K`` equally spaced times from ``cmd_dt``
    (what the robot should have driven since) to its end, so the velocity
    profile carries over; then its first pose is replaced by the current robot
    pose and its last by the (possibly moved) goal.  Headings are unwrapped
    relative to the current robot heading so that the band stays continuous.
    """
    K = plan.poses.shape[0]
    t = jnp.concatenate([jnp.zeros((1,), plan.dts.dtype), jnp.cumsum(plan.dts)])
    T_old = t[-1]
    s0 = jnp.minimum(params.cmd_dt, 0.5 * T_old)
    tau = s0 + jnp.arange(K, dtype=t.dtype) * (T_old - s0) / (K - 1)
    poses = jax.vmap(lambda c: jnp.interp(tau, t, c), in_axes=1, out_axes=1)(plan.poses)
    dts = jnp.full((K - 1,), 1.0, t.dtype) * (T_old - s0) / (K - 1)
    off = robot_pose[2] + _wrap(poses[1, 2] - robot_pose[2]) - poses[1, 2]
    poses = poses.at[:, 2].add(off)
    g_th = poses[-2, 2] + _wrap(goal[2] - poses[-2, 2])
    poses = poses.at[0].set(robot_pose)
    g_xy = _goal_at(T_old - s0, goal, person_xy, person_vel, person_pred, params)
    poses = poses.at[-1].set(jnp.concatenate([g_xy, g_th[None]]))
    return Plan(poses=poses, dts=jnp.clip(dts, params.min_dt, params.max_dt))


def _jac_structure(K: int, free_goal_vel: bool, goal_follows_person: bool):
    """Sparsity pattern and column colouring of the residual Jacobian (numpy, static).

    The Jacobian is taken with respect to ``z = [poses[1:] (3 (K-1)), dts
    (K-1), times (K-1)]`` where ``times`` are the pose times treated as
    independent variables; then each residual touches at most three
    neighbouring poses, two neighbouring intervals and two neighbouring
    times, so columns ``i`` and ``i + 3`` (poses; per component) or ``i + 2``
    (intervals, times) never share a row and can share one ``jvp``
    direction (a colouring: 9 + 2 + 2 = 13 directions instead of 28).

    Returns ``(pattern (R, 5 (K-1)) bool, colour (5 (K-1),) int, n_colours)``.
    Row layout: that of :func:`_residuals`.
    """
    import numpy as np

    S = K - 1  # segments / free poses / intervals / times
    n_acc = S if free_goal_vel else S + 1
    sizes = [("kin", S), ("fwd", S), ("time", S), ("v", S), ("w", S), ("acc", n_acc), ("alp", n_acc),
             ("pp", 2 * S), ("pn", 2 * S), ("goal", 2), ("gth", 1)]
    off, o = {}, 0
    for name, n in sizes:
        off[name] = o
        o += n
    R = o
    n_col = 5 * S
    pat = np.zeros((R, n_col), bool)
    colour = np.zeros((n_col,), np.int64)

    def rows(name, idx):
        n = dict(sizes)[name]
        return [off[name] + i for i in idx if 0 <= i < n]

    for i in range(1, K):  # pose i (poses[0] is fixed)
        segs = [i - 1, i] if i <= K - 2 else [i - 1]
        r = []
        for nm in ("kin", "fwd", "v", "w"):
            r += rows(nm, segs)
        r += rows("acc", [i - 1, i, i + 1]) + rows("alp", [i - 1, i, i + 1])
        for nm in ("pp", "pn"):
            r += rows(nm, [i - 1]) + rows(nm, [S + s for s in segs])
        if i == K - 1:
            r += rows("goal", [0, 1]) + rows("gth", [0])
        for c in range(3):
            col = 3 * (i - 1) + c
            pat[r, col] = True
            colour[col] = 3 * c + (i - 1) % 3
    for j in range(S):  # interval j, times fixed
        r = rows("time", [j]) + rows("v", [j]) + rows("w", [j]) + rows("acc", [j, j + 1]) + rows("alp", [j, j + 1])
        col = 3 * S + j
        pat[r, col] = True
        colour[col] = 9 + j % 2
    for k in range(1, K):  # time of pose k
        segs = [k - 1, k] if k <= K - 2 else [k - 1]
        r = []
        for nm in ("pp", "pn"):
            r += rows(nm, [k - 1]) + rows(nm, [S + s for s in segs])
        if k == K - 1 and goal_follows_person:
            r += rows("goal", [0, 1]) + (rows("acc", [S]) if not free_goal_vel else [])
        col = 4 * S + k - 1
        pat[r, col] = True
        colour[col] = 11 + (k - 1) % 2
    n_colours = 13
    # the colouring must be valid: no two columns of one colour share a row
    for c in range(n_colours):
        assert pat[:, colour == c].sum(1).max() <= 1, "planner: invalid Jacobian colouring"
    return pat, colour, n_colours


def _jacobian(x, pose0, ctx, params: PlannerParams):
    """Residuals ``r`` ``(R,)`` and their Jacobian ``(R, 4 (K-1))`` at ``x`` (packed band).

    Structured forward mode (:func:`_jac_structure`): 13 ``jvp`` directions
    over ``(poses, dts, times)``, decompressed with the static sparsity
    pattern, then the chain rule ``times = cumsum(dts)`` (a reverse cumulative
    sum over the time columns) gives the interval columns.  Equal to
    ``jax.jacfwd`` of the residuals (tested) at about half the cost.
    """
    import numpy as np

    K = params.n_poses
    S = K - 1
    pat, colour, n_c = _jac_structure(K, params.free_goal_vel, params.goal_follows_person)
    poses, dts = _unpack(x, pose0, K)
    times = jnp.cumsum(dts)
    z = jnp.concatenate([x, times])

    def f(z):
        p, d = _unpack(z[: 4 * S], pose0, K)
        return _residuals(p, d, ctx, params, times=z[4 * S :])

    seeds = jnp.asarray((colour[None, :] == np.arange(n_c)[:, None]).astype(np.float32), z.dtype)  # (C, n)
    r, jv = jax.vmap(lambda t: jax.jvp(f, (z,), (t,)), out_axes=(None, 0))(seeds)  # (R,), (C, R)
    Jz = jnp.take(jv.T, jnp.asarray(colour), axis=1) * jnp.asarray(pat, z.dtype)  # (R, 5 S)
    Jt = Jz[:, 4 * S :]
    Jt_rev = jnp.cumsum(Jt[:, ::-1], axis=1)[:, ::-1]  # d r / d dts_j through t_k, k > j
    J = jnp.concatenate([Jz[:, : 3 * S], Jz[:, 3 * S : 4 * S] + Jt_rev], axis=1)
    return r, J


_ALPHAS = (1.0, 0.5, 0.25, 0.1)


def _lm(plan: Plan, ctx, params: PlannerParams) -> Plan:
    K = params.n_poses
    pose0 = plan.poses[0]

    def res(x):
        poses, dts = _unpack(x, pose0, K)
        r = _residuals(poses, dts, ctx, params)
        return r, r

    def cost(x):
        return jnp.sum(res(x)[0] ** 2)

    n = 3 * (K - 1) + (K - 1)
    is_dt = jnp.arange(n) >= 3 * (K - 1)

    def project(x):
        return jnp.where(is_dt, jnp.clip(x, params.min_dt, params.max_dt), x)

    def body(carry, _):
        x, lam, c = carry
        r, J = _jacobian(x, pose0, ctx, params)
        H = J.T @ J
        g = J.T @ r
        D = jnp.diagonal(H) + 1e-3
        A = H + lam * jnp.diag(D)
        # Cholesky (measured: faster than a vectorised Gauss-Jordan loop at K = 8;
        # the normal equations are dense because the times couple all intervals)
        L = jnp.linalg.cholesky(A)
        y = jax.scipy.linalg.solve_triangular(L, -g, lower=True)
        dx = jax.scipy.linalg.solve_triangular(L.T, y, lower=False)
        # a short backtracking search along the LM step: hinge penalties make
        # the full Gauss-Newton step overshoot often; residual evaluations are
        # cheap next to the Jacobian
        alphas = jnp.asarray(_ALPHAS, x.dtype)
        cands = jax.vmap(lambda a: project(x + a * dx))(alphas)
        costs = jax.vmap(cost)(cands)
        costs = jnp.where(jnp.isfinite(costs), costs, jnp.inf)
        best = jnp.argmin(costs)
        c_new, x_new = costs[best], cands[best]
        ok = c_new < c
        x = jnp.where(ok, x_new, x)
        c = jnp.where(ok, c_new, c)
        lam = jnp.where(ok, jnp.where(best == 0, lam * 0.3, lam), lam * 10.0)
        lam = jnp.clip(lam, 1e-6, 1e6)
        return (x, lam, c), None

    x0 = project(_pack(plan))
    c0 = cost(x0)
    lam0 = jnp.asarray(params.lm_lambda, x0.dtype)
    (x, _, _), _ = jax.lax.scan(body, (x0, lam0, c0), None, length=params.iterations)
    poses, dts = _unpack(x, pose0, K)
    return Plan(poses=poses, dts=dts)


def _command(plan: Plan, params: PlannerParams):
    """Mean (v, w) along the band over its first ``cmd_dt`` seconds.

    The band pose at ``t = cmd_dt`` is interpolated linearly in time (held at
    the band's end); ``v`` is the displacement projected on the mean heading,
    ``w`` the heading change, both divided by ``cmd_dt``.
    """
    t = jnp.concatenate([jnp.zeros((1,), plan.dts.dtype), jnp.cumsum(plan.dts)])
    T = params.cmd_dt
    K = plan.poses.shape[0]
    i = jnp.clip(jnp.sum(t[1:-1] <= T), 0, K - 2)
    f = jnp.clip((T - t[i]) / plan.dts[i], 0.0, 1.0)
    p0, p1 = plan.poses[i], plan.poses[i + 1]
    dth = _wrap(p1[2] - p0[2])
    pT = jnp.concatenate([p0[:2] + f * (p1[:2] - p0[:2]), (p0[2] + f * dth)[None]])
    start = plan.poses[0]
    d = pT[:2] - start[:2]
    dth_T = pT[2] - start[2]
    mid = start[2] + 0.5 * dth_T
    v = (d[0] * jnp.cos(mid) + d[1] * jnp.sin(mid)) / T
    w = dth_T / T
    return v, w


def _safety_filter(cmd, robot_pose, robot_vel, person_xy, person_vel, params: PlannerParams):
    """Cap ``v`` so the closing speed to the person stays brakeable.

    With ``d`` the distance to the person and ``u`` the unit vector to them,
    the robot's closing speed ``v (cos th, sin th) . u - person_vel . u`` must
    not exceed ``sqrt(2 max_acc (d - safety_dist - v_now cmd_dt))`` (zero
    inside the safety distance; one control period of reaction).  Only forward (towards the person) commands are capped; the
    cap may become a reverse command, clipped at ``min_v``.
    """
    rel = person_xy - robot_pose[:2]
    d = jnp.sqrt(jnp.sum(rel**2) + 1e-9)
    u = rel / d
    c = jnp.cos(robot_pose[2]) * u[0] + jnp.sin(robot_pose[2]) * u[1]  # heading . u
    # one control period of reaction at the current speed before braking
    gap = d - params.safety_dist - jnp.maximum(robot_vel[0], 0.0) * params.cmd_dt
    allowed = jnp.sqrt(2.0 * params.max_acc * jnp.maximum(gap, 0.0) + 1e-9)
    vmax_dir = (allowed + jnp.dot(person_vel, u)) / jnp.maximum(c, 1e-3)
    capped = jnp.clip(jnp.minimum(cmd[0], vmax_dir), params.min_v, params.max_v)
    # only when, at the commanded velocity, the closest approach within the
    # horizon comes inside the safety distance
    vr = cmd[0] * jnp.stack([jnp.cos(robot_pose[2]), jnp.sin(robot_pose[2])])
    vrel = person_vel - vr
    t_cpa = jnp.clip(-jnp.dot(rel, vrel) / (jnp.dot(vrel, vrel) + 1e-6), 0.0, params.safety_horizon)
    miss = jnp.sqrt(jnp.sum((rel + vrel * t_cpa) ** 2) + 1e-9)
    v = jnp.where((c > 0.05) & (miss < params.safety_dist), capped, cmd[0])
    return jnp.stack([v, cmd[1]])


def plan_step(
    plan: Plan,
    robot_pose,
    robot_vel,
    goal,
    person_xy,
    person_vel,
    params: PlannerParams,
    person_pred=None,
):
    """One planning cycle: warm start, LM iterations, command for now.

    Args:
      plan: the previous :class:`Plan` (from :func:`plan_init` or the last
        call); its ``K`` must equal ``params.n_poses``.
      robot_pose: ``(3,)`` current robot pose (x, y m; theta rad), world.
      robot_vel: ``(2,)`` current robot (v m/s, w rad/s).
      goal: ``(3,)`` goal pose (x, y m; theta rad), world.
      person_xy: ``(2,)`` person position, m, world.
      person_vel: ``(2,)`` person velocity, m/s, world (constant-velocity
        prediction when ``person_pred`` is None).
      params: :class:`PlannerParams`.
      person_pred: optional ``(H, 2)`` predicted person positions at times
        ``k * params.ref_dt`` for ``k = 1..H`` (the current one is
        ``person_xy``), held after the last one.

    Returns:
      ``(cmd, plan)``: ``cmd`` ``(2,)`` = (v m/s, w rad/s) from the first
      segment of the optimised band, clipped to the limits (zero if the
      solution is not finite), and the optimised band (warm start for the
      next call).
    """
    robot_pose = _check_vec("robot_pose", robot_pose, 3)
    dtype = robot_pose.dtype
    robot_vel = _check_vec("robot_vel", robot_vel, 2).astype(dtype)
    goal = _check_vec("goal", goal, 3).astype(dtype)
    person_xy = _check_vec("person_xy", person_xy, 2).astype(dtype)
    person_vel = _check_vec("person_vel", person_vel, 2).astype(dtype)
    K = params.n_poses
    if plan.poses.shape != (K, 3) or plan.dts.shape != (K - 1,):
        raise ValueError(
            f"plan_step: plan has poses {plan.poses.shape} / dts {plan.dts.shape}, "
            f"expected ({K}, 3) / ({K - 1},) for params.n_poses={K}"
        )
    if person_pred is not None:
        person_pred = jnp.asarray(person_pred, dtype)
        if person_pred.ndim != 2 or person_pred.shape[-1] != 2 or person_pred.shape[0] < 1:
            raise ValueError(f"plan_step: person_pred must have shape (H, 2), got {person_pred.shape}")
    ctx = (robot_vel, goal, person_xy, person_vel, person_pred)
    plan = Plan(poses=plan.poses.astype(dtype), dts=plan.dts.astype(dtype))

    # warm start vs. fresh band (sanity reset)
    warm = _shift(plan, robot_pose, goal, params, person_xy, person_vel, person_pred)
    fresh = _fresh_band(robot_pose, goal, person_xy, params, person_vel, person_pred)
    finite = jnp.all(jnp.isfinite(warm.poses)) & jnp.all(jnp.isfinite(warm.dts))
    near_start = jnp.linalg.norm(plan.poses[1, :2] - robot_pose[:2]) < params.reset_start_dist
    near_goal = jnp.linalg.norm(plan.poses[-1, :2] - goal[:2]) < params.reset_goal_dist
    warm_safe = jnp.where(finite, warm.poses, fresh.poses), jnp.where(finite, warm.dts, fresh.dts)
    warm = Plan(poses=warm_safe[0], dts=warm_safe[1])
    c_warm = plan_cost(warm, robot_vel, goal, person_xy, person_vel, params, person_pred)
    c_fresh = plan_cost(fresh, robot_vel, goal, person_xy, person_vel, params, person_pred)
    use_warm = finite & near_start & near_goal & (c_warm <= c_fresh)
    init = jax.tree_util.tree_map(lambda a, b: jnp.where(use_warm, a, b), warm, fresh)

    new = _lm(init, ctx, params)
    v, w = _command(new, params)
    cmd = jnp.stack([jnp.clip(v, params.min_v, params.max_v), jnp.clip(w, -params.max_w, params.max_w)])
    if params.safety_filter:
        cmd = _safety_filter(cmd, robot_pose, robot_vel, person_xy, person_vel, params)
    ok = jnp.all(jnp.isfinite(cmd)) & jnp.all(jnp.isfinite(new.poses)) & jnp.all(jnp.isfinite(new.dts))
    cmd = jnp.where(ok, cmd, jnp.zeros_like(cmd))
    new = jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), new, fresh)
    return cmd, new
