"""The main job: its stages, its config, that it calls the library (never scripts/ by path), its report."""

import importlib.util
import json
from pathlib import Path
from types import SimpleNamespace

import pytest

from jaxfollow import demo
from jaxfollow.eval import motion

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _restore_compile_cache():
    """A stage run in this process points JAX's (process-wide) persistent cache below its output folder:
    set back after each test (the stages run here compile nothing)."""
    import jax

    before = jax.config.jax_compilation_cache_dir
    yield
    jax.config.update("jax_compilation_cache_dir", before)


def test_stages_in_run_order_and_listed(capsys):
    assert list(demo.STAGES) == ["data", "baselines", "stpotr", "motion_eval", "loso", "dmmgan", "diverse_eval", "lbgp", "follow",
                                 "predictive", "follow_heldout", "report"]
    assert demo.main(["--list"]) == 0
    listed = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert listed == list(demo.STAGES)


@pytest.mark.parametrize("path", ["demo.yaml", "demo", ROOT / "configs" / "demo.yaml"])
def test_demo_config_overrides_reach_the_model_config(path):
    cfg = demo.load_demo_config(path, ["stpotr.steps=7"])
    assert cfg["stpotr"]["steps"] == 7 and Path(cfg["_source"]).name == "demo.yaml"
    ctx = demo.Context(config=cfg, out=Path("/nonexistent"), progress=False)
    m = ctx.model_config()  # raises on any override that is not key.sub=value or names no known key
    assert m["data"]["oversample"] == {"cmu": 20, "bandai1": 8}
    # real people never trained on: CMU subjects and Bandai-1 styles
    assert m["data"]["test_subjects"] == ["32", "37", "38", "45", "46", "83", "bandai1/giant", "bandai1/happy", "bandai1/normal"]
    assert m["data"]["val_subjects"] == ["10", "16", "bandai1/old", "bandai1/active"] and m["data"]["test_clips"] == []
    assert cfg["data"]["specs"] == ["synthetic:160", "cmu", "bandai1"] and cfg["loso"]["sources"] == ["bandai1"]
    assert m["data"]["body_scale"] == "legs" and m["data"]["synthetic_style"] == 3.0 and m["data"]["synthetic_off_axis"] == 0.5
    assert m["train"]["augment"]["jitter_m"] == 0.01 and m["train"]["augment"]["missing"] == 0.1
    assert m["data"]["synthetic_seconds"] == 20.0
    assert m["model"]["traj_residual"] == "mixed_velocity"
    assert m["model"]["layers"] == 2  # stpotr_small.yaml, the shipped config demo.yaml names
    from jaxfollow.eval import diverse_stage  # the DMMGAN family refines the base, centred on its prediction
    assert diverse_stage.variant_config(ctx, "dmmgan")["model"]["centre"] is True
    assert diverse_stage.variant_config(ctx, "mmgan")["model"]["centre"] is True


def test_bad_config_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(ValueError, match="nope.yaml"):
        demo.load_demo_config("nope.yaml")
    (tmp_path / "list.yaml").write_text("[1, 2]\n")
    with pytest.raises(ValueError, match="mapping"):
        demo.load_demo_config(tmp_path / "list.yaml")
    assert demo.main(["--config", "nope.yaml", "--stage", "report", "--out", str(tmp_path)]) == 2
    assert "nope.yaml" in capsys.readouterr().err


def _fake_ctx(tmp_path):
    ctx = demo.Context(config=demo.load_demo_config(), out=tmp_path, progress=False)
    splits = SimpleNamespace(train=["t1", "t2"], val=["v1"], describe=lambda: "2 train, 1 val")
    ctx._cache.update(model_config={"fake": "model config"}, splits=splits)
    return ctx


