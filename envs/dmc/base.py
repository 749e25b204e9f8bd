"""Generic MJX port of a dm_control suite task (SPEC section 4).

A task is a small subclass of :class:`DMCEnv` that names its dm_control
``domain``/``task`` and mirrors three methods of the dm_control ``Task``:

* ``initialize_episode(key, physics) -> (physics, task_params)``: the
  initial-state distribution (``Task.initialize_episode``), drawn with JAX
  randomness on an ``mjx.Data`` that has just been reset to ``qpos0``
  (``mj_resetData``). Helpers: :meth:`DMCEnv.randomize_limited_and_rotational_joints`
  (``dm_control.suite.utils.randomizers``) and :meth:`DMCEnv.sample_until_no_contact`
  (the ``while penetrating:`` loops of finger and ball_in_cup). dm_control's
  ``Physics.reset()`` also runs ``mj_forward`` at ``qpos0`` before
  ``initialize_episode``; a task whose initialisation reads derived
  quantities (cheetah's settling) does that itself.
* ``get_observation(data) -> dict``: the observation ``OrderedDict`` of
  dm_control, entry by entry in the same key order; :meth:`DMCEnv.observe`
  flattens and concatenates it (float32).
* ``get_reward(data) -> scalar``: the dm_control task reward ``r_base``, built
  from :func:`tolerance`.
* Optionally ``edit_model`` (see below) and, for tasks with per-episode
  parameters, ``task_param_sources``: where dm_control keeps them in the
  model (read by ``physics="mujoco"`` and for comparisons).

What the base class does, as ``dm_control.rl.control.Environment`` does:

* The model comes from ``dm_control.suite.<domain>.get_model_and_assets()``
  (no copied XML), compiled to ``mujoco.MjModel``; :meth:`DMCEnv.edit_model`
  may change the compiled model before ``mjx.put_model`` (default
  implementation ``impl="jax"``). Solver settings are dm_control's
  (``physics="faithful"``, the default) or capped (``physics="fast"``, see
  :data:`PHYSICS`).
* ``control_timestep`` (dm_control's ``_CONTROL_TIMESTEP``, or ``None`` when
  the task uses the default of one physics step per control step) gives
  ``n_sub_steps``; ``time_limit`` gives ``episode_length`` (1000 for every
  suite task), after which the episode is truncated (never terminated).
* Reset: ``mj_resetData`` (``mjx.make_data``), ``initialize_episode``, then
  ``physics.after_reset()`` = ``mj_forward`` with actuation disabled (as far
  as anything reads it: :meth:`DMCEnv.after_reset`); the first observation
  is computed on that state.
* Step: the action is clipped to ``actuator_ctrlrange`` (what MuJoCo applies
  for ``ctrllimited`` actuators), written to ``ctrl``, and ``n_sub_steps``
  ``mjx.step`` run under ``lax.scan``. dm_control's default "legacy step"
  ends with ``mj_step1``, so position- and velocity-dependent quantities
  (``xpos``, ``xmat``, velocity sensors, ...) describe the *new* ``qpos``/
  ``qvel``; :func:`step1` does the same for everything the observation and
  reward read (``mjx.step`` alone leaves them one substep behind).
  ``r_base`` and the observation are read on that state;
  ``r_aux = -sum_i |a_i|`` (``envs.core.action_effort``) on the applied,
  clipped action.

Variants of one task (walker run/walk, reacher easy/hard, finger turn
easy/hard) are subclasses that only set constants; they differ only in
:meth:`DMCEnv.variant_params` (the MJX model and ``variant_attrs``), so
:meth:`DMCEnv.with_variant_params` lets one compiled function serve them all.

``EnvState.data`` is a :class:`DMCData`: the ``mjx.Data`` plus a dict of
per-episode task parameters (keys and shapes fixed per task and declared in
``task_param_shapes``, ``{}`` when the task has none; e.g. a target position
that dm_control writes into the model).
"""

from __future__ import annotations

import copy
import importlib
from collections import OrderedDict
from collections.abc import Callable
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from envs import core
from envs.dmc import line_search as line_search_loop
from envs.dmc import native_host

__all__ = ["AUX_FORMULATIONS", "DMCData", "DMCEnv", "LINE_SEARCH", "PHYSICS", "tolerance",
           "step1"]

