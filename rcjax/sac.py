"""RC-SAC update step (paper appendix "RL Algorithms", subsection RC-SAC).

Twin critics trained with Smooth-L1 to
``y = r_w + gamma (1 - terminated) [min_i Q_targ_i(s', a') - alpha log pi(a'|s')]``,
``a' ~ pi(.|s')`` freshly sampled; actor loss
``alpha log pi(a~|s) - min_i Q_i(s, a~)`` with reparameterised ``a~``;
entropy-constrained temperature ``L(alpha) = E[-alpha log pi - alpha H~]``,
``H~ = -dim(A)``, ``alpha_init = 1``.

Hyper-parameters in :class:`SACParams` are pytree leaves (one value per run
under ``jax.vmap``); the critic, the Adam optimisers and the critic loss are
those of :mod:`rcjax.actor_critic`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax
import jax.numpy as jnp
import optax
from flax import struct

from rcjax import actor_critic as ac
from rcjax.networks import GaussianActor, polyak, sample_tanh_gaussian
from rcjax.types import Batch

STEPS_PER_UPDATE = 1  # gradient steps performed by one call of `update`


@dataclass(frozen=True)
class SACConfig(ac.ActorCriticConfig):
    """Static (shape-defining) settings: ``hidden``, ``matmul_dtype``."""

    actor_type: ClassVar[type[GaussianActor]] = GaussianActor


@struct.dataclass
class SACParams(ac.ActorCriticParams):
    """Per-run hyper-parameters: ``gamma``, ``tau``, ``lr_actor``, ``lr_critic``, and
    the temperature's (float32 scalar leaves; vmappable)."""

    lr_alpha: float = 3e-4
    alpha_init: float = 1.0


@struct.dataclass
class SACState:
    actor_params: dict
    critic_params: dict
    target_critic_params: dict
    log_alpha: jax.Array
    actor_opt_state: optax.OptState
    critic_opt_state: optax.OptState
    alpha_opt_state: optax.OptState
    action_size: int = struct.field(pytree_node=False)  # the actor's; static, not a leaf


Config, Params = SACConfig, SACParams  # the names the trainer's Algorithm table reads


def steps_per_update(cfg: SACConfig) -> int:
    """Leading length of the batch `update` expects (always 1 for SAC)."""
    del cfg
    return STEPS_PER_UPDATE


def init(key: jax.Array, obs_size: int, action_size: int, cfg: SACConfig,
         hp: SACParams) -> SACState:
    """Fresh networks, target = online critic, ``log_alpha = log(alpha_init)``."""
    nets = ac.init_networks(key, obs_size, action_size, cfg, hp)
    log_alpha = jnp.log(jnp.asarray(hp.alpha_init, jnp.float32))
    return SACState(**nets, target_critic_params=nets["critic_params"], log_alpha=log_alpha,
                    alpha_opt_state=optax.adam(hp.lr_alpha).init(log_alpha))


def act(state: SACState, obs, key, cfg: SACConfig, hp: SACParams, *, step=None,
        deterministic: bool = False) -> jax.Array:
    """Action in [-1, 1]: a tanh-Gaussian sample, or ``tanh(mean)`` if deterministic."""
    del hp, step
    mean, log_std = ac.actor(cfg, state.action_size).apply(state.actor_params, obs)
    if deterministic:
        return jnp.tanh(mean)
    return sample_tanh_gaussian(mean, log_std, key)[0]


def critic_target(target_critic_params, actor_params, log_alpha, batch: Batch, key,
                  cfg: SACConfig, hp: SACParams, action_size: int) -> jax.Array:
    """Soft TD target ``y`` (stop-gradient), shape ``[B]``."""
    mean, log_std = ac.actor(cfg, action_size).apply(actor_params, batch.next_obs)
    next_action, next_log_prob = sample_tanh_gaussian(mean, log_std, key)
    next_q = ac.critic(cfg).apply(target_critic_params, batch.next_obs, next_action)
    next_v = jnp.min(next_q, axis=-1) - jnp.exp(log_alpha) * next_log_prob
    return ac.td_target(batch, hp.gamma, next_v)


