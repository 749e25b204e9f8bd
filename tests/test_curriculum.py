"""Specification of rcjax.curriculum: the two-stage reward curriculum (paper, Section "Reward
Curriculum Framework" and "Phase Switch Mechanisms"; SPEC section 1).

Metrics arrive once per chunk of 1000 env steps; ``update`` is called at the end of chunk ``k``
(0-based) with ``step = (k + 1) * 1000``. Expected switch chunks are computed independently here,
in plain Python / numpy, with scikit-learn's HuberRegressor as the slope oracle.
"""

from __future__ import annotations

import functools
import re
import warnings

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpy.lib.stride_tricks import sliding_window_view
from scipy import optimize
from sklearn.linear_model import HuberRegressor
from sklearn.linear_model._huber import _huber_loss_and_gradient
from threadpoolctl import threadpool_limits

from rcjax import curriculum as rc

CHUNK = 1000
N = 75  # slope window: x = 0, 1, ..., 74
X = np.arange(N, dtype=np.float64)[:, None]
SE_UNIT = np.std(np.arange(N)) * np.sqrt(N)  # slope standard error = scale / SE_UNIT


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


@pytest.fixture(autouse=True, scope="module")
def single_threaded_blas():
    """The oracles fit 75 points: OpenBLAS threads only spin against each other (10x slower on a
    busy 2-core machine)."""
    with threadpool_limits(limits=1):
        yield


@functools.partial(jax.jit, static_argnums=0)
def run(cfg, params, r_base, actor_loss, r_base_init):
    """Feed one metric per chunk through ``update``; return the state after every chunk."""
    state = rc.set_baseline(rc.init(cfg, params), r_base_init)

    def body(state, xs):
        k, r, loss = xs
        state = rc.update(
            cfg, params, state, step=(k + 1) * CHUNK, r_base_mean=r, actor_fit_loss=loss
        )
        return state, state

    ks = jnp.arange(r_base.shape[0], dtype=jnp.int32)
    return jax.lax.scan(body, state, (ks, r_base, actor_loss))[1]


def run_np(cfg, params=None, r_base=None, actor_loss=None, r_base_init=0.0, chunks=None):
    params = rc.CurriculumParams() if params is None else params
    chunks = chunks or len(r_base if r_base is not None else actor_loss)
    r_base = np.zeros(chunks) if r_base is None else r_base
    actor_loss = np.zeros(chunks) if actor_loss is None else actor_loss
    states = run(cfg, params, jnp.asarray(r_base, jnp.float32),
                 jnp.asarray(actor_loss, jnp.float32), jnp.float32(r_base_init))
    return jax.tree.map(np.asarray, states)


def first(mask) -> int | None:
    mask = np.asarray(mask)
    return int(np.argmax(mask)) if mask.any() else None


def sk_fit(y) -> HuberRegressor:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # an occasional ConvergenceWarning is part of the oracle
        return HuberRegressor(epsilon=1.35).fit(X, np.asarray(y, np.float64))


def exact_slope(y, fit: HuberRegressor) -> float:
    """The minimiser of sklearn's own objective, polished far below HuberRegressor's tolerances
    (its L-BFGS-B stops on absolute gtol 1e-5 / ftol 2.2e-9, not invariant to the scale of y)."""
    y = np.asarray(y, np.float64)
    args = (X, y, 1.35, 1e-4, np.ones(N))
    bounds = [(None, None), (None, None), (1e-14, None)]
    best = None
    for p0 in ([fit.coef_[0], fit.intercept_, fit.scale_], [0.0, np.median(y), 1e-3]):
        res = optimize.minimize(_huber_loss_and_gradient, p0, args=args, jac=True,
                                method="L-BFGS-B", bounds=bounds,
                                options=dict(maxiter=20000, gtol=1e-15, ftol=1e-18, maxcor=30))
        best = res if best is None or res.fun < best.fun else best
    return float(best.x[0])


