"""Tests of the ``--data`` sources' named held-out clips, oversampling and time scales (training/datasets.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest


def test_named_test_and_val_clips_override_the_random_split():
    from jaxfollow.training import load_config, load_data

    cfg = load_config(Path(__file__).resolve().parents[1] / "configs" / "stpotr_small.yaml",
                      ["data.test_clips=[cmu_16_11, cmu_005_01_iclone]", "data.val_clips=[cmu_003_02_iclone]"])
    s = load_data(["synthetic:10", "cmu"], cfg)
    tr, va, te = s.sources["cmu"]
    assert sorted(c.name for c in te) == ["cmu_005_01_iclone", "cmu_16_11"]
    assert [c.name for c in va] == ["cmu_003_02_iclone"]
    assert len(tr) == 5 and not {c.name for c in tr} & {"cmu_16_11", "cmu_005_01_iclone", "cmu_003_02_iclone"}
    # the synthetic source holds none of the names: its random split is untouched
    assert len(s.sources["synthetic:10"][2]) == 2


def test_oversample_repeats_only_the_training_clips_of_a_source():
    from jaxfollow.training import load_config, load_data

    base = ["data.test_clips=[cmu_16_11, cmu_005_01_iclone]", "data.val_clips=[cmu_003_02_iclone]"]
    path = Path(__file__).resolve().parents[1] / "configs" / "stpotr_small.yaml"
    plain = load_data(["synthetic:10", "cmu"], load_config(path, base))
    more = load_data(["synthetic:10", "cmu"], load_config(path, base + ["data.oversample={cmu: 3}"]))
    n_syn = len(plain.sources["synthetic:10"][0])
    assert len(plain.train) == n_syn + 5 and len(more.train) == n_syn + 3 * 5
    assert [c.name for c in more.train].count("cmu_002_01_iclone") == 3
    names = lambda clips: [c.name for c in clips]  # noqa: E731
    assert names(more.val) == names(plain.val) and names(more.test) == names(plain.test)  # never repeated
    assert {k: [names(x) for x in v] for k, v in more.sources.items()} == {k: [names(x) for x in v] for k, v in plain.sources.items()}
    for bad, msg in (("{cmu: 0}", "integer >= 1"), ("{cmu: 1.5}", "integer >= 1"), ("{mocap: 2}", "unknown data source")):
        with pytest.raises(ValueError, match=msg):
            load_data(["cmu"], load_config(path, base + [f"data.oversample={bad}"]))


def test_time_scales_replay_training_clips_faster_and_slower():
    from jaxfollow.training import load_config, load_data

    base = ["data.test_clips=[cmu_16_11, cmu_005_01_iclone]", "data.val_clips=[cmu_003_02_iclone]"]
    path = Path(__file__).resolve().parents[1] / "configs" / "stpotr_small.yaml"
    plain = load_data(["cmu"], load_config(path, base))
    scaled = load_data(["cmu"], load_config(path, base + ["data.time_scales={cmu: [0.8, 1.0, 1.25]}", "data.oversample={cmu: 2}"]))
    assert len(scaled.train) == 2 * 3 * len(plain.train)
    by_name = {c.name: c for c in scaled.train}
    for clip in plain.train:
        slow, fast = by_name[f"{clip.name}@x0.8"], by_name[f"{clip.name}@x1.25"]
        assert by_name[clip.name] is not None and slow.fps == fast.fps == clip.fps
        # frame counts scale with 1 / s; the hip covers the same ground, so its speed scales with s
        assert abs(slow.num_frames - clip.num_frames / 0.8) <= 1.5 and abs(fast.num_frames - clip.num_frames / 1.25) <= 1.5
        speed = lambda c: np.linalg.norm(np.diff(c.joints[:, 0, :2], axis=0), axis=1).mean() * c.fps  # noqa: E731
        assert speed(fast) == pytest.approx(1.25 * speed(clip), rel=0.05)
        assert speed(slow) == pytest.approx(0.8 * speed(clip), rel=0.05)
    names = lambda clips: [c.name for c in clips]  # noqa: E731
    assert names(scaled.val) == names(plain.val) and names(scaled.test) == names(plain.test)
    for bad, msg in (("{cmu: []}", "non-empty list"), ("{cmu: [0]}", "speed factors"), ("{mocap: [1.0]}", "unknown data source")):
        with pytest.raises(ValueError, match=msg):
            load_data(["cmu"], load_config(path, base + [f"data.time_scales={bad}"]))
