"""D4PG training (tiny configs): train vmaps over seeds, a run resumes to the same numbers, the curriculum
advances, a short training raises the return, the exported policy runs in follow.evaluate.

Compiling dominates these tests, so one D4PG run (the module fixture ``learned``) serves them all: ``train``
as ``train_run`` runs it, ``Trainer.jitted("init")`` then ``jitted("run", chunk)`` chunks, vmapped over two
seeds; the resume test's ``train_run`` reuses those compiled programs and is compared against this run.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow.rl import load_config, make_train
from jaxfollow.rl.config import TrainConfig

TINY = "configs/lbgp_tiny.yaml"
SEEDS = 2
# goal mode with the pursuit controller and straight walks only (four identical curriculum levels, so the
# schedule still advances the level without changing the task); the untrained actor puts the goal on the
# person (about 0), so learning has to move it ahead.  Two chunks of 30 iterations; the first iteration
# fills the buffer below min_replay (no updates).
LEARN = ["iterations=60", "chunk=30", "num_envs=32", "updates_per_iter=16", "batch_size=64", "hidden=[64,64]",
         "curriculum.levels=[[1,0,0,0,0],[1,0,0,0,0],[1,0,0,0,0],[1,0,0,0,0]]", "curriculum.schedule=[40,120,250]",
         "env.episode_steps=40", "min_replay=512", "sigma=0.15", "actor_lr=0.0003", "critic_lr=0.001", "tau=0.01"]


@pytest.fixture(scope="module")
def tiny():
    return load_config(TINY)


def _chunked_run(c, seeds):
    """The uninterrupted run of ``c`` as ``train_run`` computes it: ``(trainer, rs, {metric: (seeds, iterations)})``."""
    t = make_train(c)
    rs = t.jitted("init")(jax.random.split(jax.random.PRNGKey(0), seeds))
    ms = []
    for _ in range(c.iterations // c.chunk):
        rs, m = t.jitted("run", c.chunk)(rs)
        ms.append(jax.tree_util.tree_map(np.asarray, m))
    return t, rs, {k: np.concatenate([m[k] for m in ms], axis=1) for k in ms[0]}


@pytest.fixture(scope="module")
def learned():
    c = load_config(TINY, LEARN)
    assert c.iterations % c.chunk == 0 and c.iterations // c.chunk >= 2
    return (c,) + _chunked_run(c, SEEDS)


def test_train_vmaps_over_seeds(learned):
    c, t, rs, m = learned
    n = c.iterations
    assert m["exploit_return"].shape == (SEEDS, n) and m["critic_loss"].shape == (SEEDS, n)
    per_iter = c.num_envs * c.unroll
    np.testing.assert_array_equal(m["env_steps"][0], c.num_envs * (c.n_step - 1) + per_iter * np.arange(1, n + 1))
    # learning starts once the buffer holds min_replay transitions, then updates_per_iter a step
    started = m["env_steps"][0] - c.num_envs * (c.n_step - 1) >= c.min_replay
    assert started.any() and not started.all()
    assert np.isfinite(m["critic_loss"][0][started]).all() and np.isnan(m["critic_loss"][0][~started]).all()
    assert m["updates"][0, -1] == c.updates_per_iter * started.sum()
    w = rs.actor["params"]["out"]["kernel"]
    assert w.shape[0] == SEEDS and not np.allclose(w[0], w[1])  # the seeds are different runs
    # the curriculum's schedule: level i until schedule[i] episodes have ended
    sched = np.array(dict(c.curriculum)["schedule"])
    ep = m["episodes"][0]
    np.testing.assert_array_equal(m["level"][0][1:], np.minimum((ep[:-1, None] >= sched).sum(1), 3))
    assert len(np.unique(m["level"][0])) == 4  # every level was reached within the run


def test_resume_gives_the_run_of_an_uninterrupted_one(learned, tmp_path, monkeypatch):
    from jaxfollow.follow import load_policy
    from jaxfollow.rl.run import CURVE_METRIC, curve_from_csv, train_run
    from jaxfollow.training.checkpoint import RunCheckpoints

    c, t, rs, m = learned  # the uninterrupted run: the same compiled chunks, the same seed keys
    original = RunCheckpoints.save_latest
    calls = []

    def interrupt_after_first(self, step, *a, **k):
        out = original(self, step, *a, **k)
        calls.append(step)
        raise KeyboardInterrupt(f"killed after checkpoint {step}")

    monkeypatch.setattr(RunCheckpoints, "save_latest", interrupt_after_first)
    with pytest.raises(KeyboardInterrupt):
        train_run(c, tmp_path / "b", seeds=SEEDS, progress=False, log=lambda s: None)
    assert calls == [c.chunk]

    def record(self, step, *a, **k):
        calls.append(step)
        return original(self, step, *a, **k)

    monkeypatch.setattr(RunCheckpoints, "save_latest", record)
    lines = []
    summary = train_run(c, tmp_path / "b", seeds=SEEDS, progress=False, log=lines.append)
    assert calls == [c.chunk, c.iterations]  # the resumed run saves its last chunk
    assert lines == [f"resumed {tmp_path / 'b'} at iteration {c.chunk}"]
    for s in range(SEEDS):
        pa = jax.tree_util.tree_leaves(jax.tree_util.tree_map(lambda x: x[s], rs.actor))
        pb = jax.tree_util.tree_leaves(load_policy(tmp_path / "b" / f"seed{s}").params)
        assert len(pa) == len(pb)
        for x, y in zip(pa, pb):
            np.testing.assert_array_equal(x, y)
    best = jax.tree_util.tree_leaves(load_policy(tmp_path / "b" / f"seed{summary['policy_seed']}").params)
    for x, y in zip(best, jax.tree_util.tree_leaves(load_policy(tmp_path / "b").params)):
        np.testing.assert_array_equal(x, y)
    cb = curve_from_csv(tmp_path / "b" / "metrics.csv", SEEDS)
    np.testing.assert_array_equal(m[CURVE_METRIC].astype(np.float64), cb)  # the CSV holds exact float reprs
    assert (tmp_path / "b" / "learning_curve.png").is_file()
    with pytest.raises(ValueError, match="another config"):
        train_run(c.replace(sigma=0.2), tmp_path / "b", seeds=SEEDS, progress=False)


def test_checkpoint_due_first_last_and_every_interval():
    from jaxfollow.rl.run import checkpoint_due

    assert checkpoint_due(None, 5.0, 30.0, final=False)  # the first chunk
    assert not checkpoint_due(100.0, 129.9, 30.0, final=False)
    assert checkpoint_due(100.0, 130.0, 30.0, final=False)
    assert checkpoint_due(100.0, 100.1, 30.0, final=True)  # the last chunk, or a stop by the clock
    assert checkpoint_due(100.0, 100.0, 0.0, final=False)  # 0: every chunk


def test_exported_policy_runs_in_evaluate(learned, tmp_path, monkeypatch):
    from jaxfollow.follow import evaluate, load_policy
    from jaxfollow.follow import scenarios
    from jaxfollow.follow.policies.learned import save_policy

    _, t, rs, _ = learned
    pol = t.policy(jax.tree_util.tree_map(lambda x: x[0], rs.actor))
    save_policy(tmp_path / "p", pol)
    loaded = load_policy(tmp_path / "p")
    assert loaded.action_type == "goal" and loaded.name == "lbgp"
    sc = {"straight": scenarios.get_suite("table3_1")["straight_ahead"]}
    env = {"goal_controller": "pursuit"}
    a = evaluate(pol, sc, n_episodes=1, env_config=env)
    b = evaluate(str(tmp_path / "p"), sc, n_episodes=1, env_config=env)  # a folder name loads the policy
    assert a == b and np.isfinite(a["straight"]["reward"])
    with pytest.raises(ValueError, match="does not exist"):
        load_policy(tmp_path / "nothing")
    # by name: the shipped policy's folder (here a stand-in), through load_policy and evaluate alike
    from jaxfollow import shipped

    monkeypatch.setattr(shipped, "shipped_dir", lambda name: tmp_path / "p" if name == "lbgp" else tmp_path / "x")
    assert load_policy("lbgp").name == "lbgp"
    assert evaluate("lbgp", sc, n_episodes=1, env_config=env) == a
    monkeypatch.setattr(shipped, "shipped_dir", lambda name: tmp_path / "missing")
    with pytest.raises(ValueError, match="shipped policy 'lbgp' is not in this install"):
        load_policy("lbgp")


def test_short_training_raises_the_return(learned):
    # the fixture's run: exploiting episodes' reward per step, mean of the seeds, first vs last quarter
    # (with actor_lr=0 the two quarters agree within 0.01)
    c, _, _, m = learned
    r = np.nanmean(m["step_reward"], axis=0)
    k = c.iterations // 4
    first, last = np.nanmean(r[:k]), np.nanmean(r[-k:])
    assert last > first + 0.05, (first, last)


def test_config_errors():
    with pytest.raises(ValueError, match="variant"):
        TrainConfig(variant="ppo")
    with pytest.raises(ValueError, match="unknown keys"):
        TrainConfig.from_dict({"lr": 1})
    with pytest.raises(ValueError, match="min_replay"):
        TrainConfig(min_replay=10, batch_size=64)
    with pytest.raises(ValueError, match="levels"):
        TrainConfig(curriculum={"levels": [[1, 0, 0]]})
    assert TrainConfig(variant="e2e").env_dict["action"] == "velocity"
    assert len(TrainConfig(curriculum={"mode": "none"}).levels) == 1
    assert TrainConfig(curriculum={"real_level": True}).levels[-1][-1] == pytest.approx(0.25)


def test_shipped_lbgp_config_trains_through_a_randomised_faulty_tracker():
    from jaxfollow.follow.world import EnvConfig

    faults = EnvConfig.from_dict(load_config("lbgp.yaml").env_dict).faults
    assert faults.randomize and (faults.drop, faults.jitter, faults.delay, faults.jump) == (0.2, 0.03, 0.2, 0.02)


def test_apg_differentiates_the_return_through_the_world(tiny):
    t = make_train(tiny.replace(variant="apg", iterations=3))
    rs, m = jax.jit(t.train)(jax.random.PRNGKey(0))
    g = np.asarray(m["grad_norm"])
    assert np.isfinite(g).all() and (g > 0).all()
    assert int(rs.updates) == 3 and int(rs.env_steps) == 3 * t.num_envs * t.horizon
    p0 = t.init(jax.random.PRNGKey(0)).actor
    moved = [not np.allclose(a, b) for a, b in zip(jax.tree_util.tree_leaves(p0), jax.tree_util.tree_leaves(rs.actor))]
    assert any(moved)
