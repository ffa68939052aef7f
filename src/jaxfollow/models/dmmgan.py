"""DMMGAN, MMGAN and HipOnly: diverse multi-motion prediction with a WGAN-GP (thesis §2.2).

There is no public DMMGAN code; thesis §2.2.2 is the specification.  Inputs are normalised model-frame windows
(:class:`~jaxfollow.data.windows.WindowBatch`).

* **3D pose module** (§2.2.2.1.1, Fig. 2.9): each observed pose (48-D) is embedded linearly and a transformer
  encoder (:class:`~.layers.Encoder`) runs over the ``P`` frames; its flattened memory maps to the latent
  ``l_E``; a learned mapping gives the N priors ``z = f(l_E)`` (no noise: the samples differ because the
  generators do).  N GRU generators with separate weights are one ``nn.vmap``-ed module (parameters with a
  leading N axis); each rolls out the ``F`` future poses with ``nn.scan``, feeding back its previous output
  (residual: pose_t = input_t + Dense(h_t)), or the ground-truth previous frame at the steps marked for
  teacher forcing.
* **Hip prediction module** (§2.2.2.1.2, Fig. 2.10b): a transformer encoder over the observed hips gives
  ``l_H`` (``P·σ`` values), another over a predicted pose sequence gives ``l_{P,i}`` per future frame; a GRU
  takes ``[l_{P,i}, l_H, previous hip]`` and outputs the hip at frame ``i`` (residual on the previous hip;
  with ``hip_residual: mixed_velocity`` on the previous hip plus a constant ground-plane velocity, a learned
  mix of the observed ones, as STPOTR's ``traj_residual``).  Run on each of the N pose samples.
  HipOnly (Table 2.2): without the pose encoder (input ``[l_H, previous hip]``), so its N trajectories coincide
  (centred, they are the base's).
* **Critic** (§2.2.2.1.3): a transformer encoder over the whole motion, observed and predicted frames (hip 3 +
  pose 48 per frame), mean-pooled to one score; WGAN-GP (eqs. 2.2–2.4).
* **Training** (§2.2.2.2): per train step one generator update (``optim`` section) against the current critic,
  then ``critic_steps`` critic updates (own optimiser, ``model.critic_optim`` over ``optim``) on that forward
  pass's detached samples; both in one :class:`GANState`.  Generator loss: ``adv_weight·L_g +
  best_weight·L_best + tf_weight·L_TF + sim_weight·L_sim + joint_weight·L_joint`` (``L_joint`` on bone lengths
  in metres: the task needs the training statistics, see :class:`DMMGANTask`); ``L_best`` (eq. 2.5) and
  ``L_TF`` act on sample Γ (eq. 2.6) — ``L_TF`` is the same MSE on a second roll-out in which each step feeds
  the ground truth with probability ``tf_prob`` (pose and hip GRUs); ``L_sim`` (eqs. 2.8–2.11) only for steps
  ``< sim_steps`` (M; ``None``: every step); MMGAN has no ``L_sim``.  Losses in
  :mod:`jaxfollow.models.diverse`. Beyond the thesis, off in ``configs/dmmgan.yaml`` and on in
  ``configs/dmmgan_small.yaml`` (``docs/experiments.md``): ``sim_cap``, a bound on eq. 2.11's ``distPenalize``
  so that ``L_sim`` is bounded below and can stay on for the whole run (``sim_steps: null``; unbounded it
  diverged, and off after M steps the samples fall back to MMGAN's diversity), and, where they measured
  better, ``hip_residual: mixed_velocity`` and ``train.ema`` (a Polyak average of the generator that
  validation and inference read).  Also an option, off in both: ``best_relax`` ε, a relaxed ``L_best``
  ``(1-ε)·L_best + ε·`` the mean over all N samples.
* **Refining a trained STPOTR** (``model.base``, not in the thesis; the main job's form): the base's
  prediction (frozen weights in the state) conditions every step of the pose and hip GRUs, which roll out
  offsets from it, their output layers starting at zero: each sample starts as the base's prediction.
  ``centre``: each window's N samples shifted so that their mean is the base's prediction (the spread learned,
  the centre the base's).

The variant is ``model.name``: ``dmmgan``, ``mmgan`` (no similarity loss) or ``hiponly`` (hip module without
the predicted-pose input).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxfollow import skeleton
from jaxfollow.data.windows import FUTURE, NormStats, PAST, WindowBatch
from jaxfollow.models import diverse, layers as L
from jaxfollow.models.layers import Rollout
from jaxfollow.models.stpotr import check_inputs, STPOTRTask, TRAJ_LOSS
from jaxfollow.training.config import with_defaults
from jaxfollow.training.optim import make_optimizer
from jaxfollow.training.task import check_n_samples, ema_average, ema_decay

VARIANTS = ("dmmgan", "mmgan", "hiponly")
HIP_RESIDUAL = ("last", "mixed_velocity")


@dataclasses.dataclass(frozen=True)
class DMMGANConfig:
    """DMMGAN hyper-parameters (the ``model`` section; ``past``/``future`` from ``data``).

    Sizes the thesis leaves open are choices of ``configs/dmmgan.yaml``.
    """

    variant: str = "dmmgan"
    n_samples: int = 10  # N generators (thesis: N = 10)
    d_model: int = 256  # pose encoder width
    layers: int = 4
    heads: int = 8
    ffn: int = 1024
    dropout: float = 0.1
    norm: str = "pre"
    latent: int = 256  # l_E
    z_dim: int = 64  # one prior z_n
    gru_hidden: int = 256
    hip_d: int = 64  # σ, the hip module's encoder width
    hip_layers: int = 2
    hip_heads: int = 4
    hip_ffn: int = 256
    hip_gru_hidden: int = 128
    hip_detach_pose: bool = True  # the hip losses do not train the pose module through its samples
    hip_residual: str = "last"  # hip GRU outputs offsets from: last (the previous hip) | mixed_velocity (+ constant velocity)
    critic_d: int = 128
    critic_layers: int = 2
    critic_heads: int = 4
    critic_ffn: int = 512
    critic_steps: int = 5  # critic updates per generator update
    critic_optim: dict = dataclasses.field(default_factory=dict)  # make_optimizer section
    tf_prob: float = 0.5
    adv_weight: float = 0.1
    gp_weight: float = 10.0  # λ of eq. 2.3
    best_weight: float = 1.0
    best_relax: float = 0.0  # ε of a relaxed best loss: (1-ε)·eq. 2.5 + ε·the mean over all N samples
    tf_weight: float = 1.0
    sim_weight: float = 0.01
    sim_steps: int | None = 20000  # M; None: the whole run
    sim_threshold: float = 0.5  # ε of eq. 2.11
    sim_cap: float | None = None  # distPenalize clipped here (bounded loss); None: eq. 2.10 as written
    joint_weight: float = 0.1
    traj_weight: float = 1.0
    traj_loss: str = "mse"  # the best and teacher-forcing losses' hip term: mse (eq. 2.5) | euclidean (mean distance)
    base: dict | None = None  # the STPOTR config (model + data) whose prediction the generators refine; None: thesis form
    centre: bool = False  # with base: the samples' mean is the base's prediction (no base: no effect)
    past: int = PAST
    future: int = FUTURE

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"DMMGAN variant (model.name) must be one of {VARIANTS}, got {self.variant!r}")
        for name in ("n_samples", "d_model", "layers", "heads", "ffn", "latent", "z_dim", "gru_hidden", "hip_d",
                     "hip_layers", "hip_heads", "hip_ffn", "hip_gru_hidden", "critic_d", "critic_layers",
                     "critic_heads", "critic_ffn", "critic_steps", "past", "future"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"model.{name} must be a positive integer, got {v!r}")
        for d, h in (("d_model", "heads"), ("hip_d", "hip_heads"), ("critic_d", "critic_heads")):
            if getattr(self, d) % getattr(self, h):
                raise ValueError(f"model.{d}={getattr(self, d)} is not divisible by model.{h}={getattr(self, h)}")
        if not 0.0 <= float(self.dropout) < 1.0 or not 0.0 <= float(self.tf_prob) <= 1.0:
            raise ValueError("model.dropout must be in [0, 1) and model.tf_prob in [0, 1]")
        if not 0.0 <= float(self.best_relax) < 1.0:
            raise ValueError(f"model.best_relax must be in [0, 1), got {self.best_relax!r}")
        for name in ("adv_weight", "gp_weight", "best_weight", "tf_weight", "sim_weight", "joint_weight",
                     "traj_weight", "sim_threshold"):
            if float(getattr(self, name)) < 0:
                raise ValueError(f"model.{name} must be >= 0, got {getattr(self, name)!r}")
        if self.sim_cap is not None and not float(self.sim_cap) > float(self.sim_threshold):
            raise ValueError(f"model.sim_cap must be null or above model.sim_threshold={self.sim_threshold}, "
                             f"got {self.sim_cap!r}")
        if self.sim_steps is not None and (isinstance(self.sim_steps, bool) or not isinstance(self.sim_steps, int)
                                           or self.sim_steps < 0):
            raise ValueError(f"model.sim_steps must be null or an integer >= 0, got {self.sim_steps!r}")
        if not isinstance(self.hip_detach_pose, bool):
            raise ValueError("model.hip_detach_pose must be true or false")
        if not isinstance(self.critic_optim, dict):
            raise ValueError("model.critic_optim must be a mapping of optimiser settings (like the optim section)")
        if self.norm not in L.NORMS:
            raise ValueError(f"model.norm must be one of {L.NORMS}, got {self.norm!r}")
        if self.traj_loss not in TRAJ_LOSS:
            raise ValueError(f"model.traj_loss must be one of {TRAJ_LOSS}, got {self.traj_loss!r}")
        if self.hip_residual not in HIP_RESIDUAL:
            raise ValueError(f"model.hip_residual must be one of {HIP_RESIDUAL}, got {self.hip_residual!r}")
        if self.base is not None:
            model, data = (self.base.get(k) or {} for k in ("model", "data")) if isinstance(self.base, dict) else ({}, {})
            if model.get("name") != "stpotr":
                raise ValueError("model.base must be an STPOTR run's config (its model and data sections, "
                                 f"model.name stpotr), got model.name {model.get('name')!r}")
            if (p := int(data.get("past", PAST)), f := int(data.get("future", FUTURE))) != (self.past, self.future):
                raise ValueError(f"model.base predicts {p} -> {f} frames, this model {self.past} -> {self.future}")

    @property
    def use_similarity(self) -> bool:
        return self.variant != "mmgan" and self.sim_weight > 0 and self.n_samples >= 2

    @classmethod
    def from_config(cls, config: dict) -> "DMMGANConfig":
        """From the full config dict: ``model`` (``name`` = the variant) and ``data`` (``past``, ``future``)."""
        return diverse.model_options(cls, config, "DMMGAN", name_field="variant")


# ----------------------------------------------------------------------------- modules


class Generator(nn.Module):
    """One pose generator: prior ``z (B, Z)`` -> hidden state -> :class:`Rollout` of ``F`` poses ``(B, F, 48)``."""

    hidden: int
    zero_out: bool = False

    @nn.compact
    def __call__(self, z, first, gt_prev, tf, cond=None):
        h0 = jnp.tanh(L.dense(self.hidden, name="init")(z))
        return Rollout(self.hidden, first.shape[-1], self.zero_out, name="rollout")(h0, first, cond, gt_prev, tf)


#: N generators with separate weights (leading N axis on every parameter), one fused computation:
#: ``z (N, B, Z)`` and shared ``first``, ``gt_prev``, ``tf``, ``cond`` -> ``(N, B, F, 48)``.
GeneratorBank = nn.vmap(Generator, variable_axes={"params": 0}, split_rngs={"params": True},
                        in_axes=(0, None, None, None, None), out_axes=0)


def _gt_prev(last: jax.Array, future: jax.Array | None, f: int) -> jax.Array:
    """The ground-truth frame before each future step: ``[last, future[:-1]]`` ``(B, F, D)``."""
    if future is None:
        return jnp.broadcast_to(last[:, None], (last.shape[0], f) + last.shape[1:])
    return jnp.concatenate([last[:, None], future[:, :-1]], axis=1)


class PoseModule(nn.Module):
    """3D pose module: ``pose_past (B, P, 16, 3)`` -> N pose samples ``(B, N, F, 16, 3)``.

    With ``pose_future`` and ``tf (B, F)`` it also returns the teacher-forced
    roll-out (same encoder pass); else the second output is ``None``.  With
    ``base (B, F, 16, 3)`` (a deterministic prediction) the generators roll
    out offsets from it, each step given the base's frame.
    ``per_layer``: the encoder takes per-layer parameters (:func:`layers.per_layer_params`).
    """

    cfg: DMMGANConfig
    per_layer: bool = False

    @nn.compact
    def __call__(self, pose_past, train: bool, pose_future=None, tf=None, base=None):
        c = self.cfg
        b, p = pose_past.shape[:2]
        x = pose_past.reshape(b, p, skeleton.POSE_DIM)
        mem = L.Encoder(c.layers, c.heads, c.ffn, c.dropout, c.norm, not self.per_layer, name="encoder")(
            L.dense(c.d_model, name="embed")(x), train)
        l_e = jnp.tanh(L.dense(c.latent, name="latent")(mem.reshape(b, p * c.d_model)))
        z = L.dense(c.n_samples * c.z_dim, name="priors")(l_e).reshape(b, c.n_samples, c.z_dim)  # z = f(l_E)
        z = jnp.moveaxis(z, 1, 0)  # (N, B, Z)
        bank = GeneratorBank(c.gru_hidden, base is not None, name="generators")
        det = None if base is None else base.reshape(b, c.future, skeleton.POSE_DIM)
        first = x[:, -1] if det is None else jnp.zeros_like(x[:, -1])  # offsets from the base start at 0
        last, cond, mask = first, det, jnp.zeros((b, c.future), bool)
        gt_prev = _gt_prev(last, None, c.future)
        if tf is not None:  # free and teacher-forced roll-outs as one batch of 2B windows
            fut = pose_future.reshape(b, c.future, skeleton.POSE_DIM)
            fut = fut if det is None else fut - det
            z = jnp.concatenate([z, z], axis=1)
            last = jnp.concatenate([last, last])
            cond = None if det is None else jnp.concatenate([det, det])
            gt_prev = jnp.concatenate([gt_prev, _gt_prev(first, fut, c.future)])
            mask = jnp.concatenate([mask, tf])
        y = bank(z, last, gt_prev, mask, cond)
        if cond is not None:
            y = y + cond
        y = _to_samples(y, (skeleton.POSE_JOINTS, 3))
        return y[:b], (y[b:] if tf is not None else None)


def _to_samples(y: jax.Array, tail: tuple) -> jax.Array:
    """``(N, B, F, D)`` -> ``(B, N, F) + tail``."""
    y = jnp.moveaxis(y, 0, 1)
    return y.reshape(y.shape[:3] + tail)


class HipModule(nn.Module):
    """Hip prediction module (Fig. 2.10b): ``traj_past (B, P, 3)``, pose samples ``(B, N, F, 16, 3)``
    -> hip samples ``(B, N, F, 3)``; with ``traj_future`` and ``tf`` the hip GRU is teacher-forced.
    ``use_pose=False`` is HipOnly.  With ``base (B, F, 3)`` the GRU rolls out offsets from the base's
    hips, each step given the base's hip (``hip_residual`` unused)."""

    cfg: DMMGANConfig
    use_pose: bool = True
    per_layer: bool = False  # the encoders take per-layer parameters

    @nn.compact
    def __call__(self, traj_past, pose, train: bool, traj_future=None, tf=None, base=None):
        c = self.cfg
        b, n, f = pose.shape[:3]
        p = traj_past.shape[1]
        enc_h = L.Encoder(c.hip_layers, c.hip_heads, c.hip_ffn, c.dropout, c.norm, not self.per_layer, name="hip_encoder")
        l_h = enc_h(L.dense(c.hip_d, name="hip_embed")(traj_past), train).reshape(b, p * c.hip_d)  # (B, P·σ)
        l_h = jnp.broadcast_to(l_h[:, None], (b, n, p * c.hip_d)).reshape(b * n, -1)
        cond = jnp.broadcast_to(l_h[:, None], (b * n, f, l_h.shape[-1]))
        if self.use_pose:
            enc_p = L.Encoder(c.hip_layers, c.hip_heads, c.hip_ffn, c.dropout, c.norm, not self.per_layer,
                              name="pose_encoder")
            l_p = enc_p(L.dense(c.hip_d, name="pose_embed")(pose.reshape(b * n, f, skeleton.POSE_DIM)), train)
            cond = jnp.concatenate([l_p, cond], axis=-1)  # [l_{P,i}, l_H]
        per_sample = lambda x: jnp.broadcast_to(x[:, None], (b, n) + x.shape[1:]).reshape((b * n,) + x.shape[1:])
        last = per_sample(traj_past[:, -1])
        fut = None if traj_future is None else traj_future - (0.0 if base is None else base)
        fut = None if fut is None else per_sample(fut)
        tf = jnp.zeros((b, f), bool) if tf is None else tf
        tf = per_sample(tf)
        h0 = jnp.tanh(L.dense(c.hip_gru_hidden, name="init")(l_h))
        drift = None
        if base is not None:  # offsets from the base's hips
            last, det = jnp.zeros_like(last), per_sample(base)
            cond = jnp.concatenate([cond, det], axis=-1)
        elif c.hip_residual == "mixed_velocity":
            vel = L.mixed_ground_velocity(self, traj_past, "velocity_mix")  # (B, 3)
            drift = per_sample(vel)
        out = Rollout(c.hip_gru_hidden, 3, base is not None, name="rollout")(h0, last, cond, _gt_prev(last, fut, f), tf, drift)
        if base is not None:
            out = out + det
        return out.reshape(b, n, f, 3)


