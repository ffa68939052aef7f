"""Full-body people for the follow world: bodies on paths, the Table 3.5 suite, sit-to-stand (thesis §3.3).

The prediction-driven follower (§3.3.1) reads the person's 17 joints every
step, so every scenario it runs needs a body (``Scenario.joints`` of shape
``(T + 1, 17, 3)``, world metres, at the world's ``dt``).  This module gives
one to each kind of scenario:

* :func:`with_body` / :func:`with_bodies` — a bodiless scenario (a recorded
  path from :func:`~jaxfollow.follow.scenarios.from_path`, ETH/UCY tracks,
  the drawn paths of :func:`~jaxfollow.follow.scenarios.table3_1`) gets the
  procedural body (:func:`jaxfollow.data.procedural.generate.synthetic_along_paths`)
  walking its person path, played through
  :func:`~jaxfollow.follow.scenarios.from_clip` so that the person table and
  the body agree.  The generator re-integrates the path from speed and yaw
  rate, which drifts where real tracks are slow or jittery (measured: up to
  4.4 m over 16 s on a UCY track); :func:`align_clip` therefore moves the body,
  frame by frame and rigidly (bone lengths kept), back onto the path and turns
  it to the path's heading, with corrections smoothed over about one stride so
  that the gait's own sway stays.
* :func:`table3_5` — the §3.3 comparison (Table 3.5): straight, S-shaped and
  U-shaped walks, each with the robot starting left, right, in front of and
  behind the person, the person a full-body clip (generated, a drawn path
  walked by the generated body, or real motion capture:
  :mod:`jaxfollow.follow.scenarios.mocap`).
* :func:`sit_stand_scenarios` — the person sits down or stands up in place
  (Fig. 3.12), robot in front.

All scenarios here start canonical where the builder makes the clip: the hip
at the origin and the body facing +x at the first frame (:func:`canonical_clip`).
"""

from __future__ import annotations

import dataclasses
from typing import Mapping

import jax.numpy as jnp
import numpy as np
from scipy.ndimage import gaussian_filter1d

from jaxfollow import skeleton as sk
from jaxfollow.data.clip import TARGET_FPS, MotionClip
from jaxfollow.data.procedural.generate import synthetic, synthetic_along_paths
from jaxfollow.follow import scenarios as scn
from jaxfollow.follow.scenarios import DT, Scenario


@dataclasses.dataclass(frozen=True)
class BodyConfig:
    """How :func:`with_body` puts the procedural body on a path.

    Attributes:
      smooth_s: standard deviation (s) of the Gaussian smoothing of the
        position and heading corrections of :func:`align_clip`: long enough to
        leave the gait's sway (one stride, about 1-1.5 s) in the body, short
        enough to follow the path's turns.
      facing_smooth_s: smoothing (s) of the body's facing direction before it
        is compared to the path heading (the pelvis and thorax rotate with the
        steps).
      path_smooth_s: the generator's velocity smoothing (s), as
        :func:`~jaxfollow.data.procedural.generate.synthetic_along_paths`.
      fps: rate of the generated clip (10 Hz, the project's rate).
    """

    smooth_s: float = 0.5
    facing_smooth_s: float = 0.5
    path_smooth_s: float = 0.4
    fps: float = TARGET_FPS


# ----------------------------------------------------------------------------- clip geometry


def _unwrap_facing(joints: np.ndarray, fps: float, smooth_s: float) -> np.ndarray:
    """Body facing ``(T,)`` rad, unwrapped, smoothed over ``smooth_s`` s (hips and shoulders)."""
    f = np.unwrap(np.asarray(sk.facing_yaw(np.asarray(joints, np.float64)), np.float64))
    return gaussian_filter1d(f, smooth_s * fps, mode="nearest") if smooth_s > 0 else f


