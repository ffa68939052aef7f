"""The demo's DMMGAN stages (jaxfollow.eval.diverse_stage): config, training with budget and resume, Tables 2.1/2.2.

One module-scoped run: a tiny DMMGAN (test_dmmgan's TINY sizes, N = 3) trained
2 steps on 6 short synthetic clips, then evaluated with the baselines.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from jaxfollow import demo
from jaxfollow.eval import diverse_stage as ds

from test_dmmgan import TINY

SETS = [s for s in TINY if s.startswith(("train.", "optim.")) and not s.startswith("train.steps")]
MODEL = [s for s in TINY if s.startswith("model.")]  # DMMGAN keys: the family_set of dmmgan


def _ctx(out: Path, **dmmgan) -> demo.Context:
    cfg = demo.load_demo_config("demo.yaml", ["data.specs=[synthetic:6]", "data.set=[data.synthetic_seconds=4.0]",
                                              "windows.stride=4"])
    cfg["dmmgan"] = {"steps": 2, "set": SETS, "family_set": {"dmmgan": MODEL}, "n_samples": 3, "eval_windows": 8, "eval_batch": 4,
                     "figure_windows": 2, "base": None, **dmmgan}  # the thesis's generators (refining: test_dmmgan_base.py)
    return demo.Context(config=cfg, out=out, progress=False)


def test_settings_and_variant_configs(tmp_path):
    ctx = _ctx(tmp_path, steps_per_variant={"dlow": 10}, variant_set={"mmgan": ["model.critic_steps=1"]})
    s = ds.settings(ctx)
    assert s["variants"] == ["dmmgan", "dlow", "mmgan", "hiponly"] and s["configs"]["dlow"] == "dlow_small.yaml"
    m = ds.variant_config(ctx, "mmgan")
    assert m["model"]["name"] == "mmgan" and m["model"]["critic_steps"] == 1 and m["train"]["steps"] == 2
    from jaxfollow.training import load_config
    from jaxfollow.training.config import SPLIT_KEYS

    own = load_config("dmmgan_small.yaml", list(ctx.config["data"]["set"]))["data"]
    assert {k: v for k, v in m["data"].items() if k not in SPLIT_KEYS} == {k: v for k, v in own.items() if k not in SPLIT_KEYS}
    assert m["data"]["canonical"] == own["canonical"] != ctx.model_config()["data"]["canonical"]  # its own model frame
    assert all(m["data"].get(k) == ctx.model_config()["data"].get(k) for k in SPLIT_KEYS)  # STPOTR's splits
    d = ds.variant_config(ctx, "dlow")
    assert d["model"]["name"] == "dlow" and d["train"]["steps"] == 10 and d["model"]["cvae_steps"] == 5
    assert d["train"]["batch_size"] == 4 and m["model"]["n_samples"] == 3 and d["model"]["n_samples"] == 10
    for bad, match in (({"bogus": 1}, "unknown dmmgan option"), ({"variants": ["gan"]}, "unknown"),
                       ({"steps": 0}, "positive integer"), ({"dlow_cvae_fraction": 1.0}, "cvae_fraction"),
                       ({"base": 3}, "dmmgan.base must be")):
        with pytest.raises(ValueError, match=match):
            ds.settings(_ctx(tmp_path, **bad))


@pytest.fixture(scope="module")
def staged(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    ctx = _ctx(out, variants=["dmmgan", "hiponly"], budget_s=0)  # HipOnly comes after the budget is spent
    first = ds.stage_dmmgan(ctx)
    return ctx, first


def test_stage_trains_within_budget_and_resumes(staged):
    ctx, first = staged
    assert list(first["runs"]) == ["dmmgan"] and first["skipped"] == ["hiponly"]
    run = first["runs"]["dmmgan"]
    assert run["step"] == 2 and run["resumed_from"] == 0 and (ctx.out / "dmmgan" / "config.yaml").exists()
    assert ctx.load_json("dmmgan.json")["runs"]["dmmgan"]["step"] == 2
    again = ds.stage_dmmgan(ctx)  # a rerun continues from the checkpoints: nothing left to train
    assert again["runs"]["dmmgan"]["resumed_from"] == 2 and again["runs"]["dmmgan"]["step"] == 2


def test_eval_stage_tables_figures_and_report(staged):
    ctx, _ = staged
    res = ds.stage_diverse_eval(ctx)
    assert ctx.load_json("diverse_eval.json")["n_samples"] == 3
    assert set(res["checkpoints"]) == {"DMMGAN"}  # no STPOTR run under ctx.out: no row
    for name, s in res["sets"].items():
        t = s["table"]
        assert list(t) == ["DMMGAN", "zero-velocity", "constant-velocity"]
        assert t["DMMGAN"]["samples"] == 3 and t["DMMGAN"]["apd"] > 0 and t["zero-velocity"]["apd"] is None
        assert 0 < s["windows"] <= 8
        for f in res["figures"][name]:
            assert (ctx.out / ds.OUT / f).stat().st_size > 1000
    lines = ds.report_section(ctx)
    text = "\n".join(lines)
    assert "Table 2.1 form" in text and "Table 2.2 form" in text and "hiponly" in text  # the skipped one is named
    assert ds.findings(res) == []  # DMMGAN alone: no claim to check
    assert ds.report_section(_ctx(ctx.out / "empty")) == []


def test_eval_without_a_trained_model_is_a_clear_error(tmp_path):
    with pytest.raises(RuntimeError, match="run the dmmgan stage first"):
        ds.stage_diverse_eval(_ctx(tmp_path))


def test_evaluate_motion_script_writes_the_diverse_tables(staged, tmp_path, capsys):
    import importlib.util

    ctx, _ = staged
    spec = importlib.util.spec_from_file_location("evaluate_motion", Path(__file__).parents[1] / "scripts" / "evaluate_motion.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "eval"
    argv = ["--checkpoint", f"{ctx.out / 'dmmgan'}=DMMGAN", "--data", "synthetic:6", "--out", str(out), "--stride", "4",
            "--max-windows", "8", "--diverse-windows", "8", "--n-samples", "2", "--repeats", "1", "--batch", "4",
            "--no-by-kind"]
    assert mod.main(argv) == 0  # a checkpoint that draws several samples: the diverse tables by default
    printed = capsys.readouterr().out
    assert "Table 2.2 form (full 3D motion)" in printed and (out / "motion_table.md").exists()
    res = __import__("json").loads((out / "diverse_tables.json").read_text())
    assert res["n_samples"] == 2 and all(s["table"]["DMMGAN"]["samples"] == 2 for s in res["sets"].values())
    assert all((out / f).exists() for files in res["figures"].values() for f in files)


def test_shipped_demo_trains_the_diverse_models_in_stpotrs_frame(tmp_path):
    """demo.yaml pins the facing frame for every diverse variant (their own YAMLs say none; docs/experiments.md)."""
    ctx = demo.Context(config=demo.load_demo_config("demo.yaml"), out=tmp_path, progress=False)
    for v in ("dmmgan", "mmgan", "hiponly", "dlow"):
        assert ds.variant_config(ctx, v)["data"]["canonical"] == "facing" == ctx.model_config()["data"]["canonical"]
