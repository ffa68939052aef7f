"""Bodies for every person (thesis §3.3): with_body on paths, the Table 3.5 suite (synthetic, drawn, mocap), sit-to-stand."""

import dataclasses
import importlib.resources

import numpy as np
import pytest
import yaml

from jaxfollow import skeleton as sk
from jaxfollow.data.corpus import real_corpus
from jaxfollow.follow import scenarios
from jaxfollow.follow.scenarios import bodies, mocap as mocap_scenes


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
        bodies.table3_5(source="video")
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


T35_NAMES = [f"{w}_{s}" for w in ("straight", "s", "u") for s in ("left", "right", "front", "behind")]


def _check_starts(suite):
    """Every robot start 1.5 m away, facing the person's way, on its named side of the body itself."""
    for name, sc in suite.items():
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


def test_table3_5_names_starts_and_sides(t35):
    assert list(t35) == T35_NAMES
    for name, sc in t35.items():
        assert sc.person.shape == (81, 5) and sc.joints.shape == (81, 17, 3) and int(sc.length) == 80
        assert np.isfinite(np.asarray(sc.joints)).all() and _bone_spread(sc.joints) < 1e-4
    _check_starts(t35)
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


# ----------------------------------------------------------------------------- real people (source="mocap")


def _puppet(xy, facing):
    """A real standing pose carried rigidly along ``xy`` ``(T, 2)`` (5 Hz) facing ``facing`` ``(T,)`` rad."""
    pose = bodies.canonical_clip(real_corpus(["37"])[0]).joints[0]
    j = np.repeat(pose[None], len(xy), 0).astype(np.float64)
    j = bodies.rigid_yaw_shift(j, np.asarray(facing), np.asarray(xy) - j[:, sk.HIP, :2])
    sc = scenarios.from_path(xy, fps=5.0)
    return sc.replace(joints=np.asarray(j, np.float32))


def test_shape_rules_for_real_people():
    anyway = bodies.Table35Config(speed=(0.0, 2.0), u_direction="any")
    facing = dataclasses.replace(anyway, body_facing=True)
    t = np.arange(41) * 0.2
    # stands 2 s turning on the spot from 180° to 0°, then walks straight on: the path alone says "straight"
    xy = np.stack([np.maximum(t - 2.0, 0.0) * 0.8, np.zeros_like(t)], -1)
    pivot = _puppet(xy, np.pi * np.clip(1.0 - t / 2.0, 0.0, 1.0))
    assert bodies.walk_shape_ok(pivot, "straight", anyway)
    assert not bodies.walk_shape_ok(pivot, "straight", facing)
    assert bodies.walk_shape_ok(_puppet(xy, np.zeros_like(t)), "straight", facing)
    # walks 2 s, stands 2 s, walks 2 s (a still body): a stop of about 2 s between walking
    x = 0.8 * (np.minimum(t, 2.0) + np.clip(t - 4.0, 0.0, None))
    stop = _puppet(np.stack([x[:31], np.zeros(31)], -1), np.zeros(31))
    assert 1.4 < bodies.longest_stop(stop) < 2.6
    assert bodies.walk_shape_ok(stop, "straight", facing)
    assert not bodies.walk_shape_ok(stop, "straight", dataclasses.replace(facing, max_stop_s=1.0))
    # a left U-turn at 0.8 m/s: 1 s straight, a half circle of 1 m radius, straight back; the body facing it
    # or turning the other way round
    th = np.clip((t - 1.0) * 0.8, 0.0, np.pi)
    back = 0.8 * np.clip(t - 1.0 - np.pi / 0.8, 0.0, None)
    u_xy = np.stack([np.sin(th) - 0.8 * np.clip(1.0 - t, 0.0, None) - back, 1.0 - np.cos(th)], -1)
    assert bodies.walk_shape_ok(_puppet(u_xy, th), "u", facing)
    assert bodies.walk_shape_ok(_puppet(u_xy, -th), "u", anyway)  # path alone
    assert not bodies.walk_shape_ok(_puppet(u_xy, -th), "u", facing)  # the body turns right: not this U
    with pytest.raises(ValueError, match="no body"):
        bodies.walk_facing(scenarios.table3_1(steps=10)["straight_ahead"])


@pytest.fixture(scope="module")
def t35_mocap():
    return mocap_scenes.mocap_table3_5()


def test_table3_5_mocap_names_lengths_and_starts(t35_mocap):
    assert list(t35_mocap) == T35_NAMES
    win = mocap_scenes.mocap_windows()
    for name, sc in t35_mocap.items():
        n = int(sc.length)
        assert n == win[name.split("_")[0]].steps and 30 <= n < 80  # 6 s or more; the real clips are short
        assert sc.person.shape == (81, 5) and sc.joints.shape == (81, 17, 3)
        p = np.asarray(sc.person)
        np.testing.assert_allclose(p[n + 1 :, 3], 0.0)  # padded: stands after its length
        face = np.asarray(sk.facing_yaw(np.asarray(sc.joints)[: n + 1]))
        assert np.degrees(np.median(np.abs(_wrap(face - p[: n + 1, 2])))) < 10.0  # the table heads where the body faces
    _check_starts(t35_mocap)


