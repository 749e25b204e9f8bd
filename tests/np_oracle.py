"""Numpy (float64) forward passes of the flax networks: the oracle the SAC and
TD3 loss tests compute their hand-made targets with, and their shared helpers."""

import jax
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
