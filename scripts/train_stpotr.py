#!/usr/bin/env python
"""``jaxfollow train stpotr`` from a clone (the command's help: ``python scripts/train_stpotr.py --help``)."""

import sys

from jaxfollow.cli.train_stpotr import main  # noqa: F401

if __name__ == "__main__":
    sys.exit(main())
