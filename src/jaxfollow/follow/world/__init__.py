"""The follow-ahead world as pure functions over a state pytree (thesis §3.2.1–3.2.3).

``reset(key, scenario, config) -> WorldState`` and
``step(state, action, config) -> WorldState`` are pure, single-episode and
jit/vmap-able; :func:`reset_batch` / :func:`step_batch` are their vmapped
forms and :func:`shard` places a batch of episodes over all devices
(``jax.sharding``, a 1-D mesh on the batch axis; one device works too).

Each control step (``config.dt`` = 0.2 s, 5 Hz):

1. the action becomes a velocity command (:mod:`jaxfollow.follow.world.controller`,
   the goal-mode layer): in goal mode the goal (5 m times the action, in the
   observed person frame) goes through the trajectory optimiser
   (:func:`jaxfollow.follow.planner.plan_step`, warm-started from the plan in
   the state, with the policy's person prediction when its action is a
   :class:`~jaxfollow.follow.world.actions.GoalAction`) — or a cheap pursuit
   controller with ``goal_controller="pursuit"``; in velocity mode the action
   is scaled to the robot's limits;
2. the robot integrates it (:func:`jaxfollow.follow.world.robot.robot_step`);
3. the person moves to the next row of the scenario's table;
4. reward, termination (§3.2.2.2) and metrics come from the true states;
   the observation from the measured (noisy) ones.

:class:`EnvConfig` holds every setting; it is a static (closed-over) Python
object, so zero-noise settings remove the random draws from the compiled step.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxfollow import skeleton
from jaxfollow.follow import planner as planner_lib
from jaxfollow.follow.world import controller, humans, reward as reward_lib
from jaxfollow.follow.world.robot import robot_init, robot_step, RobotParams, RobotState
from jaxfollow.follow.world.scenario import Scenario
from jaxfollow.follow.world.faults import Faults, TrackState, track_init, track_step
from jaxfollow.follow.world.actions import GOAL_SCALE, GoalAction, split_action  # noqa: F401
from jaxfollow.follow.world.controller import pursuit_command  # noqa: F401  (public name of the world)
from jaxfollow.follow.world.obs import (
    HISTORY, Observation, from_relative, history_vector, measure, person_robot_angle, push_history, split_key,
)
from jaxfollow.follow.geometry import wrap_angle  # noqa: F401  (world.wrap_angle)
from jaxfollow.follow.clock import CONTROL_DT

MOTIONS = {
    "straight": (1.0, 0.0, 0.0, 0.0),
    "circle": (0.0, 1.0, 0.0, 0.0),
    "curve": (0.0, 0.0, 1.0, 0.0),
    "path": (0.0, 0.0, 0.0, 1.0),
    "mixture": (0.25, 0.25, 0.25, 0.25),
    "curriculum_final": (1 / 6, 1 / 6, 1 / 6, 0.5),
}


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Every setting of the follow-ahead world (static; build from a dict with :meth:`from_dict`).

    Attributes:
      dt: control step, s (5 Hz, §3.2.2.1).
      episode_steps: steps per episode (80, follow-notes.md).
      action: ``"goal"`` (LBGP/HC: a goal for the optimiser) or ``"velocity"`` (E2E).
      goal_controller: ``"planner"`` (the trajectory optimiser) or ``"pursuit"``
        (a proportional controller towards the goal; cheap, no obstacle avoidance).
      goal_scale: m per unit goal action (5 m).
      reward_variant: ``"thesis"`` (§3.2.2.2) or ``"code"`` (the published code, reward.py).
      collision_dist: footprint contact distance for the code variant, m.
      target_distance, band_distance, band_angle_deg: the band (|d - 1.5| < 0.5 m, |alpha| < 25°) of
        :func:`jaxfollow.follow.world.reward.in_band` (metric and code-variant bonus); ``target_distance`` is
        also the goal of the first plan.
      noise_pos, noise_heading, noise_vel: observation noise std (m, rad, m/s & rad/s), follow-notes.md.
      noise_on_robot: add the noise to the robot's odometry too.
      noise_joints: std of per-joint, per-axis Gaussian jitter on the observed body joints, m
        (a pose estimator's noise, thesis §3.3.1; only scenarios with a body).
      drop_joints: probability per step that the body observation is dropped (the previous
        observed frame is repeated, as a tracker holds its last detection).
      faults: the person tracker's faults (:class:`~jaxfollow.follow.world.faults.Faults`: lost
        frames in bursts, jitter, latency, identity jumps; a dict of its fields is taken).
      robot: :class:`RobotParams` of the simulated robot.
      planner: planner settings (a dict of :class:`~jaxfollow.follow.planner.PlannerParams`
        fields or a ``PlannerParams``); velocity/acceleration limits default to ``robot``'s.
      motion: person model for generated episodes: a name in ``MOTIONS`` or 4 level probabilities.
      straight_speed: speed range of the straight model, m/s.
      spawn_distance: robot spawn distance range for generated episodes, m (§3.2.2.4).
    """

    dt: float = CONTROL_DT
    episode_steps: int = 80
    action: str = "goal"
    goal_controller: str = "planner"
    goal_scale: float = GOAL_SCALE
    reward_variant: str = "thesis"
    collision_dist: float = 0.45
    target_distance: float = 1.5
    band_distance: float = 0.5
    band_angle_deg: float = 25.0
    noise_pos: float = 0.1
    noise_heading: float = 0.2
    noise_vel: float = 0.1
    noise_on_robot: bool = False
    noise_joints: float = 0.0
    drop_joints: float = 0.0
    faults: Faults = dataclasses.field(default_factory=Faults)
    robot: RobotParams = dataclasses.field(default_factory=RobotParams)
    planner: Any = None
    motion: Any = "mixture"
    straight_speed: tuple = (0.2, 1.0)
    spawn_distance: tuple = (1.0, 2.5)

    def __post_init__(self):
        if not isinstance(self.faults, Faults):
            object.__setattr__(self, "faults", Faults.from_dict(self.faults))
        if isinstance(self.planner, dict):  # hashable, so the config can be a static jit argument
            object.__setattr__(self, "planner", tuple(sorted(
                (k, tuple(v) if isinstance(v, list) else v) for k, v in self.planner.items())))
        if self.action not in ("goal", "velocity"):
            raise ValueError(f"EnvConfig.action must be 'goal' or 'velocity', got {self.action!r}")
        if self.goal_controller not in ("planner", "pursuit"):
            raise ValueError(f"EnvConfig.goal_controller must be 'planner' or 'pursuit', got {self.goal_controller!r}")
        if self.reward_variant not in ("thesis", "code"):
            raise ValueError(f"EnvConfig.reward_variant must be 'thesis' or 'code', got {self.reward_variant!r}")
        if not self.dt > 0 or int(self.episode_steps) < 1:
            raise ValueError(f"EnvConfig: need dt > 0 and episode_steps >= 1, got {self.dt}, {self.episode_steps}")
        if not (self.noise_joints >= 0 and 0 <= self.drop_joints < 1):
            raise ValueError(f"EnvConfig: need noise_joints >= 0 m and 0 <= drop_joints < 1, got "
                             f"{self.noise_joints}, {self.drop_joints}")
        if isinstance(self.motion, str) and self.motion not in MOTIONS:
            raise ValueError(f"EnvConfig.motion: unknown {self.motion!r}; known: {sorted(MOTIONS)} or 4 probabilities")
        if not isinstance(self.motion, str) and len(tuple(self.motion)) != 4:
            raise ValueError(f"EnvConfig.motion must be a name or 4 level probabilities, got {self.motion!r}")

    @classmethod
    def from_dict(cls, d: dict | None) -> "EnvConfig":
        """From a (YAML-style) dict; ``robot`` may be a dict (``preset: thesis`` allowed)."""
        if d is None:
            return cls()
        if isinstance(d, EnvConfig):
            return d
        d = dict(d)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"EnvConfig: unknown keys {sorted(unknown)}; known: {sorted(names)}")
        if "robot" in d:
            d["robot"] = RobotParams.from_dict(d["robot"])
        for k in ("straight_speed", "spawn_distance"):
            if k in d:
                d[k] = tuple(float(x) for x in d[k])
        if "motion" in d and not isinstance(d["motion"], str):
            d["motion"] = tuple(float(x) for x in d["motion"])
        if "episode_steps" in d:
            d["episode_steps"] = int(d["episode_steps"])
        return cls(**d)

    def replace(self, **kw) -> "EnvConfig":
        return dataclasses.replace(self, **kw)

    @property
    def noisy_obs(self) -> bool:
        return not (self.noise_pos == 0.0 and self.noise_heading == 0.0 and self.noise_vel == 0.0)

    @property
    def noisy_body(self) -> bool:
        return not (self.noise_joints == 0.0 and self.drop_joints == 0.0)

    @property
    def noisy_robot(self) -> bool:
        v = self.robot.vel_noise
        return not (isinstance(v, (int, float)) and v == 0.0)

    def level_probs(self) -> np.ndarray:
        p = np.asarray(MOTIONS[self.motion] if isinstance(self.motion, str) else self.motion, np.float32)
        return p / p.sum()

    def planner_params(self):
        """The :class:`PlannerParams` used in goal mode (limits from ``robot`` unless given)."""

        if isinstance(self.planner, planner_lib.PlannerParams):
            return self.planner
        d = dict(self.planner or ())
        given = planner_lib.PlannerParams.from_dict(d)  # validates the keys
        overrides = {k: getattr(given, k) for k in d}
        overrides.setdefault("cmd_dt", self.dt)
        return planner_lib.PlannerParams.for_robot(self.robot, **overrides)


