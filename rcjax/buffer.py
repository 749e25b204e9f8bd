"""The flexible replay buffer (paper section "Reuse of past experience").

A fixed-capacity ring of ``(s, a, r_base, r_aux, r_outcome, s', terminated,
truncated)`` kept in the train state. Rewards are stored apart and mixed at
*sample* time with the current curriculum weight, so phase-0 data trains the
phase-1 critic. Inserting ``n`` rows and sampling ``B`` rows are scatters and
gathers of that many rows: O(n) and O(B), never O(capacity).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from rcjax.types import Batch


@struct.dataclass
class Transitions:
    """Rows of experience; every field has the same leading axis."""

    obs: jax.Array
    action: jax.Array
    r_base: jax.Array
    r_aux: jax.Array
    r_outcome: jax.Array
    next_obs: jax.Array
    terminated: jax.Array
    truncated: jax.Array


@struct.dataclass
class BufferState:
    data: Transitions  # [capacity, ...]
    position: jax.Array  # int32: next row to write
    size: jax.Array  # int32: valid rows, <= capacity

    @property
    def capacity(self) -> int:
        return self.data.obs.shape[0]


def init(capacity: int, obs_size: int, action_size: int) -> BufferState:
    def zeros(*shape):
        return jnp.zeros((capacity, *shape), jnp.float32)

    data = Transitions(
        obs=zeros(obs_size),
        action=zeros(action_size),
        r_base=zeros(),
        r_aux=zeros(),
        r_outcome=zeros(),
        next_obs=zeros(obs_size),
        terminated=zeros(),
        truncated=zeros(),
    )
    zero = jnp.zeros((), jnp.int32)
    return BufferState(data=data, position=zero, size=zero)


def insert(buffer: BufferState, rows: Transitions) -> BufferState:
    """Writes ``n`` rows at the ring position, wrapping around (n <= capacity)."""
    n = rows.obs.shape[0]
    capacity = buffer.capacity
    if n > capacity:
        raise ValueError(f"cannot insert {n} rows into a buffer of capacity {capacity}")
    index = (buffer.position + jnp.arange(n)) % capacity
    data = jax.tree.map(lambda store, new: store.at[index].set(new), buffer.data, rows)
    return BufferState(
        data=data,
        position=(buffer.position + n) % capacity,
        size=jnp.minimum(buffer.size + n, capacity),
    )


def clear(buffer: BufferState) -> BufferState:
    """Forgets every stored row (the ``reset_buffer`` ablation); O(1)."""
    zero = jnp.zeros((), jnp.int32)
    return buffer.replace(position=zero, size=zero)


def curriculum_reward(r_base, r_aux, r_outcome, w):
    """``r_w = r_outcome + (1 - w) r_base + w r_aux`` (paper eq. for ``r_w``).

    ``r_outcome`` is MobileRobot's goal reward, kept outside the curriculum.
    """
    return r_outcome + (1.0 - w) * r_base + w * r_aux


def sample(buffer: BufferState, key: jax.Array, shape: tuple[int, ...], w: jax.Array) -> Batch:
    """Uniformly samples rows of shape ``shape`` (e.g. ``(steps, batch)``) with
    ``r_w`` formed from the *current* weight ``w``."""
    index = jax.random.randint(key, shape, 0, jnp.maximum(buffer.size, 1))
    rows = jax.tree.map(lambda x: x[index], buffer.data)
    return Batch(
        obs=rows.obs,
        action=rows.action,
        reward=curriculum_reward(rows.r_base, rows.r_aux, rows.r_outcome, w),
        next_obs=rows.next_obs,
        terminated=rows.terminated,
    )
