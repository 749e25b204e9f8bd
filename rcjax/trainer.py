"""The compiled training loop (paper Algorithm 1, SPEC section 1).

One *chunk* = collect ``chunk_steps`` env steps with the current policy, then
``chunk_steps * replay_ratio`` gradient steps on the flexible buffer with the
current ``w``, then record the chunk's metrics, check the switch and set ``w``
for the next chunk. The whole of it, switch included, is one jitted function
of an explicit ``TrainState``; ``Runner`` vmaps it over runs (seeds x leaf
hyper-parameters such as ``w_target``) so a sweep is one program.

The first ``prefill_steps`` are a uniform-random prefill without updates; its
mean ``r_base`` is the convergence switch's random-policy baseline.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from envs.core import Env, EnvState
from rcjax import buffer as rb
from rcjax import curriculum, sac, td3
from rcjax.actor_critic import Algorithm

ALGORITHMS: dict[str, Algorithm] = {"sac": sac, "td3": td3}


@dataclass(frozen=True)
class TrainConfig:
    """Static settings: they shape the program, so they are not vmapped."""

    algo: str = "sac"
    agent: Any = field(default_factory=sac.SACConfig)  # SACConfig | TD3Config
    curriculum: curriculum.CurriculumConfig = field(default_factory=curriculum.CurriculumConfig)
    batch_size: int = 128
    buffer_capacity: int = 1_000_000
    chunk_steps: int = 1000
    replay_ratio: float = 1.0
    prefill_steps: int = 10_000
    reset_pool: int = 2  # fresh initial states per refill of the pool
    reset_every: int = 1  # chunks between refills (a refill costs one batched reset)
    reset_buffer: bool = False
    reset_networks: bool = False

    def __post_init__(self):
        if self.algo not in ALGORITHMS:
            raise ValueError(f"algo={self.algo!r} is not allowed; choose one of: sac, td3")
        if self.prefill_steps % self.chunk_steps:
            raise ValueError(
                f"prefill_steps={self.prefill_steps} must be a multiple of "
                f"chunk_steps={self.chunk_steps}"
            )
        k = ALGORITHMS[self.algo].steps_per_update(self.agent)
        if self.grad_steps % k:
            raise ValueError(
                f"chunk_steps * replay_ratio = {self.grad_steps} gradient steps per chunk "
                f"must be a multiple of {k} (the {self.algo} update's step count)"
            )
        if self.reset_every < 1:
            raise ValueError(f"reset_every={self.reset_every} must be >= 1 (chunks)")
        if self.buffer_capacity < self.chunk_steps:
            raise ValueError(
                f"buffer_capacity={self.buffer_capacity} must hold at least one chunk "
                f"(chunk_steps={self.chunk_steps})"
            )

    @property
    def grad_steps(self) -> int:
        return int(round(self.chunk_steps * self.replay_ratio))

    @property
    def prefill_chunks(self) -> int:
        return self.prefill_steps // self.chunk_steps


@struct.dataclass
class HParams:
    """Leaf hyper-parameters of one run (vmapped: one value per run), and
    whether it still trains: ``active`` 0 stops a run that went non-finite
    (its networks stay as they were; the host sets it, see ``chunk``)."""

    agent: Any  # SACParams | TD3Params
    curriculum: curriculum.CurriculumParams
    active: jax.Array  # float32: 1 trains, 0 stopped


@struct.dataclass
class EpisodeStats:
    """Running sums of the current episode, per reward term."""

    r_base: jax.Array
    r_aux: jax.Array
    r_outcome: jax.Array
    length: jax.Array

    @classmethod
    def zeros(cls):
        z = jnp.zeros((), jnp.float32)
        return cls(z, z, z, z)


@struct.dataclass
class TrainState:
    agent: Any
    buffer: rb.BufferState
    curriculum: curriculum.CurriculumState
    env_state: EnvState
    pool: EnvState  # fresh initial states, [reset_pool, ...], refilled every reset_every chunks
    pool_index: jax.Array  # int32: next pool entry to use (since the last refill)
    episode: EpisodeStats
    step: jax.Array  # int32: env steps taken
    key: jax.Array


class InitKeys(NamedTuple):
    """The parts of a run's key that ``init`` hands out; ``rest`` is the run's own."""

    agent: jax.Array
    env: jax.Array
    pool: jax.Array
    rest: jax.Array


def init_keys(key: jax.Array) -> InitKeys:
    """How ``init`` splits a run's key (named, so a diagnostic can rebuild one part)."""
    return InitKeys(*jax.random.split(key, 4))


