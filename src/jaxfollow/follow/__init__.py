"""Follow-ahead world, scenarios, evaluation and policies (thesis §3.2).

``FollowAheadEnv`` (brax ``Env``), ``evaluate`` and ``scenarios`` are the
entry points; the modules: ``robot`` (diff-drive dynamics), ``geometry``
(angle wrapping and frames), ``obs`` (observations), ``actions`` (action
conventions, ``GoalAction``), ``controller`` (the goal-mode layer: action
-> velocity command), ``humans`` (person motion models), ``reward``
(reward and the in-band rule), ``world`` (pure reset/step), ``env`` (the
brax Env; ``evaluate`` runs through it), ``scenarios``, ``evaluation``;
the optimiser, EKF and policies are ``planner``, ``ekf`` and ``policies``;
``learned`` wraps trained actors (``jaxfollow.rl``) as policies (``load_policy``);
``bodies`` gives every person a full body (Table 3.5, sit-to-stand) and
``predictive`` is the prediction-driven policy of §3.3.1.
"""

from jaxfollow.follow import actions, bodies, controller, geometry, humans, obs, reward, robot, scenarios, world
from jaxfollow.follow.env import FollowAheadEnv
from jaxfollow.follow.evaluation import evaluate
from jaxfollow.follow.learned import load_policy
from jaxfollow.follow.world import EnvConfig

__all__ = [
    "FollowAheadEnv", "EnvConfig", "evaluate", "load_policy", "scenarios",
    "actions", "bodies", "controller", "geometry", "humans", "obs", "reward", "robot", "world", "env", "evaluation",
]

from jaxfollow.follow import env, evaluation  # noqa: E402
