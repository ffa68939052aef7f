"""BVH loader: parser, forward kinematics, joint mapping, units/axes, real CMU clips."""

from __future__ import annotations

import gzip

import numpy as np
import pytest
from conftest import shared_data_dir, walking_joints

from jaxfollow import skeleton
from jaxfollow.data import bvh as B
from jaxfollow.data.bvh import embedded_cmu, load_bvh, load_bvh_folder
from jaxfollow.data.clip import leading_tpose_frames

# ---------------------------------------------------------------------------
# helpers


SHARED = shared_data_dir() if shared_data_dir() and (shared_data_dir() / "bvh").is_dir() else None
SHARED_FILES = sorted(p.name for p in (SHARED / "bvh").glob("*.bvh")) if SHARED else []
needs_shared = pytest.mark.skipif(SHARED is None, reason="shared/data (CMU BVH clips) not present")

SHARED_CLIPS = (
    "cmu_002_01_iclone", "cmu_002_02_iclone", "cmu_002_03_iclone", "cmu_003_01_iclone",
    "cmu_003_02_iclone", "cmu_005_01_iclone", "cmu_131_02_scaled", "cmu_16_11",
)
#: steady walks (the run 002_03 and the start-walk-stop 131_02 are checked apart)
WALKS = ("cmu_002_01_iclone", "cmu_002_02_iclone", "cmu_003_01_iclone",
         "cmu_003_02_iclone", "cmu_005_01_iclone", "cmu_16_11")


