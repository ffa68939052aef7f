"""The `jaxfollow` command: its help names every subcommand, suite, policy and model family, and it dispatches
to the subcommands' own parsers (their options; unknown names exit 2).  `jaxfollow predict` end to end is in
test_predict.py (it needs a trained model)."""

from __future__ import annotations

import pytest

from jaxfollow.cli import COMMANDS, main


def test_help_lists_subcommands_and_names(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for word in ("demo", "train stpotr|dmmgan|lbgp", "evaluate motion|follow", "predict", "bench", "latency",
                 "table3_1", "bandai1_walks", "hc", "stpotr-guarded", "dmmgan"):
        assert word in out
    assert main([]) == 0


def test_groups_and_unknown_names(capsys):
    assert main(["train"]) == 2 and "stpotr" in capsys.readouterr().out
    assert main(["train", "nope"]) == 2 and "unknown train target 'nope'" in capsys.readouterr().err
    assert main(["fly"]) == 2 and "unknown command 'fly'" in capsys.readouterr().err


@pytest.mark.parametrize("argv,word", [(["train", "lbgp"], "--no-curriculum"), (["evaluate", "follow"], "--faults"),
                                       (["evaluate", "motion"], "--split"), (["predict"], "--skeleton"),
                                       (["train", "stpotr"], "--steps"), (["build-corpus"], "--dtype")])
def test_subcommand_help_is_its_own_parser(argv, word, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv + ["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert word in out and f"usage: jaxfollow {' '.join(argv)}" in out


def test_every_command_module_imports():
    import importlib

    for entry in COMMANDS.values():
        for module, _ in (entry.values() if isinstance(entry, dict) else [entry]):
            assert hasattr(importlib.import_module(module), "main")
