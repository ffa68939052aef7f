"""Training data: ``--data`` specs -> train/val/test clips, and the motion data pipeline.

Specs (combine with commas or repeat the flag)::

    synthetic            the embedded procedural generator, data.synthetic_clips clips
    synthetic:N          N synthetic clips
    cmu                  the CMU motion corpus the project carries (data.real_corpus: 44 CMU
                         clips, 19 subjects, 260 s)
    bandai1              the Bandai-Namco Research Motion Dataset 1 corpus the project carries
                         (data.real_corpus(source="bandai1"): 105 locomotion clips, 610 s,
                         subjects "bandai1/<style>", 15 styles; CC BY-NC 4.0, non-commercial)
    h36m:PATH            a Human3.6M positions file: S1 S5 S6 S7 S8 train, S9 S11 test
                         (thesis §2.3.2.1); validation clips are drawn from the train subjects
    bvh:DIR              every BVH file in DIR (files named as a carried source names them,
                         cmu_<subject>_<trial> or dataset-1_<content>_<style>_<id>, get its
                         subject labels: data.corpus.labelled)

Recorded sources (``cmu``, ``bandai1``, ``bvh:DIR``) are split by the
subjects the config names, ``data.test_subjects`` / ``data.val_subjects``
(:func:`jaxfollow.data.split_by_subjects`: no subject in two splits), when it
names any: every named subject must be held by at least one of the recorded
sources loaded (an error names it otherwise), and each source is split by
the named subjects it holds (``"32"`` splits ``cmu``, ``"bandai1/old"``
``bandai1``).  A source holding none of them, and every source when the
config names no subjects, falls back to its own rule: a source holding clips
named in ``data.test_clips`` / ``data.val_clips`` is split by those names,
and any other source (H36M aside) with :func:`jaxfollow.data.split_clips`
(``data.val_fraction``, ``data.test_fraction``, ``data.split_by``,
``data.split_seed``).  Splits are per source, so that a test split is the
same whatever other sources are combined with it.  ``data.oversample``
(``{kind: k}``) repeats a source's training clips k times, so a small real
set is not drowned by a large synthetic one.  Validation and test clips are
never repeated.  Everything here is deterministic.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Iterable, Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxfollow import data as jdata
from jaxfollow.data.clip import MotionClip
from jaxfollow.data.corpus import CARRIED, labelled
from jaxfollow.data.windows import CANONICAL, NormStats, WindowBatch, WindowIterator, augment, windows
from jaxfollow.training.config import AugmentSettings
from jaxfollow.training.preprocess import Preprocessor

#: The carried real corpora (``--data cmu``, ``--data bandai1``), one per key of :data:`jaxfollow.data.corpus.CARRIED`.
CARRIED_KINDS: tuple[str, ...] = tuple(CARRIED)
KINDS = ("synthetic", *CARRIED_KINDS, "h36m", "bvh")
#: Sources of recorded people, split by ``data.test_subjects`` / ``data.val_subjects`` when the config names any.
RECORDED = (*CARRIED_KINDS, "bvh")


def parse_data_specs(specs: str | Iterable[str]) -> list[tuple[str, str | None]]:
    """``"synthetic:8,cmu"`` or ``["synthetic", "h36m:/d/x.npz"]`` -> ``[(kind, arg), ...]``.

    Raises:
      ValueError: empty spec, unknown kind, missing or unexpected argument.
    """
    if isinstance(specs, str):
        specs = [specs]
    out: list[tuple[str, str | None]] = []
    for group in specs:
        for spec in str(group).split(","):
            spec = spec.strip()
            if not spec:
                continue
            kind, _, arg = spec.partition(":")
            kind = kind.strip().lower()
            arg = arg.strip() or None
            if kind not in KINDS:
                raise ValueError(f"unknown data source {spec!r}; use one of synthetic, synthetic:N, "
                                 f"{', '.join(CARRIED_KINDS)}, h36m:PATH, bvh:DIR")
            if kind in ("h36m", "bvh") and arg is None:
                raise ValueError(f"data source {spec!r} needs a path: {kind}:PATH")
            if kind in CARRIED_KINDS and arg is not None:
                raise ValueError(f"data source {spec!r}: {kind!r} takes no argument (use bvh:DIR for a folder)")
            if kind == "synthetic" and arg is not None:
                try:
                    n = int(arg)
                except ValueError:
                    raise ValueError(f"data source {spec!r}: {kind}:N needs an integer number of clips") from None
                if n < 1:
                    raise ValueError(f"data source {spec!r}: number of clips must be >= 1")
            out.append((kind, arg))
    if not out:
        raise ValueError("no data source given")
    return out


@dataclasses.dataclass
class DataSplits:
    """Clips per split, overall and per source (``sources[name] = (train, val, test)``)."""

    train: list[MotionClip]
    val: list[MotionClip]
    test: list[MotionClip]
    sources: dict[str, tuple[list[MotionClip], list[MotionClip], list[MotionClip]]]

    def describe(self) -> str:
        parts = [f"{name}: {len(a)}/{len(b)}/{len(c)}" for name, (a, b, c) in self.sources.items()]
        return "clips train/val/test — " + "; ".join(parts)


def _subject_lists(data_cfg: Mapping) -> tuple[list[str], list[str]]:
    """``data.test_subjects`` / ``data.val_subjects`` as text, checked to name no subject twice."""
    test_s = [str(x) for x in data_cfg.get("test_subjects") or ()]
    val_s = [str(x) for x in data_cfg.get("val_subjects") or ()]
    both = sorted(set(test_s) & set(val_s))
    if both:
        raise ValueError(f"subjects {both} are named for both test and validation "
                         "(data.test_subjects / data.val_subjects)")
    return test_s, val_s


def _load_clips(kind: str, arg: str | None, data_cfg: Mapping) -> list[MotionClip] | tuple[list, list, list]:
    """The clips of one source; for ``h36m``, its fixed (train, val, test) split."""
    val_f = float(data_cfg.get("val_fraction", 0.1))
    seed = int(data_cfg.get("split_seed", 0))
    if kind == "h36m":
        train_s, test_s = tuple(jdata.H36M_TRAIN_SUBJECTS), tuple(jdata.H36M_TEST_SUBJECTS)
        clips = jdata.load_h36m(arg, subjects=train_s + test_s)
        train_all = [c for c in clips if c.subject in train_s]
        test = [c for c in clips if c.subject in test_s]
        if not train_all:
            raise ValueError(f"h36m:{arg} holds none of the training subjects {train_s}")
        if val_f > 0:
            train, val, _ = jdata.split_clips(train_all, val_f, 0.0, seed, by="clip")
        else:
            train, val = train_all, []
        return train, val, test
    if kind == "synthetic":
        n = int(arg) if arg else int(data_cfg.get("synthetic_clips", 32))
        clips = jdata.synthetic(n_clips=n, seconds=float(data_cfg.get("synthetic_seconds", 20.0)),
                                seed=int(data_cfg.get("synthetic_seed", 0)), style=float(data_cfg.get("synthetic_style", 1.0)),
                                off_axis=float(data_cfg.get("synthetic_off_axis", 0.0)))
    elif kind in CARRIED_KINDS:
        clips = jdata.real_corpus(source=kind)
    else:  # bvh; files of a carried source's naming get its labels (Bandai-Namco styles as subjects)
        clips = [labelled(c) for c in jdata.load_bvh_folder(arg)]
    clips = list(clips)
    if not clips:
        raise ValueError(f"data source {kind}{f':{arg}' if arg else ''} yielded no clips")
    return clips


def _split_source(kind: str, name: str, clips: list[MotionClip], data_cfg: Mapping,
                  test_s: Sequence[str] = (), val_s: Sequence[str] = ()) -> tuple[list, list, list]:
    """Split one source's clips: by the named subjects ``test_s`` / ``val_s`` it holds when any, else by its own rule."""
    named_test = set(data_cfg.get("test_clips") or ())
    named_val = set(data_cfg.get("val_clips") or ())
    named = any(c.name in named_test | named_val for c in clips)
    if kind in RECORDED and (test_s or val_s):
        if named:
            raise ValueError(f"data source {name}: the config names held-out clips (data.test_clips / val_clips) "
                             "and subjects (data.test_subjects / val_subjects); name either clips or subjects")
        try:
            return jdata.split_by_subjects(clips, test_s, val_s, source=f"data source {name}")
        except ValueError as e:
            raise ValueError(f"{e} (data.test_subjects / data.val_subjects; set them to [] for a random split)") from None
    if named:
        # the config names the held-out recordings of this source
        test = [c for c in clips if c.name in named_test]
        val = [c for c in clips if c.name in named_val and c.name not in named_test]
        train = [c for c in clips if c.name not in named_test | named_val]
        return train, val, test
    val_f = float(data_cfg.get("val_fraction", 0.1))
    test_f = float(data_cfg.get("test_fraction", 0.2))
    seed = int(data_cfg.get("split_seed", 0))
    return tuple(jdata.split_clips(clips, val_f, test_f, seed, by=data_cfg.get("split_by", "subject")))