def noisy_series(rng, kind: str) -> np.ndarray:
    """Noisy series with outliers. reward: the switch's scale (levels in [0, 1], slopes ~1e-3);
    unit: O(1) values; smoothed: the real input, a 20-chunk rolling mean of noisy chunk means
    of a learning curve with spikes; tiny: variance near float32 resolution."""
    x = np.arange(N)
    if kind == "smoothed":
        t = np.arange(94 + rng.integers(0, 200))
        curve = rng.uniform(0.3, 0.9) * (1 - np.exp(-t / rng.uniform(10, 200)))
        means = curve + rng.uniform(0.005, 0.1) * rng.standard_normal(t.size)
        spikes = rng.random(t.size) < 0.05
        means[spikes] += rng.uniform(-0.5, 0.5, spikes.sum())
        return sliding_window_view(means, 20).mean(-1)[-N:].astype(np.float32)
    level, noise, slope = {
        "reward": lambda: (rng.uniform(0.05, 0.9), 10 ** rng.uniform(-3, -1),
                           rng.choice([0.0, 1e-3, -1e-3, 5e-4, 2e-3, -3e-3, 1e-2])),
        "unit": lambda: (rng.normal(0, 3), 10 ** rng.uniform(-0.5, 0.5),
                         rng.choice([0.0, 0.01, 0.1, -0.5, 1.0])),
        "tiny": lambda: (rng.uniform(0.05, 0.95), 10 ** rng.uniform(-5, -3.5),
                         rng.choice([0.0, 1e-6, -1e-5, 1e-4])),
    }[kind]()
    y = level + slope * x + noise * rng.standard_t(3, N)
    out = rng.random(N) < rng.uniform(0, 0.15)
    y[out] += noise * rng.choice([-1, 1], out.sum()) * rng.uniform(3, 30, out.sum())
    return y.astype(np.float32)


batched_slope = jax.jit(jax.vmap(rc.huber_slope))


@pytest.fixture(scope="module")
def huber_cases():
    rng = np.random.default_rng(0)
    kinds = ["reward"] * 30 + ["unit"] * 10 + ["smoothed"] * 14 + ["tiny"] * 10
    ys = np.stack([noisy_series(rng, k) for k in kinds])
    fits = [sk_fit(y) for y in ys]
    return dict(
        kinds=np.array(kinds),
        ours=np.asarray(batched_slope(ys), np.float64),
        sk=np.array([f.coef_[0] for f in fits]),
        exact=np.array([exact_slope(y, f) for y, f in zip(ys, fits)]),
        se=np.array([f.scale_ for f in fits]) / SE_UNIT,
    )


# --------------------------------------------------------------------------------------------
# huber_slope: scikit-learn's HuberRegressor(epsilon=1.35), inside jit
# --------------------------------------------------------------------------------------------


def test_huber_slope_is_the_minimiser_of_sklearns_objective(huber_cases):
    """Relative error < 1e-3 against the exact minimiser of sklearn's objective on every series
    (observed: < 1e-4 except slopes ~1e-10 at float32 resolution). The 1e-4 standard-error
    allowance only matters for slopes that are zero within float32 resolution."""
    c = huber_cases
    err = np.abs(c["ours"] - c["exact"])
    assert np.all(err <= 1e-3 * np.abs(c["exact"]) + 1e-4 * c["se"]), np.max(err / c["se"])


def test_huber_slope_matches_sklearn_huber_regressor(huber_cases):
    """Against HuberRegressor(epsilon=1.35) as it is: relative error < 1e-3 wherever sklearn's
    own L-BFGS-B converged (its slope within 1e-4 of the exact minimiser; most series). Where it
    stopped early, on slopes small against the noise, sklearn itself is off by up to ~2e-3
    relative; there the tolerance adds 5e-3 standard errors of the slope (for the switch's
    rewards ~1e-7 per point, 1e-4 of eps_slope)."""
    c = huber_cases
    keep = c["kinds"] != "tiny"  # sklearn's absolute tolerances fail it on tiny variances
    ours, sk, exact, se = (c[k][keep] for k in ("ours", "sk", "exact", "se"))
    rel = np.abs(ours - sk) / np.abs(sk)
    converged = np.abs(sk - exact) <= 1e-4 * np.abs(exact)
    assert converged.mean() > 0.8
    assert rel[converged].max() < 1e-3
    assert np.all(np.abs(ours - sk) <= 1e-3 * np.abs(sk) + 5e-3 * se)


