"""Motion prediction tables (thesis Table 2.3 / Table 2.4 form), horizon curves and figures.

The computing functions are pure: they take predictors (or any functions
``(W, P, 17, 3) -> (W, F, 17, 3)``) and windows and return JSON-able dicts;
:func:`write_tables` and :func:`write_figures` write files, and
:func:`evaluate_checkpoints` is the whole job of ``jaxfollow evaluate motion``
(load checkpoints, take the test clips their config leaves out of training,
evaluate, write).

Rows: each predictor, zero-velocity and constant-velocity (thesis §2.2.3,
§2.3.2.4) and smoothed constant-velocity (the hip's least-squares velocity over
the history).  Columns (metres, ``jaxfollow.metrics``): ADE/FDE of the 48-D pose,
ADE/FDE of the hip trajectory, MPJPE (hip-relative, per joint), and inference
time per call for one history (ms, median, on the default JAX device).

By motion kind: :func:`evaluate_by_kind` evaluates a source's windows grouped
by the kind of the clip each comes from (``kind_fn``, e.g.
:func:`jaxfollow.data.motion_kind`: straight walk, turn, start/stop, run),
the baselines in every group; :func:`per_frame_errors` gives the error at
every predicted frame (horizon 0.1 s .. F / 10 s).  ``evaluate_checkpoints(...,
kind_fn=...)`` adds both to the report of every recorded (not procedural)
source, with the subjects its clips come from.

Steady walkers: every entry's ``"steady"`` holds, over the windows whose true
hip path is a steady straight walk (:func:`jaxfollow.metrics.steady_walker_windows`),
their number and each method's predicted over true 2 s hip displacement
(:func:`jaxfollow.metrics.displacement_ratio`, median and mean): below 1 a
method predicts the walker goes less far than they do.

Split ``"all"`` (:func:`load_checkpoint_sets`): every clip of each source, for a
source the checkpoint never trained on (its named test/validation subjects and
oversampling are dropped for the evaluation).
"""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path
from typing import Callable, Mapping, Sequence

import jax
import numpy as np

import jaxfollow
from jaxfollow import metrics
from jaxfollow.data import MOTION_KINDS, windows
from jaxfollow.data.tracker import tracker_faults
from jaxfollow.eval.motion_figures import write_figures
from jaxfollow.eval.tables import markdown_table, section
from jaxfollow.models.baselines import constant_velocity, smoothed_constant_velocity, zero_velocity
from jaxfollow.training import load_data

COLUMNS = ("ade_pose", "fde_pose", "ade_traj", "fde_traj", "mpjpe", "inference_ms")
HEADERS = {"ade_pose": "ADE pose", "fde_pose": "FDE pose", "ade_traj": "ADE traj", "fde_traj": "FDE traj",
           "mpjpe": "MPJPE", "inference_ms": "inference (ms)"}
#: The baseline rows every table carries, beside the predictors (:func:`methods_for`); the best of those present
#: is the one a predictor's gain is measured against.
BASELINES = ("zero-velocity", "constant-velocity", "smoothed-constant-velocity")
#: The baselines :func:`evaluate_set` requires among its methods.
REQUIRED_BASELINES = ("zero-velocity", "constant-velocity")
#: Splits of :func:`load_checkpoint_sets`: ``"all"`` is every clip of a source.
SPLITS = ("train", "val", "test", "all")
UNITS = "metres (inference: ms per call, batch 1)"
#: Source kinds (the part of a set name before ``:``) of procedural motion; every other source is recorded people.
SYNTHETIC_SOURCES = ("synthetic", "paths")

Method = Callable[[np.ndarray], np.ndarray]


# --------------------------------------------------------------------------- computing


def run_batched(fn: Method, past: np.ndarray, batch: int, *extra: np.ndarray) -> np.ndarray:
    """``fn`` over ``past`` ``(W, P, 17, 3)`` in chunks of ``batch`` (the last one padded: one compile).

    ``extra``: arrays with the same first axis, chunked alongside (``fn(chunk, *extra_chunks)``).
    """
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    out = []
    for i in range(0, past.shape[0], batch):
        chunks = [a[i:i + batch] for a in (past, *extra)]
        n = chunks[0].shape[0]
        if n < batch and past.shape[0] > batch:
            chunks = [np.concatenate([c, np.repeat(c[-1:], batch - n, axis=0)]) for c in chunks]
        out.append(np.asarray(fn(*chunks))[:n])
    return np.concatenate(out)


