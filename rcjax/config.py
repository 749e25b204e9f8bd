"""From the flat user config (Hydra) to a validated experiment.

``resolve(flat)`` applies each environment family's paper defaults (SPEC
section 1 table) to the keys left ``null``, checks every key and value, and
expands list-valued leaf hyper-parameters and ``seeds`` into the runs of one
vmapped sweep. The user's config is never mutated: the resolved one is new.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import envs
from rcjax import curriculum
from rcjax.defaults import flat_defaults
from rcjax.networks import MATMUL_DTYPES
from rcjax.trainer import ALGORITHMS, HParams, TrainConfig, default_reset_pool


class ConfigError(ValueError):
    """A bad key or value; the message is one line naming the allowed values."""


# The paper's defaults per env family (SPEC section 1 table), declared with the families.
FAMILY_DEFAULTS: dict[str, dict[str, Any]] = {k: f.defaults for k, f in envs.FAMILIES.items()}

# Options of one env family, passed to envs.make: key -> family. Another
# family's env takes only the default (conf/config.yaml).
ENV_OPTIONS = {key: k for k, f in envs.FAMILIES.items() for key in f.options}

# The keys with named values, each from the module that implements them.
CHOICES = {
    "algo": tuple(ALGORITHMS),
    "curriculum": curriculum.MODES,
    "switch": curriculum.SWITCHES,
    "anneal": curriculum.SCHEDULES,
    "matmul_dtype": tuple(MATMUL_DTYPES),
    **{key: envs.FAMILIES[k].options[key] for key, k in ENV_OPTIONS.items()},
}
_YAML_DEFAULTS = flat_defaults()

# Leaf hyper-parameters: one value or a list (a sweep axis, vmapped).
AGENT_LEAVES = {name: [f.name for f in dataclasses.fields(a.Params)]
                for name, a in ALGORITHMS.items()}
# ``rc`` is set per run by the ``curriculum`` key (a sweep axis: ``curriculum=[rc,none]``).
CURRICULUM_LEAVES = [f.name for f in dataclasses.fields(curriculum.CurriculumParams)
                     if f.name != "rc"]
LEAVES = sorted(set().union(*AGENT_LEAVES.values(), CURRICULUM_LEAVES))

# Everything else the CLI takes (one value each): the rest of conf/config.yaml.
STATIC_KEYS = [k for k in _YAML_DEFAULTS if k not in LEAVES]
KEYS = sorted(set(STATIC_KEYS) | set(LEAVES))


@dataclass(frozen=True)
class Experiment:
    """A validated sweep: one static ``TrainConfig`` and ``N`` runs' leaves."""

    env_name: str
    env_kwargs: dict
    train: TrainConfig
    hparams: HParams  # batched: every leaf has shape [N]
    runs: tuple[dict, ...]  # per run: index, seed and each swept value
    seeds: np.ndarray  # [N] int
    total_steps: int
    settings: dict  # the fully resolved flat config (what config.yaml holds)

    @property
    def num_runs(self) -> int:
        return len(self.runs)

    def keys(self) -> jax.Array:
        """One PRNG key per run, from its own seed (runs with equal seeds but
        different swept values are paired on purpose)."""
        return jax.vmap(jax.random.PRNGKey)(jnp.asarray(self.seeds, jnp.uint32))


# The domain of every leaf hyper-parameter (each value of a sweep list too):
# key -> (low, high, low included, high included); every value finite.
_INF = float("inf")
UNIT = (0.0, 1.0, True, False)  # [0, 1)
CLOSED_UNIT = (0.0, 1.0, True, True)  # [0, 1]
POSITIVE = (0.0, _INF, False, False)  # (0, inf)
NON_NEGATIVE = (0.0, _INF, True, False)  # [0, inf)
FINITE = (-_INF, _INF, False, False)  # (-inf, inf)
LEAF_DOMAINS: dict[str, tuple[float, float, bool, bool]] = {
    "w_target": UNIT, "gamma": UNIT, "tau": CLOSED_UNIT,
    "lr_actor": POSITIVE, "lr_critic": POSITIVE, "lr_alpha": POSITIVE, "alpha_init": POSITIVE,
    "anneal_steps": NON_NEGATIVE, "t_fixed": NON_NEGATIVE, "eps_slope": NON_NEGATIVE,
    "baseline_factor": NON_NEGATIVE, "gamma_fit": FINITE, "gamma_rbase": FINITE,
    "expl_noise_start": NON_NEGATIVE, "expl_noise_end": NON_NEGATIVE,
    "expl_noise_steps": NON_NEGATIVE, "target_noise": NON_NEGATIVE, "noise_clip": NON_NEGATIVE,
}
# The keys that are true or false.
FLAGS = ("reset_buffer", "reset_networks", "tensorboard", "progress")


