"""RC-SAC update step (paper appendix "RL Algorithms", subsection RC-SAC).

Twin critics trained with Smooth-L1 to
``y = r_w + gamma (1 - terminated) [min_i Q_targ_i(s', a') - alpha log pi(a'|s')]``,
``a' ~ pi(.|s')`` freshly sampled; actor loss
``alpha log pi(a~|s) - min_i Q_i(s, a~)`` with reparameterised ``a~``;
entropy-constrained temperature ``L(alpha) = E[-alpha log pi - alpha H~]``,
``H~ = -dim(A)``, ``alpha_init = 1``.

Hyper-parameters in :class:`SACParams` are pytree leaves (one value per run
under ``jax.vmap``); the Adam optimisers are rebuilt from them on every call,
which is free because Adam's state does not depend on the learning rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import optax
from flax import struct

from rcjax.networks import (
    GaussianActor,
    TwinCritic,
    compute_dtype,
    init_actor_critic,
    polyak,
    sample_tanh_gaussian,
)
from rcjax.types import Batch

STEPS_PER_UPDATE = 1  # gradient steps performed by one call of `update`


@dataclass(frozen=True)
class SACConfig:
    """Static (shape-defining) settings."""

    hidden: tuple[int, ...] = (256, 256)
    matmul_dtype: str = "float32"  # or "bfloat16": the layers' compute dtype (params float32)


@struct.dataclass
class SACParams:
    """Per-run hyper-parameters (float32 scalar leaves; vmappable)."""

    gamma: float = 0.99
    tau: float = 0.995  # target <- tau * target + (1 - tau) * online (paper convention)
    lr_actor: float = 3e-4
    lr_critic: float = 3e-4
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


def steps_per_update(cfg: SACConfig) -> int:
    """Leading length of the batch `update` expects (always 1 for SAC)."""
    del cfg
    return STEPS_PER_UPDATE


def _actor(cfg: SACConfig, action_size: int) -> GaussianActor:
    return GaussianActor(cfg.hidden, action_size, compute_dtype(cfg.matmul_dtype))


def _critic(cfg: SACConfig) -> TwinCritic:
    return TwinCritic(cfg.hidden, compute_dtype(cfg.matmul_dtype))


def _optimisers(hp: SACParams):
    return optax.adam(hp.lr_actor), optax.adam(hp.lr_critic), optax.adam(hp.lr_alpha)


def init(
    key: jax.Array, obs_size: int, action_size: int, cfg: SACConfig, hp: SACParams
) -> SACState:
    """Fresh networks, target = online critic, ``log_alpha = log(alpha_init)``."""
    actor_params, critic_params = init_actor_critic(
        key, obs_size, action_size, _actor(cfg, action_size), _critic(cfg))
    log_alpha = jnp.log(jnp.asarray(hp.alpha_init, jnp.float32))
    opt_a, opt_c, opt_t = _optimisers(hp)
    return SACState(
        actor_params=actor_params,
        critic_params=critic_params,
        target_critic_params=critic_params,
        log_alpha=log_alpha,
        actor_opt_state=opt_a.init(actor_params),
        critic_opt_state=opt_c.init(critic_params),
        alpha_opt_state=opt_t.init(log_alpha),
    )


def act(state: SACState, obs, key, cfg: SACConfig, hp: SACParams, *, step=None,
        deterministic: bool = False) -> jax.Array:
    """Action in [-1, 1]: a tanh-Gaussian sample, or ``tanh(mean)`` if deterministic."""
    del hp, step
    action_size = _action_size(state)
    mean, log_std = _actor(cfg, action_size).apply(state.actor_params, obs)
    if deterministic:
        return jnp.tanh(mean)
    return sample_tanh_gaussian(mean, log_std, key)[0]


def _action_size(state: SACState) -> int:
    mlp = state.actor_params["params"]["MLP_0"]
    last = max(mlp, key=lambda name: int(name.split("_")[-1]))
    return mlp[last]["kernel"].shape[-1] // 2


def critic_target(target_critic_params, actor_params, log_alpha, batch: Batch, key,
                  cfg: SACConfig, hp: SACParams, action_size: int) -> jax.Array:
    """Soft TD target ``y`` (stop-gradient), shape ``[B]``."""
    mean, log_std = _actor(cfg, action_size).apply(actor_params, batch.next_obs)
    next_action, next_log_prob = sample_tanh_gaussian(mean, log_std, key)
    next_q = _critic(cfg).apply(target_critic_params, batch.next_obs, next_action)
    next_v = jnp.min(next_q, axis=-1) - jnp.exp(log_alpha) * next_log_prob
    y = batch.reward + hp.gamma * (1.0 - batch.terminated) * next_v
    return jax.lax.stop_gradient(y)


def critic_loss(critic_params, target_critic_params, actor_params, log_alpha, batch: Batch,
                key, cfg: SACConfig, hp: SACParams, action_size: int):
    """``sum_i mean_b SmoothL1(Q_i(s, a) - y)``; aux: ``q_mean``."""
    y = critic_target(target_critic_params, actor_params, log_alpha, batch, key, cfg, hp,
                      action_size)
    q = _critic(cfg).apply(critic_params, batch.obs, batch.action)
    per_critic = jnp.mean(optax.huber_loss(q, y[..., None], delta=1.0), axis=0)
    return jnp.sum(per_critic), {"q_mean": jnp.mean(q)}


def actor_loss(actor_params, critic_params, log_alpha, batch: Batch, key, cfg: SACConfig,
               action_size: int):
    """``mean(alpha log pi(a~|s) - min_i Q_i(s, a~))``.

    aux: ``log_prob`` (mean, for the alpha loss and the entropy metric) and
    ``fit`` = ``mean(-min_i Q_i(s, a~))``, the policy loss without the entropy term
    (the ``actor_fit`` switch criterion).
    """
    mean, log_std = _actor(cfg, action_size).apply(actor_params, batch.obs)
    action, log_prob = sample_tanh_gaussian(mean, log_std, key)
    min_q = jnp.min(_critic(cfg).apply(critic_params, batch.obs, action), axis=-1)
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
    action_size = batch.action.shape[-1]
    k_critic, k_actor = jax.random.split(key)
    opt_a, opt_c, opt_t = _optimisers(hp)

    (c_loss, c_aux), c_grads = jax.value_and_grad(critic_loss, has_aux=True)(
        state.critic_params, state.target_critic_params, state.actor_params, state.log_alpha,
        batch, k_critic, cfg, hp, action_size)
    c_updates, critic_opt_state = opt_c.update(c_grads, state.critic_opt_state)
    critic_params = optax.apply_updates(state.critic_params, c_updates)

    (a_loss, a_aux), a_grads = jax.value_and_grad(actor_loss, has_aux=True)(
        state.actor_params, critic_params, state.log_alpha, batch, k_actor, cfg, action_size)
    a_updates, actor_opt_state = opt_a.update(a_grads, state.actor_opt_state)
    actor_params = optax.apply_updates(state.actor_params, a_updates)

    t_grad = jax.grad(alpha_loss)(state.log_alpha, a_aux["log_prob"], -float(action_size))
    t_updates, alpha_opt_state = opt_t.update(t_grad, state.alpha_opt_state)
    log_alpha = optax.apply_updates(state.log_alpha, t_updates)

    new_state = SACState(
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
