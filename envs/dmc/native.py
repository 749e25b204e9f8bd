"""``physics="mujoco"``: a DM Control task stepped by MuJoCo's C engine on host
threads, from inside the compiled loop (SPEC section 4).

The task's model is dm_control's own (``suite.load``, so solver settings and
every model edit of ``initialize_episode`` are dm_control's), and stepping is
dm_control's legacy step: ``mj_step`` ``n_sub_steps`` times, then ``mj_step1``
(``Physics.step``: ``mj_step2``, ``mj_step`` x (n - 1), ``mj_step1``, the same
computations on the same state). Resets run dm_control's own
``Environment.reset()`` with the task's ``RandomState`` seeded from the JAX
key, so the reset for key ``k`` is bit for bit
``suite.load(domain, task, task_kwargs={"random": seed(k)}).reset()``
(:func:`reset_seed`).

The host keeps nothing between calls. The whole physics state, MuJoCo's
``mjSTATE_FULLPHYSICS | mjSTATE_WARMSTART`` vector (time, qpos, qvel, act,
solver warm start; float64), lives in the JAX ``EnvState`` as its float64
words bit-cast to ``uint32`` pairs (JAX here runs in float32, and a state
rounded to float32 every step leaves dm_control's trajectory within a few
hundred walker steps): checkpoints, exact resume, vmapped == sequential and
seed independence hold as for any pure env. Each host call gets every row of
a sweep at once (``envs.host.pure_rows``: one call per env step for all runs
and, in a reset, all pool entries) and splits them over ``threads`` threads,
each stepping its rows with its own ``MjData`` (``mj_step`` releases the GIL).
A row's result depends only on that row, so the thread count never changes
a result.

Observation and reward are the MJX port's own code (``envs/dmc/<domain>.py``)
on float32 copies of the fields it reads (``xpos``, ``xmat``, ``sensordata``,
...; found once by tracing the port's ``get_observation`` and ``get_reward``),
which the host returns after ``mj_step1``, as dm_control's observation reads
them.

Why threads around ``mj_step`` and not ``mujoco.rollout`` or EnvPool
(docs/dmc.md, "physics=mujoco"): ``rollout`` returns neither the solver warm
start (without it the next call's Newton solve starts elsewhere and the
trajectory leaves dm_control's) nor the ``mj_step1`` quantities the
observation reads; EnvPool pins an older MuJoCo than the one dm_control
1.0.52 runs and steps its own copies of the suite.
"""

from __future__ import annotations

import copy
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from envs import core, host
from envs.dmc.base import DMCData, DMCEnv

__all__ = ["HostPhysics", "NativeEnv", "STATE_SPEC", "check_threads", "reset_seed"]

# What one env's state is (mj_getState / mj_setState): time, qpos, qvel, act,
# actuator history, plugin state, and qacc_warmstart, which the constraint
# solver starts from (the same converged step from another start differs in
# the last bits, and contacts grow that).
STATE_SPEC = int(mujoco.mjtState.mjSTATE_FULLPHYSICS | mujoco.mjtState.mjSTATE_WARMSTART)


def check_threads(threads: int | None) -> int:
    """``threads`` (``None``: the cores this process may use) as a positive int."""
    if threads is None:
        return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"physics_threads={threads!r} must be an integer >= 1 "
                         "(host threads stepping physics=mujoco; null: one per core)")
    return threads


def reset_seed(key: jax.Array) -> jax.Array:
    """The ``numpy.random.RandomState`` seed that a reset with ``key`` gives dm_control's task."""
    return jax.random.bits(key, (), jnp.uint32)


def to_words(x: np.ndarray) -> np.ndarray:
    """float64 ``[..., n]`` -> its words as uint32 ``[..., 2n]`` (lossless)."""
    return np.ascontiguousarray(x, np.float64).view(np.uint32)


