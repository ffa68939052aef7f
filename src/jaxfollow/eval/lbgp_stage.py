"""The main job's LBGP stage: a small LBGP (thesis §3.2.2.3) trained into ``<out>/lbgp``, its numbers, its report.

:func:`stage_lbgp` is a stage of ``jaxfollow.demo`` (``ctx`` a
``jaxfollow.demo.Context``): it trains the D4PG goal policy with
:func:`jaxfollow.rl.run.train_run` (progress bar, orbax checkpoints after every
chunk, resume when the stage is rerun after an interruption or a time cap),
exports the policy so that ``follow.load_policy(ctx.out / "lbgp")`` loads it
(and the follow stage can name it ``lbgp``, ``jaxfollow.eval.follow.policy_label``),
and saves ``results/lbgp.json``.  Optionally it trains E2E (velocity actions)
into ``<out>/e2e`` and runs the dynamics-mismatch evaluation
(``jaxfollow.eval.follow.mismatch_run``) into ``<out>/mismatch``.
:func:`report_section` gives the markdown of ``report.md``.

Settings: ``ctx.config["lbgp"]``, every key optional; the keys, what they mean and
their defaults are the ``lbgp:`` section of the shipped ``configs/demo.yaml``
(:data:`DEFAULTS`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from jaxfollow.config import read_yaml
from jaxfollow.eval import follow
from jaxfollow.eval.tables import markdown_table
from jaxfollow.rl.config import load_config
from jaxfollow.rl.run import train_run

__all__ = ["DEFAULTS", "settings", "stage_lbgp", "report_section"]

#: The ``lbgp:`` section of the shipped ``demo.yaml``: every key, with the value a demo config that
#: leaves it out takes (written once, there).
DEFAULTS = read_yaml("demo.yaml")["lbgp"]
#: The result file in ``<out>/results``.
RESULT = "lbgp.json"


def settings(config: dict) -> dict:
    """The stage's settings: :data:`DEFAULTS` updated by ``config["lbgp"]``.

    Raises:
      ValueError: an unknown key, or a non-positive time or iteration count.
    """
    given = dict(config.get("lbgp") or {})
    unknown = set(given) - set(DEFAULTS)
    if unknown:
        raise ValueError(f"demo config lbgp: unknown keys {sorted(unknown)}; known: {sorted(DEFAULTS)}")
    s = {**DEFAULTS, **given}
    for k in ("iterations", "max_minutes", "seeds", "e2e_iterations"):
        if not float(s[k]) > 0:
            raise ValueError(f"demo config lbgp.{k} must be > 0, got {s[k]!r}")
    return s


def _old_summary(folder: Path) -> dict | None:
    f = Path(folder) / "summary.json"
    return json.loads(f.read_text()) if f.exists() else None


def _train(ctx, s: dict, variant: str, folder: str, iterations: int, minutes: float) -> dict:

    overrides = list(s["set"] or []) + [f"variant={variant}", f"iterations={int(iterations)}"]
    cfg = load_config(s["config"], overrides)
    old = _old_summary(ctx.out / folder)
    t0 = time.perf_counter()
    try:
        summary = train_run(cfg, ctx.out / folder, seeds=int(s["seeds"]), seed=int(s["seed"]), resume=True,
                            progress=ctx.progress, max_seconds=60.0 * float(minutes))
    except ValueError as e:
        raise RuntimeError(f"{variant} training into {ctx.out / folder} failed: {e}") from e
    dt = time.perf_counter() - t0
    if old is not None and old.get("iterations") == summary["iterations"]:
        # nothing left to train: keep the timings of the call that trained (this one timed no chunk)
        summary = {**old, "reused": True}
        dt = float(old.get("stage_seconds", old["wall_seconds"]))
    (ctx.out / folder / "summary.json").write_text(json.dumps({**summary, "stage_seconds": dt}, indent=1))
    resumed = 0 if old is None or summary.get("reused") else int(old.get("iterations", 0))
    return {**summary, "stage_seconds": dt, "resumed_from": resumed, "folder": folder,
            "finished": summary["iterations"] >= summary["iterations_planned"],
            "config": s["config"], "overrides": overrides}


def stage_lbgp(ctx) -> dict:
    """Train LBGP into ``<out>/lbgp`` (and E2E, the mismatch run when configured) -> ``results/lbgp.json``.

    Rerunning resumes an interrupted or time-capped run towards ``iterations``.
    """
    s = settings(ctx.config)
    result = {"settings": s, "lbgp": _train(ctx, s, "lbgp", "lbgp", s["iterations"], s["max_minutes"])}
    if float(s["e2e_minutes"]) > 0:
        result["e2e"] = _train(ctx, s, "e2e", "e2e", s["e2e_iterations"], s["e2e_minutes"])
    if s["mismatch"]:

        pols = ["hc", "lbgp"] + (["e2e"] if "e2e" in result else [])
        t0 = time.perf_counter()
        mm = follow.mismatch_run(pols, {n: n for n in s["mismatch_suites"]}, n_episodes=int(s["mismatch_episodes"]),
                                 out_dir=ctx.out / "mismatch", base_dir=ctx.out)
        result["mismatch"] = {"summary": mm["summary"], "fields": mm["mismatch"],
                              "seconds": time.perf_counter() - t0}
    ctx.save_json(RESULT, result)
    for v in ("lbgp", "e2e"):
        if v in result:
            r = result[v]
            print(f"{v}: {r['iterations']}/{r['iterations_planned']} iterations, {r['stage_seconds']:.0f} s, "
                  f"{r['env_steps_per_s']:.0f} env-steps/s, {r['updates_per_s']:.1f} updates/s, "
                  f"final discounted return {r['final_disc_return']}", flush=True)
    return result


def report_section(ctx) -> list[str]:
    """Markdown lines for ``report.md`` (empty when the stage has not run): the learning curve, the numbers."""

    res = ctx.load_json(RESULT)
    if not res:
        return []
    lines = ["## LBGP: learned goals for the trajectory optimiser (D4PG, thesis §3.2.2.3)", ""]
    rows = []
    for v in ("lbgp", "e2e"):
        if v not in res:
            continue
        r = res[v]
        rows.append({"policy": v, "folder": f"`{r['folder']}/`", "iterations": f"{r['iterations']}/{r['iterations_planned']}",
                     "wall s": r["stage_seconds"], "env-steps": r["env_steps"], "updates": r["updates"],
                     "env-steps/s": r["env_steps_per_s"], "updates/s": r["updates_per_s"],
                     "final disc. return": sum(r["final_disc_return"]) / max(len(r["final_disc_return"]), 1)})
    cols = ["policy", "folder", "iterations", "wall s", "env-steps", "updates", "env-steps/s", "updates/s",
            "final disc. return"]
    lines += [f"Config `{res['settings']['config']}` with {res['settings']['set'] or 'no'} overrides, "
              f"{res['settings']['seeds']} seed(s); rates are timed after the first (compiling) chunk; the final "
              "return is the exploiting episodes' discounted return over the last 20 iterations.", ""]
    lines += [markdown_table(rows, cols, formats={"wall s": ".0f", "env-steps/s": ".0f", "updates/s": ".1f",
                                                  "final disc. return": ".2f"}), ""]
    if any(not res[v]["finished"] for v in ("lbgp", "e2e") if v in res):
        lines += ["A run stopped at its time cap (`lbgp.max_minutes`); rerunning the stage resumes it.", ""]
    for v in ("lbgp", "e2e"):
        if v in res and (Path(ctx.out) / res[v]["folder"] / "learning_curve.png").exists():
            lines += [f"![{v} learning curve]({res[v]['folder']}/learning_curve.png)", ""]
    if "mismatch" in res:
        md = Path(ctx.out) / "mismatch" / "mismatch.md"
        if md.exists():
            lines += [md.read_text(), ""]
    return lines
