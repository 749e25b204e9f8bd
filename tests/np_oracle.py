"""Numpy (float64) forward passes of the flax networks: the oracle the SAC and
TD3 loss tests compute their hand-made targets with, and their shared helpers."""

import chex
import jax
import jax.numpy as jnp
import numpy as np


def np_mlp(p, x):
    """``rcjax.networks.MLP`` with parameters ``p`` (the ``Dense_i`` dicts)."""
    n = len(p)
    for i in range(n):
        x = x @ np.asarray(p[f"Dense_{i}"]["kernel"], np.float64) + np.asarray(
            p[f"Dense_{i}"]["bias"], np.float64)
        if i < n - 1:
            x = np.maximum(x, 0.0)
    return x


def np_twin(params, obs, act):
    """``rcjax.networks.TwinCritic``: both Q-values, ``[..., 2]``."""
    p = params["params"]["VmapMLP_0"]
    x = np.concatenate([obs, act], -1)
    return np.stack([np_mlp(jax.tree.map(lambda a, i=i: a[i], p), x)[..., 0] for i in range(2)], -1)


def np_huber(x):
    """``optax.huber_loss`` with ``delta = 1`` (Smooth-L1)."""
    return np.where(np.abs(x) <= 1.0, 0.5 * x**2, np.abs(x) - 0.5)


def np64(x):
    return np.asarray(x, np.float64)


def perturb(params, key, scale=0.5):
    """``params`` plus Gaussian noise: networks away from their initialisation."""
    leaves, tree = jax.tree.flatten(params)
    keys = jax.random.split(key, len(leaves))
    noisy = [x + scale * jax.random.normal(k, x.shape) for x, k in zip(leaves, keys, strict=True)]
    return jax.tree.unflatten(tree, noisy)


def check_vmapped_update(update, single_update, cfg, states, batch, hp, run):
    """``vmap(update)`` over runs with their own hyper-parameters: traced once,
    the runs' networks differ after two steps, and run ``run`` equals
    ``single_update`` on that run alone."""
    n = jax.tree.leaves(hp)[0].shape[0]
    # chex counts traces per function source: SAC's and TD3's `step` below
    # share one counter unless it is cleared.
    chex.clear_trace_counter()

    @jax.jit
    @chex.assert_max_traces(n=1)
    def step(st, b, k, h):
        return jax.vmap(lambda s_, b_, k_, h_: update(s_, b_, k_, cfg, h_))(st, b, k, h)

    ks = jnp.stack([jax.random.key(9)] * n)
    s1, m1 = step(states, batch, ks, hp)
    s2, m2 = step(s1, batch, ks, hp)
    assert m2["critic_loss"].shape == (n,)
    w = s2.actor_params["params"]["MLP_0"]["Dense_0"]["kernel"]
    assert not np.allclose(w[0], w[1]) and not np.allclose(w[1], w[2])

    def take(tree):
        return jax.tree.map(lambda x: x[run], tree)

    single, ms = single_update(take(states), take(batch), jax.random.key(9), cfg, take(hp))
    chex.assert_trees_all_close(take(s1), single, atol=1e-6)
    chex.assert_trees_all_close(take(m1), ms, atol=1e-6)
