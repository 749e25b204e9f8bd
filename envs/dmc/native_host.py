"""The host side of ``physics="mujoco"`` (``native.py``): rows of envs stepped and
reset with MuJoCo C and dm_control, in this process or in worker processes.

It imports no JAX: the same functions run in the trainer's process (one
slice of rows) and in each worker (``python native_host.py FD DOMAIN TASK
LAYOUT``, a fresh interpreter), which reads its rows from and writes its
results to a buffer in shared memory that both map (:class:`Layout`). Worker
processes, not threads, because every MuJoCo call of a row is a GIL hand-off
(docs/dmc.md, "physics=mujoco").

Protocol over the socket (``envs.host.WorkerProcess``): after loading the task
the worker sends ``("ok", nstate)``, then answers each command with
``("ok", None)`` or ``("error", one line)``:

* ``("attach", (path, capacity))``: map the shared buffer of ``capacity`` rows
* ``("step", (lo, hi))`` / ``("reset", (lo, hi))``: rows ``lo`` to ``hi - 1``
* ``("close", None)``: exit
"""

from __future__ import annotations

import copy
import os
import signal
from types import SimpleNamespace

import mujoco
import numpy as np

# What one env's state is (mj_getState / mj_setState): time, qpos, qvel, act,
# actuator history, plugin state, and qacc_warmstart, which the constraint
# solver starts from (the same converged step from another start differs in
# the last bits, and contacts grow that).
STATE_SPEC = int(mujoco.mjtState.mjSTATE_FULLPHYSICS | mujoco.mjtState.mjSTATE_WARMSTART)


def load(domain: str, task: str):
    """dm_control's environment of the task, reset once (so its per-episode
    writes into the model, e.g. finger-spin's hinge damping, are made)."""
    from dm_control import suite

    env = suite.load(domain, task)
    env.reset()
    return env


def stepping_model(env) -> mujoco.MjModel:
    """A copy of ``env``'s model to step with: ``env`` writes the next episodes'
    targets into its own at each reset."""
    return copy.deepcopy(env.physics.model.ptr)


def read_task_params(model: mujoco.MjModel, sources: dict) -> dict:
    """Per-episode task parameters where dm_control's ``initialize_episode``
    writes them: ``{name: (kind, object, attribute, indices)}``, e.g.
    ``("site", "target", "pos", (0, 2))`` reads ``model.site("target").pos[[0, 2]]``."""
    return {name: np.asarray(getattr(getattr(model, kind)(obj), attr)[list(idx)], np.float32)
            for name, (kind, obj, attr, idx) in sources.items()}


def write_task_params(model: mujoco.MjModel, sources: dict, task: dict) -> None:
    """The inverse of :func:`read_task_params`."""
    for name, (kind, obj, attr, idx) in sources.items():
        getattr(getattr(model, kind)(obj), attr)[list(idx)] = np.asarray(task[name])