@struct.dataclass
class StepMetrics:
    """Per-step metrics from the true states (scalars per episode).

    Attributes: distance (m), angle (deg, person-robot angle alpha), in_band,
    collision (d < 0.5 m), lost (d > 5 m), truncated (episode or scenario end), cmd ``(2,)``.
    """

    distance: jax.Array
    angle: jax.Array
    in_band: jax.Array
    collision: jax.Array
    lost: jax.Array
    truncated: jax.Array
    cmd: jax.Array


@struct.dataclass
class WorldState:
    """Single-episode world state.

    Attributes:
      robot: :class:`RobotState` (true).
      plan: the optimiser's warm start (a ``Plan``) in goal/planner mode, else ``()``.
      scenario: the episode's :class:`Scenario` (person table, body, start).
      t: ``()`` int32 control steps since reset.
      hist: ``(HISTORY, 10)`` measured world states, newest first (obs.py).
      track: the tracker's :class:`~jaxfollow.follow.world.faults.TrackState` with
        ``config.faults`` active, else ``()``.
      key: PRNG key for the noise.
      obs: the current :class:`Observation`.
      reward: ``()`` float32 reward of the last step (0 after reset).
      done: ``()`` float32 1.0 when the episode has ended.
      metrics: :class:`StepMetrics` of the current state.
    """

    robot: RobotState
    plan: Any
    scenario: Scenario
    t: jax.Array
    hist: jax.Array
    track: Any
    key: jax.Array
    obs: Observation
    reward: jax.Array
    done: jax.Array
    metrics: StepMetrics

    @property
    def person(self) -> jax.Array:
        """``(5,)`` true person state ``[x, y, heading, v, w]`` now."""
        return self.scenario.person[self.t]


