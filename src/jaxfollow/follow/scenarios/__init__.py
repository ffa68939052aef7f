"""Scenarios: what the person does in an episode and where the robot starts (thesis §3.2.3, §3.2.4).

A :class:`Scenario` is a pytree holding the person's whole episode as a state
table (see :mod:`jaxfollow.follow.world.humans`), optional body joints for clip
playback, and the robot's start pose relative to the person (§3.2.1 frame).
Scenarios of one batch share shapes; :func:`stack` pads and stacks them.

Builders:

* :func:`from_path` — a recorded walking path ``(T, 2)`` in metres at any rate
  (ETH/UCY tracks, hand-drawn paths) becomes a scenario: smooth upsampling
  (Catmull-Rom, uniform in time; box-filtered first when downsampling),
  heading from the path velocity, held while the walker is (nearly) stopped
  and smoothed, so it does not flip when they stop.
* :func:`from_clip` — playback of a :class:`~jaxfollow.data.clip.MotionClip`:
  its hip path drives the person and its joints give the body.
* :func:`table3_1` and :func:`table3_2_4` — the evaluation suites.
* :func:`load_eth_ucy` — the ETH/UCY text files as a list of paths.
* :func:`real_path_scenarios` — the longest ETH/UCY tracks of each file as
  scenarios (the evaluation's real-path setting).
"""

from __future__ import annotations

import os
from typing import Sequence

import jax.numpy as jnp
import numpy as np

from jaxfollow import skeleton
from jaxfollow.follow.world import humans

from jaxfollow.follow.world.scenario import DT, Scenario, _as_start, make, pad, robot_start_pose, stack  # noqa: F401


# ----------------------------------------------------------------------------- recorded paths

def _hermite(t_in: np.ndarray, p: np.ndarray, t_out: np.ndarray) -> np.ndarray:
    """Catmull-Rom (cubic Hermite, finite-difference tangents) through ``p`` ``(T, D)`` at uniform times."""
    n = len(t_in)
    h = t_in[1] - t_in[0]
    m = np.gradient(p, h, axis=0)  # central differences inside, one-sided at the ends
    i = np.clip(np.floor((t_out - t_in[0]) / h).astype(int), 0, n - 2)
    u = ((t_out - t_in[i]) / h)[:, None]
    h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
    return h00 * p[i] + h10 * h * m[i] + h01 * p[i + 1] + h11 * h * m[i + 1]


def _box(x: np.ndarray, k: int) -> np.ndarray:
    if k <= 1:
        return x
    pad_l, pad_r = k // 2, k - 1 - k // 2
    if len(x) > max(pad_l, pad_r):  # point reflection at the ends keeps linear trends unbiased
        left = 2 * x[:1] - x[1 : pad_l + 1][::-1]
        right = 2 * x[-1:] - x[len(x) - 1 - pad_r : len(x) - 1][::-1]
    else:
        left, right = np.repeat(x[:1], pad_l, 0), np.repeat(x[-1:], pad_r, 0)
    xp = np.concatenate([left, x, right], 0)
    c = np.cumsum(np.concatenate([np.zeros((1,) + x.shape[1:]), xp], 0), axis=0)
    return (c[k:] - c[:-k]) / k


def resample_path(xy: np.ndarray, fps: float, dt: float = DT) -> np.ndarray:
    """Smoothly resample a path ``(T, 2)`` recorded at ``fps`` to one sample every ``dt`` s -> ``(M, 2)``."""
    xy = np.asarray(xy, np.float64)
    n = xy.shape[0]
    t_in = np.arange(n) / fps
    if fps * dt > 1.0:  # downsampling: low-pass first with a centred (odd) box, no time shift
        xy = _box(xy, 2 * int(round(fps * dt / 2.0)) + 1)
    m = int(np.floor(t_in[-1] / dt + 1e-9)) + 1
    return _hermite(t_in, xy, np.arange(m) * dt)


