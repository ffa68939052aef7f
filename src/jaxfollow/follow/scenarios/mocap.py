"""Table 3.5 with real people: windows of the CMU motion capture as the straight, S and U walks (thesis §3.3).

The Table 3.5 comparison (straight, S, U x robot left /
right / front / behind, :func:`jaxfollow.follow.scenarios.bodies.table3_5`) with
"mocap-driven people": the person is a real motion-capture clip played back
with its real pose (:func:`~jaxfollow.follow.scenarios.from_clip`, the
body's bone lengths are the subject's).  The clips are the package's real
corpus (:func:`jaxfollow.data.corpus.real_corpus`, 44 CMU clips at 10 Hz).

:func:`mocap_windows` scans windows of those clips (every ``start_stride_s``,
lengths from ``steps`` down to ``min_seconds`` every ``length_stride_s``) and
judges each by the same measured rules as the synthetic source
(:func:`~jaxfollow.follow.scenarios.bodies.walk_shape_ok` with
:data:`MOCAP_SHAPE`), taking per walk the first group of subjects that has
one (the STPOTR test subjects first, :data:`TEST_SUBJECTS`), there the
longest window, then the clearest shape.

With the defaults (dt 0.2 s, steps 80) no test subject holds a straight,
S or U of 6 s or more, so all three walks come from training subjects:
straight ``cmu_132_35_pfnn60`` 0.0-7.0 s, S ``cmu_69_06_pfnn60`` 8.4-18.4 s
(two hairpins, far sharper than the thesis' S), U ``cmu_36_28_cgspeed``
7.6-16.6 s (two 90° left turns); the tests pin these.  :data:`MOCAP_SHAPE`
adds to the synthetic thresholds what real people need (the body's facing
follows the same rule, at most 1 s standing, an S's turns bounded, a U of
one turn).  The episodes are 6-16 s, each with its ``length`` and its
tables padded to ``steps`` (:func:`~jaxfollow.follow.scenarios.pad`).  The
corpus has no sitting (see
:func:`~jaxfollow.follow.scenarios.bodies.sit_stand_scenarios`).
"""

from __future__ import annotations

import dataclasses
import functools

import jax.numpy as jnp
import numpy as np

from jaxfollow.data.clip import MotionClip
from jaxfollow.data.corpus import real_corpus
from jaxfollow.follow import scenarios as scn
from jaxfollow.follow.scenarios.bodies import (
    TABLE3_5_WALKS, Table35Config, canonical_clip, facing_table, heading_turns, walk_facing, walk_heading, walk_shape_ok,
    with_starts,
)
from jaxfollow.follow.scenarios import DT, Scenario

#: The subjects STPOTR never trained on: ``data.test_subjects`` of configs/stpotr_small.yaml (a test keeps them equal).
TEST_SUBJECTS: tuple = ("32", "37", "38", "45", "46", "83")

#: The shape rules for real people (module docstring): the synthetic thresholds plus the body's facing,
#: at most 1 s standing, an upper bound on an S's turns, a U of one turn (to the left, as the synthetic).
MOCAP_SHAPE = Table35Config(s_max_turn_deg=240.0, u_max_back_deg=45.0, body_facing=True, max_stop_s=1.0)


@dataclasses.dataclass(frozen=True)
class MocapTable35Config:
    """How :func:`mocap_windows` picks the windows of the real corpus.

    Attributes:
      shape: the shape and speed rules (:func:`~jaxfollow.follow.scenarios.bodies.walk_shape_ok`).
      min_seconds: shortest window, s (the real clips are short: 2.5-43.5 s).
      start_stride_s: window starts every this many seconds of a clip.
      length_stride_s: window lengths from ``steps * dt`` down every this many seconds.
      prefer_subjects: searched first; the other subjects only for a walk they
        do not hold (default the predictor's test subjects).
      subjects: the corpus subjects searched at all (None: every clip).
      allow_missing: a walk no window passes is left out of the suite
        (its four settings missing) instead of raising ValueError.
    """

    shape: Table35Config = MOCAP_SHAPE
    min_seconds: float = 6.0
    start_stride_s: float = 0.4
    length_stride_s: float = 1.0
    prefer_subjects: tuple = TEST_SUBJECTS
    subjects: tuple | None = None
    allow_missing: bool = False


