"""jaxfollow.eval.motion on tiny fake predictors: tables, gains, timing once, writers, the script shim."""

import importlib.util
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import walking_joints
from jaxfollow import metrics
from jaxfollow.data.clip import MotionClip
from jaxfollow.eval import motion, motion_figures
from jaxfollow.models.baselines import zero_velocity

ROOT = Path(__file__).resolve().parents[1]
P, F = 5, 10


def _windows(w=6, seed=0):
    """Windows whose future stays near the last observed pose: zero-velocity is the best baseline."""
    rng = np.random.default_rng(seed)
    past = rng.normal(size=(w, P, 17, 3)).astype(np.float32)
    future = (past[:, -1:] + 0.05 * rng.normal(size=(w, F, 17, 3))).astype(np.float32)
    return past, future


class Oracle:
    """A fake predictor: looks the true future up by the history (plus a constant offset in metres)."""

    def __init__(self, past, future, offset=0.0):
        self.table = {p.tobytes(): f for p, f in zip(past, future)}
        self.offset = np.float32(offset)
        self.calls = 0

    def predict(self, h):
        self.calls += 1
        return SimpleNamespace(joints=np.stack([self.table[p.tobytes()] for p in np.asarray(h)]) + self.offset)


def test_rows_gain_and_baselines_of_fake_predictors():
    past, future = _windows()
    preds = {"Oracle": Oracle(past, future), "Shifted": Oracle(past, future, offset=0.1)}
    entry, out = motion.evaluate_set(motion.methods_for(preds, F), past, future, main="Oracle", batch=4, repeats=1)
    rows = entry["table"]
    assert list(rows) == ["Oracle", "Shifted", "zero-velocity", "constant-velocity", "smoothed-constant-velocity"]
    assert rows["Oracle"]["ade_pose"] == pytest.approx(0.0, abs=1e-6)
    assert rows["Oracle"]["ade_traj"] == pytest.approx(0.0, abs=1e-6)
    # a rigid shift of every joint by (0.1, 0.1, 0.1) m: the hip-relative pose is exact, the hip is off by 0.1*sqrt(3)
    assert rows["Shifted"]["ade_pose"] == pytest.approx(0.0, abs=1e-5)
    assert rows["Shifted"]["ade_traj"] == pytest.approx(0.1 * np.sqrt(3), rel=1e-4)
    assert rows["zero-velocity"] == pytest.approx({**metrics.summary(zero_velocity(past, F), future),
                                                   "inference_ms": rows["zero-velocity"]["inference_ms"]})
    assert rows["zero-velocity"]["ade_pose"] < rows["constant-velocity"]["ade_pose"]
    assert entry["improvement"] == pytest.approx({"ade_pose_vs_best_baseline": 1.0, "ade_traj_vs_best_baseline": 1.0})
    assert all(r["inference_ms"] > 0 for r in rows.values())
    assert entry["windows"] == 6 and set(entry["per_horizon"]) == {"pose", "traj"}
    horizons = [str(h) for h in metrics.HORIZONS_S if h <= F / 10]  # those within F frames at 10 Hz
    assert list(entry["per_horizon"]["traj"]["Shifted"]) == horizons
    assert entry["per_horizon"]["traj"]["Shifted"]["1.0"] == pytest.approx(0.1 * np.sqrt(3), rel=1e-4)
    np.testing.assert_allclose(out["Oracle"], future, atol=1e-6)


def test_run_batched_pads_the_last_chunk_and_keeps_order():
    past, _ = _windows(w=7)
    seen = []

    def fn(h):
        seen.append(h.shape[0])
        return h[:, -1:].repeat(2, axis=1) * 2.0

    out = motion.run_batched(fn, past, batch=3)
    assert seen == [3, 3, 3]  # one shape: one compile
    np.testing.assert_allclose(out, past[:, -1:].repeat(2, axis=1) * 2.0)
    with pytest.raises(ValueError, match="batch"):
        motion.run_batched(fn, past, batch=0)