def person_table_from_path(
    xy: np.ndarray, dt: float = DT, stop_speed: float = 0.15, heading_smooth_s: float = 0.6,
    hold_radius: float = 0.3,
) -> np.ndarray:
    """Person table ``(M, 5)`` from a path sampled every ``dt`` s ``(M, 2)``.

    Heading follows the path velocity while the person walks; it is held (the
    first walking heading before any walk) while the speed is below
    ``stop_speed`` m/s or the person stays inside a disc of ``hold_radius`` m
    around a point trailing them (a leash: the point is dragged along at most
    ``hold_radius`` m behind; and the same backwards in time, so the first steps
    of a walk count as walking).  A standing person whose recorded position
    jitters (ETH/UCY trackers, up to ~0.2 m/s) so keeps facing one way instead
    of turning with the jitter (the longest biwi_hotel tracks turned 2 full
    circles in 20 s of standing; docs/experiments.md); while walking the leash is taut and the
    heading is the velocity's.  Then the unwrapped heading is box-smoothed
    over ``heading_smooth_s``.  ``hold_radius=0``: the speed rule alone.
    """
    xy = np.asarray(xy, np.float64)
    vel = np.gradient(xy, dt, axis=0)
    speed = np.linalg.norm(vel, axis=1)
    raw = np.arctan2(vel[:, 1], vel[:, 0])
    moving = speed > stop_speed
    if hold_radius > 0:
        # dragged behind (forward in time) or ahead (backward): a walk's first and last steps are pulled too
        c = min(dt, 1.0)  # per sample: the trailing point closes the gap in about 1 s
        moving &= _leash_taut(xy, hold_radius, c) | _leash_taut(xy[::-1], hold_radius, c)[::-1]
    heading = np.zeros_like(raw)
    if moving.any():
        first = int(np.argmax(moving))
        cur = raw[first]
        for i in range(len(raw)):
            if moving[i]:
                # continue from cur without 2pi jumps
                cur = cur + (np.mod(raw[i] - cur + np.pi, 2 * np.pi) - np.pi)
            heading[i] = cur
    heading = _box(heading[:, None], max(int(round(heading_smooth_s / dt)), 1))[:, 0]
    w = np.gradient(heading, dt)
    wrapped = np.mod(heading + np.pi, 2 * np.pi) - np.pi
    return np.stack([xy[:, 0], xy[:, 1], wrapped, speed, w], axis=-1).astype(np.float32)


def _leash_taut(xy: np.ndarray, radius: float, catch_up: float = 0.2) -> np.ndarray:
    """``(M,)`` bool: whether a point trailing the path ``(M, 2)`` on a leash of ``radius`` m is pulled at each sample.

    The point is dragged along when the person is more than ``radius`` away
    and otherwise closes ``catch_up`` of the gap a sample, so a person who
    stops soon has it underneath them and jitter inside ``radius`` leaves it slack.
    """
    anchor = xy[0].copy()
    taut = np.zeros(len(xy), bool)
    for i in range(len(xy)):
        d = xy[i] - anchor
        n = float(np.hypot(d[0], d[1]))
        if n > radius:
            anchor = xy[i] - d * (radius / n)
            taut[i] = True
        else:
            anchor = anchor + catch_up * d
    return taut