def from_words(w) -> np.ndarray:
    """The inverse of :func:`to_words`."""
    return np.ascontiguousarray(w, np.uint32).view(np.float64)


@struct.dataclass
class HostPhysics:
    """``DMCData.physics`` under ``physics="mujoco"``.

    ``state`` is the env's MuJoCo state (:data:`STATE_SPEC`) as uint32 words;
    ``fields`` the float32 quantities the port's observation and reward read,
    in MJX's shapes, which are also served as attributes (``physics.xpos``), so
    the port's code runs on this as on an ``mjx.Data``.
    """

    state: jax.Array
    fields: dict

    def __getattr__(self, name: str):
        fields = self.__dict__.get("fields")
        if fields is not None and name in fields:
            return fields[name]
        raise AttributeError(f"HostPhysics has no field {name!r}")


def fields_read(port: DMCEnv) -> dict[str, tuple[int, ...]]:
    """The ``mjx.Data`` fields that ``port``'s observation and reward read, with shapes."""
    blank = mjx.make_data(port.model)
    seen: dict[str, tuple[int, ...]] = {}

    class Reader:
        def __getattr__(self, name):
            value = getattr(blank, name)
            if not isinstance(value, jax.Array):
                raise TypeError(f"{port.name}: its observation or reward reads physics.{name}, "
                                "which physics=mujoco does not provide (array fields only)")
            seen[name] = tuple(value.shape)
            return value

    task = {k: jnp.zeros(s, jnp.float32) for k, s in port.task_param_shapes.items()}
    data = DMCData(physics=Reader(), task=task)
    jax.eval_shape(lambda: (port.get_observation(data), port.get_reward(data)))
    return dict(sorted(seen.items()))


class _Slot:
    """What one thread steps with: an ``MjData`` and, for resets, a dm_control env.

    Slots belong to the pool, not to threads: Python clears a thread's locals
    whenever a callback from one of XLA's threads returns, and a MuJoCo object
    freed there crashes.
    """

    def __init__(self, sim: HostSim, env=None):
        self.sim, self._env = sim, env
        self.data = mujoco.MjData(sim.model)

    @property
    def env(self):
        if self._env is None:
            self._env = self.sim.load()
        return self._env


