"""Evaluate follow-ahead policies on the scenario suites and on real walking paths.

    .venv/bin/python scripts/evaluate_follow.py --policy hc heuristic --suite table3_1 table3_2_4 \
        --paths ../shared/data/paths --out runs/demo/follow_eval

Writes ``results.json`` ({policy: {suite: {setting: {metric: value}}}}),
``results.md`` (one table per policy and suite) and a figure per policy and
suite (robot arrows, person triangles, like thesis Fig. 3.8) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def _env_config(path):
    if not path:
        return None
    with open(path) as f:
        if path.endswith((".yaml", ".yml")):
            import yaml

            return yaml.safe_load(f)
        return json.load(f)


def real_path_scenarios(sources, n_per_file: int, min_seconds: float, max_steps: int, robot_start=(1.5, 0.0)):
    """``{name: Scenario}`` from ETH/UCY files or directories: the longest ``n_per_file`` tracks per file."""
    from jaxfollow.follow import scenarios

    files = []
    for s in sources:
        if os.path.isdir(s):
            files += sorted(os.path.join(s, f) for f in os.listdir(s) if f.endswith(".txt"))
        elif os.path.isfile(s):
            files.append(s)
        else:
            raise SystemExit(f"--paths: no such file or directory: {s}")
    out = {}
    for f in files:
        tracks = scenarios.load_eth_ucy(f, min_seconds=min_seconds)
        tracks = sorted(tracks, key=len, reverse=True)[:n_per_file]
        stem = os.path.splitext(os.path.basename(f))[0]
        for i, xy in enumerate(tracks):
            name = f"{stem}_{i}"
            out[name] = scenarios.from_path(xy, fps=2.5, name=name, robot_start=robot_start, max_steps=max_steps)
    return out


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

    from jaxfollow.follow import evaluation
    from jaxfollow.viz_follow import plot_rollouts

    cfg = _env_config(args.env_config)
    sets = {s: s for s in args.suite}
    if args.paths:
        sets["real_paths"] = real_path_scenarios(args.paths, args.paths_per_file, args.min_seconds, args.max_path_steps)
    os.makedirs(args.out, exist_ok=True)
    results, md = {}, ["# Follow-ahead evaluation", ""]
    for pol in args.policy:
        results[pol] = {}
        policy = evaluation.resolve_policy(pol)  # one object: suites of one padded size share the compiled rollout
        for sname, suite in sets.items():
            t0 = time.perf_counter()
            res, rolls = evaluation.evaluate(policy, suite, n_episodes=args.n_episodes, seed=args.seed, env_config=cfg, return_rollouts=True)
            dt = time.perf_counter() - t0
            results[pol][sname] = res
            md.append(evaluation.to_markdown(res, f"{pol} — {sname} ({args.n_episodes} episodes a setting, {dt:.1f} s)"))
            fig = plot_rollouts(rolls, os.path.join(args.out, f"{pol}_{sname}.png"), suptitle=f"{pol} on {sname}")
            md.append(f"![{pol} {sname}]({os.path.basename(fig)})\n")
            print(f"{pol} {sname}: {len(res)} settings in {dt:.1f} s", flush=True)
    with open(os.path.join(args.out, "results.json"), "w") as f:
        json.dump(results, f, indent=2)
    with open(os.path.join(args.out, "results.md"), "w") as f:
        f.write("\n".join(md))
    print(f"wrote {args.out}/results.json, results.md and figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