def rigid_yaw_shift(joints: np.ndarray, yaw: np.ndarray, shift_xy: np.ndarray) -> np.ndarray:
    """Per frame, turn the body about its hip by ``yaw`` and move it by ``shift_xy``.

    Args:
      joints: ``(T, 17, 3)`` metres.
      yaw: ``(T,)`` radians about z.
      shift_xy: ``(T, 2)`` metres, horizontal.
    Returns:
      ``(T, 17, 3)`` float64; each frame is a rigid motion of the input frame,
      so bone lengths are unchanged.
    """
    joints = np.asarray(joints, np.float64)
    hip = joints[:, sk.HIP : sk.HIP + 1, :]
    out = np.asarray(sk.rotate_yaw(joints, np.asarray(yaw, np.float64)[:, None], center=hip))
    out[..., :2] += np.asarray(shift_xy, np.float64)[:, None, :]
    return out


def canonical_clip(clip: MotionClip) -> MotionClip:
    """The clip moved rigidly so that its first frame has the hip at the xy origin, facing +x.

    The facing is :func:`jaxfollow.skeleton.facing_yaw` (hips and shoulders)
    of the first frame; heights are unchanged.
    """
    j = np.asarray(clip.joints, np.float64)
    face0 = float(sk.facing_yaw(j[0]))
    out = np.asarray(sk.rotate_yaw(j, -face0))
    out[..., :2] -= out[0, sk.HIP, :2]
    return clip.replace(joints=out.astype(np.float32))


def align_clip(clip: MotionClip, xy: np.ndarray, heading: np.ndarray, path_fps: float, cfg: BodyConfig = BodyConfig()) -> MotionClip:
    """Move a walking clip onto a path: per frame a rigid turn and shift, both smoothed (see the module doc).

    Args:
      clip: joints ``(N, 17, 3)`` at ``clip.fps``, frame 0 at time 0.
      xy: ``(M, 2)`` the path the hip should follow, metres, sampled at ``path_fps``.
      heading: ``(M,)`` the heading the body should face, radians (wrapped is fine).
      path_fps: samples per second of ``xy`` and ``heading``.
      cfg: smoothing settings.
    Returns:
      the clip with joints ``J'(t) = R(d(t)) (J(t) - h(t)) + h(t) + o(t)``: ``h``
      the clip's hip, ``d`` the smoothed heading error (path heading minus body
      facing), ``o`` the smoothed horizontal offset (path minus hip).
    """
    j = np.asarray(clip.joints, np.float64)
    n = j.shape[0]
    t_clip = np.arange(n) / clip.fps
    t_path = np.arange(len(xy)) / path_fps
    target = np.stack([np.interp(t_clip, t_path, np.asarray(xy, np.float64)[:, k]) for k in range(2)], -1)
    theta = np.interp(t_clip, t_path, np.unwrap(np.asarray(heading, np.float64)))
    face = _unwrap_facing(j, clip.fps, cfg.facing_smooth_s)
    err = theta - face
    err = err - 2 * np.pi * np.round(err[0] / (2 * np.pi))  # the same turn, not one more
    sig = cfg.smooth_s * clip.fps
    yaw = gaussian_filter1d(err, sig, mode="nearest") if sig > 0 else err
    turned = rigid_yaw_shift(j, yaw, np.zeros((n, 2)))
    off = target - turned[:, sk.HIP, :2]
    off = gaussian_filter1d(off, sig, axis=0, mode="nearest") if sig > 0 else off
    out = rigid_yaw_shift(turned, np.zeros(n), off)
    return clip.replace(joints=out.astype(np.float32))


# ----------------------------------------------------------------------------- bodies on paths


def _check_single(sc, what: str) -> None:
    if not isinstance(sc, Scenario):
        raise ValueError(f"{what}: expected a Scenario, got {type(sc).__name__}")
    if np.ndim(sc.person) != 2:
        raise ValueError(f"{what}: scenario {sc.name!r} is batched (person {tuple(np.shape(sc.person))}); pass one scenario")


