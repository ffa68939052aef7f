"""Person-tracker faults of the follow-ahead world: lost frames, jitter, latency and identity jumps.

A robot sees the person through a tracker (a depth camera's body tracker, a
leg detector) that fails in four ways, each a :class:`Faults` setting
(``EnvConfig.faults``, ``follow.evaluate(faults=...)``):

* ``drop`` — the share of control steps with no fresh detection, lost in
  bursts of 1 to ``max_burst`` s (occlusion), at least one fresh step apart
  (:func:`_burst`: the start probability makes ``drop`` the long-run share; at
  most ``L / (L + 1)`` for a mean burst of ``L`` steps).  While lost, the observation repeats the last detection (the
  person's measured state and body, as trackers hold their last output),
  ``Observation.person_lost`` is 1 and ``Observation.person_age`` grows by
  the seconds since the last fresh one.
* ``jitter`` — Gaussian noise of this std, m, on the tracked position and on
  every body joint (on top of ``EnvConfig.noise_pos`` / ``noise_joints``).
* ``delay`` — latency, s: the detection at step ``t`` shows the person as
  they were ``round(delay / dt)`` steps before; ``Observation.person_age`` includes it
  (a tracker's time stamp).
* ``jump`` — the share of steps on which the track has leapt to a nearby
  pedestrian: bursts of 1 to 3 steps (as ``drop``'s), during which the tracked position (and
  body) is offset by 0.6–1.2 m in a random direction drawn at the burst's start.

With ``randomize`` every episode draws its own levels uniformly between 0
and the given ones (for training: :mod:`jaxfollow.rl`); the levels then live
in the episode's :class:`TrackState`.  Reward, termination and metrics always
use the true states.  All zero (the default): no state, no draws, the
world's compiled step is unchanged.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

__all__ = ["Faults", "TrackState", "track_init", "track_step", "JUMP_STEPS", "JUMP_RANGE_M"]

JUMP_STEPS = 3              # longest identity jump, control steps
JUMP_RANGE_M = (0.6, 1.2)   # how far the track leaps to the other pedestrian, m


@dataclasses.dataclass(frozen=True)
class Faults:
    """Tracker fault levels (module docstring); static, part of :class:`~jaxfollow.follow.world.EnvConfig`.

    Attributes:
      drop: share of steps without a fresh detection, in [0, 1).
      jitter: position / joint noise std, m.
      delay: tracker latency, s.
      jump: share of steps on a nearby pedestrian, in [0, 1).
      max_burst: longest run of lost steps, s.
      randomize: each episode draws its levels uniformly in [0, level].
    """

    drop: float = 0.0
    jitter: float = 0.0
    delay: float = 0.0
    jump: float = 0.0
    max_burst: float = 1.0
    randomize: bool = False

    def __post_init__(self):
        if not (0.0 <= self.drop < 1.0 and 0.0 <= self.jump < 1.0):
            raise ValueError(f"faults: drop and jump are shares of steps in [0, 1), got {self.drop}, {self.jump}")
        if not (self.jitter >= 0.0 and self.delay >= 0.0 and self.max_burst > 0.0):
            raise ValueError(f"faults: need jitter >= 0 m, delay >= 0 s and max_burst > 0 s, got "
                             f"{self.jitter}, {self.delay}, {self.max_burst}")

    @classmethod
    def from_dict(cls, d) -> "Faults":
        """From ``None``, a :class:`Faults` or a dict with the attribute names (unknown keys are an error)."""
        if d is None:
            return cls()
        if isinstance(d, Faults):
            return d
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"faults: unknown keys {sorted(unknown)}; known: {sorted(names)}")
        return cls(**{k: (bool(v) if k == "randomize" else float(v)) for k, v in d.items()})

    @property
    def active(self) -> bool:
        return bool(self.drop or self.jitter or self.delay or self.jump)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


@struct.dataclass
class TrackState:
    """One episode's tracker state.

    Attributes:
      levels: ``(4,)`` float32 ``[drop share, jitter m, delay steps, jump share]`` of this episode.
      drop_left: ``()`` int32 lost steps still to come in the current burst (-1: the step after one,
        :func:`_burst`).
      jump_left: ``()`` int32 steps still to come on the other pedestrian (the same counter).
      offset: ``(2,)`` the current jump's offset, m.
      age: ``()`` seconds since the last fresh detection (0 when fresh; latency not included).
    """

    levels: jax.Array
    drop_left: jax.Array
    jump_left: jax.Array
    offset: jax.Array
    age: jax.Array


def track_init(key: jax.Array, faults: Faults, dt: float, scale=None) -> TrackState:
    """The tracker at reset: fresh, no burst; the episode's levels (drawn with ``randomize``), times
    ``scale`` (``()``, traced) when given (``Scenario.tracker``)."""
    base = jnp.array([faults.drop, faults.jitter, faults.delay / dt, faults.jump], jnp.float32)
    if faults.randomize:
        base = base * jax.random.uniform(key, (4,))
    if scale is not None:
        base = base * jnp.asarray(scale, jnp.float32)
    levels = base.at[2].set(jnp.round(base[2]))
    z = jnp.zeros((), jnp.int32)
    return TrackState(levels=levels, drop_left=z, jump_left=z, offset=jnp.zeros(2, jnp.float32),
                      age=jnp.zeros((), jnp.float32))


def _burst(key, left, share, max_steps: int):
    """``(on, left)``: whether this step is in a burst and the new burst counter.

    ``left``: steps of the current burst still to come (> 0), 0 outside a burst, -1 on the step
    right after one (never lost: bursts are apart).  A burst of 1..``max_steps`` steps starts with
    probability ``q = f / (L (1 - f))`` outside (``f`` the share, ``L`` the mean length; each burst
    then spans ``L`` steps of every ``L + 1 + (1 - q) / q``, so ``f`` is the long-run share).
    """
    k_start, k_len = jax.random.split(key)
    mean_len = 0.5 * (1.0 + max_steps)
    q = jnp.minimum(share / (mean_len * (1.0 - share)), 1.0)
    start = (left == 0) & (jax.random.uniform(k_start, ()) < q)
    length = jax.random.randint(k_len, (), 1, max_steps + 1)
    on = (left > 0) | start
    rest = jnp.where(left > 0, left - 1, length - 1)
    return on, jnp.where(on, jnp.where(rest == 0, -1, rest), 0).astype(jnp.int32)


def track_step(key: jax.Array, tr: TrackState, person_table: jax.Array, joints_table: jax.Array, t, dt: float,
               faults: Faults):
    """What the tracker reports at step ``t``.

    Args:
      key: PRNG key.
      tr: the :class:`TrackState` before this step.
      person_table: ``(T + 1, 5)`` true person states (the scenario's table).
      joints_table: ``(T + 1, 17, 3)`` or ``(1, 17, 3)`` (no body) true joints, m.
      t: ``()`` int32 step index.
      dt: control step, s.
      faults: the static :class:`Faults` (which draws exist).

    Returns:
      ``(tr, person (5,), joints (17, 3), lost ())``: the new state, the tracked person state and body
      before the measurement noise (delayed, jumped, jittered), and whether the step has no fresh
      detection (the caller then repeats the last one).
    """
    k_drop, k_jump, k_dir, k_pos, k_joint = jax.random.split(key, 5)
    lv = tr.levels
    last = person_table.shape[0] - 1
    idx = jnp.clip(t - lv[2].astype(jnp.int32), 0, last)
    person = person_table[idx]
    joints = joints_table[jnp.minimum(idx, joints_table.shape[0] - 1)]
    has_body = joints_table.shape[0] > 1
    lost, drop_left = jnp.asarray(False), tr.drop_left
    if faults.drop:
        max_steps = max(1, int(round(faults.max_burst / dt)))
        lost, drop_left = _burst(k_drop, tr.drop_left, lv[0], max_steps)
    jump_left, offset = tr.jump_left, tr.offset
    if faults.jump:
        on, jump_left = _burst(k_jump, tr.jump_left, lv[3], JUMP_STEPS)
        k_r, k_a = jax.random.split(k_dir)
        r = jax.random.uniform(k_r, (), minval=JUMP_RANGE_M[0], maxval=JUMP_RANGE_M[1])
        a = jax.random.uniform(k_a, (), minval=-jnp.pi, maxval=jnp.pi)
        fresh = on & (tr.jump_left <= 0)  # a new jump: a new pedestrian
        offset = jnp.where(fresh, r * jnp.stack([jnp.cos(a), jnp.sin(a)]), offset)
        shift = jnp.where(on, offset, 0.0)
        person = person.at[:2].add(shift)
        if has_body:
            joints = joints.at[:, :2].add(shift)
    if faults.jitter:
        person = person.at[:2].add(lv[1] * jax.random.normal(k_pos, (2,)))
        if has_body:
            joints = joints + lv[1] * jax.random.normal(k_joint, joints.shape)
    age = jnp.where(lost, tr.age + dt, 0.0).astype(jnp.float32)
    tr = TrackState(levels=lv, drop_left=drop_left, jump_left=jump_left, offset=offset, age=age)
    return tr, person, joints, lost
