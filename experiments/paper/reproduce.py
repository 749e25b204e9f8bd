"""Run one of the paper's figures or tables, then report it (SPEC section 7).

    python -m experiments.paper.reproduce list
    python -m experiments.paper.reproduce run fig_resets --dry-run
    python -m experiments.paper.reproduce run fig_resets --set total_steps=200000   # shortened
    python -m experiments.paper.reproduce report fig_resets

Each experiment is a YAML file in ``experiments/paper/configs/``: the envs, the jobs
(one static choice each: algorithm, curriculum, switch, ...) and the overrides
they share. ``run`` trains every (env, job) as one ``python -m rcjax.train``
program (its seeds and ``w_target`` values vmapped inside), in
``<root>/<experiment>/<env>/<job>/``; a finished job is skipped and an
interrupted one resumed, so ``run`` may simply be started again. Jobs that
differ only in their curriculum (SAC and RC-SAC) are one program,
``curriculum=[none,rc]``, in ``<env>/SAC+RC-SAC/``: one compile trains both.
``run --seed K ...`` trains each seed K as a program of its own, in
``<env>/<program>/seed<K>/``: short programs that each finish between two stops
(a ManiSkill3 resume starts fresh episodes, so a run stopped and resumed is not
the run one process trains; ``docs/maniskill.md``), gathered over days.

``report`` reads those run directories (a program's ``seed<K>/`` parts are
its cells' seeds too) and writes ``report.md`` (per run the
mean of each metric over its last 50k training steps, then mean ± std over
seeds, as the paper's tables) and one PNG of curves per metric (the mean over
seeds, Savitzky-Golay smoothed as the paper's figures, over the paper's window
scaled to a shortened run's share of the protocol; ± std shaded).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import glob
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import yaml

import envs
from envs.host import usable_cpus
from experiments.paper import estimate
from rcjax import provenance
from rcjax.config import ConfigError, check_keys, resolve
from rcjax.defaults import flat_defaults
from rcjax.logger import failed_chunks, read_history
from rcjax.train import RESUMABLE, STOPPED

PAPER_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "configs")
# The average reward at a fixed weight, from the logged terms:
# r_w = (1 - w) r_base + w r_aux (the paper's eq. reward_cr; fig. ms_weights uses w = 0.5).
PROGRESS_EVERY = 300.0  # s between the progress lines of a run with --jobs > 1
STOPPED_LINE = "reproduce: stopped; run the same command again to resume"
_FIXED_W = re.compile(r"^r_w=([0-9.]+)$")


class ReproduceError(ValueError):
    """A bad experiment name, file or run directory, in one line."""


@dataclass(frozen=True)
class Experiment:
    """One paper figure or table: the (env, job) programs that make it."""

    name: str
    title: str
    envs: tuple[str, ...]
    jobs: dict[str, tuple[str, ...]]  # label -> rcjax.train overrides
    common: tuple[str, ...] = ()
    per_family: dict[str, tuple[str, ...]] = field(default_factory=dict)  # envs.family(name)
    per_env: dict[str, tuple[str, ...]] = field(default_factory=dict)
    metrics: tuple[str, ...] = ("r_base", "r_w_target")
    smooth: int = 200  # Savitzky-Golay window, in logged chunks
    last_steps: int = 50_000
    # The paper's own numbers: {"metric", "w_target": {env: w}, "values": {env: {job: "m ± s"}}}
    paper: dict = field(default_factory=dict)

    def paper_cell(self, metric: str, env: str, job: str, w: float) -> str | None:
        """The paper's value for this cell, where it reports one."""
        if self.paper.get("metric") != metric:
            return None
        w_paper = self.paper.get("w_target", {}).get(env)
        if w_paper is not None and abs(w - w_paper) > 1e-9:
            return None
        value = self.paper.get("values", {}).get(env, {}).get(job)
        return None if value is None else str(value)

    def overrides(self, env: str, job: str, extra=()) -> list[str]:
        """The ``rcjax.train`` arguments of one program: a key given twice (the
        experiment's ``seeds=3``, ``--set seeds=1``) is kept once, where it
        came last, with the later value."""
        args = [f"env={env}", *self.common, *self.per_family.get(envs.family(env), ()),
                *self.per_env.get(env, ()), *self.jobs[job], *extra]
        last = {a.split("=", 1)[0]: i for i, a in enumerate(args)}
        return [a for i, a in enumerate(args) if last[a.split("=", 1)[0]] == i]

    def run_dir(self, root: str, env: str, job: str) -> str:
        """``<root>/<experiment>/<env>/<job>``, the job's label made a safe name."""
        return os.path.join(root, self.name, env, re.sub(r"[^A-Za-z0-9_.+-]+", "_", job))

    def programs(self) -> list[Program]:
        """The programs that train the jobs. Jobs whose overrides differ only in
        their ``curriculum=`` (SAC and RC-SAC, say) share one program,
        ``curriculum=[...]``, whose runs are paired by seed; its label joins
        theirs with ``+``. Every other job is a program of its own."""
        groups: dict[tuple, list[str]] = {}
        for job, args in self.jobs.items():
            rest = tuple(a for a in args if not a.startswith("curriculum="))
            groups.setdefault(rest if _mode(args) else ("job", job), []).append(job)
        out = []
        for jobs in groups.values():
            modes = [_mode(self.jobs[j]) for j in jobs]
            if len(jobs) > 1 and len(set(modes)) == len(modes):
                out.append(Program("+".join(jobs), dict(zip(modes, jobs))))
            else:
                out += [Program(j, {_mode(self.jobs[j]): j}) for j in jobs]
        return out

    def program_overrides(self, env: str, program: Program, extra=()) -> list[str]:
        """The ``rcjax.train`` arguments of one program (``overrides``, a key once)."""
        first = next(iter(program.jobs.values()))
        args = self.overrides(env, first, extra)
        if len(program.jobs) == 1:
            return args
        return ([a for a in args if not a.startswith("curriculum=")]
                + [f"curriculum=[{','.join(program.jobs)}]"])


