"""The paper's four ManiSkill3 tasks with behaviour terms (SPEC section 6).

``PickCubeMO-v1``, ``PullCubeMO-v1``, ``PullCubeToolMO-v1`` and
``LiftPegUprightMO-v1`` are ManiSkill's PickCube-v1, PullCube-v1,
PullCubeTool-v1 and LiftPegUpright-v1 (state observations,
``pd_joint_delta_pos``, physx CPU) with

* ``r_base`` = ManiSkill's ``normalized_dense`` reward,
* ``r_aux = r_smooth + r_jerk + r_effort`` (paper appendix "ManiSkill3"):
  ``-||a_t - a_{t-1}||``, ``-||qd_t - qd_{t-1}||`` over the arm joints (no
  gripper) and ``-||a_t||``; the previous action and joint velocities ride in
  the env state (after a reset: zero action, the reset's joint velocities),
* 50-step episodes (PullCubeTool's own default is 100), ``success`` from
  ManiSkill's ``info`` at each step (so at an episode's end: success at end),
  ``success_once`` whether it succeeded at any step so far.

ManiSkill ends an episode on success; like ManiSkill's own SAC baseline
(``ignore_terminations``) these tasks do not, by default: every episode runs
its 50 steps, and the time limit is a truncation (bootstrapped).

The physics lives in worker processes (``bridge.py``); the ``EnvState`` only
holds a handle (episode token and reset seed), the observation and the
previous action and joint velocities. ``reset`` is lazy and pure (it draws a
seed); ``prepare`` resets the host env and fetches the reset observation
before the policy acts, and the trainer calls it at the top of every step.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from envs import host
from envs.core import Env, EnvState, initial_state, next_state
from envs.maniskill import bridge


@dataclass(frozen=True)
class Task:
    maniskill_id: str
    observation_size: int  # ManiSkill's flat "state" observation (checked by the workers)
    action_size: int  # pd_joint_delta_pos: 7 arm joints + gripper
    arm_joints: int


TASKS = {
    "PickCubeMO-v1": Task("PickCube-v1", 42, 8, 7),
    "PullCubeMO-v1": Task("PullCube-v1", 35, 8, 7),
    "PullCubeToolMO-v1": Task("PullCubeTool-v1", 39, 8, 7),
    "LiftPegUprightMO-v1": Task("LiftPegUpright-v1", 32, 8, 7),
}


@struct.dataclass
class HostData:
    pending: jax.Array  # float32 {0, 1}: reset on the next prepare()
    seed: jax.Array  # int32: ManiSkill's reset seed for this episode
    token: jax.Array  # int32: the host episode this state belongs to (-1: none)
    prev_action: jax.Array  # [action_size]
    prev_qvel: jax.Array  # [arm_joints]


def aux_terms(action, prev_action, qvel, prev_qvel) -> dict:
    """The paper's behaviour terms (appendix "ManiSkill3"), each <= 0."""
    return {
        "r_smooth": -jnp.linalg.norm(action - prev_action, axis=-1),
        "r_jerk": -jnp.linalg.norm(qvel - prev_qvel, axis=-1),
        "r_effort": -jnp.linalg.norm(action, axis=-1),
    }