def test_stages_call_the_library_not_scripts_by_path(tmp_path, monkeypatch):
    def no_scripts(*a, **k):
        raise AssertionError(f"the demo loaded a file as a module: {a}")

    monkeypatch.setattr(importlib.util, "spec_from_file_location", no_scripts)
    ctx = _fake_ctx(tmp_path)
    calls = {}

    def train(config, train, val, out_dir, steps, progress):
        calls["train"] = (config, train, val, out_dir, steps, progress)
        return SimpleNamespace(out_dir=out_dir, step=steps, start_step=0, losses=[0.5], best_step=steps,
                               best_metric=0.1, samples_per_s=1.0, stopped_early=False)

    monkeypatch.setattr("jaxfollow.models.train", train)
    assert demo.stage_stpotr(ctx)["steps"] == 2000
    assert calls["train"] == ({"fake": "model config"}, ["t1", "t2"], ["v1"], tmp_path / "stpotr", 2000, False)

    def evaluate_checkpoints(checkpoints, specs, out, stride, kind_fn, faults, split="test"):
        assert faults is motion.FAULTS  # every table also with tracker jitter and missing joints
        calls.setdefault("motion", []).append((checkpoints, specs, out, stride, kind_fn, split))
        out.mkdir(parents=True, exist_ok=True)
        (out / "motion_table.md").write_text("# table\n")
        return {"sets": {specs[-1]: {"windows": 3}}}

    monkeypatch.setattr(motion, "evaluate_checkpoints", evaluate_checkpoints)
    with pytest.raises(RuntimeError, match="run the stpotr stage first"):
        demo.stage_motion_eval(ctx)
    (tmp_path / "stpotr" / "config.yaml").parent.mkdir(parents=True)
    (tmp_path / "stpotr" / "config.yaml").write_text("{}")
    want = {"sets": {"bandai1": {"windows": 3}}}
    assert demo.stage_motion_eval(ctx) == want
    from jaxfollow.data import motion_kind

    # per source and per motion kind (the real sources' tables then name their test subjects)
    ck = [(str(tmp_path / "stpotr"), "STPOTR")]
    assert calls["motion"] == [(ck, ["synthetic:160", "cmu", "bandai1"], tmp_path / "motion_eval", 1, motion_kind, "test")]
    assert ctx.load_json("motion_eval.json") == want

    # leave one source out: trained as stpotr/ (same config, steps) on the other sources only, their splits as
    # the stpotr stage's; then every clip of the left-out source
    loaded, trained = [], []

    def load_data(specs, config, strict_subjects=True):
        loaded.append((specs, config, strict_subjects))
        return SimpleNamespace(train=[f"t-{specs[-1]}"], val=["v1"], describe=lambda: "1 train, 1 val")

    def train_loso(config, train, val, out_dir, steps, progress):
        trained.append((train, out_dir, steps))
        return SimpleNamespace(step=steps)

    refined = []

    def loso_dmmgan(ctx_, splits, run, source):  # a DMMGAN on each left-out model (loso.dmmgan)
        refined.append((splits.train, run, source))
        return {"steps": 7}

    monkeypatch.setattr("jaxfollow.training.load_data", load_data)
    monkeypatch.setattr("jaxfollow.models.train", train_loso)
    monkeypatch.setattr(demo.diverse_stage, "loso_dmmgan", loso_dmmgan)
    ctx.config["loso"].update(sources=["bandai1", "cmu"], dmmgan=True)  # the shipped config's and CMU, in order
    res = demo.stage_loso(ctx)
    assert refined == [(["t-cmu"], tmp_path / "loso" / "bandai1", "bandai1"), (["t-bandai1"], tmp_path / "loso" / "cmu", "cmu")]
    assert res["bandai1"]["dmmgan"] == {"steps": 7}
    assert loaded == [(["synthetic:160", "cmu"], {"fake": "model config"}, False),
                      (["synthetic:160", "bandai1"], {"fake": "model config"}, False)]
    assert trained == [(["t-cmu"], tmp_path / "loso" / "bandai1", 2000), (["t-bandai1"], tmp_path / "loso" / "cmu", 2000)]
    assert calls["motion"][-2:] == [([(str(tmp_path / "loso" / s), "STPOTR")], [s], tmp_path / "loso" / s / "eval", 1,
                                     motion_kind, "all") for s in ("bandai1", "cmu")]
    assert res["bandai1"]["trained_on"] == ["synthetic:160", "cmu"] and res["cmu"]["trained_on"] == ["synthetic:160", "bandai1"]
    assert res["bandai1"]["sets"] == {"bandai1": {"windows": 3}} and res["cmu"]["sets"] == {"cmu": {"windows": 3}}
    assert ctx.load_json("loso.json") == json.loads(json.dumps(res))
    ctx.config["loso"]["sources"] = ["h36m"]
    with pytest.raises(RuntimeError, match=r"loso.sources \['h36m'\] are not in data.specs"):
        demo.stage_loso(ctx)

    from jaxfollow.eval import follow

    CLEAN = {k: 1.0 for k in follow.FAULT_KEYS}

    def run(policies, suites, n_episodes, out_dir, base_dir, **kw):
        calls.setdefault("runs", []).append((out_dir, kw["faults"]))
        calls["follow"] = (policies, suites, n_episodes, out_dir, base_dir)
        return follow.FollowRun(results={"hc": {"table3_1": {"s": CLEAN}}}, markdown="", seconds={}, figures=[],
                                faulty={"hc": {"table3_1": {"s": dict(CLEAN, reward=0.5)}}})

    def suites_with_paths(suites, paths, paths_per_file, bodies=False):
        calls["suites"] = (suites, [Path(p).name for p in paths], paths_per_file)
        assert not bodies  # the follow stage's suites are the bodiless ones
        return {s: s for s in suites}

    monkeypatch.setattr(follow, "run", run)
    monkeypatch.setattr(follow, "suites_with_paths", suites_with_paths)
    assert demo.stage_follow(ctx) == {"hc": {"table3_1": {"s": CLEAN}}}
    assert calls["suites"] == (["table3_1", "table3_2_4"], ["paths"], 2)
    # no lbgp/ trained yet: the learned policy is left out, the built-in ones run
    assert calls["follow"] == (["hc", "heuristic"], {"table3_1": "table3_1", "table3_2_4": "table3_2_4"}, 4,
                               tmp_path / "follow", tmp_path)
    assert ctx.load_json("follow.json") == {"hc": {"table3_1": {"s": CLEAN}}}
    # the same episodes through the configured faulty tracker in the same run: faults.md
    assert calls["runs"] == [(tmp_path / "follow", ctx.config["follow"]["faults"])]
    assert ctx.config["follow"]["faults"]["drop"] == 0.2
    assert "| hc | table3_1 | faults | 0.50 |" in (tmp_path / "follow" / "faults.md").read_text()
    (tmp_path / "lbgp").mkdir()
    demo.stage_follow(ctx)
    assert calls["follow"][0] == ["hc", "heuristic", "lbgp"]