def with_body(scenario: Scenario, seed: int = 0, cfg: BodyConfig = BodyConfig(), dt: float = DT) -> Scenario:
    """The scenario with the procedural body walking its person path (§3.3); bodied scenarios unchanged.

    The person path (rows ``0..length`` of ``scenario.person``, one row every
    ``dt`` s, i.e. ``path_fps = 1 / dt``) is
    walked by :func:`~jaxfollow.data.procedural.generate.synthetic_along_paths`,
    the clip aligned to the path (:func:`align_clip`), then played through
    :func:`~jaxfollow.follow.scenarios.from_clip` (person table from the
    body's hip, so table and body agree) and padded standing to the input's
    ``T``.  The table's ``x, y, v`` are the body's hip (from_clip); its
    heading and yaw rate stay the input's, which the body was turned to face
    (from_clip's velocity heading is noise where a real walker stands and
    sways).  Name, ``robot_start`` and ``length`` are kept.

    Args:
      scenario: one (unbatched) :class:`Scenario`, person ``(T + 1, 5)``.
      seed: the body's draw (stature, proportions, gait phase, fidgets).
      cfg: :class:`BodyConfig`.
      dt: the scenario's step, s (the world's 0.2 s).
    Returns:
      a :class:`Scenario` with ``joints`` ``(T + 1, 17, 3)`` world metres.
    Raises:
      ValueError: not a Scenario, a batched one, or a negative seed.
    """
    _check_single(scenario, "with_body")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"with_body: seed must be a non-negative integer, got {seed!r}")
    if not dt > 0:
        raise ValueError(f"with_body: dt must be positive, got {dt}")
    if scenario.has_body:
        return scenario
    person = np.asarray(scenario.person, np.float64)
    steps = person.shape[0] - 1
    n = int(scenario.length)
    if not 1 <= n <= steps:
        raise ValueError(f"with_body: scenario {scenario.name!r} has length {n}, table of {steps} steps")
    xy, heading = person[: n + 1, :2], person[: n + 1, 2]
    path_fps = 1.0 / dt
    frames = int(np.floor(n * dt * cfg.fps + 1e-6)) + 1  # clip covers [0, n dt]
    seconds = frames / cfg.fps
    need = int(np.ceil(seconds * path_fps)) + 2  # the generator's piece length, plus one
    v_end = xy[-1] - xy[-2]
    ext = np.concatenate([xy, xy[-1] + v_end * np.arange(1, max(need - len(xy), 0) + 1)[:, None]], 0)
    clip = synthetic_along_paths([ext], seconds=seconds, seed=int(seed), path_fps=path_fps,
                                 max_clips=1, fps=cfg.fps, smooth_s=cfg.path_smooth_s)[0]
    clip = align_clip(clip, xy, heading, path_fps, cfg).replace(name=scenario.name)
    body = scn.from_clip(clip, robot_start=np.asarray(scenario.robot_start), name=scenario.name, dt=dt, max_steps=n)
    if body.num_steps != n:
        raise AssertionError(f"with_body: clip gave {body.num_steps} steps, expected {n}")  # internal invariant
    # x, y, v from the body's hip (from_clip); heading and yaw rate stay the path's, which the body was
    # turned to face: from_clip's velocity heading is noise where a real walker (nearly) stands and sways.
    table = np.asarray(body.person).copy()
    table[:, 2], table[:, 4] = person[: n + 1, 2], person[: n + 1, 4]
    return scn.pad(body.replace(person=jnp.asarray(table.astype(np.float32))), steps)


def with_bodies(scenarios: Mapping[str, Scenario], seed: int = 0, cfg: BodyConfig = BodyConfig()) -> dict[str, Scenario]:
    """:func:`with_body` over ``{name: Scenario}``; scenario ``i`` (in order) gets body seed ``seed + i``."""
    if not isinstance(scenarios, Mapping):
        raise ValueError(f"with_bodies: expected a dict of scenarios, got {type(scenarios).__name__}")
    return {k: with_body(sc, seed + i, cfg) for i, (k, sc) in enumerate(scenarios.items())}


