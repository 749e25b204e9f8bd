"""The environment contract (SPEC section 3).

Every environment subclasses :class:`Env` and has static attributes
(``name``, ``observation_size``, ``action_size``, ``episode_length``) and
three pure, jittable, vmappable functions::

    reset(key) -> EnvState
    prepare(state) -> EnvState  # before every step; Env's own returns the state as it is
    step(state, action) -> EnvState

Actions live in ``[-1, 1]^action_size``. ``step`` sets ``truncated`` when the
episode's step counter reaches ``episode_length`` (a time limit, which the
learner bootstraps through) and ``terminated`` for true terminal states.
Auto-reset is the trainer's job (``rcjax/trainer.py``, ``_collect``), not
the environment's.
"""

from __future__ import annotations

from typing import Any, Protocol

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class EnvState:
    """One environment's state after a reset or a step.

    ``data`` holds whatever the environment needs to step on (an ``mjx.Data``,
    a map and a robot pose, ...). The reward fields describe the transition
    that *led* to this state (zero after a reset). ``info`` is a dict whose
    keys are fixed per environment (``success`` where the task defines one;
    ``terms``, a dict of the reward's named parts, where the env has more
    than ``r_base`` and ``r_aux`` to show: the trainer logs each part's
    per-step mean as ``term_<name>``).
    """

    data: Any
    obs: jax.Array
    r_base: jax.Array
    r_aux: jax.Array
    r_outcome: jax.Array
    terminated: jax.Array  # float32 in {0, 1}: stop bootstrapping
    truncated: jax.Array  # float32 in {0, 1}: time limit, keep bootstrapping
    t: jax.Array  # int32: steps taken in this episode
    info: dict = struct.field(default_factory=dict)


class Env(Protocol):
    name: str
    observation_size: int
    action_size: int
    episode_length: int

    def reset(self, key: jax.Array) -> EnvState: ...

    def prepare(self, state: EnvState) -> EnvState:
        """The state ready to act on, called before every ``step``: this one as
        it is. An env whose states need work first overrides it (the ManiSkill
        tasks reset their host envs lazily here, ``envs/maniskill/tasks.py``)."""
        return state

    def step(self, state: EnvState, action: jax.Array) -> EnvState: ...


def initial_state(data: Any, obs: jax.Array, info: dict | None = None) -> EnvState:
    """An ``EnvState`` right after a reset: zero rewards, flags cleared, t = 0."""
    zero = jnp.zeros((), jnp.float32)
    return EnvState(
        data=data,
        obs=obs.astype(jnp.float32),
        r_base=zero,
        r_aux=zero,
        r_outcome=zero,
        terminated=zero,
        truncated=zero,
        t=jnp.zeros((), jnp.int32),
        info={} if info is None else info,
    )


def next_state(
    state: EnvState,
    data: Any,
    obs: jax.Array,
    r_base: jax.Array,
    r_aux: jax.Array,
    *,
    episode_length: int,
    r_outcome: jax.Array | float = 0.0,
    terminated: jax.Array | bool = False,
    info: dict | None = None,
) -> EnvState:
    """The ``EnvState`` after one step, with the time-limit flag set from ``t``."""
    t = state.t + 1
    terminated = jnp.asarray(terminated, jnp.float32)
    truncated = jnp.where(terminated > 0, 0.0, (t >= episode_length).astype(jnp.float32))
    return EnvState(
        data=data,
        obs=obs.astype(jnp.float32),
        r_base=jnp.asarray(r_base, jnp.float32),
        r_aux=jnp.asarray(r_aux, jnp.float32),
        r_outcome=jnp.asarray(r_outcome, jnp.float32),
        terminated=terminated,
        truncated=truncated,
        t=t,
        info=state.info if info is None else info,
    )


def action_effort(action: jax.Array) -> jax.Array:
    """``r_aux = -sum_i |a_i|`` (paper, appendix "DM Control Suite")."""
    return -jnp.sum(jnp.abs(action), axis=-1)
