"""A motion corpus in one compact file: many clips at 10 Hz, 17 joints, with their labels.

:func:`build_corpus` loads BVH files (:func:`~jaxfollow.data.bvh.load_bvh`,
any rig it maps; leading T-pose dropped), :func:`save_corpus` writes them to
one ``.npz`` file and :func:`load_corpus` reads them back as
:class:`~jaxfollow.data.clip.MotionClip` s.  The package carries one corpus
per capture source (:data:`CARRIED`, read by :func:`real_corpus` without any
file outside the package):

* ``"cmu"``: CMU Graphics Lab motion-capture BVH clips
  (:data:`REAL_CORPUS`, licence :data:`CMU_LICENCE`), ``subject`` the CMU
  subject number (``"35"``);
* ``"bandai1"``: the locomotion clips of the Bandai-Namco Research Motion
  Dataset 1 (walk, walk-back, walk-left, walk-right, run, dash in 15
  styles), licence :data:`BANDAI1_LICENCE` (CC BY-NC 4.0, non-commercial
  use only; ``assets/corpus/BANDAI1_NOTICE.md``), ``subject``
  ``"bandai1/<style>"``, ``action`` the content (``"walk-back"``).

:func:`clip_source` names the capture source of a clip from its name; the
rules that name a file's source, subject and action are :func:`file_labels`
(applied to a clip by :func:`labelled`, as :func:`build_corpus` and the
``bvh:DIR`` training source do), the licence :data:`LICENCES`.

File layout (``numpy.savez_compressed``, no pickled objects), ``N`` frames of
all clips end to end, ``C`` clips:

* ``root`` ``(N, 3)`` float32: the hip (joint 0), metres, z-up world frame.
* ``rel`` ``(N, 16, 3)`` float16 or float32: joints 1..16 minus the hip.
  Hip-relative coordinates stay within about 1 m, where float16 steps are
  under 0.5 mm; world coordinates (metres to tens of metres) stay float32.
* ``clip_start`` ``(C + 1,)`` int64: clip ``c`` is frames
  ``clip_start[c]:clip_start[c + 1]``.
* ``name``, ``subject``, ``rig``, ``licence``, ``action`` ``(C,)`` str.
* ``meta``: JSON text: ``format``, ``fps`` (10), ``joint_names``, ``dtype``
  of ``rel``, and ``max_error_m`` / ``mean_error_m``: the measured distance
  between each stored joint and the loader's float32 joint (metres, over
  all joints and frames).
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import io
import json
import re
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from jaxfollow import skeleton
from jaxfollow.data.bvh import bvh_info, load_bvh
from jaxfollow.data.bvh.load import cmu_trial
from jaxfollow.data.clip import TARGET_FPS, MotionClip

#: Licence string of the CMU Graphics Lab clips (``mocap.cs.cmu.edu``).
CMU_LICENCE: str = "CMU Graphics Lab Motion Capture Database, mocap.cs.cmu.edu; free for research use"

#: Licence string of the Bandai-Namco Research Motion Dataset 1 clips (attribution the licence asks for).
BANDAI1_LICENCE: str = (
    "Bandai-Namco-Research-Motiondataset, Bandai Namco Research Inc.; "
    "CC BY-NC 4.0 (https://creativecommons.org/licenses/by-nc/4.0/), non-commercial use only; "
    "converted to 17 joints at 10 Hz"
)

#: The corpora the package carries, by capture source: file under ``jaxfollow/assets``
#: (each built by ``jaxfollow build-corpus`` from a folder of that source's BVH clips).
CARRIED: dict[str, str] = {"cmu": "corpus/cmu_real.npz", "bandai1": "corpus/bandai1.npz"}

#: Licence of each source's clips (the keys of :data:`CARRIED`).
LICENCES: dict[str, str] = {"cmu": CMU_LICENCE, "bandai1": BANDAI1_LICENCE}

#: The CMU corpus the package carries (``CARRIED["cmu"]``).
REAL_CORPUS: str = CARRIED["cmu"]

#: Bandai-Namco dataset 1 file stems: ``dataset-1_<content>_<style>_<id>`` (``dataset-1_walk-back_not-confident_001``).
_BANDAI1_NAME = re.compile(r"^dataset-1_(?P<content>[a-z-]+)_(?P<style>[a-z-]+)_(?P<id>\d+)$", re.IGNORECASE)

FORMAT_VERSION = 1
_DTYPES = ("float16", "float32")
_TEXT_FIELDS = ("name", "subject", "rig", "licence", "action")


@dataclasses.dataclass(frozen=True)
class Corpus:
    """Clips and their labels, as :func:`build_corpus` makes them and :func:`save_corpus` writes them.

    Attributes:
      clips: the clips, joints ``(T, 17, 3)`` float32 metres z-up at 10 Hz,
        ``subject`` set (:func:`~jaxfollow.data.bvh.cmu_subject`, :func:`file_labels`).
      rigs: per clip, the source rig (:func:`jaxfollow.data.bvh.rig_name`).
      licences: per clip, the licence string.
      meta: ``dtype``, ``fps``, ``max_error_m``, ``mean_error_m`` (see the module docstring).
    """

    clips: tuple[MotionClip, ...]
    rigs: tuple[str, ...]
    licences: tuple[str, ...]
    meta: dict

    def table(self) -> list[dict]:
        """One row per clip: name, subject, rig, licence, frames, seconds, motion kind."""
        return [
            {"name": c.name, "subject": c.subject, "rig": r, "licence": lic, "frames": c.num_frames,
             "seconds": c.seconds, "kind": motion_kind(c)}
            for c, r, lic in zip(self.clips, self.rigs, self.licences)
        ]


def file_labels(stem: str) -> tuple[str, str | None, str | None] | None:
    """Capture source, subject and action of a clip from its file stem, for the sources of :data:`CARRIED`.

    * CMU (``cmu_<subject>_<trial>...``): ``("cmu", None, None)``, the
      loader's labels stand (:func:`~jaxfollow.data.bvh.cmu_subject`);
    * Bandai-Namco dataset 1 (``dataset-1_<content>_<style>_<id>``):
      ``("bandai1", "bandai1/<style>", "<content>")``, so a split by subject
      holds out whole styles;
    * anything else: None.
    """
    stem = Path(stem).name
    if cmu_trial(stem) is not None:
        return "cmu", None, None
    m = _BANDAI1_NAME.match(stem)
    if m:
        return "bandai1", f"bandai1/{m['style'].lower()}", m["content"].lower()
    return None


def labelled(clip: MotionClip) -> MotionClip:
    """``clip`` with the subject and action :func:`file_labels` gives its name (unchanged when it gives none)."""
    labels = file_labels(clip.name)
    if labels is None:
        return clip
    relabel = {k: v for k, v in zip(("subject", "action"), labels[1:]) if v is not None}
    return clip.replace(**relabel) if relabel else clip


def clip_source(clip: MotionClip | str) -> str | None:
    """The capture source (a key of :data:`CARRIED`) of a clip or clip name, from the name; None when unknown.

    ``clip_source("cmu_35_01_cgspeed") == "cmu"``,
    ``clip_source("dataset-1_run_old_001") == "bandai1"``; a clip loaded from
    a user's folder under its source's file name gets that source too.
    """
    labels = file_labels(clip if isinstance(clip, str) else clip.name)
    return None if labels is None else labels[0]


def _quantise(joints: np.ndarray, dtype: str) -> tuple[np.ndarray, np.ndarray]:
    """``(T, 17, 3)`` -> (root ``(T, 3)`` float32, hip-relative joints 1..16 ``(T, 16, 3)`` dtype)."""
    root = joints[:, skeleton.ROOT].astype(np.float32)
    rel = np.delete(joints, skeleton.ROOT, axis=1) - joints[:, skeleton.ROOT : skeleton.ROOT + 1]
    return root, rel.astype(dtype)


def _dequantise(root: np.ndarray, rel: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_quantise`: ``(T, 17, 3)`` float32."""
    root = root.astype(np.float32)
    others = rel.astype(np.float32) + root[:, None]
    return np.insert(others, skeleton.ROOT, root, axis=1)


