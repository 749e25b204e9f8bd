"""``python -m rcjax.train`` end to end on a tiny budget, and its errors."""

import csv
import os
import subprocess
import sys

import pytest
import yaml

TINY = ["env=probe-action", "hidden=[16]", "batch_size=16", "buffer_capacity=1000",
        "chunk_steps=100", "prefill_steps=200", "progress=false"]


def cli(*args, cwd=None):
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    return subprocess.run([sys.executable, "-m", "rcjax.train", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=600)


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_train_writes_config_metrics_tensorboard_and_checkpoints(tmp_path):
    run_dir = tmp_path / "run"
    out = cli(*TINY, "total_steps=500", "seeds=2", "w_target=[0.25,0.5]",
              f"run_dir={run_dir}")
    assert out.returncode == 0, out.stderr
    rows = read_csv(run_dir / "metrics.csv")
    assert len(rows) == 5 * 4  # chunks x runs
    for column in ("step", "run", "seed", "w_target", "w", "phase", "r_base", "r_aux",
                   "r_w_target", "episode_return", "critic_loss", "actor_loss"):
        assert column in rows[0]
    assert {(r["seed"], r["w_target"]) for r in rows} == {
        ("0", "0.25"), ("0", "0.5"), ("1", "0.25"), ("1", "0.5")}
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert config["env"] == "probe-action" and config["batch_size"] == 16
    assert len(os.listdir(run_dir / "tb")) == 4
    assert "5" in os.listdir(run_dir / "checkpoints")
    assert "r_base" in out.stdout  # the closing summary table


def test_resume_continues_from_the_last_checkpoint(tmp_path):
    run_dir = tmp_path / "run"
    assert cli(*TINY, "total_steps=300", f"run_dir={run_dir}").returncode == 0
    out = cli(f"resume={run_dir}", "total_steps=500")
    assert out.returncode == 0, out.stderr
    rows = read_csv(run_dir / "metrics.csv")
    assert [int(r["chunk"]) for r in rows] == [1, 2, 3, 4, 5]
    assert [int(r["step"]) for r in rows] == [100, 200, 300, 400, 500]


@pytest.mark.parametrize("args, message", [
    (["env=walker-runn"], "env='walker-runn' is not known; allowed: "),
    (["w_target=1.5"], "w_target=1.5 is outside [0, 1)"),
    (["algo=ppo"], "algo='ppo' is not allowed; choose one of: sac, td3"),
    (["colour=red"], "unknown key 'colour'; allowed keys: "),
    (["resume={tmp}/not-a-run"], "has no config.yaml"),
])
def test_bad_input_fails_at_once_with_one_line(tmp_path, args, message):
    out = cli(*(a.format(tmp=tmp_path) for a in args), f"run_dir={tmp_path / 'x'}")
    assert out.returncode == 2
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert lines == [lines[0]] and message in lines[0], out.stderr
    assert "Traceback" not in out.stderr
