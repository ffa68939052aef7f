"""Hand-made follow-ahead policies: the heuristic and the HC baseline (thesis §3.2.3).

A policy is a pure ``act(params, policy_state, obs, key) -> (action, policy_state)``
with an ``init_state(key, obs)`` (DESIGN.md, "Following").  ``action`` is
either a ``(2,)`` array (goal or velocity mode, the policy's
``action_type``) or, to hand the trajectory optimiser a predicted person
path, a :class:`~jaxfollow.follow.world.actions.GoalAction` ``(action (2,),
person_pred (H, 2))``; the world's step (``FollowAheadEnv.step``,
``follow.evaluate``) uses its ``person_pred`` in place of the optimiser's
constant-velocity prediction.  That output is the only way a prediction
reaches the world.  Both policies here output goal-mode actions
(``follow.actions.world_goal_to_action``); the world drives the trajectory
optimiser to the goal.

* :func:`heuristic_policy` — the "supervisor" of the published code: the goal is
  ``distance`` (1.5 m) ahead of the person's current *observed* heading.
* :func:`hc_policy` — the HC baseline: "exploits EKF to predict the position of
  the user and then navigates to a point ahead of the predicted position using
  a trajectory planner" (§3.2.3).  An EKF on a unicycle person model
  (:mod:`jaxfollow.follow.policies.ekf`) lives in the policy state; the goal is
  ``distance`` ahead of the pose predicted ``horizon`` seconds ahead (the
  thesis gives no horizon; 1.0 s by default).  The policy state also carries
  the EKF's prediction ``pred`` ``(pred_steps, 2)`` at ``k * pred_dt``
  (``k = 1..pred_steps``), the ``person_pred`` format of
  :func:`jaxfollow.follow.planner.plan_step`; with ``share_prediction=True``
  its actions are ``GoalAction`` s carrying it to the optimiser.

  Calm mode (``hc_policy(calm=True)``, off by default = the thesis HC;
  beyond the thesis): the goal's direction comes from the *last confident* heading.
  The EKF heading counts as confident with hysteresis: it becomes confident
  when the estimated speed exceeds ``calm_speed_hi`` and the heading std is
  below ``calm_heading_std``, and stops being confident when the speed drops
  below ``calm_speed_lo`` (or the std grows above the threshold).  While not
  confident the goal holds: its direction stays at the reference heading and
  its position follows the (shuffling) person only with gain
  ``calm_goal_gain`` per step, so a standing person's flipping heading
  (follow-notes.md) no longer swings the goal around them.
"""

from __future__ import annotations

import os

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
from flax import struct

from jaxfollow import shipped
from jaxfollow.follow.clock import CONTROL_DT, PREDICTION_DT
from jaxfollow.follow.policies import ekf as ekf_lib
from jaxfollow.follow.world.actions import GoalAction, world_goal_to_action
from jaxfollow.follow.geometry import ahead as _ahead

__all__ = ["Policy", "HCState", "BUILTIN", "heuristic_policy", "hc_policy", "get_policy", "resolve"]


@struct.dataclass
class Policy:
    """A follow-ahead policy (pure functions plus parameters).

    Attributes:
      act: ``act(params, policy_state, obs, key) -> (action, policy_state)``; ``action``
        ``(2,)`` or a :class:`~jaxfollow.follow.world.actions.GoalAction` (module docstring).
      init_state: ``init_state(key, obs) -> policy_state``.
      params: the policy's parameters (network weights; ``None`` for hand-made ones).
      action_type: ``"goal"`` or ``"velocity"``.
      name: a label for tables.
    """

    act: Callable = struct.field(pytree_node=False)
    init_state: Callable = struct.field(pytree_node=False)
    params: Any = None
    action_type: str = struct.field(pytree_node=False, default="goal")
    name: str = struct.field(pytree_node=False, default="")


