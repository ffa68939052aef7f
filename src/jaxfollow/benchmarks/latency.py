"""Latency suite: jitted inference on this CPU against the 100 ms control budget.

    .venv/bin/python -m jaxfollow.benchmarks.latency                    # every group, batches 1 and 16 -> runs/latency/
    .venv/bin/python -m jaxfollow.benchmarks.latency --full             # also batch 256 and DMMGAN/HipOnly at thesis size
    .venv/bin/python -m jaxfollow.benchmarks.latency --quick --only stpotr_small --only control
    make latency ARGS=--full

Measures, in one process (cases in :mod:`benchmarks.latency_cases`):

* motion models with random weights (``jaxfollow.load_predictor(config=...,
  random_init=True, seed=0)``): STPOTR at paper size (``stpotr.yaml``) and
  small (``stpotr_small.yaml``), DMMGAN with N = 10 samples and HipOnly
  (``dmmgan_small.yaml``; the thesis size ``dmmgan.yaml`` with ``--full``;
  ``missing`` rows while ``jaxfollow.models.build_task`` does not know
  them); ``<model>.predict`` end to end and ``<model>.core`` (the jitted
  model alone), each next to ``plain.forward``, a plain jitted Flax
  transformer of the same size (:mod:`benchmarks.plain_flax`);
* the trajectory optimiser (``plan_step``, ``plan_step_batch``), the EKF
  (``ekf_step``) and one follow-ahead control step (``control.hc``,
  ``control.<model>``);
* training: STPOTR through ``jaxfollow.models.train`` against the plain
  Flax/optax AdamW step (samples/s);
* the machine limits (:mod:`benchmarks.machine_limits`): memory bandwidth
  and matmul FLOP/s at the model's shapes.

Batch 1 (the robot's case) and 16 (256 as well with ``--full``); p50/p90/p99
of the timed calls after warm-up; ahead-of-time compile and first-call time.  Ratios per
row: ``budget_frac`` = p99 / 100 ms (thesis §2.3.2.6: prediction, pose
estimation and planning within 100 ms at the 10 Hz input rate);
``vs_thesis`` = p50 / the thesis's inference duration (Table 2.3: STPOTR
25 ms, DMMGAN 100 ms, HipOnly 18 ms; laptop RTX 2080 Max-Q GPU);
``x_bound`` = p50 / max(weight bytes / read bandwidth, flops / matmul
FLOP/s at ``20 B`` rows), where flops are the call's matmul FLOPs counted
on its jaxpr (:func:`benchmarks.latency_cases.count_matmul_flops`: a layer
scan's body times its length); ``x_plain`` = p50 / the plain transformer's
p50 at the same size and batch.  Training rows: samples/s through the loop
and of the plain step, their ratio, each step's matmul GFLOP, the GFLOP/s it
reaches and that rate over the run's float32 matmul peak; from a kernel
profile of one step, the matmul kernels' share of its kernel time and the
fraction of the peak the step would reach with every other kernel gone.

Output in ``--out`` (default ``runs/latency/``): ``latency.json``
(:mod:`benchmarks.harness` schema), ``latency.md`` (tables) and
``latency.png`` (p50 against batch size).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from jaxfollow.benchmarks import harness, machine_limits
from jaxfollow.models import FAMILIES
from jaxfollow.benchmarks import latency_cases as cases

BENCHMARK = "latency"
#: Thesis §2.3.2.6: prediction + pose estimation + planning within 100 ms (10 Hz input).
CONTROL_BUDGET_S = 0.100
#: The motion models: suite label -> registry name (``model.name``), shipped config, the config of a ``--full``
#: run (``full_config``, where it differs), samples drawn per call (``None``: the config's ``model.n_samples``,
#: else 1); configs and thesis figures from the family registry (:data:`jaxfollow.models.FAMILIES`).
MODELS = {
    "stpotr": {"model": "stpotr", "config": FAMILIES["stpotr"].config, "n_samples": 1},
    "stpotr_small": {"model": "stpotr", "config": FAMILIES["stpotr"].small_config, "n_samples": 1},
    "dmmgan": {"model": "dmmgan", "config": FAMILIES["dmmgan"].small_config, "full_config": FAMILIES["dmmgan"].config,
               "n_samples": 10},
    "hiponly": {"model": "hiponly", "config": FAMILIES["hiponly"].small_config,
                "full_config": FAMILIES["hiponly"].config, "n_samples": None},
}
#: Thesis Table 2.3 inference durations, ms (laptop: i9-9980HK, RTX 2080 Max-Q), per suite label.
THESIS_MS = {label: FAMILIES[spec["model"]].thesis_ms for label, spec in MODELS.items()
             if FAMILIES[spec["model"]].thesis_ms is not None}
#: Why the paper-size STPOTR is not 48.9 M parameters (printed under the table).
PARAM_NOTE = (
    "STPOTR at paper size (stpotr.yaml) is the architecture of thesis §2.3.2.3 (D_Pose 512, D_Traj 64, FFN 2048, "
    "4 encoder and 4 decoder layers per stream, 8 heads) laid out as reference/prediction-notes.md describes the "
    "published code (GCN embedding 3 -> 512 -> D shared by the encoder input and the decoder query, one residual "
    "GCN block, shared attention pose -> trajectory, one end-attention module per stream, linear heads). That "
    "counts about 38.7 M parameters; the 48.9 M sometimes quoted appears in neither the thesis (which gives no count) "
    "nor the notes, so the config keeps the specified sizes. The plain transformer of the same sizes has about 37.3 M.")
GROUPS = tuple(MODELS) + ("planner", "ekf", "control", "train")
COLUMNS = (
    ("case", "name", ""), ("model", "model", ""), ("config", "config", ""), ("B", "batch", "d"), ("status", "status", ""),
    ("p50 ms", "p50_ms", ".2f"), ("p90 ms", "p90_ms", ".2f"), ("p99 ms", "p99_ms", ".2f"),
    ("compile s", "compile_s", ".2f"), ("first call s", "first_call_s", ".3f"),
    ("p99/100 ms", "budget_frac", ".2f"), ("thesis ms", "thesis_ms", ".0f"), ("p50/thesis", "vs_thesis", ".2f"),
    ("bound ms", "bound_ms", ".2f"), ("bound", "bound_kind", ""), ("p50/bound", "x_bound", ".1f"),
    ("p50/plain", "x_plain", ".2f"),
)
TRAIN_COLUMNS = (("case", "name", ""), ("model", "model", ""), ("B", "batch", "d"), ("samples/s", "samples_per_s", ".1f"),
                 ("loop samples/s", "loop_samples_per_s", ".1f"), ("/plain", "x_plain", ".2f"),
                 ("GFLOP/step", "gflop_per_step", ".1f"), ("GFLOP/s", "gflop_per_s", ".1f"),
                 ("of matmul peak", "of_peak", ".2f"), ("matmul kernel share", "matmul_kernel_frac", ".2f"),
                 ("of peak, matmuls alone", "matmul_only_of_peak", ".2f"))
LIMIT_COLUMNS = (("what", "name", ""), ("lib", "lib", ""), ("op", "op", ""), ("MB", "mbytes", "d"), ("M", "m", "d"),
                 ("K", "k", "d"), ("N", "n", "d"), ("dtype", "dtype", ""), ("GB/s", "gb_per_s", ".1f"),
                 ("GFLOP/s", "gflop_per_s", ".1f"))


def settings(quick: bool, full: bool = False) -> dict:
    """Batches, timing effort and sizes of a default, ``--quick`` or ``--full`` run (not both)."""
    if quick and full:
        raise ValueError("settings: --quick and --full exclude each other")
    if quick:
        return {"batches": [1, 2], "effort": cases.Effort(budget_s=0.3, min_repeats=3, max_repeats=20, warmup=1),
                "bandwidth_mb": 16, "matmul_rows": [1, 20, 40], "limit_repeats": 3,
                "train_model": "stpotr_small", "train_batch": 4, "train_steps": 4, "train_log_every": 2}
    return {"batches": [1, 16, 256] if full else [1, 16], "effort": cases.Effort(budget_s=2.0, min_repeats=3, max_repeats=200, warmup=3),
            "bandwidth_mb": 256, "matmul_rows": [1, 5, 20, 80, 320, 5120], "limit_repeats": 10,
            "train_model": "stpotr", "train_batch": 16, "train_steps": 12, "train_log_every": 4}


def model_spec(label: str, full: bool = False) -> dict:
    """``MODELS[label]`` with ``config`` the ``full_config`` in a ``--full`` run (ValueError for an unknown label)."""
    if label not in MODELS:
        raise ValueError(f"unknown model label {label!r}; known: {list(MODELS)}")
    spec = dict(MODELS[label])
    full_config = spec.pop("full_config", None)
    if full and full_config:
        spec["config"] = full_config
    return spec


def _ms(x):
    return None if x is None else 1e3 * x


def add_ratios(results, limits) -> None:
    """Fill each latency row's metrics: ms figures, budget, thesis, bound and plain-baseline ratios (in place)."""
    read = machine_limits.peak(limits, "bandwidth", "gb_per_s", op="read")
    plain = {(r.params["model"], r.params["batch"]): r.timing.p50_s for r in results if r.name == "plain.forward" and r.timing}
    for r in results:
        model = r.params.get("model")
        if model in THESIS_MS and r.name.split(".")[0] in MODELS:
            r.metrics["thesis_ms"] = THESIS_MS[model]
        if r.timing is None:
            continue
        t, m = r.timing, r.metrics
        m.update(p50_ms=_ms(t.p50_s), p90_ms=_ms(t.p90_s), p99_ms=_ms(t.p99_s), budget_frac=t.p99_s / CONTROL_BUDGET_S)
        if "thesis_ms" in m:
            m["vs_thesis"] = m["p50_ms"] / m["thesis_ms"]
        if "weight_bytes" in m:
            b = int(r.params.get("batch", 1))
            fps = machine_limits.flops_at(limits, 20 * b, "float32")
            bound, kind = machine_limits.bound_s(m["weight_bytes"], m.get("flops"), None if read is None else read * 1e9, fps)
            m.update(bound_ms=_ms(bound), bound_kind=kind, x_bound=None if bound is None else t.p50_s / bound)
        base = model[len("plain("):-1] if r.name == "plain.forward" else model
        p = plain.get((f"plain({base})", r.params.get("batch")))
        if p and r.name.split(".")[0] in MODELS:
            m["x_plain"] = t.p50_s / p


