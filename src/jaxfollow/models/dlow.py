"""The adapted DLow baseline of Tables 2.1/2.2 (thesis §2.2.3.2): DLow with the hip as one more joint.

DLow (Yuan & Kitani, 2020) in two stages, here one Task trained by the shared
loop in one run (stage by step: ``model.cvae_steps``):

1. **CVAE** (steps ``< cvae_steps``): GRU encoders of the observed and the
   future motion, a Gaussian posterior ``q(z | past, future)`` (MLP), and a
   GRU decoder that rolls out the future from ``[h_past, z]`` and its
   previous frame (residual, :class:`~jaxfollow.models.layers.Rollout`).
   Loss per window: ``Σ (ŷ - y)² + beta·KL(q || N(0, I))``.
2. **DLow mapping** (steps ``>= cvae_steps``; the CVAE is frozen): a GRU
   encoder of the past and an MLP give N affine maps ``z_k = a_k ⊙ ε + b_k``
   of one ``ε ~ N(0, I)`` per window; the N decoded futures are trained with
   ``div_weight·E_{i<j} exp(-||Y_i - Y_j||² / d_scale)`` (DLow's diversity
   loss) ``+ recon_weight·min_k ||Y_k - y||² + kl_weight·mean_k KL(N(b_k, a_k²) || N(0, I))``.

"Adapted" (Table 2.2): a frame is the hip trajectory (3) and the 16-joint
pose (48) of the normalised model-frame window, 51 values: the hip is
predicted as one more joint.  ``select_metric`` is ``"ade_n"`` (best-of-N
pose + trajectory ADE, normalised units); it is ``inf`` until the mapping
has trained, so the best checkpoint comes from stage 2.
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
from jaxfollow.data.windows import FUTURE, PAST, WindowBatch
from jaxfollow.models import diverse, layers as L
from jaxfollow.models.layers import Rollout
from jaxfollow.models.stpotr import check_inputs
from jaxfollow.training.optim import make_optimizer
from jaxfollow.training.task import check_n_samples

FRAME = 3 + skeleton.POSE_DIM  # hip + pose per frame: 51


@dataclasses.dataclass(frozen=True)
class DLowConfig:
    """Adapted-DLow hyper-parameters (the ``model`` section; ``past``/``future`` from ``data``)."""

    n_samples: int = 10  # N latent codes of the mapping
    nz: int = 128  # latent size
    hidden: int = 128  # GRU width (encoders and decoder)
    mlp: int = 300  # MLP width (posterior and mapping)
    beta: float = 0.1  # KL weight of the CVAE
    cvae_steps: int = 25000  # stage 1 length; the mapping trains after it
    cvae_fraction: float | None = None  # with cvae_steps null: stage 1 is this fraction of train.steps
    d_scale: float = 100.0  # diversity-loss distance scale
    div_weight: float = 25.0
    recon_weight: float = 2.0
    kl_weight: float = 1.0
    past: int = PAST
    future: int = FUTURE

    def __post_init__(self):
        for name in ("n_samples", "nz", "hidden", "mlp", "past", "future"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"model.{name} must be a positive integer, got {v!r}")
        if self.cvae_steps is None:
            if self.cvae_fraction is None or not 0.0 < float(self.cvae_fraction) < 1.0:
                raise ValueError(f"model.cvae_steps null needs model.cvae_fraction in (0, 1), got {self.cvae_fraction!r}")
        elif isinstance(self.cvae_steps, bool) or not isinstance(self.cvae_steps, int) or self.cvae_steps < 0:
            raise ValueError(f"model.cvae_steps must be an integer >= 0, got {self.cvae_steps!r}")
        for name in ("beta", "div_weight", "recon_weight", "kl_weight"):
            if float(getattr(self, name)) < 0:
                raise ValueError(f"model.{name} must be >= 0, got {getattr(self, name)!r}")
        if float(self.d_scale) <= 0:
            raise ValueError(f"model.d_scale must be positive, got {self.d_scale!r}")

    @classmethod
    def from_config(cls, config: dict) -> "DLowConfig":
        """From the full config dict (``model`` section, ``name: dlow``; ``data.past``/``data.future``)."""
        c = diverse.model_options(cls, config, "DLow")
        if c.cvae_steps is None:  # the CVAE for a fraction of this run's steps (train.steps)
            steps = int((config.get("train") or {}).get("steps", 0))
            c = dataclasses.replace(c, cvae_steps=max(1, int(float(c.cvae_fraction) * steps)))
        return c


def to_frames(traj: jax.Array, pose: jax.Array) -> jax.Array:
    """``traj (B, T, 3)``, ``pose (B, T, 16, 3)`` -> ``(B, T, 51)``: the hip as one more joint."""
    return jnp.concatenate([traj, pose.reshape(pose.shape[:2] + (skeleton.POSE_DIM,))], axis=-1)


def from_frames(y: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(..., 51)`` -> ``traj (..., 3)``, ``pose (..., 16, 3)``."""
    return y[..., :3], y[..., 3:].reshape(y.shape[:-1] + (skeleton.POSE_JOINTS, 3))


