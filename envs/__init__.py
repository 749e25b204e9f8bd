"""Environments behind one contract (``envs.core``): ``envs.make(name)``.

Names follow SPEC section 3: DM Control tasks as ``domain-task``,
``mobile-robot`` and the ManiSkill3 tasks. Each family is imported lazily so
that, say, the probe environments load without MuJoCo.
"""

from __future__ import annotations

import importlib
import os

from envs.core import Env, EnvState
from envs.families import FAMILIES, Family

# The tasks are state-only and render nothing through dm_control; without a
# display its default (GLFW) only warns that DISPLAY is missing. A user's own
# MUJOCO_GL wins.
os.environ.setdefault("MUJOCO_GL", "disable")

__all__ = ["FAMILIES", "Env", "EnvState", "Family", "make", "names", "family"]

# name -> (family, module, factory attribute), in the families' order.
_REGISTRY: dict[str, tuple[str, str, str]] = {
    name: (fam, *entry) for fam, f in FAMILIES.items() for name, entry in f.tasks.items()}


def names(include_probes: bool = False) -> list[str]:
    return [n for n, (fam, *_) in _REGISTRY.items() if include_probes or fam != "probe"]


def family(name: str) -> str:
    """The family a task declares (``envs.families.FAMILIES``): ``dmc``,
    ``mobile_robot``, ``maniskill`` or ``probe``."""
    if name not in _REGISTRY:
        raise ValueError(
            f"env={name!r} is not known; allowed: {', '.join(names(include_probes=True))}")
    return _REGISTRY[name][0]


def make(name: str, **overrides) -> Env:
    """Builds the environment ``name``; unknown names fail with the allowed ones.

    DM Control tasks take ``physics="fast" | "faithful"`` (MJX, ``envs/dmc/base.py``)
    or ``physics="mujoco"`` (MuJoCo C on the host, ``envs/dmc/native.py``, with
    ``workers=``).
    """
    if name not in _REGISTRY:
        raise ValueError(
            f"env={name!r} is not known; allowed: {', '.join(names(include_probes=True))}"
        )
    _, module, attr = _REGISTRY[name]
    factory = getattr(importlib.import_module(module), attr)
    if family(name) == "dmc" and overrides.get("physics") == "mujoco":
        from envs.dmc.native import NativeEnv  # MuJoCo C on the host

        overrides.pop("physics")
        return NativeEnv(factory, **overrides)
    return factory(**overrides)
