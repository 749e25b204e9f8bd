"""Env steps/s of each environment at several batch sizes (random actions).

    python -m experiments.bench.bench_envs --env walker-run pendulum-swingup --batch 1 32 256 4096
    python -m experiments.bench.bench_envs --physics mujoco fast        # MuJoCo C against MJX
    python -m experiments.bench.bench_envs --env walker-run --line-search scan early_exit

The timed loop is one jitted ``lax.scan`` of ``--steps`` vmapped steps. The
(env, batch) programs are traced one by one and compiled ahead of time in waves
of parallel threads (XLA compiles without the GIL), then each is timed alone:
compile time (tracing included) is reported apart and overlaps no timing.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor

import jax

import envs
from envs.dmc.base import PHYSICS
from envs.dmc.line_search import LOOPS
from experiments.bench import records


def uniform_actions(obs: jax.Array, key: jax.Array, action_size: int) -> jax.Array:
    """The prefill's actions: uniform in [-1, 1], one row per env of the batch."""
    return jax.random.uniform(key, (obs.shape[0], action_size), minval=-1.0, maxval=1.0)


def lower(name: str, batch: int, steps: int, physics: str | None = None,
          line_search: str | None = None, action_fn=uniform_actions, env=None):
    """The traced (not yet compiled) rollout of ``steps`` vmapped steps, its
    input state, the seconds its tracing took and the env.

    ``physics`` (DM Control tasks only): ``faithful`` or ``fast``
    (``envs.dmc.base.PHYSICS``), or ``mujoco`` (``envs.dmc.native``);
    ``line_search``: ``scan`` or ``early_exit`` (``envs.dmc.line_search``);
    ``None`` is the env's default.
    ``action_fn(obs, key, action_size)`` maps the batch's observations to its
    actions (default: uniform random, as the prefill's). ``env``: one already
    made (its own options stand; ``physics`` and ``line_search`` must be None)."""
    options = {k: v for k, v in (("physics", physics), ("line_search", line_search)) if v}
    if env is not None and options:
        raise ValueError(f"build: pass {sorted(options)} to envs.make with the env, not here")
    env = envs.make(name, **options) if env is None else env
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    state = jax.jit(jax.vmap(env.reset))(keys)

    def rollout(state, key):
        def body(state, k):
            return jax.vmap(env.step)(state, action_fn(state.obs, k, env.action_size)), None

        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    t = time.perf_counter()
    lowered = jax.jit(rollout).lower(state, jax.random.PRNGKey(1))
    return lowered, state, time.perf_counter() - t, env


def compile_lowered(lowered_case):
    """``lower``'s result compiled: the program, its state, the seconds of
    tracing and compiling, and the env. Thread-safe, unlike tracing."""
    lowered, state, trace_s, env = lowered_case
    t = time.perf_counter()
    compiled = lowered.compile()
    return compiled, state, trace_s + time.perf_counter() - t, env


def build(name: str, batch: int, steps: int, physics: str | None = None,
          line_search: str | None = None, action_fn=uniform_actions, env=None):
    """Compiled rollout of ``steps`` vmapped steps, its input state, its
    compile time (tracing included) and the env; the arguments are ``lower``'s."""
    return compile_lowered(lower(name, batch, steps, physics, line_search, action_fn, env))


def measure(name: str, batch: int, steps: int, built=None, physics: str | None = None,
            line_search: str | None = None) -> dict:
    compiled, state, compile_s, env = (built if built is not None
                                       else build(name, batch, steps, physics, line_search))
    state = jax.block_until_ready(compiled(state, jax.random.PRNGKey(1)))  # warm-up
    t = time.perf_counter()
    state = jax.block_until_ready(compiled(state, jax.random.PRNGKey(2)))
    elapsed = time.perf_counter() - t
    r = {"env": name, "batch": batch, "steps": steps, "compile_s": round(compile_s, 2),
         "env_steps_per_s": round(batch * steps / elapsed, 1)}
    if physics is not None:
        r["physics"] = physics
    if hasattr(env, "line_search"):  # DM Control tasks
        r["line_search"] = env.line_search
    return r


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    # ManiSkill3 steps on the host (experiments.bench.bench_maniskill times it).
    p.add_argument("--env", nargs="+",
                   default=[n for n in envs.names() if envs.family(n) != "maniskill"])
    p.add_argument("--batch", type=int, nargs="+", default=[1, 32, 256, 4096])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--compile-threads", type=int, default=8)
    p.add_argument("--physics", nargs="+", default=None, choices=[*PHYSICS, "mujoco"],
                   help="physics of the DM Control tasks (default: the env's own)")
    p.add_argument("--line-search", nargs="+", default=None, choices=list(LOOPS),
                   help="the DM Control line search's loop (default: the physics setting's)")
    p.add_argument("--out", default=None)
    args = p.parse_args()
    device = jax.devices()[0]

    def dmc_only(values, name):
        return values if values and envs.family(name) == "dmc" else [None]

    def line_searches(name, physics):  # MuJoCo C has its own
        return [None] if physics == "mujoco" else dmc_only(args.line_search, name)

    # Batch-major, so a run cut by a time limit has every env at the small batches.
    cases = [(name, b, ph, ls) for b in args.batch for name in args.env
             for ph in dmc_only(args.physics, name) for ls in line_searches(name, ph)]
    results = []
    # In waves of --compile-threads programs: compile a wave in parallel, then time
    # each of its programs alone, so no compile overlaps a timing and a cut run
    # has timed what it compiled.
    for start in range(0, len(cases), args.compile_threads):
        wave = cases[start:start + args.compile_threads]
        t = time.perf_counter()
        # Traced here, one by one (tracing is not thread-safe), compiled in the pool.
        lowered = [lower(name, b, args.steps, ph, ls) for name, b, ph, ls in wave]
        with ThreadPoolExecutor(len(wave)) as pool:
            built = list(pool.map(compile_lowered, lowered))
        del lowered
        print(f"compiled {len(wave)} programs in {time.perf_counter() - t:.1f} s", flush=True)
        for (name, b, ph, ls), bt in zip(wave, built):
            r = measure(name, b, args.steps, bt, ph, ls)
            r["device"] = getattr(device, "device_kind", device.platform)
            records.record(results, r, args.out)
        del built  # free the wave's device states before the next
    print("\n" + records.table(results, [
        ("env", -20, "env", ""), ("physics", -10, "physics", ""),
        ("line search", -12, "line_search", ""), ("batch", 7, "batch", "d"),
        ("compile s", 10, "compile_s", ".1f"), ("env-steps/s", 14, "env_steps_per_s", ".0f"),
        ("device", -24, "device", "")]))

if __name__ == "__main__":
    main()
