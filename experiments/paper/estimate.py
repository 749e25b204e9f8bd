"""How long a sweep of programs takes, from the benchmarks' measured rates.

``bench_agent_steps`` and ``bench_suite`` record, per card, env, physics,
algorithm and run count N, the aggregate agent-steps/s of N vmapped runs at the paper's
protocol (``experiments/bench/results/``). A program of N runs and ``steps``
steps each takes ``N * steps / rate(N)`` plus its compile; ``rate`` is
interpolated log-log between the measured N (held at the nearest end outside
them).

Programs side by side (``reproduce run --jobs K``) share the card: records of
``"kind": "jobs"`` give, per card and physics, the aggregate rate of K programs
in flight over one program's rate alone (``speedup``). :func:`sweep_seconds`
plays a sweep out with that curve: while n programs run, each advances at
``speedup(n) / n`` of its rate alone.
"""

from __future__ import annotations

import glob
import json
import math
import os
from dataclasses import dataclass

import numpy as np

from rcjax.config import CHOICES
from rcjax.defaults import flat_defaults

# The settings of a program that change its rate and that ``reproduce run``
# leaves at their defaults: a record made at others (a smaller buffer, bfloat16
# matmuls) times another protocol. A record without the key predates it.
PROTOCOL = {k: flat_defaults()[k] for k in ("buffer_capacity", "matmul_dtype")}

RESULTS_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                           "bench", "results")
# ``bench_agent_steps`` records from other machines of a device name in
# RESULTS_DIR (every CPU is "cpu" to JAX): apart, so that the estimate reads
# one machine's rates, and compared with them by :func:`spread`.
OTHER_MACHINES_DIR = os.path.join(os.path.dirname(RESULTS_DIR), "other_machines")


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
    init_s: float = 0.0  # building the runs' train state (env resets included)


@dataclass(frozen=True)
class Sharing:
    """K programs in flight on one card made ``speedup`` times the agent-steps/s
    of one alone; ``steps``: each program's steps per run when measured."""

    device: str
    physics: str | None
    jobs: int
    speedup: float
    steps: int


def _records(results_dir: str):
    """Every dict record under ``results_dir`` (``*.json`` lists, ``*.jsonl``)."""
    for path in sorted(glob.glob(os.path.join(results_dir, "**", "*.json*"), recursive=True)):
        with open(path) as f:
            text = f.read()
        try:
            records = json.loads(text) if path.endswith(".json") else \
                [json.loads(line) for line in text.splitlines() if line.strip()]
        except json.JSONDecodeError:
            continue
        if isinstance(records, list):
            yield from (r for r in records if isinstance(r, dict))


def load_rates(results_dir: str = RESULTS_DIR, protocol: dict | None = None) -> list[Rate]:
    """Every agent-steps record under ``results_dir`` made at ``protocol``'s
    settings (default :data:`PROTOCOL`)."""
    protocol = PROTOCOL if protocol is None else protocol
    rates = []
    for r in _records(results_dir):
        # rcjax's own records: bench_suite also records the floor and Brax's,
        # and bench_brax_sac writes Brax's with no "kind" (its algo says it).
        if r.get("kind", "rcjax") == "rcjax" and str(r.get("algo", "sac")) in CHOICES["algo"] and \
                {"env", "runs", "agent_steps_per_s", "device"} <= set(r) and \
                all(r.get(k, v) == v for k, v in protocol.items()):
            compile_s = r.get("compile_s", r.get("first_train_call_s")) or 0.0
            rates.append(Rate(str(r["device"]), r["env"], r.get("physics"), int(r["runs"]),
                              float(r["agent_steps_per_s"]), float(compile_s),
                              str(r.get("algo", "sac")), float(r.get("init_s") or 0.0)))
    return rates


def load_sharing(results_dir: str = RESULTS_DIR) -> list[Sharing]:
    """Every ``"kind": "jobs"`` record under ``results_dir``."""
    return [Sharing(str(r["device"]), r.get("physics"), int(r["jobs"]), float(r["speedup"]),
                    int(r.get("steps", 0)))
            for r in _records(results_dir)
            if r.get("kind") == "jobs" and {"device", "jobs", "speedup"} <= set(r)]