def heuristic_policy(distance: float = 1.5) -> Policy:
    """Goal ``distance`` m ahead of the person's current observed heading (goal mode).

    The policy state is an empty tuple.  The observed heading is used as is,
    so a heading that flips when the person stops moves the goal to the far
    side of them (follow-notes.md); the optimiser keeps clear of the person.
    """
    if not distance > 0:
        raise ValueError(f"heuristic_policy: distance must be > 0 m, got {distance}")

    act = _HeuristicAct(float(distance))
    init_state = _empty_state

    return Policy(act=act, init_state=init_state, params=None, action_type="goal", name="heuristic")


@struct.dataclass
class HCState:
    """HC policy state.

    Attributes:
      ekf: the person tracker (:class:`~jaxfollow.follow.policies.ekf.EKFState`).
      t_prev: ``()`` observation time of the last update, s.
      pred: ``(pred_steps, 2)`` predicted person positions at ``k * pred_dt``
        s ahead (``k = 1..pred_steps``), world, m.
      goal: ``(2,)`` the last world goal, m.
      heading_ref: ``()`` the last confident heading (calm mode; else the EKF heading), rad.
      confident: ``()`` bool, whether the heading is confident now (calm mode's hysteresis).
    """

    ekf: ekf_lib.EKFState
    t_prev: jax.Array
    pred: jax.Array
    goal: jax.Array
    heading_ref: jax.Array = None
    confident: jax.Array = None


@dataclasses.dataclass(frozen=True)
class CalmSettings:
    """Calm mode of :func:`hc_policy` (module docstring).

    Attributes:
      speed_lo, speed_hi: hysteresis on the EKF speed, m/s (confident above
        ``speed_hi``, not confident below ``speed_lo``).
      heading_std: above this EKF heading std the heading is not confident, rad.
      goal_gain: per-step gain of the held goal towards the new goal while not confident (0 holds it, 1 follows).
    """

    speed_lo: float = 0.25
    speed_hi: float = 0.5
    heading_std: float = 0.35
    goal_gain: float = 0.3

    def __post_init__(self):
        if not 0 <= self.speed_lo <= self.speed_hi:
            raise ValueError(f"hc_policy calm: need 0 <= calm_speed_lo <= calm_speed_hi, got {self.speed_lo}, {self.speed_hi}")
        if not self.heading_std > 0:
            raise ValueError(f"hc_policy calm: calm_heading_std must be > 0 rad, got {self.heading_std}")
        if not 0 <= self.goal_gain <= 1:
            raise ValueError(f"hc_policy calm: calm_goal_gain must be in [0, 1], got {self.goal_gain}")


def hc_policy(
    distance: float = 1.5,
    horizon: float = 1.0,
    ekf_params: ekf_lib.EKFParams | None = None,
    pred_steps: int = 10,
    pred_dt: float = PREDICTION_DT,
    default_dt: float = CONTROL_DT,
    share_prediction: bool = False,
    calm: bool = False,
    calm_speed_lo: float = 0.25,
    calm_speed_hi: float = 0.5,
    calm_heading_std: float = 0.35,
    calm_goal_gain: float = 0.3,
) -> Policy:
    """The HC baseline (§3.2.3): EKF person tracker, goal ahead of the predicted pose.

    Args:
      distance: goal distance ahead of the predicted person pose, m.
      horizon: how far ahead the pose is predicted, s (the thesis gives none).
      ekf_params: :class:`~jaxfollow.follow.policies.ekf.EKFParams` (defaults: the
        world's observation noise, 0.1 m and 0.2 rad, heading fused).
      pred_steps, pred_dt: the prediction kept in the state for the planner
        (``person_pred``; ``pred_dt`` should equal the planner's ``ref_dt``).
      default_dt: update interval used when ``obs.t`` does not advance, s.
      share_prediction: return :class:`~jaxfollow.follow.world.actions.GoalAction`
        s whose ``person_pred`` is the state's ``pred``, so the optimiser
        plans against the EKF's prediction (False: plain actions; the
        optimiser predicts the person at constant velocity).
      calm: hold the goal while the person's heading is uncertain (module
        docstring; False: the thesis HC, goal ahead of the EKF heading at every step).
      calm_speed_lo, calm_speed_hi, calm_heading_std, calm_goal_gain: the
        calm mode's settings (:class:`CalmSettings`; m/s, m/s, rad, per step).

    The EKF is updated with ``obs.person_xy`` (and ``obs.person_heading``)
    at each call with ``dt = obs.t - t_prev``; while the tracker has lost the
    person (``obs.person_lost``) it only predicts.  The goal's heading is the
    observed heading by the world's goal-action convention.
    """
    if not distance > 0:
        raise ValueError(f"hc_policy: distance must be > 0 m, got {distance}")
    if not horizon >= 0:
        raise ValueError(f"hc_policy: horizon must be >= 0 s, got {horizon}")
    if pred_steps < 1 or not pred_dt > 0:
        raise ValueError(f"hc_policy: need pred_steps >= 1 and pred_dt > 0, got {pred_steps}, {pred_dt}")
    ep = ekf_params if ekf_params is not None else ekf_lib.EKFParams()

    cs = CalmSettings(float(calm_speed_lo), float(calm_speed_hi), float(calm_heading_std),
                      float(calm_goal_gain)) if calm else None
    act = _HCAct(float(distance), float(horizon), ep, int(pred_steps), float(pred_dt), float(default_dt),
                 bool(share_prediction), cs)
    init_state = _HCInit(float(distance), float(horizon), ep, int(pred_steps), float(pred_dt))

    return Policy(act=act, init_state=init_state, params=None, action_type="goal", name="hc")


