"""The compute floor of an agent-step: FLOPs over the measured matmul rate.

    python -m experiments.bench.bench_floor --env walker-run mobile-robot

FLOPs come from XLA's own cost analysis of the compiled programs (one
gradient step at the protocol's batch, one policy action, one env step); the
rate is that of a large float32 matmul timed on the same device, at JAX's
default precision (the precision the networks use). ``floor_agent_steps_per_s``
is what a run would reach if every FLOP ran at that rate with no overhead: the
benchmark tables put each trainer's figure beside it.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp

import envs
from rcjax import buffer as rb
from rcjax.config import resolve
from rcjax.defaults import flat_defaults
from rcjax.trainer import ALGORITHMS


def flops(fn, *args) -> float:
    """XLA's FLOP count of ``jit(fn)(*args)`` (0 where the backend has no count)."""
    cost = jax.jit(fn).lower(*args).compile().cost_analysis()
    if isinstance(cost, (list, tuple)):  # older JAX: one dict per device
        cost = cost[0]
    return float((cost or {}).get("flops", 0.0))


def matmul_rate(n: int = 8192, repeats: int = 10) -> float:
    """FLOP/s of an ``n x n`` float32 matmul (default precision), steady state."""
    a = jax.random.normal(jax.random.PRNGKey(0), (n, n), jnp.float32)
    f = jax.jit(lambda x: x @ x)
    jax.block_until_ready(f(a))
    t = time.perf_counter()
    for _ in range(repeats):
        out = f(a)
    jax.block_until_ready(out)
    return 2.0 * n**3 * repeats / (time.perf_counter() - t)


def agent_step_flops(env_name: str, algo: str = "sac") -> dict:
    """FLOPs of one gradient step, one action and one env step, paper protocol."""
    exp = resolve(flat_defaults(env=env_name, algo=algo, buffer_capacity=1000))
    cfg, env = exp.train, envs.make(env_name)
    hp = jax.tree.map(lambda x: x[0], exp.hparams)
    impl = ALGORITHMS[cfg.algo]
    agent = impl.init(jax.random.PRNGKey(0), env.observation_size, env.action_size,
                      cfg.agent, hp.agent)
    buffer = rb.init(cfg.buffer_capacity, env.observation_size, env.action_size,
                     env.episode_length, min_insert=cfg.chunk_steps)
    k = impl.steps_per_update(cfg.agent)
    batch = rb.sample(buffer, jax.random.PRNGKey(1), (k, cfg.batch_size), jnp.float32(0.5))
    key = jax.random.PRNGKey(2)
    update = flops(lambda a, b, kk: impl.update(a, b, kk, cfg.agent, hp.agent), agent, batch,
                   key) / k
    state = env.reset(key)
    act = flops(lambda a, o, kk: impl.act(a, o, kk, cfg.agent, hp.agent, step=0), agent,
                state.obs, key)
    step = flops(env.step, state, jnp.zeros((env.action_size,), jnp.float32))
    return {"env": env_name, "algo": algo, "batch_size": cfg.batch_size,
            "flops_update": update, "flops_act": act, "flops_env_step": step,
            "flops_agent_step": update + act + step}


def floor(env_name: str, algo: str = "sac", rate: float | None = None) -> dict:
    r = agent_step_flops(env_name, algo)
    rate = matmul_rate() if rate is None else rate
    r["matmul_flops_per_s"] = rate
    r["floor_agent_steps_per_s"] = rate / r["flops_agent_step"]
    return r


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", nargs="+", default=["walker-run"])
    p.add_argument("--algo", default="sac")
    p.add_argument("--matmul-n", type=int, default=8192)
    args = p.parse_args()
    rate = matmul_rate(args.matmul_n)
    device = jax.devices()[0]
    for name in args.env:
        r = floor(name, args.algo, rate)
        r["device"] = getattr(device, "device_kind", device.platform)
        print(json.dumps(r), flush=True)


if __name__ == "__main__":
    main()
