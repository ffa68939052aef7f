"""The one registry of model families: ``config["model"]["name"]`` -> its :class:`~jaxfollow.training.task.Task`.

* ``"stpotr"`` — :class:`jaxfollow.models.stpotr.STPOTRTask` (thesis §2.3).
* ``"dmmgan"``, ``"mmgan"``, ``"hiponly"`` —
  :class:`jaxfollow.models.dmmgan.DMMGANTask` (thesis §2.2; the name is the variant).
* ``"dlow"`` — :class:`jaxfollow.models.dlow.DLowTask`, the adapted DLow
  baseline of Tables 2.1/2.2.

"""

from __future__ import annotations

import dataclasses
from typing import Callable

from jaxfollow.models.dlow import DLowTask
from jaxfollow.models.dmmgan import DMMGANTask
from jaxfollow.models.stpotr import STPOTRTask
from jaxfollow.training.task import Task

__all__ = ["FAMILIES", "Family", "TASKS", "build_task"]


@dataclasses.dataclass(frozen=True)
class Family:
    """One model family (a ``model.name``).

    Attributes:
      name: the ``model.name`` of its configs.
      label: its name in tables (``"DMMGAN"``, ``"Adapted DLow"``).
      task: the Task class it trains with (``"stpotr"``, ``"dmmgan"``, ``"dlow"``; variants of one
        class share its model keys and configs).
      config: the shipped thesis/paper-size config; ``small_config``: the shipped small one.
      diverse: draws N samples (Tables 2.1/2.2) rather than one prediction.
      thesis_ms: the thesis's inference duration, ms (Table 2.3), where it gives one.
    """

    name: str
    label: str
    task: str
    config: str
    small_config: str
    diverse: bool
    thesis_ms: float | None = None


#: The one registry of model families.  Adding one: its Task module, one :data:`_TASK_CLASSES`
#: entry when it brings a new Task class, one :class:`Family` here.
FAMILIES: dict[str, Family] = {f.name: f for f in (
    Family("stpotr", "STPOTR", "stpotr", "stpotr.yaml", "stpotr_small.yaml", diverse=False, thesis_ms=25.0),
    Family("dmmgan", "DMMGAN", "dmmgan", "dmmgan.yaml", "dmmgan_small.yaml", diverse=True, thesis_ms=100.0),
    Family("mmgan", "MMGAN", "dmmgan", "dmmgan.yaml", "dmmgan_small.yaml", diverse=True),
    Family("hiponly", "HipOnly", "dmmgan", "dmmgan.yaml", "dmmgan_small.yaml", diverse=True, thesis_ms=18.0),
    Family("dlow", "Adapted DLow", "dlow", "dlow.yaml", "dlow_small.yaml", diverse=True),
)}


#: Task class name -> class
_TASK_CLASSES = {"stpotr": STPOTRTask, "dmmgan": DMMGANTask, "dlow": DLowTask}


def _factory(task: str) -> Callable[[dict], Task]:
    def build(config: dict) -> Task:
        return _TASK_CLASSES[task](config)

    return build


#: model name -> factory(config) -> Task (from :data:`FAMILIES`)
TASKS: dict[str, Callable[[dict], Task]] = {name: _factory(f.task) for name, f in FAMILIES.items()}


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
