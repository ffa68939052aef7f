"""The main job: build the embedded data, train and evaluate every part, write ``runs/demo/``.

Run everything::

    python -m jaxfollow.demo                 # all stages, the shipped demo.yaml
    jaxfollow-demo --stage data              # one stage (repeat --stage for several)
    jaxfollow-demo --list                    # the stages and what each writes

Each stage reads only the config and what earlier stages saved under the
output directory (default ``runs/demo`` below the working directory), so any
stage can be rerun alone.  ``report`` gathers the JSON results of whatever
stages have run into ``report.md``.  The stages call the library
(``jaxfollow.training``, ``jaxfollow.eval``); configs are the shipped ones
(``jaxfollow.configs.config_path``) unless a path to a file is given.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

from jaxfollow.configs import config_path
from jaxfollow.eval import diverse_stage
from jaxfollow.eval.results_doc import write_results
from jaxfollow.eval.tables import demote_headings, markdown_table

#: The demo's config: a shipped config name (``jaxfollow.configs``) or a YAML path.
DEFAULT_CONFIG = "demo.yaml"
#: The loso stage's folder: one model per left-out source (``loso.sources``)
LOSO = "loso"
#: Columns of the data statistics table (``results/data.json`` rows).
DATA_COLUMNS = ["source", "split", "clips", "seconds", "windows", "speed_median", "speed_p95", "height_median"]
#: Metric columns of the baseline tables.
METRIC_COLUMNS = ["ade_pose", "fde_pose", "ade_traj", "fde_traj", "mpjpe"]


# --------------------------------------------------------------------------- context


@dataclasses.dataclass
class Context:
    """What every stage gets: the config, the output folder and the (cached) datasets."""

    config: dict
    out: Path
    progress: bool = True
    _cache: dict = dataclasses.field(default_factory=dict)

    def path(self, *parts: str) -> Path:
        p = self.out.joinpath(*parts)
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    def save_json(self, name: str, obj) -> Path:
        p = self.path("results", name)
        p.write_text(json.dumps(obj, indent=2, default=float))
        return p

    def load_json(self, name: str):
        p = self.out / "results" / name
        return json.loads(p.read_text()) if p.exists() else None

    def update_json(self, name: str, entries: dict) -> Path:
        """Add ``entries`` to the mapping saved as ``name`` (stages running side by side: under a file lock)."""
        import fcntl

        with open(self.path("results", ".lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            return self.save_json(name, {**(self.load_json(name) or {}), **entries})

    # -- data ---------------------------------------------------------------
    def model_config(self) -> dict:
        """The STPOTR config with the demo's data overrides: its data section defines every split."""
        if "model_config" not in self._cache:
            from jaxfollow.training import load_config

            cfg = self.config
            overrides = list(cfg["data"].get("set") or []) + list(cfg["stpotr"].get("set") or [])
            self._cache["model_config"] = load_config(config_path(cfg["stpotr"]["config"]), overrides)
        return self._cache["model_config"]

    def splits(self):
        """``training.DataSplits`` of the demo's data specs, exactly as training sees them."""
        if "splits" not in self._cache:
            from jaxfollow.training import load_data

            self._cache["splits"] = load_data(list(self.config["data"]["specs"]), self.model_config())
        return self._cache["splits"]

    def test_sets(self) -> dict:
        """source name -> (past, future) world windows of its test split."""
        if "test_sets" not in self._cache:
            from jaxfollow import data

            d = self.model_config()["data"]
            sets = {}
            for name, (_, _, test) in self.splits().sources.items():
                if test:
                    sets[name] = data.windows(test, past=int(d["past"]), future=int(d["future"]),
                                              stride=int(self.config["windows"]["stride"]), skip_short=True)
            self._cache["test_sets"] = sets
        return self._cache["test_sets"]


def _log(msg: str) -> None:
    print(msg, flush=True)


# --------------------------------------------------------------------------- stages


