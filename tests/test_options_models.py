"""What each motion-model option changes: STPOTRConfig (parameter shapes by abstract evaluation, no compilation)."""

from __future__ import annotations

import jax
import pytest

from jaxfollow.models import build_task

from test_stpotr import random_batch, tiny_config


def _ffn_kernels(**model):
    """``{stack: (fc1 kernel shape, fc2 kernel shape)}`` of the four transformer stacks (tiny model: ffn 32)."""
    task = build_task(tiny_config(**model))
    batch, key = random_batch(jax.random.PRNGKey(0), 2), jax.random.PRNGKey(0)
    params = jax.eval_shape(lambda: task.model.init({"params": key, "dropout": key}, batch.traj_past, batch.pose_past))["params"]
    return {s: tuple(params[s]["layers"]["layer"]["ffn"][fc]["kernel"].shape for fc in ("fc1", "fc2"))
            for s in ("pose_encoder", "pose_decoder", "traj_encoder", "traj_decoder")}


@pytest.mark.parametrize("ffn_traj,width", [(None, 32), (24, 24)])
def test_ffn_traj_sets_the_trajectory_streams_ffn_width(ffn_traj, width):
    """Stacked over 2 layers: the trajectory stream (d_traj 8) gets ``ffn_traj`` (None: ``ffn``), the pose stream
    (d_pose 16) keeps ``ffn`` = 32."""
    k = _ffn_kernels(ffn_traj=ffn_traj)
    for s in ("pose_encoder", "pose_decoder"):
        assert k[s] == ((2, 16, 32), (2, 32, 16))
    for s in ("traj_encoder", "traj_decoder"):
        assert k[s] == ((2, 8, width), (2, width, 8))
