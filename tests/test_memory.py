"""Memory of the compiled loop (issue 6): the train state is donated, so the
chunk program updates the buffer in place — no copy of the replay buffer,
with or without the switch ablations (which select between two buffers)."""

import jax
import pytest

import envs
from rcjax import buffer as rb
from rcjax.config import resolve
from rcjax.defaults import flat_defaults
from rcjax.trainer import Runner


@pytest.mark.parametrize("ablations", [False, True], ids=["plain", "reset_buffer+networks"])
def test_chunk_aliases_the_state_and_copies_no_buffer(ablations):
    exp = resolve(flat_defaults(env="probe-action", hidden=[32, 32], batch_size=32,
                                buffer_capacity=4_000_000, chunk_steps=100, prefill_steps=200,
                                total_steps=600, reset_buffer=ablations,
                                reset_networks=ablations, seeds=2))
    runner = Runner(exp.train, envs.make(exp.env_name))
    ts = jax.eval_shape(runner._init, exp.hparams, exp.keys())
    state = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(ts))
    buffer = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(ts.buffer))
    for fn in (runner.prefill, runner.train):
        mem = fn.lower(exp.hparams, ts).compile().memory_analysis()
        assert mem.alias_size_in_bytes == state  # every state byte is donated
        # No copy of the buffer: the temporaries (the chunk's rows, sampled
        # batches, XLA's copy of the 1-byte `terminated` column it reads
        # before scattering) are a fraction of it.
        assert mem.temp_size_in_bytes < 0.4 * buffer


def test_64_mobile_robot_runs_fit_one_80gb_card():
    """64 runs x 1M rows of 178-dim observations (the issue's figure)."""
    env = envs.make("mobile-robot")
    shape = jax.eval_shape(lambda: rb.init(1_000_000, env.observation_size, env.action_size,
                                           env.episode_length, min_insert=1000))
    assert 64 * rb.bytes_per_row(shape) * 1_000_000 < 0.65 * 80e9
