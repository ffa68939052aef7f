"""Human motion data: every source yields :class:`MotionClip` s at 10 Hz in metres, z-up.

Sources (thesis §2.1.5): the embedded procedural generator :func:`synthetic`
(the default, needs no files; built in :mod:`jaxfollow.data.procedural`),
Human3.6M positions files :func:`load_h36m`, BVH motion capture
:func:`load_bvh` / :func:`load_bvh_folder` (CMU and other rigs; the package
:mod:`jaxfollow.data.bvh`), the CMU BVH clips the project carries,
:func:`embedded_cmu`, and the real motion corpora it carries, one per
capture source (:data:`CARRIED`), :func:`real_corpus`: ``source="cmu"``
(default) every carried CMU clip (all rigs, leading T-pose dropped),
``subject`` the CMU subject number; ``source="bandai1"`` the Bandai-Namco
Research Motion Dataset 1 locomotion clips (CC BY-NC 4.0, non-commercial),
``subject`` ``"bandai1/<style>"``; :func:`clip_source` names a clip's source
(:mod:`jaxfollow.data.corpus`: :func:`build_corpus`, :func:`save_corpus`,
:func:`load_corpus`, :func:`carried_corpus`, :func:`motion_kind`).
"""

from jaxfollow.data.clip import TARGET_FPS, MotionClip, resample, validate_joints

# ``synthetic`` is both a submodule and its main function: importing the
# function here, after the submodule, leaves the package attribute bound to
# the function whatever is imported later.
from jaxfollow.data.synthetic import synthetic
from jaxfollow.data.h36m import H36M_TEST_SUBJECTS, H36M_TRAIN_SUBJECTS, load_h36m
from jaxfollow.data.bvh import bvh_info, cmu_subject, embedded_cmu, embedded_cmu_names, load_bvh, load_bvh_folder
from jaxfollow.data.corpus import (
    BANDAI1_LICENCE,
    CARRIED,
    CMU_LICENCE,
    MOTION_KINDS,
    build_corpus,
    carried_corpus,
    clip_source,
    labelled,
    load_corpus,
    motion_kind,
    real_corpus,
    save_corpus,
)
from jaxfollow.data.splits import split_by_subjects, split_clips
from jaxfollow.data.tracker import STANDING_OFFSETS, fill_missing, tracker_faults
from jaxfollow.data.windows import (
    NormStats,
    WindowBatch,
    WindowIterator,
    augment,
    from_model_frame,
    to_model_frame,
    windows,
)

__all__ = [
    "TARGET_FPS", "MotionClip", "resample", "validate_joints", "synthetic", "load_h36m",
    "H36M_TRAIN_SUBJECTS", "H36M_TEST_SUBJECTS", "load_bvh", "load_bvh_folder", "bvh_info",
    "embedded_cmu", "embedded_cmu_names", "windows", "to_model_frame", "from_model_frame",
    "augment", "split_clips", "split_by_subjects", "NormStats", "WindowBatch", "WindowIterator",
    "real_corpus", "build_corpus", "save_corpus", "load_corpus", "motion_kind", "MOTION_KINDS",
    "CMU_LICENCE", "cmu_subject", "BANDAI1_LICENCE", "CARRIED", "carried_corpus", "clip_source",
    "labelled", "fill_missing", "tracker_faults", "STANDING_OFFSETS",
]
