"""Settings for the whole test session (every xdist worker loads this first).

XLA's CPU backend compiles at optimisation level 0 unless ``XLA_FLAGS`` names
a level: on this suite's tiny configs compiling is most of the time, and
level 0 takes about a quarter off (``test_trainer.py`` on 2 cores: 6:33 ->
5:00). It changes how the programs are optimised, not what they compute (up
to float rounding; a test that compares two programs builds both the same
way). ``test_dmc.py`` chooses per task (``Task.fast_compile``), as its long
rollouts run long enough for the optimised code to pay. The CLI tests'
subprocesses inherit the setting.
"""

import os

_LEVEL = "--xla_backend_optimization_level"
if _LEVEL not in os.environ.get("XLA_FLAGS", ""):  # before any XLA backend starts
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_LEVEL}=0".strip()
