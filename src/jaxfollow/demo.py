"""The main job: build the embedded data, train and evaluate every part, write ``runs/demo/``.

Run everything::

    python -m jaxfollow.demo                 # all stages, configs/demo.yaml
    python -m jaxfollow.demo --stage data    # one stage (repeat --stage for several)
    python -m jaxfollow.demo --list          # the stages and what each writes

Each stage reads only the config and what earlier stages saved under the
output directory, so any stage can be rerun alone.  ``report`` gathers the
JSON results of whatever stages have run into ``report.md``.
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

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "demo.yaml"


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

    # -- data ---------------------------------------------------------------
    def synthetic_splits(self):
        """(train, val, test) synthetic clips, deterministic from the config."""
        if "synthetic" not in self._cache:
            from jaxfollow import data

            cfg = self.config["synthetic"]
            clips = data.synthetic(n_clips=int(cfg["n_clips"]), seconds=float(cfg["seconds"]), seed=int(cfg["seed"]))
            self._cache["synthetic"] = data.split_clips(
                clips, float(cfg["val_fraction"]), float(cfg["test_fraction"]), seed=int(cfg["seed"]), by="subject"
            )
        return self._cache["synthetic"]

    def cmu_splits(self):
        """(train, val, test) of the embedded CMU clips, split by the clip names in the config."""
        if "cmu" not in self._cache:
            from jaxfollow import data

            cfg = self.config["cmu"]
            clips = data.embedded_cmu()
            names = {c.name for c in clips}
            for key in ("test", "val"):
                missing = set(cfg[key]) - names
                if missing:
                    raise ValueError(f"cmu.{key} names clips that are not embedded: {sorted(missing)}; have {sorted(names)}")
            test = [c for c in clips if c.name in cfg["test"]]
            val = [c for c in clips if c.name in cfg["val"]]
            train = [c for c in clips if c.name not in cfg["test"] and c.name not in cfg["val"]]
            self._cache["cmu"] = (train, val, test)
        return self._cache["cmu"]

    def test_sets(self) -> dict:
        """name -> (past, future) world windows of each evaluation set."""
        if "test_sets" not in self._cache:
            from jaxfollow import data

            w = self.config["windows"]
            sets = {}
            for name, clips in (("synthetic_test", self.synthetic_splits()[2]), ("cmu_test", self.cmu_splits()[2])):
                sets[name] = data.windows(clips, past=int(w["past"]), future=int(w["future"]), stride=int(w["stride"]), skip_short=True)
            self._cache["test_sets"] = sets
        return self._cache["test_sets"]


def _log(msg: str) -> None:
    print(msg, flush=True)


# --------------------------------------------------------------------------- stages


def stage_data(ctx: Context) -> dict:
    """Build the synthetic dataset, load the CMU clips, print statistics, draw skeletons."""
    from jaxfollow import skeleton, viz
    from jaxfollow.data import windows

    w = ctx.config["windows"]
    t0 = time.perf_counter()
    syn = ctx.synthetic_splits()
    t_syn = time.perf_counter() - t0
    cmu = ctx.cmu_splits()
    rows = []
    for source, splits in (("synthetic", syn), ("cmu", cmu)):
        for split, clips in zip(("train", "val", "test"), splits):
            if not clips:
                continue
            joints = [c.joints for c in clips]
            speed = np.concatenate(
                [np.linalg.norm(np.diff(j[:, skeleton.ROOT, :2], axis=0), axis=-1) * c.fps for j, c in zip(joints, clips)]
            )
            height = [float(np.median(j[:, skeleton.HEAD, 2] - np.minimum(j[:, skeleton.LEFT_FOOT, 2], j[:, skeleton.RIGHT_FOOT, 2]))) for j in joints]
            past, _ = windows(clips, past=int(w["past"]), future=int(w["future"]), stride=1, skip_short=True)
            rows.append(
                {
                    "source": source,
                    "split": split,
                    "clips": len(clips),
                    "seconds": float(sum(c.seconds for c in clips)),
                    "windows": int(past.shape[0]),
                    "speed_median": float(np.median(speed)),
                    "speed_p95": float(np.percentile(speed, 95)),
                    "height_median": float(np.median(height)),
                    "actions": sorted({c.action for c in clips if c.action}),
                }
            )
    _log(_markdown_table(rows, ["source", "split", "clips", "seconds", "windows", "speed_median", "speed_p95", "height_median"]))
    # figures: a few skeleton sequences of different kinds with their hip paths
    by_kind = {}
    for c in syn[0]:
        by_kind.setdefault(c.action, c)
    picks = list(by_kind.values())[:6] + cmu[2][:2]
    fig = viz.plot_clips(picks, seconds=3.0, every=5)
    fig.savefig(ctx.path("figures", "skeletons.png"), dpi=90)
    fig = viz.plot_hip_paths(syn[0][:20] + cmu[0])
    fig.savefig(ctx.path("figures", "hip_paths.png"), dpi=90)
    result = {"rows": rows, "synthetic_build_seconds": t_syn, "figures": ["figures/skeletons.png", "figures/hip_paths.png"]}
    ctx.save_json("data.json", result)
    return result


def stage_baselines(ctx: Context) -> dict:
    """Zero- and constant-velocity baselines on the synthetic test split and the held-out CMU clips."""
    from jaxfollow import metrics, viz
    from jaxfollow.models.baselines import constant_velocity, zero_velocity

    future = int(ctx.config["windows"]["future"])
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


def stage_report(ctx: Context) -> dict:
    """Gather every stage's results into ``report.md``."""
    lines = ["# jaxfollow demo report", "", f"Config: `{ctx.config.get('_source', 'configs/demo.yaml')}`", ""]
    data_res = ctx.load_json("data.json")
    if data_res:
        lines += ["## Data", "", "Embedded synthetic motion (procedural, `jaxfollow.data.synthetic`) and the CMU clips the project carries.", ""]
        lines += [_markdown_table(data_res["rows"], ["source", "split", "clips", "seconds", "windows", "speed_median", "speed_p95", "height_median"]), ""]
        lines += ["![skeletons](figures/skeletons.png)", "", "![hip paths](figures/hip_paths.png)", ""]
    base = ctx.load_json("baselines.json")
    if base:
        lines += ["## Simple baselines (0.5 s observed → 2 s predicted, metres)", ""]
        lines += ["ADE/FDE pose: 48-D norm per frame (thesis/DLow form); MPJPE: per-joint mean, hip-relative.", ""]
        for set_name, table in base.items():
            lines += [f"### {set_name}", "", _metric_table(table), ""]
        lines += ["![baselines per horizon](figures/baselines_horizon.png)", ""]
    stages_done = [p.stem for p in sorted((ctx.out / "results").glob("*.json"))]
    lines += ["---", f"Stages with results: {', '.join(stages_done)}."]
    ctx.path("report.md").write_text("\n".join(lines) + "\n")
    _log(f"wrote {ctx.out / 'report.md'}")
    return {"report": str(ctx.out / "report.md")}