def build_corpus(
    paths: Sequence[str | Path],
    dtype: str = "float16",
    licence: str | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    **load_kwargs,
) -> Corpus:
    """Load BVH files into a :class:`Corpus` at 10 Hz and measure the storage error of ``dtype``.

    Args:
      paths: BVH files (``.bvh`` / ``.bvh.gz``), any rig :func:`load_bvh` maps.
      dtype: ``"float16"`` or ``"float32"``, storage of the hip-relative joints.
      licence: licence string for every clip; when None, each clip's is that
        of its source (:data:`LICENCES` of :func:`clip_source`: CMU file names
        ``cmu_<subject>_<trial>...``, Bandai-Namco ``dataset-1_...``) and
        ``"unknown"`` for others.  Subject and action of Bandai-Namco clips
        come from the file name (:func:`labelled`) unless ``load_kwargs``
        names a subject or an action.
      progress: called as ``progress(done, total, name)`` after each file.
      load_kwargs: passed to :func:`load_bvh` (``min_frames``, ``units``, ...).
    Raises:
      ValueError for no paths, an unknown ``dtype`` or two files of one name;
      the loader's errors for a missing or bad file.
    """
    if dtype not in _DTYPES:
        raise ValueError(f"dtype must be one of {_DTYPES}, got {dtype!r}")
    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("build_corpus: no BVH files given")
    clips, rigs, licences = [], [], []
    for k, path in enumerate(paths):
        clip = load_bvh(path, **load_kwargs)  # subject: bvh.cmu_subject of the file name
        if "subject" not in load_kwargs and "action" not in load_kwargs:
            clip = labelled(clip)
        clips.append(clip)
        rigs.append(bvh_info(path, **{a: load_kwargs[a] for a in ("mapping", "up_axis", "units")
                                      if a in load_kwargs})["rig"])
        licences.append(licence if licence is not None else LICENCES.get(clip_source(clip), "unknown"))
        if progress is not None:
            progress(k + 1, len(paths), clip.name)
    names = [c.name for c in clips]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ValueError(f"build_corpus: several files have the clip names {dupes}")
    errors = []
    for clip in clips:
        back = _dequantise(*_quantise(clip.joints, dtype))
        errors.append(np.linalg.norm(back.astype(np.float64) - clip.joints, axis=-1).ravel())
    err = np.concatenate(errors)
    meta = {
        "format": FORMAT_VERSION, "fps": TARGET_FPS, "joint_names": list(skeleton.JOINT_NAMES),
        "dtype": dtype, "max_error_m": float(err.max()), "mean_error_m": float(err.mean()),
    }
    return Corpus(clips=tuple(clips), rigs=tuple(rigs), licences=tuple(licences), meta=meta)


