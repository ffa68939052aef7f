"""Evaluate follow-ahead policies on the scenario suites and on real walking paths.

    .venv/bin/python scripts/evaluate_follow.py --policy hc heuristic lbgp=runs/demo/lbgp \
        --suite table3_1 table3_2_4 --paths src/jaxfollow/assets/paths --out runs/demo/follow_eval
    .venv/bin/python scripts/evaluate_follow.py --policy hc lbgp=runs/lbgp e2e=runs/e2e --suite table3_1 \
        --mismatch --mismatch-set delay_steps=2 --out runs/mismatch

Writes ``results.json`` ({policy: {suite: {setting: {metric: value}}}}),
``results.md`` (one table per policy and suite, then the policies side by side
per suite in the thesis Table 3.1 form) and a figure per policy and suite
(robot arrows, person triangles, like thesis Fig. 3.8) into ``--out``.  A
learned policy is a folder of ``scripts/train_lbgp.py`` (``label=folder``).
``--mismatch`` instead evaluates every policy with and without the robot
dynamics mismatch (``jaxfollow.eval.follow.DEFAULT_MISMATCH``, changed by
``--mismatch-set``) and writes ``mismatch.json`` / ``mismatch.md``.
The work is ``jaxfollow.eval.follow.run`` / ``mismatch_run``.
"""

from __future__ import annotations

import argparse
import sys


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", nargs="+", default=["hc", "heuristic"],
                    help="'hc', 'heuristic', or a learned policy's folder (label=folder)")
    ap.add_argument("--suite", nargs="*", default=["table3_1", "table3_2_4"])
    ap.add_argument("--paths", nargs="*", default=[], help="ETH/UCY text files or directories of them")
    ap.add_argument("--paths-per-file", type=int, default=2)
    ap.add_argument("--min-seconds", type=float, default=12.0)
    ap.add_argument("--max-path-steps", type=int, default=100)
    ap.add_argument("--path-speed", type=float, nargs="+", default=[1.0],
                    help="play the --paths tracks at these speed factors (suites real_paths, real_paths_x1.3, ...)")
    ap.add_argument("--bodies", action="store_true",
                    help="give every person without a body the procedural body walking its path (for "
                         "prediction-driven policies such as stpotr:runs/demo/stpotr)")
    ap.add_argument("--n-episodes", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--env-config", default=None, help="YAML/JSON file with EnvConfig fields")
    ap.add_argument("--mismatch", action="store_true", help="evaluate with and without the robot dynamics mismatch")
    ap.add_argument("--mismatch-set", action="append", default=[], metavar="FIELD=VALUE",
                    help="robot field of the mismatch (RobotParams; default eval.follow.DEFAULT_MISMATCH)")
    ap.add_argument("--out", default="runs/demo/follow_eval")
    args = ap.parse_args(argv)

    import yaml

    from jaxfollow.eval import follow

    try:
        cfg = follow.load_env_config(args.env_config)
        suites = follow.suites_with_paths(args.suite, args.paths, args.paths_per_file, args.min_seconds,
                                          args.max_path_steps, bodies=args.bodies, path_speeds=args.path_speed)
        labelled = [follow.policy_label(p) for p in args.policy]  # fail early on a missing folder
        mm = dict(follow.DEFAULT_MISMATCH)
        for item in args.mismatch_set:
            k, sep, v = item.partition("=")
            if not sep:
                raise ValueError(f"--mismatch-set {item!r} is not FIELD=VALUE")
            mm[k.strip()] = yaml.safe_load(v)
        if args.mismatch:
            follow.mismatch_config(cfg, mm)  # validates the fields
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    pols = [f"{n}={p}" if n != p else p for n, p in labelled]
    if args.mismatch:
        res = follow.mismatch_run(pols, suites, mm, n_episodes=args.n_episodes, seed=args.seed, env_config=cfg,
                                  out_dir=args.out)
        print(res["markdown"])
        print(f"wrote {args.out}/mismatch.json, mismatch.md")
        return 0
    run = follow.run(pols, suites, n_episodes=args.n_episodes, seed=args.seed, env_config=cfg, out_dir=args.out)
    print(run.markdown[run.markdown.find("### All policies"):] if len(pols) > 1 else "")
    print(f"wrote {args.out}/results.json, results.md and figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
