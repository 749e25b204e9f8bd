"""``python -m rcjax.train`` in a subprocess, as the CLI tests run it."""

import os
import subprocess
import sys


def cli(*args, cwd=None, timeout=600, **env_vars):
    """Run the CLI on the CPU; ``env_vars`` are added to the environment.

    These runs test the CLI's plumbing on tiny budgets, where XLA's CPU
    compile is most of the time: its backend optimisation level 0 takes about
    a third off (a mobile-robot job: 86 s -> 60 s). It changes how the
    programs are optimised, not what they compute (up to float rounding,
    which these tests compare only between runs made the same way)."""
    flags = (os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0").strip()
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=flags, **env_vars)
    return subprocess.run([sys.executable, "-m", "rcjax.train", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=timeout)