# ----------------------------------------------------------------------------- helpers

def _metrics(robot_pose, person, config: EnvConfig, t, length, cmd):
    d = jnp.sqrt(jnp.sum((robot_pose[:2] - person[:2]) ** 2))
    alpha = jnp.rad2deg(person_robot_angle(robot_pose[:2], person[:3]))
    band = reward_lib.in_band(d, alpha, config)
    trunc = (t >= length) | (t >= config.episode_steps)
    return StepMetrics(
        distance=d,
        angle=alpha,
        in_band=band.astype(jnp.float32),
        collision=(d < reward_lib.TOO_CLOSE).astype(jnp.float32),
        lost=(d > reward_lib.TOO_FAR).astype(jnp.float32),
        truncated=trunc.astype(jnp.float32),
        cmd=cmd,
    )


def _observation(hist, robot: RobotState, scenario: Scenario, t, config: EnvConfig, prev: Observation | None = None,
                 key: jax.Array | None = None, tracked=None) -> Observation:
    """The observation; ``tracked``: ``(joints (17, 3), lost (), age ())`` of the faulty tracker, or None."""
    age = jnp.zeros((), jnp.float32) if tracked is None else tracked[2]
    lost = jnp.zeros((), jnp.float32) if tracked is None else tracked[1].astype(jnp.float32)
    if scenario.joints.shape[0] == 1:  # no body: static zeros, handed on unchanged (no per-step copy in a scan)
        joints = scenario.joints[0] if prev is None else prev.person_joints
    else:
        joints = scenario.joints[jnp.minimum(t, scenario.joints.shape[0] - 1)] if tracked is None else tracked[0]
        if key is not None:  # config.noisy_body: the pose estimator's jitter and dropped frames
            k_n, k_d = jax.random.split(key)
            if config.noise_joints > 0:
                joints = joints + config.noise_joints * jax.random.normal(k_n, joints.shape, joints.dtype)
            if config.drop_joints > 0 and prev is not None:
                joints = jnp.where(jax.random.uniform(k_d, ()) < config.drop_joints, prev.person_joints, joints)
        if tracked is not None and prev is not None:
            joints = jnp.where(tracked[1], prev.person_joints, joints)
    return Observation(
        vector=history_vector(hist),
        robot_pose=hist[0, 0:3],
        robot_vel=hist[0, 3:5],
        person_xy=hist[0, 5:7],
        person_heading=hist[0, 7],
        person_joints=joints,
        t=t.astype(jnp.float32) * config.dt,
        person_age=age,
        person_lost=lost,
    )


