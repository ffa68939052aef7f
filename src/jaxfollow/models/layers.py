"""Reusable Flax building blocks for the motion transformers (thesis §2.3.1).

The blocks follow the published STPOTR / POTR design as recorded in
``reference/prediction-notes.md`` ("STPOTR as published"):

* :class:`GCNEmbedding` — the per-frame graph-convolution embedding ϕ:
  graph convolutions ``y = A·(X·W)`` (no bias, ``A`` a dense learnable
  ``J×J`` matrix, randomly initialised, *not* the skeleton), widths
  ``C → hidden → D`` per joint, batch norm + tanh + dropout between, one
  residual block of two graph convolutions, then flatten and a linear layer
  to ``D``.
* :func:`sinusoid_encoding` — fixed sinusoid position encoding with angle
  ``10·pos / 500^(2⌊i/2⌋/d)``, added inside every attention layer.
* :class:`EncoderLayer` — pre-norm (thesis §2.3.2.3, default) or post-norm
  transformer encoder layer.
* :class:`DecoderLayer` — non-autoregressive decoder layer (no causal mask);
  with ``norm="post"`` it is the published layer: self-attention, residual,
  LN; cross-attention, residual, LN; FFN whose output is returned *without* a
  residual unless ``ffn_residual=True``.
* :class:`CrossStreamAttention` — the *shared attention* of §2.3.1 (one
  stream's memory, projected to the other's width, attended by the other).
* :class:`EndAttention` — the *end attention* of §2.3.1 (self-attention over
  ``[encoder memory; decoder output]`` keeping the last ``T_out`` tokens).
* :class:`Rollout` — an autoregressive GRU roll-out (``nn.scan``) with
  teacher forcing, the decoder of DMMGAN's generators and DLow (thesis §2.2).

Every module is a pure ``flax.linen`` module; dropout uses the ``"dropout"``
RNG stream and is active only when ``train=True``; batch norm keeps its
running statistics in the ``"batch_stats"`` collection.  All dense weights
are Xavier-uniform with zero biases (prediction notes).  Shapes are batch
first: tokens ``(B, T, D)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

xavier_uniform = nn.initializers.xavier_uniform()
zeros = nn.initializers.zeros

NORMS = ("pre", "post")


def sinusoid_encoding(length: int, dim: int, scale: float = 10.0, base: float = 500.0) -> jax.Array:
    """Fixed sinusoid position encoding ``(length, dim)`` float32.

    ``pe[pos, i] = sin(a)`` for even ``i`` and ``cos(a)`` for odd ``i`` with
    ``a = scale·pos / base^(2⌊i/2⌋/dim)`` (published STPOTR: scale 10, base
    500; the classic transformer is scale 1, base 10000).
    """
    if length < 0 or dim < 1:
        raise ValueError(f"bad position-encoding size length={length} dim={dim}")
    pos = np.arange(length, dtype=np.float64)[:, None]
    i = np.arange(dim)[None, :]
    angle = scale * pos / np.power(base, 2.0 * (i // 2) / dim)
    pe = np.where(i % 2 == 0, np.sin(angle), np.cos(angle))
    return jnp.asarray(pe, jnp.float32)


def dense(features: int, name: str | None = None, use_bias: bool = True) -> nn.Dense:
    """``nn.Dense`` with the project's Xavier-uniform / zero-bias init."""
    return nn.Dense(features, kernel_init=xavier_uniform, bias_init=zeros, use_bias=use_bias, name=name)


