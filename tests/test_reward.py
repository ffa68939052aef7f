"""The reward of §3.2.2.2 at its exact boundaries, the one in-band rule, and the code variant through the world step."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow.follow import scenarios, world
from jaxfollow.follow.world import reward

NOISELESS = dict(noise_pos=0.0, noise_heading=0.0, noise_vel=0.0)


@pytest.mark.parametrize(
    "d, expected",
    [
        (0.5, -0.5),        # D = 0.5 is not "too close" (D < 0.5): -(1 - D)
        (0.4999, -1.0),
        (1.0, 0.0),         # both neighbouring pieces give 0 at D = 1
        (2.0, 0.0),         # 1 <= D <= 2: 0.5 (0.5 - |D - 1.5|) = 0 (not -0.25 (D - 1) = -0.25)
        (2.0001, -0.25 * 1.0001),
        (5.0, -1.0),        # -0.25 (5 - 1) = -1, not terminated
        (5.0001, -1.0),
    ],
)
def test_distance_reward_at_its_boundaries(d, expected):
    assert float(reward.distance_reward(jnp.float32(d))) == pytest.approx(expected, abs=1e-5)


def test_angle_reward_and_termination_at_their_boundaries():
    assert float(reward.angle_reward(jnp.float32(25.0))) == pytest.approx(-0.25 * 25.0 / 180.0, abs=1e-7)
    assert float(reward.angle_reward(jnp.float32(24.999))) == pytest.approx(0.5 * 0.001 / 25.0, abs=1e-6)
    assert float(reward.angle_reward(jnp.float32(-180.0))) == pytest.approx(-0.25, abs=1e-7)
    for d, done in ((0.4999, True), (0.5, False), (5.0, False), (5.0001, True)):
        assert bool(reward.reward_and_done(jnp.float32(d), jnp.float32(0.0))[1]) == done, d
    # the code variant ends only when lost; a contact costs 0.5 more
    assert not bool(reward.reward_and_done(jnp.float32(0.3), jnp.float32(0.0), "code")[1])
    assert bool(reward.reward_and_done(jnp.float32(5.0001), jnp.float32(0.0), "code")[1])


def test_in_band_rule_boundaries_and_config():
    d = jnp.array([1.0, 1.0001, 1.9999, 2.0, 1.5, 1.5], jnp.float32)
    a = jnp.array([0.0, 0.0, 0.0, 0.0, 25.0, -24.99], jnp.float32)
    np.testing.assert_array_equal(np.asarray(reward.in_band(d, a)), [False, True, True, False, False, True])
    cfg = world.EnvConfig(target_distance=2.5, band_distance=0.3, band_angle_deg=40.0)
    got = reward.in_band(jnp.array([2.5, 2.79, 2.81, 1.5]), jnp.array([39.0, 0.0, 0.0, 0.0]), cfg)
    np.testing.assert_array_equal(np.asarray(got), [True, True, False, False])
    # numpy in, numpy out (evaluation.summarize)
    assert isinstance(reward.in_band(np.array([1.5]), np.array([0.0]), cfg), np.ndarray)


def _standing(distance, alpha_deg, steps=3):
    tab = np.zeros((steps + 1, 5), np.float32)  # a person standing at the origin, facing +x
    return scenarios.make(tab, (distance, alpha_deg))


@pytest.mark.parametrize(
    "variant, distance, alpha, extra, expected, band",
    [
        ("thesis", 1.5, 0.0, {}, 0.75, True),
        ("code", 1.5, 0.0, {}, 1.0, True),                        # + 0.25 in the band
        ("code", 2.0, 0.0, {}, 0.5, False),                       # band edge: |2 - 1.5| < 0.5 fails, R_d(2) = 0
        ("code", 2.3, 0.0, {}, 0.5 - 0.25 * 1.3, False),
        ("code", 2.3, 0.0, dict(target_distance=2.0), 0.5 - 0.25 * 1.3 + 0.25, True),  # the config's band
        ("code", 1.5, 30.0, {}, -0.25 * 30 / 180 + 0.25, False),  # beside the person: out of the 25 deg band
        ("code", 1.5, 30.0, dict(band_angle_deg=35.0), -0.25 * 30 / 180 + 0.25 + 0.25, True),
        ("code", 0.4, 0.0, {}, -1.0 + 0.5 - 0.5, False),          # too close and in contact (< 0.45 m), not ended
        ("thesis", 0.4, 0.0, {}, -0.5, False),
    ],
)
def test_reward_through_the_world_step(variant, distance, alpha, extra, expected, band):
    cfg = world.EnvConfig(action="velocity", reward_variant=variant, **NOISELESS, **extra)
    s = world.reset(jax.random.PRNGKey(0), _standing(distance, alpha), cfg)
    s = world.step(s, jnp.zeros(2), cfg)  # nobody moves
    assert float(s.metrics.distance) == pytest.approx(distance, abs=1e-5)
    assert float(s.reward) == pytest.approx(expected, abs=1e-5)
    assert bool(s.done) == (variant == "thesis" and distance < 0.5)
    assert float(s.metrics.in_band) == float(band)
