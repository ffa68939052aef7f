"""Follow-ahead policies over the scenario suites and real walking paths: results, tables, figures.

:func:`run` is the job of ``jaxfollow evaluate follow`` and of the demo's
``follow`` stage: every policy on every suite (thesis Table 3.1, §3.2.4) and
on the longest ETH/UCY tracks (``follow.scenarios.real_path_scenarios``),
through ``follow.episodes.evaluate``; with ``out_dir`` it writes
``results.json`` (``{policy: {suite: {setting: {metric: value}}}}``),
``results.md`` (one table per policy and suite) and a figure per policy and
suite (robot arrows, person triangles, like thesis Fig. 3.8).

A learned policy is named by the folder ``jaxfollow train lbgp`` wrote
(``follow.load_policy``), optionally labelled: ``lbgp=runs/demo/lbgp``; a bare
name that is no built-in policy is looked up as a folder below ``base_dir``
(the demo passes its output folder, so ``lbgp`` means ``runs/demo/lbgp``).
:func:`comparison_table` puts the policies side by side (thesis Table 3.1
form); :func:`mismatch_run` evaluates them with and without a robot
dynamics mismatch (actuation delay, acceleration limits, velocity noise;
thesis §3.2.4's sim-to-real finding) and :func:`faults_run` with and without
person-tracker faults (:mod:`jaxfollow.follow.world.faults`), both through
:func:`conditions_run`; the clean and the faulty tracker share one compiled
rollout a policy (:func:`run`'s ``faults``, ``follow.episodes.evaluate_tracked``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from jaxfollow import shipped
from jaxfollow.eval.tables import markdown_table, plus_minus, section
from jaxfollow.follow import episodes
from jaxfollow.follow.policies import BUILTIN, resolve
from jaxfollow.follow.policies.predictive import parse_spec
from jaxfollow.follow.scenarios import bodies as bodies_lib, get_suite, real_path_scenarios
from jaxfollow.follow.world import EnvConfig
from jaxfollow.follow.world.robot import RobotParams

#: The suite name of the real-path scenarios.
REAL_PATHS = "real_paths"
#: Policy names built into ``follow.policies.get_policy``.
#: The default robot mismatch of :func:`mismatch_run`: ``EnvConfig.robot`` fields that the
#: simulated robot gets while the planner keeps the nominal limits (one 0.2 s step of actuation
#: delay, half the acceleration limits, 10 % multiplicative velocity noise).
DEFAULT_MISMATCH = {"delay_steps": 1, "max_acc": 1.0, "max_ang_acc": 1.5, "vel_noise": 0.1}


def _print(line: str) -> None:
    print(line, flush=True)


@dataclasses.dataclass
class FollowRun:
    """What :func:`run` computed.

    Attributes:
      results: ``{policy: {suite: {setting: {metric: value}}}}`` (``follow.episodes.summarize`` metrics).
      markdown: the ``results.md`` text (a table per policy and suite, figure links when written).
      seconds: ``{policy: {suite: wall seconds of its evaluation}}``.
      figures: the figure paths written (empty without ``out_dir``).
      rollouts: ``{policy: {suite: {setting: rollout dict}}}`` (``follow.episodes.evaluate``'s) with
        ``keep_rollouts``, else empty.
      faulty: with :func:`run`'s ``faults``: the same as ``results`` through the faulty tracker, else empty.
    """

    results: dict
    markdown: str
    seconds: dict
    figures: list[str]
    rollouts: dict = dataclasses.field(default_factory=dict)
    faulty: dict = dataclasses.field(default_factory=dict)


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
        from jaxfollow.config import read_yaml

        cfg = read_yaml(p)
    else:
        cfg = json.loads(p.read_text())
    if not isinstance(cfg, dict):
        raise ValueError(f"env config file {p} must hold a mapping of EnvConfig fields, got {type(cfg).__name__}")
    return cfg


def suites_with_paths(suites: Sequence[str], paths: Sequence[str | os.PathLike] = (), paths_per_file: int = 2,
                      min_seconds: float = 12.0, max_path_steps: int = 100, bodies: bool = False,
                      body_seed: int = 0, path_speeds: Sequence[float] = (1.0,)) -> dict:
    """``{suite name: suite}``: each named suite, then ``real_paths`` from ``paths`` when any are given.

    ``path_speeds``: the tracks played at each of these speed factors, as ``real_paths`` (1.0) and
    ``real_paths_x<speed>`` (e.g. ``real_paths_x1.3``: the same paths walked 1.3 times faster).

    ``bodies``: every person without a body gets the procedural body walking its path
    (``follow.bodies.with_bodies``, seed ``body_seed``), so prediction-driven policies see joints
    everywhere (§3.3); bodied suites (``table3_5``) are unchanged.
    """
    sets: dict = {s: s for s in suites}
    if paths:
        for sp in path_speeds:
            name = REAL_PATHS if float(sp) == 1.0 else f"{REAL_PATHS}_x{float(sp):g}"
            sets[name] = real_path_scenarios(list(paths), n_per_file=paths_per_file, min_seconds=min_seconds,
                                             max_steps=max_path_steps, speed=float(sp))
    if bodies:
        sets = {k: bodies_lib.with_bodies(get_suite(v) if isinstance(v, str) else v, body_seed)
                for k, v in sets.items()}
    return sets


def policy_label(policy, base_dir: str | os.PathLike | None = None):
    """``(label, policy)``: the name results are filed under and what :func:`jaxfollow.follow.policies.resolve` takes.

    ``policy``: a built-in name (``"hc"``), ``"label=folder"``, a learned policy's folder (label: the
    folder's name), a bare name of a folder below ``base_dir``, a prediction-driven policy
    ``"stpotr[-mode]:folder"`` (label: ``stpotr[-mode]``; the folder also looked up below ``base_dir``),
    or a policy object (its ``name``).

    Raises:
      ValueError: a string that is none of these (names the folders tried).
    """
    if not isinstance(policy, (str, os.PathLike)):
        return getattr(policy, "name", type(policy).__name__), policy
    text = os.fspath(policy)
    if text in BUILTIN:
        return text, text
    label, sep, path = text.partition("=")
    if not sep:
        label, path = Path(text).name, text

    spec = parse_spec(path)  # "stpotr[-mode]:folder": a prediction-driven policy (§3.3.1)
    prefix, folder = (path.partition(":")[0], spec[-1]) if spec is not None else (None, path)
    if spec is not None and not sep:
        label = prefix
    tried = [Path(folder)]
    if base_dir is not None and not Path(folder).is_absolute():
        tried.append(Path(base_dir) / folder)
    for cand in tried:
        if cand.is_dir():
            return label, (str(cand) if spec is None else f"{prefix}:{cand}")
    if folder in shipped.names("policy" if spec is None else "predictor"):  # a model the package ships
        return label, path
    where = ", ".join(str(t) for t in tried)
    if spec is not None:
        raise ValueError(f"policy {text!r}: no checkpoint folder at {where} "
                         f"(train one with `jaxfollow train stpotr` or `jaxfollow train dmmgan`)")
    raise ValueError(f"policy {text!r}: not one of {sorted(BUILTIN)} and no learned-policy folder at "
                     f"{where} (train one with `jaxfollow train lbgp --out FOLDER`)")


def run(policies: Sequence, suites: Mapping, n_episodes: int = 4, seed: int = 0, env_config: dict | None = None,
        out_dir: str | os.PathLike | None = None, log: Callable[[str], None] | None = _print,
        base_dir: str | os.PathLike | None = None, keep_rollouts: bool = False, faults=None) -> FollowRun:
    """Evaluate every policy on every suite; write results and figures into ``out_dir`` when given.

    The markdown has a table per policy and suite and, with several policies,
    an "All policies" table per suite (:func:`comparison_table`).

    Args:
      policies: policy names (``follow.policies.get_policy``), learned-policy folders (``label=folder``
        or a folder; a bare name below ``base_dir``; :func:`policy_label`) or policy objects.
      suites: ``{name: suite name or {setting: Scenario}}`` (:func:`suites_with_paths`).
      n_episodes, seed: episodes a setting and the PRNG seed of ``follow.episodes.evaluate``.
      env_config: ``EnvConfig`` fields, or None for the defaults.
      out_dir: folder for ``results.json``, ``results.md`` and ``<policy>_<suite>.png``; None writes nothing.
      log: called with one line per evaluated suite (None: silent).
      base_dir: where bare names of learned policies are looked up (e.g. the demo's output folder).
      keep_rollouts: keep every rollout in ``FollowRun.rollouts`` (for :func:`write_replays`).
      faults: tracker faults (``Faults`` fields): every evaluation also through this faulty tracker, in
        the same compiled rollout (``follow.episodes.evaluate_tracked``) -> ``FollowRun.faulty``; the
        markdown, figures and rollouts stay the clean ones.
    """
    from jaxfollow.viz.follow import plot_rollouts

    if out_dir is not None:
        os.makedirs(out_dir, exist_ok=True)
    results, seconds, figures, kept, faulty = {}, {}, [], {}, {}
    md = ["# Follow-ahead evaluation", ""]
    labelled = [policy_label(p, base_dir) for p in policies]
    if len({n for n, _ in labelled}) != len(labelled):
        raise ValueError(f"run: two policies share a label in {[n for n, _ in labelled]}; label them (name=folder)")
    for name, pol in labelled:
        results[name], seconds[name] = {}, {}
        policy = resolve(pol)  # one object: suites of one padded size share the compiled rollout
        for sname, suite in suites.items():
            t0 = time.perf_counter()
            if faults is None:
                res, rolls = episodes.evaluate(policy, suite, n_episodes=n_episodes, seed=seed, env_config=env_config,
                                                 return_rollouts=True)
            else:
                both, rolls = episodes.evaluate_tracked(policy, suite, faults, n_episodes=n_episodes, seed=seed,
                                                        env_config=env_config, return_rollouts=True)
                res, rolls = both["clean"], rolls["clean"]
                faulty.setdefault(name, {})[sname] = both["faults"]
            dt = time.perf_counter() - t0
            results[name][sname], seconds[name][sname] = res, dt
            if keep_rollouts:
                kept.setdefault(name, {})[sname] = rolls
            md.append(to_markdown(res, f"{name} — {sname} ({n_episodes} episodes a setting, {dt:.1f} s)"))
            if out_dir is not None:
                fig = plot_rollouts(rolls, os.path.join(out_dir, f"{name}_{sname}.png"), suptitle=f"{name} on {sname}")
                figures.append(fig)
                md.append(f"![{name} {sname}]({os.path.basename(fig)})\n")
            if log is not None:
                log(f"{name} {sname}: {len(res)} settings{'' if faults is None else ', clean and faulty'} in {dt:.1f} s")
    if len(results) > 1:  # the policies side by side (Table 3.1 form), one table per suite
        md += [f"\n### All policies — {s}\n\n{comparison_table(results, s)}" for s in suites]
    out = FollowRun(results=results, markdown="\n".join(md), seconds=seconds, figures=figures, rollouts=kept,
                    faulty=faulty)
    if out_dir is not None:
        write(out, out_dir)
    return out


def to_markdown(results: dict[str, dict[str, float]], title: str = "") -> str:
    """A markdown table of :func:`jaxfollow.follow.evaluate` results (Table 3.1 style plus the extra metrics).

    Written by :func:`~jaxfollow.eval.tables.markdown_table`; with ``title`` the table sits under a ``###`` heading.
    """
    rows = [
        {"setting": k, "distance (m)": plus_minus(m["distance_mean"], m["distance_std"]),
         "angle (deg)": plus_minus(m["angle_mean"], m["angle_std"], ".1f"), "reward": m["reward"],
         "in band": m["in_band"], "collisions": m["collisions"], "lost": m["lost"],
         "min dist (m)": m["min_distance"], "jerk (m/s³)": m["jerk"],
         "ang. jerk (rad/s³)": m.get("angular_jerk", float("nan")), "path (m)": m.get("path_length", float("nan")),
         "spin (rad)": m.get("spin", float("nan")), "< 0.45 m": m.get("intimate", float("nan")),
         "< 1.2 m": m.get("personal", float("nan")), "min TTC (s)": m.get("min_ttc", float("nan"))}
        for k, m in results.items()
    ]
    table = markdown_table(rows, _MD_COLUMNS, formats={c: ".2f" for c in _MD_COLUMNS[3:]})
    return section(title, table) if title else table + "\n"


_MD_COLUMNS = ["setting", "distance (m)", "angle (deg)", "reward", "in band", "collisions", "lost", "min dist (m)",
               "jerk (m/s³)", "ang. jerk (rad/s³)", "path (m)", "spin (rad)", "< 0.45 m", "< 1.2 m", "min TTC (s)"]


def comparison_table(results: Mapping, suite: str, metrics: Sequence[str] = ("reward", "collisions")) -> str:
    """The thesis Table 3.1 form: a row per setting of ``suite``, a column per policy and metric, a mean row.

    ``results``: :attr:`FollowRun.results` (``{policy: {suite: {setting: {metric: value}}}}``); policies
    without ``suite`` are left out.
    """


    import numpy as np

    pols = [p for p in results if suite in results[p]]
    if not pols:
        raise ValueError(f"comparison_table: no policy has results on {suite!r}")
    settings = list(results[pols[0]][suite])
    cols = [f"{p} {m}" for p in pols for m in metrics]
    rows = [{"setting": s, **{f"{p} {m}": results[p][suite].get(s, {}).get(m, float("nan")) for p in pols
                              for m in metrics}} for s in settings]
    rows.append({"setting": "mean", **{c: float(np.nanmean([r[c] for r in rows])) for c in cols}})
    return markdown_table(rows, ["setting"] + cols, formats={c: ".2f" for c in cols})


def mismatch_config(env_config: dict | None = None, mismatch: Mapping | None = None) -> dict:
    """``EnvConfig`` fields of ``env_config`` with the robot ``mismatch`` (:data:`DEFAULT_MISMATCH` when None).

    The planner keeps the nominal robot's velocity and acceleration limits (it does not know the
    mismatch); only the simulated robot changes.
    """

    base = EnvConfig.from_dict(dict(env_config or {}))
    mm = dict(DEFAULT_MISMATCH if mismatch is None else mismatch)
    nominal = base.planner_params()
    planner = dict(base.planner or ())
    for k in ("max_v", "min_v", "max_w", "max_acc", "max_ang_acc"):
        planner.setdefault(k, float(getattr(nominal, k)))
    robot = {f: getattr(base.robot, f) for f in RobotParams.__dataclass_fields__}
    unknown = set(mm) - set(robot)
    if unknown:
        raise ValueError(f"mismatch_config: unknown robot fields {sorted(unknown)}; known: {sorted(robot)}")
    robot.update(mm)
    d = dict(env_config or {})
    d.update(robot=robot, planner=planner)
    return d


def conditions_run(policies: Sequence, suites: Mapping, conditions: Mapping[str, dict | None], title: str,
                   keys: Sequence[str] = ("reward", "in_band", "collisions", "lost", "jerk"), n_episodes: int = 4,
                   seed: int = 0, out_dir: str | os.PathLike | None = None, stem: str = "conditions",
                   log: Callable[[str], None] | None = _print, base_dir: str | os.PathLike | None = None,
                   extra: Mapping | None = None, known: Mapping | None = None) -> dict:
    """Every policy on every suite under each of ``conditions`` (``{name: EnvConfig fields}``, the first the reference).

    Returns ``{"results": {condition: FollowRun.results}, "summary": rows, "markdown": text}``: a row per
    policy, suite and condition with the means of ``keys`` over the settings and ``reward_change``,
    the reward minus the first condition's; ``extra`` entries are added (to the JSON too);
    ``known``: ``{condition: FollowRun.results}`` already evaluated (not run again).  With
    ``out_dir``: ``<stem>.json`` and ``<stem>.md``.
    """
    import numpy as np

    known = dict(known or {})
    results = {c: known[c] if c in known else run(policies, suites, n_episodes=n_episodes, seed=seed, env_config=cfg,
                                                  out_dir=None, log=log, base_dir=base_dir).results
               for c, cfg in conditions.items()}
    ref = next(iter(conditions))
    rows = []
    for pol in results[ref]:
        for suite in results[ref][pol]:
            means = {c: {k: float(np.mean([m[k] for m in results[c][pol][suite].values()])) for k in keys}
                     for c in conditions}
            for c in conditions:
                rows.append({"policy": pol, "suite": suite, "condition": c, **means[c],
                             "reward_change": means[c]["reward"] - means[ref]["reward"]})
    md = (f"### {title} ({n_episodes} episodes a setting, means over the settings)\n\n"
          + markdown_table(rows, ["policy", "suite", "condition", *keys, "reward_change"],
                           formats={k: ".2f" for k in (*keys, "reward_change")}) + "\n")
    out = {**dict(extra or {}), "results": results, "summary": rows, "markdown": md}
    if out_dir is not None:
        o = Path(out_dir)
        o.mkdir(parents=True, exist_ok=True)
        (o / f"{stem}.json").write_text(json.dumps({k: v for k, v in out.items() if k != "markdown"}, indent=2))
        (o / f"{stem}.md").write_text(md)
    return out


def mismatch_run(policies: Sequence, suites: Mapping, mismatch: Mapping | None = None, n_episodes: int = 4,
                 seed: int = 0, env_config: dict | None = None, out_dir: str | os.PathLike | None = None,
                 log: Callable[[str], None] | None = _print, base_dir: str | os.PathLike | None = None) -> dict:
    """Every policy on every suite, nominal and with the robot ``mismatch`` (:func:`mismatch_config`).

    :func:`conditions_run` with the conditions ``nominal`` and ``mismatch`` (reward, in band,
    collisions, lost, jerk), plus ``"mismatch"``: the fields; with ``out_dir``: ``mismatch.json`` / ``mismatch.md``.
    """
    mm = dict(DEFAULT_MISMATCH if mismatch is None else mismatch)
    conds = {"nominal": env_config, "mismatch": mismatch_config(env_config, mm)}
    title = "Dynamics mismatch (" + ", ".join(f"{k} {v}" for k, v in mm.items()) + "; planner keeps the nominal limits)"
    return conditions_run(policies, suites, conds, title, n_episodes=n_episodes, seed=seed, out_dir=out_dir,
                          stem="mismatch", log=log, base_dir=base_dir, extra={"mismatch": mm})


#: The tracker faults of :func:`faults_run` (``follow.world.faults.Faults`` fields): a fifth of the
#: steps lost in bursts up to 1 s, 3 cm jitter, 0.2 s latency, 2 % of the steps on a nearby pedestrian.
DEFAULT_FAULTS = {"drop": 0.2, "jitter": 0.03, "delay": 0.2, "jump": 0.02}
#: What the fault tables show.
FAULT_KEYS = ("reward", "in_band", "collisions", "min_distance", "intimate", "blind_steps", "blind_max_s")


def faults_run(policies: Sequence, suites: Mapping, faults: Mapping | None = None, n_episodes: int = 4,
               seed: int = 0, env_config: dict | None = None, out_dir: str | os.PathLike | None = None,
               log: Callable[[str], None] | None = _print, base_dir: str | os.PathLike | None = None,
               stem: str = "faults", clean: Mapping | None = None, faulty: Mapping | None = None) -> dict:
    """Every policy on every suite with a clean tracker and with ``faults`` (:data:`DEFAULT_FAULTS` when None).

    :func:`conditions_run` with the conditions ``clean`` and ``faults`` (:data:`FAULT_KEYS`: reward,
    in band, collisions, min distance, intimate share, steps without a fresh detection and the
    longest such stretch), plus ``"faults"``: the fields; with ``out_dir``: ``<stem>.json`` / ``<stem>.md``.
    ``clean`` / ``faulty``: the two conditions' results when already evaluated (same policies, suites,
    episodes and seed; ``FollowRun.results`` / ``FollowRun.faulty`` of :func:`run` with ``faults``).
    Evaluated here, both conditions come from one :func:`run` with ``faults`` (a compilation a policy).
    """
    from jaxfollow.follow.world.faults import Faults

    ft = Faults.from_dict(dict(DEFAULT_FAULTS if faults is None else faults))
    conds = {"clean": env_config, "faults": {**dict(env_config or {}), "faults": ft}}
    title = ("Tracker faults (" + ", ".join(f"{k} {v}" for k, v in ft.as_dict().items() if v) +
             "; `blind`: steps without a fresh detection)")
    known = {c: r for c, r in (("clean", clean), ("faults", faulty)) if r is not None}
    if len(known) < 2:
        both = run(policies, suites, n_episodes=n_episodes, seed=seed, env_config=env_config, log=log,
                   base_dir=base_dir, faults=ft)
        known = {"clean": both.results, "faults": both.faulty, **known}
    return conditions_run(policies, suites, conds, title, keys=FAULT_KEYS, n_episodes=n_episodes, seed=seed,
                          out_dir=out_dir, stem=stem, log=log, base_dir=base_dir, extra={"faults": ft.as_dict()},
                          known=known)


def write(run_: FollowRun, out_dir: str | os.PathLike) -> list[Path]:
    """``results.json`` and ``results.md`` of a :class:`FollowRun` into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "results.json", out / "results.md"]
    paths[0].write_text(json.dumps(run_.results, indent=2))
    paths[1].write_text(run_.markdown)
    return paths