# ----------------------------------------------------------------------------- measuring a walk


def heading_turns(heading: np.ndarray, threshold_deg: float = 15.0) -> np.ndarray:
    """The signed turns of a heading profile, degrees: its monotone runs, wiggles under ``threshold_deg`` ignored.

    A zig-zag split of the unwrapped heading: a run ends where the heading
    comes back by at least ``threshold_deg`` from the run's extreme, so the
    sway of the steps does not count as turns.  Consecutive turns alternate
    in sign; they sum to the net heading change up to the last run's tail.

    Args:
      heading: ``(T,)`` radians (wrapped is fine).
      threshold_deg: smallest reversal that counts, degrees.
    Returns:
      ``(K,)`` float64 degrees, positive = to the left (counter-clockwise);
      empty when the heading never moves by ``threshold_deg``.
    """
    h = np.degrees(np.unwrap(np.asarray(heading, np.float64).reshape(-1)))
    if h.size < 2:
        return np.zeros(0)
    turns, start, ext, sign = [], h[0], h[0], 0
    for x in h[1:]:
        if sign == 0:
            if abs(x - start) >= threshold_deg:
                sign, ext = (1 if x > start else -1), x
        elif (x - ext) * sign >= 0:
            ext = x
        elif (ext - x) * sign >= threshold_deg:
            turns.append(ext - start)
            start, ext, sign = ext, x, -sign
    if sign != 0:
        turns.append(ext - start)
    return np.asarray(turns, np.float64)


def walk_velocity(sc: Scenario, smooth_s: float = 0.5, dt: float = DT) -> np.ndarray:
    """Velocity ``(length + 1, 2)`` m/s of the person's path (``person[:, :2]``) smoothed over ``smooth_s`` s."""
    n = int(sc.length)
    xy = np.asarray(sc.person, np.float64)[: n + 1, :2]
    if smooth_s > 0:
        xy = gaussian_filter1d(xy, smooth_s / dt, axis=0, mode="nearest")
    return np.gradient(xy, dt, axis=0)


def walk_heading(sc: Scenario, smooth_s: float = 0.5, dt: float = DT, stop_speed: float = 0.2) -> np.ndarray:
    """Heading ``(length + 1,)`` rad, unwrapped, of the person's path, from its positions smoothed over ``smooth_s`` s.

    Uses only ``person[:, :2]`` (:func:`walk_velocity`, not the table's
    heading column), so a body's sway is smoothed out; where the smoothed
    speed is under ``stop_speed`` m/s the last heading is held (the first
    moving one before).  For measuring a walk's shape (S, U), not for control.
    """
    n = int(sc.length)
    v = walk_velocity(sc, smooth_s, dt)
    raw = np.unwrap(np.arctan2(v[:, 1], v[:, 0]))
    moving = np.hypot(v[:, 0], v[:, 1]) >= stop_speed
    if not moving.any():
        return np.zeros(n + 1)
    idx = np.maximum.accumulate(np.where(moving, np.arange(n + 1), -1))
    idx[idx < 0] = int(np.argmax(moving))
    return np.unwrap(raw[idx])


def longest_stop(sc: Scenario, smooth_s: float = 0.5, dt: float = DT, stop_speed: float = 0.2) -> float:
    """Longest time (s) the person stands (smoothed speed under ``stop_speed`` m/s) between walking, ends excluded.

    The stretches before the first and after the last moving step (a real
    clip starts and ends standing) do not count; 0.0 for a walk without stops.
    """
    v = walk_velocity(sc, smooth_s, dt)
    moving = np.hypot(v[:, 0], v[:, 1]) >= stop_speed
    if not moving.any():
        return float("inf")
    idx = np.flatnonzero(moving)
    gaps = np.diff(idx) - 1
    return float(gaps.max() * dt) if gaps.size else 0.0


