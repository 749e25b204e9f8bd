"""Where the time of an env step or a training chunk goes on the device (issue 6).

    python -m experiments.profile_step --what env --env walker-run --batch 1 --steps 20
    python -m experiments.profile_step --what chunk --env walker-run --runs 1 --chunk-steps 50

Runs the compiled program once to warm up, then once under
``jax.profiler.trace`` and reads the trace back: how many device ops
(GPU kernels and copies; XLA's thunks on the CPU) ran, their summed time
against the wall time (a low busy fraction means the device waits on
launches and host round trips, not on arithmetic), the device-to-host
copies (each one a host sync, e.g. a ``while`` loop's predicate), and the
ops that cost most. Writes ``profile_summary.json`` (and the perfetto trace
when it is small enough to fetch) to ``--out-dir``.
"""

from __future__ import annotations

import argparse
import glob
import gzip
import json
import os
import shutil
import tempfile
import time
from collections import Counter, defaultdict

import jax


def device_events(trace: dict) -> list[dict]:
    """Complete (``ph == "X"``) events that ran on the device.

    GPU traces put kernels and copies under processes named ``/device:GPU:n``;
    a CPU trace has no device process, and its ops run on XLA's threads
    (``tf_XLAPjRtCpuClient/...``, ``tf_XLAEigen/...``), where the executor's
    own spans are left out."""
    ev = trace["traceEvents"]
    procs = {e["pid"]: e["args"]["name"] for e in ev
             if e.get("ph") == "M" and e.get("name") == "process_name"}
    threads = {(e["pid"], e["tid"]): e["args"]["name"] for e in ev
               if e.get("ph") == "M" and e.get("name") == "thread_name"}
    gpu = {pid for pid, name in procs.items() if name.startswith("/device:")}
    if gpu:
        return [e for e in ev if e.get("ph") == "X" and e["pid"] in gpu]
    cpu = {k for k, name in threads.items() if "XLA" in name}
    return [e for e in ev if e.get("ph") == "X" and (e["pid"], e["tid"]) in cpu
            and not e["name"].startswith(("end: ", "ThreadpoolListener", "ThunkExecutor"))]


def summarize(trace: dict, wall_s: float, per: int, top: int = 15) -> dict:
    """Counts and times of the device ops, per unit of work (``per`` = env
    steps, or agent-steps, in the traced call). Nested events (a ``while``
    thunk around its body on the CPU) are counted as they appear, and times
    are summed over streams and threads, so the busy fraction can pass 1."""
    ops = device_events(trace)
    total_us = defaultdict(float)
    count = Counter()
    for e in ops:
        total_us[e["name"]] += float(e.get("dur", 0.0))
        count[e["name"]] += 1
    d2h = sum(n for name, n in count.items() if "DtoH" in name or "D2H" in name
              or "DeviceToHost" in name)
    busy_us = sum(total_us.values())
    return {
        "wall_s": round(wall_s, 4),
        "units": per,
        "device_ops": len(ops),
        "device_ops_per_unit": round(len(ops) / per, 1),
        "device_busy_us": round(busy_us, 1),
        "device_busy_fraction": round(busy_us / 1e6 / wall_s, 4) if wall_s > 0 else None,
        "device_to_host_copies_per_unit": round(d2h / per, 2),
        "wall_us_per_unit": round(1e6 * wall_s / per, 1),
        "top": [{"name": name[:120], "count": count[name], "total_us": round(us, 1),
                 "mean_us": round(us / count[name], 2)}
                for name, us in sorted(total_us.items(), key=lambda kv: -kv[1])[:top]],
    }


def trace_call(fn, args, log_dir: str) -> tuple[dict, float, str]:
    """Runs ``fn(*args)`` once under the profiler; returns the trace, the wall
    time of the call and the trace file."""
    with jax.profiler.trace(log_dir):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        wall = time.perf_counter() - t
    path = sorted(glob.glob(os.path.join(log_dir, "**", "*.trace.json.gz"), recursive=True))[-1]
    with gzip.open(path) as f:
        return json.load(f), wall, path


