"""jaxfollow.eval.motion per source and per motion kind: grouping, per-frame errors, the report, the wiring."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import walking_joints
from jaxfollow import metrics
from jaxfollow.data import windows
from jaxfollow.data.clip import MotionClip
from jaxfollow.eval import motion, motion_figures

P, F = 5, 10
KEYS = ["windows", "clips", "table", "per_horizon", "improvement", "steady"]


class Oracle:
    """A fake predictor: looks the true future up by the history (``predict(h).joints``)."""

    def __init__(self, clips):
        past, future = windows(clips, P, F, stride=1, skip_short=True)
        self.table = {p.tobytes(): f for p, f in zip(past, future)}
        self.calls = 0

    def predict(self, h):
        self.calls += 1
        return SimpleNamespace(joints=np.stack([self.table[p.tobytes()] for p in np.asarray(h)]))


def _walk(frames):
    """``walking_joints`` (1 m/s along x) swaying 5 cm sideways once a second."""
    j = walking_joints(frames)
    j[..., 1] += 0.05 * np.sin(2 * np.pi * np.arange(frames) / 10)[:, None]
    return j


def _clips():
    """Two walks, one standing (arms swinging), one too short for a window; subjects 16, 8, 35."""
    return [MotionClip(_walk(30), name="walk_a", subject="16"),
            MotionClip(walking_joints(20, speed=0.0), name="still_a", subject="8"),
            MotionClip(_walk(25), name="walk_b", subject="35"),
            MotionClip(walking_joints(10), name="run_short", subject="35")]


KIND = {"walk": "straight walk", "still": "other", "run": "run"}


def kind_fn(clip):
    return KIND[clip.name.split("_")[0]]


def test_group_clips_orders_kinds_and_names_a_bad_kind():
    clips = _clips()
    groups = motion.group_clips(clips, kind_fn)
    # MOTION_KINDS order (straight walk, turn, start/stop, run, other), clips in their order within a kind
    assert {k: [c.name for c in v] for k, v in groups.items()} == {
        "straight walk": ["walk_a", "walk_b"], "run": ["run_short"], "other": ["still_a"]}
    assert list(groups) == ["straight walk", "run", "other"]
    odd = {"walk": "zz", "still": "aa"}
    assert list(motion.group_clips(clips, lambda c: odd.get(c.name.split("_")[0], "run"))) == ["run", "aa", "zz"]
    with pytest.raises(ValueError, match="'still_a'"):
        motion.group_clips(clips, lambda c: None if c.name == "still_a" else "run")


def test_evaluate_by_kind_counts_windows_per_group_with_the_baselines(capsys):
    clips = _clips()
    oracle = Oracle(clips)
    methods = motion.methods_for({"Ours": oracle}, F)
    timing = {label: 1.0 for label in methods}
    res = motion.evaluate_by_kind(methods, clips, kind_fn, P, F, main="Ours", stride=1, batch=64, timing=timing)
    assert "skipping run" in capsys.readouterr().err  # 10 frames: no whole window
    assert list(res) == ["straight walk", "other"]
    walk, still = res["straight walk"], res["other"]
    assert (walk["windows"], walk["clips"]) == ((30 - P - F + 1) + (25 - P - F + 1), 2)
    assert (still["windows"], still["clips"]) == (20 - P - F + 1, 1)
    for e in res.values():
        assert list(e)[:6] == KEYS and "per_frame" in e
        assert list(e["table"]) == ["Ours", "zero-velocity", "constant-velocity", "smoothed-constant-velocity"]
        assert e["table"]["Ours"]["ade_traj"] == pytest.approx(0.0, abs=1e-6)
        assert all(r["inference_ms"] == 1.0 for r in e["table"].values())  # timed already: not again
    assert oracle.calls == 2  # one batched call a group
    # each group holds its own clips: the standing person's hip does not move, the walkers' do
    assert still["table"]["zero-velocity"]["ade_traj"] == pytest.approx(0.0, abs=1e-6)
    assert walk["table"]["zero-velocity"]["ade_traj"] == pytest.approx(np.mean(np.arange(1, F + 1)) / 10, rel=0.05)
    assert 0.01 < walk["table"]["constant-velocity"]["ade_traj"] < 0.2
    assert walk["improvement"]["ade_pose_vs_best_baseline"] == pytest.approx(1.0)
    assert still["improvement"] == {"ade_pose_vs_best_baseline": pytest.approx(1.0), "ade_traj_vs_best_baseline": None}


def test_per_frame_errors_at_every_predicted_frame():
    rng = np.random.default_rng(0)
    future = rng.normal(size=(4, F, 17, 3)).astype(np.float32)
    late = future.copy()
    late[:, 6:] += 0.1  # every joint 0.1 m off in x, y, z from frame 6 (0.7 s) on
    out = motion.per_frame_errors({"late": late, "exact": future}, future)
    assert out["horizon_s"] == pytest.approx([0.1 * (t + 1) for t in range(F)])
    assert out["traj"]["late"] == pytest.approx([0.0] * 6 + [0.1 * np.sqrt(3)] * (F - 6), abs=1e-5)
    assert out["pose"]["late"] == pytest.approx([0.0] * F, abs=1e-5)  # a rigid shift: the hip-relative pose is exact
    assert out["traj"]["exact"] == pytest.approx([0.0] * F, abs=1e-6)
    wiggle = future + 0.05 * rng.normal(size=future.shape).astype(np.float32)
    pf = motion.per_frame_errors({"w": wiggle}, future)
    for h, v in metrics.per_horizon(wiggle, future, "pose").items():
        assert pf["pose"]["w"][int(round(h * 10)) - 1] == pytest.approx(v, rel=1e-5)


def test_horizon_curves_every_frame_or_the_table_horizons():
    per_horizon = {"pose": {"A": {"0.5": 1.0, "1.0": 2.0}}, "traj": {"A": {"0.5": 3.0, "1.0": 4.0}}}
    per_frame = {"horizon_s": [0.1, 0.2, 0.3], "pose": {"A": [1.0, 2.0, 3.0]}, "traj": {"A": [4.0, 5.0, 6.0]}}
    assert motion_figures.horizon_curves(per_horizon) == ({"A": {0.5: 1.0, 1.0: 2.0}}, {"A": {0.5: 3.0, 1.0: 4.0}})
    assert motion_figures.horizon_curves(per_horizon, per_frame) == ({"A": {0.1: 1.0, 0.2: 2.0, 0.3: 3.0}},
                                                            {"A": {0.1: 4.0, 0.2: 5.0, 0.3: 6.0}})


def test_real_sources_and_subjects():
    names = ("cmu", "bvh:/d/x", "h36m:/a.npz", "synthetic", "synthetic:160", "paths:4", "all")
    assert [motion.is_real_source(n) for n in names] == [True, True, True, False, False, False, False]
    assert motion.has_real_source(["synthetic,cmu"]) and motion.has_real_source("bvh:/d")
    assert not motion.has_real_source(["synthetic", "paths"])
    assert motion.subjects_of(_clips() + [MotionClip(walking_joints(20), name="x")]) == ["8", "16", "35"]
    assert motion.subjects_of([MotionClip(walking_joints(20), subject=s) for s in ("S11", "S9")]) == ["S9", "S11"]


def _result(kind=True):
    clips = _clips()
    methods = motion.methods_for({"Ours": Oracle(clips)}, F)
    sets = motion.window_sets({"synthetic": clips[:1], "cmu": clips}, P, F, stride=1)
    timing = {label: 1.0 for label in methods}
    res = motion.evaluate(methods, sets, "Ours", timing=timing, per_frame=kind)
    if kind:
        res["cmu"]["subjects"] = motion.subjects_of(clips)
        res["cmu"]["by_kind"] = motion.evaluate_by_kind(methods, clips, kind_fn, P, F, "Ours", stride=1, timing=timing)
    return {"split": "test", "stride": 1, "units": motion.UNITS, "checkpoints": {"Ours": {}}, "sets": res}


def test_markdown_names_the_subjects_and_tables_the_kinds_of_the_real_source():
    md = motion.motion_markdown(_result(), P, F)
    plain = motion.motion_markdown(_result(kind=False), P, F)
    assert "subjects" not in plain and "motion kind" not in plain
    cmu = md[md.index("### cmu: "):]
    assert cmu.startswith("### cmu: 33 windows from 4 clips\n\nTest subjects: 8, 16, 35.\n\n| method |")
    assert md.count("subjects:") == 1 and md.count("by motion kind") == 1  # the synthetic set has neither
    kinds = cmu[cmu.index("#### cmu by motion kind"):]
    assert ("| motion kind | windows | clips | ADE pose Ours | ADE pose zero-velocity | ADE pose constant-velocity "
            "| ADE pose smoothed-constant-velocity | ADE traj Ours | ADE traj zero-velocity | ADE traj constant-velocity "
            "| ADE traj smoothed-constant-velocity | pose Ours / best baseline | traj Ours / best baseline "
            "| steady windows | steady Ours displacement ratio |") in kinds
    assert "| straight walk | 27 | 2 | 0.000 |" in kinds and "| other | 6 | 1 | 0.000 |" in kinds
    # the oracle's ADE is 0 x the best baseline's; no ratio where the best baseline is exact (standing still)
    assert "| straight walk | 27 | 2 |" in kinds and kinds.count("| 0.00 | 0.00 |") == 1
    assert kinds.count("| 0.00 | — |") == 1 and kinds.splitlines()[-1].startswith("| other |")
    # the tables of the sets themselves are those of a plain report
    for name in ("synthetic", "cmu"):
        a = md[md.index(f"| method |", md.index(f"### {name}:")):]
        b = plain[plain.index(f"| method |", plain.index(f"### {name}:")):]
        assert a[:a.index("lower than")] == b[:b.index("lower than")]


def test_evaluate_checkpoints_adds_kinds_to_recorded_sources_only(tmp_path, monkeypatch):
    import jaxfollow
    import jaxfollow.training

    clips = _clips()
    synth = [MotionClip(walking_joints(22, speed=0.5), name="syn", subject="synthetic_0000")]
    oracle = Oracle(clips + synth)
    pred = SimpleNamespace(path=tmp_path / "run", step=7, which="best", config={}, past_len=P, future_len=F, max_samples=1,
                           predict=oracle.predict)
    monkeypatch.setattr(jaxfollow, "load_predictor", lambda path: pred)
    monkeypatch.setattr(motion, "load_data", lambda specs, config, strict_subjects: SimpleNamespace(
        sources={"synthetic": ([], [], synth), "cmu": ([], [], clips)}))
    kw = dict(stride=1, repeats=1, figures=False)
    plain = motion.evaluate_checkpoints([("run", "Ours")], ["synthetic,cmu"], tmp_path / "a", **kw)
    res = motion.evaluate_checkpoints([("run", "Ours")], ["synthetic,cmu"], tmp_path / "b", kind_fn=kind_fn, **kw)
    assert list(plain["sets"]) == list(res["sets"]) == ["synthetic", "cmu", "all"]
    assert all(list(s) == KEYS for s in plain["sets"].values())  # without kind_fn: as before
    s, c, a = res["sets"]["synthetic"], res["sets"]["cmu"], res["sets"]["all"]
    assert list(s) == list(a) == KEYS + ["per_frame"]
    assert list(c) == KEYS + ["per_frame", "subjects", "by_kind"]
    assert c["subjects"] == ["8", "16", "35"] and list(c["by_kind"]) == ["straight walk", "other"]
    assert c["by_kind"]["straight walk"]["table"]["Ours"]["inference_ms"] == c["table"]["Ours"]["inference_ms"]
    for name in plain["sets"]:
        for label, row in plain["sets"][name]["table"].items():
            assert {k: v for k, v in row.items() if k != "inference_ms"} == pytest.approx(
                {k: v for k, v in res["sets"][name]["table"][label].items() if k != "inference_ms"})
    assert json.loads((tmp_path / "b" / "motion_table.json").read_text()) == json.loads(json.dumps(res))
    md = (tmp_path / "b" / "motion_table.md").read_text()
    assert "Test subjects: 8, 16, 35." in md and "#### cmu by motion kind" in md
    assert "subjects" not in (tmp_path / "a" / "motion_table.md").read_text()


def test_horizon_figure_of_every_frame_is_written(tmp_path, monkeypatch):
    from jaxfollow import viz

    clips = _clips()[:1]
    past, future = windows(clips, P, F, stride=5)
    methods = motion.methods_for({"Ours": Oracle(clips)}, F)
    entry, preds = motion.evaluate_set(methods, past, future, "Ours", repeats=1, per_frame=True)
    seen = []
    real = viz.plot_horizon_pair
    monkeypatch.setattr(viz, "plot_horizon_pair", lambda pose, traj, title="": seen.append(pose) or real(pose, traj, title))
    paths = motion_figures.write_figures(tmp_path, "cmu", past, future, preds, "Ours", entry["per_horizon"], n=1,
                                 per_frame=entry["per_frame"])
    assert (tmp_path / "horizon_cmu.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and len(paths) == 2
    assert list(seen[0]) == ["Ours", "zero-velocity", "constant-velocity", "smoothed-constant-velocity"]
    assert sorted(seen[0]["zero-velocity"]) == pytest.approx([0.1 * (t + 1) for t in range(F)])


def test_split_all_takes_every_clip_of_a_source_without_the_named_subjects(tmp_path, monkeypatch):
    import jaxfollow

    clips = _clips()
    pred = SimpleNamespace(path=tmp_path, step=1, which="best", past_len=P, future_len=F, max_samples=1,
                           config={"data": {"test_subjects": ["32"], "val_subjects": ["10"], "oversample": {"cmu": 20},
                                            "split_seed": 3}})
    monkeypatch.setattr(jaxfollow, "load_predictor", lambda path: pred)
    seen = []

    def load_data(specs, config, strict_subjects):
        assert not strict_subjects  # a model's other sources are not loaded here
        seen.append(config["data"])
        return SimpleNamespace(sources={"bandai1": (clips[:1], clips[1:2], clips[2:])})

    monkeypatch.setattr(motion, "load_data", load_data)
    _, got, sets = motion.load_checkpoint_sets([("run", "Ours")], ["bandai1"], split="all", stride=1)
    assert [c.name for c in got["bandai1"]] == [c.name for c in clips]  # train + val + test
    assert seen[-1] == {"test_subjects": [], "val_subjects": [], "oversample": None, "split_seed": 3}
    assert sets["bandai1"][0].shape[0] == (30 - P - F + 1) + (20 - P - F + 1) + (25 - P - F + 1)
    _, got, _ = motion.load_checkpoint_sets([("run", "Ours")], ["bandai1"], split="test", stride=1)
    assert [c.name for c in got["bandai1"]] == [c.name for c in clips[2:]]
    assert seen[-1]["test_subjects"] == ["32"] and seen[-1]["oversample"] == {"cmu": 20}
    with pytest.raises(ValueError, match="all"):
        motion.load_checkpoint_sets([("run", "Ours")], ["bandai1"], split="every")


def test_tracker_faults_table_gives_the_model_nan_and_its_mask_and_the_baselines_the_filled_history():
    """evaluate_faults: clean = the plain ADEs; one draw per condition for every method; the predictor sees NaN
    exactly where the mask is False (10 % of the joints), the baselines fill_missing's completion of the same."""
    from jaxfollow.data.tracker import fill_missing
    from jaxfollow.models.baselines import constant_velocity, zero_velocity

    past, future = windows([MotionClip(_walk(40), name="w", subject="16")], P, F, stride=1, skip_short=True)
    seen = []

    class Recorder:
        def predict(self, h, valid=None):
            seen.append((np.asarray(h).copy(), None if valid is None else np.asarray(valid).copy()))
            return SimpleNamespace(joints=zero_velocity(np.nan_to_num(h), F))

    res = motion.evaluate_faults({"rec": Recorder()}, past, future, batch=8)
    assert list(res) == ["clean", "jitter 2 cm", "jitter 5 cm", "10 % missing"]
    assert set(res["clean"]) == {"rec", "zero-velocity", "constant-velocity", "smoothed-constant-velocity"}
    assert res["clean"]["constant-velocity"]["ade_traj"] == pytest.approx(float(metrics.ade_traj(constant_velocity(past, F), future)))
    assert res["clean"]["rec"] == pytest.approx(res["clean"]["zero-velocity"])  # no fault: the same history
    n, per = past.shape[0], -(-past.shape[0] // 8)  # calls of batch 8 per condition (the last one padded)
    assert len(seen) == 4 * per
    calls = [np.concatenate([h for h, _ in seen[i:i + per]])[:n] for i in range(0, len(seen), per)]
    masks = [np.concatenate([v for _, v in seen[i:i + per]])[:n] for i in range(0, len(seen), per)]
    clean, j2, j5, miss = calls
    np.testing.assert_array_equal(clean, past)
    assert masks[0].all() and masks[1].all() and masks[2].all()
    for h, sd in ((j2, 0.02), (j5, 0.05)):  # jitter of about sd metres on every joint, nothing missing
        assert abs(float(np.std(h - past)) - sd) < 0.2 * sd and not np.isnan(h).any()
    lost = ~masks[3]
    assert 0.05 < lost.mean() < 0.15 and np.array_equal(np.isnan(miss).any(-1), lost)  # NaN exactly where missing
    np.testing.assert_array_equal(miss[~lost], past[~lost])  # valid joints as given
    # the baselines get the same draw, completed by the fill rule
    filled = np.asarray(fill_missing(np.where(lost[..., None], 0.0, past).astype(np.float32), ~lost))
    assert res["10 % missing"]["zero-velocity"]["ade_pose"] == pytest.approx(
        float(metrics.ade_pose(zero_velocity(filled, F), future)), rel=1e-5)
    assert res["jitter 5 cm"]["zero-velocity"]["ade_pose"] > res["jitter 2 cm"]["zero-velocity"]["ade_pose"] > \
        res["clean"]["zero-velocity"]["ade_pose"]
    md = motion.faults_markdown(res, "walk")
    assert md.startswith("### walk\n\n| method | clean pose | clean traj | jitter 2 cm pose |") and "| rec |" in md
    # a clean table already measured is taken as it is: the clean history is not predicted again
    seen.clear()
    table = {m: {"ade_pose": 1.0, "ade_traj": 2.0, "mpjpe": 3.0} for m in res["clean"]}
    again = motion.evaluate_faults({"rec": Recorder()}, past, future, batch=8, clean=table)
    assert again["clean"] == {m: {"ade_pose": 1.0, "ade_traj": 2.0} for m in res["clean"]} and len(seen) == 3 * per
    assert {c: again[c] for c in list(res)[1:]} == {c: res[c] for c in list(res)[1:]}  # the same draws