@dataclass(frozen=True)
class SpeedupCurve:
    """``curve(n)``: the speedup of n programs in flight: 1 at n = 1, linear
    between the measured K (``points``), held at the largest measured K beyond
    it, and never above n."""

    points: tuple[tuple[int, float], ...]

    def __call__(self, n: int) -> float:
        ks, vs = zip((1, 1.0), *self.points)
        return min(float(np.interp(n, ks, vs)), n)  # np.interp holds the last value

    def __str__(self) -> str:
        return ", ".join(f"{k} at {v:.2f}x" for k, v in self.points)


def speedup_curve(shared: list[Sharing], device: str, physics: str | None) -> SpeedupCurve | None:
    """The measured curve of ``device`` and ``physics``; several records of one
    K are averaged, the longest programs' where lengths differ (a short
    program's compile and prefill overlap better than its updates). None
    where nothing was measured."""
    by_k: dict[int, list[Sharing]] = {}
    for s in shared:
        if s.device == device and s.physics == physics and s.jobs > 1:
            by_k.setdefault(s.jobs, []).append(s)
    if not by_k:
        return None
    points = []
    for k in sorted(by_k):
        longest = max(s.steps for s in by_k[k])
        kept = [s.speedup for s in by_k[k] if s.steps == longest]
        points.append((k, sum(kept) / len(kept)))
    return SpeedupCurve(tuple(points))


def sweep_seconds(seconds: list[float], jobs: int, curve=None) -> float:
    """Wall time of programs that take ``seconds`` alone, started in order,
    ``jobs`` at a time; while n run, each advances at ``curve(n) / n`` of its
    rate alone (``curve=None``: at its full rate, as if they did not slow each
    other)."""
    left = list(seconds)
    queue = list(range(len(left)))
    running: list[int] = []
    now = 0.0
    while queue or running:
        while queue and len(running) < jobs:
            running.append(queue.pop(0))
        n = len(running)
        pace = 1.0 if curve is None else curve(n) / n
        step = min(left[i] for i in running) / pace
        now += step
        for i in running:
            left[i] -= step * pace
        running = [i for i in running if left[i] > 1e-9]
    return now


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
                    sum(r.compile_s for r in rs) / len(rs), used,
                    sum(r.init_s for r in rs) / len(rs)) for n, rs in same.items()}
    ns = sorted(by_n)
    lo = max([n for n in ns if n <= runs], default=ns[0])
    hi = min([n for n in ns if n >= runs], default=ns[-1])
    a, b = by_n[lo], by_n[hi]
    if lo == hi or runs <= ns[0] or runs >= ns[-1]:
        r = a if runs <= ns[0] else b
        return Rate(device, env, physics, runs, r.agent_steps_per_s, r.compile_s, used, r.init_s)
    t = (math.log(runs) - math.log(lo)) / (math.log(hi) - math.log(lo))
    value = math.exp((1 - t) * math.log(a.agent_steps_per_s) + t * math.log(b.agent_steps_per_s))
    return Rate(device, env, physics, runs, value, max(a.compile_s, b.compile_s), used,
                max(a.init_s, b.init_s))


def spread(rates: list[Rate], others: list[Rate], device: str) -> tuple[float, float, int] | None:
    """(lowest, highest, count) of ``other / rate`` over the records of
    ``others`` on ``device`` whose env, physics, algorithm and N ``rates``
    measured too: how far another machine of that name was from the one the
    estimate reads. None where no record pairs up."""
    ratios = []
    for o in others:
        if o.device != device:
            continue
        same = [r for r in rates if (r.device, r.env, r.physics, r.runs, r.algo) ==
                (o.device, o.env, o.physics, o.runs, o.algo)]
        if same:
            ratios.append(o.agent_steps_per_s * len(same) / sum(r.agent_steps_per_s for r in same))
    return (min(ratios), max(ratios), len(ratios)) if ratios else None


def program_seconds(r: Rate, runs: int, steps: int) -> float:
    """Train-state init and compile plus ``runs * steps`` agent-steps at the rate
    ``r`` (the process's own start-up, imports and env construction, is not
    measured and is left out)."""
    return r.init_s + r.compile_s + runs * steps / r.agent_steps_per_s