def test_predictive_stage_gives_bodies_and_waits_for_the_trained_models(tmp_path, monkeypatch):
    from jaxfollow.eval import follow

    ctx = demo.Context(out=tmp_path, config=demo.load_demo_config())
    calls = {}

    def run(policies, suites, n_episodes, out_dir, base_dir, **kw):
        assert kw["faults"] == ctx.config[out_dir.name]["faults"]  # clean and faulty in one run
        calls["run"] = (policies, out_dir)
        res = {p: {s: {"x": {k: 1.0 for k in follow.FAULT_KEYS}} for s in suites} for p in policies}
        return follow.FollowRun(results=res, markdown="", seconds={}, figures=[], faulty=res)

    def suites_with_paths(suites, paths, paths_per_file, bodies=False):
        calls["suites"] = (suites, bodies, len(paths))
        return {s: s for s in suites}

    def write_replays(policies, suites, out_dir, per_suite, base_dir=None, **kw):
        calls["replays"] = (policies, list(suites), out_dir, per_suite, base_dir)
        return []

    monkeypatch.setattr(follow, "run", run)
    monkeypatch.setattr(follow, "suites_with_paths", suites_with_paths)
    monkeypatch.setattr(follow, "write_replays", write_replays)
    demo.stage_predictive(ctx)
    assert "replays" not in calls  # the predictive section asks for none
    assert calls["suites"] == (["table3_5", "sit_stand"], True, 1)  # every person gets a body
    assert calls["run"] == (["hc"], tmp_path / "predictive")     # no lbgp/ or stpotr/ trained yet
    (tmp_path / "stpotr").mkdir()
    (tmp_path / "lbgp").mkdir()
    demo.stage_predictive(ctx)
    assert calls["run"][0] == ["hc", "lbgp", "stpotr:stpotr", "stpotr-guarded:stpotr"]
    assert set(ctx.load_json("predictive.json")) == {"hc", "lbgp", "stpotr:stpotr", "stpotr-guarded:stpotr"}
    (tmp_path / "dmmgan").mkdir()
    demo.stage_predictive(ctx)
    assert calls["run"][0] == ["hc", "lbgp", "stpotr:stpotr", "stpotr-guarded:stpotr", "dmmgan:dmmgan"]
    # people no model trained on: no ETH/UCY paths, the loso model once it exists
    demo.stage_follow_heldout(ctx)
    assert calls["suites"] == (["bandai1_walks"], True, 0) and calls["run"] == (["hc", "lbgp"], tmp_path / "follow_heldout")
    (tmp_path / "loso" / "bandai1").mkdir(parents=True)
    demo.stage_follow_heldout(ctx)
    assert calls["run"][0] == ["hc", "lbgp", "stpotr_unseen=stpotr:loso/bandai1",
                               "stpotr_unseen_guarded=stpotr-guarded:loso/bandai1"]
    assert (tmp_path / "follow_heldout" / "faults.md").exists()
    # one replay per policy of the first setting of its (first) suite, the folders found below the run
    assert calls["replays"] == (calls["run"][0], ["bandai1_walks"], tmp_path / "follow_heldout", 1, tmp_path)


