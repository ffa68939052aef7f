#!/usr/bin/env python
"""``jaxfollow build corpus`` from a clone (the command's help: ``python scripts/build_corpus.py --help``)."""

import sys

from jaxfollow.cli.build_corpus import main  # noqa: F401

if __name__ == "__main__":
    sys.exit(main())