class _GRUEncoder(nn.Module):
    """GRU over a sequence ``(B, T, D)`` -> last hidden state ``(B, hidden)``."""

    hidden: int

    @nn.compact
    def __call__(self, x):
        carry, _ = nn.RNN(L.gru_cell(self.hidden), return_carry=True, name="rnn")(x)
        return carry


class _MLP(nn.Module):
    """Two tanh layers (DLow's MLP) then a linear output."""

    hidden: int
    out: int

    @nn.compact
    def __call__(self, x):
        x = jnp.tanh(L.dense(self.hidden, name="fc1")(x))
        x = jnp.tanh(L.dense(self.hidden, name="fc2")(x))
        return L.dense(self.out, name="out")(x)


class CVAE(nn.Module):
    """DLow's conditional VAE on 51-D frames.  Methods: ``encode_past (B, P, 51) -> (B, H)``,
    ``posterior(h, y (B, F, 51)) -> (mu, logvar) (B, nz)``, ``decode(h, z (B, K, nz), last (B, 51))
    -> (B, K, F, 51)``; ``__call__(x, y, eps)`` runs all three (reconstruction, mu, logvar)."""

    cfg: DLowConfig

    def setup(self):
        c = self.cfg
        self.past_enc = _GRUEncoder(c.hidden)
        self.future_enc = _GRUEncoder(c.hidden)
        self.post = _MLP(c.mlp, 2 * c.nz)
        self.dec_init = L.dense(c.hidden)
        self.dec = Rollout(c.hidden, FRAME)

    def encode_past(self, x):
        return self.past_enc(x)

    def posterior(self, h, y):
        out = self.post(jnp.concatenate([h, self.future_enc(y)], axis=-1))
        return out[..., : self.cfg.nz], out[..., self.cfg.nz:]

    def decode(self, h, z, last):
        b, k = z.shape[:2]
        f = self.cfg.future
        cond = jnp.concatenate([jnp.broadcast_to(h[:, None], (b, k, h.shape[-1])), z], axis=-1).reshape(b * k, -1)
        first = jnp.broadcast_to(last[:, None], (b, k, FRAME)).reshape(b * k, FRAME)
        y = self.dec(jnp.tanh(self.dec_init(cond)), first, jnp.broadcast_to(cond[:, None], (b * k, f, cond.shape[-1])),
                     jnp.broadcast_to(first[:, None], (b * k, f, FRAME)), jnp.zeros((b * k, f), bool))
        return y.reshape(b, k, f, FRAME)

    def __call__(self, x, y, eps):
        h = self.encode_past(x)
        mu, logvar = self.posterior(h, y)
        z = mu + jnp.exp(0.5 * logvar) * eps
        return self.decode(h, z[:, None], x[:, -1])[:, 0], mu, logvar