def stage_data(ctx: Context) -> dict:
    """Build the synthetic dataset, load the real corpus, print statistics, draw skeletons."""
    from jaxfollow import skeleton, viz
    from jaxfollow.data.windows import count_windows

    d = ctx.model_config()["data"]
    t0 = time.perf_counter()
    splits = ctx.splits()
    t_load = time.perf_counter() - t0
    rows = []
    for source, parts in splits.sources.items():
        for split, clips in zip(("train", "val", "test"), parts):
            if not clips:
                continue
            joints = [c.joints for c in clips]
            speed = np.concatenate(
                [np.linalg.norm(np.diff(j[:, skeleton.ROOT, :2], axis=0), axis=-1) * c.fps for j, c in zip(joints, clips)]
            )
            height = [float(np.median(j[:, skeleton.HEAD, 2] - np.minimum(j[:, skeleton.LEFT_FOOT, 2], j[:, skeleton.RIGHT_FOOT, 2]))) for j in joints]
            n_win = count_windows(clips, past=int(d["past"]), future=int(d["future"]), stride=1)
            rows.append(
                {
                    "source": source,
                    "split": split,
                    "clips": len(clips),
                    "seconds": float(sum(c.seconds for c in clips)),
                    "windows": n_win,
                    "speed_median": float(np.median(speed)),
                    "speed_p95": float(np.percentile(speed, 95)),
                    "height_median": float(np.median(height)),
                    "actions": sorted({c.action for c in clips if c.action}),
                    "names": [c.name for c in clips] if source == "cmu" else [],
                }
            )
    _log(markdown_table(rows, DATA_COLUMNS))
    # figures: a few skeleton sequences of different kinds with their hip paths
    by_kind = {}
    for c in splits.train:
        if c.subject.startswith("synthetic"):
            by_kind.setdefault(c.action, c)
    picks = list(by_kind.values())[:6] + [c for c in splits.test if not c.subject.startswith("synthetic")][:2]
    fig = viz.plot_clips(picks, seconds=3.0, every=5)
    fig.savefig(ctx.path("figures", "skeletons.png"), dpi=90)
    fig = viz.plot_hip_paths(splits.train[:20] + [c for c in splits.train if not c.subject.startswith("synthetic")])
    fig.savefig(ctx.path("figures", "hip_paths.png"), dpi=90)
    result = {"rows": rows, "load_seconds": t_load, "figures": ["figures/skeletons.png", "figures/hip_paths.png"]}
    ctx.save_json("data.json", result)
    return result


def stage_baselines(ctx: Context) -> dict:
    """Zero- and constant-velocity baselines on the synthetic test split and the real test subjects."""
    from jaxfollow import metrics, viz
    from jaxfollow.models.baselines import constant_velocity, zero_velocity

    future = int(ctx.model_config()["data"]["future"])
    methods = {
        "zero_velocity": lambda p: zero_velocity(p, future),
        "constant_velocity": lambda p: constant_velocity(p, future),
        "cv_traj_zero_pose": lambda p: constant_velocity(p, future, pose="zero"),
    }
    result, curves = {}, {}
    for set_name, (past, fut) in ctx.test_sets().items():
        result[set_name] = {}
        for name, fn in methods.items():
            pred = fn(past)
            result[set_name][name] = metrics.summary(pred, fut) | {"windows": int(past.shape[0])}
            curves[f"{set_name}/{name}"] = metrics.per_horizon(pred, fut, kind="pose")
        _log(f"\n{set_name} ({past.shape[0]} windows)")
        _log(_metric_table(result[set_name]))
    fig = viz.plot_horizon_curves(curves, ylabel="pose error (m, 48-D norm)")
    fig.savefig(ctx.path("figures", "baselines_horizon.png"), dpi=90)
    ctx.save_json("baselines.json", result)
    return result


