"""Follow-ahead policies over the scenario suites and real walking paths: results, tables, figures.

:func:`run` is the job of ``scripts/evaluate_follow.py`` and of the demo's
``follow`` stage: every policy on every suite (thesis Table 3.1, §3.2.4) and
on the longest ETH/UCY tracks (``follow.scenarios.real_path_scenarios``),
through ``follow.evaluation.evaluate``; with ``out_dir`` it writes
``results.json`` (``{policy: {suite: {setting: {metric: value}}}}``),
``results.md`` (one table per policy and suite) and a figure per policy and
suite (robot arrows, person triangles, like thesis Fig. 3.8).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path
from typing import Callable, Mapping, Sequence

#: The suite name of the real-path scenarios.
REAL_PATHS = "real_paths"


def _print(line: str) -> None:
    print(line, flush=True)


@dataclasses.dataclass
class FollowRun:
    """What :func:`run` computed.

    Attributes:
      results: ``{policy: {suite: {setting: {metric: value}}}}`` (``follow.evaluation.summarize`` metrics).
      markdown: the ``results.md`` text (a table per policy and suite, figure links when written).
      seconds: ``{policy: {suite: wall seconds of its evaluation}}``.
      figures: the figure paths written (empty without ``out_dir``).
    """

    results: dict
    markdown: str
    seconds: dict
    figures: list[str]


def load_env_config(path: str | os.PathLike | None) -> dict | None:
    """``EnvConfig`` fields from a YAML (``.yaml``/``.yml``) or JSON file; ``None`` -> ``None``.

    Raises:
      ValueError: the file does not exist or does not hold a mapping.
    """
    if not path:
        return None
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"env config file {p} does not exist")
    if p.suffix in (".yaml", ".yml"):
        import yaml

        cfg = yaml.safe_load(p.read_text())
    else:
        cfg = json.loads(p.read_text())
    if not isinstance(cfg, dict):
        raise ValueError(f"env config file {p} must hold a mapping of EnvConfig fields, got {type(cfg).__name__}")
    return cfg


def suites_with_paths(suites: Sequence[str], paths: Sequence[str | os.PathLike] = (), paths_per_file: int = 2,
                      min_seconds: float = 12.0, max_path_steps: int = 100) -> dict:
    """``{suite name: suite}``: each named suite, then ``real_paths`` from ``paths`` when any are given."""
    sets: dict = {s: s for s in suites}
    if paths:
        from jaxfollow.follow.scenarios import real_path_scenarios

        sets[REAL_PATHS] = real_path_scenarios(list(paths), n_per_file=paths_per_file, min_seconds=min_seconds,
                                               max_steps=max_path_steps)
    return sets


def run(policies: Sequence, suites: Mapping, n_episodes: int = 4, seed: int = 0, env_config: dict | None = None,
        out_dir: str | os.PathLike | None = None, log: Callable[[str], None] | None = _print) -> FollowRun:
    """Evaluate every policy on every suite; write results and figures into ``out_dir`` when given.

    Args:
      policies: policy names (``follow.policies.get_policy``) or policy objects.
      suites: ``{name: suite name or {setting: Scenario}}`` (:func:`suites_with_paths`).
      n_episodes, seed: episodes a setting and the PRNG seed of ``follow.evaluation.evaluate``.
      env_config: ``EnvConfig`` fields, or None for the defaults.
      out_dir: folder for ``results.json``, ``results.md`` and ``<policy>_<suite>.png``; None writes nothing.
      log: called with one line per evaluated suite (None: silent).
    """
    from jaxfollow.follow import evaluation
    from jaxfollow.viz.follow import plot_rollouts

    if out_dir is not None:
        os.makedirs(out_dir, exist_ok=True)
    results, seconds, figures = {}, {}, []
    md = ["# Follow-ahead evaluation", ""]
    for pol in policies:
        name = pol if isinstance(pol, str) else getattr(pol, "name", type(pol).__name__)
        results[name], seconds[name] = {}, {}
        policy = evaluation.resolve_policy(pol)  # one object: suites of one padded size share the compiled rollout
        for sname, suite in suites.items():
            t0 = time.perf_counter()
            res, rolls = evaluation.evaluate(policy, suite, n_episodes=n_episodes, seed=seed, env_config=env_config,
                                             return_rollouts=True)
            dt = time.perf_counter() - t0
            results[name][sname], seconds[name][sname] = res, dt
            md.append(evaluation.to_markdown(res, f"{name} — {sname} ({n_episodes} episodes a setting, {dt:.1f} s)"))
            if out_dir is not None:
                fig = plot_rollouts(rolls, os.path.join(out_dir, f"{name}_{sname}.png"), suptitle=f"{name} on {sname}")
                figures.append(fig)
                md.append(f"![{name} {sname}]({os.path.basename(fig)})\n")
            if log is not None:
                log(f"{name} {sname}: {len(res)} settings in {dt:.1f} s")
    out = FollowRun(results=results, markdown="\n".join(md), seconds=seconds, figures=figures)
    if out_dir is not None:
        write(out, out_dir)
    return out


def write(run_: FollowRun, out_dir: str | os.PathLike) -> list[Path]:
    """``results.json`` and ``results.md`` of a :class:`FollowRun` into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "results.json", out / "results.md"]
    paths[0].write_text(json.dumps(run_.results, indent=2))
    paths[1].write_text(run_.markdown)
    return paths


__all__ = ["FollowRun", "REAL_PATHS", "load_env_config", "run", "suites_with_paths", "write"]
