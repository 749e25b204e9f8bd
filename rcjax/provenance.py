"""What a run was trained with, kept beside its metrics.

``provenance.yaml`` in the run directory holds one entry per process that
trained the run: the first start and each resume (a resume may run on
another machine). Each entry names the chunk it started from, the time, the
packages that set the numbers (JAX, the networks and optimiser, the physics)
with their versions, the devices, and the host's CPU (its model, and its
count with how many of those cores the process could use), so that a result
can say what made it without anyone having written it down. Two CPUs that
share a model name ("AMD EPYC") may differ in generation and vector width,
which change both the pace and the last bits of XLA's float arithmetic, so
the record keeps the family, model and widest vector extension too.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
import sys

import yaml

from envs import host

FILE = "provenance.yaml"
# The distributions whose versions can change a run's numbers or speed; the
# ones not installed (MuJoCo on a MobileRobot-only machine, ManiSkill's
# stack) are left out of the entry.
PACKAGES = ("jax", "jaxlib", "jax-cuda13-plugin", "jax-cuda12-plugin", "flax", "optax",
            "orbax-checkpoint", "numpy", "mujoco", "mujoco-mjx", "dm_control", "mani_skill",
            "sapien", "torch")


def versions(packages=PACKAGES) -> dict[str, str]:
    """``{distribution: version}`` of those of ``packages`` that are installed."""
    out = {}
    for name in packages:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return out


# The widest vector extension names which kernels XLA's CPU backend can use.
_VECTOR = ("avx512f", "avx2", "avx", "sse4_2", "asimd")


def cpu_model(path: str = "/proc/cpuinfo") -> str | None:
    """The first CPU's model name, family and model numbers and widest vector
    extension, read from Linux's ``/proc/cpuinfo`` (None where there is none):
    "AMD EPYC (family 25, model 1; avx2)"."""
    try:
        with open(path) as f:
            first = f.read().split("\n\n", 1)[0]
    except OSError:
        return None
    fields = {}
    for line in first.splitlines():
        key, sep, value = line.partition(":")
        if sep:
            fields.setdefault(key.strip(), value.strip())
    name = fields.get("model name") or fields.get("Model") or fields.get("CPU part")
    if not name:
        return None
    flags = set((fields.get("flags") or fields.get("Features") or "").split())
    numbers = ", ".join(f"{label} {fields[key]}" for key, label in
                        (("cpu family", "family"), ("model", "model")) if key in fields)
    widest = next((v for v in _VECTOR if v in flags), None)
    detail = "; ".join(x for x in (numbers, widest) if x)
    return f"{name} ({detail})" if detail else name


def entry(devices, chunk: int) -> dict:
    """One process's record: it trained from ``chunk`` on ``devices``."""
    return {
        "from_chunk": int(chunk),
        "started_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "packages": versions(),
        "devices": [f"{d.platform}: {d.device_kind}" for d in devices],
        "host": {"machine": platform.machine(), "cpu": cpu_model(), "cpu_count": os.cpu_count(),
                 "cpus_usable": host.usable_cpus(), "system": sys.platform},
    }


def read(run_dir: str) -> list[dict]:
    """The entries of ``run_dir``'s provenance file, oldest first ([] if none)."""
    path = os.path.join(run_dir, FILE)
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return yaml.safe_load(f) or []


def record(run_dir: str, devices, chunk: int, resume: bool) -> dict:
    """Writes this process's entry to ``run_dir``'s provenance file: after
    the earlier ones on a resume, alone on a fresh start. Written to a
    temporary file and renamed, so a crash leaves the old file whole."""
    new = entry(devices, chunk)
    entries = (read(run_dir) if resume else []) + [new]
    path = os.path.join(run_dir, FILE)
    with open(path + ".tmp", "w") as f:
        yaml.safe_dump(entries, f, sort_keys=False)
    os.replace(path + ".tmp", path)
    return new
