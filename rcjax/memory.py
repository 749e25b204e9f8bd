"""Whether a sweep's train state fits its devices, known before anything is allocated.

The train state (networks, optimisers, replay buffer, env states) of ``N``
runs is sized from ``jax.eval_shape`` of the runner's ``init``: nothing is
allocated. It must fit in :data:`FRACTION` of the devices' memory (the rest
is for XLA's temporaries, which are a fraction of the buffer: the chunk
updates the donated state in place, ``tests/test_memory.py``).
"""

from __future__ import annotations

import os

import jax

from rcjax.config import ConfigError

FRACTION = 0.9
GIB = 2**30


def device_bytes(device) -> int | None:
    """Memory of one device: an accelerator's own limit, or the host's
    available memory for a CPU device (``None`` where neither is known)."""
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    if stats and stats.get("bytes_limit"):
        return int(stats["bytes_limit"])
    if device.platform == "cpu":
        try:
            with open("/proc/meminfo") as f:
                for line in f:
                    if line.startswith("MemAvailable:"):
                        return int(line.split()[1]) * 1024
        except OSError:
            pass
        if hasattr(os, "sysconf"):
            return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
    return None


def state_bytes(runner, hparams, keys) -> int:
    """Bytes of the train state of every run, from shapes alone."""
    shapes = jax.eval_shape(runner._init, hparams, keys)
    return sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(shapes))


def check_fits(need: int, runs: int, devices, have_per_device: int | None = None) -> None:
    """Raises a one-line ``ConfigError`` when ``need`` bytes for ``runs`` runs
    exceed :data:`FRACTION` of the devices' memory (``have_per_device``:
    measured where ``None``; nothing is checked where it is unknown)."""
    have = device_bytes(devices[0]) if have_per_device is None else have_per_device
    if have is None:
        return
    have *= len(devices)
    if need <= FRACTION * have:
        return
    per_run = need / runs
    fits = int(FRACTION * have // per_run)
    fits -= fits % len(devices)
    where = f"{len(devices)} {devices[0].platform} device(s)"
    raise ConfigError(
        f"seeds x sweep = {runs} runs need {need / GIB:.1f} GiB for their train state "
        f"({per_run / GIB:.2f} GiB a run, mostly the replay buffer: buffer_capacity); "
        f"{where} have {have / GIB:.1f} GiB, of which {FRACTION:.0%} is usable: at most "
        f"{fits} runs fit (or lower buffer_capacity)")


def unused_rows(buffer_capacity: int, total_steps: int) -> str | None:
    """A line saying that the buffer holds more rows than the run takes, if it does."""
    if buffer_capacity <= total_steps:
        return None
    return (f"rcjax: buffer_capacity={buffer_capacity} rows is more than the {total_steps} env "
            f"steps a run takes; {buffer_capacity - total_steps} rows per run stay empty "
            f"(buffer_capacity={total_steps} holds the whole run)")