def orthogonal(scale: float = 1.0, iterations: int = 40):
    """A (semi-)orthogonal initializer built from matrix products only, for 2-D kernels.

    ``W = scale · polar(G)``, ``G`` standard normal: the orthogonal polar
    factor (Haar-distributed, as the QR-based ``nn.initializers.orthogonal``),
    found by ``iterations`` Newton–Schulz steps ``X ← 1.5 X − 0.5 X XᵀX`` from
    ``G / ‖G‖_F`` (max ``|WᵀW − I|`` ~1e-6 up to 512 × 512 with 40 steps).
    Why not QR: inside a jitted ``init`` of a vmapped bank of GRU cells the
    three recurrent kernels become three batched LAPACK QRs that XLA:CPU runs
    at once; jaxlib 0.10's batched kernels split their batch into chunks on
    the same intra-op pool and block until the chunks are done, so with one
    pool thread per core (2 here) every thread can end up waiting and the
    init never returns (0 % CPU; seen in a small DMMGAN's training).
    """

    def init(key, shape, dtype=jnp.float32):
        if len(shape) != 2:
            raise ValueError(f"layers.orthogonal: expected a 2-D kernel shape, got {shape}")
        wide = shape[0] < shape[1]
        g = jax.random.normal(key, shape[::-1] if wide else shape, jnp.float32)
        x = g / jnp.linalg.norm(g)

        def step(x, _):
            return 1.5 * x - 0.5 * x @ (x.T @ x), None

        x, _ = jax.lax.scan(step, x, None, length=iterations)
        return (scale * (x.T if wide else x)).astype(dtype)

    return init


def gru_cell(features: int, name: str | None = None) -> nn.GRUCell:
    """``nn.GRUCell`` with :func:`orthogonal` recurrent kernels (no LAPACK call in ``init``)."""
    return nn.GRUCell(features, recurrent_kernel_init=orthogonal(), name=name)


def mixed_ground_velocity(module: nn.Module, traj_past: jax.Array, name: str) -> jax.Array:
    """A learned convex mix of the observed hip's ground-plane velocities, per frame: ``(B, 3)``.

    ``traj_past (B, P, 3)`` (normalised or metres: the normalisation is one
    affine map per axis for every frame, so a velocity in normalised space is
    the same velocity in metres); the mix is over the differences across the
    last ``k = 1..P-1`` frames, divided by ``k`` (the last difference follows
    speed changes, the longer ones average out the gait's sway).  The height
    component is 0 (held).  The mixing logits are ``module``'s parameter
    ``name`` ``(max(P-1, 1),)``, zero-initialised (equal weights); call from
    a compact ``module``'s ``__call__``.
    """
    p = traj_past.shape[1]
    logits = module.param(name, zeros, (max(p - 1, 1),), jnp.float32)
    w = jax.nn.softmax(logits, axis=-1).astype(traj_past.dtype)
    lags = [(traj_past[:, -1] - traj_past[:, -1 - k]) / k for k in range(1, p)] or [jnp.zeros_like(traj_past[:, -1])]
    mix = jnp.einsum("k,kbd->bd", w, jnp.stack(lags))
    return mix * jnp.asarray([1.0, 1.0, 0.0], traj_past.dtype)


def attention(num_heads: int, dropout: float, train: bool, name: str | None = None, out_features: int | None = None):
    """Multi-head dot-product attention with per-element attention dropout."""
    return nn.MultiHeadDotProductAttention(
        num_heads=num_heads,
        dropout_rate=dropout,
        broadcast_dropout=False,
        deterministic=not train,
        kernel_init=xavier_uniform,
        bias_init=zeros,
        out_features=out_features,
        name=name,
    )


class GraphConv(nn.Module):
    """Graph convolution ``y = A·(X·W)``, no bias (POTR/STPOTR GCN).

    ``x`` ``(N, J, F_in)`` -> ``(N, J, features)``.  ``A`` is a dense
    learnable ``(J, J)`` matrix, Xavier-uniform initialised (it learns the
    joint graph; it is not the skeleton adjacency).
    """

    features: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        j, f_in = x.shape[-2], x.shape[-1]
        w = self.param("kernel", xavier_uniform, (f_in, self.features))
        a = self.param("adjacency", xavier_uniform, (j, j))
        return jnp.einsum("ij,njf->nif", a, x @ w)


