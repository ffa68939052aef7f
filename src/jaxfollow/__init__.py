"""jaxfollow: batched JAX/Flax human motion prediction and follow-ahead planning.

Public API (DESIGN.md): ``data``, ``metrics``, ``follow`` subpackages, and
``predict`` / ``load_predictor`` for trained motion predictors.
"""

__version__ = "0.1.0"


def __getattr__(name):
    # Lazy: importing jaxfollow stays light; predict/load_predictor pull in jax and the models.
    if name in ("predict", "load_predictor", "Predictor"):
        import importlib

        mod = importlib.import_module("jaxfollow.predictor")
        for n in ("predict", "load_predictor", "Predictor"):
            globals()[n] = getattr(mod, n)
        return globals()[name]
    raise AttributeError(f"module 'jaxfollow' has no attribute {name!r}")
