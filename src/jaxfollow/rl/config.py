"""Training settings of the learned follow-ahead policies (LBGP, E2E, APG; thesis §3.2.2.3, follow-notes.md).

:class:`TrainConfig` is static (frozen, hashable): ``make_train`` closes over
it.  Build it from ``configs/lbgp.yaml`` with :func:`load_config` (``--set
key=value`` overrides, dotted for nested keys: ``--set curriculum.mode=none``).
"""

from __future__ import annotations

import copy
import dataclasses
import os
from typing import Any

from jaxfollow.config import apply_overrides as strict_overrides, read_yaml
from jaxfollow.follow.world import EnvConfig

__all__ = ["TrainConfig", "load_config", "apply_overrides", "VARIANTS", "SOURCES", "APG_DEFAULTS", "CURRICULUM_KEYS"]

VARIANTS = ("lbgp", "e2e", "apg")
#: The person sources a curriculum level mixes (humans.LEVELS plus recorded ETH/UCY paths).
SOURCES = ("straight", "circle", "curve", "path", "real")

_DEFAULT_LEVELS = (
    (1.0, 0.0, 0.0, 0.0, 0.0),
    (0.0, 1.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 1.0, 0.0, 0.0),
    (1 / 6, 1 / 6, 1 / 6, 0.5, 0.0),
)


#: The ``apg:`` keys and their defaults (:mod:`jaxfollow.rl.apg` reads ``apg_dict``).
APG_DEFAULTS = {"horizon": 10, "lr": 3e-4, "num_envs": 64}
#: The ``curriculum:`` keys the trainer reads (``mode`` defaults to ``"schedule"``; the others to
#: the published code's counts, ``rl.train``, and :data:`_DEFAULT_LEVELS`).
CURRICULUM_KEYS = ("mode", "schedule", "thresholds", "levels", "real_level", "real_weight")

