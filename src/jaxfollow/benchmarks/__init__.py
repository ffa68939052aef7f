"""Speed benchmarks of jaxfollow (not run in CI).

* :mod:`benchmarks.harness`: the shared timer (warm-up, ``block_until_ready``,
  percentiles, compile and first-call time), machine and version metadata, one
  JSON schema for results and a markdown table;
* :mod:`benchmarks.world_throughput`: env-steps/s of the follow-ahead world
  against the number of parallel episodes, with the reference worlds of
  :mod:`benchmarks.reference_worlds`;
* :mod:`benchmarks.planner_speed`: plans/s of the trajectory optimiser, batched two ways.

Run as modules from the repository root, e.g. ``python -m jaxfollow.benchmarks.world_throughput --quick``.
Importing this package imports no jax (``--host-devices`` sets ``XLA_FLAGS`` before jax starts).
"""
