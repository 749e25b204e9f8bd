"""How many Newton iterations MJX's constraint solver takes per MuJoCo step (issue 6).

    python -m experiments.solver_iterations --env walker-run cheetah-run --batch 1 64 --steps 200

Under ``vmap`` the solver's ``while`` loop runs until its slowest member has
converged, so a batch of B envs pays ``max_b`` iterations on every MuJoCo
step where one env pays its own. This counts both on a random-action
rollout: the final ``solver_niter`` of every solve is read back through a
debug callback (MJX does not return it in ``Data``). A diagnostic, not part
of the library: it swaps the ``jax`` that ``mujoco.mjx._src.solver`` sees
for one whose ``lax.while_loop`` reports its final iteration count.
"""

from __future__ import annotations

import argparse
import json
import types

import jax
import numpy as np

import envs
from experiments.bench_envs import build

_records: list[np.ndarray] = []


def _instrument_solver() -> None:
    from mujoco.mjx._src import solver

    real = jax.lax.while_loop

    def while_loop(cond, body, init):
        out = real(cond, body, init)
        if hasattr(out, "solver_niter"):  # the Newton / CG loop, not others
            jax.debug.callback(lambda n: _records.append(np.asarray(n)), out.solver_niter)
        return out

    lax = types.SimpleNamespace(**{k: getattr(jax.lax, k) for k in dir(jax.lax)
                                   if not k.startswith("__")})
    lax.while_loop = while_loop
    fake = types.SimpleNamespace(**{k: getattr(jax, k) for k in dir(jax) if not k.startswith("__")})
    fake.lax = lax
    solver.jax = fake


def count(name: str, batch: int, steps: int, physics: str) -> dict:
    compiled, state, _ = build(name, batch, steps, physics)  # traced after _instrument_solver
    _records.clear()
    jax.block_until_ready(compiled(state, jax.random.PRNGKey(1)))
    # Under vmap the debug callback is called once per env, in order, with a
    # scalar; unbatched, once per solve.
    n = np.concatenate([np.ravel(r) for r in _records]).reshape(-1, batch)  # [solves, batch]
    per_env, trip = n.mean(), n.max(axis=1).mean()
    return {"env": name, "physics": physics, "batch": batch, "solves": len(n),
            "iterations_cap": int(envs.make(name, physics=physics).model.opt.iterations),
            "mean_per_env": round(float(per_env), 3), "max_any": int(n.max()),
            "p99_per_env": float(np.percentile(n, 99)),
            "loop_trips_per_solve": round(float(trip), 3),
            "trips_over_mean": round(float(trip / per_env), 3)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", nargs="+", default=["walker-run"])
    p.add_argument("--batch", type=int, nargs="+", default=[1, 64])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--physics", default="fast")
    args = p.parse_args()
    _instrument_solver()
    for name in args.env:
        for b in args.batch:
            print(json.dumps(count(name, b, args.steps, args.physics)), flush=True)


if __name__ == "__main__":
    main()
