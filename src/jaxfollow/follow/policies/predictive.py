"""Prediction-driven following (thesis §3.3.1): a goal from a motion predictor's future body.

:func:`prediction_policy` wraps a :class:`~jaxfollow.predictor.Predictor`
(STPOTR, or a diverse model such as DMMGAN with ``n_samples``) as a policy of
the ``act(params, policy_state, obs, key)`` seam (:mod:`jaxfollow.follow.policies`):

1. the policy state keeps the person's last observed body frames
   ``obs.person_joints`` ``(17, 3)`` at the world's rate (5 Hz; the world adds
   the pose estimator's jitter and dropped frames, ``EnvConfig.noise_joints`` /
   ``drop_joints``);
2. they are resampled linearly in time to the model's history, ``past`` frames
   at the model's 10 Hz ending now (5 frames = 0.4 s, §3.3.1 "the last 0.5 s");
3. the predictor runs inside the jitted step (``predictor.joints_fn`` with the
   weights as the policy's ``params``), giving ``future`` frames (20 = 2 s);
4. the future heading is the normal of the left/right hip line
   (``skeleton.facing_yaw(..., shoulders=False)``) on the frame
   ``goal_horizon`` s ahead (0.5 s by default; the thesis takes the 20th, 2 s, which
   leaves the robot far ahead in this world: docs/experiments.md), and the goal is
   ``distance`` m from the predicted hip in that direction (``mode="ahead"``),
   to the person's side (``"beside"``; ``side`` +1 left, -1 right) or ahead at
   a distance growing with the predicted walking speed (``"variable"``:
   ``clip(distance + speed_gain * v, min_distance, max_distance)``, ``v`` the
   predicted hip speed over the horizon);
5. the action is a :class:`~jaxfollow.follow.world.actions.GoalAction` whose
   ``heading`` is the predicted heading (the goal pose is "oriented in the same
   direction", §3.3.1; the observed heading instead measured no difference,
   docs/experiments.md) and whose ``person_pred`` (the predicted hip at
   ``k * pred_dt`` s, ``k = 1..pred_steps``, held after the model's horizon) is
   recorded with the rollout (``plan=False``): the optimiser keeps its
   constant-velocity person model from the observation, as for HC (§3.3.1 hands
   TEB the goal only; planning against the predicted path measured worse on
   people no model trained on, docs/experiments.md; ``follow.evaluate(...,
   pass_prediction=True)`` still plans against it).

With ``n_samples > 1`` (a diverse predictor such as DMMGAN) ``choice`` says
how the N futures make one goal: ``"mean"`` takes the goal of their mean, and
``"worst"`` (beyond the thesis) is uncertainty-aware: the
candidates are the N per-sample goals and the mean's, each scored by its
*worst* thesis reward (§3.2.2.2, ``R_d + R_o``) over the N predicted person
poses on the goal frame, and the best worst case wins; the optimiser's
recorded path is then, at each of its times, the sample nearest that goal.

Guarded (``guard=True``, beyond the thesis): the policy also runs HC's EKF
tracker (:mod:`jaxfollow.follow.policies.ekf`) on the observed position and
keeps where the model and the tracker each put the hip ``guard_lag`` (0.6 s)
ahead.  When that time has come it compares both forecasts with the hip it
sees (fresh detections only) and keeps exponentially smoothed squared errors
``e_m``, ``e_k`` (time constant ``guard_tau``).  The goal, heading and person
path are then ``(1 - w)`` the model's plus ``w`` HC's (``distance`` ahead of
the EKF pose ``hc_horizon`` s on), with the inverse-variance weight
``w = (e_m + s) / (e_m + s + e_k)``, ``s`` the mean squared spread of a
diverse model's samples around their mean at the same time ahead (0 for one
sample): a model that misjudges a person it never saw hands the goal to the
tracker, and takes it back once it predicts better again.

While the tracker has lost the person (``obs.person_lost``: the world
repeats its last detection) the frame the last prediction gave for now takes
the observation's place, so the model rolls its own forecast on through an
occlusion instead of seeing the person freeze.  Before the first detection the
kept history is that body walking back along the observed heading at the
observed speed (the guard's tracker starts at that speed too), not a person
frozen in place.

A scenario without a body (zeros) gives the model a
meaningless history: give paths a body first (``follow.bodies``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxfollow import skeleton
from jaxfollow.data.clip import TARGET_FPS
from jaxfollow.follow.geometry import ahead, person_robot_angle
from jaxfollow.follow.policies import Policy, ekf as ekf_lib
from jaxfollow.follow.world.actions import GoalAction, world_goal_to_action
from jaxfollow.follow.world.reward import angle_reward, distance_reward
from jaxfollow.models import TASKS
from jaxfollow.predictor import load_predictor
from jaxfollow.follow.clock import CONTROL_DT, PREDICTION_DT

__all__ = ["PredictiveState", "PredictiveSettings", "prediction_policy", "parse_spec", "from_spec", "MODES",
           "robust_goal"]

MODES = ("ahead", "beside", "variable")
CHOICES = ("mean", "worst")


@struct.dataclass
class PredictiveState:
    """Policy state of :func:`prediction_policy`.

    Attributes:
      frames: ``(K, 17, 3)`` the last ``K`` observed body frames, oldest first, world, m.
      future: ``(F, 17, 3)`` the last prediction (the mean of the samples), world, m.
      goal: ``(2,)`` the last world goal, m.
      heading: ``()`` the predicted heading the goal was set from, rad.
      guard: with ``guard=True`` the :class:`GuardState` (the tracker beside the model and both
        one's recent errors), else ``()``.
    """

    frames: jax.Array
    future: jax.Array
    goal: jax.Array
    heading: jax.Array
    guard: Any = ()


@struct.dataclass
class GuardState:
    """What the guarded policy (``guard=True``) keeps to judge its model (module docstring).

    Attributes:
      ekf: HC's person tracker (:class:`~jaxfollow.follow.policies.ekf.EKFState`), run beside the model.
      t_prev: ``()`` time of the tracker's last step, s.
      expect: ``(2, L, 2)`` where the model (row 0) and the tracker (row 1) put the hip ``L``
        world steps after each of the last ``L`` steps, oldest first, world, m.
      err2: ``(2,)`` exponentially smoothed squared errors of those forecasts (model, tracker), m².
      seen: ``()`` int32 steps so far (the errors count once ``L`` have passed).
      weight: ``()`` the share of the tracker's goal in the last goal (0: the model's alone).
    """

    ekf: Any
    t_prev: jax.Array
    expect: jax.Array
    err2: jax.Array
    seen: jax.Array
    weight: jax.Array


@dataclasses.dataclass(frozen=True)
class PredictiveSettings:
    """The static settings of :func:`prediction_policy` (its arguments)."""

    mode: str = "ahead"
    distance: float = 1.5
    side: float = 1.0
    speed_gain: float = 1.0
    min_distance: float = 1.0
    max_distance: float = 2.5
    goal_horizon: float = 0.5
    world_dt: float = CONTROL_DT
    model_dt: float = 1.0 / TARGET_FPS
    pred_dt: float = PREDICTION_DT
    pred_steps: int = 6
    n_samples: int = 1
    choice: str = "mean"
    guard: bool = False
    guard_lag: float = 0.6
    guard_tau: float = 1.0
    guard_prior: float = 0.1
    hc_distance: float = 1.5
    hc_horizon: float = 1.0

    def __post_init__(self):
        if self.choice not in CHOICES:
            raise ValueError(f"prediction_policy: choice must be one of {CHOICES}, got {self.choice!r}")
        if self.choice == "worst" and self.mode == "beside":
            raise ValueError("prediction_policy: choice='worst' scores goals by the follow-ahead reward; "
                             "use mode 'ahead' or 'variable'")
        if self.mode not in MODES:
            raise ValueError(f"prediction_policy: mode must be one of {MODES}, got {self.mode!r}")
        if not (self.distance > 0 and 0 < self.min_distance <= self.max_distance):
            raise ValueError(f"prediction_policy: need distance > 0 and 0 < min_distance <= max_distance, got "
                             f"{self.distance}, {self.min_distance}, {self.max_distance}")
        if self.side not in (-1.0, 1.0):
            raise ValueError(f"prediction_policy: side must be +1 (left) or -1 (right), got {self.side}")
        if not (self.world_dt > 0 and self.model_dt > 0 and self.pred_dt > 0 and self.goal_horizon > 0):
            raise ValueError("prediction_policy: world_dt, model_dt, pred_dt and goal_horizon must be > 0 s")
        if not (self.guard_lag >= self.world_dt and self.guard_tau > 0 and self.guard_prior > 0):
            raise ValueError(f"prediction_policy: need guard_lag >= one world step, guard_tau > 0 s and "
                             f"guard_prior > 0 m, got {self.guard_lag}, {self.guard_tau}, {self.guard_prior}")
        if self.pred_steps < 1 or self.n_samples < 1:
            raise ValueError(f"prediction_policy: need pred_steps >= 1 and n_samples >= 1, got "
                             f"{self.pred_steps}, {self.n_samples}")


def _interp_matrix(t_out: np.ndarray, t_in: np.ndarray) -> np.ndarray:
    """``(len(t_out), len(t_in))`` weights of linear interpolation (held outside ``t_in``)."""
    eye = np.eye(len(t_in))
    return np.stack([np.interp(t_out, t_in, eye[:, j]) for j in range(len(t_in))], axis=1).astype(np.float32)


@dataclasses.dataclass(frozen=True, eq=False)
class _Geometry:
    """Static resampling matrices of one predictor and one settings (numpy, built once)."""

    n_frames: int        # K world frames kept
    past_w: np.ndarray   # (P, K): model history from the kept frames
    pred_w: np.ndarray   # (pred_steps, F): the planner's person_pred from the predicted frames
    goal_frame: int      # index of the predicted frame the goal uses
    now_frame: int       # index of the predicted frame one world step after the prediction
    lag_steps: int       # world steps between a guard forecast and its check
    lag_frame: int       # index of the predicted frame ``lag_steps`` world steps ahead


def _geometry(past: int, future: int, s: PredictiveSettings) -> _Geometry:
    span = (past - 1) * s.model_dt
    k = int(np.ceil(span / s.world_dt - 1e-9)) + 1
    t_kept = (np.arange(k) - (k - 1)) * s.world_dt          # ..., -0.2, 0 s
    t_past = (np.arange(past) - (past - 1)) * s.model_dt     # -0.4, ..., 0 s
    t_fut = (np.arange(future) + 1) * s.model_dt             # 0.1 .. 2.0 s
    t_pred = (np.arange(s.pred_steps) + 1) * s.pred_dt
    goal_frame = int(np.clip(round(s.goal_horizon / s.model_dt) - 1, 0, future - 1))
    now_frame = int(np.clip(round(s.world_dt / s.model_dt) - 1, 0, future - 1))
    lag = max(1, int(round(s.guard_lag / s.world_dt)))
    lag_frame = int(np.clip(round(lag * s.world_dt / s.model_dt) - 1, 0, future - 1))
    return _Geometry(k, _interp_matrix(t_past, t_kept), _interp_matrix(t_pred, t_fut), goal_frame, now_frame,
                     lag, lag_frame)


@dataclasses.dataclass(frozen=True, eq=False)
class _PredInit:
    geo: _Geometry
    future: int
    s: PredictiveSettings = PredictiveSettings()

    def __call__(self, key, obs):
        del key
        j = jnp.asarray(obs.person_joints, jnp.float32)
        # the history before the first detection: that body walking back along its heading at the
        # observed speed (a tracker shows a person it has just met moving, not frozen)
        v0 = jnp.clip(obs.person_vel[0], 0.0, ekf_lib.EKFParams().max_v)  # the tracker's speed cap
        t_kept = (jnp.arange(self.geo.n_frames) - (self.geo.n_frames - 1)) * self.s.world_dt   # ..., -0.2, 0 s
        c, s_ = jnp.cos(obs.person_heading), jnp.sin(obs.person_heading)
        step = jnp.stack([c, s_, jnp.zeros_like(c)]) * v0
        frames = j[None] + (t_kept[:, None, None] * step).astype(jnp.float32)
        guard = ()
        if self.s.guard:
            hip = j[skeleton.ROOT, :2]
            guard = GuardState(
                ekf=ekf_lib.ekf_init(obs.person_xy, obs.person_heading, v=v0), t_prev=jnp.asarray(obs.t, jnp.float32),
                expect=jnp.broadcast_to(hip, (2, self.geo.lag_steps, 2)),
                err2=jnp.full((2,), self.s.guard_prior**2, jnp.float32), seen=jnp.zeros((), jnp.int32),
                weight=jnp.asarray(0.5, jnp.float32))
        return PredictiveState(frames=frames, future=jnp.broadcast_to(j, (self.future,) + j.shape),
                               goal=j[skeleton.ROOT, :2], heading=jnp.asarray(obs.person_heading, jnp.float32),
                               guard=guard)


@dataclasses.dataclass(frozen=True, eq=False)
class _PredAct:
    predictor: Any
    s: PredictiveSettings
    geo: _Geometry

    def __call__(self, params, state: PredictiveState, obs, key):
        seen = jnp.asarray(obs.person_joints, jnp.float32)
        # the tracker lost the person (a repeated detection): the last prediction of now stands in
        seen = jnp.where(obs.person_lost > 0, state.future[self.geo.now_frame], seen)
        frames = jnp.concatenate([state.frames[1:], seen[None]], 0)
        hist = jnp.einsum("pk,kjd->pjd", jnp.asarray(self.geo.past_w), frames)
        futs = self.predictor.joints_fn(params, hist[None], key, self.s.n_samples)[0]  # (N, F, 17, 3)
        fut = jnp.mean(futs, axis=0)                                                 # (F, 17, 3)
        w = jnp.asarray(self.geo.pred_w)
        if self.s.choice == "worst" and self.s.n_samples > 1:
            goal, heading, _ = robust_goal(futs, self.geo.goal_frame, self.s)
            preds = jnp.einsum("hf,nfd->nhd", w, futs[:, :, skeleton.ROOT, :2])        # (N, H, 2)
            nearest = jnp.argmin(jnp.sum((preds - goal) ** 2, -1), axis=0)            # (H,)
            pred = jnp.take_along_axis(preds, nearest[None, :, None], axis=0)[0]
        else:
            goal, heading = goal_from_future(fut, self.geo.goal_frame, self.s)
            pred = jnp.einsum("hf,fd->hd", w, fut[:, skeleton.ROOT, :2])
        guard = ()
        if self.s.guard:
            spread2 = jnp.mean(jnp.sum((futs[:, self.geo.lag_frame, skeleton.ROOT, :2]
                                        - fut[self.geo.lag_frame, skeleton.ROOT, :2]) ** 2, -1))
            goal, heading, pred, guard = _guarded(state.guard, obs, fut[self.geo.lag_frame, skeleton.ROOT, :2],
                                                  spread2, goal, heading, pred, self.s, self.geo)
        # the path is recorded, not planned against: the optimiser's constant velocity from the
        # observation measured better on people no model trained on (docs/experiments.md)
        action = GoalAction(action=world_goal_to_action(goal, obs), person_pred=pred, heading=heading, plan=False)
        return action, PredictiveState(frames=frames, future=fut, goal=goal, heading=heading, guard=guard)


def _guarded(g: GuardState, obs, model_lag_hip, spread2, goal, heading, pred, s: PredictiveSettings,
             geo: _Geometry):
    """The guarded goal, heading and person path and the new :class:`GuardState` (module docstring)."""
    t = jnp.asarray(obs.t, jnp.float32)
    dt = jnp.where(t - g.t_prev > 1e-6, t - g.t_prev, s.world_dt)
    fresh = obs.person_lost <= 0
    e = ekf_lib.ekf_observe(g.ekf, obs.person_xy, dt, z_heading=obs.person_heading, lost=~fresh)
    # the forecasts made lag steps ago for now, against the hip seen now (fresh detections only)
    hip = jnp.asarray(obs.person_joints, jnp.float32)[skeleton.ROOT, :2]
    miss2 = jnp.sum((g.expect[:, 0] - hip) ** 2, -1)                                     # (2,)
    a = min(1.0, s.world_dt / s.guard_tau)
    count = fresh & (g.seen >= geo.lag_steps)
    err2 = jnp.where(count, (1.0 - a) * g.err2 + a * miss2, g.err2)
    ekf_lag_hip = ekf_lib.predict_ahead(e, 1, geo.lag_steps * s.world_dt)[0, :2]
    expect = jnp.concatenate([g.expect[:, 1:], jnp.stack([model_lag_hip, ekf_lag_hip])[:, None]], 1)
    # inverse-variance weights of the two goals; the samples' spread adds to the model's variance
    var_m = err2[0] + spread2
    w = var_m / (var_m + err2[1])
    pose = ekf_lib.predict_ahead(e, 1, s.hc_horizon)[0]
    g_hc = ahead(pose[:2], pose[2], s.hc_distance)
    goal = (1.0 - w) * goal + w * g_hc
    heading = jnp.arctan2((1.0 - w) * jnp.sin(heading) + w * jnp.sin(pose[2]),
                          (1.0 - w) * jnp.cos(heading) + w * jnp.cos(pose[2]))
    pred_hc = ekf_lib.predict_ahead(e, pred.shape[0], s.pred_dt)[:, :2]
    pred = (1.0 - w) * pred + w * pred_hc
    guard = GuardState(ekf=e, t_prev=t, expect=expect, err2=err2, seen=g.seen + 1, weight=w)
    return goal, heading, pred, guard


def goal_from_future(future: jax.Array, goal_frame: int, s: PredictiveSettings):
    """World goal ``(2,)`` m and heading ``()`` rad from a predicted body sequence ``(F, 17, 3)`` (§3.3.1).

    The heading is the hip line's normal on frame ``goal_frame``; the goal is
    ``s.distance`` from that frame's hip along it (``ahead``), at ``s.side`` x 90°
    from it (``beside``), or at the speed-dependent distance (``variable``; the
    speed is the hip's mean speed from the first predicted frame to ``goal_frame``).
    """
    f = future[goal_frame]
    heading = skeleton.facing_yaw(f, shoulders=False)
    hip = f[skeleton.ROOT, :2]
    d = jnp.asarray(s.distance, jnp.float32)
    direction = heading
    if s.mode == "beside":
        direction = heading + s.side * (jnp.pi / 2)
    elif s.mode == "variable":
        n = max(goal_frame, 1)
        speed = jnp.linalg.norm(f[skeleton.ROOT, :2] - future[0, skeleton.ROOT, :2]) / (n * s.model_dt)
        d = jnp.clip(s.distance + s.speed_gain * speed, s.min_distance, s.max_distance)
    goal = hip + d * jnp.stack([jnp.cos(direction), jnp.sin(direction)])
    return goal, heading


def robust_goal(futures: jax.Array, goal_frame: int, s: PredictiveSettings):
    """The uncertainty-aware goal (module docstring, ``choice="worst"``) from N futures ``(N, F, 17, 3)``.

    Returns ``(goal (2,) m, heading () rad, worst (C,))``: the chosen goal, the heading of the
    sample whose goal it is (the mean's for the last candidate) and every candidate's worst reward.
    """
    goals, headings = jax.vmap(lambda f: goal_from_future(f, goal_frame, s))(futures)     # (N, 2), (N,)
    g_mean, h_mean = goal_from_future(jnp.mean(futures, 0), goal_frame, s)
    cands = jnp.concatenate([goals, g_mean[None]], 0)                                     # (C, 2)
    cand_h = jnp.concatenate([headings, h_mean[None]], 0)
    hips = futures[:, goal_frame, skeleton.ROOT, :2]                                      # (N, 2)
    poses = jnp.concatenate([hips, headings[:, None]], -1)                                # (N, 3)
    d = jnp.linalg.norm(cands[:, None] - hips[None], axis=-1)                             # (C, N)
    alpha = jnp.rad2deg(person_robot_angle(jnp.broadcast_to(cands[:, None], d.shape + (2,)), poses[None]))
    worst = jnp.min(distance_reward(d) + angle_reward(alpha), axis=1)
    best = jnp.argmax(worst)
    return cands[best], cand_h[best], worst


def prediction_policy(predictor, mode: str = "ahead", distance: float = 1.5, side: float = 1.0,
                      speed_gain: float = 1.0, min_distance: float = 1.0, max_distance: float = 2.5,
                      goal_horizon: float = 0.5, world_dt: float = CONTROL_DT, pred_dt: float = PREDICTION_DT, pred_steps: int = 6,
                      n_samples: int = 1, choice: str = "mean", guard: bool = False, guard_lag: float = 0.6,
                      guard_tau: float = 1.0, guard_prior: float = 0.1, name: str | None = None) -> Policy:
    """The prediction-driven follow policy (module docstring; thesis §3.3.1).

    Args:
      predictor: a :class:`~jaxfollow.predictor.Predictor` or what
        ``jaxfollow.load_predictor`` takes (a checkpoint folder such as ``runs/demo/stpotr``).
      mode: ``"ahead"`` (the thesis), ``"beside"`` or ``"variable"``.
      distance: goal distance from the predicted hip, m (``variable``: at zero speed).
      side: ``beside``: +1 the person's left, -1 the right.
      speed_gain, min_distance, max_distance: ``variable``: s, m, m.
      goal_horizon: which predicted frame sets the goal, s ahead (2.0: the 20th, §3.3.1; 0.5 chosen on
        the drawn-path Table 3.5 bodies, docs/experiments.md).
      world_dt: the world's control step, s (``EnvConfig.dt``).
      pred_dt, pred_steps: the times of the recorded ``person_pred`` (``pred_dt`` = the planner's ``ref_dt``).
      n_samples: futures drawn per step (>1 for a diverse predictor).
      choice: how N futures give one goal: ``"mean"`` or ``"worst"`` (the best worst-case reward; module docstring).
      guard: judge the model against HC's tracker and blend toward HC's goal where it errs (module docstring).
      guard_lag: how old the forecasts checked against the person are, s.
      guard_tau: time constant of the smoothed errors, s.
      guard_prior: both errors' value before the first check, m.
      name: table label (default ``"<model>-<mode>"``).

    Returns:
      a goal-mode :class:`~jaxfollow.follow.policies.Policy` whose ``params`` are the predictor's variables.
    """
    if not hasattr(predictor, "joints_fn"):

        predictor = load_predictor(predictor)
    max_n = predictor.max_samples
    if max_n is not None and n_samples > max_n:
        raise ValueError(f"prediction_policy: n_samples={n_samples} but the model draws at most {max_n}")
    s = PredictiveSettings(mode=mode, distance=float(distance), side=float(side), speed_gain=float(speed_gain),
                           min_distance=float(min_distance), max_distance=float(max_distance),
                           goal_horizon=float(goal_horizon), world_dt=float(world_dt), pred_dt=float(pred_dt),
                           pred_steps=int(pred_steps), n_samples=int(n_samples), choice=str(choice),
                           guard=bool(guard), guard_lag=float(guard_lag), guard_tau=float(guard_tau),
                           guard_prior=float(guard_prior))
    geo = _geometry(predictor.past_len, predictor.future_len, s)
    model = str(predictor.config.get("model", {}).get("name", "model")) if isinstance(predictor.config, dict) else "model"
    return Policy(act=_PredAct(predictor, s, geo), init_state=_PredInit(geo, predictor.future_len, s),
                  params=predictor.inference_variables, action_type="goal", name=name or f"{model}-{mode}")


def parse_spec(text: str):
    """``(model, mode, choice, guard, folder)`` of a policy name
    ``"<model>[-<mode>][-<choice>][-guarded]:<folder>"`` (``None`` if it is not one).

    ``model`` is a motion-model family (``jaxfollow.models.TASKS``: ``stpotr``,
    ``dmmgan``, ...), ``mode`` one of :data:`MODES` (default ``ahead``), ``choice``
    one of :data:`CHOICES` (default ``mean``): ``"stpotr:runs/demo/stpotr"``,
    ``"dmmgan-beside:runs/demo/dmmgan"``, ``"dmmgan-worst:runs/demo/dmmgan"``; ``guarded``: ``guard=True``
    (``"stpotr-guarded:runs/demo/stpotr"``).
    """
    head, sep, folder = str(text).partition(":")
    if not sep or not folder:
        return None
    model, *words = head.split("-")

    if model not in TASKS:
        return None
    mode, choice, guard = "ahead", "mean", False
    for w in words:
        if w in MODES:
            mode = w
        elif w in CHOICES:
            choice = w
        elif w == "guarded":
            guard = True
        else:
            raise ValueError(f"policy {text!r}: unknown mode {w!r}; use one of {MODES} and/or {CHOICES}, or 'guarded'")
    return model, mode, choice, guard, folder


def from_spec(text: str, **kwargs) -> Policy:
    """The :func:`prediction_policy` a ``"<model>[-<mode>][-<choice>][-guarded]:<folder>"`` name (:func:`parse_spec`)
    stands for; a diverse model draws ``min(its N, 10)`` futures.

    Raises:
      ValueError: not such a name, or the folder's model is another family than the name says.
    """
    spec = parse_spec(text)
    if spec is None:
        raise ValueError(f"policy {text!r}: expected '<model>[-<mode>]:<checkpoint folder>', e.g. 'stpotr:runs/demo/stpotr'")
    model, mode, choice, guard, folder = spec

    pr = load_predictor(folder)

    family = str(pr.config.get("model", {}).get("name", model))
    if TASKS.get(family) is not TASKS[model]:  # one Task family (dmmgan / mmgan / hiponly share one)
        raise ValueError(f"policy {text!r}: {folder} holds a {family!r} model, not {model!r}")
    n = 1 if pr.max_samples == 1 else int(kwargs.pop("n_samples", min(pr.max_samples or 10, 10)))
    label = "-".join([model, mode] + ([choice] if choice != "mean" else []) + (["guarded"] if guard else []))
    return prediction_policy(pr, mode=mode, n_samples=n, choice=choice, guard=guard, name=kwargs.pop("name", label),
                             **kwargs)
