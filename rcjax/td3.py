"""RC-TD3 update step (paper appendix "RL Algorithms", subsection RC-TD3).

Exploration ``a = clip(pi(s) + N(0, sigma), -1, 1)``; target smoothing
``a' = clip(pi_targ(s') + clip(N(0, sigma~), -c, c), -1, 1)``; twin critics trained
with Smooth-L1 to ``y = r_w + gamma (1 - terminated) min_i Q_targ_i(s', a')``;
actor loss ``-Q_1(s, pi(s))``, applied (with the Polyak update of both targets)
once every ``policy_delay`` critic steps.

One call of :func:`update` is one full delay cycle: ``policy_delay`` critic steps,
then one actor step and the target update. The critic, the Adam optimisers
(from the per-run learning rates in :class:`TD3Params`, vmappable) and the
critic loss are those of :mod:`rcjax.actor_critic`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax
import jax.numpy as jnp
import optax
from flax import struct

from rcjax import actor_critic as ac
from rcjax.networks import DeterministicActor, polyak
from rcjax.types import Batch


@dataclass(frozen=True)
class TD3Config(ac.ActorCriticConfig):
    """Static (shape-defining) settings: ``hidden``, ``matmul_dtype`` and the delay."""

    actor_type: ClassVar[type[DeterministicActor]] = DeterministicActor
    policy_delay: int = 2


@struct.dataclass
class TD3Params(ac.ActorCriticParams):
    """Per-run hyper-parameters: ``gamma``, ``tau``, ``lr_actor``, ``lr_critic``, and
    the exploration and target-smoothing noise (float32 scalar leaves; vmappable)."""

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
    action_size: int = struct.field(pytree_node=False)  # the actor's; static, not a leaf


Config, Params = TD3Config, TD3Params  # the names the trainer's Algorithm table reads


def steps_per_update(cfg: TD3Config) -> int:
    """Leading length of the batch `update` expects: one sub-batch per critic step."""
    return cfg.policy_delay


def init(key: jax.Array, obs_size: int, action_size: int, cfg: TD3Config,
         hp: TD3Params) -> TD3State:
    """Fresh networks; targets are copies of the online networks."""
    nets = ac.init_networks(key, obs_size, action_size, cfg, hp)
    return TD3State(**nets, target_actor_params=nets["actor_params"],
                    target_critic_params=nets["critic_params"])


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
    action = ac.actor(cfg, state.action_size).apply(state.actor_params, obs)
    if deterministic:
        return action
    noise = exploration_sigma(hp, step) * jax.random.normal(key, action.shape, action.dtype)
    return jnp.clip(action + noise, -1.0, 1.0)


def target_action(target_actor_params, next_obs, key, cfg: TD3Config, hp: TD3Params,
                  action_size: int) -> jax.Array:
    """Smoothed target action ``clip(pi_targ(s') + clip(sigma~ eps, -c, c), -1, 1)``,
    ``eps = jax.random.normal(key, a.shape)``."""
    action = ac.actor(cfg, action_size).apply(target_actor_params, next_obs)
    eps = jax.random.normal(key, action.shape, action.dtype)
    noise = jnp.clip(hp.target_noise * eps, -hp.noise_clip, hp.noise_clip)
    return jnp.clip(action + noise, -1.0, 1.0)


def critic_target(target_critic_params, target_actor_params, batch: Batch, key,
                  cfg: TD3Config, hp: TD3Params, action_size: int) -> jax.Array:
    """TD target ``y = r + gamma (1 - terminated) min_i Q_targ_i(s', a')`` (stop-gradient)."""
    next_action = target_action(target_actor_params, batch.next_obs, key, cfg, hp, action_size)
    next_q = jnp.min(ac.critic(cfg).apply(target_critic_params, batch.next_obs, next_action), -1)
    return ac.td_target(batch, hp.gamma, next_q)


def critic_loss(critic_params, target_critic_params, target_actor_params, batch: Batch, key,
                cfg: TD3Config, hp: TD3Params, action_size: int):
    """``sum_i mean_b SmoothL1(Q_i(s, a) - y)``; aux: ``q_mean``."""
    y = critic_target(target_critic_params, target_actor_params, batch, key, cfg, hp,
                      action_size)
    return ac.twin_critic_loss(critic_params, batch, y, cfg)


def actor_loss(actor_params, critic_params, batch: Batch, cfg: TD3Config, action_size: int):
    """``mean(-Q_1(s, pi(s)))`` (paper eq. td3_actor_loss)."""
    action = ac.actor(cfg, action_size).apply(actor_params, batch.obs)
    return jnp.mean(-ac.critic(cfg).apply(critic_params, batch.obs, action)[..., 0])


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
    action_size = state.action_size
    opt_a, opt_c = ac.optimisers(hp)

    def critic_step(carry, xs):
        params, opt_state = carry
        sub_batch, k = xs
        (loss, aux), params, opt_state = ac.gradient_step(
            critic_loss, opt_c, params, opt_state, state.target_critic_params,
            state.target_actor_params, sub_batch, k, cfg, hp, action_size, has_aux=True)
        return (params, opt_state), (loss, aux["q_mean"])

    keys = jax.random.split(key, cfg.policy_delay)
    (critic_params, critic_opt_state), (c_losses, q_means) = jax.lax.scan(
        critic_step, (state.critic_params, state.critic_opt_state), (batch, keys))

    last = jax.tree.map(lambda x: x[-1], batch)
    a_loss, actor_params, actor_opt_state = ac.gradient_step(
        actor_loss, opt_a, state.actor_params, state.actor_opt_state, critic_params, last, cfg,
        action_size)

    new_state = state.replace(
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
