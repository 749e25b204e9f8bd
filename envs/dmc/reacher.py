"""``reacher-easy`` / ``reacher-hard``: MJX port of ``dm_control.suite.reacher.Reacher``.

Model: ``reacher.xml`` from the installed dm_control (contacts disabled by
its ``<flag contact="disable"/>``). dm_control writes two things into the
model in ``initialize_episode``:

* ``geom_size['target', 0] = target_size`` (0.05 easy, 0.015 hard): the same
  value every episode, so it is set once on the compiled model
  (:meth:`Reacher.edit_model`); it only enters the reward.
* ``geom_pos['target', x/y]``: a new target every episode (radius uniform in
  [0.05, 0.2], angle uniform in [0, 2 pi), ``x = r sin``, ``y = r cos``).
  It is a per-episode parameter, ``DMCData.task['target']`` (x, y); the
  target is a geom of the world body, so its ``geom_xpos`` is its
  ``geom_pos`` and the port reads it from there instead of the MJX model
  (whose ``geom_pos`` stays at the XML's). With contacts disabled the target
  has no effect on the dynamics.

* Initial state: ``randomize_limited_and_rotational_joints`` (``shoulder``
  uniform in [-pi, pi], ``wrist`` uniform in its +-160 degree range), zero
  velocity, and the random target.
* Observation: ``position`` (qpos, 2), ``to_target`` (target - finger,
  x and y, 2), ``velocity`` (qvel, 2).
* Reward: ``tolerance(|to_target|, (0, target_size + finger_size))``
  (margin 0: 1 inside, else 0).
* One physics step (0.02 s) per control step, 20 s = 1000 steps.
"""

from __future__ import annotations

from collections import OrderedDict

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from dm_control.suite import reacher as dm_reacher

from envs.dmc.base import DMCData, DMCEnv, tolerance


class Reacher(DMCEnv):
    domain = "reacher"
    time_limit = dm_reacher._DEFAULT_TIME_LIMIT
    control_timestep = None  # dm_control's default: one physics step
    target_size: float
    task_param_shapes = {"target": (2,)}

    def edit_model(self, mj_model: mujoco.MjModel) -> mujoco.MjModel:
        mj_model.geom("target").size[0] = self.target_size
        return mj_model

    def initialize_episode(self, key, physics):
        k_joints, k_angle, k_radius = jax.random.split(key, 3)
        qpos = self.randomize_limited_and_rotational_joints(k_joints, physics.qpos)
        angle = jax.random.uniform(k_angle, (), minval=0.0, maxval=2 * np.pi)
        radius = jax.random.uniform(k_radius, (), minval=0.05, maxval=0.20)
        target = jnp.stack([radius * jnp.sin(angle), radius * jnp.cos(angle)])
        return physics.replace(qpos=qpos), {"target": target}

    task_param_sources = {"target": ("geom", "target", "pos", (0, 1))}

    def _finger_to_target(self, data: DMCData) -> jax.Array:
        return data.task["target"] - data.physics.geom_xpos[self.geom_id("finger"), :2]

    def get_observation(self, data: DMCData):
        obs = OrderedDict()
        obs["position"] = data.physics.qpos
        obs["to_target"] = self._finger_to_target(data)
        obs["velocity"] = data.physics.qvel
        return obs

    def get_reward(self, data: DMCData):
        # From the (MJX) model, as dm_control reads it: easy and hard differ only there.
        size = self.model.geom_size
        radii = size[self.geom_id("target"), 0] + size[self.geom_id("finger"), 0]
        return tolerance(jnp.linalg.norm(self._finger_to_target(data)), (0.0, radii))


class Easy(Reacher):
    task = "easy"
    target_size = float(dm_reacher._BIG_TARGET)


class Hard(Reacher):
    task = "hard"
    target_size = float(dm_reacher._SMALL_TARGET)
