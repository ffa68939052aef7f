"""Body-tracker skeletons to the 17 Human3.6M joints (:mod:`jaxfollow.skeleton`).

:func:`to_h36m` takes the 3D joints a body tracker gives, ``(..., J, 3)`` in
one of the :data:`LAYOUTS` (COCO-17 lifted to 3D, MediaPipe BlazePose-33 world
landmarks, ZED BODY_18 / BODY_34 / BODY_38, Azure Kinect 32, Kinect v2 25,
OpenPose BODY_25), and returns ``(joints (..., 17, 3), valid (..., 17))`` in the
package's convention: metres, x forward (away from the sensor), y left, z up.

Every layout maps by the same rule, joint names to Human3.6M joints:

* the hips, knees, ankles (Human3.6M's "foot" joints), shoulders, elbows and
  wrists are the tracker's joints of those names;
* hip (root) = the mean of the two hips; thorax = the mean of the two
  shoulders; spine = halfway between hip and thorax;
* neck/nose = the tracker's nose (Kinect v2, which has none: halfway between
  thorax and head);
* head = the tracker's head joint where it has one (ZED BODY_34, Azure Kinect,
  Kinect v2), else the mean of the ears (about 10 cm under Human3.6M's head top).

A Human3.6M joint is valid where every tracker joint it is made of is valid
(``valid`` in, ``(..., J)`` booleans, e.g. confidence above a threshold; NaN is
allowed where a joint is invalid), so a lost tracker joint becomes the
``valid`` mask of :func:`jaxfollow.predict`.

Axes and units: each layout has its sensor's default (``Layout.frame``,
``Layout.units``); pass ``frame=`` / ``units=`` where a tracker was set up
otherwise.  Frames: ``"camera"`` — x right, y down, z forward (image axes: the
default of the ZED SDK, Azure Kinect, BlazePose world landmarks, lifted COCO and
OpenPose 3D); ``"kinect2"`` — x to the sensor's left, y up, z forward (Kinect
v2 camera space); ``"z_up"`` — x forward, y left, z up (ROS REP 103, e.g. the
ZED SDK's ``RIGHT_HANDED_Z_UP_X_FWD``), returned as given.  Units ``"m"`` or
``"mm"`` (Azure Kinect, and the ZED SDK's default).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxfollow import skeleton

__all__ = ["Layout", "LAYOUTS", "FRAMES", "to_h36m"]

#: our axes (x forward, y left, z up) as rows of the sensor's axes: ours = M @ sensor
FRAMES: dict[str, np.ndarray] = {
    "camera": np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], np.float32),
    "kinect2": np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], np.float32),
    "z_up": np.eye(3, dtype=np.float32),
}
UNITS = {"m": 1.0, "mm": 1e-3}


@dataclasses.dataclass(frozen=True)
class Layout:
    """A tracker's skeleton: its joint names in order, its default frame and units."""

    name: str
    joints: tuple[str, ...]
    frame: str = "camera"
    units: str = "m"

    def index(self, joint: str) -> int | None:
        return self.joints.index(joint) if joint in self.joints else None


_COCO17 = ("nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
           "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee",
           "right_knee", "left_ankle", "right_ankle")
_BLAZEPOSE33 = ("nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye",
                "right_eye_outer", "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder",
                "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_pinky",
                "right_pinky", "left_index", "right_index", "left_thumb", "right_thumb", "left_hip", "right_hip",
                "left_knee", "right_knee", "left_ankle", "right_ankle", "left_heel", "right_heel",
                "left_foot_index", "right_foot_index")
_BODY18 = ("nose", "neck", "right_shoulder", "right_elbow", "right_wrist", "left_shoulder", "left_elbow",
           "left_wrist", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee", "left_ankle",
           "right_eye", "left_eye", "right_ear", "left_ear")
# ZED BODY_34 and Azure Kinect share one order (Azure's foot is ZED's foot; ZED adds two heels)
_KINECT_AZURE = ("pelvis", "spine_navel", "spine_chest", "neck", "left_clavicle", "left_shoulder", "left_elbow",
                 "left_wrist", "left_hand", "left_handtip", "left_thumb", "right_clavicle", "right_shoulder",
                 "right_elbow", "right_wrist", "right_hand", "right_handtip", "right_thumb", "left_hip",
                 "left_knee", "left_ankle", "left_foot", "right_hip", "right_knee", "right_ankle", "right_foot",
                 "head", "nose", "left_eye", "left_ear", "right_eye", "right_ear")
_BODY38 = ("pelvis", "spine_1", "spine_2", "spine_3", "neck", "nose", "left_eye", "right_eye", "left_ear",
           "right_ear", "left_clavicle", "right_clavicle", "left_shoulder", "right_shoulder", "left_elbow",
           "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee", "right_knee",
           "left_ankle", "right_ankle", "left_big_toe", "right_big_toe", "left_small_toe", "right_small_toe",
           "left_heel", "right_heel", "left_hand_thumb_4", "right_hand_thumb_4", "left_hand_index_1",
           "right_hand_index_1", "left_hand_middle_4", "right_hand_middle_4", "left_hand_pinky_1",
           "right_hand_pinky_1")
_KINECT2 = ("spine_base", "spine_mid", "neck", "head", "left_shoulder", "left_elbow", "left_wrist", "left_hand",
            "right_shoulder", "right_elbow", "right_wrist", "right_hand", "left_hip", "left_knee", "left_ankle",
            "left_foot", "right_hip", "right_knee", "right_ankle", "right_foot", "spine_shoulder",
            "left_handtip", "left_thumb", "right_handtip", "right_thumb")
