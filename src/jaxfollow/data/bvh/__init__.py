"""BVH motion capture -> :class:`~jaxfollow.data.clip.MotionClip` (thesis §2.1.5.2, CMU motion capture).

A BVH file is parsed (:mod:`.parse`), its forward kinematics run over all
frames at once with numpy (:mod:`.kinematics`), the rig's joints mapped onto
the 17 jaxfollow joints (:data:`skeleton.JOINT_NAMES`, :mod:`.rig`), converted
to metres and the z-up world frame, with a leading calibration T-pose dropped,
and resampled to 10 Hz (:mod:`.convert`); :mod:`.load` reads files, folders
and the CMU clips the package carries.

Output: joints ``(T, 17, 3)`` float32, metres, z-up, right-handed (a proper
rotation of the file's axes, so left stays left), 10 Hz.  The person faces
where they walk with their left hip on their left (tested on the CMU clips
with :func:`skeleton.facing_yaw`).
"""

from jaxfollow.data.bvh.parse import BvhSkeleton, parse_bvh
from jaxfollow.data.bvh.kinematics import forward_kinematics
from jaxfollow.data.bvh.rig import (
    HEAD_TO_LEG,
    JOINT_ALIASES,
    RIG_SIGNATURES,
    JointMap,
    map_joints,
    normalize_joint_name,
    rig_name,
)
from jaxfollow.data.bvh.convert import (
    ANKLE_HEIGHT_M,
    UNIT_SCALES,
    body_height,
    bvh_to_clip,
    convert_bvh,
    detect_units,
    detect_up_axis,
)
from jaxfollow.data.bvh.load import bvh_info, cmu_subject, embedded_cmu, embedded_cmu_names, load_bvh, load_bvh_folder

__all__ = [
    "BvhSkeleton", "parse_bvh", "forward_kinematics", "HEAD_TO_LEG", "JOINT_ALIASES", "RIG_SIGNATURES",
    "JointMap", "map_joints", "normalize_joint_name", "rig_name", "ANKLE_HEIGHT_M", "UNIT_SCALES",
    "body_height", "bvh_to_clip", "convert_bvh", "detect_units", "detect_up_axis", "bvh_info",
    "cmu_subject", "embedded_cmu", "embedded_cmu_names", "load_bvh", "load_bvh_folder",
]