@dataclasses.dataclass(frozen=True)
class Table35Config:
    """Which generated clips count as the straight, S and U walks of :func:`table3_5`.

    The generator draws a speed, curvature and phase per clip; clip ``i`` of a
    seed is taken when its path passes these checks (first ``i`` that does,
    up to ``candidates`` draws); all measured with :func:`walk_heading` and
    :func:`heading_turns` over the ``steps`` of the scenario.

    Attributes:
      speed: mean walking speed range, m/s (the world trains people at
        0.2-1.0 m/s; the thesis' robot is a turtlebot).
      straight_max_deg: straight: the heading stays within this of its start.
      s_min_turn_deg: S: two consecutive turns (opposite signs) of at least this.
      u_net_deg: U: net heading change range, degrees (absolute value).
      u_direction: U: ``"left"`` (counter-clockwise, as §3.2.4's U-turn),
        ``"right"`` or ``"any"``.
      candidates: how many draws of the seed to try per kind.
      threshold_deg: the wiggle :func:`heading_turns` ignores.
      s_max_turn_deg: S: no turn larger than this, degrees (None: no limit);
        two opposite turns of 400° are loops walked back and forth, not an S.
      u_max_back_deg: U: no turn against the U's direction larger than this,
        degrees (None: no limit), so the U is one turn, not a net of several.
      body_facing: also judge the body's facing (hips and shoulders,
        :func:`jaxfollow.skeleton.facing_yaw`, smoothed 0.5 s) by the same
        rules.  Needed for real people: one who turns on the spot leaves the
        path heading held (:func:`walk_heading`) while the body turns.
        The facing must turn the same way as the path (U: the net's sign;
        S: the first turn of the opposite pair).
      max_stop_s: the person may stand at most this long between walking, s
        (:func:`longest_stop`; None: no limit): a real walker who stops and
        turns on the spot makes a turn-around, not a walked U or S.
        The synthetic defaults (None, None, False, None) keep the generator's draws.
    """

    speed: tuple = (0.5, 1.0)
    straight_max_deg: float = 20.0
    s_min_turn_deg: float = 60.0
    u_net_deg: tuple = (150.0, 210.0)
    u_direction: str = "left"
    candidates: int = 64
    threshold_deg: float = 15.0
    s_max_turn_deg: float | None = None
    u_max_back_deg: float | None = None
    body_facing: bool = False
    max_stop_s: float | None = None


#: Table 3.5's robot starts: (distance m, person-robot angle deg), §3.2.1 frame (x forward, y left).
TABLE3_5_STARTS = {"left": (1.5, 90.0), "right": (1.5, -90.0), "front": (1.5, 0.0), "behind": (1.5, 180.0)}

#: Table 3.5's walks: scenario prefix -> the generator's kind.
TABLE3_5_WALKS = {"straight": "straight", "s": "s_curve", "u": "u_turn"}


def _shape(heading: np.ndarray, walk: str, cfg: Table35Config) -> tuple[bool, int]:
    """(:func:`heading_shape_ok`, the shape's turning sign: U its net, S the first turn of its pair, straight 0)."""
    if walk not in TABLE3_5_WALKS:
        raise ValueError(f"unknown walk {walk!r}; known: {sorted(TABLE3_5_WALKS)}")
    h = np.asarray(heading, np.float64)
    if walk == "straight":
        return bool(np.degrees(np.abs(h - h[0])).max() <= cfg.straight_max_deg), 0
    turns = heading_turns(h, cfg.threshold_deg)
    if walk == "s":
        big = np.abs(turns) >= cfg.s_min_turn_deg
        pair = np.flatnonzero(big[1:] & big[:-1])
        if cfg.s_max_turn_deg is not None and np.any(np.abs(turns) > cfg.s_max_turn_deg):
            return False, 0
        return bool(pair.size), int(np.sign(turns[pair[0]])) if pair.size else 0
    net = float(np.degrees(h[-1] - h[0]))
    if cfg.u_direction not in ("left", "right", "any"):
        raise ValueError(f"u_direction must be 'left', 'right' or 'any', got {cfg.u_direction!r}")
    if (cfg.u_direction == "left" and net < 0) or (cfg.u_direction == "right" and net > 0):
        return False, 0
    if cfg.u_max_back_deg is not None and np.any(turns * np.sign(net) < -cfg.u_max_back_deg):
        return False, 0
    return bool(cfg.u_net_deg[0] <= abs(net) <= cfg.u_net_deg[1]), int(np.sign(net))