def save_corpus(corpus: Corpus, path: str | Path) -> Path:
    """Write ``corpus`` to ``path`` (``.npz``, layout in the module docstring); returns the path."""
    path = Path(path)
    dtype = corpus.meta["dtype"]
    parts = [_quantise(c.joints, dtype) for c in corpus.clips]
    start = np.concatenate([[0], np.cumsum([c.num_frames for c in corpus.clips])]).astype(np.int64)
    text = {
        "name": [c.name for c in corpus.clips], "subject": [c.subject for c in corpus.clips],
        "rig": list(corpus.rigs), "licence": list(corpus.licences),
        "action": [c.action for c in corpus.clips],
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        np.savez_compressed(
            f,
            root=np.concatenate([p[0] for p in parts]),
            rel=np.concatenate([p[1] for p in parts]),
            clip_start=start,
            meta=np.array(json.dumps(corpus.meta)),
            **{k: np.array(v, dtype=str) for k, v in text.items()},
        )
    return path


def read_corpus(source: str | Path | bytes) -> Corpus:
    """Read a corpus file (a path, or its bytes) written by :func:`save_corpus`.

    Raises ``FileNotFoundError`` for a missing file and ``ValueError`` naming
    the problem for a file that is not a corpus (not ``.npz``, fields missing,
    inconsistent sizes).
    """
    what = "<bytes>" if isinstance(source, bytes) else str(source)
    if not isinstance(source, bytes):
        if not Path(source).is_file():
            raise FileNotFoundError(f"corpus file not found: {source}")
        source = Path(source).read_bytes()
    try:
        with np.load(io.BytesIO(source), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as e:  # zipfile.BadZipFile, OSError, ValueError, EOFError
        raise ValueError(f"{what}: not a corpus file (.npz): {e}") from None
    need = ("root", "rel", "clip_start", "meta") + _TEXT_FIELDS
    missing = [k for k in need if k not in arrays]
    if missing:
        raise ValueError(f"{what}: not a corpus file, fields {missing} missing")
    meta = json.loads(str(arrays["meta"]))
    start = arrays["clip_start"]
    n_clips = len(start) - 1
    n = len(arrays["root"])
    if (arrays["rel"].shape != (n, skeleton.NUM_JOINTS - 1, 3) or start[0] != 0 or start[-1] != n
            or np.any(np.diff(start) <= 0) or any(len(arrays[k]) != n_clips for k in _TEXT_FIELDS)):
        raise ValueError(
            f"{what}: corrupt corpus: root {arrays['root'].shape}, rel {arrays['rel'].shape}, "
            f"{n_clips} clips ending at frame {int(start[-1])}"
        )
    joints = _dequantise(arrays["root"], arrays["rel"])
    clips = tuple(
        MotionClip(
            joints=joints[start[c] : start[c + 1]], fps=float(meta.get("fps", TARGET_FPS)),
            name=str(arrays["name"][c]), subject=str(arrays["subject"][c]),
            action=str(arrays["action"][c]),
        )
        for c in range(n_clips)
    )
    return Corpus(
        clips=clips, rigs=tuple(str(r) for r in arrays["rig"]),
        licences=tuple(str(x) for x in arrays["licence"]), meta=meta,
    )


def load_corpus(source: str | Path | bytes) -> list[MotionClip]:
    """The clips of a corpus file (:func:`read_corpus`), ``subject`` set, 10 Hz."""
    return list(read_corpus(source).clips)


def _check_source(source: str) -> str:
    if source not in CARRIED:
        raise ValueError(f"unknown corpus source {source!r}; the package carries {sorted(CARRIED)}")
    return source


def carried_corpus(source: str = "cmu") -> Corpus:
    """The whole carried corpus of one capture source (:data:`CARRIED`), clips with rigs, licences and meta.

    Raises:
      ValueError naming the known sources for an unknown ``source``.
    """
    path = CARRIED[_check_source(source)]
    return read_corpus(importlib.resources.files("jaxfollow").joinpath("assets", *path.split("/")).read_bytes())


def real_corpus(subjects: Sequence[str] | None = None, source: str = "cmu") -> list[MotionClip]:
    """The real motion-capture clips the package carries of one capture source (:data:`CARRIED`), 10 Hz.

    * ``source="cmu"`` (the default): the carried CMU clips in every rig
      (T-pose dropped), ``subject`` the CMU subject number as text
      (``"35"``), licence :data:`CMU_LICENCE`.  The data was obtained from
      mocap.cs.cmu.edu (created with funding from NSF EIA-0196217).
    * ``source="bandai1"``: 105 Bandai-Namco Research Motion Dataset 1
      locomotion clips (610 s), ``subject`` ``"bandai1/<style>"`` (15
      styles), ``action`` the content (``"walk"``, ``"walk-back"``,
      ``"walk-left"``, ``"walk-right"``, ``"run"``, ``"dash"``), licence
      :data:`BANDAI1_LICENCE`: CC BY-NC 4.0, non-commercial use only, with
      attribution "Bandai-Namco-Research-Motiondataset, Bandai Namco Research Inc.".

    Needs no file outside the package.

    Args:
      subjects: keep only these subjects (``["35", "83"]``, ``["bandai1/old"]``); all when None.
      source: which carried corpus, a key of :data:`CARRIED`.
    Raises:
      ValueError naming the known sources for an unknown ``source``, or
      naming unknown subjects.
    """
    clips = list(carried_corpus(source).clips)
    if subjects is None:
        return clips
    wanted = [str(s) for s in subjects]
    have = sorted({c.subject for c in clips}, key=lambda s: (len(s), s))
    unknown = [s for s in wanted if s not in have]
    if unknown:
        raise ValueError(f"unknown subjects {unknown} in the real corpus {source!r}; it has {have}")
    return [c for c in clips if c.subject in wanted]


# ---------------------------------------------------------------------------
# Motion kinds
# ---------------------------------------------------------------------------

MOTION_KINDS: tuple[str, ...] = ("straight walk", "turn", "start/stop", "run", "other")

#: Hip speeds (m/s, horizontal, path smoothed over 0.5 s) of :func:`motion_kind`.
RUN_SPEED: float = 2.2  # 90th percentile at or above this: run
STOP_SPEED: float = 0.25  # below: standing
MOVE_SPEED: float = 0.5  # above: walking
#: Heading change (degrees) making a turn: net over the clip, or summed in absolute value.
TURN_NET_DEG: float = 30.0
TURN_TOTAL_DEG: float = 90.0


def _longest_run(mask: np.ndarray) -> int:
    best = cur = 0
    for m in mask:
        cur = cur + 1 if m else 0
        best = max(best, cur)
    return best


def motion_kind(clip: MotionClip) -> str:
    """What a clip's hip path does, one of :data:`MOTION_KINDS` (first rule that holds):

    1. ``"run"``: the 90th percentile of the hip speed (path smoothed over
       0.5 s) is at least :data:`RUN_SPEED`;
    2. ``"start/stop"``: standing (speed below :data:`STOP_SPEED`) for at
       least 0.5 s in a row and 10 % of the clip, and walking (above
       :data:`MOVE_SPEED`) for at least 1 s in a row;
    3. ``"turn"``: walking, the heading of the path smoothed over 1 s (one
       stride, so the sway of the steps cancels) changes by at least
       :data:`TURN_NET_DEG` net or :data:`TURN_TOTAL_DEG` summed in absolute value;
    4. ``"straight walk"``: walking at least 80 % of the time;
    5. ``"other"``: anything else (standing, very slow or stylised motion).

    Only the hip's horizontal path ``clip.trajectory[:, :2]`` is used.
    """
    xy = np.asarray(clip.trajectory[:, :2], dtype=np.float64)
    fps = clip.fps

    def smoothed_velocity(seconds: float) -> np.ndarray:
        w = max(1, min(int(round(seconds * fps)), len(xy) - 1))
        kern = np.ones(w) / w
        path = np.stack([np.convolve(xy[:, i], kern, mode="valid") for i in range(2)], -1)
        return np.diff(path, axis=0) * fps

    if len(xy) < 3:
        return "other"
    speed = np.linalg.norm(smoothed_velocity(0.5), axis=-1)
    if np.percentile(speed, 90) >= RUN_SPEED:
        return "run"
    stopped, moving = speed < STOP_SPEED, speed > MOVE_SPEED
    if (_longest_run(stopped) >= 0.5 * fps and stopped.mean() >= 0.1
            and _longest_run(moving) >= 1.0 * fps):
        return "start/stop"
    vel = smoothed_velocity(1.0)
    walking = np.linalg.norm(vel, axis=-1) > MOVE_SPEED
    turn = np.angle(np.exp(1j * np.diff(np.arctan2(vel[:, 1], vel[:, 0]))))
    turn = np.degrees(turn[walking[1:] & walking[:-1]])
    if abs(turn.sum()) >= TURN_NET_DEG or np.abs(turn).sum() >= TURN_TOTAL_DEG:
        return "turn"
    if moving.mean() >= 0.8:
        return "straight walk"
    return "other"
