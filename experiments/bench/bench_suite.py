r"""`make bench`: rcjax against Brax SAC in one process, with the compute floor.

    python -m experiments.bench.bench_suite --env walker-run cheetah-run mobile-robot \
        --runs 1 8 32 64

For each env: aggregate agent-steps/s of N vmapped rcjax runs (paper protocol:
one env per run, batch 128, replay ratio 1, 2 x 256 MLPs), Brax 0.14.2's SAC on
the same env and protocol (``experiments.bench.bench_brax_sac``; one run, since Brax
cannot vmap runs: its aggregate for N runs made one after another is its
single-run figure), and the floor: XLA's FLOPs per agent-step over a measured
matmul rate (``experiments.bench.bench_floor``). Compile time is reported apart from
the steady state. Writes every measurement as JSON lines to ``--out``.
"""

from __future__ import annotations

import argparse
import json

import jax

import envs
from experiments.bench import bench_agent_steps, bench_floor, records
from rcjax.defaults import flat_defaults


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", nargs="+", default=["walker-run", "cheetah-run", "mobile-robot"])
    p.add_argument("--runs", type=int, nargs="+", default=[1, 8, 32, 64])
    p.add_argument("--algo", default="sac")
    p.add_argument("--chunks", type=int, default=3, help="timed rcjax calls per N")
    p.add_argument("--brax-steps", type=int, default=5000,
                   help="Brax env steps after its 1000-step prefill (first epoch = compile)")
    p.add_argument("--no-brax", action="store_true")
    p.add_argument("--buffer-capacity", type=int, default=1_000_000)
    p.add_argument("--physics", default=flat_defaults()["physics"],
                   help="DM Control solver settings, for rcjax and Brax alike: faithful | fast")
    p.add_argument("--out", default=None)
    args = p.parse_args()
    device = jax.devices()[0]
    kind = getattr(device, "device_kind", device.platform)
    rate = bench_floor.matmul_rate()
    results = []

    def record(r):
        r.setdefault("device", kind)
        results.append(r)
        print(json.dumps(r), flush=True)
        if args.out:
            with open(args.out, "a") as f:
                f.write(json.dumps(r) + "\n")

    def brax(env_name):
        from experiments.bench.bench_brax_sac import measure_brax

        dmc = envs.family(env_name) == "dmc"
        r = measure_brax(env_name, args.brax_steps,
                         env_overrides={"physics": args.physics} if dmc else None)
        r["physics"] = args.physics if dmc else None
        r.pop("deviations", None)
        record({"kind": "brax", **r})

    for env_name in args.env:
        record({"kind": "floor", **bench_floor.floor(env_name, args.algo, rate)})
        for i, n in enumerate(args.runs):
            record({"kind": "rcjax", **bench_agent_steps.measure(
                env_name, n, args.algo, args.chunks, args.buffer_capacity, 1, args.physics)})
            if i == 0 and not args.no_brax:  # the single-run pair first: a cut run keeps it
                brax(env_name)
    print_table(results)


def print_table(results: list[dict]) -> None:
    floors = {r["env"]: r for r in results if r["kind"] == "floor"}
    brax = {r["env"]: r for r in results if r["kind"] == "brax"}

    def speedup(r):
        ref = brax.get(r["env"])
        return r["agent_steps_per_s"] / ref["agent_steps_per_s"] if ref else None

    def floor_pct(r):
        fl = floors.get(r["env"])
        return 100 * r["agent_steps_per_s"] / fl["floor_agent_steps_per_s"] if fl else None

    print("\n" + records.table([r for r in results if r["kind"] != "floor"], [
        ("env", -18, "env", ""), ("trainer", -8, "kind", ""), ("N", 4, "runs", "d"),
        ("compile s", 10, "compile_s", ".1f"), ("agent-steps/s", 14, "agent_steps_per_s", ".0f"),
        ("per run", 9, "agent_steps_per_s_per_run", ".0f"), ("x brax", 7, speedup, ".1f"),
        ("floor %", 8, floor_pct, ".2f"), ("device", -24, "device", "")]))
    for r in floors.values():
        print(f"floor {r['env']}: {r['flops_agent_step'] / 1e6:.0f} MFLOP/agent-step "
              f"(update {r['flops_update'] / 1e6:.0f}, env {r['flops_env_step'] / 1e6:.2f}) "
              f"at {r['matmul_flops_per_s'] / 1e12:.1f} TFLOP/s -> "
              f"{r['floor_agent_steps_per_s']:.0f} agent-steps/s")

if __name__ == "__main__":
    main()
