"""Checkpoints: a round trip restores every leaf, including zero-size ones."""

import jax.numpy as jnp
import numpy as np

from rcjax.checkpoint import Checkpointer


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
