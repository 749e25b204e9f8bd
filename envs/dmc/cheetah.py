"""``cheetah-run``: MJX port of ``dm_control.suite.cheetah.Cheetah``.

Model: ``cheetah.xml`` from the installed dm_control, unchanged.

* Initial state: the limited joints (the six leg hinges) uniform in their
  ranges (``rootx``/``rootz``/``rooty`` left at 0), then 200 physics steps with
  zero control to let the model settle (``physics.step(nstep=200)``), then
  ``time = 0``; all of it in jit (one ``mjx.step`` under ``lax.scan``). The
  settling reproduces dm_control's sequence exactly: ``Physics.reset()`` runs
  ``mj_forward`` at ``qpos0`` *before* ``initialize_episode`` writes the random
  joint angles, and the legacy ``Physics.step`` starts with ``mj_step2``, so
  the first of the 200 steps integrates the new ``qpos`` with the
  accelerations computed at ``qpos0`` (a constant velocity update, computed
  once in MuJoCo C); the other 199 are plain ``mj_step``, followed by
  ``mj_step1``. (Starting from a fresh forward pass at the random angles
  instead moves the settled qpos by 1e-2..4e-2.) The settled state has
  nonzero velocities.
* Observation: ``position`` = ``qpos[1:]`` (all but ``rootx``), ``velocity``
  = ``qvel``: 17 numbers.
* Reward: ``tolerance(speed, bounds=(10, inf), margin=10, value_at_margin=0,
  sigmoid='linear')``, speed = ``torso_subtreelinvel`` x.
* One physics step (0.01 s) per control step, 10 s = 1000 steps.
"""

from __future__ import annotations

import functools
from collections import OrderedDict

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from dm_control.suite import cheetah as dm_cheetah
from mujoco import mjx

from envs.dmc.base import DMCData, DMCEnv, step1, tolerance

_RUN_SPEED = float(dm_cheetah._RUN_SPEED)
_SETTLE_STEPS = 200


class Run(DMCEnv):
    domain = "cheetah"
    task = "run"
    time_limit = dm_cheetah._DEFAULT_TIME_LIMIT
    control_timestep = None  # dm_control's default: one physics step

    def sample_joint_angles(self, key: jax.Array, qpos: jax.Array) -> jax.Array:
        """``qpos[is_limited] = uniform(lower, upper)`` (dm_control: nq == njnt)."""
        m = self.mj_model
        assert m.nq == m.njnt
        limited = np.flatnonzero(m.jnt_limited == 1)
        lo, hi = m.jnt_range[limited].T
        draw = jax.random.uniform(key, (limited.size,), minval=lo, maxval=hi)
        return qpos.at[m.jnt_qposadr[limited]].set(draw)

    @functools.cached_property
    def _first_settling_step(self) -> tuple[np.ndarray, np.ndarray]:
        """``qvel`` and ``qacc_warmstart`` after the first of the 200 steps.

        That step is ``mj_step2`` on the forward pass that ``Physics.reset()``
        ran at ``qpos0`` (zero velocity, zero control), so its velocity update
        does not depend on the random angles: it is computed once, in MuJoCo C.
        """
        m = self.mj_model
        d = mujoco.MjData(m)
        off = int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
        m.opt.disableflags |= off
        mujoco.mj_forward(m, d)
        m.opt.disableflags &= ~off
        mujoco.mj_step2(m, d)
        return d.qvel.astype(np.float32), d.qacc_warmstart.astype(np.float32)

    def settle(self, physics: mjx.Data, qpos: jax.Array) -> mjx.Data:
        """dm_control's ``qpos = ...; physics.step(nstep=200); time = 0``.

        ``physics`` is freshly reset (``qpos0``, zero velocity), ``qpos`` the
        randomised joint angles. The first step (``mj_step2`` on the stale
        ``qpos0`` forward pass) integrates ``qpos`` with a fixed velocity
        (:attr:`_first_settling_step`; every joint is a hinge or a slide, so
        ``mj_integratePos`` is ``qpos + dt * qvel``); then 199 ``mjx.step`` and
        ``mj_step1``.
        """
        m = self.mj_model
        assert np.isin(m.jnt_type, [mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE]).all()
        dt = float(m.opt.timestep)
        qvel, warmstart = (jnp.asarray(x) for x in self._first_settling_step)
        physics = physics.replace(
            qpos=qpos + dt * qvel,
            qvel=qvel,
            qacc_warmstart=warmstart,
            time=physics.time + dt,
        )

        def substep(d, _):
            return mjx.step(self.model, d), None

        physics, _ = jax.lax.scan(substep, physics, None, length=_SETTLE_STEPS - 1)
        physics = step1(self.model, physics)
        return physics.replace(time=jnp.zeros_like(physics.time))

    def initialize_episode(self, key, physics):
        qpos = self.sample_joint_angles(key, physics.qpos)
        return self.settle(physics, qpos), {}

    def get_observation(self, data: DMCData):
        d = data.physics
        obs = OrderedDict()
        obs["position"] = d.qpos[1:]
        obs["velocity"] = d.qvel
        return obs

    def get_reward(self, data: DMCData):
        speed = data.physics.sensordata[self.sensor_slice("torso_subtreelinvel")][0]
        return tolerance(
            speed,
            bounds=(_RUN_SPEED, float("inf")),
            margin=_RUN_SPEED,
            value_at_margin=0,
            sigmoid="linear",
        )
