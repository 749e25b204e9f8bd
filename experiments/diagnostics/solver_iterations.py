r"""How many iterations MJX's constraint solver and its line search take (issue 6).

    python -m experiments.diagnostics.solver_iterations --env walker-run cheetah-run \
        --batch 1 8 64 --steps 100
    python -m experiments.diagnostics.solver_iterations --env walker-run --batch 1 64 \
        --actions uniform policy

Under ``vmap`` a loop runs until its slowest member has converged, so a
batch of B envs pays ``max_b`` iterations where one env pays its own; MJX's
line search, a ``scan`` of no-op-once-converged bodies, pays its cap
(``ls_iterations``) always. This counts, on a random-action rollout, the
final iteration count of every Newton solve (``solver_niter``) and every line
search (``ls_iter``), read back through debug callbacks (MJX returns neither
in ``Data``). A diagnostic, not part of the library: it swaps the ``jax``
that ``mujoco.mjx._src.solver`` sees for one whose ``lax.while_loop``
reports its count, and wraps the module's ``_while_loop_scan``; the rollout
uses MJX's own (scan) line search, which takes the same iterates as the
early exit (``envs/dmc/line_search.py``).

``--actions policy`` takes the actions from the trainer's freshly
initialised SAC actor (one actor for the batch, sampled as in collection)
instead of uniform ones: what the env phase of ``bench_phases`` and its
collection phase ask of the solver.
"""

from __future__ import annotations

import argparse
import json
import types

import jax
import numpy as np

import envs
from experiments.bench.bench_envs import build
from rcjax import sac
from rcjax.config import resolve
from rcjax.defaults import flat_defaults
from rcjax.trainer import init_keys

_records: dict[str, list[np.ndarray]] = {"newton": [], "line_search": []}


def _instrument_solver() -> None:
    from mujoco.mjx._src import solver

    def report(kind, n):
        jax.debug.callback(lambda n: _records[kind].append(np.asarray(n)), n)

    real_while = jax.lax.while_loop

    def while_loop(cond, body, init):
        out = real_while(cond, body, init)
        if hasattr(out, "solver_niter"):  # the Newton / CG loop, not others
            report("newton", out.solver_niter)
        return out

    lax = types.SimpleNamespace(**{k: getattr(jax.lax, k) for k in dir(jax.lax)
                                   if not k.startswith("__")})
    lax.while_loop = while_loop
    fake = types.SimpleNamespace(**{k: getattr(jax, k) for k in dir(jax) if not k.startswith("__")})
    fake.lax = lax
    solver.jax = fake

    real_scan = solver._while_loop_scan

    def line_search_loop(cond_fun, body_fun, init_val, max_iter):
        out = real_scan(cond_fun, body_fun, init_val, max_iter)
        report("line_search", out.ls_iter)
        return out

    solver._while_loop_scan = line_search_loop


def _stats(records: list[np.ndarray], batch: int, cap: int) -> dict:
    # Under vmap a debug callback is called once per env, in order, with a
    # scalar; unbatched, once per loop.
    n = np.concatenate([np.ravel(r) for r in records]).reshape(-1, batch)  # [loops, batch]
    return {"loops": len(n), "mean_per_env": round(float(n.mean()), 3), "max_any": int(n.max()),
            "p99_per_env": float(np.percentile(n, 99)),
            "trips_per_loop": round(float(n.max(axis=1).mean()), 3),
            "share_at_cap": round(float((n >= cap).mean()), 4)}


def build_policy(name: str, batch: int, steps: int, physics: str):
    """As ``bench_envs.build``, with the actions of the trainer's initial SAC actor."""
    exp = resolve(flat_defaults(env=name, seeds=1, physics=physics))
    cfg, hp = exp.train.agent, jax.tree.map(lambda x: x[0], exp.hparams.agent)
    # The trainer's env (its kwargs), with MJX's own line search as count() needs.
    env = envs.make(name, **{**exp.env_kwargs, "line_search": "scan"})
    k_agent = init_keys(exp.keys()[0]).agent
    agent = sac.init(k_agent, env.observation_size, env.action_size, cfg, hp)

    def act(obs, key, action_size):
        keys = jax.random.split(key, obs.shape[0])
        return jax.vmap(lambda o, k: sac.act(agent, o, k, cfg, hp))(obs, keys)

    return build(name, batch, steps, action_fn=act, env=env)


def count(name: str, batch: int, steps: int, physics: str, actions: str = "uniform") -> dict:
    # Traced after _instrument_solver, with MJX's own (scan) line search.
    if actions == "policy":
        compiled, state, _, env = build_policy(name, batch, steps, physics)
    else:
        compiled, state, _, env = build(name, batch, steps, physics, "scan")
    for r in _records.values():  # what the reset ran (cheetah settles for 199 steps)
        r.clear()
    jax.block_until_ready(compiled(state, jax.random.PRNGKey(1)))
    opt = env.model.opt
    out = {"env": name, "physics": physics, "actions": actions, "batch": batch, "steps": steps,
           "newton_cap": int(opt.iterations), "line_search_cap": int(opt.ls_iterations)}
    caps = {"newton": out["newton_cap"], "line_search": out["line_search_cap"]}
    for kind, records in _records.items():
        if records:
            out[kind] = _stats(records, batch, caps[kind])
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", nargs="+", default=["walker-run"])
    p.add_argument("--batch", type=int, nargs="+", default=[1, 64])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--physics", nargs="+", default=["fast"])
    p.add_argument("--actions", nargs="+", default=["uniform"], choices=["uniform", "policy"],
                   help="uniform random, or the trainer's initial SAC actor")
    args = p.parse_args()
    _instrument_solver()
    for name in args.env:
        for physics in args.physics:
            for b in args.batch:
                for actions in args.actions:
                    print(json.dumps(count(name, b, args.steps, physics, actions)), flush=True)


if __name__ == "__main__":
    main()