def _fake_results(out: Path) -> None:
    (out / "results").mkdir(parents=True)
    row = {"source": "cmu", "split": "test", "clips": 2, "seconds": 12.34567, "windows": 47, "speed_median": 1.0,
           "speed_p95": 2.0, "height_median": 1.7, "actions": ["walk"], "names": ["a", "b"]}
    (out / "results" / "data.json").write_text(json.dumps({"rows": [row]}))
    metrics = {"ade_pose": 0.5, "fde_pose": 0.6, "ade_traj": 1.0, "fde_traj": 2.0, "mpjpe": 0.1}
    (out / "results" / "baselines.json").write_text(json.dumps({"cmu": {"zero_velocity": metrics}}))
    (out / "results" / "motion_eval.json").write_text(json.dumps({"sets": {}}))
    (out / "results" / "loso.json").write_text(json.dumps({"bandai1": {"trained_on": ["synthetic:8", "cmu"], "sets": {}}}))
    (out / "loso" / "bandai1" / "eval").mkdir(parents=True)
    (out / "motion_eval").mkdir(parents=True)
    (out / "motion_eval" / "motion_table.md").write_text("# Motion prediction\n\n### cmu: 3 windows\n")
    (out / "loso" / "bandai1" / "eval" / "motion_table.md").write_text("# Motion prediction\n\n### bandai1: 9 windows\n")
    (out / "loso" / "bandai1" / "diverse_eval").mkdir(parents=True)
    (out / "loso" / "bandai1" / "diverse_eval" / "diverse_tables.md").write_text("# Diverse\n\n### bandai1: 5 windows\n")
    (out / "motion_eval" / "horizon_cmu.png").write_bytes(b"png")
    (out / "results" / "follow.json").write_text(json.dumps({"hc": {}}))
    (out / "follow").mkdir()
    (out / "follow" / "results.md").write_text("# Follow-ahead evaluation\n\n### hc\n\n![hc t](hc_t.png)\n")
    (out / "follow" / "replays" / "hc").mkdir(parents=True)
    (out / "follow" / "replays" / "hc" / "table3_1__a.gif").write_bytes(b"GIF89a")


def test_report_gathers_fake_results(tmp_path):
    _fake_results(tmp_path)
    assert demo.main(["--stage", "report", "--out", str(tmp_path), "--no-progress"]) == 0
    text = (tmp_path / "report.md").read_text()
    assert text.startswith("# jaxfollow demo report\n\nConfig: `") and "demo.yaml`" in text.splitlines()[2]
    assert ("| source | split | clips | seconds | windows | speed_median | speed_p95 | height_median |\n"
            "|---|---|---|---|---|---|---|---|\n| cmu | test | 2 | 12.346 | 47 | 1.000 | 2.000 | 1.700 |") in text
    assert ("### cmu\n\n| method | ade_pose | fde_pose | ade_traj | fde_traj | mpjpe |\n|---|---|---|---|---|---|\n"
            "| zero_velocity | 0.500 | 0.600 | 1.000 | 2.000 | 0.100 |") in text
    assert "\n### Motion prediction\n\n##### cmu: 3 windows\n" in text  # headings nested under the report's
    assert "![horizon_cmu](motion_eval/horizon_cmu.png)" in text
    held = text.index("## STPOTR on a source it never trained on: bandai1")  # after the trained sources' section
    assert held > text.index("##### cmu: 3 windows") and "\n##### bandai1: 9 windows\n" in text[held:]
    assert "trained as `stpotr/` on `synthetic:8`, `cmu` only" in text[held:]
    refined = text.index("DMMGAN refining this model (`bandai1/dmmgan/`)")  # loso.dmmgan's tables follow
    assert refined > held and "\n### Diverse\n\n##### bandai1: 5 windows\n" in text[refined:]
    assert "### Follow-ahead evaluation" in text and "![hc t](follow/hc_t.png)" in text  # links into follow/
    assert "![hc](follow/replays/hc/table3_1__a.gif)" in text  # one replay per policy found in the section
    assert text.endswith("Stages with results: baselines, data, follow, loso, motion_eval.\n")


