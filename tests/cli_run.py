"""``python -m rcjax.train`` in a subprocess, as the CLI tests run it."""

import os
import subprocess
import sys


def cli(*args, cwd=None, timeout=600, **env_vars):
    """Run the CLI on the CPU; ``env_vars`` are added to the environment.

    The subprocess inherits conftest's XLA optimisation level (0): these runs
    test the CLI's plumbing on tiny budgets, where XLA's CPU compile is most
    of the time (a mobile-robot job: 86 s -> 60 s)."""
    env = dict(os.environ, JAX_PLATFORMS="cpu", **env_vars)
    return subprocess.run([sys.executable, "-m", "rcjax.train", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=timeout)
