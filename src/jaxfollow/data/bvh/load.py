"""Loading BVH clips: one file, a folder, the CMU clips the package carries; labels from file names."""

from __future__ import annotations

import importlib.resources
import re
from pathlib import Path
from typing import Mapping, Sequence

from jaxfollow.data.bvh.convert import bvh_to_clip, convert_bvh
from jaxfollow.data.bvh.parse import decode_bvh, parse_bvh, read_bvh_text
from jaxfollow.data.clip import TARGET_FPS, MotionClip

#: Actions of the CMU trials the project carries (README of the data folder).
_CMU_ACTIONS: dict[tuple[int, int], str] = {
    (2, 1): "walk", (2, 2): "walk", (2, 3): "run",
    (3, 1): "walk", (3, 2): "walk",  # walk on uneven terrain
    (5, 1): "walk", (16, 11): "walk",  # walk, veer left
    (131, 2): "walk",  # start, walk, stop (stylised)
}
_ACTION_WORDS = ("walk", "run", "jog", "jump", "sit", "stand", "dance", "turn")


def _clip_stem(name: str) -> str:
    return re.sub(r"\.bvh(\.gz)?$", "", Path(name).name, flags=re.IGNORECASE)


def cmu_trial(stem: str) -> tuple[int, int] | None:
    """CMU subject and trial numbers of a file stem: ``"cmu_35_01_cgspeed"`` -> ``(35, 1)``;
    None for a name that is not ``cmu_<subject>_<trial>...``."""
    m = re.match(r"cmu_?(\d+)_(\d+)", stem, flags=re.IGNORECASE)
    return (int(m.group(1)), int(m.group(2))) if m else None


def cmu_subject(stem: str) -> str:
    """The subject label of a clip from its file name, the one rule of every
    loader: the CMU subject number as text, ``"cmu_35_01_cgspeed"`` -> ``"35"``,
    ``"cmu_002_01"`` -> ``"2"``; a name that is not ``cmu_<subject>_<trial>...``
    -> the name itself (without folders)."""
    trial = cmu_trial(Path(stem).name)
    return str(trial[0]) if trial else Path(stem).name


def _subject_action(stem: str) -> tuple[str, str]:
    """``"cmu_002_01_iclone"`` -> (``"2"``, ``"walk"``); others -> (stem, keyword or "")."""
    trial = cmu_trial(stem)
    if trial:
        return cmu_subject(stem), _CMU_ACTIONS.get(trial, "")
    low = stem.lower()
    return stem, next((w for w in _ACTION_WORDS if w in low), "")


def bvh_info(path: str | Path, **kwargs) -> dict:
    """What :func:`load_bvh` would detect for a file: up axis, units, scale,
    frame rate, rig, joint mapping, T-pose frames dropped (``kwargs``: ``mapping``,
    ``up_axis``, ``units``, ``ground``, ``drop_tpose``; see :func:`convert_bvh`)."""
    path = Path(path)
    bvh = parse_bvh(read_bvh_text(path), source=str(path))
    return convert_bvh(bvh, source=str(path), **kwargs)[1]


