"""jaxfollow: batched JAX/Flax human motion prediction and follow-ahead planning.

Public API (DESIGN.md): ``data``, ``metrics``, ``follow`` subpackages, and
``predict`` / ``load_predictor`` for trained motion predictors.
"""

__version__ = "0.1.0"
