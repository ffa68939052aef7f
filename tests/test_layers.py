"""The package's layers (docs/DESIGN.md "Layers"): imports go downward only, no import circles.

Read from the source alone (every ``import`` / ``from ... import`` in a
module, inside functions too), so a lazy import cannot hide an upward edge.
"""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

#: Rank of each part: a module may import only parts of equal or lower rank.
#: Within ``follow`` the sub-packages have their own order (FOLLOW_RANK).
RANK = {
    "skeleton": 0, "data": 0, "metrics": 0, "config": 0, "configs": 0, "shipped": 0, "jobs": 0,
    "training": 1,
    "models": 2,
    "predictor": 3, "export": 3,
    "follow": 4,
    "rl": 5,
    "viz": 6, "eval": 6, "rosbag": 6,
    "demo": 7,
    "cli": 8,
    "benchmarks": 9,
}
FOLLOW_RANK = {"clock": 0, "geometry": 0, "fastmath": 0, "world": 1, "planner": 1, "scenarios": 2, "policies": 3,
               "episodes": 4, "live": 4}


def _modules() -> dict[str, Path]:
    out = {}
    for f in (SRC / "jaxfollow").rglob("*.py"):
        parts = list(f.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def _imports(name: str, f: Path, mods: set) -> set:
    pkg = name if f.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(f.read_text())):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        for n in names:
            while n and n not in mods:
                n = n.rpartition(".")[0]
            # a sub-module taking a name from its own package's face is not an edge
            if n and n != name and not name.startswith(n + "."):
                found.add(n)
    return found


def _graph() -> dict[str, set]:
    mods = _modules()
    return {m: _imports(m, f, set(mods)) for m, f in mods.items()}


def _rank(module: str) -> tuple:
    parts = module.split(".")[1:]
    if not parts:
        return (-1,)
    top = RANK[parts[0]]
    if parts[0] == "follow" and len(parts) > 1:
        return (top, FOLLOW_RANK[parts[1]])
    return (top, -1) if parts[0] == "follow" else (top,)


def _cycles(graph: dict) -> list:
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_every_part_has_a_rank():
    tops = {m.split(".")[1] for m in _modules() if m.count(".") >= 1}
    assert tops <= set(RANK), f"parts without a layer: {sorted(tops - set(RANK))}"
    subs = {m.split(".")[2] for m in _modules() if m.startswith("jaxfollow.follow.")}
    assert subs <= set(FOLLOW_RANK), f"follow sub-packages without a layer: {sorted(subs - set(FOLLOW_RANK))}"


def test_no_import_circles():
    assert _cycles(_graph()) == []


def test_imports_go_downward():
    bad = []
    for m, deps in _graph().items():
        for d in deps:
            if d == "jaxfollow" or m == "jaxfollow":
                continue  # the package's face (lazy public API)
            # a package's face may import its own sub-modules
            if d.startswith(m + "."):
                continue
            if _rank(d) > _rank(m):
                bad.append(f"{m} -> {d}")
    assert bad == [], "upward imports:\n" + "\n".join(sorted(bad))


def test_checker_finds_a_circle_and_an_upward_edge():
    """The checks themselves, on a hand-made graph: a <-> b is a circle; a rank-1 module importing rank 2 is upward."""
    assert _cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []
    assert _rank("jaxfollow.training.loop") < _rank("jaxfollow.models.stpotr")
    assert _rank("jaxfollow.follow.world.env") < _rank("jaxfollow.follow.policies.hc")
    with pytest.raises(KeyError):
        _rank("jaxfollow.nowhere.x")
