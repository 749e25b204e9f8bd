"""RC-TD3 update step (paper appendix "RL Algorithms", subsection RC-TD3).

Exploration ``a = clip(pi(s) + N(0, sigma), -1, 1)``; target smoothing
``a' = clip(pi_targ(s') + clip(N(0, sigma~), -c, c), -1, 1)``; twin critics trained
with Smooth-L1 to ``y = r_w + gamma (1 - terminated) min_i Q_targ_i(s', a')``;
actor loss ``-Q_1(s, pi(s))``, applied (with the Polyak update of both targets)
once every ``policy_delay`` critic steps.

One call of :func:`update` is one full delay cycle: ``policy_delay`` critic steps,
then one actor step and the target update. The Adam optimisers are rebuilt from
the per-run learning rates in :class:`TD3Params` on every call (vmappable).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import optax
from flax import struct

from rcjax.networks import DeterministicActor, TwinCritic, compute_dtype, init_actor_critic, polyak
from rcjax.types import Batch


@dataclass(frozen=True)
class TD3Config:
    """Static (shape-defining) settings."""

    hidden: tuple[int, ...] = (256, 256)
    matmul_dtype: str = "float32"  # or "bfloat16": the layers' compute dtype (params float32)
    policy_delay: int = 2


@struct.dataclass
class TD3Params:
    """Per-run hyper-parameters (float32 scalar leaves; vmappable)."""

    gamma: float = 0.99
    tau: float = 0.995  # target <- tau * target + (1 - tau) * online (paper convention)
    lr_actor: float = 3e-4
    lr_critic: float = 3e-4
    expl_noise_start: float = 0.1
    expl_noise_end: float = 0.1
    expl_noise_steps: float = 0.0  # linear start -> end over these env steps; 0: constant
    target_noise: float = 0.2
    noise_clip: float = 0.5


@struct.dataclass
class TD3State:
    actor_params: dict
    target_actor_params: dict
    critic_params: dict
    target_critic_params: dict
    actor_opt_state: optax.OptState
    critic_opt_state: optax.OptState


def steps_per_update(cfg: TD3Config) -> int:
    """Leading length of the batch `update` expects: one sub-batch per critic step."""
    return cfg.policy_delay


def _actor(cfg: TD3Config, action_size: int) -> DeterministicActor:
    return DeterministicActor(cfg.hidden, action_size, compute_dtype(cfg.matmul_dtype))


def _critic(cfg: TD3Config) -> TwinCritic:
    return TwinCritic(cfg.hidden, compute_dtype(cfg.matmul_dtype))


def _optimisers(hp: TD3Params):
    return optax.adam(hp.lr_actor), optax.adam(hp.lr_critic)


def _action_size(actor_params) -> int:
    mlp = actor_params["params"]["MLP_0"]
    last = max(mlp, key=lambda name: int(name.split("_")[-1]))
    return mlp[last]["kernel"].shape[-1]


def init(
    key: jax.Array, obs_size: int, action_size: int, cfg: TD3Config, hp: TD3Params
) -> TD3State:
    """Fresh networks; targets are copies of the online networks."""
    actor_params, critic_params = init_actor_critic(
        key, obs_size, action_size, _actor(cfg, action_size), _critic(cfg))
    opt_a, opt_c = _optimisers(hp)
    return TD3State(
        actor_params=actor_params,
        target_actor_params=actor_params,
        critic_params=critic_params,
        target_critic_params=critic_params,
        actor_opt_state=opt_a.init(actor_params),
        critic_opt_state=opt_c.init(critic_params),
    )


def exploration_sigma(hp: TD3Params, step) -> jax.Array:
    """Exploration std: linear from ``expl_noise_start`` to ``expl_noise_end`` over
    the first ``expl_noise_steps`` env steps, then constant; ``start`` if steps is 0."""
    steps = jnp.asarray(hp.expl_noise_steps, jnp.float32)
    frac = jnp.clip(jnp.asarray(step, jnp.float32) / jnp.maximum(steps, 1.0), 0.0, 1.0)
    frac = jnp.where(steps > 0, frac, 0.0)
    return hp.expl_noise_start + frac * (hp.expl_noise_end - hp.expl_noise_start)


def act(state: TD3State, obs, key, cfg: TD3Config, hp: TD3Params, *, step,
        deterministic: bool = False) -> jax.Array:
    """``clip(pi(s) + N(0, sigma(step)), -1, 1)``, or ``pi(s)`` if deterministic."""
    action = _actor(cfg, _action_size(state.actor_params)).apply(state.actor_params, obs)
    if deterministic:
        return action
    noise = exploration_sigma(hp, step) * jax.random.normal(key, action.shape, action.dtype)
    return jnp.clip(action + noise, -1.0, 1.0)


def target_action(target_actor_params, next_obs, key, cfg: TD3Config, hp: TD3Params,
                  action_size: int) -> jax.Array:
    """Smoothed target action ``clip(pi_targ(s') + clip(sigma~ eps, -c, c), -1, 1)``,
    ``eps = jax.random.normal(key, a.shape)``."""
    action = _actor(cfg, action_size).apply(target_actor_params, next_obs)
    eps = jax.random.normal(key, action.shape, action.dtype)
    noise = jnp.clip(hp.target_noise * eps, -hp.noise_clip, hp.noise_clip)
    return jnp.clip(action + noise, -1.0, 1.0)


def critic_target(target_critic_params, target_actor_params, batch: Batch, key,
                  cfg: TD3Config, hp: TD3Params, action_size: int) -> jax.Array:
    """TD target ``y = r + gamma (1 - terminated) min_i Q_targ_i(s', a')`` (stop-gradient)."""
    next_action = target_action(target_actor_params, batch.next_obs, key, cfg, hp, action_size)
    next_q = jnp.min(_critic(cfg).apply(target_critic_params, batch.next_obs, next_action), -1)
    y = batch.reward + hp.gamma * (1.0 - batch.terminated) * next_q
    return jax.lax.stop_gradient(y)


def critic_loss(critic_params, target_critic_params, target_actor_params, batch: Batch, key,
                cfg: TD3Config, hp: TD3Params, action_size: int):
    """``sum_i mean_b SmoothL1(Q_i(s, a) - y)``; aux: ``q_mean``."""
    y = critic_target(target_critic_params, target_actor_params, batch, key, cfg, hp,
                      action_size)
    q = _critic(cfg).apply(critic_params, batch.obs, batch.action)
    per_critic = jnp.mean(optax.huber_loss(q, y[..., None], delta=1.0), axis=0)
    return jnp.sum(per_critic), {"q_mean": jnp.mean(q)}


def actor_loss(actor_params, critic_params, batch: Batch, cfg: TD3Config, action_size: int):
    """``mean(-Q_1(s, pi(s)))`` (paper eq. td3_actor_loss)."""
    action = _actor(cfg, action_size).apply(actor_params, batch.obs)
    return jnp.mean(-_critic(cfg).apply(critic_params, batch.obs, action)[..., 0])


def update(state: TD3State, batch: Batch, key, cfg: TD3Config, hp: TD3Params):
    """One delay cycle on ``batch`` of shape ``[policy_delay, B, ...]``.

    ``policy_delay`` critic steps (sub-batch ``k`` for step ``k``, targets fixed),
    then one actor step on the last sub-batch against the updated critic, then
    the Polyak update of the actor and critic targets. Metrics: critic loss and
    ``q_mean`` averaged over the critic steps; ``actor_fit_loss = actor_loss``.
    """
    if batch.reward.shape[0] != cfg.policy_delay:
        raise ValueError(f"TD3 update expects a leading axis of {cfg.policy_delay}, "
                         f"got batch.reward.shape={batch.reward.shape}")
    action_size = batch.action.shape[-1]
    opt_a, opt_c = _optimisers(hp)

    def critic_step(carry, xs):
        params, opt_state = carry
        sub_batch, k = xs
        (loss, aux), grads = jax.value_and_grad(critic_loss, has_aux=True)(
            params, state.target_critic_params, state.target_actor_params, sub_batch, k,
            cfg, hp, action_size)
        updates, opt_state = opt_c.update(grads, opt_state)
        return (optax.apply_updates(params, updates), opt_state), (loss, aux["q_mean"])

    keys = jax.random.split(key, cfg.policy_delay)
    (critic_params, critic_opt_state), (c_losses, q_means) = jax.lax.scan(
        critic_step, (state.critic_params, state.critic_opt_state), (batch, keys))

    last = jax.tree.map(lambda x: x[-1], batch)
    a_loss, a_grads = jax.value_and_grad(actor_loss)(
        state.actor_params, critic_params, last, cfg, action_size)
    a_updates, actor_opt_state = opt_a.update(a_grads, state.actor_opt_state)
    actor_params = optax.apply_updates(state.actor_params, a_updates)

    new_state = TD3State(
        actor_params=actor_params,
        target_actor_params=polyak(state.target_actor_params, actor_params, hp.tau),
        critic_params=critic_params,
        target_critic_params=polyak(state.target_critic_params, critic_params, hp.tau),
        actor_opt_state=actor_opt_state,
        critic_opt_state=critic_opt_state,
    )
    metrics = {
        "critic_loss": jnp.mean(c_losses),
        "actor_loss": a_loss,
        "actor_fit_loss": a_loss,
        "q_mean": jnp.mean(q_means),
    }
    return new_state, jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), metrics)
