"""Config resolution: paper defaults per family, sweeps, and one-line errors."""

import os

import numpy as np
import pytest
from cli_run import cli

import envs
from rcjax import config
from rcjax.config import ConfigError, resolve
from rcjax.defaults import flat_defaults


def test_dm_control_gets_the_paper_defaults():
    exp = resolve(flat_defaults(env="walker-run"))
    assert exp.train.batch_size == 128
    assert exp.train.replay_ratio == 1.0
    assert exp.train.buffer_capacity == 1_000_000
    assert exp.train.chunk_steps == 1000 and exp.train.prefill_steps == 10_000
    assert exp.total_steps == 2_000_000
    assert exp.train.agent.hidden == (256, 256)
    assert exp.train.curriculum.switch == "convergence"
    assert exp.train.curriculum.schedule == "linear"
    hp = exp.hparams
    np.testing.assert_allclose(hp.agent.tau, [0.995])
    np.testing.assert_allclose(hp.agent.gamma, [0.99])
    np.testing.assert_allclose(hp.agent.lr_actor, [3e-4])
    np.testing.assert_allclose(hp.agent.alpha_init, [1.0])
    np.testing.assert_allclose(hp.curriculum.w_target, [0.5])
    np.testing.assert_allclose(hp.curriculum.anneal_steps, [200_000])
    np.testing.assert_allclose(hp.curriculum.eps_slope, [0.001])
    np.testing.assert_allclose(hp.curriculum.gamma_fit, [-50])


def test_td3_defaults():
    exp = resolve(flat_defaults(env="walker-run", algo="td3"))
    assert exp.train.agent.policy_delay == 2
    np.testing.assert_allclose(exp.hparams.agent.target_noise, [0.2])
    np.testing.assert_allclose(exp.hparams.agent.noise_clip, [0.5])
    np.testing.assert_allclose(exp.hparams.agent.expl_noise_start, [0.1])


def test_an_override_beats_the_family_default():
    exp = resolve(flat_defaults(env="walker-run", batch_size=256, tau=0.99))
    assert exp.train.batch_size == 256
    np.testing.assert_allclose(exp.hparams.agent.tau, [0.99])


def test_seeds_and_lists_expand_into_vmapped_runs():
    exp = resolve(flat_defaults(env="walker-run", seeds=3, w_target=[0.25, 0.5],
                                lr_critic=[3e-4, 1e-3]))
    assert exp.num_runs == 12
    assert exp.hparams.curriculum.w_target.shape == (12,)
    assert exp.runs[1] == {"run": 1, "seed": 0, "w_target": 0.25, "lr_critic": 1e-3}
    assert sorted(set(exp.seeds.tolist())) == [0, 1, 2]
    keys = np.asarray(exp.keys())
    assert (keys[0] == keys[3]).all() and not (keys[0] == keys[4]).all()


def test_physics_reaches_the_dm_control_env_only():
    printed = {"aux_formulation": "printed"}
    assert resolve(flat_defaults(env="walker-run")).env_kwargs == {
        "physics": "mujoco", "workers": None, **printed}
    assert resolve(flat_defaults(env="walker-run", physics="fast")).env_kwargs == {
        "physics": "fast", **printed}
    assert resolve(flat_defaults(env="walker-run", physics="faithful",
                                 aux_formulation="normalized")).env_kwargs == {
        "physics": "faithful", "aux_formulation": "normalized"}
    assert resolve(flat_defaults(env="mobile-robot")).env_kwargs == {
        "reward_formulation": "outcome_outside"}


def test_the_mobile_robot_reward_ablation_is_a_config_key():
    exp = resolve(flat_defaults(env="mobile-robot", reward_formulation="outcome_in_base"))
    env = envs.make(exp.env_name, **exp.env_kwargs)
    assert env.reward_formulation == "outcome_in_base"
    assert exp.train.reset_pool == 64


@pytest.mark.parametrize("env, every, pool", [
    ("walker-run", 10, 11),  # DM Control: 1000-step episodes, one refill per 10 chunks
    ("mobile-robot", 1, 64),
    ("probe-action", 1, 1000),  # one-step episodes: every step of the chunk ends one
])
def test_reset_pool_defaults_per_family(env, every, pool):
    train = resolve(flat_defaults(env=env)).train
    assert (train.reset_every, train.reset_pool) == (every, pool)
    assert resolve(flat_defaults(env=env, reset_every=3, reset_pool=5)).train.reset_every == 3