def _subjects_text(subjects: set[str]) -> list[str]:
    return sorted(subjects, key=lambda x: (len(x), x))


def _check_named_subjects(recorded: Mapping[str, list[MotionClip]], test_s: Sequence[str], val_s: Sequence[str]) -> None:
    """Every named subject must be held by at least one recorded source; the error names the missing ones."""
    held = {name: {c.subject for c in clips} for name, clips in recorded.items()}
    everyone = set().union(*held.values())
    missing = [x for x in list(test_s) + list(val_s) if x not in everyone]
    if not missing:
        return
    if len(held) == 1:
        (name, have), = held.items()
        where = f"data source {name}; its subjects: {_subjects_text(have)}"
    else:
        where = (f"any of the data sources {', '.join(held)}; their subjects: "
                 + "; ".join(f"{name}: {_subjects_text(have)}" for name, have in held.items()))
    raise ValueError(f"named subjects {missing} are not in {where} "
                     "(data.test_subjects / data.val_subjects; set them to [] for a random split)")


def _oversample(spec: Mapping | None) -> dict[str, int]:
    """``data.oversample`` -> ``{kind: repeats}``, checked (known kinds, integers >= 1)."""
    out = {}
    for kind, k in dict(spec or {}).items():
        if kind not in KINDS:
            raise ValueError(f"data.oversample: unknown data source {kind!r}; use one of {KINDS}")
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise ValueError(f"data.oversample.{kind} must be an integer >= 1, got {k!r}")
        out[kind] = k
    return out


