"""Motion corpus: build -> save -> load, errors, the carried real corpus, motion kinds."""

from __future__ import annotations

import importlib.resources

import numpy as np
import pytest
from conftest import shared_data_dir, standing_pose
from test_bvh import MIXAMO, _arms_down, _body, _daz_body, _save, _walk_frames

from jaxfollow import data
from jaxfollow.data import corpus as C
from jaxfollow.data.clip import MotionClip

SHARED = shared_data_dir()


def _bvh_files(tmp_path):
    """Three small BVH files: a Daz-rig CMU clip starting with a T-pose, a Mixamo
    CMU-named clip (gzipped) and a clip of no known origin."""
    daz = _daz_body()
    frames = _arms_down(daz, _walk_frames(daz, n=61))
    frames[0] = _walk_frames(daz, n=1)[0]  # the T-pose
    mix = _body(MIXAMO)
    return [
        _save(tmp_path, "cmu_35_01_cgspeed.bvh", daz, frames),
        _save(tmp_path, "cmu_002_01_iclone.bvh.gz", mix, _walk_frames(mix, n=46), gz=True),
        # 6 m long: world coordinates where float16 steps are 4 mm
        _save(tmp_path, "my_walk.bvh", mix, _walk_frames(mix, n=151, speed_cm_s=120.0)),
    ]


@pytest.mark.parametrize("dtype, tol", [("float16", 5e-4), ("float32", 1e-6)])
def test_round_trip_within_the_stated_error(tmp_path, dtype, tol):
    paths = _bvh_files(tmp_path)
    seen = []
    corpus = C.build_corpus(paths, dtype=dtype, progress=lambda k, n, name: seen.append((k, n, name)))
    assert seen == [(1, 3, "cmu_35_01_cgspeed"), (2, 3, "cmu_002_01_iclone"), (3, 3, "my_walk")]
    assert [c.subject for c in corpus.clips] == ["35", "2", "my_walk"]
    assert corpus.rigs == ("cmu_daz", "mixamo", "mixamo")
    assert corpus.licences == (C.CMU_LICENCE, C.CMU_LICENCE, "unknown")
    assert [c.num_frames for c in corpus.clips] == [20, 16, 51]  # T-pose frame dropped: 60 at 30 Hz
    meta = corpus.meta
    assert meta["dtype"] == dtype and meta["fps"] == 10.0 and meta["max_error_m"] <= tol
    assert 0 < meta["mean_error_m"] <= meta["max_error_m"]
    path = C.save_corpus(corpus, tmp_path / "out" / "corpus.npz")
    back = C.read_corpus(path)
    assert back.meta == meta and back.rigs == corpus.rigs and back.licences == corpus.licences
    clips = C.load_corpus(path)
    assert all(isinstance(c, MotionClip) and c.fps == 10.0 for c in clips)
    assert [(c.name, c.subject, c.action, c.num_frames) for c in clips] == [
        (c.name, c.subject, c.action, c.num_frames) for c in corpus.clips]
    err = max(np.linalg.norm(a.joints - b.joints, axis=-1).max() for a, b in zip(clips, corpus.clips))
    assert err <= meta["max_error_m"] + 1e-7
    assert err >= 0.5 * meta["max_error_m"]  # the stated error is the one measured
    np.testing.assert_array_equal(C.load_corpus(path.read_bytes())[1].joints, clips[1].joints)
    row = corpus.table()[0]
    assert (row["name"], row["subject"], row["rig"], row["frames"]) == ("cmu_35_01_cgspeed", "35", "cmu_daz", 20)


def test_cmu_subject():
    from jaxfollow.data.bvh import cmu_subject

    assert cmu_subject("cmu_35_01_cgspeed") == "35"
    assert cmu_subject("cmu_002_01") == "2"
    assert cmu_subject("/x/cmu_16_11.bvh") == "16"
    assert cmu_subject("walk_3") == "walk_3"