def stage_stpotr(ctx: Context) -> dict:
    """Train STPOTR (small config) on the embedded data -> ``stpotr/`` (resumes if interrupted)."""
    from jaxfollow.models import train
    from jaxfollow.training import NonFiniteLossError

    steps = int(ctx.config["stpotr"]["steps"])
    splits = ctx.splits()
    print(splits.describe(), file=sys.stderr)
    t0 = time.perf_counter()
    try:
        res = train(ctx.model_config(), splits.train, splits.val, ctx.out / "stpotr", steps=steps, progress=ctx.progress)
    except (NonFiniteLossError, ValueError) as e:
        raise RuntimeError(f"STPOTR training failed: {e}") from e
    _log(json.dumps({"out": str(res.out_dir), "step": res.step, "resumed_from": res.start_step,
                     "final_loss": float(res.losses[-1]) if len(res.losses) else None,
                     "best_step": res.best_step, "best_val": res.best_metric,
                     "samples_per_s": res.samples_per_s, "stopped_early": res.stopped_early}))
    result = {"out": "stpotr", "steps": steps, "seconds": time.perf_counter() - t0}
    ctx.save_json("stpotr.json", result)
    return result


def stage_motion_eval(ctx: Context) -> dict:
    """STPOTR against zero/constant velocity on every test split, per source and per motion kind -> ``motion_eval/``.

    The real source's table names its test subjects (``data.test_subjects``).
    """
    from jaxfollow.data import motion_kind
    from jaxfollow.eval.motion import FAULTS, evaluate_checkpoints

    ck = ctx.out / "stpotr"
    if not (ck / "config.yaml").exists():
        raise RuntimeError(f"no trained STPOTR in {ck}: run the stpotr stage first")
    out = ctx.out / "motion_eval"
    result = evaluate_checkpoints([(str(ck), "STPOTR")], list(ctx.config["data"]["specs"]), out,
                                  stride=int(ctx.config["windows"]["stride"]), kind_fn=motion_kind, faults=FAULTS)
    if not result["sets"]:
        raise RuntimeError("motion evaluation found no test windows")
    _log((out / "motion_table.md").read_text())
    ctx.save_json("motion_eval.json", result)
    return result


def stage_loso(ctx: Context) -> dict:
    """Leave one source out: for each source of ``loso.sources``, STPOTR trained as by the stpotr stage (same
    config and steps) on the other sources of ``data.specs`` only, then tested on every clip of the source it never
    saw -> ``loso/<source>/`` (the model, resumable) and ``loso/<source>/eval/`` (tables per motion kind)."""
    from jaxfollow.data import motion_kind
    from jaxfollow.eval.motion import FAULTS, evaluate_checkpoints
    from jaxfollow.models import train
    from jaxfollow.training import NonFiniteLossError, load_data

    specs = list(ctx.config["data"]["specs"])
    sources = list((ctx.config.get("loso") or {}).get("sources") or [])
    unknown = [s for s in sources if s not in specs]
    if unknown:
        raise RuntimeError(f"loso.sources {unknown} are not in data.specs {specs}")
    steps = int(ctx.config["stpotr"]["steps"])
    result = {}
    for source in sources:
        rest = [s for s in specs if s != source]
        # the other sources split as the stpotr stage splits them (the left-out source's named subjects pass over)
        splits = load_data(rest, ctx.model_config(), strict_subjects=False)
        print(f"leave out {source}: " + splits.describe(), file=sys.stderr)
        out = ctx.out / LOSO / source
        t0 = time.perf_counter()
        try:
            res = train(ctx.model_config(), splits.train, splits.val, out, steps=steps, progress=ctx.progress)
        except (NonFiniteLossError, ValueError) as e:
            raise RuntimeError(f"STPOTR training without {source} failed: {e}") from e
        trained = time.perf_counter() - t0
        table = evaluate_checkpoints([(str(out), "STPOTR")], [source], out / "eval", split="all",
                                     stride=int(ctx.config["windows"]["stride"]), kind_fn=motion_kind, faults=FAULTS)
        _log((out / "eval" / "motion_table.md").read_text())
        result[source] = {"trained_on": rest, "steps": res.step, "train_seconds": trained, **table}
        if (ctx.config.get(LOSO) or {}).get("dmmgan"):  # DMMGAN on this model, against it on the same source
            result[source]["dmmgan"] = diverse_stage.loso_dmmgan(ctx, splits, out, source)
    ctx.update_json("loso.json", result)  # a full run trains each source in a job of its own
    return result


