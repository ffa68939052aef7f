"""The trained models the package ships (``jaxfollow/assets/models/<name>/``), found by name.

``jaxfollow.load_predictor("stpotr-small")``, ``load_predictor("dmmgan-small")`` and
``follow.load_policy("lbgp")`` read these folders; each holds what loading needs
(the config, the model frame, the inference weights of the best checkpoint, or the
policy's actor) and a ``MODEL_CARD.md`` (data, sources, licences, figures on
people of a source the same recipe never saw).  ``jaxfollow release`` builds them
from a main-job run (:mod:`jaxfollow.cli.release`).
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

__all__ = ["MODELS", "shipped_dir", "resolve", "names"]

#: name -> (kind, the main job's folder it is released from)
MODELS: dict[str, tuple[str, str]] = {
    "stpotr-small": ("predictor", "stpotr"),
    "dmmgan-small": ("predictor", "dmmgan"),
    "lbgp": ("policy", "lbgp"),
}


def shipped_dir(name: str) -> Path:
    """The package folder of shipped model ``name`` (it may not exist in a build without models)."""
    return Path(str(importlib.resources.files("jaxfollow") / "assets" / "models" / name))


def resolve(path_or_name, kind: str) -> Path:
    """``path_or_name`` as a folder: an existing folder, or else a shipped model's name of ``kind``
    (``"predictor"`` or ``"policy"``), is the folder to read; anything else comes back as a path (the
    caller's own check names it missing).

    Raises:
      ValueError: a shipped name whose files this install lacks.
    """
    p = Path(path_or_name)
    if p.is_dir() or str(path_or_name) not in MODELS or MODELS[str(path_or_name)][0] != kind:
        return p
    d = shipped_dir(str(path_or_name))
    if not d.is_dir():
        raise ValueError(f"shipped {kind} {str(path_or_name)!r} is not in this install ({d}); "
                         f"build it with `jaxfollow release --from runs/demo`")
    return d


def names(kind: str) -> list[str]:
    """The shipped models of ``kind`` (``"predictor"`` or ``"policy"``)."""
    return [n for n, (k, _) in MODELS.items() if k == kind]