class DMMGANGenerator(nn.Module):
    """Pose module then hip module: ``traj_past (B, P, 3)``, ``pose_past (B, P, 16, 3)`` ->
    ``{"traj": (B, N, F, 3), "pose": (B, N, F, 16, 3)}`` plus ``traj_tf``/``pose_tf``
    (teacher-forced roll-out) when ``tf (B, F)`` and the futures are given.  ``per_layer``: the
    encoders take per-layer parameters (:func:`layers.per_layer_params`; the same numbers).
    ``base``: ``(traj (B, F, 3), pose (B, F, 16, 3))``, a deterministic prediction both modules
    refine (``model.base``), or ``None``."""

    cfg: DMMGANConfig
    per_layer: bool = False

    @nn.compact
    def __call__(self, traj_past, pose_past, train: bool = False, traj_future=None, pose_future=None, tf=None,
                 base=None):
        c = self.cfg
        check_inputs(traj_past, pose_past)
        base_traj, base_pose = (None, None) if base is None else base
        pose, pose_tf = PoseModule(c, self.per_layer, name="pose")(pose_past, train, pose_future, tf, base_pose)
        # (B, N, F, ...) samples about a (B, F, ...) base: shifted so that their mean is the base (model.centre);
        # the teacher-forced roll-out of training (pose_tf, traj_tf) is not shifted
        centred = ((lambda s, d: s - s.mean(1, keepdims=True) + d[:, None]) if c.centre and base is not None
                   else (lambda s, d: s))
        pose = centred(pose, base_pose)
        hip = HipModule(c, use_pose=c.variant != "hiponly", per_layer=self.per_layer, name="hip")
        detach = jax.lax.stop_gradient if c.hip_detach_pose else (lambda x: x)
        if tf is None:
            return {"pose": pose, "traj": centred(hip(traj_past, detach(pose), train, base=base_traj), base_traj)}
        # free and teacher-forced poses through the hip module as one batch of 2B windows
        b = traj_past.shape[0]
        two = lambda u, v: jnp.concatenate([u, v])
        traj = hip(two(traj_past, traj_past), detach(two(pose, pose_tf)), train, two(traj_future, traj_future),
                   two(jnp.zeros_like(tf), tf), None if base_traj is None else two(base_traj, base_traj))
        return {"pose": pose, "traj": centred(traj[:b], base_traj), "pose_tf": pose_tf, "traj_tf": traj[b:]}


