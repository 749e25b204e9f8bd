"""MobileRobot in pure JAX: maps, planner (vs scipy Dijkstra), lidar (vs numpy
brute force), dynamics limits, reward terms at hand-computed points, goal /
collision / timeout, determinism, and long vmapped rollouts without NaN.

Every jitted function is compiled once per module (fixtures) and batches are
small: the file runs in about a minute on two CPU cores.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from envs.mobile_robot import dynamics, lidar, maps, planner, rewards
from envs.mobile_robot.env import MobileRobot

ENV = MobileRobot()
BATCH = 64


# --------------------------------------------------------------------------
# Fixtures: one compile each
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def vreset():
    return jax.jit(jax.vmap(ENV.reset))


@pytest.fixture(scope="module")
def batch(vreset):
    keys = jax.random.split(jax.random.PRNGKey(0), BATCH)
    return keys, vreset(keys)


@pytest.fixture(scope="module")
def reset_to():
    return jax.jit(ENV.reset_to)


@pytest.fixture(scope="module")
def step():
    return jax.jit(ENV.step)


def take(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


def with_robot(state, x, y, heading, v=0.0, omega=0.0):
    """``state`` with the robot moved (and its path progress updated)."""
    robot = jnp.array([x, y, heading, v, omega], jnp.float32)
    progress = planner.project(state.data.path, robot[:2])[0]
    return state.replace(data=state.data.replace(robot=robot, progress=progress))


EMPTY = maps.make_obstacles()


# --------------------------------------------------------------------------
# Contract
# --------------------------------------------------------------------------


def test_contract(batch, reset_to, step):
    _, states = batch
    assert ENV.name == "mobile-robot"
    assert (ENV.observation_size, ENV.action_size, ENV.episode_length) == (178, 2, 300)
    assert states.obs.shape == (BATCH, 178) and states.obs.dtype == jnp.float32
    s0 = reset_to(EMPTY, jnp.array([5.0, 10.0]), jnp.array([30.0, 10.0]), 0.0)
    s1 = step(s0, jnp.array([0.3, -0.2]))
    # identical pytree structure and dtypes after reset and step (auto-reset by where)
    assert jax.tree.structure(s0) == jax.tree.structure(s1)
    for a, b in zip(jax.tree.leaves(s0), jax.tree.leaves(s1)):
        assert a.shape == b.shape and a.dtype == b.dtype
    assert set(s1.info) == {"success", "collision", "timeout", "terms"}
    assert set(s1.info["terms"]) == set(rewards.TERMS)
    assert all(v.dtype == jnp.float32 and v.shape == () for v in jax.tree.leaves(s1.info))
    assert all(float(v) == 0.0 for v in s0.info["terms"].values())
    assert float(s0.r_base) == float(s0.r_aux) == float(s0.r_outcome) == 0.0
    with pytest.raises(ValueError):
        MobileRobot(reward_formulation="bogus")
    with pytest.raises(ValueError):
        MobileRobot(families=(4,))


def test_observation_layout(reset_to, step):
    s = reset_to(EMPTY, jnp.array([5.0, 10.0]), jnp.array([30.0, 10.0]), 0.0)
    o = np.asarray(s.obs)
    r = ENV.lidar_range
    # empty world, robot at (5, 10) facing +x: beam 0 ahead (35 m -> capped), 10 up
    # (10 m), 20 behind (5 m), 30 down (10 m); the same for the sector minima
    np.testing.assert_allclose(o[[0, 10, 20, 30]], [1.0, 10 / r, 5 / r, 10 / r], atol=1e-5)
    np.testing.assert_allclose(o[[40, 50, 60, 70]], [1.0, 10 / r, 5 / r, 10 / r], atol=1e-5)
    np.testing.assert_array_equal(o[80:160], o[0:80])  # previous scan = a copy at reset
    np.testing.assert_allclose(o[160:166], [2 * 5 / 40 - 1, 0.0, 2 * 30 / 40 - 1, 0.0, -0.5, 0.0],
                               atol=1e-6)
    np.testing.assert_allclose(o[168], 0.0, atol=1e-6)  # on the path: distance 0
    corner = [1.0, 0.0, math.tanh(25.0 / 10.0)]  # the only corner ahead is the goal
    np.testing.assert_allclose(o[169:178], corner * 3, atol=1e-5)
    s1 = step(s, jnp.array([1.0, 0.0]))
    np.testing.assert_array_equal(np.asarray(s1.obs[80:160]), o[0:80])
    np.testing.assert_allclose(s1.obs[164], 2 * (0.2 + 0.5) / 2.0 - 1, atol=1e-6)
    assert np.all(np.abs(np.asarray(s1.obs)) <= 1.0)


# --------------------------------------------------------------------------
# Maps, start and goal
# --------------------------------------------------------------------------


def test_determinism(batch, vreset):
    keys, states = batch
    again = vreset(keys)
    for a, b in zip(jax.tree.leaves(states), jax.tree.leaves(again)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    other = vreset(jax.random.split(jax.random.PRNGKey(1), BATCH))
    assert not np.allclose(np.asarray(other.data.goal), np.asarray(states.data.goal))
    # distinct keys in one batch: distinct maps
    starts = np.asarray(states.data.start)
    assert len(np.unique(starts.round(4), axis=0)) == BATCH


def test_families_all_appear(batch):
    _, states = batch
    d = jax.tree.map(np.asarray, states.data)
    assert set(d.family.tolist()) == {0, 1, 2, 3}
    dyn = d.obstacles.valid[:, maps.N_PERMANENT + maps.N_TEMPORARY:].sum(1)
    temp = d.obstacles.valid[:, maps.N_PERMANENT:maps.N_PERMANENT + maps.N_TEMPORARY].sum(1)
    perm = d.obstacles.valid[:, :maps.N_PERMANENT].sum(1)
    for f in range(4):
        m = d.family == f
        assert (dyn[m] > 0).all() if f in maps.DYNAMIC_FAMILIES else (dyn[m] == 0).all()
        assert (perm[m] >= 2).all() and (temp[m] >= 1).all()
    assert (d.obstacles.amplitude[dyn == 0] == 0).all()


def test_start_goal_connected_and_clear(batch):
    _, states = batch
    d = jax.tree.map(np.asarray, states.data)
    assert np.isfinite(d.path.grid_length).all()
    assert not d.path.overflow.any()
    for name in ("start", "goal"):
        clear = jax.vmap(lambda p, o: dynamics.obstacle_distance(p, o, 0.0))(
            getattr(states.data, name), states.data.obstacles)
        assert float(clear.min()) >= 1.5 - 1e-4  # env.START_CLEARANCE
    # start and goal on opposite ends of the world (the families' regions)
    assert (np.abs(d.start[:, 0] - d.goal[:, 0]) > 25).all()
    assert float(states.info["collision"].max()) == 0.0


def test_temporary_boxes_are_islands(batch):
    _, states = batch
    o = jax.tree.map(np.asarray, states.data.obstacles)
    p, t = slice(0, maps.N_PERMANENT), slice(maps.N_PERMANENT, maps.N_PERMANENT + maps.N_TEMPORARY)
    gap = np.asarray(maps.box_box_distance(o.box[:, t, None], o.box[:, None, p]))
    both = o.valid[:, t, None] & o.valid[:, None, p]
    assert (gap[both] >= maps.ISLAND_CLEARANCE - 1e-4).all()


def test_dynamic_obstacles_move(batch):
    _, states = batch
    i = int(np.nonzero(np.asarray(states.data.family) == 0)[0][0])
    o = take(states.data.obstacles, i)
    b0, b1 = maps.boxes_at(o, jnp.float32(0.0)), maps.boxes_at(o, jnp.float32(3.0))
    dyn = np.asarray(o.valid) & (maps.KIND == maps.DYNAMIC)
    assert np.all(np.abs(np.asarray(b1 - b0))[dyn, :2].sum(1) > 0)
    np.testing.assert_array_equal(np.asarray(b1)[~dyn], np.asarray(b0)[~dyn])
    # periodic: back to the same pose after one period
    for j in np.nonzero(dyn)[0]:
        period = 2 * math.pi / float(o.omega[j])
        np.testing.assert_allclose(maps.boxes_at(o, jnp.float32(period))[j], b0[j], atol=1e-3)


# --------------------------------------------------------------------------
# Planner
# --------------------------------------------------------------------------


def dijkstra_grid(free):
    """The planner's graph (8-connected, no corner cutting) for scipy."""
    nx, ny = free.shape
    idx = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, w = [], [], []
    for dx, dy, c in planner.MOVES:
        i0, i1 = max(0, -dx), min(nx, nx - dx)
        j0, j1 = max(0, -dy), min(ny, ny - dy)
        a = free[i0:i1, j0:j1] & free[i0 + dx:i1 + dx, j0 + dy:j1 + dy]
        if dx and dy:
            a &= free[i0 + dx:i1 + dx, j0:j1] & free[i0:i1, j0 + dy:j1 + dy]
        src, dst = idx[i0:i1, j0:j1][a], idx[i0 + dx:i1 + dx, j0 + dy:j1 + dy][a]
        rows.append(src), cols.append(dst), w.append(np.full(src.size, c))
    return csr_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(nx * ny, nx * ny))


