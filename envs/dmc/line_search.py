"""An early-exit loop for MJX's line search: the same iterates, fewer of them run.

MJX (3.17) runs the Newton solver's line search as ``_while_loop_scan``: a
``lax.scan`` of ``ls_iterations`` steps whose body is a ``lax.cond`` that
turns into a no-op once the search has converged (a scan so that the solver
stays reverse-differentiable). Under ``vmap``, as everywhere in rcjax, the
``cond`` becomes a ``select``: every one of the ``ls_iterations`` bodies is
computed, converged or not. A walker-run search converges after 3.8 of its
50 iterations on average (``experiments/diagnostics/solver_iterations.py``), so with
dm_control's settings almost all of that work is thrown away.

:func:`early_exit` is a ``lax.while_loop`` that stops when the search has
converged (for a vmapped batch: when its last member has), with the very
same iterates. XLA compiles the two loop bodies apart, so float32 rounding
may differ (walker-run's rollouts are bit-identical at XLA's default
optimisation level on the CPU; tests/test_dmc.py bounds the difference).
It is not reverse-differentiable, which no rcjax env needs.

:func:`use` selects it while an env's step or reset is traced. MJX reads the
function from its module at trace time, so the module attribute is replaced
once by a dispatcher that asks a context variable: outside :func:`use`
(and in other threads) MJX's own loop runs, unchanged.
"""

from __future__ import annotations

import contextlib
import contextvars

import jax
import jax.numpy as jnp

LOOPS = ("scan", "early_exit")

_mode: contextvars.ContextVar[str] = contextvars.ContextVar("rcjax_line_search", default="scan")
_mjx_loop = None  # MJX's own _while_loop_scan, once the dispatcher is installed


def early_exit(cond_fun, body_fun, init_val, max_iter):
    """``_while_loop_scan``'s result, as a while loop: at most ``max_iter``
    bodies, stopping at the first state where ``cond_fun`` is false."""

    def cond(carry):
        val, i = carry
        return (i < max_iter) & cond_fun(val)

    def body(carry):
        val, i = carry
        return body_fun(val), i + 1

    return jax.lax.while_loop(cond, body, (init_val, jnp.zeros((), jnp.int32)))[0]


def _dispatch(cond_fun, body_fun, init_val, max_iter):
    if _mode.get() == "early_exit":
        return early_exit(cond_fun, body_fun, init_val, max_iter)
    return _mjx_loop(cond_fun, body_fun, init_val, max_iter)


def _install() -> None:
    global _mjx_loop
    from mujoco.mjx._src import solver

    if _mjx_loop is not None:
        return
    if not callable(getattr(solver, "_while_loop_scan", None)):
        raise RuntimeError(
            "line_search='early_exit' needs mujoco.mjx._src.solver._while_loop_scan "
            "(mujoco-mjx 3.17); this MJX has none: use line_search='scan'")
    _mjx_loop = solver._while_loop_scan
    solver._while_loop_scan = _dispatch


def check(loop: str) -> str:
    """``loop`` if it is one of :data:`LOOPS`, else a one-line error."""
    if loop not in LOOPS:
        raise ValueError(f"line_search={loop!r} is not allowed; choose one of: {', '.join(LOOPS)}")
    return loop


@contextlib.contextmanager
def use(loop: str):
    """Trace MJX calls inside this block with the line-search ``loop``
    (``"scan"``: MJX's own; ``"early_exit"``: :func:`early_exit`)."""
    if check(loop) == "early_exit":
        _install()
    token = _mode.set(loop)
    try:
        yield
    finally:
        _mode.reset(token)
