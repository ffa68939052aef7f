"""The planner's yield step (jaxfollow.follow.planner.safety._yield) on hand-set clearances."""

import numpy as np
import jax.numpy as jnp
import pytest

from jaxfollow.follow.planner import safety
from jaxfollow.follow.planner.params import PlannerParams

PARAMS = PlannerParams(yield_grid=(2, 2), min_v=-0.5, max_v=1.5, max_w=1.0, safety_dist=0.65, yield_margin=0.3)
# candidates (one lane): 0 the command, then the grid (v, w) = (-0.5, -1), (-0.5, 1), (1.5, -1), (1.5, 1)


def _yield_with_clearances(monkeypatch, v, w, clearances):
    """``_yield`` on one lane with ``_clearance`` replaced by ``clearances`` (5,) m, one per candidate."""
    seen = {}

    def fake_clearance(cv, cw, rx, ry, rth, c, params):
        seen["cv"], seen["cw"] = np.asarray(cv)[:, 0], np.asarray(cw)[:, 0]
        return jnp.asarray(clearances, jnp.float32)[:, None]

    monkeypatch.setattr(safety, "_clearance", fake_clearance)
    z = jnp.zeros(1)
    nv, nw = safety._yield(jnp.array([v]), jnp.array([w]), z, z, z, None, PARAMS)
    return float(nv[0]), float(nw[0]), seen


def test_a_replacement_must_keep_the_yield_margin(monkeypatch):
    """The command (clearance 0.5 < 0.65) is replaced. The candidates nearest it, (-0.5, -1) and
    (-0.5, 1), keep 0.7 m: over safety_dist but under safety_dist + yield_margin = 0.95, so they do
    not count; (1.5, -1) keeps 1.2 m and is taken."""
    v, w, seen = _yield_with_clearances(monkeypatch, -0.4, -0.9, [0.5, 0.7, 0.7, 1.2, 0.2])
    np.testing.assert_allclose(seen["cv"], [-0.4, -0.5, -0.5, 1.5, 1.5], atol=1e-6)
    np.testing.assert_allclose(seen["cw"], [-0.9, -1.0, 1.0, -1.0, 1.0], atol=1e-6)
    assert (v, w) == pytest.approx((1.5, -1.0))
    # with 0.95 m the nearest grid candidate is enough
    v, w, _ = _yield_with_clearances(monkeypatch, -0.4, -0.9, [0.5, 0.95, 0.7, 1.2, 0.2])
    assert (v, w) == pytest.approx((-0.5, -1.0))


def test_the_command_itself_needs_only_the_safety_distance(monkeypatch):
    """A command keeping 0.7 m >= safety_dist stays, though under safety_dist + yield_margin."""
    v, w, _ = _yield_with_clearances(monkeypatch, -0.4, -0.9, [0.7, 2.0, 2.0, 2.0, 2.0])
    assert (v, w) == pytest.approx((-0.4, -0.9))


def test_no_safe_candidate_takes_the_largest_clearance(monkeypatch):
    v, w, _ = _yield_with_clearances(monkeypatch, -0.4, -0.9, [0.1, 0.3, 0.2, 0.6, 0.9])
    assert (v, w) == pytest.approx((1.5, 1.0))
