"""Export a motion predictor as an ONNX graph for onnxruntime (``jaxfollow.export``).

    jaxfollow export stpotr-small --out stpotr-small.onnx          # a shipped model
    jaxfollow export runs/demo/stpotr --out stpotr.onnx --check    # a run folder; compare with predict()

The file takes ``history`` ``(B, 5, 17, 3)`` float32 world metres and gives
``joints`` ``(B, 20, 17, 3)``; ``jaxfollow.export.load_onnx(FILE).predict(history)``
runs it (also ``jaxfollow predict CLIP --model FILE.onnx``).  ``--check`` runs
both on random histories and prints the largest difference in metres.
Needs ``pip install "jaxfollow[export]"`` (jax2onnx, onnxruntime).
"""

from __future__ import annotations

import argparse
import sys


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("model", help="a shipped model's name or a run folder (a deterministic model: STPOTR)")
    ap.add_argument("--out", required=True, help="the .onnx file to write")
    ap.add_argument("--check", action="store_true", help="compare onnxruntime's joints with predict()'s")
    args = ap.parse_args(argv)

    import jaxfollow
    from jaxfollow import export

    try:
        pred = jaxfollow.load_predictor(args.model)
        path = export.export_onnx(pred, args.out)
        print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")
        if args.check:
            h = export.random_history(4, pred.past_len)
            gap = float(abs(export.load_onnx(path).predict(h).joints - pred.predict(h).joints).max())
            print(f"largest difference from predict(): {gap:.2e} m (4 random histories)")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