class HostSim:
    """The host side of one task: dm_control envs for resets, MuJoCo for steps.

    ``threads`` slots (:class:`_Slot`), each with its own dm_control
    environment (resets) and ``MjData`` (steps); one host call splits its rows
    into contiguous slices, one slice per slot, and runs them on a thread pool
    (calls are serialised). The stepping model is shared (``mj_step`` only
    reads it): dm_control's, after one ``initialize_episode`` (which writes
    every per-episode constant, e.g. finger-spin's hinge damping, into it).
    """

    def __init__(self, domain: str, task: str, fields: dict, task_params, threads: int):
        self.domain, self.task, self.threads = domain, task, threads
        self.fields, self._task_params = fields, task_params
        env = self.load()
        # A copy: slot 0's dm_control env writes the next episodes' targets into
        # its own model, which nothing else may read meanwhile.
        self.model: mujoco.MjModel = copy.deepcopy(env.physics.model.ptr)
        self.n_sub_steps = int(env._n_sub_steps)
        self.nstate = int(mujoco.mj_stateSize(self.model, STATE_SPEC))
        self.nu = int(self.model.nu)
        self._lock = threading.Lock()
        self._slots = [_Slot(self, env)]
        self._pool = (ThreadPoolExecutor(threads, thread_name_prefix=f"{domain}-{task}")
                      if threads > 1 else None)

    def load(self):
        """A dm_control environment of the task, reset once."""
        from dm_control import suite

        env = suite.load(self.domain, self.task)
        env.reset()
        return env

    def _map(self, fn, n: int) -> None:
        """``fn(slot, lo, hi)`` over ``n`` rows in contiguous slices, one per slot."""
        parts = max(1, min(self.threads, n))
        with self._lock:
            while len(self._slots) < parts:
                self._slots.append(_Slot(self))
            if parts == 1:
                fn(self._slots[0], 0, n)
                return
            bounds = np.linspace(0, n, parts + 1).astype(int)
            futures = [self._pool.submit(fn, slot, lo, hi)
                       for slot, lo, hi in zip(self._slots, bounds[:-1], bounds[1:])]
            for f in futures:
                f.result()

    def _outputs(self, n: int) -> tuple[np.ndarray, dict]:
        return (np.empty((n, self.nstate), np.float64),
                {k: np.empty((n, *s), np.float32) for k, s in self.fields.items()})

    def _read(self, d: mujoco.MjData, i: int, fields: dict) -> None:
        for name, out in fields.items():
            out[i] = getattr(d, name).reshape(out.shape[1:])

    # -- the two host functions (rows in, rows out) --------------------------
    def reset(self, seed: np.ndarray):
        """``seed [n]`` -> ``(state words [n, 2S], fields, task params)`` of
        dm_control's ``reset()`` with ``task.random = RandomState(seed)``."""
        n = seed.shape[0]
        state, fields = self._outputs(n)
        params = [None] * n

        def rows(slot, lo, hi):
            env = slot.env
            physics = env.physics
            for i in range(lo, hi):
                env.task._random = np.random.RandomState(int(seed[i]))
                env.reset()
                mujoco.mj_getState(physics.model.ptr, physics.data.ptr, state[i], STATE_SPEC)
                self._read(physics.data.ptr, i, fields)
                params[i] = self._task_params(physics)

        self._map(rows, n)
        task = {k: np.stack([np.asarray(p[k], np.float32) for p in params]) for k in params[0]}
        return to_words(state), fields, task

    def step(self, words: np.ndarray, action: np.ndarray):
        """``(state words [n, 2S], action [n, nu])`` -> ``(state words, fields)``
        after dm_control's step with that action as the control."""
        n = words.shape[0]
        if words.shape[1:] != (2 * self.nstate,) or action.shape[1:] != (self.nu,):
            raise host.HostEnvError(
                f"{self.domain}-{self.task}: physics=mujoco step got states of shape "
                f"{words.shape[1:]} and actions of shape {action.shape[1:]}; expected "
                f"({2 * self.nstate},) and ({self.nu},)")
        start = from_words(words)
        ctrl = np.asarray(action, np.float64)
        state, fields = self._outputs(n)
        m, nsub = self.model, self.n_sub_steps

        def rows(slot, lo, hi):
            d = slot.data
            for i in range(lo, hi):
                mujoco.mj_setState(m, d, start[i], STATE_SPEC)
                d.ctrl[:] = ctrl[i]
                mujoco.mj_step(m, d, nsub)
                mujoco.mj_step1(m, d)
                mujoco.mj_getState(m, d, state[i], STATE_SPEC)
                self._read(d, i, fields)

        self._map(rows, n)
        return to_words(state), fields


_SIMS: dict[tuple, HostSim] = {}