def test_huber_slope_signs_and_magnitudes_cover_the_switch_range(huber_cases):
    sk = huber_cases["sk"][huber_cases["kinds"] == "reward"]
    assert (sk < -5e-4).any() and (np.abs(sk) < 1e-4).any() and ((sk > 5e-4) & (sk < 2e-3)).any()


@pytest.mark.parametrize(
    "name, y",
    [
        ("constant", np.full(N, 0.3)),
        ("zeros", np.zeros(N)),
        ("large constant", np.full(N, 1e3)),
        ("exact line", 0.1 + 1e-3 * np.arange(N)),
        ("zero prefix then rise", np.r_[np.zeros(60), np.linspace(0.01, 0.3, 15)]),
        ("saturated at 1", np.minimum(1.0, 0.9 + 3e-3 * np.arange(N))),
        ("single spike", np.r_[np.zeros(40), [1.0], np.zeros(34)]),
        ("step", np.r_[np.full(37, 0.1), np.full(38, 0.7)]),
        ("huge outlier", 0.5 + 1e-3 * np.arange(N) + np.r_[np.zeros(74), [1e6]]),
        ("tiny variance", 0.7 + 1e-6 * np.random.default_rng(1).standard_normal(N)),
        ("float32 ulp noise", 0.5 + 6e-8 * np.random.default_rng(2).integers(-1, 2, N)),
    ],
)
def test_huber_slope_degenerate_series(name, y):
    """Finite everywhere; exact fits (constants, lines) are returned as such; partly exact series
    (zero rewards, saturation) match the exact minimiser to 1e-4 of the series' range per window."""
    y = np.asarray(y, np.float32)
    slope = float(jax.jit(rc.huber_slope)(y))
    assert np.isfinite(slope)
    if name in ("constant", "zeros", "large constant"):
        assert slope == 0.0
    elif name == "exact line":
        np.testing.assert_allclose(slope, 1e-3, rtol=1e-5)
    else:
        ref = exact_slope(y, sk_fit(y))
        assert abs(slope - ref) <= 1e-4 * np.ptp(y[np.abs(y) < 1e3]) / N + 1e-12


def test_huber_slope_jit_and_vmap():
    rng = np.random.default_rng(3)
    ys = np.stack([noisy_series(rng, "reward") for _ in range(8)])
    batched = batched_slope(ys)
    chex.assert_shape(batched, (8,))
    chex.assert_type(batched, jnp.float32)
    single = jax.jit(rc.huber_slope)
    chex.assert_trees_all_close(batched, jnp.stack([single(y) for y in ys]), rtol=1e-6)
    # epsilon may be traced too
    by_eps = jax.jit(jax.vmap(rc.huber_slope, in_axes=(None, 0)))(ys[0], jnp.array([1.35, 2.0]))
    for e, s in zip((1.35, 2.0), np.asarray(by_eps)):
        ref = HuberRegressor(epsilon=e).fit(X, ys[0].astype(np.float64)).coef_[0]
        np.testing.assert_allclose(s, ref, rtol=1e-3)


def test_rolling_mean_full_windows_only():
    h = np.random.default_rng(4).random((3, 94)).astype(np.float32)
    for window in (1, 20, 94):
        got = rc.rolling_mean(jnp.asarray(h), window)
        chex.assert_shape(got, (3, 94 - window + 1))
        np.testing.assert_allclose(got, sliding_window_view(h, window, axis=-1).mean(-1),
                                   rtol=1e-6)


