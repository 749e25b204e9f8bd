"""experiments.diagnostics.bench_phases times the trainer's own work: its reset, collect
and learn phases, run one after the other, give the chunk's pool, buffer and
agent."""

import chex
import jax
import pytest

from experiments.bench import bench_agent_steps
from experiments.diagnostics import bench_phases
from rcjax import trainer


@pytest.fixture(scope="module")
def prefilled():
    """Two pendulum runs after the prefill, and the jitted reset phase (shared)."""
    exp, env, runner = bench_agent_steps.setup("pendulum-swingup", 2, buffer_capacity=256,
                                               chunk_steps=32, batch_size=16, total_steps=320)
    cfg, hp = exp.train, exp.hparams
    ts = jax.block_until_ready(runner.prefill(hp, runner.init(hp, exp.keys()))[0])
    reset = jax.jit(jax.vmap(bench_phases.reset_phase(cfg, env)))
    return cfg, env, hp, ts, reset


def test_phases_compose_to_the_trainers_chunk(prefilled):
    cfg, env, hp, ts, reset = prefilled
    collect = jax.jit(jax.vmap(bench_phases.collect_phase(cfg, env)))
    learn = jax.jit(jax.vmap(bench_phases.learn_phase(cfg)))
    phased = learn(hp, collect(hp, reset(hp, ts)))
    whole = jax.jit(jax.vmap(lambda h, s: trainer.chunk(cfg, env, h, s)[0]))(hp, ts)
    # Two programs, compiled apart: the env's float32 rounding may differ in
    # the last bits (obs by 5e-7 with XLA's older CPU fusion emitter), so the
    # buffer's observations get the env state's tolerance; its integer leaves
    # (indices, flags) must still be equal, as any difference is >= 1.
    chex.assert_trees_all_close(phased.buffer, whole.buffer, atol=1e-6, rtol=0)
    chex.assert_trees_all_close(phased.env_state, whole.env_state, atol=1e-6)
    chex.assert_trees_all_equal(phased.pool, whole.pool)
    chex.assert_trees_all_equal(phased.pool_index, whole.pool_index)
    chex.assert_trees_all_close(phased.agent, whole.agent, atol=1e-5)
    # ...and the learn phase did update the agent (the comparison is not vacuous).
    moved = jax.tree.map(lambda a, b: float(abs(a - b).max()), phased.agent.actor_params,
                         ts.agent.actor_params)
    assert max(jax.tree.leaves(moved)) > 0


def test_random_collect_is_the_prefills_collection(prefilled):
    cfg, env, hp, ts, reset = prefilled
    collect = jax.jit(jax.vmap(bench_phases.collect_phase(cfg, env, random_actions=True)))
    phased = collect(hp, reset(hp, ts))
    whole = jax.jit(jax.vmap(lambda h, s: trainer.chunk(cfg, env, h, s, prefill=True)[0]))(hp, ts)
    chex.assert_trees_all_close(phased.buffer, whole.buffer, atol=1e-6, rtol=0)  # as above
    chex.assert_trees_all_close(phased.env_state, whole.env_state, atol=1e-6)
    # The policy's actions differ from these uniform ones by far more than the
    # tolerance, so agreement shows the flag reached _collect.


def test_measure_reports_each_phase():
    r = bench_phases.measure("probe-action", 2, repeats=1, buffer_capacity=256,
                             chunk_steps=32, matmul_dtype="bfloat16")
    for k in ("env_ms_per_step", "reset_ms_per_refill", "collect_ms_per_step",
              "collect_random_ms_per_step", "learn_ms_per_update", "chunk_ms_per_step"):
        assert r[k] > 0, k
    assert (r["runs"], r["chunk_steps"], r["grad_steps"]) == (2, 32, 32)
    assert r["matmul_dtype"] == "bfloat16"
