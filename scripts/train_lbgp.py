#!/usr/bin/env python
"""``jaxfollow train lbgp`` from a clone (the command's help: ``python scripts/train_lbgp.py --help``)."""

import sys

from jaxfollow.cli.train_lbgp import main  # noqa: F401

if __name__ == "__main__":
    sys.exit(main())
