#!/usr/bin/env python
"""Evaluate motion predictors: the Table 2.3 / Table 2.4 style tables, figures and horizon curves.

    python scripts/evaluate_motion.py --checkpoint runs/demo/stpotr --data synthetic,cmu --out runs/demo/eval
    # ablation table (thesis Table 2.4): several checkpoints with labels
    python scripts/evaluate_motion.py --checkpoint runs/a=Ours --checkpoint runs/b="No shared attention" \\
        --data h36m:/data/h36m.npz --out runs/ablation

For each data source (and all together) the test clips are those the
checkpoint's config leaves out of training (same split seed/fractions as
``train_stpotr.py``).  Rows: each checkpoint, zero-velocity and
constant-velocity (thesis §2.2.3, §2.3.2.4).  Columns (metres, thesis form,
``jaxfollow.metrics``): ADE/FDE of the 48-D pose, ADE/FDE of the hip
trajectory, MPJPE (hip-relative, per joint), and inference time per call for
one history (ms, median, on this machine's default JAX device).

Outputs in --out: ``motion_table.md`` / ``.json``, ``ablation_table.md`` /
``.json`` (with 2+ checkpoints), ``predictions_<source>.png`` (observed, true
and predicted skeletons with the hip path, like thesis Fig. 2.15),
``horizon_<source>.png`` (error against horizon, pose and trajectory).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

import numpy as np

COLUMNS = ("ade_pose", "fde_pose", "ade_traj", "fde_traj", "mpjpe", "inference_ms")
HEADERS = {"ade_pose": "ADE pose", "fde_pose": "FDE pose", "ade_traj": "ADE traj", "fde_traj": "FDE traj",
           "mpjpe": "MPJPE", "inference_ms": "inference (ms)"}


def _parse_checkpoint(spec: str) -> tuple[str, str]:
    path, _, label = spec.partition("=")
    return path, (label or Path(path).name)


def _run_batched(fn, past: np.ndarray, batch: int) -> np.ndarray:
    """Predict ``(W, P, 17, 3)`` in fixed-size chunks (the last one padded: one compile)."""
    out = []
    for i in range(0, past.shape[0], batch):
        chunk = past[i:i + batch]
        n = chunk.shape[0]
        if n < batch and past.shape[0] > batch:
            chunk = np.concatenate([chunk, np.repeat(chunk[-1:], batch - n, axis=0)])
        out.append(np.asarray(fn(chunk))[:n])
    return np.concatenate(out)


def _time_ms(fn, history: np.ndarray, repeats: int) -> float:
    fn(history)  # compile / warm up
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        np.asarray(fn(history))
        ts.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(ts))


def _md_table(rows: dict[str, dict[str, float]], title: str, columns=COLUMNS) -> str:
    head = "| method | " + " | ".join(HEADERS[c] for c in columns) + " |"
    sep = "| --- | " + " | ".join("---:" for _ in columns) + " |"
    lines = [f"### {title}", "", head, sep]
    for name, r in rows.items():
        cells = []
        for c in columns:
            v = r.get(c)
            cells.append("—" if v is None else (f"{v:.2f}" if c == "inference_ms" else f"{v:.3f}"))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_") or "all"


def evaluate(checkpoints, data_specs, out_dir, split="test", stride=5, max_windows=2000, batch=256,
             repeats=30, figures=True, n_figure=3) -> dict:
    """Evaluate ``checkpoints`` [(path, label)] and the baselines; write tables/figures; return the JSON dict."""
    import jaxfollow
    from jaxfollow import metrics
    from jaxfollow.data import windows
    from jaxfollow.models.baselines import constant_velocity, zero_velocity
    from jaxfollow.training import load_data

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    predictors = [(label, jaxfollow.load_predictor(path)) for path, label in checkpoints]
    if not predictors:
        raise ValueError("give at least one --checkpoint")
    ref = predictors[0][1]
    past_len, future_len = ref.past_len, ref.future_len
    splits = load_data(data_specs, ref.config)
    idx = {"train": 0, "val": 1, "test": 2}[split]
    sets = {name: parts[idx] for name, parts in splits.sources.items()}
    if len(sets) > 1:
        sets["all"] = [c for clips in sets.values() for c in clips]

    methods = {label: (lambda h, p=p: p.predict(h).joints) for label, p in predictors}
    methods["zero-velocity"] = lambda h: zero_velocity(h, future_len)
    methods["constant-velocity"] = lambda h: constant_velocity(h, future_len)

    result = {"split": split, "stride": stride, "units": "metres (inference: ms per call, batch 1)",
              "checkpoints": {label: {"path": str(p.path), "step": p.step, "which": p.which} for label, p in predictors},
              "sets": {}}
    md = [f"# Motion prediction ({split} split, {past_len} observed -> {future_len} predicted frames at 10 Hz)\n"]
    timing = {}
    for name, clips in sets.items():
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
        rows, curves_pose, curves_traj, preds = {}, {}, {}, {}
        for label, fn in methods.items():
            pred = _run_batched(fn, past, batch)
            preds[label] = pred
            if label not in timing:
                timing[label] = _time_ms(fn, past[:1], repeats)
            rows[label] = {**metrics.summary(pred, future), "inference_ms": timing[label]}
            curves_pose[label] = metrics.per_horizon(pred, future, "pose")
            curves_traj[label] = metrics.per_horizon(pred, future, "traj")
        result["sets"][name] = {"windows": int(past.shape[0]), "clips": len(clips), "table": rows,
                                "per_horizon": {"pose": {k: {str(h): v for h, v in c.items()} for k, c in curves_pose.items()},
                                                "traj": {k: {str(h): v for h, v in c.items()} for k, c in curves_traj.items()}}}
        md.append(_md_table(rows, f"{name}: {past.shape[0]} windows from {len(clips)} clips"))
        best_base_pose = min(rows["zero-velocity"]["ade_pose"], rows["constant-velocity"]["ade_pose"])
        best_base_traj = min(rows["zero-velocity"]["ade_traj"], rows["constant-velocity"]["ade_traj"])
        main = predictors[0][0]
        gain = {"ade_pose_vs_best_baseline": 1 - rows[main]["ade_pose"] / best_base_pose,
                "ade_traj_vs_best_baseline": 1 - rows[main]["ade_traj"] / best_base_traj}
        result["sets"][name]["improvement"] = gain
        md.append(f"{main}: ADE pose {100 * gain['ade_pose_vs_best_baseline']:+.1f} %, ADE traj "
                  f"{100 * gain['ade_traj_vs_best_baseline']:+.1f} % lower than the best baseline.\n")
        if figures:
            _figures(out, name, past, future, preds, main, curves_pose, curves_traj, n_figure)
    (out / "motion_table.md").write_text("\n".join(md))
    (out / "motion_table.json").write_text(json.dumps(result, indent=2))
    if len(predictors) > 1:
        ab = {}
        ab_md = ["# Ablation (thesis Table 2.4 form)\n"]
        for name, s in result["sets"].items():
            rows = {label: s["table"][label] for label, _ in predictors}
            ab[name] = rows
            ab_md.append(_md_table(rows, f"{name}: {s['windows']} windows"))
        (out / "ablation_table.md").write_text("\n".join(ab_md))
        (out / "ablation_table.json").write_text(json.dumps(ab, indent=2))
    return result


def _figures(out, name, past, future, preds, main, curves_pose, curves_traj, n):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxfollow import metrics, viz

    pick = np.linspace(0, past.shape[0] - 1, min(n, past.shape[0])).astype(int)
    ade = metrics.ade_pose(preds[main][pick], future[pick], reduce=False)
    fig = viz.plot_windows([past[i] for i in pick], [future[i] for i in pick], [preds[main][i] for i in pick],
                           titles=[f"{name} #{i}: ADE pose {a:.3f} m" for i, a in zip(pick, np.asarray(ade))])
    fig.savefig(out / f"predictions_{_slug(name)}.png", dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    viz.plot_horizon_curves(curves_pose, ylabel="pose error (m, 48-D)", ax=axes[0])
    viz.plot_horizon_curves(curves_traj, ylabel="hip trajectory error (m)", ax=axes[1])
    axes[0].set_title(f"{name}: pose")
    axes[1].set_title(f"{name}: trajectory")
    fig.tight_layout()
    fig.savefig(out / f"horizon_{_slug(name)}.png", dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", action="append", required=True, metavar="PATH[=LABEL]",
                    help="run directory of a trained predictor (repeat for an ablation table)")
    ap.add_argument("--data", action="append", default=None, help="data sources (default: synthetic)")
    ap.add_argument("--split", default="test", choices=("test", "val", "train"))
    ap.add_argument("--stride", type=int, default=5, help="frames between test windows")
    ap.add_argument("--max-windows", type=int, default=2000, help="cap per data set (evenly spaced)")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=30, help="timed calls for inference ms")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    try:
        res = evaluate([_parse_checkpoint(c) for c in args.checkpoint], args.data or ["synthetic"], args.out,
                       split=args.split, stride=args.stride, max_windows=args.max_windows, batch=args.batch,
                       repeats=args.repeats, figures=not args.no_figures)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print((Path(args.out) / "motion_table.md").read_text())
    return 0 if res["sets"] else 1


if __name__ == "__main__":
    sys.exit(main())