class _BNTanhDrop(nn.Module):
    """Batch norm over the flattened ``(J·F)`` channels, tanh, dropout.

    Statistics pool every frame of the batch (``N = B·T``), as PyTorch's
    ``BatchNorm1d(J·F)``; momentum 0.9 in Flax = PyTorch's 0.1.
    """

    dropout: float

    @nn.compact
    def __call__(self, x: jax.Array, train: bool) -> jax.Array:
        n, j, f = x.shape
        y = nn.BatchNorm(use_running_average=not train, momentum=0.9, epsilon=1e-5, name="bn")(x.reshape(n, j * f))
        y = jnp.tanh(y.reshape(n, j, f))
        return nn.Dropout(self.dropout, deterministic=not train)(y)


class GCNEmbedding(nn.Module):
    """Per-frame GCN embedding ϕ (thesis §2.3.1; prediction notes).

    ``x`` ``(..., J, C)`` (e.g. ``(B, T, 16, 3)`` pose or ``(B, T, 1, 3)``
    hip) -> ``(..., features)``.  Widths per joint ``C → hidden → features``:
    graph conv, BN+tanh+dropout; ``blocks`` residual blocks of two graph
    convs each followed by BN+tanh+dropout; a graph conv to ``features``;
    flatten ``J·features`` and a linear layer to ``features``.
    """

    features: int
    hidden: int = 512
    dropout: float = 0.3
    blocks: int = 1

    @nn.compact
    def __call__(self, x: jax.Array, train: bool) -> jax.Array:
        if x.ndim < 3:
            raise ValueError(f"GCNEmbedding expects (..., J, C), got shape {x.shape}")
        lead, (j, c) = x.shape[:-2], x.shape[-2:]
        h = x.reshape((-1, j, c))
        h = GraphConv(self.hidden, name="gc_in")(h)
        h = _BNTanhDrop(self.dropout, name="act_in")(h, train)
        for b in range(self.blocks):
            r = h
            h = GraphConv(self.hidden, name=f"block{b}_gc1")(h)
            h = _BNTanhDrop(self.dropout, name=f"block{b}_act1")(h, train)
            h = GraphConv(self.hidden, name=f"block{b}_gc2")(h)
            h = _BNTanhDrop(self.dropout, name=f"block{b}_act2")(h, train)
            h = h + r
        h = GraphConv(self.features, name="gc_out")(h)
        h = h.reshape((h.shape[0], j * self.features))
        h = dense(self.features, name="proj")(h)
        return h.reshape(lead + (self.features,))


class FeedForward(nn.Module):
    """Position-wise FFN ``D → hidden → D``: linear, ReLU, dropout, linear."""

    hidden: int
    dropout: float

    @nn.compact
    def __call__(self, x: jax.Array, train: bool) -> jax.Array:
        d = x.shape[-1]
        h = nn.relu(dense(self.hidden, name="fc1")(x))
        h = nn.Dropout(self.dropout, deterministic=not train)(h)
        return dense(d, name="fc2")(h)


def _check_norm(norm: str) -> None:
    if norm not in NORMS:
        raise ValueError(f"norm must be one of {NORMS}, got {norm!r}")


class EncoderLayer(nn.Module):
    """Transformer encoder layer; ``x`` ``(B, T, D)``, ``pe`` ``(T, D)``.

    ``norm="pre"`` (thesis §2.3.2.3, published): ``s = LN(x + PE)``;
    ``x = x + drop(SA(s, s, s))``; ``x = x + drop(FFN(LN(x)))``.
    ``norm="post"`` (Table 2.4 "Post Normalized"): ``s = x + PE``;
    ``x = LN(x + drop(SA(s, s, s)))``; ``x = LN(x + drop(FFN(x)))``.
    """

    heads: int
    ffn: int
    dropout: float
    norm: str = "pre"

    @nn.compact
    def __call__(self, x: jax.Array, pe: jax.Array, train: bool) -> jax.Array:
        _check_norm(self.norm)
        drop = nn.Dropout(self.dropout, deterministic=not train)
        sa = attention(self.heads, self.dropout, train, name="self_attn")
        ff = FeedForward(self.ffn, self.dropout, name="ffn")
        if self.norm == "pre":
            s = nn.LayerNorm(name="norm1")(x + pe)
            x = x + drop(sa(s, s, s))
            x = x + drop(ff(nn.LayerNorm(name="norm2")(x), train))
        else:
            s = x + pe
            x = nn.LayerNorm(name="norm1")(x + drop(sa(s, s, s)))
            x = nn.LayerNorm(name="norm2")(x + drop(ff(x, train)))
        return x


