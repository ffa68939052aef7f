#!/usr/bin/env python
"""Train DMMGAN, MMGAN, HipOnly (thesis §2.2) or the adapted DLow baseline with the shared training loop.

    jaxfollow train dmmgan --variant dmmgan --config configs/dmmgan_small.yaml --data synthetic,cmu \\
        --steps 2000 --out runs/demo/dmmgan
    jaxfollow train dmmgan --variant mmgan --config dmmgan_small --out runs/demo/mmgan
    jaxfollow train dmmgan --variant dlow --config dlow_small --out runs/demo/dlow

``--variant`` becomes ``model.name``; the default ``--config`` is the thesis
size of its family (``configs/dmmgan.yaml`` for dmmgan | mmgan | hiponly,
``configs/dlow.yaml`` for dlow), both with N = 10 samples
(``--set model.n_samples=K`` for another N).  Without ``--variant`` the
config's ``model.name`` is trained.  Checkpoints, resume (rerun the same
command), data sources, sharding, logs, progress and the summary line are
those of ``jaxfollow train stpotr`` (``models.train``); the run goes
through :func:`jaxfollow.models.train_diverse`, which gives the
DMMGAN task the training statistics (its joint loss is in metres).
``--base RUN`` (an STPOTR run folder or ``stpotr-small``): the DMMGAN
variants' generators refine that model's prediction, in its model frame
(``model.base``)::

    jaxfollow train dmmgan --config dmmgan_small --base runs/demo/stpotr --out runs/dmmgan_on_stpotr
"""

from __future__ import annotations

import argparse
import sys

from jaxfollow.cli.train_stpotr import add_training_args
from jaxfollow.models.registry import FAMILIES as _REGISTRY

#: variant -> (its Task family, the family's thesis-size config), the diverse families of the registry
FAMILIES = {name: (f.task, f.config.removesuffix(".yaml")) for name, f in _REGISTRY.items() if f.diverse}


def variant_overrides(variant: str | None, config: str | None, overrides: list[str]) -> tuple[str, list[str]]:
    """The config to read and its overrides for ``--variant``/``--config``/``--set``.

    Raises:
      ValueError: the variant is not of the config's model family, or
        ``--set model.name=...`` disagrees with ``--variant``.
    """
    from jaxfollow.training import load_config

    if config is None:
        config = FAMILIES[variant or "dmmgan"][1]
    name = load_config(config).get("model", {}).get("name")
    if name not in FAMILIES:
        raise ValueError(f"config {config} has model.name {name!r}; this script trains {sorted(FAMILIES)}")
    if variant is None:
        return config, list(overrides)
    if FAMILIES[variant][0] != FAMILIES[name][0]:
        raise ValueError(f"--variant {variant} needs a {FAMILIES[variant][0]} config "
                         f"(e.g. configs/{FAMILIES[variant][1]}.yaml); {config} is a {FAMILIES[name][0]} config")
    named = [o.split("=", 1)[1].strip() for o in overrides if o.split("=", 1)[0].strip() == "model.name"]
    if any(n != variant for n in named):
        raise ValueError(f"--variant {variant} disagrees with --set model.name={named[-1]}")
    return config, [f"model.name={variant}", *overrides]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variant", choices=sorted(FAMILIES), default=None,
                    help="model.name to train (default: the config's)")
    ap.add_argument("--config", default=None,
                    help="YAML config or a shipped name (default: dmmgan, or dlow for --variant dlow)")
    ap.add_argument("--base", default=None,
                    help="an STPOTR run folder (or shipped name) whose prediction the generators refine")
    add_training_args(ap, "model.n_samples=5")
    args = ap.parse_args(argv)

    try:
        config, overrides = variant_overrides(args.variant, args.config, args.overrides)
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    import functools

    from jaxfollow.models import train_diverse
    from jaxfollow.training import run_training

    train_fn = train_diverse if args.base is None else functools.partial(train_diverse, base=args.base)
    return run_training(train_fn, config, overrides, args.data or ["synthetic"], args.out, steps=args.steps,
                        progress=not args.no_progress)

if __name__ == "__main__":
    sys.exit(main())
