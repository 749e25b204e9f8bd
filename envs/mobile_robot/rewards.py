"""MobileRobot reward terms (paper appendix "Mobile Robot", SPEC section 5).

* ``r_g = 10`` when the goal is reached, else 0 (outcome, kept outside the
  curriculum by default);
* ``r_p = (p(s') - p(s)) / (v_max dt)``: progress along the reference path
  (potential-based shaping; in ``[-1, 1]`` while the nearest path point moves
  no faster than the robot, larger when it jumps, e.g. across a corner's
  bisector; not clipped, so that it stays exactly potential-based);
* ``r_v = 1 - 2 l(v - v_ref) / max(l(-v_ref), l(v_max - v_ref))`` with the
  piecewise quadratic ``l(x) = kappa x^2`` for ``x > 0``, ``(1 - kappa) x^2``
  otherwise (``kappa = 0.942, v_ref = 1.2, v_max = 1.5``): 1 at ``v_ref``,
  -1 at ``v_max``, -0.970 at standstill; in ``[-1, 1]`` for ``v in [0, v_max]``
  and down to -2.95 when reversing at the -0.5 m/s limit (the paper's formula,
  not clipped);
* ``r_a = 1 - sum_i |a_i|`` in ``[-1, 1]``;
* ``r_x = clip(1 - 2 |d_track| / d_max, -1, 1)``, ``d_max = 5`` m (SPEC's
  form; the paper prints ``clip(|d| / d_max)``, whose sign contradicts its
  own figure);
* ``r_base = 0.02 r_p`` and ``r_aux = 0.5 (r_v + r_a + r_x)``; the ablation's
  alternative puts the outcome into the base: ``r_base = r_g + 0.02 r_p``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs.mobile_robot.dynamics import DT, V_MAX

GOAL_REWARD = 10.0
KAPPA = 0.942
V_REF = 1.2
D_TRACK_MAX = 5.0
PROGRESS_WEIGHT = 0.02
AUX_WEIGHT = 0.5
FORMULATIONS = ("outcome_outside", "outcome_in_base")
TERMS = ("r_g", "r_p", "r_v", "r_a", "r_x")  # combine's arguments, in its order


def l2_kappa(x: jax.Array, kappa: float = KAPPA) -> jax.Array:
    """The piecewise quadratic ``kappa x^2`` (x > 0) / ``(1 - kappa) x^2``."""
    return jnp.where(x > 0, kappa, 1.0 - kappa) * x * x


def _l2_kappa_py(x: float, kappa: float) -> float:
    return (kappa if x > 0 else 1.0 - kappa) * x * x


def r_velocity(v: jax.Array, v_ref: float = V_REF, v_max: float = V_MAX,
               kappa: float = KAPPA) -> jax.Array:
    scale = max(_l2_kappa_py(-v_ref, kappa), _l2_kappa_py(v_max - v_ref, kappa))
    return 1.0 - 2.0 * l2_kappa(v - v_ref, kappa) / scale


def r_action(action: jax.Array) -> jax.Array:
    return 1.0 - jnp.sum(jnp.abs(jnp.clip(action, -1.0, 1.0)), axis=-1)


def r_track(d_track: jax.Array, d_max: float = D_TRACK_MAX) -> jax.Array:
    return jnp.clip(1.0 - 2.0 * jnp.abs(d_track) / d_max, -1.0, 1.0)


def r_progress(progress_before: jax.Array, progress_after: jax.Array, v_max: float = V_MAX,
               dt: float = DT) -> jax.Array:
    return (progress_after - progress_before) / (v_max * dt)


def r_goal(success: jax.Array) -> jax.Array:
    return GOAL_REWARD * success.astype(jnp.float32)


def combine(r_g, r_p, r_v, r_a, r_x, formulation: str = "outcome_outside"):
    """``(r_base, r_aux, r_outcome)`` of one transition."""
    r_aux = AUX_WEIGHT * (r_v + r_a + r_x)
    if formulation == "outcome_outside":
        return PROGRESS_WEIGHT * r_p, r_aux, r_g
    if formulation == "outcome_in_base":
        return r_g + PROGRESS_WEIGHT * r_p, r_aux, jnp.zeros_like(r_g)
    raise ValueError(f"reward_formulation={formulation!r}; allowed: {', '.join(FORMULATIONS)}")
