"""Markdown tables: the one writer behind the demo report, the motion tables and the follow tables.

A table is a list of row dicts and the keys to show::

    markdown_table([{"method": "cv", "ade": 0.1234}], ["method", "ade"])
    # | method | ade |
    # |---|---|
    # | cv | 0.123 |

Cells are formatted by :func:`fmt` (floats to 3 decimals, lists joined with
commas), or per column by a format spec (``{"ade": ".2f"}``) or a function.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

#: Separator cell of each alignment (``None``: the compact ``---`` with no spaces around it).
_ALIGN = {"left": "---", "right": "---:", "center": ":---:"}


def fmt(value: Any, digits: int = 3) -> str:
    """One cell: a float with ``digits`` decimals, a list or tuple joined by ``", "``, anything else ``str``."""
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    if isinstance(value, (list, tuple)):
        return ", ".join(map(str, value))
    return str(value)


def plus_minus(mean: float, std: float, spec: str = ".2f") -> str:
    """``"mean ± std"`` with both numbers in the format ``spec`` (e.g. ``"1.52 ± 0.10"``)."""
    return f"{format(mean, spec)} ± {format(std, spec)}"


def markdown_table(
    rows: Sequence[Mapping[str, Any]],
    columns: Sequence[str],
    headers: Mapping[str, str] | None = None,
    formats: Mapping[str, str | Callable[[Any], str]] | None = None,
    missing: str = "",
    align: Sequence[str] | None = None,
) -> str:
    """A GitHub markdown table, one line per row, no trailing newline.

    Args:
      rows: the rows; a row without a column's key (or with ``None``) shows ``missing``.
      columns: the keys shown, in order.
      headers: header text per key (default: the key itself).
      formats: per key, a format spec for :func:`format` (``".2f"``) or a function value -> str;
        the other keys use :func:`fmt`.
      missing: the text of an absent value.
      align: per column ``"left"``, ``"right"`` or ``"center"``: a spaced separator row
        (``| --- | ---: |``); ``None``: the compact one (``|---|---|``).
    Raises:
      ValueError: no columns, ``align`` of another length than ``columns``, or an unknown alignment.
    """
    columns = list(columns)
    if not columns:
        raise ValueError("markdown_table: no columns")
    headers = headers or {}
    formats = formats or {}
    lines = ["| " + " | ".join(str(headers.get(c, c)) for c in columns) + " |"]
    if align is None:
        lines.append("|" + "---|" * len(columns))
    else:
        align = list(align)
        if len(align) != len(columns):
            raise ValueError(f"markdown_table: {len(align)} alignments for {len(columns)} columns")
        bad = [a for a in align if a not in _ALIGN]
        if bad:
            raise ValueError(f"markdown_table: unknown alignment {bad[0]!r} (one of {', '.join(_ALIGN)})")
        lines.append("| " + " | ".join(_ALIGN[a] for a in align) + " |")
    for row in rows:
        cells = []
        for c in columns:
            v = row.get(c)
            if v is None:
                cells.append(missing)
                continue
            f = formats.get(c)
            cells.append(fmt(v) if f is None else (f(v) if callable(f) else format(v, f)))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def section(title: str, body: str, level: int = 3) -> str:
    """``body`` under a markdown heading: ``"### title\\n\\nbody\\n"``."""
    return f"{'#' * level} {title}\n\n{body}\n"


def demote_headings(md: str, levels: int = 2) -> str:
    """Nest another file's markdown headings ``levels`` deeper (``# A`` -> ``### A``)."""
    return "\n".join("#" * levels + line if line.startswith("#") else line for line in md.splitlines())


__all__ = ["demote_headings", "fmt", "markdown_table", "plus_minus", "section"]
