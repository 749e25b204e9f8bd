"""A curriculum run that ends in phase 0 is named at the end of training, with
the switch's closest approach, so an unreachable threshold is not silent."""

import numpy as np

from rcjax.config import resolve
from rcjax.defaults import flat_defaults
from rcjax.train import never_switched, train

TINY = dict(env="probe-constant", hidden=[16], batch_size=16, buffer_capacity=1000,
            chunk_steps=100, prefill_steps=200, total_steps=500, seeds=1, progress=False,
            tensorboard=False)


def test_an_unreachable_base_reward_threshold_is_named(tmp_path):
    # probe-constant's r_base is 1 on every step: 0.5 is reached, 2 never.
    exp = resolve(flat_defaults(**TINY, switch="base_reward", gamma_rbase=[0.5, 2.0],
                                curriculum=["rc", "none"]))
    _, history = train(exp, str(tmp_path), progress=False, tensorboard=False)
    stuck = [r["run"] for r in exp.runs if (r["gamma_rbase"], r["curriculum"]) == (2.0, "rc")]
    np.testing.assert_array_equal(history["phase"][-1],
                                  [0 if r["run"] in stuck else 1 for r in exp.runs])
    assert never_switched(exp, history) == [
        f"rcjax: run {stuck[0]} (seed 0) never left phase 0 (switch=base_reward: its highest "
        "chunk r_base 1 is below gamma_rbase=2); it trained on r_base alone (w = 0)"]


def _phase0_history(chunks, runs=1):
    """Hand-made metrics of ``runs`` runs that stay in phase 0 for ``chunks`` chunks."""
    return {"phase": np.zeros((chunks, runs)), "step": np.arange(1, chunks + 1)[:, None]
            * np.full(runs, 100), "r_base": np.full((chunks, runs), 0.25),
            "actor_fit_loss": np.full((chunks, runs), -3.0)}


def test_each_switch_says_what_did_not_hold():
    cases = {
        "fixed": (dict(t_fixed=900), "t_fixed=900 is past its last step 500"),
        "actor_fit": (dict(gamma_fit=-50.0),
                      "actor_fit_loss < gamma_fit=-50 never held on m_fit=20 chunks in a row "
                      "(lowest -3)"),
        "convergence": ({}, "its 5 chunks end before chunk 103, the earliest it can fire"),
    }
    for switch, (extra, why) in cases.items():
        exp = resolve(flat_defaults(**TINY, switch=switch, **extra))
        assert never_switched(exp, _phase0_history(5)) == [
            f"rcjax: run 0 (seed 0) never left phase 0 (switch={switch}: {why}); it trained "
            "on r_base alone (w = 0)"], switch


def test_a_converged_history_that_did_not_switch_names_the_criterion():
    exp = resolve(flat_defaults(**{**TINY, "total_steps": 20_000}))
    (line,) = never_switched(exp, _phase0_history(200))
    assert "slope < eps_slope=0.001 with r_base > baseline_factor=1.5 x its prefill's never " \
           "held on m_slope=10 chunks in a row" in line


def test_switched_runs_and_baselines_are_not_named():
    exp = resolve(flat_defaults(**TINY, switch="fixed", t_fixed=900, curriculum=["none"]))
    assert never_switched(exp, _phase0_history(5)) == []
    exp = resolve(flat_defaults(**TINY, switch="fixed", t_fixed=300))
    history = _phase0_history(5)
    history["phase"][3:] = 1
    assert never_switched(exp, history) == []
