"""Evaluate follow-ahead policies on the scenario suites and on real walking paths.

    jaxfollow evaluate follow --policy hc heuristic lbgp=runs/demo/lbgp \
        --suite table3_1 table3_2_4 --paths src/jaxfollow/assets/paths --out runs/demo/follow_eval
    jaxfollow evaluate follow --policy hc lbgp=runs/lbgp e2e=runs/e2e --suite table3_1 \
        --mismatch --mismatch-set delay_steps=2 --out runs/mismatch

Writes ``results.json`` ({policy: {suite: {setting: {metric: value}}}}),
``results.md`` (one table per policy and suite, then the policies side by side
per suite in the thesis Table 3.1 form) and a figure per policy and suite
(robot arrows, person triangles, like thesis Fig. 3.8) into ``--out``.  A
learned policy is a folder of ``jaxfollow train lbgp`` (``label=folder``).
``--mismatch`` instead evaluates every policy with and without the robot
dynamics mismatch (``jaxfollow.eval.follow.DEFAULT_MISMATCH``, changed by
``--mismatch-set``) and writes ``mismatch.json`` / ``mismatch.md``; any of
``--drop``, ``--jitter``, ``--delay``, ``--jump`` (person-tracker faults,
``jaxfollow.follow.world.faults``; ``--faults`` for the default set) evaluates
every policy with a clean and with that faulty tracker and writes
``faults.json`` / ``faults.md``.
The work is ``jaxfollow.eval.follow.run`` / ``mismatch_run`` / ``faults_run``.

    jaxfollow evaluate follow --policy hc lbgp=runs/demo/lbgp --suite table3_1 \
        --drop 0.2 --jitter 0.03 --delay 0.2 --jump 0.02 --out runs/faults

``--set env.FIELD=VALUE`` (repeatable) sets a ``follow.world.EnvConfig`` field
of the evaluation world over ``--env-config`` (keys named as in
``jaxfollow train lbgp``'s ``env.<field>``): ``--set env.noise_joints=0.02``,
``--set env.robot.delay_steps=1`` (``RobotParams``), ``--set env.planner.n_poses=8``
(``PlannerParams``).  Values are YAML (``jaxfollow.config.parse_value``); an
unknown key stops the script before any evaluation, naming the valid keys.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

#: Placeholder for a field the evaluation config leaves at its default.
_UNSET = "<unset>"


def env_overrides(env_config: dict | None, overrides) -> dict | None:
    """``env_config`` (``EnvConfig`` fields, or None) with ``env.FIELD=VALUE`` overrides applied.

    ``env.robot.<k>`` is a ``RobotParams`` field (or ``preset``) and
    ``env.planner.<k>`` a ``PlannerParams`` field; only the fields the file
    or an override sets end up in the result (the others keep their defaults,
    so a ``robot: {preset: thesis}`` stays a preset).

    Raises:
      ValueError: a malformed override or an unknown key (the message lists the valid keys at that level).
    """
    if not overrides:
        return env_config
    from jaxfollow.config import apply_overrides
    from jaxfollow.follow.planner import PlannerParams
    from jaxfollow.follow.world import EnvConfig
    from jaxfollow.follow.world.robot import RobotParams

    given = dict(env_config or {})
    tree = {**{f.name: _UNSET for f in dataclasses.fields(EnvConfig)}, **given}
    for sub, names in (("robot", [*RobotParams.__dataclass_fields__, "preset"]),
                       ("planner", [f.name for f in dataclasses.fields(PlannerParams)])):
        if tree[sub] is _UNSET or tree[sub] is None or isinstance(tree[sub], dict):
            tree[sub] = {**{k: _UNSET for k in names}, **(tree[sub] if isinstance(tree[sub], dict) else {})}
    out = apply_overrides({"env": tree}, overrides)["env"]

    def kept(d):
        return {k: kept(v) if isinstance(v, dict) else v for k, v in d.items() if not (isinstance(v, str) and v == _UNSET)}

    out = kept(out)
    for sub in ("robot", "planner"):
        if out.get(sub) == {} and sub not in given:
            out.pop(sub)
    return out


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
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="env.FIELD=VALUE",
                    help="set an EnvConfig field of the evaluation world over --env-config, e.g. --set "
                         "env.noise_joints=0.02; env.robot.<RobotParams field>, env.planner.<PlannerParams field> "
                         "(repeatable; an unknown key exits naming the valid ones)")
    ap.add_argument("--mismatch", action="store_true", help="evaluate with and without the robot dynamics mismatch")
    ap.add_argument("--mismatch-set", action="append", default=[], metavar="FIELD=VALUE",
                    help="robot field of the mismatch (RobotParams; default eval.follow.DEFAULT_MISMATCH)")
    ap.add_argument("--faults", action="store_true",
                    help="compare a clean and a faulty person tracker (eval.follow.DEFAULT_FAULTS unless set below)")
    ap.add_argument("--drop", type=float, default=None, help="tracker fault: share of steps lost, in bursts up to 1 s")
    ap.add_argument("--jitter", type=float, default=None, help="tracker fault: position/joint noise std, m")
    ap.add_argument("--delay", type=float, default=None, help="tracker fault: latency, s")
    ap.add_argument("--jump", type=float, default=None,
                    help="tracker fault: share of steps the track sits on a nearby pedestrian (identity jumps)")
    ap.add_argument("--replay", type=int, nargs="?", const=1, default=0, metavar="N",
                    help="also write one episode of the first N settings (default 1) of every suite, per policy, "
                         "as an animated GIF and a self-contained HTML page: OUT/replays/<policy>/<suite>__<setting>.gif|.html")
    ap.add_argument("--out", default="runs/demo/follow_eval")
    args = ap.parse_args(argv)

    from jaxfollow.config import parse_value
    from jaxfollow.eval import follow
    from jaxfollow.follow.world import EnvConfig

    try:
        cfg = env_overrides(follow.load_env_config(args.env_config), args.overrides)
        if cfg is not None:
            EnvConfig.from_dict(cfg).planner_params()  # checks the values before any evaluation
        suites = follow.suites_with_paths(args.suite, args.paths, args.paths_per_file, args.min_seconds,
                                          args.max_path_steps, bodies=args.bodies, path_speeds=args.path_speed)
        labelled = [follow.policy_label(p) for p in args.policy]  # fail early on a missing folder
        mm = dict(follow.DEFAULT_MISMATCH)
        for item in args.mismatch_set:
            k, sep, v = item.partition("=")
            if not sep:
                raise ValueError(f"--mismatch-set {item!r} is not FIELD=VALUE")
            try:
                mm[k.strip()] = parse_value(v)
            except ValueError as e:
                raise ValueError(f"--mismatch-set {item!r}: {e}") from None
        if args.mismatch:
            follow.mismatch_config(cfg, mm)  # validates the fields
        given = {k: getattr(args, k) for k in ("drop", "jitter", "delay", "jump") if getattr(args, k) is not None}
        faults = None
        if given or args.faults:
            from jaxfollow.follow.world.faults import Faults

            faults = Faults.from_dict(given or follow.DEFAULT_FAULTS).as_dict()  # validates the levels
            if args.mismatch:
                raise ValueError("--mismatch and tracker faults are two comparisons: run them one at a time")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    pols = [f"{n}={p}" if n != p else p for n, p in labelled]
    if args.replay:
        gifs = follow.write_replays(pols, suites, args.out, args.replay, seed=args.seed, env_config=cfg, faults=faults)
        print(f"wrote {len(gifs)} replays under {args.out}/replays/")
    if args.mismatch:
        res = follow.mismatch_run(pols, suites, mm, n_episodes=args.n_episodes, seed=args.seed, env_config=cfg,
                                  out_dir=args.out)
        print(res["markdown"])
        print(f"wrote {args.out}/mismatch.json, mismatch.md")
        return 0
    if faults is not None:
        res = follow.faults_run(pols, suites, faults, n_episodes=args.n_episodes, seed=args.seed, env_config=cfg,
                                out_dir=args.out)
        print(res["markdown"])
        print(f"wrote {args.out}/faults.json, faults.md")
        return 0
    run = follow.run(pols, suites, n_episodes=args.n_episodes, seed=args.seed, env_config=cfg, out_dir=args.out)
    print(run.markdown[run.markdown.find("### All policies"):] if len(pols) > 1 else "")
    print(f"wrote {args.out}/results.json, results.md and figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