def time_ms(fn: Method, history: np.ndarray, repeats: int) -> float:
    """Median wall time of ``fn(history)`` in ms over ``repeats`` calls, after one warm-up (compile) call."""
    fn(history)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        np.asarray(fn(history))
        ts.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(ts))


def methods_for(predictors: Mapping[str, object], future_len: int) -> dict[str, Method]:
    """``{label: fn}``: each predictor's ``predict(h).joints``, then the :data:`BASELINES`."""

    methods: dict[str, Method] = {label: (lambda h, p=p: p.predict(h).joints) for label, p in predictors.items()}
    methods["zero-velocity"] = lambda h: zero_velocity(h, future_len)
    methods["constant-velocity"] = lambda h: constant_velocity(h, future_len)
    methods["smoothed-constant-velocity"] = lambda h: smoothed_constant_velocity(h, future_len)
    return methods


def window_sets(clips_by_set: Mapping[str, Sequence], past_len: int, future_len: int, stride: int = 5,
                max_windows: int = 2000) -> dict[str, tuple[np.ndarray, np.ndarray, int]]:
    """``{name: (past (W, P, 17, 3), future (W, F, 17, 3), clips)}`` of each set's clips.

    At most ``max_windows`` windows a set, evenly spaced.  Empty sets and sets
    too short for one window are left out (the latter with a message on stderr).
    """

    out = {}
    for name, clips in clips_by_set.items():
        if not clips:
            continue
        try:
            past, future = windows(clips, past_len, future_len, stride=stride, skip_short=True)
        except ValueError as e:
            print(f"skipping {name}: {e}", file=sys.stderr)
            continue
        if past.shape[0] > max_windows:
            keep = np.linspace(0, past.shape[0] - 1, max_windows).astype(int)
            past, future = past[keep], future[keep]
        out[name] = (past, future, len(clips))
    return out


def per_frame_errors(preds: Mapping[str, np.ndarray], future: np.ndarray, fps: float = 10.0) -> dict:
    """Mean error at every predicted frame, per method.

    Args:
      preds: ``{label: (W, F, 17, 3)}`` predictions, metres.
      future: ``(W, F, 17, 3)`` the true future, metres.
      fps: frame rate of the windows (10 Hz).
    Returns:
      ``{"horizon_s": [1/fps, ..., F/fps], "pose": {label: [F]}, "traj": {label: [F]}}``: the 48-D pose
      error and the hip error (metres, ``metrics.pose_error_per_frame`` / ``traj_error_per_frame``) of
      frame ``t`` averaged over the windows; frame ``t`` lies ``(t + 1) / fps`` s after the last observed one.
    """

    out = {"horizon_s": [round((t + 1) / fps, 6) for t in range(future.shape[1])], "pose": {}, "traj": {}}
    for label, pred in preds.items():
        out["pose"][label] = [float(v) for v in np.asarray(metrics.pose_error_per_frame(pred, future)).mean(0)]
        out["traj"][label] = [float(v) for v in np.asarray(metrics.traj_error_per_frame(pred, future)).mean(0)]
    return out


def _gain(value: float, best: float) -> float | None:
    """``1 - value / best``: the fraction by which ``value`` is below ``best``; None when ``best`` is 0 (no ratio)."""
    return 1 - value / best if best > 0 else None


def steady_entry(preds: Mapping[str, np.ndarray], past: np.ndarray, future: np.ndarray) -> dict:
    """Steady-walker windows and each method's displacement ratio on them.

    Args:
      preds: ``{label: (W, F, 17, 3)}``; past ``(W, P, 17, 3)``; future ``(W, F, 17, 3)``; world, metres.
    Returns:
      ``{"windows": n, "ratio": {label: {"median", "mean"}}}``: n windows pass
      :func:`jaxfollow.metrics.steady_walker_windows`; the ratios are
      :func:`jaxfollow.metrics.displacement_ratio` on them (None when n is 0).
    """
    sel = metrics.steady_walker_windows(past, future)
    ratio, n = {}, 0
    for label, pred in preds.items():
        r = metrics.displacement_ratio(pred, past, future, select=sel)
        ratio[label], n = {"median": r["median"], "mean": r["mean"]}, r["windows"]  # n: the same windows for all
    return {"windows": int(n), "ratio": ratio}


