"""Atomic checkpoints of the whole train state with orbax-checkpoint.

The state (networks, optimisers, buffer, curriculum, env states, PRNG keys)
is one pytree; orbax writes each step to a temporary directory and renames it
when complete, so a crash mid-write never leaves a half checkpoint behind.
The step number is the count of chunks completed.

Orbax refuses zero-size arrays (an MJX model without actuator activations
has ``act.shape == (N, 0)``), so leaves are saved as a flat dict of the
non-empty ones and the empty ones are rebuilt from the template on restore.

A run directory is locked while a process trains in it (:class:`RunDirLock`),
and a checkpoint that cannot be read is reported and passed over. One whose
leaves differ in number, shape or dtype from the state that the run's config
builds now (written by another version of rcjax) is an error of its own:
orbax would cast a leaf of another dtype without a word.
"""

from __future__ import annotations

import os
import sys

import filelock
import jax
import numpy as np
import orbax.checkpoint as ocp

from rcjax.config import ConfigError


class Checkpointer:
    def __init__(self, run_dir: str, max_to_keep: int = 2):
        self.directory = os.path.abspath(os.path.join(run_dir, "checkpoints"))
        self.manager = ocp.CheckpointManager(
            self.directory,
            options=ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True),
            item_handlers=ocp.StandardCheckpointHandler(),
        )

    def latest(self) -> int | None:
        return self.manager.latest_step()

    def save(self, chunks_done: int, state) -> None:
        if self.manager.latest_step() == chunks_done:
            return
        self.manager.save(chunks_done, args=ocp.args.StandardSave(_non_empty(state)))

    def restore(self, like, chunks_done: int | None = None):
        """Restores into the structure, shapes and dtypes of ``like``: the
        checkpoint ``chunks_done`` or, by default, the newest one that reads
        (one that does not, e.g. truncated on disk, is named in one line on
        stderr and the one before it is taken). Running out of memory while
        restoring is an error of its own: the checkpoint is not passed over."""
        if chunks_done is not None:
            return chunks_done, self._restore(like, chunks_done)
        steps = sorted(self.manager.all_steps(), reverse=True)
        if not steps:
            raise CheckpointError(f"no checkpoint under {self.directory}")
        for step in steps:
            try:
                return step, self._restore(like, step)
            except LayoutMismatch:
                raise  # the older checkpoints hold the same layout
            except Exception as e:  # orbax and tensorstore raise many kinds
                if _out_of_memory(e):
                    # Not the checkpoint's fault: passing over it to an older one
                    # would drop the chunks after that one.
                    raise CheckpointError(
                        f"restoring checkpoint {step} under {self.directory} ran out of "
                        f"memory ({_first_line(e)}); the checkpoint is kept: free memory "
                        f"(fewer programs on the card) and resume again") from None
                print(f"rcjax: checkpoint {step} under {self.directory} cannot be read "
                      f"({type(e).__name__}: {_first_line(e)})", file=sys.stderr, flush=True)
        raise CheckpointError(f"no checkpoint under {self.directory} can be read (tried "
                              f"{', '.join(map(str, steps))}); start the run again")

    def _restore(self, like, step: int):
        wanted = _non_empty(like)
        metadata = self.manager.item_metadata(step)
        problem = None if metadata is None else _layout_problem(metadata, wanted, like)
        if problem is not None:
            raise LayoutMismatch(
                f"checkpoint {step} under {self.directory} holds a train state of another "
                f"layout than this version of rcjax builds for the run's config ({problem}); "
                "resume it with the version that wrote it, or start the run again")
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, wanted)
        saved = self.manager.restore(step, args=ocp.args.StandardRestore(abstract))
        leaves, treedef = jax.tree.flatten(like)
        return jax.tree.unflatten(treedef, [saved.get(str(i), x) for i, x in enumerate(leaves)])

    def wait(self) -> None:
        self.manager.wait_until_finished()

    def close(self) -> None:
        self.manager.close()


class CheckpointError(ConfigError):
    """No usable checkpoint (the CLI prints it as one line)."""


class LayoutMismatch(CheckpointError):
    """The checkpoint's leaves are not those of the state to restore into."""


class RunDirInUse(ConfigError):
    """Another process trains in this run directory."""


class RunDirLock:
    """An exclusive lock on a run directory while one process trains in it
    (released when the process ends, however it ends)."""

    def __init__(self, run_dir: str):
        self.path = os.path.join(run_dir, ".rcjax.lock")
        self.lock = filelock.FileLock(self.path)

    def __enter__(self):
        try:
            self.lock.acquire(timeout=0)
        except filelock.Timeout:
            raise RunDirInUse(f"run_dir={os.path.dirname(self.path)} is in use by another "
                              f"rcjax process (it holds {self.path}); wait for it to end or "
                              f"choose another run_dir") from None
        return self

    def __exit__(self, *exc):
        self.lock.release()


def _out_of_memory(e: Exception) -> bool:
    text = str(e)
    return isinstance(e, MemoryError) or "RESOURCE_EXHAUSTED" in text or \
        "out of memory" in text.lower()


def _first_line(e: Exception) -> str:
    text = str(e).strip().splitlines()
    return text[0][:200] if text else ""


def _layout_problem(stored, wanted: dict, like) -> str | None:
    """The first difference between the stored arrays (orbax's metadata) and
    ``wanted`` (``_non_empty(like)``), in words; ``None`` where they agree."""
    if stored.keys() != wanted.keys():
        return f"{len(stored)} arrays stored, {len(wanted)} expected"
    for k, x in wanted.items():
        have = (tuple(stored[k].shape), np.dtype(stored[k].dtype))
        if have != (tuple(x.shape), np.dtype(x.dtype)):
            path = jax.tree_util.keystr(jax.tree_util.tree_flatten_with_path(like)[0][int(k)][0])
            return (f"{path}: stored {have[1]}{list(have[0])}, "
                    f"expected {np.dtype(x.dtype)}{list(x.shape)}")
    return None


def _non_empty(tree) -> dict:
    return {str(i): x for i, x in enumerate(jax.tree.leaves(tree)) if x.size > 0}