def _policy_folder(policy) -> str:
    """The folder a configured policy name needs below the output folder (``lbgp``, ``x=lbgp``, ``stpotr:stpotr``)."""
    name = str(policy).split("=")[-1]
    return name.split(":", 1)[1] if ":" in name else name


def _evaluate_policies(ctx: Context, section: str, bodies: bool = False) -> dict:
    """The configured policies on the configured suites and the carried ETH/UCY paths (``paths_per_file`` > 0)
    -> ``<out>/<section>/``; with ``faults`` also through a faulty tracker (``faults.md``)."""
    import importlib.resources

    from jaxfollow.eval import follow

    cfg = ctx.config[section]
    per_file = int(cfg.get("paths_per_file", 0))
    with importlib.resources.as_file(importlib.resources.files("jaxfollow") / "assets" / "paths") as paths:
        suites = follow.suites_with_paths(list(cfg["suites"]), [paths] if per_file > 0 else [],
                                          paths_per_file=max(per_file, 1), bodies=bodies)
    policies = [p for p in cfg["policies"] if p in follow.BUILTIN or (ctx.out / _policy_folder(p)).is_dir()]
    missing = [p for p in cfg["policies"] if p not in policies]
    if missing:
        _log(f"{section}: no trained {missing} under {ctx.out} (run their stages first); evaluating {policies}")
    replays = int(cfg.get("replay", 0))
    faults = dict(cfg["faults"]) if cfg.get("faults") else None  # the same episodes through a faulty tracker too
    run = follow.run(policies, suites, n_episodes=int(cfg["n_episodes"]), out_dir=ctx.out / section, base_dir=ctx.out,
                     keep_rollouts=replays > 0, faults=faults)
    ctx.save_json(f"{section}.json", run.results)
    if faults:  # -> <section>/faults.md
        follow.faults_run(policies, suites, faults, n_episodes=int(cfg["n_episodes"]), out_dir=ctx.out / section,
                          base_dir=ctx.out, clean=run.results, faulty=run.faulty)
    if replays > 0:  # the first episode of the first settings per policy of the first suite -> <section>/replays/
        first = dict([next(iter(suites.items()))])
        follow.write_replays(policies, first, ctx.out / section, replays, base_dir=ctx.out, rollouts=run.rollouts)
    return run.results


def stage_follow(ctx: Context) -> dict:
    """HC and the heuristic on the Table 3.1 and §3.2.4 suites and on real ETH/UCY paths -> ``follow/``."""
    return _evaluate_policies(ctx, "follow")


def stage_predictive(ctx: Context) -> dict:
    """Prediction-driven following (§3.3.1, ``stpotr:stpotr``, ``dmmgan:dmmgan``) against HC and LBGP on people with a body
    (Table 3.5, sit-to-stand, the ETH/UCY paths walked by the procedural body) -> ``predictive/``."""
    return _evaluate_policies(ctx, "predictive", bodies=True)


def stage_follow_heldout(ctx: Context) -> dict:
    """Following people no model trained on: every Bandai-1 walk, HC and LBGP against the STPOTR of
    ``loso/bandai1`` (never saw Bandai-1), plain and guarded, clean and under tracker faults -> ``follow_heldout/``."""
    return _evaluate_policies(ctx, "follow_heldout", bodies=True)


