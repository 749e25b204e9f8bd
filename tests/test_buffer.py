"""The flexible replay buffer: ring semantics and r_w formed at sample time."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rcjax import buffer as rb


def rows(start, n, obs_size=3, action_size=2):
    i = jnp.arange(start, start + n, dtype=jnp.float32)
    return rb.Transitions(
        obs=jnp.tile(i[:, None], (1, obs_size)),
        action=jnp.tile(-i[:, None], (1, action_size)),
        r_base=i,
        r_aux=-2.0 * i,
        r_outcome=jnp.where(i % 3 == 0, 10.0, 0.0),
        next_obs=jnp.tile(i[:, None] + 0.5, (1, obs_size)),
        terminated=(i % 5 == 0).astype(jnp.float32),
        truncated=(i % 7 == 0).astype(jnp.float32),
    )


def test_insert_wraps_around_and_keeps_the_newest_rows():
    buf = rb.init(10, 3, 2)
    buf = rb.insert(buf, rows(0, 7))
    assert int(buf.size) == 7 and int(buf.position) == 7
    buf = rb.insert(buf, rows(7, 6))  # rows 7..12; 10, 11, 12 overwrite 0, 1, 2
    assert int(buf.size) == 10 and int(buf.position) == 3
    np.testing.assert_array_equal(buf.data.r_base, [10, 11, 12, 3, 4, 5, 6, 7, 8, 9])
    np.testing.assert_array_equal(buf.data.obs[:, 0], buf.data.r_base)


def test_insert_is_a_scatter_of_the_new_rows_only():
    # O(n), not O(capacity): the jaxpr has no op over the capacity axis other
    # than the scatter into it (no concatenate / roll / full copy).
    buf = rb.init(1000, 3, 2)
    jaxpr = jax.make_jaxpr(rb.insert)(buf, rows(0, 4))
    prims = {e.primitive.name for e in jaxpr.jaxpr.eqns}
    assert "scatter" in prims
    assert not prims & {"concatenate", "dynamic_slice", "pad", "rev"}


@pytest.mark.parametrize("w", [0.0, 0.25, 0.5, 0.9])
def test_sampled_rows_form_r_w_with_the_current_w(w):
    buf = rb.insert(rb.init(64, 3, 2), rows(0, 40))
    batch = rb.sample(buf, jax.random.PRNGKey(1), (3, 16), jnp.float32(w))
    chex.assert_shape(batch.obs, (3, 16, 3))
    chex.assert_shape(batch.reward, (3, 16))
    i = batch.obs[..., 0]  # the row index the sample came from
    assert float(i.max()) < 40  # only valid rows
    r_outcome = np.where(np.asarray(i) % 3 == 0, 10.0, 0.0)
    expected = r_outcome + (1 - w) * np.asarray(i) + w * (-2.0 * np.asarray(i))
    np.testing.assert_allclose(batch.reward, expected, rtol=1e-6, atol=1e-5)
    np.testing.assert_array_equal(batch.next_obs[..., 0], i + 0.5)
    np.testing.assert_array_equal(batch.action[..., 0], -i)
    np.testing.assert_array_equal(batch.terminated, (np.asarray(i) % 5 == 0))


def test_the_same_stored_rows_serve_both_phases():
    buf = rb.insert(rb.init(64, 3, 2), rows(0, 40))
    key = jax.random.PRNGKey(3)
    b0 = rb.sample(buf, key, (8,), jnp.float32(0.0))
    b1 = rb.sample(buf, key, (8,), jnp.float32(0.5))
    np.testing.assert_array_equal(b0.obs, b1.obs)
    np.testing.assert_allclose(b1.reward - b0.reward, 0.5 * (-2 * b0.obs[:, 0] - b0.obs[:, 0]),
                               rtol=1e-6, atol=1e-5)


def test_clear_empties_the_buffer():
    buf = rb.clear(rb.insert(rb.init(16, 3, 2), rows(0, 12)))
    assert int(buf.size) == 0 and int(buf.position) == 0
    buf = rb.insert(buf, rows(100, 2))
    batch = rb.sample(buf, jax.random.PRNGKey(0), (50,), jnp.float32(0.0))
    assert set(np.asarray(batch.obs[:, 0]).tolist()) <= {100.0, 101.0}


def test_insert_rejects_more_rows_than_capacity():
    with pytest.raises(ValueError, match="capacity 4"):
        rb.insert(rb.init(4, 3, 2), rows(0, 5))
