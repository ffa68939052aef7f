"""Re-implementations of the follow-ahead world (velocity mode, noiseless) that the JAX world is compared with.

* :mod:`.python_loop`: one episode at a time (:func:`python_loop_world`);
* :mod:`.numpy_world`: numpy, batched over episodes (:func:`numpy_world`),
  and the benchmark's action :func:`numpy_policy`;
* :mod:`.numba_world`: compiled by numba over all cores, a float64 loop per
  episode (``run``) and a float32 vectorised form (``run_lanes``); numba is
  optional (the ``bench`` extra), ``numba_world.available()`` says whether it is installed.

All take the person's states ``(B, T+1, 5)`` and the robot's relative starts
``(B, 3)`` of ``follow.scenarios`` and a ``world.EnvConfig``.
"""

from . import numba_world
from .numpy_world import numpy_policy, numpy_world, obs_vector
from .python_loop import python_loop_world

__all__ = ["numba_world", "numpy_policy", "numpy_world", "obs_vector", "python_loop_world"]
