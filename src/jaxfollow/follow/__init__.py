"""Follow-ahead world, scenarios, policies and evaluation (thesis §3.2, §3.3).

Sub-packages, each importing only those above it in this list:

* ``geometry``, ``fastmath`` — angle wrapping, frames, fast sin/cos/atan2;
* ``world`` — the pure batched world (:func:`world.reset` / :func:`world.step`,
  :class:`EnvConfig`) with its parts ``robot`` (diff-drive dynamics), ``humans``
  (person motion models), ``obs`` (observations), ``reward`` (reward, in-band
  rule), ``actions`` (``GoalAction``), ``controller`` (goal -> command),
  ``scenario`` (the :class:`~world.scenario.Scenario` pytree) and ``env`` (the
  brax ``Env``, :class:`FollowAheadEnv`);
* ``planner`` — the differentiable trajectory optimiser (stands in for TEB);
* ``scenarios`` — the suites (one registry, ``scenarios.SUITES``), recorded
  paths, bodies for every person (``scenarios.bodies``) and real CMU walks
  (``scenarios.mocap``);
* ``policies`` — the policy seam, HC (EKF) and the heuristic, learned actors
  (``policies.learned``, :func:`load_policy`) and prediction-driven
  following (``policies.predictive``); one registry (``policies.resolve``);
* ``episodes`` — :func:`evaluate`: any policy on any suite, rolled out through the Env.
"""

from jaxfollow.follow import geometry, scenarios, world
from jaxfollow.follow.world import actions, controller, humans, obs, reward, robot
from jaxfollow.follow.scenarios import bodies
from jaxfollow.follow.world.env import FollowAheadEnv
from jaxfollow.follow.episodes import evaluate
from jaxfollow.follow.policies.learned import load_policy
from jaxfollow.follow.world import EnvConfig

__all__ = [
    "FollowAheadEnv", "EnvConfig", "evaluate", "load_policy", "scenarios",
    "actions", "bodies", "controller", "geometry", "humans", "obs", "reward", "robot", "world", "env", "episodes",
]

from jaxfollow.follow import episodes  # noqa: E402
from jaxfollow.follow.world import env
