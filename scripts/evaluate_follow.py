"""Evaluate follow-ahead policies on the scenario suites and on real walking paths.

    .venv/bin/python scripts/evaluate_follow.py --policy hc heuristic --suite table3_1 table3_2_4 \
        --paths ../shared/data/paths --out runs/demo/follow_eval

Writes ``results.json`` ({policy: {suite: {setting: {metric: value}}}}),
``results.md`` (one table per policy and suite) and a figure per policy and
suite (robot arrows, person triangles, like thesis Fig. 3.8) into ``--out``.
The work is ``jaxfollow.eval.follow.run``.
"""

from __future__ import annotations

import argparse
import sys


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", nargs="+", default=["hc", "heuristic"], help="policy names (follow.policies.get_policy)")
    ap.add_argument("--suite", nargs="*", default=["table3_1", "table3_2_4"])
    ap.add_argument("--paths", nargs="*", default=[], help="ETH/UCY text files or directories of them")
    ap.add_argument("--paths-per-file", type=int, default=2)
    ap.add_argument("--min-seconds", type=float, default=12.0)
    ap.add_argument("--max-path-steps", type=int, default=100)
    ap.add_argument("--n-episodes", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--env-config", default=None, help="YAML/JSON file with EnvConfig fields")
    ap.add_argument("--out", default="runs/demo/follow_eval")
    args = ap.parse_args(argv)

    from jaxfollow.eval import follow

    try:
        cfg = follow.load_env_config(args.env_config)
        suites = follow.suites_with_paths(args.suite, args.paths, args.paths_per_file, args.min_seconds,
                                          args.max_path_steps)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    follow.run(args.policy, suites, n_episodes=args.n_episodes, seed=args.seed, env_config=cfg, out_dir=args.out)
    print(f"wrote {args.out}/results.json, results.md and figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