@dataclass(frozen=True)
class Program:
    """One ``rcjax.train`` program of an experiment: its label and, per curriculum
    mode it trains, the job (column of the report) whose runs those are."""

    label: str
    jobs: dict  # curriculum mode (None: the config's) -> job label


def _mode(args) -> str | None:
    """The curriculum a job's overrides set (the last ``curriculum=``), or None."""
    modes = [a.split("=", 1)[1] for a in args if a.startswith("curriculum=")]
    return modes[-1] if modes else None


def names() -> list[str]:
    return sorted(os.path.splitext(os.path.basename(p))[0]
                  for p in glob.glob(os.path.join(PAPER_DIR, "*.yaml")))


def load(name: str) -> Experiment:
    path = os.path.join(PAPER_DIR, f"{name}.yaml")
    if not os.path.exists(path):
        raise ReproduceError(f"experiment {name!r} is not known; allowed: {', '.join(names())}")
    with open(path) as f:
        raw = yaml.safe_load(f)
    allowed = {"title", "envs", "jobs", "common", "per_family", "per_env", "metrics", "smooth",
               "last_steps", "paper"}
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise ReproduceError(f"{path}: key {unknown[0]!r} is not known; "
                             f"allowed: {', '.join(sorted(allowed))}")
    overrides = [*raw.get("common", ()), *(a for v in raw["jobs"].values() for a in v),
                 *(a for v in (raw.get("per_env") or {}).values() for a in v),
                 *(a for v in (raw.get("per_family") or {}).values() for a in v)]
    try:
        check_keys(a.split("=", 1)[0] for a in overrides)
    except ConfigError as e:
        raise ReproduceError(f"{path}: {e}") from None
    paper = raw.get("paper") or {}
    for env, cells in (paper.get("values") or {}).items():
        if env not in raw["envs"] or not set(cells) <= set(raw["jobs"]):
            raise ReproduceError(f"{path}: the paper's values name {env!r} or a job "
                                 f"({', '.join(cells)}) that is not in envs or jobs")
    return Experiment(
        name=name, title=raw["title"], envs=tuple(raw["envs"]),
        jobs={k: tuple(v) for k, v in raw["jobs"].items()},
        common=tuple(raw.get("common", ())),
        per_family={k: tuple(v) for k, v in (raw.get("per_family") or {}).items()},
        per_env={k: tuple(v) for k, v in (raw.get("per_env") or {}).items()},
        metrics=tuple(raw.get("metrics", Experiment.metrics)),
        smooth=int(raw.get("smooth", Experiment.smooth)),
        last_steps=int(raw.get("last_steps", Experiment.last_steps)),
        paper=paper,
    )


def subset(exp: Experiment, env_names=None, programs=None) -> Experiment:
    """``exp`` restricted to some of its envs and programs (a program named by
    its label or by one of its jobs keeps all its jobs)."""
    if env_names:
        unknown = sorted(set(env_names) - set(exp.envs))
        if unknown:
            raise ReproduceError(f"--env {unknown[0]} is not in {exp.name}; "
                                 f"allowed: {', '.join(exp.envs)}")
        exp = dataclasses.replace(exp, envs=tuple(e for e in exp.envs if e in env_names))
    if programs:
        chosen = [p for p in exp.programs()
                  if p.label in programs or set(p.jobs.values()) & set(programs)]
        named = {p.label for p in exp.programs()} | set(exp.jobs)
        unknown = sorted(set(programs) - named)
        if unknown:
            raise ReproduceError(f"--only {unknown[0]} is not a program or job of {exp.name}; "
                                 f"allowed: {', '.join(sorted(named))}")
        keep = {j for p in chosen for j in p.jobs.values()}
        exp = dataclasses.replace(exp, jobs={j: a for j, a in exp.jobs.items() if j in keep})
    return exp


# ------------------------------------------------------------------ running

def _last_step(run_dir: str) -> int:
    return int(np.max(read_history(run_dir, 1, missing_ok=True).get("step", 0)))


def _total_steps(run_dir: str) -> int:
    with open(os.path.join(run_dir, "config.yaml")) as f:
        return int(yaml.safe_load(f)["total_steps"])


def _resumable(arg: str) -> bool:
    """Whether a resumed ``rcjax.train`` takes this override (``rcjax.train.RESUMABLE``;
    its config.yaml gives the rest)."""
    return arg.split("=", 1)[0] in RESUMABLE - {"resume"}


def _checkpointed(run_dir: str) -> bool:
    """Whether the program wrote a checkpoint (orbax's step directories)."""
    path = os.path.join(run_dir, "checkpoints")
    return os.path.isdir(path) and any(name.isdigit() for name in os.listdir(path))


def _seed_parts(seeds) -> list[tuple[str, list[str]]]:
    """(part directory, overrides) per seed of ``run --seed``: one seed each."""
    if seeds is None:
        return [("", [])]
    if not seeds or any(isinstance(k, bool) or not isinstance(k, int) or k < 0 for k in seeds) \
            or len(set(seeds)) < len(seeds):
        raise ReproduceError(f"--seed {seeds!r} must be distinct integers >= 0")
    return [(f"seed{k}", [f"seed={k}", "seeds=1"]) for k in seeds]


def commands(exp: Experiment, root: str, extra=(),
             seeds=None) -> list[tuple[str, list[str] | None]]:
    """(run_dir, rcjax.train arguments) per program; None where it has finished.
    With ``seeds``, each of them is a program of its own in ``<run_dir>/seed<K>``.
    A started program is resumed with those of ``extra`` a resume takes (it
    may be lengthened); one that stopped before its first checkpoint (it
    failed while starting, say) has nothing to resume and starts afresh."""
    if seeds is not None and any(a.split("=", 1)[0] in ("seed", "seeds") for a in extra):
        raise ReproduceError("--seed gives each program one seed; drop seed= and seeds= "
                             "from --set")
    parts = _seed_parts(seeds)
    out = []
    for env in exp.envs:
        for program in exp.programs():
            for part, one_seed in parts:
                out.append(_command(exp, root, env, program, part, [*extra, *one_seed]))
    return out