def test_table3_5_mocap_bodies_are_the_subjects(t35_mocap, t35):
    src = {c.name: c for c in real_corpus()}
    gen = np.median(np.asarray(sk.bone_lengths(np.asarray(t35["straight_front"].joints, np.float64))), 0)
    for walk, w in mocap_scenes.mocap_windows().items():
        sc = t35_mocap[f"{walk}_front"]
        n, clip = int(sc.length), src[w.source]
        assert clip.subject == w.subject
        first, every = int(round(w.start_s * clip.fps)), int(round(scenarios.DT * clip.fps))
        frames = np.asarray(clip.joints[first : first + n * every + 1 : every], np.float64)
        played = np.asarray(sc.joints[: n + 1], np.float64)
        assert frames.shape == played.shape
        # the subject's own pose, frame by frame: every joint-to-joint distance (a rigid move of the clip)
        d = lambda j: np.linalg.norm(j[:, :, None] - j[:, None, :], axis=-1)  # noqa: E731
        np.testing.assert_allclose(d(played), d(frames), atol=1e-4)
        bl = np.median(np.asarray(sk.bone_lengths(played)), 0)
        assert np.abs(bl - gen).max() > 0.01, (walk, bl - gen)  # not the generator's body


def test_table3_5_mocap_shapes_as_judged(t35_mocap):
    cfg = mocap_scenes.MocapTable35Config()
    for walk, w in mocap_scenes.mocap_windows().items():
        sc = t35_mocap[f"{walk}_front"]
        n = int(sc.length)
        assert bodies.walk_shape_ok(sc, walk, cfg.shape)
        assert not w.preferred  # measured: the test subjects hold no walk of 6 s (next test)
        assert 0.5 <= np.asarray(sc.person)[:n, 3].mean() <= 1.0 and bodies.longest_stop(sc) <= 1.0
        for h in (bodies.walk_heading(sc), bodies.walk_facing(sc)):  # path and body
            deg, turns = np.degrees(h - h[0]), bodies.heading_turns(h)
            if walk == "straight":
                assert np.abs(deg).max() <= 20.0
            elif walk == "s":
                big = np.abs(turns) >= 60.0
                assert np.any(big[1:] & big[:-1]) and np.abs(turns).max() <= 240.0, turns
            else:
                assert 150.0 <= deg[-1] <= 210.0 and turns.min() > -45.0, turns  # one U, to the left
        np.testing.assert_allclose(w.net, np.degrees(bodies.walk_heading(sc)[-1] - bodies.walk_heading(sc)[0]), atol=1e-6)


def test_mocap_test_subjects_and_missing_walks():
    cfg_yaml = yaml.safe_load(importlib.resources.files("jaxfollow").joinpath("configs", "stpotr_small.yaml").read_text())
    assert tuple(cfg_yaml["data"]["test_subjects"]) == mocap_scenes.TEST_SUBJECTS
    only = mocap_scenes.MocapTable35Config(subjects=mocap_scenes.TEST_SUBJECTS, allow_missing=True)
    assert all(w is None for w in mocap_scenes.mocap_windows(cfg=only).values())
    with pytest.raises(ValueError, match="no window"):
        mocap_scenes.mocap_table3_5(cfg=dataclasses.replace(only, allow_missing=False))
    short = dataclasses.replace(only, min_seconds=4.0)
    got = mocap_scenes.mocap_windows(cfg=short)
    assert got["straight"] is not None and got["straight"].preferred and got["s"] is None
    suite = mocap_scenes.mocap_table3_5(cfg=short)  # builds what exists
    assert sorted(suite) == sorted(k for k in T35_NAMES if got[k.split("_")[0]] is not None)


def test_mocap_windows_deterministic():
    cfg = mocap_scenes.MocapTable35Config(subjects=("36",), allow_missing=True)
    a, b = (dict(mocap_scenes._search.__wrapped__(scenarios.DT, 80, cfg)) for _ in range(2))  # uncached, twice
    full = mocap_scenes.mocap_windows()["u"]  # the U is subject 36's: the same window alone
    for w in (a["u"], b["u"]):
        assert w.row() == full.row()
        np.testing.assert_array_equal(w.clip.joints, full.clip.joints)
    assert [k for k in a if a[k] is None] == [k for k in b if b[k] is None]


def test_mocap_bad_input():
    with pytest.raises(ValueError, match="MocapTable35Config"):
        mocap_scenes.mocap_table3_5(cfg=bodies.Table35Config())
    with pytest.raises(ValueError, match="Table35Config"):
        bodies.table3_5(cfg=mocap_scenes.MocapTable35Config())
    with pytest.raises(ValueError, match="min_seconds"):
        mocap_scenes.mocap_table3_5(steps=20)
    with pytest.raises(ValueError, match="table3_5_mocap"):
        bodies.table3_5(source="mocap")
    with pytest.raises(ValueError, match="unknown subjects"):
        mocap_scenes.mocap_windows(cfg=mocap_scenes.MocapTable35Config(subjects=("999",)))
