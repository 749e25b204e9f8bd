"""The runs axis sharded over several devices gives each run the result of the
single-device program, to float32 rounding (4 CPU devices via XLA_FLAGS)."""

import json
import os
import subprocess
import sys

import pytest

from rcjax.config import ConfigError, local_devices


def test_sharded_runs_equal_the_single_device_program():
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=4"
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=flags.strip())  # keeps conftest's level
    script = os.path.join(os.path.dirname(__file__), "scripts", "shard_check.py")
    out = subprocess.run([sys.executable, script], capture_output=True, text=True, env=env,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["devices"] == 4
    assert result["one_shards"] == 1 and result["all_shards"] == 4
    # Not bitwise: XLA fuses and tiles a [4, ...] batch differently from four
    # [1, ...] shards, which moves float32 rounding (seen: 3e-7 after 4 chunks).
    assert result["max_abs_diff"] < 1e-5, result


def test_devices_option_is_checked():
    assert len(local_devices(1)) == 1
    assert local_devices("all")
    with pytest.raises(ConfigError, match="devices=99 is not allowed; choose all or a number"):
        local_devices(99)
    with pytest.raises(ConfigError, match="devices='some' is not allowed"):
        local_devices("some")
