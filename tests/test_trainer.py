"""The compiled loop: probe values, determinism, vmapped sweeps, the switch
and its ablations, and exact resume. Small networks and chunks, CPU."""

import operator
import os
import re

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from rcjax import actor_critic, provenance, sac, td3
from rcjax.config import resolve
from rcjax.defaults import flat_defaults
from rcjax.train import train
from rcjax.trainer import Runner, init_keys

ALGOS = {"sac": sac, "td3": td3}


def tiny(**overrides):
    """A probe-sized experiment: 100-step chunks, 200-step prefill."""
    base = dict(env="probe-action", hidden=[32, 32], batch_size=32, buffer_capacity=2000,
                chunk_steps=100, prefill_steps=200, total_steps=600, tau=0.9,
                lr_critic=1e-3, lr_actor=1e-3, progress=False, tensorboard=False)
    base.update(overrides)
    return resolve(flat_defaults(**base))


_RUNNERS = {}


def runner_for(exp):
    """One compiled Runner per static configuration, shared across tests."""
    key = (exp.train, exp.env_name, tuple(sorted(exp.env_kwargs.items())))
    if key not in _RUNNERS:
        _RUNNERS[key] = Runner(exp.train, envs.make(exp.env_name, **exp.env_kwargs))
    return _RUNNERS[key]


