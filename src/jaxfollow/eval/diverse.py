"""Diverse motion prediction tables: thesis Table 2.1 (3D pose) and Table 2.2 (full 3D motion), §2.2.3.

Every method gives ``S`` samples per window: ``(W, P, 17, 3) -> (W, S, F, 17, 3)``
world joints in metres (:func:`sample_methods`: a diverse predictor ``N``
samples, a deterministic one such as STPOTR and the zero/constant-velocity
baselines one).  :func:`diverse_metrics` computes, per method (``jaxfollow.metrics``):

* ``apd``: average pairwise distance of the ``S`` pose sequences (None for ``S = 1``).
* ``ade_pose`` / ``fde_pose``: best-of-S 48-D pose error, the sample picked by
  the pose error itself (Γ of §2.2.3 over the whole sequence for ADE, the
  final frame for FDE); ``ade_traj`` / ``fde_traj``: the hip error of *that*
  sample (thesis §2.2.3: Γ comes from the pose, then both are reported).
* ``made_*`` / ``mfde_*``: the same against every future of the window's
  multimodal ground truth (:func:`jaxfollow.metrics.multimodal_ground_truth`:
  the windows whose last observed pose lies within 0.5 m, 48-D, of this
  one's), averaged over that set, then over windows.  For the trajectory the
  other windows' hip futures are moved so that their last observed hip lies
  on this window's (translation only: a close hip-relative world pose already
  faces the same way), so they are displacements, not far-away places.  The
  pose part equals :func:`jaxfollow.metrics.made` / ``mfde``.

The thesis leaves APD/MADE/MFDE of deterministic models out ("NA"); here
MADE/MFDE are computed for every row (with one sample) and only APD is NA.
"""

from __future__ import annotations

from typing import Callable, Mapping, Sequence

import numpy as np

from jaxfollow import metrics, skeleton
from jaxfollow.eval.motion import load_checkpoint_sets, run_batched
from jaxfollow.eval.motion_figures import slug
from jaxfollow.eval.tables import markdown_table, section
from jaxfollow.models.baselines import constant_velocity, zero_velocity
from jaxfollow.viz.motion import plot_end_poses, plot_sample_paths

SampleMethod = Callable[[np.ndarray], np.ndarray]

#: Table 2.1 (3D pose) columns and Table 2.2 (full motion) columns.
POSE_COLUMNS = ("apd", "ade_pose", "fde_pose", "made_pose", "mfde_pose")
MOTION_COLUMNS = ("apd", "ade_pose", "ade_traj", "fde_pose", "fde_traj", "made_pose", "made_traj", "mfde_pose",
                  "mfde_traj")
HEADERS = {"apd": "APD ↑", "ade_pose": "ADE pose", "ade_traj": "ADE traj", "fde_pose": "FDE pose",
           "fde_traj": "FDE traj", "made_pose": "MADE pose", "made_traj": "MADE traj", "mfde_pose": "MFDE pose",
           "mfde_traj": "MFDE traj", "samples": "N"}
BASELINES = ("zero-velocity", "constant-velocity")


def sample_methods(predictors: Mapping[str, object], future_len: int, n_samples: int = 10,
                   seed: int = 0) -> dict[str, SampleMethod]:
    """``{label: fn}``, ``fn(past (W, P, 17, 3)) -> (W, S, F, 17, 3)``; the two baselines last.

    A predictor with ``max_samples`` 1 (STPOTR) gives one sample; any other
    ``min(n_samples, max_samples)`` samples, drawn with ``PRNGKey(seed)``
    folded with a call counter (DMMGAN ignores the key; DLow draws ε from it).
    """
    import jax


    methods: dict[str, SampleMethod] = {}
    for label, p in predictors.items():
        m = p.max_samples
        n = 1 if m == 1 else (n_samples if m is None else min(n_samples, m))
        calls = iter(range(1 << 30))
        methods[label] = (lambda h, p=p, n=n, calls=calls:
                          p.predict(h, n_samples=n, key=jax.random.fold_in(jax.random.PRNGKey(seed), next(calls))).joints)
    methods["zero-velocity"] = lambda h: zero_velocity(h, future_len)[:, None]
    methods["constant-velocity"] = lambda h: constant_velocity(h, future_len)[:, None]
    return methods


def _check(samples: np.ndarray, past: np.ndarray, future: np.ndarray) -> None:
    if samples.ndim != 5 or samples.shape[-2:] != (17, 3):
        raise ValueError(f"samples must be (W, S, F, 17, 3), got {samples.shape}")
    if past.ndim != 4 or future.ndim != 4 or not (samples.shape[0] == past.shape[0] == future.shape[0]):
        raise ValueError(f"samples {samples.shape}, past {past.shape} and future {future.shape} must cover the same windows")
    if samples.shape[2:] != future.shape[1:]:
        raise ValueError(f"samples {samples.shape} and future {future.shape} disagree in frames or joints")