def heading_shape_ok(heading: np.ndarray, walk: str, cfg: Table35Config = Table35Config()) -> bool:
    """Whether a heading profile ``(T,)`` rad (unwrapped) is a clear ``walk`` by :class:`Table35Config` (no speed check).

    straight: within ``straight_max_deg`` of its start; S: two consecutive
    opposite :func:`heading_turns` of at least ``s_min_turn_deg`` (none over
    ``s_max_turn_deg``); U: net change within ``u_net_deg`` in the
    ``u_direction``, no turn back over ``u_max_back_deg``.
    """
    return _shape(heading, walk, cfg)[0]


def walk_facing(sc: Scenario, smooth_s: float = 0.5, dt: float = DT) -> np.ndarray:
    """The body's facing ``(length + 1,)`` rad, unwrapped, smoothed over ``smooth_s`` s (hips and shoulders).

    Raises ValueError for a bodiless scenario.
    """
    if not sc.has_body:
        raise ValueError(f"walk_facing: scenario {sc.name!r} has no body")
    return _unwrap_facing(np.asarray(sc.joints)[: int(sc.length) + 1], 1.0 / dt, smooth_s)


def walk_shape_ok(sc: Scenario, walk: str, cfg: Table35Config = Table35Config(), dt: float = DT) -> bool:
    """Whether the scenario's path is a clear ``walk`` (``"straight"``, ``"s"`` or ``"u"``) by :class:`Table35Config`.

    Mean speed (table column ``v`` over ``length`` steps) within ``cfg.speed``,
    no stop over ``cfg.max_stop_s`` (:func:`longest_stop`), the path heading
    (:func:`walk_heading`) passing :func:`heading_shape_ok` and, with
    ``cfg.body_facing``, the body's facing (:func:`walk_facing`) too, turning
    the same way.
    """
    if walk not in TABLE3_5_WALKS:
        raise ValueError(f"unknown walk {walk!r}; known: {sorted(TABLE3_5_WALKS)}")
    n = int(sc.length)
    speed = float(np.mean(np.asarray(sc.person)[:n, 3]))
    if not cfg.speed[0] <= speed <= cfg.speed[1]:
        return False
    if cfg.max_stop_s is not None and longest_stop(sc, dt=dt) > cfg.max_stop_s:
        return False
    ok, sign = _shape(walk_heading(sc, dt=dt), walk, cfg)
    if not ok or not cfg.body_facing:
        return ok
    ok_f, sign_f = _shape(walk_facing(sc, dt=dt), walk, cfg)
    return ok_f and sign_f == sign


# ----------------------------------------------------------------------------- suites


def _frames(steps: int, dt: float, fps: float) -> int:
    """Clip frames at ``fps`` covering ``[0, steps dt]`` (so :func:`from_clip` gives ``steps`` steps)."""
    return int(np.floor(steps * dt * fps + 1e-6)) + 1


def _check_suite_args(what: str, dt: float, steps: int, seed: int) -> None:
    if not dt > 0:
        raise ValueError(f"{what}: dt must be positive, got {dt}")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 2:
        raise ValueError(f"{what}: steps must be an integer >= 2, got {steps!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{what}: seed must be a non-negative integer, got {seed!r}")