def test_wavefront_matches_dijkstra(batch):
    _, states = batch
    fam = np.asarray(states.data.family)
    wave = jax.jit(planner.wavefront)
    for f in range(4):
        i = int(np.nonzero(fam == f)[0][0])
        o = take(states.data.obstacles, i)
        free = np.asarray(ENV.occupancy(o))
        goal_cell = np.floor(np.asarray(states.data.goal[i]) / ENV.cell_size).astype(int)
        ours = np.asarray(wave(jnp.asarray(free), jnp.asarray(goal_cell)))
        ny = free.shape[1]
        ref = dijkstra(dijkstra_grid(free), indices=goal_cell[0] * ny + goal_cell[1])
        ref = ref.reshape(free.shape)
        np.testing.assert_array_equal(np.isfinite(ours), np.isfinite(ref))
        fin = np.isfinite(ref)
        np.testing.assert_allclose(ours[fin], ref[fin], atol=1e-3)
        sc = np.floor(np.asarray(states.data.start[i]) / ENV.cell_size).astype(int)
        np.testing.assert_allclose(float(states.data.path.grid_length[i]),
                                   ref[sc[0], sc[1]] * ENV.cell_size, rtol=1e-5)


def test_path_properties(batch):
    _, states = batch
    d = jax.tree.map(np.asarray, states.data)
    p = d.path
    np.testing.assert_allclose(p.waypoints[:, 0], d.start, atol=1e-5)
    np.testing.assert_allclose(p.waypoints[:, -1], d.goal, atol=1e-5)
    assert (np.diff(p.s, axis=1) >= -1e-5).all()
    np.testing.assert_allclose(p.s[:, -1], p.length, rtol=1e-5)
    seg = np.linalg.norm(np.diff(p.waypoints, axis=1), axis=-1)
    np.testing.assert_allclose(seg.sum(1), p.length, rtol=1e-4)
    euclid = np.linalg.norm(d.goal - d.start, axis=1)
    assert (p.length >= euclid - 1e-3).all()
    # any-angle shortcut of the grid path: never longer than the 8-connected
    # path (plus the start/goal offsets from cell centres), at most 8 % shorter
    assert (p.length <= p.grid_length + ENV.cell_size).all()
    assert (p.length >= p.grid_length / 1.0824 - ENV.cell_size).all()
    # the robot's disc fits along the whole path (permanent obstacles only)
    u = np.linspace(0, 1, 20)[None, None, :, None]
    pts = (p.waypoints[:, :-1, None] + u * (p.waypoints[:, 1:, None] - p.waypoints[:, :-1, None]))
    pts = pts.reshape(BATCH, -1, 2)
    perm = states.data.obstacles
    perm = perm.replace(valid=perm.valid & jnp.asarray(maps.KIND == maps.PERMANENT))
    clear = jax.vmap(jax.vmap(lambda q, o: dynamics.obstacle_distance(q, o, 0.0),
                              in_axes=(0, None)))(jnp.asarray(pts), perm)
    assert float(clear.min()) >= dynamics.RADIUS


