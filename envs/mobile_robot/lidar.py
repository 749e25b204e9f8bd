"""A 2-D lidar against axis-aligned boxes, exact and branch-free.

``n_beams`` beams (default 40) cover 360 deg; beam ``i`` points at
``heading + i * 2 pi / n_beams`` (beam 0 straight ahead, counter-clockwise)
and owns the sector ``[angle_i - pi / n_beams, angle_i + pi / n_beams]``.
Per beam two numbers, in metres, capped at ``max_range``:

* the **ray distance**: where the beam's centre ray first meets an obstacle
  (slab test per box);
* the **sector minimum**: the distance to the nearest obstacle point inside
  the sector. For one convex box it is exact without sampling: the box's
  nearest point if that lies inside the sector, otherwise the nearest
  entry point of the sector's two edge rays into the box (the minimum of a
  convex function over box ∩ wedge lies on the wedge's boundary when the
  unconstrained minimiser is outside the wedge). 0 when the robot is inside.

The world boundary is four large boxes outside the world
(``maps.BOUNDARY_LO/HI``), so it is handled by the same code. Distances are
measured from the robot's centre to the obstacles' true outlines (not
inflated by the robot radius).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from envs.mobile_robot import maps


def all_boxes(obstacles: maps.Obstacles, time: jax.Array):
    """``(lo, hi, valid)`` of every obstacle at ``time`` plus the world boundary."""
    lo, hi = maps.box_lo_hi(maps.boxes_at(obstacles, time))
    lo = jnp.concatenate([lo, jnp.asarray(maps.BOUNDARY_LO)])
    hi = jnp.concatenate([hi, jnp.asarray(maps.BOUNDARY_HI)])
    valid = jnp.concatenate([obstacles.valid, jnp.ones(4, bool)])
    return lo, hi, valid


def ray_box(origin: jax.Array, direction: jax.Array, lo: jax.Array, hi: jax.Array) -> jax.Array:
    """Entry distance of rays ``(R, 2)`` into boxes ``(B, 2)``: ``(R, B)``; 0 if the
    origin is inside, ``inf`` if missed."""
    d = direction[:, None, :]
    d = jnp.where(jnp.abs(d) < 1e-12, 1e-12, d)
    inv = 1.0 / d
    t1 = (lo[None] - origin) * inv
    t2 = (hi[None] - origin) * inv
    t_near = jnp.max(jnp.minimum(t1, t2), axis=-1)
    t_far = jnp.min(jnp.maximum(t1, t2), axis=-1)
    t_entry = jnp.maximum(t_near, 0.0)
    return jnp.where(t_far >= t_entry, t_entry, jnp.inf)


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def scan(position: jax.Array, heading: jax.Array, lo: jax.Array, hi: jax.Array,
         valid: jax.Array, *, n_beams: int = 40, max_range: float = 10.0):
    """``(rays, sectors)``, each ``(n_beams,)`` metres in ``[0, max_range]``."""
    width = 2 * math.pi / n_beams
    centre = heading + width * jnp.arange(n_beams, dtype=jnp.float32)
    edge = centre - width / 2  # edge i is the right edge of sector i, the left of i - 1
    def unit(a):
        return jnp.stack([jnp.cos(a), jnp.sin(a)], axis=-1)
    miss = ~valid[None]

    t_centre = jnp.where(miss, jnp.inf, ray_box(position, unit(centre), lo, hi))
    rays = jnp.minimum(t_centre.min(axis=1), max_range)

    t_edge = jnp.where(miss, jnp.inf, ray_box(position, unit(edge), lo, hi))  # (n, B)
    edge_min = jnp.minimum(t_edge, jnp.roll(t_edge, -1, axis=0))  # edges i and i + 1
    nearest = jnp.clip(position, lo, hi)  # (B, 2)
    w = nearest - position
    dist = jnp.sqrt(jnp.sum(w * w, axis=-1))
    angle = jnp.arctan2(w[:, 1], w[:, 0])
    in_sector = (jnp.abs(_wrap(angle[None] - centre[:, None])) <= width / 2) | (dist[None] == 0)
    per_box = jnp.where(in_sector, dist[None], edge_min)
    sectors = jnp.minimum(jnp.where(miss, jnp.inf, per_box).min(axis=1), max_range)
    return rays, sectors
