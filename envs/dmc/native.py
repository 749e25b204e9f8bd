"""``physics="mujoco"``: a DM Control task stepped by MuJoCo's C engine on the
host, from inside the compiled loop (SPEC section 4).

The task's model is dm_control's own (``suite.load``, so solver settings and
every model edit of ``initialize_episode`` are dm_control's), and stepping is
dm_control's legacy step (``native_host.step_rows``). Resets run dm_control's
own ``Environment.reset()`` with the task's ``RandomState`` seeded from the
JAX key, so the reset for key ``k`` is bit for bit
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
and, in a reset, all pool entries) and splits them over up to ``workers``
worker processes (:class:`HostSim`). A row's result depends only on that row,
so the worker count never changes a result.

Observation and reward are the MJX port's own code (``envs/dmc/<domain>.py``)
on float32 copies of the fields it reads (``xpos``, ``xmat``, ``sensordata``,
...; found once by tracing the port's ``get_observation`` and ``get_reward``),
which the host returns after ``mj_step1``, as dm_control's observation reads
them.

Why a loop around ``mj_step`` and not ``mujoco.rollout`` or EnvPool
(docs/dmc.md, "physics=mujoco"): ``rollout`` returns neither the solver warm
start (without it the next call's Newton solve starts elsewhere and the
trajectory leaves dm_control's) nor the ``mj_step1`` quantities the
observation reads; EnvPool pins an older MuJoCo than the one dm_control
1.0.52 runs and steps its own copies of the suite.
"""

from __future__ import annotations

import atexit
import json
import os
import tempfile
import threading
import time
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from envs import core, host
from envs.dmc import native_host
from envs.dmc.base import DMCData, DMCEnv
from envs.dmc.native_host import STATE_SPEC

__all__ = ["HostPhysics", "NativeEnv", "STATE_SPEC", "check_workers", "reset_seed"]


def check_workers(workers: int | None) -> int:
    """``workers`` (``None``: the cores this process may use) as a positive int."""
    if workers is None:
        return host.usable_cpus()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"physics_workers={workers!r} must be an integer >= 1 "
                         "(host processes stepping physics=mujoco; null: one per core)")
    return workers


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


