"""Packaging: every dependency's pin in constraints.txt (what make installs, the versions the suite passed with)
lies inside pyproject.toml's range, and every dependency has one; the licence file is there."""

from __future__ import annotations

import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]


def _pins() -> dict[str, Version]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"constraints.txt: {line!r} is not NAME==VERSION"
            pins[canonicalize_name(name)] = Version(version)
    return pins


def test_every_dependency_is_pinned_inside_its_range():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = [Requirement(r) for r in project["dependencies"] + project["optional-dependencies"]["dev"]]
    pins = _pins()
    for r in reqs:
        name = canonicalize_name(r.name)
        assert name in pins, f"{r.name} has no pin in constraints.txt"
        assert r.specifier.contains(pins[name], prereleases=True), f"{r.name}=={pins[name]} is outside {r.specifier}"


def test_licence_file_and_declared_licence():
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]


def test_shipped_model_files_stay_small():
    """The shipped models (jaxfollow release writes their data files at about 1 MB) keep every file under
    2 MB and all of them within the 20 MB the package allows."""
    files = [f for f in (ROOT / "src" / "jaxfollow" / "assets" / "models").rglob("*") if f.is_file()]
    assert files and max(f.stat().st_size for f in files) < 2_000_000
    assert sum(f.stat().st_size for f in files) < 20_000_000
