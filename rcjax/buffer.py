"""The flexible replay buffer (paper section "Reuse of past experience").

A fixed-capacity ring of transitions ``(s, a, r_base, r_aux, r_outcome, s',
terminated)`` kept in the train state. Rewards are stored apart and mixed at
*sample* time with the current curriculum weight, so phase-0 data trains the
phase-1 critic. Inserting ``n`` rows and sampling ``B`` rows are scatters and
gathers of that many rows: O(n) and O(B), never O(capacity).

Each observation is stored once (issue 6: 64 mobile-robot runs of 1M rows
must fit one 80 GB card, and ``s'`` doubled the bytes of a row). Rows arrive
in time order, so ``s'`` of ring row ``i`` is ``s`` of row ``i + 1`` unless
the episode ended at ``i``. ``obs`` therefore holds, exactly (no lossy dtype):

* rows ``[0, capacity)``: ``s`` of each ring row;
* rows ``[capacity, capacity + side)``: a side ring with ``s'`` of the rows
  where it is not the next row's ``s`` and that did not terminate (a
  *break*): time limits (the learner bootstraps from that ``s'``), or an env
  restarted between two inserts (a host env found stale after a resume). A
  side slot is reused only after its ring row has been overwritten (see
  :func:`side_capacity`), so ``s'`` is exact for every stream;
* the last row: ``s'`` of the newest row, whose successor is not written yet.

Each ring row keeps ``next_row``, where its ``s'`` is in ``obs``. Rows that
ended in a *termination* point at their ring successor (the next episode's
first ``s``): not their true ``s'``, but any finite value will do, since the
target multiplies it by ``1 - terminated = 0`` exactly.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import struct

from rcjax import curriculum
from rcjax.types import Batch


@struct.dataclass
class Transitions:
    """Rows of experience to insert; every field has the same leading axis.

    In an auto-reset rollout ``next_obs[k]`` is ``obs[k + 1]`` (or, for the
    last row, the next insert's first ``obs``) unless row ``k`` ended an
    episode: the buffer keeps ``next_obs`` only where it is not.
    """

    obs: jax.Array
    action: jax.Array
    r_base: jax.Array
    r_aux: jax.Array
    r_outcome: jax.Array
    next_obs: jax.Array
    terminated: jax.Array
    truncated: jax.Array


@struct.dataclass
class Stored:
    """Per ring row, everything but the observations; ``[capacity, ...]``."""

    action: jax.Array
    r_base: jax.Array
    r_aux: jax.Array
    r_outcome: jax.Array
    terminated: jax.Array  # bool; handed to the learner as float32 0/1
    next_row: jax.Array  # int32: the row of ``obs`` that holds s' (>= capacity: a side slot)


@struct.dataclass
class BufferState:
    obs: jax.Array  # [capacity + side + 1, obs_size], layout in the module docstring
    data: Stored
    position: jax.Array  # int32: next ring row to write
    size: jax.Array  # int32: valid rows, <= capacity
    side_position: jax.Array  # int32: next side slot to write, in [0, side)
    min_insert: int = struct.field(pytree_node=False, default=1)  # fewest rows per insert

    @property
    def capacity(self) -> int:
        return self.data.next_row.shape[0]

    @property
    def side(self) -> int:
        return self.obs.shape[0] - self.capacity - 1


def side_capacity(capacity: int, episode_length: int, min_insert: int) -> int:
    """Side slots: more than the breaks that ``capacity`` consecutive rows can hold.

    Slots go to breaks in row order, so a slot is reused ``side`` breaks after
    its row's; that row is overwritten ``capacity`` rows later. Within any
    ``capacity - 1`` consecutive rows there are at most ``(capacity - 1) //
    episode_length + 1`` time limits (an episode is truncated only at
    ``t = episode_length``, ``envs.core``) and at most ``(capacity - 1) //
    min_insert + 1`` restarts (a restart can only break the link between two
    inserts, which hold ``min_insert`` rows or more). Fewer breaks than
    ``side`` there: no live slot is ever reused.
    """
    episode_length, min_insert = max(int(episode_length), 1), max(int(min_insert), 1)
    return (capacity - 1) // episode_length + (capacity - 1) // min_insert + 3


def init(capacity: int, obs_size: int, action_size: int, episode_length: int, *,
         min_insert: int) -> BufferState:
    """An empty buffer for inserts of at least ``min_insert`` rows (the
    trainer inserts ``chunk_steps`` rows at a time)."""
    def zeros(*shape, dtype=jnp.float32):
        return jnp.zeros((capacity, *shape), dtype)

    side = side_capacity(capacity, episode_length, min_insert)
    data = Stored(
        action=zeros(action_size),
        r_base=zeros(),
        r_aux=zeros(),
        r_outcome=zeros(),
        terminated=zeros(dtype=jnp.bool_),
        # Successor pointers from the start: never-written rows are never
        # sampled, but every pointer stays in bounds.
        next_row=(jnp.arange(capacity, dtype=jnp.int32) + 1) % capacity,
    )
    zero = jnp.zeros((), jnp.int32)
    return BufferState(
        obs=jnp.zeros((capacity + side + 1, obs_size), jnp.float32),
        data=data, position=zero, size=zero, side_position=zero, min_insert=int(min_insert),
    )


def _differ(a: jax.Array, b: jax.Array) -> jax.Array:
    """Whether two observations differ in any bit (so -0.0 != 0.0, NaN == NaN)."""
    bits = jax.lax.bitcast_convert_type
    return jnp.any(bits(a, jnp.uint32) != bits(b, jnp.uint32), axis=-1)


def insert(buffer: BufferState, rows: Transitions) -> BufferState:
    """Writes ``n`` time-ordered rows at the ring position, wrapping around
    (n <= capacity); every write is a scatter of O(n) rows.

    A row keeps its own ``s'`` (in a side slot) only where that is not the
    next row's ``s`` and the row did not terminate: at a time limit, or where
    the env restarted mid-episode (a host env found stale after a resume).
    ``rows.truncated`` is therefore not needed, and ``s'`` is exact for any
    stream of inserts of ``min_insert`` rows or more (see ``side_capacity``).
    """
    n = rows.obs.shape[0]
    capacity, side = buffer.capacity, buffer.side
    if n > capacity:
        raise ValueError(f"cannot insert {n} rows into a buffer of capacity {capacity}")
    if n < buffer.min_insert:
        raise ValueError(f"cannot insert {n} rows into a buffer made for inserts of at least "
                         f"{buffer.min_insert} (its side ring is sized for that)")
    k = jnp.arange(n, dtype=jnp.int32)
    index = (buffer.position + k) % capacity
    terminated = rows.terminated > 0
    drop = buffer.obs.shape[0]  # an out-of-bounds row: the scatter skips it
    last = capacity + side  # the newest row's s'

    # The previous newest row's successor is this chunk's first row: only now
    # can its s' be checked. If it breaks, it takes the first free side slot.
    prev = (buffer.position - 1) % capacity
    prev_break = ((buffer.size > 0) & ~buffer.data.terminated[prev[None]][0]
                  & _differ(buffer.obs[last], rows.obs[0]))
    first = buffer.side_position + prev_break.astype(jnp.int32)

    successor = rows.obs[jnp.minimum(k + 1, n - 1)]
    breaks = ~terminated & (k < n - 1) & _differ(rows.next_obs, successor)
    # The j-th break of this chunk takes the j-th free side slot. A ring turn
    # holds fewer breaks than side slots (side_capacity): no live slot is reused.
    slot = capacity + (first + jnp.cumsum(breaks, dtype=jnp.int32) - 1) % side
    next_row = jnp.where(breaks, slot, (index + 1) % capacity)
    prev_slot = capacity + buffer.side_position % side

    obs = buffer.obs.at[jnp.where(prev_break, prev_slot, drop)].set(buffer.obs[last], mode="drop")
    obs = obs.at[index].set(rows.obs)
    obs = obs.at[jnp.where(breaks, slot, drop)].set(rows.next_obs, mode="drop")
    # The newest row's successor is not written yet: keep its s' apart.
    obs = obs.at[last].set(jax.lax.index_in_dim(rows.next_obs, n - 1, keepdims=False))

    data = buffer.data.replace(next_row=buffer.data.next_row.at[
        jnp.where(prev_break, prev, capacity)].set(prev_slot, mode="drop"))
    new = Stored(
        action=rows.action, r_base=rows.r_base, r_aux=rows.r_aux, r_outcome=rows.r_outcome,
        terminated=terminated, next_row=next_row,
    )
    data = jax.tree.map(lambda store, x: store.at[index].set(x.astype(store.dtype)), data, new)
    return buffer.replace(
        obs=obs,
        data=data,
        position=(buffer.position + n) % capacity,
        size=jnp.minimum(buffer.size + n, capacity),
        side_position=(first + breaks.sum(dtype=jnp.int32)) % side,
    )


def clear(buffer: BufferState) -> BufferState:
    """Forgets every stored row (the ``reset_buffer`` ablation); O(1)."""
    zero = jnp.zeros((), jnp.int32)
    return buffer.replace(position=zero, size=zero)


def gather(buffer: BufferState, index: jax.Array, w: jax.Array) -> Batch:
    """The rows at ring ``index`` (any shape) with ``r_w`` at weight ``w``: O(index.size)."""
    rows = jax.tree.map(lambda x: x[index], buffer.data)
    # The newest row's successor slot holds the oldest row (or nothing yet).
    newest = (buffer.position - 1) % buffer.capacity
    next_row = jnp.where(index == newest, buffer.capacity + buffer.side, rows.next_row)
    return Batch(
        obs=buffer.obs[index],
        action=rows.action,
        reward=curriculum.reward(rows.r_base, rows.r_aux, rows.r_outcome, w),
        next_obs=buffer.obs[next_row],
        terminated=rows.terminated.astype(jnp.float32),
    )


def sample(buffer: BufferState, key: jax.Array, shape: tuple[int, ...], w: jax.Array) -> Batch:
    """Uniformly samples rows of shape ``shape`` (e.g. ``(steps, batch)``) with
    ``r_w`` formed from the *current* weight ``w``."""
    index = jax.random.randint(key, shape, 0, jnp.maximum(buffer.size, 1))
    return gather(buffer, index, w)


def bytes_per_row(buffer) -> float:
    """Bytes of one run's buffer per stored transition (all leaves / capacity).

    Takes a ``BufferState`` or its ``jax.eval_shape``, so the figure for a
    large buffer costs no memory.
    """
    leaves = jax.tree.leaves(buffer)
    total = sum(math.prod(x.shape) * jnp.dtype(x.dtype).itemsize for x in leaves)
    return total / buffer.capacity