class ManiSkillEnv(Env):
    """One of ``TASKS`` behind the env contract (``envs.core``)."""

    def __init__(self, name: str, episode_length: int = 50, ignore_terminations: bool = True,
                 **maniskill_kwargs):
        if name not in TASKS:
            raise ValueError(f"{name!r} is not a ManiSkill task; allowed: {', '.join(TASKS)}")
        bridge.require_maniskill()
        task = TASKS[name]
        self.name, self.task = name, task
        self.observation_size, self.action_size = task.observation_size, task.action_size
        self.episode_length = int(episode_length)
        self.ignore_terminations = bool(ignore_terminations)
        self.pool = bridge.pool_for(
            task.maniskill_id, (task.observation_size, task.action_size, task.arm_joints),
            maniskill_kwargs)

    # -- shapes of the host calls ----------------------------------------
    def _prepare_shapes(self, n):
        t = self.task
        return (jax.ShapeDtypeStruct((n,), jnp.bool_),
                jax.ShapeDtypeStruct((n, t.observation_size), jnp.float32),
                jax.ShapeDtypeStruct((n, t.arm_joints), jnp.float32),
                jax.ShapeDtypeStruct((n,), jnp.int32))

    def _step_shapes(self, n):
        t, f = self.task, jnp.float32
        return (jax.ShapeDtypeStruct((n, t.observation_size), f), jax.ShapeDtypeStruct((n,), f),
                jax.ShapeDtypeStruct((n,), f), jax.ShapeDtypeStruct((n,), f),
                jax.ShapeDtypeStruct((n, t.arm_joints), f))

    # -- the contract ------------------------------------------------------
    def reset(self, key: jax.Array) -> EnvState:
        """A pending start (no host call): ``prepare`` resets the host env with
        this state's seed, so the pool of starts the trainer draws is cheap."""
        t = self.task
        seed = jax.random.randint(key, (), 0, 2**31 - 1, jnp.int32)
        data = HostData(pending=jnp.ones((), jnp.float32), seed=seed,
                        token=-jnp.ones((), jnp.int32),
                        prev_action=jnp.zeros((t.action_size,), jnp.float32),
                        prev_qvel=jnp.zeros((t.arm_joints,), jnp.float32))
        zero = jnp.zeros((), jnp.float32)
        return initial_state(data, jnp.zeros((t.observation_size,), jnp.float32),
                             {"success": zero, "success_once": zero})

    def prepare(self, state: EnvState) -> EnvState:
        """The state ready to act on: a pending or stale one (its host env is
        not in that episode) becomes the reset state of the host env that the
        next ``step`` steps; any other is returned as it is."""
        d = state.data
        was_reset, obs, qvel, token = host.ordered_rows(
            self.pool.prepare, self._prepare_shapes, d.pending, d.token, d.seed)

        zero = jnp.zeros((), jnp.float32)
        kept = HostData(pending=zero, seed=d.seed, token=token, prev_action=d.prev_action,
                        prev_qvel=d.prev_qvel)
        fresh = kept.replace(prev_action=jnp.zeros_like(d.prev_action), prev_qvel=qvel)
        fresh = initial_state(fresh, obs, jax.tree.map(jnp.zeros_like, state.info))
        return jax.tree.map(lambda f, o: jnp.where(was_reset, f, o), fresh,
                            state.replace(data=kept))

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        """One ManiSkill step of the host env behind ``state`` (prepared)."""
        if action.shape != (self.action_size,):
            raise ValueError(f"{self.name}.step: action has shape {action.shape}, expected "
                             f"({self.action_size},) (one env; vmap for several)")
        action = action.astype(jnp.float32)
        d = state.data
        obs, r_base, success, terminated, qvel = host.ordered_rows(
            self.pool.step, self._step_shapes, d.token, action)
        r_aux = sum(aux_terms(action, d.prev_action, qvel, d.prev_qvel).values())
        info = {"success": success,
                "success_once": jnp.maximum(state.info["success_once"], success)}
        data = d.replace(prev_action=action, prev_qvel=qvel)
        return next_state(state, data, obs, r_base, r_aux, episode_length=self.episode_length,
                          terminated=0.0 if self.ignore_terminations else terminated,
                          info=info)


# The registry's factories (envs/__init__.py): one per task name.
PickCube = functools.partial(ManiSkillEnv, "PickCubeMO-v1")
PullCube = functools.partial(ManiSkillEnv, "PullCubeMO-v1")
PullCubeTool = functools.partial(ManiSkillEnv, "PullCubeToolMO-v1")
LiftPegUpright = functools.partial(ManiSkillEnv, "LiftPegUprightMO-v1")