class HostSim:
    """The host side of one task: rows in, rows out (``native_host``).

    A call's rows run here (a dm_control env for resets and an ``MjData`` for
    steps, both of this process) or, where that has been faster (:meth:`_spread`),
    in ``min(workers, n)`` slices, one per worker process (started on first
    need), on rows in a buffer in shared memory (``native_host.Layout``) that
    grows with the largest call. Calls are serialised.
    """

    def __init__(self, domain: str, task: str, fields: dict, params: dict, sources: dict,
                 workers: int):
        self.domain, self.task, self.workers = domain, task, workers
        self.sources = sources
        self._env = native_host.load(domain, task)
        self.model: mujoco.MjModel = native_host.stepping_model(self._env)
        self._data = mujoco.MjData(self.model)
        self.n_sub_steps = int(self._env._n_sub_steps)
        self.nstate = int(mujoco.mj_stateSize(self.model, STATE_SPEC))
        self.nu = int(self.model.nu)
        self.layout = native_host.Layout(self.nstate, self.nu, fields, params)
        self._lock = threading.Lock()
        self._procs: list[host.WorkerProcess] = []
        self._capacity, self._path, self._fd, self._views = 0, None, None, None
        self._cost: dict[tuple[str, int, bool], float] = {}  # seconds per call (_spread)
        self._calls = 0

    # -- the shared buffer and the workers ------------------------------------
    def _reserve(self, n: int) -> None:
        """A buffer of at least ``n`` rows, mapped by every worker."""
        if n <= self._capacity:
            return
        capacity = max(n, 2 * self._capacity, 8)
        if hasattr(os, "memfd_create"):
            # An anonymous file: the workers open it through this process's fd
            # table, and it is gone with the last process that maps it, even
            # when this one is killed.
            fd = os.memfd_create(f"rcjax-{self.domain}")
            path = f"/proc/{os.getpid()}/fd/{fd}"
        else:
            fd, path = tempfile.mkstemp(prefix=f"rcjax-{self.domain}-")
        os.ftruncate(fd, self.layout.nbytes(capacity))
        buffer = np.memmap(path, np.uint8, "r+", shape=(self.layout.nbytes(capacity),))
        self._call(self._procs, [("attach", (path, capacity))] * len(self._procs))
        self._drop_buffer()
        self._capacity, self._path, self._fd = capacity, path, fd
        self._views = self.layout.views(buffer, capacity)

    def _drop_buffer(self) -> None:
        if self._path is not None:
            os.close(self._fd)  # the maps stay valid until dropped
            if not self._path.startswith("/proc/"):
                os.unlink(self._path)
            self._path = None

    def _start(self, k: int) -> None:
        """Worker processes ``0..k-1`` running (started together)."""
        spec = json.dumps({**self.layout.spec, "sources": self.sources})
        new = [host.WorkerProcess([native_host.__file__, "{fd}", self.domain, self.task, spec],
                                  f"physics=mujoco worker {i}", f"{self.domain}-{self.task}",
                                  WORKER_TIMEOUT_S)
               for i in range(len(self._procs), k)]
        try:
            for w in new:
                nstate = w.recv()
                if nstate != self.nstate:
                    raise host.HostEnvError(f"{w.label}: state size {nstate}, expected "
                                            f"{self.nstate}")
            if self._path is not None:
                self._call(new, [("attach", (self._path, self._capacity))] * len(new))
        except host.HostEnvError:
            for w in new:
                w.proc.kill()
            raise
        self._procs += new

    @staticmethod
    def _call(workers, messages) -> None:
        """Sends each worker its message, then collects every reply (so the
        protocol stays in step) and raises the first error."""
        for w, m in zip(workers, messages):
            w.send(m)
        errors = []
        for w in workers:
            try:
                w.recv()
            except host.HostEnvError as e:
                errors.append(e)
        if errors:
            raise errors[0]

    def _spread(self, kind: str, n: int) -> bool:
        """Whether ``n`` rows run on the workers rather than here: whichever of
        the two has cost less per call of this kind and size so far (each is
        tried once, and the slower one again every 256 calls, as timings
        drift). Only the wall time depends on it."""
        if min(self.workers, n) <= 1:
            return False
        here, there = (self._cost.get((kind, n, w)) for w in (False, True))
        if here is None or there is None:
            return here is not None
        self._calls += 1
        return (there < here) != (self._calls % 256 == 0)

    def _run(self, kind: str, n: int) -> None:
        """Rows ``0..n-1`` of the buffer, here or in slices over the workers."""
        spread = self._spread(kind, n)
        if spread:
            parts = min(self.workers, n)
            self._start(parts)
            bounds = np.linspace(0, n, parts + 1).astype(int)
        t = time.perf_counter()
        if spread:
            self._call(self._procs[:parts], [(kind, (int(lo), int(hi)))
                                             for lo, hi in zip(bounds[:-1], bounds[1:])])
        elif kind == "step":
            native_host.step_rows(self.model, self._data, self.n_sub_steps, self._views, 0, n)
        else:
            native_host.reset_rows(self._env, self.sources, self._views, 0, n)
        cost, key = time.perf_counter() - t, (kind, n, spread)
        self._cost[key] = cost if key not in self._cost else 0.8 * self._cost[key] + 0.2 * cost

    def _outputs(self, n: int):
        """Copies of the results (the buffer is the next call's once the lock is released)."""
        v = self._views
        return (to_words(v.state[:n].copy()), {k: a[:n].copy() for k, a in v.fields.items()},
                {k: a[:n].copy() for k, a in v.params.items()})

    # -- the two host functions (rows in, rows out) --------------------------
    def reset(self, seed: np.ndarray):
        """``seed [n]`` -> ``(state words [n, 2S], fields, task params)`` of
        dm_control's ``reset()`` with ``task.random = RandomState(seed)``."""
        n = seed.shape[0]
        with self._lock:
            self._reserve(n)
            self._views.seed[:n] = seed
            self._run("reset", n)
            return self._outputs(n)

    def step(self, words: np.ndarray, action: np.ndarray):
        """``(state words [n, 2S], action [n, nu])`` -> ``(state words, fields)``
        after dm_control's step with that action as the control."""
        n = words.shape[0]
        if words.shape[1:] != (2 * self.nstate,) or action.shape[1:] != (self.nu,):
            raise host.HostEnvError(
                f"{self.domain}-{self.task}: physics=mujoco step got states of shape "
                f"{words.shape[1:]} and actions of shape {action.shape[1:]}; expected "
                f"({2 * self.nstate},) and ({self.nu},)")
        with self._lock:
            self._reserve(n)
            self._views.start[:n] = from_words(words)
            self._views.ctrl[:n] = action
            self._run("step", n)
            return self._outputs(n)[:2]

    def close(self) -> None:
        with self._lock:
            for w in self._procs:
                w.close()
            self._procs = []
            self._drop_buffer()


