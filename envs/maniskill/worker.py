"""One ManiSkill3 env in one worker process (SPEC section 6).

ManiSkill's CPU backend (``physx_cpu``) holds one env per process, so the
bridge (``bridge.py``) runs one of these per vmapped run. This module imports
only numpy at the top and runs as a plain script: a worker is a fresh
interpreter (forking a process that runs JAX is unsafe) that never loads JAX.

Protocol over a socket (``multiprocessing.connection``): once the env is
made the worker sends ``("ok", (obs_size, action_size, n_arm_joints))``, then
answers every command with ``("ok", payload)`` or ``("error", one line)``.

* ``("reset", seed)`` -> ``(obs, qvel_arm)``
* ``("step", action)`` -> ``(obs, r_base, success, terminated, qvel_arm)``
* ``("close", None)`` -> exits
"""

from __future__ import annotations

import os

import numpy as np


class _RenderMaterialStandIn:
    """Accepts what ManiSkill's builders set on a render material and renders
    nothing. SAPIEN's own ``RenderMaterial`` needs a Vulkan device even when
    the scene has no render system (``render_backend="none"``), but with no
    render system the builders never read the material back (state
    observations do not render), so a plain attribute holder is enough."""

    def __init__(self, *args, **kwargs):
        for k, v in kwargs.items():
            setattr(self, k, v)

    def set_base_color(self, color):
        self.base_color = color

    def __getattr__(self, name):  # any unset texture / property reads as None
        if name.startswith("__"):
            raise AttributeError(name)
        return None


class _RenderTextureStandIn(_RenderMaterialStandIn):
    """The same for textures (ManiSkill's ground loads one)."""


def patch_render_if_no_device() -> bool:
    """Swaps in the stand-ins when SAPIEN finds no rendering device; returns
    whether it did. A machine with Vulkan keeps SAPIEN's real classes."""
    import warnings

    import sapien

    with warnings.catch_warnings():  # "Failed to find system libvulkan" is expected here
        warnings.simplefilter("ignore")
        try:
            sapien.render.RenderMaterial()
            return False
        except RuntimeError:
            pass
    # SAPIEN's Python wrappers reach the classes through ``sapien.pysapien.render``,
    # a module object of its own: patch both names.
    for module in {sapien.render, sapien.pysapien.render}:
        module.RenderMaterial = _RenderMaterialStandIn
        module.RenderTexture2D = _RenderTextureStandIn
    return True


def make_env(task: str, **kwargs):
    """ManiSkill's ``task`` as SPEC section 6 configures it (CPU physics, no
    renderer, state observations, joint-delta control, normalised dense
    reward). Returns ``(env, arm_joint_indices)``."""
    import logging
    import warnings

    logging.getLogger("mani_skill").setLevel(logging.ERROR)  # "no initial pose set" notes
    warnings.filterwarnings("ignore", module="sapien")
    warnings.filterwarnings("ignore", module="mani_skill")
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401  (registers the tasks)

    patch_render_if_no_device()
    settings = dict(obs_mode="state", control_mode="pd_joint_delta_pos",
                    reward_mode="normalized_dense", sim_backend="physx_cpu",
                    render_backend="none", num_envs=1)
    settings.update(kwargs)
    # The unwrapped env: no gymnasium TimeLimit or auto-reset; the bridge counts
    # the episode's steps (50, where PullCubeTool's own default is 100).
    env = gym.make(task, **settings).unwrapped
    agent = env.agent
    names = [j.name for j in agent.robot.get_active_joints()]
    arm = getattr(agent, "arm_joint_names", None) or [n for n in names if "finger" not in n]
    return env, np.asarray([names.index(n) for n in arm], np.int64)


def _np(x) -> np.ndarray:
    """ManiSkill returns torch tensors with a leading env axis of 1."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def reset(env, arm, seed: int):
    obs, _ = env.reset(seed=int(seed))
    qvel = _np(env.agent.robot.get_qvel())[0, arm]
    return _np(obs).reshape(-1).astype(np.float32), qvel.astype(np.float32)


def step(env, arm, action):
    obs, reward, terminated, _, info = env.step(np.asarray(action, np.float32)[None])
    qvel = _np(env.agent.robot.get_qvel())[0, arm]
    success = float(_np(info.get("success", 0.0)).reshape(-1)[0])
    return (_np(obs).reshape(-1).astype(np.float32), float(_np(reward).reshape(-1)[0]),
            success, float(_np(terminated).reshape(-1)[0]), qvel.astype(np.float32))


def serve(conn, task: str, kwargs: dict) -> None:
    """The worker's loop: make the env, report its sizes, answer commands."""
    import signal

    # Ctrl-C and a scheduler's SIGTERM reach the whole process group; the
    # trainer's first one means "finish the chunk and checkpoint", which needs
    # the workers alive. The trainer closes them; without it, the socket's EOF does.
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)
    try:
        import torch

        torch.set_num_threads(1)  # many workers share few cores
        env, arm = make_env(task, **kwargs)
        obs, _ = reset(env, arm, 0)
        conn.send(("ok", (int(obs.shape[0]), int(env.action_space.shape[-1]), int(len(arm)))))
    except BaseException as e:  # reported to the parent as one line
        conn.send(("error", f"{type(e).__name__}: {e}"))
        return
    while True:
        try:
            cmd, arg = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            break
        if cmd == "close":
            break
        try:
            out = reset(env, arm, arg) if cmd == "reset" else step(env, arm, arg)
            conn.send(("ok", out))
        except BaseException as e:
            conn.send(("error", f"{type(e).__name__}: {e}"))
    try:
        env.close()
    except Exception:
        pass


if __name__ == "__main__":
    # Started by bridge.py as ``python worker.py FD TASK KWARGS_JSON``
    # (a plain script, so the worker does not import JAX through ``envs``).
    import json
    import sys
    from multiprocessing.connection import Connection

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    fd, task_name, kw = sys.argv[1:4]
    serve(Connection(int(fd)), task_name, json.loads(kw))
