"""Predict the next 2 s of a person's motion from a BVH clip or a skeleton file.

    jaxfollow predict walk.bvh --out walk_pred.json                  # the shipped stpotr-small
    jaxfollow predict walk.bvh --model runs/demo/stpotr --out walk_pred.json
    jaxfollow predict body.npz --model runs/demo/dmmgan --n-samples 5 --at 3.2 --out pred.npz

Input: a BVH file (any rig ``jaxfollow.data.load_bvh`` maps; resampled to
10 Hz) or an ``.npz`` with ``joints`` ``(T, 17, 3)`` in metres, z-up, in the
Human3.6M order of ``jaxfollow.skeleton``, with ``fps`` (default 10) and
optionally ``valid`` ``(T, 17)`` booleans (``False`` where a body tracker lost a
joint; NaN is allowed there); with ``--skeleton LAYOUT`` the ``.npz`` holds a body
tracker's joints ``(T, J, 3)`` in that layout (COCO-17, BlazePose-33, ZED, Kinect,
OpenPose: ``jaxfollow.data.layouts``), in its sensor's axes and units unless
``--frame`` / ``--units`` say otherwise.  The model sees the last 0.5 s (5 frames at
10 Hz) up to ``--at`` seconds (default: the end of the clip).

Output (``--out``): ``.json`` with ``time`` (s), ``history``, ``joints``
(``(20, 17, 3)``, or ``(N, 20, 17, 3)`` with ``--n-samples N``), ``trajectory``
(the hip path) and the model folder; ``.npz`` with the same arrays.  Without
``--out`` the predicted hip path is printed.  The work is
``jaxfollow.export.load_model`` (``jaxfollow.load_predictor``, or onnxruntime for a
``--model FILE.onnx`` of ``jaxfollow export``) and its ``predict``.

No ``--set KEY=VALUE`` and no ``--config``: the model folder carries its own configuration.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def read_motion(path: Path, layout: str = "h36m", frame: str | None = None,
                units: str | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """``(joints (T, 17, 3) at 10 Hz, valid (T, 17) or None)`` of a BVH or ``.npz`` file (an ``.npz``
    in a tracker's ``layout``, ``jaxfollow.data.layouts``, is converted first)."""
    from jaxfollow import skeleton
    from jaxfollow.data import load_bvh
    from jaxfollow.data.clip import TARGET_FPS, resample

    if not path.is_file():
        raise FileNotFoundError(f"no such file: {path}")
    name = path.name.lower()
    if name.endswith((".bvh", ".bvh.gz")):
        return load_bvh(path).joints, None
    if not name.endswith(".npz"):
        raise ValueError(f"{path}: expected a .bvh, .bvh.gz or .npz file")
    with np.load(path) as f:
        if "joints" not in f:
            raise ValueError(f"{path}: an .npz skeleton needs a 'joints' array (T, 17, 3) in metres; has {list(f)}")
        joints = np.asarray(f["joints"], np.float32)
        fps = float(f["fps"]) if "fps" in f else TARGET_FPS
        valid = np.asarray(f["valid"], bool) if "valid" in f else None
    if layout != "h36m":
        from jaxfollow.data.layouts import to_h36m

        joints, seen = to_h36m(joints, layout, valid=valid, frame=frame, units=units)
        valid = None if seen.all() else seen
    if joints.ndim != 3 or joints.shape[1:] != (skeleton.NUM_JOINTS, 3):
        raise ValueError(f"{path}: joints must be (T, {skeleton.NUM_JOINTS}, 3), got {joints.shape}")
    if valid is not None and valid.shape != joints.shape[:2]:
        raise ValueError(f"{path}: valid must be (T, {skeleton.NUM_JOINTS}) like joints, got {valid.shape}")
    if fps != TARGET_FPS:
        if valid is not None:  # a joint counts where both neighbours of the resampled frame were seen
            v = resample(valid.astype(np.float32), fps, TARGET_FPS) > 0.999
            joints = resample(np.where(valid[..., None], joints, 0.0), fps, TARGET_FPS)
            valid = v
        else:
            joints = resample(joints, fps, TARGET_FPS)
    return joints, valid


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("input", type=Path, help="a .bvh / .bvh.gz clip or an .npz skeleton (joints, fps, valid)")
    ap.add_argument("--model", default="stpotr-small",
                    help="a shipped model (stpotr-small, dmmgan-small) or a trained model's folder (runs/demo/stpotr)")
    ap.add_argument("--skeleton", default="h36m",
                    help="the .npz joints' layout: h36m (17 joints, metres, z up) or a tracker's "
                         "(coco17, blazepose33, zed18, zed34, zed38, azure_kinect, kinect_v2, openpose25)")
    ap.add_argument("--frame", default=None, help="a tracker layout's axes: camera, kinect2 or z_up (default: its sensor's)")
    ap.add_argument("--units", default=None, help="a tracker layout's units: m or mm (default: its sensor's)")
    ap.add_argument("--at", type=float, default=None, help="predict from this time, s (default: the clip's end)")
    ap.add_argument("--n-samples", type=int, default=None, help="futures to draw (a diverse model)")
    ap.add_argument("--seed", type=int, default=0, help="PRNG seed of the samples")
    ap.add_argument("--out", type=Path, default=None, help="a .json or .npz file (default: print the hip path)")
    args = ap.parse_args(argv)
    if args.out is not None and args.out.suffix not in (".json", ".npz"):
        print(f"error: --out must end in .json or .npz, got {args.out}", file=sys.stderr)
        return 2
    try:
        joints, valid = read_motion(args.input, args.skeleton, args.frame, args.units)
        import jax

        from jaxfollow.data.clip import TARGET_FPS
        from jaxfollow.export import load_model

        model = load_model(args.model)
        past = model.past_len
        end = joints.shape[0] if args.at is None else int(round(args.at * TARGET_FPS)) + 1
        if not past <= end <= joints.shape[0]:
            raise ValueError(f"--at {args.at}: the clip has {joints.shape[0] / TARGET_FPS:.1f} s; the model needs "
                             f"{past} frames ({(past - 1) / TARGET_FPS:.1f} s) before the prediction time")
        hist = joints[end - past:end]
        mask = None if valid is None else valid[end - past:end]
        pred = model.predict(hist, n_samples=args.n_samples, key=jax.random.PRNGKey(args.seed), valid=mask)
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    t = (end - 1) / TARGET_FPS
    out = {"time": t, "fps": TARGET_FPS, "model": str(args.model), "history": hist,
           "joints": np.asarray(pred.joints[0]), "trajectory": np.asarray(pred.trajectory[0])}
    if args.out is None:
        traj = out["trajectory"] if out["trajectory"].ndim == 2 else out["trajectory"][0]
        print(f"hip path from t = {t:.1f} s (x, y, z m at 0.1 s steps):")
        print(np.array2string(traj, precision=3, suppress_small=True))
        return 0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.out.suffix == ".json":
        args.out.write_text(json.dumps({k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in out.items()}))
    else:
        np.savez(args.out, **{k: np.asarray(v) for k, v in out.items()})
    print(f"wrote {args.out}: {out['joints'].shape[-3]} frames from t = {t:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
