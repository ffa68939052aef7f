"""The main job's diverse-prediction stages (thesis §2.2): train DMMGAN and its rivals, Tables 2.1/2.2.

* :func:`stage_dmmgan` trains the variants of ``dmmgan.variants`` in order
  (default DMMGAN, adapted DLow, MMGAN, HipOnly) on the demo's training
  clips (``ctx.splits()``) into ``ctx.out/<variant>`` through
  :func:`jaxfollow.models.train_diverse` (checkpoints, resume: a
  rerun continues each run from its latest checkpoint, a finished run is
  left as it is; progress bar).  ``dmmgan.budget_s`` bounds the stage:
  a variant not yet started when the stage has used that many seconds is
  skipped and named in ``results/dmmgan.json`` (``skipped``).
* :func:`stage_diverse_eval` evaluates every trained variant, STPOTR
  (``ctx.out/<dmmgan.stpotr>`` when it holds a run) and the zero/constant
  velocity baselines on the test windows of every source (the synthetic test
  split and the real CMU test subjects, :meth:`Context.test_sets`):
  :mod:`jaxfollow.eval.diverse` (APD, best-of-N ADE/FDE, MADE/MFDE, pose and
  trajectory; N = ``dmmgan.n_samples``) -> ``diverse_eval/diverse_tables.md``,
  ``results/diverse_eval.json`` and two figures per set: the N end poses of
  a few windows (Fig. 2.11 form) and the N hip paths over the ground plane.
* :func:`report_section` gives the report's markdown lines.

Each variant's config is its family's shipped config (``dmmgan.configs``)
with ``model.name`` the variant, its own ``data`` section (model frame,
windows) with the demo's shared data overrides (``data.set``) and the split
keys (``training.config.SPLIT_KEYS``) of the demo's STPOTR config
(``ctx.model_config()``: the clips are ``ctx.splits()``, the same splits
and test subjects as STPOTR, so the tables compare like with like), ``train.steps`` from
``dmmgan.steps`` (``dmmgan.steps_per_variant`` per variant; a ``train.steps``
override does not count) and the overrides ``dmmgan.set`` (every variant),
``dmmgan.family_set[family]`` (``dmmgan`` or ``dlow``) and
``dmmgan.variant_set[variant]``, in that order.  DLow's CVAE
stage is ``dmmgan.dlow_cvae_fraction`` of its steps.  With ``dmmgan.base``
(an STPOTR run folder under ``ctx.out``, by default the stpotr stage's) the
DMMGAN variants refine that model's prediction (``model.base``,
:func:`jaxfollow.models.train_diverse`) in its model frame.

The ``dmmgan:`` keys and their defaults are the ``dmmgan:`` section of the shipped
``configs/demo.yaml`` (:data:`DEFAULTS`).
"""

from __future__ import annotations

import copy
import json
import time

import numpy as np

import jaxfollow
from jaxfollow.config import read_yaml
from jaxfollow.configs import config_path
from jaxfollow.eval.diverse import evaluate_diverse, sample_methods, tables_markdown, write_sample_figures, write_tables
from jaxfollow.eval.tables import demote_headings, markdown_table
from jaxfollow.models import train_diverse
from jaxfollow.models.registry import FAMILIES
from jaxfollow.training import apply_overrides, load_config, NonFiniteLossError
from jaxfollow.training.config import SPLIT_KEYS

#: The ``dmmgan:`` section of the shipped ``demo.yaml``: every key, with the value a demo config
#: that leaves it out takes (written once, there).
DEFAULTS = read_yaml("demo.yaml")["dmmgan"]
#: diverse variant -> its Task family (the key of ``dmmgan.configs``) and its table label, from the registry
FAMILY = {name: f.task for name, f in FAMILIES.items() if f.diverse}
LABELS = {name: f.label for name, f in FAMILIES.items() if f.diverse}
OUT = "diverse_eval"