def load_data(specs: str | Iterable[str], config: Mapping, strict_subjects: bool = True) -> DataSplits:
    """Load and split every source named in ``specs`` (see module docstring).

    ``strict_subjects=False`` (evaluation of some of a model's sources): named
    test / validation subjects that no loaded source holds are passed over
    instead of an error; each loaded source is split as it was in training.
    """
    data_cfg = config.get("data", {})
    oversample = _oversample(data_cfg.get("oversample"))
    if data_cfg.get("time_scales"):
        raise ValueError("data.time_scales is no longer supported (removed: no gain on the real validation "
                         "subjects, see docs/experiments.md); drop it")
    test_s, val_s = _subject_lists(data_cfg)
    loaded = []
    for kind, arg in parse_data_specs(specs):
        name = kind if arg is None else f"{kind}:{arg}"
        loaded.append((kind, name, _load_clips(kind, arg, data_cfg)))
    recorded = {name: clips for kind, name, clips in loaded if kind in RECORDED}
    if recorded and (test_s or val_s) and strict_subjects:
        _check_named_subjects(recorded, test_s, val_s)
    train, val, test, sources = [], [], [], {}
    for kind, name, clips in loaded:
        if kind == "h36m":
            a, b, c = clips
        else:
            have = {x.subject for x in clips}
            a, b, c = _split_source(kind, name, clips, data_cfg,
                                    [x for x in test_s if x in have], [x for x in val_s if x in have])
        sources[name] = (list(a), list(b), list(c))
        train += list(a) * oversample.get(kind, 1)
        val += b
        test += c
    if not train:
        raise ValueError("the data sources give no training clips")
    return DataSplits(train, val, test, sources)


