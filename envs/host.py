"""Host-stepped environments: NumPy code on the host, called on a whole batch
of rows from jitted, scanned and vmapped JAX code (SPEC sections 4 and 6).

Two kinds of host function, one call per env step for every run of a sweep:

* :func:`pure_rows`, for a **stateless** host (``physics=mujoco``: the physics
  state travels in the JAX ``EnvState``; the host maps rows to rows and keeps
  nothing). A ``jax.pure_callback`` with ``vmap_method="broadcast_all"``:
  under any number of nested ``vmap``\\ s (runs, and a pool of resets inside a
  run) the host sees every row in one call, as ``[n, ...]`` arrays.
* :func:`ordered_rows`, for a **stateful** host (ManiSkill's worker processes
  hold the envs): an *ordered* ``io_callback``, which JAX will not batch, so a
  ``custom_vmap`` gives it a batching rule that passes all ``N`` rows of one
  ``vmap`` to one call. Unbatched, the host sees a batch of one.

Both report a :class:`HostEnvError` as one line on stderr before JAX wraps it
in its own traceback.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax import custom_batching
from jax.experimental import io_callback

__all__ = ["HostEnvError", "ordered_rows", "pure_rows"]


class HostEnvError(RuntimeError):
    """A host env failed (a dead worker, a wrong action shape, an env error)."""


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


def pure_rows(host_fn: Callable, out_shapes, args: Sequence, row_ndims: Sequence[int]):
    """``host_fn`` over every row of ``args``, from jitted and (nested) vmapped code.

    ``args[i]`` has ``row_ndims[i]`` dimensions per row; whatever leads them
    (nothing, or the axes of enclosing ``vmap``\\ s) is flattened into one rows
    axis, so ``host_fn`` gets ``[n, ...]`` NumPy arrays (``n = 1`` unbatched)
    and returns a pytree of ``[n, ...]`` arrays matching ``out_shapes``, the
    pytree of one row's ``ShapeDtypeStruct``. ``host_fn`` must be a function
    of its arguments alone: JAX may call it once per trace point or drop an
    unused call.
    """
    host = _reporting(host_fn)

    def rows(*xs):
        lead = xs[0].shape[: xs[0].ndim - row_ndims[0]]
        flat = [x.reshape((-1, *x.shape[x.ndim - k:])) for x, k in zip(xs, row_ndims)]
        out = host(*flat)
        return jax.tree.map(lambda o, s: np.array(o, s.dtype).reshape(*lead, *s.shape),
                            out, out_shapes)

    return jax.pure_callback(rows, out_shapes, *args, vmap_method="broadcast_all")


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