def steady_markdown(steady: Mapping) -> str:
    """One line per set: the steady windows and each method's median (mean) predicted / true displacement."""
    if not steady.get("windows"):
        return "Steady walkers: no window.\n"
    parts = [f"{m} {r['median']:.2f} ({r['mean']:.2f})" for m, r in steady["ratio"].items()]
    return (f"Steady walkers ({steady['windows']} windows), predicted / true 2 s hip displacement, "
            f"median (mean): {', '.join(parts)}.\n")


def evaluate_set(methods: Mapping[str, Method], past: np.ndarray, future: np.ndarray, main: str, batch: int = 256,
                 repeats: int = 30, timing: dict[str, float] | None = None,
                 per_frame: bool = False) -> tuple[dict, dict[str, np.ndarray]]:
    """One set's table, horizon curves and improvement of ``main`` over the best baseline.

    Args:
      methods: ``{label: fn}`` with the :data:`REQUIRED_BASELINES` among them (:func:`methods_for`: all
        :data:`BASELINES`); the best baseline is the best of the :data:`BASELINES` present.
      past, future: ``(W, P, 17, 3)``, ``(W, F, 17, 3)`` world windows, metres.
      main: the label whose gain over the best baseline is reported.
      timing: ``{label: ms}`` already measured; labels missing from it are timed and added (in place).
      per_frame: add ``entry["per_frame"]`` (:func:`per_frame_errors`).
    Returns:
      ``(entry, predictions)``: entry ``{"windows", "table", "per_horizon", "improvement", "steady"}``
      (and ``"per_frame"``), predictions ``{label: (W, F, 17, 3)}``.  An improvement is None where the
      best baseline's error is 0 (a person standing exactly still).  ``"steady"``: ``{"windows": n,
      "ratio": {label: {"median", "mean"}}}`` (:func:`steady_entry`).
    """

    missing = [b for b in (main, *REQUIRED_BASELINES) if b not in methods]
    if missing:
        raise ValueError(f"evaluate_set: no method {missing[0]!r} (have {', '.join(methods)})")
    timing = {} if timing is None else timing
    rows, pose, traj, preds = {}, {}, {}, {}
    for label, fn in methods.items():
        pred = run_batched(fn, past, batch)
        preds[label] = pred
        if label not in timing:
            timing[label] = time_ms(fn, past[:1], repeats)
        rows[label] = {**metrics.summary(pred, future), "inference_ms": timing[label]}
        pose[label] = metrics.per_horizon(pred, future, "pose")
        traj[label] = metrics.per_horizon(pred, future, "traj")
    best_pose = min(rows[b]["ade_pose"] for b in BASELINES if b in rows)
    best_traj = min(rows[b]["ade_traj"] for b in BASELINES if b in rows)
    entry = {
        "windows": int(past.shape[0]),
        "table": rows,
        "per_horizon": {"pose": {k: {str(h): v for h, v in c.items()} for k, c in pose.items()},
                        "traj": {k: {str(h): v for h, v in c.items()} for k, c in traj.items()}},
        "improvement": {"ade_pose_vs_best_baseline": _gain(rows[main]["ade_pose"], best_pose),
                        "ade_traj_vs_best_baseline": _gain(rows[main]["ade_traj"], best_traj)},
        "steady": steady_entry(preds, past, future),
    }
    if per_frame:
        entry["per_frame"] = per_frame_errors(preds, future)
    return entry, preds


