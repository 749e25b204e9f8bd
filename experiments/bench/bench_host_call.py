"""Where a ``physics=mujoco`` env step's time goes: the host's rows against the
callback that carries them.

    python -m experiments.bench.bench_host_call --env walker-run cheetah-run --batch 1 8 64

Per (env, batch), microseconds per env step (one host call for the batch):

* ``step_us``: the whole vmapped step in a jitted ``lax.scan`` (the trainer's
  way), observation and reward included;
* ``host_us``: the host function alone on the same rows, called from Python
  (MuJoCo's steps, the workers' round trip where it spreads the rows);
* ``empty_us``: an ``envs.host.pure_rows`` call in a scan that moves the same
  words each way and does nothing on the host (the device-host round trip,
  its copies and the Python callback);
* ``rest_us = step_us - host_us - empty_us``: what the compiled program adds
  (observation, reward, the scan).
"""

from __future__ import annotations

import argparse
import itertools
import time

import jax
import jax.numpy as jnp
import numpy as np

import envs
from envs import host
from experiments.bench import records


def _per_step(fn, *args, steps: int) -> float:
    jax.block_until_ready(fn(*args))  # compile and warm up
    t = time.perf_counter()
    jax.block_until_ready(fn(*args))
    return (time.perf_counter() - t) / steps * 1e6


def measure(name: str, batch: int, steps: int, workers: int | None = None) -> dict:
    env = envs.make(name, physics="mujoco", workers=workers)
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    state = jax.jit(jax.vmap(env.reset))(keys)
    actions = jax.random.uniform(jax.random.PRNGKey(1), (steps, batch, env.action_size),
                                 minval=-1.0, maxval=1.0)

    @jax.jit
    def rollout(state, actions):
        return jax.lax.scan(lambda s, a: (jax.vmap(env.step)(s, a), None), state, actions)[0]

    step_us = _per_step(rollout, state, actions, steps=steps)

    words = np.asarray(state.data.physics.state)
    acts = np.asarray(actions[0])
    env.sim.step(words, acts)
    t = time.perf_counter()
    for _ in range(steps):
        env.sim.step(words, acts)
    host_us = (time.perf_counter() - t) / steps * 1e6

    row_in = words.shape[1] + env.action_size
    row_out = sum(int(np.prod(s.shape)) for s in jax.tree.leaves(env._step_shapes))
    shape = jax.ShapeDtypeStruct((row_out,), jnp.uint32)

    def nothing(x):
        return np.zeros((x.shape[0], row_out), np.uint32)

    @jax.jit
    def empty(x):
        def body(c, _):
            y = jax.vmap(lambda r: host.pure_rows(nothing, shape, r))(c)
            return c + y[:, :1].astype(c.dtype), None
        return jax.lax.scan(body, x, None, length=steps)[0]

    empty_us = _per_step(empty, jnp.zeros((batch, row_in), jnp.uint32), steps=steps)
    return {"env": name, "batch": batch, "steps": steps, "workers": env.sim.workers,
            "step_us": round(step_us, 1), "host_us": round(host_us, 1),
            "empty_us": round(empty_us, 1),
            "rest_us": round(step_us - host_us - empty_us, 1),
            "env_steps_per_s": round(batch / step_us * 1e6, 1)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", nargs="+", default=["walker-run", "cheetah-run"])
    p.add_argument("--batch", type=int, nargs="+", default=[1, 8, 64])
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--workers", type=int, default=None, help="physics_workers (default: cores)")
    p.add_argument("--out", default=None)
    args = p.parse_args()
    device = jax.devices()[0]
    kind = getattr(device, "device_kind", device.platform)
    results = []
    for name, b in itertools.product(args.env, args.batch):
        records.record(results, {**measure(name, b, args.steps, args.workers), "device": kind},
                       args.out)
    print("\n" + records.table(results, [
        ("env", -18, "env", ""), ("batch", 6, "batch", "d"), ("workers", 8, "workers", "d"),
        ("step us", 9, "step_us", ".0f"), ("host us", 9, "host_us", ".0f"),
        ("empty us", 9, "empty_us", ".0f"), ("rest us", 8, "rest_us", ".0f"),
        ("env-steps/s", 12, "env_steps_per_s", ".0f"), ("device", -24, "device", "")]))


if __name__ == "__main__":
    main()