@dataclasses.dataclass(frozen=True, eq=False)
class MocapWindow:
    """One chosen window: the clip piece and what was measured on it (angles in degrees, positive = left).

    Attributes:
      walk: ``"straight"``, ``"s"`` or ``"u"``.
      clip: the window as a clip, canonical (hip at the origin facing +x at frame 0), real joints.
      source: the corpus clip's name; ``subject``: its CMU subject.
      preferred: whether the subject is one of ``prefer_subjects``.
      start_s, seconds: where in the source clip, s; ``steps``: the episode length at ``dt``.
      speed: mean hip speed, m/s (the table's ``v``).
      turns, net: :func:`~jaxfollow.follow.scenarios.bodies.heading_turns` and the net
        change of the path heading; ``facing_turns``, ``facing_net``: the same
        of the body's facing.
    """

    walk: str
    clip: MotionClip
    source: str
    subject: str
    preferred: bool
    start_s: float
    seconds: float
    steps: int
    speed: float
    turns: tuple
    net: float
    facing_turns: tuple
    facing_net: float

    def row(self) -> dict:
        """The window as a table row (for the report)."""
        return {"walk": self.walk, "clip": self.source, "subject": self.subject,
                "test subject": "yes" if self.preferred else "no (training)",
                "window (s)": f"{self.start_s:.1f}-{self.start_s + self.seconds:.1f}", "steps": self.steps,
                "speed (m/s)": round(self.speed, 2), "turns (°)": " / ".join(f"{t:+.0f}" for t in self.turns) or "-",
                "net (°)": round(self.net), "facing turns (°)": " / ".join(f"{t:+.0f}" for t in self.facing_turns) or "-"}


def _score(sc: Scenario, walk: str, dt: float, threshold_deg: float) -> float:
    """How clear a passing window's shape is (larger is clearer), from its path heading, degrees."""
    h = np.degrees(walk_heading(sc, dt=dt))
    if walk == "straight":
        return -float(np.abs(h - h[0]).max())
    if walk == "u":
        return -abs(abs(float(h[-1] - h[0])) - 180.0)
    t = np.abs(heading_turns(np.radians(h), threshold_deg))
    return float(np.minimum(t[1:], t[:-1]).max())


def _check(dt: float, steps: int, cfg: MocapTable35Config) -> None:
    if not isinstance(cfg, MocapTable35Config):
        raise ValueError(f"mocap_table3_5: cfg must be a MocapTable35Config, got {type(cfg).__name__}")
    if not dt > 0:
        raise ValueError(f"mocap_table3_5: dt must be positive, got {dt}")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 2:
        raise ValueError(f"mocap_table3_5: steps must be an integer >= 2, got {steps!r}")
    if not (cfg.min_seconds > 0 and cfg.start_stride_s > 0 and cfg.length_stride_s > 0):
        raise ValueError(f"mocap_table3_5: min_seconds, start_stride_s, length_stride_s must be positive ({cfg})")
    if steps * dt < cfg.min_seconds - 1e-9:
        raise ValueError(f"mocap_table3_5: {steps} steps of {dt} s are shorter than min_seconds={cfg.min_seconds}")


def _piece(clip: MotionClip, first: int, frames: int) -> MotionClip:
    """Frames ``first:first + frames`` of a clip, canonical, named after the source and the seconds."""
    a, b = first / clip.fps, (first + frames - 1) / clip.fps
    piece = clip.replace(joints=clip.joints[first : first + frames], name=f"{clip.name}@{a:.1f}-{b:.1f}s")
    return canonical_clip(piece)


