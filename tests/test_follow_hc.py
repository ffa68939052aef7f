"""HC through the trajectory optimiser on a few Table 3.1 settings: ``follow.evaluate`` and ``FollowAheadEnv(action="goal")``.

One step path: ``evaluate`` runs its rollouts through the Env, so a hand-written
loop over ``FollowAheadEnv.reset_to`` / ``step`` with the same keys gives the
same episodes.  Short episodes (30 steps) keep the planner's compile and run small.
"""

import jax
import numpy as np
import pytest

from jaxfollow import follow
from jaxfollow.follow import policies, scenarios
from jaxfollow.follow.world.env import FollowAheadEnv

SETTINGS = ("straight_ahead", "turning_inside", "trajectory_one")
STEPS = 30
IN_BAND_FLOOR = {"straight_ahead": 0.8, "turning_inside": 0.5, "trajectory_one": 0.6}


@pytest.fixture(scope="module")
def suite():
    return {k: v for k, v in scenarios.table3_1(steps=STEPS).items() if k in SETTINGS}


@pytest.fixture(scope="module")
def hc_eval(suite):
    return follow.evaluate("hc", suite, n_episodes=1, seed=0, return_rollouts=True)


def test_hc_evaluate_keeps_clear_and_in_band(hc_eval):
    res, _ = hc_eval
    assert list(res) == list(SETTINGS)
    for k, m in res.items():
        assert m["collisions"] == 0.0 and m["lost"] == 0.0, (k, m)
        assert m["min_distance"] > 0.6, (k, m)
        assert m["in_band"] >= IN_BAND_FLOOR[k], (k, m["in_band"])
        assert m["steps"] == STEPS


def test_hc_through_the_env_equals_evaluate(suite, hc_eval):
    _, rolls = hc_eval
    env = FollowAheadEnv(action="goal")
    pol = policies.get_policy("hc")
    B = len(SETTINGS)
    # evaluate's keys: reset keys are the first B of split(k_reset, padded batch of 64)
    k_reset, _, _ = jax.random.split(jax.random.PRNGKey(0), 3)
    # the same 64 lanes as evaluate (the settings, then padding): lanes of another width round differently
    # (float32), and the closed loop grows that to centimetres in 30 steps
    keys = jax.random.split(k_reset, 64)
    batch = scenarios.stack([suite[k] for k in SETTINGS] + [suite[SETTINGS[-1]]] * (64 - B), STEPS)

    @jax.jit
    def run(keys, batch):
        st = jax.vmap(env.reset_to)(keys, batch)
        ps = jax.vmap(pol.init_state)(keys, st.pipeline_state.obs)

        def body(carry, _):
            st, ps = carry
            a, ps = jax.vmap(lambda s, o: pol.act(None, s, o, None))(ps, st.pipeline_state.obs)
            st = jax.vmap(env.step)(st, a)
            ws = st.pipeline_state
            return (st, ps), (ws.robot.pose, ws.plan.poses[:, 0], ws.done, st.metrics["collision"])

        return jax.lax.scan(body, (st, ps), None, length=STEPS)[1]

    poses, band_start, done, coll = run(keys, batch)
    poses, band_start = np.swapaxes(np.asarray(poses), 0, 1), np.swapaxes(np.asarray(band_start), 0, 1)  # (B, STEPS, 3)
    assert float(np.asarray(coll).max()) == 0.0
    # the optimiser ran every step: its band starts at the (observed) robot pose the step began from
    np.testing.assert_allclose(band_start[:, 1:, :2], poses[:, :-1, :2], atol=1e-5)
    for i, k in enumerate(SETTINGS):
        np.testing.assert_allclose(poses[i], rolls[k]["robot"][0, 1:, :3], atol=1e-3)
