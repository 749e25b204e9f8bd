"""The flexible replay buffer: ring semantics, r_w formed at sample time, and
each observation stored once (issue 6) with nothing else changed: a naive
buffer that stores s and s' per row is the oracle."""

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.core import Env, initial_state, next_state
from rcjax import buffer as rb
from rcjax import curriculum, sac, td3, trainer
from rcjax.config import resolve
from rcjax.defaults import flat_defaults
from rcjax.types import Batch

EPISODE = 7  # rows() truncates at most once per 7 steps


def rows(start, n, obs_size=3, action_size=2):
    """Row i has s = i; s' = i + 1 unless it terminated (s' = i + 0.25, which
    the buffer need not keep) or was truncated (s' = i + 0.5, then a reset)."""
    i = jnp.arange(start, start + n, dtype=jnp.float32)
    terminated = i % 5 == 0
    truncated = (i % EPISODE == 0) & ~terminated
    next_obs = jnp.where(terminated, i + 0.25, jnp.where(truncated, i + 0.5, i + 1))
    return rb.Transitions(
        obs=jnp.tile(i[:, None], (1, obs_size)),
        action=jnp.tile(-i[:, None], (1, action_size)),
        r_base=i,
        r_aux=-2.0 * i,
        r_outcome=jnp.where(i % 3 == 0, 10.0, 0.0),
        next_obs=jnp.tile(next_obs[:, None], (1, obs_size)),
        terminated=terminated.astype(jnp.float32),
        truncated=truncated.astype(jnp.float32),
    )


def test_insert_wraps_around_and_keeps_the_newest_rows():
    buf = rb.init(10, 3, 2, EPISODE, min_insert=1)
    buf = rb.insert(buf, rows(0, 7))
    assert int(buf.size) == 7 and int(buf.position) == 7
    buf = rb.insert(buf, rows(7, 6))  # rows 7..12; 10, 11, 12 overwrite 0, 1, 2
    assert int(buf.size) == 10 and int(buf.position) == 3
    np.testing.assert_array_equal(buf.data.r_base, [10, 11, 12, 3, 4, 5, 6, 7, 8, 9])
    np.testing.assert_array_equal(buf.obs[:10, 0], buf.data.r_base)


def test_insert_is_a_scatter_of_the_new_rows_only():
    # O(n), not O(capacity): the jaxpr has no op over the capacity axis other
    # than the scatter into it (no concatenate / roll / full copy).
    buf = rb.init(1000, 3, 2, EPISODE, min_insert=1)
    jaxpr = jax.make_jaxpr(rb.insert)(buf, rows(0, 4))
    prims = {e.primitive.name for e in jaxpr.jaxpr.eqns}
    assert "scatter" in prims
    assert not prims & {"concatenate", "dynamic_slice", "pad", "rev"}


@pytest.mark.parametrize("w", [0.0, 0.25, 0.5, 0.9])
def test_sampled_rows_form_r_w_with_the_current_w(w):
    buf = rb.insert(rb.init(64, 3, 2, EPISODE, min_insert=1), rows(0, 40))
    batch = rb.sample(buf, jax.random.PRNGKey(1), (3, 16), jnp.float32(w))
    chex.assert_shape(batch.obs, (3, 16, 3))
    chex.assert_shape(batch.reward, (3, 16))
    assert batch.terminated.dtype == jnp.float32
    i = np.asarray(batch.obs[..., 0])  # the row index the sample came from
    assert float(i.max()) < 40  # only valid rows
    r_outcome = np.where(i % 3 == 0, 10.0, 0.0)
    expected = r_outcome + (1 - w) * i + w * (-2.0 * i)
    np.testing.assert_allclose(batch.reward, expected, rtol=1e-6, atol=1e-5)
    terminated = i % 5 == 0
    truncated = (i % EPISODE == 0) & ~terminated
    np.testing.assert_array_equal(batch.terminated, terminated)
    next_obs = np.asarray(batch.next_obs[..., 0])
    np.testing.assert_array_equal(next_obs[truncated], i[truncated] + 0.5)
    live = ~terminated & ~truncated
    np.testing.assert_array_equal(next_obs[live], i[live] + 1)
    assert truncated.any() and live.any()
    np.testing.assert_array_equal(batch.action[..., 0], -i)