__all__ = ["to_markdown", "BUILTIN", "DEFAULT_MISMATCH", "FollowRun", "REAL_PATHS", "comparison_table", "load_env_config",
           "mismatch_config", "mismatch_run", "conditions_run", "faults_run", "DEFAULT_FAULTS", "FAULT_KEYS", "policy_label", "run", "suites_with_paths", "write"]


def write_replays(policies: Sequence, suites: Mapping, out_dir: str | os.PathLike, per_suite: int = 1,
                  seed: int = 0, env_config: dict | None = None, faults: Mapping | None = None,
                  base_dir: str | os.PathLike | None = None, rollouts: Mapping | None = None) -> list[Path]:
    """Replays of one episode of the first ``per_suite`` settings of every suite, for every policy: an
    animated GIF (:func:`jaxfollow.viz.follow.replay_gif`) and a self-contained HTML page
    (:func:`~jaxfollow.viz.follow.replay_html`), ``out_dir/replays/<policy>/<suite>__<setting>.gif|.html``;
    returns the GIFs' paths.

    ``policies``, ``suites`` and ``base_dir`` as :func:`run` takes them; ``faults``: the tracker of the episodes.
    ``rollouts``: ``FollowRun.rollouts`` of a run of the same suites, episodes of the same seed and tracker
    (``keep_rollouts``): a setting found there replays its first episode, nothing is run again; any other
    is evaluated alone (one episode; the same episode, as each episode's keys do not depend on the batch).
    """
    from jaxfollow.viz.follow import replay_gif, replay_html

    written = []
    for label, pol in (policy_label(p, base_dir) for p in policies):
        policy = None  # resolved (a learned one loaded) only if a setting has to run
        for suite_name, suite in suites.items():
            scen = episodes.resolve_scenarios(suite)
            for name in list(scen)[: max(int(per_suite), 0)]:
                rolls = ((rollouts or {}).get(label) or {}).get(suite_name)
                if rolls is None or name not in rolls:
                    policy = resolve(pol) if policy is None else policy
                    _, rolls = episodes.evaluate(policy, {name: scen[name]}, n_episodes=1, seed=seed,
                                                 env_config=env_config, faults=faults, return_rollouts=True)
                body = np.asarray(scen[name].joints) if scen[name].has_body else None
                path = Path(out_dir) / "replays" / label / f"{suite_name}__{name}.gif"
                written.append(Path(replay_gif(rolls[name], str(path), joints=body, title=f"{label}: {name}")))
                replay_html(rolls[name], str(path.with_suffix(".html")), joints=body, title=f"{label}: {name}")
    return written
