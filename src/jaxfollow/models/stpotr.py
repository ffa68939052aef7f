"""STPOTR: simultaneous prediction of human trajectory and pose (thesis §2.3).

Architecture (thesis §2.3.1, Fig. 2.14; details of the published code in
``reference/prediction-notes.md``):

* Two streams.  Pose: 16 hip-relative joints ``(B, P, 16, 3)``, width
  ``d_pose`` (512).  Trajectory: the hip ``(B, P, 3)`` as a 1-joint graph,
  width ``d_traj`` (64).  Both in normalised model-frame units.
* Each stream embeds every frame with its GCN ϕ (:class:`~.layers.GCNEmbedding`),
  runs a transformer encoder (``layers`` layers, ``heads`` heads, FFN
  ``ffn``; pre-norm §2.3.2.3), and a non-autoregressive decoder whose query
  is the *last observed frame repeated* ``future`` times, passed through the
  same embedding.
* Shared attention (§2.3.1) after the encoders; ``shared_attention``:

  - ``"both"`` (default, thesis "Ours", as published): the module shares the
    two streams' representations in the published direction — the pose
    memory, projected ``d_pose → d_traj``, is attended by the trajectory
    memory and the result added to the trajectory memory (``Z^PH`` + ``Z^H``).
  - ``"pose_only"`` (Table 2.4 "Shared Attn-Pose Only"): our reading of "the
    shared attention module is applied only for pose predictions" is the
    mirror image: the trajectory memory, projected ``d_traj → d_pose``, is
    attended by the pose memory and added to the *pose* memory; the
    trajectory decoder sees its own memory only.  This fits Table 2.4 (the
    trajectory error equals the no-shared-attention one; the pose error
    changes slightly).
  - ``"none"`` (Table 2.4 "No Shared Attn"): streams share nothing but the loss.
  - ``"bidirectional"`` (extra, not in the thesis): both directions, each
    computed from the un-shared memories.

* End attention (``end_attention``; §2.3.1): on every decoder layer's output,
  self-attention over ``[encoder memory; decoder output]`` keeping the last
  ``future`` tokens (one module per stream, its weights shared by the
  layers; the decoder stack itself passes the raw layer outputs on).
* Heads ψ: a linear layer to 48 (pose) / 3 (trajectory) plus the
  last-observed-frame residual, so the decoders learn offsets from the last
  seen frame (``pose_residual`` / ``traj_residual`` choose other references:
  a learned blend towards the mean observed pose, constant velocity).  The heads (shared by all layers) run on every decoder layer:
  deep supervision, loss averaged over layers; inference uses the last layer.
* Loss: MSE in normalised space, pose + trajectory weighted 1 each.
* ``query_embedding``: ``"repeat"`` (published) embeds the 20 query copies
  in training with their own dropout; ``"broadcast"`` embeds the last frame
  once and repeats the embedding (identical in evaluation, ~5x cheaper
  embedding in training).

Decoder layers follow the published arrangement (``decoder_norm="post"``:
residual then LN, and the FFN output returned **without** a residual unless
``decoder_ffn_residual=True``).  ``norm`` switches the encoder layers between
pre-norm (default) and post-norm (Table 2.4 "Post Normalized").
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

from jaxfollow import skeleton
from jaxfollow.data.windows import FUTURE, PAST, WindowBatch
from jaxfollow.models import layers as L
from jaxfollow.training.optim import make_optimizer
from jaxfollow.training.task import ema_decay, ema_update, EMATrainState, TrainState

SHARED_ATTENTION = ("both", "pose_only", "none", "bidirectional")
QUERY_EMBEDDING = ("repeat", "broadcast")
TRAJ_RESIDUAL = ("last", "velocity", "mean_velocity", "mixed_velocity")
POSE_RESIDUAL = ("last", "mean_blend")
TRAJ_LOSS = ("mse", "euclidean")


#: Options that left the code, with the value older configs may still hold (dropped on reading).
RETIRED_OPTIONS: dict[str, object] = {"traj_mix_gate": False}


@dataclasses.dataclass(frozen=True)
class STPOTRConfig:
    """STPOTR hyper-parameters (defaults = paper size, thesis §2.3.2.3).

    Read from a config dict by :meth:`from_config`: the ``model`` section
    (all fields but ``past``/``future``) and the ``data`` section (``past``,
    ``future``).
    """

    d_pose: int = 512
    d_traj: int = 64
    gcn_hidden: int = 512
    gcn_blocks: int = 1
    layers: int = 4
    heads: int = 8
    ffn: int = 2048
    ffn_traj: int | None = None  # FFN width of the trajectory stream; None = ffn
    dropout: float = 0.3
    norm: str = "pre"
    decoder_norm: str = "post"
    shared_attention: str = "both"
    end_attention: bool = True
    decoder_ffn_residual: bool = False
    query_embedding: str = "repeat"  # repeat (published) | broadcast (faster training)
    # last (published: offsets from the last hip) | velocity (offsets from the
    # last observed velocity) | mean_velocity (offsets from the mean horizontal
    # velocity over the observed frames, height held) | mixed_velocity (a learned
    # mix of the ground-plane velocities over 1..P-1 frames, height held)
    traj_residual: str = "last"
    # last (published: offsets from the last pose) | mean_blend (offsets from
    # last + a_t (mean - last): a learned per-frame blend towards the mean
    # observed pose, a_t zero-initialised)
    pose_residual: str = "last"
    pose_weight: float = 1.0
    traj_weight: float = 1.0
    # mse (published: mean squared error per axis) | euclidean (mean distance
    # per frame in normalised units: a median-like fit of the hip path)
    traj_loss: str = "mse"
    past: int = PAST
    future: int = FUTURE

    def __post_init__(self):
        for name in ("d_pose", "d_traj", "gcn_hidden", "layers", "heads", "ffn", "past", "future"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"model.{name} must be a positive integer, got {v!r}")
        if not isinstance(self.gcn_blocks, int) or self.gcn_blocks < 0:
            raise ValueError(f"model.gcn_blocks must be an integer >= 0, got {self.gcn_blocks!r}")
        if self.ffn_traj is not None and (not isinstance(self.ffn_traj, int) or self.ffn_traj < 1):
            raise ValueError(f"model.ffn_traj must be a positive integer or null, got {self.ffn_traj!r}")
        for name in ("d_pose", "d_traj"):
            if getattr(self, name) % self.heads:
                raise ValueError(f"model.{name}={getattr(self, name)} is not divisible by heads={self.heads}")
        if not 0.0 <= float(self.dropout) < 1.0:
            raise ValueError(f"model.dropout must be in [0, 1), got {self.dropout!r}")
        for name in ("norm", "decoder_norm"):
            if getattr(self, name) not in L.NORMS:
                raise ValueError(f"model.{name} must be one of {L.NORMS}, got {getattr(self, name)!r}")
        if self.query_embedding not in QUERY_EMBEDDING:
            raise ValueError(f"model.query_embedding must be one of {QUERY_EMBEDDING}, got {self.query_embedding!r}")
        if self.traj_residual not in TRAJ_RESIDUAL:
            raise ValueError(f"model.traj_residual must be one of {TRAJ_RESIDUAL}, got {self.traj_residual!r}")
        if self.traj_loss not in TRAJ_LOSS:
            raise ValueError(f"model.traj_loss must be one of {TRAJ_LOSS}, got {self.traj_loss!r}")
        if self.pose_residual not in POSE_RESIDUAL:
            raise ValueError(f"model.pose_residual must be one of {POSE_RESIDUAL}, got {self.pose_residual!r}")
        if self.shared_attention not in SHARED_ATTENTION:
            raise ValueError(f"model.shared_attention must be one of {SHARED_ATTENTION}, got {self.shared_attention!r}")
        for name in ("end_attention", "decoder_ffn_residual"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"model.{name} must be true or false, got {getattr(self, name)!r}")
        if self.pose_weight < 0 or self.traj_weight < 0:
            raise ValueError("model.pose_weight and model.traj_weight must be >= 0")

    @classmethod
    def from_config(cls, config: dict) -> "STPOTRConfig":
        """Build from the full config dict (``model`` and ``data`` sections)."""
        if not isinstance(config, dict) or "model" not in config:
            raise ValueError("config must be a dict with a 'model' section")
        model = dict(config["model"] or {})
        model.pop("name", None)
        for name, default in RETIRED_OPTIONS.items():
            if name in model:
                if model[name] != default:
                    raise ValueError(f"model.{name}={model[name]!r} is no longer supported (removed; "
                                     f"see docs/experiments.md); drop it or set it to {default!r}")
                del model[name]  # configs of older runs that left it at its default still load
        data = config.get("data") or {}
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(model) - fields)
        if unknown:
            raise ValueError(f"unknown STPOTR model option(s) {unknown}; known: {sorted(fields - {'past', 'future'})}")
        for k in ("past", "future"):
            if k in data:
                model[k] = data[k]
        return cls(**model)


def _last_frame_query(x: jax.Array, future: int) -> jax.Array:
    """``(B, P, ...)`` -> the last frame repeated: ``(B, future, ...)``."""
    last = x[:, -1:]
    return jnp.broadcast_to(last, (x.shape[0], future) + x.shape[2:])


def _end_attention(module: nn.Module, memory: jax.Array, decoded: jax.Array, train: bool) -> jax.Array:
    """``memory (B, T_in, D)``, ``decoded (L, B, F, D)`` -> ``(L, B, F, D)``."""
    n_l, b = decoded.shape[:2]
    mem = jnp.broadcast_to(memory[None], (n_l,) + memory.shape).reshape((n_l * b,) + memory.shape[1:])
    out = module(mem, decoded.reshape((n_l * b,) + decoded.shape[2:]), train)
    return out.reshape(decoded.shape)


class STPOTR(nn.Module):
    """The STPOTR network (see the module docstring).

    ``__call__(traj_past (B, P, 3), pose_past (B, P, 16, 3), train, last_only)``
    -> ``(traj (B, L, F, 3), pose (B, L, F, 16, 3))``: predictions from every
    decoder layer ``L = cfg.layers`` (the last is the model's output),
    normalised model-frame units.  ``last_only=True`` (inference) applies the
    end attention and the heads to the last layer alone: ``L = 1``, the same
    values as the last of the full output.  ``per_layer=True``: the encoder
    and decoder stacks take per-layer parameters
    (:func:`~jaxfollow.models.layers.per_layer_params`; the same numbers,
    faster at batch 1).
    """

    cfg: STPOTRConfig
    per_layer: bool = False

    @nn.compact
    def __call__(self, traj_past: jax.Array, pose_past: jax.Array, train: bool = False, last_only: bool = False):
        c = self.cfg
        check_inputs(traj_past, pose_past)
        b, f = traj_past.shape[0], c.future
        hip = traj_past[:, :, None, :]  # (B, P, 1, 3): the hip as a 1-joint graph
        q_pose = _last_frame_query(pose_past, f)  # (B, F, 16, 3)
        q_hip = _last_frame_query(hip, f)  # (B, F, 1, 3)

        # The decoder query is the last observed frame repeated ``future``
        # times, through the same embedding.  Training: one embedding call
        # per stream over [past frames; query frames], so dropout is drawn per
        # query token and batch norm pools both (the published code embeds
        # the two sequences in separate calls).  Evaluation: without dropout
        # and with running statistics every query token's embedding *equals*
        # the last past frame's, so it is broadcast instead of recomputed.
        # ``query_embedding="broadcast"`` does the same in training (one
        # dropout mask shared by the query tokens; about 5x less embedding
        # work per step — the speed switch of the small CPU config).
        p = traj_past.shape[1]
        embed_p = L.GCNEmbedding(c.d_pose, c.gcn_hidden, c.dropout, c.gcn_blocks, name="pose_embedding")
        embed_t = L.GCNEmbedding(c.d_traj, c.gcn_hidden, c.dropout, c.gcn_blocks, name="traj_embedding")
        if train and c.query_embedding == "repeat":
            emb_p = embed_p(jnp.concatenate([pose_past, q_pose], axis=1), train)  # (B, P+F, Dp)
            emb_t = embed_t(jnp.concatenate([hip, q_hip], axis=1), train)  # (B, P+F, Dt)
        else:
            emb_p = embed_p(pose_past, train)
            emb_t = embed_t(hip, train)
            emb_p = jnp.concatenate([emb_p, _last_frame_query(emb_p, f)], axis=1)
            emb_t = jnp.concatenate([emb_t, _last_frame_query(emb_t, f)], axis=1)
        st = not self.per_layer
        mem_p = L.Encoder(c.layers, c.heads, c.ffn, c.dropout, c.norm, st, name="pose_encoder")(emb_p[:, :p], train)
        mem_t = L.Encoder(c.layers, c.heads, c.ffn_traj or c.ffn, c.dropout, c.norm, st, name="traj_encoder")(
            emb_t[:, :p], train
        )

        # Shared attention (§2.3.1 / Table 2.4 switches).
        new_p, new_t = mem_p, mem_t
        if c.shared_attention in ("both", "bidirectional"):
            new_t = L.CrossStreamAttention(c.heads, c.dropout, name="shared_attn_traj")(mem_t, mem_p, train)
        if c.shared_attention in ("pose_only", "bidirectional"):
            new_p = L.CrossStreamAttention(c.heads, c.dropout, name="shared_attn_pose")(mem_p, mem_t, train)
        mem_p, mem_t = new_p, new_t

        dec_p = L.Decoder(
            c.layers, c.heads, c.ffn, c.dropout, c.decoder_norm, c.decoder_ffn_residual, st, name="pose_decoder"
        )(emb_p[:, p:], mem_p, train)  # (L, B, F, Dp)
        dec_t = L.Decoder(
            c.layers, c.heads, c.ffn_traj or c.ffn, c.dropout, c.decoder_norm, c.decoder_ffn_residual, st,
            name="traj_decoder"
        )(emb_t[:, p:], mem_t, train)  # (L, B, F, Dt)
        if last_only:
            dec_p, dec_t = dec_p[-1:], dec_t[-1:]

        if c.end_attention:
            # The same module on every layer's output: fold layers into batch.
            dec_p = _end_attention(L.EndAttention(c.heads, c.dropout, name="pose_end_attn"), mem_p, dec_p, train)
            dec_t = _end_attention(L.EndAttention(c.heads, c.dropout, name="traj_end_attn"), mem_t, dec_t, train)

        n_l = dec_p.shape[0]
        pose = L.dense(skeleton.POSE_DIM, name="pose_head")(dec_p)  # (L, B, F, 48)
        pose_ref = q_pose
        if c.pose_residual == "mean_blend":
            # The normalisation is one affine map per joint axis for every
            # frame, so the blend in normalised space is the blend in metres.
            blend = self.param("pose_mean_blend", nn.initializers.zeros, (f,), jnp.float32).astype(pose_past.dtype)
            toward = pose_past.mean(axis=1, keepdims=True) - pose_past[:, -1:]  # (B, 1, 16, 3)
            pose_ref = q_pose + blend[None, :, None, None] * toward
        pose = pose.reshape(n_l, b, f, skeleton.POSE_JOINTS, 3) + pose_ref[None]
        traj_ref = q_hip[:, :, 0, :]  # (B, F, 3): the last observed hip (published residual)
        steps = jnp.arange(1, f + 1, dtype=traj_past.dtype)[None, :, None]  # frames ahead, for the velocity references
        ground = jnp.asarray([1.0, 1.0, 0.0], traj_past.dtype)  # keeps x, y; holds the height
        if c.traj_residual == "velocity":
            # Offsets from the constant-velocity extrapolation of the last two
            # hips.  Normalisation is one affine map per axis for every frame,
            # so extrapolating in normalised space is extrapolating in metres.
            traj_ref = traj_ref + steps * (traj_past[:, -1:] - traj_past[:, -2:-1])
        elif c.traj_residual == "mean_velocity":
            # Offsets from constant velocity at the mean ground-plane velocity
            # of the observed hips (z, the height, held at its last value):
            # the last-frame difference carries the gait's sway and bob, which
            # extrapolated over 2 s costs more than it tells (on the carried
            # CMU walks the mean horizontal velocity extrapolates 11-30 % better).
            vel = (traj_past[:, -1:] - traj_past[:, :1]) / max(traj_past.shape[1] - 1, 1)
            vel = vel * ground
            traj_ref = traj_ref + steps * vel
        elif c.traj_residual == "mixed_velocity":
            # Offsets from constant velocity at a learned convex mix of the
            # ground-plane velocities over the last k = 1..P-1 frames (height
            # held); training picks the balance.
            vel = L.mixed_ground_velocity(self, traj_past, "traj_velocity_mix")
            traj_ref = traj_ref + steps * vel[:, None]
        traj = L.dense(3, name="traj_head")(dec_t) + traj_ref[None]  # (L, B, F, 3)
        return jnp.moveaxis(traj, 0, 1), jnp.moveaxis(pose, 0, 1)


def check_inputs(traj_past: Any, pose_past: Any) -> None:
    """Raise ``ValueError`` unless ``traj_past (B, P, 3)``, ``pose_past (B, P, 16, 3)``."""
    ts, ps = getattr(traj_past, "shape", None), getattr(pose_past, "shape", None)
    if ts is None or len(ts) != 3 or ts[-1] != 3:
        raise ValueError(f"traj_past must have shape (B, P, 3), got {ts}")
    if ps is None or len(ps) != 4 or ps[-2:] != (skeleton.POSE_JOINTS, 3):
        raise ValueError(f"pose_past must have shape (B, P, {skeleton.POSE_JOINTS}, 3), got {ps}")
    if ts[:2] != ps[:2]:
        raise ValueError(f"traj_past {ts} and pose_past {ps} disagree in batch or frames")
    if ts[1] < 1:
        raise ValueError("need at least one observed frame")


def trajectory_error(diff: jax.Array, traj_loss: str) -> jax.Array:
    """Per-frame hip error of ``diff (..., 3)`` (prediction − truth) -> ``(...)``: the per-axis squared
    error's mean (``"mse"``) or the distance (``"euclidean"``; a floored sqrt: a finite gradient where a
    prediction is exact)."""
    if traj_loss not in TRAJ_LOSS:
        raise ValueError(f"traj_loss must be one of {TRAJ_LOSS}, got {traj_loss!r}")
    if traj_loss == "euclidean":
        return jnp.sqrt(jnp.sum(diff**2, axis=-1) + 1e-8)
    return jnp.mean(diff**2, axis=-1)


def stpotr_loss(
    traj_pred: jax.Array,
    pose_pred: jax.Array,
    traj_true: jax.Array,
    pose_true: jax.Array,
    pose_weight: float = 1.0,
    traj_weight: float = 1.0,
    traj_loss: str = "mse",
) -> dict[str, jax.Array]:
    """Deep-supervised MSE in normalised space (prediction notes).

    Args:
      traj_pred: ``(B, L, F, 3)``; pose_pred: ``(B, L, F, 16, 3)`` — every
        decoder layer's prediction.
      traj_true: ``(B, F, 3)``; pose_true: ``(B, F, 16, 3)``.
    Returns:
      scalars: ``loss`` = mean over layers of ``pose_weight·MSE_pose +
      traj_weight·MSE_traj``; ``pose_loss``/``traj_loss`` (layer means);
      ``pose_loss_last``/``traj_loss_last`` (last layer, what inference uses).
      ``traj_loss="euclidean"``: the trajectory term is the mean per-frame
      distance ``||traj_pred - traj_true||_2`` instead of the per-axis MSE.
    """
    if traj_true.shape[-2] != traj_pred.shape[-2]:
        raise ValueError(f"target has {traj_true.shape[-2]} future frames, the model predicts {traj_pred.shape[-2]}")
    pose_l = jnp.mean((pose_pred - pose_true[:, None]) ** 2, axis=(0, 2, 3, 4))  # (L,)
    traj_l = jnp.mean(trajectory_error(traj_pred - traj_true[:, None], traj_loss), axis=(0, 2))  # (L,)
    per_layer = pose_weight * pose_l + traj_weight * traj_l
    return {
        "loss": jnp.mean(per_layer),
        "pose_loss": jnp.mean(pose_l),
        "traj_loss": jnp.mean(traj_l),
        "pose_loss_last": pose_l[-1],
        "traj_loss_last": traj_l[-1],
    }


class STPOTRTask:
    """STPOTR behind the :class:`~jaxfollow.training.task.Task` seam.

    ``STPOTRTask(config)`` with the full config dict (``model`` section
    ``name: stpotr``; ``data.past``/``data.future``; ``optim`` and
    ``train.steps`` for the optimiser; ``train.select_metric``, default
    ``"loss"``, for model selection).  Methods are pure and written for a
    global batch; the caller jits (and shards) them.  Deterministic:
    ``max_samples`` is 1.
    """

    max_samples = 1

    def __init__(self, config: dict):
        self.config = config
        self.model_config = STPOTRConfig.from_config(config)
        self.model = STPOTR(self.model_config)
        self._per_layer_model = STPOTR(self.model_config, per_layer=True)
        train_cfg = config.get("train") or {}
        self.select_metric = str(train_cfg.get("select_metric") or "loss")
        self.ema = ema_decay(config)
        self._init = jax.jit(self.model.init, static_argnames="train")

    # -- seam ---------------------------------------------------------------
    def make_optimizer(self) -> optax.GradientTransformation:
        """AdamW of thesis §2.3.2.3 from ``config["optim"]`` over ``config["train"]["steps"]`` steps."""

        cfg = self.config
        steps = (cfg.get("train") or {}).get("steps")
        return make_optimizer(cfg.get("optim") or {}, None if steps is None else int(steps))

    def init(self, key: jax.Array, example: WindowBatch) -> TrainState:
        """Parameters from ``example`` (only its shapes matter) and the optimiser state."""
        k_param, k_drop = jax.random.split(key)
        variables = self._init(
            {"params": k_param, "dropout": k_drop}, jnp.asarray(example.traj_past), jnp.asarray(example.pose_past), train=False
        )
        fields = dict(apply_fn=self.model.apply, params=variables["params"], tx=self.make_optimizer(),
                      batch_stats=variables.get("batch_stats", {}))
        if self.ema:
            return EMATrainState.create(**fields, ema_params=variables["params"])
        return TrainState.create(**fields)

    def train_step(self, state: TrainState, batch: WindowBatch, key: jax.Array) -> tuple[TrainState, dict[str, jax.Array]]:
        """One AdamW (or any ``state.tx``) step on a normalised batch.

        Dropout is on; its key is ``fold_in(key, state.step)``, so the same
        ``key`` may be passed every step.  Batch-norm statistics are updated.
        Metrics: the :func:`stpotr_loss` scalars plus ``grad_norm``.
        """
        c = self.model_config
        drop_key = jax.random.fold_in(key, state.step)

        def loss_fn(params):
            (traj, pose), updates = state.apply_fn(
                {"params": params, "batch_stats": state.batch_stats},
                batch.traj_past,
                batch.pose_past,
                train=True,
                rngs={"dropout": drop_key},
                mutable=["batch_stats"],
            )
            m = stpotr_loss(traj, pose, batch.traj_future, batch.pose_future, c.pose_weight, c.traj_weight,
                            c.traj_loss)
            return m["loss"], (m, updates)

        (_, (metrics, updates)), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params)
        state = state.apply_gradients(grads=grads, batch_stats=updates.get("batch_stats", state.batch_stats))
        if self.ema:
            state = ema_update(state, self.ema)
        return state, {**metrics, "grad_norm": optax.tree.norm(grads)}

    def eval_step(self, state: TrainState, batch: WindowBatch, key: jax.Array | None = None) -> dict[str, jax.Array]:
        """Deterministic losses on a normalised batch (``key`` unused)."""
        c = self.model_config
        traj, pose = self.apply(self._eval_params(state), state.batch_stats, batch.traj_past, batch.pose_past)
        return stpotr_loss(traj, pose, batch.traj_future, batch.pose_future, c.pose_weight, c.traj_weight,
                            c.traj_loss)

    def inference_params(self, state: TrainState) -> dict:
        """``{"params", "batch_stats"}``: what :meth:`infer` needs (the
        weight average when ``train.ema`` is on)."""
        return {"params": self._eval_params(state), "batch_stats": state.batch_stats}

    def _eval_params(self, state: TrainState) -> Any:
        """The weights validation and inference use: ``ema_params`` when ``train.ema > 0``."""
        return state.ema_params if self.ema else state.params

    def infer(self, variables: dict, traj_past: jax.Array, pose_past: jax.Array, key: jax.Array | None = None,
              n_samples: int = 1) -> tuple[jax.Array, jax.Array]:
        """Normalised past -> ``traj (B, 1, F, 3)``, ``pose (B, 1, F, 16, 3)``.

        The last decoder layer's prediction with a samples axis of 1
        (deterministic; ``key`` unused, ``n_samples`` must be 1).
        """
        if n_samples != 1:
            raise ValueError(f"STPOTR is deterministic: it draws at most 1 sample, got n_samples={n_samples}")
        traj, pose = self.predict(variables["params"], variables["batch_stats"], traj_past, pose_past)
        return traj[:, None], pose[:, None]

    def predict(self, params: Any, batch_stats: Any, traj_past: jax.Array, pose_past: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Normalised ``traj_past (B, P, 3)``, ``pose_past (B, P, 16, 3)`` ->
        normalised ``traj_future (B, F, 3)``, ``pose_future (B, F, 16, 3)``
        from the last decoder layer; deterministic.  ``params`` stacked (as trained) or per layer
        (:meth:`inference_layout`)."""
        variables = {"params": params, "batch_stats": batch_stats}
        model = self._per_layer_model if L.is_per_layer(params) else self.model
        traj, pose = model.apply(variables, traj_past, pose_past, train=False, last_only=True)
        return traj[:, -1], pose[:, -1]

    def inference_layout(self, variables: dict) -> dict:
        """``variables`` (:meth:`inference_params`) with the layer stacks split per layer
        (:func:`~jaxfollow.models.layers.per_layer_params`): what :meth:`infer` runs fastest at small batch."""
        return L.per_layer_params(variables)

    # -- helpers ------------------------------------------------------------
    def apply(self, params: Any, batch_stats: Any, traj_past: jax.Array, pose_past: jax.Array, train: bool = False, key=None):
        """All decoder layers' predictions ``(B, L, F, 3)``, ``(B, L, F, 16, 3)``.

        ``train=False`` (default): no dropout, batch norm from running stats.
        ``train=True`` needs ``key`` (dropout) and discards the updated stats.
        """
        variables = {"params": params, "batch_stats": batch_stats}
        if train:
            if key is None:
                raise ValueError("apply(train=True) needs a dropout key")
            out, _ = self.model.apply(
                variables, traj_past, pose_past, train=True, rngs={"dropout": key}, mutable=["batch_stats"]
            )
            return out
        return self.model.apply(variables, traj_past, pose_past, train=False)


def param_count(params: Any) -> int:
    """Number of scalars in a parameter pytree."""
    return int(sum(x.size for x in jax.tree_util.tree_leaves(params)))


__all__ = ["STPOTR", "STPOTRConfig", "STPOTRTask", "SHARED_ATTENTION", "stpotr_loss", "check_inputs", "param_count"]
