"""Clips into train / validation / test: at random by subject or clip, or by named subjects.

Splits are of whole clips (never of windows), deterministic, and keep every
subject in one split when split by subject.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from jaxfollow.data.clip import MotionClip


def split_clips(
    clips: Sequence[MotionClip],
    val_fraction: float = 0.1,
    test_fraction: float = 0.2,
    seed: int = 0,
    by: str = "subject",
) -> tuple[list[MotionClip], list[MotionClip], list[MotionClip]]:
    """Split clips into disjoint train / validation / test lists.

    ``by="subject"`` keeps all clips of a subject in one split (no person is
    seen in training and test); ``by="clip"`` splits clips individually.  The
    split is a deterministic function of ``seed``.  Validation is for model
    selection, test only for the final numbers (prediction notes: the
    published code selected on the test set; we do not).
    """
    if not 0 <= val_fraction < 1 or not 0 <= test_fraction < 1 or val_fraction + test_fraction >= 1:
        raise ValueError(f"bad split fractions val={val_fraction} test={test_fraction}")
    if by not in ("subject", "clip"):
        raise ValueError(f"by must be 'subject' or 'clip', got {by!r}")
    clips = list(clips)
    keys = sorted({c.subject for c in clips}) if by == "subject" else list(range(len(clips)))
    order = np.random.default_rng(seed).permutation(len(keys))
    n = len(keys)
    n_test = int(round(test_fraction * n)) if test_fraction > 0 else 0
    n_val = int(round(val_fraction * n)) if val_fraction > 0 else 0
    if test_fraction > 0:
        n_test = max(n_test, 1)
    if val_fraction > 0:
        n_val = max(n_val, 1)
    if n_test + n_val >= n:
        raise ValueError(f"{n} {by}s are too few for validation and test splits of {val_fraction}/{test_fraction}")
    test_keys = {keys[i] for i in order[:n_test]}
    val_keys = {keys[i] for i in order[n_test : n_test + n_val]}
    train, val, test = [], [], []
    for i, c in enumerate(clips):
        k = c.subject if by == "subject" else i
        (test if k in test_keys else val if k in val_keys else train).append(c)
    return train, val, test


def split_by_subjects(
    clips: Sequence[MotionClip],
    test_subjects: Sequence[str],
    val_subjects: Sequence[str] = (),
    source: str = "the data",
) -> tuple[list[MotionClip], list[MotionClip], list[MotionClip]]:
    """Split clips into train / validation / test by named subjects (``clip.subject``).

    Every clip of a subject in ``test_subjects`` goes to test, of one in
    ``val_subjects`` to validation, all others to train, so no subject is in
    two splits.  Subjects are compared as text (``32`` and ``"32"`` alike).

    Raises:
      ValueError: a subject named in both lists, a named subject with no clip
        in ``clips`` (the message names ``source`` and the subjects it has),
        or no training subject left.
    """
    test_s = [str(s) for s in test_subjects]
    val_s = [str(s) for s in val_subjects]
    both = sorted(set(test_s) & set(val_s))
    if both:
        raise ValueError(f"subjects {both} are named for both test and validation")
    clips = list(clips)
    have = {c.subject for c in clips}
    missing = [s for s in test_s + val_s if s not in have]
    if missing:
        known = sorted(have, key=lambda x: (len(x), x))
        raise ValueError(f"named subjects {missing} are not in {source}; its subjects: {known}")
    test = [c for c in clips if c.subject in test_s]
    val = [c for c in clips if c.subject in val_s]
    train = [c for c in clips if c.subject not in test_s and c.subject not in val_s]
    if not train:
        raise ValueError(f"no training subject left in {source} after holding out {test_s + val_s}")
    return train, val, test


__all__ = ["split_clips", "split_by_subjects"]
