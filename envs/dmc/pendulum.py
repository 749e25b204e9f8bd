"""``pendulum-swingup``: MJX port of ``dm_control.suite.pendulum.SwingUp``.

Model: ``pendulum.xml`` from the installed dm_control, with one change made
to the compiled ``MjModel`` before ``mjx.put_model``: the XML enables the
``energy`` flag (``<flag energy="enable"/>``), which MJX does not implement
(``put_model`` raises ``NotImplementedError: mjENBL_ENERGY``). The flag only
makes MuJoCo compute ``data.energy``; nothing in the dynamics, the
observation or the reward reads it, so it is cleared from
``opt.enableflags``. ``tests/test_dmc.py`` checks observation, reward and
trajectory against dm_control (which keeps the flag on).

* Initial state: the hinge angle uniform in [-pi, pi), zero velocity.
* Observation: ``orientation`` = pole ``xmat`` (zz, xz), ``velocity`` = hinge
  angular velocity (3 numbers).
* Reward: ``tolerance(pole zz, bounds=(cos 8 deg, 1))`` (margin 0: 1 when the
  pole is within 8 degrees of upright, else 0).
* One physics step (0.02 s) per control step, 20 s = 1000 steps.
"""

from __future__ import annotations

from collections import OrderedDict

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from dm_control.suite import pendulum as dm_pendulum

from envs.dmc.base import DMCData, DMCEnv, tolerance

_COSINE_BOUND = float(dm_pendulum._COSINE_BOUND)


class SwingUp(DMCEnv):
    domain = "pendulum"
    task = "swingup"
    time_limit = dm_pendulum._DEFAULT_TIME_LIMIT
    control_timestep = None  # dm_control's default: one physics step

    def edit_model(self, mj_model: mujoco.MjModel) -> mujoco.MjModel:
        mj_model.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_ENERGY)
        return mj_model

    def initialize_episode(self, key, physics):
        hinge = self.qpos_adr("hinge")
        angle = jax.random.uniform(key, (), minval=-np.pi, maxval=np.pi)
        return physics.replace(qpos=physics.qpos.at[hinge].set(angle)), {}

    def get_observation(self, data: DMCData):
        xmat = data.physics.xmat[self.body_id("pole")]
        obs = OrderedDict()
        obs["orientation"] = jnp.stack([xmat[2, 2], xmat[0, 2]])  # pole_orientation: zz, xz
        obs["velocity"] = data.physics.qvel[:1]  # angular_velocity: qvel['hinge']
        return obs

    def get_reward(self, data: DMCData):
        pole_vertical = data.physics.xmat[self.body_id("pole"), 2, 2]
        return tolerance(pole_vertical, (_COSINE_BOUND, 1))
