"""The one YAML reader and ``--set KEY=VALUE`` override parser of the package.

* :func:`read_yaml` reads a YAML file (or the name of a shipped config,
  :func:`jaxfollow.configs.config_path`) into a ``dict``.  A file may start
  from another one: ``base: stpotr.yaml`` (a path relative to the file, or a
  shipped name) is read first and the file's own keys are deep-merged over
  it (mappings merge key by key; any other value replaces the base's).
* :func:`parse_override` turns ``"a.b=c"`` into ``(["a", "b"], value)``, the
  value read as YAML (``1e-4`` -> float, ``true`` -> bool, ``[1, 2]`` -> list,
  ``null`` -> ``None``).
* :func:`apply_overrides` applies overrides to a copy of a nested dict and
  rejects a key the dict does not have, naming the keys at that level.
* :func:`save_config` writes a resolved config (a run folder's ``config.yaml``).

This module is the lowest layer: it imports nothing from ``jaxfollow`` but
:mod:`jaxfollow.configs`.
"""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

from jaxfollow.configs import config_path

__all__ = ["BASE_KEY", "read_yaml", "save_config", "to_plain", "deep_merge", "parse_override", "parse_value", "apply_overrides"]

#: The key naming the YAML a file is a delta on.
BASE_KEY = "base"

_FLOAT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)")


def deep_merge(base: Mapping, extra: Mapping) -> dict:
    """A copy of ``base`` with ``extra`` merged over it (nested mappings key by key)."""
    out = copy.deepcopy(dict(base))
    for k, v in extra.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _resolve(path: str | Path, relative_to: Path | None) -> Path:
    if relative_to is not None:
        q = relative_to / path
        if q.is_file():
            return q
    return config_path(path)


def read_yaml(path: str | Path, *, resolve_base: bool = True, _seen: tuple = (), _relative_to: Path | None = None) -> dict:
    """Read a YAML mapping from a file or shipped config name, following ``base:``.

    Args:
      path: a YAML file, or a shipped config name (``"stpotr_small"``,
        ``"stpotr_small.yaml"``, ``"configs/stpotr_small.yaml"``).
      resolve_base: merge the file over the file its ``base:`` key names
        (``False``: the file's keys as written, ``base`` included).
    Returns:
      the mapping (an empty file gives ``{}``).
    Raises:
      ValueError: no such file or shipped config, invalid YAML, not a mapping,
        or a ``base:`` chain that comes back to a file already read.
    """
    p = _resolve(path, _relative_to)
    try:
        raw = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"config file {p} is not valid YAML: {e}") from None
    except OSError as e:
        raise ValueError(f"config file {p} cannot be read: {e}") from None
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ValueError(f"config file {p} must hold a mapping, got {type(raw).__name__}")
    if not resolve_base or BASE_KEY not in raw:
        return raw
    base = raw.pop(BASE_KEY)
    if not isinstance(base, str) or not base:
        raise ValueError(f"config file {p}: {BASE_KEY}: must name a YAML file, got {base!r}")
    key = p.resolve()
    if key in _seen:
        raise ValueError(f"config file {p}: {BASE_KEY}: chain loops ({' -> '.join(map(str, _seen + (key,)))})")
    parent = read_yaml(base, _seen=_seen + (key,), _relative_to=p.parent)
    return deep_merge(parent, raw)


def parse_value(text: str) -> Any:
    """A YAML scalar or collection from text, with ``1e-4`` (no dot) read as a float."""
    try:
        parsed = yaml.safe_load(text) if text.strip() else ""
    except yaml.YAMLError as e:
        raise ValueError(f"value {text!r} is not valid YAML: {e}") from None
    if isinstance(parsed, str) and _FLOAT.fullmatch(parsed.strip()):
        parsed = float(parsed)  # PyYAML (YAML 1.1) reads 1e-4 without a dot as a string
    return parsed


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"train.batch_size=32"`` -> (``["train", "batch_size"]``, ``32``).

    Raises:
      ValueError: no ``=``, an empty key part, or a value that is not YAML.
    """
    if "=" not in text:
        raise ValueError(f"override {text!r} is not of the form key.sub=value")
    key, value = text.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ValueError(f"override {text!r} has an empty key")
    try:
        parsed = parse_value(value)
    except ValueError as e:
        raise ValueError(f"override {text!r}: {e}") from None
    return key.split("."), parsed


def apply_overrides(config: Mapping, overrides: Iterable[str], *, open_keys: Iterable[str] = ()) -> dict:
    """Apply ``key.sub=value`` overrides to a copy of ``config``.

    Args:
      config: nested dict; only keys it already has may be set.
      overrides: strings ``"key.sub=value"``.
      open_keys: dotted sections whose keys are free (a new key may be added
        there, e.g. a mapping whose keys are data names).
    Raises:
      ValueError: malformed override, or a key the config does not have
        (the message lists the keys that exist at that level).
    """
    out = copy.deepcopy(dict(config))
    free = set(open_keys)
    for text in overrides or ():
        path, value = parse_override(text)
        node = out
        for i, part in enumerate(path):
            if not isinstance(node, dict):
                raise ValueError(f"override {text!r}: {'.'.join(path[:i])} is a value, not a section")
            if part not in node and ".".join(path[:i]) not in free:
                where = ".".join(path[:i]) or "the top level"
                known = ", ".join(sorted(map(str, node))) or "(none)"
                raise ValueError(
                    f"override {text!r}: unknown config key {'.'.join(path[: i + 1])!r}; keys at {where}: {known}"
                )
            if i == len(path) - 1:
                if isinstance(node.get(part), dict) and not isinstance(value, dict):
                    raise ValueError(
                        f"override {text!r}: {'.'.join(path)} is a section; set one of its keys "
                        f"({', '.join(sorted(map(str, node[part])))})"
                    )
                node[part] = value
            else:
                node = node.setdefault(part, {})
    return out


def save_config(config: Mapping, path: str | Path) -> Path:
    """Write ``config`` as YAML (atomically: temp file then rename)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(yaml.safe_dump(to_plain(config), sort_keys=False))
    tmp.replace(p)
    return p


def to_plain(obj: Any) -> Any:
    """Nested mappings/sequences of numpy scalars -> plain Python for YAML/JSON."""
    if isinstance(obj, Mapping):
        return {str(k): to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_plain(v) for v in obj]
    if hasattr(obj, "item") and callable(obj.item):
        try:
            return obj.item()
        except (ValueError, TypeError):
            pass
    return obj