def init(cfg: TrainConfig, env: Env, hp: HParams, key: jax.Array) -> TrainState:
    """A fresh run: networks, empty buffer, phase 0, one env reset."""
    algo = ALGORITHMS[cfg.algo]
    k_agent, k_env, k_pool, key = init_keys(key)
    return TrainState(
        agent=algo.init(k_agent, env.observation_size, env.action_size, cfg.agent, hp.agent),
        buffer=rb.init(cfg.buffer_capacity, env.observation_size, env.action_size,
                       env.episode_length, min_insert=cfg.chunk_steps),
        curriculum=curriculum.init(cfg.curriculum, hp.curriculum),
        env_state=env.reset(k_env),
        pool=jax.vmap(env.reset)(jax.random.split(k_pool, cfg.reset_pool)),
        pool_index=jnp.zeros((), jnp.int32),
        episode=EpisodeStats.zeros(),
        step=jnp.zeros((), jnp.int32),
        key=key,
    )


def _collect(cfg: TrainConfig, env: Env, hp: HParams, ts: TrainState, key, random_actions: bool):
    """``chunk_steps`` env steps; returns the env state, the next pool index,
    the episode sums, the rows and per-step stats."""
    algo = ALGORITHMS[cfg.algo]
    w_target = hp.curriculum.w_target

    def one_step(carry, xs):
        env_state, pool_index, episode = carry
        k, step = xs
        env_state = env.prepare(env_state)  # host envs reset lazily, see envs/maniskill/tasks.py
        if random_actions:
            action = jax.random.uniform(k, (env.action_size,), minval=-1.0, maxval=1.0)
        else:
            action = algo.act(ts.agent, env_state.obs, k, cfg.agent, hp.agent, step=step)
        nxt = env.step(env_state, action)
        row = rb.Transitions(
            obs=env_state.obs, action=action, r_base=nxt.r_base, r_aux=nxt.r_aux,
            r_outcome=nxt.r_outcome, next_obs=nxt.obs, terminated=nxt.terminated,
            truncated=nxt.truncated,
        )
        episode = EpisodeStats(
            r_base=episode.r_base + nxt.r_base, r_aux=episode.r_aux + nxt.r_aux,
            r_outcome=episode.r_outcome + nxt.r_outcome, length=episode.length + 1,
        )
        done = jnp.maximum(nxt.terminated, nxt.truncated) > 0
        ended = {
            "episodes": done.astype(jnp.float32),
            "return_base": jnp.where(done, episode.r_base, 0.0),
            "return_w_target": jnp.where(
                done,
                curriculum.reward(episode.r_base, episode.r_aux, episode.r_outcome, w_target),
                0.0,
            ),
            # NaN where the env defines no success (DM Control): not a 0 % rate.
            "success": jnp.where(done, nxt.info.get("success", jnp.nan), 0.0).astype(
                jnp.float32),
        }
        # Auto-reset from the pool (SPEC section 3): a fresh start per episode
        # without computing a reset on every step.
        fresh = jax.tree.map(lambda p: p[pool_index % cfg.reset_pool], ts.pool)
        env_state = jax.tree.map(lambda a, b: jnp.where(done, a, b), fresh, nxt)
        episode = jax.tree.map(lambda x: jnp.where(done, 0.0, x), episode)
        pool_index = pool_index + done.astype(jnp.int32)
        per_step = {"r_base": nxt.r_base, "r_aux": nxt.r_aux, "r_outcome": nxt.r_outcome,
                    "terms": nxt.info.get("terms", {})}
        return (env_state, pool_index, episode), (row, per_step, ended)

    keys = jax.random.split(key, cfg.chunk_steps)
    steps = ts.step + jnp.arange(cfg.chunk_steps, dtype=jnp.int32)
    (env_state, pool_index, episode), (rows, per_step, ended) = jax.lax.scan(
        one_step, (ts.env_state, ts.pool_index, ts.episode), (keys, steps)
    )
    return env_state, pool_index, episode, rows, per_step, ended