# --------------------------------------------------------------------------------------------
# switches (CheckTransition)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("t_fixed, switch_step", [(5000, 5000), (4500, 5000), (5001, 6000)])
def test_fixed_switch_at_t_fixed(t_fixed, switch_step):
    cfg = rc.CurriculumConfig(switch="fixed")
    s = run_np(cfg, rc.CurriculumParams(t_fixed=t_fixed), chunks=12)
    assert first(s.phase == 1) == switch_step // CHUNK - 1
    assert s.t_switch[-1] == switch_step
    assert np.all(s.t_switch[s.phase == 0] == -1)


def test_base_reward_switch_at_exact_threshold_and_phase_is_final():
    below = np.nextafter(np.float32(0.5), np.float32(0))
    r = np.array([0.1, 0.3, below, 0.5, 0.2, 0.0, 0.0, 0.0], np.float32)
    s = run_np(rc.CurriculumConfig(switch="base_reward"), r_base=r)
    np.testing.assert_array_equal(s.phase, [0, 0, 0, 1, 1, 1, 1, 1])  # >= 0.5, and no way back
    assert s.t_switch[-1] == 4 * CHUNK


def test_actor_fit_needs_m_consecutive_chunks_and_resets():
    # 15 chunks below -50, one exactly at -50 (not below: resets), then below for good.
    loss = np.r_[np.full(15, -60.0), [-50.0], np.full(30, -70.0)]
    s = run_np(rc.CurriculumConfig(switch="actor_fit"), actor_loss=loss)
    fire = 16 + 20 - 1
    np.testing.assert_array_equal(s.streak[:fire + 1], np.r_[1:16, 0, 1:21])
    assert first(s.phase == 1) == fire and s.t_switch[-1] == (fire + 1) * CHUNK
    assert np.all(s.streak[fire:] == 20)  # frozen after the switch


def test_check_switch_is_pure_and_counts_this_chunk():
    cfg, params = rc.CurriculumConfig(switch="actor_fit"), rc.CurriculumParams()
    state = rc.init(cfg, params).replace(streak=jnp.int32(19))
    fires, streak = rc.check_switch(cfg, params, state, step=1000, r_base_mean=0.0,
                                    actor_fit_loss=-51.0)
    assert bool(fires) and int(streak) == 20 and int(state.streak) == 19
    fires, streak = rc.check_switch(cfg, params, state, step=1000, r_base_mean=0.0,
                                    actor_fit_loss=-49.0)
    assert not bool(fires) and int(streak) == 0


def convergence_oracle(means, r_base_init, eps_slope=1e-3, m=10, smooth=20, window=N,
                       factor=1.5):
    """Per-chunk streak of the convergence criterion, sklearn slopes, as the paper states it."""
    hist = smooth + window - 1
    streak, streaks, margin = 0, [], np.inf
    for k in range(len(means)):
        held = False
        if k + 1 >= hist:  # the history is full
            rm = sliding_window_view(means[k + 1 - hist:k + 1].astype(np.float64), smooth)
            slope = HuberRegressor(epsilon=1.35).fit(X[:window], rm.mean(-1)).coef_[0]
            margin = min(margin, abs(slope - eps_slope))
            held = slope < eps_slope and means[k] > factor * r_base_init
        streak = streak + 1 if held else 0
        streaks.append(streak)
        if streak >= m:
            break
    return np.array(streaks), margin


def plateau_stream(seed=0, jump_at=80, dip_at=159, chunks=260):
    """r_base plateau at 0.3, jump to 0.7 at ``jump_at`` (the rolling mean's slope then breaks
    the first streak), a collapsed chunk at ``dip_at`` (breaks the second one via the baseline
    guard); noise and spikes throughout."""
    rng = np.random.default_rng(seed)
    k = np.arange(chunks)
    means = np.where(k < jump_at, 0.3, 0.7) + 0.02 * rng.standard_normal(chunks)
    spikes = rng.random(chunks) < 0.05
    means[spikes] += rng.uniform(-0.3, 0.3, spikes.sum())
    means[dip_at] = 0.0
    return means.astype(np.float32)


