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
  so 13 coloured ``jvp`` directions replace ``jax.jacfwd``'s 28 at K = 8;
  for a batch, ``J^T J`` is summed from the products of derivatives that
  share a row, without forming ``J``, :func:`_normal_equations`; for one
  episode (vmapped) the dense ``J J^T``; Marquardt-damped normal
  equations solved by Cholesky, a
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
the goal and the person's position is available.  :func:`plan_step` plans
for one robot; batch it with ``jax.vmap`` or call :func:`plan_step_batch`.
"""

from __future__ import annotations

import functools
from typing import Any, Mapping, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

__all__ = [
    "PlannerParams",
    "Plan",
    "plan_init",
    "plan_init_batch",
    "plan_step",
    "plan_step_batch",
    "plan_cost",
    "plan_velocities",
    "load_planner_params",
]


_TWO_PI = 2.0 * np.pi


def _wrap(a):
    """Wrap angles to [-pi, pi]; derivative 1 almost everywhere (cheaper than ``atan2(sin, cos)``)."""
    return a - _TWO_PI * jnp.round(a / _TWO_PI)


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
      line_search: how many of the step sizes 1, 0.5, 0.25, 0.1 each LM
        iteration tries along its step (1..4; static).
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
    line_search: int = struct.field(pytree_node=False, default=4)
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
        for k in ("n_poses", "iterations", "line_search"):
            if k in d:
                d[k] = int(d[k])
        flags = ("free_goal_vel", "goal_follows_person", "safety_filter")
        for k in flags:
            if k in d:
                d[k] = bool(d[k])
        for k, v in d.items():
            if k not in ("n_poses", "iterations", "line_search") + flags:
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
        if not 1 <= self.line_search <= 4:
            raise ValueError(f"PlannerParams: line_search must be 1..4, got {self.line_search}")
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
# lanes: the batch is the trailing axis
# ----------------------------------------------------------------------------
#
# Every internal function works on "lanes": arrays whose last axis runs over
# episodes (N of them; N = 1 for a single plan).  Band quantities are
# ``(K, N)`` (one row per pose) or ``(K - 1, N)`` (per interval), scalars per
# episode are ``(N,)``, so the element-wise work (residuals, band set-up,
# warm start, command) runs along the episodes; the normal equations and
# their Cholesky solve go batch-major (:func:`_lm_direction`; unrolling them
# over the lanes was measured slower on the CPU).  :func:`plan_step` (one
# episode) and :func:`plan_step_batch` (a leading batch axis) are thin
# wrappers around the same lanes code.  Measured (benchmarks/planner_speed.py,
# 2-core CPU): ``plan_step_batch`` runs at 0.85-0.93x the speed of
# ``jax.vmap(plan_step)`` and gives the same commands (to 1e-4 m/s); the
# rewrite's gain over the previous vmapped planner was ~1.5x.


class _Ctx(NamedTuple):
    """What a band is optimised against, per lane: ``(N,)`` each, ``pred`` ``(H, 2, N)`` or None."""

    v0: Any  # current robot linear velocity, m/s
    w0: Any  # current robot angular velocity, rad/s
    gx: Any  # goal pose, world (m, m, rad)
    gy: Any
    gth: Any
    px: Any  # person position now, m
    py: Any
    pvx: Any  # person velocity now, m/s
    pvy: Any
    pred: Any  # predicted person positions at k * ref_dt, k = 1..H, m; or None


def _move_time(dist, vmax, amax):
    """Duration of a rest-to-rest move over ``dist`` (accelerate, cruise, brake), s."""
    return jnp.where(dist < vmax**2 / amax, 2.0 * jnp.sqrt(dist / amax + 1e-12), dist / vmax + vmax / amax)


def _person_at(times, c: _Ctx, ref_dt):
    """Person position at ``times`` ``(M, N)`` s: constant velocity, or the prediction
    interpolated linearly (held after its last sample).  Returns ``(x, y)``, ``(M, N)`` each."""
    if c.pred is None:
        return c.px + times * c.pvx, c.py + times * c.pvy
    path = jnp.concatenate([jnp.stack([c.px, c.py])[None], c.pred], axis=0)  # (H+1, 2, N)
    H1 = path.shape[0]
    u = jnp.clip(times / ref_dt, 0.0, H1 - 1.0)
    i0 = jax.lax.stop_gradient(jnp.clip(jnp.floor(u), 0.0, H1 - 2.0))
    f = (u - i0)[:, None]  # (M, 1, N)
    h = jnp.arange(H1, dtype=times.dtype)[None, :, None]
    w = jnp.where(h == i0[:, None], 1.0 - f, 0.0) + jnp.where(h == i0[:, None] + 1.0, f, 0.0)  # (M, H+1, N)
    return jnp.sum(w * path[None, :, 0], axis=1), jnp.sum(w * path[None, :, 1], axis=1)


def _goal_at(t, c: _Ctx, params: PlannerParams):
    """Goal position at time ``t`` ``(N,)`` s: moved with the person's predicted
    displacement if ``params.goal_follows_person``, else fixed.  ``(x, y)``, ``(N,)`` each."""
    if not params.goal_follows_person:
        return c.gx, c.gy
    ex, ey = _person_at(t[None], c, params.ref_dt)
    return c.gx + ex[0] - c.px, c.gy + ey[0] - c.py


def _select(onehot, a):
    """``a[idx]`` along axis 0 for a per-lane index given as a one-hot ``(K, N)`` mask."""
    return jnp.sum(jnp.where(onehot, a, 0.0), axis=0)


def _fresh_band(x0, y0, th0, c: _Ctx, params: PlannerParams):
    """Straight band robot -> goal, bent around the person when it passes close.

    Interior poses are pushed sideways (to the side of the line away from the
    person at their closest approach) by ``max(0, R - dist)`` with ``R`` the
    inflation distance and ``dist`` the smaller of the distances to the
    person now and to their predicted position at the pose's time (constant
    velocity or the prediction), so that a band through the person starts on
    one side of them instead of in a symmetric dead end.  Headings follow the
    direction of travel; the intervals are equal, summing to the duration of
    a rest-to-rest move (accelerate, cruise, brake) over the band's length
    and turning.  Lanes: ``x0, y0, th0`` ``(N,)``; returns ``(X, Y, TH, DT)``.
    """
    K = params.n_poses
    dtype = x0.dtype
    s = jnp.linspace(0.0, 1.0, K, dtype=dtype)[:, None]  # (K, 1)
    # duration of the move (two fixed-point steps when the goal moves with the
    # person) and the goal at the band's end
    ex, ey = c.gx, c.gy
    T0 = None
    for _ in range(2 if params.goal_follows_person else 1):
        L = jnp.sqrt((ex - x0) ** 2 + (ey - y0) ** 2 + 1e-12)
        T0 = _move_time(L, params.max_v, params.max_acc)
        ex, ey = _goal_at(T0, c, params)
    dx, dy = ex - x0, ey - y0
    L = jnp.sqrt(dx**2 + dy**2 + 1e-12)
    nx, ny = -dy / L, dx / L  # left normal
    lx, ly = x0 + s * dx, y0 + s * dy  # (K, N)
    ppx, ppy = _person_at(s * T0, c, params.ref_dt)
    R = params.inflation_dist
    d_now = jnp.sqrt((lx - c.px) ** 2 + (ly - c.py) ** 2 + 1e-12)
    d_pred = jnp.sqrt((lx - ppx) ** 2 + (ly - ppy) ** 2 + 1e-12)
    k = jnp.arange(K)[:, None]
    closest = k == jnp.argmin(d_pred, axis=0)[None]
    use_pred = jnp.min(d_pred, 0) < jnp.min(d_now, 0)
    cx = jnp.where(use_pred, _select(closest, ppx), c.px)
    cy = jnp.where(use_pred, _select(closest, ppy), c.py)
    side = dx * (cy - y0) - dy * (cx - x0)  # > 0: person to the left
    sgn = jnp.where(side > 0, -1.0, 1.0)
    push = jnp.maximum(0.0, R - jnp.minimum(d_now, d_pred)) * ((k > 0) & (k < K - 1))
    X = lx + sgn * push * nx
    Y = ly + sgn * push * ny
    sx, sy = X[1:] - X[:-1], Y[1:] - Y[:-1]
    seg_len = jnp.sqrt(sx**2 + sy**2 + 1e-12)
    travel = jnp.arctan2(sy, sx)  # (K-1, N)
    # headings continuous with the start heading (unwrapped band)
    travel_th = th0 + jnp.cumsum(_wrap(jnp.diff(jnp.concatenate([th0[None], travel]), axis=0)), axis=0)
    interp_th = th0 + s * _wrap(c.gth - th0)
    th_int = jnp.where(L > 0.2, travel_th[:-1], interp_th[1:-1])  # (K-2, N)
    th_end = th0 + _wrap(c.gth - th0)
    if K > 2:
        th_end = th_int[-1] + _wrap(th_end - th_int[-1])
    TH = jnp.concatenate([th0[None], th_int, th_end[None]])
    # time of a rest-to-rest move over the band, linear and angular, spread
    # uniformly over the intervals
    T = jnp.maximum(
        _move_time(jnp.sum(seg_len, 0), params.max_v, params.max_acc),
        _move_time(jnp.sum(jnp.abs(jnp.diff(TH, axis=0)), 0), params.max_w, params.max_ang_acc),
    )
    DT = jnp.clip(jnp.broadcast_to(T / (K - 1), (K - 1,) + T.shape), params.min_dt, params.max_dt)
    return X, Y, TH, DT


def _hinge_interval(x, lo, hi):
    return jnp.maximum(0.0, x - hi) + jnp.maximum(0.0, lo - x)


def _segment_vel(X, Y, TH, DT, cth=None, sth=None):
    """Signed linear (|ds| / dt with the sign of the projection on the start
    heading, as TEB) and angular velocity per segment, ``(K - 1, N)`` each."""
    if cth is None:
        cth, sth = jnp.cos(TH), jnp.sin(TH)
    dx, dy = X[1:] - X[:-1], Y[1:] - Y[:-1]
    proj = dx * cth[:-1] + dy * sth[:-1]
    dist = jnp.sqrt(dx**2 + dy**2 + 1e-9)
    v = jnp.tanh(proj / 1e-3) * dist / DT
    w = _wrap(TH[1:] - TH[:-1]) / DT
    return v, w, proj


def _residuals(X, Y, TH, DT, c: _Ctx, params: PlannerParams, T=None):
    """All weighted residuals ``(R, N)``; the cost is their squared sum per lane.

    ``X, Y, TH`` ``(K, N)`` (row 0 = the current robot pose), ``DT``
    ``(K - 1, N)``.  ``T`` ``(K - 1, N)``: the pose times ``t_1..t_{K-1}`` (s),
    by default ``cumsum(DT)``; passing them separately makes every residual
    depend on at most a few neighbouring variables (:func:`_jac_structure`).
    Row layout: kinematics, forward, time, v, w (K - 1 each), linear and
    angular acceleration (K each, K - 1 with ``free_goal_vel``), distance to
    the predicted and to the current person (2 (K - 1) each: poses 1..K-1,
    then the segment midpoints), goal position (2), goal heading (1).
    """
    if T is None:
        T = jnp.cumsum(DT, axis=0)
    sq = np.sqrt
    eps = params.penalty_eps
    cth, sth = jnp.cos(TH), jnp.sin(TH)
    v, w, proj = _segment_vel(X, Y, TH, DT, cth, sth)
    dx, dy = X[1:] - X[:-1], Y[1:] - Y[:-1]
    r_kin = sq(params.w_kinematics) * ((cth[:-1] + cth[1:]) * dy - (sth[:-1] + sth[1:]) * dx)
    r_fwd = sq(params.w_forward) * jnp.maximum(0.0, -proj)
    r_time = sq(params.w_time) * DT
    r_v = sq(params.w_v) * _hinge_interval(v, params.min_v * (1 - eps), params.max_v * (1 - eps))
    r_w = sq(params.w_w) * _hinge_interval(w, -params.max_w * (1 - eps), params.max_w * (1 - eps))
    # accelerations: start (from the measured velocity), interior, goal; the
    # goal moves with the person (follow-ahead goals live in the person's
    # frame): at the band's end time it has moved by the person's predicted
    # displacement, and the band should end at the goal's speed
    t_end = T[-1]
    if params.goal_follows_person:
        ex, ey = _person_at(jnp.stack([t_end, t_end + 0.1]), c, params.ref_dt)
        gx, gy = c.gx + ex[0] - c.px, c.gy + ey[0] - c.py
        v_goal = ((ex[1] - ex[0]) * cth[-1] + (ey[1] - ey[0]) * sth[-1]) / 0.1
    else:
        gx, gy = c.gx, c.gy
        v_goal = jnp.zeros_like(t_end)
    vv = jnp.concatenate([c.v0[None], v, v_goal[None]])
    ww = jnp.concatenate([c.w0[None], w, jnp.zeros_like(w[:1])])
    tt = jnp.concatenate([DT[:1], 0.5 * (DT[1:] + DT[:-1]), DT[-1:]])
    if params.free_goal_vel:
        vv, ww, tt = vv[:-1], ww[:-1], tt[:-1]
    a = (vv[1:] - vv[:-1]) / tt
    al = (ww[1:] - ww[:-1]) / tt
    amax, almax = params.max_acc * (1 - eps), params.max_ang_acc * (1 - eps)
    r_acc = sq(params.w_acc) * _hinge_interval(a, -amax, amax)
    r_alp = sq(params.w_ang_acc) * _hinge_interval(al, -almax, almax)
    # distance to the person at the poses 1..K-1 and the segment midpoints
    t = jnp.concatenate([jnp.zeros_like(T[:1]), T])
    qx = jnp.concatenate([X[1:], 0.5 * (X[1:] + X[:-1])])
    qy = jnp.concatenate([Y[1:], 0.5 * (Y[1:] + Y[:-1])])
    qt = jnp.concatenate([t[1:], 0.5 * (t[1:] + t[:-1])])
    ppx, ppy = _person_at(qt, c, params.ref_dt)
    dist_pred = jnp.sqrt((qx - ppx) ** 2 + (qy - ppy) ** 2 + 1e-6)
    dist_now = jnp.sqrt((qx - c.px) ** 2 + (qy - c.py) ** 2 + 1e-6)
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
    r_goal = sq(params.w_goal) * jnp.stack([X[-1] - gx, Y[-1] - gy])
    r_gth = sq(params.w_goal_theta) * _wrap(TH[-1] - c.gth)[None]
    return jnp.concatenate([r_kin, r_fwd, r_time, r_v, r_w, r_acc, r_alp, r_pp, r_pn, r_goal, r_gth])


def _unpack(xv, x0, y0, th0, K):
    """Packed variables ``(4 (K-1), N)`` = ``[x_1.., y_1.., theta_1.., dt..]`` -> ``(X, Y, TH, DT)``."""
    S = K - 1
    X = jnp.concatenate([x0[None], xv[:S]])
    Y = jnp.concatenate([y0[None], xv[S : 2 * S]])
    TH = jnp.concatenate([th0[None], xv[2 * S : 3 * S]])
    return X, Y, TH, xv[3 * S :]


def _pack(X, Y, TH, DT):
    return jnp.concatenate([X[1:], Y[1:], TH[1:], DT])


# ----------------------------------------------------------------------------
# structured normal equations
# ----------------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def _jac_structure(K: int, free_goal_vel: bool, goal_follows_person: bool):
    """Static sparsity pattern and column colouring of the residual Jacobian (numpy).

    The Jacobian is taken with respect to ``z = [x_1..x_S, y_1..y_S,
    theta_1..theta_S, dt_1..dt_S, t_1..t_S]`` (``S = K - 1``) where the pose
    times ``t`` are treated as independent variables; then each residual
    touches at most three neighbouring poses, two neighbouring intervals and
    two neighbouring times, so columns ``i`` and ``i + 3`` (poses, per
    component) or ``i + 2`` (intervals, times) never share a row and can
    share one ``jvp`` direction (a colouring: 9 + 2 + 2 = 13 directions
    instead of 5 S).

    Returns ``(pattern (R, 5 S) bool, colour (5 S,) int, n_colours)``; row
    layout: that of :func:`_residuals`.
    """
    S = K - 1
    n_acc = S if free_goal_vel else S + 1
    sizes = [("kin", S), ("fwd", S), ("time", S), ("v", S), ("w", S), ("acc", n_acc), ("alp", n_acc),
             ("pp", 2 * S), ("pn", 2 * S), ("goal", 2), ("gth", 1)]
    off, o = {}, 0
    for name, n in sizes:
        off[name] = o
        o += n
    R = o
    nz = 5 * S
    pat = np.zeros((R, nz), bool)
    colour = np.zeros((nz,), np.int64)

    def rows(name, idx):
        n = dict(sizes)[name]
        return [off[name] + i for i in idx if 0 <= i < n]

    for i in range(1, K):  # pose i (pose 0 is fixed)
        segs = [i - 1, i] if i <= K - 2 else [i - 1]
        r = []
        for nm in ("kin", "fwd", "v", "w"):
            r += rows(nm, segs)
        r += rows("acc", [i - 1, i, i + 1]) + rows("alp", [i - 1, i, i + 1])
        for nm in ("pp", "pn"):
            r += rows(nm, [i - 1]) + rows(nm, [S + s for s in segs])
        if i == K - 1:
            r += rows("goal", [0, 1]) + rows("gth", [0])
        for comp in range(3):
            col = comp * S + (i - 1)
            pat[r, col] = True
            colour[col] = 3 * comp + (i - 1) % 3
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
    for cc in range(n_colours):  # the colouring must be valid
        assert pat[:, colour == cc].sum(1).max() <= 1, "planner: invalid Jacobian colouring"
    return pat, colour, n_colours


def _compressed_jvp(xv, x0, y0, th0, c: _Ctx, params: PlannerParams):
    """Residuals ``r`` ``(R, N)`` and the coloured directional derivatives ``jv`` ``(C, R, N)``.

    Forward mode over ``z = (poses, dts, times)`` (:func:`_jac_structure`):
    ``jv[k, r] = d r_r / d z_i`` for the one column ``i`` of colour ``k``
    that row ``r`` touches (0 when it touches none).
    """
    K = params.n_poses
    S = K - 1
    _, colour, n_c = _jac_structure(K, params.free_goal_vel, params.goal_follows_person)
    z = jnp.concatenate([xv, jnp.cumsum(xv[3 * S :], axis=0)])  # (5 S, N)

    def f(z):
        X, Y, TH, DT = _unpack(z[: 4 * S], x0, y0, th0, K)
        return _residuals(X, Y, TH, DT, c, params, T=z[4 * S :])

    # the colours' directions batched with vmap (the primal is computed once;
    # a Python loop of jvps ran ~2x faster but compiled ~10x slower under
    # reverse-mode differentiation of the solver)
    seeds = (colour[None, :] == np.arange(n_c)[:, None]).astype(np.float32)  # (C, 5S)
    tangents = jnp.broadcast_to(jnp.asarray(seeds, z.dtype)[:, :, None], seeds.shape + z.shape[-1:])
    return jax.vmap(lambda t: jax.jvp(f, (z,), (t,)), out_axes=(None, 0))(tangents)  # (R, N), (C, R, N)


def _jacobian(xv, x0, y0, th0, c: _Ctx, params: PlannerParams):
    """Residuals and their dense Jacobian at the packed band ``xv`` ``(n, N)``, ``n = 4 (K - 1)``.

    :func:`_compressed_jvp` decompressed with the static pattern and the chain
    rule ``times = cumsum(dts)`` (a reverse cumulative sum over the time
    columns gives the interval columns).  Returns ``r`` ``(R, N)`` and ``J``
    batch-major ``(N, n, R)`` (``J[b, i, r] = d r_r / d x_i`` of episode
    ``b``).  Equal to ``jax.jacfwd`` (tested); the solver uses it for one
    lane, and :func:`_normal_equations` (which never forms ``J``) for many.
    """
    S = params.n_poses - 1
    pat, colour, _ = _jac_structure(params.n_poses, params.free_goal_vel, params.goal_follows_person)
    r, jv = _compressed_jvp(xv, x0, y0, th0, c, params)
    jvT = jnp.transpose(jv, (2, 0, 1))  # (N, C, R)
    Jz = jnp.take(jvT, jnp.asarray(colour), axis=1) * jnp.asarray(pat.T, jv.dtype)[None]  # (N, 5 S, R)
    J = jnp.concatenate([Jz[:, : 3 * S], Jz[:, 3 * S : 4 * S] + _rev_cumsum(Jz[:, 4 * S :], 1)], axis=1)
    return r, J


def _rev_cumsum(a, axis):
    """``out[j] = sum_{k >= j} a[k]`` along ``axis``."""
    return jnp.flip(jnp.cumsum(jnp.flip(a, axis), axis), axis)


def _padded_sums(groups: list[np.ndarray], pad: int):
    """Static index tables that sum variable-length groups of items by padded gathers.

    ``groups[e]`` lists the item indices summed into output ``e``.  Groups are
    bucketed by length (padding each bucket to its longest; the padding points
    at item ``pad``, which must be zero), so the gathered size stays close to
    the number of items.  Returns ``(buckets, order)``: ``buckets`` a list of
    ``(n_e, width)`` index arrays, and ``order`` with ``out[order] =
    concat(bucket sums)``.
    """
    lengths = np.array([len(g) for g in groups])
    buckets, members = [], []
    lo = 0
    for hi in (1, 2, 3, 4, 7, 10, 15, 20, 30, 1 << 30):
        es = np.nonzero((lengths > lo) & (lengths <= hi))[0]
        lo = hi
        if len(es) == 0:
            continue
        width = int(lengths[es].max())
        idx = np.full((len(es), width), pad, np.int32)
        for k, e in enumerate(es):
            idx[k, : lengths[e]] = groups[e]
        buckets.append(idx)
        members.append(es)
    order = np.concatenate(members) if members else np.zeros((0,), np.int64)
    return buckets, order


@functools.lru_cache(maxsize=None)
def _normal_structure(K: int, free_goal_vel: bool, goal_follows_person: bool):
    """Static tables for ``J^T J`` and ``J^T r`` from the compressed derivatives (numpy).

    In ``z`` (:func:`_jac_structure`) each row touches few columns, so entry
    ``(i, j)`` of ``Jz^T Jz`` is a sum over the few rows both touch of
    ``jv[colour_i, r] jv[colour_j, r]``: ``pa``/``pb`` index those factors in
    ``jv`` flattened ``(C R, N)``, one pair per (entry, row), and
    :func:`_padded_sums` tables add them per entry; ``sym`` ``(5S, 5S)``
    places the upper-triangle entries (index ``E``: zero).  ``ga``/``gr`` do
    the same for ``Jz^T r`` (one item per nonzero of the pattern).
    """
    pat, colour, _ = _jac_structure(K, free_goal_vel, goal_follows_person)
    R, nz = pat.shape
    pa, pb, groups, ent = [], [], [], []
    for i in range(nz):
        for j in range(i, nz):
            rows = np.nonzero(pat[:, i] & pat[:, j])[0]
            if len(rows) == 0:
                continue
            groups.append(np.arange(len(pa), len(pa) + len(rows)))
            pa += list(colour[i] * R + rows)
            pb += list(colour[j] * R + rows)
            ent.append((i, j))
    h_buckets, h_order = _padded_sums(groups, pad=len(pa))
    E = len(ent)
    slot = np.empty(E, np.int64)
    slot[h_order] = np.arange(E)  # entry e sits at row slot[e] of the concatenated bucket sums
    sym = np.full((nz, nz), E, np.int32)
    for e, (i, j) in enumerate(ent):
        sym[i, j] = sym[j, i] = slot[e]
    ga, gr, ggroups = [], [], []
    for i in range(nz):
        rows = np.nonzero(pat[:, i])[0]
        ggroups.append(np.arange(len(ga), len(ga) + len(rows)))
        ga += list(colour[i] * R + rows)
        gr += list(rows)
    assert all(len(gg) for gg in ggroups), "planner: a variable no residual depends on"
    g_buckets, g_order = _padded_sums(ggroups, pad=len(ga))
    g_slot = np.empty(nz, np.int64)
    g_slot[g_order] = np.arange(nz)
    as_i32 = lambda v: np.asarray(v, np.int32)  # noqa: E731
    return (as_i32(pa), as_i32(pb), tuple(h_buckets), sym, as_i32(ga), as_i32(gr), tuple(g_buckets), as_i32(g_slot))


def _normal_equations(xv, x0, y0, th0, c: _Ctx, params: PlannerParams):
    """Residuals ``r`` ``(R, N)``, Gauss–Newton matrix ``H = J^T J`` ``(n, n, N)`` and gradient ``g = J^T r`` ``(n, N)`` (lanes).

    Built from :func:`_compressed_jvp` without forming ``J``: only the
    products of derivatives that share a row (:func:`_normal_structure`;
    ~2 k at K = 8 against the 64 k multiply-adds of a dense ``J J^T``), then
    the chain rule ``times = cumsum(dts)`` applied to ``H_z`` and ``g_z``
    (reverse cumulative sums over the time block).  Equal to the dense
    ``J J^T`` / ``J r`` of :func:`_jacobian` to float rounding (tested).
    """
    K = params.n_poses
    S = K - 1
    pa, pb, h_buckets, sym, ga, gr, g_buckets, g_slot = _normal_structure(
        K, params.free_goal_vel, params.goal_follows_person)
    r, jv = _compressed_jvp(xv, x0, y0, th0, c, params)
    N = r.shape[-1]
    flat = jv.reshape(-1, N)
    zero = jnp.zeros((1, N), r.dtype)
    prod = jnp.concatenate([flat[pa] * flat[pb], zero])
    sums = jnp.concatenate([prod[idx].sum(1) for idx in h_buckets] + [zero])
    Hz = sums[sym.reshape(-1)].reshape(5 * S, 5 * S, N)
    gitems = jnp.concatenate([flat[ga] * r[gr], zero])
    gz = jnp.concatenate([gitems[idx].sum(1) for idx in g_buckets])[g_slot]  # (5 S, N)
    # chain rule: column (and row) dt_j of the x-space matrix = dt_j + sum_{k >= j} t_k of z-space
    Hc = jnp.concatenate([Hz[:, : 3 * S], Hz[:, 3 * S : 4 * S] + _rev_cumsum(Hz[:, 4 * S :], 1)], axis=1)
    H = jnp.concatenate([Hc[: 3 * S], Hc[3 * S : 4 * S] + _rev_cumsum(Hc[4 * S :], 0)], axis=0)  # (n, n, N)
    g = jnp.concatenate([gz[: 3 * S], gz[3 * S : 4 * S] + _rev_cumsum(gz[4 * S :], 0)], axis=0)  # (n, N)
    return r, H, g


def _lm_direction(xv, lam, x0, y0, th0, c: _Ctx, params: PlannerParams):
    """The Levenberg–Marquardt step ``(n, N)``: ``(J^T J + lam diag(J^T J)) dx = -J^T r``.

    The normal equations (:func:`_normal_equations` for many lanes, the dense
    ``J J^T`` of :func:`_jacobian` for one) are dense (the pose times couple
    all intervals) and small (``n = 4 (K - 1)``); they are solved
    batch-major (a batched Cholesky: measured faster on the CPU than an
    unrolled element-wise factorisation over the lanes).
    """
    if xv.shape[-1] == 1:
        # one lane (plan_step, which the world vmaps): the dense J J^T, which
        # vmap turns into one batched matrix product; measured faster there
        # than the sparse sums (0.62-0.97x with them at 256-1024 episodes)
        r, J = _jacobian(xv, x0, y0, th0, c, params)
        H = jnp.einsum("bir,bjr->bij", J, J)
        g = jnp.einsum("bir,rb->bi", J, r)
    else:
        _, H, g = _normal_equations(xv, x0, y0, th0, c, params)
        H, g = jnp.transpose(H, (2, 0, 1)), g.T  # batch-major for the Cholesky
    D = jnp.diagonal(H, axis1=1, axis2=2) + 1e-3
    n = H.shape[-1]
    A = H + (lam[:, None] * D)[:, :, None] * jnp.eye(n, dtype=H.dtype)[None]
    # A is symmetric (and potrf reads one triangle): skip jnp.linalg.cholesky's
    # (A + A^T) / 2 pass, ~13 % of a batched iteration
    L = jax.lax.linalg.cholesky(A, symmetrize_input=False)
    y = jax.scipy.linalg.solve_triangular(L, -g[..., None], lower=True)
    dx = jax.scipy.linalg.solve_triangular(jnp.swapaxes(L, 1, 2), y, lower=False)[..., 0]
    return dx.T


_ALPHAS = (1.0, 0.5, 0.25, 0.1)


def _lm(xv, x0, y0, th0, c: _Ctx, params: PlannerParams):
    """``params.iterations`` Levenberg–Marquardt steps from the packed band ``xv`` ``(n, N)``."""
    K = params.n_poses
    S = K - 1
    n = 4 * S
    is_dt = (np.arange(n) >= 3 * S)[:, None]

    def project(x):
        return jnp.where(is_dt, jnp.clip(x, params.min_dt, params.max_dt), x)

    def cost(x):
        X, Y, TH, DT = _unpack(x, x0, y0, th0, K)
        return jnp.sum(_residuals(X, Y, TH, DT, c, params) ** 2, axis=0)

    alphas = _ALPHAS[: params.line_search]

    def body(carry, _):
        x, lam, cst = carry
        dx = _lm_direction(x, lam, x0, y0, th0, c, params)
        # a short backtracking search along the LM step: hinge penalties make
        # the full Gauss-Newton step overshoot often; residual evaluations are
        # cheap next to the Jacobian
        cands = [project(x + a * dx) for a in alphas]
        costs = jnp.stack([cost(xc) for xc in cands])  # (A, N)
        costs = jnp.where(jnp.isfinite(costs), costs, jnp.inf)
        best = jnp.argmin(costs, axis=0)
        c_new = jnp.min(costs, axis=0)
        x_new = cands[0]
        for i in range(1, len(cands)):
            x_new = jnp.where(best == i, cands[i], x_new)
        ok = c_new < cst
        x = jnp.where(ok, x_new, x)
        cst = jnp.where(ok, c_new, cst)
        lam = jnp.where(ok, jnp.where(best == 0, lam * 0.3, lam), lam * 10.0)
        lam = jnp.clip(lam, 1e-6, 1e6)
        return (x, lam, cst), None

    x = project(xv)
    lam = jnp.full(x.shape[-1:], params.lm_lambda, x.dtype)
    (x, _, _), _ = jax.lax.scan(body, (x, lam, cost(x)), None, length=params.iterations)
    return x


def _shift(X, Y, TH, DT, x0, y0, th0, c: _Ctx, params: PlannerParams):
    """Warm start: the old band advanced in time by ``cmd_dt``.

    The old band is resampled at ``K`` equally spaced times from ``cmd_dt``
    (what the robot should have driven since) to its end, so the velocity
    profile carries over; then its first pose is replaced by the current robot
    pose and its last by the (possibly moved) goal.  Headings are unwrapped
    relative to the current robot heading so that the band stays continuous.
    """
    K = params.n_poses
    t = jnp.concatenate([jnp.zeros_like(DT[:1]), jnp.cumsum(DT, axis=0)])  # (K, N)
    T_old = t[-1]
    s0 = jnp.minimum(params.cmd_dt, 0.5 * T_old)
    tau = s0 + jnp.arange(K, dtype=t.dtype)[:, None] * (T_old - s0) / (K - 1)  # (K, N)
    # piecewise-linear interpolation of each component at tau (t is increasing)
    seg = jnp.clip(jnp.sum(t[None, 1:-1] <= tau[:, None], axis=1), 0, K - 2)  # (K, N)
    k = jnp.arange(K)[None, :, None]
    oh0, oh1 = k == seg[:, None], k == seg[:, None] + 1  # (K, K, N)
    t0, t1 = _select_rows(oh0, t), _select_rows(oh1, t)
    f = jnp.clip((tau - t0) / jnp.maximum(t1 - t0, 1e-9), 0.0, 1.0)

    def interp(a):
        return _select_rows(oh0, a) * (1.0 - f) + _select_rows(oh1, a) * f

    Xn, Yn, THn = interp(X), interp(Y), interp(TH)
    DTn = jnp.broadcast_to((T_old - s0) / (K - 1), DT.shape)
    THn = THn + (th0 + _wrap(THn[1] - th0) - THn[1])
    g_th = THn[-2] + _wrap(c.gth - THn[-2])
    gx, gy = _goal_at(T_old - s0, c, params)
    Xn = jnp.concatenate([x0[None], Xn[1:-1], gx[None]])
    Yn = jnp.concatenate([y0[None], Yn[1:-1], gy[None]])
    THn = jnp.concatenate([th0[None], THn[1:-1], g_th[None]])
    return Xn, Yn, THn, jnp.clip(DTn, params.min_dt, params.max_dt)


def _select_rows(onehot, a):
    """``out[m] = a[idx[m]]`` per lane for a one-hot ``(M, K, N)`` and ``a`` ``(K, N)``."""
    return jnp.sum(jnp.where(onehot, a[None], 0.0), axis=1)


def _command(X, Y, TH, DT, params: PlannerParams):
    """Mean (v, w) along the band over its first ``cmd_dt`` seconds, ``(N,)`` each.

    The band pose at ``t = cmd_dt`` is interpolated linearly in time (held at
    the band's end); ``v`` is the displacement projected on the mean heading,
    ``w`` the heading change, both divided by ``cmd_dt``.
    """
    K = X.shape[0]
    t = jnp.concatenate([jnp.zeros_like(DT[:1]), jnp.cumsum(DT, axis=0)])
    T = params.cmd_dt
    i = jnp.clip(jnp.sum(t[1:-1] <= T, axis=0), 0, K - 2)
    k = jnp.arange(K)[:, None]
    oh0, oh1 = k == i[None], k == i[None] + 1
    f = jnp.clip((T - _select(oh0, t)) / _select(oh0[:-1], DT), 0.0, 1.0)
    x0, y0, th0 = _select(oh0, X), _select(oh0, Y), _select(oh0, TH)
    x1, y1, th1 = _select(oh1, X), _select(oh1, Y), _select(oh1, TH)
    px = x0 + f * (x1 - x0)
    py = y0 + f * (y1 - y0)
    pth = th0 + f * _wrap(th1 - th0)
    dth = pth - TH[0]
    mid = TH[0] + 0.5 * dth
    v = ((px - X[0]) * jnp.cos(mid) + (py - Y[0]) * jnp.sin(mid)) / T
    return v, dth / T


def _safety_filter(v, w, rx, ry, rth, v_now, c: _Ctx, params: PlannerParams):
    """Cap ``v`` so the closing speed to the person stays brakeable (lanes ``(N,)``).

    With ``d`` the distance to the person and ``u`` the unit vector to them,
    the robot's closing speed ``v (cos th, sin th) . u - person_vel . u`` must
    not exceed ``sqrt(2 max_acc (d - safety_dist - v_now cmd_dt))`` (zero
    inside the safety distance; one control period of reaction).  Only
    forward (towards the person) commands are capped; the cap may become a
    reverse command, clipped at ``min_v``.
    """
    relx, rely = c.px - rx, c.py - ry
    d = jnp.sqrt(relx**2 + rely**2 + 1e-9)
    ux, uy = relx / d, rely / d
    ch, sh = jnp.cos(rth), jnp.sin(rth)
    cosang = ch * ux + sh * uy  # heading . u
    gap = d - params.safety_dist - jnp.maximum(v_now, 0.0) * params.cmd_dt
    allowed = jnp.sqrt(2.0 * params.max_acc * jnp.maximum(gap, 0.0) + 1e-9)
    vmax_dir = (allowed + c.pvx * ux + c.pvy * uy) / jnp.maximum(cosang, 1e-3)
    capped = jnp.clip(jnp.minimum(v, vmax_dir), params.min_v, params.max_v)
    # only when, at the commanded velocity, the closest approach within the
    # horizon comes inside the safety distance
    vrx, vry = c.pvx - v * ch, c.pvy - v * sh
    t_cpa = jnp.clip(-(relx * vrx + rely * vry) / (vrx**2 + vry**2 + 1e-6), 0.0, params.safety_horizon)
    miss = jnp.sqrt((relx + vrx * t_cpa) ** 2 + (rely + vry * t_cpa) ** 2 + 1e-9)
    return jnp.where((cosang > 0.05) & (miss < params.safety_dist), capped, v)


def _plan_cost_lanes(X, Y, TH, DT, c: _Ctx, params: PlannerParams):
    return jnp.sum(_residuals(X, Y, TH, DT, c, params) ** 2, axis=0)


def _plan_step_lanes(band, robot, c: _Ctx, params: PlannerParams):
    """One planning cycle on lanes: ``band = (X, Y, TH, DT)``, ``robot = (x, y, th)``
    ``(N,)`` each.  Returns ``((v, w), band)``."""
    X, Y, TH, DT = band
    rx, ry, rth = robot
    K = params.n_poses
    # warm start vs. fresh band (sanity reset)
    warm = _shift(X, Y, TH, DT, rx, ry, rth, c, params)
    fresh = _fresh_band(rx, ry, rth, c, params)
    finite = jnp.all(jnp.isfinite(jnp.concatenate(warm)), axis=0)
    warm = tuple(jnp.where(finite, a, b) for a, b in zip(warm, fresh))
    near_start = jnp.sqrt((X[1] - rx) ** 2 + (Y[1] - ry) ** 2) < params.reset_start_dist
    near_goal = jnp.sqrt((X[-1] - c.gx) ** 2 + (Y[-1] - c.gy) ** 2) < params.reset_goal_dist
    use_warm = finite & near_start & near_goal & (_plan_cost_lanes(*warm, c, params) <= _plan_cost_lanes(*fresh, c, params))
    init = tuple(jnp.where(use_warm, a, b) for a, b in zip(warm, fresh))
    xv = _lm(_pack(*init), rx, ry, rth, c, params)
    new = _unpack(xv, rx, ry, rth, K)
    v, w = _command(*new, params)
    v = jnp.clip(v, params.min_v, params.max_v)
    w = jnp.clip(w, -params.max_w, params.max_w)
    if params.safety_filter:
        v = _safety_filter(v, w, rx, ry, rth, c.v0, c, params)
    ok = jnp.isfinite(v) & jnp.isfinite(w) & jnp.all(jnp.isfinite(xv), axis=0)
    v, w = jnp.where(ok, v, 0.0), jnp.where(ok, w, 0.0)
    new = tuple(jnp.where(ok, a, b) for a, b in zip(new, fresh))
    return (v, w), new


# ----------------------------------------------------------------------------
# public API: one episode, or a leading batch axis
# ----------------------------------------------------------------------------


def _float(x):
    x = jnp.asarray(x)
    return x if jnp.issubdtype(x.dtype, jnp.floating) else x.astype(jnp.float32)


def _check(name, x, shape, fn):
    x = _float(x)
    if x.shape != shape:
        raise ValueError(f"{fn}: {name} must have shape {shape}, got {x.shape}")
    return x


def _ctx_lanes(robot_vel, goal, person_xy, person_vel, person_pred, dtype):
    """Lanes context from batch-major arrays ``(N, 2)``, ``(N, 3)``, ``(N, 2)``, ``(N, 2)``, ``(N, H, 2)``."""
    rv, g, p, pv = (jnp.asarray(a, dtype).T for a in (robot_vel, goal, person_xy, person_vel))
    pred = None if person_pred is None else jnp.transpose(jnp.asarray(person_pred, dtype), (1, 2, 0))
    return _Ctx(v0=rv[0], w0=rv[1], gx=g[0], gy=g[1], gth=g[2], px=p[0], py=p[1], pvx=pv[0], pvy=pv[1], pred=pred)


def _band_lanes(plan: Plan, dtype):
    """``Plan`` with poses ``(N, K, 3)``, dts ``(N, K - 1)`` -> lanes ``(X, Y, TH, DT)``."""
    P = jnp.asarray(plan.poses, dtype)
    return P[..., 0].T, P[..., 1].T, P[..., 2].T, jnp.asarray(plan.dts, dtype).T


def _band_plan(band) -> Plan:
    X, Y, TH, DT = band
    return Plan(poses=jnp.stack([X.T, Y.T, TH.T], -1), dts=DT.T)


def plan_init_batch(robot_pose, goal, params: PlannerParams, person_xy=None, person_vel=None) -> Plan:
    """Fresh bands for a batch: ``robot_pose`` / ``goal`` ``(B, 3)``, ``person_xy`` /
    ``person_vel`` ``(B, 2)`` or None; returns a ``Plan`` with poses ``(B, K, 3)``."""
    robot_pose = _float(robot_pose)
    dtype = robot_pose.dtype
    if robot_pose.ndim != 2 or robot_pose.shape[-1] != 3:
        raise ValueError(f"plan_init_batch: robot_pose must have shape (B, 3), got {robot_pose.shape}")
    B = robot_pose.shape[0]
    goal = _check("goal", goal, (B, 3), "plan_init_batch").astype(dtype)
    if person_xy is None:
        person_xy = robot_pose[:, :2] + 1e6  # far away: no bend
    person_xy = _check("person_xy", person_xy, (B, 2), "plan_init_batch").astype(dtype)
    person_vel = jnp.zeros((B, 2), dtype) if person_vel is None else _check("person_vel", person_vel, (B, 2), "plan_init_batch")
    c = _ctx_lanes(jnp.zeros((B, 2), dtype), goal, person_xy, person_vel, None, dtype)
    r = robot_pose.T
    return _band_plan(_fresh_band(r[0], r[1], r[2], c, params))


def plan_init(robot_pose, goal, params: PlannerParams, person_xy=None, person_vel=None) -> Plan:
    """A fresh band from ``robot_pose`` ``(3,)`` to ``goal`` ``(3,)`` (x, y m; theta rad).

    Straight line with headings along the direction of travel (bent around
    ``person_xy`` ``(2,)`` if given and close to the line); intervals from a
    rest-to-rest move over the band.  Batched form: :func:`plan_init_batch`.
    """
    robot_pose = _check("robot_pose", robot_pose, (3,), "plan_init")
    goal = _check("goal", goal, (3,), "plan_init")
    px = None if person_xy is None else _check("person_xy", person_xy, (2,), "plan_init")[None]
    pv = None if person_vel is None else _check("person_vel", person_vel, (2,), "plan_init")[None]
    plan = plan_init_batch(robot_pose[None], goal[None], params, px, pv)
    return jax.tree_util.tree_map(lambda a: a[0], plan)


def plan_step_batch(plan: Plan, robot_pose, robot_vel, goal, person_xy, person_vel, params: PlannerParams,
                    person_pred=None):
    """:func:`plan_step` for ``B`` episodes at once.

    Args as :func:`plan_step` with a leading batch axis: ``plan`` poses
    ``(B, K, 3)`` / dts ``(B, K - 1)``, ``robot_pose`` / ``goal`` ``(B, 3)``,
    ``robot_vel`` / ``person_xy`` / ``person_vel`` ``(B, 2)``, ``person_pred``
    ``(B, H, 2)`` or None.  Returns ``cmd`` ``(B, 2)`` and the new ``Plan``.
    Same result as ``jax.vmap(plan_step)`` (tested) and about as fast (the
    episodes run as the trailing "lane" axis; see the module notes).
    """
    robot_pose = _float(robot_pose)
    if robot_pose.ndim != 2 or robot_pose.shape[-1] != 3:
        raise ValueError(f"plan_step_batch: robot_pose must have shape (B, 3), got {robot_pose.shape}")
    dtype = robot_pose.dtype
    B = robot_pose.shape[0]
    fn = "plan_step_batch"
    robot_vel = _check("robot_vel", robot_vel, (B, 2), fn)
    goal = _check("goal", goal, (B, 3), fn)
    person_xy = _check("person_xy", person_xy, (B, 2), fn)
    person_vel = _check("person_vel", person_vel, (B, 2), fn)
    K = params.n_poses
    if plan.poses.shape != (B, K, 3) or plan.dts.shape != (B, K - 1):
        raise ValueError(
            f"{fn}: plan has poses {plan.poses.shape} / dts {plan.dts.shape}, "
            f"expected ({B}, {K}, 3) / ({B}, {K - 1}) for params.n_poses={K}"
        )
    if person_pred is not None:
        person_pred = _float(person_pred)
        if person_pred.ndim != 3 or person_pred.shape[0] != B or person_pred.shape[-1] != 2 or person_pred.shape[1] < 1:
            raise ValueError(f"{fn}: person_pred must have shape (B, H, 2), got {person_pred.shape}")
    c = _ctx_lanes(robot_vel, goal, person_xy, person_vel, person_pred, dtype)
    r = robot_pose.T
    (v, w), band = _plan_step_lanes(_band_lanes(plan, dtype), (r[0], r[1], r[2]), c, params)
    return jnp.stack([v, w], -1), _band_plan(band)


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
      next call).  Many episodes: ``jax.vmap`` of this function (what the
      batched world does) or :func:`plan_step_batch`.
    """
    fn = "plan_step"
    robot_pose = _check("robot_pose", robot_pose, (3,), fn)
    robot_vel = _check("robot_vel", robot_vel, (2,), fn)
    goal = _check("goal", goal, (3,), fn)
    person_xy = _check("person_xy", person_xy, (2,), fn)
    person_vel = _check("person_vel", person_vel, (2,), fn)
    K = params.n_poses
    if plan.poses.shape != (K, 3) or plan.dts.shape != (K - 1,):
        raise ValueError(
            f"{fn}: plan has poses {plan.poses.shape} / dts {plan.dts.shape}, "
            f"expected ({K}, 3) / ({K - 1},) for params.n_poses={K}"
        )
    if person_pred is not None:
        person_pred = _float(person_pred)
        if person_pred.ndim != 2 or person_pred.shape[-1] != 2 or person_pred.shape[0] < 1:
            raise ValueError(f"{fn}: person_pred must have shape (H, 2), got {person_pred.shape}")
        person_pred = person_pred[None]
    plan1 = jax.tree_util.tree_map(lambda a: a[None], plan)
    cmd, new = plan_step_batch(plan1, robot_pose[None], robot_vel[None], goal[None], person_xy[None],
                               person_vel[None], params, person_pred)
    return cmd[0], jax.tree_util.tree_map(lambda a: a[0], new)


def plan_cost(plan: Plan, robot_vel, goal, person_xy, person_vel, params: PlannerParams, person_pred=None):
    """Total cost (sum of squared weighted residuals) of ``plan`` (one episode); scalar."""
    dtype = _float(plan.poses).dtype
    pred = None if person_pred is None else _float(person_pred)[None]
    c = _ctx_lanes(_float(robot_vel)[None], _float(goal)[None], _float(person_xy)[None], _float(person_vel)[None],
                   pred, dtype)
    band = _band_lanes(jax.tree_util.tree_map(lambda a: a[None], plan), dtype)
    return _plan_cost_lanes(*band, c, params)[0]


def plan_velocities(plan: Plan):
    """Per-segment ``(v, w)`` of a band, ``(..., K - 1, 2)`` m/s, rad/s (any leading batch axes)."""
    P = jnp.moveaxis(jnp.asarray(plan.poses), -2, 0)  # (K, ..., 3)
    DT = jnp.moveaxis(jnp.asarray(plan.dts), -1, 0)
    v, w, _ = _segment_vel(P[..., 0], P[..., 1], P[..., 2], DT)
    return jnp.moveaxis(jnp.stack([v, w], -1), 0, -2)