# Solver settings (``physics=``), caps on dm_control's values. "faithful" keeps
# dm_control's XML (Newton, 100-200 iterations, 50 line-search iterations,
# tolerances 1e-8 / 0.01); "fast" caps the line search at 6 iterations
# (Newton still stops at its tolerance). Its effect on speed, dynamics and
# returns is measured in docs/dmc.md (experiments/diagnostics/compare_physics.py):
# capping Newton's iterations to 4 instead changes walker's trajectories,
# the line search at 6 does not.
PHYSICS = {
    "faithful": {},
    "fast": {"ls_iterations": 6},
}
# How the line search loops (envs/dmc/line_search.py; both run the same
# iterates). Under vmap MJX's own scan computes all 50 iterations of a
# faithful search, converged or not, where a search mostly converges within a
# few: the early exit stops there. With the cap at 6 the scan costs as little
# (docs/dmc.md, "Solver settings", has the measurements).
LINE_SEARCH = {
    "faithful": "early_exit",
    "fast": "scan",
}


# The action term r_aux (docs/dmc.md, "The action term"): the appendix's
# printed form, and the form in [0, 1] that the paper's table implies.
AUX_FORMULATIONS = {
    "printed": core.action_effort,  # -sum_i |a_i|
    "normalized": lambda a: 1.0 - jnp.mean(jnp.abs(a), axis=-1),  # 1 - (1/d) sum_i |a_i|
}


# --------------------------------------------------------------------------
# dm_control.utils.rewards, in jnp
# --------------------------------------------------------------------------

_DEFAULT_VALUE_AT_MARGIN = 0.1


def _sigmoids(x: jax.Array, value_at_1: float, sigmoid: str) -> jax.Array:
    """``dm_control.utils.rewards._sigmoids``: 1 at ``x == 0``, ``value_at_1`` at 1."""
    if sigmoid in ("cosine", "linear", "quadratic"):
        if not 0 <= value_at_1 < 1:
            raise ValueError(f"`value_at_1` must be in [0, 1), got {value_at_1}.")
    elif not 0 < value_at_1 < 1:
        raise ValueError(f"`value_at_1` must be strictly between 0 and 1, got {value_at_1}.")

    if sigmoid == "gaussian":
        scale = np.sqrt(-2 * np.log(value_at_1))
        return jnp.exp(-0.5 * (x * scale) ** 2)
    if sigmoid == "hyperbolic":
        scale = np.arccosh(1 / value_at_1)
        return 1 / jnp.cosh(x * scale)
    if sigmoid == "long_tail":
        scale = np.sqrt(1 / value_at_1 - 1)
        return 1 / ((x * scale) ** 2 + 1)
    if sigmoid == "reciprocal":
        scale = 1 / value_at_1 - 1
        return 1 / (jnp.abs(x) * scale + 1)
    if sigmoid == "cosine":
        scale = np.arccos(2 * value_at_1 - 1) / np.pi
        scaled_x = x * scale
        return jnp.where(jnp.abs(scaled_x) < 1, (1 + jnp.cos(np.pi * scaled_x)) / 2, 0.0)
    if sigmoid == "linear":
        scale = 1 - value_at_1
        scaled_x = x * scale
        return jnp.where(jnp.abs(scaled_x) < 1, 1 - scaled_x, 0.0)
    if sigmoid == "quadratic":
        scale = np.sqrt(1 - value_at_1)
        scaled_x = x * scale
        return jnp.where(jnp.abs(scaled_x) < 1, 1 - scaled_x**2, 0.0)
    if sigmoid == "tanh_squared":
        scale = np.arctanh(np.sqrt(1 - value_at_1))
        return 1 - jnp.tanh(x * scale) ** 2
    raise ValueError(f"Unknown sigmoid type {sigmoid!r}.")