def test_planner_hand_made_maps(reset_to):
    # empty world: the straight line
    s = reset_to(EMPTY, jnp.array([5.0, 5.0]), jnp.array([35.0, 15.0]), 0.0)
    assert int(s.data.path.n_corners) == 2
    np.testing.assert_allclose(float(s.data.path.length), math.hypot(30, 10), rtol=1e-5)
    # temporary and dynamic obstacles are ignored by the reference path
    obst = maps.make_obstacles(temporary=[(20.0, 10.0, 2.0, 2.0)],
                               dynamic=[((10.0, 10.0, 0.5, 0.5), (0, 1), 2.0, 0.5, 0.0)])
    s = reset_to(obst, jnp.array([5.0, 10.0]), jnp.array([35.0, 10.0]), 0.0)
    assert int(s.data.path.n_corners) == 2
    # a wall from the bottom to y = 15: the path goes over its (inflated) top end
    wall = maps.make_obstacles(permanent=[(20.0, 7.5, 0.25, 7.5)])
    s = reset_to(wall, jnp.array([5.0, 5.0]), jnp.array([35.0, 5.0]), 0.0)
    p = jax.tree.map(np.asarray, s.data.path)
    assert int(p.n_corners) >= 3
    top = p.waypoints[np.argmin(np.abs(p.waypoints[:, 0] - 20.0)), 1]
    assert 15.5 <= top <= 17.0
    # lower bound: two tangents to the wall's top corner inflated by 0.8 m
    assert p.length >= 2 * math.hypot(15 - 0.25, 10.8) - 0.1
    assert not bool(p.overflow)