def stage_dmmgan(ctx: Context) -> dict:
    """Train the small diverse predictors (DMMGAN; MMGAN, HipOnly, DLow as configured) -> ``dmmgan/`` ...
    (:func:`jaxfollow.eval.diverse_stage.stage_dmmgan`)."""
    return diverse_stage.stage_dmmgan(ctx)


def stage_diverse_eval(ctx: Context) -> dict:
    """Tables 2.1/2.2 of the diverse predictors against STPOTR and the baselines -> ``diverse_eval/``
    (:func:`jaxfollow.eval.diverse_stage.stage_diverse_eval`)."""
    return diverse_stage.stage_diverse_eval(ctx)


def stage_lbgp(ctx: Context) -> dict:
    """Train a small LBGP (D4PG goal policy) -> ``lbgp/`` (:func:`jaxfollow.eval.lbgp_stage.stage_lbgp`)."""
    from jaxfollow.eval import lbgp_stage as demo_stage

    return demo_stage.stage_lbgp(ctx)


def _section(module: str, ctx: Context) -> list[str]:
    """A stage module's ``report_section(ctx)`` lines, or none when the module is not importable."""
    import importlib

    return list(importlib.import_module(module).report_section(ctx))


def stage_report(ctx: Context) -> dict:
    """Gather every stage's results into ``report.md``."""
    source = Path(ctx.config.get("_source", DEFAULT_CONFIG))
    shown = source.name if source.parent == config_path(DEFAULT_CONFIG).parent else str(source)
    lines = ["# jaxfollow demo report", "", f"Config: `{shown}`", ""]
    data_res = ctx.load_json("data.json")
    if data_res:
        lines += ["## Data", "", "Embedded synthetic motion (procedural, `jaxfollow.data.synthetic`) and the real "
                  "motion corpora the project carries (CMU and Bandai-Namco motion capture, `jaxfollow.data.real_corpus`), "
                  "split by subject (a Bandai-1 style counts as one).", ""]
        lines += [markdown_table(data_res["rows"], DATA_COLUMNS), ""]
        lines += ["![skeletons](figures/skeletons.png)", "", "![hip paths](figures/hip_paths.png)", ""]
    base = ctx.load_json("baselines.json")
    if base:
        lines += ["## Simple baselines (0.5 s observed → 2 s predicted, metres)", ""]
        lines += ["ADE/FDE pose: 48-D norm per frame (thesis/DLow form); MPJPE: per-joint mean, hip-relative.", ""]
        for set_name, table in base.items():
            lines += [f"### {set_name}", "", _metric_table(table), ""]
        lines += ["![baselines per horizon](figures/baselines_horizon.png)", ""]
    motion_md = ctx.out / "motion_eval" / "motion_table.md"
    if ctx.load_json("motion_eval.json") and motion_md.exists():
        lines += ["## STPOTR against the baselines", "", f"Checkpoint: `stpotr/` (trained by the stpotr stage).", ""]
        lines += [demote_headings(motion_md.read_text()), ""]
        lines += [f"![{p.stem}](motion_eval/{p.name})" for p in sorted((ctx.out / "motion_eval").glob("*.png"))] + [""]
    loso = ctx.load_json("loso.json") or {}
    for source in [s for s in (ctx.config.get("loso") or {}).get("sources") or [] if s in loso]:
        md = ctx.out / LOSO / source / "eval" / "motion_table.md"
        if md.exists():
            lines += [f"## STPOTR on a source it never trained on: {source}", "",
                      f"Every clip of `{source}`; the model (`{LOSO}/{source}/`) trained as `stpotr/` on "
                      f"{', '.join(f'`{s}`' for s in loso[source]['trained_on'])} only.", ""]
            lines += [demote_headings(md.read_text()), ""] + diverse_stage.loso_report(ctx, ctx.out / LOSO / source)
    if ctx.load_json("diverse_eval.json") or ctx.load_json("dmmgan.json"):
        lines += _section("jaxfollow.eval.diverse_stage", ctx)
    if ctx.load_json("lbgp.json"):
        lines += _section("jaxfollow.eval.lbgp_stage", ctx)
    for section, title in (("follow", "Following ahead"), ("predictive", "Prediction-driven following (§3.3)"),
                           ("follow_heldout", "Following people no model trained on (Bandai-1 walks)")):
        md = ctx.out / section / "results.md"
        if ctx.load_json(f"{section}.json") and md.exists():
            text = demote_headings(md.read_text()).replace("](", f"]({section}/")
            lines += [f"## {title}: {', '.join(ctx.load_json(f'{section}.json'))}", "", text, ""]
            faults_md = ctx.out / section / "faults.md"
            if faults_md.exists():
                lines += [demote_headings(faults_md.read_text()), ""]
            gifs = sorted((ctx.out / section / "replays").glob("*/*.gif"))
            if gifs:
                lines += ["Replays (one episode a policy; person orange with the body from above, predicted path "
                          "green, robot blue with the optimiser's band, goal a black cross):", ""]
                for g in gifs:
                    page = g.with_suffix(".html")
                    lines += [f"![{g.parent.name}]({g.relative_to(ctx.out)})"]
                    if page.exists():
                        lines += [f"([{g.parent.name}: the same episode to step through]({page.relative_to(ctx.out)}))"]
                lines += [""]
    times = ctx.load_json("timings.json")
    if times:
        lines += ["## Stage times", "", "Wall seconds of the latest run of each stage on this machine.", ""]
        lines += [markdown_table([{"stage": k, "seconds": v} for k, v in times.items()], ["stage", "seconds"],
                                 formats={"seconds": ".1f"}), ""]
    stages_done = [p.stem for p in sorted((ctx.out / "results").glob("*.json"))]
    lines += ["---", f"Stages with results: {', '.join(stages_done)}."]
    ctx.path("report.md").write_text("\n".join(lines) + "\n")
    _log(f"wrote {ctx.out / 'report.md'}")
    return {"report": str(ctx.out / "report.md")}