# The policies' functions are frozen dataclasses (hashable, equal by their
# settings) rather than closures: two ``hc_policy()`` / ``get_policy("hc")``
# calls give equal ``act`` / ``init_state``, so a jitted rollout that takes
# them as static arguments (``follow.episodes``) is compiled once and reused.


def _empty_state(key, obs):
    del key, obs
    return ()


@dataclasses.dataclass(frozen=True)
class _HeuristicAct:
    distance: float

    def __call__(self, params, state, obs, key):
        del params, key
        g = _ahead(obs.person_xy, obs.person_heading, self.distance)
        return world_goal_to_action(g, obs), state


def _hc_goal(ekf_state, distance, horizon):
    """``distance`` ahead of the EKF pose ``horizon`` s on."""
    pose = ekf_lib.predict_ahead(ekf_state, 1, horizon)[0]
    return _ahead(pose[:2], pose[2], distance)


@dataclasses.dataclass(frozen=True)
class _HCInit:
    distance: float
    horizon: float
    ep: Any
    pred_steps: int
    pred_dt: float

    def __call__(self, key, obs):
        del key
        e = ekf_lib.ekf_init(obs.person_xy, obs.person_heading, self.ep)
        pred = ekf_lib.predict_ahead(e, self.pred_steps, self.pred_dt)[:, :2]
        return HCState(ekf=e, t_prev=jnp.asarray(obs.t, jnp.float32), pred=pred,
                       goal=_hc_goal(e, self.distance, self.horizon), heading_ref=e.mean[2],
                       confident=jnp.asarray(False))


@dataclasses.dataclass(frozen=True)
class _HCAct:
    distance: float
    horizon: float
    ep: Any
    pred_steps: int
    pred_dt: float
    default_dt: float
    share_prediction: bool = False
    calm: CalmSettings | None = None

    def __call__(self, params, state, obs, key):
        del params, key
        t = jnp.asarray(obs.t, jnp.float32)
        dt = t - state.t_prev
        dt = jnp.where(dt > 1e-6, dt, self.default_dt)
        e = ekf_lib.ekf_observe(state.ekf, obs.person_xy, dt, self.ep, obs.person_heading, obs.person_lost > 0)
        if self.calm is None:
            g = _hc_goal(e, self.distance, self.horizon)
            ref, confident = e.mean[2], jnp.asarray(True)
        else:
            g, ref, confident = _calm_goal(e, state, self.distance, self.horizon, self.calm)
        pred = ekf_lib.predict_ahead(e, self.pred_steps, self.pred_dt)[:, :2]
        action = world_goal_to_action(g, obs)
        if self.share_prediction:
            action = GoalAction(action=action, person_pred=pred)
        return action, HCState(ekf=e, t_prev=t, pred=pred, goal=g, heading_ref=ref, confident=confident)