@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Every training setting (YAML keys of the same names).

    The defaults are the shipped ``configs/lbgp.yaml`` run (sized for a 15-minute
    run on a 2-core CPU); the published code's settings, where they differ: 128
    envs in 1 exploiting + 3 exploring actors, batch 1024, tau 1e-3 (with far more
    updates), actor lr 5e-4 (its actor saturates at the action bounds here),
    hidden [400, 400], init_action about 0, OU noise (theta 0.15, sigma 0.3).

    Attributes:
      variant: ``"lbgp"`` (goal actions through the trajectory optimiser), ``"e2e"``
        (velocity actions) or ``"apg"`` (the goal policy trained by differentiating
        the return through world and optimiser, :mod:`jaxfollow.rl.apg`).
      env: :class:`~jaxfollow.follow.world.EnvConfig` fields (``action`` follows ``variant``).
      num_envs: parallel episodes collected per iteration.
      unroll: steps per episode and iteration.
      iterations: collection + learning iterations of a whole run.
      chunk: iterations per jitted chunk (checkpoints and logs between chunks).
      updates_per_iter: learner updates per iteration.
      batch_size: transitions per learner update.
      n_step, gamma: n-step returns with discount ``gamma`` (bootstrap ``gamma^n``).
      tau: soft target update rate.
      actor_lr, critic_lr: Adam learning rates.
      max_grad_norm: global gradient-norm clip (0: none).
      hidden: hidden layer sizes of actor and critic.
      layer_norm: layer-normed MLPs (acme's D4PG).
      num_atoms: critic atoms; ``v_max``: support bound (0: the largest discounted
        return of an episode, ``networks.support_bound``).
      init_action: the initial actor's goal action in goal mode (``networks.Actor.init_action``;
        empty: about 0 as in the published code; E2E always starts at about 0).
      noise: ``"gaussian"`` or ``"ou"``; ``sigma`` its std; ``ou_theta`` the OU mean reversion.
      exploit_fraction: share of the parallel episodes run with the noise-free
        policy (the thesis's exploiting agent; their returns are the learning curve).
      buffer_size, min_replay: replay capacity and the transitions needed before learning.
      curriculum: ``mode`` (``"schedule"``: advance after ``schedule[i]`` finished
        episodes; ``"threshold"``: when the exploiting episodes' mean return of the
        last iteration reaches ``thresholds[i]``; ``"none"``: the last level from the
        start), ``levels`` (probabilities over :data:`SOURCES` per level),
        ``real_level`` (append a level with recorded ETH/UCY paths, weight ``real_weight``).
      real_paths: ETH/UCY text files or folders for the ``real`` source (empty: the
        carried ``jaxfollow/assets/paths``); the tracks ``follow.evaluate``'s real-path
        setting uses (the longest ``eval_paths_per_file`` per file) are left out.
      apg: APG settings (``horizon`` steps per differentiated segment, ``lr``, ``num_envs``).
      log_every: iterations between progress callbacks (``train(key, progress=...)``).
    """

    variant: str = "lbgp"
    env: Any = None
    num_envs: int = 64
    unroll: int = 8
    iterations: int = 1500
    chunk: int = 10
    updates_per_iter: int = 16
    batch_size: int = 256
    n_step: int = 5
    gamma: float = 0.99
    tau: float = 0.005
    actor_lr: float = 1e-4
    critic_lr: float = 5e-4
    max_grad_norm: float = 40.0
    hidden: tuple = (256, 256)
    layer_norm: bool = True
    num_atoms: int = 51
    v_max: float = 0.0
    init_action: tuple = (0.3, 0.0)
    noise: str = "gaussian"
    sigma: float = 0.15
    ou_theta: float = 0.15
    exploit_fraction: float = 0.25
    buffer_size: int = 200_000
    min_replay: int = 2048
    curriculum: Any = None
    real_paths: tuple = ()
    eval_paths_per_file: int = 2
    apg: Any = None
    log_every: int = 1

    def __post_init__(self):
        def freeze(x):
            if isinstance(x, dict):
                return tuple(sorted((k, freeze(v)) for k, v in x.items()))
            if isinstance(x, list):
                return tuple(freeze(v) for v in x)
            return x

        object.__setattr__(self, "env", freeze(self.env or {}))
        object.__setattr__(self, "curriculum", freeze({"mode": "schedule", **dict(self.curriculum or {})}))
        object.__setattr__(self, "apg", freeze({**APG_DEFAULTS, **dict(self.apg or {})}))
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        object.__setattr__(self, "real_paths", tuple(str(p) for p in self.real_paths))
        object.__setattr__(self, "init_action", tuple(float(a) for a in self.init_action))
        if self.init_action and (len(self.init_action) != 2 or max(abs(a) for a in self.init_action) >= 1):
            raise ValueError(f"TrainConfig.init_action must be 2 numbers in (-1, 1), got {self.init_action}")
        if self.variant not in VARIANTS:
            raise ValueError(f"TrainConfig.variant must be one of {VARIANTS}, got {self.variant!r}")
        if self.noise not in ("gaussian", "ou"):
            raise ValueError(f"TrainConfig.noise must be 'gaussian' or 'ou', got {self.noise!r}")
        for name in ("num_envs", "unroll", "iterations", "chunk", "batch_size", "n_step", "num_atoms", "buffer_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"TrainConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.n_step > self.unroll + 1:
            raise ValueError(f"TrainConfig: n_step ({self.n_step}) must be <= unroll + 1 ({self.unroll + 1})")
        if not 0.0 <= self.exploit_fraction < 1.0:
            raise ValueError(f"TrainConfig.exploit_fraction must be in [0, 1), got {self.exploit_fraction}")
        if self.min_replay > self.buffer_size:
            raise ValueError(f"TrainConfig: min_replay ({self.min_replay}) > buffer_size ({self.buffer_size})")
        if self.min_replay < self.batch_size:
            raise ValueError(f"TrainConfig: min_replay ({self.min_replay}) < batch_size ({self.batch_size})")
        mode = self.curriculum_dict.get("mode", "schedule")
        if mode not in ("schedule", "threshold", "none"):
            raise ValueError(f"TrainConfig.curriculum.mode must be 'schedule', 'threshold' or 'none', got {mode!r}")
        for lv in self.levels:
            if len(lv) != len(SOURCES) or min(lv) < 0 or sum(lv) <= 0:
                raise ValueError(f"TrainConfig.curriculum.levels: each level is {len(SOURCES)} probabilities over "
                                 f"{SOURCES} (not all 0), got {lv}")

    # -- derived -------------------------------------------------------------------------------
    @property
    def env_dict(self) -> dict:
        d = {k: (dict(v) if isinstance(v, tuple) and v and isinstance(v[0], tuple) else v) for k, v in self.env}
        d["action"] = "velocity" if self.variant == "e2e" else "goal"
        return d

    @property
    def curriculum_dict(self) -> dict:
        return dict(self.curriculum)

    @property
    def apg_dict(self) -> dict:
        return {**APG_DEFAULTS, **dict(self.apg)}

    @property
    def levels(self) -> tuple:
        c = self.curriculum_dict
        lv = tuple(tuple(float(p) for p in x) for x in c.get("levels", _DEFAULT_LEVELS))
        if c.get("real_level", False):
            w = float(c.get("real_weight", 0.25))
            last = lv[-1]
            s = sum(last)
            lv = lv + (tuple(p / s * (1 - w) for p in last[:-1]) + (w,),)
        if c.get("mode", "schedule") == "none":
            lv = lv[-1:]
        return lv

    @property
    def uses_real(self) -> bool:
        return any(lv[-1] > 0 for lv in self.levels)

    def to_dict(self) -> dict:
        def thaw(x):
            if isinstance(x, tuple) and x and all(isinstance(i, tuple) and len(i) == 2 and isinstance(i[0], str) for i in x):
                return {k: thaw(v) for k, v in x}
            if isinstance(x, tuple):
                return [thaw(v) for v in x]
            return x

        return {f.name: thaw(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def replace(self, **kw) -> "TrainConfig":
        d = self.to_dict()
        d.update(kw)
        return TrainConfig.from_dict(d)

    @classmethod
    def from_dict(cls, d: dict | None) -> "TrainConfig":
        d = dict(d or {})
        d = d.get("train", d) if set(d) == {"train"} else d
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"TrainConfig: unknown keys {sorted(unknown)}; known: {sorted(names)}")
        return cls(**d)


#: Sections of the nested ``env:`` whose keys are checked where they are read (RobotParams, PlannerParams).
_OPEN_ENV = ("env.robot", "env.planner")
_UNSET = "<unset>"


def _nested_sections() -> tuple:
    """``(name, known keys)`` of the nested sections: ``env`` (EnvConfig fields), ``curriculum``, ``apg``."""
    return (("env", tuple(f.name for f in dataclasses.fields(EnvConfig))), ("curriculum", CURRICULUM_KEYS),
            ("apg", tuple(APG_DEFAULTS)))


def _check_nested(d: dict) -> None:
    """Unknown keys of the free-form ``env`` / ``curriculum`` / ``apg`` sections -> ``ValueError``."""
    for name, known in _nested_sections():
        v = d.get(name)
        if v is None:
            continue
        if not isinstance(v, dict):
            raise ValueError(f"TrainConfig.{name} must be a mapping, got {v!r}")
        unknown = sorted(set(v) - set(known))
        if unknown:
            raise ValueError(f"TrainConfig.{name}: unknown keys {unknown}; known: {sorted(known)}")


def apply_overrides(d: dict, overrides) -> dict:
    """``d`` with ``key=value`` overrides applied (:func:`jaxfollow.config.apply_overrides`).

    Top-level keys are :class:`TrainConfig` fields; ``env.<k>`` an
    :class:`~jaxfollow.follow.world.EnvConfig` field, ``curriculum.<k>`` one of
    :data:`CURRICULUM_KEYS`, ``apg.<k>`` one of :data:`APG_DEFAULTS`.

    Raises:
      ValueError: a malformed override or an unknown key (listing the valid keys at that level).
    """
    tree = {f.name: d.get(f.name, _UNSET) for f in dataclasses.fields(TrainConfig)}
    tree.update({k: v for k, v in d.items() if k not in tree})  # unknown YAML keys: from_dict names them
    for name, known in _nested_sections():
        given = d.get(name) if isinstance(d.get(name), dict) else {}
        tree[name] = {**{k: _UNSET for k in known}, **copy.deepcopy(given)}
        for sub in ("robot", "planner"):
            if name == "env" and not isinstance(tree[name].get(sub), dict):
                tree[name][sub] = {} if tree[name][sub] == _UNSET or tree[name][sub] is None else tree[name][sub]
    out = strict_overrides(tree, overrides, open_keys=_OPEN_ENV)
    for name in ("env", "curriculum", "apg"):
        given = d.get(name) if isinstance(d.get(name), dict) else {}
        sec = {k: v for k, v in out[name].items() if v != _UNSET}
        if name == "env":
            for sub in ("robot", "planner"):
                if sec.get(sub) == {} and sub not in given:
                    sec.pop(sub)
        out[name] = sec if (sec or name in d) else _UNSET
    return {k: v for k, v in out.items() if v != _UNSET}


def load_config(path: str | os.PathLike | None = None, overrides=(), **kw) -> TrainConfig:
    """A :class:`TrainConfig` from a YAML file (``None``: the defaults), ``--set`` style overrides, then ``kw``.

    ``path``: a file or shipped config name, read by :func:`jaxfollow.config.read_yaml`
    (``base: lbgp.yaml`` deltas merged).

    Raises:
      ValueError: no such file, bad YAML, an unknown key in the file or an override
        (the message lists the valid keys), or an invalid setting.
    """
    d = read_yaml(path) if path else {}
    d = apply_overrides(d, overrides)
    d.update(kw)
    _check_nested(d)
    return TrainConfig.from_dict(d)