def test_the_same_stored_rows_serve_both_phases():
    buf = rb.insert(rb.init(64, 3, 2, EPISODE, min_insert=1), rows(0, 40))
    key = jax.random.PRNGKey(3)
    b0 = rb.sample(buf, key, (8,), jnp.float32(0.0))
    b1 = rb.sample(buf, key, (8,), jnp.float32(0.5))
    np.testing.assert_array_equal(b0.obs, b1.obs)
    np.testing.assert_allclose(b1.reward - b0.reward, 0.5 * (-2 * b0.obs[:, 0] - b0.obs[:, 0]),
                               rtol=1e-6, atol=1e-5)


def test_clear_empties_the_buffer():
    buf = rb.clear(rb.insert(rb.init(16, 3, 2, EPISODE, min_insert=1), rows(0, 12)))
    assert int(buf.size) == 0 and int(buf.position) == 0
    buf = rb.insert(buf, rows(100, 2))
    batch = rb.sample(buf, jax.random.PRNGKey(0), (50,), jnp.float32(0.0))
    assert set(np.asarray(batch.obs[:, 0]).tolist()) <= {100.0, 101.0}


def test_insert_rejects_more_rows_than_capacity():
    with pytest.raises(ValueError, match="capacity 4"):
        rb.insert(rb.init(4, 3, 2, EPISODE, min_insert=1), rows(0, 5))


# --- Each observation once: a naive buffer is the oracle ---------------------


