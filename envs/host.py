"""Host-stepped environments: NumPy code on the host, called on a whole batch
of rows from jitted, scanned and vmapped JAX code (SPEC sections 4 and 6).

Two kinds of host function, one call per env step for every run of a sweep:

* :func:`pure_rows`, for a **stateless** host (``physics=mujoco``: the physics
  state travels in the JAX ``EnvState``; the host maps rows to rows and keeps
  nothing). A ``jax.pure_callback`` with ``vmap_method="broadcast_all"``:
  under any number of nested vmaps (runs, and a pool of resets inside a
  run) the host sees every row in one call, as ``[n, ...]`` arrays, and the
  rows travel as one array each way.
* :func:`ordered_rows`, for a **stateful** host (ManiSkill's worker processes
  hold the envs): an *ordered* ``io_callback``, which JAX will not batch, so a
  ``custom_vmap`` gives it a batching rule that passes all ``N`` rows of one
  ``vmap`` to one call. Unbatched, the host sees a batch of one.

Both report a :class:`HostEnvError` as one line on stderr before JAX wraps it
in its own traceback. :class:`WorkerProcess` is a host env's worker: a fresh
interpreter (forking a process that runs JAX is unsafe) on a socket, whose
death or silence becomes a ``HostEnvError`` naming it.
"""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection

import jax
import jax.numpy as jnp
import numpy as np
from jax import custom_batching
from jax.experimental import io_callback

__all__ = ["HostEnvError", "WorkerProcess", "ordered_rows", "pure_rows"]