def settings(ctx) -> dict:
    """The ``dmmgan:`` section over :data:`DEFAULTS`.

    Raises:
      ValueError: an unknown key or variant, or a bad number.
    """
    given = dict(ctx.config.get("dmmgan") or {})
    unknown = sorted(set(given) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"unknown dmmgan option(s) {unknown}; known: {sorted(DEFAULTS)}")
    s = {**copy.deepcopy(DEFAULTS), **given}
    s["configs"] = {**DEFAULTS["configs"], **(given.get("configs") or {})}
    bad = [v for v in s["variants"] if v not in FAMILY]
    if bad:
        raise ValueError(f"dmmgan.variants: unknown {bad}; known: {sorted(FAMILY)}")
    for k in ("steps", "n_samples", "eval_windows", "eval_batch", "figure_windows"):
        if isinstance(s[k], bool) or not isinstance(s[k], int) or s[k] < 1:
            raise ValueError(f"dmmgan.{k} must be a positive integer, got {s[k]!r}")
    if s["base"] is not None and not isinstance(s["base"], str):
        raise ValueError(f"dmmgan.base must be an STPOTR run folder under out, or null; got {s['base']!r}")
    if not 0.0 < float(s["dlow_cvae_fraction"]) < 1.0:
        raise ValueError(f"dmmgan.dlow_cvae_fraction must be in (0, 1), got {s['dlow_cvae_fraction']!r}")
    return s


def variant_steps(s: dict, variant: str) -> int:
    return int((s["steps_per_variant"] or {}).get(variant, s["steps"]))


def variant_config(ctx, variant: str) -> dict:
    """The full training config of ``variant`` (module docstring)."""

    s = settings(ctx)
    shared = list(ctx.config["data"].get("set") or [])
    cfg = load_config(config_path(s["configs"][FAMILY[variant]]), [f"model.name={variant}"] + shared)
    split = ctx.model_config()["data"]  # the clips come from ctx.splits(): record the split they were drawn by
    cfg["data"].update({k: copy.deepcopy(split[k]) for k in SPLIT_KEYS if k in split})
    steps = variant_steps(s, variant)
    first = [f"model.cvae_steps={max(1, int(float(s['dlow_cvae_fraction']) * steps))}"] if variant == "dlow" else []
    user = (list(s["set"] or []) + list((s["family_set"] or {}).get(FAMILY[variant]) or [])
            + list((s["variant_set"] or {}).get(variant) or []))
    return apply_overrides(cfg, first + user + [f"train.steps={steps}"])  # steps: dmmgan.steps(_per_variant) only


def base_run(ctx, s: dict, variant: str):
    """The STPOTR run folder a DMMGAN variant refines (``dmmgan.base`` under ``ctx.out``), ``None`` for DLow
    or ``dmmgan.base: null``.

    Raises:
      RuntimeError: the folder holds no trained run (the stpotr stage has not run).
    """
    if s["base"] is None or FAMILY[variant] != "dmmgan":
        return None
    run = ctx.out / s["base"]
    if not (run / "config.yaml").is_file():
        raise RuntimeError(f"dmmgan.base: no trained STPOTR in {run}; run the stpotr stage first "
                           "(--stage stpotr) or set dmmgan.base=null (the thesis's generators)")
    return run


def _log(msg: str) -> None:
    print(msg, flush=True)


def stage_dmmgan(ctx) -> dict:
    """Train the ``dmmgan.variants`` into ``ctx.out/<variant>`` (resumes; ``budget_s`` skips the rest)."""

    s = settings(ctx)
    splits = ctx.splits()
    t0 = time.perf_counter()
    runs, skipped = {}, []
    for variant in s["variants"]:
        spent = time.perf_counter() - t0
        if s["budget_s"] is not None and runs and spent > float(s["budget_s"]):
            skipped.append(variant)
            _log(f"dmmgan stage: {spent:.0f} s spent (budget {s['budget_s']} s): {variant} not trained")
            continue
        cfg, steps = variant_config(ctx, variant), variant_steps(s, variant)
        t1 = time.perf_counter()
        try:
            res = train_diverse(cfg, splits.train, splits.val, ctx.out / variant, steps=steps, progress=ctx.progress,
                                base=base_run(ctx, s, variant))
        except (NonFiniteLossError, ValueError) as e:
            raise RuntimeError(f"{variant} training failed: {e}") from e
        runs[variant] = {"out": variant, "steps": steps, "step": res.step, "resumed_from": res.start_step,
                         "best_step": res.best_step, "best_val": res.best_metric,
                         "samples_per_s": res.samples_per_s, "seconds": time.perf_counter() - t1}
        _log(json.dumps({variant: runs[variant]}))
    result = {"runs": runs, "skipped": skipped, "seconds": time.perf_counter() - t0}
    ctx.save_json("dmmgan.json", result)
    return result


