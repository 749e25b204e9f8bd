"""``curriculum=[rc,none]``: the baseline and the curriculum runs of one task in
one vmapped program, each run equal to the same run trained alone."""

import numpy as np
import pytest

from rcjax.config import ConfigError, resolve
from rcjax.defaults import flat_defaults
from rcjax.train import summary, train

# The fixed switch fires inside the budget, so the curriculum runs leave phase 0
# and anneal while the baselines train on w_target from the start.
TINY = dict(env="probe-action", hidden=[16], batch_size=16, buffer_capacity=1000,
            chunk_steps=100, prefill_steps=200, total_steps=700, switch="fixed",
            t_fixed=300, anneal_steps=200, seeds=2, progress=False, tensorboard=False)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("curricula")
    out = {}
    for name, modes in (("joint", ["rc", "none"]), ("rc", "rc"), ("none", "none")):
        exp = resolve(flat_defaults(**TINY, curriculum=modes))
        out[name] = exp, train(exp, str(root / name), progress=False, tensorboard=False)[1]
    return out


def test_the_runs_pair_each_seed_with_both_modes():
    exp = resolve(flat_defaults(**TINY, curriculum=["rc", "none"], w_target=[0.25, 0.5]))
    assert [(r["seed"], r["w_target"], r["curriculum"]) for r in exp.runs] == [
        (0, 0.25, "rc"), (0, 0.25, "none"), (0, 0.5, "rc"), (0, 0.5, "none"),
        (1, 0.25, "rc"), (1, 0.25, "none"), (1, 0.5, "rc"), (1, 0.5, "none")]
    assert exp.train.curriculum.mode == "rc"  # one program; each run's leaf picks
    np.testing.assert_array_equal(exp.hparams.curriculum.rc, [1, 0] * 4)
    # Paired runs share their seed's key.
    keys = np.asarray(exp.keys())
    np.testing.assert_array_equal(keys[0], keys[1])
    assert not np.array_equal(keys[0], keys[4])


def test_one_mode_is_no_sweep_axis():
    for mode, rc in (("rc", 1.0), ("none", 0.0)):
        exp = resolve(flat_defaults(**TINY, curriculum=mode))
        assert exp.train.curriculum.mode == mode and exp.num_runs == 2
        assert all("curriculum" not in r for r in exp.runs)
        np.testing.assert_array_equal(exp.hparams.curriculum.rc, [rc, rc])


@pytest.mark.parametrize("value, message", [
    ([], "curriculum=[] needs at least one of: rc, none"),
    (["rc", "rc"], "curriculum=['rc', 'rc'] names a mode twice"),
    (["rc", "maybe"], "curriculum='maybe' is not allowed; choose one of: rc, none"),
])
def test_a_bad_curriculum_list_is_one_clear_error(value, message):
    with pytest.raises(ConfigError) as e:
        resolve(flat_defaults(**TINY, curriculum=value))
    assert str(e.value) == message


@pytest.mark.parametrize("mode", ["rc", "none"])
def test_each_run_of_the_joint_program_equals_it_trained_alone(trained, mode):
    joint_exp, joint = trained["joint"]
    _, alone = trained[mode]
    cols = [i for i, r in enumerate(joint_exp.runs) if r["curriculum"] == mode]
    assert len(cols) == 2
    assert set(joint) == set(alone)
    for key in joint:  # every metric, to the bit (NaN where no learning happened yet)
        np.testing.assert_array_equal(joint[key][:, cols], alone[key], err_msg=key)


def test_the_baseline_trains_on_w_target_from_the_start_and_the_curriculum_switches(trained):
    exp, joint = trained["joint"]
    none = [i for i, r in enumerate(exp.runs) if r["curriculum"] == "none"]
    rc = [i for i, r in enumerate(exp.runs) if r["curriculum"] == "rc"]
    np.testing.assert_array_equal(joint["w"][:, none], 0.5)
    np.testing.assert_array_equal(joint["phase"][:, none], 1)
    # The switch fires at the end of chunk 3 (step 300, t_fixed), so chunk 4 runs in
    # phase 1; w reaches 0.5 after anneal_steps = 200 more steps.
    np.testing.assert_array_equal(joint["t_switch"][:, rc[0]], [-1, -1, 300, 300, 300, 300, 300])
    np.testing.assert_array_equal(joint["phase"][:, rc[0]], [0, 0, 0, 1, 1, 1, 1])
    np.testing.assert_allclose(joint["w"][:, rc[0]], [0, 0, 0, 0, 0.25, 0.5, 0.5])
    assert not np.allclose(joint["critic_loss"][3:, rc[0]], joint["critic_loss"][3:, none[0]])
    table = summary(exp, joint).splitlines()
    assert table[0].split()[-1] == "curriculum"
    assert [line.split()[-1] for line in table[1:]] == ["rc", "none", "rc", "none"]


def test_a_one_mode_list_is_that_mode_and_the_summary_names_it(trained):
    exp = resolve(flat_defaults(**TINY, curriculum=["none"]))
    assert exp.train.curriculum.mode == "none" and exp.num_runs == 2
    rows = summary(exp, trained["none"][1]).splitlines()[1:]
    assert [line.split()[-1] for line in rows] == ["none", "none"]
