import numpy as np
import jax.numpy as jnp
import pytest

from jaxfollow import skeleton as sk
from conftest import standing_pose


def test_parents_form_a_tree_rooted_at_hip():
    assert len(sk.PARENTS) == sk.NUM_JOINTS == len(sk.JOINT_NAMES)
    assert sk.PARENTS[0] == -1
    for j, p in enumerate(sk.PARENTS[1:], start=1):
        assert 0 <= p < j  # parents come first
    assert len(sk.BONES) == 16


def test_mirror_permutation_is_an_involution_that_swaps_sides():
    perm = np.array(sk.MIRROR_PERMUTATION)
    np.testing.assert_array_equal(perm[perm], np.arange(17))
    for l, r in sk.LEFT_RIGHT_PAIRS:
        assert sk.JOINT_NAMES[l].startswith("left") and sk.JOINT_NAMES[r].startswith("right")
        assert perm[l] == r and perm[r] == l


def test_split_merge_roundtrip_numpy_and_jax():
    x = np.random.default_rng(0).normal(size=(2, 4, 17, 3)).astype(np.float32)
    traj, pose = sk.split_hip(x)
    assert traj.shape == (2, 4, 3) and pose.shape == (2, 4, 16, 3)
    np.testing.assert_allclose(pose[..., 0, :], x[..., 1, :] - x[..., 0, :])
    np.testing.assert_allclose(sk.merge_hip(traj, pose), x, atol=1e-6)
    jt, jp = sk.split_hip(jnp.asarray(x))
    np.testing.assert_allclose(np.asarray(sk.merge_hip(jt, jp)), x, atol=1e-6)
    with pytest.raises(ValueError, match="17, 3"):
        sk.split_hip(np.zeros((3, 16, 3)))


def test_mirror_swaps_left_and_right_and_keeps_bones():
    p = standing_pose()
    m = sk.mirror(p)
    # left hip of the mirrored body is where the right hip was, reflected: (0, -0.12) -> (0, +0.12)
    np.testing.assert_allclose(m[sk.LEFT_HIP], [0, 0.12, 1.0], atol=1e-6)
    np.testing.assert_allclose(sk.bone_lengths(m), sk.bone_lengths(p), atol=1e-6)
    np.testing.assert_allclose(sk.mirror(m), p, atol=1e-6)


def test_mirror_of_a_one_sided_pose_moves_it_to_the_other_side():
    """A raised left arm becomes a raised right arm on the reflected side (the standing pose is symmetric)."""
    p = standing_pose()
    p[sk.LEFT_WRIST] = (0.3, 0.25, 1.9)
    p[sk.LEFT_ELBOW] = (0.1, 0.22, 1.6)
    m = sk.mirror(p)
    np.testing.assert_allclose(m[sk.RIGHT_WRIST], [0.3, -0.25, 1.9], atol=1e-6)
    np.testing.assert_allclose(m[sk.RIGHT_ELBOW], [0.1, -0.22, 1.6], atol=1e-6)
    np.testing.assert_allclose(m[sk.LEFT_WRIST], [0.0, 0.2, 0.92], atol=1e-6)  # the right wrist, reflected
    x = np.random.default_rng(1).normal(size=(3, 17, 3)).astype(np.float32)
    np.testing.assert_allclose(sk.mirror(x, axis=0), x[:, list(sk.MIRROR_PERMUTATION)] * [-1, 1, 1], atol=1e-6)
    with pytest.raises(ValueError, match="axis"):
        sk.mirror(x, axis=2)


def test_rotate_yaw_quarter_turn_and_facing():
    p = standing_pose()
    assert abs(sk.facing_yaw(p)) < 1e-6  # the test pose faces +x
    r = sk.rotate_yaw(p, np.pi / 2)
    # +x -> +y under a quarter turn
    np.testing.assert_allclose(sk.rotate_yaw(np.array([1.0, 0, 0.5]), np.pi / 2), [0, 1, 0.5], atol=1e-6)
    np.testing.assert_allclose(sk.facing_yaw(r), np.pi / 2, atol=1e-6)
    np.testing.assert_allclose(sk.bone_lengths(r), sk.bone_lengths(p), atol=1e-6)
    c = np.array([1.0, 2.0, 0.0])
    np.testing.assert_allclose(sk.rotate_yaw(c, 1.3, center=c), c, atol=1e-6)


def test_joint_index():
    assert sk.joint_index("head") == sk.HEAD
    with pytest.raises(ValueError, match="unknown joint"):
        sk.joint_index("tail")