def _predictors(ctx, s: dict) -> dict:
    """``{label: Predictor}`` of the trained variants (in ``variants`` order) and STPOTR, those that exist."""

    found = {}
    for variant in s["variants"]:
        if (ctx.out / variant / "config.yaml").exists():
            found[LABELS[variant]] = jaxfollow.load_predictor(ctx.out / variant)
    st = ctx.out / str(s["stpotr"])
    if (st / "config.yaml").exists():
        found["STPOTR"] = jaxfollow.load_predictor(st)
    return found


def stage_diverse_eval(ctx) -> dict:
    """Tables 2.1/2.2 on every test set -> ``diverse_eval/``, ``results/diverse_eval.json``."""

    s = settings(ctx)
    predictors = _predictors(ctx, s)
    if not any(label in predictors for label in (LABELS[v] for v in s["variants"])):
        raise RuntimeError(f"no trained diverse model under {ctx.out} ({', '.join(s['variants'])}): "
                           "run the dmmgan stage first")
    future_len = int(ctx.model_config()["data"]["future"])
    sets = {}
    for name, (past, fut) in ctx.test_sets().items():
        keep = np.linspace(0, past.shape[0] - 1, min(past.shape[0], s["eval_windows"])).astype(int)
        clips = [c for c in ctx.splits().sources[name][2]]
        sets[name] = (past[keep], fut[keep], len(clips))
    if not sets:
        raise RuntimeError("diverse evaluation found no test windows")
    out = ctx.out / OUT
    out.mkdir(parents=True, exist_ok=True)
    fig_label = LABELS.get(s["figure_model"], s["figure_model"])
    figures = {}

    def on_set(name, past, future, samples, entry):
        label = fig_label if fig_label in samples else next(iter(samples))
        figures[name] = write_sample_figures(out, name, past, future, samples[label], label, s["figure_windows"])

    t0 = time.perf_counter()
    res_sets = evaluate_diverse(sample_methods(predictors, future_len, s["n_samples"]), sets,
                                batch=s["eval_batch"], on_set=on_set, progress=ctx.progress)
    result = {"n_samples": s["n_samples"], "units": "metres",
              "checkpoints": {label: {"path": str(p.path), "step": p.step, "which": p.which}
                              for label, p in predictors.items()},
              "sets": res_sets, "figures": figures, "seconds": time.perf_counter() - t0}
    write_tables(result, out)
    _log(tables_markdown(result))
    ctx.save_json("diverse_eval.json", result)
    return result


def loso_dmmgan(ctx, splits, stpotr_run, source: str) -> dict:
    """DMMGAN (the ``dmmgan:`` settings) on the STPOTR that never saw ``source`` (``stpotr_run``, its base),
    trained on the same clips, then both on every clip of ``source`` (``dmmgan.eval_windows`` evenly spaced)
    -> ``stpotr_run/dmmgan/``, ``stpotr_run/diverse_eval/`` (Tables 2.1/2.2 form); returns its summary."""
    from jaxfollow.eval.diverse import evaluate_diverse_checkpoints

    s = settings(ctx)
    run, t0 = stpotr_run / "dmmgan", time.perf_counter()
    try:
        res = train_diverse(variant_config(ctx, "dmmgan"), splits.train, splits.val, run,
                            steps=variant_steps(s, "dmmgan"), progress=ctx.progress, base=stpotr_run)
    except (NonFiniteLossError, ValueError) as e:
        raise RuntimeError(f"DMMGAN training without {source} failed: {e}") from e
    seconds = time.perf_counter() - t0
    table = evaluate_diverse_checkpoints([(str(run), "DMMGAN"), (str(stpotr_run), "STPOTR")], [source],
                                         stpotr_run / OUT, split="all", stride=int(ctx.config["windows"]["stride"]),
                                         max_windows=s["eval_windows"], batch=s["eval_batch"],
                                         n_samples=s["n_samples"], figures=False)
    _log((stpotr_run / OUT / "diverse_tables.md").read_text())
    return {"steps": res.step, "train_seconds": seconds, "sets": table["sets"]}