class Critic(nn.Module):
    """WGAN critic: whole motions ``traj (M, T, 3)``, ``pose (M, T, 16, 3)`` (observed + future
    frames) -> scores ``(M,)``; transformer encoder without dropout, mean-pooled, linear."""

    cfg: DMMGANConfig

    @nn.compact
    def __call__(self, traj, pose):
        c = self.cfg
        m, t = traj.shape[:2]
        x = jnp.concatenate([traj, pose.reshape(m, t, skeleton.POSE_DIM)], axis=-1)
        mem = L.Encoder(c.critic_layers, c.critic_heads, c.critic_ffn, 0.0, c.norm, name="encoder")(
            L.dense(c.critic_d, name="embed")(x), False)
        return L.dense(1, name="score")(jnp.mean(mem, axis=1))[:, 0]


# ----------------------------------------------------------------------------- task


class GANState(struct.PyTreeNode):
    """Generator and critic with their optimisers (one pytree; ``gen_tx``/``critic_tx`` static).

    ``step``: generator updates done; ``critic_updates``: critic updates done;
    ``gen_ema``: the Polyak average of ``gen`` when ``train.ema > 0`` (what
    validation and inference read), else ``None``; ``base``: the inference
    variables of the STPOTR that ``model.base`` names (frozen), else ``None``.
    """

    step: jax.Array
    critic_updates: jax.Array
    gen: Any
    critic: Any
    gen_opt: Any
    critic_opt: Any
    gen_tx: optax.GradientTransformation = struct.field(pytree_node=False)
    critic_tx: optax.GradientTransformation = struct.field(pytree_node=False)
    gen_ema: Any = None
    base: Any = None


