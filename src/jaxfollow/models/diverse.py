"""Losses and validation metrics of the diverse N-sample predictors (thesis §2.2.2.2, §2.2.3).

Shared by DMMGAN / MMGAN / HipOnly (:mod:`jaxfollow.models.dmmgan`) and the
adapted DLow baseline (:mod:`jaxfollow.models.dlow`).  Shapes: ``B`` windows,
``N`` samples, ``F`` future frames; poses are the 16 hip-relative joints
``(..., 16, 3)``, trajectories the hip ``(..., 3)``, in whatever consistent
units the caller passes (the Tasks pass normalised model-frame units, except
to :func:`joint_loss`, which DMMGAN feeds denormalised poses in metres).

* :func:`best_index` — Γ of eqs. 2.6–2.7: the sample whose pose sequence has
  the smallest sum over frames and joints of per-joint Euclidean distances
  to the ground truth.
* :func:`best_of_n_mse` — eq. 2.5 on sample Γ (MSE, i.e. the frame mean of
  eq. 2.5's per-frame MSE; the constant factor ``F`` is left to the weight).
* :func:`similarity_loss` — eqs. 2.8–2.11.
* :func:`joint_loss` — eqs. 2.12–2.14 (bone lengths, the edges of
  :data:`jaxfollow.skeleton.BONES`).
* :func:`gradient_penalty`, :func:`critic_loss` — WGAN-GP, eqs. 2.2–2.3.
* :func:`sample_metrics` — best-of-N ADE/FDE (pose and trajectory) and APD
  via :mod:`jaxfollow.metrics`, named with the suffix ``_n`` (normalised units).
* :func:`train_diverse` — ``models.train`` for these families, with the
  DMMGAN task built on the training statistics (its joint loss in metres).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp

from jaxfollow import metrics, skeleton
from jaxfollow.models.stpotr import trajectory_error


def model_options(cls: Any, config: dict, family: str, name_field: str | None = None) -> Any:
    """A model-config dataclass ``cls`` from a full config dict.

    Fields come from the ``model`` section (its ``name`` goes to field
    ``name_field``, or is dropped) and ``data.past``/``data.future``.

    Raises:
      ValueError: no ``model`` section, or an option ``cls`` does not have (naming the known ones).
    """
    if not isinstance(config, dict) or not isinstance(config.get("model"), dict):
        raise ValueError("config must be a dict with a 'model' section")
    model = dict(config["model"])
    name = model.pop("name", None)
    if name_field is not None and name is not None:
        model[name_field] = name
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(model) - fields)
    if unknown:
        known = sorted(fields - {"past", "future", name_field})
        raise ValueError(f"unknown {family} model option(s) {unknown}; known: {known}")
    data = config.get("data") or {}
    for k in ("past", "future"):
        if k in data:
            model[k] = int(data[k])
    return cls(**model)


def _check_samples(pose: jax.Array, name: str = "pose") -> None:
    if pose.ndim != 5 or pose.shape[-2:] != (skeleton.POSE_JOINTS, 3):
        raise ValueError(f"{name} must have shape (B, N, F, {skeleton.POSE_JOINTS}, 3), got {tuple(pose.shape)}")


def sequence_distance(a: jax.Array, b: jax.Array) -> jax.Array:
    """``D`` of eq. 2.7: ``Σ_T Σ_j ||a_Tj - b_Tj||`` over the last three axes ``(F, J, 3)``."""
    return jnp.sum(jnp.linalg.norm(a - b, axis=-1), axis=(-1, -2))


def best_index(pose: jax.Array, pose_true: jax.Array) -> jax.Array:
    """Γ of eq. 2.6: ``pose (B, N, F, 16, 3)``, ``pose_true (B, F, 16, 3)`` -> ``(B,)`` int32."""
    _check_samples(pose)
    return jnp.argmin(sequence_distance(pose, pose_true[:, None]), axis=1).astype(jnp.int32)


def take_sample(x: jax.Array, index: jax.Array) -> jax.Array:
    """``x (B, N, ...)``, ``index (B,)`` -> ``x[b, index[b]]`` ``(B, ...)``."""
    return jnp.take_along_axis(x, index.reshape((-1,) + (1,) * (x.ndim - 1)), axis=1)[:, 0]


def best_of_n_mse(pose: jax.Array, traj: jax.Array, pose_true: jax.Array, traj_true: jax.Array,
                  traj_weight: float = 1.0, index: jax.Array | None = None, relax: float = 0.0,
                  traj_loss: str = "mse") -> dict[str, jax.Array]:
    """Best loss (eq. 2.5) on sample Γ (eq. 2.6, chosen by pose; ``index`` overrides it).

    Args:
      pose: ``(B, N, F, 16, 3)``; traj: ``(B, N, F, 3)``; pose_true ``(B, F, 16, 3)``; traj_true ``(B, F, 3)``.
      relax: ε of a relaxed winner-takes-all: ``loss = (1 - ε)·loss(Γ) + ε·mean_γ loss(γ)``, so the
        samples that lose a window still learn from it a little (0: eq. 2.5 as written).
      traj_loss: ``"mse"`` (eq. 2.5) or ``"euclidean"``: the trajectory term is the mean per-frame
        distance (normalised units), STPOTR's ``model.traj_loss``.
    Returns:
      ``loss = MSE_pose + traj_weight·traj_term`` of sample Γ (relaxed by ``relax``), ``pose``/``traj``
      those two terms of Γ, ``index`` Γ ``(B,)``.
    """
    idx = best_index(pose, pose_true) if index is None else index
    mse_p = jnp.mean((take_sample(pose, idx) - pose_true) ** 2)
    term_t = jnp.mean(trajectory_error(take_sample(traj, idx) - traj_true, traj_loss))
    loss = mse_p + traj_weight * term_t
    if relax:
        every = (jnp.mean((pose - pose_true[:, None]) ** 2)
                 + traj_weight * jnp.mean(trajectory_error(traj - traj_true[:, None], traj_loss)))
        loss = (1.0 - relax) * loss + relax * every
    return {"loss": loss, "pose": mse_p, "traj": term_t, "index": idx}


def similarity_loss(pose: jax.Array, threshold: float, cap: float | None = None) -> jax.Array:
    """Similarity loss, eqs. 2.8–2.11 (mean over the batch).

    Per window: the two distinct samples Γ1, Γ2 with the smallest ``D``
    (eq. 2.8); per joint ``distJoints_j = Σ_T ||O_Tj^Γ1 - O_Tj^Γ2||`` (eq. 2.9);
    ``distPenalize_j`` = 0 below ``threshold`` (ε), else ``distJoints_j``
    (eq. 2.11); loss ``-(1/16) Σ_j distPenalize_j²`` (eq. 2.10, the mean over
    the 16 pose joints).  Needs N >= 2.

    ``cap`` (not in the thesis): ``distPenalize_j`` is clipped at ``cap``, so
    the loss is bounded below by ``-cap²`` and a pair already ``cap`` apart
    gets no more push; ``None`` is eq. 2.10 as written, unbounded below.
    """
    _check_samples(pose)
    n = pose.shape[1]
    if n < 2:
        raise ValueError(f"the similarity loss needs at least 2 samples, got N={n}")
    sg = jax.lax.stop_gradient(pose)
    dist = sequence_distance(sg[:, :, None], sg[:, None, :])  # (B, N, N): eq. 2.8's D
    dist = dist + jnp.where(jnp.eye(n, dtype=bool), jnp.inf, 0.0)
    flat = jnp.argmin(dist.reshape(dist.shape[0], -1), axis=-1)
    g1, g2 = (flat // n).astype(jnp.int32), (flat % n).astype(jnp.int32)
    # eq. 2.9 on the chosen pair only (a norm of a zero difference has no gradient)
    diff = take_sample(pose, g1) - take_sample(pose, g2)
    joints = jnp.sum(jnp.sqrt(jnp.sum(diff**2, axis=-1) + 1e-12), axis=-2)  # (B, 16)
    penal = jnp.where(joints < threshold, 0.0, joints)  # eq. 2.11
    if cap is not None:
        penal = jnp.minimum(penal, cap)
    return jnp.mean(-jnp.mean(penal**2, axis=-1))  # eq. 2.10


def _mean_bone_lengths(pose: jax.Array) -> jax.Array:
    """``(..., F, 16, 3)`` hip-relative -> mean bone length over frames ``(..., 16)`` (eqs. 2.13–2.14)."""
    zeros = jnp.zeros(pose.shape[:-2] + (3,), pose.dtype)
    return jnp.mean(skeleton.bone_lengths(skeleton.merge_hip(zeros, pose)), axis=-2)


def joint_loss(pose: jax.Array, pose_true: jax.Array) -> jax.Array:
    """Joint (bone-length) loss, eqs. 2.12–2.14 (mean over the batch).

    ``J^γ_ij`` and ``J^GT_ij`` are bone lengths averaged over the ``F``
    future frames (the hip at the origin of the hip-relative pose); the loss
    sums ``(J^γ_ij - J^GT_ij)²`` over the bones of :data:`skeleton.BONES`
    and the N samples.  ``pose (B, N, F, 16, 3)``, ``pose_true (B, F, 16, 3)``.
    """
    _check_samples(pose)
    d = _mean_bone_lengths(pose) - _mean_bone_lengths(pose_true)[:, None]  # (B, N, 16)
    return jnp.mean(jnp.sum(d**2, axis=(1, 2)))


def gradient_penalty(critic: Callable[[jax.Array], jax.Array], real: jax.Array, fake: jax.Array,
                     key: jax.Array) -> jax.Array:
    """WGAN-GP penalty ``E[(||∇_x̄ f(x̄)||₂ - 1)²]`` (eq. 2.3) without its weight.

    ``x̄ = ε·real + (1-ε)·fake`` with ``ε ~ U[0, 1]`` per row; ``real`` and
    ``fake`` ``(M, ...)``; ``critic`` maps ``(M, ...)`` to scores ``(M,)``
    (row-wise independent); the norm runs over all axes but the first.
    """
    if real.shape != fake.shape:
        raise ValueError(f"real {real.shape} and fake {fake.shape} must have the same shape")
    eps = jax.random.uniform(key, (real.shape[0],) + (1,) * (real.ndim - 1), real.dtype)
    x = eps * real + (1.0 - eps) * fake
    grads = jax.grad(lambda v: jnp.sum(critic(v)))(x)
    norms = jnp.sqrt(jnp.sum(grads.reshape(grads.shape[0], -1) ** 2, axis=-1) + 1e-12)
    return jnp.mean((norms - 1.0) ** 2)


def critic_loss(score_fake: jax.Array, score_real: jax.Array, penalty: jax.Array, gp_weight: float) -> jax.Array:
    """WGAN-GP critic loss ``E[f(O)] - E[f(GT)] + λ·GP`` (eqs. 2.2–2.3)."""
    return jnp.mean(score_fake) - jnp.mean(score_real) + gp_weight * penalty


def sample_metrics(traj: jax.Array, pose: jax.Array, traj_true: jax.Array, pose_true: jax.Array) -> dict[str, jax.Array]:
    """Best-of-N validation metrics (thesis §2.2.3) in the units given (``_n``: normalised).

    ``traj (B, N, F, 3)``, ``pose (B, N, F, 16, 3)`` against ``(B, F, 3)``,
    ``(B, F, 16, 3)``.  ``ade_pose_n`` / ``fde_pose_n``: best-of-N
    (:func:`jaxfollow.metrics.best_of_n`) of the 48-D pose error norm;
    ``ade_traj_n`` / ``fde_traj_n``: hip error of the sample that is best by
    pose (thesis §2.2.3); ``ade_n = ade_pose_n + ade_traj_n``; ``apd_n``:
    :func:`jaxfollow.metrics.apd` (0 for N = 1).
    """
    _check_samples(pose)
    s = skeleton.merge_hip(traj, pose)
    g = skeleton.merge_hip(traj_true, pose_true)
    out = {
        "ade_pose_n": metrics.best_of_n(s, g, metrics.ade_pose),
        "ade_traj_n": metrics.best_of_n(s, g, metrics.ade_traj, select=metrics.ade_pose),
        "fde_pose_n": metrics.best_of_n(s, g, metrics.fde_pose),
        "fde_traj_n": metrics.best_of_n(s, g, metrics.fde_traj, select=metrics.fde_pose),
        "apd_n": metrics.apd(s) if pose.shape[1] >= 2 else jnp.zeros((), pose.dtype),
    }
    out["ade_n"] = out["ade_pose_n"] + out["ade_traj_n"]
    return out


__all__ = [
    "model_options",
    "sequence_distance",
    "best_index",
    "take_sample",
    "best_of_n_mse",
    "similarity_loss",
    "joint_loss",
    "gradient_penalty",
    "critic_loss",
    "sample_metrics",
]
