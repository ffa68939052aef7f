"""Evaluation jobs of the application layer: motion tables, follow-ahead suites, and the one table writer.

* :mod:`jaxfollow.eval.motion` — predictors against the baselines on test windows (thesis Tables 2.3/2.4).
* :mod:`jaxfollow.eval.follow` — policies over scenario suites and real paths (thesis Table 3.1, §3.2.4).
* :mod:`jaxfollow.eval.tables` — markdown tables from rows and columns, number formatting.

``jaxfollow evaluate motion``, ``jaxfollow evaluate follow`` and the demo
(``python -m jaxfollow.demo``) are thin command lines over these.
"""

from jaxfollow.eval import follow, motion, tables

__all__ = ["follow", "motion", "tables"]
