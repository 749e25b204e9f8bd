"""What RC-SAC and RC-TD3 share (paper appendix "RL Algorithms").

Both train twin critics with Smooth-L1 to a TD target
``y = r_w + gamma (1 - terminated) V(s')`` (each algorithm defines ``V``), train
their networks with Adam and move their targets by Polyak averaging
(:func:`rcjax.networks.polyak`). The Adam optimisers are rebuilt from the per-run
learning rates on every call, which is free because Adam's state does not depend
on the learning rate: a sweep of learning rates stays one vmapped program.

:func:`gradient_step` is the one ``loss -> grads -> optimiser update -> apply``
of every update; :class:`Algorithm` names what the trainer calls on an
algorithm (the modules :mod:`rcjax.sac` and :mod:`rcjax.td3`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import jax
import jax.numpy as jnp
import optax
from flax import struct

from rcjax.networks import Actor, TwinCritic, compute_dtype
from rcjax.types import Batch


@runtime_checkable
class Algorithm(Protocol):
    """What the trainer calls on an algorithm: ``cfg`` is its static config
    (hashable, shapes the program), ``hp`` its per-run hyper-parameters
    (pytree leaves, vmapped), ``state`` its networks and optimiser states."""

    Config: type  # the static config's class (an ActorCriticConfig)
    Params: type  # the per-run leaves' class (an ActorCriticParams)

    def steps_per_update(self, cfg) -> int:
        """Leading length of the batch ``update`` expects (its gradient steps)."""

    def init(self, key: jax.Array, obs_size: int, action_size: int, cfg, hp) -> Any:
        """A fresh state."""

    def act(self, state, obs: jax.Array, key: jax.Array, cfg, hp, *, step,
            deterministic: bool = False) -> jax.Array:
        """An action in ``[-1, 1]^action_size`` at env step ``step``."""

    def update(self, state, batch: Batch, key: jax.Array, cfg, hp) -> tuple[Any, dict]:
        """``(state, metrics)`` after ``steps_per_update(cfg)`` gradient steps on
        ``batch`` (``[steps, B, ...]``); the float32 scalar metrics include
        ``actor_fit_loss``, the ``actor_fit`` switch criterion."""


@dataclass(frozen=True)
class ActorCriticConfig:
    """Static (shape-defining) settings of both algorithms; each names its policy
    head (``actor_type``, a class constant, not a setting)."""

    actor_type: ClassVar[type[Actor]]
    hidden: tuple[int, ...] = (256, 256)
    matmul_dtype: str = "float32"  # or "bfloat16": the layers' compute dtype (params float32)


@struct.dataclass
class ActorCriticParams:
    """Per-run hyper-parameters of both algorithms (float32 scalar leaves; vmappable)."""

    gamma: float = 0.99
    tau: float = 0.995  # target <- tau * target + (1 - tau) * online (paper convention)
    lr_actor: float = 3e-4
    lr_critic: float = 3e-4


def actor(cfg: ActorCriticConfig, action_size: int) -> Actor:
    """The policy (``cfg.actor_type``): ``cfg.hidden`` ReLU layers at ``cfg.matmul_dtype``."""
    return cfg.actor_type(cfg.hidden, action_size, compute_dtype(cfg.matmul_dtype))


def critic(cfg: ActorCriticConfig) -> TwinCritic:
    """The twin critic: ``cfg.hidden`` ReLU layers at ``cfg.matmul_dtype``."""
    return TwinCritic(cfg.hidden, compute_dtype(cfg.matmul_dtype))


def optimisers(hp: ActorCriticParams) -> tuple[optax.GradientTransformation, ...]:
    """``(actor, critic)`` Adam at this run's learning rates."""
    return optax.adam(hp.lr_actor), optax.adam(hp.lr_critic)


def init_networks(key: jax.Array, obs_size: int, action_size: int, cfg: ActorCriticConfig,
                  hp: ActorCriticParams) -> dict:
    """The fields every actor-critic state has, fresh: ``actor_params`` and
    ``critic_params`` (one key each, split from ``key``, initialised on a zero
    observation and action), their Adam states ``actor_opt_state`` and
    ``critic_opt_state``, and ``action_size``."""
    k_actor, k_critic = jax.random.split(key)
    obs = jnp.zeros((1, obs_size), jnp.float32)
    act = jnp.zeros((1, action_size), jnp.float32)
    actor_params = actor(cfg, action_size).init(k_actor, obs)
    critic_params = critic(cfg).init(k_critic, obs, act)
    opt_a, opt_c = optimisers(hp)
    return dict(actor_params=actor_params, critic_params=critic_params,
                actor_opt_state=opt_a.init(actor_params),
                critic_opt_state=opt_c.init(critic_params), action_size=action_size)


def td_target(batch: Batch, gamma, next_value: jax.Array) -> jax.Array:
    """``y = r + gamma (1 - terminated) V(s')`` (stop-gradient), shape ``[B]``."""
    return jax.lax.stop_gradient(batch.reward + gamma * (1.0 - batch.terminated) * next_value)


def twin_critic_loss(critic_params, batch: Batch, y: jax.Array, cfg: ActorCriticConfig):
    """``sum_i mean_b SmoothL1(Q_i(s, a) - y)``; aux: ``q_mean``."""
    q = critic(cfg).apply(critic_params, batch.obs, batch.action)
    per_critic = jnp.mean(optax.huber_loss(q, y[..., None], delta=1.0), axis=0)
    return jnp.sum(per_critic), {"q_mean": jnp.mean(q)}


def gradient_step(loss_fn: Callable, optimiser: optax.GradientTransformation, params,
                  opt_state, *args, has_aux: bool = False):
    """One step of ``optimiser`` on ``loss_fn(params, *args)``: ``(value, params, opt_state)``.

    ``value`` is what ``jax.value_and_grad(loss_fn, has_aux=has_aux)`` gives:
    the loss, or ``(loss, aux)`` (brax's ``gradients.gradient_update_fn``).
    """
    value, grads = jax.value_and_grad(loss_fn, has_aux=has_aux)(params, *args)
    updates, opt_state = optimiser.update(grads, opt_state)
    return value, optax.apply_updates(params, updates), opt_state
