"""jaxfollow.eval.tables: the one markdown table writer."""

import numpy as np
import pytest

from jaxfollow.eval.tables import demote_headings, fmt, markdown_table, plus_minus, section


def test_default_cells_and_compact_separator():
    rows = [{"name": "a", "x": 0.12345, "n": 3, "tags": ["p", "q"]}, {"name": "b", "x": None}]
    assert markdown_table(rows, ["name", "x", "n", "tags"]) == (
        "| name | x | n | tags |\n|---|---|---|---|\n| a | 0.123 | 3 | p, q |\n| b |  |  |  |")


def test_headers_formats_missing_and_alignment():
    rows = [{"m": "cv", "ade": 1.23456, "ms": 7.0}, {"m": "zv", "ade": np.float32(0.5)}]
    out = markdown_table(rows, ["m", "ade", "ms"], headers={"ade": "ADE"}, formats={"ade": ".2f", "ms": lambda v: f"{v:.0f} ms"},
                         missing="—", align=["left", "right", "center"])
    assert out == "| m | ADE | ms |\n| --- | ---: | :---: |\n| cv | 1.23 | 7 ms |\n| zv | 0.50 | — |"


def test_bad_tables_are_named():
    with pytest.raises(ValueError, match="no columns"):
        markdown_table([{}], [])
    with pytest.raises(ValueError, match="2 alignments for 1 columns"):
        markdown_table([{}], ["a"], align=["left", "right"])
    with pytest.raises(ValueError, match="'up'"):
        markdown_table([{}], ["a"], align=["up"])


def test_helpers():
    assert fmt(2.0) == "2.000" and fmt(2.0, digits=1) == "2.0" and fmt((1, 2)) == "1, 2" and fmt("s") == "s"
    assert plus_minus(1.234, 0.0567) == "1.23 ± 0.06" and plus_minus(10.0, 2.25, ".1f") == "10.0 ± 2.2"
    assert section("T", "body") == "### T\n\nbody\n" and section("T", "b", level=1) == "# T\n\nb\n"
    assert demote_headings("# A\ntext\n## B") == "### A\ntext\n#### B"