STAGES: dict[str, tuple[Callable[[Context], dict], str]] = {
    "data": (stage_data, "dataset statistics -> results/data.json, figures/skeletons.png, figures/hip_paths.png"),
    "baselines": (stage_baselines, "zero/constant velocity on synthetic test + real test subjects -> results/baselines.json"),
    "stpotr": (stage_stpotr, "train STPOTR (small config) -> stpotr/ (checkpoints, norm stats, logs)"),
    "motion_eval": (stage_motion_eval, "STPOTR vs baselines per source and motion kind -> motion_eval/ (tables, figures)"),
    "loso": (stage_loso, "STPOTR trained without each source of loso.sources, tested on all its clips -> loso/<source>/"),
    "dmmgan": (stage_dmmgan, "train small DMMGAN (and the variants the config names) -> dmmgan/ ..."),
    "diverse_eval": (stage_diverse_eval, "Tables 2.1/2.2: diverse predictors vs STPOTR and baselines -> diverse_eval/"),
    "lbgp": (stage_lbgp, "train a small LBGP (D4PG goal policy) -> lbgp/"),
    "follow": (stage_follow, "HC, heuristic and the trained LBGP on table3_1, table3_2_4, ETH/UCY paths -> follow/"),
    "predictive": (stage_predictive, "STPOTR- and DMMGAN-driven following vs HC and LBGP on Table 3.5, sit-stand, ETH/UCY paths "
                   "with bodies -> predictive/"),
    "follow_heldout": (stage_follow_heldout, "HC, LBGP and the STPOTR that never saw Bandai-1 (plain, guarded) following "
                       "every Bandai-1 walk, clean and with tracker faults -> follow_heldout/"),
    "report": (stage_report, "everything above -> report.md"),
}


# --------------------------------------------------------------------------- tables