class _EncoderBody(nn.Module):
    """One :class:`EncoderLayer` as an ``nn.scan`` body (carry = tokens)."""

    heads: int
    ffn: int
    dropout: float
    norm: str
    train: bool

    @nn.compact
    def __call__(self, x, pe):
        return EncoderLayer(self.heads, self.ffn, self.dropout, self.norm, name="layer")(x, pe, self.train), None


def _layer_scan(body: type[nn.Module], layers: int):
    """``body`` as one ``nn.scan`` over ``layers`` layers: parameters stacked on a leading axis, the
    dropout key split per layer, the other inputs broadcast."""
    return nn.scan(body, variable_axes={"params": 0}, split_rngs={"params": True, "dropout": True},
                   in_axes=nn.broadcast, length=layers)


class Encoder(nn.Module):
    """A stack of :class:`EncoderLayer` s; ``(B, T, D)`` -> memory ``(B, T, D)``.

    The layers are one ``nn.scan`` (parameters stacked on a leading layer
    axis: one compiled body, fast XLA compilation).  ``stacked=False`` runs
    the same layers as a Python loop over per-layer parameters
    (``layers_0``, ``layers_1``, ... from :func:`per_layer_params`): the same
    numbers, faster at small batch (no weight slices copied per layer).
    With pre-norm the memory gets a final LayerNorm (the standard pre-norm
    stack; post-norm layers already end in one).
    """

    layers: int
    heads: int
    ffn: int
    dropout: float
    norm: str = "pre"
    stacked: bool = True

    @nn.compact
    def __call__(self, x: jax.Array, train: bool) -> jax.Array:
        pe = sinusoid_encoding(x.shape[-2], x.shape[-1])
        if self.stacked:
            stack = _layer_scan(_EncoderBody, self.layers)
            x, _ = stack(self.heads, self.ffn, self.dropout, self.norm, train, name="layers")(x, pe)
        else:
            for i in range(self.layers):
                x, _ = _EncoderBody(self.heads, self.ffn, self.dropout, self.norm, train, name=f"layers_{i}")(x, pe)
        if self.norm == "pre":
            x = nn.LayerNorm(name="final_norm")(x)
        return x


class DecoderLayer(nn.Module):
    """Non-autoregressive decoder layer (no causal mask).

    ``x`` ``(B, T_out, D)`` queries, ``memory`` ``(B, T_in, D)``, ``pe_out``
    ``(T_out, D)``, ``pe_in`` ``(T_in, D)``.  Cross-attention queries carry
    ``pe_out`` and keys ``pe_in``; values are the plain memory.

    ``norm="post"`` — the published STPOTR/POTR decoder layer (prediction
    notes): ``x = LN(x + drop(SA(s, s, s)))`` with ``s = x + PE``;
    ``x = LN(x + drop(CA(x + PE, mem + PE_in, mem)))``; output ``FFN(x)``
    **without residual**, or ``LN(x + drop(FFN(x)))`` with
    ``ffn_residual=True``.

    ``norm="pre"`` — the same sub-layers pre-normalised: ``x = x +
    drop(SA(LN(x + PE)))``; ``x = x + drop(CA(LN(x + PE), ...))``; output
    ``FFN(LN(x))``, or ``x + drop(FFN(LN(x)))`` with ``ffn_residual=True``.
    """

    heads: int
    ffn: int
    dropout: float
    norm: str = "post"
    ffn_residual: bool = False

    @nn.compact
    def __call__(self, x, memory, pe_out, pe_in, train: bool) -> jax.Array:
        _check_norm(self.norm)
        drop = nn.Dropout(self.dropout, deterministic=not train)
        sa = attention(self.heads, self.dropout, train, name="self_attn")
        ca = attention(self.heads, self.dropout, train, name="cross_attn")
        ff = FeedForward(self.ffn, self.dropout, name="ffn")
        k_mem = memory + pe_in
        if self.norm == "post":
            s = x + pe_out
            x = nn.LayerNorm(name="norm1")(x + drop(sa(s, s, s)))
            x = nn.LayerNorm(name="norm2")(x + drop(ca(x + pe_out, k_mem, memory)))
            f = ff(x, train)
            return nn.LayerNorm(name="norm3")(x + drop(f)) if self.ffn_residual else f
        s = nn.LayerNorm(name="norm1")(x + pe_out)
        x = x + drop(sa(s, s, s))
        q = nn.LayerNorm(name="norm2")(x + pe_out)
        x = x + drop(ca(q, k_mem, memory))
        f = ff(nn.LayerNorm(name="norm3")(x), train)
        return x + drop(f) if self.ffn_residual else f


