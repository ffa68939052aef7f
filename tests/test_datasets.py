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
