"""Networks and the tanh-Gaussian helpers against numpy."""

import math

import jax
import jax.numpy as jnp
import numpy as np

from rcjax import networks as nets


def test_mlp_shapes_and_relu_forward():
    mlp = nets.MLP((5, 4), 3)
    x = jax.random.normal(jax.random.key(0), (2, 7, 6))
    params = mlp.init(jax.random.key(1), x)
    out = mlp.apply(params, x)
    assert out.shape == (2, 7, 3)
    p = params["params"]
    h = np.asarray(x, np.float64)
    for i in range(3):
        h = h @ np.asarray(p[f"Dense_{i}"]["kernel"]) + np.asarray(p[f"Dense_{i}"]["bias"])
        if i < 2:
            h = np.maximum(h, 0.0)
    np.testing.assert_allclose(out, h, atol=1e-5)


def test_twin_critic_two_independent_heads():
    critic = nets.TwinCritic((8,))
    obs, act = jnp.ones((4, 3)), jnp.ones((4, 2))
    params = critic.init(jax.random.key(0), obs, act)
    q = critic.apply(params, obs, act)
    assert q.shape == (4, 2)
    k = params["params"]["VmapMLP_0"]["Dense_0"]["kernel"]
    assert k.shape == (2, 5, 8)
    assert not np.allclose(k[0], k[1])  # independently initialised
    assert critic.apply(params, jnp.ones((3, 4, 3)), jnp.ones((3, 4, 2))).shape == (3, 4, 2)


def test_actors_bounds():
    x = 50.0 * jax.random.normal(jax.random.key(0), (64, 3))
    g = nets.GaussianActor((8,), 2)
    mean, log_std = g.apply(g.init(jax.random.key(1), x), x)
    assert mean.shape == log_std.shape == (64, 2)
    assert jnp.all(log_std >= nets.LOG_STD_MIN) and jnp.all(log_std <= nets.LOG_STD_MAX)
    d = nets.DeterministicActor((8,), 2)
    a = d.apply(d.init(jax.random.key(1), x), x)
    assert a.shape == (64, 2) and jnp.all(jnp.abs(a) <= 1.0)
    raw = jnp.array([-1e3, 0.0, 1e3])
    np.testing.assert_allclose(nets.squash_log_std(raw), [-5.0, -1.5, 2.0], atol=1e-6)


def test_bf16_layers_keep_float32_parameters_and_outputs():
    # matmul_dtype=bfloat16 (issue 6): the same float32 parameters, computed in
    # bf16 (so close to, but not equal to, float32), returned as float32.
    x = jax.random.normal(jax.random.key(0), (64, 17))
    a = jnp.ones((64, 6))
    bf16 = nets.compute_dtype("bfloat16")
    assert nets.compute_dtype("float32") is None
    cases = [(nets.MLP((64, 64), 6), nets.MLP((64, 64), 6, bf16), (x,)),
             (nets.TwinCritic((64, 64)), nets.TwinCritic((64, 64), bf16), (x, a)),
             (nets.GaussianActor((64, 64), 6), nets.GaussianActor((64, 64), 6, bf16), (x,)),
             (nets.DeterministicActor((64, 64), 6), nets.DeterministicActor((64, 64), 6, bf16),
              (x,))]
    for f32, low, args in cases:
        params = f32.init(jax.random.key(1), *args)
        same = low.init(jax.random.key(1), *args)
        for p32, p16 in zip(jax.tree.leaves(params), jax.tree.leaves(same)):
            assert p16.dtype == jnp.float32
            np.testing.assert_array_equal(p32, p16)
        for y32, y16 in zip(jax.tree.leaves(f32.apply(params, *args)),
                            jax.tree.leaves(low.apply(params, *args))):
            assert y16.dtype == jnp.float32
            err = float(jnp.max(jnp.abs(y32 - y16)))
            assert 0.0 < err < 2e-2 * max(1.0, float(jnp.max(jnp.abs(y32))))
        grads = jax.grad(lambda p, m=low, args=args: sum(
            jnp.sum(y) for y in jax.tree.leaves(m.apply(p, *args))))(params)
        assert all(g.dtype == jnp.float32 for g in jax.tree.leaves(grads))
        assert "bf16" in jax.jit(low.apply).lower(params, *args).as_text()


def _np_log_prob(mean, log_std, u):
    std = np.exp(log_std)
    gauss = -0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * math.log(2 * math.pi)
    return np.sum(gauss - np.log(1.0 - np.tanh(u) ** 2), axis=-1)


def test_tanh_gaussian_log_prob_matches_numpy():
    k1, k2, k3 = jax.random.split(jax.random.key(0), 3)
    mean = jax.random.normal(k1, (10, 3))
    log_std = jax.random.uniform(k2, (10, 3), minval=-2.0, maxval=1.0)
    u = mean + jnp.exp(log_std) * jax.random.normal(k3, (10, 3))
    ref = _np_log_prob(*(np.asarray(v, np.float64) for v in (mean, log_std, u)))
    np.testing.assert_allclose(nets.tanh_gaussian_log_prob(mean, log_std, u), ref, atol=1e-5)


def test_sample_tanh_gaussian_reparameterised_and_consistent():
    key = jax.random.key(3)
    mean = jnp.array([[0.3, -1.2], [2.0, 0.0]])
    log_std = jnp.array([[-1.0, 0.5], [0.0, -3.0]])
    a, lp = nets.sample_tanh_gaussian(mean, log_std, key)
    eps = np.asarray(jax.random.normal(key, mean.shape), np.float64)
    u = np.asarray(mean, np.float64) + np.exp(np.asarray(log_std, np.float64)) * eps
    np.testing.assert_allclose(a, np.tanh(u), atol=1e-6)
    np.testing.assert_allclose(lp, _np_log_prob(np.asarray(mean), np.asarray(log_std), u),
                               atol=1e-5)
    g = jax.grad(lambda m: nets.sample_tanh_gaussian(m, log_std, key)[0].sum())(mean)
    np.testing.assert_allclose(g, 1.0 - np.tanh(u) ** 2, atol=1e-5)


def test_log1m_tanh_sq_stable():
    u = jnp.array([-30.0, -5.0, 0.0, 0.7, 5.0, 30.0])
    out = nets.log1m_tanh_sq(u)
    assert jnp.all(jnp.isfinite(out))
    a = np.abs(np.asarray(u, np.float64))
    ref = math.log(4.0) - 2 * a - 2 * np.log1p(np.exp(-2 * a))  # exact identity
    np.testing.assert_allclose(out, ref, atol=1e-5)
    np.testing.assert_allclose(out[1:5], np.log(1 - np.tanh(np.asarray(u[1:5], np.float64)) ** 2),
                               atol=1e-5)


def test_polyak():
    t = {"w": jnp.array([1.0, 2.0])}
    o = {"w": jnp.array([3.0, -2.0])}
    np.testing.assert_allclose(nets.polyak(t, o, 0.75)["w"], [1.5, 1.0])