def test_several_stages_run_each_in_a_child_process_and_a_failure_names_its_stage(tmp_path, capsys):
    """Two stages: each runs as its own ``python -m jaxfollow.demo --stage`` process; the failing
    second one stops the run with its name and keeps the first one's output."""
    _fake_results(tmp_path)
    code = demo.main(["--stage", "report", "--stage", "motion_eval", "--out", str(tmp_path), "--no-progress"])
    assert code == 1
    err = capsys.readouterr().err
    assert "stage motion_eval failed (exit status 1)" in err and "--stage motion_eval" in err
    assert (tmp_path / "report.md").read_text().startswith("# jaxfollow demo report")
    assert set(json.loads((tmp_path / "results" / "timings.json").read_text())) == {"report"}


def test_child_stage_process_gets_the_parents_config_out_and_overrides(tmp_path, monkeypatch):
    import subprocess
    import sys

    seen = []

    class Done:
        def __init__(self, cmd, **kw):
            seen.append(cmd)

        def poll(self):
            return 0

    monkeypatch.setattr(subprocess, "Popen", Done)
    assert demo.main(["--stage", "data", "--stage", "report", "--out", str(tmp_path), "--set", "windows.stride=3"]) == 0
    assert seen == [[sys.executable, "-m", "jaxfollow.demo", "--stage", name, "--config", "demo.yaml",
                     "--out", str(tmp_path), "--set", "windows.stride=3"] for name in ("data", "report")]
    assert demo.main(["--stage", "report", "--out", str(tmp_path), "--no-progress"]) == 0  # one stage: in process
    assert len(seen) == 2


def test_full_run_jobs_wait_for_what_they_read_and_split_loso_by_source(tmp_path):
    """A full run's graph: a loso job per source (its override, its own log and timing name), each
    follow section after the models its policies name (follow_heldout after ``loso:bandai1`` only),
    the report after every job; the jobs in PRIORITY order."""
    cfg = demo.load_demo_config()
    args = SimpleNamespace(config="demo.yaml", set=["windows.stride=3"], no_progress=False)
    shipped = [j.name for j in demo.full_run_jobs(cfg, args, tmp_path)]
    assert shipped == ["data", "baselines", "loso:bandai1", "stpotr", "lbgp", "dmmgan", "follow_heldout",
                       "predictive", "follow", "motion_eval", "diverse_eval", "report"]
    cfg["loso"]["sources"] = ["bandai1", "cmu"]  # CMU left out too: a job of its own beside Bandai-1's
    jobs = {j.name: j for j in demo.full_run_jobs(cfg, args, tmp_path)}
    assert list(jobs) == shipped[:3] + ["loso:cmu"] + shipped[3:]
    assert jobs["follow_heldout"].after == ("lbgp", "loso:bandai1")
    assert jobs["predictive"].after == ("lbgp", "stpotr", "dmmgan")
    assert jobs["follow"].after == ("lbgp",) and jobs["motion_eval"].after == ("stpotr",)
    assert jobs["diverse_eval"].after == ("stpotr", "dmmgan") and jobs["stpotr"].after == ()
    assert jobs["dmmgan"].after == ("stpotr",)  # its variants refine the stpotr stage's model (dmmgan.base)
    assert set(jobs["report"].after) == set(jobs) - {"report"}
    cmd = list(jobs["loso:cmu"].cmd)
    assert cmd[cmd.index("--stage") + 1] == "loso" and cmd[-2:] == ["--job", "loso:cmu"]
    assert cmd[cmd.index("windows.stride=3") + 1:][:2] == ["--set", "loso.sources=[cmu]"] and "--no-progress" in cmd
    assert jobs["loso:cmu"].log == tmp_path / "logs" / "loso_cmu.log"
    assert cfg["workers"] == 2


