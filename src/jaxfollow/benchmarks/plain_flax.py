"""A plain Flax encoder-decoder transformer of STPOTR's size: the latency and training baseline.

The latency baseline ("a plain jitted Flax forward of the same model"):
the same two streams, widths, layer counts and sequence lengths as STPOTR
(thesis §2.3.1; ``jaxfollow.models.stpotr``), built only from stock
``flax.linen`` layers (``nn.Dense``, ``nn.LayerNorm``,
``nn.MultiHeadDotProductAttention``), without STPOTR's graph convolutions,
batch norm, shared or end attention and deep supervision.

Per stream (pose: 16 joints, width ``d_pose``; trajectory: the hip as one
joint, width ``d_traj``):

* embedding: per joint ``Dense(3 -> hidden)``, two residual
  ``Dense(hidden -> hidden)`` + tanh, ``Dense(hidden -> width)``, then the
  flattened joints ``Dense(J * width -> width)`` (the shape of STPOTR's GCN
  embedding without the adjacency);
* encoder: ``layers`` pre-norm layers (self-attention, FFN ``ffn``) over the
  ``P`` past frames;
* decoder: ``layers`` pre-norm layers (self-attention, cross-attention to
  the encoder memory, FFN) over ``F`` queries, the last past frame's
  embedding repeated;
* head: ``Dense(width -> 3 J)`` plus the last observed frame.

:func:`forward` maps ``traj (B, P, 3)``, ``pose (B, P, 16, 3)`` to
``traj (B, F, 3)``, ``pose (B, F, 16, 3)``; :func:`train_step` is one AdamW
(optax) step on the mean squared error of both streams, f32, no dropout.
:func:`param_count` counts the parameters (printed next to STPOTR's by
``benchmarks.latency``).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

POSE_JOINTS = 16


@dataclasses.dataclass(frozen=True)
class PlainConfig:
    """Sizes of the plain transformer (names as in STPOTR's ``model`` config section).

    ``past`` / ``future``: frames observed / predicted (10 Hz).
    """

    d_pose: int = 512
    d_traj: int = 64
    hidden: int = 512
    layers: int = 4
    heads: int = 8
    ffn: int = 2048
    past: int = 5
    future: int = 20

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"PlainConfig.{f.name} must be a positive integer, got {v!r}")
        for name in ("d_pose", "d_traj"):
            if getattr(self, name) % self.heads:
                raise ValueError(f"PlainConfig.{name}={getattr(self, name)} is not divisible by heads={self.heads}")

    @classmethod
    def from_config(cls, config: Mapping) -> "PlainConfig":
        """The sizes of a jaxfollow STPOTR config (``model``: d_pose, d_traj, gcn_hidden, layers, heads, ffn; ``data``: past, future)."""
        if not isinstance(config, Mapping) or not isinstance(config.get("model"), Mapping):
            raise ValueError("PlainConfig.from_config needs a config with a 'model' section")
        m, d = config["model"], config.get("data", {}) or {}
        return cls(d_pose=int(m["d_pose"]), d_traj=int(m["d_traj"]), hidden=int(m.get("gcn_hidden", 512)),
                   layers=int(m["layers"]), heads=int(m["heads"]), ffn=int(m["ffn"]),
                   past=int(d.get("past", 5)), future=int(d.get("future", 20)))


class _Embed(nn.Module):
    width: int
    hidden: int

    @nn.compact
    def __call__(self, x):  # (..., J, 3) -> (..., width)
        lead, j = x.shape[:-2], x.shape[-2]
        h = jnp.tanh(nn.Dense(self.hidden)(x))
        r = h
        h = jnp.tanh(nn.Dense(self.hidden)(h))
        h = jnp.tanh(nn.Dense(self.hidden)(h)) + r
        h = nn.Dense(self.width)(h)
        return nn.Dense(self.width)(h.reshape(lead + (j * self.width,)))


class _FFN(nn.Module):
    hidden: int

    @nn.compact
    def __call__(self, x):
        return nn.Dense(x.shape[-1])(nn.relu(nn.Dense(self.hidden)(x)))


class _EncoderLayer(nn.Module):
    heads: int
    ffn: int

    @nn.compact
    def __call__(self, x):
        h = nn.LayerNorm()(x)
        x = x + nn.MultiHeadDotProductAttention(num_heads=self.heads)(h, h)
        return x + _FFN(self.ffn)(nn.LayerNorm()(x))


class _DecoderLayer(nn.Module):
    heads: int
    ffn: int

    @nn.compact
    def __call__(self, x, memory):
        h = nn.LayerNorm()(x)
        x = x + nn.MultiHeadDotProductAttention(num_heads=self.heads)(h, h)
        x = x + nn.MultiHeadDotProductAttention(num_heads=self.heads)(nn.LayerNorm()(x), memory)
        return x + _FFN(self.ffn)(nn.LayerNorm()(x))


class _Stream(nn.Module):
    width: int
    hidden: int
    layers: int
    heads: int
    ffn: int
    future: int

    @nn.compact
    def __call__(self, past):  # (B, P, J, 3) -> (B, F, J, 3)
        b, _, j, _ = past.shape
        e = _Embed(self.width, self.hidden)(past)  # (B, P, W)
        m = e
        for _ in range(self.layers):
            m = _EncoderLayer(self.heads, self.ffn)(m)
        m = nn.LayerNorm()(m)
        q = jnp.broadcast_to(e[:, -1:], (b, self.future, self.width))
        for _ in range(self.layers):
            q = _DecoderLayer(self.heads, self.ffn)(q, m)
        out = nn.Dense(3 * j)(nn.LayerNorm()(q)).reshape(b, self.future, j, 3)
        return out + past[:, -1:]


class PlainTransformer(nn.Module):
    """Two plain encoder-decoder streams (module docstring); ``(traj (B, P, 3), pose (B, P, 16, 3)) -> (traj (B, F, 3), pose (B, F, 16, 3))``."""

    cfg: PlainConfig

    @nn.compact
    def __call__(self, traj_past, pose_past):
        c = self.cfg
        pose = _Stream(c.d_pose, c.hidden, c.layers, c.heads, c.ffn, c.future, name="pose")(pose_past)
        traj = _Stream(c.d_traj, c.hidden, c.layers, c.heads, c.ffn, c.future, name="traj")(traj_past[:, :, None])
        return traj[:, :, 0], pose


def example_inputs(cfg: PlainConfig, batch: int, key: jax.Array | None = None):
    """Random ``traj (B, P, 3)``, ``pose (B, P, 16, 3)`` f32 inputs (normalised units)."""
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    k1, k2 = jax.random.split(jax.random.PRNGKey(0) if key is None else key)
    return (jax.random.normal(k1, (batch, cfg.past, 3), jnp.float32),
            jax.random.normal(k2, (batch, cfg.past, POSE_JOINTS, 3), jnp.float32))


def init(cfg: PlainConfig, key: jax.Array) -> Any:
    """Parameters of :class:`PlainTransformer` (f32): kernels N(0, 0.02²) (GPT-2 style), zero biases, unit LayerNorm scales.

    Shapes come from ``jax.eval_shape`` of the Flax init and the values from
    numpy (:func:`jaxfollow.predictor.random_variables`, the scheme of every
    ``random_init`` predictor), seeded by ``key``: nothing is compiled (XLA
    takes seconds to compile a transformer's init on a small CPU).
    """
    from jaxfollow.predictor import random_variables

    traj, pose = example_inputs(cfg, 1)
    shapes = jax.eval_shape(lambda k: PlainTransformer(cfg).init(k, traj, pose)["params"], key)
    seed = np.random.SeedSequence(np.asarray(jax.random.key_data(key)).ravel().tolist())
    return random_variables(shapes, int(seed.generate_state(1)[0]))


def param_count(params: Any) -> int:
    """Number of scalars in a parameter pytree."""
    return int(sum(x.size for x in jax.tree_util.tree_leaves(params)))


def forward(cfg: PlainConfig):
    """The jitted forward ``(params, traj_past, pose_past) -> (traj, pose)``."""
    model = PlainTransformer(cfg)
    return jax.jit(lambda params, traj, pose: model.apply({"params": params}, traj, pose))


def optimizer(lr: float = 1e-4, weight_decay: float = 1e-5) -> optax.GradientTransformation:
    """AdamW (optax), the baseline's optimiser."""
    return optax.adamw(lr, weight_decay=weight_decay)


def train_step(cfg: PlainConfig, tx: optax.GradientTransformation | None = None):
    """The jitted step ``(params, opt_state, traj_past, pose_past, traj_future, pose_future) -> (params, opt_state, loss)``.

    Loss: mean squared error of both streams' predictions (f32, no dropout).
    Build the optimiser state with ``tx.init(params)`` (``tx`` defaults to :func:`optimizer`).
    """
    model = PlainTransformer(cfg)
    tx = optimizer() if tx is None else tx

    def loss_fn(params, traj, pose, traj_f, pose_f):
        t, p = model.apply({"params": params}, traj, pose)
        return jnp.mean((t - traj_f) ** 2) + jnp.mean((p - pose_f) ** 2)

    def step(params, opt_state, traj, pose, traj_f, pose_f):
        loss, grads = jax.value_and_grad(loss_fn)(params, traj, pose, traj_f, pose_f)
        updates, opt_state = tx.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, loss

    return jax.jit(step), tx


__all__ = ["PlainConfig", "PlainTransformer", "example_inputs", "init", "param_count", "forward", "optimizer",
           "train_step"]
