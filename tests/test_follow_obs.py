"""The observation vector of §3.2.2.1 (jaxfollow.follow.world.obs.history_vector) on hand-made histories."""

import numpy as np
import jax.numpy as jnp
import pytest

from jaxfollow.follow.world import obs


def _history(robot_heading, person_heading, older_person_heading=0.0):
    """``(10, 10)`` world history: the person at (2, 1) with ``person_heading`` now, the robot 1.2 m along
    that heading from them; one older frame with the person's heading ``older_person_heading``."""
    hist = np.zeros((obs.HISTORY, obs.FRAME_FEATURES), np.float32)
    px, py = 2.0, 1.0
    hist[0] = [px + 1.2 * np.cos(person_heading), py + 1.2 * np.sin(person_heading), robot_heading, 0.9, -0.36,
               px, py, person_heading, 0.0, 0.0]
    hist[1, 5:8] = [px, py, older_person_heading]
    hist[1, 0:3] = [px, py, person_heading]
    return jnp.asarray(hist)


def test_relative_heading_wraps_across_pi():
    """Robot heading -3.0 rad, person 3.0 rad: relative -6.0 rad is +0.2832 rad (2 pi - 6) -> 0.2832 / pi."""
    v = np.asarray(obs.history_vector(_history(-3.0, 3.0, older_person_heading=-3.1)))
    assert v.shape == (100,)
    np.testing.assert_allclose(v[0:2], [1.2 / 6.0, 0.0], atol=1e-6)        # 1.2 m ahead of the person, / 6 m
    assert v[2] == pytest.approx((2 * np.pi - 6.0) / np.pi, abs=1e-6)        # 0.0901, not clipped to -1
    np.testing.assert_allclose(v[3:5], [0.9 / 1.8, -0.36 / 1.8], atol=1e-6)  # velocities / 1.8
    assert v[7] == 0.0                                                        # the person's own heading now
    # older frame: person -3.1 rad against the current 3.0 rad -> -6.1 + 2 pi = 0.1832 rad
    assert v[10 + 7] == pytest.approx((2 * np.pi - 6.1) / np.pi, abs=1e-6)
    # the robot's older heading equals the person's current one: 0
    assert v[10 + 2] == pytest.approx(0.0, abs=1e-7)


def test_relative_heading_wraps_the_other_way():
    """Robot 3.0 rad, person -3.0 rad: +6.0 rad is -0.2832 rad."""
    v = np.asarray(obs.history_vector(_history(3.0, -3.0)))
    assert v[2] == pytest.approx(-(2 * np.pi - 6.0) / np.pi, abs=1e-6)
    # within (-pi, pi] no turn is added: robot 1.0 rad, person -1.0 rad -> 2.0 rad
    v = np.asarray(obs.history_vector(_history(1.0, -1.0)))
    assert v[2] == pytest.approx(2.0 / np.pi, abs=1e-6)
