"""A run folder's config.yaml records the run as trained: ``train.steps`` is the steps actually run.

The record is written by the shared training loop whatever the model, so the run is the stand-in Task of
``test_training`` (a two-layer MLP: seconds on a CPU, where even a one-layer STPOTR takes minutes to compile).
"""

from __future__ import annotations

from test_training import StandInTask, make_clips, tiny_config

from jaxfollow.config import read_yaml
from jaxfollow.models import train
from jaxfollow.training.config import diff_configs, load_config, save_config


def test_run_config_records_the_steps_trained(tmp_path):
    """A config file saying 40 steps, trained with steps=3: the run's config.yaml says 3, all else as loaded."""
    yaml_file = save_config(tiny_config(**{"train.steps": 40, "train.eval_every": 20, "train.checkpoint_every": 20}),
                            tmp_path / "tiny.yaml")
    cfg = load_config(yaml_file)
    assert cfg["train"]["steps"] == 40
    clips = make_clips(3, 60)
    res = train(cfg, clips[:2], clips[2:], tmp_path / "run", steps=3, progress=False, task=StandInTask(cfg))
    assert res.step == 3
    saved = read_yaml(tmp_path / "run" / "config.yaml")
    assert saved["train"]["steps"] == 3
    assert diff_configs(cfg, saved) == ["train.steps"]
    assert cfg["train"]["steps"] == 40  # the caller's config is left as it was
