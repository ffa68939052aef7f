"""The demo's LBGP stage (jaxfollow.eval.lbgp_stage) on the tiny config: trains, exports, resumes, reports."""

import json

import numpy as np
import pytest

from jaxfollow.demo import Context
from jaxfollow.eval import lbgp_stage as demo_stage

# one jitted chunk of 4 iterations (16 episodes of 20 steps, pursuit controller); noise-free observations and
# 8-unit networks without layer norm and 11 atoms: the stage's plumbing is under test, and these compile a third faster
TINY = {"config": "lbgp_tiny.yaml", "iterations": 4, "max_minutes": 5.0,
        "set": ["chunk=4", "env.noise_pos=0", "env.noise_heading=0", "env.noise_vel=0", "layer_norm=false",
                "num_atoms=11", "hidden=[8]"]}


def test_stage_trains_exports_reports_and_reuses_a_finished_run(tmp_path):
    from jaxfollow.follow import load_policy

    ctx = Context(config={"lbgp": TINY}, out=tmp_path, progress=False)
    res = demo_stage.stage_lbgp(ctx)
    r = res["lbgp"]
    assert r["iterations"] == r["iterations_planned"] == 4 and r["finished"] and r["resumed_from"] == 0
    assert r["env_steps"] == 16 * (3 - 1) + 4 * 16 * 8  # pending window + 4 iterations of 16 episodes x 8 steps
    saved = json.loads((tmp_path / "results" / "lbgp.json").read_text())
    assert saved["lbgp"]["env_steps"] == r["env_steps"] and "e2e" not in saved and "mismatch" not in saved
    pol = load_policy(tmp_path / "lbgp")
    assert pol.action_type == "goal" and pol.name == "lbgp"
    lines = demo_stage.report_section(ctx)
    assert lines[0].startswith("## LBGP") and "![lbgp learning curve](lbgp/learning_curve.png)" in lines
    table = [ln for ln in "\n".join(lines).splitlines() if ln.startswith("| lbgp |")]
    assert len(table) == 1 and "| 4/4 |" in table[0]
    # a rerun finds the run finished: no training, the first call's numbers are kept
    again = demo_stage.stage_lbgp(ctx)["lbgp"]
    assert again["reused"] and again["env_steps"] == r["env_steps"]
    assert again["stage_seconds"] == pytest.approx(r["stage_seconds"])
    assert np.isnan(r["env_steps_per_s"])  # one chunk: it compiled, so no rate is claimed


def test_settings_defaults_and_errors():
    s = demo_stage.settings({})
    assert s == demo_stage.DEFAULTS
    assert demo_stage.settings({"lbgp": {"iterations": 5}})["iterations"] == 5
    with pytest.raises(ValueError, match="unknown keys"):
        demo_stage.settings({"lbgp": {"iters": 5}})
    with pytest.raises(ValueError, match="max_minutes"):
        demo_stage.settings({"lbgp": {"max_minutes": 0}})


def test_report_section_is_empty_before_the_stage(tmp_path):
    assert demo_stage.report_section(Context(config={}, out=tmp_path, progress=False)) == []