class Mapping(nn.Module):
    """DLow's mapping: past ``(B, P, 51)`` -> ``a, b (B, N, nz)`` of ``z_k = a_k ⊙ ε + b_k``."""

    cfg: DLowConfig

    @nn.compact
    def __call__(self, x):
        c = self.cfg
        out = _MLP(c.mlp, c.n_samples * 2 * c.nz, name="mlp")(_GRUEncoder(c.hidden, name="enc")(x))
        out = out.reshape(x.shape[0], c.n_samples, 2 * c.nz)
        return out[..., : c.nz], out[..., c.nz:]


class DLowState(struct.PyTreeNode):
    """CVAE and mapping parameters with their optimisers (``cvae_tx``/``mapping_tx`` static)."""

    step: jax.Array
    cvae: Any
    mapping: Any
    cvae_opt: Any
    mapping_opt: Any
    cvae_tx: optax.GradientTransformation = struct.field(pytree_node=False)
    mapping_tx: optax.GradientTransformation = struct.field(pytree_node=False)


def diversity_loss(y: jax.Array, d_scale: float) -> jax.Array:
    """DLow's diversity loss ``mean_{i<j} exp(-||Y_i - Y_j||² / d_scale)``; ``y (B, N, ...)``, N >= 2."""
    b, n = y.shape[:2]
    if n < 2:
        raise ValueError(f"the diversity loss needs at least 2 samples, got N={n}")
    flat = y.reshape(b, n, -1)
    sq = jnp.sum((flat[:, :, None] - flat[:, None, :]) ** 2, axis=-1)  # (B, N, N)
    i, j = jnp.triu_indices(n, 1)
    return jnp.mean(jnp.exp(-sq[:, i, j] / d_scale))


def _kl(mu: jax.Array, logvar: jax.Array) -> jax.Array:
    """``KL(N(mu, e^logvar) || N(0, I))`` summed over the last axis."""
    return 0.5 * jnp.sum(jnp.exp(logvar) + mu**2 - 1.0 - logvar, axis=-1)