def critic_loss(critic_params, target_critic_params, actor_params, log_alpha, batch: Batch,
                key, cfg: SACConfig, hp: SACParams, action_size: int):
    """``sum_i mean_b SmoothL1(Q_i(s, a) - y)``; aux: ``q_mean``."""
    y = critic_target(target_critic_params, actor_params, log_alpha, batch, key, cfg, hp,
                      action_size)
    return ac.twin_critic_loss(critic_params, batch, y, cfg)


def actor_loss(actor_params, critic_params, log_alpha, batch: Batch, key, cfg: SACConfig,
               action_size: int):
    """``mean(alpha log pi(a~|s) - min_i Q_i(s, a~))``.

    aux: ``log_prob`` (mean, for the alpha loss and the entropy metric) and
    ``fit`` = ``mean(-min_i Q_i(s, a~))``, the policy loss without the entropy term
    (the ``actor_fit`` switch criterion).
    """
    mean, log_std = ac.actor(cfg, action_size).apply(actor_params, batch.obs)
    action, log_prob = sample_tanh_gaussian(mean, log_std, key)
    min_q = jnp.min(ac.critic(cfg).apply(critic_params, batch.obs, action), axis=-1)
    alpha = jax.lax.stop_gradient(jnp.exp(log_alpha))
    loss = jnp.mean(alpha * log_prob - min_q)
    return loss, {"log_prob": jnp.mean(log_prob), "fit": jnp.mean(-min_q)}


def alpha_loss(log_alpha, log_prob, target_entropy):
    """``mean(-alpha * stop_grad(log_pi + H~))`` with ``alpha = exp(log_alpha)``."""
    return jnp.mean(-jnp.exp(log_alpha) * jax.lax.stop_gradient(log_prob + target_entropy))


def update(state: SACState, batch: Batch, key, cfg: SACConfig, hp: SACParams):
    """One gradient step: critic, then actor (on the new critic), then alpha, then Polyak.

    ``batch`` has a leading axis of length ``STEPS_PER_UPDATE`` (= 1): ``[1, B, ...]``.
    The critic target and the actor loss use the alpha from before this step.
    """
    if batch.reward.shape[0] != STEPS_PER_UPDATE:
        raise ValueError(f"SAC update expects a leading axis of {STEPS_PER_UPDATE}, "
                         f"got batch.reward.shape={batch.reward.shape}")
    batch = jax.tree.map(lambda x: x[0], batch)
    action_size = state.action_size
    k_critic, k_actor = jax.random.split(key)
    opt_a, opt_c = ac.optimisers(hp)

    (c_loss, c_aux), critic_params, critic_opt_state = ac.gradient_step(
        critic_loss, opt_c, state.critic_params, state.critic_opt_state,
        state.target_critic_params, state.actor_params, state.log_alpha, batch, k_critic,
        cfg, hp, action_size, has_aux=True)
    (a_loss, a_aux), actor_params, actor_opt_state = ac.gradient_step(
        actor_loss, opt_a, state.actor_params, state.actor_opt_state,
        critic_params, state.log_alpha, batch, k_actor, cfg, action_size, has_aux=True)
    _, log_alpha, alpha_opt_state = ac.gradient_step(
        alpha_loss, optax.adam(hp.lr_alpha), state.log_alpha, state.alpha_opt_state,
        a_aux["log_prob"], -float(action_size))

    new_state = state.replace(
        actor_params=actor_params,
        critic_params=critic_params,
        target_critic_params=polyak(state.target_critic_params, critic_params, hp.tau),
        log_alpha=log_alpha,
        actor_opt_state=actor_opt_state,
        critic_opt_state=critic_opt_state,
        alpha_opt_state=alpha_opt_state,
    )
    metrics = {
        "critic_loss": c_loss,
        "actor_loss": a_loss,
        "actor_fit_loss": a_aux["fit"],
        "q_mean": c_aux["q_mean"],
        "alpha": jnp.exp(state.log_alpha),
        "entropy": -a_aux["log_prob"],
    }
    return new_state, jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), metrics)