def test_each_method_is_timed_once_over_all_sets_and_result_is_json(tmp_path):
    a, b = _windows(4, seed=1), _windows(3, seed=2)
    oracle = Oracle(np.concatenate([a[0], b[0]]), np.concatenate([a[1], b[1]]))
    sets = {"a": (*a, 2), "b": (*b, 1)}
    seen = []
    res = motion.evaluate(motion.methods_for({"Ours": oracle}, F), sets, main="Ours", batch=8, repeats=2,
                          on_set=lambda name, *rest: seen.append(name))
    assert seen == ["a", "b"]
    # set a: one batched call + warm-up + 2 timed; set b: one batched call only
    assert oracle.calls == 1 + 1 + 2 + 1
    assert res["a"]["table"]["Ours"]["inference_ms"] == res["b"]["table"]["Ours"]["inference_ms"]
    assert (res["a"]["windows"], res["a"]["clips"], res["b"]["clips"]) == (4, 2, 1)
    result = {"split": "test", "stride": 1, "units": motion.UNITS, "checkpoints": {"Ours": {"path": "x", "step": 3, "which": "best"}},
              "sets": res}
    paths = motion.write_tables(result, tmp_path, P, F)
    assert [p.name for p in paths] == ["motion_table.md", "motion_table.json"]
    assert json.loads((tmp_path / "motion_table.json").read_text()) == json.loads(json.dumps(result))
    md = (tmp_path / "motion_table.md").read_text()
    assert md.startswith(f"# Motion prediction (test split, {P} observed -> {F} predicted frames at 10 Hz)\n")
    assert "### a: 4 windows from 2 clips" in md and "### b: 3 windows from 1 clips" in md
    assert "| method | ADE pose | FDE pose | ADE traj | FDE traj | MPJPE | inference (ms) |" in md
    assert "| Ours | 0.000 | 0.000 | 0.000 | 0.000 | 0.000 |" in md
    assert md.count("Ours: ADE pose +100.0 %, ADE traj +100.0 % lower than the best baseline.") == 2
    assert not (tmp_path / "ablation_table.md").exists()
    # two predictors: the ablation table holds their rows only
    result["checkpoints"]["Again"] = result["checkpoints"]["Ours"]
    for s in res.values():
        s["table"]["Again"] = dict(s["table"]["Ours"], ade_pose=0.5)
    motion.write_tables(result, tmp_path, P, F)
    ab = json.loads((tmp_path / "ablation_table.json").read_text())
    assert set(ab["a"]) == {"Ours", "Again"} and ab["a"]["Again"]["ade_pose"] == 0.5
    assert "| Again | 0.500 |" in (tmp_path / "ablation_table.md").read_text()


def test_missing_baseline_or_main_is_named():
    past, future = _windows(2)
    with pytest.raises(ValueError, match="'Ours'"):
        motion.evaluate_set({"zero-velocity": lambda h: h, "constant-velocity": lambda h: h}, past, future, main="Ours")
    with pytest.raises(ValueError, match="constant-velocity"):
        motion.evaluate_set({"Ours": lambda h: h, "zero-velocity": lambda h: h}, past, future, main="Ours")


def test_window_sets_cap_and_skip_short(capsys):
    long = MotionClip(walking_joints(60), name="long")
    short = MotionClip(walking_joints(8), name="short")
    sets = motion.window_sets({"long": [long], "short": [short], "empty": []}, P, F, stride=1, max_windows=10)
    assert list(sets) == ["long"]
    past, future, n = sets["long"]
    assert past.shape == (10, P, 17, 3) and future.shape == (10, F, 17, 3) and n == 1
    np.testing.assert_allclose(past[0], long.joints[:P])  # evenly spaced from the first window
    np.testing.assert_allclose(future[-1], long.joints[-F:])  # to the last
    assert "skipping short" in capsys.readouterr().err


