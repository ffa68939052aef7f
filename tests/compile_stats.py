"""Summarise a JAXFOLLOW_TEST_COMPILE_STATS folder (see tests/conftest.py): per test file, CPU seconds and the
share spent tracing, lowering and compiling with XLA.

    JAXFOLLOW_TEST_COMPILE_STATS=/tmp/stats make test && python -m tests.compile_stats /tmp/stats
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def summary(folder: str | Path) -> tuple[list[tuple[str, dict]], dict]:
    """Rows ``(file, {cpu_s, jaxpr_trace, jaxpr_to_mlir_module, backend_compile, n_backend_compile})`` by CPU, and the totals."""
    rows: dict[str, dict] = {}
    for f in sorted(Path(folder).glob("*.json")):
        for name, row in json.loads(f.read_text()).items():
            acc = rows.setdefault(name, {})
            for k, v in row.items():
                acc[k] = acc.get(k, 0) + v
    keys = ("cpu_s", "jaxpr_trace", "jaxpr_to_mlir_module", "backend_compile", "n_backend_compile")
    total = {k: sum(r.get(k, 0) for r in rows.values()) for k in keys}
    return sorted(rows.items(), key=lambda kv: -kv[1].get("cpu_s", 0)), total


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print(__doc__)
        return 2
    rows, total = summary(argv[0])
    print("| test file | CPU s | trace s | lower s | XLA compile s | compiles | compile share |")
    print("|---|---|---|---|---|---|---|")
    for name, r in rows + [("all", total)]:
        cpu = r.get("cpu_s", 0.0)
        comp = r.get("jaxpr_trace", 0) + r.get("jaxpr_to_mlir_module", 0) + r.get("backend_compile", 0)
        print(f"| {name} | {cpu:.1f} | {r.get('jaxpr_trace', 0):.1f} | {r.get('jaxpr_to_mlir_module', 0):.1f} | "
              f"{r.get('backend_compile', 0):.1f} | {int(r.get('n_backend_compile', 0))} | "
              f"{comp / cpu if cpu else 0:.0%} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
