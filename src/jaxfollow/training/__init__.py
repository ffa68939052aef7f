"""The shared training infrastructure (DESIGN.md "Two seams": Training).

One loop for every model: the model-agnostic :func:`fit` (any Task + data
pipeline; :func:`jaxfollow.models.train` builds a family's Task and calls it).  Around it:
configs (:func:`load_config`), the optimiser (:func:`make_optimizer`),
data parallelism (``sharding``), orbax checkpoints (``checkpoint``),
logging (``logging``) and the ``--data`` sources (``datasets``).
"""

from jaxfollow.training.config import DEFAULTS, apply_overrides, load_config, save_config, with_defaults
from jaxfollow.training.optim import make_optimizer, make_schedule
from jaxfollow.training.loop import NonFiniteLossError, Pipeline, TrainResult, fit, run_training
from jaxfollow.training.task import Task
from jaxfollow.training.datasets import DataSplits, MotionPipeline, load_data, parse_data_specs
from jaxfollow.training.checkpoint import RunCheckpoints

__all__ = [
    "DEFAULTS",
    "apply_overrides",
    "load_config",
    "save_config",
    "with_defaults",
    "make_optimizer",
    "make_schedule",
    "fit",
    "run_training",
    "Task",
    "Pipeline",
    "TrainResult",
    "NonFiniteLossError",
    "DataSplits",
    "MotionPipeline",
    "load_data",
    "parse_data_specs",
    "RunCheckpoints",
]
