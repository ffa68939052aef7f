"""Body-tracker skeletons to Human3.6M (jaxfollow.data.layouts): hand-written skeletons of every layout,
the axes and units of each sensor, and lost joints becoming the predictor's valid mask."""

from __future__ import annotations

import numpy as np
import pytest

from jaxfollow import skeleton as sk
from jaxfollow.data import layouts

# a person in our frame (x forward, y left, z up), metres: where each named tracker joint sits
BODY = {
    "left_hip": (2.0, 0.15, 1.0), "right_hip": (2.0, -0.13, 0.98), "left_knee": (2.05, 0.14, 0.55),
    "right_knee": (1.95, -0.12, 0.56), "left_ankle": (2.1, 0.13, 0.1), "right_ankle": (1.9, -0.12, 0.09),
    "left_shoulder": (2.0, 0.2, 1.5), "right_shoulder": (2.02, -0.2, 1.48), "left_elbow": (2.0, 0.3, 1.25),
    "right_elbow": (2.1, -0.3, 1.24), "left_wrist": (2.1, 0.32, 1.02), "right_wrist": (2.2, -0.31, 1.05),
    "nose": (1.9, 0.0, 1.65), "left_ear": (2.0, 0.08, 1.66), "right_ear": (2.0, -0.08, 1.64),
    "head": (2.0, 0.0, 1.78),
}


def _written(layout: layouts.Layout, frame: str | None = None, units: str | None = None) -> np.ndarray:
    """The layout's skeleton in its sensor's frame and units: BODY where named, other joints at odd places."""
    ours = np.array([BODY.get(name, (5.0 + i, -3.0, 0.3 * i)) for i, name in enumerate(layout.joints)], np.float32)
    m = layouts.FRAMES[frame or layout.frame]
    return (ours @ m) / layouts.UNITS[units or layout.units]  # ours = M @ sensor, M orthonormal


def _expected(layout: layouts.Layout) -> np.ndarray:
    b = {k: np.asarray(v) for k, v in BODY.items()}
    e = np.zeros((17, 3))
    for ours, theirs in [("right_hip", "right_hip"), ("right_knee", "right_knee"), ("right_foot", "right_ankle"),
                         ("left_hip", "left_hip"), ("left_knee", "left_knee"), ("left_foot", "left_ankle"),
                         ("left_shoulder", "left_shoulder"), ("left_elbow", "left_elbow"),
                         ("left_wrist", "left_wrist"), ("right_shoulder", "right_shoulder"),
                         ("right_elbow", "right_elbow"), ("right_wrist", "right_wrist")]:
        e[sk.joint_index(ours)] = b[theirs]
    e[sk.HIP] = (b["left_hip"] + b["right_hip"]) / 2
    e[sk.joint_index("thorax")] = (b["left_shoulder"] + b["right_shoulder"]) / 2
    e[sk.joint_index("spine")] = (e[sk.HIP] + e[sk.joint_index("thorax")]) / 2
    head = b["head"] if "head" in layout.joints else (b["left_ear"] + b["right_ear"]) / 2
    e[sk.joint_index("head")] = head
    e[sk.joint_index("neck")] = b["nose"] if "nose" in layout.joints else (e[sk.joint_index("thorax")] + head) / 2
    return e


@pytest.mark.parametrize("name", list(layouts.LAYOUTS))
def test_every_layout_maps_a_hand_written_skeleton(name):
    layout = layouts.LAYOUTS[name]
    joints, valid = layouts.to_h36m(_written(layout)[None], name)
    assert joints.shape == (1, 17, 3) and valid.all()
    np.testing.assert_allclose(joints[0], _expected(layout), atol=1e-5)


def test_layout_sizes_and_defaults():
    sizes = {n: len(lay.joints) for n, lay in layouts.LAYOUTS.items()}
    assert sizes == {"coco17": 17, "blazepose33": 33, "zed18": 18, "zed34": 34, "zed38": 38, "azure_kinect": 32,
                     "kinect_v2": 25, "openpose25": 25}
    assert all(len(set(lay.joints)) == len(lay.joints) for lay in layouts.LAYOUTS.values())
    assert layouts.LAYOUTS["azure_kinect"].units == "mm" and layouts.LAYOUTS["kinect_v2"].frame == "kinect2"