def _motion(traj_past, pose_past, traj, pose):
    """Observed plus future frames: ``(M, P+F, 3)``, ``(M, P+F, 16, 3)``."""
    return jnp.concatenate([traj_past, traj], axis=1), jnp.concatenate([pose_past, pose], axis=1)


def _flat_samples(x: jax.Array) -> jax.Array:
    """``(B, N, ...)`` -> ``(B·N, ...)``."""
    return x.reshape((-1,) + x.shape[2:])


def best_losses(out: dict, pose_true: jax.Array, traj_true: jax.Array, traj_weight: float,
                relax: float = 0.0, traj_loss: str = "mse") -> tuple[dict, jax.Array | None]:
    """``L_best`` (eq. 2.5) and ``L_TF``, both on sample Γ of the free roll-out (eq. 2.6).

    ``out``: the generator's output (``pose (B, N, F, 16, 3)``, ``traj (B, N, F, 3)``; with teacher
    forcing also ``pose_tf``/``traj_tf``); ``pose_true (B, F, 16, 3)``, ``traj_true (B, F, 3)``.
    Returns ``(best, tf)``: :func:`diverse.best_of_n_mse` of the free roll-out (relaxed by ``relax``)
    and the same MSE of the teacher-forced roll-out's sample Γ, not of its own best (``None``
    without a teacher-forced roll-out).
    """
    best = diverse.best_of_n_mse(out["pose"], out["traj"], pose_true, traj_true, traj_weight, relax=relax,
                                 traj_loss=traj_loss)
    if "pose_tf" not in out:
        return best, None
    return best, diverse.best_of_n_mse(out["pose_tf"], out["traj_tf"], pose_true, traj_true, traj_weight,
                                       best["index"], traj_loss=traj_loss)["loss"]