def add_train_ratios(results, limits) -> None:
    """Fill each training row's ratios (in place): ``x_plain`` (its samples/s over the plain step's),
    ``of_peak`` (its matmul GFLOP/s over this run's float32 matmul peak, :func:`machine_limits.peak`) and
    ``matmul_only_of_peak`` (``of_peak`` / ``matmul_kernel_frac``: the estimate with every other kernel gone,
    the step's ceiling while its matmul kernels run as they do)."""
    plain = {r.params["model"]: r.metrics.get("samples_per_s") for r in results if r.name == "train.plain"}
    top = machine_limits.peak(limits, "matmul", "gflop_per_s", dtype="float32")
    for r in results:
        if not r.name.startswith("train."):
            continue
        m = r.metrics
        if r.name != "train.plain":
            p = plain.get(f"plain({r.params['model']})")
            if p and m.get("samples_per_s"):
                m["x_plain"] = m["samples_per_s"] / p
        if top and m.get("gflop_per_s"):
            m["of_peak"] = m["gflop_per_s"] / top
            if m.get("matmul_kernel_frac"):
                m["matmul_only_of_peak"] = m["of_peak"] / m["matmul_kernel_frac"]


def plot(results, path: Path) -> None:
    """p50 latency (ms) against batch size per case (log-log), with the 100 ms budget; ``matplotlib.figure.Figure``."""
    from matplotlib.figure import Figure

    series: dict[str, list[tuple[int, float]]] = {}
    for r in results:
        if r.timing is None or "batch" not in r.params or r.name.startswith(("train.", "bandwidth", "matmul")):
            continue
        label = f"plain.forward {r.params['model']}" if r.name == "plain.forward" else r.name
        series.setdefault(label, []).append((int(r.params["batch"]), r.timing.p50_s * 1e3))
    fig = Figure(figsize=(8, 5.5))
    ax = fig.add_subplot(1, 1, 1)
    for label, pts in sorted(series.items()):
        pts.sort()
        ax.plot([b for b, _ in pts], [ms for _, ms in pts], marker="o", label=label)
    ax.axhline(CONTROL_BUDGET_S * 1e3, color="k", ls="--", lw=1, label="100 ms control budget (§2.3.2.6)")
    ax.axhline(THESIS_MS["stpotr"], color="grey", ls=":", lw=1, label="STPOTR 25 ms (thesis, laptop GPU)")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("batch size")
    ax.set_ylabel("p50 latency (ms)")
    ax.set_title("jitted inference on this CPU")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def report(results, limits, summary: dict) -> str:
    """The markdown report: latency table, training table, machine limits."""
    lat = [r for r in results if not r.name.startswith("train.")]
    train = [r for r in results if r.name.startswith("train.")]
    parts = ["## Latency (jitted, this CPU)", "", harness.markdown_table(lat, COLUMNS), ""]
    if train:
        parts += ["## Training speed", "", harness.markdown_table(train, TRAIN_COLUMNS), ""]
    parts += ["## Machine limits", "", harness.markdown_table(limits, LIMIT_COLUMNS), ""]
    for r in lat:
        if r.params.get("status") == "missing":
            parts += [f"{r.params.get('model')} is missing: {r.metrics.get('reason')}", ""]
    counts = summary.get("param_counts", {})
    if counts:
        parts += ["Parameters: " + ", ".join(f"{k} {v / 1e6:.2f} M" for k, v in counts.items()), ""]
        if "stpotr" in counts:
            parts += [PARAM_NOTE, ""]
    return "\n".join(parts)


