"""``experiments.paper.soft_bound``: the bound is the fixed point of the soft
Bellman backup at the largest reward, and a program's runs are read with their
phase 0, their swept gamma and the prefill chunks that train nothing."""

import csv

import numpy as np
import pytest
import yaml

from experiments.paper import soft_bound

FIELDS = ("chunk", "step", "run", "seed", "curriculum", "w_target", "phase", "t_switch",
          "q_mean", "alpha", "entropy")


def test_the_bound_is_the_fixed_point_of_the_soft_backup():
    # Value iteration of Q <- r_max + gamma (Q + alpha H), the SAC target at the
    # largest reward with this alpha and entropy forever.
    for alpha, entropy, gamma, r_max in [(0.02, -7.0, 0.99, 1.0), (0.3, 2.5, 0.995, 1.0),
                                         (0.1, -1.0, 0.9, 10.0)]:
        q = 0.0
        for _ in range(20_000):
            q = r_max + gamma * (q + alpha * entropy)
        np.testing.assert_allclose(soft_bound.bound(alpha, entropy, gamma, r_max), q,
                                   rtol=1e-9)


def test_the_bound_by_hand():
    # (1 + 0.99 x 0.02 x -7) / 0.01 = (1 - 0.1386) / 0.01
    np.testing.assert_allclose(soft_bound.bound(0.02, -7.0, 0.99), 86.14, rtol=1e-12)
    # TD3 logs no alpha: no entropy term, r_max / (1 - gamma).
    np.testing.assert_allclose(soft_bound.bound(np.nan, np.nan, 0.99), 100.0)
    np.testing.assert_allclose(soft_bound.bound([0.1, np.nan], [-2.0, 5.0], 0.9),
                               [(1 - 0.9 * 0.2) / 0.1, 10.0])


def _program(tmp_path, rows, **settings):
    config = {"env": "PickCubeMO-v1", "curriculum": ["none", "rc"], "gamma": 0.99,
              "switch": "convergence"} | settings
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(config))
    fields = FIELDS + tuple(k for k in rows[0] if k not in FIELDS)
    with open(tmp_path / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fields)
        w.writeheader()
        w.writerows(rows)
    return str(tmp_path)


def _rows(run, curriculum, q, phase, alpha=0.02, entropy=-7.0, **extra):
    """One run's chunks; the first is a prefill chunk (no update, NaN q_mean)."""
    return [{"chunk": i + 1, "step": 1000 * (i + 1), "run": run, "seed": 5, "w_target": 0.25,
             "curriculum": curriculum, "phase": p, "t_switch": -1, "q_mean": qi,
             "alpha": "nan" if i == 0 else alpha, "entropy": "nan" if i == 0 else entropy,
             **extra}
            for i, (qi, p) in enumerate(zip(["nan", *q], [0, *phase]))]


def test_a_program_reads_each_run_and_its_phase_0(tmp_path):
    b = soft_bound.bound(0.02, -7.0, 0.99)  # 86.14
    where = _program(tmp_path, _rows(0, "none", [50, 60, 55, 40], [1] * 4)
                     + _rows(1, "rc", [80, b + 2, b + 5, b + 9], [0, 0, 1, 1]))
    base, rc = soft_bound.critics(where)
    assert (base.curriculum, rc.curriculum, rc.seed) == ("none", "rc", 5)
    np.testing.assert_array_equal(rc.chunk, [2, 3, 4, 5])  # the prefill chunk is left out
    np.testing.assert_allclose(rc.bound, b)
    assert base.largest_excess(phase0=True) is None  # a baseline has no phase 0
    assert base.peak() == (60.0, 3)
    np.testing.assert_allclose(base.largest_excess(), (60 - b, 3))
    # Chunk 4 switched (logged phase 1 after it) but began in phase 0; chunk 5 did not.
    np.testing.assert_allclose(rc.largest_excess(phase0=True), (5.0, 4), atol=1e-9)
    np.testing.assert_allclose(rc.largest_excess(), (9.0, 5), atol=1e-9)
    assert rc.largest_q_after(3000) == pytest.approx(b + 9)
    assert rc.largest_q_after(5000) is None


def test_a_swept_gamma_is_each_runs_own(tmp_path):
    rows = (_rows(0, "rc", [10, 10], [0, 0], gamma=0.9)
            + _rows(1, "rc", [10, 10], [0, 0], gamma=0.99))
    gammas = {c.run: c for c in soft_bound.critics(_program(tmp_path, rows, gamma=[0.9, 0.99]))}
    np.testing.assert_allclose(gammas[0].bound, soft_bound.bound(0.02, -7.0, 0.9))
    np.testing.assert_allclose(gammas[1].bound, soft_bound.bound(0.02, -7.0, 0.99))
    assert gammas[1].swept == {"gamma": 0.99}


def test_a_swept_gamma_without_its_column_is_refused(tmp_path):
    where = _program(tmp_path, _rows(0, "rc", [10], [0]), gamma=[0.9, 0.99])
    with pytest.raises(ValueError, match=r"gamma=\[0.9, 0.99\] is swept"):
        soft_bound.critics(where)


def test_mobile_robot_needs_its_largest_reward(tmp_path):
    where = _program(tmp_path, _rows(0, "rc", [10], [0]), env="mobile-robot")
    with pytest.raises(ValueError, match="env='mobile-robot'.*give r_max"):
        soft_bound.critics(where)
    (c,) = soft_bound.critics(where, r_max=10.0)
    np.testing.assert_allclose(c.bound, soft_bound.bound(0.02, -7.0, 0.99, 10.0))


def test_the_command_prints_each_run(tmp_path, capsys):
    where = _program(tmp_path, _rows(0, "none", [50], [1]) + _rows(1, "rc", [90, 80], [0, 0]))
    soft_bound.main([where, "--after", "2000"])
    out = capsys.readouterr().out.splitlines()
    assert out[1] == ("  run 0 seed 5 none: peak mean Q 50.0 (chunk 2); largest excess in "
                      "phase 0 none, in the run -36.1 (chunk 2); largest mean Q after 2000 none")
    assert out[2] == ("  run 1 seed 5 rc: peak mean Q 90.0 (chunk 2); largest excess in "
                      "phase 0 3.9 (chunk 2), in the run 3.9 (chunk 2); largest mean Q after "
                      "2000 80.0")


@pytest.mark.parametrize("argv, message", [
    (["/no/such/program"], "config.yaml"),
    (["/no/such/program", "--r-max", "inf"], "--r-max=inf: must be a finite reward"),
])
def test_the_command_names_what_is_wrong(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        soft_bound.main(argv)
    assert e.value.code == 2 and message in capsys.readouterr().err