def loso_report(ctx, stpotr_run) -> list[str]:
    """The report's lines for :func:`loso_dmmgan`'s tables in ``stpotr_run`` (none when absent)."""
    md = stpotr_run / OUT / "diverse_tables.md"
    if not md.exists():
        return []
    return [f"DMMGAN refining this model (`{stpotr_run.name}/dmmgan/`), trained on the same clips, best of "
            f"{settings(ctx)['n_samples']}:", "", demote_headings(md.read_text()), ""]


def findings(result: dict) -> list[str]:
    """The thesis's four claims (§2.2.3.2) checked on each set of a :func:`stage_diverse_eval` result."""
    lines = []
    for name, s in result["sets"].items():
        t = s["table"]
        d = t.get("DMMGAN")
        if d is None:
            continue
        said = []
        if "MMGAN" in t and d["apd"] is not None and t["MMGAN"]["apd"] is not None:
            said.append(f"APD DMMGAN {d['apd']:.3f} vs MMGAN {t['MMGAN']['apd']:.3f}")
        if "STPOTR" in t:
            said.append(f"ADE pose/traj DMMGAN {d['ade_pose']:.3f}/{d['ade_traj']:.3f} vs STPOTR "
                        f"{t['STPOTR']['ade_pose']:.3f}/{t['STPOTR']['ade_traj']:.3f}")
        if "HipOnly" in t:
            said.append(f"ADE traj HipOnly {t['HipOnly']['ade_traj']:.3f} vs DMMGAN {d['ade_traj']:.3f}")
        if "Adapted DLow" in t:
            dl = t["Adapted DLow"]
            said.append(f"DLow APD {dl['apd']:.3f}, ADE pose/traj {dl['ade_pose']:.3f}/{dl['ade_traj']:.3f}")
        if said:
            lines.append(f"- {name}: " + "; ".join(said) + ".")
    return lines


def report_section(ctx) -> list[str]:
    """The report's markdown lines for the two stages (empty when neither has run)."""

    train_res, ev = ctx.load_json("dmmgan.json"), ctx.load_json("diverse_eval.json")
    if not train_res and not ev:
        return []
    lines = ["## Diverse prediction: DMMGAN, MMGAN, HipOnly, adapted DLow (thesis §2.2)", ""]
    if train_res:
        rows = [{"model": LABELS.get(v, v), **r} for v, r in train_res["runs"].items()]
        lines += [markdown_table(rows, ["model", "steps", "best_step", "best_val", "samples_per_s", "seconds"],
                                 headers={"best_val": "best val ADE (normalised)", "samples_per_s": "windows/s"}), ""]
        if train_res.get("skipped"):
            lines += [f"Not trained within `dmmgan.budget_s`: {', '.join(train_res['skipped'])}.", ""]
    md = ctx.out / OUT / "diverse_tables.md"
    if ev and md.exists():
        lines += [demote_headings(md.read_text(), 1), ""]
        claims = findings(ev)
        if claims:
            lines += ["The thesis's comparisons (§2.2.3.2) on these runs:", ""] + claims + [""]
        for name, files in ev.get("figures", {}).items():
            lines += [f"![{f.rsplit('.', 1)[0]}]({OUT}/{f})" for f in files]
        lines.append("")
    return lines


__all__ = ["DEFAULTS", "base_run", "findings", "loso_dmmgan", "loso_report", "report_section", "settings",
           "stage_diverse_eval", "stage_dmmgan", "variant_config"]
