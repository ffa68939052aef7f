"""Bodies for every person (thesis §3.3): with_body on paths, the Table 3.5 suite, sit-to-stand / stand-to-sit."""

import importlib.resources

import numpy as np
import pytest

from jaxfollow import skeleton as sk
from jaxfollow.follow import bodies, scenarios


def _wrap(a):
    return np.mod(a + np.pi, 2 * np.pi) - np.pi


def _bone_spread(joints):
    bl = np.asarray(sk.bone_lengths(np.asarray(joints, np.float64)))
    return float((bl.max(0) - bl.min(0)).max())


@pytest.fixture(scope="module")
def eth_track():
    """The UCY track the generator alone drifts 4.4 m from over 16 s (slow, jittery), as a scenario."""
    path = importlib.resources.files("jaxfollow").joinpath("assets", "paths", "crowds_zara01.txt")
    tracks = sorted(scenarios.load_eth_ucy(str(path), min_seconds=12.0), key=len, reverse=True)
    return scenarios.from_path(tracks[0], fps=2.5, name="zara", robot_start=(1.5, 90.0), max_steps=60)


@pytest.fixture(scope="module")
def t35():
    return bodies.table3_5()


def _check_body_on_path(sc, b, bound_m):
    n = int(sc.length)
    assert b.name == sc.name and int(b.length) == n
    np.testing.assert_array_equal(np.asarray(b.robot_start), np.asarray(sc.robot_start))
    assert b.person.shape == sc.person.shape and b.joints.shape == (sc.person.shape[0], 17, 3)
    j = np.asarray(b.joints)
    assert np.isfinite(j).all() and np.isfinite(np.asarray(b.person)).all()
    dev = np.linalg.norm(j[: n + 1, sk.HIP, :2] - np.asarray(sc.person)[: n + 1, :2], axis=1)
    assert dev.max() < bound_m, dev.max()
    assert _bone_spread(j) < 1e-4
    face_err = np.abs(_wrap(np.asarray(sk.facing_yaw(j[: n + 1])) - np.asarray(sc.person)[: n + 1, 2]))
    assert np.degrees(np.median(face_err)) < 10.0
    return dev


def test_with_body_follows_drawn_and_real_paths(eth_track):
    drawn = scenarios.table3_1(steps=40)["trajectory_two"]
    dev = _check_body_on_path(drawn, bodies.with_body(drawn, seed=1), 0.05)  # measured 0.025 m (80 steps)
    assert dev.mean() > 0.002  # the gait's sway is kept, not flattened onto the path
    # a real slow track: the body is pulled back onto it (measured max 0.11 m over 15 paths)
    _check_body_on_path(eth_track, bodies.with_body(eth_track, seed=0), 0.15)


def test_with_body_keeps_length_dt_and_bodied_scenarios():
    table = scenarios.table3_1(steps=40)["turning_ahead"]
    short = scenarios.make(np.asarray(table.person), (1.5, 45.0), length=25, name="short")
    b = bodies.with_body(short)
    assert b.joints.shape == (41, 17, 3) and int(b.length) == 25
    p = np.asarray(b.person)
    np.testing.assert_allclose(p[26:, :2], np.repeat(p[25:26, :2], 15, 0))  # stands after length
    np.testing.assert_allclose(p[26:, 3], 0.0)
    assert bodies.with_body(b) is b  # already has a body
    fine = scenarios.from_path(np.asarray(table.person)[:, :2], fps=5.0, dt=0.1, name="fine")
    bf = bodies.with_body(fine, dt=0.1)
    assert bf.joints.shape == (fine.num_steps + 1, 17, 3)
    assert np.linalg.norm(np.asarray(bf.joints)[:, sk.HIP, :2] - np.asarray(fine.person)[:, :2], axis=1).max() < 0.05


def test_with_bodies_maps_and_seeds_differ():
    suite = {k: v for k, v in scenarios.table3_1(steps=20).items() if k in ("straight_ahead", "straight_behind")}
    out = bodies.with_bodies(suite, seed=3)
    assert list(out) == list(suite) and all(s.has_body for s in out.values())
    h = [float(np.asarray(s.joints)[0, sk.HEAD, 2]) for s in out.values()]
    assert abs(h[0] - h[1]) > 1e-3  # seeds 3 and 4: different bodies on the same path