class _DecoderBody(nn.Module):
    """One :class:`DecoderLayer` as an ``nn.scan`` body (carry and output = tokens)."""

    heads: int
    ffn: int
    dropout: float
    norm: str
    ffn_residual: bool
    train: bool

    @nn.compact
    def __call__(self, x, memory, pe_out, pe_in):
        x = DecoderLayer(self.heads, self.ffn, self.dropout, self.norm, self.ffn_residual, name="layer")(
            x, memory, pe_out, pe_in, self.train
        )
        return x, x


class Decoder(nn.Module):
    """A stack of :class:`DecoderLayer` s returning *every* layer's output.

    ``query`` ``(B, T_out, D)``, ``memory`` ``(B, T_in, D)`` -> ``(L, B,
    T_out, D)`` (deep supervision runs the heads on each layer's output).
    The layers are one ``nn.scan`` (parameters stacked on a leading axis);
    ``stacked=False`` as in :class:`Encoder`.
    """

    layers: int
    heads: int
    ffn: int
    dropout: float
    norm: str = "post"
    ffn_residual: bool = False
    stacked: bool = True

    @nn.compact
    def __call__(self, query: jax.Array, memory: jax.Array, train: bool) -> jax.Array:
        d = query.shape[-1]
        pe_out = sinusoid_encoding(query.shape[-2], d)
        pe_in = sinusoid_encoding(memory.shape[-2], d)
        if not self.stacked:
            outs, x = [], query
            for i in range(self.layers):
                x, _ = _DecoderBody(self.heads, self.ffn, self.dropout, self.norm, self.ffn_residual, train,
                                    name=f"layers_{i}")(x, memory, pe_out, pe_in)
                outs.append(x)
            return jnp.stack(outs)
        stack = _layer_scan(_DecoderBody, self.layers)
        _, outs = stack(self.heads, self.ffn, self.dropout, self.norm, self.ffn_residual, train, name="layers")(
            query, memory, pe_out, pe_in
        )
        return outs


def per_layer_params(tree: Any) -> Any:
    """A variables tree with every stacked layer group (the ``layers`` entry of an :class:`Encoder` or
    :class:`Decoder`, leading axis L) split into ``layers_0`` ... ``layers_{L-1}``: the parameters of
    ``stacked=False``.  Copies each slice once (call it outside ``jit``)."""
    if not isinstance(tree, Mapping):
        return tree
    out = {}
    for k, v in tree.items():
        if k == "layers" and isinstance(v, Mapping):
            n = {int(x.shape[0]) for x in jax.tree.leaves(v)}
            if len(n) != 1:
                raise ValueError(f"per_layer_params: the stacked layers' leading axes differ: {sorted(n)}")
            for i in range(n.pop()):
                out[f"layers_{i}"] = jax.tree.map(lambda x, i=i: x[i], v)
        else:
            out[k] = per_layer_params(v)
    return out


def is_per_layer(tree: Any) -> bool:
    """Whether a variables tree holds per-layer parameters (:func:`per_layer_params`) rather than stacked ones."""
    if not isinstance(tree, Mapping):
        return False
    return any(k == "layers_0" or is_per_layer(v) for k, v in tree.items())


