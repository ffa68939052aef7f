"""The follow-ahead world behind brax's ``Env`` interface (thesis §3.2.2.3; DESIGN.md).

``FollowAheadEnv`` implements ``brax.envs.base.Env``: ``reset(rng) -> State``
and ``step(State, action) -> State`` for one episode, so brax's wrappers
(``brax.envs.wrappers.training.wrap``: vmap, episode, auto-reset) and trainers
work with it.  ``State.obs`` is the scaled observation vector ``(100,)``; the
full :class:`~jaxfollow.follow.world.obs.Observation` (for hand-crafted policies) and
the whole world state are ``State.pipeline_state`` (a
:class:`~jaxfollow.follow.world.WorldState`; brax's auto-reset swaps it back
to the first state together with ``obs``).  ``State.metrics`` holds the
per-step metrics (distance, angle, in_band, collision, lost).

Actions: ``(2,)`` arrays (goal or velocity mode, ``config.action``) or a
:class:`~jaxfollow.follow.world.actions.GoalAction` carrying a policy's predicted
person path for the trajectory optimiser (the goal-mode layer,
:mod:`jaxfollow.follow.world.controller`).  ``follow.evaluate`` runs its
rollouts through :meth:`FollowAheadEnv.reset_to` and
:meth:`FollowAheadEnv.step`, so hand-made policies, evaluation and RL
training share this one step.
"""

from __future__ import annotations

import contextlib
import io

import jax
import jax.numpy as jnp

with contextlib.redirect_stdout(io.StringIO()):  # brax's mujoco import prints that the optional warp is absent
    from brax.envs.base import Env, State

from jaxfollow.follow import world
from jaxfollow.follow.world.humans import drawn_path_library
from jaxfollow.follow.world.obs import FRAME_FEATURES, HISTORY
from jaxfollow.follow.world.scenario import Scenario


class FollowAheadEnv(Env):
    """brax ``Env`` for following ahead of a walking person.

    Args:
      config: an :class:`~jaxfollow.follow.world.EnvConfig`, a dict, or ``None``.
      action: shortcut for ``config.action`` (``"goal"`` or ``"velocity"``).
      scenarios: optional batched :class:`Scenario` (``scenarios.stack``) or a
        single one; ``reset`` then draws one of them (uniformly by the key)
        instead of generating a person with ``config.motion``.
      **overrides: further :class:`EnvConfig` fields.
    """

    def __init__(self, config=None, action: str | None = None, scenarios: Scenario | None = None, **overrides):
        cfg = world.EnvConfig.from_dict(config)
        if action is not None:
            overrides["action"] = action
        if overrides:
            cfg = world.EnvConfig.from_dict({**{f: getattr(cfg, f) for f in cfg.__dataclass_fields__}, **overrides})
        self.config = cfg
        if scenarios is not None and scenarios.person.ndim == 2:
            scenarios = jax.tree_util.tree_map(lambda x: x[None], scenarios)
        self.scenarios = scenarios
        self._library_arrays = None

    @property
    def _library(self) -> dict:
        """The drawn-path library of the generated episodes (built on first use)."""
        if self._library_arrays is None:
            self._library_arrays = {k: jnp.asarray(v) for k, v in drawn_path_library().items()}
        return self._library_arrays

    # -- brax interface ---------------------------------------------------------------
    def reset(self, rng: jax.Array) -> State:
        k_sc, k_world = jax.random.split(rng)
        if self.scenarios is None:
            sc = world.sample_scenario(k_sc, self.config, self._library)
        else:
            n = self.scenarios.person.shape[0]
            i = jax.random.randint(k_sc, (), 0, n)
            sc = jax.tree_util.tree_map(lambda x: x[i], self.scenarios)
        return self.reset_to(k_world, sc)

    def reset_to(self, rng: jax.Array, scenario: Scenario) -> State:
        """Start an episode of the given (single) ``scenario``; ``rng`` keys the observation noise.

        :meth:`reset` draws the scenario and calls this; ``follow.evaluate``
        calls it for each of its settings.
        """
        ws = world.reset(rng, scenario, self.config)
        return State(
            pipeline_state=ws,
            obs=ws.obs.vector,
            reward=ws.reward,
            done=ws.done,
            metrics=self._brax_metrics(ws),
            info={"truncation": jnp.zeros((), jnp.float32)},
        )

    def step(self, state: State, action) -> State:
        """One control step: ``action`` ``(2,)`` or a :class:`~jaxfollow.follow.world.actions.GoalAction` (module docstring)."""
        ws = world.step(state.pipeline_state, action, self.config)
        info = dict(state.info)
        info["truncation"] = ws.metrics.truncated * (1.0 - _terminated(ws))
        return state.replace(
            pipeline_state=ws, obs=ws.obs.vector, reward=ws.reward, done=ws.done,
            metrics=self._brax_metrics(ws), info=info,
        )

    @property
    def observation_size(self) -> int:
        return HISTORY * FRAME_FEATURES

    @property
    def action_size(self) -> int:
        return 2

    @property
    def backend(self) -> str:
        return "jax"

    # -- helpers -----------------------------------------------------------------------
    @staticmethod
    def _brax_metrics(ws) -> dict:
        m = ws.metrics
        return {"distance": m.distance, "angle": m.angle, "in_band": m.in_band, "collision": m.collision, "lost": m.lost}

    def observation(self, state: State):
        """The full :class:`Observation` of a (possibly batched) brax ``State``."""
        return state.pipeline_state.obs


def _terminated(ws) -> jax.Array:
    """1.0 where the episode ended by the reward's termination rule (not by time)."""
    return ((ws.done > 0) & (ws.metrics.truncated == 0)).astype(jnp.float32)
