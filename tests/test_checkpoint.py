"""Checkpoints: a round trip restores every leaf, including zero-size ones; a
checkpoint that cannot be read or was half written is passed over; one run
directory serves one process."""

import jax.numpy as jnp
import numpy as np
import pytest
from cli_run import cli

from rcjax.checkpoint import Checkpointer, CheckpointError, RunDirLock


def test_round_trip_keeps_every_leaf_including_empty_ones(tmp_path):
    state = {"act": jnp.zeros((3, 0)), "w": jnp.arange(6.0).reshape(2, 3),
             "step": jnp.int32(7), "key": jnp.array([1, 2], jnp.uint32)}
    ckpt = Checkpointer(str(tmp_path))
    ckpt.save(4, state)
    ckpt.wait()
    like = {k: jnp.zeros_like(v) for k, v in state.items()}
    step, restored = Checkpointer(str(tmp_path)).restore(like)
    assert step == 4
    for k in state:
        assert restored[k].shape == state[k].shape and restored[k].dtype == state[k].dtype
        np.testing.assert_array_equal(restored[k], state[k])


def test_only_complete_checkpoints_are_listed(tmp_path):
    ckpt = Checkpointer(str(tmp_path))
    ckpt.save(1, {"x": jnp.ones(3)})
    ckpt.save(2, {"x": jnp.ones(3) * 2})
    ckpt.wait()
    # orbax writes to a temporary directory and renames it when complete.
    names = sorted(p.name for p in (tmp_path / "checkpoints").iterdir())
    assert names == ["1", "2"]
    assert Checkpointer(str(tmp_path)).latest() == 2


def _corrupt(step_dir):
    """Truncates every file of a checkpoint (as a disk full or a crash might)."""
    for f in step_dir.rglob("*"):
        if f.is_file():
            f.write_bytes(b"")


def test_a_checkpoint_that_cannot_be_read_is_named_and_passed_over(tmp_path, capsys):
    ckpt = Checkpointer(str(tmp_path))
    ckpt.save(1, {"x": jnp.ones(3)})
    ckpt.save(2, {"x": jnp.ones(3) * 2})
    ckpt.wait()
    _corrupt(tmp_path / "checkpoints" / "2")
    step, restored = Checkpointer(str(tmp_path)).restore({"x": jnp.zeros(3)})
    assert step == 1
    np.testing.assert_array_equal(restored["x"], 1.0)
    err = [line for line in capsys.readouterr().err.splitlines() if line]
    assert len(err) == 1 and err[0].startswith("rcjax: checkpoint 2 under ")
    _corrupt(tmp_path / "checkpoints" / "1")
    with pytest.raises(CheckpointError, match="no checkpoint under .* can be read") as e:
        Checkpointer(str(tmp_path)).restore({"x": jnp.zeros(3)})
    assert "\n" not in str(e.value)


TINY = ["env=probe-action", "hidden=[16]", "batch_size=16", "buffer_capacity=1000",
        "chunk_steps=100", "prefill_steps=200", "progress=false", "compile_cache=null",
        "tensorboard=false", "checkpoint_every=1"]


def test_a_half_written_checkpoint_is_ignored_and_the_resume_is_exact(tmp_path):
    # A process killed while orbax writes checkpoint 4 leaves its temporary
    # directory behind; the resume starts from checkpoint 3 and then equals a
    # run that was never interrupted.
    assert cli(*TINY, "total_steps=500", f"run_dir={tmp_path / 'whole'}").returncode == 0
    assert cli(*TINY, "total_steps=300", f"run_dir={tmp_path / 'cut'}").returncode == 0
    half = tmp_path / "cut" / "checkpoints" / "4.orbax-checkpoint-tmp-1234567"
    half.mkdir()
    (half / "partial").write_bytes(b"\0" * 100)
    assert Checkpointer(str(tmp_path / "cut")).latest() == 3
    out = cli(f"resume={tmp_path / 'cut'}", "total_steps=500")
    assert out.returncode == 0, out.stderr
    cut, whole = ((tmp_path / d / "metrics.csv").read_text() for d in ("cut", "whole"))
    assert cut == whole


def test_a_second_process_on_the_same_run_dir_is_refused_in_one_line(tmp_path):
    with RunDirLock(str(tmp_path)):
        out = cli(*TINY, "total_steps=300", f"run_dir={tmp_path}")
    assert out.returncode == 2
    errors = [line for line in out.stderr.splitlines() if line.startswith("rcjax: error:")]
    assert len(errors) == 1 and "is in use by another rcjax process" in errors[0], out.stderr
    assert not (tmp_path / "metrics.csv").exists()