def evaluate(methods: Mapping[str, Method], sets: Mapping[str, tuple[np.ndarray, np.ndarray, int]], main: str,
             batch: int = 256, repeats: int = 30, on_set: Callable | None = None,
             timing: dict[str, float] | None = None, per_frame: bool = False) -> dict:
    """Every set of :func:`window_sets`: ``{name: {"windows", "clips", "table", "per_horizon", "improvement"}}``.

    Each method is timed once (on the first set, unless ``timing`` already holds
    it; ``timing`` ``{label: ms}`` is filled in place).  ``on_set(name, past,
    future, predictions, entry)``, if given, is called after each set
    (figures).  ``per_frame``: each entry gets ``"per_frame"`` (:func:`per_frame_errors`).
    """
    timing = {} if timing is None else timing
    out = {}
    for name, (past, future, n_clips) in sets.items():
        entry, preds = evaluate_set(methods, past, future, main, batch=batch, repeats=repeats, timing=timing,
                                    per_frame=per_frame)
        out[name] = {"windows": entry["windows"], "clips": int(n_clips), **{k: v for k, v in entry.items() if k != "windows"}}
        if on_set is not None:
            on_set(name, past, future, preds, out[name])
    return out


#: Body-tracker conditions of :func:`evaluate_faults` (``tracker_faults`` keywords): 2 cm and 5 cm of joint
#: jitter, 10 % of the joints missing.
FAULTS: dict[str, dict[str, float]] = {"jitter 2 cm": {"jitter_m": 0.02}, "jitter 5 cm": {"jitter_m": 0.05},
                                        "10 % missing": {"missing": 0.1}}


def _ades(pred: np.ndarray, future: np.ndarray) -> dict[str, float]:
    return {"ade_pose": float(metrics.ade_pose(pred, future)), "ade_traj": float(metrics.ade_traj(pred, future))}


def evaluate_faults(predictors: Mapping[str, object], past: np.ndarray, future: np.ndarray,
                    faults: Mapping[str, Mapping[str, float]] = FAULTS, batch: int = 256, seed: int = 0,
                    clean: Mapping[str, Mapping[str, float]] | None = None) -> dict:
    """Pose and trajectory ADE of every predictor and baseline with a body tracker's faults on the history.

    Each condition (``{name: tracker_faults keywords}``, :data:`FAULTS`) is drawn
    once with a fixed key (``seed``, folded with the condition's index), the
    same draw for every method: Gaussian joint jitter of ``jitter_m`` metres,
    and joints missing with probability ``missing``.  A predictor gets the
    history as a tracker gives it, NaN at the missing joints, with the mask
    (``predict(history, valid=mask)``); a baseline gets the history completed
    by the same rule (:func:`jaxfollow.data.tracker.fill_missing`).

    Args:
      predictors: ``{label: jaxfollow.Predictor}``.
      past, future: ``(W, P, 17, 3)``, ``(W, F, 17, 3)`` world windows, metres.
      clean: the ADEs on the fault-free history already measured (``{method: {"ade_pose", "ade_traj", ...}}``,
        an :func:`evaluate_set` table): the clean row is taken from it instead of predicting again.
    Returns:
      ``{"clean" | condition: {method: {"ade_pose", "ade_traj"}}}`` (metres).
    """
    baselines = methods_for({}, future.shape[1])
    conditions = {"clean": {}, **dict(faults)}
    out = {}
    if clean is not None:
        out["clean"] = {m: {k: float(clean[m][k]) for k in ("ade_pose", "ade_traj")} for m in (*predictors, *baselines)}
    for i, (cond, kw) in enumerate(conditions.items()):
        if cond in out:
            continue
        filled, valid = tracker_faults(past, jax.random.fold_in(jax.random.PRNGKey(seed), i), **kw)
        filled, valid = np.asarray(filled), np.asarray(valid)
        seen = np.where(valid[..., None], filled, np.nan).astype(past.dtype)
        rows = {label: _ades(run_batched(lambda h, v, p=p: p.predict(h, valid=v).joints, seen, batch, valid), future)
                for label, p in predictors.items()}
        rows.update({label: _ades(run_batched(fn, filled, batch), future) for label, fn in baselines.items()})
        out[cond] = rows
    return out


