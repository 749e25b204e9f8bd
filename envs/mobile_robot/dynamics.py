"""Unicycle dynamics and collision (SPEC section 5, as the authors' precursor).

State ``(x, y, heading, v, omega)``; action ``(a_lin, a_ang)`` in ``[-1, 1]^2``
scaled to ``(1 m/s^2, 3 rad/s^2)``. One step of ``dt = 0.2`` s, semi-implicit
Euler as in Ceder et al.'s ``MobileRobot.step``: the velocities are updated
and clipped first (``v`` to ``[-0.5, 1.5]`` m/s, ``omega`` to ``[-0.5, 0.5]``
rad/s), then the heading turns by ``omega' dt``, then the robot moves
``v' dt`` along the new heading. The heading is wrapped to ``[-pi, pi)``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from envs.mobile_robot import maps

DT = 0.2
V_MIN, V_MAX = -0.5, 1.5
OMEGA_MIN, OMEGA_MAX = -0.5, 0.5
ACC_LIN, ACC_ANG = 1.0, 3.0
RADIUS = 0.5


def step_robot(robot: jax.Array, action: jax.Array, dt: float = DT) -> jax.Array:
    """``robot = (x, y, heading, v, omega)`` after one step under ``action``."""
    a = jnp.clip(action, -1.0, 1.0)
    x, y, th, v, om = robot[0], robot[1], robot[2], robot[3], robot[4]
    v = jnp.clip(v + a[0] * ACC_LIN * dt, V_MIN, V_MAX)
    om = jnp.clip(om + a[1] * ACC_ANG * dt, OMEGA_MIN, OMEGA_MAX)
    th = th + om * dt
    x = x + v * jnp.cos(th) * dt
    y = y + v * jnp.sin(th) * dt
    th = (th + math.pi) % (2 * math.pi) - math.pi
    return jnp.stack([x, y, th, v, om])


def obstacle_distance(position: jax.Array, obstacles: maps.Obstacles, time: jax.Array):
    """Distance from the robot's centre to the nearest obstacle (at ``time``) or
    to the world boundary (negative outside the world)."""
    boxes = maps.boxes_at(obstacles, time)
    d = jnp.where(obstacles.valid, maps.point_box_distance(position, boxes), jnp.inf).min()
    to_wall = jnp.minimum(jnp.minimum(position[0], maps.WIDTH - position[0]),
                          jnp.minimum(position[1], maps.HEIGHT - position[1]))
    return jnp.minimum(d, to_wall)


def collides(position: jax.Array, obstacles: maps.Obstacles, time: jax.Array,
             radius: float = RADIUS) -> jax.Array:
    """The robot's disc touches an obstacle at ``time`` or leaves the world."""
    return obstacle_distance(position, obstacles, time) < radius