def tolerance(
    x: jax.Array,
    bounds: tuple[float, float] = (0.0, 0.0),
    margin: float = 0.0,
    sigmoid: str = "gaussian",
    value_at_margin: float = _DEFAULT_VALUE_AT_MARGIN,
) -> jax.Array:
    """``dm_control.utils.rewards.tolerance`` in jnp (all of its sigmoids).

    1 inside ``bounds``; outside, ``sigmoid`` of the distance to the nearest
    bound in units of ``margin`` (0 when ``margin == 0``). ``bounds`` and
    ``margin`` may be traced (a task constant passed as data, see
    :meth:`DMCEnv.with_variant_params`): they are validated only when
    concrete, and a traced ``margin`` must be positive.
    """
    lower, upper = bounds
    concrete = all(isinstance(v, (int, float, np.number)) for v in (lower, upper))
    if concrete and lower > upper:
        raise ValueError("Lower bound must be <= upper bound.")
    margin_concrete = isinstance(margin, (int, float, np.number))
    if margin_concrete and margin < 0:
        raise ValueError("`margin` must be non-negative.")
    x = jnp.asarray(x)
    in_bounds = jnp.logical_and(lower <= x, x <= upper)
    if margin_concrete and margin == 0:
        return jnp.where(in_bounds, 1.0, 0.0)
    # The branch not taken can be inf (an infinite bound); it is masked out.
    d = jnp.where(x < lower, lower - x, x - upper) / margin
    d = jnp.where(in_bounds, 0.0, d)
    return jnp.where(in_bounds, 1.0, _sigmoids(d, value_at_margin, sigmoid))


# --------------------------------------------------------------------------
# Physics helpers
# --------------------------------------------------------------------------