def run(exp, chunks=None):
    runner = runner_for(exp)
    ts = runner.init(exp.hparams, exp.keys())
    history = []
    for c in range(chunks or exp.total_steps // exp.train.chunk_steps):
        ts, m = runner.step(exp.hparams, ts, c)
        history.append(jax.device_get(m))
    metrics = {k: np.concatenate([h[k] for h in history]) for k in history[0]}
    return ts, metrics


def q_values(exp, ts, obs, action, run=0):
    """Both critics' Q at (obs, action) for run ``run``."""
    agent = jax.tree.map(lambda x: x[run], ts.agent)
    critic = actor_critic.critic(exp.train.agent)  # the algorithm's own network
    return critic.apply(agent.critic_params, jnp.asarray(obs, jnp.float32),
                        jnp.asarray(action, jnp.float32))


# --- Probe environments: Q must converge to the closed-form value ----------


PROBE_STEPS = dict(total_steps=3000, prefill_steps=200, curriculum="none")


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_probe_action_q_is_the_curriculum_reward(algo):
    # r_base = a, r_aux = -|a|, one-step terminal episodes, w = 0.25 throughout:
    # Q(s, a) = 0.75 a - 0.25 |a| (no bootstrap, so SAC's entropy plays no part
    # in Q; a small temperature keeps it from pulling the actor to a = 0).
    exp = tiny(algo=algo, w_target=0.25, alpha_init=1e-3, **PROBE_STEPS)
    ts, _ = run(exp)
    a = np.array([[-1.0], [-0.5], [0.0], [0.5], [1.0]])
    q = np.asarray(q_values(exp, ts, np.ones((5, 1)), a))
    expected = 0.75 * a[:, 0] - 0.25 * np.abs(a[:, 0])
    np.testing.assert_allclose(q[:, 0], expected, atol=0.1)
    np.testing.assert_allclose(q[:, 1], expected, atol=0.1)
    # ... and the actor climbs it: the best action is a = 1.
    agent = jax.tree.map(lambda x: x[0], ts.agent)
    hp = jax.tree.map(lambda x: x[0], exp.hparams.agent)
    a = ALGOS[algo].act(agent, jnp.ones((1,)), jax.random.PRNGKey(0), exp.train.agent, hp,
                        step=0, deterministic=True)
    assert float(a[0]) > 0.8


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_probe_two_step_discounts_once(algo):
    # Reward 1 on the second step then a terminal: Q(0) = gamma, Q(1) = 1.
    exp = tiny(env="probe-two-step", algo=algo, gamma=0.8, alpha_init=1e-4, w_target=0.0,
               **PROBE_STEPS)
    ts, _ = run(exp)
    q = np.asarray(q_values(exp, ts, [[0.0], [1.0]], [[0.3], [0.3]]))
    np.testing.assert_allclose(q.min(axis=-1), [0.8, 1.0], atol=0.08)


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_probe_truncation_bootstraps(algo):
    # Constant reward 1, one-step episodes that end by time limit (truncated,
    # not terminated): the learner must bootstrap, Q = 1 / (1 - gamma) = 2.
    exp = tiny(env="probe-constant", algo=algo, gamma=0.5, alpha_init=1e-4, w_target=0.0,
               **PROBE_STEPS)
    env_terminal = envs.make("probe-constant")
    assert env_terminal.terminal  # the registry's default is the terminal variant
    from dataclasses import replace

    exp = replace(exp, env_kwargs={"terminal": False})
    ts, _ = run(exp)
    q = np.asarray(q_values(exp, ts, [[0.0]], [[0.1]]))
    np.testing.assert_allclose(q.min(), 2.0, atol=0.15)
    # ... and with the terminal variant Q = 1.
    ts, _ = run(tiny(env="probe-constant", algo=algo, gamma=0.5, alpha_init=1e-4, w_target=0.0,
                     **PROBE_STEPS))
    np.testing.assert_allclose(np.asarray(q_values(exp, ts, [[0.0]], [[0.1]])).min(), 1.0,
                               atol=0.08)


@pytest.mark.parametrize("algo", ["sac", "td3"])
@pytest.mark.parametrize("probe", ["probe-action", "probe-two-step"])
def test_bf16_matmuls_leave_the_learning_curve_unchanged(algo, probe):
    # matmul_dtype=bfloat16 (issue 6) against float32 from the same seed: the
    # per-chunk reward and mean Q follow the same curve, and Q still converges
    # to the closed-form value (two-step: Q(0) = gamma, Q(1) = 1).
    settings = (dict(w_target=0.25, alpha_init=1e-3) if probe == "probe-action" else
                dict(gamma=0.8, alpha_init=1e-4, w_target=0.0))
    curves = {}
    for dtype in ("float32", "bfloat16"):
        exp = tiny(env=probe, algo=algo, matmul_dtype=dtype, **settings, **PROBE_STEPS)
        ts, m = run(exp)
        curves[dtype] = {k: m[k][exp.train.prefill_steps // exp.train.chunk_steps:, 0]
                         for k in ("r_base", "q_mean")}
    for k in ("r_base", "q_mean"):
        assert np.all(np.isfinite(curves["bfloat16"][k]))
        np.testing.assert_allclose(curves["bfloat16"][k], curves["float32"][k], atol=0.02)
    if probe == "probe-two-step":
        q = np.asarray(q_values(exp, ts, [[0.0], [1.0]], [[0.3], [0.3]]))
        np.testing.assert_allclose(q.min(axis=-1), [0.8, 1.0], atol=0.08)
    else:
        assert curves["bfloat16"]["r_base"][-1] > 0.9  # the actor found a = 1


# --- Determinism, seeds, vmapped sweeps --------------------------------------


@pytest.fixture(scope="module")
def sweep():
    """4 runs (2 seeds x 2 w_target) in one program, 4 chunks."""
    exp = tiny(seeds=2, w_target=[0.2, 0.6], total_steps=400)
    ts, metrics = run(exp)
    return exp, ts, metrics


def leaves_equal(a, b, **tol):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        if tol:
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), **tol)
        else:
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_init_keys_name_the_split_that_init_makes():
    # Diagnostics rebuild a run's initial actor from init_keys(key).agent.
    exp = tiny(seeds=2)
    ts = runner_for(exp).init(exp.hparams, exp.keys())
    for run_index in range(2):
        keys, take = init_keys(exp.keys()[run_index]), operator.itemgetter(run_index)
        want = sac.init(keys.agent, 1, 1, exp.train.agent, jax.tree.map(take, exp.hparams.agent))
        got = jax.tree.map(take, ts.agent)
        assert jax.tree.structure(got) == jax.tree.structure(want)
        leaves_equal(got, want)
        np.testing.assert_array_equal(ts.key[run_index], keys.rest)


def test_runs_of_a_sweep_are_labelled_seed_by_w_target(sweep):
    exp, _, _ = sweep
    assert [(r["seed"], r["w_target"]) for r in exp.runs] == [
        (0, 0.2), (0, 0.6), (1, 0.2), (1, 0.6)]


def test_seeds_differ(sweep):
    _, ts, _ = sweep
    actor = jax.tree.leaves(ts.agent.actor_params)[0]
    assert not np.allclose(actor[0], actor[2])  # seed 0 vs seed 1, same w_target
    assert not np.allclose(ts.buffer.data.action[0], ts.buffer.data.action[2])


def test_same_seed_same_result(sweep):
    exp, ts, _ = sweep
    ts2, _ = run(exp)
    leaves_equal(ts.agent, ts2.agent)
    leaves_equal(ts.buffer, ts2.buffer)