@functools.lru_cache(maxsize=8)
def _search(dt: float, steps: int, cfg: MocapTable35Config) -> tuple:
    """The chosen windows, ``((walk, MocapWindow or None), ...)``; cached (the scan takes seconds)."""
    clips = sorted(real_corpus(None if cfg.subjects is None else list(cfg.subjects)), key=lambda c: c.name)
    pref = {str(s) for s in cfg.prefer_subjects}
    groups = [[c for c in clips if c.subject in pref], [c for c in clips if c.subject not in pref]]
    n_min = int(np.ceil(cfg.min_seconds / dt - 1e-9))
    stride_l = max(1, int(round(cfg.length_stride_s / dt)))
    lengths = list(range(int(steps), n_min - 1, -stride_l))
    found: dict[str, MocapWindow | None] = {w: None for w in TABLE3_5_WALKS}
    for group in groups:
        for n in lengths:
            todo = [w for w in TABLE3_5_WALKS if found[w] is None]
            if not todo:
                break
            best: dict[str, tuple] = {}
            for clip in group:
                frames = int(np.floor(n * dt * clip.fps + 1e-6)) + 1
                stride_f = max(1, int(round(cfg.start_stride_s * clip.fps)))
                for first in range(0, clip.num_frames - frames + 1, stride_f):
                    piece = _piece(clip, first, frames)
                    sc = scn.from_clip(piece, dt=dt, max_steps=n)
                    if int(sc.length) != n:
                        continue
                    for w in todo:
                        if walk_shape_ok(sc, w, cfg.shape, dt):
                            s = _score(sc, w, dt, cfg.shape.threshold_deg)
                            if w not in best or s > best[w][0] + 1e-9:  # ties: the first (clip name, start)
                                best[w] = (s, clip, first, piece, sc)
            for w, (_, clip, first, piece, sc) in best.items():
                h, f = walk_heading(sc, dt=dt), walk_facing(sc, dt=dt)
                found[w] = MocapWindow(
                    walk=w, clip=piece, source=clip.name, subject=clip.subject, preferred=clip.subject in pref,
                    start_s=first / clip.fps, seconds=n * dt, steps=n,
                    speed=float(np.mean(np.asarray(sc.person)[:n, 3])),
                    turns=tuple(float(t) for t in heading_turns(h, cfg.shape.threshold_deg)),
                    net=float(np.degrees(h[-1] - h[0])),
                    facing_turns=tuple(float(t) for t in heading_turns(f, cfg.shape.threshold_deg)),
                    facing_net=float(np.degrees(f[-1] - f[0])),
                )
    return tuple(found.items())


def mocap_windows(dt: float = DT, steps: int = 80, cfg: MocapTable35Config = MocapTable35Config()) -> dict[str, MocapWindow | None]:
    """The windows of the real corpus chosen as Table 3.5's walks: ``{walk: MocapWindow or None}``.

    For each walk (``straight``, ``s``, ``u``): among the clips of
    ``cfg.prefer_subjects`` (then, only if none there passes, the other
    subjects), the longest window (lengths ``steps``, ``steps - stride``, ...
    down to ``min_seconds``) that passes
    :func:`~jaxfollow.follow.scenarios.bodies.walk_shape_ok` with ``cfg.shape``; among
    those of that length, the clearest shape (straight: least heading
    deviation; S: the largest smaller turn of an opposite pair; U: net turn
    nearest 180°), then the first by clip name and start.  None where no
    window passes.  Deterministic (no randomness); the scan (about 5 s on
    one core with the defaults) is cached per arguments, so the returned
    windows are shared: do not modify their clips.

    Raises:
      ValueError: bad arguments; unknown subjects in ``cfg.subjects``.
    """
    _check(dt, steps, cfg)
    return dict(_search(float(dt), int(steps), cfg))