def table3_5_clips(dt: float = DT, steps: int = 80, seed: int = 0, cfg: Table35Config = Table35Config()) -> dict[str, tuple[MotionClip, int]]:
    """The generator's clips of :func:`table3_5` (source ``"synthetic"``): ``{walk: (clip, draw index)}``.

    For each walk (``straight``, ``s``, ``u``) the generator's kind
    (``straight``, ``s_curve``, ``u_turn``) is drawn at 10 Hz for
    ``steps * dt`` s; the first draw ``i`` (clip ``i`` of ``seed``, which
    depends only on the seed, ``i``, the kind and the length) whose path
    passes :func:`walk_shape_ok` is taken, made canonical
    (:func:`canonical_clip`).  The generator's S-curves have a random phase
    and period (6-12 s), so not every 16 s draw holds two opposite turns, and
    its U-turns turn either way: hence the selection.

    Raises:
      ValueError: bad arguments, or no draw among ``cfg.candidates`` passes.
    """
    _check_suite_args("table3_5", dt, steps, seed)
    frames = _frames(steps, dt, TARGET_FPS)
    out = {}
    for walk, kind in TABLE3_5_WALKS.items():
        n, found = min(8, cfg.candidates), None
        while found is None:
            clips = synthetic(n_clips=n, seconds=frames / TARGET_FPS, seed=int(seed), kinds=kind)
            for i, clip in enumerate(clips):
                clip = canonical_clip(clip)
                sc = scn.from_clip(clip, dt=dt, max_steps=steps)
                if walk_shape_ok(sc, walk, cfg, dt):
                    found = (clip, i)
                    break
            if found is None:
                if n >= cfg.candidates:
                    raise ValueError(
                        f"table3_5: none of {cfg.candidates} {kind!r} draws of seed {seed} is a clear {walk!r} walk "
                        f"over {steps} steps of {dt} s ({cfg}); raise candidates or relax the config"
                    )
                n = min(2 * n, cfg.candidates)
        out[walk] = found
    return out


def table3_5(dt: float = DT, steps: int = 80, source: str = "synthetic", seed: int = 0, cfg=None) -> dict[str, Scenario]:
    """The §3.3 comparison suite (Table 3.5): straight, S-shaped and U-shaped walks, four robot starts each.

    Names ``{walk}_{start}``: walk ``straight``, ``s``, ``u``; start
    ``left``, ``right``, ``front``, ``behind`` (:data:`TABLE3_5_STARTS`:
    1.5 m at 90°, -90°, 0°, 180° in the person's frame at the first step,
    robot facing the person's way, as :func:`~jaxfollow.follow.scenarios.table3_1`).
    Every person has a body (``joints (steps + 1, 17, 3)``).

    Args:
      dt: world step, s.
      steps: scenario length (80 steps = 16 s at 0.2 s).
      source: ``"synthetic"``: the procedural generator's own ``straight``,
        ``s_curve`` and ``u_turn`` clips (:func:`table3_5_clips`), played
        through :func:`~jaxfollow.follow.scenarios.from_clip`; ``"drawn"``:
        the drawn paths of §3.2.4 (:func:`~jaxfollow.follow.scenarios.table3_2_4`:
        7 m straight, a 7 m sine S, a 1 m radius left U-turn, 0.6 m/s) walked
        by the procedural body (:func:`with_body`).  Real CMU walks played
        back with their real pose are the suite ``"table3_5_mocap"``
        (:func:`jaxfollow.follow.scenarios.mocap.mocap_table3_5`).
      seed: the generator's seed (body, gait and, for ``"synthetic"``, the draws).
      cfg: the shape checks, a :class:`Table35Config` for ``"synthetic"``
        (None: the defaults; unused by ``"drawn"``).
    Raises:
      ValueError: unknown source or bad arguments.
    """
    _check_suite_args("table3_5", dt, steps, seed)
    if source == "mocap":
        raise ValueError("table3_5: real CMU walks are the suite 'table3_5_mocap' "
                         "(jaxfollow.follow.scenarios.mocap.mocap_table3_5)")
    cfg = Table35Config() if cfg is None else cfg
    if not isinstance(cfg, Table35Config):
        raise ValueError(f"table3_5: source {source!r} takes a Table35Config, got {type(cfg).__name__}")
    if source == "synthetic":
        people = {w: scn.from_clip(c, dt=dt, max_steps=steps) for w, (c, _) in table3_5_clips(dt, steps, seed, cfg).items()}
    elif source == "drawn":
        drawn = scn.table3_2_4(dt=dt, steps=steps)
        keys = {"straight": "straight_ahead", "s": "s_shape_ahead", "u": "u_turn_ahead"}
        people = {w: with_body(drawn[k], seed, dt=dt) for w, k in keys.items()}
    else:
        raise ValueError(f"table3_5: unknown source {source!r}; known: 'synthetic', 'drawn'")
    return with_starts(people)