def _write_bvh(joints, frames, frame_time=1 / 30):
    """BVH text from ``joints``: list of (name, parent or None, offset, channels)
    (an ``End Site`` is a name ``None``), ``frames`` (F, C) channel values."""
    children = {}
    for k, (name, parent, off, ch) in enumerate(joints):
        children.setdefault(parent, []).append(k)
    lines = ["HIERARCHY"]

    def emit(k, depth):
        name, parent, off, ch = joints[k]
        pad = "  " * depth
        if name is None:
            lines.append(f"{pad}End Site")
        else:
            lines.append(f"{pad}{'ROOT' if parent is None else 'JOINT'} {name}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        if name is not None:
            lines.append(f"{pad}  CHANNELS {len(ch)} {' '.join(ch)}")
            for c in children.get(name, []):
                emit(c, depth + 1)
        lines.append(pad + "}")

    emit(children[None][0], 0)
    frames = np.atleast_2d(frames)
    lines += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {frame_time:.6f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in frames]
    return "\n".join(lines) + "\n"


ROT = ("Zrotation", "Xrotation", "Yrotation")
ROOT_CH = ("Xposition", "Yposition", "Zposition") + ROT


def _body(names: dict[str, str], scale=1.0, head_top=None):
    """A standing body, y-up, facing +z, left = +x, centimetres * scale.

    ``names`` maps role -> rig name (roles: hips, spine, spine1, neck, head,
    headtop, l/r_clav, l/r_up, l/r_low, l/r_foot, l/r_sh, l/r_el, l/r_wr).
    """
    s = scale
    head_top = "headtop" in names if head_top is None else head_top
    J = [(names["hips"], None, (0, 95 * s, 0), ROOT_CH)]
    J += [(names["spine"], names["hips"], (0, 10 * s, 0), ROT),
          (names["spine1"], names["spine"], (0, 20 * s, 0), ROT),
          (names["neck"], names["spine1"], (0, 20 * s, 0), ROT),
          (names["head"], names["neck"], (0, 10 * s, 0), ROT)]
    if head_top:
        J += [(names["headtop"], names["head"], (0, 15 * s, 0), ROT),
              (None, names["headtop"], (0, 1 * s, 0), ())]
    else:
        J += [(None, names["head"], (0, 15 * s, 0), ())]
    for side, sx in (("l", 1.0), ("r", -1.0)):
        J += [(names[f"{side}_up"], names["hips"], (sx * 10 * s, -5 * s, 0), ROT),
              (names[f"{side}_low"], names[f"{side}_up"], (0, -42 * s, 0), ROT),
              (names[f"{side}_foot"], names[f"{side}_low"], (0, -40 * s, 0), ROT),
              (None, names[f"{side}_foot"], (0, -5 * s, 12 * s), ()),
              (names[f"{side}_clav"], names["spine1"], (sx * 3 * s, 18 * s, 0), ROT),
              (names[f"{side}_sh"], names[f"{side}_clav"], (sx * 15 * s, 0, 0), ROT),
              (names[f"{side}_el"], names[f"{side}_sh"], (sx * 28 * s, 0, 0), ROT),
              (names[f"{side}_wr"], names[f"{side}_el"], (sx * 25 * s, 0, 0), ROT),
              (None, names[f"{side}_wr"], (sx * 8 * s, 0, 0), ())]
    return J


def _walk_frames(joints, n=40, speed_cm_s=120.0, fps=30.0, scale=1.0):
    """Root walks along +z (the facing direction), every rotation zero."""
    n_ch = sum(len(j[3]) for j in joints if j[0] is not None)
    F = np.zeros((n, n_ch))
    F[:, 1] = 95 * scale
    F[:, 2] = np.arange(n) * speed_cm_s * scale / fps
    return F


MIXAMO = {r: "mixamorig:" + n for r, n in {
    "hips": "Hips", "spine": "Spine", "spine1": "Spine1", "neck": "Neck", "head": "Head",
    "headtop": "HeadTop_End",
    "l_up": "LeftUpLeg", "l_low": "LeftLeg", "l_foot": "LeftFoot", "l_clav": "LeftShoulder",
    "l_sh": "LeftArm", "l_el": "LeftForeArm", "l_wr": "LeftHand",
    "r_up": "RightUpLeg", "r_low": "RightLeg", "r_foot": "RightFoot", "r_clav": "RightShoulder",
    "r_sh": "RightArm", "r_el": "RightForeArm", "r_wr": "RightHand"}.items()}
UNITY = {
    "hips": "Hips", "spine": "Spine", "spine1": "Chest", "neck": "Neck", "head": "Head",
    "l_up": "UpperLeg_L", "l_low": "LowerLeg_L", "l_foot": "Foot_L", "l_clav": "Shoulder_L",
    "l_sh": "UpperArm_L", "l_el": "LowerArm_L", "l_wr": "Hand_L",
    "r_up": "UpperLeg_R", "r_low": "LowerLeg_R", "r_foot": "Foot_R", "r_clav": "Shoulder_R",
    "r_sh": "UpperArm_R", "r_el": "LowerArm_R", "r_wr": "Hand_R"}


def _expected_standing(frame_z_cm=0.0):
    """Expected 17 joints (z-up metres) of ``_body`` at rest, hips at file z."""
    # file (x, y, z) cm -> world (x, -z, y) m
    def w(x, y, z):
        return np.array([x, -(z + frame_z_cm), y]) / 100.0

    e = {"hip": w(0, 95, 0), "left_hip": w(10, 90, 0), "left_knee": w(10, 48, 0),
         "left_foot": w(10, 8, 0), "right_hip": w(-10, 90, 0), "right_knee": w(-10, 48, 0),
         "right_foot": w(-10, 8, 0), "thorax": w(0, 145, 0), "neck": w(0, 155, 0),
         "left_shoulder": w(18, 143, 0), "left_elbow": w(46, 143, 0), "left_wrist": w(71, 143, 0),
         "right_shoulder": w(-18, 143, 0), "right_elbow": w(-46, 143, 0),
         "right_wrist": w(-71, 143, 0)}
    return e


# ---------------------------------------------------------------------------
# parser and forward kinematics, worked out by hand


HAND_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Yrotation Xrotation Zrotation
    JOINT Head
    {
      OFFSET 0 5 0
      CHANNELS 3 Xrotation Yrotation Zrotation
      End Site
      {
        OFFSET 0 2 0
      }
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.1
1 2 3 0 0 0   0 0 0   0 0 0
0 0 0 90 0 0  90 90 0 0 0 0
0 0 0 0 0 0   0 0 90  0 0 0
"""


def test_hand_written_fk_with_non_xyz_orders():
    bvh = B.parse_bvh(HAND_BVH)
    assert bvh.names == ("Hips", "Chest", "Head", "Head_end")
    assert bvh.parents == (-1, 0, 1, 2)
    assert bvh.fps == 10.0
    P = B.forward_kinematics(bvh)
    # frame 0: translation only
    np.testing.assert_allclose(P[0], [[1, 2, 3], [1, 12, 3], [1, 17, 3], [1, 19, 3]], atol=1e-9)
    # frame 1: root Rz(90); chest YXZ = Ry(90) @ Rx(90): (0,5,0) -Rx-> (0,0,5) -Ry-> (5,0,0)
    # -Rz-> (0,5,0).  (XYZ order would give (0,0,5) instead.)
    np.testing.assert_allclose(P[1], [[0, 0, 0], [-10, 0, 0], [-10, 5, 0], [-10, 7, 0]], atol=1e-9)
    # frame 2: chest Rz(90) turns (0,5,0) into (-5,0,0)
    np.testing.assert_allclose(P[2], [[0, 0, 0], [0, 10, 0], [-5, 10, 0], [-7, 10, 0]], atol=1e-9)


def test_position_channels_replace_offset_and_any_channel_order():
    text = HAND_BVH.replace("OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition",
                            "OFFSET 7 7 7\n  CHANNELS 6 Zposition Xposition Yposition")
    P = B.forward_kinematics(B.parse_bvh(text))
    np.testing.assert_allclose(P[0, 0], [2, 3, 1])  # row 1 2 3 read as z x y


# ---------------------------------------------------------------------------
# mapping of other rigs


@pytest.mark.parametrize("rig", ["mixamo", "unity"])
def test_mixamo_and_unity_names_map(tmp_path, rig):
    names = MIXAMO if rig == "mixamo" else UNITY
    joints = _body(names, head_top=rig == "mixamo")
    frames = _walk_frames(joints)
    path = tmp_path / f"{rig}_walk.bvh"
    path.write_text(_write_bvh(joints, frames))
    clip = load_bvh(path)
    assert clip.joints.shape == (14, 17, 3) and clip.joints.dtype == np.float32
    assert clip.fps == 10.0 and clip.action == "walk" and clip.subject == f"{rig}_walk"
    expected = _expected_standing()
    for jname, pos in expected.items():
        np.testing.assert_allclose(clip.joints[0, skeleton.joint_index(jname)], pos, atol=1e-5,
                                   err_msg=jname)
    # spine halfway (by rest length) along hips -> thorax = 25 cm above the hips
    np.testing.assert_allclose(clip.joints[0, skeleton.SPINE], [0, 0, 1.20], atol=1e-5)
    # head: HeadTop_End (mixamo) at 170 cm; unity: the head's End Site at 170 cm
    np.testing.assert_allclose(clip.joints[0, skeleton.HEAD], [0, 0, 1.70], atol=1e-5)
    # walked 3 frames at 10 Hz at 1.2 m/s along file +z = world -y
    np.testing.assert_allclose(clip.joints[3, 0] - clip.joints[0, 0], [0, -0.36, 0], atol=1e-5)
    info = B.bvh_info(path)
    assert info["units"] == "cm" and info["up_axis"] == "y" and info["fps_in"] == 30.0


def test_left_right_kept_after_axis_change(tmp_path):
    """The person faces where they walk, left hip on their left, after y-up -> z-up."""
    joints = _body(UNITY)
    path = tmp_path / "lr.bvh"
    path.write_text(_write_bvh(joints, _walk_frames(joints)))
    J = load_bvh(path).joints
    walk = J[-1, 0, :2] - J[0, 0, :2]
    yaw = float(skeleton.facing_yaw(J[0]))
    assert np.dot([np.cos(yaw), np.sin(yaw)], walk / np.linalg.norm(walk)) > 0.99
    # left = up x forward
    left = np.cross([0, 0, 1], [np.cos(yaw), np.sin(yaw), 0])
    assert np.dot(J[0, skeleton.LEFT_HIP] - J[0, skeleton.RIGHT_HIP], left) > 0.15
    # the mirrored rig (left joints at -x) faces backwards: the check can fail
    mirrored = [(n, p, (-o[0], o[1], o[2]), c) for n, p, o, c in joints]
    path.write_text(_write_bvh(mirrored, _walk_frames(mirrored)))
    Jm = load_bvh(path).joints
    yaw_m = float(skeleton.facing_yaw(Jm[0]))
    assert np.dot([np.cos(yaw_m), np.sin(yaw_m)], walk / np.linalg.norm(walk)) < -0.99


def test_units_and_up_axis_detection_and_override(tmp_path):
    joints_cm = _body(UNITY)
    ref = load_bvh(_save(tmp_path, "cm.bvh", joints_cm, _walk_frames(joints_cm)))
    # the same body in metres and in z-up
    joints_m = _body(UNITY, scale=0.01)
    in_m = load_bvh(_save(tmp_path, "m.bvh", joints_m, _walk_frames(joints_m, scale=0.01)))
    np.testing.assert_allclose(in_m.joints, ref.joints, atol=1e-5)
    assert B.bvh_info(tmp_path / "m.bvh")["units"] == "m"
    # CMU inches-scale: 1 unit = 0.0254/0.45 m
    k = 1 / (100 * B.UNIT_SCALES["inch_cmu"])
    joints_in = _body(UNITY, scale=k)
    in_in = load_bvh(_save(tmp_path, "in.bvh", joints_in, _walk_frames(joints_in, scale=k)))
    np.testing.assert_allclose(in_in.joints, ref.joints, atol=1e-4)
    assert B.bvh_info(tmp_path / "in.bvh")["units"] == "inch_cmu"
    # z-up file: (x, y, z) -> (x, -z, y) applied to offsets and root positions
    zup = [(n, p, (o[0], -o[2], o[1]), c) for n, p, o, c in joints_cm]
    fr = _walk_frames(joints_cm)
    fr[:, [1, 2]] = np.stack([-fr[:, 2], fr[:, 1]], -1)
    path = _save(tmp_path, "zup.bvh", zup, fr)
    assert B.bvh_info(path)["up_axis"] == "z"
    np.testing.assert_allclose(load_bvh(path).joints, ref.joints, atol=1e-5)
    # overrides
    half = load_bvh(tmp_path / "cm.bvh", units=0.005)
    np.testing.assert_allclose(half.joints, ref.joints * 0.5, atol=1e-5)
    forced = load_bvh(path, up_axis="z", units="cm")
    np.testing.assert_allclose(forced.joints, ref.joints, atol=1e-5)
    with pytest.raises(ValueError, match="up_axis must be one of"):
        load_bvh(path, up_axis="w")
    with pytest.raises(ValueError, match="units must be one of"):
        load_bvh(path, units="furlong")


def _save(tmp_path, name, joints, frames, gz=False):
    path = tmp_path / name
    text = _write_bvh(joints, frames)
    if gz:
        path.write_bytes(gzip.compress(text.encode()))
    else:
        path.write_text(text)
    return path


def test_user_mapping_overrides_and_fills(tmp_path):
    names = dict(UNITY, hips="Body_Root_Thing")
    joints = _body(names)
    path = _save(tmp_path, "odd.bvh", joints, _walk_frames(joints))
    with pytest.raises(ValueError, match=r"cannot map jaxfollow joints \['hip'\].*Body_Root_Thing"):
        load_bvh(path)
    clip = load_bvh(path, mapping={"hip": "Body_Root_Thing", "left_wrist": "LowerArm_L"})
    np.testing.assert_allclose(clip.joints[0, skeleton.HIP], [0, 0, 0.95], atol=1e-5)
    np.testing.assert_allclose(clip.joints[0, skeleton.LEFT_WRIST],
                               clip.joints[0, skeleton.LEFT_ELBOW], atol=1e-6)
    with pytest.raises(ValueError, match="no joint 'Nope'"):
        load_bvh(path, mapping={"hip": "Nope"})
    with pytest.raises(ValueError, match="unknown joint 'pelvis'"):
        load_bvh(path, mapping={"pelvis": "Body_Root_Thing"})


def test_missing_joints_are_listed(tmp_path):
    joints = [j for j in _body(UNITY) if j[0] is None or not j[0].endswith("_L")]
    joints = [j for j in joints if j[1] is None or not str(j[1]).endswith("_L")]
    path = _save(tmp_path, "no_left.bvh", joints, _walk_frames(joints))
    with pytest.raises(ValueError, match=r"left_hip.*left_knee.*The file's joints are: Hips"):
        load_bvh(path)


def _daz_body():
    """The cgspeed Daz-friendly rig, hand-written: y-up, facing +z, left = +x, cm,
    rest pose a T-pose (arms along x); the same joint places as ``_body``."""
    J = [("hip", None, (0, 95, 0), ROOT_CH), ("abdomen", "hip", (0, 10, 0), ROT),
         ("chest", "abdomen", (0, 20, 0), ROT), ("neck", "chest", (0, 20, 0), ROT),
         ("head", "neck", (0, 10, 0), ROT)]
    for side, sx in (("l", 1.0), ("r", -1.0)):
        eye = "leftEye" if side == "l" else "rightEye"
        J += [(eye, "head", (sx * 3, 8, 8), ROT), (None, eye, (1, 0, 0), ()),
              (f"{side}Collar", "chest", (sx * 3, 18, 0), ROT),
              (f"{side}Shldr", f"{side}Collar", (sx * 15, 0, 0), ROT),
              (f"{side}ForeArm", f"{side}Shldr", (sx * 28, 0, 0), ROT),
              (f"{side}Hand", f"{side}ForeArm", (sx * 25, 0, 0), ROT),
              (None, f"{side}Hand", (sx * 8, 0, 0), ()),
              (f"{side}Buttock", "hip", (sx * 10, 0, 0), ROT),
              (f"{side}Thigh", f"{side}Buttock", (0, -5, 0), ROT),
              (f"{side}Shin", f"{side}Thigh", (0, -42, 0), ROT),
              (f"{side}Foot", f"{side}Shin", (0, -40, 0), ROT),
              (None, f"{side}Foot", (0, -5, 12), ())]
    return J


def _arms_down(joints, frames):
    """``frames`` with both shoulders turned 80 degrees down (Zrotation of l/rShldr)."""
    bvh = B.parse_bvh(_write_bvh(joints, frames[:1]))
    out = frames.copy()
    for name, sign in (("lShldr", -1.0), ("rShldr", 1.0)):
        j = bvh.names.index(name)
        assert bvh.channels[j][0] == "zrotation"
        out[:, bvh.channel_start[j]] = sign * 80.0
    return out


def test_daz_rig_maps_without_a_user_mapping(tmp_path):
    joints = _daz_body()
    path = _save(tmp_path, "cmu_35_01_daz.bvh", joints, _walk_frames(joints))
    info = B.bvh_info(path)
    assert info["rig"] == "cmu_daz" and info["units"] == "cm" and info["up_axis"] == "y"
    m = info["mapping"]
    assert (m["hip"], m["thorax"], m["neck"]) == ("hip", "neck", "head")
    assert [m[f"left_{p}"] for p in ("hip", "knee", "foot", "shoulder", "elbow", "wrist")] == [
        "lThigh", "lShin", "lFoot", "lShldr", "lForeArm", "lHand"]
    assert [m[f"right_{p}"] for p in ("hip", "knee", "foot", "shoulder", "elbow", "wrist")] == [
        "rThigh", "rShin", "rFoot", "rShldr", "rForeArm", "rHand"]
    clip = load_bvh(path)
    assert clip.subject == "35" and clip.joints.shape == (14, 17, 3)
    for jname, pos in _expected_standing().items():
        np.testing.assert_allclose(clip.joints[0, skeleton.joint_index(jname)], pos, atol=1e-5,
                                   err_msg=jname)
    np.testing.assert_allclose(clip.joints[0, skeleton.SPINE], [0, 0, 1.20], atol=1e-5)
    # head: no end site on 'head' (its children are the eyes): the virtual end
    # site, HEAD_TO_LEG x the 82 cm rest leg above the head joint
    np.testing.assert_allclose(clip.joints[0, skeleton.HEAD], [0, 0, 1.55 + B.HEAD_TO_LEG * 0.82],
                               atol=1e-5)
    # all arms horizontal all the time (the rest pose): no leading T-pose to drop
    assert info["tpose_frames"] == 0


def test_leading_tpose_frame_is_dropped(tmp_path):
    joints = _daz_body()
    down = _arms_down(joints, _walk_frames(joints, n=40))  # 30 Hz
    with_t = down.copy()
    with_t[0] = _walk_frames(joints, n=1)[0]  # frame 0: the rest T-pose, arms horizontal
    p_t = _save(tmp_path, "t.bvh", joints, with_t)
    p_down = _save(tmp_path, "down.bvh", joints, down)
    assert B.bvh_info(p_t)["tpose_frames"] == 1
    assert B.bvh_info(p_down)["tpose_frames"] == 0
    clip_t, clip_down = load_bvh(p_t), load_bvh(p_down)
    assert clip_t.num_frames == 13 and clip_down.num_frames == 14  # 39 / 40 frames at 30 Hz
    # the first frame kept is file frame 1, arms down; without a T-pose frame 0 stays
    wrist_z = clip_t.joints[0, skeleton.LEFT_WRIST, 2]
    assert wrist_z < clip_t.joints[0, skeleton.LEFT_SHOULDER, 2] - 0.4
    np.testing.assert_allclose(clip_t.joints[0, 1:] - clip_t.joints[0, :1],
                               clip_down.joints[0, 1:] - clip_down.joints[0, :1], atol=1e-5)
    kept = load_bvh(p_t, drop_tpose=False)
    assert kept.num_frames == 14
    np.testing.assert_allclose(kept.joints[0, skeleton.LEFT_WRIST, 2],
                               kept.joints[0, skeleton.LEFT_SHOULDER, 2], atol=1e-5)


def test_tpose_detection_with_a_blend():
    walk = walking_joints(frames=60, fps=30.0).astype(np.float64)
    assert leading_tpose_frames(walk, 30.0) == 0
    t = walk[0].copy()  # arms straight out sideways, shoulder height
    for s, e, w, side in ((skeleton.LEFT_SHOULDER, skeleton.LEFT_ELBOW, skeleton.LEFT_WRIST, 1),
                          (skeleton.RIGHT_SHOULDER, skeleton.RIGHT_ELBOW, skeleton.RIGHT_WRIST, -1)):
        t[e] = t[s] + (0, side * 0.28, 0)
        t[w] = t[s] + (0, side * 0.53, 0)
    # T-pose, then two frames blending into the walk's pose, then the walk
    rel_t, rel_walk = t - t[:1], walk[3] - walk[3, :1]
    moving = walk.copy()
    for k, a in enumerate((0.0, 1 / 3, 2 / 3)):
        moving[k] = walk[k, :1] + rel_t + a * (rel_walk - rel_t)
    assert leading_tpose_frames(moving, 30.0) == 3
    # arms held out the whole clip (swung fast from forward to sideways at the
    # start), held out 2 s then lowered, or slowly lowered (no jump): no T-pose
    out = np.repeat(t[None], 60, 0)
    for k, a in enumerate((0.0, 0.5)):
        for s_, e, w in ((skeleton.LEFT_SHOULDER, skeleton.LEFT_ELBOW, skeleton.LEFT_WRIST),
                         (skeleton.RIGHT_SHOULDER, skeleton.RIGHT_ELBOW, skeleton.RIGHT_WRIST)):
            fwd = np.array([1.0, 0.0, 0.0]) * np.linalg.norm(t[w] - t[s_])
            out[k, w] = t[s_] + (1 - a) * fwd + a * (t[w] - t[s_])
            out[k, e] = 0.5 * (out[k, s_] + out[k, w])
    assert leading_tpose_frames(out, 30.0) == 0
    held = np.concatenate([np.repeat(t[None], 60, 0), walk])
    assert leading_tpose_frames(held, 30.0) == 0
    assert leading_tpose_frames(held[50:], 30.0) == 10
    slow = np.stack([t + (walk[0] - t) * a for a in np.linspace(0, 1, 60)])
    assert leading_tpose_frames(slow, 30.0) == 0


# ---------------------------------------------------------------------------
# files and errors


def test_gzip_folder_and_min_frames(tmp_path):
    joints = _body(MIXAMO)
    frames = _walk_frames(joints, n=91)  # 3 s at 30 Hz -> 31 frames at 10 Hz
    _save(tmp_path, "a.bvh.gz", joints, frames, gz=True)
    _save(tmp_path, "b.bvh", joints, frames)
    (tmp_path / "notes.txt").write_text("not a clip")
    clips = load_bvh_folder(tmp_path)
    assert [c.name for c in clips] == ["a", "b"]
    np.testing.assert_allclose(clips[0].joints, clips[1].joints)
    assert clips[0].num_frames == 31
    assert load_bvh(tmp_path / "a.bvh.gz", min_frames=25).num_frames == 31
    short = _save(tmp_path, "short.bvh", joints, frames[:40])
    with pytest.raises(ValueError, match=r"too short: 14 frames at 10 Hz.*at least 25"):
        load_bvh(short, min_frames=25)
    with pytest.raises(FileNotFoundError, match="folder not found"):
        load_bvh_folder(tmp_path / "nowhere")
    with pytest.raises(ValueError, match="no files matching"):
        load_bvh_folder(tmp_path, pattern="*.fbx")


def test_error_messages(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.bvh"):
        load_bvh(tmp_path / "missing.bvh")
    bad = tmp_path / "x.bvh"
    bad.write_text("ply\nformat ascii 1.0\n")
    with pytest.raises(ValueError, match="not a BVH file"):
        load_bvh(bad)
    bad.write_bytes(b"\x00\x01\x02\xff\xfe" * 10)
    with pytest.raises(ValueError, match="not a BVH file"):
        load_bvh(bad)
    joints = _body(UNITY)
    text = _write_bvh(joints, _walk_frames(joints, n=10))
    bad.write_text(text.rsplit("\n", 3)[0] + "\n")  # last two rows cut
    with pytest.raises(ValueError, match=r"truncated.*10 frames"):
        load_bvh(bad)
    bad.write_text(text.split("MOTION")[0])
    with pytest.raises(ValueError, match="no MOTION section"):
        load_bvh(bad)
    frames = _walk_frames(joints, n=10)
    frames[4, 5] = np.nan
    bad.write_text(_write_bvh(joints, frames))
    with pytest.raises(ValueError, match=r"NaN.*first at frame 4"):
        load_bvh(bad)
    bad.write_text(text.replace("Frames: 10", "Frames: 0").split("Frame Time")[0]
                   + "Frame Time: 0.033333\n")
    with pytest.raises(ValueError, match="no motion frames"):
        load_bvh(bad)
    bad.write_text(text.replace("OFFSET", "OFFSTE", 1))
    with pytest.raises(ValueError, match="unexpected token 'OFFSTE'"):
        load_bvh(bad)
    tiny = _body(UNITY, scale=1e-4)  # 0.17 mm tall in any unit
    bad.write_text(_write_bvh(tiny, _walk_frames(tiny, scale=1e-4)))
    with pytest.raises(ValueError, match="cannot detect units.*pass units="):
        load_bvh(bad)


# ---------------------------------------------------------------------------
# the real CMU clips


def _walk_speed(J, fps):
    return np.linalg.norm(np.diff(J[:, 0, :2], axis=0), axis=-1) * fps


@needs_shared
@pytest.mark.parametrize("stem", SHARED_CLIPS)
def test_shared_cmu_clip_is_a_plausible_person(stem):
    path = SHARED / "bvh" / f"{stem}.bvh"
    clip = load_bvh(path)
    J = clip.joints
    assert J.dtype == np.float32 and J.ndim == 3 and J.shape[1:] == (17, 3)
    assert clip.fps == 10.0 and clip.num_frames >= 15
    assert clip.subject == str(int(stem.split("_")[1]))
    assert clip.action == ("run" if stem == "cmu_002_03_iclone" else "walk")
    # rigid bones: every jaxfollow bone keeps its length within a centimetre
    assert skeleton.bone_lengths(J).std(axis=0).max() < 0.01
    # upright: head over thorax over hip over knees over feet, on average
    z = J[..., 2].mean(axis=0)
    assert z[skeleton.HEAD] > z[skeleton.NECK] > z[skeleton.THORAX] > z[skeleton.SPINE] > z[skeleton.HIP]
    assert z[skeleton.HIP] > z[skeleton.LEFT_KNEE] > z[skeleton.LEFT_FOOT]
    assert z[skeleton.HIP] > z[skeleton.RIGHT_KNEE] > z[skeleton.RIGHT_FOOT]
    height = B.body_height(J)
    # head (mid-head, Human3.6M style) over ankle; the stylised 131_02 walks head-down
    assert (1.2 if stem == "cmu_131_02_scaled" else 1.4) < height < 2.0
    leg = np.linalg.norm(J[:, skeleton.LEFT_HIP] - J[:, skeleton.LEFT_KNEE], axis=-1) + np.linalg.norm(
        J[:, skeleton.LEFT_KNEE] - J[:, skeleton.LEFT_FOOT], axis=-1)
    assert 0.7 < leg.mean() < 1.05  # an adult's leg, metres
    assert 0.0 <= J[:, [skeleton.LEFT_FOOT, skeleton.RIGHT_FOOT], 2].min() < 0.25  # on the floor
    speed = _walk_speed(J, clip.fps)
    if stem in WALKS:
        assert 0.5 < speed.mean() < 2.0
    elif stem == "cmu_002_03_iclone":
        assert 2.0 < speed.mean() < 6.0
    else:  # start, walk, stop, stylised and slow (1.7 m in 10 s): it travels
        best = np.convolve(speed, np.ones(10) / 10, mode="valid").max()
        assert 0.2 < best < 2.0
        assert np.linalg.norm(J[-1, 0, :2] - J[0, 0, :2]) > 1.0
    # left/right: facing (from the left/right joints) agrees with where they walk
    vel = np.diff(J[:, 0, :2], axis=0)
    yaw = skeleton.facing_yaw(J[:-1])
    face = np.stack([np.cos(yaw), np.sin(yaw)], -1)
    agree = np.sum(np.sum(face * vel, -1)) / np.sum(np.linalg.norm(vel, axis=-1))
    assert agree > 0.8


@needs_shared
def test_shared_detection():
    info = {s: B.bvh_info(SHARED / "bvh" / f"{s}.bvh") for s in SHARED_CLIPS}
    assert {s: i["up_axis"] for s, i in info.items()} == dict.fromkeys(SHARED_CLIPS, "y")
    assert info["cmu_16_11"]["units"] == "inch_cmu"
    assert info["cmu_131_02_scaled"]["units"] == "m"
    assert all(info[s]["units"] == "cm" for s in SHARED_CLIPS if "iclone" in s)
    assert info["cmu_16_11"]["fps_in"] == 120.0 and info["cmu_002_01_iclone"]["fps_in"] == 60.0
    assert info["cmu_16_11"]["mapping"]["left_shoulder"] == "LeftArm"
    assert info["cmu_131_02_scaled"]["mapping"]["left_shoulder"] == "LeftShoulder"
    assert info["cmu_002_01_iclone"]["mapping"]["left_knee"] == "CC_Base_L_Calf"


def _first_kept_arms(path):
    """Both arms' elevation (degrees below horizontal) in the first frame kept."""
    J = load_bvh(path).joints[0]
    el = []
    for s_, w in ((skeleton.LEFT_SHOULDER, skeleton.LEFT_WRIST),
                  (skeleton.RIGHT_SHOULDER, skeleton.RIGHT_WRIST)):
        v = J[w] - J[s_]
        el.append(np.degrees(np.arcsin(-v[2] / np.linalg.norm(v))))
    return min(el)


@needs_shared
@pytest.mark.parametrize("fname", SHARED_FILES)
def test_every_shared_clip_is_a_plausible_person(fname):
    """Every clip in ../shared/data/bvh: a person, metres, z-up, 10 Hz, T-pose gone."""
    path = SHARED / "bvh" / fname
    info = B.bvh_info(path)
    clip = load_bvh(path)
    J = clip.joints
    assert clip.fps == 10.0 and clip.num_frames >= 12 and J.shape[1:] == (17, 3)
    assert info["rig"] in ("cmu_daz", "cmu_cgspeed", "cmu_3dsmax", "iclone")
    assert skeleton.bone_lengths(J).std(axis=0).max() < 0.01
    assert 1.2 < B.body_height(J) < 2.0
    z = J[..., 2].mean(axis=0)
    assert z[skeleton.HEAD] > z[skeleton.THORAX] > z[skeleton.HIP] > z[skeleton.LEFT_KNEE] > 0
    assert 0.0 <= J[:, [skeleton.LEFT_FOOT, skeleton.RIGHT_FOOT], 2].min() < 0.25
    speed = _walk_speed(J, clip.fps)
    assert 0.1 < np.median(speed) < 4.0 and np.percentile(speed, 99) < 6.0
    vel = np.diff(J[:, 0, :2], axis=0)
    yaw = skeleton.facing_yaw(J[:-1])
    face = np.stack([np.cos(yaw), np.sin(yaw)], -1)
    assert np.sum(np.sum(face * vel, -1)) / np.sum(np.linalg.norm(vel, axis=-1)) > 0.8
    # the Daz-rig conversions start with a T-pose: dropped, the first frame has arms down
    if info["rig"] == "cmu_daz":
        assert info["tpose_frames"] >= 1
    assert _first_kept_arms(path) > 45.0


def test_embedded_clips_load():
    names = B.embedded_cmu_names()
    assert names == sorted(SHARED_CLIPS)
    clips = embedded_cmu(["cmu_16_11.bvh", "cmu_002_03_iclone"])
    assert [c.name for c in clips] == ["cmu_16_11", "cmu_002_03_iclone"]
    assert clips[0].subject == "16" and clips[1].action == "run"
    assert all(c.fps == 10.0 and c.joints.shape[1:] == (17, 3) for c in clips)
    with pytest.raises(ValueError, match="unknown embedded CMU clips.*available"):
        embedded_cmu(["cmu_999_01"])


@needs_shared
def test_embedded_clips_match_shared():
    for clip in embedded_cmu():
        ref = load_bvh(SHARED / "bvh" / f"{clip.name}.bvh", drop_tpose=False)
        assert (clip.name, clip.subject, clip.action) == (ref.name, ref.subject, ref.action)
        np.testing.assert_array_equal(clip.joints, ref.joints)
