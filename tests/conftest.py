"""Settings for the whole test session (every xdist worker loads this first).

On this suite's tiny configs compiling is most of the time, so XLA's CPU
backend is set up to compile fast, unless ``XLA_FLAGS`` already says
otherwise:

* optimisation level 0 takes about a quarter off (``test_trainer.py`` on 2
  cores: 6:33 -> 5:00);
* XLA's older CPU fusion emitter (``--xla_cpu_use_fusion_emitters=false``)
  about another quarter (jaxlib 0.10.2, 2 cores, same session: three trainer
  tests 68 s -> 48-52 s, two runs each; a ``test_dmc.py`` subset 256 s ->
  215 s; ``docs/dmc.md``, "Tests and runtime"). It is only added where this
  jaxlib knows the flag (an unknown flag aborts XLA), checked once in a
  subprocess.

Both change how the programs are compiled, not what they compute (up to float
rounding; a test that compares two programs builds both the same way, and a
test whose tolerance was measured under other options pins them, as
``test_dmc.py``'s line-search test does). ``test_dmc.py`` chooses the level
per task (``Task.fast_compile``), as its long rollouts run long enough for
optimised code to pay. The CLI tests' subprocesses inherit the settings.
"""

import os
import subprocess
import sys

_LEVEL = "--xla_backend_optimization_level"
_EMITTER = "--xla_cpu_use_fusion_emitters"


def _xla_knows(flag: str) -> bool:
    probe = "import jax.numpy as jnp; jnp.zeros(1).block_until_ready()"
    env = {**os.environ, "XLA_FLAGS": flag, "JAX_PLATFORMS": "cpu"}
    run = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True)
    return run.returncode == 0


_flags = os.environ.get("XLA_FLAGS", "")
if _LEVEL not in _flags:  # before any XLA backend starts
    _flags += f" {_LEVEL}=0"
if _EMITTER not in _flags and _xla_knows(f"{_EMITTER}=false"):
    _flags += f" {_EMITTER}=false"
os.environ["XLA_FLAGS"] = _flags.strip()
