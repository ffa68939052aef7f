"""Human3.6M 3D positions file -> :class:`MotionClip` s (thesis §2.1.5.1, §2.3.2.1).

The file is the one VideoPose3D and DLow use (``data_3d_h36m.npz``)::

    np.load(path, allow_pickle=True)["positions_3d"].item()
    # {subject: {action: array (T, 32, 3) float, metres, 50 Hz}}

Axes: the arrays are in the Human3.6M *world* (motion-capture) frame,
whose vertical axis is z (floor at z = 0, a standing subject's hip near
z = 0.9 m); VideoPose3D's ``prepare_data_h36m.py`` only divides the
original millimetres by 1000 and keeps that frame (camera frames come later,
from the extrinsics).  So the clips are already z-up, right-handed, metres;
no axis change is made.  The 17 kept joints are the indices
:data:`H36M_KEEP_JOINTS` of the 32, giving the order of
:data:`jaxfollow.skeleton.JOINT_NAMES`; 50 -> 10 Hz keeps every 5th frame
(the published STPOTR code; prediction notes).

Human3.6M itself cannot be redistributed (licence); tests build a small file
in the same format.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from jaxfollow import skeleton
from jaxfollow.data.clip import TARGET_FPS, MotionClip, resample

H36M_TRAIN_SUBJECTS: tuple[str, ...] = ("S1", "S5", "S6", "S7", "S8")
H36M_TEST_SUBJECTS: tuple[str, ...] = ("S9", "S11")

#: Indices of the 32 Human3.6M joints kept, in jaxfollow's 17-joint order.
H36M_KEEP_JOINTS: tuple[int, ...] = (0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27)
H36M_NUM_JOINTS: int = 32


def h36m_to_17(positions: np.ndarray) -> np.ndarray:
    """``(T, 32, 3)`` Human3.6M positions -> ``(T, 17, 3)`` jaxfollow joints."""
    if positions.ndim != 3 or positions.shape[1:] != (H36M_NUM_JOINTS, 3):
        raise ValueError(
            f"expected Human3.6M positions of shape (T, {H36M_NUM_JOINTS}, 3), "
            f"got {tuple(positions.shape)}"
        )
    return positions[:, list(H36M_KEEP_JOINTS)]


def load_h36m(
    path: str | Path,
    subjects: Sequence[str] = H36M_TRAIN_SUBJECTS + H36M_TEST_SUBJECTS,
    actions: Sequence[str] | None = None,
    fps_in: float = 50.0,
    fps: float = TARGET_FPS,
) -> list[MotionClip]:
    """Load clips of the given subjects (and actions) from a positions file.

    Args:
      path: ``.npz`` with key ``positions_3d`` (see module docstring).
      subjects: subject ids to load, e.g. :data:`H36M_TEST_SUBJECTS`.
      actions: action names to keep (exact, e.g. ``"Walking 1"``); all when
        None.  Names that no requested subject has raise ``ValueError``.
      fps_in: the file's frame rate (50 Hz).
      fps: output rate (10 Hz: every 5th frame).
    Returns:
      One :class:`MotionClip` per (subject, action), in file order, named
      ``f"{subject}/{action}"``, joints ``(T, 17, 3)`` float32 metres z-up.
    Raises:
      FileNotFoundError for a missing file; ValueError for a file that is not
      such an npz, lacks ``positions_3d``, an unknown subject (the message
      lists those available), a wrong array shape or NaN values.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"Human3.6M positions file not found: {path}")
    if isinstance(subjects, str):
        subjects = (subjects,)
    try:
        npz = np.load(path, allow_pickle=True)
    except Exception as e:  # np.load raises several types for non-npz data
        raise ValueError(f"{path}: not a numpy .npz positions file ({e})") from None
    if not hasattr(npz, "files"):
        raise ValueError(f"{path}: expected an .npz archive with key 'positions_3d', got a plain array")
    if "positions_3d" not in npz.files:
        raise ValueError(f"{path}: no key 'positions_3d' (keys: {list(npz.files)})")
    data = npz["positions_3d"]
    if data.dtype == object and data.shape == ():
        data = data.item()
    if not isinstance(data, dict):
        raise ValueError(
            f"{path}: 'positions_3d' must hold a dict subject -> action -> (T, 32, 3), "
            f"got {type(data).__name__}"
        )
    unknown = [s for s in subjects if s not in data]
    if unknown:
        raise ValueError(f"{path}: unknown subjects {unknown}; available: {sorted(data)}")
    if actions is not None:
        wanted = set(actions)
        present = {a for s in subjects for a in data[s]}
        missing = sorted(wanted - present)
        if missing:
            raise ValueError(
                f"{path}: actions {missing} not found for subjects {list(subjects)}; "
                f"available: {sorted(present)}"
            )
    clips: list[MotionClip] = []
    for subject in subjects:
        for action, positions in data[subject].items():
            if actions is not None and action not in wanted:
                continue
            what = f"{path} [{subject}/{action}]"
            positions = np.asarray(positions)
            if positions.ndim != 3 or positions.shape[1:] != (H36M_NUM_JOINTS, 3):
                raise ValueError(
                    f"{what}: expected shape (T, {H36M_NUM_JOINTS}, 3), got {tuple(positions.shape)}"
                )
            if not np.isfinite(positions).all():
                bad = np.unique(np.nonzero(~np.isfinite(positions))[0])
                raise ValueError(
                    f"{what}: NaN/inf values in {len(bad)} frames (first at frame {int(bad[0])})"
                )
            joints = resample(h36m_to_17(positions).astype(np.float32), fps_in, fps)
            clips.append(
                MotionClip(joints=joints, fps=float(fps), name=f"{subject}/{action}",
                           subject=subject, action=action)
            )
    return clips