def test_one_subject_rule_for_every_cmu_source():
    """load_bvh, embedded_cmu and the carried corpus label a CMU subject alike, so splits by subject hold across them."""
    from jaxfollow import data

    embedded = {c.name: c.subject for c in data.embedded_cmu(["cmu_002_01_iclone", "cmu_16_11"])}
    assert embedded == {"cmu_002_01_iclone": "2", "cmu_16_11": "16"}
    corpus = {c.name: c.subject for c in data.real_corpus(["2", "16"])}
    assert all(corpus[n] == s for n, s in embedded.items())


def test_clear_errors(tmp_path):
    paths = _bvh_files(tmp_path)
    with pytest.raises(FileNotFoundError, match="nope.bvh"):
        C.build_corpus([paths[0], tmp_path / "nope.bvh"])
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT hip\n{\n  OFFSET 0 0\n")
    with pytest.raises(ValueError, match="bad.bvh"):
        C.build_corpus([bad])
    with pytest.raises(ValueError, match="dtype must be one of"):
        C.build_corpus(paths, dtype="int8")
    with pytest.raises(ValueError, match="no BVH files"):
        C.build_corpus([])
    (tmp_path / "again").mkdir()
    twin = _save(tmp_path / "again", "my_walk.bvh", _body(MIXAMO), _walk_frames(_body(MIXAMO)))
    with pytest.raises(ValueError, match=r"clip names \['my_walk'\]"):
        C.build_corpus([paths[2], twin])
    with pytest.raises(FileNotFoundError, match="corpus file not found"):
        C.load_corpus(tmp_path / "none.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"\x00garbage" * 20)
    with pytest.raises(ValueError, match="not a corpus file"):
        C.load_corpus(junk)
    np.savez(tmp_path / "other.npz", joints=np.zeros((3, 17, 3)))
    with pytest.raises(ValueError, match=r"fields \['root'"):
        C.load_corpus(tmp_path / "other.npz")
    good = C.save_corpus(C.build_corpus(paths[1:]), tmp_path / "good.npz")
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    start = arrays["clip_start"]
    # ends past the frames; not increasing
    for wrong in (start + [0, 0, 5], np.array([0, start[-1] + 3, start[-1]])):
        np.savez(tmp_path / "corrupt.npz", **dict(arrays, clip_start=wrong))
        with pytest.raises(ValueError, match="corrupt corpus"):
            C.load_corpus(tmp_path / "corrupt.npz")


def test_real_corpus_is_carried():
    clips = data.real_corpus()
    subjects = {c.subject for c in clips}
    assert {"2", "16", "35", "83", "131"} <= subjects and len(clips) >= 44
    assert all(c.fps == 10.0 and c.joints.shape[1:] == (17, 3) and c.name.startswith("cmu_")
               for c in clips)
    assert 240 < sum(c.seconds for c in clips) < 280
    only = data.real_corpus(subjects=["35", 83])
    assert {c.subject for c in only} == {"35", "83"} and len(only) == 9
    with pytest.raises(ValueError, match=r"unknown subjects \['999'\]"):
        data.real_corpus(["999"])
    # the embedded BVH clips are unchanged and are in the corpus too
    names = {c.name for c in clips}
    assert set(data.embedded_cmu_names()) <= names


@pytest.mark.skipif(SHARED is None or not (SHARED / "bvh").is_dir(), reason="../shared/data/bvh absent")
def test_real_corpus_is_up_to_date():
    """The carried file holds every ../shared/data/bvh clip, as build_corpus makes it now
    (checked in full for one clip of each rig, and the iClone clip with T-pose arms)."""
    files = sorted((SHARED / "bvh").glob("*.bvh"))
    carried = C.read_corpus(
        importlib.resources.files("jaxfollow").joinpath("assets", *C.REAL_CORPUS.split("/")).read_bytes())
    assert [c.name for c in carried.clips] == [f.stem for f in files]
    assert carried.meta["dtype"] == "float16" and carried.meta["max_error_m"] < 1e-3
    some = ("cmu_003_02_iclone", "cmu_131_02_scaled", "cmu_16_11", "cmu_35_01_cgspeed", "cmu_83_37_pfnn60")
    fresh = C.build_corpus([SHARED / "bvh" / f"{n}.bvh" for n in some], dtype="float16")
    by_name = {c.name: (c, r) for c, r in zip(carried.clips, carried.rigs)}
    for b, rig in zip(fresh.clips, fresh.rigs):
        a, carried_rig = by_name[b.name]
        assert (a.subject, a.num_frames, carried_rig) == (b.subject, b.num_frames, rig)
        assert np.abs(a.joints - b.joints).max() <= carried.meta["max_error_m"] + 1e-7


BANDAI1_STYLES = {"active", "angry", "childish", "chimpira", "feminine", "giant", "happy", "masculinity",
                  "musical", "normal", "not-confident", "old", "proud", "sad", "tired"}


def test_bandai1_corpus_is_carried():
    """The Bandai-Namco dataset 1 corpus loads from the package alone, labelled and licensed per clip."""
    carried = C.carried_corpus("bandai1")
    clips = data.real_corpus(source="bandai1")
    assert len(clips) == len(carried.clips) == 105
    assert {c.subject for c in clips} == {f"bandai1/{s}" for s in BANDAI1_STYLES}
    assert carried.licences == (C.BANDAI1_LICENCE,) * 105
    assert "Bandai-Namco-Research-Motiondataset, Bandai Namco Research Inc." in C.BANDAI1_LICENCE
    assert "CC BY-NC 4.0" in C.BANDAI1_LICENCE and set(carried.rigs) == {"unity"}
    actions = [c.action for c in clips]
    assert {a: actions.count(a) for a in set(actions)} == {
        "walk": 30, "walk-back": 15, "walk-left": 15, "walk-right": 15, "run": 15, "dash": 15}
    assert sum(c.seconds for c in clips) == pytest.approx(610.0, rel=0.03)
    assert all(c.fps == 10.0 and c.joints.shape[1:] == (17, 3) for c in clips)
    assert carried.meta["dtype"] == "float16" and carried.meta["max_error_m"] < 1e-3
    assert {C.clip_source(c) for c in clips} == {"bandai1"}
    assert {C.clip_source(c) for c in data.real_corpus()} == {"cmu"}
    old = data.real_corpus(["bandai1/old"], source="bandai1")
    assert len(old) == 7 and all(c.name.startswith("dataset-1_") and "_old_" in c.name for c in old)
    # the notice and licence text travel with the file
    assets = importlib.resources.files("jaxfollow").joinpath("assets", "corpus")
    assert "https://creativecommons.org/licenses/by-nc/4.0/" in assets.joinpath("BANDAI1_NOTICE.md").read_text()
    assert assets.joinpath("BANDAI1_LICENSE.txt").read_text().startswith("Attribution-NonCommercial 4.0")


def test_carried_sources_and_clip_labels():
    assert set(C.CARRIED) == {"cmu", "bandai1"} and C.REAL_CORPUS == C.CARRIED["cmu"]
    with pytest.raises(ValueError, match=r"unknown corpus source 'lafan'; the package carries \['bandai1', 'cmu'\]"):
        data.real_corpus(source="lafan")
    with pytest.raises(ValueError, match=r"unknown subjects \['old'\] in the real corpus 'bandai1'"):
        data.real_corpus(["old"], source="bandai1")
    assert C.file_labels("dataset-1_walk-back_not-confident_001") == ("bandai1", "bandai1/not-confident", "walk-back")
    assert C.file_labels("/x/cmu_35_01_cgspeed") == ("cmu", None, None)
    assert C.file_labels("my_walk") is None and C.clip_source("my_walk") is None
    assert C.clip_source("dataset-1_run_old_001") == "bandai1"


def test_bandai1_file_names_get_labels_and_licence(tmp_path):
    """build_corpus labels a dataset-1_* file by its name and gives it the CC BY-NC attribution by itself."""
    mix = _body(MIXAMO)
    paths = [_save(tmp_path, "dataset-1_walk-left_old_001.bvh.gz", mix, _walk_frames(mix, n=31), gz=True),
             _save(tmp_path, "cmu_002_01_iclone.bvh", mix, _walk_frames(mix, n=31))]
    corpus = C.build_corpus(paths)
    assert [(c.subject, c.action) for c in corpus.clips] == [("bandai1/old", "walk-left"), ("2", "walk")]
    assert corpus.licences == (C.BANDAI1_LICENCE, C.CMU_LICENCE)
    assert C.build_corpus(paths[:1], subject="me").clips[0].subject == "me"  # a label asked for wins
    assert C.build_corpus(paths[:1], licence="mine").licences == ("mine",)


def test_bandai1_corpus_matches_its_source_files(shared_data):
    """Carried clips equal load_bvh of the dataset's files within the stored error."""
    folder = shared_data / "bvh" / "bandai1"
    if not folder.is_dir():
        pytest.skip("../shared/data/bvh/bandai1 absent")
    files = sorted(folder.glob("*.bvh.gz"))
    carried = C.carried_corpus("bandai1")
    assert [c.name for c in carried.clips] == [f.name[: -len(".bvh.gz")] for f in files]
    by_name = {c.name: c for c in carried.clips}
    for name in ("dataset-1_walk_normal_001", "dataset-1_dash_giant_001"):
        fresh = data.load_bvh(folder / f"{name}.bvh.gz")
        a = by_name[name]
        assert a.num_frames == fresh.num_frames
        assert np.abs(a.joints - fresh.joints).max() <= carried.meta["max_error_m"] + 1e-7


# ---------------------------------------------------------------------------
# motion kinds on synthetic hip paths


def _clip(xy, fps=10.0):
    """The standing pose carried along the hip path ``xy`` ``(T, 2)``."""
    pose = standing_pose()
    joints = np.repeat(pose[None], len(xy), 0)
    joints[..., :2] += (xy - pose[0, :2])[:, None]
    return MotionClip(joints=joints, fps=fps, name="synthetic")


def _walk(seconds, speed, fps=10.0, sway=0.04):
    t = np.arange(int(seconds * fps)) / fps
    # lateral hip sway, one period per stride (1 s): the heading of the raw path swings +-12 deg
    return np.stack([speed * t, sway * np.sin(2 * np.pi * t)], -1)


def test_motion_kind_on_synthetic_paths():
    assert C.motion_kind(_clip(_walk(5, 1.2))) == "straight walk"
    assert C.motion_kind(_clip(_walk(3, 3.2))) == "run"
    # a quarter circle of radius 3 m at 1 m/s, swaying
    t = np.arange(48) / 10.0
    arc = np.stack([3 * np.sin(t / 3), 3 * (1 - np.cos(t / 3)) + 0.04 * np.sin(2 * np.pi * t)], -1)
    assert C.motion_kind(_clip(arc)) == "turn"
    # walk 2 s, stand 2 s, walk 2 s
    a = _walk(2, 1.2)
    stand = np.repeat(a[-1:], 20, 0)
    b = a[-1] + _walk(2, 1.2)
    assert C.motion_kind(_clip(np.concatenate([a, stand, b]))) == "start/stop"
    # a slight veer (20 degrees half way) is still a straight walk
    rot = np.array([[np.cos(0.35), np.sin(0.35)], [-np.sin(0.35), np.cos(0.35)]])
    first = _walk(2.5, 1.2)
    veer = np.concatenate([first, first[-1] + _walk(2.5, 1.2)[1:] @ rot])
    assert C.motion_kind(_clip(veer)) == "straight walk"
    # standing, or too short, is "other"
    assert C.motion_kind(_clip(np.zeros((40, 2)))) == "other"
    assert C.motion_kind(_clip(np.zeros((2, 2)))) == "other"
