"""How long a sweep of programs takes, from the benchmarks' measured rates.

``bench_agent_steps`` and ``bench_suite`` record, per card, env, physics,
algorithm and run count N, the aggregate agent-steps/s of N vmapped runs at the paper's
protocol (``experiments/bench/results/``). A program of N runs and ``steps``
steps each takes ``N * steps / rate(N)`` plus its compile; ``rate`` is
interpolated log-log between the measured N (held at the nearest end outside
them).
"""

from __future__ import annotations

import glob
import json
import math
import os
from dataclasses import dataclass

from rcjax.config import CHOICES

RESULTS_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                           "bench", "results")


@dataclass(frozen=True)
class Rate:
    """One measurement: aggregate agent-steps/s of ``runs`` vmapped runs."""

    device: str
    env: str
    physics: str | None
    runs: int
    agent_steps_per_s: float
    compile_s: float
    algo: str = "sac"


def load_rates(results_dir: str = RESULTS_DIR) -> list[Rate]:
    """Every agent-steps record under ``results_dir`` (``*.json`` lists, ``*.jsonl``)."""
    rates = []
    for path in sorted(glob.glob(os.path.join(results_dir, "**", "*.json*"), recursive=True)):
        with open(path) as f:
            text = f.read()
        try:
            records = json.loads(text) if path.endswith(".json") else \
                [json.loads(line) for line in text.splitlines() if line.strip()]
        except json.JSONDecodeError:
            continue
        for r in records if isinstance(records, list) else ():
            # rcjax's own records: bench_suite also records the floor and Brax's,
            # and bench_brax_sac writes Brax's with no "kind" (its algo says it).
            if isinstance(r, dict) and r.get("kind", "rcjax") == "rcjax" and \
                    str(r.get("algo", "sac")) in CHOICES["algo"] and \
                    {"env", "runs", "agent_steps_per_s", "device"} <= set(r):
                compile_s = r.get("compile_s", r.get("first_train_call_s")) or 0.0
                rates.append(Rate(str(r["device"]), r["env"], r.get("physics"), int(r["runs"]),
                                  float(r["agent_steps_per_s"]), float(compile_s),
                                  str(r.get("algo", "sac"))))
    return rates


def rate(rates: list[Rate], device: str, env: str, physics: str | None,
         runs: int, algo: str = "sac") -> Rate | None:
    """The aggregate rate of ``runs`` runs on ``device``, interpolated; None
    where nothing of that (device, env, physics) was measured. Several records
    of one N are averaged (rate and compile time). Records of ``algo`` are
    used where there are any, else another algorithm's: the result's ``algo``
    says whose."""
    matching = [r for r in rates if r.device == device and r.env == env and r.physics == physics]
    if not matching:
        return None
    algos = {r.algo for r in matching}
    used = algo if algo in algos else sorted(algos)[0]
    same: dict[int, list[Rate]] = {}
    for r in matching:
        if r.algo == used:
            same.setdefault(r.runs, []).append(r)
    by_n = {n: Rate(device, env, physics, n, sum(r.agent_steps_per_s for r in rs) / len(rs),
                    sum(r.compile_s for r in rs) / len(rs), used) for n, rs in same.items()}
    ns = sorted(by_n)
    lo = max([n for n in ns if n <= runs], default=ns[0])
    hi = min([n for n in ns if n >= runs], default=ns[-1])
    a, b = by_n[lo], by_n[hi]
    if lo == hi or runs <= ns[0] or runs >= ns[-1]:
        r = a if runs <= ns[0] else b
        return Rate(device, env, physics, runs, r.agent_steps_per_s, r.compile_s, used)
    t = (math.log(runs) - math.log(lo)) / (math.log(hi) - math.log(lo))
    value = math.exp((1 - t) * math.log(a.agent_steps_per_s) + t * math.log(b.agent_steps_per_s))
    return Rate(device, env, physics, runs, value, max(a.compile_s, b.compile_s), used)


def program_seconds(r: Rate, runs: int, steps: int) -> float:
    """Compile plus ``runs * steps`` agent-steps at the rate ``r``."""
    return r.compile_s + runs * steps / r.agent_steps_per_s