_BODY25 = ("nose", "neck", "right_shoulder", "right_elbow", "right_wrist", "left_shoulder", "left_elbow",
           "left_wrist", "mid_hip", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee",
           "left_ankle", "right_eye", "left_eye", "right_ear", "left_ear", "left_big_toe", "left_small_toe",
           "left_heel", "right_big_toe", "right_small_toe", "right_heel")

#: The layouts :func:`to_h36m` reads, by name.
LAYOUTS: dict[str, Layout] = {
    "coco17": Layout("coco17", _COCO17),
    "blazepose33": Layout("blazepose33", _BLAZEPOSE33),
    "zed18": Layout("zed18", _BODY18, units="mm"),
    "zed34": Layout("zed34", _KINECT_AZURE + ("left_heel", "right_heel"), units="mm"),
    "zed38": Layout("zed38", _BODY38, units="mm"),
    "azure_kinect": Layout("azure_kinect", _KINECT_AZURE, units="mm"),
    "kinect_v2": Layout("kinect_v2", _KINECT2, frame="kinect2"),
    "openpose25": Layout("openpose25", _BODY25),
}

_DIRECT = {name: name for name in ("right_hip", "right_knee", "left_hip", "left_knee", "left_shoulder",
                                   "left_elbow", "left_wrist", "right_shoulder", "right_elbow", "right_wrist")}
_DIRECT.update(right_foot="right_ankle", left_foot="left_ankle")


def _weights(layout: Layout) -> np.ndarray:
    """``(17, J)``: each Human3.6M joint as a weighted sum of the layout's joints (module docstring)."""
    J = len(layout.joints)
    w = np.zeros((skeleton.NUM_JOINTS, J), np.float32)

    def put(target: str, parts: dict[str, float]):
        for joint, weight in parts.items():
            i = layout.index(joint)
            if i is None:
                raise ValueError(f"layout {layout.name!r} has no joint {joint!r} (for Human3.6M {target!r})")
            w[skeleton.joint_index(target), i] += weight

    for target, joint in _DIRECT.items():
        put(target, {joint: 1.0})
    hips = {"left_hip": 0.5, "right_hip": 0.5}
    shoulders = {"left_shoulder": 0.5, "right_shoulder": 0.5}
    put("hip", hips)
    put("thorax", shoulders)
    put("spine", {k: 0.5 * v for k, v in (hips | shoulders).items()})
    head = {"head": 1.0} if "head" in layout.joints else {"left_ear": 0.5, "right_ear": 0.5}
    put("head", head)
    if "nose" in layout.joints:
        put("neck", {"nose": 1.0})
    else:  # halfway between thorax and head
        put("neck", {k: 0.5 * v for k, v in (shoulders | head).items()})
    return w


def to_h36m(points, layout: str | Layout, valid=None, frame: str | None = None, units: str | None = None):
    """A tracker's joints as the 17 Human3.6M joints (module docstring).

    Args:
      points: ``(..., J, 3)`` the layout's joints in its frame and units.
      layout: a name of :data:`LAYOUTS` or a :class:`Layout`.
      valid: ``(..., J)`` booleans, ``False`` where the tracker lost a joint (NaN allowed there);
        ``None``: every joint that is finite.
      frame, units: override the layout's defaults (:data:`FRAMES`: ``camera``, ``kinect2``, ``z_up``;
        ``m`` or ``mm``).

    Returns:
      ``(joints (..., 17, 3) float32 m in x forward / y left / z up, valid (..., 17) bool)``; an
      invalid joint's position is NaN.

    Raises:
      ValueError: an unknown layout, frame or units, a shape that is not ``(..., J, 3)``, a ``valid``
        of another shape, or a non-finite value where ``valid`` says the joint was seen.
    """
    if isinstance(layout, str):
        if layout not in LAYOUTS:
            raise ValueError(f"unknown skeleton layout {layout!r}; known: {', '.join(LAYOUTS)}")
        layout = LAYOUTS[layout]
    frame = layout.frame if frame is None else frame
    units = layout.units if units is None else units
    if frame not in FRAMES:
        raise ValueError(f"unknown frame {frame!r}; known: {', '.join(FRAMES)}")
    if units not in UNITS:
        raise ValueError(f"unknown units {units!r}; use 'm' or 'mm'")
    p = np.asarray(points, np.float32)
    J = len(layout.joints)
    if p.ndim < 2 or p.shape[-2:] != (J, 3):
        raise ValueError(f"{layout.name}: points must be (..., {J}, 3), got {p.shape}")
    finite = np.isfinite(p).all(-1)
    if valid is None:
        v = finite
    else:
        v = np.asarray(valid, bool)
        if v.shape != p.shape[:-1]:
            raise ValueError(f"{layout.name}: valid must be {p.shape[:-1]} like points[..., 0], got {v.shape}")
        if np.any(v & ~finite):
            raise ValueError(f"{layout.name}: a joint marked valid is NaN or infinite")
    w = _weights(layout)                                              # (17, J)
    p = np.where(v[..., None], p, 0.0) * UNITS[units]
    p = p @ FRAMES[frame].T                                           # sensor axes -> ours
    joints = np.einsum("kj,...jd->...kd", w, p)
    ok = np.all(np.where(w[None] > 0, v.reshape(-1, 1, J), True), axis=-1).reshape(v.shape[:-1] + (skeleton.NUM_JOINTS,))
    return np.where(ok[..., None], joints, np.nan).astype(np.float32), ok
