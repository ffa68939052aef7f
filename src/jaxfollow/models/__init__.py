"""Motion predictors behind one training seam (:mod:`jaxfollow.training.task`).

The seam is :class:`Task` (its own optimisers, its select metric, its
inference item and sampling ``infer``); :class:`Preprocessor`
(:mod:`jaxfollow.training.preprocess`) is the world <-> model-frame map that
training and :func:`jaxfollow.predict` share.  :func:`build_task` picks the
family by ``config["model"]["name"]`` (:mod:`jaxfollow.models.registry`, the
one registry of families); :func:`train` trains one from its config on clips.
"""

from __future__ import annotations

from jaxfollow.models.registry import FAMILIES, TASKS, Family, build_task
from jaxfollow.models.trainer import train, train_diverse, training_norm
from jaxfollow.training.preprocess import Preprocessor
from jaxfollow.training.task import Task, TrainState, check_n_samples, select_metric

__all__ = ["FAMILIES", "Family", "build_task", "train", "train_diverse", "training_norm", "TASKS", "Task", "TrainState", "Preprocessor",
           "select_metric", "check_n_samples"]
