"""The ``jaxfollow`` command: one entry point for the main job, training, evaluation and prediction.

    jaxfollow demo [--stage S] [--set k=v]          the main job (python -m jaxfollow.demo)
    jaxfollow train stpotr|dmmgan|lbgp [...]        train a model or a policy (resumes in --out)
    jaxfollow evaluate motion|follow [...]          the motion tables / the follow-ahead tables
    jaxfollow predict CLIP.bvh|BODY.npz --model M   one prediction written as JSON or npz
    jaxfollow build-corpus IN_DIR OUT.npz           a folder of BVH files as one corpus file
    jaxfollow replay IN_BAG --out OUT_BAG           a ROS 2 bag through a predictor and a follower (MCAP out)
    jaxfollow export MODEL --out FILE.onnx          a predictor as an ONNX graph (onnxruntime)
    jaxfollow release --from runs/demo              the shipped models (jaxfollow.shipped) from a run
    jaxfollow bench [--readme README.md]            every speed figure in one run -> runs/bench/ (jaxfollow.benchmarks)
    jaxfollow throughput | latency [...]            the world throughput / the latency suite alone

Every subcommand takes ``--help``.  The flags are shared: ``--config NAME|PATH``
(a bare name is looked up in the package's configs), ``--set key=value``
(repeatable), ``--out DIR`` and, for policies, ``--policy NAME[=PATH]``.
Each subcommand is a module of this package with a ``main(argv)``; the
scripts in a clone's ``scripts/`` call the same functions.
"""

from __future__ import annotations

import importlib
import sys

__all__ = ["main", "COMMANDS"]

#: subcommand -> (module, one-line description); a dict value is a group of sub-subcommands.
COMMANDS: dict = {
    "demo": ("jaxfollow.demo", "the main job: train and evaluate everything on the carried data -> runs/demo/"),
    "train": {
        "stpotr": ("jaxfollow.cli.train_stpotr", "train STPOTR (thesis §2.3)"),
        "dmmgan": ("jaxfollow.cli.train_dmmgan", "train DMMGAN / MMGAN / HipOnly / adapted DLow (§2.2)"),
        "lbgp": ("jaxfollow.cli.train_lbgp", "train LBGP / E2E / APG follow-ahead policies (§3.2)"),
    },
    "evaluate": {
        "motion": ("jaxfollow.cli.evaluate_motion", "motion tables (Tables 2.1-2.4 form) against the baselines"),
        "follow": ("jaxfollow.cli.evaluate_follow", "follow-ahead tables (Tables 3.1-3.5 form), clean and faulted"),
    },
    "predict": ("jaxfollow.cli.predict", "predict the next 2 s of a BVH clip or a skeleton file"),
    "build-corpus": ("jaxfollow.cli.build_corpus", "convert a folder of BVH files into one corpus file"),
    "replay": ("jaxfollow.cli.replay", "replay a ROS 2 bag (skeletons + odometry) through a predictor and a follower"),
    "export": ("jaxfollow.cli.export", "write a predictor as an ONNX graph for onnxruntime (jaxfollow.export)"),
    "release": ("jaxfollow.cli.release", "copy a main-job run's models into the package (shipped models)"),
    "bench": ("jaxfollow.benchmarks.suite", "every speed figure in one run, with its ratios to this machine's limits -> runs/bench/"),
    "throughput": ("jaxfollow.benchmarks.world_throughput", "world and optimiser throughput (jaxfollow.benchmarks.world_throughput)"),
    "latency": ("jaxfollow.benchmarks.latency", "the latency suite: models, optimiser, control step, training (jaxfollow.benchmarks.latency)"),
}


def _names() -> str:
    """The suites, policies and model families by name (for ``--help``)."""
    from jaxfollow import shipped
    from jaxfollow.follow.policies import BUILTIN
    from jaxfollow.follow.scenarios import SUITES
    from jaxfollow.models import TASKS

    return ("suites: " + ", ".join(SUITES) + "\n"
            "policies: " + ", ".join(BUILTIN) + ", a trained LBGP/E2E folder, or <model>[-beside|-variable]"
            "[-worst][-guarded]:<folder> (e.g. stpotr-guarded:runs/demo/stpotr)\n"
            "model families: " + ", ".join(TASKS) + "\n"
            "shipped models: " + ", ".join(shipped.MODELS) + " (load_predictor(NAME), follow.load_policy(NAME))")


def _usage(group: dict | None = None, prefix: str = "jaxfollow") -> str:
    table = COMMANDS if group is None else group
    lines = [f"usage: {prefix} <command> [options]", "", "commands:"]
    for name, entry in table.items():
        if isinstance(entry, dict):
            lines.append(f"  {name} {'|'.join(entry)}")
            lines += [f"      {sub:8s} {desc}" for sub, (_, desc) in entry.items()]
        else:
            lines.append(f"  {name:14s} {entry[1]}")
    if group is None:
        lines += ["", _names(), "", f"`{prefix} <command> --help` for a command's options."]
    return "\n".join(lines)


def main(argv=None) -> int:
    """Run ``jaxfollow <command> [<sub>] [options]``; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    name, rest = argv[0], argv[1:]
    entry = COMMANDS.get(name)
    prog = f"jaxfollow {name}"
    if isinstance(entry, dict):
        if not rest or rest[0] in ("-h", "--help"):
            print(_usage(entry, prog))
            return 0 if rest else 2
        sub, rest = rest[0], rest[1:]
        if sub not in entry:
            print(f"error: unknown {name} target {sub!r}; choose one of {', '.join(entry)}", file=sys.stderr)
            return 2
        entry, prog = entry[sub], f"{prog} {sub}"
    if entry is None:
        print(f"error: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module = importlib.import_module(entry[0])
    old = sys.argv[0]
    sys.argv[0] = prog  # argparse's usage line names the command as typed
    try:
        rc = module.main(rest)
    finally:
        sys.argv[0] = old
    return rc if isinstance(rc, int) else 0  # the latency suite returns its results


if __name__ == "__main__":
    sys.exit(main())
