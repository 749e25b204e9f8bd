"""``python -m rcjax.train`` in a subprocess, as the CLI tests run it."""

import os
import subprocess
import sys


def cpu_env(**env_vars) -> dict:
    """This process's environment on the CPU, with ``env_vars`` added."""
    return dict(os.environ, JAX_PLATFORMS="cpu", **env_vars)


def cli(*args, cwd=None, timeout=600, **env_vars):
    """Run the CLI on the CPU; ``env_vars`` are added to the environment.

    The subprocess inherits conftest's XLA optimisation level (0): these runs
    test the CLI's plumbing on tiny budgets, where XLA's CPU compile is most
    of the time (a mobile-robot job: 86 s -> 60 s)."""
    return subprocess.run([sys.executable, "-m", "rcjax.train", *args], capture_output=True,
                          text=True, env=cpu_env(**env_vars), cwd=cwd, timeout=timeout)


def group_commands(pgid: int) -> str:
    """The command lines of process group ``pgid``'s processes, one a line (Linux /proc)."""
    lines = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/stat") as f:
                # Fields after the parenthesised name: state, ppid, pgrp, ...
                if int(f.read().rsplit(")", 1)[1].split()[2]) != pgid:
                    continue
            with open(f"/proc/{pid}/cmdline") as f:
                lines.append(f.read().replace("\0", " ").strip())
        except (OSError, IndexError, ValueError):
            continue  # it ended meanwhile
    return "\n".join(lines)


def wait_for_rows(proc: subprocess.Popen, metrics: str, rows: int, timeout: float) -> None:
    """Until ``metrics`` (a metrics.csv) has ``rows`` rows, ``proc`` has ended,
    or ``timeout`` seconds have passed."""
    import csv
    import time

    def count() -> int:
        if not os.path.exists(metrics):
            return 0
        with open(metrics) as f:
            return len(list(csv.DictReader(f)))

    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None and count() < rows:
        time.sleep(0.5)


def stop_midway(*args, run_dir, signum, after_rows: int, timeout=300):
    """Start the CLI in a process group of its own, send ``signum`` to the whole
    group (as a terminal's Ctrl-C or a batch scheduler's stop does, reaching
    any worker processes too) once ``metrics.csv`` has ``after_rows`` rows, and
    wait for it; returns ``(returncode, stderr, commands)``, ``commands`` being
    the group's command lines just before the signal."""
    import signal

    proc = subprocess.Popen([sys.executable, "-m", "rcjax.train", *args, f"run_dir={run_dir}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=cpu_env(), start_new_session=True)
    wait_for_rows(proc, os.path.join(run_dir, "metrics.csv"), after_rows, timeout)
    commands = group_commands(proc.pid)
    try:
        os.killpg(proc.pid, signum)
    except ProcessLookupError:
        pass  # it ended first: the caller's assertions say so
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
    return proc.returncode, err, commands
