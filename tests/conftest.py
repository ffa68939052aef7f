"""Shared test fixtures: where ../shared/data is (team machines and CI only), tiny motions."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]

# LLVM's optimisation passes dominate XLA:CPU compile time, and the suite compiles far more than it runs (tiny
# models, a few steps): compile everything at backend optimisation level 0, set here before any test imports jax
# and inherited by the xdist workers and the subprocesses tests start.  The slowest files ran 20-30 % faster
# (measured A/B on test_stpotr, test_dmmgan_parts, test_rl_train).  JAXFOLLOW_TEST_XLA_OPT=1 keeps XLA's default.
_FAST_COMPILE_FLAG = "--xla_backend_optimization_level=0"
if not os.environ.get("JAXFOLLOW_TEST_XLA_OPT") and _FAST_COMPILE_FLAG not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _FAST_COMPILE_FLAG).strip()


def shared_data_dir() -> Path | None:
    """``../shared/data`` beside the checkout (or ``$JAXFOLLOW_SHARED/data``), if present."""
    env = os.environ.get("JAXFOLLOW_SHARED")
    candidates = [Path(env) / "data"] if env else []
    candidates.append(REPO.parent / "shared" / "data")
    for c in candidates:
        if c.is_dir():
            return c
    return None


@pytest.fixture
def shared_data() -> Path:
    d = shared_data_dir()
    if d is None:
        pytest.skip("../shared/data is not on this machine")
    return d


def standing_pose() -> np.ndarray:
    """A plausible 17-joint standing pose (17, 3), metres, facing +x, hip at 1 m."""
    from jaxfollow import skeleton as sk

    p = np.zeros((sk.NUM_JOINTS, 3), np.float32)
    p[sk.HIP] = (0, 0, 1.0)
    p[sk.RIGHT_HIP] = (0, -0.12, 1.0)
    p[sk.RIGHT_KNEE] = (0, -0.12, 0.55)
    p[sk.RIGHT_FOOT] = (0, -0.12, 0.08)
    p[sk.LEFT_HIP] = (0, 0.12, 1.0)
    p[sk.LEFT_KNEE] = (0, 0.12, 0.55)
    p[sk.LEFT_FOOT] = (0, 0.12, 0.08)
    p[sk.SPINE] = (0, 0, 1.23)
    p[sk.THORAX] = (0, 0, 1.47)
    p[sk.NECK] = (0.05, 0, 1.57)
    p[sk.HEAD] = (0, 0, 1.70)
    p[sk.LEFT_SHOULDER] = (0, 0.18, 1.45)
    p[sk.LEFT_ELBOW] = (0, 0.2, 1.17)
    p[sk.LEFT_WRIST] = (0, 0.2, 0.92)
    p[sk.RIGHT_SHOULDER] = (0, -0.18, 1.45)
    p[sk.RIGHT_ELBOW] = (0, -0.2, 1.17)
    p[sk.RIGHT_WRIST] = (0, -0.2, 0.92)
    return p


def walking_joints(frames: int = 60, speed: float = 1.0, fps: float = 10.0) -> np.ndarray:
    """The standing pose translated along +x at ``speed`` m/s, arms swinging a little: (T, 17, 3)."""
    from jaxfollow import skeleton as sk

    base = standing_pose()
    t = np.arange(frames) / fps
    j = np.repeat(base[None], frames, 0).copy()
    j[..., 0] += speed * t[:, None]
    swing = 0.1 * np.sin(2 * np.pi * t)
    j[:, sk.LEFT_WRIST, 0] += swing
    j[:, sk.RIGHT_WRIST, 0] -= swing
    return j.astype(np.float32)



_CACHE_ENV = "JAXFOLLOW_TEST_XLA_CACHE"


def pytest_configure(config):
    """One JAX persistent compilation cache per test run, shared by the xdist workers.

    Many tests build the same jitted computation afresh (a new trainer, a new closure, the same
    tiny model in two files): with the cache the second build loads the executable instead of
    compiling it again.  The main process makes a fresh folder before xdist starts its workers,
    which inherit it through ``$JAXFOLLOW_TEST_XLA_CACHE``; no run reads a cache left by another,
    and the main process removes the folder at the end.  ``JAXFOLLOW_TEST_NO_XLA_CACHE=1`` turns it off
    (every test compiles afresh, as a test run did before).
    """
    import tempfile

    import jax

    if os.environ.get("JAXFOLLOW_TEST_NO_XLA_CACHE"):
        return
    if "PYTEST_XDIST_WORKER" not in os.environ:
        folder = tempfile.mkdtemp(prefix="jaxfollow-test-xla-cache-")
        os.environ[_CACHE_ENV] = folder
        config._jaxfollow_cache_dir = folder
    folder = os.environ[_CACHE_ENV]
    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def pytest_unconfigure(config):
    import shutil

    folder = getattr(config, "_jaxfollow_cache_dir", None)
    if folder:
        shutil.rmtree(folder, ignore_errors=True)


# -- where the suite's time goes (opt-in) -------------------------------------------------------------
# JAXFOLLOW_TEST_COMPILE_STATS=DIR: each process (xdist worker) writes DIR/<worker>.json, per test file the
# process CPU seconds of its tests and JAX's tracing / lowering / XLA compile seconds and counts (JAX's
# monitoring events), e.g. `make test ARGS=` with the variable set, then `python -m tests.compile_stats DIR`.
_STATS_ENV = "JAXFOLLOW_TEST_COMPILE_STATS"
_stats: dict = {}
_stats_file = {"name": "?"}


def _on_duration(event: str, duration: float, **_):
    if event.startswith("/jax/core/compile/"):
        row = _stats.setdefault(_stats_file["name"], {})
        name = event.rsplit("/", 1)[-1].removesuffix("_duration")
        row[name] = row.get(name, 0.0) + duration
        row["n_" + name] = row.get("n_" + name, 0) + 1


def pytest_sessionstart(session):
    if os.environ.get(_STATS_ENV):
        import jax

        jax.monitoring.register_event_duration_secs_listener(_on_duration)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    if not os.environ.get(_STATS_ENV):
        yield
        return
    import time

    _stats_file["name"] = item.location[0]
    t = time.process_time()
    yield
    row = _stats.setdefault(item.location[0], {})
    row["cpu_s"] = row.get("cpu_s", 0.0) + time.process_time() - t


def pytest_sessionfinish(session):
    folder = os.environ.get(_STATS_ENV)
    if folder and _stats:
        import json

        Path(folder).mkdir(parents=True, exist_ok=True)
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        (Path(folder) / f"{worker}.json").write_text(json.dumps(_stats, indent=1))