def test_figures_are_written(tmp_path):
    past, future = _windows(3)
    methods = motion.methods_for({"Ours": Oracle(past, future)}, F)
    entry, preds = motion.evaluate_set(methods, past, future, main="Ours", repeats=1)
    paths = motion_figures.write_figures(tmp_path, "synthetic:6", past, future, preds, "Ours", entry["per_horizon"], n=2)
    assert [p.name for p in paths] == ["predictions_synthetic_6.png", "horizon_synthetic_6.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _script(name):
    spec = importlib.util.spec_from_file_location(f"test_script_{name}", ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_evaluate_motion_script_is_a_shim_over_the_package(tmp_path, monkeypatch, capsys):
    calls = []

    def fake(checkpoints, data, out, **kw):
        calls.append((checkpoints, data, out, kw))
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "motion_table.md").write_text("# table")
        return {"sets": {"x": {}}}

    monkeypatch.setattr(motion, "evaluate_checkpoints", fake)
    script = _script("evaluate_motion")
    assert script.main(["--checkpoint", "runs/a=Ours", "--checkpoint", "runs/b", "--data", "cmu", "--stride", "2",
                        "--no-figures", "--out", str(tmp_path)]) == 0
    from jaxfollow.data import motion_kind

    kw = {"split": "test", "stride": 2, "max_windows": 2000, "batch": 256, "repeats": 30, "figures": False,
          "data_overrides": None, "faults": motion.FAULTS}
    # a recorded source (cmu): tables by motion kind unless --no-by-kind
    assert calls == [([("runs/a", "Ours"), ("runs/b", "b")], ["cmu"], str(tmp_path), {**kw, "kind_fn": motion_kind})]
    assert "# table" in capsys.readouterr().out
    calls.clear()
    for argv, kind_fn in ((["--data", "synthetic"], None), ([], None), (["--data", "synthetic,cmu", "--no-by-kind"], None),
                          (["--data", "synthetic", "--by-kind"], motion_kind)):
        assert script.main(["--checkpoint", "runs/a", "--out", str(tmp_path), *argv]) == 0
        assert calls.pop()[3]["kind_fn"] is kind_fn, argv
    # --set data.KEY=VALUE reaches the evaluation as the data section's overrides
    assert script.main(["--checkpoint", "runs/a", "--out", str(tmp_path), "--set", "data.test_subjects=['86']"]) == 0
    assert calls.pop()[3]["data_overrides"] == {"test_subjects": ["86"]}
    # the tracker-fault tables are on unless --no-faults
    assert script.main(["--checkpoint", "runs/a", "--out", str(tmp_path), "--no-faults"]) == 0
    assert calls.pop()[3]["faults"] is None


def test_steady_walkers_get_each_methods_displacement_ratio():
    """Three 1 m/s straight walks (2 m in 20 frames) and three jittery windows: only the walks are steady.

    The oracle goes exactly as far (1.0), zero velocity nowhere (0.0), both constant velocities the whole way
    on a straight line; a predictor that goes half as far gives 0.5."""
    F2 = 20
    walk = walking_joints(P + F2, speed=1.0)
    still, _ = _windows(3, seed=4)
    past = np.concatenate([np.repeat(walk[None, :P], 3, 0), still]).astype(np.float32)
    future = np.concatenate([np.repeat(walk[None, P:], 3, 0), np.repeat(still[:, -1:], F2, 1)]).astype(np.float32)
    half = future.copy()
    half[..., :2] = past[:, -1:, :1, :2] + 0.5 * (future[..., :2] - past[:, -1:, :1, :2])
    preds = {"Oracle": Oracle(past, future), "Half": Oracle(past, half)}
    entry, _ = motion.evaluate_set(motion.methods_for(preds, F2), past, future, main="Oracle", batch=8, repeats=1)
    st = entry["steady"]
    assert st["windows"] == 3
    assert st["ratio"]["Oracle"] == pytest.approx({"median": 1.0, "mean": 1.0})
    assert st["ratio"]["Half"] == pytest.approx({"median": 0.5, "mean": 0.5})
    assert st["ratio"]["zero-velocity"] == pytest.approx({"median": 0.0, "mean": 0.0}, abs=1e-6)
    assert st["ratio"]["smoothed-constant-velocity"] == pytest.approx({"median": 1.0, "mean": 1.0}, rel=1e-5)
    line = motion.steady_markdown(st)
    assert line.startswith("Steady walkers (3 windows), predicted / true 2 s hip displacement, median (mean): "
                           "Oracle 1.00 (1.00), Half 0.50 (0.50), zero-velocity 0.00 (0.00),")
    none, _ = motion.evaluate_set(motion.methods_for(preds, F2), past[3:], future[3:], main="Oracle", batch=8, repeats=1)
    assert none["steady"]["windows"] == 0 and none["steady"]["ratio"]["Oracle"] == {"median": None, "mean": None}
    assert motion.steady_markdown(none["steady"]) == "Steady walkers: no window.\n"
