"""Probe environments whose right answer is known in closed form.

After Andy Jones' debugging probes: each isolates one part of the learner so
that a wrong Q-value points at one bug. All have one observation dimension
and one action dimension and cost nothing to step.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs.core import Env, EnvState, action_effort, initial_state, next_state


class ConstantReward(Env):
    """Reward 1 every step. With ``terminal=True`` each episode is one step and
    ends in a terminal: Q = 1. With ``terminal=False`` it is truncated after
    ``episode_length`` steps and the learner must bootstrap: Q = 1 / (1 - gamma).
    """

    name = "probe-constant"
    observation_size = 1
    action_size = 1

    def __init__(self, terminal: bool = True, episode_length: int = 1):
        self.terminal = terminal
        self.episode_length = episode_length

    def reset(self, key: jax.Array) -> EnvState:
        del key
        return initial_state(data=(), obs=jnp.zeros(1))

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        return next_state(
            state, (), jnp.zeros(1), 1.0, action_effort(action),
            episode_length=self.episode_length, terminated=self.terminal,
        )


class ActionReward(Env):
    """One-step episodes with ``r_base = a`` and ``r_aux = -|a|``: the critic must
    learn ``Q(s, a) = (1 - w) a - w |a|``, and the actor a = 1 for w < 0.5."""

    name = "probe-action"
    observation_size = 1
    action_size = 1
    episode_length = 1

    def reset(self, key: jax.Array) -> EnvState:
        del key
        return initial_state(data=(), obs=jnp.ones(1))

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        return next_state(
            state, (), jnp.ones(1), action[0], action_effort(action),
            episode_length=self.episode_length, terminated=True,
        )


class TwoStep(Env):
    """Two steps (observation 0, then 1), reward 1 on the second only, then a
    terminal: Q(s=0) = gamma and Q(s=1) = 1 for every action."""

    name = "probe-two-step"
    observation_size = 1
    action_size = 1
    episode_length = 2

    def reset(self, key: jax.Array) -> EnvState:
        del key
        return initial_state(data=(), obs=jnp.zeros(1))

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        second = state.t >= 1
        return next_state(
            state, (), jnp.ones(1), second.astype(jnp.float32), action_effort(action),
            episode_length=self.episode_length, terminated=second,
        )


class NaNReward(ActionReward):
    """``probe-action`` whose ``r_base`` is NaN: a learner that trains on it
    goes non-finite in its first update (the trainer must stop that run)."""

    name = "probe-nan-reward"

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        s = super().step(state, action)
        return s.replace(r_base=jnp.full_like(s.r_base, jnp.nan))