def _leaf(key: str, v: float) -> float:
    low, high, low_in, high_in = LEAF_DOMAINS[key]
    above = v >= low if low_in else v > low
    below = v <= high if high_in else v < high
    if not (math.isfinite(v) and above and below):
        interval = f"{'[' if low_in else '('}{low:g}, {high:g}{']' if high_in else ')'}"
        raise ConfigError(f"{key}={v} is outside {interval}")
    return v


def _flag(key: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"{key}={value!r} must be true or false")
    return value


def _one_of(key: str, value: Any) -> str:
    if value not in CHOICES[key]:
        raise ConfigError(f"{key}={value!r} is not allowed; choose one of: "
                          f"{', '.join(CHOICES[key])}")
    return value


def _curricula(value: Any) -> list[str]:
    """``curriculum=rc | none | [rc,none]``: the modes of the sweep's runs."""
    modes = list(value) if isinstance(value, (list, tuple)) else [value]
    if not modes:
        raise ConfigError("curriculum=[] needs at least one of: "
                          f"{', '.join(CHOICES['curriculum'])}")
    for mode in modes:
        _one_of("curriculum", mode)
    if len(set(modes)) < len(modes):
        raise ConfigError(f"curriculum={value!r} names a mode twice")
    return modes


def _int(key: str, value: Any, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
        raise ConfigError(f"{key}={value!r} must be an integer >= {minimum}")
    if value < minimum:
        raise ConfigError(f"{key}={value!r} must be an integer >= {minimum}")
    return int(value)


def _floats(key: str, value: Any) -> list[float]:
    values = list(value) if isinstance(value, (list, tuple)) else [value]
    if not values:
        raise ConfigError(f"{key}=[] needs at least one value")
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{key}={v!r} must be a number (or a list of numbers)")
    return [float(v) for v in values]


def check_keys(keys) -> None:
    unknown = sorted(set(keys) - set(KEYS))
    if unknown:
        raise ConfigError(f"unknown key {unknown[0]!r}; allowed keys: {', '.join(KEYS)}")


def resolve(flat: dict) -> Experiment:
    """Validates the flat config and builds the experiment it describes."""
    s = _with_family_defaults(flat)
    env_name = s["env"]
    algo = _one_of("algo", s["algo"])
    modes = _curricula(s["curriculum"])
    _one_of("switch", s["switch"])
    _one_of("anneal", s["anneal"])
    env_kwargs = _env_kwargs(s)
    sweep = _sweep(s, algo, modes)
    if not isinstance(s["run_dir"], str) or not s["run_dir"].strip():
        raise ConfigError(f"run_dir={s['run_dir']!r} must be a directory path")
    for key in FLAGS:
        _flag(key, s[key])
    for key in ("checkpoint_every", "chunks_per_call"):
        _int(key, s[key], 1)
    env = envs.make(env_name, **env_kwargs)
    total_steps = _int("total_steps", s["total_steps"], 1)
    train = _train_config(s, algo, modes, env.episode_length)
    if total_steps % train.chunk_steps:
        raise ConfigError(f"total_steps={total_steps} must be a multiple of "
                          f"chunk_steps={train.chunk_steps}")
    if total_steps < train.prefill_steps:
        raise ConfigError(f"total_steps={total_steps} is shorter than "
                          f"prefill_steps={train.prefill_steps}")
    runs, seeds, hparams = _runs(s, algo, sweep)
    if s["resume"] is not None:
        s["run_dir"] = s["resume"]
    return Experiment(
        env_name=env_name, env_kwargs=env_kwargs, train=train, hparams=hparams, runs=tuple(runs),
        seeds=np.asarray(seeds), total_steps=total_steps, settings=s,
    )


def _with_family_defaults(flat: dict) -> dict:
    """A copy of ``flat`` with every key checked present and the env's family
    defaults in the keys left null."""
    check_keys(flat)
    s = dict(flat)
    missing = sorted(set(KEYS) - set(s))
    if missing:
        raise ConfigError(f"missing key {missing[0]!r}")
    if s["env"] not in envs.names(include_probes=True):
        raise ConfigError(f"env={s['env']!r} is not known; allowed: "
                          f"{', '.join(envs.names(include_probes=True))}")
    for key, value in FAMILY_DEFAULTS[envs.family(s["env"])].items():
        if s.get(key) is None:
            s[key] = value
    return s


def _env_kwargs(s: dict) -> dict:
    """``envs.make``'s options for this env: its family's keys; another
    family's keys must keep their defaults."""
    env_name, env_kwargs = s["env"], {}
    for key, family in ENV_OPTIONS.items():
        value = _one_of(key, s[key])
        if envs.family(env_name) == family:
            env_kwargs[key] = value
        elif value != _YAML_DEFAULTS[key]:
            raise ConfigError(f"{key}={value!r} applies to the "
                              f"{envs.FAMILIES[family].description} only "
                              f"(env={env_name!r} does not take it)")
    workers = s["physics_workers"]
    if workers is not None:
        workers = _int("physics_workers", workers, 1)
        if env_kwargs.get("physics") != "mujoco":
            raise ConfigError(f"physics_workers={workers} applies to physics=mujoco only "
                              f"(env={env_name!r} runs physics="
                              f"{env_kwargs.get('physics', 'none')})")
    if env_kwargs.get("physics") == "mujoco":
        env_kwargs["workers"] = workers
    return env_kwargs


def _sweep(s: dict, algo: str, modes: list[str]) -> dict[str, list]:
    """Every sweep axis's values, in the order the runs enumerate them: after
    the seed, w_target, then the curriculum (the runs of one w_target side by
    side), then the others in field order. Every leaf is checked, the other
    algorithm's too."""
    values = {}
    for key in LEAVES:
        if s[key] is None:
            raise ConfigError(f"{key} needs a value")
        values[key] = [_leaf(key, v) for v in _floats(key, s[key])]
        if len(set(values[key])) < len(values[key]):
            # Two runs of one seed with the same settings are one run trained
            # twice (and counted twice in a report's mean over runs).
            repeated = next(v for v in values[key] if values[key].count(v) > 1)
            raise ConfigError(f"{key}={s[key]!r} repeats {repeated:g}; a sweep's values must "
                              "differ (more seeds: seeds=N)")
    names = [k for k in AGENT_LEAVES[algo] + CURRICULUM_LEAVES if k != "w_target"]
    return {"w_target": values["w_target"], "curriculum": modes,
            **{key: values[key] for key in names}}


def _agent_config(s: dict, algo: str):
    hidden = s["hidden"]
    if isinstance(hidden, int):
        hidden = [hidden]
    if not isinstance(hidden, (list, tuple)) or not hidden:
        raise ConfigError(f"hidden={hidden!r} must be a non-empty list of layer widths "
                          "(integers >= 1), e.g. [256,256]")
    hidden = tuple(_int("hidden", h, 1) for h in hidden)
    matmul_dtype = _one_of("matmul_dtype", s["matmul_dtype"])
    policy_delay = _int("policy_delay", s["policy_delay"], 1)  # TD3's; checked for both
    given = {"hidden": hidden, "matmul_dtype": matmul_dtype, "policy_delay": policy_delay}
    cls = ALGORITHMS[algo].Config
    return cls(**{f.name: given[f.name] for f in dataclasses.fields(cls)})


def _train_config(s: dict, algo: str, modes: list[str], episode_length: int) -> TrainConfig:
    """The static training config; the dataclasses' own checks become ConfigErrors."""
    chunk_steps = _int("chunk_steps", s["chunk_steps"], 1)
    agent_cfg = _agent_config(s, algo)
    try:
        cur_cfg = curriculum.CurriculumConfig(
            # Several modes share the "rc" program: each run's leaf rc picks its own.
            mode=modes[0] if len(modes) == 1 else "rc", switch=s["switch"], schedule=s["anneal"],
            # CurriculumConfig checks its windows and streaks (one minimum each).
            smooth_window=s["smooth_window"], slope_window=s["slope_window"],
            m_fit=s["m_fit"], m_slope=s["m_slope"],
        )
        reset_every = 1 if s["reset_every"] is None else _int("reset_every", s["reset_every"], 1)
        reset_pool = s["reset_pool"]
        reset_pool = (default_reset_pool(chunk_steps * reset_every, episode_length)
                      if reset_pool is None else _int("reset_pool", reset_pool, 1))
        replay_ratio = _floats("replay_ratio", s["replay_ratio"])
        if len(replay_ratio) != 1 or not (math.isfinite(replay_ratio[0]) and replay_ratio[0] > 0):
            raise ConfigError(f"replay_ratio={s['replay_ratio']} must be one finite number > 0")
        return TrainConfig(
            algo=algo, agent=agent_cfg, curriculum=cur_cfg,
            batch_size=_int("batch_size", s["batch_size"], 1),
            buffer_capacity=_int("buffer_capacity", s["buffer_capacity"], 1),
            chunk_steps=chunk_steps, replay_ratio=replay_ratio[0],
            prefill_steps=_int("prefill_steps", s["prefill_steps"], 0),
            reset_pool=reset_pool, reset_every=reset_every, reset_buffer=bool(s["reset_buffer"]),
            reset_networks=bool(s["reset_networks"]),
        )
    except ConfigError:
        raise
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _runs(s: dict, algo: str, sweep: dict[str, list]) -> tuple[list, list, HParams]:
    """The runs (seeds x sweep axes): each one's row of metrics.csv columns,
    its seed, and all runs' leaves stacked ``[N]``."""
    n_seeds = _int("seeds", s["seeds"], 1)
    seed0 = _int("seed", s["seed"], 0)
    swept = [k for k, v in sweep.items() if len(v) > 1]
    runs, seeds, rows = [], [], []
    for seed, combo in itertools.product(range(seed0, seed0 + n_seeds),
                                         itertools.product(*sweep.values())):
        values = dict(zip(sweep, combo))
        runs.append({"run": len(runs), "seed": seed, "w_target": values["w_target"],
                     **{k: values[k] for k in swept if k != "w_target"}})
        seeds.append(seed)
        mode = values.pop("curriculum")
        rows.append({**values, "rc": float(mode == "rc")})

    def stacked(cls, names):
        return cls(**{n: jnp.asarray([r[n] for r in rows], jnp.float32) for n in names})

    hparams = HParams(agent=stacked(ALGORITHMS[algo].Params, AGENT_LEAVES[algo]),
                      curriculum=stacked(curriculum.CurriculumParams, CURRICULUM_LEAVES + ["rc"]),
                      active=jnp.ones(len(rows), jnp.float32))
    return runs, seeds, hparams


def local_devices(value) -> list:
    """``devices=1 | N | all`` -> that many of this host's devices."""
    available = jax.local_devices()
    if value == "all":
        return available
    if isinstance(value, str) and value.isdigit():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= len(available):
        raise ConfigError(f"devices={value!r} is not allowed; choose all or a number from 1 to "
                          f"{len(available)} (this host's {available[0].platform} devices)")
    return available[:value]


def compile_cache_dir(value) -> str | None:
    """``compile_cache=<dir> | null`` -> the directory of JAX's persistent
    compilation cache (``~`` expanded), or ``None`` for no cache."""
    if value is None or value is False:
        return None
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(f"compile_cache={value!r} is not allowed; choose a directory path "
                          "or null (no cache)")
    return os.path.expanduser(value)
