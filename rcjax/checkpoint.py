"""Atomic checkpoints of the whole train state with orbax-checkpoint.

The state (networks, optimisers, buffer, curriculum, env states, PRNG keys)
is one pytree; orbax writes each step to a temporary directory and renames it
when complete, so a crash mid-write never leaves a half checkpoint behind.
The step number is the count of chunks completed.

Orbax refuses zero-size arrays (an MJX model without actuator activations
has ``act.shape == (N, 0)``), so leaves are saved as a flat dict of the
non-empty ones and the empty ones are rebuilt from the template on restore.
"""

from __future__ import annotations

import os

import jax
import orbax.checkpoint as ocp


class Checkpointer:
    def __init__(self, run_dir: str, max_to_keep: int = 2):
        self.directory = os.path.abspath(os.path.join(run_dir, "checkpoints"))
        self.manager = ocp.CheckpointManager(
            self.directory,
            options=ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True),
        )

    def latest(self) -> int | None:
        return self.manager.latest_step()

    def save(self, chunks_done: int, state) -> None:
        if self.manager.latest_step() == chunks_done:
            return
        self.manager.save(chunks_done, args=ocp.args.StandardSave(_non_empty(state)))

    def restore(self, like, chunks_done: int | None = None):
        """Restores into the structure, shapes and dtypes of ``like``."""
        step = self.latest() if chunks_done is None else chunks_done
        if step is None:
            raise FileNotFoundError(f"no checkpoint under {self.directory}")
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, _non_empty(like))
        saved = self.manager.restore(step, args=ocp.args.StandardRestore(abstract))
        leaves, treedef = jax.tree.flatten(like)
        leaves = [saved.get(str(i), leaf) for i, leaf in enumerate(leaves)]
        return step, jax.tree.unflatten(treedef, leaves)

    def wait(self) -> None:
        self.manager.wait_until_finished()

    def close(self) -> None:
        self.manager.close()


def _non_empty(tree) -> dict:
    return {str(i): x for i, x in enumerate(jax.tree.leaves(tree)) if x.size > 0}