def with_starts(people: Mapping[str, Scenario]) -> dict[str, Scenario]:
    """``{walk: person}`` -> ``{f"{walk}_{start}": scenario}``, the four robot starts of :data:`TABLE3_5_STARTS` each."""
    out = {}
    for walk, person in people.items():
        for start, (dist, alpha) in TABLE3_5_STARTS.items():
            name = f"{walk}_{start}"
            out[name] = person.replace(robot_start=jnp.asarray(scn.robot_start_pose(dist, alpha)), name=name)
    return out


def facing_table(sc: Scenario, smooth_s: float = 0.5, dt: float = DT) -> Scenario:
    """The scenario with the person's heading and yaw rate taken from the body's facing (hips and shoulders).

    For people who stay in place (sit-to-stand): the table's velocity heading
    is noise there, the body's facing is not.  ``smooth_s``: Gaussian
    smoothing of the facing, s.  Raises ValueError for a bodiless scenario.
    """
    _check_single(sc, "facing_table")
    if not sc.has_body:
        raise ValueError(f"facing_table: scenario {sc.name!r} has no body")
    face = _unwrap_facing(np.asarray(sc.joints), 1.0 / dt, smooth_s)
    table = np.asarray(sc.person, np.float64).copy()
    table[:, 2] = np.mod(face + np.pi, 2 * np.pi) - np.pi
    table[:, 4] = np.gradient(face, dt)
    return sc.replace(person=jnp.asarray(table.astype(np.float32)))


#: Sit/stand scenario name -> the generator's kind (Fig. 3.12).
SIT_STAND_KINDS = {"sit_to_stand": "sit_to_stand", "stand_to_sit": "stand_to_sit"}


def sit_stand_scenarios(dt: float = DT, steps: int = 80, seed: int = 0, robot_start=(1.5, 0.0)) -> dict[str, Scenario]:
    """Sit-to-stand and stand-to-sit in place (thesis §3.3, Fig. 3.12), robot in front at 1.5 m.

    The generator's ``sit_to_stand`` / ``stand_to_sit`` clips (a chair of
    0.42-0.48 m, the transfer of 1.8-3 s somewhere in the first half of the
    clip), made canonical (hip at the origin facing +x at the first frame),
    played through :func:`~jaxfollow.follow.scenarios.from_clip`, heading from
    the body (:func:`facing_table`).  The hip moves about 0.3-0.45 m forward
    over the feet when rising (measured); nothing else walks.

    Mocap: the CMU clips the project carries (the
    package's real corpus) hold no sitting (walks, turns, runs; lowest hip
    0.73 m), so these scenarios are synthetic only.

    Returns:
      ``{"sit_to_stand": Scenario, "stand_to_sit": Scenario}`` with bodies.
    """
    _check_suite_args("sit_stand_scenarios", dt, steps, seed)
    seconds = _frames(steps, dt, TARGET_FPS) / TARGET_FPS
    out = {}
    for name, kind in SIT_STAND_KINDS.items():
        clip = canonical_clip(synthetic(n_clips=1, seconds=seconds, seed=int(seed), kinds=kind)[0])
        sc = scn.from_clip(clip, robot_start=robot_start, name=name, dt=dt, max_steps=steps)
        out[name] = facing_table(sc, dt=dt)
    return out