def _metric_table(table: dict[str, dict]) -> str:
    """A baseline table: a row per method, the metric columns (and ``ms_per_batch`` where any row has it)."""
    rows = [{"method": name, **vals} for name, vals in table.items()]
    extra = [c for c in ("ms_per_batch",) if any(c in r for r in rows)]
    return markdown_table(rows, ["method"] + METRIC_COLUMNS + extra)


# --------------------------------------------------------------------------- CLI


def load_demo_config(path: str | Path = DEFAULT_CONFIG, overrides: list[str] | tuple = ()) -> dict:
    """The demo config: a YAML file or shipped config name (``config_path``), then ``KEY=VALUE`` overrides.

    ``_source`` holds the file read.

    Raises:
      ValueError: no such file or shipped config, not a mapping, or a malformed override.
    """
    from jaxfollow.config import apply_overrides, read_yaml

    p = config_path(path)
    cfg = apply_overrides(read_yaml(p), list(overrides))
    cfg["_source"] = str(p)
    return cfg


#: What a stage reads of the others, beyond the models its policies name (:func:`full_run_jobs`).
NEEDS: dict[str, tuple[str, ...]] = {"motion_eval": ("stpotr",), "dmmgan": ("stpotr",), "diverse_eval": ("stpotr", "dmmgan")}
#: The order in which a full run starts the stages that can start: the longest chains first (the
#: left-out models before the heldout following, STPOTR and LBGP before what they drive).
PRIORITY = ("data", "baselines", "loso", "stpotr", "lbgp", "dmmgan", "follow_heldout", "predictive", "follow",
            "motion_eval", "diverse_eval", "report")


def full_run_jobs(config: dict, args: argparse.Namespace, out: Path) -> list:
    """A full run as :class:`jaxfollow.jobs.Job` s in :data:`PRIORITY` order: a job per stage, the loso stage
    one per left-out source (``loso:<source>``), each a ``--stage`` child logging to ``out/logs/<job>.log``."""
    from jaxfollow.jobs import Job

    sources = list((config.get("loso") or {}).get("sources") or [])
    names = {st: [f"{LOSO}:{x}" for x in sources] if st == LOSO else [st] for st in STAGES}
    # the job a policy's folder below `out` waits for: a stage's own, loso/<source>, e2e/ (the lbgp stage's)
    maker = {**{st: st for st in STAGES if st != LOSO}, **{f"{LOSO}/{x}": f"{LOSO}:{x}" for x in sources}, "e2e": "lbgp"}
    jobs = []
    for stage in PRIORITY:
        needs = [n for d in NEEDS.get(stage, ()) for n in names[d]]
        if stage in ("follow", "predictive", "follow_heldout"):
            needs += [maker[f] for f in map(_policy_folder, (config.get(stage) or {}).get("policies", [])) if f in maker]
        if stage == "report":
            needs = [n for st in STAGES if st != "report" for n in names[st]]
        after = tuple(dict.fromkeys(needs))
        for name in names[stage]:
            extra = [f"{LOSO}.sources=[{name.split(':', 1)[1]}]"] if stage == LOSO else []
            jobs.append(Job(name, tuple(_stage_command(stage, args, out, extra, job=name)), after,
                            log=out / "logs" / f"{name.replace(':', '_')}.log"))
    return jobs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxfollow.demo", description=__doc__.split("\n")[0])
    parser.add_argument("--config", default=DEFAULT_CONFIG, help="YAML file or shipped config name (default: demo.yaml)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: the config's `out`)")
    parser.add_argument("--stage", action="append", choices=list(STAGES), help="run only this stage (repeatable)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    parser.add_argument("--list", action="store_true", help="list the stages and exit")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--in-process", action="store_true",
                        help="run every stage in this process (default: a process per stage when several run)")
    parser.add_argument("--workers", type=int, default=None,
                        help="stages side by side in a full run (default: the config's `workers`; 1: one after another)")
    parser.add_argument("--job", default=None, help=argparse.SUPPRESS)  # a full run's name of this child
    parser.add_argument("--results", type=Path, default=None, metavar="FILE",
                        help="also write the report as FILE (docs/results.md) with the run's date and commit")
    args = parser.parse_args(argv)
    if args.list:
        for name, (_, what) in STAGES.items():
            print(f"{name:12s} {what}")
        return 0
    try:
        config = load_demo_config(args.config, args.set)
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = args.out or Path(config.get("out", "runs/demo"))
    ctx = Context(config=config, out=out, progress=not args.no_progress)
    out.mkdir(parents=True, exist_ok=True)
    stages = args.stage or list(STAGES)
    if len(stages) > 1 and not args.in_process:
        code = _run_children(stages, args, ctx, full=not args.stage)
        if code != 0:
            return code
    else:
        if config.get("compile_cache"):  # programs compiled by one stage are read back by the later ones
            from jaxfollow.predictor import use_compile_cache

            use_compile_cache(out / str(config["compile_cache"]))
        for name in stages:
            _log(f"\n=== stage {name}: {STAGES[name][1]}")
            t0 = time.perf_counter()
            STAGES[name][0](ctx)
            seconds = time.perf_counter() - t0
            ctx.update_json("timings.json", {args.job or name: seconds})
            _log(f"=== stage {name} done in {seconds:.1f} s")
    if args.results is not None:
        p = write_results(ctx.out / "report.md", args.results)
        _log(f"wrote {p}")
    return 0