def multimodal_errors(samples: np.ndarray, past: np.ndarray, future: np.ndarray,
                      groups: Sequence[np.ndarray]) -> dict[str, float]:
    """MADE / MFDE of pose and trajectory (module docstring), metres.

    Args:
      samples: ``(W, S, F, 17, 3)``; past ``(W, P, 17, 3)``; future ``(W, F, 17, 3)``.
      groups: per window the indices of its multimodal ground truth (``metrics.multimodal_ground_truth``).
    Returns:
      ``{"made_pose", "made_traj", "mfde_pose", "mfde_traj"}``.
    """

    samples, past, future = (np.asarray(x, np.float32) for x in (samples, past, future))
    _check(samples, past, future)
    if len(groups) != samples.shape[0]:
        raise ValueError(f"{len(groups)} groups for {samples.shape[0]} windows")
    last_hip = past[:, -1, skeleton.ROOT]  # (W, 3)
    acc = {k: [] for k in ("made_pose", "made_traj", "mfde_pose", "mfde_traj")}
    for w, idx in enumerate(groups):
        gt = future[idx].copy()  # (G, F, 17, 3): each future moved onto this window's last hip
        gt += (last_hip[w] - last_hip[idx])[:, None, None, :]
        s = samples[w][None]  # (1, S, F, 17, 3)
        pose = np.asarray(metrics.pose_error_per_frame(s, gt[:, None]))  # (G, S, F)
        traj = np.asarray(metrics.traj_error_per_frame(s, gt[:, None]))
        for kind, pose_err, traj_err in (("made", pose.mean(-1), traj.mean(-1)), ("mfde", pose[..., -1], traj[..., -1])):
            best = np.argmin(pose_err, axis=-1)[:, None]  # per ground truth, the sample by pose
            acc[f"{kind}_pose"].append(np.take_along_axis(pose_err, best, -1).mean())
            acc[f"{kind}_traj"].append(np.take_along_axis(traj_err, best, -1).mean())
    return {k: float(np.mean(v)) for k, v in acc.items()}


def diverse_metrics(samples: np.ndarray, past: np.ndarray, future: np.ndarray,
                    groups: Sequence[np.ndarray] | None = None) -> dict[str, float | int | None]:
    """The Table 2.2 row of one method on one set of windows (module docstring), metres.

    ``samples (W, S, F, 17, 3)``, ``past (W, P, 17, 3)``, ``future (W, F, 17, 3)``;
    ``groups`` default :func:`jaxfollow.metrics.multimodal_ground_truth` of ``past``.
    Returns the :data:`MOTION_COLUMNS` plus ``samples`` (``S``); ``apd`` is None for ``S = 1``.
    """

    samples, past, future = (np.asarray(x, np.float32) for x in (samples, past, future))
    _check(samples, past, future)
    groups = metrics.multimodal_ground_truth(past) if groups is None else groups
    bon = lambda m, sel: float(metrics.best_of_n(samples, future, m, select=sel))
    row = {"samples": int(samples.shape[1]),
           "apd": float(metrics.apd(samples)) if samples.shape[1] >= 2 else None,
           "ade_pose": bon(metrics.ade_pose, None), "ade_traj": bon(metrics.ade_traj, metrics.ade_pose),
           "fde_pose": bon(metrics.fde_pose, None), "fde_traj": bon(metrics.fde_traj, metrics.fde_pose)}
    return row | multimodal_errors(samples, past, future, groups)


def evaluate_diverse(methods: Mapping[str, SampleMethod], sets: Mapping[str, tuple], batch: int = 64,
                     on_set: Callable | None = None, progress: bool = False) -> dict:
    """Every set: ``{name: {"windows", "clips", "table": {label: row}}}`` (rows of :func:`diverse_metrics`).

    ``sets``: ``{name: (past, future, clips)}`` as :func:`jaxfollow.eval.motion.window_sets` gives.
    ``on_set(name, past, future, samples, entry)`` after each set (figures);
    ``samples`` is ``{label: (W, S, F, 17, 3)}``.
    """
    from tqdm import tqdm


    out = {}
    bar = tqdm(total=len(sets) * len(methods), desc="diverse eval", unit="method", disable=not progress)
    for name, (past, future, n_clips) in sets.items():
        groups = metrics.multimodal_ground_truth(past)
        table, samples = {}, {}
        for label, fn in methods.items():
            bar.set_postfix_str(f"{name}: {label}")
            samples[label] = run_batched(fn, past, batch)
            table[label] = diverse_metrics(samples[label], past, future, groups)
            bar.update()
        out[name] = {"windows": int(past.shape[0]), "clips": int(n_clips),
                     "multimodal_mean_size": float(np.mean([len(g) for g in groups])), "table": table}
        if on_set is not None:
            on_set(name, past, future, samples, out[name])
    bar.close()
    return out


def _table(rows: Mapping[str, Mapping], columns: Sequence[str], title: str, note: str = "") -> str:
    body = markdown_table([{"method": k, **v} for k, v in rows.items()], ["method", "samples", *columns],
                          headers=HEADERS, formats={c: ".3f" for c in columns}, missing="NA",
                          align=["left", "right"] + ["right"] * len(columns))
    return section(title, f"{note}\n\n{body}" if note else body)


