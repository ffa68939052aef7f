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