STAGES: dict[str, tuple[Callable[[Context], dict], str]] = {
    "data": (stage_data, "dataset statistics -> results/data.json, figures/skeletons.png, figures/hip_paths.png"),
    "baselines": (stage_baselines, "zero/constant velocity on synthetic test + CMU test -> results/baselines.json"),
    "report": (stage_report, "everything above -> report.md"),
}


# --------------------------------------------------------------------------- tables


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.3f}"
    if isinstance(v, (list, tuple)):
        return ", ".join(map(str, v))
    return str(v)


def _markdown_table(rows: list[dict], cols: list[str]) -> str:
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    out += ["| " + " | ".join(_fmt(r.get(c, "")) for c in cols) + " |" for r in rows]
    return "\n".join(out)


def _metric_table(table: dict[str, dict]) -> str:
    cols = ["ade_pose", "fde_pose", "ade_traj", "fde_traj", "mpjpe"]
    rows = [{"method": name, **vals} for name, vals in table.items()]
    extra = [c for c in ("ms_per_batch",) if any(c in r for r in rows)]
    return _markdown_table(rows, ["method"] + cols + extra)


# --------------------------------------------------------------------------- CLI


def _load_config(path: Path, overrides: list[str]) -> dict:
    import yaml

    if not path.exists():
        raise FileNotFoundError(f"config file {path} not found")
    cfg = yaml.safe_load(path.read_text()) or {}
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"--set expects key=value, got {item!r}")
        key, value = item.split("=", 1)
        node = cfg
        parts = key.split(".")
        for p in parts[:-1]:
            if p not in node or not isinstance(node[p], dict):
                raise ValueError(f"unknown config key {key!r}")
            node = node[p]
        if parts[-1] not in node:
            raise ValueError(f"unknown config key {key!r}")
        node[parts[-1]] = yaml.safe_load(value)
    cfg["_source"] = str(path)
    return cfg


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxfollow.demo", description=__doc__.split("\n")[0])
    parser.add_argument("--config", type=Path, default=DEFAULT_CONFIG)
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: the config's `out`)")
    parser.add_argument("--stage", action="append", choices=list(STAGES), help="run only this stage (repeatable)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    parser.add_argument("--list", action="store_true", help="list the stages and exit")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if args.list:
        for name, (_, what) in STAGES.items():
            print(f"{name:12s} {what}")
        return 0
    config = _load_config(args.config, args.set)
    out = args.out or Path(config.get("out", "runs/demo"))
    ctx = Context(config=config, out=out, progress=not args.no_progress)
    out.mkdir(parents=True, exist_ok=True)
    stages = args.stage or list(STAGES)
    from tqdm import tqdm

    timings = {}
    bar = tqdm(stages, desc="demo", unit="stage", disable=ctx.progress is False, file=sys.stdout)
    for name in bar:
        bar.set_postfix_str(name)
        _log(f"\n=== stage {name}: {STAGES[name][1]}")
        t0 = time.perf_counter()
        STAGES[name][0](ctx)
        timings[name] = time.perf_counter() - t0
        _log(f"=== stage {name} done in {timings[name]:.1f} s")
    _log("\n" + "\n".join(f"{k:12s} {v:7.1f} s" for k, v in timings.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
