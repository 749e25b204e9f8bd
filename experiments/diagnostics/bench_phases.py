"""Where an agent-step's time goes for N vmapped runs (issue 6): a training
chunk's phases, timed apart.

    python -m experiments.diagnostics.bench_phases --env walker-run --runs 1 8 64

A chunk (``rcjax.trainer.chunk``) collects ``chunk_steps`` env steps (policy,
env step, auto-reset, buffer insert) and then makes ``grad_steps`` updates
(sample + update). This compiles, vmapped over N runs as ``Runner`` does:

* ``env``: the env alone, random actions at batch N (``bench_envs.build``);
* ``reset``: one refill of the pool of fresh starts (``trainer.refill_pool``;
  a chunk makes one every ``reset_every`` chunks);
* ``collect``: the chunk's collection, from the trainer's own ``_collect``
  and ``buffer.insert`` with the chunk's keys;
* ``collect_random``: the same with uniform random actions (the prefill's
  path), so the policy's share of ``collect`` is apart from the loop's own;
* ``learn``: the chunk's updates, the trainer's own ``_learn``;
* ``chunk``: the whole chunk (``Runner.train``), with the refill's share
  when it refills every ``reset_every`` chunks,

and times each (best of ``--repeats`` calls after a warm-up), per env step
or per update. ``collect - env`` is what the agent adds to a step (the
policy's action, the insert, auto-resets from the pool): ``collect_random -
env`` the insert and auto-resets, ``collect - collect_random`` the policy
(its forward pass, and any change its actions make to the physics' work,
e.g. the solver's iterations); ``chunk - collect -
learn`` the rest of the chunk (refills, metrics, the switch). Where ``env`` grows with
N, the env is what stops N from scaling; where ``learn`` does, the learner.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor

import jax

from experiments.bench import bench_agent_steps, bench_envs, records
from rcjax import buffer as rb
from rcjax import trainer


def reset_phase(cfg: trainer.TrainConfig, env):
    """``(hp, ts) -> ts`` for one run: a refill of the pool of fresh starts
    (a chunk makes one every ``reset_every`` chunks)."""

    def run(hp, ts):
        k_pool, _, _, _, _ = trainer.chunk_keys(ts)
        return trainer.refill_pool(cfg, env, ts, k_pool, True)

    return run


def collect_phase(cfg: trainer.TrainConfig, env, random_actions: bool = False):
    """``(hp, ts) -> ts`` for one run: the chunk's collection and insert
    (with the policy's actions, or the prefill's uniform ones)."""

    def run(hp, ts):
        _, k_collect, _, _, _ = trainer.chunk_keys(ts)
        env_state, pool_index, episode, rows, _, _ = trainer._collect(cfg, env, hp, ts,
                                                                      k_collect, random_actions)
        return ts.replace(env_state=env_state, pool_index=pool_index, episode=episode,
                          buffer=rb.insert(ts.buffer, rows))

    return run


def learn_phase(cfg: trainer.TrainConfig):
    """``(hp, ts) -> ts`` for one run: the chunk's updates at the current ``w``."""

    def run(hp, ts):
        _, _, k_learn, _, _ = trainer.chunk_keys(ts)
        agent, _ = trainer._learn(cfg, hp, ts.agent, ts.buffer, ts.curriculum.w, k_learn)
        return ts.replace(agent=agent)

    return run


