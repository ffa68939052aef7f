"""Motion predictors behind one training seam (:mod:`jaxfollow.models.task`).

The seam is :class:`Task` (its own optimisers, its select metric, its
inference item and sampling ``infer``); :class:`Preprocessor`
(:mod:`jaxfollow.models.preprocess`) is the world <-> model-frame map that
training and :func:`jaxfollow.predict` share.

``build_task(config)`` picks the model family by ``config["model"]["name"]``:

* ``"stpotr"`` — :class:`jaxfollow.models.stpotr.STPOTRTask` (thesis §2.3).
* ``"dmmgan"``, ``"mmgan"``, ``"hiponly"`` —
  :class:`jaxfollow.models.dmmgan.DMMGANTask` (thesis §2.2; the name is the variant).
* ``"dlow"`` — :class:`jaxfollow.models.dlow.DLowTask`, the adapted DLow
  baseline of Tables 2.1/2.2.
"""

from __future__ import annotations

from typing import Callable

from jaxfollow.models.preprocess import Preprocessor
from jaxfollow.models.task import Task, TrainState, check_n_samples, select_metric


def _stpotr(config: dict) -> Task:
    from jaxfollow.models.stpotr import STPOTRTask

    return STPOTRTask(config)


def _dmmgan(config: dict) -> Task:
    from jaxfollow.models.dmmgan import DMMGANTask

    return DMMGANTask(config)


def _dlow(config: dict) -> Task:
    from jaxfollow.models.dlow import DLowTask

    return DLowTask(config)


#: model name -> factory(config) -> Task
TASKS: dict[str, Callable[[dict], Task]] = {"stpotr": _stpotr, "dmmgan": _dmmgan, "mmgan": _dmmgan,
                                            "hiponly": _dmmgan, "dlow": _dlow}


def build_task(config: dict) -> Task:
    """The :class:`Task` for ``config["model"]["name"]``.

    Raises:
      ValueError: no ``model`` section, no name, or an unknown model name.
    """
    if not isinstance(config, dict) or not isinstance(config.get("model"), dict):
        raise ValueError("config must be a dict with a 'model' section")
    name = config["model"].get("name")
    if name is None:
        raise ValueError("config model section has no 'name' (e.g. name: stpotr)")
    if name not in TASKS:
        raise ValueError(f"unknown model name {name!r}; known: {sorted(TASKS)}")
    return TASKS[name](config)


__all__ = ["build_task", "TASKS", "Task", "TrainState", "Preprocessor", "select_metric", "check_n_samples"]
