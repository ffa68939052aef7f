"""Evaluate a follow-ahead policy on scenario suites (thesis §3.2.3, §3.2.4; follow-notes.md metrics).

``evaluate(policy, suite_or_scenarios, ...)`` runs every setting
``n_episodes`` times in one jitted, vmapped rollout through
:class:`~jaxfollow.follow.world.env.FollowAheadEnv` (its ``reset_to`` and
``step``: the same step as RL training) and returns
``{setting_name: {metric: value}}``; ``evaluate_tracked`` gives it with a
perfect and with a faulty tracker from one compiled rollout.  Metrics (over the steps before an
episode ended; angles in degrees, distances in m):

* ``distance_mean``, ``distance_std``, ``angle_mean``, ``angle_std`` — over all
  valid steps of all episodes of the setting (Table 3.1's "mean ± std");
* ``reward`` — accumulated episode reward (mean over episodes), and
  ``discounted_reward`` (γ = 0.99);
* ``in_band`` — fraction of steps in the band (:func:`jaxfollow.follow.world.reward.in_band`
  of the config: |d − 1.5| < 0.5 m and |α| < 25° by default);
* ``collisions``, ``lost``, ``timeout`` — fraction of episodes that ended by
  d < 0.5 m, by d > 5 m, or ran to the end;
* ``min_distance`` — mean over episodes of the smallest distance;
* ``jerk`` (linear, m/s³) and ``angular_jerk`` (rad/s³) — mean absolute second
  difference of the robot's velocities over dt²;
* ``path_length`` (robot, m), ``steps`` (mean episode length);
* ``spin`` — turning on the spot: the robot's heading change while it moves
  slower than 0.1 m/s, summed over the episode (mean over episodes), rad;
* the social-navigation figures: ``intimate`` and ``personal`` — fractions of
  steps with the robot within :data:`INTIMATE_M` (0.45 m) and
  :data:`PERSONAL_M` (1.2 m) of the person (Hall's proxemic zones);
  ``min_ttc`` — mean over episodes of the smallest time to collision, s: at
  each step, the time until the two would come within :data:`TTC_RADIUS_M`
  (0.5 m, the collision distance) moving on at their present velocities (0
  when already within it), capped at :data:`TTC_CAP_S` (10 s: never closing);
* ``blind_steps`` — mean over episodes of the steps the policy acted without a
  fresh detection of the person (tracker faults, ``faults=``;
  :mod:`jaxfollow.follow.world.faults`), and ``blind_max_s`` — the longest such
  stretch, s (mean over episodes).
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxfollow.follow import policies, scenarios as scenarios_lib, world
from jaxfollow.follow.scenarios import Scenario
from jaxfollow.follow.world import reward as reward_lib
from jaxfollow.follow.planner import Plan
from jaxfollow.follow.world.actions import GoalAction, action_to_world_goal
from jaxfollow.follow.world.env import FollowAheadEnv

METRICS = (
    "distance_mean", "distance_std", "angle_mean", "angle_std", "reward", "discounted_reward", "in_band",
    "collisions", "lost", "timeout", "min_distance", "jerk", "angular_jerk", "path_length", "steps",
    "spin", "intimate", "personal", "min_ttc", "blind_steps", "blind_max_s",
)
SPIN_SPEED = 0.1  # m/s: below it a heading change counts as turning on the spot (``spin``)
INTIMATE_M = 0.45  # m: intimate space (``intimate``)
PERSONAL_M = 1.2  # m: personal space (``personal``)
TTC_RADIUS_M = 0.5  # m: the distance a time to collision runs to (the world's collision distance)
TTC_CAP_S = 10.0  # s: the time to collision of two who never close in (``min_ttc``)


def time_to_collision(person: np.ndarray, robot: np.ndarray, radius: float = TTC_RADIUS_M,
                      cap: float = TTC_CAP_S) -> np.ndarray:
    """Time (s) until person and robot come within ``radius`` m at their present velocities.

    Args:
      person: ``(..., 5)`` rows ``[x, y, heading, v, w]``; robot: ``(..., 5)`` ``[x, y, theta, v, omega]``
        (m, rad, m/s, rad/s): each moves at speed ``v`` along its heading.
    Returns:
      ``(...)``: 0 where they are already within ``radius``; ``cap`` where they never come that close
      (or later than ``cap``).
    """
    p = person[..., :2] - robot[..., :2]
    v = (person[..., 3:4] * np.stack([np.cos(person[..., 2]), np.sin(person[..., 2])], -1)
         - robot[..., 3:4] * np.stack([np.cos(robot[..., 2]), np.sin(robot[..., 2])], -1))
    a, b, c = (v * v).sum(-1), 2.0 * (p * v).sum(-1), (p * p).sum(-1) - radius**2
    disc = b * b - 4.0 * a * c
    closing = (b < 0) & (disc >= 0) & (a > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(closing, (-b - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * np.where(a > 0, a, 1.0)), cap)
    return np.where(c <= 0, 0.0, np.minimum(t, cap))


def resolve_scenarios(suite_or_scenarios) -> dict[str, Scenario]:
    """``{name: Scenario}`` from a suite name, a dict, a list of scenarios or one scenario."""
    x = suite_or_scenarios
    if isinstance(x, str):
        return scenarios_lib.get_suite(x)
    if isinstance(x, Scenario):
        return {x.name or "scenario": x}
    if isinstance(x, Mapping):
        out = dict(x)
    elif isinstance(x, Sequence):
        out = {}
        for i, s in enumerate(x):
            name = s.name or f"scenario_{i}"
            if name in out:
                name = f"{name}_{i}"
            out[name] = s
    else:
        raise ValueError(f"expected a suite name, a Scenario, a dict or a list of them, got {type(x).__name__}")
    if not out:
        raise ValueError("no scenarios to evaluate")
    for k, s in out.items():
        if not isinstance(s, Scenario):
            raise ValueError(f"scenario {k!r} is a {type(s).__name__}, not a Scenario")
        if s.person.ndim != 2:
            raise ValueError(f"scenario {k!r} is batched (person {s.person.shape}); pass single scenarios")
    return out


def _config(env_config, policy) -> world.EnvConfig:
    cfg = world.EnvConfig.from_dict(env_config)
    action_type = getattr(policy, "action_type", cfg.action)
    if action_type != cfg.action:
        cfg = cfg.replace(action=action_type)
    return cfg


def rollout(policy, scenarios: Scenario, config: world.EnvConfig, key: jax.Array, steps: int,
            pass_prediction: bool | None = None) -> dict:
    """Run a policy on a batch of scenarios for ``steps`` steps through :class:`FollowAheadEnv` (jit inside).

    Args:
      policy: a policy object (``act``, ``init_state``, ``params``; the
        protocol of :mod:`jaxfollow.follow.policies`).
      scenarios: batched :class:`Scenario` ``(B, ...)``.
      config: the :class:`EnvConfig`.
      key: PRNG key.
      steps: number of steps to simulate (static).
      pass_prediction: what reaches the trajectory optimiser of a policy whose
        ``act`` returns a :class:`~jaxfollow.follow.world.actions.GoalAction`:
        ``None`` as the action says (its ``person_pred`` where its ``plan`` is
        True), ``False`` none (constant velocity; the action's goal heading stays), ``True`` its ``person_pred``
        always, with ``ValueError`` if the policy returns plain actions.

    Returns:
      dict of numpy arrays: ``robot`` ``(B, steps + 1, 5)`` (pose, v, w),
      ``person`` ``(B, steps + 1, 5)``, ``distance``, ``angle``, ``reward``,
      ``valid`` ``(B, steps)`` (1 where the step happened before the episode
      ended), ``collision``, ``lost``, ``blind`` ``(B, steps)`` (1 where the policy acted on a
      repeated, not a fresh, detection of the person), ``action`` ``(B, steps, 2)``; and ``pred``
      ``(B, steps, H, 2)`` (world, m) when the policy hands a person prediction
      over (a :class:`~jaxfollow.follow.world.actions.GoalAction` with ``person_pred``:
      STPOTR's predicted hips, HC's EKF path with ``share_prediction``); in goal mode ``goal``
      ``(B, steps, 2)`` (the world goal of each action, m) and, with the optimiser, ``band``
      ``(B, steps, K, 2)`` (its planned poses after the step, world, m).

    The compiled rollout is cached by jax per (policy functions, config,
    shapes), so evaluating several suites of the same padded size compiles once.
    """
    try:
        hash(config)
        run = _run_cached
    except TypeError:  # unhashable settings (e.g. a planner dict): compile without the cache
        run = jax.jit(_run, static_argnames=_STATIC)
    n_dev = len(jax.devices())
    if n_dev > 1 and scenarios.person.shape[0] % n_dev == 0:
        scenarios = world.shard(scenarios)  # episodes split over the devices (batch axis)
    first, out = run(policy.params, scenarios, key, act=policy.act, init_state=policy.init_state, config=config,
                     steps=int(steps), pass_prediction=pass_prediction)
    res = {k: np.swapaxes(np.asarray(v), 0, 1) for k, v in out.items()}
    for k in ("robot", "person"):
        res[k] = np.concatenate([np.asarray(first[k])[:, None], res[k]], axis=1)
    return res


def _handover(acts, pass_prediction):
    """The policy's batched output as the Env's action (``pass_prediction``: :func:`rollout`)."""
    if isinstance(acts, GoalAction):
        if pass_prediction is None:
            return acts
        return acts.replace(plan=bool(pass_prediction))
    if pass_prediction:
        raise ValueError(
            "pass_prediction=True needs a policy whose act returns a GoalAction with a person_pred "
            "(e.g. hc_policy(share_prediction=True))"
        )
    return acts


def _run(params, scen, key, *, act, init_state, config, steps, pass_prediction=None):
    B = scen.person.shape[0]
    env = FollowAheadEnv(config)
    k_reset, k_pol, k_run = jax.random.split(key, 3)
    st = jax.vmap(env.reset_to)(jax.random.split(k_reset, B), scen)
    ps = jax.vmap(init_state)(jax.random.split(k_pol, B), st.pipeline_state.obs)
    scen_table = st.pipeline_state.scenario

    def without_scenario(s):  # the scenario tables never change: not copied by the freeze below
        return s.replace(pipeline_state=s.pipeline_state.replace(scenario=()))

    def body(carry, k):
        st, ps = carry
        ws = st.pipeline_state
        alive = 1.0 - ws.done
        blind = ws.obs.person_lost * alive  # the policy acts on a repeated detection now
        acts, ps = jax.vmap(lambda p, o, kk: act(params, p, o, kk))(ps, ws.obs, jax.random.split(k, B))
        env_action = _handover(acts, pass_prediction)
        nst = jax.vmap(env.step)(st, env_action)
        # freeze finished episodes
        frozen = jax.tree_util.tree_map(
            lambda a, b: jnp.where(alive.reshape((B,) + (1,) * (a.ndim - 1)) > 0, a, b),
            without_scenario(nst), without_scenario(st),
        )
        nst = frozen.replace(pipeline_state=frozen.pipeline_state.replace(scenario=scen_table))
        nws = nst.pipeline_state
        m = nws.metrics
        out = dict(
            robot=jnp.concatenate([nws.robot.pose, nws.robot.vel], -1),
            person=nws.scenario.person[jnp.arange(B), nws.t],
            distance=m.distance, angle=m.angle, reward=nws.reward * alive, valid=alive,
            collision=m.collision * alive, lost=m.lost * alive, blind=blind,
            action=acts.action if isinstance(acts, GoalAction) else acts,
        )
        if isinstance(acts, GoalAction) and acts.person_pred is not None:
            out["pred"] = acts.person_pred  # (B, H, 2): the person path the policy predicted at this step
        if config.action == "goal":  # the world goal the action names, and the optimiser's band (replays)
            raw = acts.action if isinstance(acts, GoalAction) else acts
            out["goal"] = jax.vmap(lambda a, o: action_to_world_goal(a, o, config.goal_scale)[:2])(raw, ws.obs)
            if isinstance(nws.plan, Plan):
                out["band"] = nws.plan.poses[..., :2]
        return (nst, ps), out

    (_, _), out = jax.lax.scan(body, (st, ps), jax.random.split(k_run, steps))
    ws = st.pipeline_state
    first = dict(robot=jnp.concatenate([ws.robot.pose, ws.robot.vel], -1), person=ws.scenario.person[:, 0])
    return first, out


_STATIC = ("act", "init_state", "config", "steps", "pass_prediction")
# jax's jit cache keys on the static arguments: the policies' ``act`` /
# ``init_state`` are hashable, value-equal objects (follow.policies), so
# every evaluation of one policy, config, batch shape and length reuses one
# compiled rollout, also across suites and fresh ``get_policy`` calls.
_run_cached = jax.jit(_run, static_argnames=_STATIC)


def _padded_size(n: int, minimum: int = 64) -> int:
    """Next power of two (at least ``minimum``): suites of similar size share one compiled rollout."""
    return int(max(minimum, 1 << (int(n) - 1).bit_length()))


def _padded_steps(n: int, bucket: int = 100) -> int:
    """``n`` rounded up to a multiple of ``bucket``: the §3 suites (80 steps) and the real paths (up to 100) share a rollout.

    Each step's noise keys are ``jax.random.split(key, steps)[t]``, the same for
    every ``steps`` (the partitionable threefry), and a finished episode is
    frozen, so the rounding leaves every result as it was.
    """
    return int(-(-int(n) // bucket) * bucket)


def summarize(res: dict, dt: float, gamma: float = 0.99, config=None) -> dict[str, float]:
    """Metrics (module docstring) from a :func:`rollout` result of one setting's episodes.

    ``config``: the :class:`EnvConfig` whose band ``in_band`` counts
    (:func:`jaxfollow.follow.world.reward.in_band`; ``None``: the defaults).
    """
    valid = res["valid"] > 0
    n_ep = valid.shape[0]
    d, a = res["distance"][valid], res["angle"][valid]
    if d.size == 0:
        raise ValueError("summarize: no valid steps")
    steps = valid.sum(1)
    disc = gamma ** np.arange(valid.shape[1])
    ended_coll = res["collision"].max(1) > 0
    ended_lost = res["lost"].max(1) > 0
    band = reward_lib.in_band(d, a, config)
    lost = (res["blind"] > 0) & valid if "blind" in res else np.zeros_like(valid)
    blind = lost.sum(1)
    run, longest = np.zeros(n_ep), np.zeros(n_ep)
    for k in range(lost.shape[1]):  # the longest run of repeated detections, steps
        run = np.where(lost[:, k], run + 1, 0)
        longest = np.maximum(longest, run)
    blind_max = longest * dt
    jl, ja, pl, md, sp, ttc = [], [], [], [], [], []
    for i in range(n_ep):
        n = int(steps[i])
        r = res["robot"][i, : n + 1]
        pl.append(float(np.linalg.norm(np.diff(r[:, :2], axis=0), axis=1).sum()))
        md.append(float(res["distance"][i, :n].min()) if n else np.nan)
        if n:  # the states after each valid step
            ttc.append(float(time_to_collision(res["person"][i, 1:n + 1], r[1:]).min()))
        slow = np.abs(0.5 * (r[1:, 3] + r[:-1, 3])) < SPIN_SPEED
        sp.append(float((np.abs(np.angle(np.exp(1j * np.diff(r[:, 2])))) * slow).sum()))
        if n >= 3:
            jl.append(np.abs(np.diff(r[:, 3], 2)).mean() / dt**2)
            ja.append(np.abs(np.diff(r[:, 4], 2)).mean() / dt**2)
    return {
        "distance_mean": float(d.mean()),
        "distance_std": float(d.std()),
        "angle_mean": float(a.mean()),
        "angle_std": float(a.std()),
        "reward": float(res["reward"].sum(1).mean()),
        "discounted_reward": float((res["reward"] * disc).sum(1).mean()),
        "in_band": float(band.mean()),
        "collisions": float(ended_coll.mean()),
        "lost": float(ended_lost.mean()),
        "timeout": float((~ended_coll & ~ended_lost).mean()),
        "min_distance": float(np.nanmean(md)),
        "jerk": float(np.mean(jl)) if jl else float("nan"),
        "angular_jerk": float(np.mean(ja)) if ja else float("nan"),
        "path_length": float(np.mean(pl)),
        "steps": float(steps.mean()),
        "spin": float(np.mean(sp)),
        "intimate": float((d < INTIMATE_M).mean()),
        "personal": float((d < PERSONAL_M).mean()),
        "min_ttc": float(np.mean(ttc)) if ttc else float("nan"),
        "blind_steps": float(blind.mean()),
        "blind_max_s": float(blind_max.mean()),
    }


def evaluate(
    policy,
    suite_or_scenarios: Any = "table3_1",
    n_episodes: int = 4,
    seed: int = 0,
    env_config=None,
    return_rollouts: bool = False,
    suite: Any = None,
    pass_prediction: bool | None = None,
    faults=None,
):
    """Evaluate ``policy`` on every setting of a suite.

    Args:
      policy: anything :func:`jaxfollow.follow.policies.resolve` takes: ``"hc"``, ``"heuristic"``,
        the folder of a learned policy (``follow.load_policy``) or a policy object (``act``, ``init_state``, ``params``, ``action_type``).
      suite_or_scenarios: ``"table3_1"``, ``"table3_2_4"``, a ``{name: Scenario}``
        dict, a list of scenarios or one scenario.
      n_episodes: episodes per setting (they differ by the noise keys).
      seed: PRNG seed.
      env_config: :class:`EnvConfig` or dict (the action mode follows the policy's ``action_type``).
      return_rollouts: also return ``{setting: rollout dict}`` (for plots).
      suite: keyword alias of ``suite_or_scenarios``.
      pass_prediction: whether the policy's person prediction (the
        ``person_pred`` of a :class:`~jaxfollow.follow.world.actions.GoalAction` its
        ``act`` returns) reaches the trajectory optimiser: ``None`` (default)
        as the policy returns it, ``False`` never, ``True`` required (a
        policy name is then built with ``share_prediction=True``, e.g. HC's
        EKF prediction); :func:`rollout`.
      faults: tracker faults, a :class:`~jaxfollow.follow.world.faults.Faults` or a dict such as
        ``{"drop": 0.2, "jitter": 0.03, "delay": 0.2, "jump": 0.02}`` (shares of steps, m, s, share);
        replaces ``env_config``'s.

    Returns:
      ``{setting_name: {metric: value}}`` (and the rollouts when asked).
    """
    if suite is not None:
        suite_or_scenarios = suite
    policy, cfg, names, stacked, steps, longest = _batch(policy, suite_or_scenarios, n_episodes, env_config,
                                                         pass_prediction, faults)
    res = rollout(policy, stacked, cfg, jax.random.PRNGKey(seed), steps, pass_prediction=pass_prediction)
    out, rolls = _per_setting(res, names, n_episodes, longest, cfg)
    return (out, rolls) if return_rollouts else out


def evaluate_tracked(policy, suite_or_scenarios: Any = "table3_1", faults=None, n_episodes: int = 4, seed: int = 0,
                     env_config=None, return_rollouts: bool = False, pass_prediction: bool | None = None):
    """:func:`evaluate` with a perfect tracker and with ``faults``, through one compiled rollout.

    The batch runs twice through the program of the faulty tracker, once with every episode's
    ``Scenario.tracker`` scale at 0 and once at 1: the first is :func:`evaluate` without faults (the
    same draws; the same numbers up to the float rounding of another compiled program, which a learned
    predictor's closed loop can carry into its metrics), the second :func:`evaluate` with ``faults``, for
    one compilation instead of two.

    Args:
      faults: the tracker faults (:class:`~jaxfollow.follow.world.faults.Faults` or dict; None:
        ``env_config``'s, which then must have some).
      the others: as :func:`evaluate`.

    Returns:
      ``{"clean": {setting: metrics}, "faults": {setting: metrics}}``, and
      ``{"clean": rollouts, "faults": rollouts}`` with ``return_rollouts``.
    """
    policy, cfg, names, stacked, steps, longest = _batch(policy, suite_or_scenarios, n_episodes, env_config,
                                                         pass_prediction, faults)
    if not cfg.faults.active:
        raise ValueError("evaluate_tracked: no tracker faults given (faults= or env_config's faults)")
    out, rolls = {}, {}
    for name, scale in (("clean", 0.0), ("faults", 1.0)):
        scen = stacked.replace(tracker=jnp.full(stacked.length.shape, scale, jnp.float32))
        res = rollout(policy, scen, cfg, jax.random.PRNGKey(seed), steps, pass_prediction=pass_prediction)
        out[name], rolls[name] = _per_setting(res, names, n_episodes, longest, cfg)
    return (out, rolls) if return_rollouts else out


def _batch(policy, suite_or_scenarios, n_episodes, env_config, pass_prediction, faults):
    """The resolved policy, the config, the setting names and the padded batch of their episodes."""
    if int(n_episodes) < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    policy = policies.resolve(policy, share_prediction=bool(pass_prediction))
    scen = resolve_scenarios(suite_or_scenarios)
    cfg = _config(env_config, policy)
    if faults is not None:
        cfg = cfg.replace(faults=world.Faults.from_dict(faults))
    names = list(scen)
    longest = max(s.num_steps for s in scen.values())
    # steps rounded up (episodes end at their own length) so suites of similar length share one
    # compilation; the rollouts are cut back to the longest episode
    steps = _padded_steps(longest)
    flat = [scen[k] for k in names for _ in range(n_episodes)]
    # pad the batch (repeating the first episode) so suites of similar size share one compilation
    flat = flat + [flat[0]] * (_padded_size(len(flat)) - len(flat))
    return policy, cfg, names, scenarios_lib.stack(flat, steps), steps, longest


def _per_setting(res, names, n_episodes, longest, cfg):
    """``({setting: metrics}, {setting: rollout})`` from a batch's rollout, cut to the longest episode."""
    res = {k: v[:, : longest + 1] if k in ("robot", "person") else v[:, :longest] for k, v in res.items()}
    out, rolls = {}, {}
    for i, name in enumerate(names):
        sl = slice(i * n_episodes, (i + 1) * n_episodes)
        part = {k: v[sl] for k, v in res.items()}
        out[name] = summarize(part, cfg.dt, config=cfg)
        rolls[name] = part
    return out, rolls
