"""jaxfollow.eval.follow: the suite runner behind scripts/evaluate_follow.py and the demo (fake evaluate, no rollouts)."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from jaxfollow.eval import follow
from jaxfollow.follow import episodes

ROOT = Path(__file__).resolve().parents[1]
METRICS = {"distance_mean": 1.5, "distance_std": 0.1, "angle_mean": 3.0, "angle_std": 1.0, "reward": 0.9, "in_band": 0.8,
           "collisions": 0.0, "lost": 0.0, "min_distance": 1.1, "jerk": 0.2}


def _fake_evaluate(calls):
    def evaluate(policy, suite, n_episodes, seed, env_config, return_rollouts):
        calls.append((policy, suite, n_episodes, seed, env_config))
        t = np.linspace(0, 2, 6)
        person = np.stack([t, 0 * t, 0 * t], 1)[None]
        roll = {"robot": person + [1.5, 0, 0], "person": person, "valid": np.ones((1, 5), bool)}
        names = ["s1", "s2"] if isinstance(suite, str) else list(suite)
        return {n: dict(METRICS) for n in names}, {n: roll for n in names}
    return evaluate


def test_run_writes_results_tables_and_figures(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(episodes, "evaluate", _fake_evaluate(calls))
    monkeypatch.setattr(follow, "resolve", lambda p: f"<{p}>")
    lines = []
    run = follow.run(["hc", "heuristic"], {"table3_1": "table3_1", "mine": {"x": None}}, n_episodes=2, seed=3,
                     env_config={"dt": 0.2}, out_dir=tmp_path, log=lines.append)
    assert [c[:2] for c in calls] == [("<hc>", "table3_1"), ("<hc>", {"x": None}), ("<heuristic>", "table3_1"),
                                      ("<heuristic>", {"x": None})]
    assert all(c[2:] == (2, 3, {"dt": 0.2}) for c in calls)
    assert run.results == {"hc": {"table3_1": {"s1": METRICS, "s2": METRICS}, "mine": {"x": METRICS}},
                           "heuristic": {"table3_1": {"s1": METRICS, "s2": METRICS}, "mine": {"x": METRICS}}}
    assert json.loads((tmp_path / "results.json").read_text()) == run.results
    md = (tmp_path / "results.md").read_text()
    assert md == run.markdown and md.startswith("# Follow-ahead evaluation\n\n### hc — table3_1 (2 episodes a setting, ")
    assert "| s1 | 1.50 ± 0.10 | 3.0 ± 1.0 | 0.90 | 0.80 | 0.00 | 0.00 | 1.10 | 0.20 |" in md
    assert md.count("![") == 4 and "![heuristic mine](heuristic_mine.png)" in md
    # two policies: side by side per suite after the per-policy tables
    assert md.count("### All policies") == 2 and md.index("### All policies — table3_1") > md.index("### heuristic — mine")
    assert sorted(Path(f).name for f in run.figures) == ["hc_mine.png", "hc_table3_1.png", "heuristic_mine.png",
                                                         "heuristic_table3_1.png"]
    assert all(Path(f).read_bytes()[:4] == b"\x89PNG" for f in run.figures)
    assert len(lines) == 4 and lines[0].startswith("hc table3_1: 2 settings in ")
    assert set(run.seconds["hc"]) == {"table3_1", "mine"}


def test_run_without_out_dir_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(episodes, "evaluate", _fake_evaluate([]))
    monkeypatch.setattr(follow, "resolve", lambda p: p)
    monkeypatch.chdir(tmp_path)
    run = follow.run(["hc"], {"a": "a"}, log=None)
    assert run.figures == [] and "![" not in run.markdown and list(tmp_path.iterdir()) == []


def test_suites_with_paths_and_env_config(tmp_path):
    assert follow.suites_with_paths(["table3_1"]) == {"table3_1": "table3_1"}
    paths = ROOT / "src" / "jaxfollow" / "assets" / "paths"
    sets = follow.suites_with_paths(["table3_1"], [paths], paths_per_file=1)
    assert list(sets) == ["table3_1", "real_paths"]
    assert sorted(sets["real_paths"]) == ["biwi_hotel_0", "crowds_zara01_0"]
    fast = follow.suites_with_paths([], [paths], paths_per_file=1, max_path_steps=1000, path_speeds=(1.0, 1.5))
    assert list(fast) == ["real_paths", "real_paths_x1.5"]
    for name, sc in fast["real_paths"].items():  # the same path walked 1.5 times faster, in 1/1.5 the steps
        quick = fast["real_paths_x1.5"][name]
        assert abs(quick.num_steps - sc.num_steps / 1.5) <= 1
        np.testing.assert_allclose(np.asarray(quick.person)[-1, :2], np.asarray(sc.person)[-1, :2], atol=0.15)  # within a step
        ratio = np.asarray(quick.person)[: quick.num_steps, 3].mean() / np.asarray(sc.person)[: sc.num_steps, 3].mean()
        assert 1.4 < ratio < 1.6
    with pytest.raises(ValueError, match="speed"):
        follow.suites_with_paths([], [paths], path_speeds=(0.0,))
    (tmp_path / "e.yaml").write_text("dt: 0.1\n")
    (tmp_path / "e.json").write_text('{"dt": 0.3}')
    (tmp_path / "bad.yaml").write_text("- 1\n")
    assert follow.load_env_config(tmp_path / "e.yaml") == {"dt": 0.1}
    assert follow.load_env_config(str(tmp_path / "e.json")) == {"dt": 0.3}
    assert follow.load_env_config(None) is None
    with pytest.raises(ValueError, match="mapping"):
        follow.load_env_config(tmp_path / "bad.yaml")
    with pytest.raises(ValueError, match="does not exist"):
        follow.load_env_config(tmp_path / "none.yaml")


def test_evaluate_follow_script_is_a_shim(tmp_path, monkeypatch, capsys):
    calls = []
    monkeypatch.setattr(follow, "run", lambda *a, **k: calls.append((a, k)))
    spec = importlib.util.spec_from_file_location("test_script_evaluate_follow", ROOT / "scripts" / "evaluate_follow.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.main(["--policy", "hc", "--suite", "table3_1", "--n-episodes", "1", "--out", str(tmp_path)]) == 0
    assert calls == [((["hc"], {"table3_1": "table3_1"}), {"n_episodes": 1, "seed": 0, "env_config": None,
                                                            "out_dir": str(tmp_path)})]
    assert script.main(["--paths", str(tmp_path / "missing")]) == 2
    assert "no such file or directory" in capsys.readouterr().err


def test_policy_label_names_builtins_folders_and_labels(tmp_path):
    (tmp_path / "lbgp").mkdir()
    assert follow.policy_label("hc") == ("hc", "hc")
    assert follow.policy_label(str(tmp_path / "lbgp")) == ("lbgp", str(tmp_path / "lbgp"))
    assert follow.policy_label(f"mine={tmp_path / 'lbgp'}") == ("mine", str(tmp_path / "lbgp"))
    assert follow.policy_label("lbgp", base_dir=tmp_path) == ("lbgp", str(tmp_path / "lbgp"))
    with pytest.raises(ValueError, match="no learned-policy folder"):
        follow.policy_label("e2e", base_dir=tmp_path)
    with pytest.raises(ValueError, match="share a label"):
        follow.run([str(tmp_path / "lbgp"), f"lbgp={tmp_path / 'lbgp'}"], {}, log=None)


def test_comparison_table_puts_policies_side_by_side():
    res = {"hc": {"t": {"a": {"reward": 1.0, "collisions": 0.0}, "b": {"reward": 3.0, "collisions": 0.5}}},
           "lbgp": {"t": {"a": {"reward": 2.0, "collisions": 0.0}, "b": {"reward": 4.0, "collisions": 0.0}}},
           "other": {"u": {}}}
    md = follow.comparison_table(res, "t").splitlines()
    assert md[0] == "| setting | hc reward | hc collisions | lbgp reward | lbgp collisions |"
    assert md[2:] == ["| a | 1.00 | 0.00 | 2.00 | 0.00 |", "| b | 3.00 | 0.50 | 4.00 | 0.00 |",
                      "| mean | 2.00 | 0.25 | 3.00 | 0.00 |"]
    with pytest.raises(ValueError, match="no policy"):
        follow.comparison_table(res, "nope")


def test_mismatch_config_changes_the_robot_not_the_planner():
    from jaxfollow.follow.world import EnvConfig

    nominal = EnvConfig.from_dict({})
    cfg = EnvConfig.from_dict(follow.mismatch_config({}, {"delay_steps": 2, "max_acc": 0.5, "vel_noise": 0.1}))
    assert (cfg.robot.delay_steps, cfg.robot.max_acc, cfg.robot.vel_noise) == (2, 0.5, 0.1)
    assert cfg.robot.max_v == nominal.robot.max_v
    pp, pn = cfg.planner_params(), nominal.planner_params()
    assert (pp.max_acc, pp.max_v, pp.max_ang_acc) == (pn.max_acc, pn.max_v, pn.max_ang_acc)
    assert EnvConfig.from_dict(follow.mismatch_config()).robot.delay_steps == follow.DEFAULT_MISMATCH["delay_steps"]
    with pytest.raises(ValueError, match="unknown robot fields"):
        follow.mismatch_config({}, {"delay": 1})


def _conditioned_evaluate(calls, key, penalty, extra=lambda hurt: {}):
    """The fake evaluate with ``penalty`` off the reward (and ``extra(hurt)`` metrics) where the world
    config sets ``key``."""
    base = _fake_evaluate(calls)

    def evaluate(policy, suite, n_episodes, seed, env_config, return_rollouts):
        res, rolls = base(policy, suite, n_episodes, seed, env_config, return_rollouts)
        hurt = env_config is not None and key in env_config
        return {n: dict(m, reward=m["reward"] - (penalty if hurt else 0.0), **extra(hurt)) for n, m in res.items()}, rolls

    return evaluate


def test_mismatch_run_evaluates_both_conditions_and_writes_the_table(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(episodes, "evaluate", _conditioned_evaluate(calls, "robot", 0.5))
    monkeypatch.setattr(follow, "resolve", lambda p: p)
    out = follow.mismatch_run(["hc"], {"t": "t"}, {"delay_steps": 1}, n_episodes=1, out_dir=tmp_path, log=None)
    assert [c[4] is None for c in calls] == [True, False] and calls[1][4]["robot"]["delay_steps"] == 1
    assert [(r["condition"], r["reward"], r["reward_change"]) for r in out["summary"]] == [
        ("nominal", 0.9, 0.0), ("mismatch", pytest.approx(0.4), pytest.approx(-0.5))]
    md = (tmp_path / "mismatch.md").read_text()
    assert md.startswith("### Dynamics mismatch (delay_steps 1;") and "| hc | t | mismatch | 0.40 |" in md
    saved = json.loads((tmp_path / "mismatch.json").read_text())
    assert saved["mismatch"] == {"delay_steps": 1} and set(saved["results"]) == {"nominal", "mismatch"}


def test_faults_run_compares_a_clean_and_a_faulty_tracker(tmp_path, monkeypatch):
    calls = []
    extra = lambda hurt: {"intimate": 0.0, "blind_steps": 8.0 if hurt else 0.0, "blind_max_s": 1.0 if hurt else 0.0}
    one = _conditioned_evaluate([], "faults", 0.3, extra)

    def evaluate_tracked(policy, suite, faults, n_episodes, seed, env_config, return_rollouts):
        calls.append((policy, suite, faults, env_config))
        both = {c: one(policy, suite, n_episodes, seed, cfg, True) for c, cfg in
                (("clean", env_config), ("faults", {**env_config, "faults": faults}))}
        return {c: r[0] for c, r in both.items()}, {c: r[1] for c, r in both.items()}

    monkeypatch.setattr(episodes, "evaluate", lambda *a, **k: pytest.fail("the conditions run apart"))
    monkeypatch.setattr(episodes, "evaluate_tracked", evaluate_tracked)
    monkeypatch.setattr(follow, "resolve", lambda p: p)
    out = follow.faults_run(["hc"], {"t": "t"}, {"drop": 0.2, "delay": 0.2}, n_episodes=1, out_dir=tmp_path,
                            env_config={"dt": 0.2}, log=None)
    # one evaluation of both conditions (one compiled rollout), the world config and the faults handed on
    assert len(calls) == 1 and calls[0][3] == {"dt": 0.2}
    assert calls[0][2].drop == 0.2 and calls[0][2].delay == 0.2 and calls[0][2].jump == 0
    assert [(r["condition"], r["blind_steps"], r["reward_change"]) for r in out["summary"]] == [
        ("clean", 0.0, 0.0), ("faults", 8.0, pytest.approx(-0.3))]
    md = (tmp_path / "faults.md").read_text()
    assert md.startswith("### Tracker faults (drop 0.2, delay 0.2, max_burst 1.0;") and "| hc | t | faults | 0.60 |" in md
    saved = json.loads((tmp_path / "faults.json").read_text())
    assert saved["faults"]["drop"] == 0.2 and set(saved["results"]) == {"clean", "faults"}
    # both conditions known: nothing runs again
    monkeypatch.setattr(episodes, "evaluate_tracked", lambda *a, **k: pytest.fail("evaluated again"))
    again = follow.faults_run(["hc"], {"t": "t"}, {"drop": 0.2}, n_episodes=1, log=None, clean=out["results"]["clean"],
                              faulty=out["results"]["faults"])
    assert again["summary"] == out["summary"]


def test_evaluate_follow_script_fault_flags(tmp_path, monkeypatch, capsys):
    calls = []
    monkeypatch.setattr(follow, "faults_run", lambda *a, **k: calls.append((a, k)) or {"markdown": "md"})
    spec = importlib.util.spec_from_file_location("test_script_evaluate_follow2", ROOT / "scripts" / "evaluate_follow.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.main(["--policy", "hc", "--suite", "table3_1", "--drop", "0.3", "--delay", "0.4", "--out",
                        str(tmp_path)]) == 0
    faults = calls[0][0][2]
    assert (faults["drop"], faults["delay"], faults["jitter"], faults["jump"]) == (0.3, 0.4, 0.0, 0.0)
    assert script.main(["--policy", "hc", "--suite", "table3_1", "--faults", "--out", str(tmp_path)]) == 0
    assert calls[1][0][2]["jump"] == follow.DEFAULT_FAULTS["jump"]
    assert script.main(["--policy", "hc", "--drop", "1.5"]) == 2
    assert "drop and jump" in capsys.readouterr().err