def _command(exp: Experiment, root: str, env: str, program: Program, part: str,
             extra) -> tuple[str, list[str] | None]:
    """``commands``' entry for one program (or seed part of one)."""
    run_dir = exp.run_dir(root, env, program.label)
    run_dir = os.path.join(run_dir, part) if part else run_dir
    if not os.path.exists(os.path.join(run_dir, "config.yaml")) or not _checkpointed(run_dir):
        return run_dir, [*exp.program_overrides(env, program, extra), f"run_dir={run_dir}"]
    resume = [f"resume={run_dir}", *filter(_resumable, extra)]
    total = next((int(a.split("=", 1)[1]) for a in resume if a.startswith("total_steps=")),
                 _total_steps(run_dir))
    return run_dir, None if _last_step(run_dir) >= total else resume


def run(exp: Experiment, root: str, extra=(), dry_run: bool = False, jobs: int = 1,
        progress_every: float = PROGRESS_EVERY, seeds=None) -> int:
    """Trains every unfinished program (with ``seeds``, one per seed and
    program, ``commands``), ``jobs`` at a time (each its own process;
    with several, each one's output goes to ``<run_dir>/output.log`` and a
    line every ``progress_every`` seconds gives each running program's
    steps), after printing the estimated wall time; returns how many did not
    finish (failed, or stopped by Ctrl-C). Once a program stops (Ctrl-C or
    SIGTERM: it checkpoints and exits 130), none still waiting starts; a
    Ctrl-C or SIGTERM to this process reaches the programs running as a
    SIGTERM (``Flight``)."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ReproduceError(f"--jobs {jobs!r} must be an integer >= 1")
    kept = [a for a in extra if not _resumable(a)]
    todo = []
    for run_dir, args in commands(exp, root, extra, seeds):
        if args is None:
            print(f"done already: {run_dir}", flush=True)
            continue
        if args[0].startswith("resume=") and kept:
            print(f"resuming {run_dir} with its own config.yaml; not applied: {' '.join(kept)}",
                  file=sys.stderr, flush=True)
        elif not args[0].startswith("resume=") and \
                os.path.exists(os.path.join(run_dir, "config.yaml")):
            print(f"starting {run_dir} afresh: it stopped before its first checkpoint",
                  file=sys.stderr, flush=True)
        todo.append((run_dir, args))
    if not todo:
        return 0
    programs = [_program(run_dir, args) for run_dir, args in todo]  # a bad config stops here
    todo = [(run_dir, args + _worker_share(physics, args, jobs))
            for (run_dir, args), (_, physics, *_) in zip(todo, programs)]
    for line in estimate_lines(todo, jobs, programs=programs):
        print(line, flush=True)
    cmds = [(run_dir, [sys.executable, "-m", "rcjax.train", *args]) for run_dir, args in todo]
    if dry_run:
        for _, cmd in cmds:
            print(" ".join(cmd[1:]), flush=True)
        return 0
    env = dict(os.environ, **memory_share(jobs, os.environ))

    status = dict.fromkeys((run_dir for run_dir, _ in cmds), "queued")
    flight = Flight()

    def one(run_dir: str, cmd: list[str]) -> int:
        """Runs one program; its exit code (130: stopped by Ctrl-C, checkpointed)."""
        if flight.stopped:  # checked again, under the lock, as it starts
            status[run_dir] = "ended"
            return STOPPED
        if jobs == 1:
            proc = flight.start(cmd, env=env)
        else:
            os.makedirs(run_dir, exist_ok=True)
            with open(os.path.join(run_dir, "output.log"), "a") as log:
                proc = flight.start(cmd, env=env, stdout=log, stderr=log)
        if proc is None:  # the sweep stopped before this one's turn
            status[run_dir] = "ended"
            return STOPPED
        status[run_dir] = "running"
        print(" ".join(cmd[1:]), flush=True)
        code = flight.wait(proc)
        if code == STOPPED:
            flight.stop()
            print(f"stopped: {run_dir} (checkpointed; run again to resume it)", flush=True)
        elif flight.stopped and code in (-signal.SIGTERM, -signal.SIGINT):
            # The stop came while it started up, before its first chunk: no
            # work is lost, and nothing failed.
            print(f"stopped: {run_dir} while starting (nothing to resume; run again to "
                  "start it)", flush=True)
        elif code != 0:
            print(f"failed: {run_dir}", file=sys.stderr, flush=True)
        elif jobs > 1:
            print(f"finished: {run_dir}", flush=True)
        status[run_dir] = "ended"
        return code

    # Threads only wait on the processes: the programs run side by side.
    pool, futures = ThreadPoolExecutor(jobs), []
    stop = threading.Event()
    if jobs > 1:
        start = time.monotonic()

        def report():
            while not stop.wait(progress_every):
                print(progress_line(status, os.path.join(root, exp.name),
                                    time.monotonic() - start), flush=True)

        threading.Thread(target=report, daemon=True).start()

    def on_sigterm(signum, frame):
        print("reproduce: SIGTERM: the running programs stop after their chunk",
              file=sys.stderr, flush=True)
        flight.stop(signal.SIGTERM)

    # Signal handlers can be set from the main thread only (a test may call run elsewhere).
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, on_sigterm) if main_thread else None
    try:
        for item in cmds:
            futures.append(pool.submit(one, *item))
        codes = [f.result() for f in futures]
    except KeyboardInterrupt:
        # A terminal's Ctrl-C reached the programs too (they share this process
        # group), but ``kill -INT`` of this process alone did not: a SIGTERM
        # stops them in either case, since after a Ctrl-C it changes nothing
        # (``rcjax.train._Interrupt``) where a second Ctrl-C would abort. Wait
        # for them to checkpoint their chunk; start no other.
        flight.stop(signal.SIGTERM)
        pool.shutdown(wait=True, cancel_futures=True)
        print(STOPPED_LINE, file=sys.stderr)
        return len(cmds) - sum(1 for f in futures if not f.cancelled() and f.result() == 0)
    finally:
        stop.set()
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
    pool.shutdown()
    if flight.stopped:  # a program stopped, and this process saw no Ctrl-C of its own
        print(STOPPED_LINE, file=sys.stderr)
    return sum(code != 0 for code in codes)


class Flight:
    """The programs a sweep has in flight. Once it stops (a program stopped,
    Ctrl-C, or SIGTERM to the sweep), none starts, even where a pool thread
    takes one up before the queue is cancelled; ``stop(signum)`` also sends
    ``signum`` to those running, so that a signal to the sweep alone (``kill``,
    ``kill -INT``) stops its programs rather than orphaning them. A program may
    have had a stop signal already (a terminal's Ctrl-C or a scheduler's SIGTERM
    reaches every process): a SIGTERM after it changes nothing
    (``rcjax.train._Interrupt``)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._running: set[subprocess.Popen] = set()
        self.stopped = False

    def start(self, cmd: list[str], **kwargs) -> subprocess.Popen | None:
        """``cmd`` started (``subprocess.Popen``'s keywords), or None once stopped."""
        with self._lock:
            if self.stopped:
                return None
            proc = subprocess.Popen(cmd, **kwargs)
            self._running.add(proc)
            return proc

    def wait(self, proc: subprocess.Popen) -> int:
        code = proc.wait()
        with self._lock:
            self._running.discard(proc)
        return code

    def stop(self, signum: int | None = None) -> None:
        with self._lock:
            self.stopped = True
            if signum is None:
                return
            for proc in self._running:
                if proc.poll() is None:
                    proc.send_signal(signum)