def faults_markdown(faults: Mapping[str, Mapping], title: str) -> str:
    """One set's :func:`evaluate_faults` as a table: a row per method, pose and trajectory ADE per condition."""
    conds = list(faults)
    methods = list(next(iter(faults.values())))
    rows = [{"method": m, **{f"{c} {k}": faults[c][m][f"ade_{k}"] for c in conds for k in ("pose", "traj")}}
            for m in methods]
    cols = ["method"] + [f"{c} {k}" for c in conds for k in ("pose", "traj")]
    return section(title, markdown_table(rows, cols, formats={c: ".3f" for c in cols[1:]},
                                         align=["left"] + ["right"] * (len(cols) - 1)))


def is_real_source(name: str) -> bool:
    """Whether a set name is one recorded source: not procedural (:data:`SYNTHETIC_SOURCES`), not the union ``"all"``.

    ``"cmu"``, ``"bvh:/data/x"``, ``"h36m:/d.npz"``: True; ``"synthetic"``, ``"synthetic:160"``, ``"paths"``, ``"all"``: False.
    """
    return name != "all" and name.partition(":")[0].strip().lower() not in SYNTHETIC_SOURCES


def has_real_source(data_specs: str | Sequence[str]) -> bool:
    """Whether ``--data`` specs (``"synthetic,cmu"`` or a list of such) name a recorded source (:func:`is_real_source`)."""
    groups = [data_specs] if isinstance(data_specs, str) else list(data_specs)
    return any(is_real_source(s.strip()) for g in groups for s in str(g).split(",") if s.strip())


def subjects_of(clips: Sequence) -> list[str]:
    """The distinct non-empty ``clip.subject`` s of ``clips``, numbers in numeric order (``"8"`` before ``"16"``)."""
    def key(s: str):
        return [(0, int(p), "") if p.isdigit() else (1, 0, p) for p in re.split(r"(\d+)", s) if p]

    return sorted({c.subject for c in clips if c.subject}, key=key)


def group_clips(clips: Sequence, kind_fn: Callable) -> dict[str, list]:
    """``{kind: [clip, ...]}`` with ``kind = kind_fn(clip)``.

    Kinds in the order of :data:`jaxfollow.data.MOTION_KINDS`, then any others
    alphabetically; clips keep their order within a kind.

    Raises:
      ValueError: ``kind_fn`` gives something other than a non-empty string (the clip is named).
    """

    groups: dict[str, list] = {}
    for clip in clips:
        kind = kind_fn(clip)
        if not isinstance(kind, str) or not kind:
            raise ValueError(f"kind_fn gave {kind!r} for clip {getattr(clip, 'name', '?')!r}; it must return a non-empty str")
        groups.setdefault(kind, []).append(clip)
    order = {k: i for i, k in enumerate(MOTION_KINDS)}
    return {k: groups[k] for k in sorted(groups, key=lambda k: (order.get(k, len(order)), k))}


def evaluate_by_kind(methods: Mapping[str, Method], clips: Sequence, kind_fn: Callable, past_len: int,
                     future_len: int, main: str, stride: int = 5, max_windows: int = 2000, batch: int = 256,
                     repeats: int = 30, timing: dict[str, float] | None = None, per_frame: bool = True) -> dict:
    """One source's clips evaluated per motion kind.

    Returns ``{kind: {"windows", "clips", "table", "per_horizon", "improvement", "per_frame"}}``
    (``"per_frame"`` when ``per_frame``), entries as in :func:`evaluate`.

    The clips are grouped by ``kind_fn(clip) -> str`` (:func:`group_clips`; e.g.
    :func:`jaxfollow.data.motion_kind`) and each group cut into windows like a
    set of :func:`window_sets` (``stride``, at most ``max_windows`` a group;
    groups without a whole window are left out, with a message on stderr).
    Every group's table holds every method of ``methods``, the baselines
    among them; ``"windows"`` and ``"clips"`` count the group's own.
    ``timing``: as in :func:`evaluate` (pass the source's to time each method once).
    """
    sets = window_sets(group_clips(clips, kind_fn), past_len, future_len, stride=stride, max_windows=max_windows)
    return evaluate(methods, sets, main, batch=batch, repeats=repeats, timing=timing, per_frame=per_frame)


# --------------------------------------------------------------------------- tables


