"""The main job's config: every override in configs/demo.yaml parses into the model config."""

from pathlib import Path

from jaxfollow import demo

ROOT = Path(__file__).resolve().parents[1]


def test_demo_config_overrides_reach_the_model_config():
    cfg = demo._load_config(ROOT / "configs" / "demo.yaml", [])
    ctx = demo.Context(config=cfg, out=Path("/nonexistent"), progress=False)
    m = ctx.model_config()  # raises on any override that is not key.sub=value or names no known key
    assert m["data"]["oversample"] == {"cmu": 20}
    assert m["data"]["test_clips"] == ["cmu_16_11", "cmu_005_01_iclone"]
    assert m["data"]["val_clips"] == ["cmu_003_02_iclone"]
    assert m["model"]["traj_residual"] == "mixed_velocity"
    assert set(demo.STAGES) >= {"data", "stpotr", "motion_eval", "follow", "report"}