def _measure(key, robot: RobotState, person, config: EnvConfig):
    r = jnp.concatenate([robot.pose, robot.vel])
    if config.noisy_obs:
        return measure(key, r, person, config.noise_pos, config.noise_heading, config.noise_vel, config.noise_on_robot)
    return jnp.concatenate([r, person]).astype(jnp.float32)


# ----------------------------------------------------------------------------- reset / step

def _tracker_scale(scenario: Scenario):
    """The episode's scale of the fault levels (``Scenario.tracker``), or None (the config's levels)."""
    return None if isinstance(scenario.tracker, tuple) else scenario.tracker


def _tracker_key(scenario: Scenario, after: jax.Array, before: jax.Array) -> jax.Array:
    """The episode's key after the tracker's draws: ``after`` (the split that made them), or ``before`` for
    an episode whose ``Scenario.tracker`` scale is 0, so that a perfect tracker leaves every other draw as
    it is without faults."""
    scale = _tracker_scale(scenario)
    if scale is None:
        return after
    return jax.lax.select(jnp.asarray(scale) > 0, after, before)  # raw or typed keys alike


def reset(key: jax.Array, scenario: Scenario, config: EnvConfig) -> WorldState:
    """Start an episode of ``scenario`` (single, unbatched); the robot at its relative start pose."""
    key, k_obs = jax.random.split(key)
    k_body = None
    if config.noisy_body:
        key, k_body = jax.random.split(key)
    person0 = scenario.person[0]
    pose = from_relative(scenario.robot_start, person0[:3])
    robot = robot_init(pose, config.robot)
    t = jnp.zeros((), jnp.int32)
    track, tracked, seen = (), None, person0
    if config.faults.active:  # the first detection is fresh (no burst yet), with jitter and jumps
        k_next, k_tr, k_f = jax.random.split(key, 3)
        key = _tracker_key(scenario, k_next, key)
        first = dataclasses.replace(config.faults, drop=0.0)
        track, seen, joints, _ = track_step(k_f, track_init(k_tr, config.faults, config.dt, _tracker_scale(scenario)),
                                            scenario.person, scenario.joints, t, config.dt, first)
        tracked = (joints, jnp.asarray(False), track.age + track.levels[2] * config.dt)
    row = _measure(k_obs, robot, seen, config)
    hist = jnp.broadcast_to(row, (HISTORY, row.shape[0]))
    obs = _observation(hist, robot, scenario, t, config, key=k_body, tracked=tracked)
    plan = controller.init_plan(obs, config)
    metrics = _metrics(robot.pose, person0, config, t, scenario.length, jnp.zeros(2, jnp.float32))
    return WorldState(
        robot=robot, plan=plan, scenario=scenario, t=t, hist=hist, track=track, key=key, obs=obs,
        reward=jnp.zeros((), jnp.float32), done=jnp.zeros((), jnp.float32), metrics=metrics,
    )


def command(state: WorldState, action, config: EnvConfig, person_pred=None, goal_heading=None):
    """The velocity command ``(2,)`` for ``action`` and the new plan: :func:`jaxfollow.follow.world.controller.command`.

    ``action``: ``(2,)`` or a :class:`~jaxfollow.follow.world.actions.GoalAction`
    (its ``person_pred`` and ``heading`` are used, as :func:`step` does).
    ``person_pred``: optional ``(H, 2)`` predicted person positions (world, m)
    at ``k * ref_dt`` s ahead, ``k = 1..H``, for the trajectory optimiser
    instead of its constant-velocity prediction; ignored outside goal/planner mode;
    not together with a ``GoalAction`` that has one.
    ``goal_heading``: optional ``()`` goal heading, world, rad (else the ``GoalAction``'s, else the
    observed person heading).
    """
    if isinstance(action, GoalAction) and goal_heading is None:
        goal_heading = action.heading
    action, person_pred = split_action(action, person_pred)
    return controller.command(state.plan, state.obs, state.hist[0, 8], action, config, person_pred, goal_heading)


