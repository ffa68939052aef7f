"""The follow-ahead world one episode at a time: a plain Python loop over episodes of the numpy world.

What a straightforward per-episode simulator does: B calls of
:func:`benchmarks.reference_worlds.numpy_world.numpy_world` with a batch of one.
"""

from __future__ import annotations

import numpy as np

from .numpy_world import numpy_world


def python_loop_world(person, start, actions_fn, steps: int, cfg) -> np.ndarray:
    """Rewards ``(steps, B)`` of B episodes run one after the other (arguments as ``numpy_world``'s)."""
    out = [numpy_world(person[b:b + 1], start[b:b + 1], actions_fn, steps, cfg)[0] for b in range(person.shape[0])]
    return np.concatenate(out, 1)
