"""D4PG training (tiny configs): train vmaps over seeds, a run resumes to the same numbers, the curriculum
advances, a short training raises the return, the exported policy runs in follow.evaluate."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow.rl import load_config, make_train
from jaxfollow.rl.config import TrainConfig

TINY = "configs/lbgp_tiny.yaml"


@pytest.fixture(scope="module")
def tiny():
    return load_config(TINY)


@pytest.fixture(scope="module")
def two_seeds(tiny):
    t = make_train(tiny)
    rs, m = jax.jit(jax.vmap(t.train))(jax.random.split(jax.random.PRNGKey(0), 2))
    return t, rs, jax.tree_util.tree_map(np.asarray, m)


def test_train_vmaps_over_seeds(tiny, two_seeds):
    t, rs, m = two_seeds
    n = tiny.iterations
    assert m["exploit_return"].shape == (2, n) and m["critic_loss"].shape == (2, n)
    per_iter = tiny.num_envs * tiny.unroll
    np.testing.assert_array_equal(m["env_steps"][0], tiny.num_envs * (tiny.n_step - 1) + per_iter * np.arange(1, n + 1))
    # learning starts once the buffer holds min_replay transitions, then updates_per_iter a step
    started = m["env_steps"][0] - tiny.num_envs * (tiny.n_step - 1) >= tiny.min_replay
    assert np.isfinite(m["critic_loss"][0][started]).all() and np.isnan(m["critic_loss"][0][~started]).all()
    assert m["updates"][0, -1] == tiny.updates_per_iter * started.sum()
    w = rs.actor["params"]["out"]["kernel"]
    assert w.shape[0] == 2 and not np.allclose(w[0], w[1])  # the seeds are different runs
    # the curriculum's schedule: level i until schedule[i] episodes have ended
    sched = np.array(dict(tiny.curriculum)["schedule"])
    ep = m["episodes"][0]
    np.testing.assert_array_equal(m["level"][0][1:], np.minimum((ep[:-1, None] >= sched).sum(1), 3))


def test_resume_gives_the_run_of_an_uninterrupted_one(tiny, tmp_path, monkeypatch):
    from jaxfollow.follow import load_policy
    from jaxfollow.rl.run import curve_from_csv, train_run
    from jaxfollow.training.checkpoint import RunCheckpoints

    train_run(tiny, tmp_path / "a", seeds=1, progress=False, log=lambda s: None)
    original = RunCheckpoints.save_latest
    calls = []

    def interrupt_after_first(self, step, *a, **k):
        out = original(self, step, *a, **k)
        calls.append(step)
        raise KeyboardInterrupt(f"killed after checkpoint {step}")

    monkeypatch.setattr(RunCheckpoints, "save_latest", interrupt_after_first)
    with pytest.raises(KeyboardInterrupt):
        train_run(tiny, tmp_path / "b", seeds=1, progress=False, log=lambda s: None)
    monkeypatch.setattr(RunCheckpoints, "save_latest", original)
    assert calls == [tiny.chunk]
    lines = []
    train_run(tiny, tmp_path / "b", seeds=1, progress=False, log=lines.append)
    assert lines == [f"resumed {tmp_path / 'b'} at iteration {tiny.chunk}"]
    pa, pb = load_policy(tmp_path / "a"), load_policy(tmp_path / "b")
    for x, y in zip(jax.tree_util.tree_leaves(pa.params), jax.tree_util.tree_leaves(pb.params)):
        np.testing.assert_array_equal(x, y)
    ca, cb = curve_from_csv(tmp_path / "a" / "metrics.csv", 1), curve_from_csv(tmp_path / "b" / "metrics.csv", 1)
    np.testing.assert_array_equal(ca, cb)
    assert (tmp_path / "b" / "learning_curve.png").is_file()
    with pytest.raises(ValueError, match="another config"):
        train_run(tiny.replace(sigma=0.2), tmp_path / "b", seeds=1, progress=False)


def test_exported_policy_runs_in_evaluate(tiny, two_seeds, tmp_path):
    from jaxfollow.follow import evaluate, load_policy
    from jaxfollow.follow import scenarios
    from jaxfollow.follow.policies.learned import save_policy

    t, rs, _ = two_seeds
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


def test_short_training_raises_the_return():
    # goal mode with the pursuit controller, straight walks, three seeds at once; the untrained actor puts
    # the goal on the person (about 0), so learning has to move it ahead
    c = load_config(TINY, ["iterations=100", "num_envs=32", "updates_per_iter=16", "batch_size=64",
                           "hidden=[64,64]", "curriculum.mode=none", "curriculum.levels=[[1,0,0,0,0]]",
                           "env.episode_steps=40", "min_replay=256", "sigma=0.15", "actor_lr=0.0003",
                           "critic_lr=0.001", "tau=0.01"])
    t = make_train(c)
    _, m = jax.jit(jax.vmap(t.train))(jax.random.split(jax.random.PRNGKey(0), 3))
    r = np.nanmean(np.asarray(m["step_reward"]), axis=0)  # exploiting episodes' reward per step, mean of seeds
    first, last = np.nanmean(r[:20]), np.nanmean(r[-20:])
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


def test_apg_differentiates_the_return_through_the_world(tiny):
    t = make_train(tiny.replace(variant="apg", iterations=3))
    rs, m = jax.jit(t.train)(jax.random.PRNGKey(0))
    g = np.asarray(m["grad_norm"])
    assert np.isfinite(g).all() and (g > 0).all()
    assert int(rs.updates) == 3 and int(rs.env_steps) == 3 * t.num_envs * t.horizon
    p0 = t.init(jax.random.PRNGKey(0)).actor
    moved = [not np.allclose(a, b) for a, b in zip(jax.tree_util.tree_leaves(p0), jax.tree_util.tree_leaves(rs.actor))]
    assert any(moved)
