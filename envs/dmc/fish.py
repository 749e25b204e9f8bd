"""``fish-upright`` / ``fish-swim``: MJX ports of ``dm_control.suite.fish.Upright``
and ``Swim``.

Model: ``fish.xml`` from the installed dm_control, with one change made to
the compiled ``MjModel`` before ``mjx.put_model``: every geom's
``contype``/``conaffinity`` is set to 0. As it stands the model does not
load in MJX (``put_model`` raises ``NotImplementedError: (mjGEOM_ELLIPSOID,
mjGEOM_BOX) collisions not implemented``: the fish's ellipsoid geoms against
its ``torso_massive`` box), although the XML disables constraints
(``<flag constraint="disable"/>``), so that MuJoCo never creates a contact for
it: ``mj_collision`` does nothing when constraints are disabled, ``ncon`` is
always 0 (even with the fish inside the ground), and collision settings have
no effect on anything dm_control computes. Removing the collision pairs (as
MuJoCo Playground does for its fish) is therefore exact: ``tests/test_dmc.py``
checks in MuJoCo C that random-policy episodes with and without the change
have bitwise equal states and rewards (docs/dmc.md).

dm_control writes into the model in ``initialize_episode``: the target's
alpha (cosmetic) and, for Swim, ``geom_pos['target']`` (x, y uniform in
[-0.4, 0.4], z uniform in [0.1, 0.3]): a per-episode parameter,
``DMCData.task['target']`` (x, y, z). The target is a world geom (and has no
contacts), so its ``geom_xpos`` is that position; the port reads it from the
task parameter. Upright keeps no task parameter (dm_control's target stays
where it is and nothing reads it).

* Initial state: the root quaternion ``randn(4)`` normalised (uniform on the
  sphere), root position at ``qpos0``, the seven fin and tail joints uniform
  in [-0.2, 0.2]; zero velocity.
* Observation: ``joint_angles`` (7), ``upright`` (torso ``xmat`` zz, 1),
  Swim's ``target`` (mouth-to-target in the mouth's frame, 3), ``velocity``
  (qvel, 13).
* Reward: Upright ``tolerance(upright, (1, 1), margin=1)``; Swim ``(7 *
  tolerance(|mouth_to_target|, (0, r), margin=2 r) + (upright + 1) / 2) / 8``
  with ``r`` the mouth plus target radii.
* Control timestep 0.04 s = 10 physics steps of 0.004 s, 40 s = 1000 steps.
"""

from __future__ import annotations

from collections import OrderedDict

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from dm_control.suite import fish as dm_fish

from envs.dmc.base import DMCData, DMCEnv, tolerance

_JOINTS = tuple(dm_fish._JOINTS)


def remove_collisions(mj_model: mujoco.MjModel) -> mujoco.MjModel:
    """The port's one model change: no geom takes part in collisions."""
    mj_model.geom_contype[:] = 0
    mj_model.geom_conaffinity[:] = 0
    return mj_model


class Fish(DMCEnv):
    domain = "fish"
    time_limit = dm_fish._DEFAULT_TIME_LIMIT
    control_timestep = dm_fish._CONTROL_TIMESTEP

    def edit_model(self, mj_model: mujoco.MjModel) -> mujoco.MjModel:
        assert mj_model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
        return remove_collisions(mj_model)

    def random_pose(self, key: jax.Array, qpos: jax.Array) -> jax.Array:
        k_quat, k_joints = jax.random.split(key)
        root = self.qpos_adr("root")
        quat = jax.random.normal(k_quat, (4,))
        qpos = qpos.at[root + 3 : root + 7].set(quat / jnp.linalg.norm(quat))
        joints = np.array([self.qpos_adr(j) for j in _JOINTS])
        return qpos.at[joints].set(
            jax.random.uniform(k_joints, (len(_JOINTS),), minval=-0.2, maxval=0.2)
        )

    def upright(self, data: DMCData) -> jax.Array:
        return data.physics.xmat[self.body_id("torso"), 2, 2]

    def _observation(self, data: DMCData, target: jax.Array | None):
        d = data.physics
        obs = OrderedDict()
        obs["joint_angles"] = d.qpos[np.array([self.qpos_adr(j) for j in _JOINTS])]
        obs["upright"] = self.upright(data)
        if target is not None:
            obs["target"] = target
        obs["velocity"] = d.qvel
        return obs


class Upright(Fish):
    task = "upright"

    def initialize_episode(self, key, physics):
        return physics.replace(qpos=self.random_pose(key, physics.qpos)), {}

    def get_observation(self, data: DMCData):
        return self._observation(data, None)

    def get_reward(self, data: DMCData):
        return tolerance(self.upright(data), bounds=(1.0, 1.0), margin=1.0)


class Swim(Fish):
    task = "swim"
    task_param_shapes = {"target": (3,)}

    def initialize_episode(self, key, physics):
        k_pose, k_target = jax.random.split(key)
        target = jax.random.uniform(
            k_target, (3,), minval=jnp.array([-0.4, -0.4, 0.1]), maxval=jnp.array([0.4, 0.4, 0.3])
        )
        return physics.replace(qpos=self.random_pose(k_pose, physics.qpos)), {"target": target}

    task_param_sources = {"target": ("geom", "target", "pos", (0, 1, 2))}

    def mouth_to_target(self, data: DMCData) -> jax.Array:
        d = data.physics
        mouth = self.geom_id("mouth")
        return (data.task["target"] - d.geom_xpos[mouth]) @ d.geom_xmat[mouth]

    def get_observation(self, data: DMCData):
        return self._observation(data, self.mouth_to_target(data))

    def get_reward(self, data: DMCData):
        size = self.mj_model.geom_size
        radii = float(size[self.geom_id("mouth"), 0] + size[self.geom_id("target"), 0])
        in_target = tolerance(
            jnp.linalg.norm(self.mouth_to_target(data)), bounds=(0.0, radii), margin=2 * radii
        )
        is_upright = 0.5 * (self.upright(data) + 1)
        return (7 * in_target + is_upright) / 8