def _stage_command(name: str, args: argparse.Namespace, out: Path, extra: list[str] = (), job: str | None = None) -> list:
    """``python -m jaxfollow.demo --stage name`` with the parent's config, output and overrides (then ``extra``)."""
    cmd = [sys.executable, "-m", "jaxfollow.demo", "--stage", name, "--config", str(args.config), "--out", str(out)]
    for item in [*args.set, *extra]:
        cmd += ["--set", item]
    if args.no_progress or job is not None:  # side by side, progress bars would only fill the logs
        cmd.append("--no-progress")
    return cmd + (["--job", job] if job else [])


def _run_children(stages: list[str], args: argparse.Namespace, ctx: Context, full: bool) -> int:
    """Run ``stages``, each in a child process of its own; the exit status (that of the first failed stage).

    A process each: XLA:CPU keeps each compiled program's code in memory mappings of its own, and the
    whole job in one process runs past the kernel's limit (``vm.max_map_count``, 65530), where compiling
    fails.  A full run with ``workers`` > 1 runs stages side by side as soon as what they read is saved
    (:func:`full_run_jobs`), each logging to ``out/logs/``; otherwise they run in the order given,
    printing here.  After a failure no stage starts; outputs are kept.
    """
    from jaxfollow.jobs import Job, run_with_progress

    workers = int(args.workers if args.workers is not None else ctx.config.get("workers", 1))
    if full and workers > 1:
        jobs = full_run_jobs(ctx.config, args, ctx.out)
    else:
        workers = 1
        jobs = [Job(name, tuple(_stage_command(name, args, ctx.out))) for name in stages]
    sys.stdout.flush()
    t0 = time.perf_counter()
    results = run_with_progress(jobs, workers, progress=not args.no_progress, desc="demo")
    for job in jobs:
        code = results[job.name].code
        if code not in (None, 0):
            if job.log is not None and Path(job.log).is_file():
                print("".join(Path(job.log).read_text().splitlines(keepends=True)[-20:]), file=sys.stderr)
            stage = job.cmd[job.cmd.index("--stage") + 1]
            print(f"error: stage {job.name} failed (exit status {code}); the other stages' outputs are kept in "
                  f"{ctx.out}; rerun it alone with --stage {stage}", file=sys.stderr)
            return code
    times = ctx.load_json("timings.json") or {}
    _log("\n" + "\n".join(f"{j.name:14s} {times.get(j.name, float('nan')):7.1f} s" for j in jobs)
         + f"\n{'total':14s} {time.perf_counter() - t0:7.1f} s (wall, {workers} at a time)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
