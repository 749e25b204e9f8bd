"""Environments behind one contract (``envs.core``): ``envs.make(name)``.

Names follow SPEC section 3: DM Control tasks as ``domain-task``,
``mobile-robot`` and the ManiSkill3 tasks. Each family is imported lazily so
that, say, the probe environments load without MuJoCo.
"""

from __future__ import annotations

import importlib
import os

from envs.core import Env, EnvState

# The tasks are state-only and render nothing through dm_control; without a
# display its default (GLFW) only warns that DISPLAY is missing. A user's own
# MUJOCO_GL wins.
os.environ.setdefault("MUJOCO_GL", "disable")

__all__ = ["Env", "EnvState", "make", "names", "family"]

# name -> (module, factory attribute).
_REGISTRY: dict[str, tuple[str, str]] = {
    "pendulum-swingup": ("envs.dmc.pendulum", "SwingUp"),
    "walker-run": ("envs.dmc.walker", "Run"),
    "walker-walk": ("envs.dmc.walker", "Walk"),
    "cheetah-run": ("envs.dmc.cheetah", "Run"),
    "reacher-easy": ("envs.dmc.reacher", "Easy"),
    "reacher-hard": ("envs.dmc.reacher", "Hard"),
    "finger-spin": ("envs.dmc.finger", "Spin"),
    "finger-turn-easy": ("envs.dmc.finger", "TurnEasy"),
    "finger-turn-hard": ("envs.dmc.finger", "TurnHard"),
    "ball_in_cup-catch": ("envs.dmc.ball_in_cup", "Catch"),
    "fish-upright": ("envs.dmc.fish", "Upright"),
    "fish-swim": ("envs.dmc.fish", "Swim"),
    "mobile-robot": ("envs.mobile_robot.env", "MobileRobot"),
    "PickCubeMO-v1": ("envs.maniskill.tasks", "PickCube"),
    "PullCubeMO-v1": ("envs.maniskill.tasks", "PullCube"),
    "PullCubeToolMO-v1": ("envs.maniskill.tasks", "PullCubeTool"),
    "LiftPegUprightMO-v1": ("envs.maniskill.tasks", "LiftPegUpright"),
    # Probe environments with known values (tests and debugging).
    "probe-constant": ("envs.probes", "ConstantReward"),
    "probe-action": ("envs.probes", "ActionReward"),
    "probe-two-step": ("envs.probes", "TwoStep"),
    "probe-nan-reward": ("envs.probes", "NaNReward"),
}


def names(include_probes: bool = False) -> list[str]:
    return [n for n in _REGISTRY if include_probes or not n.startswith("probe-")]


def family(name: str) -> str:
    """``dmc``, ``mobile_robot``, ``maniskill`` or ``probe``."""
    if name.startswith("probe-"):
        return "probe"
    if name == "mobile-robot":
        return "mobile_robot"
    if name.endswith("MO-v1"):
        return "maniskill"
    return "dmc"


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
    module, attr = _REGISTRY[name]
    factory = getattr(importlib.import_module(module), attr)
    if family(name) == "dmc" and overrides.get("physics") == "mujoco":
        from envs.dmc.native import NativeEnv  # MuJoCo C on the host

        overrides.pop("physics")
        return NativeEnv(factory, **overrides)
    return factory(**overrides)