def test_convergence_switch_matches_oracle_with_both_kinds_of_reset():
    means, r_init = plateau_stream(), 0.05
    expected, margin = convergence_oracle(means, r_init)
    fire = len(expected) - 1
    resets = [k for k in range(1, fire) if expected[k - 1] > 0 and expected[k] == 0]
    assert margin > 1e-6  # no chunk is borderline for a float32 slope
    assert len(resets) == 2
    assert means[resets[0]] > 1.5 * r_init and means[resets[1]] < 1.5 * r_init  # slope, guard

    s = run_np(rc.CurriculumConfig(), r_base=means, r_base_init=r_init)
    np.testing.assert_array_equal(s.streak[:fire + 1], expected)
    assert first(s.phase == 1) == fire
    assert s.t_switch[-1] == (fire + 1) * CHUNK


@pytest.mark.parametrize("smooth, window, m", [(20, 75, 10), (5, 10, 3)])
def test_convergence_never_before_history_is_full(smooth, window, m):
    """A flat r_base well above the baseline satisfies the criterion from the first chunk; the
    switch still waits for smooth + window - 1 chunks of history, then m chunks."""
    rng = np.random.default_rng(5)
    means = (0.5 + 0.01 * rng.standard_normal(150)).astype(np.float32)
    cfg = rc.CurriculumConfig(smooth_window=smooth, slope_window=window, m_slope=m)
    s = run_np(cfg, r_base=means, r_base_init=0.05)
    expected_fire = (smooth + window - 1) - 1 + (m - 1)
    assert first(s.phase == 1) == expected_fire
    # The chunk count the trainer's "never left phase 0" message names (1-based).
    assert cfg.earliest_convergence_chunk == expected_fire + 1
    assert np.all(s.streak[:smooth + window - 2] == 0)
    oracle, _ = convergence_oracle(means, 0.05, m=m, smooth=smooth, window=window)
    assert len(oracle) - 1 == expected_fire


def test_convergence_needs_improvement_over_random_policy():
    means = (0.5 + 0.01 * np.random.default_rng(6).standard_normal(150)).astype(np.float32)
    s = run_np(rc.CurriculumConfig(), r_base=means, r_base_init=0.4)  # 0.5 < 1.5 * 0.4
    assert np.all(s.phase == 0) and np.all(s.streak == 0) and np.all(s.w == 0)


# --------------------------------------------------------------------------------------------
# weight schedule: w_t = alpha(t - t_switch) * w_target in phase 1, else 0
# --------------------------------------------------------------------------------------------


def alpha_ref(schedule, dt, T):
    if dt < 0:
        return 0.0
    if schedule == "step" or T <= 0:
        return 1.0
    f = min(max(dt / T, 0.0), 1.0)
    return f if schedule == "linear" else 0.5 * (1 - np.cos(np.pi * f))


@pytest.mark.parametrize("schedule", rc.SCHEDULES)
@pytest.mark.parametrize("T", [10_000.0, 0.0, -5.0])
def test_anneal_factor(schedule, T):
    dts = np.array([-1000, -1, 0, 1, 2500, 5000, 9999, 10_000, 10_001, 1_000_000], np.float32)
    got = jax.vmap(lambda dt: rc.anneal_factor(schedule, dt, T))(dts)
    np.testing.assert_allclose(got, [alpha_ref(schedule, d, T) for d in dts], atol=1e-6)
    assert np.all(got[dts >= max(T, 0)] == 1.0)  # exactly 1 once annealed


