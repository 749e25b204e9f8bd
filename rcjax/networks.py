"""Actor and critic networks (paper appendix "Experimental Setup": 2 x 256 ReLU).

Flax linen modules plus the tanh-Gaussian helpers SAC needs. All modules accept
any leading batch shape. ``dtype`` is the layers' compute dtype (``None``:
float32, the parameters' own; ``jnp.bfloat16`` for bf16 matmuls, issue 6):
parameters stay float32 and every module returns float32.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

LOG_STD_MIN = -5.0
LOG_STD_MAX = 2.0
_LOG_2PI = math.log(2.0 * math.pi)
_LOG_2 = math.log(2.0)


class MLP(nn.Module):
    """ReLU hidden layers ``hidden`` followed by a linear layer of width ``out``."""

    hidden: Sequence[int]
    out: int
    dtype: Any = None

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width in self.hidden:
            x = nn.relu(nn.Dense(width, dtype=self.dtype)(x))
        # The losses, log-probs and targets are float32 whatever the matmuls.
        return nn.Dense(self.out, dtype=self.dtype)(x).astype(jnp.float32)


class TwinCritic(nn.Module):
    """Two independent Q-networks on ``concat(obs, action)``; returns ``[..., 2]``.

    The two MLPs are one ``nn.vmap``-ed ensemble: every parameter of the
    ``VmapMLP_0`` sub-tree has a leading axis of length 2 (critic index).
    """

    hidden: Sequence[int]
    dtype: Any = None

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        x = jnp.concatenate([obs, action], axis=-1)
        ensemble = nn.vmap(
            MLP,
            variable_axes={"params": 0},
            split_rngs={"params": True},
            in_axes=None,
            out_axes=-1,
            axis_size=2,
        )
        return ensemble(self.hidden, 1, self.dtype)(x)[..., 0, :]


class Actor(nn.Module):
    """A policy over ``[-1, 1]^action_size`` on ``hidden`` ReLU layers; the
    subclasses are its heads."""

    hidden: Sequence[int]
    action_size: int
    dtype: Any = None


class GaussianActor(Actor):
    """Pre-tanh Gaussian policy head: returns ``(mean, log_std)``, each ``[..., action_size]``.

    ``log_std`` is squashed smoothly into ``[LOG_STD_MIN, LOG_STD_MAX] = [-5, 2]``
    by ``min + (max - min) * (tanh(x) + 1) / 2`` (SpinningUp / CleanRL style), so
    it has a gradient everywhere and the std stays in ``[0.0067, 7.4]``.
    """

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        out = MLP(self.hidden, 2 * self.action_size, self.dtype)(obs)
        mean, raw = jnp.split(out, 2, axis=-1)
        return mean, squash_log_std(raw)


class DeterministicActor(Actor):
    """TD3 policy: ``tanh(MLP(obs))`` in ``[-1, 1]^action_size``."""

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return jnp.tanh(MLP(self.hidden, self.action_size, self.dtype)(obs))


MATMUL_DTYPES = {"float32": None, "bfloat16": jnp.bfloat16}


def compute_dtype(matmul_dtype: str):
    """The layers' ``dtype`` for a config's ``matmul_dtype`` name."""
    return MATMUL_DTYPES[matmul_dtype]


def squash_log_std(raw: jax.Array) -> jax.Array:
    """Map an unbounded network output into ``[LOG_STD_MIN, LOG_STD_MAX]``."""
    return LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (jnp.tanh(raw) + 1.0)


def log1m_tanh_sq(u: jax.Array) -> jax.Array:
    """Stable ``log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u))``."""
    return 2.0 * (_LOG_2 - u - jax.nn.softplus(-2.0 * u))


def tanh_gaussian_log_prob(mean: jax.Array, log_std: jax.Array, u: jax.Array) -> jax.Array:
    """``log pi(tanh(u))`` for pre-tanh ``u ~ N(mean, exp(log_std))``, summed over the last axis.

    Gaussian log-density minus the change-of-variables term ``sum log(1 - tanh(u)^2)``.
    """
    z = (u - mean) * jnp.exp(-log_std)
    gauss = -0.5 * jnp.square(z) - log_std - 0.5 * _LOG_2PI
    return jnp.sum(gauss - log1m_tanh_sq(u), axis=-1)


def sample_tanh_gaussian(
    mean: jax.Array, log_std: jax.Array, key: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Reparameterised sample ``a = tanh(mean + std * eps)`` and its log-prob.

    ``eps = jax.random.normal(key, mean.shape, mean.dtype)``; gradients flow to
    ``mean`` and ``log_std`` through ``a`` and the log-prob.
    """
    eps = jax.random.normal(key, mean.shape, mean.dtype)
    u = mean + jnp.exp(log_std) * eps
    gauss = -0.5 * jnp.square(eps) - log_std - 0.5 * _LOG_2PI
    log_prob = jnp.sum(gauss - log1m_tanh_sq(u), axis=-1)
    return jnp.tanh(u), log_prob


def polyak(target, online, tau):
    """Target-network update ``target <- tau * target + (1 - tau) * online`` (paper's tau)."""
    return jax.tree.map(lambda t, o: tau * t + (1.0 - tau) * o, target, online)