def _steps(n: int) -> str:
    return f"{n // 1000}k" if n >= 10_000 else str(n)


def progress_line(status: dict[str, str], base: str, elapsed_s: float) -> str:
    """One line: each running program's steps done of its total (from its
    metrics.csv and config.yaml, read while it writes them), and how many
    programs wait or have ended."""
    parts = []
    for run_dir, state in status.items():
        if state != "running":
            continue
        try:
            steps = f"{_steps(_last_step(run_dir))}/{_steps(_total_steps(run_dir))}"
        except (OSError, ValueError, KeyError, TypeError):  # not written yet, or mid-line
            steps = "starting"
        parts.append(f"{os.path.relpath(run_dir, base)} {steps}")
    counts = [sum(v == k for v in status.values()) for k in ("queued", "ended")]
    minutes = int(elapsed_s // 60)
    return (f"progress ({minutes // 60}:{minutes % 60:02d} h): {', '.join(parts) or 'none running'}"
            f"; {counts[0]} queued, {counts[1]} ended")


def memory_share(jobs: int, environ) -> dict[str, str]:
    """With ``jobs`` programs on one card, each process's allocator grows as
    it needs, up to its share: 90 % of the card split ``jobs`` ways. Uncapped
    growing allocators (each may take 75 %) run out of device memory between
    them although each program fits alone. A memory setting of the caller's
    own is kept."""
    keys = {"XLA_PYTHON_CLIENT_PREALLOCATE", "XLA_PYTHON_CLIENT_MEM_FRACTION",
            "XLA_PYTHON_CLIENT_ALLOCATOR"}
    if jobs == 1 or keys & set(environ):
        return {}
    return {"XLA_PYTHON_CLIENT_PREALLOCATE": "false",
            "XLA_PYTHON_CLIENT_MEM_FRACTION": f"{0.9 / jobs:.3f}"}


def _parse(args) -> dict:
    """``key=value`` overrides as rcjax.train's flat config takes them."""
    return {k: yaml.safe_load(v) for k, v in (a.split("=", 1) for a in args)}


def _program(run_dir: str, args) -> tuple[str, str | None, int, int, str]:
    """(env, physics or None, runs, steps left per run, algo) of a program to run."""
    flat = _parse(args)
    if "resume" in flat:
        with open(os.path.join(run_dir, "config.yaml")) as f:
            settings = {**yaml.safe_load(f), **flat}
        done = _last_step(run_dir)
    else:
        settings, done = flat_defaults(**flat), 0
    settings["resume"] = None
    try:
        cfg = resolve(settings)
    except ConfigError as e:
        raise ReproduceError(f"{run_dir}: {e}") from None
    return (cfg.env_name, cfg.env_kwargs.get("physics"), cfg.num_runs,
            cfg.total_steps - done, cfg.train.algo)


def _worker_share(physics: str | None, args, jobs: int) -> list[str]:
    """With several programs at once, ``physics=mujoco`` ones split the cores
    (a result never depends on the worker count)."""
    if jobs == 1 or physics != "mujoco" or any(a.startswith("physics_workers=") for a in args):
        return []
    return [f"physics_workers={max(1, usable_cpus() // jobs)}"]


def cpu_rates_line(rates, others) -> str:
    """Whose rates a CPU estimate reads, and how far other CPUs' records of
    the same benchmark lie from them (:func:`estimate.spread`)."""
    line = "the CPU rates are one machine's"
    found = estimate.spread(rates, others, "cpu")
    if found is None:
        return line + "; other CPUs differ"
    lo, hi, n = found
    times = f"{lo:.1f}x" if f"{lo:.1f}" == f"{hi:.1f}" else f"{lo:.1f}-{hi:.1f}x"
    return (line + f": on other CPUs the same benchmark measured {times} them "
            f"({n} record{'s' if n > 1 else ''}, experiments/bench/other_machines)")


def estimate_lines(todo, jobs: int, rates=None, device: str | None = None,
                   programs=None, sharing=None, others=None) -> list[str]:
    """The wall time ``run`` expects, from the benchmarks' rates on this device
    and, with ``jobs > 1``, how much programs side by side on it were measured
    to slow each other (``experiments/paper/estimate.py``); ``programs``:
    ``todo``'s :func:`_program` where the caller has them already; ``others``:
    other machines' records (:data:`estimate.OTHER_MACHINES_DIR`)."""
    if programs is None:
        programs = [_program(run_dir, args) for run_dir, args in todo]
    device = device_name() if device is None else device
    rates = estimate.load_rates() if rates is None else rates
    seconds, unknown, borrowed, physics_timed = [], [], set(), set()
    for env, physics, runs, steps, algo in programs:
        r = estimate.rate(rates, device, env, physics, runs, algo)
        if r is None:
            unknown.append(f"{env}" + (f" ({physics})" if physics else "") + f" x{runs}")
        else:
            seconds.append(estimate.program_seconds(r, runs, steps))
            physics_timed.add(physics)
            if r.algo != algo:
                borrowed.add(f"{env} {algo} (timed as {r.algo})")
    lines = [f"{len(todo)} program(s) to run, {jobs} at a time, on {device}."]
    if seconds:
        side_by_side = ""
        if jobs > 1:
            sharing = estimate.load_sharing() if sharing is None else sharing
            # One curve per physics: a sweep mixing them keeps the upper bound.
            curve = estimate.speedup_curve(sharing, device, *physics_timed) \
                if len(physics_timed) == 1 else None
            parallel = estimate.sweep_seconds(seconds, jobs, curve)
            side_by_side = f", about {_hours(parallel)} with {jobs} at a time " + (
                "if they do not slow each other" if curve is None else
                f"(programs side by side on this card, measured: {curve} one alone)")
        lines.append(f"estimated wall time of the {len(seconds)} with a measured rate: "
                     f"{_hours(sum(seconds))} one after another{side_by_side}"
                     " (rates: experiments/bench/results)")
        if device == "cpu":  # every CPU is "cpu" to JAX, and they differ
            others = estimate.load_rates(estimate.OTHER_MACHINES_DIR) if others is None else others
            lines.append(cpu_rates_line(rates, others))
    if borrowed:
        lines.append(f"no rate of their own algorithm for: {', '.join(sorted(borrowed))}")
    if unknown:
        lines.append(f"no measured rate on {device} for: {', '.join(sorted(set(unknown)))} "
                     "(python -m experiments.bench.bench_agent_steps adds one)")
    return lines


def device_name() -> str:
    """The first JAX device's kind (its platform where it has none), asked of a
    child process: a JAX client in this process would hold its share of the
    card (75 % by default) for as long as the programs it starts run."""
    query = ("import jax; d = jax.devices()[0]; "
             "print(getattr(d, 'device_kind', None) or d.platform)")
    env = dict(os.environ, XLA_PYTHON_CLIENT_PREALLOCATE="false")
    out = subprocess.run([sys.executable, "-c", query], env=env, capture_output=True, text=True)
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["no output"])[-1]
        raise ReproduceError(f"cannot list the JAX devices: {last}")
    return out.stdout.strip().splitlines()[-1]


