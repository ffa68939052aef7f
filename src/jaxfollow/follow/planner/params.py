"""Settings of the trajectory optimiser and its band type (thesis §3.2.2; follow-notes.md).

:class:`PlannerParams` holds the limits, weights and solver settings (YAML:
a YAML file via :func:`load_planner_params`); :class:`Plan` is
the time elastic band that is optimised and warm-started from step to step.
"""

from __future__ import annotations

from typing import Any, Mapping

import jax
from flax import struct

from jaxfollow.follow.clock import CONTROL_DT, PREDICTION_DT

GOAL_HEADINGS = ("observed", "bearing")


@struct.dataclass
class PlannerParams:
    """Limits, weights and solver settings of the optimiser.

    Defaults follow the TEB settings of the published LBGP code
    (follow-notes.md: reference interval 0.3 s, kinematics 1000, forward drive
    3000, optimal time 100, obstacle 150, dynamic obstacle 800, velocity 19 / 5,
    acceleration 100 / 1) with the limits scaled to the faster default robot
    (:class:`jaxfollow.follow.world.robot.RobotParams`: 2.0 m/s, 2.0 rad/s, 2 m/s²,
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
      cmd_smoothing: first-order filter on the linear command towards the band's
        velocity, ``v = v_now + cmd_smoothing * (v_band - v_now)``
        (1: off, the thesis/TEB command; smaller: smoother, less jerk, more
        lag); applied before the safety filter, so braking is not delayed.
        In (0, 1].
      cmd_smoothing_w: the same filter on the angular command, in (0, 1].
      goal_tolerance: hold still (command 0, 0) while the robot is within this
        distance of the goal and the person's measured speed is under
        ``hold_speed`` (move_base's xy goal tolerance, for a person who stands:
        a nonholonomic robot chasing a goal that jitters with the observation
        noise turns on the spot), m; 0: off.  Applied before the command filter.
      hold_speed: see ``goal_tolerance``, m/s.
      goal_heading: the goal heading the optimiser steers to (static):
        ``"observed"`` (the world's goal-action convention, the observed
        person heading, which flips when a person stands) or ``"bearing"``
        (the direction from the observed person to the goal; a goal within
        0.3 m of the person keeps the observed heading).
      safety_filter: cap the command so that the robot can still brake (at
        ``max_acc``) before coming within ``safety_dist`` of the person, given
        the person's current velocity (speed-and-separation monitoring on top
        of the optimiser; the optimiser's band is not changed) (static).
      safety_dist: centre-to-centre distance the safety filter keeps, m.
      safety_horizon: the filter acts only if, at the commanded velocity and
        the person's velocity, the closest approach within this horizon is
        inside ``safety_dist`` (passing beside the person is not slowed), s.
      safety_yield: after the brake cap, check the command's clearance over
        ``yield_horizon`` against the person's prediction and their constant
        velocity and, if it falls under ``safety_dist``, take the nearest
        command of a grid that keeps it, or the one with the most clearance:
        the robot steps aside or lets a faster walker pass (static).
      yield_grid: ``(n_v, n_w)`` candidate commands of the yield step, evenly
        over ``[min_v, max_v] x [-max_w, max_w]`` (static).
      yield_horizon: how far ahead the yield step checks the clearance, s (static).
      yield_steps: integration steps over ``yield_horizon`` (static).
      yield_margin: a replacement command must keep ``safety_dist + yield_margin``, m.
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
    ref_dt: float = PREDICTION_DT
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
    cmd_dt: float = CONTROL_DT
    cmd_smoothing: float = 1.0
    cmd_smoothing_w: float = 1.0
    goal_tolerance: float = 0.0
    hold_speed: float = 0.3
    goal_heading: str = struct.field(pytree_node=False, default="observed")
    safety_filter: bool = struct.field(pytree_node=False, default=True)
    safety_dist: float = 0.65
    safety_horizon: float = 2.0
    safety_yield: bool = struct.field(pytree_node=False, default=True)
    yield_grid: tuple = struct.field(pytree_node=False, default=(6, 5))
    yield_horizon: float = struct.field(pytree_node=False, default=1.0)
    yield_steps: int = struct.field(pytree_node=False, default=5)
    yield_margin: float = 0.3
    reset_start_dist: float = 1.0
    reset_goal_dist: float = 1.5

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> "PlannerParams":
        """Build from a mapping (e.g. the YAML config); unknown keys raise ``ValueError``.

        ``None`` gives the defaults; a :class:`PlannerParams` passes through.
        A nested ``planner:`` key (a planner section of a larger YAML) is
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
        ints = ("n_poses", "iterations", "line_search", "yield_steps")
        for k in ints:
            if k in d:
                d[k] = int(d[k])
        flags = ("free_goal_vel", "goal_follows_person", "safety_filter", "safety_yield")
        if "yield_grid" in d:
            d["yield_grid"] = tuple(int(n) for n in d["yield_grid"])
        for k in flags:
            if k in d:
                d[k] = bool(d[k])
        strings = ("goal_heading",)
        for k in strings:
            if k in d:
                d[k] = str(d[k])
        for k, v in d.items():
            if k not in ints + ("yield_grid",) + strings + flags:
                d[k] = float(v)
        p = cls(**d)
        p.validate()
        return p

    @classmethod
    def for_robot(cls, robot_params, **overrides) -> "PlannerParams":
        """Planner limits copied from a :class:`~jaxfollow.follow.world.robot.RobotParams`."""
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
        if self.yield_steps < 1 or not self.yield_horizon > 0:
            raise ValueError(f"PlannerParams: need yield_steps >= 1 and yield_horizon > 0, got "
                             f"{self.yield_steps}, {self.yield_horizon}")
        if len(self.yield_grid) != 2 or min(int(n) for n in self.yield_grid) < 2:
            raise ValueError(f"PlannerParams: yield_grid must be two counts >= 2 (n_v, n_w), got {self.yield_grid!r}")
        if self.goal_heading not in GOAL_HEADINGS:
            raise ValueError(f"PlannerParams: goal_heading must be one of {GOAL_HEADINGS}, got {self.goal_heading!r}")
        try:
            checks = [
                (0 < float(self.cmd_smoothing) <= 1 and 0 < float(self.cmd_smoothing_w) <= 1,
                 "cmd_smoothing and cmd_smoothing_w must be in (0, 1]"),
                (float(self.goal_tolerance) >= 0 and float(self.hold_speed) >= 0,
                 "goal_tolerance and hold_speed must be >= 0"),
                (float(self.yield_margin) >= 0, "yield_margin must be >= 0 (m)"),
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
    """Read :class:`PlannerParams` from a YAML file or shipped config name .

    Raises:
      ValueError: no such file, bad YAML, not a mapping, or an invalid setting.
    """
    from jaxfollow.config import read_yaml

    return PlannerParams.from_dict(read_yaml(path))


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