class NativeEnv:
    """A DM Control task on MuJoCo C (``envs.make(name, physics="mujoco")``).

    The env contract of ``envs.core`` plus the MJX ports' comparison hooks
    (``observe``, ``rewards``, ``state_from_physics``); ``port`` is the MJX
    port whose observation and reward code it runs.
    """

    physics = "mujoco"

    def __init__(self, port_cls: type[DMCEnv], threads: int | None = None):
        self.threads = check_threads(threads)
        port = port_cls(physics="faithful")
        self.port = port
        self.name, self.domain, self.task = port.name, port.domain, port.task
        self.observation_size, self.action_size = port.observation_size, port.action_size
        self.episode_length, self.n_sub_steps = port.episode_length, port.n_sub_steps
        self.fields = fields_read(port)
        key = (port_cls, self.threads)
        if key not in _SIMS:
            _SIMS[key] = HostSim(port.domain, port.task, self.fields,
                                 port.task_params_from_physics, self.threads)
        self.sim = _SIMS[key]
        self.mj_model = self.sim.model  # dm_control's model, as stepped
        assert self.sim.n_sub_steps == self.n_sub_steps, (self.name, self.sim.n_sub_steps)
        words = jax.ShapeDtypeStruct((2 * self.sim.nstate,), jnp.uint32)
        fields = {k: jax.ShapeDtypeStruct(s, jnp.float32) for k, s in self.fields.items()}
        task = {k: jax.ShapeDtypeStruct(s, jnp.float32) for k, s in port.task_param_shapes.items()}
        self._reset_shapes, self._step_shapes = (words, fields, task), (words, fields)

    # ------------------------------------------------------------- contract

    def reset(self, key: jax.Array) -> core.EnvState:
        words, fields, task = host.pure_rows(
            self.sim.reset, self._reset_shapes, (reset_seed(key),), (0,))
        data = DMCData(physics=HostPhysics(words, fields), task=task)
        return core.initial_state(data, self.port._observe(data))

    def step(self, state: core.EnvState, action: jax.Array) -> core.EnvState:
        action = jnp.asarray(action, jnp.float32)
        if action.shape != (self.action_size,):
            raise ValueError(f"{self.name}.step: action has shape {action.shape}, expected "
                             f"({self.action_size},) (one env; vmap for several)")
        # The raw action is the control, as dm_control sets it; MuJoCo clamps
        # it to ctrlrange, and r_aux is taken on that clamped control.
        words, fields = host.pure_rows(
            self.sim.step, self._step_shapes, (state.data.physics.state, action), (1, 1))
        data = state.data.replace(physics=HostPhysics(words, fields))
        r_base, r_aux = self.rewards(state.replace(data=data), action)
        return core.next_state(state, data, self.port._observe(data), r_base, r_aux,
                               episode_length=self.episode_length)

    # ------------------------------------------------ comparison with dm_control

    def observe(self, state: core.EnvState) -> jax.Array:
        """The flattened observation of ``state`` (pure, jittable)."""
        return self.port._observe(state.data)

    def rewards(self, state: core.EnvState, action: jax.Array) -> tuple[jax.Array, jax.Array]:
        """``(r_base, r_aux)`` of the step that applied ``action`` and led to ``state``."""
        return self.port.rewards(state, action)

    def state_from_physics(self, physics: Any) -> core.EnvState:
        """An ``EnvState`` on the state of a dm_control ``Physics`` (exact: its
        MuJoCo state, the fields as it holds them, its task parameters)."""
        state = np.empty(self.sim.nstate, np.float64)
        mujoco.mj_getState(physics.model.ptr, physics.data.ptr, state, STATE_SPEC)
        fields = {k: jnp.asarray(np.asarray(getattr(physics.data.ptr, k), np.float32).reshape(s))
                  for k, s in self.fields.items()}
        task = {k: jnp.asarray(v, jnp.float32)
                for k, v in self.port.task_params_from_physics(physics).items()}
        data = DMCData(physics=HostPhysics(jnp.asarray(to_words(state)), fields), task=task)
        t = int(round(float(physics.data.time) / (self.n_sub_steps * self.mj_model.opt.timestep)))
        return core.initial_state(data, self.port._observe(data)).replace(
            t=jnp.asarray(t, jnp.int32))

    def mujoco_state(self, state: core.EnvState) -> np.ndarray:
        """The float64 MuJoCo state (:data:`STATE_SPEC`) of ``state`` (any leading axes)."""
        return from_words(np.asarray(state.data.physics.state))

    def qpos(self, state: core.EnvState) -> np.ndarray:
        """float64 ``qpos`` of ``state`` (any leading axes)."""
        nq = self.mj_model.nq
        return self.mujoco_state(state)[..., 1:1 + nq]  # after time