def test_projection_and_corners(reset_to):
    wall = maps.make_obstacles(permanent=[(20.0, 7.5, 0.25, 7.5)])
    s = reset_to(wall, jnp.array([5.0, 5.0]), jnp.array([35.0, 5.0]), 0.0)
    path = s.data.path
    for k in (0, 10, 40, 63):
        q = path.waypoints[k]
        prog, near, dist = planner.project(path, q + jnp.array([0.0, 0.0]))
        np.testing.assert_allclose(float(prog), float(path.s[k]), atol=1e-3)
        np.testing.assert_allclose(float(dist), 0.0, atol=1e-4)
    # next corners: the first interior corner, then the following ones, then the goal
    n = int(path.n_corners)
    nc = np.asarray(planner.next_corners(path, jnp.float32(0.0)))
    np.testing.assert_allclose(nc[0], path.corners[1], atol=1e-5)
    nc_end = np.asarray(planner.next_corners(path, path.length))
    np.testing.assert_allclose(nc_end, np.repeat(np.asarray(path.corners[n - 1])[None], 3, 0))


# --------------------------------------------------------------------------
# Lidar
# --------------------------------------------------------------------------


def brute_force_scan(pos, heading, lo, hi, n=40, max_range=10.0, h=0.002):
    """Rays by marching in steps of ``h``; sector minima over the box outlines
    sampled every ``h`` (the minimum over box ∩ sector lies on the outline)."""
    width = 2 * np.pi / n
    ang = heading + width * np.arange(n)
    t = np.arange(0.0, max_range, h)
    pts = pos + t[None, :, None] * np.stack([np.cos(ang), np.sin(ang)], -1)[:, None, :]
    inside = ((pts[..., None, :] >= lo) & (pts[..., None, :] <= hi)).all(-1).any(-1)
    rays = np.where(inside.any(1), t[np.argmax(inside, 1)], max_range)
    outline = []
    for a, b in zip(lo, hi):
        a, b = np.maximum(a, pos - max_range - 1), np.minimum(b, pos + max_range + 1)
        if (a > b).any():
            continue
        xs, ys = np.arange(a[0], b[0] + h, h).clip(a[0], b[0]), np.arange(a[1], b[1] + h, h)
        ys = ys.clip(a[1], b[1])
        outline += [np.stack([xs, np.full_like(xs, a[1])], 1),
                    np.stack([xs, np.full_like(xs, b[1])], 1),
                    np.stack([np.full_like(ys, a[0]), ys], 1),
                    np.stack([np.full_like(ys, b[0]), ys], 1)]
    w = np.concatenate(outline) - pos
    dist = np.hypot(w[:, 0], w[:, 1])
    rel = (np.arctan2(w[:, 1], w[:, 0])[None] - ang[:, None] + np.pi) % (2 * np.pi) - np.pi
    sectors = np.where(np.abs(rel) <= width / 2, dist[None], np.inf).min(1)
    return rays, np.minimum(sectors, max_range)