def _learn(cfg: TrainConfig, hp: HParams, agent, buffer: rb.BufferState, w, key):
    """``grad_steps`` updates on batches with ``r_w`` at the current ``w``."""
    algo = ALGORITHMS[cfg.algo]
    k = algo.steps_per_update(cfg.agent)

    def one_update(agent, key):
        k_sample, k_update = jax.random.split(key)
        batch = rb.sample(buffer, k_sample, (k, cfg.batch_size), w)
        return algo.update(agent, batch, k_update, cfg.agent, hp.agent)

    agent, metrics = jax.lax.scan(one_update, agent, jax.random.split(key, cfg.grad_steps // k))
    return agent, jax.tree.map(jnp.mean, metrics)


def _chunk_metrics(hp, used: curriculum.CurriculumState, new: curriculum.CurriculumState,
                   step, per_step, ended, learn):
    """The chunk's row of metrics.csv. ``w`` and ``phase`` are those this chunk
    ran with (``used``: its updates sampled ``r_w`` at that ``w``); ``t_switch``
    is after its check, so the chunk at whose end the switch fired shows phase
    0 and ``t_switch`` = its step, and the next chunk phase 1."""
    w_t = hp.curriculum.w_target
    episodes = ended["episodes"].sum()

    def per_episode(x):
        return jnp.where(episodes > 0, x.sum() / jnp.maximum(episodes, 1.0), jnp.nan)

    r_w_target = curriculum.reward(per_step["r_base"], per_step["r_aux"],
                                   per_step["r_outcome"], w_t)
    return {
        "step": step,
        "w": used.w,
        "phase": used.phase,
        "t_switch": new.t_switch,
        "r_base": per_step["r_base"].mean(),
        "r_aux": per_step["r_aux"].mean(),
        "r_w_target": r_w_target.mean(),
        "episodes": episodes,
        "episode_return": per_episode(ended["return_w_target"]),
        "episode_return_base": per_episode(ended["return_base"]),
        "success_rate": per_episode(ended["success"]),
        **{f"term_{name}": x.mean() for name, x in per_step["terms"].items()},
        **learn,
    }


def refill_pool(cfg: TrainConfig, env: Env, ts: TrainState, key, refill) -> TrainState:
    """Draws ``reset_pool`` fresh initial states where ``refill`` (a bool).

    ``refill`` is the same for every run (``Runner`` computes it outside the
    runs' ``vmap``), so the ``cond`` stays a branch under ``vmap`` and the
    chunks between refills compute no reset: on the GPU a batched reset costs
    about what one does (cheetah's settles for 200 physics steps)."""

    def fresh():
        pool = jax.vmap(env.reset)(jax.random.split(key, cfg.reset_pool))
        return pool, jnp.zeros((), jnp.int32)

    pool, index = jax.lax.cond(refill, fresh, lambda: (ts.pool, ts.pool_index))
    return ts.replace(pool=pool, pool_index=index)


def chunk_keys(ts: TrainState) -> jax.Array:
    """A chunk's keys, from its state: pool, collect, learn, re-init, next."""
    return jax.random.split(ts.key, 5)


def chunk(cfg: TrainConfig, env: Env, hp: HParams, ts: TrainState, *, prefill: bool = False,
          refill=True):
    """One chunk of Algorithm 1 for one run: ``(ts, hp) -> (ts, metrics)``.

    With ``prefill=True`` the actions are uniform-random, no update is made and
    the chunk's mean ``r_base`` enters the random-policy baseline. ``refill``
    draws a new pool of initial states first (``refill_pool``).
    """
    algo = ALGORITHMS[cfg.algo]
    k_pool, k_collect, k_learn, k_reinit, key = chunk_keys(ts)
    ts = refill_pool(cfg, env, ts, k_pool, refill)

    env_state, pool_index, episode, rows, per_step, ended = _collect(
        cfg, env, hp, ts, k_collect, prefill)
    buffer = rb.insert(ts.buffer, rows)
    step = ts.step + cfg.chunk_steps
    r_base_mean = per_step["r_base"].mean()

    cur = ts.curriculum
    live = hp.active > 0
    if prefill:
        agent = ts.agent
        failed = ~live
        # Running mean over the prefill chunks (all of equal length).
        n = (ts.step // cfg.chunk_steps).astype(jnp.float32)
        cur = curriculum.set_baseline(cur, (cur.r_base_init * n + r_base_mean) / (n + 1))
        # The same metric keys as a training chunk, as NaN: nothing was learnt.
        shapes = jax.eval_shape(lambda: _learn(cfg, hp, ts.agent, buffer, cur.w, k_learn)[1])
        learn = jax.tree.map(lambda s: jnp.full(s.shape, jnp.nan, s.dtype), shapes)
        actor_fit = jnp.inf
    else:
        agent, learn = _learn(cfg, hp, ts.agent, buffer, cur.w, k_learn)
        actor_fit = learn["actor_fit_loss"]
        # A run whose networks or losses went non-finite keeps its last finite
        # networks; a stopped run keeps them for good.
        keep = live & all_finite(agent) & all_finite(learn)
        agent = jax.tree.map(lambda a, b: jnp.where(keep, a, b), agent, ts.agent)
        failed = ~keep

    new_cur = curriculum.update(
        cfg.curriculum, hp.curriculum, cur, step=step, r_base_mean=r_base_mean,
        actor_fit_loss=actor_fit, can_switch=not prefill,
    )
    switched = new_cur.phase > cur.phase
    if cfg.reset_buffer:
        buffer = jax.tree.map(
            lambda a, b: jnp.where(switched, a, b), rb.clear(buffer), buffer
        )
    if cfg.reset_networks:
        fresh = algo.init(k_reinit, env.observation_size, env.action_size, cfg.agent, hp.agent)
        agent = jax.tree.map(lambda a, b: jnp.where(switched, a, b), fresh, agent)

    ts = ts.replace(
        agent=agent, buffer=buffer, curriculum=new_cur, env_state=env_state,
        pool_index=pool_index, episode=episode, step=step, key=key,
    )
    metrics = _chunk_metrics(hp, cur, new_cur, step, per_step, ended, learn)
    return ts, {**metrics, "failed": failed.astype(jnp.float32)}


def all_finite(tree) -> jax.Array:
    """Whether every element of every leaf of ``tree`` is finite (a bool scalar)."""
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)
              if jnp.issubdtype(x.dtype, jnp.inexact)]
    return jnp.all(jnp.stack(leaves)) if leaves else jnp.ones((), bool)


def default_reset_pool(steps: int, episode_length: int) -> int:
    """Enough fresh starts for every episode that can end within ``steps``
    (the steps between two refills) by its time limit."""
    return min(steps, math.ceil(steps / episode_length) + 1)


class Runner:
    """Compiled, vmapped entry points for ``N`` runs of one configuration.

    ``init(hp, keys)``, ``prefill(hp, ts)`` and ``train(hp, ts)`` each take
    and return batched pytrees (leading axis = run) and are traced once.
    ``train`` runs ``chunks_per_call`` chunks in one ``lax.scan`` and returns
    their metrics stacked as ``[chunks_per_call, N]``.

    With several ``devices`` the runs axis is sharded over a 1-D mesh
    (``NamedSharding``): runs are independent, so each device computes its
    share with no communication. ``N`` must be a multiple of the device count.
    """

    def __init__(
        self,
        cfg: TrainConfig,
        env: Env,
        chunks_per_call: int = 1,
        wrap: Callable[[Callable], Callable] = lambda f: f,
        devices: Sequence[jax.Device] | None = None,
    ):
        self.cfg, self.env, self.chunks_per_call = cfg, env, chunks_per_call
        self.devices = list(devices) if devices else [jax.devices()[0]]

        def run_chunks(hp, ts, prefill):
            def body(ts, _):
                # Runs step in lockstep: run 0's chunk count is every run's, and
                # computed outside the vmap it keeps the refill a real branch.
                refill = (ts.step[0] // cfg.chunk_steps) % cfg.reset_every == 0
                return jax.vmap(lambda h, s: chunk(cfg, env, h, s, prefill=prefill,
                                                   refill=refill))(hp, ts)

            return jax.lax.scan(body, ts, None, length=chunks_per_call)

        mesh = Mesh(np.asarray(self.devices), ("runs",))
        self.sharding = NamedSharding(mesh, P("runs"))
        runs, metrics = self.sharding, NamedSharding(mesh, P(None, "runs"))
        self._init = jax.jit(jax.vmap(wrap(lambda hp, key: init(cfg, env, hp, key))),
                             in_shardings=(runs, runs), out_shardings=runs)
        def prefill(hp, ts):
            return run_chunks(hp, ts, True)

        def train(hp, ts):
            return run_chunks(hp, ts, False)

        self.prefill, self.train = (
            jax.jit(wrap(f), donate_argnums=1, in_shardings=(runs, runs),
                    out_shardings=(runs, metrics))
            for f in (prefill, train)
        )

    def shard(self, tree):
        """Places a runs-leading pytree on the mesh (a no-op layout on one device)."""
        n = jax.tree.leaves(tree)[0].shape[0]
        if n % len(self.devices):
            raise ValueError(f"{n} runs cannot be split evenly over {len(self.devices)} "
                             f"devices; use a multiple of {len(self.devices)} runs")
        return jax.device_put(tree, self.sharding)

    def init(self, hp, keys):
        return self._init(self.shard(hp), self.shard(keys))

    def step(self, hp, ts, chunk_index: int):
        """Runs the next ``chunks_per_call`` chunks starting at ``chunk_index``."""
        if chunk_index < self.cfg.prefill_chunks:
            if self.cfg.prefill_chunks % self.chunks_per_call:
                raise ValueError("chunks_per_call must divide the number of prefill chunks")
            return self.prefill(hp, ts)
        return self.train(hp, ts)