_SIMS: dict[tuple, HostSim] = {}
WORKER_TIMEOUT_S = float(os.environ.get("RCJAX_MUJOCO_WORKER_TIMEOUT", "300"))


@atexit.register
def close_all() -> None:
    for sim in _SIMS.values():
        sim.close()


class NativeEnv(core.Env):
    """A DM Control task on MuJoCo C (``envs.make(name, physics="mujoco")``).

    The env contract of ``envs.core`` plus the MJX ports' comparison hooks
    (``observe``, ``rewards``, ``state_from_physics``); ``port`` is the MJX
    port whose observation and reward code it runs.
    """

    physics = "mujoco"

    def __init__(self, port_cls: type[DMCEnv], workers: int | None = None,
                 aux_formulation: str = "printed"):
        self.workers = check_workers(workers)
        port = port_cls(physics="faithful", aux_formulation=aux_formulation)
        self.port = port
        self.name, self.domain, self.task = port.name, port.domain, port.task
        self.observation_size, self.action_size = port.observation_size, port.action_size
        self.episode_length, self.n_sub_steps = port.episode_length, port.n_sub_steps
        self.fields = fields_read(port)
        key = (port_cls, self.workers)
        if key not in _SIMS:
            _SIMS[key] = HostSim(port.domain, port.task, self.fields, port.task_param_shapes,
                                 port.task_param_sources, self.workers)
        self.sim = _SIMS[key]
        self.mj_model = self.sim.model  # dm_control's model, as stepped
        assert self.sim.n_sub_steps == self.n_sub_steps, (self.name, self.sim.n_sub_steps)
        words = jax.ShapeDtypeStruct((2 * self.sim.nstate,), jnp.uint32)
        fields = {k: jax.ShapeDtypeStruct(s, jnp.float32) for k, s in self.fields.items()}
        task = {k: jax.ShapeDtypeStruct(s, jnp.float32) for k, s in port.task_param_shapes.items()}
        self._reset_shapes, self._step_shapes = (words, fields, task), (words, fields)

    # ------------------------------------------------------------- contract

    def reset(self, key: jax.Array) -> core.EnvState:
        words, fields, task = host.pure_rows(self.sim.reset, self._reset_shapes, reset_seed(key))
        data = DMCData(physics=HostPhysics(words, fields), task=task)
        return core.initial_state(data, self.port._observe(data))

    def step(self, state: core.EnvState, action: jax.Array) -> core.EnvState:
        action = jnp.asarray(action, jnp.float32)
        if action.shape != (self.action_size,):
            raise ValueError(f"{self.name}.step: action has shape {action.shape}, expected "
                             f"({self.action_size},) (one env; vmap for several)")
        # The raw action is the control, as dm_control sets it; MuJoCo clamps
        # it to ctrlrange, and r_aux is taken on that clamped control.
        words, fields = host.pure_rows(self.sim.step, self._step_shapes,
                                       state.data.physics.state, action)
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