def test_lidar_matches_brute_force(batch):
    _, states = batch
    fam = np.asarray(states.data.family)
    scan = jax.jit(lambda p, th, lo, hi, v: lidar.scan(p, th, lo, hi, v))
    rng = np.random.default_rng(0)
    for f in (0, 2, 3):
        i = int(np.nonzero(fam == f)[0][0])
        o = take(states.data.obstacles, i)
        for _ in range(2):
            pos = rng.uniform([1.0, 1.0], [39.0, 19.0])
            th, time = rng.uniform(-np.pi, np.pi), rng.uniform(0.0, 60.0)
            lo, hi, valid = lidar.all_boxes(o, jnp.float32(time))
            rays, sectors = scan(jnp.asarray(pos, jnp.float32), jnp.float32(th), lo, hi, valid)
            v = np.asarray(valid)
            br, bs = brute_force_scan(pos, th, np.asarray(lo, np.float64)[v],
                                      np.asarray(hi, np.float64)[v])
            np.testing.assert_allclose(np.asarray(rays), br, atol=5e-3)
            np.testing.assert_allclose(np.asarray(sectors), bs, atol=5e-3)
            assert (np.asarray(sectors) <= np.asarray(rays) + 1e-5).all()


def test_lidar_hand_computed():
    o = maps.make_obstacles(temporary=[(10.0, 10.0, 1.0, 1.0)])
    lo, hi, valid = lidar.all_boxes(o, jnp.float32(0))
    rays, sectors = lidar.scan(jnp.array([5.0, 10.0]), jnp.float32(0.0), lo, hi, valid)
    rays, sectors = np.asarray(rays), np.asarray(sectors)
    assert rays[0] == pytest.approx(4.0, abs=1e-5)  # box face at x = 9
    assert sectors[0] == pytest.approx(4.0, abs=1e-5)
    # beam 1 points at 9 deg; its sector [4.5, 13.5] deg excludes the box's nearest
    # point (9, 10) (at 0 deg), so its minimum is the lower edge ray's hit on x = 9
    assert sectors[1] == pytest.approx(4.0 / math.cos(math.radians(4.5)), abs=1e-4)
    assert rays[1] == pytest.approx(4.0 / math.cos(math.radians(9.0)), abs=1e-4)
    assert rays[20] == pytest.approx(5.0, abs=1e-5)  # the boundary behind, x = 0


# --------------------------------------------------------------------------
# Dynamics
# --------------------------------------------------------------------------


def test_dynamics_limits():
    r = jnp.array([10.0, 10.0, 0.0, 0.0, 0.0])
    f = jax.jit(dynamics.step_robot)
    vs, oms = [], []
    for _ in range(12):
        r = f(r, jnp.array([1.0, 1.0]))
        vs.append(float(r[3])), oms.append(float(r[4]))
    np.testing.assert_allclose(vs[:7], 0.2 * np.arange(1, 8), atol=1e-6)  # 1 m/s^2 * 0.2 s
    assert max(vs) == pytest.approx(1.5) and vs[-1] == pytest.approx(1.5)
    assert oms[0] == pytest.approx(0.5)  # 3 rad/s^2 * 0.2 s = 0.6, clipped to 0.5
    for _ in range(25):
        r = f(r, jnp.array([-1.0, -1.0]))
    assert float(r[3]) == pytest.approx(-0.5) and float(r[4]) == pytest.approx(-0.5)
    # actions outside [-1, 1] are clipped
    a = f(jnp.array([0.0, 0.0, 0.0, 0.0, 0.0]), jnp.array([5.0, -7.0]))
    b = f(jnp.array([0.0, 0.0, 0.0, 0.0, 0.0]), jnp.array([1.0, -1.0]))
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # one step by hand: velocities first, then heading, then position
    r = f(jnp.array([1.0, 2.0, 0.3, 1.0, 0.1]), jnp.array([0.5, 0.5]))
    v, om = 1.0 + 0.5 * 0.2, 0.1 + 1.5 * 0.2
    th = 0.3 + om * 0.2
    np.testing.assert_allclose(np.asarray(r), [1 + v * math.cos(th) * 0.2,
                                               2 + v * math.sin(th) * 0.2, th, v, om], atol=1e-6)
    # heading wraps to [-pi, pi)
    r = f(jnp.array([1.0, 2.0, math.pi - 0.01, 0.0, 0.5]), jnp.array([0.0, 0.0]))
    assert -math.pi <= float(r[2]) < -math.pi + 0.2


# --------------------------------------------------------------------------
# Rewards
# --------------------------------------------------------------------------