@pytest.mark.parametrize("schedule", rc.SCHEDULES)
def test_w_follows_schedule_from_t_switch_to_w_target_and_stays(schedule):
    cfg = rc.CurriculumConfig(switch="fixed", schedule=schedule)
    params = rc.CurriculumParams(w_target=0.4, anneal_steps=10_000.0, t_fixed=5000.0)
    s = run_np(cfg, params, r_base=np.zeros(30))  # r_base irrelevant for a fixed switch
    steps = (np.arange(30) + 1) * CHUNK
    expected = [0.4 * alpha_ref(schedule, t - 5000, 10_000) if t >= 5000 else 0.0 for t in steps]
    np.testing.assert_allclose(s.w, expected, rtol=1e-6, atol=1e-7)
    assert np.all(s.w[steps >= 15_000] == np.float32(0.4))
    assert np.all(np.diff(s.phase) >= 0) and s.t_switch[-1] == 5000


def test_weight_at_any_step():
    cfg, params = rc.CurriculumConfig(), rc.CurriculumParams(w_target=0.5, anneal_steps=200_000)
    phase0 = rc.init(cfg, params)
    phase1 = phase0.replace(phase=jnp.int32(1), t_switch=jnp.int32(300_000))
    steps = jnp.array([0, 299_999, 300_000, 350_000, 500_000, 2_000_000])
    w0 = jax.vmap(lambda t: rc.weight(cfg, params, phase0, t))(steps)
    w1 = jax.vmap(lambda t: rc.weight(cfg, params, phase1, t))(steps)
    np.testing.assert_array_equal(w0, 0.0)
    np.testing.assert_allclose(w1, [0, 0, 0, 0.125, 0.5, 0.5], rtol=1e-6)


def test_mode_none_is_w_target_from_step_zero():
    cfg = rc.CurriculumConfig(mode="none", switch="base_reward")
    params = rc.CurriculumParams(w_target=0.25)
    state = rc.init(cfg, params)
    assert int(state.phase) == 1 and int(state.t_switch) == 0 and float(state.w) == 0.25
    assert float(rc.weight(cfg, params, state, 0)) == 0.25
    s = run_np(cfg, params, r_base=np.r_[np.zeros(5), np.ones(5)])
    assert np.all(s.w == np.float32(0.25)) and np.all(s.phase == 1) and np.all(s.t_switch == 0)
    assert s.count[-1] == 10  # metrics are still recorded
    ws = jax.vmap(lambda w: rc.init(cfg, rc.CurriculumParams(w_target=w)).w)(jnp.array([0.1, 0.9]))
    np.testing.assert_allclose(ws, [0.1, 0.9])


# --------------------------------------------------------------------------------------------
# vmap over runs, state layout, config
# --------------------------------------------------------------------------------------------


def test_vmap_over_params_equals_per_run():
    """One program for several runs: stack per-run params leaf-wise and vmap."""
    cfg = rc.CurriculumConfig()
    runs = [rc.CurriculumParams(w_target=0.25, eps_slope=1e-3, anneal_steps=20_000.0),
            rc.CurriculumParams(w_target=0.75, eps_slope=3e-3, anneal_steps=20_000.0)]
    params = jax.tree.map(lambda *leaves: jnp.asarray(leaves, jnp.float32), *runs)
    streams = np.stack([plateau_stream(), plateau_stream(seed=1, jump_at=120, dip_at=30)])
    inits = np.array([0.05, 0.1], np.float32)
    zeros = np.zeros_like(streams)
    batched = jax.vmap(run, in_axes=(None, 0, 0, 0, 0))(
        cfg, params, jnp.asarray(streams), jnp.asarray(zeros), jnp.asarray(inits))
    for i, one in enumerate(runs):
        chex.assert_trees_all_close(
            jax.tree.map(lambda b, i=i: b[i], batched),
            run(cfg, one, jnp.asarray(streams[i]), jnp.asarray(zeros[i]), jnp.float32(inits[i])))
    switched = np.asarray(batched.t_switch[:, -1])
    assert np.all(switched > 0) and switched[0] != switched[1]
    np.testing.assert_allclose(batched.w[:, -1], [0.25, 0.75])


