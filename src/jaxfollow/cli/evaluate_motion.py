#!/usr/bin/env python
"""Evaluate motion predictors: the Table 2.3 / Table 2.4 style tables, figures and horizon curves.

    jaxfollow evaluate motion --model runs/demo/stpotr --data synthetic,cmu --out runs/demo/eval
    # ablation table (thesis Table 2.4): several checkpoints with labels
    jaxfollow evaluate motion --model Ours=runs/a --model "No shared attention=runs/b" \\
        --data h36m:/data/h36m.npz --out runs/ablation

For each data source (and all together) the test clips are those the
checkpoint's config leaves out of training (same split seed/fractions as
``train_stpotr.py``); ``--split all`` takes every clip of each source, for a
source the checkpoint never trained on (leave-one-source-out)::

    jaxfollow evaluate motion --model runs/demo/stpotr --data bandai1 --split all --out runs/bandai1

Rows: each checkpoint, zero-velocity, constant-velocity (thesis §2.2.3,
§2.3.2.4) and smoothed constant-velocity (the hip's least-squares ground
velocity over the observed frames).  Below each table: the number of
steady-walker windows (``jaxfollow.metrics.steady_walker_windows``) and each
method's predicted / true 2 s hip displacement on them (median and mean;
below 1 a method under-predicts how far a walker goes).  Columns (metres, thesis form,
``jaxfollow.metrics``): ADE/FDE of the 48-D pose, ADE/FDE of the hip
trajectory, MPJPE (hip-relative, per joint), and inference time per call for
one history (ms, median, on this machine's default JAX device).

Outputs in --out: ``motion_table.md`` / ``.json``, ``ablation_table.md`` /
``.json`` (with 2+ checkpoints), ``predictions_<source>.png`` (observed, true
and predicted skeletons with the hip path, like thesis Fig. 2.15),
``horizon_<source>.png`` (error against horizon, pose and trajectory).

--by-kind (on by default when --data names a recorded source: cmu, bvh:DIR,
h36m:PATH): each recorded source's table names its subjects and is followed
by one per motion kind of the clips (``jaxfollow.data.motion_kind``: straight
walk, turn, start/stop, run, other) with the baselines in every row; the JSON
gains the error at every predicted frame, which the horizon figures plot.
--no-by-kind turns it off.

--faults (on by default): below each set's table, the pose and trajectory ADE
of every method with a body tracker's faults on the history: 2 cm and 5 cm of
joint jitter, 10 % of the joints missing (the model gets NaN there and the
mask, ``predict(history, valid=mask)``; the baselines the history completed
by the same rule; ``jaxfollow.eval.motion.evaluate_faults``).  --no-faults
turns it off.

Diverse checkpoints (DMMGAN, MMGAN, HipOnly, adapted DLow: models that draw
several samples) also get the thesis's Tables 2.1 (3D pose) and 2.2 (full
motion) in ``diverse_tables.md`` / ``.json``: APD, best-of-N ADE/FDE and
MADE/MFDE of pose and trajectory (N = --n-samples, default 10) for every
checkpoint (a deterministic one with one sample) and the baselines, on at
most --diverse-windows windows a set, with the N end poses
(``end_poses_<source>.png``, thesis Fig. 2.11 form) and the N hip paths over
the ground plane (``hip_paths_<source>.png``) of the first diverse checkpoint::

    jaxfollow evaluate motion --model DMMGAN=runs/demo/dmmgan --model MMGAN=runs/demo/mmgan \
        --model STPOTR=runs/demo/stpotr --data synthetic:160,cmu --out runs/demo/diverse

--diverse / --no-diverse forces them on or off (default: on when a checkpoint
draws several samples).  The work is ``jaxfollow.eval.motion.evaluate_checkpoints``
and ``jaxfollow.eval.diverse.evaluate_diverse_checkpoints``.

--set data.KEY=VALUE (repeatable) changes how the evaluation data are made
and split, over the first checkpoint's ``data:`` section: the keys are those
of ``training.load_data`` (``jaxfollow.training.config.SPLIT_KEYS``), e.g.
``--set data.synthetic_seed=7 --set data.synthetic_clips=64`` (fresh
synthetic clips), ``--set data.test_subjects='["32", "37"]'``,
``--set data.split_seed=1``.  The window keys (data.past, data.future,
data.stride, data.reference, data.canonical) belong to the trained model and
cannot be set; the spacing of the test windows is --stride.  Values are YAML
(``jaxfollow.config.parse_value``); an unknown key stops the script before
anything is loaded, naming the valid keys.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def parse_checkpoint(spec: str) -> tuple[str, str]:
    """``--checkpoint``'s ``"PATH[=LABEL]"`` -> ``(path, label)``; the label defaults to the folder name."""
    path, _, label = spec.partition("=")
    return path, (label or Path(path).name)