def test_reward_terms_hand_computed():
    # l(-1.2) = 0.058 * 1.44 = 0.08352; l(0.3) = 0.942 * 0.09 = 0.08478 (the max)
    def rv(v):
        return float(rewards.r_velocity(jnp.float32(v)))
    assert rv(1.2) == pytest.approx(1.0)
    assert rv(1.5) == pytest.approx(-1.0, abs=1e-5)
    assert rv(0.0) == pytest.approx(1 - 2 * 0.08352 / 0.08478, abs=1e-5)  # -0.970276
    assert rv(0.6) == pytest.approx(1 - 2 * 0.02088 / 0.08478, abs=1e-5)  # 0.507431
    assert rv(1.35) == pytest.approx(1 - 2 * 0.942 * 0.0225 / 0.08478, abs=1e-5)  # 0.5
    assert rv(-0.5) == pytest.approx(1 - 2 * 0.16762 / 0.08478, abs=1e-4)  # -2.954235
    vs = jnp.linspace(0.0, 1.5, 301)
    r = np.asarray(rewards.r_velocity(vs))
    assert r.min() >= -1 - 1e-6 and r.max() <= 1 + 1e-6
    # slowing down costs less than speeding up by the same amount
    assert rv(1.2 - 0.3) > rv(1.2 + 0.3)

    def ra(*a):
        return float(rewards.r_action(jnp.array(a, jnp.float32)))
    assert ra(0.0, 0.0) == 1.0 and ra(1.0, -1.0) == -1.0 and ra(0.5, 0.25) == 0.25
    assert ra(3.0, 0.0) == 0.0  # clipped action

    def rx(d):
        return float(rewards.r_track(jnp.float32(d)))
    assert (rx(0.0), rx(1.25), rx(2.5), rx(5.0), rx(9.0)) == (1.0, 0.5, 0.0, -1.0, -1.0)
    assert rx(-1.25) == 0.5

    def rp(a, b):
        return float(rewards.r_progress(jnp.float32(a), jnp.float32(b)))
    assert rp(2.0, 2.3) == pytest.approx(1.0)  # v_max dt = 0.3 m
    assert rp(2.0, 1.85) == pytest.approx(-0.5)

    args = (jnp.float32(10.0), jnp.float32(0.5), jnp.float32(1.0), jnp.float32(0.0),
            jnp.float32(-1.0))
    base, aux, out = rewards.combine(*args, "outcome_outside")
    assert (float(base), float(aux), float(out)) == pytest.approx((0.01, 0.0, 10.0))
    base, aux, out = rewards.combine(*args, "outcome_in_base")
    assert (float(base), float(aux), float(out)) == pytest.approx((10.01, 0.0, 0.0))


def test_step_rewards(reset_to, step):
    s = reset_to(EMPTY, jnp.array([5.0, 10.0]), jnp.array([30.0, 10.0]), 0.0)
    s1 = step(s, jnp.array([1.0, 0.0]))
    # v = 0.2, moved 0.04 m along the path: r_p = 0.04 / 0.3
    r_p = 0.04 / 0.3
    assert float(s1.r_base) == pytest.approx(0.02 * r_p, rel=1e-4)
    r_v = 1 - 2 * 0.058 * 1.0 ** 2 / 0.08478
    assert float(s1.r_aux) == pytest.approx(0.5 * (r_v + 0.0 + 1.0), abs=1e-5)
    assert float(s1.r_outcome) == 0.0
    # off the path by 2.5 m (r_x = 0), zero action (r_a = 1), at v_ref (r_v = 1)
    s2 = step(with_robot(s, 10.0, 12.5, 0.0, v=1.2), jnp.zeros(2))
    assert float(s2.r_aux) == pytest.approx(0.5 * (1.0 + 1.0 + 0.0), abs=1e-5)
    assert float(s2.r_base) == pytest.approx(0.02 * (1.2 * 0.2) / 0.3, rel=1e-3)


def test_goal_detection(reset_to, step):
    env_in_base = MobileRobot(reward_formulation="outcome_in_base")
    step_in_base = jax.jit(env_in_base.step)
    s = reset_to(EMPTY, jnp.array([5.0, 10.0]), jnp.array([7.0, 10.0]), 0.0)
    a = jnp.array([1.0, 0.0])
    # x after k steps: 5 + 0.04 * k (k + 1) / 2; within 1 m of the goal at k = 7
    for k in range(1, 8):
        s_in = step_in_base(s, a)
        s = step(s, a)
        done = k == 7
        assert float(s.info["success"]) == float(done) == float(s.terminated)
        assert float(s.r_outcome) == (10.0 if done else 0.0)
        assert float(s_in.r_outcome) == 0.0
        np.testing.assert_allclose(float(s_in.r_base), float(s.r_base) + float(s.r_outcome),
                                   rtol=1e-6)
        assert float(s.info["collision"]) == 0.0 and float(s.truncated) == 0.0