def table_markdown(rows: Mapping[str, Mapping[str, float]], title: str, columns: Sequence[str] = COLUMNS,
                   note: str = "") -> str:
    """One ``### title`` table: a row per method, the metric columns (3 decimals; ms 2; absent ``—``).

    ``note``: a paragraph between the heading and the table (none when empty).
    """
    body = markdown_table(
        [{"method": name, **r} for name, r in rows.items()], ["method", *columns],
        headers=HEADERS, formats={c: (".2f" if c == "inference_ms" else ".3f") for c in columns},
        missing="—", align=["left"] + ["right"] * len(columns))
    return section(title, f"{note}\n\n{body}" if note else body)


def kind_table_markdown(by_kind: Mapping[str, Mapping], main: str, title: str) -> str:
    """A ``#### title`` table of :func:`evaluate_by_kind`: a row per motion kind, every method's ADE in it.

    Columns: kind, windows, clips, ADE pose of each method (the baselines
    among them), ADE traj of each method, and ``main``'s ADE over the best
    baseline's for pose and trajectory (below 1: ``main`` is better; ``—``
    where the best baseline's error is 0), the kind's steady-walker windows and
    ``main``'s median displacement ratio on them (:func:`steady_entry`; ``—`` without any).
    """
    if not by_kind:
        return section(title, "No motion kind has a whole window.", level=4)
    labels = list(next(iter(by_kind.values()))["table"])
    rows = []
    for kind, e in by_kind.items():
        t, g = e["table"], e["improvement"]
        rows.append({"kind": kind, "windows": e["windows"], "clips": e["clips"],
                     **{f"pose:{m}": t[m]["ade_pose"] for m in labels}, **{f"traj:{m}": t[m]["ade_traj"] for m in labels},
                     **{f"ratio_{k}": None if g[f"ade_{k}_vs_best_baseline"] is None else 1 - g[f"ade_{k}_vs_best_baseline"]
                        for k in ("pose", "traj")},
                     "steady": (e.get("steady") or {}).get("windows"),
                     "steady_ratio": ((e.get("steady") or {}).get("ratio") or {}).get(main, {}).get("median")})
    value_cols = [f"pose:{m}" for m in labels] + [f"traj:{m}" for m in labels] + ["ratio_pose", "ratio_traj"]
    headers = {"kind": "motion kind", **{f"pose:{m}": f"ADE pose {m}" for m in labels},
               **{f"traj:{m}": f"ADE traj {m}" for m in labels},
               "ratio_pose": f"pose {main} / best baseline", "ratio_traj": f"traj {main} / best baseline",
               "steady": "steady windows", "steady_ratio": f"steady {main} displacement ratio"}
    body = markdown_table(rows, ["kind", "windows", "clips", *value_cols, "steady", "steady_ratio"], headers=headers,
                          formats={"ratio_pose": ".2f", "ratio_traj": ".2f", "steady_ratio": ".2f",
                                   **{c: ".3f" for c in value_cols[:-2]}},
                          missing="—", align=["left", "right", "right"] + ["right"] * (len(value_cols) + 2))
    return section(title, f"ADE (m) on the windows of the clips of each motion kind.\n\n{body}", level=4)


def _percent(gain: float | None) -> str:
    return "—" if gain is None else f"{100 * gain:+.1f} %"


def motion_markdown(result: dict, past_len: int, future_len: int) -> str:
    """``motion_table.md``: the title, then per set its table and the main (first) predictor's gain.

    A set with ``"subjects"`` names them above its table; one with ``"by_kind"``
    (:func:`evaluate_by_kind`) gets its :func:`kind_table_markdown` below.
    ``result``: the :func:`evaluate_checkpoints` dict; ``past_len``, ``future_len``: frames at 10 Hz.
    """
    main = next(iter(result["checkpoints"]))
    md = [f"# Motion prediction ({result['split']} split, {past_len} observed -> {future_len} predicted frames at 10 Hz)\n"]
    for name, s in result["sets"].items():
        note = f"{result['split'].capitalize()} subjects: {', '.join(s['subjects'])}." if s.get("subjects") else ""
        md.append(table_markdown(s["table"], f"{name}: {s['windows']} windows from {s['clips']} clips", note=note))
        pose, traj = (_percent(s["improvement"][f"ade_{k}_vs_best_baseline"]) for k in ("pose", "traj"))
        md.append(f"{main}: ADE pose {pose}, ADE traj {traj} lower than the best baseline.\n")
        if "steady" in s:
            md.append(steady_markdown(s["steady"]))
        if "by_kind" in s:
            md.append(kind_table_markdown(s["by_kind"], main, f"{name} by motion kind"))
        if "faults" in s:
            md.append(faults_markdown(s["faults"], f"{name} with body-tracker faults on the history (ADE, m)"))
    return "\n".join(md)


