#!/usr/bin/env python
"""Train STPOTR (thesis §2.3) with the shared training loop.

    jaxfollow train stpotr --config configs/stpotr_small.yaml --data synthetic,cmu \\
        --steps 3000 --out runs/demo/stpotr --set train.batch_size=32 --set optim.lr=3e-4

    # paper size on Human3.6M (S1 S5 S6 S7 S8 train, S9 S11 test):
    jaxfollow train stpotr --config configs/stpotr.yaml --data h36m:/data/h36m_positions.npz \\
        --out runs/h36m/stpotr

Rerunning the same command after an interruption resumes from the latest
checkpoint in --out.  Data sources: synthetic | synthetic:N | cmu |
h36m:PATH | bvh:DIR, combined with commas or by repeating --data.
"""

from __future__ import annotations

import argparse
import sys


def add_training_args(ap: argparse.ArgumentParser, set_example: str) -> None:
    """The flags every motion-model training command shares: ``--data``, ``--steps``, ``--out``, ``--set``
    (``set_example`` shown in its help) and ``--no-progress``."""
    ap.add_argument("--data", action="append", default=None, help="data sources (default: synthetic); repeatable")
    ap.add_argument("--steps", type=int, default=None, help="total training steps (default: train.steps)")
    ap.add_argument("--out", required=True, help="run directory (checkpoints, logs)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help=f"override a config key, e.g. --set {set_example} (repeatable)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", required=True, help="YAML config (configs/stpotr.yaml or configs/stpotr_small.yaml)")
    add_training_args(ap, "train.batch_size=32")
    args = ap.parse_args(argv)

    from jaxfollow.models import train
    from jaxfollow.training import run_training

    return run_training(train, args.config, args.overrides, args.data or ["synthetic"], args.out, steps=args.steps,
                        progress=not args.no_progress)


if __name__ == "__main__":
    sys.exit(main())