def test_vmapped_runs_equal_runs_made_one_at_a_time(sweep):
    exp, ts, metrics = sweep
    for i, (seed, w) in enumerate([(0, 0.2), (1, 0.6)]):
        single = tiny(seed=seed, w_target=w, total_steps=400)
        ts1, m1 = run(single)
        one = jax.tree.map(lambda x, i=i * 3: x[i:i + 1], ts)  # runs 0 and 3
        leaves_equal(one.buffer, ts1.buffer, rtol=1e-4, atol=1e-5)
        # Batched and unbatched matmuls round differently; Adam's normalisation
        # magnifies that on near-zero gradients, so parameters agree to ~1e-4.
        leaves_equal(one.agent, ts1.agent, rtol=1e-3, atol=5e-4)
        np.testing.assert_allclose(metrics["r_base"][:, i * 3], m1["r_base"][:, 0], rtol=1e-4)


def test_each_compiled_function_is_traced_once():
    exp = tiny(total_steps=500)
    env = envs.make(exp.env_name)
    runner = Runner(exp.train, env, wrap=lambda f: chex.assert_max_traces(f, n=1))
    ts = runner.init(exp.hparams, exp.keys())
    for c in range(5):  # 2 prefill chunks, then 3 training chunks
        ts, _ = runner.step(exp.hparams, ts, c)
    assert int(ts.step[0]) == 500


def test_the_compiled_chunk_never_calls_the_host():
    # The host sees chunk boundaries only: no callback (a stray jax.debug.print
    # is one) and no infeed/outfeed inside the train program.
    exp = tiny(total_steps=500)
    runner = runner_for(exp)
    hlo = runner.train.lower(exp.hparams, runner.init(exp.hparams, exp.keys())).compile().as_text()
    targets = set(re.findall(r'custom_call_target="([^"]+)"', hlo))
    assert not [t for t in targets if "callback" in t], targets
    assert "infeed" not in hlo and "outfeed" not in hlo


def test_reset_pool_is_refilled_every_reset_every_chunks():
    exp = tiny(reset_every=3)
    # probe-action ends an episode at every step: 100 starts per chunk.
    assert exp.train.reset_pool == 300  # enough for reset_every chunks
    runner = runner_for(exp)
    ts = runner.init(exp.hparams, exp.keys())
    used = []
    for c in range(6):
        ts, _ = runner.step(exp.hparams, ts, c)
        used.append(int(ts.pool_index[0]))
    # Refills before chunks 0 and 3 (prefill included) start the index at 0; in
    # between it runs on, so no start is used twice in a period.
    assert used == [100, 200, 300, 100, 200, 300]
    # The refill's predicate is the same for every run, so under vmap it stays a
    # branch (a batched one would become a select that resets every chunk).
    assert str(jax.make_jaxpr(runner.train)(exp.hparams, ts)).count("cond[") == 1


def test_reset_pool_draws_fresh_states_at_each_refill():
    # No prefill: all four chunks run the one (train) program.
    exp = tiny(env="pendulum-swingup", chunk_steps=50, prefill_steps=0, total_steps=200,
               buffer_capacity=400, reset_every=2, hidden=[8], batch_size=8)
    assert exp.train.reset_pool == 2  # one 1000-step episode can end in 100 steps
    runner = runner_for(exp)
    ts = runner.init(exp.hparams, exp.keys())
    pools = []
    for c in range(4):
        ts, _ = runner.step(exp.hparams, ts, c)
        pools.append(np.asarray(ts.pool.obs))
    np.testing.assert_array_equal(pools[0], pools[1])
    np.testing.assert_array_equal(pools[2], pools[3])
    assert not np.allclose(pools[1], pools[2])


# --- The curriculum inside the loop ------------------------------------------


def test_baseline_has_w_target_from_the_first_chunk():
    _, m = run(tiny(curriculum="none", w_target=0.4, total_steps=300))
    np.testing.assert_allclose(m["w"], 0.4)


def test_fixed_switch_then_linear_anneal_to_w_target():
    exp = tiny(switch="fixed", t_fixed=300, anneal="linear", anneal_steps=200, w_target=0.5,
               total_steps=800)
    _, m = run(exp)
    # Chunk ends at steps 100..800; the switch fires at the end of the chunk
    # ending at 300. Each row shows the phase and w that chunk ran with: w(t)
    # is set at the end of the chunk before (w(400) = 0.25 trains chunk 500).
    np.testing.assert_array_equal(m["phase"][:, 0], [0, 0, 0, 1, 1, 1, 1, 1])
    np.testing.assert_array_equal(m["t_switch"][:, 0], [-1, -1, 300, 300, 300, 300, 300, 300])
    np.testing.assert_allclose(m["w"][:, 0], [0, 0, 0, 0, 0.25, 0.5, 0.5, 0.5], atol=1e-6)


