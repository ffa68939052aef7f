#!/usr/bin/env python
"""``jaxfollow evaluate motion`` from a clone (the command's help: ``python scripts/evaluate_motion.py --help``)."""

import sys

from jaxfollow.cli.evaluate_motion import main, data_overrides, parse_checkpoint, parse_model  # noqa: F401

if __name__ == "__main__":
    sys.exit(main())