def tables_markdown(result: Mapping, level: int = 2) -> str:
    """Tables 2.1 and 2.2 of every set of an :func:`evaluate_diverse` result (``result["sets"]``)."""
    n = result.get("n_samples")
    md = []
    for name, s in result["sets"].items():
        head = f"{name}: {s['windows']} windows from {s['clips']} clips"
        md.append(f"{'#' * level} {head}\n")
        note = (f"Best-of-N (N = {n} for the diverse models, 1 for the rest); metres; multimodal ground truth "
                f"{s['multimodal_mean_size']:.1f} futures per window on average. APD: NA with one sample.")
        md.append(_table(s["table"], POSE_COLUMNS, f"Table 2.1 form (3D pose): {name}", note))
        md.append(_table(s["table"], MOTION_COLUMNS, f"Table 2.2 form (full 3D motion): {name}"))
    return "\n".join(md)


def write_sample_figures(out_dir, name: str, past: np.ndarray, future: np.ndarray, samples: np.ndarray, label: str,
                         n: int = 3) -> list[str]:
    """``end_poses_<set>.png`` (Fig. 2.11 form) and ``hip_paths_<set>.png`` of ``n`` evenly spaced windows.

    ``samples (W, S, F, 17, 3)`` of the method ``label``; returns the file names written in ``out_dir``.
    """
    from pathlib import Path


    out = Path(out_dir)
    pick = np.linspace(0, past.shape[0] - 1, min(n, past.shape[0])).astype(int)
    ade = np.asarray(metrics.best_of_n(samples[pick], future[pick], metrics.ade_pose, reduce=False))
    titles = [f"{name} #{i} ({label}, best-of-{samples.shape[1]} ADE pose {a:.3f} m)" for i, a in zip(pick, ade)]
    files = [f"end_poses_{slug(name)}.png", f"hip_paths_{slug(name)}.png"]
    plot_end_poses(past[pick], future[pick], samples[pick], titles).savefig(out / files[0], dpi=90)
    plot_sample_paths(past[pick], future[pick], samples[pick], titles).savefig(out / files[1], dpi=90)
    return files


def write_tables(result: Mapping, out_dir) -> list:
    """``diverse_tables.md`` (:func:`tables_markdown`) and ``diverse_tables.json`` in ``out_dir``; returns the paths."""
    import json
    from pathlib import Path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "diverse_tables.md", out / "diverse_tables.json"]
    paths[0].write_text(tables_markdown(result) + "\n")
    paths[1].write_text(json.dumps(result, indent=2))
    return paths


def evaluate_diverse_checkpoints(checkpoints: Sequence[tuple[str, str]], data_specs: Sequence[str], out_dir,
                                 split: str = "test", stride: int = 5, max_windows: int = 300, batch: int = 64,
                                 n_samples: int = 10, figures: bool = True, n_figure: int = 3,
                                 progress: bool = False, data_overrides: Mapping | None = None) -> dict:
    """Tables 2.1/2.2 of trained predictors ``[(run dir, label)]`` and the baselines; writes them (and figures).

    The windows are those of :func:`jaxfollow.eval.motion.evaluate_checkpoints`
    (the ``split`` clips of each source that the first checkpoint's config
    assigns, and all together with 2+ sources; at most ``max_windows`` a set).
    Figures show the first checkpoint that draws several samples.  Returns
    ``{"n_samples", "split", "units", "checkpoints", "sets", "figures"}``.

    Raises:
      ValueError: no checkpoints, or an unknown split.
    """
    from pathlib import Path


    predictors, _, sets = load_checkpoint_sets(checkpoints, data_specs, split, stride, max_windows, data_overrides)
    ref = next(iter(predictors.values()))
    shown = next((k for k, p in predictors.items() if p.max_samples != 1), next(iter(predictors)))
    fig_files = {}

    def on_set(name, past, future, samples, entry):
        if figures:
            fig_files[name] = write_sample_figures(out_dir, name, past, future, samples[shown], shown, n_figure)

    Path(out_dir).mkdir(parents=True, exist_ok=True)
    result = {"n_samples": n_samples, "split": split, "units": "metres",
              "checkpoints": {k: {"path": str(p.path), "step": p.step, "which": p.which} for k, p in predictors.items()},
              "sets": evaluate_diverse(sample_methods(predictors, ref.future_len, n_samples), sets, batch=batch,
                                       on_set=on_set, progress=progress)}
    result["figures"] = fig_files
    write_tables(result, out_dir)
    return result


__all__ = ["BASELINES", "HEADERS", "MOTION_COLUMNS", "POSE_COLUMNS", "diverse_metrics", "evaluate_diverse",
           "evaluate_diverse_checkpoints", "multimodal_errors", "sample_methods", "tables_markdown",
           "write_sample_figures", "write_tables"]