class CrossStreamAttention(nn.Module):
    """Shared attention (thesis §2.3.1): ``query + MHA(query, P(source), P(source))``.

    ``query`` ``(B, T, D_q)`` is one stream's encoder memory, ``source``
    ``(B, T, D_s)`` the other's; ``P`` is a linear layer ``D_s → D_q``.  As
    published the pose memory is the source and the trajectory memory the
    query (``Z^PH`` added to ``Z^H``).
    """

    heads: int
    dropout: float

    @nn.compact
    def __call__(self, query: jax.Array, source: jax.Array, train: bool) -> jax.Array:
        kv = dense(query.shape[-1], name="proj")(source)
        return query + attention(self.heads, self.dropout, train, name="attn")(query, kv, kv)


class EndAttention(nn.Module):
    """End attention (thesis §2.3.1; prediction notes).

    Concatenate encoder memory ``(B, T_in, D)`` and a decoder output ``(B,
    T_out, D)`` in time, project (linear ``D → D``), self-attend, and keep
    the last ``T_out`` tokens -> ``(B, T_out, D)``.
    """

    heads: int
    dropout: float

    @nn.compact
    def __call__(self, memory: jax.Array, decoded: jax.Array, train: bool) -> jax.Array:
        t_out = decoded.shape[-2]
        z = dense(decoded.shape[-1], name="proj")(jnp.concatenate([memory, decoded], axis=-2))
        z = attention(self.heads, self.dropout, train, name="attn")(z, z, z)
        return z[..., -t_out:, :]


class _Step(nn.Module):
    """One autoregressive GRU step; carry ``(h, prev)``, inputs ``(cond, gt_prev, tf, drift)``.

    The fed-back frame is ``gt_prev`` where ``tf`` (teacher forcing) else the
    previous output; output ``frame = fed + drift + Dense(GRU(h, [cond, fed]))``
    (``cond`` and ``drift`` may be ``None``); ``zero_out``: that Dense starts at zero.
    """

    hidden: int
    out: int
    zero_out: bool = False

    @nn.compact
    def __call__(self, carry, xs):
        h, prev = carry
        cond, gt_prev, tf, drift = xs
        fed = jnp.where(tf[:, None], gt_prev, prev)
        inp = fed if cond is None else jnp.concatenate([cond, fed], axis=-1)
        h, _ = gru_cell(self.hidden, name="gru")(h, inp)
        out = nn.Dense(self.out, kernel_init=nn.initializers.zeros, name="out") if self.zero_out else dense(self.out, name="out")
        y = fed + out(h)
        if drift is not None:
            y = y + drift
        return (h, y), y


class Rollout(nn.Module):
    """GRU roll-out with ``nn.scan`` over the future frames.

    ``h0 (B, H)``, ``first (B, D)`` (the last observed frame), ``cond (B, F, C)``
    or ``None``, ``gt_prev (B, F, D)`` (the ground-truth frame before each
    step), ``tf (B, F)`` bool, ``drift (B, D)`` or ``None`` (added at every
    step: a constant velocity the outputs are offsets from) -> ``(B, F, D)``.
    """

    hidden: int
    out: int
    zero_out: bool = False

    @nn.compact
    def __call__(self, h0, first, cond, gt_prev, tf, drift=None):
        scan = nn.scan(_Step, variable_broadcast="params", split_rngs={"params": False},
                       in_axes=1, out_axes=1)
        if drift is not None:
            drift = jnp.broadcast_to(drift[:, None], gt_prev.shape)
        _, ys = scan(self.hidden, self.out, self.zero_out, name="step")((h0, first), (cond, gt_prev, tf, drift))
        return ys


__all__: list[str] = [
    "sinusoid_encoding",
    "dense",
    "attention",
    "GraphConv",
    "GCNEmbedding",
    "FeedForward",
    "EncoderLayer",
    "Encoder",
    "DecoderLayer",
    "Decoder",
    "CrossStreamAttention",
    "EndAttention",
    "per_layer_params",
    "is_per_layer",
    "Rollout",
]