class DLowTask:
    """Adapted DLow behind the :class:`~jaxfollow.training.task.Task` seam (stages by step, see the module docstring).

    ``DLowTask(config)``: ``model`` section ``name: dlow``; both optimisers
    from the ``optim`` section.  ``max_samples`` is N; ``infer`` draws ``ε``
    from its key and decodes the first ``n_samples`` codes.
    """

    select_metric = "ade_n"

    def __init__(self, config: dict):
        self.config = config
        self.model_config = c = DLowConfig.from_config(config)
        self.max_samples = c.n_samples
        self.cvae = CVAE(c)
        self.mapping = Mapping(c)

    def init(self, key: jax.Array, example: WindowBatch) -> DLowState:

        c = self.model_config
        kc, km = jax.random.split(key)
        x = to_frames(example.traj_past, example.pose_past)
        y = to_frames(example.traj_future, example.pose_future)
        cvae = self.cvae.init(kc, x, y, jnp.zeros((x.shape[0], c.nz)))["params"]
        mapping = self.mapping.init(km, x)["params"]
        steps = (self.config.get("train") or {}).get("steps")
        optim = self.config.get("optim") or {}
        ctx = make_optimizer(optim, None if steps is None else int(steps))
        mtx = make_optimizer(optim, None if steps is None else int(steps))
        return DLowState(jnp.zeros((), jnp.int32), cvae, mapping, ctx.init(cvae), mtx.init(mapping), ctx, mtx)

    def _samples(self, cvae, mapping, x, eps, n):
        """Decoded futures of the first ``n`` mapped codes: ``(B, n, F, 51)``, with ``a``, ``b``."""
        h = self.cvae.apply({"params": cvae}, x, method=CVAE.encode_past)
        a, b = self.mapping.apply({"params": mapping}, x)
        a, b = a[:, :n], b[:, :n]
        z = a * eps[:, None] + b
        return self.cvae.apply({"params": cvae}, h, z, x[:, -1], method=CVAE.decode), a, b

    def train_step(self, state: DLowState, batch: WindowBatch, key: jax.Array) -> tuple[DLowState, dict]:
        """A CVAE step while ``step < cvae_steps``, else a mapping step (CVAE frozen)."""
        c = self.model_config
        x = to_frames(batch.traj_past, batch.pose_past)
        y = to_frames(batch.traj_future, batch.pose_future)
        eps = jax.random.normal(jax.random.fold_in(key, state.step), (x.shape[0], c.nz))

        def cvae_step(st):
            def obj(p):
                rec, mu, logvar = self.cvae.apply({"params": p}, x, y, eps)
                recon = jnp.mean(jnp.sum((rec - y) ** 2, axis=(1, 2)))
                kl = jnp.mean(_kl(mu, logvar))
                return recon + c.beta * kl, (recon, kl)

            (loss, (recon, kl)), g = jax.value_and_grad(obj, has_aux=True)(st.cvae)
            upd, opt = st.cvae_tx.update(g, st.cvae_opt, st.cvae)
            st = st.replace(cvae=optax.apply_updates(st.cvae, upd), cvae_opt=opt)
            return st, {"loss": loss, "recon": recon, "kl": kl, "diversity": jnp.zeros(()), "stage": jnp.ones(())}

        def mapping_step(st):
            cvae = jax.lax.stop_gradient(st.cvae)

            def obj(p):
                ys, a, b = self._samples(cvae, p, x, eps, c.n_samples)
                recon = jnp.mean(jnp.min(jnp.sum((ys - y[:, None]) ** 2, axis=(2, 3)), axis=1))
                kl = jnp.mean(_kl(b, jnp.log(a**2 + 1e-8)))
                div = diversity_loss(ys, c.d_scale) if c.n_samples >= 2 else jnp.zeros(())
                return c.div_weight * div + c.recon_weight * recon + c.kl_weight * kl, (recon, kl, div)

            (loss, (recon, kl, div)), g = jax.value_and_grad(obj, has_aux=True)(st.mapping)
            upd, opt = st.mapping_tx.update(g, st.mapping_opt, st.mapping)
            st = st.replace(mapping=optax.apply_updates(st.mapping, upd), mapping_opt=opt)
            return st, {"loss": loss, "recon": recon, "kl": kl, "diversity": div, "stage": 2.0 * jnp.ones(())}

        new, metrics = jax.lax.cond(state.step < c.cvae_steps, cvae_step, mapping_step, state)
        return new.replace(step=state.step + 1), metrics

    def eval_step(self, state: DLowState, batch: WindowBatch, key: jax.Array) -> dict:
        """Best-of-N metrics (:func:`~jaxfollow.models.diverse.sample_metrics`); ``ade_n`` is ``inf``
        until the mapping has trained."""
        traj, pose = self.infer(self.inference_params(state), batch.traj_past, batch.pose_past, key, self.max_samples)
        m = diverse.sample_metrics(traj, pose, batch.traj_future, batch.pose_future)
        m["ade_n"] = jnp.where(state.step > self.model_config.cvae_steps, m["ade_n"], jnp.inf)
        return m

    def inference_params(self, state: DLowState) -> dict:
        """``{"cvae", "mapping"}`` parameters."""
        return {"cvae": state.cvae, "mapping": state.mapping}

    def infer(self, variables: dict, traj_past: jax.Array, pose_past: jax.Array, key: jax.Array,
              n_samples: int | None = None) -> tuple[jax.Array, jax.Array]:
        """Normalised past -> ``traj (B, n, F, 3)``, ``pose (B, n, F, 16, 3)`` (``ε`` from ``key``)."""
        check_inputs(traj_past, pose_past)
        n = check_n_samples(self.max_samples if n_samples is None else n_samples, self.max_samples, "DLow")
        if key is None:
            raise ValueError("DLow samples need a PRNG key")
        x = to_frames(traj_past, pose_past)
        eps = jax.random.normal(key, (x.shape[0], self.model_config.nz))
        ys, _, _ = self._samples(variables["cvae"], variables["mapping"], x, eps, n)
        return from_frames(ys)


__all__ = ["CVAE", "DLowConfig", "DLowState", "DLowTask", "Mapping", "diversity_loss", "from_frames", "to_frames"]
