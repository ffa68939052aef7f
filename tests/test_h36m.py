"""Human3.6M positions loader, on a small file written in the VideoPose3D/DLow format."""

from __future__ import annotations

import numpy as np
import pytest

from jaxfollow import skeleton
from jaxfollow.data.h36m import (
    H36M_KEEP_JOINTS,
    H36M_TEST_SUBJECTS,
    H36M_TRAIN_SUBJECTS,
    h36m_to_17,
    load_h36m,
)

# A standing person, z-up metres, joints in jaxfollow order (Human3.6M S1-like
# bone lengths: hips 0.13 apart, thigh 0.44, shin 0.45, torso 0.49).
STAND_17 = np.array([
    [0.0, 0.0, 0.92],                                                  # hip
    [0.0, -0.13, 0.92], [0.0, -0.13, 0.48], [0.0, -0.13, 0.03],        # right leg
    [0.0, 0.13, 0.92], [0.0, 0.13, 0.48], [0.0, 0.13, 0.03],           # left leg
    [0.0, 0.0, 1.15], [0.0, 0.0, 1.41], [0.05, 0.0, 1.52], [0.02, 0.0, 1.63],  # spine .. head
    [0.0, 0.15, 1.41], [0.0, 0.15, 1.13], [0.0, 0.15, 0.88],           # left arm
    [0.0, -0.15, 1.41], [0.0, -0.15, 1.13], [0.0, -0.15, 0.88],        # right arm
])


def _walking_32(T: int, speed: float = 1.2, fps: float = 50.0, seed: int = 0) -> np.ndarray:
    """(T, 32, 3): the standing pose walking along +x with swinging legs; the 15
    joints Human3.6M has beyond the 17 are filled with their neighbours."""
    t = np.arange(T) / fps
    J = np.repeat(STAND_17[None], T, axis=0).copy()
    swing = 0.25 * np.sin(2 * np.pi * 0.9 * t)
    for knee, foot, sign in ((2, 3, 1.0), (5, 6, -1.0)):
        J[:, knee, 0] += 0.5 * sign * swing
        J[:, foot, 0] += sign * swing
    J[..., 0] += speed * t[:, None]
    full = np.zeros((T, 32, 3))
    full[:] = J[:, :1]  # every unused joint at the hip ...
    full[:, list(H36M_KEEP_JOINTS)] = J
    rng = np.random.default_rng(seed)
    unused = [j for j in range(32) if j not in H36M_KEEP_JOINTS]
    full[:, unused] += rng.normal(scale=0.05, size=(1, len(unused), 3))  # ... roughly
    return full


def _write(path, data, key="positions_3d"):
    np.savez_compressed(path, **{key: data})
    return path


@pytest.fixture()
def h36m_file(tmp_path):
    data = {
        "S1": {"Walking": _walking_32(100), "Directions 1": _walking_32(60, speed=0.1)},
        "S9": {"Walking": _walking_32(80, seed=1)},
        "S11": {"Walking 1": _walking_32(55, seed=2)},
    }
    return _write(tmp_path / "data_3d_h36m.npz", data), data


def test_constants():
    assert H36M_TRAIN_SUBJECTS == ("S1", "S5", "S6", "S7", "S8")
    assert H36M_TEST_SUBJECTS == ("S9", "S11")
    assert H36M_KEEP_JOINTS == (0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27)


def test_load_selected_subjects(h36m_file):
    path, data = h36m_file
    clips = load_h36m(path, subjects=("S1", "S9", "S11"))
    assert [c.name for c in clips] == ["S1/Walking", "S1/Directions 1", "S9/Walking", "S11/Walking 1"]
    assert [(c.subject, c.action) for c in clips][1] == ("S1", "Directions 1")
    walk = clips[0]
    assert walk.fps == 10.0 and walk.joints.dtype == np.float32
    assert walk.joints.shape == (20, 17, 3)  # 100 frames at 50 Hz -> every 5th
    assert clips[3].joints.shape == (11, 17, 3)  # 55 -> frames 0, 5, ..., 50
    np.testing.assert_allclose(walk.joints, data["S1"]["Walking"][::5][:, list(H36M_KEEP_JOINTS)],
                               atol=1e-6)
    # z-up, metres, kept as-is: upright person, the hip moving at 1.2 m/s along x
    J = walk.joints
    assert (J[:, skeleton.HEAD, 2] > J[:, skeleton.THORAX, 2]).all()
    assert (J[:, skeleton.HIP, 2] > J[:, skeleton.LEFT_KNEE, 2]).all()
    v = np.linalg.norm(np.diff(J[:, 0], axis=0), axis=-1) * walk.fps
    np.testing.assert_allclose(v, 1.2, rtol=1e-4)
    assert skeleton.bone_lengths(J)[:, 0].std() < 1e-6  # hip -> right hip stays rigid
    assert np.all(J[:, skeleton.LEFT_HIP, 1] > J[:, skeleton.RIGHT_HIP, 1])


def test_actions_filter_and_test_subjects(h36m_file):
    path, _ = h36m_file
    clips = load_h36m(path, subjects=H36M_TEST_SUBJECTS)
    assert [c.subject for c in clips] == ["S9", "S11"]
    only = load_h36m(path, subjects=("S1",), actions=["Walking"])
    assert [c.name for c in only] == ["S1/Walking"]
    single = load_h36m(path, subjects="S9")  # one subject as a plain string
    assert [c.name for c in single] == ["S9/Walking"]
    with pytest.raises(ValueError, match=r"actions \['Sitting'\] not found.*available"):
        load_h36m(path, subjects=("S1",), actions=["Sitting"])


def test_default_subjects_must_exist(h36m_file):
    path, _ = h36m_file
    # the default asks for all seven subjects; this file has three
    with pytest.raises(ValueError, match=r"unknown subjects \['S5', 'S6', 'S7', 'S8'\]; available: \['S1', 'S11', 'S9'\]"):
        load_h36m(path)


def test_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.npz"):
        load_h36m(tmp_path / "nope.npz")
    wrong_key = _write(tmp_path / "k.npz", {"S9": {"W": _walking_32(10)}}, key="positions_2d")
    with pytest.raises(ValueError, match=r"no key 'positions_3d'.*positions_2d"):
        load_h36m(wrong_key, subjects=("S9",))
    shape = _write(tmp_path / "s.npz", {"S9": {"W": _walking_32(10)[:, :17]}})
    with pytest.raises(ValueError, match=r"S9/W.*expected shape \(T, 32, 3\), got \(10, 17, 3\)"):
        load_h36m(shape, subjects=("S9",))
    bad = _walking_32(10)
    bad[7, 3, 1] = np.nan
    nan = _write(tmp_path / "n.npz", {"S9": {"W": bad}})
    with pytest.raises(ValueError, match="NaN/inf values in 1 frames .first at frame 7"):
        load_h36m(nan, subjects=("S9",))
    not_npz = tmp_path / "t.npz"
    not_npz.write_text("hello")
    with pytest.raises(ValueError, match="not a numpy .npz"):
        load_h36m(not_npz, subjects=("S9",))
    not_dict = _write(tmp_path / "a.npz", np.zeros((3, 32, 3)))
    with pytest.raises(ValueError, match="must hold a dict"):
        load_h36m(not_dict, subjects=("S9",))


def test_h36m_to_17_shape_check():
    assert h36m_to_17(np.zeros((4, 32, 3))).shape == (4, 17, 3)
    with pytest.raises(ValueError, match="shape"):
        h36m_to_17(np.zeros((4, 17, 3)))