class NaiveBuffer:
    """The reference: a numpy ring that stores s and s' in every row."""

    def __init__(self, capacity):
        self.capacity, self.position, self.size, self.data = capacity, 0, 0, None

    def insert(self, chunk: dict):
        n = len(chunk["obs"])
        if self.data is None:
            self.data = {k: np.zeros((self.capacity, *v.shape[1:]), v.dtype)
                         for k, v in chunk.items()}
        index = (self.position + np.arange(n)) % self.capacity
        for k, v in chunk.items():
            self.data[k][index] = v
        self.position = (self.position + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def clear(self):
        self.position = self.size = 0

    def gather(self, index, w) -> Batch:
        d = {k: jnp.asarray(v[np.asarray(index)]) for k, v in self.data.items()}
        return Batch(obs=d["obs"], action=d["action"],
                     reward=curriculum.reward(d["r_base"], d["r_aux"], d["r_outcome"], w),
                     next_obs=d["next_obs"], terminated=d["terminated"])


def trajectory(rng, steps, obs_size, action_size, episode_length, p_terminal=0.1,
               restarts=()):
    """An auto-reset rollout as the trainer makes one: episodes end in random
    terminations or in truncations at ``episode_length``; after either the
    next row starts from a fresh observation. After the steps in ``restarts``
    the env restarts mid-episode (a host env found stale after a resume)."""
    out = {k: [] for k in ("obs", "action", "r_base", "r_aux", "r_outcome", "next_obs",
                           "terminated", "truncated")}
    obs, t = rng.standard_normal(obs_size), 0
    for step in range(steps):
        nxt, t = rng.standard_normal(obs_size), t + 1
        terminated = rng.random() < p_terminal
        truncated = not terminated and t >= episode_length
        for k, v in (("obs", obs), ("action", rng.uniform(-1, 1, action_size)),
                     ("r_base", rng.standard_normal()), ("r_aux", rng.standard_normal()),
                     ("r_outcome", 10.0 * (rng.random() < 0.1)), ("next_obs", nxt),
                     ("terminated", float(terminated)), ("truncated", float(truncated))):
            out[k].append(v)
        obs = nxt
        if terminated or truncated or step in restarts:
            obs, t = rng.standard_normal(obs_size), 0
    return {k: np.asarray(v, np.float32) for k, v in out.items()}


def assert_batches_match(new: Batch, ref: Batch):
    """Equal bit for bit, except s' of terminated rows, which is never used."""
    for name in ("obs", "action", "reward", "terminated"):
        np.testing.assert_array_equal(getattr(new, name), getattr(ref, name), err_msg=name)
    assert new.terminated.dtype == jnp.float32
    live = np.asarray(ref.terminated) == 0
    np.testing.assert_array_equal(np.asarray(new.next_obs)[live], np.asarray(ref.next_obs)[live])
    assert np.isfinite(np.asarray(new.next_obs)).all()


def bits(x):
    return np.asarray(x, np.float32).view(np.uint32)


@pytest.mark.parametrize("capacity, episode_length, p_terminal",
                         [(50, 7, 0.1), (50, 1, 0.1), (23, 40, 0.04)])
def test_each_observation_once_equals_the_naive_buffer(capacity, episode_length, p_terminal):
    # Chunks of sizes that do not divide the capacity (and 1 and capacity),
    # wrapping the ring ~9 times, with a clear() in the middle; 1-step
    # episodes make every row a truncation, 40 > capacity makes truncations rare;
    # two mid-episode restarts, one at a chunk boundary.
    obs_size, action_size, w = 5, 2, jnp.float32(0.3)
    rng = np.random.default_rng(episode_length)
    sizes = [13, 1, capacity, 7, 29 % capacity or 1] * 4
    boundary = sum(sizes[:3]) - 1  # the last row of the third chunk
    data = trajectory(rng, sum(sizes), obs_size, action_size, episode_length, p_terminal,
                      restarts=(boundary, boundary + 4))
    assert data["terminated"].any() and data["truncated"].any()
    buf = rb.init(capacity, obs_size, action_size, episode_length, min_insert=1)
    ref = NaiveBuffer(capacity)
    insert = jax.jit(rb.insert)
    start = 0
    for c, n in enumerate(sizes):
        chunk = {k: v[start:start + n] for k, v in data.items()}
        start += n
        buf, _ = insert(buf, rb.Transitions(**chunk)), ref.insert(chunk)
        if c == 8:  # the reset_buffer ablation, mid-stream
            buf, _ = rb.clear(buf), ref.clear()
            continue
        assert int(buf.size) == ref.size and int(buf.position) == ref.position
        every = np.arange(ref.size)
        assert_batches_match(rb.gather(buf, every, w), ref.gather(every, w))
    # Sampling draws the same indices as before the change.
    key = jax.random.PRNGKey(7)
    batch = rb.sample(buf, key, (4, 16), w)
    assert_batches_match(batch, ref.gather(jax.random.randint(key, (4, 16), 0, ref.size), w))

    # The TD targets, terminated rows included, are bit-identical: s' of a
    # terminated row enters only through (1 - terminated) * V(s') = 0.
    every = np.arange(ref.size)
    new, old = rb.gather(buf, every, w), ref.gather(every, w)
    ended = np.asarray(old.terminated) > 0
    assert ended.any() and not np.array_equal(np.asarray(new.next_obs)[ended],
                                              np.asarray(old.next_obs)[ended])
    k_init, k_target = jax.random.split(jax.random.PRNGKey(0))
    cfg, hp = sac.SACConfig(hidden=(16, 16)), sac.SACParams()
    s = sac.init(k_init, obs_size, action_size, cfg, hp)

    def sac_y(b):
        return sac.critic_target(s.target_critic_params, s.actor_params, s.log_alpha, b,
                                 k_target, cfg, hp, action_size)

    np.testing.assert_array_equal(bits(sac_y(new)), bits(sac_y(old)))
    cfg3, hp3 = td3.TD3Config(hidden=(16, 16)), td3.TD3Params()
    s3 = td3.init(k_init, obs_size, action_size, cfg3, hp3)

    def td3_y(b):
        return td3.critic_target(s3.target_critic_params, s3.target_actor_params, b, k_target,
                                 cfg3, hp3, action_size)

    np.testing.assert_array_equal(bits(td3_y(new)), bits(td3_y(old)))


def _stress(capacity, episode_length, min_insert, side=None, inserts=40):
    """The most breaks the contract allows: no terminations, a truncation every
    ``episode_length`` steps and a restart between every two inserts of
    ``min_insert`` rows; compared with the naive buffer after every insert.
    Returns whether every s' matched (``side`` overrides the side ring's size)."""
    obs_size, action_size, w = 3, 2, jnp.float32(0.5)
    rng = np.random.default_rng(capacity + episode_length + min_insert)
    boundaries = tuple(range(min_insert - 1, inserts * min_insert, min_insert))
    data = trajectory(rng, inserts * min_insert, obs_size, action_size, episode_length,
                      p_terminal=0.0, restarts=boundaries)
    buf = rb.init(capacity, obs_size, action_size, episode_length, min_insert=min_insert)
    if side is not None:
        buf = buf.replace(obs=buf.obs[: capacity + side + 1])
    ref, insert = NaiveBuffer(capacity), jax.jit(rb.insert)
    for c in range(inserts):
        chunk = {k: v[c * min_insert:(c + 1) * min_insert] for k, v in data.items()}
        buf, _ = insert(buf, rb.Transitions(**chunk)), ref.insert(chunk)
        every = np.arange(ref.size)
        got, want = rb.gather(buf, every, w), ref.gather(every, w)
        if not np.array_equal(np.asarray(got.next_obs), np.asarray(want.next_obs)):
            return False
        assert_batches_match(got, want)
    return True


@pytest.mark.parametrize("capacity, episode_length, min_insert",
                         [(50, 3, 4), (30, 1, 5), (64, 7, 7), (40, 100, 3)])
def test_the_side_ring_never_loses_a_live_next_obs(capacity, episode_length, min_insert):
    # Wraps the ring several times with as many breaks as the contract allows.
    assert _stress(capacity, episode_length, min_insert)


def test_a_smaller_side_ring_would_lose_next_obs():
    # The stress stream can fail: with 20 side slots instead of the bound's 31
    # it loses s' (this stream needs 25; the bound counts a truncation and a
    # restart on the same row twice).
    assert rb.side_capacity(50, 3, 4) == 31
    assert not _stress(50, 3, 4, side=20)


def test_insert_rejects_fewer_rows_than_the_buffer_was_made_for():
    buf = rb.init(16, 3, 2, EPISODE, min_insert=4)
    with pytest.raises(ValueError, match="at least 4"):
        rb.insert(buf, rows(0, 3))


# --- Bytes per stored transition (issue 6) -----------------------------------


def naive_bytes_per_row(obs_size, action_size):
    """float32 s, s', a, three rewards and two flags per row."""
    return 4 * (2 * obs_size + action_size + 3 + 2)


def bytes_per_row(capacity, obs_size, action_size, episode_length, min_insert=1000):
    """s once, plus the side ring and the newest s'; a, rewards (float32),
    terminated (bool), next_row (int32); three int32 counters."""
    side = (capacity - 1) // episode_length + (capacity - 1) // min_insert + 3
    obs = (capacity + side + 1) * obs_size * 4
    return (obs + capacity * (4 * action_size + 4 * 3 + 1 + 4) + 3 * 4) / capacity


@pytest.mark.parametrize("obs_size, action_size, episode_length", [(178, 2, 300), (24, 6, 1000)])
def test_bytes_per_row(obs_size, action_size, episode_length):
    capacity = 1_000_000
    shape = jax.eval_shape(lambda: rb.init(capacity, obs_size, action_size, episode_length,
                                           min_insert=1000))
    got = rb.bytes_per_row(shape)
    assert got == bytes_per_row(capacity, obs_size, action_size, episode_length)
    if obs_size == 178:  # mobile-robot: about half the naive row (obs dominates)
        assert got <= 0.51 * naive_bytes_per_row(obs_size, action_size)
    # The helper gives the same figure on a real buffer.
    small = rb.init(100, obs_size, action_size, episode_length, min_insert=10)
    assert rb.bytes_per_row(small) == bytes_per_row(100, obs_size, action_size, episode_length,
                                                    min_insert=10)


def test_64_mobile_robot_runs_of_1m_rows_fit_one_80gb_card():
    # A computed fact, not a timing: 64 buffers by the formula, shapes only.
    env = envs.make("mobile-robot")
    assert (env.observation_size, env.action_size) == (178, 2)
    capacity, runs, card = 1_000_000, 64, 78 * 2**30  # an H100 "80 GB" shows ~78 GiB
    shape = jax.eval_shape(lambda: rb.init(capacity, env.observation_size, env.action_size,
                                           env.episode_length, min_insert=1000))
    total = runs * capacity * rb.bytes_per_row(shape)
    assert math.isclose(total, runs * sum(x.size * x.dtype.itemsize
                                          for x in jax.tree.leaves(shape)))
    assert total < 0.6 * card  # ~47 GB: room for networks and XLA temporaries
    assert runs * capacity * naive_bytes_per_row(178, 2) > card  # ~93 GB did not fit


class RandomWalk(Env):
    """A cheap env with a fresh random observation every step, random
    terminations and 5-step time limits: the trainer's rows to check."""

    name, observation_size, action_size, episode_length = "random-walk", 4, 2, 5

    def reset(self, key):
        return initial_state(data=key, obs=jax.random.normal(key, (4,)))

    def step(self, state, action):
        key, k_obs, k_end = jax.random.split(state.data, 3)
        obs = jax.random.normal(k_obs, (4,)) + action.sum()
        return next_state(state, key, obs, obs[0], action[0], episode_length=5,
                          terminated=jax.random.uniform(k_end) < 0.15)


def test_the_trainers_rollouts_meet_the_insert_contract():
    # The trainer's auto-reset rollouts, chunk after chunk, give the same
    # buffer as the naive one: s' is the next row's s unless the episode ended.
    exp = resolve(flat_defaults(env="probe-action", chunk_steps=17, total_steps=17,
                                prefill_steps=0, buffer_capacity=40, hidden=[8],
                                progress=False, tensorboard=False))
    cfg, env = exp.train, RandomWalk()
    hp = jax.tree.map(lambda x: x[0], exp.hparams)
    ts = trainer.init(cfg, env, hp, jax.random.PRNGKey(0))
    assert ts.buffer.side == rb.side_capacity(40, 5, 17) == 39 // 5 + 39 // 17 + 3

    @jax.jit
    def chunk(ts, key):
        k_pool, k = jax.random.split(key)
        pool = jax.vmap(env.reset)(jax.random.split(k_pool, cfg.reset_pool))
        ts = ts.replace(pool=pool, pool_index=jnp.zeros((), jnp.int32))
        env_state, _, episode, rows, _, _ = trainer._collect(cfg, env, hp, ts, k, True)
        return ts.replace(env_state=env_state, episode=episode,
                          buffer=rb.insert(ts.buffer, rows)), rows

    ref, w = NaiveBuffer(40), jnp.float32(0.5)
    for c in range(7):
        ts, rows = chunk(ts, jax.random.PRNGKey(c + 1))
        ref.insert({k: np.asarray(v) for k, v in vars(rows).items()})
        every = np.arange(ref.size)
        assert_batches_match(rb.gather(ts.buffer, every, w), ref.gather(every, w))
    assert ref.data["terminated"].any() and ref.data["truncated"].any()