def step1(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """What ``mj_step1`` gives the observation: position- and velocity-dependent
    kinematics and the position/velocity sensors of the current ``qpos``/``qvel``.

    Kinematics, centres of mass, tendons, transmissions, ``sensor_pos``, body
    velocities (``com_vel``, tendon and actuator velocities) and
    ``sensor_vel``: everything observations and rewards read. It leaves out
    what only the next step's dynamics use (inertia and its factorisation,
    collisions, constraints, passive and bias forces), since ``mjx.step``
    recomputes all of it from ``qpos``/``qvel`` anyway: those fields keep the
    values of the last substep's forward pass. (Skipping them halves the XLA
    compile time of a contact-rich step.)
    """
    d = mjx.kinematics(m, d)
    d = mjx.com_pos(m, d)
    d = mjx.tendon(m, d)
    d = mjx.transmission(m, d)
    d = mjx.sensor_pos(m, d)
    d = d.tree_replace(
        {
            "_impl.actuator_velocity": d._impl.actuator_moment @ d.qvel,
            "_impl.ten_velocity": d._impl.ten_J @ d.qvel,
        }
    )
    d = mjx.com_vel(m, d)
    d = mjx.sensor_vel(m, d)
    return d


def _without_actuation(m: mjx.Model) -> mjx.Model:
    """``model.disable('actuation')`` as in ``Physics.after_reset``."""
    flags = m.opt.disableflags | mjx.DisableBit.ACTUATION
    return m.replace(opt=m.opt.replace(disableflags=flags))


def _contact(d: mjx.Data):
    return d._impl.contact if hasattr(d, "_impl") else d.contact


@struct.dataclass
class DMCData:
    """``EnvState.data`` of a DMC port: MJX physics plus per-episode task parameters."""

    physics: mjx.Data
    task: dict = struct.field(default_factory=dict)


# --------------------------------------------------------------------------
# The environment
# --------------------------------------------------------------------------


class DMCEnv(core.Env):
    """An MJX port of one dm_control suite task; see the module docstring."""

    domain: ClassVar[str]  # dm_control.suite.<domain>
    task: ClassVar[str]  # suite.load(domain, task); the name is domain-task, "_" -> "-" in task
    time_limit: ClassVar[float]  # seconds (dm_control's _DEFAULT_TIME_LIMIT)
    control_timestep: ClassVar[float | None] = None  # None: n_sub_steps = 1
    # Per-episode task parameters (DMCData.task): name -> shape, as
    # initialize_episode returns them (float32).
    task_param_shapes: ClassVar[dict[str, tuple[int, ...]]] = {}
    # Where dm_control writes each of them in the model: name -> (kind,
    # object, attribute, indices), e.g. ("site", "target", "pos", (0, 2)) for
    # model.site("target").pos[[0, 2]] (native_host.read_task_params).
    task_param_sources: ClassVar[dict[str, tuple]] = {}

    def __init__(self, physics: str = "faithful", line_search: str | None = None,
                 aux_formulation: str = "printed") -> None:
        """``line_search``: ``"scan"`` (MJX's own) or ``"early_exit"``; ``None``
        takes ``LINE_SEARCH[physics]``. Both give the same trajectories.
        ``aux_formulation``: the action term ``r_aux`` (:data:`AUX_FORMULATIONS`)."""
        self.name = f"{self.domain}-{self.task.replace('_', '-')}"  # turn_easy: turn-easy
        if aux_formulation not in AUX_FORMULATIONS:
            raise ValueError(f"aux_formulation={aux_formulation!r} is not allowed; choose one "
                             f"of: {', '.join(AUX_FORMULATIONS)}")
        self.aux_formulation = aux_formulation
        if physics not in PHYSICS:
            raise ValueError(f"physics={physics!r} is not allowed; choose one of: "
                             f"{', '.join(PHYSICS)}, mujoco (envs.make builds that one: "
                             f"envs/dmc/native.py)")
        self.physics = physics
        self.line_search = line_search_loop.check(
            LINE_SEARCH[physics] if line_search is None else line_search)
        module = importlib.import_module(f"dm_control.suite.{self.domain}")
        xml, assets = module.get_model_and_assets()
        mj_model = self.edit_model(mujoco.MjModel.from_xml_string(xml, assets))
        for field, cap in PHYSICS[physics].items():
            setattr(mj_model.opt, field, min(int(getattr(mj_model.opt, field)), cap))
        self.mj_model = mj_model
        self.model = mjx.put_model(mj_model, impl="jax")
        self._model_no_actuation = _without_actuation(self.model)

        dt = float(mj_model.opt.timestep)
        if self.control_timestep is None:
            self.n_sub_steps = 1
        else:
            n = self.control_timestep / dt
            if abs(n - round(n)) > 1e-8:
                raise ValueError(
                    f"control timestep {self.control_timestep} is not a multiple of {dt}"
                )
            self.n_sub_steps = int(round(n))
        self.episode_length = int(round(self.time_limit / (dt * self.n_sub_steps)))

        m = mj_model
        mask = np.zeros(int(m.nsensordata), bool)
        for i in range(m.nsensor):
            if m.sensor_needstage[i] == mujoco.mjtStage.mjSTAGE_ACC:
                mask[m.sensor_adr[i] : m.sensor_adr[i] + m.sensor_dim[i]] = True
        self._acc_sensor_mask = mask

        self.action_size = int(mj_model.nu)
        limited = mj_model.actuator_ctrllimited.astype(bool)
        lo, hi = mj_model.actuator_ctrlrange.T
        self._ctrl_lo = np.where(limited, lo, -np.inf).astype(np.float32)
        self._ctrl_hi = np.where(limited, hi, np.inf).astype(np.float32)
        # From the observation of a blank state (tracing the whole reset, with
        # its physics, would cost seconds per env).
        blank = {k: jnp.zeros(shape, jnp.float32) for k, shape in self.task_param_shapes.items()}
        obs = jax.eval_shape(lambda: self._observe(DMCData(mjx.make_data(self.model), blank)))
        self.observation_size = int(obs.shape[-1])

    # ------------------------------------------------------------ variants

    # Task constants (class attributes) that the observation and reward read
    # and in which variants of one task differ (walker's move_speed,
    # finger-turn's target_radius); the other differences between variants
    # live in the model's arrays (reacher's target size, in geom_size).
    variant_attrs: ClassVar[tuple[str, ...]] = ()

    def variant_params(self) -> dict:
        """What variants of this task differ in: the MJX model and ``variant_attrs``."""
        params = {"model": self.model}
        for a in self.variant_attrs:
            params[a] = jnp.asarray(getattr(self, a), jnp.float32)
        return params

    def with_variant_params(self, params: dict) -> DMCEnv:
        """A shallow copy on other :meth:`variant_params` (e.g. traced ones).

        ``jax.jit(lambda p, k: env.with_variant_params(p).reset(k))`` compiles
        one function that serves every variant of the task (pass each one's
        ``variant_params()``), or a domain-randomised model.
        """
        env = copy.copy(self)
        env.model = params["model"]
        env._model_no_actuation = _without_actuation(env.model)
        for a in self.variant_attrs:
            setattr(env, a, params[a])
        return env

    # ---------------------------------------------------------------- hooks

    def edit_model(self, mj_model: mujoco.MjModel) -> mujoco.MjModel:
        """Changes to the compiled model before ``mjx.put_model`` (default: none)."""
        return mj_model

    def initialize_episode(self, key: jax.Array, physics: mjx.Data) -> tuple[mjx.Data, dict]:
        """``Task.initialize_episode`` on a freshly reset ``physics``."""
        raise NotImplementedError

    def get_observation(self, data: DMCData) -> OrderedDict[str, jax.Array]:
        """``Task.get_observation``: the observation dict in dm_control's key order."""
        raise NotImplementedError

    def get_reward(self, data: DMCData) -> jax.Array:
        """``Task.get_reward``: the task reward in [0, 1] (``r_base``)."""
        raise NotImplementedError

    def task_params_from_physics(self, physics: Any) -> dict:
        """Per-episode task parameters of a dm_control ``Physics``: NumPy float32
        arrays, read where dm_control's ``initialize_episode`` writes them
        (:attr:`task_param_sources`)."""
        return native_host.read_task_params(physics.model.ptr, self.task_param_sources)

    def task_params_to_physics(self, physics: Any, task: dict) -> None:
        """The inverse of :meth:`task_params_from_physics`: write ``task`` into a
        dm_control ``Physics`` (used to compare with dm_control)."""
        native_host.write_task_params(physics.model.ptr, self.task_param_sources, task)

    # ------------------------------------------------------------- contract

    def reset(self, key: jax.Array) -> core.EnvState:
        with line_search_loop.use(self.line_search):
            return self._reset(key)

    def step(self, state: core.EnvState, action: jax.Array) -> core.EnvState:
        with line_search_loop.use(self.line_search):
            return self._step(state, action)

    def _reset(self, key: jax.Array) -> core.EnvState:
        physics = mjx.make_data(self.model)  # mj_resetData: qpos0, zero velocity and controls
        physics, task = self.initialize_episode(key, physics)
        shapes = {k: tuple(jnp.shape(v)) for k, v in task.items()}
        if shapes != dict(self.task_param_shapes):
            raise ValueError(f"{self.name}: task parameters {shapes} != {self.task_param_shapes}")
        task = {k: jnp.asarray(v, jnp.float32) for k, v in task.items()}
        physics = self.after_reset(physics)
        data = DMCData(physics=physics, task=task)
        return core.initial_state(data, self._observe(data))

    def _step(self, state: core.EnvState, action: jax.Array) -> core.EnvState:
        ctrl = self.clip_action(action)
        physics = state.data.physics.replace(ctrl=ctrl)

        def substep(d, _):
            return mjx.step(self.model, d), None

        physics, _ = jax.lax.scan(substep, physics, None, length=self.n_sub_steps)
        physics = step1(self.model, physics)
        data = state.data.replace(physics=physics)
        return core.next_state(
            state,
            data,
            self._observe(data),
            self.get_reward(data),
            self.aux_reward(ctrl),
            episode_length=self.episode_length,
        )

    # ------------------------------------------------ comparison with dm_control

    def observe(self, state: core.EnvState) -> jax.Array:
        """The flattened observation of ``state`` (pure, jittable)."""
        return self._observe(state.data)

    def rewards(self, state: core.EnvState, action: jax.Array) -> tuple[jax.Array, jax.Array]:
        """``(r_base, r_aux)`` of the step that applied ``action`` and led to ``state``."""
        r_base = jnp.asarray(self.get_reward(state.data), jnp.float32)
        r_aux = self.aux_reward(self.clip_action(action)).astype(jnp.float32)
        return r_base, r_aux

    def state_from_physics(self, physics: Any) -> core.EnvState:
        """An ``EnvState`` on the state of a dm_control ``Physics``.

        Copies qpos, qvel, act, ctrl, the solver's warm start and time, then
        runs :func:`step1` in MJX (the derived quantities that observation and
        reward read are MJX's own; the step recomputes the rest), except for
        acceleration-stage sensors (``touch``, ...), which are copied too:
        after dm_control's step they describe the last substep's state
        *before* integration (``mj_step2``; ``mj_step1`` does not recompute
        them), which no forward pass on the new state reproduces (MJX's own
        step leaves them the same way). The task's per-episode parameters
        come from :meth:`task_params_from_physics`. ``t`` is the step count
        implied by ``physics.data.time``.
        """
        d = physics.data
        arrays = {
            k: jnp.asarray(np.asarray(getattr(d, k)), jnp.float32)
            for k in ("qpos", "qvel", "act", "ctrl", "qacc_warmstart", "time", "sensordata")
        }
        if not hasattr(self, "_from_arrays"):
            self._from_arrays = jax.jit(self._state_from_arrays)
        state = self._from_arrays(arrays, self.task_params_from_physics(physics))
        t = int(round(float(d.time) / (self.n_sub_steps * float(self.mj_model.opt.timestep))))
        return state.replace(t=jnp.asarray(t, jnp.int32))

    def _state_from_arrays(self, arrays: dict, task: dict) -> core.EnvState:
        arrays = dict(arrays)
        sensordata = arrays.pop("sensordata")
        physics = mjx.make_data(self.model).replace(**arrays)
        physics = step1(self.model, physics)
        acc = np.flatnonzero(self._acc_sensor_mask)
        if acc.size:
            physics = physics.replace(sensordata=physics.sensordata.at[acc].set(sensordata[acc]))
        data = DMCData(physics=physics, task=task)
        return core.initial_state(data, self._observe(data))

    # --------------------------------------------------------------- helpers

    def _observe(self, data: DMCData) -> jax.Array:
        obs = self.get_observation(data)
        return jnp.concatenate([jnp.ravel(jnp.asarray(v)) for v in obs.values()]).astype(
            jnp.float32
        )

    def aux_reward(self, ctrl: jax.Array) -> jax.Array:
        """``r_aux`` of the applied control, in :attr:`aux_formulation`."""
        return AUX_FORMULATIONS[self.aux_formulation](ctrl)

    def clip_action(self, action: jax.Array) -> jax.Array:
        """The control MuJoCo applies: the action clipped to ``actuator_ctrlrange``."""
        return jnp.clip(jnp.asarray(action, jnp.float32), self._ctrl_lo, self._ctrl_hi)

    def after_reset(self, physics: mjx.Data) -> mjx.Data:
        """``Physics.after_reset`` (``mj_forward`` with actuation disabled), as far
        as anything reads it.

        Of that forward pass the first observation reads the position- and
        velocity-dependent quantities (:func:`step1`) and the
        acceleration-stage sensors; the next step recomputes everything else
        (dm_control's first ``mj_step2`` uses the very same quantities, which
        ``mjx.step`` recomputes from the same ``qpos``/``qvel``), and
        ``qacc_warmstart`` is untouched by ``mj_forward``. So the full forward
        pass runs only where the model has acceleration-stage sensors
        (:meth:`full_after_reset`); otherwise :func:`step1` gives the same
        observation and the same trajectory at a fraction of the compile time.
        """
        if self._acc_sensor_mask.any():
            return self.full_after_reset(physics)
        return step1(self.model, physics)

    def full_after_reset(self, physics: mjx.Data) -> mjx.Data:
        """``mj_forward`` with actuation disabled."""
        return mjx.forward(self._model_no_actuation, physics)

    def penetrating(self, physics: mjx.Data) -> jax.Array:
        """``physics.data.ncon > 0`` (a contact within its margin) after a collision pass."""
        c = _contact(physics)
        if c.dist.shape[0] == 0:
            return jnp.zeros((), bool)
        return jnp.any(c.dist < c.includemargin)

    def collide(self, physics: mjx.Data) -> mjx.Data:
        """Kinematics and collision detection: what ``ncon`` needs."""
        return mjx.collision(self.model, mjx.kinematics(self.model, physics))

    def sample_until_no_contact(
        self,
        key: jax.Array,
        physics: mjx.Data,
        sample: Callable[[jax.Array, mjx.Data], mjx.Data],
        max_tries: int = 1000,
    ) -> mjx.Data:
        """dm_control's ``while penetrating: <sample>; after_reset()`` loop, in jit.

        ``sample(key, physics)`` sets a candidate qpos; it is redrawn (at most
        ``max_tries`` times, where the last draw is kept) until the state has
        no contact. Each draw runs only kinematics and collision detection
        (:meth:`collide`; the contacts are those of ``after_reset``'s forward
        pass), not a full forward pass: :meth:`reset` runs that once on the
        accepted state. Returns the accepted ``physics``.
        """

        def cond(carry):
            i, _, _, pen = carry
            return jnp.logical_and(pen, i < max_tries)

        def body(carry):
            i, key, d, _ = carry
            key, sub = jax.random.split(key)
            d = self.collide(sample(sub, d))
            return i + 1, key, d, self.penetrating(d)

        # The first draw happens in the loop too: one copy of the collision code.
        carry = (jnp.zeros((), jnp.int32), key, physics, jnp.ones((), bool))
        return jax.lax.while_loop(cond, body, carry)[2]

    def randomize_limited_and_rotational_joints(self, key: jax.Array, qpos: jax.Array) -> jax.Array:
        """``dm_control.suite.utils.randomizers.randomize_limited_and_rotational_joints``.

        Limited hinges and slides: uniform in their range; unlimited hinges:
        uniform in [-pi, pi]; ball joints: uniform unit quaternion (limited:
        random axis, angle uniform in [0, range_max]); free joints: the
        quaternion of ``rand(4)`` normalised, as dm_control does (not
        uniform); unlimited slides and free-joint positions unchanged.
        """
        m = self.mj_model
        keys = jax.random.split(key, max(int(m.njnt), 1))
        jt = mujoco.mjtJoint
        for j in range(m.njnt):
            k = keys[j]
            adr = int(m.jnt_qposadr[j])
            kind = int(m.jnt_type[j])
            lo, hi = (float(v) for v in m.jnt_range[j])
            if m.jnt_limited[j]:
                if kind in (jt.mjJNT_HINGE, jt.mjJNT_SLIDE):
                    qpos = qpos.at[adr].set(jax.random.uniform(k, (), minval=lo, maxval=hi))
                elif kind == jt.mjJNT_BALL:
                    ka, kb = jax.random.split(k)
                    axis = jax.random.normal(ka, (3,))
                    axis = axis / jnp.linalg.norm(axis)
                    angle = jax.random.uniform(kb, ()) * hi
                    quat = jnp.concatenate([jnp.cos(angle / 2)[None], jnp.sin(angle / 2) * axis])
                    qpos = qpos.at[adr : adr + 4].set(quat)
            elif kind == jt.mjJNT_HINGE:
                qpos = qpos.at[adr].set(jax.random.uniform(k, (), minval=-np.pi, maxval=np.pi))
            elif kind == jt.mjJNT_BALL:
                quat = jax.random.normal(k, (4,))
                qpos = qpos.at[adr : adr + 4].set(quat / jnp.linalg.norm(quat))
            elif kind == jt.mjJNT_FREE:
                quat = jax.random.uniform(k, (4,))
                qpos = qpos.at[adr + 3 : adr + 7].set(quat / jnp.linalg.norm(quat))
        return qpos

    # ------------------------------------------------------- name look-ups

    def body_id(self, name: str) -> int:
        return self._id(mujoco.mjtObj.mjOBJ_BODY, name)

    def geom_id(self, name: str) -> int:
        return self._id(mujoco.mjtObj.mjOBJ_GEOM, name)

    def site_id(self, name: str) -> int:
        return self._id(mujoco.mjtObj.mjOBJ_SITE, name)

    def dof_adr(self, joint: str) -> int:
        """Index of joint ``joint``'s first entry in ``qvel``."""
        return int(self.mj_model.jnt_dofadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, joint)])

    def qpos_adr(self, joint: str) -> int:
        """Index of joint ``joint``'s first entry in ``qpos``."""
        return int(self.mj_model.jnt_qposadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, joint)])

    def sensor_slice(self, name: str) -> slice:
        i = self._id(mujoco.mjtObj.mjOBJ_SENSOR, name)
        adr, dim = int(self.mj_model.sensor_adr[i]), int(self.mj_model.sensor_dim[i])
        return slice(adr, adr + dim)

    def _id(self, kind, name: str) -> int:
        i = mujoco.mj_name2id(self.mj_model, kind, name)
        if i < 0:
            raise KeyError(f"{self.name}: no {kind.name} named {name!r}")
        return int(i)