def _hours(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds >= 3600 else f"{seconds / 60:.0f} min"


# ---------------------------------------------------------------- reporting

def _history(run_dir: str) -> dict[str, np.ndarray]:
    """``rcjax.logger.read_history`` without knowing the run count first: the
    CSV is chunk-major, so the ``run`` column gives it."""
    flat = read_history(run_dir, 1)
    if "run" not in flat:
        raise ReproduceError(f"{run_dir}/metrics.csv has no rows yet")
    n = int(flat["run"].max()) + 1
    return {k: v.reshape(-1, n) for k, v in flat.items()}


# A logged w is float32: a run at w_target may read a hair below it.
_W_TOL = 1e-4


def read_runs(run_dir: str, metrics) -> dict[int, dict]:
    """run index -> {"seed", "w_target", "curriculum", "failed_at" (the step of the
    chunk where the run went non-finite, or None), "t_switch" (at the last chunk: -1
    for a curriculum run still in phase 0, 0 for a baseline; None where not logged),
    "w_end" (the reward weight at the last chunk; None where not logged),
    "step": [chunks], metric: [chunks]}."""
    if not os.path.exists(os.path.join(run_dir, "metrics.csv")):
        raise ReproduceError(f"{run_dir} has no metrics.csv (run it first)")
    h = _history(run_dir)
    for m in metrics:
        if not _FIXED_W.match(m) and m not in h:
            raise ReproduceError(f"metric {m!r} is not in {run_dir}/metrics.csv; "
                                 f"it has: {', '.join(h)} (or r_w=<weight>)")

    def metric(name):
        fixed = _FIXED_W.match(name)
        if fixed:
            w = float(fixed.group(1))
            return (1.0 - w) * h["r_base"] + w * h["r_aux"]
        return h[name]

    values = {m: metric(m) for m in metrics}
    modes = _run_modes(run_dir)
    failed = failed_chunks(h, h["run"].shape[1])
    return {i: {"seed": int(h["seed"][0, i]), "w_target": float(h["w_target"][0, i]),
                "curriculum": modes.get(i),
                "failed_at": int(h["step"][failed[:, i], i][0]) if failed[:, i].any() else None,
                "t_switch": int(h["t_switch"][-1, i]) if "t_switch" in h else None,
                "w_end": float(h["w"][-1, i]) if "w" in h else None,
                "step": h["step"][:, i].astype(int), **{m: v[:, i] for m, v in values.items()}}
            for i in range(h["run"].shape[1])}


def _run_modes(run_dir: str) -> dict[int, str]:
    """run index -> its ``curriculum`` where the program swept it (a text column)."""
    with open(os.path.join(run_dir, "metrics.csv"), newline="") as f:
        rows = csv.DictReader(f)
        if "curriculum" not in (rows.fieldnames or ()):
            return {}
        modes = {}
        for r in rows:
            if int(r["run"]) in modes:
                break  # the first chunk names every run
            modes[int(r["run"])] = r["curriculum"]
    return modes


def final_value(step: np.ndarray, values: np.ndarray, last_steps: int) -> float:
    """The mean over the chunks of the last ``last_steps`` training steps
    (a chunk's ``step`` is the env step it ends at)."""
    window = values[step > step[-1] - last_steps]
    # An env without the metric (success_rate on DM Control) logs it empty.
    return float(np.nanmean(window)) if np.isfinite(window).any() else np.nan


def mean_std(values) -> tuple[float, float, int]:
    """Mean and sample standard deviation (ddof 1; NaN for one seed, which has
    no spread to report) over seeds."""
    v = np.asarray(values, np.float64)
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else float("nan"), len(v)


def smooth_window(window: int, total: int, protocol: int) -> int:
    """The paper's ``window`` (in chunks, over its protocol's ``protocol``
    steps) scaled to a run of ``total`` steps, so that it spans the same share
    of the curve: a shortened run's curve is not fitted whole by one window.
    Never above ``window``."""
    return max(1, round(window * min(1.0, total / protocol)))


def smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Savitzky-Golay over ``window`` points, polyorder 2 (the paper's figures).
    A curve shorter than the window stays raw: fitted whole, it would be one
    parabola."""
    from scipy.signal import savgol_filter

    return savgol_filter(y, window, 2) if len(y) >= window >= 3 else np.asarray(y, np.float64)


def collect(exp: Experiment, root: str) -> tuple[dict, list[str]]:
    """(env, job, w_target) -> {"final": {metric: [per seed]}, "curves": ...},
    and the run directories with no metrics yet."""
    groups, missing, firsts = {}, [], {}
    for env, program, run_dir in _program_runs(exp, root):
        if not os.path.exists(os.path.join(run_dir, "metrics.csv")):
            missing.append(run_dir)
            continue
        first = firsts.setdefault((env, program.label), run_dir)
        if first != run_dir:
            _same_but_seeds(run_dir, first)
        protocol = _protocol_steps(exp, env, program)
        for one in read_runs(run_dir, exp.metrics).values():
            job = (program.jobs[one["curriculum"]] if len(program.jobs) > 1
                   else next(iter(program.jobs.values())))
            g = groups.setdefault((env, job, one["w_target"]),
                                  {"final": defaultdict(list), "curves": defaultdict(list),
                                   "step": one["step"], "total": int(one["step"][-1]),
                                   "protocol": protocol, "failed": [], "switch": [],
                                   "annealing": [], "seeds": {}})
            if one["seed"] in g["seeds"] or not np.array_equal(one["step"], g["step"]):
                twice = one["seed"] in g["seeds"]
                raise ReproduceError(
                    f"{env} {job} w_target {one['w_target']:g}: "
                    + (f"seed {one['seed']} is in both {g['seeds'].get(one['seed'])} and "
                       f"{run_dir}" if twice else
                       f"{run_dir} logged {len(one['step'])} chunks to step "
                       f"{int(one['step'][-1]):,} and its other seeds {len(g['step'])} to "
                       f"{g['total']:,}; a cell's seeds must log the same chunks"))
            g["seeds"][one["seed"]] = run_dir
            if one["failed_at"] is not None:
                g["failed"].append((one["seed"], one["failed_at"]))
            if one["t_switch"] not in (None, 0):  # a curriculum run's
                g["switch"].append((one["seed"], one["t_switch"]))
                if one["t_switch"] > 0 and one["w_end"] is not None and \
                        one["w_end"] < one["w_target"] - _W_TOL:
                    g["annealing"].append((one["seed"], one["w_end"]))
            for m in exp.metrics:
                g["final"][m].append(final_value(one["step"], one[m], exp.last_steps))
                g["curves"][m].append(one[m])
    return groups, missing


_PART = re.compile(r"seed(\d+)")
# What may differ between the programs whose runs one cell gathers.
_PART_KEYS = {"seed", "seeds", "run_dir", "resume", "checkpoint_every", "compile_cache",
              "progress", "tensorboard", "physics_workers"}


def _program_runs(exp: Experiment, root: str):
    """(env, program, run directory) of every program of ``exp`` under ``root``:
    the program's directory, or where ``run --seed`` trained parts of it, those
    (``seed<K>/``, by K) and the directory itself where it holds metrics too."""
    out = []
    for env in exp.envs:
        for program in exp.programs():
            run_dir = exp.run_dir(root, env, program.label)
            parts = sorted((int(m.group(1)), os.path.join(run_dir, name))
                           for name in (os.listdir(run_dir) if os.path.isdir(run_dir) else ())
                           if (m := _PART.fullmatch(name)))
            whole = not parts or os.path.exists(os.path.join(run_dir, "metrics.csv"))
            out += [(env, program, d) for d in [run_dir] * whole + [d for _, d in parts]]
    return out


def _same_but_seeds(run_dir: str, first: str) -> None:
    """Raises unless the programs in ``run_dir`` and ``first`` (seed parts of one
    program) were configured alike but for their seeds and where they ran."""
    def config(d):
        with open(os.path.join(d, "config.yaml")) as f:
            return {k: v for k, v in yaml.safe_load(f).items() if k not in _PART_KEYS}

    mine, theirs = config(run_dir), config(first)
    for key in sorted(set(mine) | set(theirs)):
        if mine.get(key) != theirs.get(key):
            raise ReproduceError(
                f"{run_dir} and {first} are parts of one program but differ in {key} "
                f"({mine.get(key)!r} against {theirs.get(key)!r}); parts may differ only in "
                f"{', '.join(sorted(_PART_KEYS))}")


def _program_dirs(exp: Experiment, root: str) -> list[str]:
    """The run directories of ``exp`` under ``root`` that hold metrics."""
    return [d for *_, d in _program_runs(exp, root)
            if os.path.exists(os.path.join(d, "metrics.csv"))]


def _protocol_steps(exp: Experiment, env: str, program: Program) -> int:
    """The steps per run the experiment's config gives this program."""
    return _program("", exp.program_overrides(env, program) + ["run_dir=unused"])[3]


def table(exp: Experiment, groups: dict, metric: str) -> str:
    """Markdown: a row per env (and w_target where several), a column per job."""
    ws = sorted({w for _, _, w in groups})
    lines = ["| env | " + ("w_target | " if len(ws) > 1 else "") + " | ".join(exp.jobs) + " |",
             "|---|" + ("---|" if len(ws) > 1 else "") + "---|" * len(exp.jobs)]
    per_job = defaultdict(list)
    for env in exp.envs:
        for w in ws:
            cells = []
            for job in exp.jobs:
                g = groups.get((env, job, w))
                if g is None:
                    cells.append("")
                    continue
                mean, std, n = mean_std(g["final"][metric])
                if not np.isfinite(mean):
                    cells.append("")
                    continue
                per_job[job].append(mean)
                theirs = exp.paper_cell(metric, env, job, w)
                short = "".join(mark for mark, holds in (
                    ("*", g["total"] < g["protocol"]), ("†", g["failed"]),
                    ("‡", any(t < 0 for _, t in g["switch"])), ("§", g["annealing"])) if holds)
                spread = f" ± {std:.3f}" if n > 1 else " (1 seed)"
                cells.append(f"{mean:.3f}{spread}{short}"
                             + (f" (paper {theirs})" if theirs is not None else ""))
            if any(cells):
                lines.append(f"| {env} | " + (f"{w:g} | " if len(ws) > 1 else "")
                             + " | ".join(cells) + " |")
    if len(exp.envs) > 1:
        lines.append("| mean over rows | " + (" | " if len(ws) > 1 else "") + " | ".join(
            f"{np.mean(per_job[j]):.3f}" if per_job[j] else "" for j in exp.jobs) + " |")
    return "\n".join(lines)


def plot(exp: Experiment, groups: dict, metric: str, path: str) -> bool:
    """One panel per (env, w_target) that has the metric; False where none has."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    panels = sorted({(env, w) for (env, _, w), g in groups.items()
                     if np.isfinite(np.asarray(g["final"][metric])).all()},
                    key=lambda p: (exp.envs.index(p[0]), p[1]))
    if not panels:
        return False
    cols = min(4, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), squeeze=False)
    for ax, (env, w) in zip(axes.flat, panels):
        for job in exp.jobs:
            g = groups.get((env, job, w))
            if g is None or not np.isfinite(np.asarray(g["final"][metric])).all():
                continue
            n = min(len(c) for c in g["curves"][metric])
            curves = np.stack([c[:n] for c in g["curves"][metric]])
            window = smooth_window(exp.smooth, g["total"], g["protocol"])
            mean = smooth(np.nanmean(curves, 0), window)
            std = smooth(np.nanstd(curves, 0), window)
            x = g["step"][:n]
            ax.plot(x, mean, label=job)
            ax.fill_between(x, mean - std, mean + std, alpha=0.2)
        ax.set_title(env if len({p[1] for p in panels}) == 1 else f"{env}, w_target {w:g}")
        ax.set_xlabel("env steps")
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 200k, 1M: full counts overlap
        ax.set_ylabel(metric)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


# The versions a report names for each program; provenance.yaml holds the rest.
_MADE_WITH = ("jax", "flax", "mujoco", "mani_skill")


def _device(name: str) -> str:
    """A recorded device as the report names it: "gpu: NVIDIA H100 80GB HBM3",
    and "cpu" for JAX's CPU device (its kind is "cpu" too)."""
    return "cpu" if name == "cpu: cpu" else name


def made_with(run_dir: str) -> str | None:
    """What trained ``run_dir``, from its ``provenance.yaml`` (None without
    one): how many processes from which step, their devices, usable cores
    and CPU model, and the versions of :data:`_MADE_WITH`, each value once."""
    entries = provenance.read(run_dir)
    if not entries:
        return None
    with open(os.path.join(run_dir, "config.yaml")) as f:
        chunk_steps = int(yaml.safe_load(f)["chunk_steps"])

    def once(values):
        return ", ".join(dict.fromkeys(str(v) for v in values))

    first = entries[0]["from_chunk"] * chunk_steps
    n = len(entries)
    processes = f"{n} process{'es' if n > 1 else ''}"
    if first:
        processes += f" from step {first:,} (the steps before it: not recorded)"
    elif n > 1:
        processes += f" (a start and {n - 1} resume{'s' if n > 2 else ''})"
    parts = [processes,
             once(f"{len(e['devices'])} x {once(map(_device, e['devices']))}" for e in entries),
             once(e["host"].get("cpus_usable", e["host"]["cpu_count"]) for e in entries)
             + " CPU cores"]
    if any(e["host"].get("cpu") for e in entries):  # older records lack it
        parts.append("CPU " + once(e["host"].get("cpu") or "not recorded" for e in entries))
    for name in _MADE_WITH:
        if any(name in e["packages"] for e in entries):
            parts.append(name + " " + once(e["packages"][name] for e in entries
                                           if name in e["packages"]))
    return "; ".join(parts)


def report(exp: Experiment, root: str) -> str:
    """Writes ``report.md`` and ``<metric>.png`` next to the runs; returns the
    report's path."""
    groups, missing = collect(exp, root)
    if not groups:
        raise ReproduceError(f"no run of {exp.name} under {root} has metrics yet "
                             f"(python -m experiments.paper.reproduce run {exp.name})")
    out_dir = os.path.join(root, exp.name)
    totals = sorted({g["total"] for g in groups.values()})
    seeds = sorted({len(g["final"][exp.metrics[0]]) for g in groups.values()})
    lines = [f"# {exp.title}", "",
             f"Training steps per run: {', '.join(map(str, totals))}; seeds per cell: "
             f"{', '.join(map(str, seeds))}. Each cell: per run, the mean over its last "
             f"{exp.last_steps:,} training steps; then mean ± std (ddof 1) over seeds.", ""]
    if totals[0] <= exp.last_steps:
        lines += [f"**Shortened**: runs of {totals[0]:,} steps or fewer are averaged over "
                  f"the whole run, not over the paper's last {exp.last_steps:,} steps.", ""]
    short = sorted({(g["total"], g["protocol"]) for g in groups.values()
                    if g["total"] < g["protocol"]})
    if short:
        lines += ["Cells marked * are shortened runs: " + "; ".join(
            f"{t:,} of the protocol's {p:,} steps per run" for t, p in short) + ".", ""]
    several_w = len({w for _, _, w in groups}) > 1

    def cell(env, job, w):
        return f"{env} {job}" + (f" w_target {w:g}" if several_w else "")

    failed = [cell(env, job, w)
              + f", seed {seed} at step {step:,}"
              for (env, job, w), g in groups.items() for seed, step in g["failed"]]
    if failed:
        lines += ["Cells marked † hold a run that went non-finite; it kept its last finite "
                  "networks from then on, and its numbers are in the cell's mean: "
                  + "; ".join(failed) + ".", ""]
    switches = [cell(env, job, w) + " "
                + ", ".join(f"{t:,}" if t > 0 else "never" for _, t in sorted(g["switch"]))
                for (env, job, w), g in groups.items() if g["switch"]]
    if switches:
        never = any(t < 0 for g in groups.values() for _, t in g["switch"])
        lines += ["Switch steps of the curriculum runs (t_switch, by seed): "
                  + "; ".join(switches) + "." + (" Cells marked ‡ hold a curriculum run that "
                  "never left phase 0: it trained on r_base alone (w = 0) throughout."
                                                 if never else ""), ""]
    annealing = [cell(env, job, w) + ", "
                 + ", ".join(f"seed {seed} at w = {w_end:.3f}" for seed, w_end in g["annealing"])
                 for (env, job, w), g in groups.items() if g["annealing"]]
    if annealing:
        lines += ["Cells marked § hold a curriculum run that switched but had not reached "
                  "w_target at its last chunk, so its last steps trained on a smaller w: "
                  + "; ".join(annealing) + ".", ""]
    if missing:
        lines += [f"Not run yet ({len(missing)}, left out): "
                  + ", ".join(os.path.relpath(d, out_dir) for d in missing) + ".", ""]
    scaled = sorted({(smooth_window(exp.smooth, g["total"], g["protocol"]), g["total"])
                     for g in groups.values() if g["total"] < g["protocol"]})
    windows = (f"the paper's {exp.smooth} chunks scaled to a shortened run's share of the "
               "protocol (" + ", ".join(f"{w} chunks at {t:,} steps" for w, t in scaled) + ")"
               if scaled else f"{exp.smooth} chunks")
    for m in exp.metrics:
        png = f"{m.replace('=', '')}.png"
        lines += [f"## {m}", ""]
        if exp.paper.get("metric") == m:
            lines += ["In parentheses: the paper's value for the cell (its table, "
                      f"{exp.last_steps:,} last steps of its full protocol).", ""]
        if plot(exp, groups, m, os.path.join(out_dir, png)):
            lines += [table(exp, groups, m), "",
                      f"![{m}]({png}) (mean over seeds, Savitzky-Golay smoothed with "
                      f"polyorder 2 over {windows}; ± std shaded)", ""]
        else:
            lines += ["No run logs it.", ""]
    made = [(d, made_with(d)) for d in _program_dirs(exp, root)]
    if any(line for _, line in made):
        lines += ["## Made with", "", "From each program's provenance.yaml:", ""]
        lines += [f"- {os.path.relpath(d, out_dir)}: {line or 'not recorded'}"
                  for d, line in made]
        lines += [""]
    path = os.path.join(out_dir, "report.md")
    with open(path, "w") as f:
        f.write("\n".join(lines))
    return path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="the experiments and their titles")
    for cmd in ("run", "report"):
        s = sub.add_parser(cmd)
        s.add_argument("experiment")
        s.add_argument("--root", default="runs/paper")
        s.add_argument("--env", nargs="+", default=None, help="only these of its envs")
        s.add_argument("--only", nargs="+", default=None, metavar="PROGRAM",
                       help="only these programs: their labels (SAC+RC-SAC) or jobs")
        if cmd == "run":
            s.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE",
                           help="rcjax.train overrides for every job (e.g. total_steps=200000)")
            s.add_argument("--jobs", type=int, default=1,
                           help="programs in flight at once, each its own process")
            s.add_argument("--seed", type=int, nargs="+", default=None, metavar="K",
                           help="train each seed K as a program of its own, in "
                                "<program>/seed<K>/ (report gathers them)")
            s.add_argument("--dry-run", action="store_true")
    args = p.parse_args(argv)
    try:
        if args.cmd == "list":
            for n in names():
                print(f"{n:28s} {load(n).title}")
            return 0
        exp = subset(load(args.experiment), args.env, args.only)
        if args.cmd == "run":
            return 1 if run(exp, args.root, args.set, args.dry_run, args.jobs,
                            seeds=args.seed) else 0
        print(report(exp, args.root))
        return 0
    except ReproduceError as e:
        print(f"reproduce: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