def test_axes_and_units_by_hand():
    """COCO's left hip at camera (x right 0.1, y down -0.5, z forward 2): ours (2, -0.1, 0.5);
    Kinect v2 (x left 0.1, y up 0.5, z 2): ours (2, 0.1, 0.5); Azure Kinect in mm."""
    coco = np.zeros((17, 3), np.float32)
    coco[11] = coco[12] = (0.1, -0.5, 2.0)  # both hips: the root is there too
    j, _ = layouts.to_h36m(coco, "coco17")
    np.testing.assert_allclose(j[sk.HIP], (2.0, -0.1, 0.5), atol=1e-6)
    k2 = np.zeros((25, 3), np.float32)
    k2[12] = k2[16] = (0.1, 0.5, 2.0)
    j, _ = layouts.to_h36m(k2, "kinect_v2")
    np.testing.assert_allclose(j[sk.HIP], (2.0, 0.1, 0.5), atol=1e-6)
    az = np.zeros((32, 3), np.float32)
    az[18] = az[22] = (100.0, -500.0, 2000.0)
    j, _ = layouts.to_h36m(az, "azure_kinect")
    np.testing.assert_allclose(j[sk.HIP], (2.0, -0.1, 0.5), atol=1e-6)
    j, _ = layouts.to_h36m(az / 1000.0, "azure_kinect", units="m")
    np.testing.assert_allclose(j[sk.HIP], (2.0, -0.1, 0.5), atol=1e-6)
    zed = _written(layouts.LAYOUTS["zed34"], frame="z_up", units="m")
    j, _ = layouts.to_h36m(zed, "zed34", frame="z_up", units="m")
    np.testing.assert_allclose(j, _expected(layouts.LAYOUTS["zed34"]), atol=1e-5)


def test_lost_joints_become_the_valid_mask():
    lay = layouts.LAYOUTS["blazepose33"]
    pts = _written(lay)[None].repeat(2, 0)
    ok = np.ones((2, 33), bool)
    ok[1, lay.index("left_shoulder")] = False
    pts[1, lay.index("left_shoulder")] = np.nan
    joints, valid = layouts.to_h36m(pts, lay, valid=ok)
    assert valid[0].all()
    lost = {sk.JOINT_NAMES[i] for i in np.flatnonzero(~valid[1])}
    assert lost == {"left_shoulder", "thorax", "spine"}  # and nothing else: the nose stands for the neck
    assert np.isnan(joints[1, ~valid[1]]).all() and np.isfinite(joints[1, valid[1]]).all()
    # Kinect v2 has no nose: its neck is halfway to the head from the shoulders, lost with one of them
    k2 = layouts.LAYOUTS["kinect_v2"]
    p = _written(k2)
    p[k2.index("right_shoulder")] = np.nan  # valid=None: the non-finite joints are the lost ones
    _, v = layouts.to_h36m(p, k2)
    assert {sk.JOINT_NAMES[i] for i in np.flatnonzero(~v)} == {"right_shoulder", "thorax", "spine", "neck"}


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="unknown skeleton layout 'coco'.*coco17"):
        layouts.to_h36m(np.zeros((17, 3)), "coco")
    with pytest.raises(ValueError, match=r"coco17: points must be \(\.\.\., 17, 3\)"):
        layouts.to_h36m(np.zeros((18, 3)), "coco17")
    with pytest.raises(ValueError, match="valid must be"):
        layouts.to_h36m(np.zeros((17, 3)), "coco17", valid=np.ones(16, bool))
    bad = np.zeros((17, 3))
    bad[0] = np.nan
    with pytest.raises(ValueError, match="marked valid is NaN"):
        layouts.to_h36m(bad, "coco17", valid=np.ones(17, bool))
    with pytest.raises(ValueError, match="unknown frame"):
        layouts.to_h36m(np.zeros((17, 3)), "coco17", frame="y_up")
    with pytest.raises(ValueError, match="units"):
        layouts.to_h36m(np.zeros((17, 3)), "coco17", units="cm")