def ablation(result: dict) -> tuple[dict, str]:
    """Thesis Table 2.4 form: the predictors' rows of every set (no baselines) -> ``(json dict, markdown)``."""
    labels = list(result["checkpoints"])
    ab, md = {}, ["# Ablation (thesis Table 2.4 form)\n"]
    for name, s in result["sets"].items():
        rows = {label: s["table"][label] for label in labels}
        ab[name] = rows
        md.append(table_markdown(rows, f"{name}: {s['windows']} windows"))
    return ab, "\n".join(md)


def write_tables(result: dict, out_dir: str | Path, past_len: int, future_len: int) -> list[Path]:
    """``motion_table.md`` / ``.json``, plus ``ablation_table.md`` / ``.json`` with 2+ predictors; returns the paths.

    ``result``: the :func:`evaluate_checkpoints` dict; ``past_len``, ``future_len``: the window, frames.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "motion_table.md", out / "motion_table.json"]
    written[0].write_text(motion_markdown(result, past_len, future_len))
    written[1].write_text(json.dumps(result, indent=2))
    if len(result["checkpoints"]) > 1:
        ab, md = ablation(result)
        (out / "ablation_table.md").write_text(md)
        (out / "ablation_table.json").write_text(json.dumps(ab, indent=2))
        written += [out / "ablation_table.md", out / "ablation_table.json"]
    return written


# --------------------------------------------------------------------------- the whole job


def load_checkpoint_sets(checkpoints: Sequence[tuple[str, str]], data_specs: Sequence[str], split: str = "test",
                         stride: int = 5, max_windows: int = 2000,
                         data_overrides: Mapping | None = None) -> tuple[dict, dict, dict]:
    """``(predictors, clips, sets)`` of an evaluation over checkpoints.

    ``predictors``: ``{label: jaxfollow.Predictor}`` of ``checkpoints``
    (``(path, label)`` pairs); ``clips``: ``{source: clips}`` of ``split``
    (one of :data:`SPLITS`; ``"all"``: train, val and test together, with the
    config's named test/validation subjects and oversampling dropped, so that
    a source the model never saw can be loaded whole) as the first checkpoint's config assigns them (plus ``"all"`` with two
    or more sources), its data section updated by ``data_overrides``
    (``{key: value}``, e.g. ``{"test_subjects": ["86"]}``); ``sets``: their
    :func:`window_sets`.

    Raises:
      ValueError: no checkpoints, or an unknown split.
    """

    if not checkpoints:
        raise ValueError("give at least one --checkpoint")
    if split not in SPLITS:
        raise ValueError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
    predictors = {label: jaxfollow.load_predictor(path) for path, label in checkpoints}
    ref = next(iter(predictors.values()))
    config = dict(ref.config)
    data = dict(config.get("data") or {})
    if split == "all":
        data.update(test_subjects=[], val_subjects=[], oversample=None)
    config["data"] = {**data, **dict(data_overrides or {})}
    sources = load_data(list(data_specs), config, strict_subjects=False).sources
    if split == "all":
        clips = {name: [c for part in parts for c in part] for name, parts in sources.items()}
    else:
        idx = {"train": 0, "val": 1, "test": 2}[split]
        clips = {name: parts[idx] for name, parts in sources.items()}
    if len(clips) > 1:
        clips["all"] = [c for cs in clips.values() for c in cs]
    return predictors, clips, window_sets(clips, ref.past_len, ref.future_len, stride=stride, max_windows=max_windows)


def evaluate_checkpoints(checkpoints: Sequence[tuple[str, str]], data_specs: Sequence[str], out_dir: str | Path,
                         split: str = "test", stride: int = 5, max_windows: int = 2000, batch: int = 256,
                         repeats: int = 30, figures: bool = True, n_figure: int = 3,
                         kind_fn: Callable | None = None, data_overrides: Mapping | None = None,
                         faults: Mapping[str, Mapping[str, float]] | None = None) -> dict:
    """Evaluate trained predictors ``[(run dir, label)]`` and the baselines; write tables (and figures).

    ``data_overrides``: keys of the first checkpoint's data section to change for the split
    (:func:`load_checkpoint_sets`).

    The clips of ``split`` of each data source (and of all together, with 2+
    sources) are those the first checkpoint's config assigns to it
    (``training.load_data``).  Returns the ``motion_table.json`` dict:
    ``{"split", "stride", "units", "checkpoints": {label: {"path", "step", "which"}},
    "sets": {name: {"windows", "clips", "table", "per_horizon", "improvement"}}}``.

    With ``kind_fn`` (``MotionClip -> str``, e.g. :func:`jaxfollow.data.motion_kind`)
    every set also gets ``"per_frame"`` (:func:`per_frame_errors`; the horizon
    figures then plot every predicted frame), and every recorded source
    (:func:`is_real_source`) ``"subjects"`` (:func:`subjects_of` its clips,
    when they carry any) and ``"by_kind"`` (:func:`evaluate_by_kind`), which
    ``motion_table.md`` shows.  Without it the result is as above.  With
    ``faults`` (e.g. :data:`FAULTS`) every set also gets ``"faults"``
    (:func:`evaluate_faults`: the ADEs with a body tracker's jitter and missing
    joints on the history), shown below its table.

    Raises:
      ValueError: no checkpoints, or an unknown split.
    """
    predictors, clips, sets = load_checkpoint_sets(checkpoints, data_specs, split, stride, max_windows, data_overrides)
    ref = next(iter(predictors.values()))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    main = next(iter(predictors))

    def on_set(name, past, future, preds, entry):
        if figures:
            write_figures(out, name, past, future, preds, main, entry["per_horizon"], n_figure,
                          per_frame=entry.get("per_frame"))

    methods, timing = methods_for(predictors, ref.future_len), {}
    result = {"split": split, "stride": stride, "units": UNITS,
              "checkpoints": {label: {"path": str(p.path), "step": p.step, "which": p.which, "max_samples": p.max_samples}
                              for label, p in predictors.items()},
              "sets": evaluate(methods, sets, main, batch=batch, repeats=repeats, on_set=on_set, timing=timing,
                               per_frame=kind_fn is not None)}
    if kind_fn is not None:
        for name, entry in result["sets"].items():
            if not is_real_source(name):
                continue
            if subjects_of(clips[name]):
                entry["subjects"] = subjects_of(clips[name])
            entry["by_kind"] = evaluate_by_kind(methods, clips[name], kind_fn, ref.past_len, ref.future_len, main,
                                                stride=stride, max_windows=max_windows, batch=batch, repeats=repeats,
                                                timing=timing)
    if faults:
        for name, (past, future, _) in sets.items():
            result["sets"][name]["faults"] = evaluate_faults(predictors, past, future, faults, batch=batch,
                                                             clean=result["sets"][name]["table"])
    write_tables(result, out, ref.past_len, ref.future_len)
    return result


__all__ = ["BASELINES", "COLUMNS", "FAULTS", "HEADERS", "REQUIRED_BASELINES", "SPLITS", "SYNTHETIC_SOURCES", "ablation", "evaluate",
           "evaluate_by_kind", "evaluate_checkpoints", "evaluate_faults", "faults_markdown", "evaluate_set", "load_checkpoint_sets", "group_clips", "has_real_source", "is_real_source",
           "kind_table_markdown", "methods_for", "motion_markdown", "per_frame_errors", "run_batched",
           "steady_entry", "steady_markdown", "subjects_of", "table_markdown", "time_ms", "window_sets", "write_tables"]
