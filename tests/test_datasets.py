"""Tests of the ``--data`` sources' splits by subject, named held-out clips and oversampling (training/datasets.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest


CONFIG = Path(__file__).resolve().parents[1] / "configs" / "stpotr_small.yaml"
TEST_SUBJECTS = ["32", "37", "38", "45", "46", "83"]


def test_real_corpus_is_split_by_the_subjects_the_config_names():
    from jaxfollow import data
    from jaxfollow.training import load_config, load_data

    cfg = load_config(CONFIG)
    assert cfg["data"]["test_subjects"] == TEST_SUBJECTS and cfg["data"]["val_subjects"] == ["10", "16"]
    s = load_data(["synthetic:10", "cmu"], cfg)
    tr, va, te = s.sources["cmu"]
    subjects = lambda clips: {c.subject for c in clips}  # noqa: E731
    assert subjects(te) == set(TEST_SUBJECTS) and subjects(va) == {"10", "16"}
    assert not subjects(tr) & (subjects(te) | subjects(va)) and len(subjects(tr)) == 11
    everything = data.real_corpus()
    assert sorted(c.name for c in tr + va + te) == sorted(c.name for c in everything)  # every clip, once
    assert sum(c.seconds for c in te) == pytest.approx(0.2 * sum(c.seconds for c in everything), abs=2.0)
    # synthetic clips carry no such subjects: their random split is untouched
    assert len(s.sources["synthetic:10"][2]) == 2


def test_subject_split_errors_name_the_problem():
    from jaxfollow import data
    from jaxfollow.training import load_config, load_data

    with pytest.raises(ValueError, match=r"named subjects \['99'\] are not in data source cmu; its subjects: \['2', '3'"):
        load_data(["cmu"], load_config(CONFIG, ["data.test_subjects=[32, 99]"]))
    with pytest.raises(ValueError, match=r"subjects \['16'\] are named for both test and validation"):
        load_data(["cmu"], load_config(CONFIG, ["data.test_subjects=[16]"]))
    with pytest.raises(ValueError, match="name either clips or subjects"):
        load_data(["cmu"], load_config(CONFIG, ["data.test_clips=[cmu_16_11]"]))
    with pytest.raises(ValueError, match="no training subject left"):
        data.split_by_subjects(data.real_corpus(["2", "3"]), ["2"], ["3"])
    # numbers and text name the same subject
    a = data.split_by_subjects(data.real_corpus(["2", "3", "5"]), [2], ["3"])
    assert [[c.subject for c in part] for part in a] == [["5"], ["3", "3"], ["2", "2", "2"]]


def test_named_test_and_val_clips_without_named_subjects():
    from jaxfollow.training import load_config, load_data

    cfg = load_config(CONFIG, ["data.test_subjects=[]", "data.val_subjects=[]",
                               "data.test_clips=[cmu_16_11, cmu_005_01_iclone]", "data.val_clips=[cmu_003_02_iclone]"])
    tr, va, te = load_data(["cmu"], cfg).sources["cmu"]
    assert sorted(c.name for c in te) == ["cmu_005_01_iclone", "cmu_16_11"]
    assert [c.name for c in va] == ["cmu_003_02_iclone"]
    assert len(tr) == 41 and not {c.name for c in tr} & {"cmu_16_11", "cmu_005_01_iclone", "cmu_003_02_iclone"}


def test_oversample_repeats_only_the_training_clips_of_a_source():
    from jaxfollow.training import load_config, load_data

    base = []
    path = CONFIG
    plain = load_data(["synthetic:10", "cmu"], load_config(path, base))
    more = load_data(["synthetic:10", "cmu"], load_config(path, base + ["data.oversample={cmu: 3}"]))
    n_syn = len(plain.sources["synthetic:10"][0])
    assert len(plain.train) == n_syn + 26 and len(more.train) == n_syn + 3 * 26
    assert [c.name for c in more.train].count("cmu_002_01_iclone") == 3
    names = lambda clips: [c.name for c in clips]  # noqa: E731
    assert names(more.val) == names(plain.val) and names(more.test) == names(plain.test)  # never repeated
    assert {k: [names(x) for x in v] for k, v in more.sources.items()} == {k: [names(x) for x in v] for k, v in plain.sources.items()}
    for bad, msg in (("{cmu: 0}", "integer >= 1"), ("{cmu: 1.5}", "integer >= 1"), ("{mocap: 2}", "unknown data source")):
        with pytest.raises(ValueError, match=msg):
            load_data(["cmu"], load_config(path, base + [f"data.oversample={bad}"]))


def test_removed_time_scales_is_a_clear_error():
    from jaxfollow.training import load_config, load_data

    with pytest.raises(ValueError, match="unknown config key 'data.time_scales'"):
        load_config(CONFIG, ["data.time_scales={cmu: [0.8, 1.0]}"])
    cfg = load_config(CONFIG)
    cfg["data"]["time_scales"] = {"cmu": [0.8, 1.0]}  # an older run's config file
    with pytest.raises(ValueError, match="data.time_scales is no longer supported"):
        load_data(["cmu"], cfg)


# ----------------------------------------------------------------------------- several recorded sources


def _fake_corpora(monkeypatch):
    """Replace the carried corpora by hand-made ones: cmu subjects 1, 2, 3; bandai1 styles a, b, c (2 clips each)."""
    from conftest import standing_pose

    from jaxfollow import data
    from jaxfollow.data.clip import MotionClip

    pose = standing_pose()

    def clip(name, subject, k):
        joints = np.repeat(pose[None], 30, 0) + np.float32(k)  # 3 s, still: any split rule takes them
        return MotionClip(joints=joints, name=name, subject=subject)

    fake = {
        "cmu": [clip(f"cmu_{s}_{t:02d}", str(s), s * 10 + t) for s in (1, 2, 3) for t in (1, 2)],
        "bandai1": [clip(f"dataset-1_walk_{st}_00{t}", f"bandai1/{st}", t) for st in "abc" for t in (1, 2)],
    }

    def real_corpus(subjects=None, source="cmu"):
        assert subjects is None
        return list(fake[source])

    monkeypatch.setattr(data, "real_corpus", real_corpus)
    return fake


def _names(split):
    return [[c.name for c in part] for part in split]


def test_named_subjects_split_each_source_that_holds_them(monkeypatch):
    from jaxfollow.training import load_config, load_data

    _fake_corpora(monkeypatch)
    base = ["data.val_fraction=0.2", "data.test_fraction=0.2"]
    cfg = load_config(CONFIG, base + ["data.test_subjects=[1, bandai1/a]", "data.val_subjects=[bandai1/b]"])
    s = load_data(["cmu", "bandai1"], cfg)
    subjects = lambda part: sorted({c.subject for c in part})  # noqa: E731
    assert [subjects(p) for p in s.sources["cmu"]] == [["2", "3"], [], ["1"]]
    assert [subjects(p) for p in s.sources["bandai1"]] == [["bandai1/c"], ["bandai1/b"], ["bandai1/a"]]
    # named in one source only: that source is split by them, the other by its own rule,
    # exactly as when it is loaded with no subjects named
    cfg = load_config(CONFIG, base + ["data.test_subjects=[bandai1/a]", "data.val_subjects=[]"])
    s = load_data(["cmu", "bandai1"], cfg)
    assert [subjects(p) for p in s.sources["bandai1"]] == [["bandai1/b", "bandai1/c"], [], ["bandai1/a"]]
    alone = load_data(["cmu"], load_config(CONFIG, base + ["data.test_subjects=[]", "data.val_subjects=[]"]))
    assert _names(s.sources["cmu"]) == _names(alone.sources["cmu"])
    assert all(len(part) == 2 for part in alone.sources["cmu"])  # by subject: 1 / 1 / 1 of the three
    # the other source may name held-out clips instead
    cfg = load_config(CONFIG, base + ["data.test_subjects=[bandai1/a]", "data.val_subjects=[]",
                                      "data.test_clips=[cmu_2_01]"])
    assert _names(load_data(["cmu", "bandai1"], cfg).sources["cmu"])[2] == ["cmu_2_01"]


def test_a_named_subject_in_no_loaded_source_is_an_error(monkeypatch):
    from jaxfollow.training import load_config, load_data

    _fake_corpora(monkeypatch)
    cfg = load_config(CONFIG, ["data.test_subjects=[1, bandai1/z]", "data.val_subjects=[7]"])
    msg = (r"named subjects \['bandai1/z', '7'\] are not in any of the data sources cmu, bandai1; "
           r"their subjects: cmu: \['1', '2', '3'\]; bandai1: \['bandai1/a'")
    with pytest.raises(ValueError, match=msg):
        load_data(["cmu", "bandai1"], cfg)
    # one recorded source: the subjects of the other are not there
    with pytest.raises(ValueError, match=r"named subjects \['bandai1/a'\] are not in data source cmu; its subjects"):
        load_data(["synthetic:4", "cmu"], load_config(CONFIG, ["data.test_subjects=[1, bandai1/a]",
                                                             "data.val_subjects=[]"]))
    with pytest.raises(ValueError, match=r"subjects \['1'\] are named for both test and validation"):
        load_data(["bandai1"], load_config(CONFIG, ["data.test_subjects=[1]", "data.val_subjects=[1]"]))
    # no recorded source loaded: the named subjects concern none of them
    assert len(load_data(["synthetic:4"], load_config(CONFIG, ["data.test_subjects=[99]"])).train) > 0
    # evaluating one source of a two-source model: the other's subjects are passed over, the split is training's
    two = load_config(CONFIG, ["data.test_subjects=[1, bandai1/a]", "data.val_subjects=[2]"])
    one = load_data(["bandai1"], two, strict_subjects=False).sources["bandai1"]
    assert _names(one) == _names(load_data(["cmu", "bandai1"], two).sources["bandai1"])
    assert {c.subject for c in one[2]} == {"bandai1/a"}


def test_bandai1_spec():
    from jaxfollow import data
    from jaxfollow.training import load_config, load_data
    from jaxfollow.training.datasets import KINDS, RECORDED, parse_data_specs

    assert "bandai1" in KINDS and "bandai1" in RECORDED
    assert parse_data_specs("cmu,bandai1") == [("cmu", None), ("bandai1", None)]
    with pytest.raises(ValueError, match="'bandai1' takes no argument"):
        parse_data_specs("bandai1:/x")
    # the config's CMU subjects are not in bandai1 alone
    with pytest.raises(ValueError, match=r"named subjects \['32', .*not in data source bandai1"):
        load_data(["bandai1"], load_config(CONFIG))
    cfg = load_config(CONFIG, ["data.test_subjects=[32, 37, 38, 45, 46, 83, bandai1/old, bandai1/giant]",
                               "data.val_subjects=[10, 16, bandai1/sad]", "data.oversample={bandai1: 2}"])
    s = load_data(["cmu", "bandai1"], cfg)
    tr, va, te = s.sources["bandai1"]
    assert {c.subject for c in te} == {"bandai1/old", "bandai1/giant"} and {c.subject for c in va} == {"bandai1/sad"}
    assert len(tr) == 105 - 3 * 7 and len(s.train) == len(s.sources["cmu"][0]) + 2 * len(tr)
    assert {c.subject for c in s.sources["cmu"][2]} == set(TEST_SUBJECTS)
    assert sorted(c.name for c in tr + va + te) == sorted(c.name for c in data.real_corpus(source="bandai1"))
    # no subjects named: a random split that holds out whole styles (data.split_by: subject)
    tr, va, te = load_data(["bandai1"], load_config(CONFIG, ["data.test_subjects=[]", "data.val_subjects=[]"])).sources["bandai1"]
    parts = [{c.subject for c in p} for p in (tr, va, te)]
    assert te and va and not (parts[0] & parts[1] or parts[0] & parts[2] or parts[1] & parts[2])


# ----------------------------------------------------------------------------- body-tracker faults (train.augment)


def _walks(n: int, seed: int = 0):
    """``n`` windows (past (n, 5, 17, 3), future (n, 20, 17, 3)) of walking-like clips whose joints wobble per frame."""
    from test_training import make_clips

    from jaxfollow.data.windows import windows

    past, future = windows(make_clips(4, 60, seed=seed), 5, 20, stride=1)
    idx = np.random.default_rng(seed).integers(0, past.shape[0], n)
    wobble = np.random.default_rng(seed + 1).normal(0, 0.01, (n, 5, 17, 3)).astype(np.float32)
    return past[idx] + wobble, future[idx]


def test_tracker_jitter_and_missing_joints_on_the_past_only():
    import jax

    from jaxfollow.data.tracker import tracker_faults
    from jaxfollow.data.windows import augment

    past, future = _walks(2048)
    key = jax.random.PRNGKey(3)
    p0, f0 = augment(past, future, key, yaw=False, mirror=False)
    np.testing.assert_allclose(p0, past, atol=1e-6)  # off: the windows (moved to the hip and back)
    p0, f0 = np.asarray(p0), np.asarray(f0)
    pj, fj = augment(past, future, key, yaw=False, mirror=False, jitter_m=0.03)
    np.testing.assert_array_equal(fj, f0)  # the future untouched
    noise = np.asarray(pj) - p0
    assert abs(noise.std() / 0.03 - 1) < 0.1 and abs(noise.mean()) < 1e-3  # 2048 * 255 draws
    pm, fm = augment(past, future, key, yaw=False, mirror=False, missing=0.2)
    np.testing.assert_array_equal(fm, f0)
    changed = (np.asarray(pm) != p0).any(-1)  # the wobble makes every filled joint differ from the true one
    assert abs(changed.mean() - 0.2) < 0.01
    # the mask the fill saw, and the fill's rule: what predict(valid=) would have made of those joints
    faulty, valid = tracker_faults(p0, jax.random.fold_in(key, 1), 0.0, 0.2)
    np.testing.assert_array_equal(faulty, pm)
    np.testing.assert_array_equal(~np.asarray(valid), changed)
    # with yaw and mirror: the same batch as before the faults existed when they are off
    base = augment(past, future, key)
    both = augment(past, future, key, jitter_m=0.0, missing=0.0)
    for a, b in zip(base, both):
        np.testing.assert_array_equal(a, b)


def test_rig_offsets_move_each_non_root_joint_by_one_offset_in_past_and_future():
    import jax

    from jaxfollow.data.windows import augment

    past, future = _walks(2048)
    key = jax.random.PRNGKey(5)
    p0, f0 = (np.asarray(x) for x in augment(past, future, key, yaw=False, mirror=False))
    pj, fj = (np.asarray(x) for x in augment(past, future, key, yaw=False, mirror=False, rig_joint_m=0.04))
    dp, df = pj - p0, fj - f0
    np.testing.assert_allclose(dp[:, :, 0], 0.0, atol=1e-6)  # the root, the trajectory, stays
    np.testing.assert_allclose(df[:, :, 0], 0.0, atol=1e-6)
    off = dp[:, :1, 1:]  # (B, 1, 16, 3)
    np.testing.assert_allclose(dp[:, :, 1:], np.broadcast_to(off, dp[:, :, 1:].shape), atol=1e-5)  # every past frame
    np.testing.assert_allclose(df[:, :, 1:], np.broadcast_to(off, df[:, :, 1:].shape), atol=1e-5)  # and the future
    assert abs(off.std() / 0.04 - 1) < 0.05  # 2048 * 48 draws
    corr = np.corrcoef(off[:, 0, 0, 0], off[:, 0, 1, 0])[0, 1]
    assert abs(corr) < 0.1  # each joint its own offset
    # the shared part: every joint of a window the same offset
    _, fr = (np.asarray(x) for x in augment(past, future, key, yaw=False, mirror=False, rig_root_m=0.05))
    shared = (fr - f0)[:, 0, 1:]  # (B, 16, 3)
    np.testing.assert_allclose(shared, np.broadcast_to(shared[:, :1], shared.shape), atol=1e-5)
    assert abs(shared[:, 0].std() / 0.05 - 1) < 0.1


def test_tracker_fault_keys_off_by_default_validated_and_never_restated(tmp_path):
    import jax

    from test_config import _restated
    from test_training import make_clips, tiny_config

    from jaxfollow.config import read_yaml
    from jaxfollow.training import MotionPipeline, load_config
    from jaxfollow.training.config import DEFAULTS

    assert DEFAULTS["train"]["augment"] == {"yaw": True, "mirror": True, "jitter_m": 0.0, "missing": 0.0,
                                            "rig_joint_m": 0.0, "rig_root_m": 0.0}
    # off by default: the same training batches as with the keys written out at 0
    clips = make_clips(4, 60)
    quiet = {"train.input_noise_std": 0}
    p0 = MotionPipeline(tiny_config(**quiet), clips)
    p1 = MotionPipeline(tiny_config(**quiet, **{"train.augment.jitter_m": 0.0, "train.augment.missing": 0}), clips)
    pf = MotionPipeline(tiny_config(**quiet, **{"train.augment.jitter_m": 0.03, "train.augment.missing": 0.2}),
                        clips, norm_stats=p0.norm_stats)
    hb, key = p0.host_batch(0), jax.random.PRNGKey(1)
    b0, b1, bf = (jax.jit(p.prepare)(hb, key) for p in (p0, p1, pf))
    for name in ("traj_past", "pose_past", "traj_future", "pose_future"):
        np.testing.assert_array_equal(getattr(b0, name), getattr(b1, name))
    np.testing.assert_array_equal(bf.pose_future, b0.pose_future)
    assert not np.allclose(bf.pose_past, b0.pose_past)
    assert pf.describe()["augment"] == {"yaw": True, "mirror": True, "jitter_m": 0.03, "missing": 0.2,
                                        "rig_joint_m": 0.0, "rig_root_m": 0.0}
    # the rig offsets reach the training batch, the future's pose too (it is the same rig)
    pr = MotionPipeline(tiny_config(**quiet, **{"train.augment.rig_joint_m": 0.03, "train.augment.rig_root_m": 0.02}),
                        clips, norm_stats=p0.norm_stats)
    br = jax.jit(pr.prepare)(hb, key)
    assert not np.allclose(br.pose_future, b0.pose_future) and not np.allclose(br.pose_past, b0.pose_past)
    assert pr.describe()["augment"]["rig_joint_m"] == 0.03 and pr.describe()["augment"]["rig_root_m"] == 0.02
    # every key validated: out of range, wrong type, unknown; one noise knob at a time
    for over, msg in [("train.augment.jitter_m=-0.01", r"train.augment.jitter_m must be >= 0"),
                      ("train.augment.missing=-0.1", r"train.augment.missing must be a probability in \[0, 1\)"),
                      ("train.augment.missing=1.0", r"train.augment.missing must be a probability"),
                      ("train.augment.jitter_m=yes", r"train.augment.jitter_m must be float"),
                      ("train.augment.rig_joint_m=-0.01", r"train.augment.rig_joint_m must be >= 0"),
                      ("train.augment.rig_root_m=-0.01", r"train.augment.rig_root_m must be >= 0"),
                      ("train.augment.yaw=1", r"train.augment.yaw must be bool"),
                      ("data.synthetic_off_axis=1.5", r"data.synthetic_off_axis must be a probability in \[0, 1\]")]:
        with pytest.raises(ValueError, match=msg):
            load_config(CONFIG, [over])
    f = tmp_path / "bad.yaml"
    f.write_text("base: stpotr_small.yaml\ntrain:\n  augment: {jitter: 0.02}\n")
    with pytest.raises(ValueError, match=r"train.augment.jitter; keys of train.augment: yaw, mirror, jitter_m, missing, rig_joint_m, rig_root_m"):
        load_config(str(f))
    with pytest.raises(ValueError, match=r"train.augment.jitter_m must be >= 0"):
        MotionPipeline({**tiny_config(), "train": {**tiny_config()["train"], "augment": {"jitter_m": -1.0}}}, clips)
    with pytest.raises(ValueError, match="input_noise_std and train.augment.jitter_m"):
        MotionPipeline(tiny_config(**{"train.augment.jitter_m": 0.02}), clips)  # tiny_config has input noise 0.01
    # a shipped YAML restating a default of the new keys is what the config test catches
    f.write_text("base: stpotr_small.yaml\ntrain:\n  augment: {missing: 0.1, jitter_m: 0.03}\n")  # the base's missing
    own = read_yaml(str(f), resolve_base=False)
    own.pop("base")
    from jaxfollow.config import deep_merge

    given = deep_merge(DEFAULTS, {s: read_yaml("stpotr_small").get(s, {}) for s in DEFAULTS})
    assert _restated(own, given) == ["train.augment.missing"]