def from_path(
    xy,
    fps: float,
    name: str = "path",
    robot_start=(1.5, 0.0),
    dt: float = DT,
    max_steps: int | None = None,
    stop_speed: float = 0.15,
    hold_radius: float = 0.3,
) -> Scenario:
    """A recorded walking path ``(T, 2)`` (metres, ``fps`` samples a second) as a :class:`Scenario`.

    Args:
      xy: ``(T >= 2, 2)`` positions, metres.
      fps: samples per second of ``xy`` (2.5 for ETH/UCY).
      name: scenario label.
      robot_start: ``(distance m, alpha deg)`` or a relative pose ``(x, y, theta)``.
      dt: control step of the world, s.
      max_steps: cut the scenario to at most this many steps.
      stop_speed: below this speed (m/s) the heading is held.
      hold_radius: the heading is held until the person leaves a disc of this radius (m) around a
        point trailing them (:func:`person_table_from_path`; 0: the speed rule alone).
    """
    xy = np.asarray(xy, np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2 or xy.shape[0] < 2:
        raise ValueError(f"from_path {name!r}: xy must be (T >= 2, 2) metres, got shape {xy.shape}")
    if not np.isfinite(xy).all():
        raise ValueError(f"from_path {name!r}: xy has NaN/inf")
    if not fps > 0:
        raise ValueError(f"from_path {name!r}: fps must be positive, got {fps}")
    span = float(np.abs(xy - xy[0]).max())
    if span > 1.0e4:
        raise ValueError(f"from_path {name!r}: path spans {span:.0f} units; expected metres (millimetres?)")
    res = resample_path(xy, fps, dt)
    if res.shape[0] < 2:
        raise ValueError(f"from_path {name!r}: path of {(xy.shape[0] - 1) / fps:.2f} s is shorter than one step")
    table = person_table_from_path(res, dt, stop_speed, hold_radius=hold_radius)
    if max_steps is not None:
        table = table[: int(max_steps) + 1]
    return make(table, robot_start, name=name)


def from_clip(clip, robot_start=(1.5, 0.0), name: str | None = None, dt: float = DT, max_steps: int | None = None) -> Scenario:
    """Playback of a :class:`~jaxfollow.data.clip.MotionClip`: hip path drives the person, joints the body.

    The clip's joints (``(T, 17, 3)`` at ``clip.fps``) are resampled linearly in
    time onto the world's steps; the person's pose comes from the hip path as
    in :func:`from_path`.
    """
    joints = np.asarray(clip.joints, np.float64)
    name = clip.name if name is None else name
    sc = from_path(joints[:, skeleton.ROOT, :2], clip.fps, name=name, robot_start=robot_start, dt=dt, max_steps=max_steps)
    n = sc.num_steps + 1
    t_in = np.arange(joints.shape[0]) / clip.fps
    t_out = np.arange(n) * dt
    flat = joints.reshape(joints.shape[0], -1)
    body = np.stack([np.interp(t_out, t_in, flat[:, j]) for j in range(flat.shape[1])], -1)
    return sc.replace(joints=jnp.asarray(body.reshape(n, skeleton.NUM_JOINTS, 3).astype(np.float32)))


def load_eth_ucy(path, min_seconds: float = 8.0, fps: float = 2.5) -> list[np.ndarray]:
    """Walking paths from ETH/UCY text files (rows ``frame person_id x y``, metres, 2.5 Hz).

    Args:
      path: a ``.txt`` file or a directory of them.
      min_seconds: keep tracks lasting at least this long.
      fps: the annotation rate (2.5 Hz: frames 10 apart are 0.4 s apart).

    Returns:
      list of ``(T, 2)`` float32 paths at ``fps``, split where a person's
      frames have gaps; ordered by file then person id.
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        files = sorted(os.path.join(path, f) for f in os.listdir(path) if f.endswith(".txt"))
        if not files:
            raise ValueError(f"load_eth_ucy: no .txt files in {path}")
    elif os.path.isfile(path):
        files = [path]
    else:
        raise ValueError(f"load_eth_ucy: no such file or directory: {path}")
    out = []
    for f in files:
        try:
            a = np.loadtxt(f, ndmin=2)
        except ValueError as e:
            raise ValueError(f"load_eth_ucy: {f} is not 'frame person_id x y' rows: {e}") from None
        if a.shape[1] != 4:
            raise ValueError(f"load_eth_ucy: {f}: expected 4 columns (frame person_id x y), got {a.shape[1]}")
        frames = np.unique(a[:, 0])
        step = np.median(np.diff(frames)) if len(frames) > 1 else 1.0
        for pid in np.unique(a[:, 1]):
            rows = a[a[:, 1] == pid]
            rows = rows[np.argsort(rows[:, 0])]
            cuts = np.nonzero(np.diff(rows[:, 0]) > step * 1.5)[0] + 1
            for seg in np.split(rows, cuts):
                if len(seg) >= 2 and (len(seg) - 1) / fps >= min_seconds:
                    out.append(seg[:, 2:4].astype(np.float32))
    return out


def path_files(sources, caller: str = "path_files") -> list[str]:
    """The ETH/UCY ``.txt`` files of ``sources`` (files or folders, a folder's files sorted).

    Raises:
      ValueError: a source that is neither a file nor a directory (named, with ``caller``).
    """
    if isinstance(sources, (str, os.PathLike)):
        sources = [sources]
    files = []
    for s in sources:
        s = os.fspath(s)
        if os.path.isdir(s):
            files += sorted(os.path.join(s, f) for f in os.listdir(s) if f.endswith(".txt"))
        elif os.path.isfile(s):
            files.append(s)
        else:
            raise ValueError(f"{caller}: no such file or directory: {s}")
    return files


def real_path_scenarios(
    sources,
    n_per_file: int = 2,
    min_seconds: float = 12.0,
    max_steps: int = 100,
    robot_start=(1.5, 0.0),
    speed: float = 1.0,
) -> dict[str, Scenario]:
    """``{name: Scenario}`` from ETH/UCY files or directories: the longest ``n_per_file`` tracks per file.

    Args:
      sources: ``.txt`` files and/or directories of them (a single path is accepted too).
      n_per_file: tracks kept per file, longest first.
      min_seconds: keep tracks lasting at least this long (s), as :func:`load_eth_ucy`.
      max_steps: cut each scenario to at most this many control steps.
      robot_start: ``(distance m, alpha deg)`` or a relative pose ``(x, y, theta)``.
      speed: play each track this many times faster (the same path walked at
        ``speed`` times the recorded velocity: the fast-walker tests).

    Returns:
      ``{f"{file stem}_{i}": Scenario}``, files in the given order (a
      directory's files sorted), ``i`` counting from the longest track.

    Raises:
      ValueError: a source that is neither a file nor a directory (named).
    """
    files = path_files(sources, "real_path_scenarios")
    if not speed > 0:
        raise ValueError(f"real_path_scenarios: speed must be positive, got {speed}")
    out = {}
    for f in files:
        tracks = load_eth_ucy(f, min_seconds=min_seconds)
        tracks = sorted(tracks, key=len, reverse=True)[:n_per_file]
        stem = os.path.splitext(os.path.basename(f))[0]
        for i, xy in enumerate(tracks):
            name = f"{stem}_{i}"
            out[name] = from_path(xy, fps=2.5 * speed, name=name, robot_start=robot_start, max_steps=max_steps)
    return out


# ----------------------------------------------------------------------------- suites

_EVAL_WAYPOINTS = (  # three drawn paths not in the training library (§3.2.3.3), ~10 m each
    [(0, 0), (2.0, 0.3), (3.5, 1.5), (4.0, 3.0), (5.5, 4.0), (7.5, 4.0), (9.0, 3.0)],
    [(0, 0), (2.0, -0.5), (3.0, -2.0), (2.5, -3.5), (1.0, -4.0), (-0.5, -3.5), (-1.5, -2.0)],
    [(0, 0), (1.5, 1.0), (3.0, 0.0), (4.5, -1.0), (6.0, 0.0), (7.5, 1.0), (9.0, 0.0)],
)


def _play(points: np.ndarray, speed: float, steps: int, dt: float, name: str, start) -> Scenario:
    """Walk along ``points`` at constant ``speed`` (m/s) then stand; ``steps`` control steps."""
    p = humans.resample_arclength(humans.catmull_rom(points, 40), 0.01)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.minimum(np.arange(steps + 1) * dt * speed, s[-1])
    xy = np.stack([np.interp(q, s, p[:, 0]), np.interp(q, s, p[:, 1])], -1)
    return make(person_table_from_path(xy, dt), start, name=name)


def table3_1(dt: float = DT, steps: int = 80) -> dict[str, Scenario]:
    """Suite of thesis Table 3.1 (§3.2.3): straight, turning and three drawn paths.

    * straight at 0.6 m/s, robot ahead (D 1.5 m, alpha 0°) or behind (alpha 180°);
    * turning at 0.3 m/s and 0.3 rad/s (left), robot ahead (0°), behind (180°),
      inside (45°) or outside (-45°) the turn (the thesis text swaps the alphas
      of ahead and behind; Table 3.1's angles show ahead = 0°);
    * three drawn paths not in the training library, tracked by the PID at
      0.6 m/s, robot ahead.
    """
    T = steps
    pose0 = jnp.zeros(3)
    st = np.asarray(humans.unicycle_rollout(pose0, jnp.full((T,), 0.6), jnp.zeros((T,)), dt))
    tu = np.asarray(humans.unicycle_rollout(pose0, jnp.full((T,), 0.3), jnp.full((T,), 0.3), dt))
    out = {
        "straight_ahead": make(st, (1.5, 0.0), name="straight_ahead"),
        "straight_behind": make(st, (1.5, 180.0), name="straight_behind"),
        "turning_ahead": make(tu, (1.5, 0.0), name="turning_ahead"),
        "turning_behind": make(tu, (1.5, 180.0), name="turning_behind"),
        "turning_inside": make(tu, (1.5, 45.0), name="turning_inside"),
        "turning_outside": make(tu, (1.5, -45.0), name="turning_outside"),
    }
    lib = humans._pack_paths([np.asarray(w, np.float64) for w in _EVAL_WAYPOINTS], 0.05, reverses=False)
    for i, label in enumerate(("one", "two", "three")):
        tab = humans.pid_track(
            jnp.asarray(lib["xy"][i]), jnp.asarray(lib["s"][i]), jnp.asarray(lib["length"][i]), 0.0, T, dt, speed=0.6
        )
        out[f"trajectory_{label}"] = make(np.asarray(tab), (1.5, 0.0), name=f"trajectory_{label}")
    return out


_SETTINGS_STRAIGHT_S = {"ahead": (2.0, 0.0), "ahead_right": (1.5, 45.0), "ahead_left": (1.5, -45.0), "behind": (1.2, 180.0)}
_SETTINGS_U = {"ahead": (1.7, 0.0), "ahead_left": (2.0, -55.0), "ahead_far_left": (3.6, -75.0), "behind": (1.2, 180.0)}


def table3_2_4(dt: float = DT, steps: int = 80, speed: float = 0.6) -> dict[str, Scenario]:
    """Suite of thesis Tables 3.2–3.4 (§3.2.4): straight 7 m, S-shape and U-turn, four starts each.

    The person walks the path at ``speed`` m/s and stands at its end. Starts
    (D m, alpha deg) as §3.2.4: straight and S: ahead (2, 0), ahead-right
    (1.5, 45), ahead-left (1.5, -45), behind (1.2, 180); U-turn: ahead
    (1.7, 0), ahead-left (2, -55), ahead-far-left (3.6, -75), behind (1.2, 180).
    """
    straight = np.array([[0.0, 0.0], [3.5, 0.0], [7.0, 0.0]])
    xs = np.linspace(0.0, 7.0, 15)
    s_shape = np.stack([xs, 1.0 * np.sin(2 * np.pi * xs / 7.0)], -1)
    arc = np.linspace(-np.pi / 2, np.pi / 2, 9)
    u_turn = np.concatenate(
        [np.stack([np.linspace(0, 3.0, 4), np.zeros(4)], -1),
         np.stack([3.0 + 1.0 * np.cos(arc[1:-1]), 1.0 + 1.0 * np.sin(arc[1:-1])], -1),
         np.stack([np.linspace(3.0, 0.0, 4), np.full(4, 2.0)], -1)]
    )
    out = {}
    for traj, pts, settings in (("straight", straight, _SETTINGS_STRAIGHT_S), ("s_shape", s_shape, _SETTINGS_STRAIGHT_S), ("u_turn", u_turn, _SETTINGS_U)):
        for k, start in settings.items():
            name = f"{traj}_{k}"
            out[name] = _play(pts, speed, steps, dt, name, start)
    return out


def _bodied_suite(function: str, **fixed):
    """A suite of :mod:`jaxfollow.follow.scenarios.bodies` (imported when called)."""

    def suite(**kw) -> dict[str, Scenario]:
        from jaxfollow.follow.scenarios import bodies

        return getattr(bodies, function)(**fixed, **kw)

    return suite


def _mocap_suite(**kw) -> dict[str, Scenario]:
    """Table 3.5 on real CMU walks (:func:`jaxfollow.follow.scenarios.mocap.mocap_table3_5`)."""
    from jaxfollow.follow.scenarios import mocap

    kw.pop("seed", None)  # played-back clips have no randomness
    return mocap.mocap_table3_5(**kw)


def _walks_suite(source: str):
    """Every walk of a carried motion-capture source (:func:`jaxfollow.follow.scenarios.mocap.source_walks`)."""

    def suite(**kw) -> dict[str, Scenario]:
        from jaxfollow.follow.scenarios import mocap

        kw.pop("seed", None)
        return mocap.source_walks(source, **kw)

    return suite


#: suite name -> builder(**kw) -> {setting: Scenario}; the one registry of scenario suites
SUITES = {"table3_1": table3_1, "table3_2_4": table3_2_4, "table3_5": _bodied_suite("table3_5"),
          "table3_5_mocap": _mocap_suite, "sit_stand": _bodied_suite("sit_stand_scenarios"),
          "bandai1_walks": _walks_suite("bandai1")}


def get_suite(name: str, **kw) -> dict[str, Scenario]:
    """A suite by name: ``"table3_1"``, ``"table3_2_4"`` (bodiless paths), ``"table3_5"`` (procedural
    clips), ``"table3_5_mocap"`` (real CMU walks), ``"sit_stand"`` (full-body clips, :mod:`jaxfollow.follow.scenarios.bodies`),
    ``"bandai1_walks"`` (every Bandai-1 walk clip of 5 s or more, robot ahead / left / right)."""
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}; known: {sorted(SUITES)}")
    return SUITES[name](**kw)