def test_bad_input_errors():
    suite = scenarios.table3_1(steps=10)
    batched = scenarios.stack(list(suite.values()))
    with pytest.raises(ValueError, match="batched"):
        bodies.with_body(batched)
    with pytest.raises(ValueError, match="Scenario"):
        bodies.with_body(np.zeros((11, 5)))
    with pytest.raises(ValueError, match="seed"):
        bodies.with_body(suite["straight_ahead"], seed=-1)
    with pytest.raises(ValueError, match="dict"):
        bodies.with_bodies([suite["straight_ahead"]])
    with pytest.raises(ValueError, match="source"):
        bodies.table3_5(source="mocap")
    with pytest.raises(ValueError, match="steps"):
        bodies.sit_stand_scenarios(steps=1)
    with pytest.raises(ValueError, match="walk"):
        bodies.walk_shape_ok(suite["straight_ahead"], "zigzag")
    with pytest.raises(ValueError, match="no body"):
        bodies.facing_table(suite["straight_ahead"])
    with pytest.raises(ValueError, match="none of 2"):  # a U-turn of 10 steps (2 s) cannot be found
        bodies.table3_5(steps=10, cfg=bodies.Table35Config(candidates=2))


def test_heading_turns():
    t = np.linspace(0, 2 * np.pi, 200)
    s = np.deg2rad(60.0) * np.sin(t) + np.deg2rad(3.0) * np.sin(40 * t)  # an S plus step sway
    turns = bodies.heading_turns(s)
    np.testing.assert_allclose(turns, [60.0, -120.0, 60.0], atol=7.0)
    assert bodies.heading_turns(np.deg2rad(3.0) * np.sin(40 * t)).size == 0


def test_table3_5_names_starts_and_sides(t35):
    assert list(t35) == [f"{w}_{s}" for w in ("straight", "s", "u") for s in ("left", "right", "front", "behind")]
    for name, sc in t35.items():
        assert sc.person.shape == (81, 5) and sc.joints.shape == (81, 17, 3) and int(sc.length) == 80
        assert np.isfinite(np.asarray(sc.joints)).all() and _bone_spread(sc.joints) < 1e-4
        rs = np.asarray(sc.robot_start)
        assert abs(np.hypot(rs[0], rs[1]) - 1.5) < 1e-5 and rs[2] == 0.0
        p0, j0 = np.asarray(sc.person)[0], np.asarray(sc.joints)[0]
        c, s = np.cos(p0[2]), np.sin(p0[2])
        robot = p0[:2] + np.array([c * rs[0] - s * rs[1], s * rs[0] + c * rs[1]])
        rel = robot - j0[sk.HIP, :2]
        left = (j0[sk.LEFT_HIP] - j0[sk.RIGHT_HIP])[:2]
        fwd = np.array([left[1], -left[0]])  # the body's facing
        side = {"left": rel @ left, "right": -(rel @ left), "front": rel @ fwd, "behind": -(rel @ fwd)}
        start = name.split("_")[-1]
        assert side[start] > 1.2 * np.linalg.norm(left), (name, side)  # on that side of the body itself
    np.testing.assert_allclose(np.asarray(t35["s_left"].joints), np.asarray(t35["s_front"].joints))


def test_table3_5_shapes_of_the_walks(t35):
    for source, suite in (("synthetic", t35), ("drawn", bodies.table3_5(source="drawn", steps=70))):
        h = {w: bodies.walk_heading(suite[f"{w}_front"]) for w in ("straight", "s", "u")}
        assert np.degrees(np.abs(h["straight"] - h["straight"][0])).max() < 20.0, source
        turns = bodies.heading_turns(h["s"])
        big = np.abs(turns) >= 60.0
        assert np.any(big[1:] & big[:-1]), (source, turns)  # two turns of opposite sign
        assert 160.0 < np.degrees(h["u"][-1] - h["u"][0]) < 200.0, source  # a U to the left
        for w in ("straight", "s", "u"):
            v = np.asarray(suite[f"{w}_front"].person)[:60, 3].mean()
            assert 0.45 < v < 1.05, (source, w, v)


def test_sit_stand_scenarios():
    out = bodies.sit_stand_scenarios(steps=60, seed=0)
    assert list(out) == ["sit_to_stand", "stand_to_sit"]
    for name, sc in out.items():
        j = np.asarray(sc.joints)
        assert sc.joints.shape == (61, 17, 3) and np.isfinite(j).all() and _bone_spread(j) < 1e-4
        hz = j[:, sk.HIP, 2]
        rise = hz[-1] - hz[0]
        assert (rise > 0.3) if name == "sit_to_stand" else (rise < -0.3), (name, hz[0], hz[-1])
        move = np.linalg.norm(j[:, sk.HIP, :2] - j[0, sk.HIP, :2], axis=1).max()
        assert move < 0.5, move  # measured 0.39 m: the hip goes forward over the feet, nobody walks
        np.testing.assert_allclose(np.asarray(sc.robot_start), [1.5, 0.0, 0.0], atol=1e-6)
        head = np.unwrap(np.asarray(sc.person)[:, 2])
        assert np.degrees(np.ptp(head)) < 25.0  # the table's heading is the body's, not the sway's
        face = np.asarray(sk.facing_yaw(j[0]))
        assert abs(_wrap(face - np.asarray(sc.person)[0, 2])) < np.deg2rad(10.0)