def usable_cpus() -> int:
    """The cores this process may run on: its CPU affinity, which a container
    or ``taskset`` can set below the machine's ``os.cpu_count()``."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


class HostEnvError(RuntimeError):
    """A host env failed (a dead worker, a wrong action shape, an env error)."""


class WorkerProcess:
    """``python SCRIPT ...`` with a socket to it (``{fd}`` in ``args`` is its end).

    ``send`` never raises (a dead worker is reported by ``recv``); ``recv``
    returns the payload of the next ``("ok", payload)`` and raises
    ``HostEnvError`` on an error reply, a death (with the worker's last stderr
    line) or no reply within ``timeout_s``.
    """

    def __init__(self, args: Sequence[str], name: str, what: str, timeout_s: float,
                 env: dict | None = None):
        """``name`` and ``what`` label it in errors: "``name`` (``what``, pid N) died"."""
        self.name, self.what, self.timeout_s = name, what, timeout_s
        self.label = f"{name} ({what})"
        parent, child = socket.socketpair()
        self.log = tempfile.TemporaryFile(mode="w+")  # the worker's stderr, for error messages
        env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", **(env or {}))
        argv = [a.replace("{fd}", str(child.fileno())) for a in args]
        self.proc = subprocess.Popen(
            [sys.executable, *argv], pass_fds=[child.fileno()], stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL, stderr=self.log, env=env, close_fds=True)
        child.close()
        self.conn = Connection(parent.detach())

    def send(self, msg) -> None:
        try:
            self.conn.send(msg)
        except (BrokenPipeError, ConnectionResetError, OSError):
            pass  # reported by recv(), which sees the exit code

    def recv(self):
        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                if self.conn.poll(0.5):
                    status, payload = self.conn.recv()
                    break
            except (EOFError, OSError):
                self.proc.wait(timeout=5)
                raise HostEnvError(self._died()) from None
            if self.proc.poll() is not None:
                raise HostEnvError(self._died())
            if time.monotonic() > deadline:
                raise HostEnvError(f"{self.name} ({self.what}, pid {self.proc.pid}) did not "
                                   f"answer within {self.timeout_s:.0f} s")
        if status != "ok":
            raise HostEnvError(f"{self.label}: {payload}")
        return payload

    def _died(self) -> str:
        self.log.seek(0)
        lines = [ln.strip() for ln in self.log.read().splitlines() if ln.strip()]
        last = f"; its last stderr line: {lines[-1]}" if lines else ""
        return (f"{self.name} ({self.what}, pid {self.proc.pid}) died (exit code "
                f"{self.proc.returncode}){last}")

    def close(self) -> None:
        self.send(("close", None))
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.conn.close()
        self.log.close()


def _reporting(fn: Callable) -> Callable:
    """``fn`` on NumPy arguments; a ``HostEnvError`` is printed as one line first."""

    def wrapped(*args):
        try:
            return fn(*[np.asarray(a) for a in args])
        except HostEnvError as e:
            print(f"rcjax: error: {e} (the run's last checkpoint is unaffected; continue "
                  f"with resume=RUN_DIR)", file=sys.stderr, flush=True)
            raise

    return wrapped


def _words(x) -> jax.Array:
    x = jnp.asarray(x)
    if x.dtype.itemsize != 4:
        raise TypeError(f"pure_rows passes 4-byte dtypes only, not {x.dtype}")
    return jax.lax.bitcast_convert_type(x, jnp.uint32).ravel()


def pure_rows(host_fn: Callable, out_shapes, *args):
    """``host_fn`` over every row of ``args``, from jitted and (nested) vmapped code.

    Called on one row (``args`` as one env sees them); under vmaps,
    whatever batch axes there are become one rows axis, so ``host_fn`` gets
    ``[n, ...]`` NumPy arrays (``n = 1`` unbatched) and returns a pytree of
    ``[n, ...]`` arrays matching ``out_shapes``, the pytree of one row's
    ``ShapeDtypeStruct``. The arguments travel to the host as one array and
    the results back as one (4-byte dtypes, bit-cast to uint32 words): one
    transfer each way per call. ``host_fn`` must be a function of its
    arguments alone: JAX may call it once per trace point or drop an unused
    call.
    """
    host = _reporting(host_fn)
    shapes = [(jnp.shape(a), jnp.asarray(a).dtype) for a in args]
    in_sizes = [math.prod(s) for s, _ in shapes]
    out_leaves, out_tree = jax.tree.flatten(out_shapes)
    out_sizes = [math.prod(s.shape) for s in out_leaves]

    def rows(packed):
        lead = packed.shape[:-1]
        flat = packed.reshape(-1, packed.shape[-1])
        parts = np.split(flat, np.cumsum(in_sizes)[:-1], axis=1)
        xs = [p.view(dtype).reshape(-1, *shape) for p, (shape, dtype) in zip(parts, shapes)]
        out = jax.tree.leaves(host(*xs))
        words = [np.ascontiguousarray(o, s.dtype).reshape(flat.shape[0], -1).view(np.uint32)
                 for o, s in zip(out, out_leaves)]
        return np.concatenate(words, axis=1).reshape(*lead, sum(out_sizes))

    packed = jnp.concatenate([_words(a) for a in args])
    words = jax.pure_callback(rows, jax.ShapeDtypeStruct((sum(out_sizes),), jnp.uint32),
                              packed, vmap_method="broadcast_all")
    parts = jnp.split(words, np.cumsum(out_sizes)[:-1])
    leaves = [jax.lax.bitcast_convert_type(p, s.dtype).reshape(s.shape)
              for p, s in zip(parts, out_leaves)]
    return jax.tree.unflatten(out_tree, leaves)


def ordered_rows(host_fn: Callable, out_shapes: Callable[[int], object], *args):
    """``host_fn`` over the whole runs batch, in order, from jitted code and one ``vmap``.

    ``out_shapes(n)`` gives the result's ``ShapeDtypeStruct`` pytree for ``n``
    rows. Unbatched, ``host_fn`` sees ``n = 1``; under one ``vmap`` of size
    ``N`` it sees all ``N`` rows at once, in one ordered callback.
    """
    host = _reporting(host_fn)

    @custom_batching.custom_vmap
    def call(*xs):
        out = io_callback(host, out_shapes(1), *[x[None] for x in xs], ordered=True)
        return jax.tree.map(lambda o: o[0], out)

    @call.def_vmap
    def call_batched(axis_size, in_batched, *xs):
        xs = [x if b else jnp.broadcast_to(x, (axis_size, *x.shape))
              for x, b in zip(xs, in_batched)]
        out = io_callback(host, out_shapes(axis_size), *xs, ordered=True)
        return out, jax.tree.map(lambda _: True, out)

    return call(*args)
