"""The benchmarks' reference worlds are the same world as the JAX one (so their ratios compare like with like)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import world_throughput  # noqa: E402

from jaxfollow.follow import world  # noqa: E402

NOISELESS = world.EnvConfig(action="velocity", noise_pos=0.0, noise_heading=0.0, noise_vel=0.0)


def test_numpy_reference_world_matches_jax():
    assert world_throughput.check_same_world(NOISELESS, steps=12) < 1e-4


def test_numba_reference_world_matches_numpy():
    pytest.importorskip("numba")
    # float64 scalar form exact; the float32 lanes form to float32 rounding over 12 steps
    assert world_throughput.check_numba_world(NOISELESS, steps=12) < 1e-4