def test_the_config_is_not_mutated():
    flat = flat_defaults(env="walker-run")
    before = dict(flat)
    resolve(flat)
    assert flat == before


@pytest.mark.parametrize("overrides, message", [
    (dict(env="walker-runn"), "env='walker-runn' is not known; allowed: "),
    (dict(algo="ppo"), "algo='ppo' is not allowed; choose one of: sac, td3"),
    (dict(curriculum="maybe"), "curriculum='maybe' is not allowed; choose one of: rc, none"),
    (dict(switch="later"), "switch='later' is not allowed; choose one of: fixed, actor_fit"),
    (dict(anneal="exp"), "anneal='exp' is not allowed; choose one of: step, linear, cosine"),
    (dict(w_target=1.0), "w_target=1.0 is outside [0, 1)"),
    (dict(w_target=[0.5, -0.1]), "w_target=-0.1 is outside [0, 1)"),
    (dict(w_target="high"), "w_target='high' must be a number"),
    (dict(w_target=[0.25, 0.5, 0.25]), "w_target=[0.25, 0.5, 0.25] repeats 0.25; a sweep's "
     "values must differ (more seeds: seeds=N)"),
    (dict(lr_critic=[3e-4, 0.0003]), "lr_critic=[0.0003, 0.0003] repeats 0.0003"),
    (dict(gamma=1.5), "gamma=1.5 is outside [0, 1)"),
    (dict(batch_size=0), "batch_size=0 must be an integer >= 1"),
    (dict(reset_every=0), "reset_every=0 must be an integer >= 1"),
    (dict(total_steps=1500), "total_steps=1500 must be a multiple of chunk_steps=1000"),
    (dict(prefill_steps=500), "prefill_steps=500 must be a multiple of chunk_steps=1000"),
    (dict(bogus=1), "unknown key 'bogus'; allowed keys: "),
    (dict(physics="quick"),
     "physics='quick' is not allowed; choose one of: faithful, fast, mujoco"),
    (dict(matmul_dtype="float16"),
     "matmul_dtype='float16' is not allowed; choose one of: float32, bfloat16"),
    (dict(env="mobile-robot", physics="faithful"),
     "physics='faithful' applies to the DM Control tasks only"),
    (dict(aux_formulation="squared"),
     "aux_formulation='squared' is not allowed; choose one of: printed, normalized"),
    (dict(env="mobile-robot", aux_formulation="normalized"),
     "aux_formulation='normalized' applies to the DM Control tasks only"),
    (dict(reward_formulation="outcome_in_base"),
     "reward_formulation='outcome_in_base' applies to the mobile-robot env only"),
    (dict(env="mobile-robot", reward_formulation="inside"),
     "reward_formulation='inside' is not allowed; choose one of: outcome_outside, "),
])
def test_bad_input_fails_with_one_line_naming_what_is_allowed(overrides, message):
    with pytest.raises(ConfigError) as e:
        resolve(flat_defaults(**{"env": "walker-run", **overrides}))
    assert message in str(e.value)
    assert "\n" not in str(e.value)


# A value outside each key's domain (every key of conf/config.yaml).
NAN, INF = float("nan"), float("inf")
BAD_VALUES = {
    "env": "walker-runn", "algo": "ppo", "curriculum": "sometimes", "switch": "never",
    "anneal": "exp", "anneal_steps": -1, "w_target": 1.0, "seeds": 0, "seed": -1,
    "total_steps": 0, "physics": "quick", "physics_workers": 0, "aux_formulation": "squared",
    "reward_formulation": "outcome_in_base", "t_fixed": -5, "gamma_fit": NAN, "m_fit": 0,
    "gamma_rbase": INF, "eps_slope": -0.1, "m_slope": 0, "baseline_factor": -1,
    "smooth_window": 0, "slope_window": 1, "reset_buffer": "yes", "reset_networks": 2,
    "hidden": [], "matmul_dtype": "float16", "batch_size": 0, "buffer_capacity": 0,
    "replay_ratio": 0, "chunk_steps": 0, "prefill_steps": -1000, "gamma": 1.0, "tau": 1.5,
    "lr_actor": NAN, "lr_critic": -1, "lr_alpha": 0, "alpha_init": 0, "policy_delay": 0,
    "target_noise": -0.2, "noise_clip": -1, "expl_noise_start": -1, "expl_noise_end": NAN,
    "expl_noise_steps": -1, "reset_pool": 0, "reset_every": 0, "run_dir": "",
    "checkpoint_every": 0, "chunks_per_call": 0, "tensorboard": "no", "progress": 1,
}
# Checked where they are used, by the function named.
CHECKED_ELSEWHERE = {"resume": "rcjax.train._resume_settings",
                     "devices": "rcjax.config.local_devices",
                     "compile_cache": "rcjax.config.compile_cache_dir"}


