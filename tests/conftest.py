"""Shared test fixtures: where ../shared/data is (team machines and CI only), tiny motions."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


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
