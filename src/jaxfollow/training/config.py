"""Configuration: YAML files plus ``--set key.sub=value`` overrides.

A config is a plain nested ``dict`` with four sections (see
``configs/stpotr.yaml``)::

    model: {name: stpotr, ...}        # read only by the model's Task
    optim: {lr, weight_decay, warmup_steps, clip_norm, b1, b2}
    train: {batch_size, steps, eval_every, checkpoint_every, keep, ...}
    data:  {past, future, stride, reference, val_fraction, test_fraction, ...}

The ``optim``, ``train`` and ``data`` sections belong to the shared training
infrastructure, so their keys always exist: :data:`DEFAULTS` fills in what a
YAML file leaves out.  The ``model`` section is whatever the YAML says.
An override may only set a key that exists after the defaults are merged;
anything else is a typo and raises ``ValueError`` naming the known keys.
Overrides and YAML reading are :mod:`jaxfollow.config`'s; override values are parsed as YAML (``1e-4`` -> float, ``true`` -> bool,
``[1, 2]`` -> list, ``none``/``null`` -> ``None``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Mapping

from jaxfollow.config import apply_overrides, deep_merge, parse_override, read_yaml, save_config, to_plain  # noqa: F401 (re-exported)

#: Defaults of the sections the training infrastructure owns (thesis §2.3.2.3
#: for the optimiser: AdamW, lr 1e-4, weight decay 1e-5, warm-up, grad-norm
#: clip 0.1, batch 16).
DEFAULTS: dict[str, dict[str, Any]] = {
    "optim": {
        "lr": 1.0e-4,
        "weight_decay": 1.0e-5,
        "b1": 0.9,
        "b2": 0.999,
        "warmup_steps": 10000,
        "clip_norm": 0.1,
        "schedule": "constant",  # after warm-up: constant | cosine
    },
    "train": {
        "batch_size": 16,
        "steps": 50000,
        "eval_every": 1000,
        "checkpoint_every": 1000,
        "keep": 3,
        "log_every": 50,
        "val_windows": 2048,  # cap on validation windows per evaluation
        "select_metric": "loss",  # validation metric used to keep the best checkpoint (lower is better)
        "input_noise_std": 0.0,  # metres, Gaussian noise on the observed joints (thesis §3.3.1)
        "early_stop_patience": None,  # stop after this many evaluations without improvement
        "seed": 0,
        "ema": 0.0,  # Polyak average of the weights for validation and inference (decay; 0 = off)
        "augment": {"yaw": True, "mirror": True},
    },
    "data": {
        "past": 5,
        "future": 20,
        "stride": 1,
        "reference": "last",
        "val_fraction": 0.1,
        "test_fraction": 0.2,
        "split_by": "subject",
        "split_seed": 0,
        "test_clips": [],  # clip names held out for test (overrides the random split of their source)
        "val_clips": [],  # clip names held out for validation
        "test_subjects": [],  # subjects of the recorded sources (cmu, bvh) held out for test (a split by subject)
        "val_subjects": [],  # subjects of the recorded sources held out for validation
        "synthetic_seed": 0,
        "synthetic_clips": 32,
        "synthetic_seconds": 20.0,
        "canonical": "none",  # model frame yaw: none | facing | velocity (data.windows.canonical_yaw)
        "oversample": {},  # {source kind: k}: repeat that source's training clips k times (e.g. {cmu: 20}); val/test untouched
    },
}


#: The ``data`` keys that define the clips and their train/val/test split (read by
#: ``training.load_data``); the others (past, future, stride, reference, canonical, ...)
#: shape a model's windows.
SPLIT_KEYS: tuple[str, ...] = (
    "val_fraction", "test_fraction", "split_by", "split_seed", "test_clips", "val_clips", "test_subjects",
    "val_subjects", "synthetic_seed", "synthetic_clips", "synthetic_seconds", "oversample", "time_scales",
)


def with_defaults(config: Mapping) -> dict:
    """Return ``config`` with :data:`DEFAULTS` filled in under what it sets."""
    if not isinstance(config, Mapping):
        raise ValueError(f"config must be a mapping, got {type(config).__name__}")
    return deep_merge(DEFAULTS, config)


def load_config(path: str | Path | None, overrides: Iterable[str] = ()) -> dict:
    """Read a YAML config, fill in the infrastructure defaults, apply overrides.

    Args:
      path: YAML file, or the name of a shipped config (``"stpotr_small"``,
        see :func:`jaxfollow.configs.config_path`), read by
        :func:`jaxfollow.config.read_yaml` (``base:`` deltas merged);
        ``None``: the defaults alone, no ``model`` section.
      overrides: strings ``"key.sub=value"`` (``--set`` on the command line).
    Returns:
      the config dict.
    Raises:
      ValueError: missing or unreadable file, not a mapping, unknown override key.
    """
    raw = read_yaml(path) if path is not None else {}
    return apply_overrides(with_defaults(raw), overrides)


def diff_configs(a: Mapping, b: Mapping, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two configs."""
    out = []
    for k in sorted(set(a) | set(b), key=str):
        key = f"{prefix}{k}"
        va, vb = a.get(k, "<missing>"), b.get(k, "<missing>")
        if isinstance(va, Mapping) and isinstance(vb, Mapping):
            out += diff_configs(va, vb, key + ".")
        elif to_plain(va) != to_plain(vb):
            out.append(key)
    return out


#: Keys that may differ between a run and its resumption.
CONFIG_DEFAULT_EXCLUDE: tuple[str, ...] = ("train.steps",)
