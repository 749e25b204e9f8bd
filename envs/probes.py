"""Probe environments whose right answer is known in closed form.

After Andy Jones' debugging probes: each isolates one part of the learner so
that a wrong Q-value points at one bug. All have one observation dimension
and one action dimension and cost nothing to step.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs.core import Env, EnvState, action_effort, initial_state, next_state


class _Probe(Env):
    """One observation and one action dimension; an episode starts at ``first_obs``."""

    observation_size = 1
    action_size = 1
    first_obs = 0.0

    def reset(self, key: jax.Array) -> EnvState:
        del key
        return initial_state(data=(), obs=jnp.full(1, self.first_obs))

    def _next(self, state: EnvState, obs, r_base, action, terminated) -> EnvState:
        return next_state(state, (), obs, r_base, action_effort(action),
                          episode_length=self.episode_length, terminated=terminated)


class ConstantReward(_Probe):
    """Reward 1 every step. With ``terminal=True`` each episode is one step and
    ends in a terminal: Q = 1. With ``terminal=False`` it is truncated after
    ``episode_length`` steps and the learner must bootstrap: Q = 1 / (1 - gamma).
    """

    name = "probe-constant"

    def __init__(self, terminal: bool = True, episode_length: int = 1):
        self.terminal = terminal
        self.episode_length = episode_length

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        return self._next(state, jnp.zeros(1), 1.0, action, self.terminal)


class ActionReward(_Probe):
    """One-step episodes with ``r_base = a`` and ``r_aux = -|a|``: the critic must
    learn ``Q(s, a) = (1 - w) a - w |a|``, and the actor a = 1 for w < 0.5."""

    name = "probe-action"
    episode_length = 1
    first_obs = 1.0

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        return self._next(state, jnp.ones(1), action[0], action, True)


class TwoStep(_Probe):
    """Two steps (observation 0, then 1), reward 1 on the second only, then a
    terminal: Q(s=0) = gamma and Q(s=1) = 1 for every action."""

    name = "probe-two-step"
    episode_length = 2

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        second = state.t >= 1
        return self._next(state, jnp.ones(1), second.astype(jnp.float32), action, second)


class NaNReward(ActionReward):
    """``probe-action`` whose ``r_base`` is NaN: a learner that trains on it
    goes non-finite in its first update (the trainer must stop that run)."""

    name = "probe-nan-reward"

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        s = super().step(state, action)
        return s.replace(r_base=jnp.full_like(s.r_base, jnp.nan))
