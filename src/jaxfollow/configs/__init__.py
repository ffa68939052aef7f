"""The configs that ship with the package (YAML files beside this module).

``configs/`` at the top of the repository is a link to this folder, so the
README's ``--config configs/stpotr.yaml`` works in a checkout, and
:func:`config_path` finds the same files in an installed wheel.
"""

from __future__ import annotations

from pathlib import Path

DIR = Path(__file__).resolve().parent


def names() -> list[str]:
    """The shipped config files, e.g. ``["demo.yaml", "dlow.yaml", ...]``."""
    return sorted(p.name for p in DIR.glob("*.yaml"))


def config_path(path: str | Path) -> Path:
    """Resolve a config path: an existing file as given, else a shipped config.

    ``"stpotr_small.yaml"``, ``"stpotr_small"`` and ``"configs/stpotr_small.yaml"``
    all resolve to the packaged file when no such file exists relative to the
    working directory.

    Raises:
      ValueError: neither a file nor the name of a shipped config.
    """
    p = Path(path)
    if p.is_file():
        return p
    name = p.name if p.suffix in (".yaml", ".yml") else p.name + ".yaml"
    shipped = DIR / name
    if shipped.is_file() and (len(p.parts) == 1 or p.parent.name == "configs"):
        return shipped
    raise ValueError(f"config file {p} does not exist (shipped configs: {', '.join(names())})")


__all__ = ["DIR", "config_path", "names"]