# ----------------------------------------------------------------------------- pipeline


class MotionPipeline:
    """World-frame windows -> normalised :class:`WindowBatch`, for the training loop.

    Host side: :class:`WindowIterator` batches (deterministic in the step).
    Device side, inside the jitted step (:meth:`prepare`): augmentation
    (``train.augment``: another rig's joint placement, ``rig_joint_m`` /
    ``rig_root_m``; random yaw, mirroring; body-tracker faults on the
    observed past, ``jitter_m`` metres of joint noise and joints ``missing``
    with that probability, filled by the rule ``predict(valid=)`` uses), Gaussian noise of
    ``train.input_noise_std`` metres on the observed joints (robustness to
    pose-estimator noise, thesis §3.3.1), the model frame
    (``data.reference``; ``data.canonical`` turns each window so the person's
    heading is +x) and normalisation.

    The model frame and normalisation are one
    :class:`~jaxfollow.training.preprocess.Preprocessor` (``self.preprocess``),
    saved as ``preprocess.json`` and used again by :func:`jaxfollow.predict`.
    Its statistics come from the training windows only (yawed and mirrored once with
    a fixed key when that augmentation is on, so they match what the model sees;
    the tracker faults do not enter them);
    pass ``preprocess`` (or just ``norm_stats``) to reuse saved ones.

    Args:
      config: full config.
      clips_train, clips_val: clip lists (``clips_val`` may be empty).
      norm_stats: statistics to use instead of computing them (frame from ``config``).
      max_stat_windows: cap on windows used for the statistics.
      preprocess: the whole preprocessor to use (it must match ``config["data"]``).
    """

    def __init__(self, config: Mapping, clips_train: Sequence[MotionClip], clips_val: Sequence[MotionClip] = (),
                 norm_stats: NormStats | None = None, max_stat_windows: int = 50000,
                 preprocess: Preprocessor | None = None):
        d, t = config["data"], config["train"]
        frame = Preprocessor.frame_settings(config)  # the one reading of the frame keys and their defaults
        self.past_len, self.future_len = frame["past"], frame["future"]
        self.reference, self.canonical = frame["reference"], frame["canonical"]
        if self.canonical not in CANONICAL:
            raise ValueError(f"data.canonical must be one of {CANONICAL}, got {self.canonical!r}")
        self.batch_size = int(t["batch_size"])
        aug = t.get("augment") or {}
        self.yaw, self.mirror = bool(aug.get("yaw", False)), bool(aug.get("mirror", False))
        # tracker faults on the observed past (train.augment.jitter_m / .missing; ranges checked by the schema)
        faults = AugmentSettings(jitter_m=aug.get("jitter_m", 0.0), missing=aug.get("missing", 0.0),
                                 rig_joint_m=aug.get("rig_joint_m", 0.0), rig_root_m=aug.get("rig_root_m", 0.0))
        self.jitter_m, self.missing = float(faults.jitter_m), float(faults.missing)
        self.rig = (float(faults.rig_joint_m), float(faults.rig_root_m))  # another rig's joint placement
        self.noise_std = float(t.get("input_noise_std", 0.0) or 0.0)
        if self.noise_std < 0:
            raise ValueError(f"train.input_noise_std must be >= 0, got {self.noise_std}")
        if self.noise_std > 0 and self.jitter_m > 0:
            raise ValueError("train.input_noise_std and train.augment.jitter_m both add Gaussian noise to the observed "
                             "joints; set one (jitter_m is applied before train.augment.missing fills lost joints)")
        seed = int(t.get("seed", 0))
        stride = int(d.get("stride", 1))
        if not clips_train:
            raise ValueError("no training clips")
        data_key = jax.random.fold_in(jax.random.PRNGKey(seed), 1)
        try:
            self.iterator = WindowIterator.from_clips(clips_train, self.past_len, self.future_len, stride,
                                                      self.batch_size, data_key)
        except ValueError as e:
            raise ValueError(f"training data: {e}") from None
        self.n_train_windows = self.iterator.num_windows
        if preprocess is not None:
            preprocess.check_config(config)
        elif norm_stats is not None:
            preprocess = Preprocessor.from_config(config, norm_stats)
        else:
            n = self.n_train_windows
            sp, sf = self.iterator.gather(np.linspace(0, n - 1, min(n, max_stat_windows)).astype(int))
            if self.yaw or self.mirror:
                aug = jax.jit(lambda p, f, k: augment(p, f, k, self.yaw, self.mirror, self.reference))
                sp, sf = aug(sp, sf, jax.random.PRNGKey(seed + 2))
            preprocess = Preprocessor.fit(config, sp, sf)
        self.preprocess = preprocess
        self._val = []
        if clips_val:
            try:
                vp, vf = windows(clips_val, self.past_len, self.future_len, stride, skip_short=True)
            except ValueError:
                vp = None
            if vp is not None:
                n = min(vp.shape[0], int(t.get("val_windows", 2048)))
                n = (n // self.batch_size) * self.batch_size
                if n > 0:
                    idx = np.linspace(0, vp.shape[0] - 1, n).astype(int)
                    vp, vf = vp[idx], vf[idx]
                    self._val = [(vp[i:i + self.batch_size], vf[i:i + self.batch_size]) for i in range(0, n, self.batch_size)]
        self.n_val_windows = len(self._val) * self.batch_size

    def host_batch(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """World (past ``(B, P, 17, 3)``, future ``(B, F, 17, 3)``) of training batch ``step``."""
        return self.iterator.batch(step)

    def val_batches(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Fixed validation batches (no augmentation, no noise)."""
        return self._val

    def prepare(self, host_batch, key: jax.Array) -> WindowBatch:
        """Training batch: augment (rig offsets, yaw, mirror, tracker jitter and missing joints on the past), add input
        noise, model frame, normalise (pure, jittable)."""
        past, future = host_batch
        past, future = jnp.asarray(past), jnp.asarray(future)
        k_aug, k_noise = jax.random.split(key)
        if self.yaw or self.mirror or self.jitter_m or self.missing or any(self.rig):
            past, future = augment(past, future, k_aug, self.yaw, self.mirror, self.reference,
                                   self.jitter_m, self.missing, *self.rig)
        if self.noise_std > 0:
            past = past + self.noise_std * jax.random.normal(k_noise, past.shape, past.dtype)
        return self.preprocess.to_model(past, future)

    def prepare_eval(self, host_batch) -> WindowBatch:
        """Validation batch: model frame and normalisation only (pure, jittable)."""
        past, future = host_batch
        return self.preprocess.to_model(jnp.asarray(past), jnp.asarray(future))

    @property
    def norm_stats(self) -> NormStats:
        """The preprocessor's normalisation statistics."""
        return self.preprocess.norm

    def example(self) -> tuple[np.ndarray, np.ndarray]:
        """A host batch of the training shape; ``prepare_eval(example())`` is what ``Task.init`` gets."""
        return self.host_batch(0)

    def save(self, out_dir) -> None:
        """Write the preprocessor beside the model (``preprocess.json``)."""
        self.preprocess.save(out_dir)

    def describe(self) -> dict[str, Any]:
        return {"train_windows": self.n_train_windows, "val_windows": self.n_val_windows,
                "augment": {"yaw": self.yaw, "mirror": self.mirror, "jitter_m": self.jitter_m, "missing": self.missing,
                            "rig_joint_m": self.rig[0], "rig_root_m": self.rig[1]},
                "input_noise_std": self.noise_std,
                "canonical": self.canonical}
