"""Configuration: YAML files plus ``--set key.sub=value`` overrides.

A config is a plain nested ``dict`` with four sections (see
``configs/stpotr.yaml``)::

    model: {name: stpotr, ...}        # read only by the model's Task
    optim: {lr, weight_decay, warmup_steps, clip_norm, b1, b2}
    train: {batch_size, steps, eval_every, checkpoint_every, keep, ...}
    data:  {past, future, stride, reference, val_fraction, test_fraction, ...}

The ``optim``, ``train`` and ``data`` sections belong to the shared training
infrastructure: each has a typed, frozen schema (:class:`OptimSettings`,
:class:`TrainSettings`, :class:`DataSettings`, the one place their defaults
are written), :data:`DEFAULTS` fills in what a YAML file leaves out, and
:func:`check_sections` rejects an unknown key or a value of the wrong type
(:func:`load_config` runs it on the file and on the result).  The ``model``
section is its Task's own schema (e.g. ``STPOTRConfig``).  An override may
only set a key that exists after the defaults are merged; anything else is a
typo and raises ``ValueError`` naming the known keys.
Overrides and YAML reading are :mod:`jaxfollow.config`'s; override values are parsed as YAML (``1e-4`` -> float, ``true`` -> bool,
``[1, 2]`` -> list, ``none``/``null`` -> ``None``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional

from jaxfollow.config import apply_overrides, deep_merge, parse_override, read_yaml, save_config, to_plain  # noqa: F401 (re-exported)

@dataclasses.dataclass(frozen=True)
class OptimSettings:
    """The ``optim`` section (thesis §2.3.2.3: AdamW, lr 1e-4, weight decay 1e-5, warm-up, grad-norm clip 0.1)."""

    lr: float = 1.0e-4
    weight_decay: float = 1.0e-5
    b1: float = 0.9
    b2: float = 0.999
    warmup_steps: int = 10000
    clip_norm: float = 0.1
    schedule: str = "constant"  # after warm-up: constant | cosine


@dataclasses.dataclass(frozen=True)
class AugmentSettings:
    """The ``train.augment`` section: training-only changes of the windows (``data.windows.augment``).

    ``yaw``/``mirror`` turn and mirror whole windows; ``jitter_m`` (metres,
    Gaussian std) and ``missing`` (probability per joint and frame) are
    body-tracker faults on the observed past only, the missing joints filled
    by the rule :func:`jaxfollow.predict` uses (:mod:`jaxfollow.data.tracker`).
    ``rig_joint_m`` / ``rig_root_m`` (metres, Gaussian std) are another rig's
    joint placement: one constant offset per window for each non-root joint,
    and one shared by all of them (where the rig puts the root), on past and
    future alike.
    """

    yaw: bool = True
    mirror: bool = True
    jitter_m: float = 0.0
    missing: float = 0.0
    rig_joint_m: float = 0.0
    rig_root_m: float = 0.0

    def __post_init__(self):
        for name in ("rig_joint_m", "rig_root_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"config key train.augment.{name} must be >= 0 (metres), got {getattr(self, name)!r}")
        if self.jitter_m < 0:
            raise ValueError(f"config key train.augment.jitter_m must be >= 0 (metres), got {self.jitter_m!r}")
        if not 0 <= self.missing < 1:
            raise ValueError(f"config key train.augment.missing must be a probability in [0, 1), got {self.missing!r}")


@dataclasses.dataclass(frozen=True)
class TrainSettings:
    """The ``train`` section: the shared loop's schedule, selection and augmentation."""

    batch_size: int = 16  # thesis §2.3.2.3
    steps: int = 50000
    eval_every: int = 1000
    checkpoint_every: int = 1000
    keep: int = 3
    log_every: int = 50
    val_windows: int = 2048  # cap on validation windows per evaluation
    select_metric: str = "loss"  # validation metric used to keep the best checkpoint (lower is better)
    input_noise_std: float = 0.0  # metres, Gaussian noise on the observed joints (thesis §3.3.1)
    early_stop_patience: Optional[int] = None  # stop after this many evaluations without improvement
    seed: int = 0
    ema: float = 0.0  # Polyak average of the weights for validation and inference (decay; 0 = off)
    augment: dict = dataclasses.field(default_factory=lambda: dataclasses.asdict(AugmentSettings()))


