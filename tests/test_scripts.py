"""The command-line scripts: every one documents ``--set`` in its help; the evaluators check ``--set`` keys first.

Scripts are imported by path (``scripts/`` is no package) and their ``main(argv)`` called in-process;
the unknown-key tests give a checkpoint folder that does not exist and an ``--out`` that must stay
unwritten, so a check that came after the heavy work would fail them.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "scripts").glob("*.py"))


def load_script(name: str):
    """The module of ``scripts/<name>.py``."""
    path = ROOT / "scripts" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"_script_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def help_text(main, capsys) -> str:
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    return capsys.readouterr().out


def test_scripts_folder_is_what_this_file_covers():
    assert {p.stem for p in SCRIPTS} >= {"train_stpotr", "train_dmmgan", "train_lbgp", "evaluate_motion",
                                         "evaluate_follow", "build_corpus"}


@pytest.mark.parametrize("name", [p.stem for p in SCRIPTS])
def test_script_help_names_set(name, capsys):
    out = help_text(load_script(name).main, capsys)
    assert "usage:" in out and "--set" in out


def test_demo_help_names_set(capsys):
    from jaxfollow.demo import main

    out = help_text(main, capsys)
    assert "usage: python -m jaxfollow.demo" in out and "--set" in out


# ----------------------------------------------------------------------------- evaluate_motion


def test_evaluate_motion_unknown_set_key_exits_before_loading(tmp_path, capsys):
    main = load_script("evaluate_motion").main
    out = tmp_path / "eval"
    rc = main(["--checkpoint", str(tmp_path / "no_run"), "--set", "data.synthetic_sed=3", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and not out.exists()
    assert "unknown config key 'data.synthetic_sed'" in err and "synthetic_seed" in err and "test_subjects" in err


def test_evaluate_motion_window_key_is_refused_with_the_reason(tmp_path, capsys):
    main = load_script("evaluate_motion").main
    rc = main(["--checkpoint", str(tmp_path / "no_run"), "--set", "data.past=3", "--out", str(tmp_path / "eval")])
    err = capsys.readouterr().err
    assert rc == 2 and "data.past cannot change at evaluation" in err and "--stride" in err and "split_seed" in err


def test_evaluate_motion_model_flag_takes_label_then_path_like_policy(tmp_path, capsys):
    mod = load_script("evaluate_motion")
    assert mod.parse_model("Ours=runs/a") == ("runs/a", "Ours")
    assert mod.parse_model("runs/demo/stpotr") == ("runs/demo/stpotr", "stpotr")
    assert mod.parse_model("stpotr-small") == ("stpotr-small", "stpotr-small")
    assert mod.parse_checkpoint("runs/a=Ours") == ("runs/a", "Ours")  # the older spelling: path first
    with pytest.raises(SystemExit):
        mod.main(["--out", str(tmp_path / "eval")])
    assert "give at least one --model" in capsys.readouterr().err


def test_evaluate_motion_data_overrides_are_parsed_values():
    data_overrides = load_script("evaluate_motion").data_overrides
    got = data_overrides(["data.synthetic_seed=7", 'data.test_subjects=["32", "37"]', "data.val_fraction=1e-1"])
    assert got == {"synthetic_seed": 7, "test_subjects": ["32", "37"], "val_fraction": 0.1}
    assert data_overrides([]) == {}
    with pytest.raises(ValueError, match="keys at data: .*split_seed"):
        data_overrides(["data.oversample.cmu=2"])


# ----------------------------------------------------------------------------- evaluate_follow


def test_evaluate_follow_unknown_set_key_exits_before_evaluating(tmp_path, capsys):
    main = load_script("evaluate_follow").main
    out = tmp_path / "follow"
    rc = main(["--set", "env.noise_joint=0.02", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and not out.exists()
    assert "unknown config key 'env.noise_joint'" in err and "noise_joints" in err and "drop_joints" in err
    rc = main(["--set", "env.robot.max_ac=1", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and not out.exists() and "keys at env.robot:" in err and "max_acc" in err


def test_evaluate_follow_bad_set_value_and_mismatch_value_exit_before_evaluating(tmp_path, capsys):
    main = load_script("evaluate_follow").main
    out = tmp_path / "follow"
    assert main(["--set", "env.noise_joints=-1", "--out", str(out)]) == 2
    assert "noise_joints >= 0" in capsys.readouterr().err
    assert main(["--mismatch", "--mismatch-set", "max_acc=[", "--out", str(out)]) == 2
    assert "--mismatch-set 'max_acc=['" in capsys.readouterr().err and not out.exists()


def test_evaluate_follow_set_goes_over_the_env_config_file(tmp_path):
    env_overrides = load_script("evaluate_follow").env_overrides
    from jaxfollow.eval.follow import load_env_config
    from jaxfollow.follow.world import EnvConfig

    f = tmp_path / "env.yaml"
    f.write_text("noise_pos: 0.0\nrobot: {preset: thesis}\n")
    cfg = env_overrides(load_env_config(f), ["env.noise_joints=2e-2", "env.robot.delay_steps=1",
                                             "env.planner.n_poses=8", "env.noise_pos=0.05"])
    assert cfg == {"noise_pos": 0.05, "noise_joints": 0.02, "robot": {"preset": "thesis", "delay_steps": 1},
                   "planner": {"n_poses": 8}}
    env = EnvConfig.from_dict(cfg)
    from jaxfollow.follow.world.robot import RobotParams

    assert env.robot == RobotParams.thesis(delay_steps=1) and env.planner_params().n_poses == 8
    assert env_overrides(None, []) is None
    assert env_overrides({"dt": 0.2}, ["env.motion=straight"]) == {"dt": 0.2, "motion": "straight"}
