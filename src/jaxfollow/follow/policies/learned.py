"""Learned follow-ahead policies (LBGP, E2E, APG; thesis §3.2.2.3) on the policy seam of ``follow.policies``.

:func:`learned_policy` wraps actor weights as a :class:`~jaxfollow.follow.policies.Policy`
(``act(params, state, obs, key)``: the actor on ``obs.vector``; no policy state),
so ``follow.evaluate`` runs it like HC.  :func:`save_policy` writes a folder
(``policy.json``: network and action type; ``actor.msgpack``: the weights) and
:func:`load_policy` reads it back (``follow.load_policy``).
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import jax.numpy as jnp
from flax import serialization

from jaxfollow import shipped
from jaxfollow.follow.policies import Policy
from jaxfollow.follow.policies.actor import Actor
from jaxfollow.follow.world.obs import FRAME_FEATURES, HISTORY

__all__ = ["learned_policy", "save_policy", "load_policy", "POLICY_FILE", "WEIGHTS_FILE"]

POLICY_FILE = "policy.json"
WEIGHTS_FILE = "actor.msgpack"


@dataclasses.dataclass(frozen=True)
class _ActorAct:
    hidden: tuple
    layer_norm: bool

    def __call__(self, params, state, obs, key):
        del key
        a = Actor(hidden=self.hidden, layer_norm=self.layer_norm).apply(params, obs.vector)
        return a, state


def _no_state(key, obs):
    del key, obs
    return ()


def learned_policy(params, hidden=(256, 256), layer_norm: bool = True, action_type: str = "goal",
                   name: str = "lbgp") -> Policy:
    """A :class:`Policy` from actor weights (:class:`~jaxfollow.follow.policies.actor.Actor` of ``hidden`` / ``layer_norm``).

    ``action_type``: ``"goal"`` (LBGP, APG) or ``"velocity"`` (E2E).
    """
    if action_type not in ("goal", "velocity"):
        raise ValueError(f"learned_policy: action_type must be 'goal' or 'velocity', got {action_type!r}")
    act = _ActorAct(tuple(int(h) for h in hidden), bool(layer_norm))
    return Policy(act=act, init_state=_no_state, params=params, action_type=action_type, name=name)


def save_policy(path, policy: Policy, extra: dict | None = None) -> Path:
    """Write a learned policy into the folder ``path`` (:data:`POLICY_FILE`, :data:`WEIGHTS_FILE`)."""
    if not isinstance(policy.act, _ActorAct):
        raise ValueError(f"save_policy: {policy.name!r} is not a learned policy (learned_policy)")
    p = Path(path)
    p.mkdir(parents=True, exist_ok=True)
    meta = {"name": policy.name, "action_type": policy.action_type, "hidden": list(policy.act.hidden),
            "layer_norm": policy.act.layer_norm, **(extra or {})}
    (p / POLICY_FILE).write_text(json.dumps(meta, indent=1))
    (p / WEIGHTS_FILE).write_bytes(serialization.to_bytes(policy.params))
    return p


def load_policy(path: str | os.PathLike) -> Policy:
    """The learned policy saved in folder ``path`` (:func:`save_policy`; ``jaxfollow train lbgp`` writes it),
    or the shipped one by name (``"lbgp"``, :mod:`jaxfollow.shipped`).

    Raises:
      ValueError: no :data:`POLICY_FILE` / :data:`WEIGHTS_FILE` in ``path`` (named).
    """
    p = shipped.resolve(path, "policy")
    meta_f, w_f = p / POLICY_FILE, p / WEIGHTS_FILE
    for f in (meta_f, w_f):
        if not f.is_file():
            raise ValueError(f"load_policy: {f} does not exist (train with `jaxfollow train lbgp --out {p}`)")
    meta = json.loads(meta_f.read_text())
    import jax

    template = Actor(hidden=tuple(meta["hidden"]), layer_norm=bool(meta["layer_norm"])).init(
        jax.random.PRNGKey(0), jnp.zeros((1, _obs_size()), jnp.float32))
    params = serialization.from_bytes(template, w_f.read_bytes())
    return learned_policy(params, meta["hidden"], meta["layer_norm"], meta["action_type"], meta.get("name", p.name))


def _obs_size() -> int:

    return HISTORY * FRAME_FEATURES