def env_program(name: str, batch: int, steps: int, physics: str | None):
    from experiments.bench_envs import build

    compiled, state, compile_s, _ = build(name, batch, steps, physics)
    key = jax.random.PRNGKey(1)
    state = jax.block_until_ready(compiled(state, key))  # warm-up
    return compiled, (state, key), batch * steps, compile_s


def chunk_program(name: str, runs: int, physics: str | None, chunk_steps: int):
    import envs
    from rcjax.config import resolve
    from rcjax.defaults import flat_defaults
    from rcjax.trainer import Runner

    option = {"physics": physics} if physics and envs.family(name) == "dmc" else {}
    # A short chunk: the profiler drops events past its buffer, and one
    # 1000-step chunk on the GPU launches millions of kernels.
    exp = resolve(flat_defaults(env=name, seeds=runs, prefill_steps=1000, chunk_steps=chunk_steps,
                                buffer_capacity=100_000, total_steps=10_000, **option))
    runner = Runner(exp.train, envs.make(name, **exp.env_kwargs))
    t = time.perf_counter()
    ts = runner.init(exp.hparams, exp.keys())
    ts, _ = runner.prefill(exp.hparams, ts)
    ts, _ = jax.block_until_ready(runner.train(exp.hparams, ts))  # compiles
    compile_s = time.perf_counter() - t
    state = {"ts": ts}

    def call(hp):  # the train program donates its state: carry it along
        state["ts"], m = runner.train(hp, state["ts"])
        return m

    return call, (exp.hparams,), runs * exp.train.chunk_steps, compile_s


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--what", choices=["env", "chunk"], default="env")
    p.add_argument("--env", default="walker-run")
    p.add_argument("--batch", type=int, default=1, help="env: vmapped envs")
    p.add_argument("--steps", type=int, default=20, help="env: scanned steps")
    p.add_argument("--runs", type=int, default=1, help="chunk: vmapped runs")
    p.add_argument("--chunk-steps", type=int, default=50, help="chunk: its env steps")
    p.add_argument("--physics", default=None)
    p.add_argument("--out-dir", default=None)
    p.add_argument("--keep-trace-mib", type=float, default=15.0,
                   help="copy the trace to --out-dir when it is at most this large")
    args = p.parse_args()
    if args.what == "env":
        fn, fargs, units, compile_s = env_program(args.env, args.batch, args.steps, args.physics)
    else:
        fn, fargs, units, compile_s = chunk_program(args.env, args.runs, args.physics,
                                                    args.chunk_steps)
    log_dir = tempfile.mkdtemp(prefix="rcjax-profile-")
    trace, wall, path = trace_call(fn, fargs, log_dir)
    device = jax.devices()[0]
    s = {"what": args.what, "env": args.env, "batch": args.batch, "steps": args.steps,
         "runs": args.runs, "physics": args.physics, "compile_s": round(compile_s, 2),
         "device": getattr(device, "device_kind", device.platform), "jax": jax.__version__,
         **summarize(trace, wall, units)}
    if args.out_dir:
        os.makedirs(args.out_dir, exist_ok=True)
        tag = f"{args.what}_{args.env}_b{args.batch if args.what == 'env' else args.runs}"
        with open(os.path.join(args.out_dir, f"profile_{tag}.json"), "w") as f:
            json.dump(s, f, indent=1)
        if os.path.getsize(path) <= args.keep_trace_mib * 2**20:
            shutil.copy(path, os.path.join(args.out_dir, f"trace_{tag}.json.gz"))
    print(json.dumps({k: v for k, v in s.items() if k != "top"}))
    print(f"\n{'op':<70}{'count':>8}{'total us':>12}{'mean us':>10}")
    for r in s["top"]:
        print(f"{r['name'][:69]:<70}{r['count']:>8}{r['total_us']:>12.0f}{r['mean_us']:>10.2f}")


if __name__ == "__main__":
    main()