def test_every_key_has_a_bad_value_here_and_a_domain():
    assert set(BAD_VALUES) | set(CHECKED_ELSEWHERE) == set(flat_defaults())
    assert set(config.LEAVES) <= set(config.LEAF_DOMAINS)


@pytest.mark.parametrize("key", sorted(BAD_VALUES))
def test_a_value_outside_its_domain_fails_in_one_line_naming_the_key(key):
    with pytest.raises(ConfigError) as e:
        resolve(flat_defaults(**{"env": "pendulum-swingup", key: BAD_VALUES[key]}))
    message = str(e.value)
    assert message.startswith(f"{key}=") and "\n" not in message, message
    # A bad value inside a sweep list fails too.
    if key in config.LEAF_DOMAINS:
        good = flat_defaults(env="pendulum-swingup")[key]
        good = config.FAMILY_DEFAULTS["dmc"].get(key, good) if good is None else good
        with pytest.raises(ConfigError, match=f"^{key}="):
            resolve(flat_defaults(**{"env": "pendulum-swingup", key: [good, BAD_VALUES[key]]}))


def test_the_keys_checked_elsewhere_fail_in_one_line_naming_the_key(tmp_path):
    from rcjax.train import _resume_settings

    for call, key in [(lambda: config.local_devices(0), "devices"),
                      (lambda: config.compile_cache_dir(5), "compile_cache"),
                      (lambda: _resume_settings(flat_defaults(resume=str(tmp_path)), ["resume"]),
                       "resume")]:
        with pytest.raises(ConfigError, match=f"^{key}="):
            call()


def _cli_value(v) -> str:
    if isinstance(v, list):
        return "[" + ",".join(_cli_value(x) for x in v) + "]"
    return "''" if v == "" else str(v)


@pytest.mark.parametrize("key", sorted(BAD_VALUES))
def test_the_cli_exits_2_in_one_line_and_writes_nothing(key, tmp_path):
    run_dir = tmp_path / "run"
    args = [f"{key}={_cli_value(BAD_VALUES[key])}", "compile_cache=null"]
    if key != "env":
        args.append("env=pendulum-swingup")
    if key != "run_dir":
        args.append(f"run_dir={run_dir}")
    out = cli(*args, cwd=tmp_path)
    assert out.returncode == 2, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"rcjax: error: {key}="), out.stderr
    assert os.listdir(tmp_path) == [], os.listdir(tmp_path)  # nothing written


def test_each_family_declares_the_option_values_its_envs_implement():
    from envs.dmc import base
    from envs.mobile_robot import rewards

    dmc, robot = envs.FAMILIES["dmc"], envs.FAMILIES["mobile_robot"]
    assert set(dmc.options["physics"]) == set(base.PHYSICS) | {"mujoco"}  # mujoco: native.py
    assert set(dmc.options["aux_formulation"]) == set(base.AUX_FORMULATIONS)
    assert robot.options["reward_formulation"] == rewards.FORMULATIONS
    # Every option's CLI default is one of its values, and every family sets the same keys.
    for f in envs.FAMILIES.values():
        for key, values in f.options.items():
            assert flat_defaults()[key] in values, key
        assert set(f.defaults) - {"reset_every", "reset_pool"} == \
            set(envs.FAMILIES["probe"].defaults), f.description
    assert {envs.family(n) for n in envs.names(include_probes=True)} == set(envs.FAMILIES)


def test_the_static_keys_are_the_rest_of_the_yaml():
    assert set(config.STATIC_KEYS) | set(config.LEAVES) == set(flat_defaults())
    assert not set(config.STATIC_KEYS) & set(config.LEAVES)