@pytest.mark.parametrize("switch", [dict(switch="fixed", t_fixed=100),
                                    dict(switch="base_reward", gamma_rbase=-100.0)],
                         ids=["fixed", "base_reward"])
def test_no_switch_during_the_random_prefill(switch):
    # Both criteria hold from the first chunk on; the prefill (chunks ending at
    # 100 and 200) only records, so the switch fires at the first learning chunk.
    _, m = run(tiny(**switch, anneal="step", total_steps=400))
    np.testing.assert_array_equal(m["t_switch"][:, 0], [-1, -1, 300, 300])
    np.testing.assert_array_equal(m["phase"][:, 0], [0, 0, 0, 1])
    np.testing.assert_allclose(m["w"][:, 0], [0, 0, 0, 0.5])


def test_success_rate_is_nan_where_the_env_has_no_success():
    _, m = run(tiny(total_steps=300))  # probe-action: no "success" in info
    assert (m["episodes"] > 0).all() and np.isnan(m["success_rate"]).all()


def test_prefill_is_random_and_sets_the_baseline():
    exp = tiny(total_steps=300)
    ts, m = run(exp)
    # Uniform actions on probe-action: mean r_base over the prefill ~ 0.
    assert abs(float(ts.curriculum.r_base_init[0])) < 0.1
    np.testing.assert_allclose(ts.curriculum.r_base_init[0], m["r_base"][:2, 0].mean(),
                               rtol=1e-5)
    assert np.isnan(m["critic_loss"][:2]).all() and np.isfinite(m["critic_loss"][2:]).all()


def test_reset_buffer_at_the_switch_keeps_only_new_data():
    exp = tiny(switch="fixed", t_fixed=300, reset_buffer=True, total_steps=500)
    ts, _ = run(exp)
    assert int(ts.buffer.size[0]) == 200  # the two chunks after the switch


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_reset_networks_at_the_switch_restarts_the_learner(algo):
    exp = tiny(algo=algo, switch="fixed", t_fixed=300, reset_networks=True, total_steps=300)
    ts, _ = run(exp)  # ends on the switch chunk: the learner is freshly initialised
    fresh = ALGOS[algo].init(jax.random.PRNGKey(9), 1, 1, exp.train.agent,
                             jax.tree.map(lambda x: x[0], exp.hparams.agent))
    counts = [x for x in jax.tree.leaves(ts.agent) if x.dtype == jnp.int32]
    assert counts and all(int(c[0]) == 0 for c in counts)  # optimiser step counts reset
    for x, y in zip(jax.tree.leaves(ts.agent), jax.tree.leaves(fresh)):
        assert x.shape[1:] == y.shape
    no_reset, _ = run(tiny(algo=algo, switch="fixed", t_fixed=300, total_steps=300))
    counts = [x for x in jax.tree.leaves(no_reset.agent) if x.dtype == jnp.int32]
    assert all(int(c[0]) > 0 for c in counts)


# --- Checkpoints: an interrupted run resumes exactly -------------------------


def test_resume_equals_an_uninterrupted_run(tmp_path):
    # Stopped after chunk 3 of a 4-chunk refill period: the pool and its index
    # come back from the checkpoint.
    exp = tiny(seeds=2, total_steps=600, reset_every=4)
    runner = runner_for(exp)
    full_ts, full_hist = train(exp, str(tmp_path / "full"), progress=False, tensorboard=False,
                               checkpoint_every=2, runner=runner)
    part = str(tmp_path / "part")
    train(exp, part, progress=False, tensorboard=False, checkpoint_every=2,
          stop_after_chunks=3, runner=runner)
    resumed_ts, hist = train(exp, part, resume=True, progress=False, tensorboard=False,
                             checkpoint_every=2, runner=runner)
    leaves_equal(full_ts, resumed_ts)
    np.testing.assert_array_equal(hist["r_base"], full_hist["r_base"][3:])
    import csv

    with open(os.path.join(part, "metrics.csv")) as f:
        rows = list(csv.DictReader(f))
    assert [int(r["chunk"]) for r in rows] == [c for c in range(1, 7) for _ in range(2)]
    # Each process that trained the run left its entry: the start, then the resume.
    first, second = provenance.read(part)
    assert (first["from_chunk"], second["from_chunk"]) == (0, 3)
    assert second["packages"]["jax"] == jax.__version__
    assert second["devices"] == [f"{d.platform}: {d.device_kind}" for d in runner.devices]
    assert len(provenance.read(str(tmp_path / "full"))) == 1
