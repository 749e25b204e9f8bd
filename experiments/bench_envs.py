"""Env steps/s of each environment at several batch sizes (random actions).

    python -m experiments.bench_envs --env walker-run pendulum-swingup --batch 1 32 256 4096

The timed loop is one jitted ``lax.scan`` of ``--steps`` vmapped steps, after
a warm-up call that compiles it; compile time is reported apart.
"""

from __future__ import annotations

import argparse
import json
import time

import jax

import envs


def measure(name: str, batch: int, steps: int) -> dict:
    env = envs.make(name)
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    state = jax.jit(jax.vmap(env.reset))(keys)

    @jax.jit
    def rollout(state, key):
        def body(state, k):
            a = jax.random.uniform(k, (batch, env.action_size), minval=-1.0, maxval=1.0)
            return jax.vmap(env.step)(state, a), None

        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    t = time.perf_counter()
    state = jax.block_until_ready(rollout(state, jax.random.PRNGKey(1)))
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    state = jax.block_until_ready(rollout(state, jax.random.PRNGKey(2)))
    elapsed = time.perf_counter() - t
    return {"env": name, "batch": batch, "steps": steps, "compile_s": round(compile_s, 2),
            "env_steps_per_s": round(batch * steps / elapsed, 1)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", nargs="+", default=envs.names())
    p.add_argument("--batch", type=int, nargs="+", default=[1, 32, 256, 4096])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--out", default=None)
    args = p.parse_args()
    device = jax.devices()[0]
    results = []
    for name in args.env:
        for b in args.batch:
            r = measure(name, b, args.steps)
            r["device"] = getattr(device, "device_kind", device.platform)
            results.append(r)
            print(json.dumps(r), flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(results, f, indent=1)
    print(f"\n{'env':<20}{'batch':>7}{'compile s':>10}{'env-steps/s':>14}  device")
    for r in results:
        print(f"{r['env']:<20}{r['batch']:>7}{r['compile_s']:>10.1f}"
              f"{r['env_steps_per_s']:>14.0f}  {r['device']}")


if __name__ == "__main__":
    main()