def step(state: WorldState, action, config: EnvConfig, person_pred=None) -> WorldState:
    """One control step (single episode).

    Args:
      state: the current :class:`WorldState`.
      action: ``(2,)`` in [-1, 1] (goal or velocity, ``config.action``), or a
        :class:`~jaxfollow.follow.world.actions.GoalAction` whose ``person_pred``
        (and ``heading``, when set) the optimiser uses (the policy protocol, ``follow.policies``).
      config: the :class:`EnvConfig`.
      person_pred: optional ``(H, 2)`` person prediction for the optimiser
        (:func:`command`); not together with a ``GoalAction`` that has one.
    """
    cmd, plan = command(state, action, config, person_pred)
    if config.noisy_obs or config.noisy_robot:
        # = jax.random.split(state.key, 3), computing only the keys that are used (obs.split_key)
        if config.noisy_robot:
            key, k_robot, k_obs = split_key(state.key, 3)
        else:
            (key, k_obs), k_robot = split_key(state.key, 3, (0, 2)), None
    else:
        key = k_robot = k_obs = state.key
    k_body = None
    if config.noisy_body:
        key, k_body = jax.random.split(key)
    robot = robot_step(state.robot, cmd, config.dt, config.robot, k_robot if config.noisy_robot else None)
    t = state.t + 1
    T = state.scenario.person.shape[0] - 1
    person = state.scenario.person[jnp.minimum(t, T)]
    track, tracked, seen = state.track, None, person
    if config.faults.active:
        k_next, k_f = jax.random.split(key)
        key = _tracker_key(state.scenario, k_next, key)
        track, seen, joints, lost = track_step(k_f, state.track, state.scenario.person, state.scenario.joints,
                                               t, config.dt, config.faults)
        tracked = (joints, lost, track.age + track.levels[2] * config.dt)  # lost time + latency
    row = _measure(k_obs, robot, seen, config)
    if tracked is not None:  # no fresh detection: the tracker repeats its last one
        row = jnp.where(tracked[1], jnp.concatenate([row[:5], state.hist[0, 5:]]), row)
    m = _metrics(robot.pose, person, config, t, state.scenario.length, cmd)
    r, term = reward_lib.reward_and_done(m.distance, m.angle, config.reward_variant, config.collision_dist, config)
    done = term | (m.truncated > 0)
    hist = push_history(state.hist, row)
    obs = _observation(hist, robot, state.scenario, t, config, prev=state.obs, key=k_body, tracked=tracked)
    return WorldState(
        robot=robot, plan=plan, scenario=state.scenario, t=t, hist=hist, track=track, key=key, obs=obs,
        reward=r, done=done.astype(jnp.float32), metrics=m,
    )


# ----------------------------------------------------------------------------- generated episodes

def sample_scenario(key: jax.Array, config: EnvConfig, library: dict | None = None) -> Scenario:
    """A random training episode (§3.2.2.4): person from ``config.motion``, robot spawned
    1–2.5 m away at a uniformly random angle and heading."""
    library = humans.drawn_path_library() if library is None else library
    kp, kd, ka, kh = jax.random.split(key, 4)
    T = int(config.episode_steps)
    person = humans.sample_person(kp, config.level_probs(), T, config.dt, library, config.straight_speed)
    d = jax.random.uniform(kd, (), minval=config.spawn_distance[0], maxval=config.spawn_distance[1])
    a = jax.random.uniform(ka, (), minval=-jnp.pi, maxval=jnp.pi)
    h = jax.random.uniform(kh, (), minval=-jnp.pi, maxval=jnp.pi)
    start = jnp.stack([d * jnp.cos(a), d * jnp.sin(a), h])

    return Scenario(
        person=person,
        joints=jnp.zeros((1, skeleton.NUM_JOINTS, 3), jnp.float32),
        robot_start=start,
        length=jnp.asarray(T, jnp.int32),
    )


# ----------------------------------------------------------------------------- batches

def reset_batch(keys: jax.Array, scenarios: Scenario, config: EnvConfig) -> WorldState:
    """vmapped :func:`reset`: ``keys`` ``(B, ...)``, ``scenarios`` batched ``(B, ...)``."""
    return jax.vmap(lambda k, s: reset(k, s, config))(keys, scenarios)


