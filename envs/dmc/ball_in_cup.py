"""``ball_in_cup-catch``: MJX port of ``dm_control.suite.ball_in_cup.BallInCup``.

Model: ``ball_in_cup.xml`` from the installed dm_control, unchanged.

* Initial state: the cup at rest at ``qpos0``; the ball's ``ball_x`` uniform
  in [-0.2, 0.2] and ``ball_z`` uniform in [0.2, 0.5], redrawn until
  ``after_reset`` finds no contact (dm_control's ``while penetrating:`` loop,
  :meth:`DMCEnv.sample_until_no_contact`; dm_control loops without bound,
  the port stops after 1000 draws, which random draws never reach: about
  one in six penetrates the cup); zero velocity. (MuJoCo Playground's
  ``BallInCup`` does not randomise the ball; this port does, as dm_control.)
* Observation: ``position`` (qpos, 4), ``velocity`` (qvel, 4).
* Reward: ``in_target``: 1 when ``|target - ball|`` (x and z) is below the
  target box's half sizes minus the ball radius, else 0.
* Control timestep 0.02 s = 10 physics steps of 0.002 s, 20 s = 1000 steps.
"""

from __future__ import annotations

from collections import OrderedDict

import jax
import jax.numpy as jnp
from dm_control.suite import ball_in_cup as dm_ball_in_cup

from envs.dmc.base import DMCData, DMCEnv

_MAX_TRIES = 1000


class Catch(DMCEnv):
    domain = "ball_in_cup"
    task = "catch"
    time_limit = dm_ball_in_cup._DEFAULT_TIME_LIMIT
    control_timestep = dm_ball_in_cup._CONTROL_TIMESTEP

    def initialize_episode(self, key, physics):
        x, z = self.qpos_adr("ball_x"), self.qpos_adr("ball_z")

        def sample(k, d):
            kx, kz = jax.random.split(k)
            qpos = d.qpos.at[x].set(jax.random.uniform(kx, (), minval=-0.2, maxval=0.2))
            qpos = qpos.at[z].set(jax.random.uniform(kz, (), minval=0.2, maxval=0.5))
            return d.replace(qpos=qpos)

        return self.sample_until_no_contact(key, physics, sample, max_tries=_MAX_TRIES), {}

    def get_observation(self, data: DMCData):
        obs = OrderedDict()
        obs["position"] = data.physics.qpos
        obs["velocity"] = data.physics.qvel
        return obs

    def get_reward(self, data: DMCData):
        d, m = data.physics, self.mj_model
        xz = jnp.array([0, 2])
        ball_to_target = d.site_xpos[self.site_id("target"), xz] - d.xpos[self.body_id("ball"), xz]
        target_size = m.site_size[self.site_id("target"), [0, 2]]
        ball_size = float(m.geom_size[self.geom_id("ball"), 0])
        return jnp.all(jnp.abs(ball_to_target) < target_size - ball_size).astype(jnp.float32)