def reference_x(k):
    """x displacement after k steps of full forward acceleration from rest."""
    v = np.minimum(0.2 * np.arange(1, k + 1), 1.5)
    return float(np.sum(v * 0.2))


def test_collision_with_box_and_boundary(reset_to, step):
    obst = maps.make_obstacles(temporary=[(8.0, 10.0, 0.5, 0.5)])
    s = reset_to(obst, jnp.array([5.0, 10.0]), jnp.array([30.0, 10.0]), 0.0)
    expected = next(k for k in range(1, 30) if 5.0 + reference_x(k) > 7.5 - 0.5)
    for k in range(1, expected + 1):
        s = step(s, jnp.array([1.0, 0.0]))
        assert float(s.info["collision"]) == float(k == expected) == float(s.terminated)
    assert float(s.r_outcome) == 0.0 and float(s.info["success"]) == 0.0
    # the boundary: driving towards x = 0
    s = reset_to(EMPTY, jnp.array([2.0, 10.0]), jnp.array([30.0, 10.0]), math.pi)
    expected = next(k for k in range(1, 30) if 2.0 - reference_x(k) < 0.5)
    for k in range(1, expected + 1):
        s = step(s, jnp.array([1.0, 0.0]))
        assert float(s.info["collision"]) == float(k == expected)


def test_collision_with_dynamic_obstacle(reset_to, step):
    # a 0.6 m box moving down onto a robot that stands still at (10, 10):
    # centre y(t) = 13 - 3 sin(0.5 t); contact when y - 0.3 - 10 < 0.5
    obst = maps.make_obstacles(dynamic=[((10.0, 13.0, 0.3, 0.3), (0, -1), 3.0, 0.5, 0.0)])
    s = reset_to(obst, jnp.array([10.0, 10.0]), jnp.array([30.0, 10.0]), 0.0)
    def y(t):
        return 13.0 - 3.0 * math.sin(0.5 * t)
    expected = next(k for k in range(1, 100) if y(0.2 * k) - 0.3 - 10.0 < 0.5)
    for k in range(1, expected + 1):
        s = step(s, jnp.zeros(2))
        assert float(s.info["collision"]) == float(k == expected)
        # the lidar sees the box at its current pose (beam 10 points up)
        gap = min(y(0.2 * k) - 0.3 - 10.0, ENV.lidar_range)
        assert float(s.obs[10]) * ENV.lidar_range == pytest.approx(gap, abs=1e-4)


def test_timeout(reset_to, step):
    s = reset_to(EMPTY, jnp.array([10.0, 10.0]), jnp.array([30.0, 10.0]), 0.0)
    for k in range(1, 301):
        s = step(s, jnp.zeros(2))
        assert float(s.truncated) == float(s.info["timeout"]) == float(k == 300)
        assert float(s.terminated) == 0.0
    assert int(s.t) == 300


# --------------------------------------------------------------------------
# Long vmapped rollouts with resets
# --------------------------------------------------------------------------


