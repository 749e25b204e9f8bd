"""``walker-run`` and ``walker-walk``: MJX port of
``dm_control.suite.walker.PlanarWalker``.

Model: ``walker.xml`` from the installed dm_control, unchanged.

* Initial state: ``randomize_limited_and_rotational_joints`` (the six leg
  hinges uniform in their ranges, the unlimited ``rooty`` hinge uniform in
  [-pi, pi], the unlimited ``rootz``/``rootx`` slides left at 0), zero
  velocity; no penetration check (dm_control has none for the walker).
* Observation: ``orientations`` (``xmat`` xx, xz of the 7 bodies), ``height``
  (torso z), ``velocity`` (qvel): 24 numbers.
* Reward: ``stand = (3 * tolerance(torso z, (1.2, inf), margin=0.6) +
  (1 + torso zz) / 2) / 4``; with ``move_speed > 0`` times
  ``(5 * tolerance(com vx, (move_speed, inf), margin=move_speed / 2,
  value_at_margin=0.5, sigmoid='linear') + 1) / 6``, where com vx is the
  ``torso_subtreelinvel`` sensor.
* Control timestep 0.025 s = 10 physics steps of 0.0025 s, 25 s = 1000 steps.

``Run`` uses ``_RUN_SPEED`` (8 m/s), ``Walk`` ``_WALK_SPEED`` (1 m/s).
``Stand`` (speed 0, no move term) exists as a class but is not registered in
``envs/__init__.py``; another speed is one more three-line subclass.
``move_speed`` is a variant attribute (``DMCEnv.variant_attrs``): one
compiled step serves Run and Walk.
"""

from __future__ import annotations

from collections import OrderedDict

from dm_control.suite import walker as dm_walker

from envs.dmc.base import DMCData, DMCEnv, tolerance

_STAND_HEIGHT = float(dm_walker._STAND_HEIGHT)


class PlanarWalker(DMCEnv):
    domain = "walker"
    time_limit = dm_walker._DEFAULT_TIME_LIMIT
    control_timestep = dm_walker._CONTROL_TIMESTEP
    move_speed: float
    variant_attrs = ("move_speed",)  # Run and Walk differ only in it

    def initialize_episode(self, key, physics):
        qpos = self.randomize_limited_and_rotational_joints(key, physics.qpos)
        return physics.replace(qpos=qpos), {}

    def get_observation(self, data: DMCData):
        d = data.physics
        obs = OrderedDict()
        obs["orientations"] = d.xmat[1:][:, 0, [0, 2]].ravel()  # xx, xz of every body
        obs["height"] = d.xpos[self.body_id("torso"), 2]
        obs["velocity"] = d.qvel
        return obs

    def stand_reward(self, data: DMCData):
        d = data.physics
        torso = self.body_id("torso")
        standing = tolerance(
            d.xpos[torso, 2], bounds=(_STAND_HEIGHT, float("inf")), margin=_STAND_HEIGHT / 2
        )
        upright = (1 + d.xmat[torso, 2, 2]) / 2
        return (3 * standing + upright) / 4

    def get_reward(self, data: DMCData):
        horizontal_velocity = data.physics.sensordata[self.sensor_slice("torso_subtreelinvel")][0]
        move_reward = tolerance(
            horizontal_velocity,
            bounds=(self.move_speed, float("inf")),
            margin=self.move_speed / 2,
            value_at_margin=0.5,
            sigmoid="linear",
        )
        return self.stand_reward(data) * (5 * move_reward + 1) / 6


class Run(PlanarWalker):
    task = "run"
    move_speed = float(dm_walker._RUN_SPEED)


class Walk(PlanarWalker):
    task = "walk"
    move_speed = float(dm_walker._WALK_SPEED)


class Stand(PlanarWalker):
    task = "stand"
    move_speed = 0.0
    variant_attrs = ()

    def get_reward(self, data: DMCData):
        return self.stand_reward(data)  # dm_control: move_speed == 0
