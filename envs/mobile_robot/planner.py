"""The reference-path planner, inside jit: a wavefront on an occupancy grid.

1. :func:`occupancy`: a grid of ``cell_size`` cells (default 0.5 m: 80 x 40)
   over the world; a cell is free when its centre is at least ``inflation``
   (robot radius 0.5 m + margin 0.3 m) from every *permanent* obstacle and
   from the world boundary. Temporary and dynamic obstacles are ignored.
2. :func:`wavefront`: the exact 8-connected shortest-path distance from the
   goal cell to every cell (moves cost 1 or sqrt 2 cells; a diagonal move is
   allowed only when both cells it cuts past are free). Computed by fast
   sweeping (Gauss-Seidel min-plus relaxations line by line, in the four axis
   directions) inside a ``lax.while_loop`` until a round changes nothing:
   the fixed point is the Dijkstra distance (``tests/test_mobile_robot.py`` checks it against
   ``scipy.sparse.csgraph.dijkstra`` on the same graph).
3. :func:`extract_path`: from the start cell, descend the distance field
   (each step to the neighbour minimising ``D[n] + cost``) to the goal, and
   pull the string on the fly: a cell becomes a corner when the straight
   segment from the last corner to the next cell leaves the free cells
   (line of sight sampled at least every ``cell_size / 2``). This gives an any-angle
   path whose vertices are the path's corners, at most ``max_corners``
   (start and goal included).
4. :func:`resample`: the corner polyline resampled to ``n_waypoints``
   points that include every corner (so the waypoint polyline *is* the
   corner polyline) plus evenly spaced fill-in points, with their arc
   lengths. :func:`project` gives the progress (arc length of the nearest
   point of the path), the nearest point and the distance to it.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import struct

from envs.mobile_robot import maps

SQRT2 = math.sqrt(2.0)
# (dx, dy, cost in cells) of the 8 moves
MOVES = ((1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
         (1, 1, SQRT2), (1, -1, SQRT2), (-1, 1, SQRT2), (-1, -1, SQRT2))


@struct.dataclass
class Path:
    """A reference path with fixed-size arrays."""

    waypoints: jax.Array  # (n_waypoints, 2): corners included, start first, goal last
    s: jax.Array  # (n_waypoints,) arc length at each waypoint (m), non-decreasing
    corners: jax.Array  # (max_corners, 2): start, corners, goal, then the goal repeated
    corner_s: jax.Array  # (max_corners,) arc length at each corner
    n_corners: jax.Array  # int32: corners used (start and goal included)
    length: jax.Array  # total length (m)
    grid_length: jax.Array  # 8-connected wavefront distance start -> goal (m)
    overflow: jax.Array  # bool: more corners than max_corners, or the descent did not
    #                      reach the goal in its step budget (the path then cuts short)


def grid_shape(cell_size: float) -> tuple[int, int]:
    return int(round(maps.WIDTH / cell_size)), int(round(maps.HEIGHT / cell_size))


def cell_centres(cell_size: float) -> jax.Array:
    """``(nx, ny, 2)`` cell centres; cell ``[i, j]`` covers ``x in [i c, (i+1) c)``."""
    nx, ny = grid_shape(cell_size)
    xs = (jnp.arange(nx, dtype=jnp.float32) + 0.5) * cell_size
    ys = (jnp.arange(ny, dtype=jnp.float32) + 0.5) * cell_size
    return jnp.stack(jnp.meshgrid(xs, ys, indexing="ij"), axis=-1)


def cell_of(p: jax.Array, cell_size: float) -> jax.Array:
    """Integer cell ``(i, j)`` of a point (clipped into the grid)."""
    nx, ny = grid_shape(cell_size)
    ij = jnp.floor(p / cell_size).astype(jnp.int32)
    return jnp.clip(ij, 0, jnp.array([nx - 1, ny - 1]))


def clear_of(obstacles: maps.Obstacles, points: jax.Array, radius: float,
             kinds: tuple[int, ...]) -> jax.Array:
    """Whether points ``(..., 2)`` are at least ``radius`` from every valid obstacle
    of the given kinds (static ones at t = 0, moving ones over their swept box)."""
    boxes = maps.swept_box(obstacles)
    ok = jnp.ones(points.shape[:-1], bool)
    for i in range(maps.N_OBSTACLES):  # one fused elementwise pass per box
        if int(maps.KIND[i]) not in kinds:
            continue
        gx = jnp.maximum(jnp.abs(points[..., 0] - boxes[i, 0]) - boxes[i, 2], 0.0)
        gy = jnp.maximum(jnp.abs(points[..., 1] - boxes[i, 1]) - boxes[i, 3], 0.0)
        ok = ok & ((gx * gx + gy * gy >= radius * radius) | ~obstacles.valid[i])
    return ok


def occupancy(obstacles: maps.Obstacles, cell_size: float, inflation: float) -> jax.Array:
    """``(nx, ny)`` bool: free cells of the permanent obstacles inflated by ``inflation``."""
    c = cell_centres(cell_size)
    to_wall = jnp.minimum(jnp.minimum(c[..., 0], maps.WIDTH - c[..., 0]),
                          jnp.minimum(c[..., 1], maps.HEIGHT - c[..., 1]))
    return clear_of(obstacles, c, inflation, (maps.PERMANENT,)) & (to_wall >= inflation)


def _shift(a: jax.Array, dx: int, dy: int, fill) -> jax.Array:
    """``out[i, j] = a[i + dx, j + dy]`` (``fill`` outside the grid)."""
    nx, ny = a.shape
    p = jnp.pad(a, 1, constant_values=fill)
    return p[1 + dx:1 + dx + nx, 1 + dy:1 + dy + ny]


def move_masks(free: jax.Array) -> jax.Array:
    """``(8, nx, ny)`` bool: the move from ``[i, j]`` to ``[i+dx, j+dy]`` is legal
    (both cells free; for a diagonal, both cells it cuts past free too)."""
    masks = []
    for dx, dy, _ in MOVES:
        ok = free & _shift(free, dx, dy, False)
        if dx and dy:
            ok = ok & _shift(free, dx, 0, False) & _shift(free, 0, dy, False)
        masks.append(ok)
    return jnp.stack(masks)


def _sweep(d: jax.Array, free: jax.Array) -> jax.Array:
    """One Gauss-Seidel pass over lines ``d[0], d[1], ...`` (a scan along axis 0):
    line ``i`` relaxes the three moves from line ``i - 1`` (straight and the two
    diagonals), so one pass settles every path whose steps all advance along
    axis 0 (directions within 45 deg of it)."""
    up = jnp.concatenate([jnp.zeros((1, free.shape[1]), bool), free[:-1]])  # free[i-1]
    ok_straight = free & up
    def pad(a, fill):
        return jnp.pad(a, ((0, 0), (1, 1)), constant_values=fill)
    up_p, free_p = pad(up, False), pad(free, False)
    # from [i-1, j-1]: needs [i-1, j-1], [i-1, j] and [i, j-1] free; from [i-1, j+1] likewise
    ok_lo = free & up_p[:, :-2] & up & free_p[:, :-2]
    ok_hi = free & up_p[:, 2:] & up & free_p[:, 2:]

    def line(prev, xs):
        cur, ok_s, ok_l, ok_h = xs
        prev_p = jnp.pad(prev, 1, constant_values=jnp.inf)
        new = jnp.minimum(cur, jnp.where(ok_s, prev + 1.0, jnp.inf))
        new = jnp.minimum(new, jnp.where(ok_l, prev_p[:-2] + SQRT2, jnp.inf))
        new = jnp.minimum(new, jnp.where(ok_h, prev_p[2:] + SQRT2, jnp.inf))
        return new, new

    _, rest = jax.lax.scan(line, d[0], (d[1:], ok_straight[1:], ok_lo[1:], ok_hi[1:]))
    return jnp.concatenate([d[:1], rest])


def relax(d: jax.Array, free: jax.Array) -> jax.Array:
    """One Jacobi min-plus relaxation of every legal move (the fixed-point test)."""
    ok = move_masks(free)
    costs = jnp.array([m[2] for m in MOVES], jnp.float32)[:, None, None]
    nb = jnp.stack([_shift(d, dx, dy, jnp.inf) for dx, dy, _ in MOVES])
    return jnp.minimum(d, jnp.where(ok, nb + costs, jnp.inf).min(axis=0))


def wavefront(free: jax.Array, goal_cell: jax.Array, *, max_rounds: int = 64,
              tol: float = 1e-4) -> jax.Array:
    """Shortest 8-connected distance (in cells) from ``goal_cell`` to every cell;
    ``inf`` where unreachable or blocked.

    Fast sweeping: a round is four Gauss-Seidel passes (+x, -x, +y, -y), each a
    ``lax.scan`` over the grid's lines; each pass settles the path pieces
    within 45 deg of its direction, so a round advances every shortest path by
    at least one straight piece. Rounds repeat in a ``lax.while_loop`` until
    one improves no cell by more than ``tol`` (float rounding of sums taken in
    another order). Every update relaxes a legal move, so the fixed point is
    the Dijkstra distance; the maps here take 1-4 rounds.
    """
    nx, ny = free.shape
    d0 = jnp.full((nx, ny), jnp.inf, jnp.float32).at[goal_cell[0], goal_cell[1]].set(0.0)
    d0 = jnp.where(free, d0, jnp.inf)
    free_t = free.T

    def body(carry):
        d_old, _, it = carry
        d = _sweep(d_old, free)
        d = _sweep(d[::-1], free[::-1])[::-1]
        d = _sweep(d.T, free_t).T
        d = _sweep(d.T[::-1], free_t[::-1])[::-1].T
        return d, jnp.any(d < d_old - tol), it + 1

    def cond(carry):
        _, changed, it = carry
        return changed & (it < max_rounds)

    d, _, _ = jax.lax.while_loop(cond, body, (d0, jnp.array(True), jnp.int32(0)))
    return d


def line_of_sight(free: jax.Array, a: jax.Array, b: jax.Array, cell_size: float,
                  n_samples: int) -> jax.Array:
    """Whether the segment ``a -> b`` stays on free cells (``n_samples`` points)."""
    nx, ny = free.shape
    u = jnp.linspace(0.0, 1.0, n_samples)[:, None]
    pts = a + u * (b - a)
    ij = jnp.floor(pts / cell_size).astype(jnp.int32)
    inside = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
    ij = jnp.clip(ij, 0, jnp.array([nx - 1, ny - 1]))
    return jnp.all(inside & free[ij[:, 0], ij[:, 1]])


def extract_path(free: jax.Array, dist: jax.Array, start: jax.Array, goal: jax.Array,
                 cell_size: float, *, max_steps: int, max_corners: int):
    """Descend ``dist`` from ``start`` and pull the string (see module doc).

    Returns ``(corners (max_corners, 2), n_corners, overflow)``.
    """
    nx, ny = free.shape
    ok = move_masks(free)
    costs = jnp.array([m[2] for m in MOVES], jnp.float32)
    dxy = jnp.array([[m[0], m[1]] for m in MOVES], jnp.int32)
    diag = math.hypot(maps.WIDTH, maps.HEIGHT)
    n_samples = int(math.ceil(2 * diag / cell_size)) + 1
    goal_cell = cell_of(goal, cell_size)
    def centre(ij):
        return (ij.astype(jnp.float32) + 0.5) * cell_size

    corners0 = jnp.broadcast_to(goal, (max_corners, 2)).at[0].set(start)

    def body(carry):
        cell, prev_pt, anchor, corners, n, overflow, it = carry
        at_goal = jnp.all(cell == goal_cell)
        nb = jnp.clip(cell[None] + dxy, 0, jnp.array([nx - 1, ny - 1]))
        score = jnp.where(ok[:, cell[0], cell[1]], dist[nb[:, 0], nb[:, 1]] + costs, jnp.inf)
        k = jnp.argmin(score)
        moves = (~at_goal) & jnp.isfinite(score[k])
        nxt = jnp.where(moves, nb[k], cell)
        # The goal cell's point is the goal itself.
        pt = jnp.where(jnp.all(nxt == goal_cell), goal, centre(nxt))
        visible = line_of_sight(free, anchor, pt, cell_size, n_samples)
        # (From a start point off its cell centre the first grid move may clip a
        # blocked cell; never push the anchor itself.)
        push = moves & ~visible & jnp.any(prev_pt != anchor)
        slot = jnp.minimum(n, max_corners - 2)
        corners = jnp.where(push, corners.at[slot].set(prev_pt), corners)
        overflow = overflow | (push & (n > max_corners - 2))
        anchor = jnp.where(push, prev_pt, anchor)
        n = n + push.astype(jnp.int32)
        return nxt, pt, anchor, corners, n, overflow, it + 1

    def cond(carry):
        cell, it = carry[0], carry[-1]
        return jnp.any(cell != goal_cell) & (it < max_steps)

    init = (cell_of(start, cell_size), start, start, corners0, jnp.int32(1), jnp.array(False),
            jnp.int32(0))
    cell, _, _, corners, n, overflow, _ = jax.lax.while_loop(cond, body, init)
    overflow = overflow | jnp.any(cell != goal_cell)  # the descent did not arrive
    n = jnp.minimum(n, max_corners - 1)
    idx = jnp.arange(max_corners)
    corners = jnp.where((idx >= n)[:, None], goal, corners)  # goal at slot n and after
    return corners, n + 1, overflow


def resample(corners: jax.Array, n_corners: jax.Array, n_waypoints: int):
    """``(waypoints, s, corner_s, length)``: every corner plus evenly spaced points."""
    k = corners.shape[0]
    seg = jnp.linalg.norm(jnp.diff(corners, axis=0), axis=-1)
    corner_s = jnp.concatenate([jnp.zeros(1), jnp.cumsum(seg)])
    length = corner_s[-1]
    fill = jnp.linspace(0.0, 1.0, n_waypoints - k) * length
    s = jnp.sort(jnp.concatenate([corner_s, fill]))
    i = jnp.clip(jnp.searchsorted(corner_s, s, side="right") - 1, 0, k - 2)
    seg_len = corner_s[i + 1] - corner_s[i]
    u = jnp.where(seg_len > 0, (s - corner_s[i]) / jnp.where(seg_len > 0, seg_len, 1.0), 0.0)
    u = jnp.clip(u, 0.0, 1.0)
    waypoints = corners[i] + u[:, None] * (corners[i + 1] - corners[i])
    del n_corners  # padded corners repeat the goal: zero-length segments
    return waypoints, s, corner_s, length


def plan(obstacles: maps.Obstacles, start: jax.Array, goal: jax.Array, *, cell_size: float,
         inflation: float, n_waypoints: int, max_corners: int, free=None, dist=None) -> Path:
    """The reference path from ``start`` to ``goal`` around the permanent obstacles.

    ``free`` and ``dist`` (the goal's wavefront) may be passed when already
    computed.
    """
    if free is None:
        free = occupancy(obstacles, cell_size, inflation)
    if dist is None:
        dist = wavefront(free, cell_of(goal, cell_size))
    nx, ny = free.shape
    corners, n, overflow = extract_path(free, dist, start, goal, cell_size,
                                        max_steps=2 * (nx + ny), max_corners=max_corners)
    waypoints, s, corner_s, length = resample(corners, n, n_waypoints)
    sc = cell_of(start, cell_size)
    return Path(waypoints=waypoints, s=s, corners=corners, corner_s=corner_s, n_corners=n,
                length=length, grid_length=dist[sc[0], sc[1]] * cell_size, overflow=overflow)


def project(path: Path, p: jax.Array):
    """``(progress, nearest point, distance)`` of ``p`` on the waypoint polyline.

    Progress is the arc length of the nearest point (the first one on ties).
    """
    a, b = path.waypoints[:-1], path.waypoints[1:]
    ab = b - a
    l2 = jnp.sum(ab * ab, axis=-1)
    u = jnp.sum((p - a) * ab, axis=-1) / jnp.where(l2 > 0, l2, 1.0)
    u = jnp.clip(jnp.where(l2 > 0, u, 0.0), 0.0, 1.0)
    q = a + u[:, None] * ab
    d2 = jnp.sum((q - p) ** 2, axis=-1)
    k = jnp.argmin(d2)
    progress = path.s[k] + u[k] * (path.s[k + 1] - path.s[k])
    return progress, q[k], jnp.sqrt(d2[k])


def next_corners(path: Path, progress: jax.Array, count: int = 3) -> jax.Array:
    """The next ``count`` corners beyond ``progress`` (the goal repeated at the end)."""
    k = path.corners.shape[0]
    idx = jnp.arange(k)
    ahead = (idx < path.n_corners) & (path.corner_s > progress + 1e-3)
    first = jnp.where(jnp.any(ahead), jnp.argmax(ahead), path.n_corners - 1)
    sel = jnp.minimum(first + jnp.arange(count), path.n_corners - 1)
    return path.corners[sel]