def mocap_table3_5(dt: float = DT, steps: int = 80, cfg: MocapTable35Config | None = None) -> dict[str, Scenario]:
    """Table 3.5 with real people (module docstring): 12 scenarios ``{walk}_{start}`` of :func:`mocap_windows`.

    Each walk's window is played back with its real joints
    (:func:`~jaxfollow.follow.scenarios.from_clip`; hip path -> the person
    table, joints ``(steps + 1, 17, 3)`` metres), the table's heading and
    yaw rate the body's facing (:func:`~jaxfollow.follow.scenarios.bodies.facing_table`:
    a real person starting from standing or turning on the spot has no path
    heading; measured, the path heading of :func:`from_clip` at the first
    step was 42°, 22° and 17° off the body's facing in the straight, S and U
    windows, and the robot starts are relative to it), ``length`` the window's
    steps, tables padded to ``steps`` (standing at the end); the robot starts
    of :data:`~jaxfollow.follow.scenarios.bodies.TABLE3_5_STARTS` (1.5 m left / right /
    front / behind in the person's frame at the first step).

    Raises:
      ValueError: bad arguments, or a walk no window passes (unless
      ``cfg.allow_missing``; the message names the walks).
    """
    cfg = MocapTable35Config() if cfg is None else cfg
    windows = mocap_windows(dt, steps, cfg)
    missing = [w for w, win in windows.items() if win is None]
    if missing and not cfg.allow_missing:
        raise ValueError(
            f"mocap_table3_5: no window of the real corpus ({'all subjects' if cfg.subjects is None else cfg.subjects}) "
            f"is a clear {missing} walk of {cfg.min_seconds} s or more by {cfg.shape}; relax the rules or set allow_missing"
        )
    people = {w: scn.pad(facing_table(scn.from_clip(win.clip, name=w, dt=dt, max_steps=win.steps), dt=dt), steps)
              for w, win in windows.items() if win is not None}
    return with_starts(people)


#: The robot starts of :func:`source_walks` (1.5 m ahead, left, right of the person at the first step).
WALK_STARTS = ("front", "left", "right")


def source_walks(source: str = "bandai1", actions: tuple = ("walk",), subjects=None, min_seconds: float = 5.0,
                 dt: float = DT, steps: int = 80, starts: tuple = WALK_STARTS) -> dict[str, Scenario]:
    """Every clip of one carried motion-capture source played back as a person to follow (held-out people).

    The clips of ``source`` (:func:`jaxfollow.data.corpus.real_corpus`) whose ``action`` is in
    ``actions`` (Bandai-1: ``walk``, ``walk-back``, ``run``, ...; None: all) and subject in
    ``subjects`` (None: all), of at least ``min_seconds``, each cut to ``steps``, played back with its
    real joints and its body's facing as the heading (as :func:`mocap_table3_5`), the robot 1.5 m
    away at each of ``starts`` (:data:`~jaxfollow.follow.scenarios.bodies.TABLE3_5_STARTS` names).
    Setting names ``<clip>_<start>``.  For a follower driven by a model that never trained on
    ``source`` (the main job's ``loso/<source>`` models) these are people it never saw.

    Raises:
      ValueError: no clip passes, or an unknown start.
    """
    from jaxfollow.follow.scenarios.bodies import TABLE3_5_STARTS

    bad = [s for s in starts if s not in TABLE3_5_STARTS]
    if bad:
        raise ValueError(f"source_walks: unknown starts {bad}; known: {sorted(TABLE3_5_STARTS)}")
    clips = [c for c in real_corpus(subjects, source=source)
             if (actions is None or c.action in actions) and len(c.joints) / c.fps >= min_seconds]
    if not clips:
        raise ValueError(f"source_walks: no {source} clip of {actions} of {min_seconds} s or more "
                         f"(subjects {subjects or 'all'})")
    out = {}
    for c in clips:
        sc = scn.from_clip(canonical_clip(c), name=c.name, dt=dt, max_steps=steps)
        person = scn.pad(facing_table(sc, dt=dt), steps)
        for start in starts:
            dist, alpha = TABLE3_5_STARTS[start]
            name = f"{c.name}_{start}"
            out[name] = person.replace(robot_start=jnp.asarray(scn.robot_start_pose(dist, alpha)), name=name)
    return out
