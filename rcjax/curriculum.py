"""Two-stage reward curriculum: phase switch and weight schedule.

Paper, Section "Reward Curriculum Framework" (Algorithm 1, eq. for ``w_t``) and
Section "Phase Switch Mechanisms"; SPEC section 1. Phase 0 trains on ``r_base``
alone (``w = 0``); once ``CheckTransition`` fires at step ``t_switch`` the weight
anneals to ``w_target``: ``w_t = alpha(t - t_switch) * w_target``.

Everything here is a pure function over an explicit :class:`CurriculumState`,
jittable and vmappable over :class:`CurriculumParams` / state (one entry per run).
:class:`CurriculumConfig` is static: it selects code paths and array shapes.
Metrics arrive once per chunk of 1000 env steps; windows and streaks count chunks.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

MODES = ("rc", "none")
SWITCHES = ("fixed", "actor_fit", "base_reward", "convergence")
SCHEDULES = ("step", "linear", "cosine")


def _choose(key: str, value, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{key}={value!r} is not allowed; choose one of: {', '.join(allowed)}")


def _at_least(key: str, value, low, kind=numbers.Integral) -> None:
    if isinstance(value, bool) or not isinstance(value, kind) or value < low:
        what = "an integer" if kind is numbers.Integral else "a number"
        raise ValueError(f"{key}={value!r} is not allowed; choose {what} >= {low}")



def reward(r_base, r_aux, r_outcome, w):
    """``r_w = r_outcome + (1 - w) r_base + w r_aux`` (paper eq. for ``r_w``).

    ``r_outcome`` is MobileRobot's goal reward, kept outside the curriculum.
    """
    return r_outcome + (1.0 - w) * r_base + w * r_aux

@dataclass(frozen=True)
class CurriculumConfig:
    """Static curriculum settings (hashable, usable as a jit static argument)."""

    mode: str = "rc"  # "rc" (two-stage) | "none" (baseline: w = w_target from step 0)
    switch: str = "convergence"  # "fixed" | "actor_fit" | "base_reward" | "convergence"
    schedule: str = "linear"  # "step" | "linear" | "cosine"
    smooth_window: int = 20  # rolling-mean window (chunks) for the convergence switch
    slope_window: int = 75  # Huber regression window (points of the rolling mean)
    m_fit: int = 20  # consecutive chunks for actor_fit
    m_slope: int = 10  # consecutive chunks for convergence
    huber_epsilon: float = 1.35

    def __post_init__(self):
        _choose("mode", self.mode, MODES)
        _choose("switch", self.switch, SWITCHES)
        _choose("schedule", self.schedule, SCHEDULES)
        _at_least("smooth_window", self.smooth_window, 1)
        _at_least("slope_window", self.slope_window, 3)  # a line plus a scale needs 3 points
        _at_least("m_fit", self.m_fit, 1)
        _at_least("m_slope", self.m_slope, 1)
        _at_least("huber_epsilon", self.huber_epsilon, 1.0, kind=numbers.Real)  # as sklearn

    @property
    def history_len(self) -> int:
        """Chunks needed so that every rolling-mean point in the slope window is a full mean."""
        return self.smooth_window + self.slope_window - 1

    @property
    def earliest_convergence_chunk(self) -> int:
        """The first chunk at which the convergence switch can fire (:func:`check_switch`)."""
        return self.history_len + self.m_slope - 1


@struct.dataclass
class CurriculumParams:
    """Per-run hyper-parameters (float32 scalars). For several runs in one program, stack runs
    leaf-wise, ``jax.tree.map(lambda *v: jnp.asarray(v, jnp.float32), *runs)``, and vmap."""

    w_target: float = 0.5
    anneal_steps: float = 200_000.0  # T_ann in env steps
    t_fixed: float = 500_000.0  # fixed switch step
    gamma_fit: float = -50.0  # actor_fit threshold
    gamma_rbase: float = 0.5  # base_reward threshold
    eps_slope: float = 0.001  # convergence slope threshold (reward per history point)
    baseline_factor: float = 1.5  # convergence: mean r_base > 1.5 x random-policy baseline
    # Under mode "rc", 1 runs the curriculum and 0 the baseline (w = w_target from step 0),
    # so that ``curriculum=[rc,none]`` trains both in one vmapped program. Set from the
    # ``curriculum`` key, not a key of its own; mode "none" is the baseline whatever it holds.
    rc: float = 1.0


@struct.dataclass
class CurriculumState:
    """What the curriculum carries between chunks inside the jitted train state."""

    phase: jax.Array  # int32 scalar, 0 or 1
    t_switch: jax.Array  # int32 scalar, env step at which phase 1 began; -1 before
    w: jax.Array  # float32 scalar, current weight
    history: jax.Array  # float32 [history_len]: per-chunk mean r_base, most recent LAST
    count: jax.Array  # int32: chunks recorded so far
    streak: jax.Array  # int32: consecutive chunks the switch criterion held
    r_base_init: jax.Array  # float32: mean r_base of the uniform-random prefill (baseline)


def _f32(x) -> jax.Array:
    return jnp.asarray(x, jnp.float32)


def is_baseline(cfg: CurriculumConfig, params: CurriculumParams) -> jax.Array | bool:
    """Whether this run is the baseline: mode "none" (static), or ``params.rc == 0``."""
    return True if cfg.mode == "none" else _f32(params.rc) < 0.5


def init(cfg: CurriculumConfig, params: CurriculumParams) -> CurriculumState:
    """Phase 0 with ``w = 0``; the baseline starts in phase 1 at ``w_target`` (t_switch 0)."""
    none = is_baseline(cfg, params)
    w_target = _f32(params.w_target)
    return CurriculumState(
        phase=jnp.where(none, 1, 0).astype(jnp.int32),
        t_switch=jnp.where(none, 0, -1).astype(jnp.int32),
        w=jnp.where(none, w_target, jnp.zeros_like(w_target)),
        history=jnp.zeros(cfg.history_len, jnp.float32),
        count=jnp.int32(0),
        streak=jnp.int32(0),
        r_base_init=jnp.float32(0.0),
    )


def set_baseline(state: CurriculumState, r_base_init) -> CurriculumState:
    """Record the random-policy mean ``r_base`` (paper: first 10k steps), the convergence guard."""
    return state.replace(r_base_init=_f32(r_base_init))


def anneal_factor(schedule: str, dt, anneal_steps) -> jax.Array:
    """``alpha(dt)`` of Section "Transition Dynamics and Annealing": 0 -> 1 over ``anneal_steps``.

    0 for ``dt < 0``; "step" is 1 from ``dt = 0``; "linear" ``clip(dt/T, 0, 1)``; "cosine"
    ``(1 - cos(pi clip(dt/T, 0, 1))) / 2``. ``anneal_steps <= 0`` behaves as "step".
    """
    _choose("schedule", schedule, SCHEDULES)
    dt, T = _f32(dt), _f32(anneal_steps)
    frac = jnp.where(T > 0, jnp.clip(dt / jnp.where(T > 0, T, 1.0), 0.0, 1.0), 1.0)
    if schedule == "step":
        alpha = jnp.ones_like(frac)
    elif schedule == "linear":
        alpha = frac
    else:
        alpha = 0.5 * (1.0 - jnp.cos(jnp.pi * frac))
    # frac == 1 gives exactly 1, so w lands on w_target exactly and stays there.
    alpha = jnp.where(frac >= 1.0, 1.0, alpha)
    return jnp.where(dt >= 0, alpha, 0.0)


def weight(cfg: CurriculumConfig, params: CurriculumParams, state: CurriculumState, step):
    """Paper eq. for ``w_t``: 0 in phase 0, ``alpha(step - t_switch) * w_target`` in phase 1."""
    w_target = _f32(params.w_target)
    if cfg.mode == "none":
        return w_target
    dt = jnp.asarray(step, jnp.int32) - state.t_switch
    alpha = anneal_factor(cfg.schedule, dt, params.anneal_steps)
    w = jnp.where(state.phase == 1, alpha * w_target, 0.0)
    return jnp.where(is_baseline(cfg, params), w_target, w)


def rolling_mean(history: jax.Array, window: int) -> jax.Array:
    """Trailing means over the last axis, full windows only: ``len - window + 1`` points."""
    n = history.shape[-1]
    idx = np.arange(n - window + 1)[:, None] + np.arange(window)[None, :]
    return jnp.mean(history[..., idx], axis=-1)


_SIGMA_FLOOR = 1e-6  # smallest sigma, in units of the residuals' robust scale


def huber_slope(y: jax.Array, epsilon: float = 1.35, alpha: float = 1e-4) -> jax.Array:
    """Slope of scikit-learn's ``HuberRegressor(epsilon, alpha)`` on ``x = 0, 1, ..., n-1``.

    Same objective as sklearn's ``_huber_loss_and_gradient`` (Huber & Ronchetti's concomitant
    scale; paper Section "Phase Switch Mechanisms" cites it): minimise over (coef, intercept,
    sigma > 0)
        n sigma + sum_inliers r^2 / sigma + sum_outliers (2 eps |r| - sigma eps^2) + alpha coef^2,
    where ``|r| > eps sigma`` marks an outlier. That is ``sum sigma (1 + h(r / sigma))`` with
    ``h`` the Huber function: jointly convex, so any exact minimiser matches sklearn's.

    float32 needs conditioning, so the fit runs on standardised data: y minus its median and a
    robust starting line (resistant line), divided by the residuals' robust scale; x centred and
    scaled. The objective is homogeneous of degree 1 in (y, coef, intercept, sigma) except the
    penalty, which is carried over exactly, so the slope maps back affinely. Then 16 iterations of
    (1) exact minimisation over sigma (try each inlier count) and (2) a damped Newton step in all
    three parameters with a line search that brackets the root of the directional derivative
    (derivatives, not loss values, are precise in float32). About 12 iterations suffice on noisy,
    outlier-ridden, step-shaped and partly exact (zero-reward, saturated) series. A series on an
    exact line (constant included) returns that line's slope.
    """
    y = _f32(y)
    n = y.shape[-1]
    if y.ndim != 1 or n < 3:
        raise ValueError(f"huber_slope needs one series of >= 3 points (vmap batches): {y.shape}")
    x = jnp.arange(n, dtype=jnp.float32)
    sx = float(np.std(np.arange(n)))
    xs = (x - (n - 1) / 2) / sx  # mean 0, std 1
    eps, floor = epsilon, _SIGMA_FLOOR

    # Robust starting line (Tukey's resistant line through the medians of the outer thirds).
    # Subtracting the median first keeps the float32 residuals accurate for tiny variances.
    y = y - jnp.median(y)
    third = max(1, n // 3)
    b = (jnp.median(y[n - third :]) - jnp.median(y[:third])) / (n - third)
    res = y - b * (x - (n - 1) / 2)
    res = res - jnp.median(res)
    # Scale of the residuals off the line (exact zeros are fitted for any sigma).
    ares = jnp.abs(res)
    s = 1.4826 * jnp.nanmedian(jnp.where(ares > 0, ares, jnp.nan))
    exact = jnp.isnan(s)  # every point on the starting line
    s = jnp.where(exact, 1.0, s)
    z = res / s

    # Derivatives of sklearn's objective in standardised units (divided by s): per point
    # sigma h(r / sigma) with h(u) = u^2 (inlier) or 2 eps |u| - eps^2, plus the penalty
    # alpha (b + s c / sx)^2 / s = const + 2 alpha b c / sx + alpha s c^2 / sx^2.
    def parts(p):
        r = z - p[0] * xs - p[1]
        u = r / p[2]
        return u, jnp.abs(r) <= eps * p[2]

    def grad(p):
        u, inlier = parts(p)
        dh = jnp.where(inlier, 2 * u, 2 * eps * jnp.sign(u))  # h'(u)
        return jnp.stack([
            -jnp.dot(dh, xs) + 2 * alpha * (b + s * p[0] / sx) / sx,
            -jnp.sum(dh),
            jnp.sum(jnp.where(inlier, 1 - u * u, 1 - eps**2)),  # d/dsigma: 1 + h(u) - u h'(u)
        ])

    def hess(p):  # outliers are linear in (c, i, sigma); each inlier adds 2/sigma w w^T
        u, inlier = parts(p)
        w = jnp.stack([xs, jnp.ones_like(xs), u], axis=1) * inlier[:, None]
        return 2 / p[2] * (w.T @ w) + jnp.diag(jnp.array([2 * alpha * s / sx**2, 0.0, 0.0]))

    k = jnp.arange(1, n + 1)
    denom = n - (n - k) * eps**2
    fracs = 0.5 ** jnp.arange(19, -1, -1, dtype=jnp.float32)  # ascending, 2^-19 .. 1

    def best_sigma(p):
        # Convex in sigma: with the k smallest |r| inliers the stationary point is
        # sqrt(sum_k r^2 / (n - (n - k) eps^2)); the best feasible candidate is the minimiser.
        a = jnp.sort(jnp.abs(z - p[0] * xs - p[1]))
        cand = jnp.sqrt(jnp.cumsum(a * a) / jnp.where(denom > 0, denom, 1.0))
        cand = jnp.maximum(jnp.where(denom > 0, cand, floor), floor)
        # Compare loss minus its sigma-free part sum 2 eps |r|: a huge outlier would otherwise
        # swamp the float32 differences between candidates.
        def rel_loss(sg):
            inlier = a <= eps * sg
            return n * sg + jnp.sum(jnp.where(inlier, a * a / sg - 2 * eps * a, -sg * eps**2))

        return p.at[2].set(cand[jnp.argmin(jax.vmap(rel_loss)(cand))])

    def newton(_, p):
        p = best_sigma(p)
        h = hess(p)
        d = -jnp.linalg.solve(h + (1e-6 * jnp.trace(h) + 1e-12) * jnp.eye(3), grad(p))
        # Longest step keeping sigma >= floor, then bracket phi'(t) = grad(p + t d) . d = 0.
        tmax = jnp.where(d[2] < 0, jnp.clip((p[2] - floor) / -d[2], 0.0, 16.0), 16.0)
        t = jnp.concatenate([jnp.zeros(1), tmax * fracs])
        dphi = jax.vmap(lambda ti: jnp.dot(grad(p + ti * d), d))(t)
        up = dphi > 0
        j = jnp.clip(jnp.argmax(up), 1, t.shape[0] - 1)
        gap = dphi[j] - dphi[j - 1]
        frac = jnp.clip(-dphi[j - 1] / jnp.where(gap > 0, gap, 1.0), 0.0, 1.0)
        ts = t[j - 1] + (t[j] - t[j - 1]) * frac  # secant inside the bracket
        ts = jnp.where(up.any(), jnp.where(up[0], 0.0, ts), tmax)
        return p + ts * d

    p = jax.lax.fori_loop(0, 16, newton, jnp.array([0.0, 0.0, 1.0], jnp.float32))
    return jnp.where(exact, b, b + s * p[0] / sx)


def _push(history: jax.Array, value) -> jax.Array:
    return jnp.concatenate([history[1:], _f32(value)[None]])


def check_switch(cfg, params, state, *, step, r_base_mean, actor_fit_loss):
    """``CheckTransition`` (Section "Phase Switch Mechanisms") for the chunk ending at ``step``.

    Takes the state *before* this chunk is recorded (same arguments as :func:`update`) and
    returns ``(fires, new_streak)``; ``new_streak`` counts consecutive chunks, this one included,
    on which the criterion held (0 when it does not).

    * fixed: ``step >= t_fixed`` (so at the first chunk end at or after ``t_fixed``).
    * actor_fit: ``actor_fit_loss < gamma_fit`` on ``m_fit`` consecutive chunks.
    * base_reward: this chunk's mean ``r_base >= gamma_rbase``.
    * convergence: slope of :func:`huber_slope` over the ``slope_window`` points of the
      ``smooth_window``-chunk rolling mean of per-chunk means ``< eps_slope`` and this chunk's
      mean ``> baseline_factor * r_base_init``, on ``m_slope`` consecutive chunks. Chunks before
      the history is full (``count < smooth_window + slope_window - 1``, i.e. some rolling-mean
      point would average fewer than ``smooth_window`` chunks) count as "criterion false", so
      it fires after ``smooth_window + slope_window + m_slope - 2`` chunks at the earliest
      (103 by default). ``r_base_init`` is used as the paper states it, also when negative.
    """
    r = _f32(r_base_mean)
    if cfg.switch == "fixed":
        held, m = jnp.asarray(step, jnp.float32) >= _f32(params.t_fixed), 1
    elif cfg.switch == "actor_fit":
        held, m = _f32(actor_fit_loss) < _f32(params.gamma_fit), cfg.m_fit
    elif cfg.switch == "base_reward":
        held, m = r >= _f32(params.gamma_rbase), 1
    else:
        history = _push(state.history, r)
        slope = huber_slope(rolling_mean(history, cfg.smooth_window), cfg.huber_epsilon)
        full = state.count + 1 >= cfg.history_len
        above = r > _f32(params.baseline_factor) * state.r_base_init
        held, m = full & (slope < _f32(params.eps_slope)) & above, cfg.m_slope
    new_streak = jnp.where(held, state.streak + 1, 0).astype(jnp.int32)
    return new_streak >= m, new_streak


def update(cfg, params, state, *, step, r_base_mean, actor_fit_loss,
           can_switch: bool = True) -> CurriculumState:
    """Record one chunk and advance the curriculum (Algorithm 1, lines 10-19).

    Call once per chunk after its env and gradient steps, with ``step`` = env steps so far,
    ``r_base_mean`` = the chunk's mean ``r_base`` and ``actor_fit_loss`` = its mean actor loss
    without entropy. In phase 0 (mode "rc") a firing switch sets ``phase = 1`` and
    ``t_switch = step``; phase 1 is never left. ``w`` is then :func:`weight` at ``step``.
    ``can_switch=False`` (the random prefill, before any learning) records the chunk
    but never switches: a random policy's ``r_base`` above ``gamma_rbase``, or
    ``t_fixed`` within the prefill, must not end phase 0 before it began.
    """
    step = jnp.asarray(step, jnp.int32)
    recorded = state.replace(history=_push(state.history, r_base_mean), count=state.count + 1)
    baseline = recorded.replace(w=_f32(params.w_target))
    if cfg.mode == "none":
        return baseline
    if can_switch:
        fires, streak = check_switch(
            cfg, params, state, step=step, r_base_mean=r_base_mean,
            actor_fit_loss=actor_fit_loss)
    else:  # not even traced: the prefill program skips the Huber fit
        fires, streak = jnp.zeros((), bool), jnp.zeros((), jnp.int32)
    phase0 = state.phase == 0
    now = phase0 & fires
    new = recorded.replace(
        phase=jnp.where(now, 1, state.phase).astype(jnp.int32),
        t_switch=jnp.where(now, step, state.t_switch).astype(jnp.int32),
        streak=jnp.where(phase0, streak, state.streak),  # frozen once switched (for logging)
    )
    new = new.replace(w=weight(cfg, params, new, step))
    none = is_baseline(cfg, params)
    return jax.tree.map(lambda b, c: jnp.where(none, b, c), baseline, new)
