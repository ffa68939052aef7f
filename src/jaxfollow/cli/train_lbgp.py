"""Train LBGP, E2E or APG follow-ahead policies (thesis §3.2.2.3, Fig. 3.9).

    jaxfollow train lbgp --variant lbgp --seeds 5 --out runs/demo/lbgp
    jaxfollow train lbgp --variant e2e --no-curriculum --set iterations=100

Runs ``--seeds`` trainings at once (vmap) with orbax checkpoints (at most one per
``--checkpoint-seconds``); rerunning the same command resumes an interrupted run.  Writes into
``--out``: ``config.yaml``, ``checkpoints/``, ``metrics.csv``, ``tb/``,
``policy.json`` + ``actor.msgpack`` (``follow.load_policy(out)``; also
``jaxfollow evaluate follow --policy OUT``), ``summary.json`` and
``learning_curve.png``.  The work is ``jaxfollow.rl.run.train_run``.
"""

from __future__ import annotations

import argparse
import json
import sys


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variant", choices=["lbgp", "e2e", "apg"], default=None, help="default: the config's")
    ap.add_argument("--config", default="configs/lbgp.yaml", help="YAML (a bare name is looked up in jaxfollow/configs)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override (dotted keys)")
    ap.add_argument("--no-curriculum", action="store_true", help="train on the last curriculum level from the start")
    ap.add_argument("--seeds", type=int, default=1, help="seeds trained at once (vmap)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="run folder (default runs/<variant>)")
    ap.add_argument("--no-resume", action="store_true", help="refuse to continue an existing run")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--max-minutes", type=float, default=None, help="stop (checkpointed, resumable) after this long")
    ap.add_argument("--checkpoint-seconds", type=float, default=30.0,
                    help="at most one checkpoint per this many seconds (and after the first and last chunk; 0: every chunk)")
    args = ap.parse_args(argv)

    from jaxfollow.rl.config import load_config
    from jaxfollow.rl.run import train_run

    overrides = list(args.set)
    if args.variant:
        overrides.append(f"variant={args.variant}")
    if args.no_curriculum:
        overrides.append("curriculum.mode=none")
    try:
        cfg = load_config(args.config, overrides)
        out = args.out or f"runs/{cfg.variant}"
        summary = train_run(cfg, out, seeds=args.seeds, seed=args.seed, resume=not args.no_resume,
                            progress=not args.no_progress,
                            max_seconds=None if args.max_minutes is None else 60 * args.max_minutes,
                            checkpoint_seconds=args.checkpoint_seconds)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(summary, indent=1))
    print(f"wrote {out}: policy.json, actor.msgpack, metrics.csv, learning_curve.png, summary.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
