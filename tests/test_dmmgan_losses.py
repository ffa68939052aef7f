"""DMMGAN's best and teacher-forcing losses (jaxfollow.models.dmmgan.best_losses, eqs. 2.5-2.6) on hand-made
roll-outs: L_TF is taken on the free roll-out's best sample Γ, not the teacher-forced roll-out's own best."""

import numpy as np
import jax.numpy as jnp
import pytest

from jaxfollow.models.dmmgan import best_losses

B, N, F = 2, 2, 2


def _rollouts():
    """Constant offsets from a zero truth per (window, sample): free poses Γ = (0, 1); the
    teacher-forced poses' own best would be (1, 0)."""
    off = lambda rows: jnp.asarray(np.array(rows, np.float32)[:, :, None, None, None] * np.ones((B, N, F, 16, 3)))
    traj = lambda rows: jnp.asarray(np.array(rows, np.float32)[:, :, None, None] * np.ones((B, N, F, 3)))
    return {
        "pose": off([[0.1, 0.3], [0.4, 0.1]]), "traj": traj([[0.0, 0.0], [0.0, 0.0]]),
        "pose_tf": off([[0.2, 0.05], [0.0, 0.3]]), "traj_tf": traj([[0.5, 0.0], [0.0, 1.0]]),
    }


def test_teacher_forcing_loss_is_on_the_free_rollouts_best_sample():
    out = _rollouts()
    best, tf = best_losses(out, jnp.zeros((B, F, 16, 3)), jnp.zeros((B, F, 3)), traj_weight=2.0)
    np.testing.assert_array_equal(np.asarray(best["index"]), [0, 1])
    assert float(best["loss"]) == pytest.approx(0.01, abs=1e-7)  # 0.1² in both windows, traj exact
    # Γ = (0, 1) of the teacher-forced roll-out: pose (0.2² + 0.3²) / 2 = 0.065, traj (0.5² + 1²) / 2 = 0.625
    assert float(tf) == pytest.approx(0.065 + 2.0 * 0.625, abs=1e-6)  # 1.315; its own best would give 0.00125


def test_relaxed_best_loss_and_no_teacher_forcing():
    out = _rollouts()
    best, tf = best_losses(out, jnp.zeros((B, F, 16, 3)), jnp.zeros((B, F, 3)), traj_weight=2.0, relax=0.5)
    # (1 - 0.5) 0.01 + 0.5 (0.1² + 0.3² + 0.4² + 0.1²) / 4
    assert float(best["loss"]) == pytest.approx(0.5 * 0.01 + 0.5 * 0.0675, abs=1e-7)
    assert float(tf) == pytest.approx(1.315, abs=1e-6)  # the relaxation is the best loss's only
    free = {k: out[k] for k in ("pose", "traj")}
    assert best_losses(free, jnp.zeros((B, F, 16, 3)), jnp.zeros((B, F, 3)), 2.0)[1] is None