class DMMGANTask:
    """DMMGAN / MMGAN / HipOnly behind the :class:`~jaxfollow.training.task.Task` seam.

    ``DMMGANTask(config, norm=None)``: full config (``model.name`` the
    variant; ``optim`` the generator optimiser, ``model.critic_optim`` over
    it the critic's; ``train.steps`` for cosine schedules).  ``norm``: the
    training statistics, needed by :meth:`train_step` whenever
    ``model.joint_weight > 0``: the joint loss (eqs. 2.12–2.14) compares bone
    lengths of the *denormalised* poses, in metres.  Normalised units are not
    equivalent: the statistics are per joint and per axis
    (``pose = (x - mean_jk) / std_jk``), so a normalised bone vector is
    ``(x_a - mean_a)/std_a - (x_b - mean_b)/std_b``, which is neither a
    rescaled metric bone nor independent of where the bone points.
    :func:`jaxfollow.models.train_diverse` (what
    ``jaxfollow train dmmgan`` and the demo call) builds the task with the
    statistics the training pipeline computes; the registry's
    ``build_task(config)`` has none and serves init and inference.  ``select_metric`` is
    ``"ade_n"`` (best-of-N pose + trajectory ADE, normalised units);
    ``max_samples`` is N (``infer`` with ``n_samples < N`` returns the first
    ``n_samples`` generators; the samples do not depend on the key).
    ``base_variables``: with ``model.base``, the trained STPOTR's inference
    variables that :meth:`init` puts in the state (else random ones of its shape,
    what a checkpoint restore fills in).
    """

    select_metric = "ade_n"

    def __init__(self, config: dict, norm: NormStats | None = None, base_variables: Any = None):
        self.config = config
        self.model_config = c = DMMGANConfig.from_config(config)
        self.base_task = None if c.base is None else STPOTRTask(with_defaults(c.base))
        if base_variables is not None and self.base_task is None:
            raise ValueError("base_variables given but model.base is null")
        self.base_variables = base_variables
        self.max_samples = c.n_samples
        self.norm = norm
        self.generator = DMMGANGenerator(c)
        self._per_layer_generator = DMMGANGenerator(c, per_layer=True)
        self.critic = Critic(c)
        self.ema = ema_decay(config)

    def _optimizers(self):
        steps = (self.config.get("train") or {}).get("steps")
        steps = None if steps is None else int(steps)
        optim = dict(self.config.get("optim") or {})
        return make_optimizer(optim, steps), make_optimizer({**optim, **self.model_config.critic_optim}, steps)

    def init(self, key: jax.Array, example: WindowBatch) -> GANState:
        """Generator and critic parameters from ``example`` (shapes only) and both optimiser states."""
        kg, kc, kd = jax.random.split(key, 3)
        base = self.base_variables
        if self.base_task is not None and base is None:
            base = self.base_task.inference_params(self.base_task.init(jax.random.fold_in(key, 3), example))
        gen = self.generator.init({"params": kg, "dropout": kd}, example.traj_past, example.pose_past, False,
                                  base=self._base(base, example.traj_past, example.pose_past))["params"]
        critic = self.critic.init(kc, *_motion(example.traj_past, example.pose_past, example.traj_future,
                                               example.pose_future))["params"]
        gtx, ctx = self._optimizers()
        zero = jnp.zeros((), jnp.int32)
        return GANState(zero, zero, gen, critic, gtx.init(gen), ctx.init(critic), gtx, ctx,
                        gen_ema=gen if self.ema else None, base=base)

    def _base(self, base: Any, traj_past: jax.Array, pose_past: jax.Array):
        """The base STPOTR's prediction ``(traj (B, F, 3), pose (B, F, 16, 3))``, no gradient; ``None`` without one."""
        if self.base_task is None:
            return None
        traj, pose = self.base_task.infer(base, traj_past, pose_past)
        return jax.lax.stop_gradient(traj[:, 0]), jax.lax.stop_gradient(pose[:, 0])

    def joint_loss(self, pose: jax.Array, pose_true: jax.Array) -> jax.Array:
        """Eqs. 2.12–2.14 on normalised model outputs, in metres² (:func:`diverse.joint_loss` of the denormalised poses).

        ``pose (B, N, F, 16, 3)``, ``pose_true (B, F, 16, 3)``, normalised.

        Raises:
          ValueError: the task has no training statistics (``norm``).
        """
        return diverse.joint_loss(self._metres(pose), self._metres(pose_true))

    def _metres(self, pose: jax.Array) -> jax.Array:
        """Normalised hip-relative poses ``(..., 16, 3)`` -> metres."""
        if self.norm is None:
            raise ValueError("DMMGAN's joint loss (model.joint_weight > 0) compares bone lengths in metres and needs "
                             "the training statistics: train with jaxfollow.models.train_diverse "
                             "(jaxfollow train dmmgan) or DMMGANTask(config, norm=...), or set model.joint_weight=0")
        return self.norm.denormalize_pose(pose)

    def train_step(self, state: GANState, batch: WindowBatch, key: jax.Array) -> tuple[GANState, dict]:
        """One generator update, then ``critic_steps`` critic updates (keys from ``fold_in(key, step)``).

        The generator's forward pass (dropout on) serves both: its gradient
        updates the generator against the current critic, and its samples,
        detached, are the critic's generated motions (one forward per step).
        """
        c = self.model_config
        k_drop, k_tf, k_gp = jax.random.split(jax.random.fold_in(key, state.step), 3)
        b = batch.traj_past.shape[0]
        tp, pp = batch.traj_past, batch.pose_past

        def rep(x):  # (B, ...) -> (B·N, ...): the condition of every sample
            return _flat_samples(jnp.broadcast_to(x[:, None], (b, c.n_samples) + x.shape[1:]))

        tf = jax.random.bernoulli(k_tf, c.tf_prob, (b, c.future)) if c.tf_weight > 0 else None
        base = self._base(state.base, tp, pp)
        # similarity loss for the first M steps (every step without M)
        sim_on = 1.0 if c.sim_steps is None else (state.step < c.sim_steps).astype(jnp.float32)

        def gen_obj(params):
            out = self.generator.apply({"params": params}, tp, pp, True, batch.traj_future, batch.pose_future, tf,
                                       base, rngs={"dropout": k_drop})
            best, tf_loss = best_losses(out, batch.pose_future, batch.traj_future, c.traj_weight, c.best_relax,
                                        c.traj_loss)
            m = {"best": best["loss"], "best_pose": best["pose"], "best_traj": best["traj"]}
            fake = _motion(rep(tp), rep(pp), _flat_samples(out["traj"]), _flat_samples(out["pose"]))
            m["adversarial"] = -jnp.mean(self.critic.apply({"params": state.critic}, *fake))  # eq. 2.4
            total = c.adv_weight * m["adversarial"] + c.best_weight * m["best"]
            if c.joint_weight > 0:  # eqs. 2.12-2.14 on bone lengths in metres
                m["joint"] = self.joint_loss(out["pose"], batch.pose_future)
                total = total + c.joint_weight * m["joint"]
            if tf is not None:
                m["teacher_forcing"] = tf_loss
                total = total + c.tf_weight * m["teacher_forcing"]
            if c.use_similarity:
                m["similarity"] = diverse.similarity_loss(out["pose"], c.sim_threshold, c.sim_cap)
                total = total + sim_on * c.sim_weight * m["similarity"]
            m["loss"] = total
            return total, (m, fake)

        (_, (metrics, fake)), g = jax.value_and_grad(gen_obj, has_aux=True)(state.gen)
        upd, gopt = state.gen_tx.update(g, state.gen_opt, state.gen)

        # -- critic: WGAN-GP (eqs. 2.2-2.3) on the detached samples; the penalty over the whole motion
        fake = jax.lax.stop_gradient(fake)
        real = _motion(tp, pp, batch.traj_future, batch.pose_future)
        real_rep = (rep(real[0]), rep(real[1]))

        def flat(m):
            return jnp.concatenate([m[0], m[1].reshape(m[1].shape[:2] + (-1,))], axis=-1)  # (M, T, 51)

        def unflat(x):
            return x[..., :3], x[..., 3:].reshape(x.shape[:2] + (skeleton.POSE_JOINTS, 3))

        def critic_obj(params, k):
            score = lambda tr, po: self.critic.apply({"params": params}, tr, po)
            gp = diverse.gradient_penalty(lambda x: score(*unflat(x)), flat(real_rep), flat(fake), k)
            return diverse.critic_loss(score(*fake), score(*real), gp, c.gp_weight), gp

        def critic_update(carry, k):
            params, opt = carry
            (loss, gp), grad = jax.value_and_grad(critic_obj, has_aux=True)(params, k)
            cu, opt = state.critic_tx.update(grad, opt, params)
            return (optax.apply_updates(params, cu), opt), (loss, gp)

        (critic, copt), (closs, gps) = jax.lax.scan(critic_update, (state.critic, state.critic_opt),
                                                    jax.random.split(k_gp, c.critic_steps))
        gen = optax.apply_updates(state.gen, upd)
        new = state.replace(step=state.step + 1, critic_updates=state.critic_updates + c.critic_steps,
                            gen=gen, critic=critic, gen_opt=gopt, critic_opt=copt)
        if self.ema:
            new = new.replace(gen_ema=ema_average(state.gen_ema, gen, new.step, self.ema))
        metrics.update(critic_loss=closs[-1], gradient_penalty=gps[-1], gen_grad_norm=optax.tree.norm(g))
        return new, metrics

    def eval_step(self, state: GANState, batch: WindowBatch, key: jax.Array | None = None) -> dict:
        """Best-of-N metrics of :func:`~jaxfollow.models.diverse.sample_metrics` (normalised units)."""
        out = self.generator.apply({"params": self._eval_params(state)}, batch.traj_past, batch.pose_past, False,
                                   base=self._base(state.base, batch.traj_past, batch.pose_past))
        return diverse.sample_metrics(out["traj"], out["pose"], batch.traj_future, batch.pose_future)

    def inference_params(self, state: GANState) -> dict:
        """``{"gen": params}``: the generator alone (no critic, no optimiser state; the
        weight average when ``train.ema`` is on); with ``model.base`` also ``"base"``, the STPOTR's."""
        gen = {"gen": self._eval_params(state)}
        return gen if state.base is None else {**gen, "base": state.base}

    def _eval_params(self, state: GANState) -> Any:
        """The generator weights validation and inference use: ``gen_ema`` when ``train.ema > 0``."""
        return state.gen_ema if self.ema else state.gen

    def infer(self, variables: dict, traj_past: jax.Array, pose_past: jax.Array, key: jax.Array | None = None,
              n_samples: int | None = None) -> tuple[jax.Array, jax.Array]:
        """Normalised past -> ``traj (B, n, F, 3)``, ``pose (B, n, F, 16, 3)``: the first ``n`` of the
        N generators (``n_samples`` default N; ``key`` unused: the priors are learned, not drawn)."""
        n = check_n_samples(self.max_samples if n_samples is None else n_samples, self.max_samples, "DMMGAN")
        gen = self._per_layer_generator if L.is_per_layer(variables["gen"]) else self.generator
        out = gen.apply({"params": variables["gen"]}, traj_past, pose_past, False,
                        base=self._base(variables.get("base"), traj_past, pose_past))
        return out["traj"][:, :n], out["pose"][:, :n]

    def inference_layout(self, variables: dict) -> dict:
        """``variables`` (:meth:`inference_params`) with the encoders' layer stacks split per layer
        (:func:`layers.per_layer_params`): what :meth:`infer` runs fastest at small batch."""
        return L.per_layer_params(variables)


__all__ = ["DMMGANConfig", "DMMGANGenerator", "DMMGANTask", "Critic", "GANState", "Generator", "GeneratorBank",
           "HipModule", "PoseModule", "Rollout", "VARIANTS", "best_losses"]