def _calm_goal(e, state, distance, horizon, cs: CalmSettings):
    """Calm mode's goal ``(2,)`` m, reference heading ``()`` rad and confidence flag (module docstring)."""
    v, std = e.mean[3], jnp.sqrt(jnp.maximum(e.cov[2, 2], 0.0))
    sure = std < cs.heading_std
    confident = jnp.where(state.confident, (v >= cs.speed_lo) & sure, (v > cs.speed_hi) & sure)
    ref = jnp.where(confident, e.mean[2], state.heading_ref)
    xy = ekf_lib.predict_ahead(e, 1, horizon)[0, :2]
    g_conf = _hc_goal(e, distance, horizon)  # confident: HC's goal
    g_held = state.goal + cs.goal_gain * (_ahead(xy, ref, distance) - state.goal)
    return jnp.where(confident, g_conf, g_held), ref, confident


#: The one registry of named policies: name -> constructor(**kwargs) -> :class:`Policy`.  Learned
#: policies (a folder, :mod:`~jaxfollow.follow.policies.learned`) and prediction-driven ones
#: (``"<model>[-<mode>]:<folder>"``, :mod:`~jaxfollow.follow.policies.predictive`) are resolved
#: by :func:`resolve`.  Adding a named policy: its constructor and one entry here.
BUILTIN: dict = {"hc": hc_policy, "heuristic": heuristic_policy}


def get_policy(name_or_policy, **kwargs) -> Policy:
    """A :data:`BUILTIN` policy by name (keyword arguments go to the constructor), or a :class:`Policy` as it is."""
    if isinstance(name_or_policy, Policy):
        return name_or_policy
    if name_or_policy in BUILTIN:
        return BUILTIN[name_or_policy](**kwargs)
    raise ValueError(f"get_policy: unknown policy {name_or_policy!r}; known: {sorted(BUILTIN)} or a Policy")


def resolve(policy, share_prediction: bool = False):
    """A policy object from a :data:`BUILTIN` name (``"hc"``, ``"heuristic"``), from the folder of a
    learned policy (:func:`~jaxfollow.follow.policies.learned.load_policy`, e.g. ``runs/demo/lbgp``),
    or by a shipped policy's name (``"lbgp"``, :mod:`jaxfollow.shipped`),
    or from a motion model's checkpoint as ``"<model>[-<mode>]:<folder>"``
    (:func:`~jaxfollow.follow.policies.predictive.from_spec`, e.g. ``"stpotr:runs/demo/stpotr"``);
    an object with ``act`` and ``init_state`` is returned as it is.

    ``share_prediction``: build a named policy that hands its person
    prediction to the optimiser (``ValueError`` for one that has none).
    """
    if isinstance(policy, str) and predictive.parse_spec(policy) is not None:  # "stpotr:runs/demo/stpotr" (§3.3.1)
        if share_prediction:
            raise ValueError(f"policy {policy!r} hands its prediction to the optimiser already")
        return predictive.from_spec(policy)
    if isinstance(policy, (str, os.PathLike)) and (os.path.isdir(policy) or policy in shipped.names("policy")):
        if share_prediction:
            raise ValueError(f"policy {os.fspath(policy)!r} makes no person prediction to share (only 'hc' does)")
        return learned.load_policy(policy)
    if isinstance(policy, str):
        if share_prediction:
            if policy != "hc":
                raise ValueError(f"policy {policy!r} makes no person prediction to share (only 'hc' does)")
            return get_policy(policy, share_prediction=True)
        return get_policy(policy)
    if not (hasattr(policy, "act") and hasattr(policy, "init_state")):
        raise ValueError(f"policy must be a name or have act/init_state, got {type(policy).__name__}")
    return policy


from jaxfollow.follow.policies import learned, predictive  # noqa: E402  (they build on Policy above)