def load_bvh(
    path: str | Path,
    mapping: Mapping[str, str] | None = None,
    fps: float = TARGET_FPS,
    up_axis: str | None = None,
    units: str | float | None = None,
    name: str | None = None,
    subject: str | None = None,
    action: str | None = None,
    min_frames: int = 1,
    ground: bool | str = "auto",
    drop_tpose: bool = True,
) -> MotionClip:
    """Load a BVH file (``.bvh`` or gzipped ``.bvh.gz``) as a 17-joint clip.

    Args:
      path: the file.
      mapping: ``{jaxfollow joint name: BVH joint name}`` overriding the alias
        table (:data:`JOINT_ALIASES`), e.g. ``{"hip": "pelvis"}``.
      fps: output frame rate (10 Hz, thesis §2.3.2.1); resampled with
        :func:`~jaxfollow.data.clip.resample`.
      up_axis: the file's up axis (``"y"``, ``"z"``, ``"-y"``, ...); detected
        from head-above-feet when None.  Output is always z-up, right-handed.
      units: ``"m"``, ``"cm"``, ``"mm"``, ``"inch_cmu"`` or metres per unit;
        detected from the body height when None.
      name, subject, action: clip labels; default from the file name
        (:func:`cmu_subject`: CMU ``cmu_<subject>_<trial>`` files get the
        subject number, ``"2"``, and the known action).
      min_frames: raise when fewer frames than this remain at ``fps``
        (``25`` = one 5+20 prediction window).
      ground: vertical placement.  ``"auto"`` (default) keeps the file's
        heights unless its floor is evidently elsewhere (lowest ankle over
        the clip below 0 m or above 0.25 m, as in some iClone exports), then
        shifts z so that the lowest ankle is at :data:`ANKLE_HEIGHT_M`;
        ``True`` always does that shift; ``False`` never.
      drop_tpose: drop a leading calibration T-pose and its blend into the
        motion, detected by pose
        (:func:`~jaxfollow.data.clip.leading_tpose_frames`), before resampling.
    Returns:
      :class:`MotionClip`, joints ``(T, 17, 3)`` float32 metres, z-up.
    Raises:
      FileNotFoundError for a missing file; ValueError for a file that is not
      BVH, truncated or NaN motion, unmappable joints, undetectable units, or
      a clip shorter than ``min_frames``.
    """
    path = Path(path)
    text = read_bvh_text(path)
    bvh = parse_bvh(text, source=str(path))
    stem = _clip_stem(path.name)
    subj, act = _subject_action(stem)
    return bvh_to_clip(
        bvh, mapping=mapping, fps=fps, up_axis=up_axis, units=units,
        name=stem if name is None else name,
        subject=subj if subject is None else subject,
        action=act if action is None else action,
        min_frames=min_frames, ground=ground, source=str(path), drop_tpose=drop_tpose,
    )


def load_bvh_folder(path: str | Path, pattern: str = "*.bvh*", **kwargs) -> list[MotionClip]:
    """Every BVH file in a folder matching ``pattern`` (sorted by name), loaded
    with :func:`load_bvh` (``kwargs`` passed on; ``name`` is always the file stem).

    Raises ``FileNotFoundError`` for a missing folder and ``ValueError`` when
    nothing matches.
    """
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"BVH folder not found: {path}")
    files = sorted(p for p in path.glob(pattern) if p.is_file())
    if not files:
        raise ValueError(f"no files matching {pattern!r} in {path}")
    kwargs.pop("name", None)
    return [load_bvh(f, **kwargs) for f in files]


def _embedded_dir():
    return importlib.resources.files("jaxfollow").joinpath("assets", "cmu")


def embedded_cmu_names() -> list[str]:
    """Names of the CMU clips shipped in ``jaxfollow/assets/cmu`` (sorted)."""
    return sorted(_clip_stem(f.name) for f in _embedded_dir().iterdir() if f.name.endswith(".bvh.gz"))


def embedded_cmu(names: Sequence[str] | None = None, **kwargs) -> list[MotionClip]:
    """The CMU motion-capture clips carried in the package, as 10 Hz clips.

    The data was obtained from mocap.cs.cmu.edu (created with funding from NSF
    EIA-0196217); see ``assets/cmu/README.md`` for the terms.  Needs no files
    outside the package.

    Args:
      names: clip names (``"cmu_16_11"``, ``.bvh``/``.bvh.gz`` suffix allowed);
        all of them when None.
      kwargs: passed to the loader (``fps``, ``min_frames``, ...);
        ``drop_tpose`` is False unless given, so that these clips load as they
        always have (``cmu_003_02_iclone`` keeps its first 0.4 s of T-pose arms;
        :func:`jaxfollow.data.real_corpus` has it dropped).
    """
    kwargs.setdefault("drop_tpose", False)
    available = embedded_cmu_names()
    wanted = available if names is None else [_clip_stem(n) for n in names]
    unknown = [n for n in wanted if n not in available]
    if unknown:
        raise ValueError(f"unknown embedded CMU clips {unknown}; available: {available}")
    clips = []
    for stem in wanted:
        res = _embedded_dir().joinpath(stem + ".bvh.gz")
        source = f"jaxfollow/assets/cmu/{stem}.bvh.gz"
        bvh = parse_bvh(decode_bvh(res.read_bytes(), source), source=source)
        subj, act = _subject_action(stem)
        clips.append(
            bvh_to_clip(
                bvh, name=stem, subject=subj, action=act, source=source, **kwargs
            )
        )
    return clips
