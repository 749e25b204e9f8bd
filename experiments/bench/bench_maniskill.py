"""Env steps/s of the ManiSkill3 bridge against ManiSkill stepped directly (CPU).

    python -m experiments.bench.bench_maniskill --env PickCubeMO-v1 --batch 1 4 --steps 500

Three ways to take the same random-action steps, per (task, batch):

* ``direct``: one ManiSkill env in this process, ``env.step`` in a Python loop
  (batch 1 only: the CPU backend holds one env per process);
* ``pool``: the bridge's worker processes driven from Python, no JAX
  (``HostPool.step``): what the process boundary costs;
* ``bridge``: the jitted ``lax.scan`` of ``prepare`` + ``step`` under ``vmap``
  that the trainer runs (two ordered ``io_callback`` per step), episodes
  auto-reset every 50 steps as in training.

Timings are steady state: each is run once to warm up (compile, start the
workers) and then timed. Prints one JSON line per measurement and a table.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

import envs
from envs.maniskill import worker
from envs.maniskill.tasks import TASKS


def bench_direct(name: str, steps: int) -> float:
    env, arm = worker.make_env(TASKS[name].maniskill_id)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, TASKS[name].action_size)).astype(np.float32)

    def run():
        for i in range(steps):
            if i % 50 == 0:
                worker.reset(env, arm, i)
            worker.step(env, arm, actions[i])

    run()
    t = time.perf_counter()
    run()
    elapsed = time.perf_counter() - t
    env.close()
    return steps / elapsed


def bench_pool(name: str, batch: int, steps: int) -> float:
    env = envs.make(name)
    pool = env.pool
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, batch, env.action_size)).astype(np.float32)

    def run():
        token = -np.ones(batch, np.int32)
        for i in range(steps):
            if i % 50 == 0:
                _, _, _, token = pool.prepare(np.ones(batch, np.float32), token,
                                              np.arange(batch) + i)
            pool.step(token, actions[i])

    run()
    t = time.perf_counter()
    run()
    return batch * steps / (time.perf_counter() - t)


def bench_bridge(name: str, batch: int, steps: int) -> tuple[float, float]:
    env = envs.make(name)

    def rollout(key):
        def body(s, k):
            s = env.prepare(s)
            k_act, k_reset = jax.random.split(k)
            n = env.step(s, jax.random.uniform(k_act, (env.action_size,), minval=-1.0,
                                               maxval=1.0))
            done = n.truncated > 0
            nxt = jax.tree.map(lambda x, y: jnp.where(done, x, y), env.reset(k_reset), n)
            return nxt, n.r_base

        return jax.lax.scan(body, env.reset(key), jax.random.split(key, steps))[1]

    fn = jax.jit(jax.vmap(rollout))
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    t = time.perf_counter()
    jax.block_until_ready(fn(keys))
    warmup = time.perf_counter() - t
    t = time.perf_counter()
    jax.block_until_ready(fn(jax.random.split(jax.random.PRNGKey(1), batch)))
    return batch * steps / (time.perf_counter() - t), warmup


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", nargs="+", default=["PickCubeMO-v1"], choices=list(TASKS))
    p.add_argument("--batch", nargs="+", type=int, default=[1, 4])
    p.add_argument("--steps", type=int, default=500, help="steps per env per timed call")
    args = p.parse_args()
    rows = []
    for name in args.env:
        direct = bench_direct(name, args.steps)
        for batch in args.batch:
            pool = bench_pool(name, batch, args.steps)
            bridge, warmup = bench_bridge(name, batch, args.steps)
            row = dict(env=name, batch=batch, steps=args.steps,
                       direct=round(direct, 1) if batch == 1 else None,
                       pool=round(pool, 1), bridge=round(bridge, 1),
                       bridge_warmup_s=round(warmup, 1), cpus=os.cpu_count(),
                       load=round(os.getloadavg()[0], 1), device=str(jax.devices()[0]))
            rows.append(row)
            print(json.dumps(row), flush=True)
    print(f"\n{'env':<22}{'batch':>6}{'direct':>9}{'pool':>9}{'bridge':>9}  env-steps/s")
    for r in rows:
        d = f"{r['direct']:.0f}" if r["direct"] else "-"
        print(f"{r['env']:<22}{r['batch']:>6}{d:>9}{r['pool']:>9.0f}{r['bridge']:>9.0f}")


if __name__ == "__main__":
    main()