def test_long_rollout_no_nan(batch, vreset):
    _, states = batch
    pool = vreset(jax.random.split(jax.random.PRNGKey(2), BATCH))
    vstep = jax.vmap(ENV.step)

    @jax.jit
    def run(states, pool, key):
        def body(carry, k):
            s, idx = carry
            a = jax.random.uniform(k, (BATCH, 2), minval=-1.0, maxval=1.0)
            nxt = vstep(s, a)
            done = jnp.maximum(nxt.terminated, nxt.truncated) > 0
            fresh = jax.tree.map(lambda p: p[idx % BATCH], pool)
            def sel(a, b):
                return jnp.where(done.reshape(done.shape + (1,) * (a.ndim - 1)), a, b)
            stats = dict(obs=nxt.obs, r_base=nxt.r_base, r_aux=nxt.r_aux, r_outcome=nxt.r_outcome,
                         terminated=nxt.terminated, truncated=nxt.truncated, **nxt.info)
            return (jax.tree.map(sel, fresh, nxt), idx + done.astype(jnp.int32)), stats

        idx = jnp.arange(BATCH, dtype=jnp.int32)
        return jax.lax.scan(body, (states, idx), jax.random.split(key, 600))[1]

    out = jax.tree.map(np.asarray, run(states, pool, jax.random.PRNGKey(3)))
    for k, v in jax.tree_util.tree_leaves_with_path(out):
        assert np.isfinite(v).all(), k
    # The logged terms are the reward's parts (SPEC section 5).
    t = out["terms"]
    np.testing.assert_allclose(out["r_aux"], 0.5 * (t["r_v"] + t["r_a"] + t["r_x"]), atol=1e-6)
    np.testing.assert_allclose(out["r_base"], 0.02 * t["r_p"], atol=1e-6)
    np.testing.assert_array_equal(out["r_outcome"], t["r_g"])
    assert np.abs(out["obs"]).max() <= 1.0 + 1e-6
    assert (out["r_aux"] >= 0.5 * (-2.96 - 1 - 1)).all() and (out["r_aux"] <= 1.5 + 1e-6).all()
    assert set(np.unique(out["r_outcome"]).tolist()) <= {0.0, 10.0}
    flags = out["success"] + out["collision"] + out["timeout"]
    assert flags.max() <= 1.0  # mutually exclusive
    np.testing.assert_array_equal(out["terminated"], np.maximum(out["success"], out["collision"]))
    np.testing.assert_array_equal(out["truncated"], out["timeout"])
    assert out["collision"].sum() > 0 and out["timeout"].sum() > 0


def test_reference_path_is_drivable(batch):
    """A lookahead path follower (reading the state) reaches the goal on every map
    once the temporary and dynamic obstacles are removed: the reference path is
    drivable by the unicycle within the 300 steps."""
    _, states = batch
    o = states.data.obstacles
    states = states.replace(data=states.data.replace(
        obstacles=o.replace(valid=o.valid & jnp.asarray(maps.KIND == maps.PERMANENT))))

    def point_at(path, s):
        i = jnp.clip(jnp.searchsorted(path.s, s, side="right") - 1, 0, path.s.shape[0] - 2)
        seg = path.s[i + 1] - path.s[i]
        u = jnp.clip(jnp.where(seg > 0, (s - path.s[i]) / jnp.where(seg > 0, seg, 1.0), 0.0), 0, 1)
        return path.waypoints[i] + u * (path.waypoints[i + 1] - path.waypoints[i])

    def controller(state):
        x, y, th, v, om = state.data.robot
        target = point_at(state.data.path, state.data.progress + 1.5)
        err = jnp.arctan2(target[1] - y, target[0] - x) - th
        err = (err + jnp.pi) % (2 * jnp.pi) - jnp.pi
        v_des = jnp.where(jnp.abs(err) > 0.8, 0.3, 1.2)
        om_des = jnp.clip(2.0 * err, -0.5, 0.5)
        return jnp.stack([jnp.clip((v_des - v) / 0.2, -1, 1), jnp.clip((om_des - om) / 0.6, -1, 1)])

    @jax.jit
    def run(states):
        def body(carry, _):
            s, ended, success = carry
            nxt = jax.vmap(ENV.step)(s, jax.vmap(controller)(s))
            success = jnp.where(ended, success, nxt.info["success"])
            def keep(a, b):
                return jnp.where(ended.reshape(ended.shape + (1,) * (a.ndim - 1)), a, b)
            s = jax.tree.map(keep, s, nxt)
            return (s, ended | (jnp.maximum(nxt.terminated, nxt.truncated) > 0), success), None

        init = (states, jnp.zeros(BATCH, bool), jnp.zeros(BATCH))
        return jax.lax.scan(body, init, None, length=ENV.episode_length)[0]

    s, ended, success = run(states)
    assert float(success.mean()) >= 0.95
    assert float(s.r_outcome[success > 0].min()) == 10.0


# --------------------------------------------------------------------------
# Rendering
# --------------------------------------------------------------------------


def test_render(tmp_path, batch):
    from envs.mobile_robot.render import render

    _, states = batch
    def forward(obs, key):
        return jnp.array([1.0, 0.0])
    out = tmp_path / "map.png"
    fig, s0, traj = render(ENV, jax.random.PRNGKey(0), forward, out=str(out), steps=40,
                           state=take(states, 0))
    assert out.exists() and out.stat().st_size > 10_000
    assert traj["robot"].shape == (40, 5) and traj["alive"][0]
    np.testing.assert_allclose(traj["robot"][0, 3], 0.2, atol=1e-6)
