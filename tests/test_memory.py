"""Memory of the compiled loop (issue 6): the train state is donated, so the
chunk program updates the buffer in place — no copy of the replay buffer,
with or without the switch ablations (which select between two buffers)."""

import jax
import pytest
from cli_run import cli

import envs
from rcjax import buffer as rb
from rcjax import memory
from rcjax.config import ConfigError, resolve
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


def test_a_sweep_that_cannot_fit_fails_before_allocating_naming_need_have_and_fit():
    exp = resolve(flat_defaults(env="probe-action", hidden=[16], batch_size=16,
                                buffer_capacity=100_000, chunk_steps=100, prefill_steps=200,
                                total_steps=600, seeds=8))
    runner = Runner(exp.train, envs.make(exp.env_name))
    need = memory.state_bytes(runner, exp.hparams, exp.keys())
    per_run = need / 8
    # Hand-computed: the buffer's columns dominate a run's bytes.
    assert per_run > 100_000 * rb.bytes_per_row(jax.eval_shape(
        lambda: rb.init(100_000, 1, 1, exp.train.chunk_steps, min_insert=100)))
    memory.check_fits(need, 8, runner.devices, have_per_device=int(need / 0.9) + 1)  # fits
    have = int(3.5 * per_run / 0.9)  # room for 3 runs
    with pytest.raises(ConfigError) as e:
        memory.check_fits(need, 8, runner.devices, have_per_device=have)
    message = str(e.value)
    assert "\n" not in message and "8 runs need" in message and "at most 3 runs fit" in message


def test_the_cli_refuses_an_impossible_sweep_in_one_line(tmp_path):
    out = cli("env=probe-action", "hidden=[16]", "batch_size=16", "buffer_capacity=1000000000",
              "chunk_steps=100", "prefill_steps=200", "total_steps=300", "seeds=64",
              "progress=false", "compile_cache=null", f"run_dir={tmp_path / 'x'}")
    assert out.returncode == 2, out.stderr
    errors = [line for line in out.stderr.splitlines() if line.startswith("rcjax: error:")]
    assert len(errors) == 1 and "64 runs need" in errors[0] and "runs fit" in errors[0]
    assert "Traceback" not in out.stderr
    assert not (tmp_path / "x" / "config.yaml").exists()


def test_a_buffer_larger_than_the_run_is_reported():
    assert memory.unused_rows(1000, 1000) is None
    assert memory.unused_rows(1_000_000, 20_000) == (
        "rcjax: buffer_capacity=1000000 rows is more than the 20000 env steps a run takes; "
        "980000 rows per run stay empty (buffer_capacity=20000 holds the whole run)")