class Layout:
    """The rows' inputs and outputs in one buffer of ``capacity`` rows.

    Inputs: ``seed`` (uint32, resets), ``start`` (float64 states) and ``ctrl``
    (float64 controls); outputs: ``state`` (float64), every field the
    observation reads and every task parameter (float32, their own shapes).
    """

    def __init__(self, nstate: int, nu: int, fields: dict, params: dict):
        self.spec = {"nstate": nstate, "nu": nu, "fields": fields, "params": params}
        self.arrays = [("seed", np.uint32, ()), ("start", np.float64, (nstate,)),
                       ("ctrl", np.float64, (nu,)), ("state", np.float64, (nstate,))]
        self.arrays += [(f"field.{k}", np.float32, tuple(s)) for k, s in fields.items()]
        self.arrays += [(f"param.{k}", np.float32, tuple(s)) for k, s in params.items()]

    def _offsets(self, capacity: int):
        offset = 0
        for name, dtype, shape in self.arrays:
            size = capacity * int(np.prod(shape, dtype=int)) * np.dtype(dtype).itemsize
            yield name, dtype, shape, offset
            offset += -(-size // 64) * 64  # 64-byte aligned

    def nbytes(self, capacity: int) -> int:
        *_, (name, dtype, shape, offset) = self._offsets(capacity)
        return offset + capacity * int(np.prod(shape, dtype=int)) * np.dtype(dtype).itemsize

    def views(self, buffer, capacity: int) -> SimpleNamespace:
        v = SimpleNamespace(fields={}, params={})
        for name, dtype, shape, offset in self._offsets(capacity):
            a = np.ndarray((capacity, *shape), dtype, buffer, offset)
            kind, _, key = name.partition(".")
            if key:
                getattr(v, {"field": "fields", "param": "params"}[kind])[key] = a
            else:
                setattr(v, name, a)
        return v


def _read_fields(d: mujoco.MjData, i: int, fields: dict) -> None:
    for name, out in fields.items():
        out[i] = getattr(d, name).reshape(out.shape[1:])


def step_rows(model, data, n_sub_steps: int, v: SimpleNamespace, lo: int, hi: int) -> None:
    """dm_control's step of rows ``lo:hi``: from ``v.start`` with control ``v.ctrl``,
    ``mj_step`` x ``n_sub_steps`` then ``mj_step1`` (``Physics.step``'s
    ``mj_step2``, ``mj_step`` x (n - 1), ``mj_step1`` are the same computations
    on the same state); the new state and fields into ``v``."""
    for i in range(lo, hi):
        mujoco.mj_setState(model, data, v.start[i], STATE_SPEC)
        data.ctrl[:] = v.ctrl[i]
        mujoco.mj_step(model, data, n_sub_steps)
        mujoco.mj_step1(model, data)
        mujoco.mj_getState(model, data, v.state[i], STATE_SPEC)
        _read_fields(data, i, v.fields)


def reset_rows(env, sources: dict, v: SimpleNamespace, lo: int, hi: int) -> None:
    """dm_control's ``reset()`` of rows ``lo:hi``, the task's ``RandomState``
    seeded with ``v.seed``; state, fields and task parameters into ``v``."""
    physics = env.physics
    m, d = physics.model.ptr, physics.data.ptr
    for i in range(lo, hi):
        env.task._random = np.random.RandomState(int(v.seed[i]))
        env.reset()
        mujoco.mj_getState(m, d, v.state[i], STATE_SPEC)
        _read_fields(d, i, v.fields)
        for k, p in read_task_params(m, sources).items():
            v.params[k][i] = p


def serve(conn, domain: str, task: str, spec: dict) -> None:
    """A worker's loop (see the module docstring)."""
    # Ctrl-C and a scheduler's SIGTERM reach the whole process group; the
    # trainer's first one means "finish the chunk and checkpoint", which needs
    # its workers. The trainer closes them; without it, the socket's EOF does.
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)
    env = load(domain, task)
    model = stepping_model(env)
    data = mujoco.MjData(model)
    n_sub_steps = int(env._n_sub_steps)
    layout = Layout(spec["nstate"], spec["nu"], spec["fields"], spec["params"])
    sources = {k: tuple(s) for k, s in spec["sources"].items()}
    conn.send(("ok", int(mujoco.mj_stateSize(model, STATE_SPEC))))
    views, mapped = None, None
    while True:
        try:
            cmd, arg = conn.recv()
        except (EOFError, OSError):  # the trainer is gone
            break
        if cmd == "close":
            break
        try:
            if cmd == "attach":
                path, capacity = arg
                mapped = np.memmap(path, np.uint8, "r+", shape=(layout.nbytes(capacity),))
                views = layout.views(mapped, capacity)
            elif cmd == "step":
                step_rows(model, data, n_sub_steps, views, *arg)
            elif cmd == "reset":
                reset_rows(env, sources, views, *arg)
            else:
                raise ValueError(f"unknown command {cmd!r}")
            conn.send(("ok", None))
        except BaseException as e:
            conn.send(("error", f"{type(e).__name__}: {e}"))


if __name__ == "__main__":
    # Started by native.py as ``python native_host.py FD DOMAIN TASK LAYOUT_JSON``.
    import json
    import sys
    from multiprocessing.connection import Connection

    os.environ.setdefault("MUJOCO_GL", "disable")
    fd, domain_name, task_name, layout_json = sys.argv[1:5]
    serve(Connection(int(fd)), domain_name, task_name, json.loads(layout_json))