def run(groups=GROUPS, quick: bool = False, progress=print, full: bool = False) -> tuple[list, list, dict, dict]:
    """Run the suite for ``groups``; returns ``(latency and training rows, limit rows, summary, settings)``."""
    unknown = [g for g in groups if g not in GROUPS]
    if unknown:
        raise ValueError(f"unknown --only name(s) {unknown}; known: {list(GROUPS)}")
    s = settings(quick, full)
    eff, batches = s["effort"], s["batches"]
    progress(f"machine limits (bandwidth {s['bandwidth_mb']} MB, matmul rows {s['matmul_rows']})")
    limits = machine_limits.bandwidth(s["bandwidth_mb"], repeats=s["limit_repeats"]) + \
        machine_limits.matmul_flops(rows=s["matmul_rows"], repeats=s["limit_repeats"])
    results, predictors, policy_predictors, counts = [], {}, {}, {}
    for label in MODELS:
        if label in groups:
            spec = model_spec(label, full)
            progress(f"{label} ({spec['config']}): batches {batches}")
            rows, pred = cases.model_rows(label, spec, batches, eff)
            results += rows
            if pred is not None:
                if spec["model"] == "stpotr":
                    predictors[label] = pred
                if spec["model"] in ("stpotr", "dmmgan"):
                    policy_predictors[label] = pred
                counts[label] = next(r.metrics["params_count"] for r in rows if r.name == f"{label}.core")
                counts.update({r.params["model"]: r.metrics["params_count"] for r in rows if r.name == "plain.forward"})
    if "planner" in groups:
        progress("planner")
        results += cases.planner_rows(batches, eff)
    if "ekf" in groups:
        progress("ekf")
        results += cases.ekf_rows(batches, eff)
    if "control" in groups:
        progress(f"control step (hc; with {sorted(predictors)})")
        results += cases.control_rows(batches, eff, predictors)
        results += cases.policy_rows(policy_predictors, eff)
    add_ratios(results, limits)
    if "train" in groups:
        label = s["train_model"]
        progress(f"training {label}, batch {s['train_batch']}, {s['train_steps']} steps")
        cfg = predictors[label].config if label in predictors else cases.model_config(model_spec(label, full))[0]
        results += cases.train_rows(label, cfg, s["train_batch"], s["train_steps"], s["train_log_every"], eff)
        add_train_ratios(results, limits)
    read = machine_limits.peak(limits, "bandwidth", "gb_per_s", op="read")
    summary = {
        "control_budget_ms": CONTROL_BUDGET_S * 1e3, "thesis_ms": dict(THESIS_MS), "param_counts": counts,
        "read_gb_per_s": read, "missing": sorted({r.params["model"] for r in results if r.params.get("status") == "missing"}),
        "within_budget": sorted({r.name for r in results if r.timing and r.params.get("batch") == 1
                                 and r.metrics.get("budget_frac", 2) <= 1.0}),
    }
    sett = {k: (v.__dict__ if isinstance(v, cases.Effort) else v) for k, v in s.items()}
    sett.update(groups=list(groups), quick=quick, full=full,
                configs={m: model_spec(m, full)["config"] for m in MODELS if m in groups})
    return results, limits, summary, sett


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="runs/latency", help="output folder (latency.json, latency.md, latency.png)")
    size = ap.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="few repeats, batches 1 and 2, small training run (for tests)")
    size.add_argument("--full", action="store_true",
                      help="also batch 256, and DMMGAN/HipOnly at thesis size (dmmgan.yaml; default dmmgan_small.yaml)")
    ap.add_argument("--only", action="append", choices=GROUPS, metavar="NAME",
                    help=f"run only this group (repeatable): {', '.join(GROUPS)}")
    a = ap.parse_args(argv)
    groups = tuple(a.only) if a.only else GROUPS
    t0 = time.perf_counter()
    results, limits, summary, sett = run(groups, a.quick, full=a.full,
                                         progress=lambda m: print(f"[{time.perf_counter() - t0:6.1f} s] {m}", flush=True))
    out = Path(a.out)
    doc = harness.write_json(out / "latency.json", results + limits, benchmark=BENCHMARK, settings=sett, summary=summary)
    md = report(results, limits, summary)
    (out / "latency.md").write_text(md + "\n")
    if any(r.timing is not None and "batch" in r.params for r in results):
        plot(results, out / "latency.png")
    print(md)
    print(f"wrote {out / 'latency.json'}, {out / 'latency.md'}" + (", latency.png" if (out / "latency.png").exists() else ""))
    return doc


if __name__ == "__main__":
    main()
