"""Human motion data: every source yields :class:`MotionClip` s at 10 Hz in metres, z-up.

Sources (thesis §2.1.5): the embedded procedural generator :func:`synthetic`
(the default, needs no files), Human3.6M positions files :func:`load_h36m`,
BVH motion capture :func:`load_bvh` / :func:`load_bvh_folder` (CMU and other
rigs), and the CMU clips the project carries, :func:`embedded_cmu`.
"""

from jaxfollow.data.clip import TARGET_FPS, MotionClip, resample, validate_joints

# The loaders are imported on first use, so that importing one source does not
# pull in the others (and a broken optional source cannot break the rest).
_LAZY = {
    "synthetic": "jaxfollow.data.synthetic",
    "load_h36m": "jaxfollow.data.h36m",
    "H36M_TRAIN_SUBJECTS": "jaxfollow.data.h36m",
    "H36M_TEST_SUBJECTS": "jaxfollow.data.h36m",
    "load_bvh": "jaxfollow.data.bvh",
    "load_bvh_folder": "jaxfollow.data.bvh",
    "embedded_cmu": "jaxfollow.data.bvh",
    "windows": "jaxfollow.data.windows",
    "to_model_frame": "jaxfollow.data.windows",
    "from_model_frame": "jaxfollow.data.windows",
    "augment": "jaxfollow.data.windows",
    "split_clips": "jaxfollow.data.windows",
    "NormStats": "jaxfollow.data.windows",
    "WindowBatch": "jaxfollow.data.windows",
    "WindowIterator": "jaxfollow.data.windows",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'jaxfollow.data' has no attribute {name!r}")


__all__ = ["TARGET_FPS", "MotionClip", "resample", "validate_joints", *_LAZY]
