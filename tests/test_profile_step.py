"""experiments.profile_step reads the profiler's trace back correctly (CPU)."""

import jax
import jax.numpy as jnp

from experiments import profile_step


def test_trace_counts_each_op_of_a_scanned_body(tmp_path):
    length = 7

    def f(x):
        def body(c, _):
            return jnp.linalg.cholesky(c @ c.T + 8.0 * jnp.eye(8)) + 0.1, None

        return jax.lax.scan(body, x, None, length=length)[0]

    fn = jax.jit(f)
    x = jnp.eye(8)
    jax.block_until_ready(fn(x))
    trace, wall, path = profile_step.trace_call(fn, (x,), str(tmp_path))
    ops = profile_step.device_events(trace)
    # The oracle is the program: one Cholesky per scan iteration, in one call.
    assert sum("cholesky" in e["name"] for e in ops) == length
    s = profile_step.summarize(trace, wall, per=length)
    assert s["device_ops"] == len(ops) and s["device_ops_per_unit"] == round(len(ops) / length, 1)
    assert 0 < s["wall_s"] == round(wall, 4)
    assert s["device_to_host_copies_per_unit"] == 0.0  # no GPU, no copies
