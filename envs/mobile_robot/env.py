"""``mobile-robot``: lidar navigation on randomised 40 x 20 m maps, pure JAX.

See ``docs/mobile_robot.md`` for the full description. In short:

* ``reset(key)`` draws a map of one of four families (``maps``), a goal and
  a start connected to it around the permanent obstacles, plans the
  reference path (``planner``) and takes the first lidar scan; all in-graph.
  It is the expensive part (a wavefront over the grid), meant to be drawn in
  small pools, not at every step.
* ``step(state, action)`` moves the robot (``dynamics``) and the dynamic
  obstacles, detects collision and goal, scans, and computes the rewards
  (``rewards``): ``r_outcome = r_g`` (default) or ``r_g`` inside ``r_base``
  (``reward_formulation="outcome_in_base"``).

Observation (178, float32, every entry in [-1, 1]), in this order:

* ``0:40`` ray distances of the latest scan / ``lidar_range``;
* ``40:80`` sector minima of the latest scan / ``lidar_range``;
* ``80:160`` the same 80 numbers of the previous scan (at reset: a copy);
* ``160:162`` robot position ``(2 x / 40 - 1, 2 y / 20 - 1)``;
* ``162:164`` goal position (same scaling);
* ``164`` speed ``2 (v - v_min) / (v_max - v_min) - 1``;
* ``165`` angular speed ``omega / omega_max``;
* ``166:169`` nearest path point: ``cos, sin`` of its bearing relative to the
  heading, ``tanh(distance / 10 m)``;
* ``169:178`` the next three path corners beyond the current progress (the
  goal repeated when fewer remain), each like the nearest path point.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import struct

from envs import core
from envs.mobile_robot import dynamics, lidar, maps, planner, rewards

N_BEAMS = 40
PATH_DISTANCE_SCALE = 10.0  # m, in tanh(d / scale)
START_CLEARANCE = 1.5  # m from the robot's centre to any obstacle (a moving one's swept box)
#                        at the start and the goal
START_JITTER = 0.1  # m: start and goal are a cell centre plus this much uniform noise


@struct.dataclass
class RobotData:
    """``EnvState.data`` of MobileRobot (all arrays, fixed shapes)."""

    obstacles: maps.Obstacles
    path: planner.Path
    family: jax.Array  # int32
    start: jax.Array  # (2,)
    goal: jax.Array  # (2,)
    robot: jax.Array  # (5,) x, y, heading, v, omega
    progress: jax.Array  # arc length of the nearest path point (m)
    scan: jax.Array  # (2 * N_BEAMS,) latest scan, normalised: rays then sector minima


def _relative(position, heading, point):
    """``(cos, sin, tanh(d / scale))`` of ``point`` seen from the robot."""
    delta = point - position
    bearing = jnp.arctan2(delta[..., 1], delta[..., 0]) - heading
    dist = jnp.sqrt(jnp.sum(delta * delta, axis=-1))
    return jnp.stack([jnp.cos(bearing), jnp.sin(bearing),
                      jnp.tanh(dist / PATH_DISTANCE_SCALE)], axis=-1)


def _in_region(points, region):
    return ((points[..., 0] >= region[0]) & (points[..., 0] <= region[2])
            & (points[..., 1] >= region[1]) & (points[..., 1] <= region[3]))


def _pick_cell(key, masks):
    """A uniformly random cell of the first non-empty mask (flat index)."""
    mask = masks[-1]
    for m in reversed(masks[:-1]):
        mask = jnp.where(jnp.any(m), m, mask)
    logits = jnp.where(mask.reshape(-1), 0.0, -jnp.inf)
    logits = jnp.where(jnp.any(mask), logits, 0.0)  # never all -inf
    return jax.random.categorical(key, logits)


class MobileRobot(core.Env):
    """The paper's MobileRobot navigation task (see the module docstring).

    Keyword arguments (all static):

    * ``reward_formulation``: ``"outcome_outside"`` (default: ``r_outcome =
      r_g``, ``r_base = 0.02 r_p``) or ``"outcome_in_base"`` (``r_base = r_g +
      0.02 r_p``, ``r_outcome = 0``), the paper's ablation;
    * ``episode_length`` (300 steps = 60 s), ``goal_radius`` (1.0 m: the goal
      is reached when the robot's centre is this close), ``lidar_range``
      (10 m, the normalisation of the scans);
    * ``families``: the map families to draw from (default all four);
    * planner: ``cell_size`` (0.5 m), ``inflation`` (0.8 m = robot radius +
      0.3 m margin), ``n_waypoints`` (64), ``max_corners`` (32).
    """

    name = "mobile-robot"
    observation_size = 4 * N_BEAMS + 18
    action_size = 2

    def __init__(self, reward_formulation: str = "outcome_outside", episode_length: int = 300,
                 goal_radius: float = 1.0, lidar_range: float = 10.0,
                 families: tuple[int, ...] | list[int] = (0, 1, 2, 3), cell_size: float = 0.5,
                 inflation: float = 0.8, n_waypoints: int = 64, max_corners: int = 32):
        if reward_formulation not in rewards.FORMULATIONS:
            raise ValueError(f"reward_formulation={reward_formulation!r}; allowed: "
                             f"{', '.join(rewards.FORMULATIONS)}")
        families = tuple(int(f) for f in families)
        if not families or any(f not in range(maps.N_FAMILIES) for f in families):
            raise ValueError(f"families={families!r}; allowed: subsets of 0..{maps.N_FAMILIES - 1}")
        if n_waypoints <= max_corners + 1:
            raise ValueError("n_waypoints must exceed max_corners + 1")
        self.reward_formulation = reward_formulation
        self.episode_length = int(episode_length)
        self.goal_radius = float(goal_radius)
        self.lidar_range = float(lidar_range)
        self.families = families
        self.cell_size = float(cell_size)
        self.inflation = float(inflation)
        self.n_waypoints = int(n_waypoints)
        self.max_corners = int(max_corners)

    # ------------------------------------------------------------------ pieces

    def occupancy(self, obstacles: maps.Obstacles) -> jax.Array:
        return planner.occupancy(obstacles, self.cell_size, self.inflation)

    def plan(self, obstacles, start, goal, free=None, dist=None) -> planner.Path:
        return planner.plan(obstacles, start, goal, cell_size=self.cell_size,
                            inflation=self.inflation, n_waypoints=self.n_waypoints,
                            max_corners=self.max_corners, free=free, dist=dist)

    def scan(self, robot, obstacles, time):
        """The normalised scan ``(2 * N_BEAMS,)``: rays then sector minima."""
        lo, hi, valid = lidar.all_boxes(obstacles, time)
        rays, sectors = lidar.scan(robot[:2], robot[2], lo, hi, valid, n_beams=N_BEAMS,
                                   max_range=self.lidar_range)
        return jnp.concatenate([rays, sectors]) / self.lidar_range

    def observe(self, data: RobotData, previous_scan: jax.Array, nearest: jax.Array):
        x, y, th, v, om = (data.robot[i] for i in range(5))
        pos = data.robot[:2]
        scale = jnp.array([2.0 / maps.WIDTH, 2.0 / maps.HEIGHT])
        corners = planner.next_corners(data.path, data.progress, 3)
        return jnp.concatenate([
            data.scan, previous_scan,
            pos * scale - 1.0, data.goal * scale - 1.0,
            jnp.stack([2 * (v - dynamics.V_MIN) / (dynamics.V_MAX - dynamics.V_MIN) - 1,
                       om / dynamics.OMEGA_MAX]),
            _relative(pos, th, nearest),
            _relative(pos, th, corners).reshape(-1),
        ]).astype(jnp.float32)

    @staticmethod
    def _info(success, collision, timeout, terms=None):
        """The outcome flags and the reward's unweighted terms (zero after a
        reset), which the trainer logs apart (``term_r_v``, ...)."""
        def f(b):
            return jnp.asarray(b, jnp.float32)
        terms = dict.fromkeys(rewards.TERMS, 0.0) if terms is None else terms
        return {"success": f(success), "collision": f(collision), "timeout": f(timeout),
                "terms": {k: f(terms[k]) for k in rewards.TERMS}}

    # ------------------------------------------------------------------ reset

    def reset_to(self, obstacles: maps.Obstacles, start: jax.Array, goal: jax.Array,
                 heading: jax.Array, family=-1, free=None, dist=None) -> core.EnvState:
        """The initial state on a given map, start pose and goal (plans the path)."""
        start = jnp.asarray(start, jnp.float32)
        goal = jnp.asarray(goal, jnp.float32)
        path = self.plan(obstacles, start, goal, free=free, dist=dist)
        robot = jnp.concatenate([start, jnp.stack([jnp.asarray(heading, jnp.float32),
                                                   jnp.float32(0), jnp.float32(0)])])
        progress, nearest, _ = planner.project(path, start)
        data = RobotData(obstacles=obstacles, path=path, family=jnp.int32(family), start=start,
                         goal=goal, robot=robot, progress=progress, scan=jnp.zeros(2 * N_BEAMS))
        data = data.replace(scan=self.scan(robot, obstacles, jnp.float32(0)))
        obs = self.observe(data, data.scan, nearest)
        return core.initial_state(data, obs, info=self._info(False, False, False))

    def reset(self, key: jax.Array) -> core.EnvState:
        k_layout, k_goal, k_start, k_heading, k_jitter = jax.random.split(key, 5)
        layout = maps.sample_layout(k_layout, self.families)
        obstacles = layout.obstacles
        free = self.occupancy(obstacles)
        centres = planner.cell_centres(self.cell_size)
        nx, ny = free.shape
        clear = free & planner.clear_of(obstacles, centres, START_CLEARANCE,
                                        (maps.PERMANENT, maps.TEMPORARY, maps.DYNAMIC))
        in_goal = _in_region(centres, layout.goal_region)
        goal_flat = _pick_cell(k_goal, [clear & in_goal, clear, free])
        goal_cell = jnp.stack([goal_flat // ny, goal_flat % ny])
        dist = planner.wavefront(free, goal_cell)
        reach = jnp.isfinite(dist)
        in_start = _in_region(centres, layout.start_region)
        start_flat = _pick_cell(k_start, [clear & in_start & reach, clear & reach, reach])
        start_cell = jnp.stack([start_flat // ny, start_flat % ny])
        jitter = jax.random.uniform(k_jitter, (2, 2), jnp.float32, -START_JITTER, START_JITTER)
        goal = (goal_cell.astype(jnp.float32) + 0.5) * self.cell_size + jitter[0]
        start = (start_cell.astype(jnp.float32) + 0.5) * self.cell_size + jitter[1]
        heading = jax.random.uniform(k_heading, (), jnp.float32, -math.pi, math.pi)
        return self.reset_to(obstacles, start, goal, heading, family=layout.family,
                             free=free, dist=dist)

    # ------------------------------------------------------------------ step

    def step(self, state: core.EnvState, action: jax.Array) -> core.EnvState:
        d: RobotData = state.data
        action = jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0)
        time = (state.t + 1).astype(jnp.float32) * dynamics.DT
        robot = dynamics.step_robot(d.robot, action)
        pos = robot[:2]
        collision = dynamics.collides(pos, d.obstacles, time)
        reached = jnp.linalg.norm(pos - d.goal) <= self.goal_radius
        success = reached & ~collision
        progress, nearest, d_track = planner.project(d.path, pos)

        terms = {"r_g": rewards.r_goal(success), "r_p": rewards.r_progress(d.progress, progress),
                 "r_v": rewards.r_velocity(robot[3]), "r_a": rewards.r_action(action),
                 "r_x": rewards.r_track(d_track)}
        r_base, r_aux, r_outcome = rewards.combine(
            *(terms[k] for k in rewards.TERMS), self.reward_formulation)

        new = d.replace(robot=robot, progress=progress, scan=self.scan(robot, d.obstacles, time))
        obs = self.observe(new, d.scan, nearest)
        terminated = success | collision
        timeout = (~terminated) & (state.t + 1 >= self.episode_length)
        return core.next_state(
            state, new, obs, r_base, r_aux, episode_length=self.episode_length,
            r_outcome=r_outcome, terminated=terminated,
            info=self._info(success, collision, timeout, terms))
