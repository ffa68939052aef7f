"""Follow-ahead world, scenarios, evaluation and policies (thesis §3.2).

``FollowAheadEnv`` (brax ``Env``), ``evaluate`` and ``scenarios`` are the
entry points; the modules: ``robot`` (diff-drive dynamics), ``obs``
(relative coordinates and observations), ``actions``, ``humans`` (person
motion models), ``reward``, ``world`` (pure reset/step), ``env``,
``scenarios``, ``evaluation``; the optimiser, EKF and policies are
``planner``, ``ekf`` and ``policies``.
"""

from jaxfollow.follow import actions, humans, obs, reward, robot, scenarios, world
from jaxfollow.follow.env import FollowAheadEnv
from jaxfollow.follow.evaluation import evaluate
from jaxfollow.follow.world import EnvConfig

__all__ = [
    "FollowAheadEnv", "EnvConfig", "evaluate", "scenarios",
    "actions", "humans", "obs", "reward", "robot", "world", "env", "evaluation",
]

from jaxfollow.follow import env, evaluation  # noqa: E402
