"""``finger-spin`` / ``finger-turn-easy`` / ``finger-turn-hard``: MJX ports of
``dm_control.suite.finger.Spin`` and ``Turn``.

Model: ``finger.xml`` from the installed dm_control. dm_control writes into
the model in ``initialize_episode``:

* Spin: ``dof_damping['hinge'] = 0.03`` (the XML has 0.5), the same value
  every episode, so it is set once on the compiled model
  (:meth:`Spin.edit_model`); it changes the spinner's dynamics. (The site
  colours it also sets are cosmetic.)
* Turn: ``site_size['target', 0] = target_radius`` (0.07 easy, 0.03 hard),
  every episode the same; it enters only the observation and reward, which
  read it from the task attribute ``target_radius`` (a variant attribute:
  one compiled step serves easy and hard); the compiled model keeps the
  XML's site size.
* Turn: ``site_pos['target', x/z]``: a new target every episode, on the
  circle of radius ``geom_size['cap1'].sum()`` (0.13) around the hinge anchor
  (``xanchor['hinge']`` after ``Physics.reset()``'s forward pass at ``qpos0``,
  a model constant), at an angle uniform in [-pi, pi). A per-episode
  parameter: ``DMCData.task['target']`` (x, z). The target site belongs to
  the world body, so the ``target`` framepos sensor is just its position;
  the port reads it from the task parameter instead of ``sensordata``.

* Initial state (``_set_random_joint_angles``):
  ``randomize_limited_and_rotational_joints`` (``proximal``/``distal`` uniform
  in their +-110 degree ranges, the unlimited ``hinge`` uniform in [-pi, pi])
  redrawn until ``after_reset`` finds no contact
  (:meth:`DMCEnv.sample_until_no_contact`, at most 1000 draws as dm_control);
  zero velocity. The touch sensors of that contact-free state read 0.
* Observation: ``position`` (proximal and distal angle sensors, tip x/z
  relative to the spinner, 4), ``velocity`` (proximal, distal, hinge joint
  velocity sensors, 3), ``touch`` (``log1p`` of the two touch sensors, 2);
  Turn adds ``target_position`` (target x/z relative to the spinner, 2) and
  ``dist_to_target`` (|target - tip| - target radius, 1).
* Reward: Spin ``hinge_velocity <= -15``; Turn ``dist_to_target <= 0``
  (both 0/1).
* Control timestep 0.02 s = 2 physics steps of 0.01 s, 20 s = 1000 steps.
"""

from __future__ import annotations

from collections import OrderedDict

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from dm_control.suite import finger as dm_finger

from envs.dmc.base import DMCData, DMCEnv, step1

_SPIN_VELOCITY = float(dm_finger._SPIN_VELOCITY)
_MAX_ATTEMPTS = 1000  # _set_random_joint_angles(max_attempts=1000)


class Finger(DMCEnv):
    domain = "finger"
    time_limit = dm_finger._DEFAULT_TIME_LIMIT
    control_timestep = dm_finger._CONTROL_TIMESTEP

    def random_joint_angles(self, key, physics):
        """``_set_random_joint_angles``: a collision-free random pose."""

        def sample(k, d):
            return d.replace(qpos=self.randomize_limited_and_rotational_joints(k, d.qpos))

        return self.sample_until_no_contact(key, physics, sample, max_tries=_MAX_ATTEMPTS)

    def after_reset(self, physics):
        """The accepted initial state has no contact, so the touch sensors (the
        model's only acceleration-stage sensors) read 0, as dm_control's
        ``mj_forward`` gives: :func:`step1` suffices (see ``DMCEnv.after_reset``)."""
        physics = step1(self.model, physics)
        touch = np.flatnonzero(self._acc_sensor_mask)
        return physics.replace(sensordata=physics.sensordata.at[touch].set(0.0))

    def _sensor(self, data: DMCData, name: str) -> jax.Array:
        return data.physics.sensordata[self.sensor_slice(name)]

    def tip_position(self, data: DMCData) -> jax.Array:
        return self._sensor(data, "tip")[jnp.array([0, 2])] - self._spinner(data)

    def _spinner(self, data: DMCData) -> jax.Array:
        return self._sensor(data, "spinner")[jnp.array([0, 2])]

    def hinge_velocity(self, data: DMCData) -> jax.Array:
        return self._sensor(data, "hinge_velocity")[0]

    def get_observation(self, data: DMCData):
        s = lambda name: self._sensor(data, name)  # noqa: E731
        obs = OrderedDict()
        obs["position"] = jnp.concatenate([s("proximal"), s("distal"), self.tip_position(data)])
        obs["velocity"] = jnp.concatenate(
            [s("proximal_velocity"), s("distal_velocity"), s("hinge_velocity")]
        )
        obs["touch"] = jnp.log1p(jnp.concatenate([s("touchtop"), s("touchbottom")]))
        return obs


class Spin(Finger):
    task = "spin"

    def edit_model(self, mj_model: mujoco.MjModel) -> mujoco.MjModel:
        mj_model.dof_damping[mj_model.joint("hinge").dofadr[0]] = 0.03
        return mj_model

    def initialize_episode(self, key, physics):
        return self.random_joint_angles(key, physics), {}

    def get_reward(self, data: DMCData):
        return (self.hinge_velocity(data) <= -_SPIN_VELOCITY).astype(jnp.float32)


class Turn(Finger):
    target_radius: float
    task_param_shapes = {"target": (2,)}
    variant_attrs = ("target_radius",)  # easy and hard differ only in it

    def edit_model(self, mj_model: mujoco.MjModel) -> mujoco.MjModel:
        # (dm_control writes target_radius into site_size['target', 0]; here it
        # stays a task attribute: MJX keeps site sizes as static model fields,
        # which would make easy and hard two different compiled functions, and
        # nothing else reads that site's size.)
        # Physics.reset() = mj_resetData + mj_forward: xanchor at qpos0.
        d = mujoco.MjData(mj_model)
        mujoco.mj_forward(mj_model, d)
        self._hinge_xz = np.asarray(d.joint("hinge").xanchor[[0, 2]], np.float64)
        self._target_circle = float(mj_model.geom("cap1").size.sum())
        return mj_model

    def initialize_episode(self, key, physics):
        k_target, k_joints = jax.random.split(key)
        angle = jax.random.uniform(k_target, (), minval=-np.pi, maxval=np.pi)
        target = jnp.asarray(self._hinge_xz, jnp.float32) + self._target_circle * jnp.stack(
            [jnp.sin(angle), jnp.cos(angle)]
        )
        return self.random_joint_angles(k_joints, physics), {"target": target}

    task_param_sources = {"target": ("site", "target", "pos", (0, 2))}

    def target_position(self, data: DMCData) -> jax.Array:
        return data.task["target"] - self._spinner(data)

    def dist_to_target(self, data: DMCData) -> jax.Array:
        to_target = self.target_position(data) - self.tip_position(data)
        return jnp.linalg.norm(to_target) - self.target_radius

    def get_observation(self, data: DMCData):
        obs = super().get_observation(data)
        obs["target_position"] = self.target_position(data)
        obs["dist_to_target"] = self.dist_to_target(data)
        return obs

    def get_reward(self, data: DMCData):
        return (self.dist_to_target(data) <= 0).astype(jnp.float32)


class TurnEasy(Turn):
    task = "turn_easy"
    target_radius = float(dm_finger._EASY_TARGET_SIZE)


class TurnHard(Turn):
    task = "turn_hard"
    target_radius = float(dm_finger._HARD_TARGET_SIZE)