def test_init_layout():
    cfg = rc.CurriculumConfig()
    state = rc.set_baseline(rc.init(cfg, rc.CurriculumParams()), 0.07)
    assert cfg.history_len == 94
    chex.assert_shape(state.history, (94,))
    for leaf, dtype in [(state.phase, jnp.int32), (state.t_switch, jnp.int32),
                        (state.count, jnp.int32), (state.streak, jnp.int32),
                        (state.w, jnp.float32), (state.history, jnp.float32),
                        (state.r_base_init, jnp.float32)]:
        chex.assert_type(leaf, dtype)
    assert int(state.phase) == 0 and int(state.t_switch) == -1 and float(state.w) == 0.0
    np.testing.assert_allclose(state.r_base_init, 0.07)


def test_history_is_a_shifted_window_most_recent_last():
    r = np.arange(1, 101, dtype=np.float32)
    s = run_np(rc.CurriculumConfig(switch="base_reward"), rc.CurriculumParams(gamma_rbase=1e9),
               r_base=r)
    np.testing.assert_array_equal(s.history[4], np.r_[np.zeros(89), r[:5]])
    np.testing.assert_array_equal(s.history[-1], r[-94:])
    np.testing.assert_array_equal(s.count, np.arange(1, 101))


def test_config_is_hashable_and_static():
    assert hash(rc.CurriculumConfig()) == hash(rc.CurriculumConfig())
    with pytest.raises(AttributeError):
        rc.CurriculumConfig().mode = "none"


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(mode="foo"), "mode='foo' is not allowed; choose one of: rc, none"),
        (dict(switch="foo"), "switch='foo' is not allowed; choose one of: fixed, actor_fit, "
                             "base_reward, convergence"),
        (dict(schedule="exp"),
         "schedule='exp' is not allowed; choose one of: step, linear, cosine"),
        (dict(smooth_window=0), "smooth_window=0 is not allowed; choose an integer >= 1"),
        (dict(smooth_window=2.5), "smooth_window=2.5 is not allowed; choose an integer >= 1"),
        (dict(slope_window=2), "slope_window=2 is not allowed; choose an integer >= 3"),
        (dict(m_fit=True), "m_fit=True is not allowed; choose an integer >= 1"),
        (dict(m_slope=-1), "m_slope=-1 is not allowed; choose an integer >= 1"),
        (dict(huber_epsilon=0.5), "huber_epsilon=0.5 is not allowed; choose a number >= 1.0"),
    ],
)
def test_config_validation(kwargs, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        rc.CurriculumConfig(**kwargs)


def test_anneal_factor_rejects_unknown_schedule():
    with pytest.raises(ValueError, match="^schedule='exp' is not allowed"):
        rc.anneal_factor("exp", 0.0, 1.0)


def test_a_run_whose_rc_leaf_is_0_follows_mode_none_step_for_step():
    """``curriculum=[rc,none]`` runs the baseline in the "rc" program with ``rc = 0``."""
    params = rc.CurriculumParams(w_target=0.3, t_fixed=0.0, rc=0.0)
    joint, none = rc.CurriculumConfig(switch="fixed"), rc.CurriculumConfig(mode="none")
    a, b = rc.init(joint, params), rc.init(none, params)
    chex.assert_trees_all_equal(a, b)
    for chunk, r in enumerate(np.random.default_rng(0).normal(size=6), start=1):
        a = rc.update(joint, params, a, step=1000 * chunk, r_base_mean=r, actor_fit_loss=0.0)
        b = rc.update(none, params, b, step=1000 * chunk, r_base_mean=r, actor_fit_loss=0.0)
        chex.assert_trees_all_equal(a, b)
        assert float(rc.weight(joint, params, a, 1000 * chunk)) == pytest.approx(0.3)
    # The same config with rc = 1 switches at once (t_fixed 0) and anneals from 0.
    on = rc.update(joint, params.replace(rc=1.0), rc.init(joint, params.replace(rc=1.0)),
                   step=1000, r_base_mean=0.0, actor_fit_loss=0.0)
    assert int(on.phase) == 1 and int(on.t_switch) == 1000 and float(on.w) == 0.0