def test_loso_jobs_add_to_one_result_and_the_report_shows_the_configured_sources(tmp_path, monkeypatch):
    from jaxfollow.eval import motion
    from jaxfollow import training

    ctx = _fake_ctx(tmp_path)
    ctx.config["loso"]["sources"] = ["cmu"]  # STPOTR alone (loso.dmmgan false, as shipped; with it: test above)
    monkeypatch.setattr(training, "load_data", lambda specs, cfg, strict_subjects=True: SimpleNamespace(
        train=[], val=[], describe=lambda: ""))
    import jaxfollow.models as models

    monkeypatch.setattr(models, "train", lambda *a, **k: SimpleNamespace(step=5))

    def evaluate_checkpoints(ck, specs, out, **kw):
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "motion_table.md").write_text(f"| {specs[0]} |\n")
        return {"sets": {specs[0]: {}}}

    monkeypatch.setattr(motion, "evaluate_checkpoints", evaluate_checkpoints)
    ctx.save_json("loso.json", {"bandai1": {"trained_on": ["cmu"], "steps": 5}, "old": {"trained_on": []}})
    demo.stage_loso(ctx)
    saved = ctx.load_json("loso.json")
    assert set(saved) == {"bandai1", "old", "cmu"} and saved["cmu"]["trained_on"] == ["synthetic:160", "bandai1"]
    (tmp_path / "loso" / "bandai1" / "eval").mkdir(parents=True)
    (tmp_path / "loso" / "bandai1" / "eval" / "motion_table.md").write_text("| bandai1 |\n")
    ctx.config["loso"]["sources"] = ["bandai1", "cmu"]
    demo.stage_report(ctx)
    text = (tmp_path / "report.md").read_text()
    assert text.index("never trained on: bandai1") < text.index("never trained on: cmu") and "old" not in text


def test_jobs_wait_start_in_order_and_stop_after_a_failure(tmp_path):
    """Two workers: b waits for a; c (free) runs beside a; d waits for the failing e and never starts;
    after e fails nothing new starts but the running job finishes."""
    import sys

    from jaxfollow.jobs import Job, run_jobs

    def job(name, code=0, sleep=0.0, after=()):
        src = f"import time, pathlib; time.sleep({sleep}); pathlib.Path(r'{tmp_path}', '{name}').write_text('x'); raise SystemExit({code})"
        return Job(name, (sys.executable, "-c", src), tuple(after), log=tmp_path / "logs" / f"{name}.log")

    events = []
    res = run_jobs([job("a", sleep=0.6), job("b", after=["a"]), job("c")], workers=2,
                   on_event=lambda kind, j, r: events.append((kind, j.name)), poll_s=0.05)
    assert {n: r.code for n, r in res.items()} == {"a": 0, "b": 0, "c": 0}
    assert events.index(("end", "a")) < events.index(("start", "b")) and events[:2] == [("start", "a"), ("start", "c")]
    res = run_jobs([job("e", code=3, sleep=0.2), job("f", sleep=0.8), job("d", after=["e"]), job("g")], workers=2,
                   poll_s=0.05)
    assert {n: r.code for n, r in res.items()} == {"e": 3, "f": 0, "d": None, "g": None}
    assert (tmp_path / "f").exists() and not (tmp_path / "g").exists() and (tmp_path / "logs" / "e.log").exists()
    with pytest.raises(ValueError, match="unknown jobs"):
        run_jobs([job("x", after=["y"])])


def test_a_stage_reads_and_writes_compiled_programs_below_the_output_folder(tmp_path):
    import jax

    before = jax.config.jax_compilation_cache_dir
    assert demo.main(["--stage", "report", "--out", str(tmp_path / "a"), "--no-progress", "--set", "compile_cache=null"]) == 0
    assert jax.config.jax_compilation_cache_dir == before
    assert demo.main(["--stage", "report", "--out", str(tmp_path / "b"), "--no-progress"]) == 0
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "b" / "xla_cache") and (tmp_path / "b" / "xla_cache").is_dir()


def test_default_output_is_below_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert demo.main(["--stage", "report", "--no-progress"]) == 0
    assert (tmp_path / "runs" / "demo" / "report.md").is_file()


def test_write_results_copies_the_report_under_a_dated_header(tmp_path):
    run = tmp_path / "runs" / "demo"
    run.mkdir(parents=True)
    (run / "report.md").write_text("# jaxfollow demo report\n\n## Data\n\n| a |\n|---|\n| 1 |\n\n![skeletons](figures/skeletons.png)\n")
    p = demo.write_results(run / "report.md", tmp_path / "docs" / "results.md", commit="abc1234", date="2026-12-23")
    text = p.read_text()
    assert text.startswith("# Results\n")
    assert "- Date of the run: 2026-12-23" in text and "- Commit of the run: abc1234" in text
    assert "## Data\n\n| a |\n|---|\n| 1 |" in text  # the tables as the report wrote them
    assert "# jaxfollow demo report" not in text and "![skeletons]" not in text
    assert "(figure: `" in text and "figures/skeletons.png`)" in text
    with pytest.raises(ValueError, match="run the report stage first"):
        demo.write_results(tmp_path / "missing.md", tmp_path / "r.md")