def step_batch(state: WorldState, actions, config: EnvConfig, person_pred=None) -> WorldState:
    """vmapped :func:`step`: ``actions`` ``(B, 2)`` (or a batched ``GoalAction``); ``person_pred`` ``(B, H, 2)`` or None."""
    if person_pred is None:
        return jax.vmap(lambda s, a: step(s, a, config))(state, actions)
    return jax.vmap(lambda s, a, pp: step(s, a, config, pp))(state, actions, person_pred)


def batch_sharding():
    """``NamedSharding`` over a 1-D mesh of all devices, splitting the leading (batch) axis."""
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    mesh = Mesh(np.array(jax.devices()), ("batch",))
    return NamedSharding(mesh, PartitionSpec("batch"))


def _cpu_cores() -> int:
    """CPU cores this process may run on (what XLA:CPU sizes its thread pool by when ``NPROC`` is unset)."""
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def host_device_env(n: int, env: dict | None = None) -> dict:
    """Environment variables for a process that runs ``n`` fake CPU devices; set them before jax starts.

    ``XLA_FLAGS`` gets ``--xla_force_host_platform_device_count=n`` and
    ``NPROC`` (read by XLA:CPU when it creates its intra-op thread pool, else
    the core count) becomes at least ``max(cores, n) + n``.  Why: jaxlib
    0.10's batched LAPACK kernels (the Cholesky of the goal-mode optimiser's
    Levenberg-Marquardt step, ``lapack_spotrf_ffi``) split a large enough
    batch of matrices into chunks on that same pool and block their thread
    until the chunks are done.  With one pool thread per core and
    ``n >= cores`` devices, every device's program can sit in such a wait at
    once and nothing is left to run the chunks: the sharded goal-mode step
    deadlocks (0 % CPU, seen with 2 devices on 2 cores from 32 episodes per
    device).  ``n`` extra threads keep one free per device.

    Args:
      n: number of CPU devices (>= 1).
      env: the environment to extend (default: a copy of ``os.environ``); not modified.

    Returns:
      a new ``dict`` (the environment for ``subprocess`` or to ``os.environ.update`` before ``import jax``).
    """
    import os

    n = int(n)
    if n < 1:
        raise ValueError(f"host_device_env: need n >= 1 devices, got {n}")
    out = dict(os.environ if env is None else env)
    out["XLA_FLAGS"] = (out.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={n}").strip()
    want = max(_cpu_cores(), n) + n
    try:
        have = int(out.get("NPROC", "0"))
    except ValueError:
        have = 0
    out["NPROC"] = str(max(have, want))
    return out


def cpu_pool_too_small(n_devices: int | None = None) -> bool:
    """Whether ``n_devices`` CPU devices (default: jax's) can deadlock in batched LAPACK calls (:func:`host_device_env`).

    True for several CPU devices and an XLA:CPU pool (``NPROC``, else the core
    count) of no more threads than devices.  Reads the environment as it is
    now; XLA read it when jax's CPU backend started.
    """
    import os

    devs = jax.devices()
    n = len(devs) if n_devices is None else int(n_devices)
    if n < 2 or devs[0].platform != "cpu":
        return False
    try:
        pool = int(os.environ["NPROC"])
    except (KeyError, ValueError):
        pool = _cpu_cores()
    return pool <= n


def shard(tree):
    """Place a batched pytree (leading axis divisible by the device count) over all devices.

    Warns when the devices are CPU devices with too small a thread pool for
    the goal-mode optimiser (:func:`cpu_pool_too_small`): its batched Cholesky
    can then deadlock; start the process with :func:`host_device_env`.
    """
    n = len(jax.devices())
    leaves = jax.tree_util.tree_leaves(tree)
    for x in leaves:
        if getattr(x, "ndim", 0) == 0 or x.shape[0] % n:
            raise ValueError(f"shard: every leaf needs a leading batch axis divisible by {n} devices, got {getattr(x, 'shape', None)}")
    if cpu_pool_too_small(n):
        import warnings

        warnings.warn(
            f"shard: {n} CPU devices on an XLA:CPU pool of <= {n} threads: a goal-mode step (the optimiser's "
            "batched LAPACK Cholesky) can deadlock; start the process with world.host_device_env(n) "
            "(NPROC >= cores + devices)", RuntimeWarning, stacklevel=2)
    return jax.device_put(tree, batch_sharding())
