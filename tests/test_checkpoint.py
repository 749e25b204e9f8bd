"""Checkpoints: a round trip restores every leaf, including zero-size ones; a
checkpoint that cannot be read or was half written is passed over; one run
directory serves one process."""

import os
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_run import cli, cpu_env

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


def test_running_out_of_memory_while_restoring_passes_over_no_checkpoint(tmp_path,
                                                                          monkeypatch):
    # A full card is not a broken checkpoint: taking checkpoint 1 instead of 2
    # would drop the chunks after 1 from metrics.csv on resume.
    ckpt = Checkpointer(str(tmp_path))
    ckpt.save(1, {"x": jnp.ones(3)})
    ckpt.save(2, {"x": jnp.ones(3) * 2})
    ckpt.wait()
    def full(self, like, step):
        raise jax.errors.JaxRuntimeError(
            "RESOURCE_EXHAUSTED: Out of memory while trying to allocate 4.00GiB\nmore")
    monkeypatch.setattr(Checkpointer, "_restore", full)
    with pytest.raises(CheckpointError, match="restoring checkpoint 2 under .* ran out of "
                       "memory .*the checkpoint is kept") as e:
        Checkpointer(str(tmp_path)).restore({"x": jnp.zeros(3)})
    assert "\n" not in str(e.value)
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == ["1", "2"]


@pytest.mark.parametrize("like, problem", [
    ({"x": jnp.zeros(3), "n": jnp.zeros(2)}, r"\['n'\]: stored int32\[2\], expected float32\[2\]"),
    ({"x": jnp.zeros(4), "n": jnp.zeros(2, jnp.int32)}, r"\['x'\]: stored float32\[3\]"),
    ({"x": jnp.zeros(3), "n": jnp.zeros(2, jnp.int32), "new": jnp.zeros(1)},
     "2 arrays stored, 3 expected"),
], ids=["dtype", "shape", "count"])
def test_a_checkpoint_of_another_layout_is_one_error_not_a_cast(tmp_path, like, problem):
    # A state whose leaves differ from the stored ones (a newer rcjax adds an
    # info field, say): orbax alone would cast a leaf of another dtype, or
    # pass over every checkpoint as unreadable.
    ckpt = Checkpointer(str(tmp_path))
    ckpt.save(1, {"x": jnp.ones(3), "n": jnp.array([1, 2], jnp.int32)})
    ckpt.save(2, {"x": jnp.ones(3), "n": jnp.array([3, 4], jnp.int32)})
    ckpt.wait()
    with pytest.raises(CheckpointError, match=f"checkpoint 2 under .* holds a train state of "
                       f"another layout .*{problem}") as e:
        Checkpointer(str(tmp_path)).restore(like)
    assert "\n" not in str(e.value)


TINY = ["env=probe-action", "hidden=[16]", "batch_size=16", "buffer_capacity=1000",
        "chunk_steps=100", "prefill_steps=200", "progress=false", "compile_cache=null",
        "tensorboard=false", "checkpoint_every=1"]


def test_a_run_killed_while_writing_a_checkpoint_resumes_exactly(tmp_path):
    # SIGKILL while orbax writes a checkpoint (its temporary directory is there,
    # an earlier one is complete); the resume starts from the complete one and
    # then equals a run that was never interrupted.
    big = [*TINY, "buffer_capacity=3000000"]  # a write that takes a while
    cut = tmp_path / "cut"
    proc = subprocess.Popen(
        [sys.executable, "-m", "rcjax.train", *big, "total_steps=100000", f"run_dir={cut}"],
        env=cpu_env(), stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL)
    deadline, killed_in = time.time() + 300, None
    while time.time() < deadline and proc.poll() is None:
        names = os.listdir(cut / "checkpoints") if (cut / "checkpoints").exists() else []
        writing = [n for n in names if "orbax-checkpoint-tmp" in n]
        if writing and any(n.isdigit() for n in names):
            proc.send_signal(signal.SIGKILL)
            killed_in = writing[0]
            break
        time.sleep(0.002)
    proc.wait()
    assert killed_in is not None, "the run ended before a checkpoint write could be interrupted"
    assert killed_in in os.listdir(cut / "checkpoints")  # the write was cut short
    complete = Checkpointer(str(cut)).latest()
    assert complete is not None and complete < 8
    out = cli(f"resume={cut}", "total_steps=800")
    assert out.returncode == 0, out.stderr
    assert cli(*big, "total_steps=800", f"run_dir={tmp_path / 'whole'}").returncode == 0
    rows = [(tmp_path / d / "metrics.csv").read_text() for d in ("cut", "whole")]
    assert rows[0] == rows[1]


def test_a_second_process_on_the_same_run_dir_is_refused_in_one_line(tmp_path):
    with RunDirLock(str(tmp_path)):
        out = cli(*TINY, "total_steps=300", f"run_dir={tmp_path}")
    assert out.returncode == 2
    errors = [line for line in out.stderr.splitlines() if line.startswith("rcjax: error:")]
    assert len(errors) == 1 and "is in use by another rcjax process" in errors[0], out.stderr
    assert not (tmp_path / "metrics.csv").exists()
