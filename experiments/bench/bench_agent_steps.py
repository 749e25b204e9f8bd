"""Aggregate agent-steps/s of N vmapped runs (an agent-step = one env step plus
one gradient step), at the paper's protocol: one env per run, batch 128,
replay ratio 1, 2 x 256 MLPs, 1000-step chunks.

    python -m experiments.bench.bench_agent_steps --env walker-run --runs 1 8 32
    python -m experiments.bench.bench_agent_steps --physics mujoco fast   # both, same process

Compile time is reported apart from the steady state (the timed chunks run
after one warm-up call). ``device_peak_gib`` is the process's peak so far
(in ``bench_suite`` it includes the floor's 8192^2 matmul, ~0.75 GiB);
``train_program`` is the train program's own memory, from XLA. Writes a JSON
file when ``--out`` is given.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor

import jax

import envs
from experiments.bench import records
from rcjax.config import resolve
from rcjax.defaults import flat_defaults
from rcjax.trainer import Runner


def setup(env_name: str, runs: int, buffer_capacity: int, physics: str | None = None,
          chunks_per_call: int = 1, **overrides):
    """The experiment, its env and ``Runner`` at the paper's protocol with a
    one-chunk prefill. ``physics`` applies to DM Control tasks only (None = the
    trainer's default); ``overrides`` are further config keys."""
    options = {"physics": physics} if physics and envs.family(env_name) == "dmc" else {}
    settings = dict(env=env_name, seeds=runs, buffer_capacity=buffer_capacity, **options)
    settings.update(overrides)
    settings.setdefault("prefill_steps", settings.get("chunk_steps", 1000))
    exp = resolve(flat_defaults(**settings))
    env = envs.make(env_name, **exp.env_kwargs)
    return exp, env, Runner(exp.train, env, chunks_per_call=chunks_per_call)


def measure(env_name: str, runs: int, algo: str, chunks: int, buffer_capacity: int,
            chunks_per_call: int, physics: str | None = None,
            matmul_dtype: str = "float32") -> dict:
    """``physics`` (DM Control tasks only; others ignore it): None = the trainer's default;
    ``matmul_dtype``: the networks' compute dtype (float32 | bfloat16).

    The prefill and train programs are compiled ahead of time in two threads
    (XLA compiles without the GIL; on the GPU each MJX program takes tens of
    seconds), so ``compile_s`` is the wall time of both; ``train_program``
    is XLA's memory analysis of the train program for all ``runs``.
    """
    exp, env, runner = setup(env_name, runs, buffer_capacity, physics, chunks_per_call,
                             algo=algo, matmul_dtype=matmul_dtype,
                             total_steps=1000 * (1 + chunks_per_call * (chunks + 1)))
    t = time.perf_counter()
    ts = jax.block_until_ready(runner.init(exp.hparams, exp.keys()))
    init_s = time.perf_counter() - t
    t = time.perf_counter()
    # Trace here (flax's module construction is not thread-safe), compile in the pool.
    lowered = [f.lower(exp.hparams, ts) for f in (runner.prefill, runner.train)]
    with ThreadPoolExecutor(2) as pool:
        prefill, train = pool.map(lambda lo: lo.compile(), lowered)
    compile_s = time.perf_counter() - t
    state_bytes = sum(x.nbytes for x in jax.tree.leaves(ts))
    buffer_bytes = sum(x.nbytes for x in jax.tree.leaves(ts.buffer))  # all runs
    ts, _ = prefill(exp.hparams, ts)
    ts, m = jax.block_until_ready(train(exp.hparams, ts))  # warm-up
    t = time.perf_counter()
    for _ in range(chunks):
        ts, m = train(exp.hparams, ts)
    jax.block_until_ready(ts)
    elapsed = time.perf_counter() - t
    steps = runs * exp.train.chunk_steps * chunks_per_call * chunks
    mem = train.memory_analysis()
    return {
        "env": env_name, "physics": exp.env_kwargs.get("physics"), "algo": algo, "runs": runs,
        "matmul_dtype": matmul_dtype,
        "batch_size": exp.train.batch_size,
        "chunk_steps": exp.train.chunk_steps, "chunks_per_call": chunks_per_call,
        "timed_chunks": chunks * chunks_per_call, "buffer_capacity": buffer_capacity,
        "init_s": round(init_s, 2), "compile_s": round(compile_s, 2),
        "steady_s": round(elapsed, 3), "agent_steps_per_s": round(steps / elapsed, 1),
        "agent_steps_per_s_per_run": round(steps / elapsed / runs, 1),
        "r_base_last": float(m["r_base"].mean()),
        "state_mib_per_run": round(state_bytes / runs / 2**20, 1),
        "buffer_bytes_per_row": round(buffer_bytes / runs / buffer_capacity, 1),
        # The train program's own footprint: the donated state is aliased, so
        # its device memory is the arguments plus XLA's temporaries.
        "train_program": {"argument_mib": round(mem.argument_size_in_bytes / 2**20, 1),
                          "alias_mib": round(mem.alias_size_in_bytes / 2**20, 1),
                          "temp_mib": round(mem.temp_size_in_bytes / 2**20, 1)},
        "device_peak_gib": _peak_gib(),
    }


def _peak_gib():
    """Peak device memory of this process so far (None where not reported)."""
    stats = jax.devices()[0].memory_stats() or {}
    peak = stats.get("peak_bytes_in_use")
    return None if peak is None else round(peak / 2**30, 2)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", nargs="+", default=["walker-run"])
    p.add_argument("--runs", type=int, nargs="+", default=[1, 8, 32])
    p.add_argument("--algo", default="sac")
    p.add_argument("--chunks", type=int, default=3, help="timed calls after the warm-up")
    p.add_argument("--chunks-per-call", type=int, default=1)
    p.add_argument("--buffer-capacity", type=int, default=1_000_000)
    p.add_argument("--physics", nargs="+", default=[None],
                   help="DM Control physics: mujoco | fast | faithful (default: the trainer's)")
    p.add_argument("--matmul-dtype", nargs="+", default=["float32"],
                   help="the networks' compute dtype(s): float32 | bfloat16")
    p.add_argument("--out", default=None)
    args = p.parse_args()
    device = jax.devices()[0]
    results = []
    for env_name in args.env:
        for n in args.runs:
            for physics in args.physics:
                for dtype in args.matmul_dtype:
                    r = measure(env_name, n, args.algo, args.chunks, args.buffer_capacity,
                                args.chunks_per_call, physics, dtype)
                    r["device"] = getattr(device, "device_kind", device.platform)
                    r["jax"] = jax.__version__
                    records.record(results, r, args.out)
    print("\n" + records.table(results, [
        ("env", -18, "env", ""), ("physics", -8, "physics", ""), ("algo", -5, "algo", ""),
        ("N", 4, "runs", "d"),
        ("batch", 6, "batch_size", "d"), ("dtype", -9, "matmul_dtype", ""),
        ("compile s", 10, "compile_s", ".1f"), ("agent-steps/s", 15, "agent_steps_per_s", ".0f"),
        ("per run", 10, "agent_steps_per_s_per_run", ".0f"),
        ("MiB/run", 9, "state_mib_per_run", ".0f"), ("device", -24, "device", "")]))


if __name__ == "__main__":
    main()
