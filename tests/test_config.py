"""The one YAML reader and override parser (jaxfollow.config) and the shipped configs."""

from __future__ import annotations

import dataclasses

import pytest

from jaxfollow import configs
from jaxfollow.config import apply_overrides, parse_override, read_yaml
from jaxfollow.training.config import DEFAULTS, load_config

MODEL_YAMLS = [n for n in configs.names() if n.startswith(("stpotr", "dmmgan", "dlow"))]
RL_YAMLS = [n for n in configs.names() if n.startswith("lbgp")]


def _resolve(name: str):
    if name in MODEL_YAMLS:
        return load_config(name)
    if name in RL_YAMLS:
        from jaxfollow.rl.config import load_config as rl_load

        return rl_load(name).to_dict()
    from jaxfollow.demo import load_demo_config

    return load_demo_config(name)


@pytest.mark.parametrize("name", configs.names())
def test_every_shipped_yaml_resolves(name):
    assert _resolve(name)


def _restated(own: dict, given: dict, prefix: str = "") -> list[str]:
    """Dotted keys of ``own`` whose value equals what ``given`` (base or default) already has."""
    out = []
    for k, v in own.items():
        if k not in given:
            continue
        if isinstance(v, dict) and isinstance(given[k], dict):
            out += _restated(v, given[k], f"{prefix}{k}.")
        elif v == given[k] or (isinstance(v, list) and list(v) == list(given[k] or [])):
            out.append(f"{prefix}{k}")
    return out


@pytest.mark.parametrize("name", MODEL_YAMLS)
def test_model_yamls_restate_no_default(name):
    own = read_yaml(name, resolve_base=False)
    base = own.pop("base", None)
    given = read_yaml(base) if base else {}
    given = {**{s: {**DEFAULTS[s], **given.get(s, {})} for s in DEFAULTS}, "model": given.get("model", {})}
    assert _restated(own, given) == [], f"{name} restates what its base or the defaults give"


@pytest.mark.parametrize("name", RL_YAMLS)
def test_rl_yamls_restate_no_default(name):
    from jaxfollow.rl.config import APG_DEFAULTS, TrainConfig

    own = read_yaml(name, resolve_base=False)
    base = own.pop("base", None)
    if base:
        given = read_yaml(base)
    else:  # the dataclass defaults (env: the world's own defaults, named where a count depends on them)
        d = TrainConfig()
        given = {f.name: getattr(d, f.name) for f in dataclasses.fields(TrainConfig) if f.name not in ("env",)}
        given = {k: list(v) if isinstance(v, tuple) else v for k, v in given.items()}
        given.update(apg=dict(APG_DEFAULTS), curriculum={"mode": "schedule"})
    assert _restated(own, given) == [], f"{name} restates what its base or TrainConfig gives"


def test_training_overrides_reject_unknown_keys_naming_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown config key 'train.batchsize'.*batch_size"):
        load_config("stpotr_small", ["train.batchsize=4"])
    with pytest.raises(ValueError, match=r"keys at the top level: data, model, optim, train"):
        load_config("stpotr_small", ["trian.steps=4"])
    assert load_config("stpotr_small", ["train.batch_size=4"])["train"]["batch_size"] == 4


@pytest.mark.parametrize("bad, listed", [("lr=1", "actor_lr"), ("env.noise_jointz=0.1", "noise_joints"),
                                         ("curriculum.modes=none", "real_level"), ("apg.horizn=3", "horizon")])
def test_rl_overrides_reject_unknown_keys_naming_the_valid_ones(bad, listed):
    from jaxfollow.rl.config import load_config as rl_load

    with pytest.raises(ValueError, match=f"unknown config key.*{listed}"):
        rl_load("lbgp_tiny.yaml", [bad])


def test_rl_overrides_of_nested_keys():
    from jaxfollow.rl.config import load_config as rl_load

    c = rl_load("lbgp_tiny.yaml", ["env.noise_joints=0.02", "curriculum.mode=none", "apg.lr=1e-4"])
    assert c.env_dict["noise_joints"] == 0.02 and c.curriculum_dict["mode"] == "none" and c.apg_dict["lr"] == 1e-4
    assert c.env_dict["goal_controller"] == "pursuit"  # the YAML's env keys stay


def test_base_merges_a_delta(tmp_path):
    (tmp_path / "parent.yaml").write_text("model: {name: x, width: 8, depth: 2}\ntrain: {steps: 10}\nlist: [1, 2]\n")
    (tmp_path / "child.yaml").write_text("base: parent.yaml\nmodel: {width: 4}\nlist: [3]\n")
    assert read_yaml(tmp_path / "child.yaml") == {"model": {"name": "x", "width": 4, "depth": 2},
                                                  "train": {"steps": 10}, "list": [3]}
    assert read_yaml(tmp_path / "child.yaml", resolve_base=False)["base"] == "parent.yaml"
    (tmp_path / "loop.yaml").write_text("base: loop.yaml\n")
    with pytest.raises(ValueError, match="loops"):
        read_yaml(tmp_path / "loop.yaml")
    # a shipped base by name
    (tmp_path / "small.yaml").write_text("base: stpotr.yaml\nmodel: {layers: 1}\n")
    assert load_config(tmp_path / "small.yaml")["model"]["d_pose"] == load_config("stpotr")["model"]["d_pose"]


