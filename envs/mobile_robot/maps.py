"""Randomised maps for MobileRobot, drawn in-graph (jittable, vmappable).

The world is ``WIDTH x HEIGHT = 40 x 20`` m. Every obstacle is an
axis-aligned box ``(cx, cy, hx, hy)`` (centre, half sizes) in one fixed-size
array of ``N_OBSTACLES`` slots with a ``valid`` mask, so that maps of every
family have the same shapes and vmap:

* slots ``[0, N_PERMANENT)``: permanent obstacles (walls, corridors,
  U-shapes); the only ones the reference-path planner sees;
* ``[N_PERMANENT, N_PERMANENT + N_TEMPORARY)``: temporary static boxes;
* the last ``N_DYNAMIC``: dynamic boxes moving on a periodic path,
  ``centre(t) = c + amplitude * sin(omega * t + phase) * direction``.

Four families (like the paper's map figure: two with dynamic obstacles, two
static), each drawn in a canonical frame (start region on the left, goal
region on the right) and then mirrored at random in x and/or y:

* ``0`` *walls + dynamic*: two free-standing wall segments in the middle,
  two temporary boxes, four moving boxes;
* ``1`` *slalom* (static): two walls from alternate sides of the world, each
  leaving a 4-6 m gap, which make an S-shaped corridor; four temporary boxes;
* ``2`` *U-trap + dynamic*: a U-shaped obstacle open towards the start, two
  temporary boxes, three moving boxes;
* ``3`` *door and tunnel* (static): a wall across the whole height with a
  3-4 m door continued by a tunnel (two parallel walls); four temporary boxes.

Temporary boxes are islands: each keeps >= ``ISLAND_CLEARANCE`` (1.5 m, more
than the robot's 1 m diameter) from every wall, from the world boundary and
from the other temporary boxes, so they never cut the free space into parts
and a way around the permanent obstacles is a way around them too. Moving
boxes keep their swept area >= 0.5 m off the walls. Candidates that break
these rules are redrawn (``N_CANDIDATES`` tries, in parallel); a slot whose
tries all fail stays empty (``valid = False``).

Start and goal are drawn on the planner's grid (``envs.mobile_robot.planner``)
by the environment, not here: a family only says in which regions they go.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

WIDTH = 40.0
HEIGHT = 20.0

N_PERMANENT = 6
N_TEMPORARY = 4
N_DYNAMIC = 4
N_OBSTACLES = N_PERMANENT + N_TEMPORARY + N_DYNAMIC
N_FAMILIES = 4
FAMILY_NAMES = ("walls+dynamic", "slalom", "u-trap+dynamic", "door+tunnel")
DYNAMIC_FAMILIES = (0, 2)

PERMANENT, TEMPORARY, DYNAMIC = 0, 1, 2
KIND = np.array([PERMANENT] * N_PERMANENT + [TEMPORARY] * N_TEMPORARY + [DYNAMIC] * N_DYNAMIC,
                np.int32)

N_CANDIDATES = 8
ISLAND_CLEARANCE = 1.5
DYNAMIC_WALL_CLEARANCE = 0.5
WALL_HALF = 0.25  # walls are 0.5 m thick

# Regions (x0, y0, x1, y1) in the canonical frame.
START_REGION = np.array([1.5, 1.5, 7.0, HEIGHT - 1.5], np.float32)
GOAL_REGION = np.array([WIDTH - 7.0, 1.5, WIDTH - 1.5, HEIGHT - 1.5], np.float32)

# The world boundary as four boxes outside the world (for lidar and collision).
_BIG = 100.0
BOUNDARY_LO = np.array([[-_BIG, -_BIG], [WIDTH, -_BIG], [-_BIG, -_BIG], [-_BIG, HEIGHT]],
                       np.float32)
BOUNDARY_HI = np.array([[0.0, HEIGHT + _BIG], [WIDTH + _BIG, HEIGHT + _BIG],
                        [WIDTH + _BIG, 0.0], [WIDTH + _BIG, HEIGHT + _BIG]], np.float32)


@struct.dataclass
class Obstacles:
    """All obstacles of one map (leading axis ``N_OBSTACLES``)."""

    box: jax.Array  # (N, 4) float32: cx, cy, hx, hy (cx, cy: centre of the motion)
    valid: jax.Array  # (N,) bool
    direction: jax.Array  # (N, 2) float32 unit vector of the motion (0 for static)
    amplitude: jax.Array  # (N,) float32 m (0 for static)
    omega: jax.Array  # (N,) float32 rad/s
    phase: jax.Array  # (N,) float32 rad

    @property
    def kind(self) -> np.ndarray:
        return KIND


@struct.dataclass
class Layout:
    """A map before start and goal are drawn."""

    obstacles: Obstacles
    start_region: jax.Array  # (4,) x0, y0, x1, y1
    goal_region: jax.Array  # (4,)
    family: jax.Array  # int32


# --------------------------------------------------------------------------
# Geometry helpers (all broadcast)
# --------------------------------------------------------------------------


def box_lo_hi(box: jax.Array) -> tuple[jax.Array, jax.Array]:
    return box[..., :2] - box[..., 2:], box[..., :2] + box[..., 2:]


def point_box_distance(p: jax.Array, box: jax.Array) -> jax.Array:
    """Euclidean distance from points ``p (..., 2)`` to boxes ``(..., 4)`` (0 inside)."""
    d = jnp.maximum(jnp.abs(p - box[..., :2]) - box[..., 2:], 0.0)
    return jnp.sqrt(jnp.sum(d * d, axis=-1))


def box_box_distance(a: jax.Array, b: jax.Array) -> jax.Array:
    """Gap between axis-aligned boxes (0 when they touch or overlap)."""
    d = jnp.maximum(jnp.abs(a[..., :2] - b[..., :2]) - a[..., 2:] - b[..., 2:], 0.0)
    return jnp.sqrt(jnp.sum(d * d, axis=-1))


def box_boundary_clearance(box: jax.Array) -> jax.Array:
    """Distance from a box to the world boundary (negative if it sticks out)."""
    lo, hi = box_lo_hi(box)
    return jnp.minimum(jnp.minimum(lo[..., 0], lo[..., 1]),
                       jnp.minimum(WIDTH - hi[..., 0], HEIGHT - hi[..., 1]))


def swept_box(obstacles: Obstacles) -> jax.Array:
    """The box each obstacle covers over its whole period (itself if static)."""
    reach = obstacles.amplitude[:, None] * jnp.abs(obstacles.direction)
    return obstacles.box.at[:, 2:].add(reach)


def boxes_at(obstacles: Obstacles, time: jax.Array) -> jax.Array:
    """``(N, 4)`` boxes at ``time`` seconds (moving ones displaced)."""
    s = jnp.sin(obstacles.omega * time + obstacles.phase)
    shift = (obstacles.amplitude * s)[:, None] * obstacles.direction
    return obstacles.box.at[:, :2].add(shift)


def make_obstacles(permanent=(), temporary=(), dynamic=()) -> Obstacles:
    """Obstacles from lists (host side, for tests and hand-made maps).

    ``permanent`` and ``temporary``: boxes ``(cx, cy, hx, hy)``; ``dynamic``:
    ``(box, (dx, dy), amplitude, omega, phase)`` tuples. Unused slots stay empty.
    """
    if len(permanent) > N_PERMANENT or len(temporary) > N_TEMPORARY or len(dynamic) > N_DYNAMIC:
        raise ValueError(f"at most {N_PERMANENT} permanent, {N_TEMPORARY} temporary and "
                         f"{N_DYNAMIC} dynamic obstacles")
    box = np.zeros((N_OBSTACLES, 4), np.float32)
    valid = np.zeros(N_OBSTACLES, bool)
    direction = np.zeros((N_OBSTACLES, 2), np.float32)
    amplitude, omega, phase = (np.zeros(N_OBSTACLES, np.float32) for _ in range(3))
    for i, b in enumerate(permanent):
        box[i], valid[i] = b, True
    for i, b in enumerate(temporary):
        box[N_PERMANENT + i], valid[N_PERMANENT + i] = b, True
    for i, (b, dv, amp, om, ph) in enumerate(dynamic):
        j = N_PERMANENT + N_TEMPORARY + i
        dv = np.asarray(dv, np.float32)
        box[j], valid[j], direction[j] = b, True, dv / np.linalg.norm(dv)
        amplitude[j], omega[j], phase[j] = amp, om, ph
    return Obstacles(box=jnp.asarray(box), valid=jnp.asarray(valid),
                     direction=jnp.asarray(direction), amplitude=jnp.asarray(amplitude),
                     omega=jnp.asarray(omega), phase=jnp.asarray(phase))


def _hbox(x0, x1, y, half=WALL_HALF):
    """Horizontal wall from x0 to x1 at height y."""
    return jnp.stack([(x0 + x1) / 2, y, (x1 - x0) / 2, jnp.full_like(y, half)])


def _vbox(x, y0, y1, half=WALL_HALF):
    """Vertical wall from y0 to y1 at abscissa x."""
    return jnp.stack([x, (y0 + y1) / 2, jnp.full_like(x, half), (y1 - y0) / 2])


def _lerp(u, lo, hi):
    return lo + u * (hi - lo)


# --------------------------------------------------------------------------
# Permanent layouts per family (canonical frame), from N_UNIFORM uniforms
# --------------------------------------------------------------------------

N_UNIFORM = 8


def _empty_permanent():
    return jnp.zeros((N_PERMANENT, 4), jnp.float32), jnp.zeros((N_PERMANENT,), bool)


def _perm_walls(u):
    """Family 0: two free-standing walls (4-8 m, random orientation) mid-map."""
    box, valid = _empty_permanent()
    for i in range(2):
        length = _lerp(u[4 * i], 4.0, 8.0)
        cx, cy = _lerp(u[4 * i + 1], 13.0, 27.0), _lerp(u[4 * i + 2], 5.0, 15.0)
        horizontal = u[4 * i + 3] < 0.5
        half = jnp.where(horizontal, jnp.stack([length / 2, WALL_HALF]),
                         jnp.stack([WALL_HALF, length / 2]))
        box = box.at[i].set(jnp.concatenate([jnp.stack([cx, cy]), half]))
        valid = valid.at[i].set(True)
    return box, valid


def _perm_slalom(u):
    """Family 1: two walls from alternate sides, each leaving a 4-6 m gap."""
    box, valid = _empty_permanent()
    first_from_bottom = u[0] < 0.5
    xs = (_lerp(u[1], 13.0, 16.0), _lerp(u[2], 24.0, 27.0))
    gaps = (_lerp(u[3], 4.0, 6.0), _lerp(u[4], 4.0, 6.0))
    for i in range(2):
        from_bottom = first_from_bottom if i == 0 else ~first_from_bottom
        y0 = jnp.where(from_bottom, 0.0, gaps[i])
        y1 = jnp.where(from_bottom, HEIGHT - gaps[i], HEIGHT)
        box = box.at[i].set(_vbox(xs[i], y0, y1))
        valid = valid.at[i].set(True)
    return box, valid


def _perm_u_trap(u):
    """Family 2: a U open towards the start (back wall on the goal side)."""
    box, valid = _empty_permanent()
    xb = _lerp(u[0], 20.0, 24.0)  # back wall
    yc = _lerp(u[1], 8.0, 12.0)
    half_h = _lerp(u[2], 3.0, 4.5)  # arms at yc +- half_h: >= 3.5 m left to the boundary
    arm = _lerp(u[3], 4.0, 7.0)
    box = box.at[0].set(_vbox(xb, yc - half_h - WALL_HALF, yc + half_h + WALL_HALF))
    box = box.at[1].set(_hbox(xb - arm, xb, yc - half_h))
    box = box.at[2].set(_hbox(xb - arm, xb, yc + half_h))
    valid = valid.at[:3].set(True)
    return box, valid


def _perm_door(u):
    """Family 3: a full-height wall with a door continued by a tunnel."""
    box, valid = _empty_permanent()
    xw = _lerp(u[0], 18.0, 22.0)
    yd = _lerp(u[1], 5.0, 15.0)
    wd = _lerp(u[2], 3.0, 4.0)
    left, right = _lerp(u[3], 2.0, 5.0), _lerp(u[4], 2.0, 5.0)
    lo_edge, hi_edge = yd - wd / 2, yd + wd / 2
    box = box.at[0].set(_vbox(xw, 0.0, lo_edge - WALL_HALF))
    box = box.at[1].set(_vbox(xw, hi_edge + WALL_HALF, HEIGHT))
    box = box.at[2].set(_hbox(xw - left, xw + right, lo_edge - WALL_HALF))
    box = box.at[3].set(_hbox(xw - left, xw + right, hi_edge + WALL_HALF))
    valid = valid.at[:4].set(True)
    return box, valid


_PERMANENT_LAYOUTS = (_perm_walls, _perm_slalom, _perm_u_trap, _perm_door)
N_TEMP_PER_FAMILY = np.array([2, 4, 2, 4], np.int32)
N_DYN_PER_FAMILY = np.array([4, 0, 3, 0], np.int32)


# --------------------------------------------------------------------------
# Temporary and dynamic obstacles (rejection over parallel candidates)
# --------------------------------------------------------------------------


def _temporary(key, perm_box, perm_valid, count):
    u = jax.random.uniform(key, (N_TEMPORARY, N_CANDIDATES, 4))
    cands_all = jnp.stack([_lerp(u[..., 0], 9.0, WIDTH - 9.0), _lerp(u[..., 1], 1.5, HEIGHT - 1.5),
                           _lerp(u[..., 2], 0.4, 1.0), _lerp(u[..., 3], 0.4, 1.0)], -1)
    gap_perm = box_box_distance(cands_all[:, :, None], perm_box[None, None])
    gap_perm = jnp.where(perm_valid, gap_perm, jnp.inf).min(-1)
    base_ok = (gap_perm >= ISLAND_CLEARANCE) & (box_boundary_clearance(cands_all)
                                                >= ISLAND_CLEARANCE)
    boxes = jnp.zeros((N_TEMPORARY, 4), jnp.float32)
    valid = jnp.zeros((N_TEMPORARY,), bool)
    for i in range(N_TEMPORARY):  # sequential: each keeps clear of the ones before it
        cands = cands_all[i]
        gap_temp = box_box_distance(cands[:, None], boxes[None])
        gap_temp = jnp.where(valid[None], gap_temp, jnp.inf).min(axis=1)
        ok = base_ok[i] & (gap_temp >= ISLAND_CLEARANCE)
        j = jnp.argmax(ok)  # the first candidate that fits
        boxes = boxes.at[i].set(cands[j])
        valid = valid.at[i].set(ok[j] & (i < count))
    return boxes, valid


def _dynamic(key, perm_box, perm_valid, count):
    u = jax.random.uniform(key, (N_DYNAMIC, N_CANDIDATES, 8))
    box = jnp.stack([_lerp(u[..., 0], 12.0, WIDTH - 12.0), _lerp(u[..., 1], 3.0, HEIGHT - 3.0),
                     _lerp(u[..., 2], 0.3, 0.7), _lerp(u[..., 3], 0.3, 0.7)], -1)
    angle = _lerp(u[..., 4], 0.0, 2 * np.pi)
    direction = jnp.stack([jnp.cos(angle), jnp.sin(angle)], -1)
    amplitude = _lerp(u[..., 5], 1.0, 3.5)
    omega = _lerp(u[..., 6], 0.3, 1.0) / amplitude  # peak speed 0.3-1 m/s mid-stroke
    phase = _lerp(u[..., 7], 0.0, 2 * np.pi)
    swept = box.at[..., 2:].add(amplitude[..., None] * jnp.abs(direction))
    gap = box_box_distance(swept[:, :, None], perm_box[None, None])
    gap = jnp.where(perm_valid, gap, jnp.inf).min(-1)
    ok = (gap >= DYNAMIC_WALL_CLEARANCE) & (box_boundary_clearance(swept) >= 0.5)
    j = jnp.argmax(ok, axis=1)  # the first candidate that fits, per slot
    rows = jnp.arange(N_DYNAMIC)
    found = ok[rows, j] & (rows < count)
    return (box[rows, j], found, direction[rows, j], amplitude[rows, j], omega[rows, j],
            phase[rows, j])


# --------------------------------------------------------------------------
# Layouts
# --------------------------------------------------------------------------


def _mirror(layout: Layout, mx: jax.Array, my: jax.Array) -> Layout:
    o = layout.obstacles
    sx = jnp.where(mx, -1.0, 1.0)
    sy = jnp.where(my, -1.0, 1.0)
    cx = jnp.where(mx, WIDTH - o.box[:, 0], o.box[:, 0])
    cy = jnp.where(my, HEIGHT - o.box[:, 1], o.box[:, 1])
    box = o.box.at[:, 0].set(cx).at[:, 1].set(cy)
    direction = o.direction * jnp.stack([sx, sy])

    def region(r):
        x0, x1 = jnp.where(mx, WIDTH - r[2], r[0]), jnp.where(mx, WIDTH - r[0], r[2])
        y0, y1 = jnp.where(my, HEIGHT - r[3], r[1]), jnp.where(my, HEIGHT - r[1], r[3])
        return jnp.stack([x0, y0, x1, y1])

    return layout.replace(obstacles=o.replace(box=box, direction=direction),
                          start_region=region(layout.start_region),
                          goal_region=region(layout.goal_region))


def sample_layout(key: jax.Array, families: tuple[int, ...] = (0, 1, 2, 3)) -> Layout:
    """A layout of a family drawn uniformly from ``families`` (a static tuple),
    in the canonical frame and then mirrored at random in x and/or y.

    The permanent layout of every listed family is computed and one selected
    (cheap), so this vmaps without ``lax.switch``; temporary and dynamic
    obstacles are then drawn once, against the selected walls.
    """
    k_family, k_perm, k_temp, k_dyn, k_mirror = jax.random.split(key, 5)
    fams = tuple(int(f) for f in families)
    u = jax.random.uniform(k_perm, (N_UNIFORM,))
    perms = [_PERMANENT_LAYOUTS[f](u) for f in fams]
    if len(fams) == 1:
        family = jnp.int32(fams[0])
        perm_box, perm_valid = perms[0]
    else:
        choice = jax.random.randint(k_family, (), 0, len(fams))
        family = jnp.asarray(fams, jnp.int32)[choice]
        perm_box, perm_valid = jax.tree.map(lambda *xs: jnp.stack(xs)[choice], *perms)
    temp_box, temp_valid = _temporary(k_temp, perm_box, perm_valid,
                                      jnp.asarray(N_TEMP_PER_FAMILY)[family])
    dyn_box, dyn_valid, direction, amplitude, omega, phase = _dynamic(
        k_dyn, perm_box, perm_valid, jnp.asarray(N_DYN_PER_FAMILY)[family])
    zeros2 = jnp.zeros((N_PERMANENT + N_TEMPORARY, 2), jnp.float32)
    zeros = jnp.zeros((N_PERMANENT + N_TEMPORARY,), jnp.float32)
    dyn_valid_f = dyn_valid.astype(jnp.float32)
    obstacles = Obstacles(
        box=jnp.concatenate([perm_box, temp_box, dyn_box]),
        valid=jnp.concatenate([perm_valid, temp_valid, dyn_valid]),
        direction=jnp.concatenate([zeros2, direction * dyn_valid_f[:, None]]),
        amplitude=jnp.concatenate([zeros, amplitude * dyn_valid_f]),
        omega=jnp.concatenate([zeros, omega * dyn_valid_f]),
        phase=jnp.concatenate([zeros, phase * dyn_valid_f]),
    )
    layout = Layout(obstacles=obstacles, start_region=jnp.asarray(START_REGION),
                    goal_region=jnp.asarray(GOAL_REGION), family=family)
    mirror = jax.random.bernoulli(k_mirror, shape=(2,))
    return _mirror(layout, mirror[0], mirror[1])
