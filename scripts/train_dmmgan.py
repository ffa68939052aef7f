#!/usr/bin/env python
"""``jaxfollow train dmmgan`` from a clone (the command's help: ``python scripts/train_dmmgan.py --help``)."""

import sys

from jaxfollow.cli.train_dmmgan import main, FAMILIES, variant_overrides  # noqa: F401

if __name__ == "__main__":
    sys.exit(main())