def parse_model(spec: str) -> tuple[str, str]:
    """``--model``'s ``"[LABEL=]PATH"`` (the order of ``--policy``) -> ``(path, label)``; ``PATH`` may be a
    shipped model's name (``stpotr-small``); the label defaults to the folder or model name."""
    label, sep, path = spec.partition("=")
    if not sep:
        label, path = Path(spec).name, spec
    return path, label


#: ``data`` keys that only shape the training clips (not the val/test ones), or are no longer read.
_TRAIN_ONLY = ("oversample", "time_scales")


def data_overrides(overrides) -> dict:
    """``["data.KEY=VALUE", ...]`` -> ``{KEY: value}``, checked against the split keys of the data section.

    Raises:
      ValueError: a malformed override or a key that is not a split key (the message lists the valid ones).
    """
    from jaxfollow.config import apply_overrides, parse_override
    from jaxfollow.training.config import DEFAULTS, SPLIT_KEYS

    keys = [k for k in SPLIT_KEYS if k not in _TRAIN_ONLY]
    for text in overrides:
        path, _ = parse_override(text)
        if len(path) == 2 and path[0] == "data" and path[1] in DEFAULTS["data"] and path[1] not in keys:
            why = ("only shapes the training clips" if path[1] in _TRAIN_ONLY else
                   "shapes the trained model's windows; --stride spaces the test windows")
            raise ValueError(f"override {text!r}: data.{path[1]} cannot change at evaluation (it {why}); "
                             f"keys at data: {', '.join(sorted(keys))}")
    apply_overrides({"data": {k: DEFAULTS["data"].get(k) for k in keys}}, overrides)
    return {path[1]: value for path, value in map(parse_override, overrides)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", action="append", default=[], metavar="[LABEL=]PATH",
                    help="a trained predictor: its run directory or a shipped name (stpotr-small, dmmgan-small); "
                         "repeat for an ablation table")
    ap.add_argument("--checkpoint", action="append", default=[], metavar="PATH[=LABEL]",
                    help="the older spelling of --model, label after the path")
    ap.add_argument("--data", action="append", default=None, help="data sources (default: synthetic)")
    ap.add_argument("--split", default="test", choices=("test", "val", "train", "all"),
                    help="clips to evaluate: a split of the checkpoint's config, or all (every clip of each source, for one never trained on)")
    ap.add_argument("--stride", type=int, default=5, help="frames between test windows")
    ap.add_argument("--max-windows", type=int, default=2000, help="cap per data set (evenly spaced)")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=30, help="timed calls for inference ms")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--by-kind", action=argparse.BooleanOptionalAction, default=None,
                    help="tables per motion kind of each recorded source (default: on when --data names one)")
    ap.add_argument("--faults", action=argparse.BooleanOptionalAction, default=True,
                    help="ADEs with 2 / 5 cm joint jitter and 10 %% missing joints on the history (default: on)")
    ap.add_argument("--diverse", action=argparse.BooleanOptionalAction, default=None,
                    help="Tables 2.1/2.2 (default: on when a checkpoint draws several samples)")
    ap.add_argument("--n-samples", type=int, default=10, help="N of the diverse tables")
    ap.add_argument("--diverse-windows", type=int, default=300, help="cap per data set for the diverse tables")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="data.KEY=VALUE",
                    help="change a data/split key of the checkpoint's data section, e.g. --set data.synthetic_seed=7 "
                         "(repeatable; the keys: see above)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    models = [parse_model(m) for m in args.model] + [parse_checkpoint(c) for c in args.checkpoint]
    if not models:
        ap.error("give at least one --model [LABEL=]PATH")
    try:
        data_set = data_overrides(args.overrides)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    from jaxfollow.data import motion_kind
    from jaxfollow.eval.motion import FAULTS, evaluate_checkpoints, has_real_source

    data = args.data or ["synthetic"]
    by_kind = has_real_source(data) if args.by_kind is None else args.by_kind
    try:
        res = evaluate_checkpoints(models, data, args.out,
                                   split=args.split, stride=args.stride, max_windows=args.max_windows, batch=args.batch,
                                   repeats=args.repeats, figures=not args.no_figures,
                                   kind_fn=motion_kind if by_kind else None, data_overrides=data_set or None,
                                   faults=FAULTS if args.faults else None)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print((Path(args.out) / "motion_table.md").read_text())
    if not res["sets"]:
        return 1
    diverse = args.diverse
    if diverse is None:  # a checkpoint that draws several samples
        diverse = any(c.get("max_samples", 1) != 1 for c in res.get("checkpoints", {}).values())
    if diverse:
        from jaxfollow.eval.diverse import evaluate_diverse_checkpoints

        if args.n_samples < 1:
            print("error: --n-samples must be >= 1", file=sys.stderr)
            return 2
        evaluate_diverse_checkpoints(models, data, args.out, split=args.split,
                                     stride=args.stride, max_windows=args.diverse_windows, batch=min(args.batch, 64),
                                     n_samples=args.n_samples, figures=not args.no_figures, progress=True,
                                     data_overrides=data_set or None)
        print((Path(args.out) / "diverse_tables.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
