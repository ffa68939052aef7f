#!/usr/bin/env python
"""``jaxfollow evaluate follow`` from a clone (the command's help: ``python scripts/evaluate_follow.py --help``)."""

import sys

from jaxfollow.cli.evaluate_follow import main, env_overrides  # noqa: F401

if __name__ == "__main__":
    sys.exit(main())