def test_read_yaml_errors(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        read_yaml(tmp_path / "nothing.yaml")
    (tmp_path / "bad.yaml").write_text("a: [1,\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        read_yaml(tmp_path / "bad.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n")
    with pytest.raises(ValueError, match="must hold a mapping"):
        read_yaml(tmp_path / "list.yaml")


@pytest.mark.parametrize("text, value", [("a.b=1e-4", 1e-4), ("a=1.0e-3", 1e-3), ("a=-2E5", -2e5), ("a=3", 3),
                                         ("a=true", True), ("a=[1, 2]", [1, 2]), ("a=null", None), ("a=x1e4", "x1e4")])
def test_override_values_are_yaml_with_the_exponent_float_fix(text, value):
    key, parsed = parse_override(text)
    assert parsed == value and type(parsed) is type(value) and key[-1] in ("a", "b")


def test_override_errors():
    with pytest.raises(ValueError, match="key.sub=value"):
        parse_override("novalue")
    with pytest.raises(ValueError, match="empty key"):
        parse_override("a..b=1")
    with pytest.raises(ValueError, match="is a section"):
        apply_overrides({"a": {"b": 1}}, ["a=3"])


def test_dlow_small_cvae_stage_is_a_fraction_of_the_run():
    from jaxfollow.models.dlow import DLowConfig

    for steps in (400, 1000, 6000):
        c = DLowConfig.from_config(load_config("dlow_small", [f"train.steps={steps}"]))
        assert c.cvae_steps == steps // 2  # the mapping trains for the other half, whatever --steps says
    assert DLowConfig.from_config(load_config("dlow")).cvae_steps == 25000


def test_demo_stage_defaults_are_demo_yaml():
    from jaxfollow.eval import diverse_stage, lbgp_stage

    demo = read_yaml("demo.yaml")
    assert lbgp_stage.DEFAULTS == demo["lbgp"] and diverse_stage.DEFAULTS == demo["dmmgan"]


# ----------------------------------------------------------------------------- typed training sections


def test_training_yaml_rejects_unknown_keys_and_wrong_types(tmp_path):
    """A typo in a YAML's optim/train/data section is an error naming the valid keys, not a silent no-op."""
    cases = {
        "train:\n  stepz: 5\n": "unknown config key\\(s\\) train.stepz; keys of train: augment, batch_size",
        "optim:\n  lr: fast\n": "optim.lr must be float, got 'fast'",
        "train:\n  steps: 2.5\n": "train.steps must be int",
        "train:\n  batch_size: true\n": "train.batch_size must be int",
        "data:\n  test_subjects: '32'\n": "data.test_subjects must be list",
        "train:\n  augment: {yaw: true, flip: true}\n": "train.augment.flip; keys of train.augment: yaw, mirror",
        "data: [1, 2]\n": "section 'data' must be a mapping",
    }
    for i, (text, msg) in enumerate(cases.items()):
        f = tmp_path / f"bad{i}.yaml"
        f.write_text("base: stpotr_small.yaml\n" + text)
        with pytest.raises(ValueError, match=msg):
            load_config(str(f))
    ok = tmp_path / "ok.yaml"  # an int where a float is expected, None where the schema allows it
    ok.write_text("base: stpotr_small.yaml\noptim:\n  lr: 1\ntrain:\n  early_stop_patience: null\n")
    cfg = load_config(str(ok))
    assert cfg["optim"]["lr"] == 1 and cfg["train"]["early_stop_patience"] is None


def test_training_defaults_are_the_schemas():
    from jaxfollow.training.config import DEFAULTS, DataSettings, OptimSettings, TrainSettings

    assert DEFAULTS["optim"]["lr"] == OptimSettings().lr == 1.0e-4  # thesis §2.3.2.3
    assert DEFAULTS["train"]["batch_size"] == TrainSettings().batch_size == 16
    assert DEFAULTS["data"]["past"] == DataSettings().past == 5 and DEFAULTS["data"]["future"] == 20
    with pytest.raises(dataclasses.FrozenInstanceError):
        OptimSettings().lr = 1.0
    # the defaults are fresh copies: editing one config's lists leaves the next untouched
    a = load_config(None)
    a["data"]["test_subjects"].append("x")
    assert load_config(None)["data"]["test_subjects"] == []
