"""The threshold curriculum of the D4PG trainer (jaxfollow.rl.train.Trainer._next_level) on hand-set returns."""

from types import SimpleNamespace

import jax.numpy as jnp
import pytest

from jaxfollow.rl import make_train
from jaxfollow.rl.config import TrainConfig


@pytest.fixture(scope="module")
def trainer():
    cfg = TrainConfig(env={"episode_steps": 20, "goal_controller": "pursuit"}, num_envs=4, hidden=(8,),
                      batch_size=8, min_replay=8, buffer_size=64,
                      curriculum={"mode": "threshold", "thresholds": [10.0, 20.0, 30.0]})
    t = make_train(cfg)
    assert t.levels.shape[0] == 4  # the default four levels
    return t


@pytest.mark.parametrize("level, ret, expect", [
    (0, 9.99, 0),    # under thresholds[0] = 10: stays
    (0, 10.0, 1),    # reaching it advances
    (0, 25.0, 1),    # one level an iteration, however high the return
    (1, 15.0, 1),    # level 1 needs 20
    (1, 20.5, 2),
    (2, 31.0, 3),
    (3, 1e6, 3),     # the last level has no threshold
    (2, float("nan"), 2),  # no exploiting episode ended: no step
])
def test_threshold_curriculum_advances_when_the_return_reaches_the_threshold(trainer, level, ret, expect):
    rs = SimpleNamespace(level=jnp.int32(level), episodes=jnp.float32(0.0))
    assert int(trainer._next_level(rs, jnp.float32(ret))) == expect