def measure(env_name: str, runs: int, repeats: int = 3, buffer_capacity: int = 1_000_000,
            physics: str | None = None, chunk_steps: int = 1000,
            reset_every: int | None = None, matmul_dtype: str = "float32") -> dict:
    """``reset_every``: None = the env family's default."""
    exp, env, runner = bench_agent_steps.setup(env_name, runs, buffer_capacity, physics,
                                               chunk_steps=chunk_steps, reset_every=reset_every,
                                               matmul_dtype=matmul_dtype,
                                               total_steps=10 * chunk_steps)
    cfg, hp = exp.train, exp.hparams
    ts = runner.init(hp, exp.keys())
    phases = {"reset": reset_phase(cfg, env), "collect": collect_phase(cfg, env),
              "collect_random": collect_phase(cfg, env, random_actions=True),
              "learn": learn_phase(cfg)}
    jitted = {name: jax.jit(jax.vmap(f), donate_argnums=1) for name, f in phases.items()}
    t = time.perf_counter()
    # Trace in this thread (tracing builds flax modules, which is not
    # thread-safe: two tracers once raced in CI), compile in the pool.
    lowered = {name: f.lower(hp, ts)
               for name, f in {**jitted, "chunk": runner.train, "prefill": runner.prefill}.items()}
    with ThreadPoolExecutor(7) as pool:
        jobs = {name: pool.submit(lo.compile) for name, lo in lowered.items()}
        env_rollout, env_state, _, _ = bench_envs.build(env_name, runs, cfg.chunk_steps,
                                                        exp.env_kwargs.get("physics"))
        compiled = {name: j.result() for name, j in jobs.items()}
    compile_s = time.perf_counter() - t
    ts, _ = compiled["prefill"](hp, ts)  # a buffer to sample from

    def timed(name, ts):
        t = time.perf_counter()
        if name == "env":
            jax.block_until_ready(env_rollout(env_state, jax.random.PRNGKey(1)))
        elif name == "chunk":
            ts, _ = compiled["chunk"](hp, ts)
        else:
            ts = compiled[name](hp, ts)
        jax.block_until_ready(ts)
        return ts, time.perf_counter() - t

    names = ("env", "reset", "collect", "collect_random", "learn", "chunk")
    best = dict.fromkeys(names, float("inf"))
    chunk_best = {True: float("inf"), False: float("inf")}  # by: did it refill the pool?
    for round_ in range(repeats + 1):
        for name in names:
            refills = name == "chunk" and (int(ts.step[0]) // cfg.chunk_steps
                                           % cfg.reset_every == 0)
            ts, s = timed(name, ts)
            if round_:  # round 0 warms up
                best[name] = min(best[name], s)
                if name == "chunk":
                    chunk_best[refills] = min(chunk_best[refills], s)
    # A chunk's cost with one refill every reset_every chunks, from the best
    # chunk without a refill (or with one, less the refill) plus its share.
    share = best["reset"] / cfg.reset_every
    best["chunk"] = (chunk_best[False] + share if chunk_best[False] < float("inf")
                     else chunk_best[True] - best["reset"] + share)
    ms = {f"{n}_ms_per_step": round(1e3 * best[n] / cfg.chunk_steps, 4)
          for n in ("env", "collect", "collect_random", "chunk")}
    ms["learn_ms_per_update"] = round(1e3 * best["learn"] / cfg.grad_steps, 4)
    ms["reset_ms_per_refill"] = round(1e3 * best["reset"], 3)
    device = jax.devices()[0]
    return {"env": env_name, "physics": exp.env_kwargs.get("physics"), "runs": runs,
            "algo": cfg.algo, "batch_size": cfg.batch_size, "chunk_steps": cfg.chunk_steps,
            "grad_steps": cfg.grad_steps, "buffer_capacity": buffer_capacity,
            "reset_pool": cfg.reset_pool, "reset_every": cfg.reset_every,
            "matmul_dtype": cfg.agent.matmul_dtype,
            "repeats": repeats, "compile_s": round(compile_s, 2), **ms,
            "agent_steps_per_s": round(runs * cfg.chunk_steps / best["chunk"], 1),
            "device": getattr(device, "device_kind", device.platform)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", nargs="+", default=["walker-run"])
    p.add_argument("--runs", type=int, nargs="+", default=[1, 8, 64])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--buffer-capacity", type=int, default=1_000_000)
    p.add_argument("--physics", default=None,
                   help="DM Control solver: fast | faithful (default: the trainer's)")
    p.add_argument("--reset-every", type=int, nargs="+", default=[None],
                   help="chunks between refills of the reset pool (default: the env's)")
    p.add_argument("--matmul-dtype", nargs="+", default=["float32"],
                   help="the networks' compute dtype(s): float32 | bfloat16")
    p.add_argument("--out", default=None)
    args = p.parse_args()
    results = []
    for env_name in args.env:
        for n in args.runs:
            for every in args.reset_every:
                for dtype in args.matmul_dtype:
                    records.record(results, measure(
                        env_name, n, args.repeats, args.buffer_capacity, args.physics,
                        reset_every=every, matmul_dtype=dtype), args.out)
    print("\n" + records.table(results, [
        ("env", -18, "env", ""), ("N", 4, "runs", "d"), ("env ms", 9, "env_ms_per_step", ".3f"),
        ("reset ms", 9, "reset_ms_per_refill", ".1f"), ("every", 6, "reset_every", "d"),
        ("dtype", -9, "matmul_dtype", ""),
        ("collect ms", 12, "collect_ms_per_step", ".3f"),
        ("random ms", 10, "collect_random_ms_per_step", ".3f"),
        ("learn ms", 10, "learn_ms_per_update", ".3f"),
        ("chunk ms", 10, "chunk_ms_per_step", ".3f"),
        ("agent-steps/s", 15, "agent_steps_per_s", ".0f"), ("device", -24, "device", "")]))
    print("(ms per env step (random: the collection with uniform actions), per refill of the "
          "reset pool (one every `every` chunks), per update, and per agent-step of the whole "
          "chunk)")


if __name__ == "__main__":
    main()