@dataclasses.dataclass(frozen=True)
class DataSettings:
    """The ``data`` section: windows, the model frame and the train/val/test split."""

    past: int = 5
    future: int = 20
    stride: int = 1
    reference: str = "last"
    val_fraction: float = 0.1
    test_fraction: float = 0.2
    split_by: str = "subject"
    split_seed: int = 0
    test_clips: list = dataclasses.field(default_factory=list)  # clip names held out for test (overrides the random split)
    val_clips: list = dataclasses.field(default_factory=list)  # clip names held out for validation
    test_subjects: list = dataclasses.field(default_factory=list)  # subjects of the recorded sources held out for test
    val_subjects: list = dataclasses.field(default_factory=list)  # subjects of the recorded sources held out for validation
    synthetic_seed: int = 0
    synthetic_clips: int = 32
    synthetic_seconds: float = 20.0
    synthetic_style: float = 1.0  # spread of the synthetic walkers' gait styles (data.procedural.body.draw_body)
    synthetic_off_axis: float = 0.0  # share of synthetic walking clips with an episode off the body's axis (sideways, backwards)
    canonical: str = "none"  # model frame yaw: none | facing | velocity (data.windows.canonical_yaw)
    body_scale: str = "none"  # model frame size: none (metres) | legs (over the observed leg length, data.windows.body_scale)
    oversample: dict = dataclasses.field(default_factory=dict)  # {source kind: k}: repeat its training clips k times

    def __post_init__(self):
        if not (0.0 <= float(self.synthetic_off_axis) <= 1.0):
            raise ValueError(f"config key data.synthetic_off_axis must be a probability in [0, 1], "
                             f"got {self.synthetic_off_axis!r}")


#: The typed schema of each section the training infrastructure owns (the model section is its Task's).
SCHEMAS: dict[str, type] = {"optim": OptimSettings, "train": TrainSettings, "data": DataSettings}

#: The defaults of those sections, from :data:`SCHEMAS` (written once there).
DEFAULTS: dict[str, dict[str, Any]] = {name: dataclasses.asdict(cls()) for name, cls in SCHEMAS.items()}

#: The typed schemas of the nested mappings of a section.
_NESTED = {("train", "augment"): AugmentSettings}


def _type_ok(value: Any, annotation: Any) -> bool:
    if annotation in ("float", float):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if annotation in ("int", int):
        return isinstance(value, int) and not isinstance(value, bool)
    if annotation in ("str", str):
        return isinstance(value, str)
    if annotation in ("bool", bool):
        return isinstance(value, bool)
    if annotation in ("list", list):
        return isinstance(value, (list, tuple))
    if annotation in ("dict", dict):
        return isinstance(value, Mapping)
    if annotation in ("Optional[int]",):
        return value is None or _type_ok(value, int)
    return True


def check_sections(config: Mapping) -> None:
    """Check the ``optim``, ``train`` and ``data`` sections against :data:`SCHEMAS`.

    Raises:
      ValueError: a key the schema does not have (the valid ones listed), a
        value of the wrong type (e.g. ``optim.lr: fast``), or a value out of
        range (:class:`AugmentSettings`, ``data.synthetic_off_axis``).
    """
    for name, cls in SCHEMAS.items():
        section = config.get(name)
        if section is None:
            continue
        if not isinstance(section, Mapping):
            raise ValueError(f"config section {name!r} must be a mapping, got {type(section).__name__}")
        fields = {f.name: f.type for f in dataclasses.fields(cls)}
        unknown = sorted(set(section) - set(fields))
        if unknown:
            raise ValueError(f"unknown config key(s) {', '.join(f'{name}.{k}' for k in unknown)}; "
                             f"keys of {name}: {', '.join(sorted(fields))}")
        for key, value in section.items():
            if not _type_ok(value, fields[key]):
                raise ValueError(f"config key {name}.{key} must be {fields[key]}, got {value!r}")
            sub_cls = _NESTED.get((name, key))
            if sub_cls is not None:
                sub = {f.name: f.type for f in dataclasses.fields(sub_cls)}
                bad = sorted(set(value) - set(sub))
                if bad:
                    raise ValueError(f"unknown config key(s) {', '.join(f'{name}.{key}.{k}' for k in bad)}; "
                                     f"keys of {name}.{key}: {', '.join(sub)}")
                for k, v in value.items():
                    if not _type_ok(v, sub[k]):
                        raise ValueError(f"config key {name}.{key}.{k} must be {sub[k]}, got {v!r}")
                sub_cls(**value)  # the value ranges (ValueError naming the key)
        cls(**{k: v for k, v in section.items() if (name, k) not in _NESTED})  # the section's own value ranges


#: The ``data`` keys that define the clips and their train/val/test split (read by
#: ``training.load_data``); the others (past, future, stride, reference, canonical, ...)
#: shape a model's windows.
SPLIT_KEYS: tuple[str, ...] = (
    "val_fraction", "test_fraction", "split_by", "split_seed", "test_clips", "val_clips", "test_subjects",
    "val_subjects", "synthetic_seed", "synthetic_clips", "synthetic_seconds", "synthetic_style", "synthetic_off_axis",
    "oversample",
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
    check_sections(raw)
    config = apply_overrides(with_defaults(raw), overrides)
    check_sections(config)
    return config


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
