"""``experiments.paper.switch`` replays the convergence switch from a program's
logged chunk means: on hand-made series whose answer is known, and on every
committed program, where it must land on the step the trainer logged."""

import os
import re

import numpy as np
import pytest

from experiments.paper import switch
from rcjax import curriculum

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(REPO, "experiments", "paper", "results")
PROGRAMS = sorted(os.path.relpath(where, RESULTS) for where, _, files in os.walk(RESULTS)
                  if "config.yaml" in files)
CFG = curriculum.CurriculumConfig()
PARAMS = curriculum.CurriculumParams()


def _replay(r_base):
    return switch.replay_run(CFG, PARAMS, np.asarray(r_base), chunk_steps=1000,
                             prefill_chunks=10)


def test_a_flat_series_above_the_baseline_switches_at_the_earliest_chunk():
    # Prefill mean 0.1; from then on 0.5 > 1.5 x 0.1 and a flat rolling mean.
    slope, streak, phase = _replay([0.1] * 10 + [0.5] * 190)
    first = CFG.earliest_convergence_chunk  # 103: history full at 94, then 10 chunks
    assert np.flatnonzero(phase)[0] == first - 1
    assert np.all(np.isnan(slope[: CFG.history_len - 1]))
    np.testing.assert_allclose(slope[first - 1], 0.0, atol=1e-6)
    np.testing.assert_array_equal(streak[CFG.history_len - 1: first],
                                  np.arange(1, CFG.m_slope + 1))
    assert streak[first:].max() == 0  # phase 1: the criterion is no longer counted


def test_a_rising_or_low_series_never_switches():
    rising = np.concatenate([np.full(10, 0.1), np.linspace(0.1, 1.0, 290)])
    _, streak, phase = _replay(rising)  # slope 0.9 / 290 per chunk > eps_slope 0.001
    assert phase.max() == 0 and streak.max() == 0
    _, streak, phase = _replay([0.1] * 300)  # flat, but not above 1.5 x the baseline
    assert phase.max() == 0 and streak.max() == 0


def test_a_streak_one_chunk_short_is_reported_where_it_ran():
    # Flat from chunk 10 on, but every 10th chunk once the history is full is back at
    # the prefill's 0.1 (not above 1.5 x 0.1): the criterion holds 9 chunks, then breaks.
    r = np.full(400, 0.5)
    r[:10] = 0.1
    r[CFG.history_len - 1 + CFG.m_slope - 1::CFG.m_slope] = 0.1
    slope, streak, phase = _replay(r)
    rep = switch.Replay(run=0, seed=0, step=np.arange(1, 401) * 1000, slope=slope,
                        streak=streak, phase=phase, logged_t_switch=-1)
    assert rep.t_switch == -1
    assert rep.longest_streak() == (CFG.m_slope - 1, CFG.history_len * 1000,
                                    (CFG.history_len + CFG.m_slope - 2) * 1000)


@pytest.mark.parametrize("program", PROGRAMS)
def test_replay_lands_on_the_logged_switch(program):
    runs = switch.replay(os.path.join(RESULTS, program))
    assert runs, f"{program} has no curriculum run"
    for r in runs:
        assert r.t_switch == r.logged_t_switch, f"{program} run {r.run}"
        n, _, last = r.longest_streak()
        if r.t_switch >= 0:  # the streak that fired ends at the switch
            assert (n, last) == (CFG.m_slope, r.t_switch), f"{program} run {r.run}"
        else:
            assert n < CFG.m_slope, f"{program} run {r.run}"


def test_the_reacher_hard_readme_states_the_replayed_streak():
    folder = os.path.join(RESULTS, "cpu-2026-12-23-reacher-hard-td3-500k-1seed")
    (run,) = switch.replay(folder)
    n, first, last = run.longest_streak()
    tail = run.slope[run.phase0][-50:]
    readme = " ".join(open(os.path.join(folder, "README.md")).read().split())
    assert f"at most {n} ({first // 1000}k-{last // 1000}k)" in readme
    stated = re.search(r"slope averaged (\d\.\d+)", readme)
    assert stated and float(stated.group(1)) == round(float(tail.mean()), 3)


def test_a_program_not_on_the_convergence_switch_is_refused(tmp_path):
    folder = os.path.join(RESULTS, PROGRAMS[0])
    for name in os.listdir(folder):
        if name.startswith("metrics"):
            os.symlink(os.path.join(folder, name), tmp_path / name)
    text = open(os.path.join(folder, "config.yaml")).read()
    (tmp_path / "config.yaml").write_text(text.replace("switch: convergence", "switch: fixed"))
    with pytest.raises(ValueError, match="switch='fixed': only switch=convergence"):
        switch.replay(str(tmp_path))


def test_the_command_prints_each_curriculum_run(capsys):
    folder = os.path.join(RESULTS, "cpu-2026-12-23-reacher-hard-td3-500k-1seed")
    switch.main([folder])
    out = capsys.readouterr().out.splitlines()
    assert out[1].startswith("  run 1 seed 0: t_switch logged -1, replayed -1; longest streak "
                             "in phase 0 9 chunks (460000-468000); mean slope over the last 50")


@pytest.mark.parametrize("argv, message", [
    (["/no/such/program"], "config.yaml"),
    ([os.path.join(RESULTS, PROGRAMS[0]), "--last", "0"], "--last=0: must be at least 1"),
])
def test_the_command_names_what_is_wrong(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        switch.main(argv)
    assert e.value.code == 2 and message in capsys.readouterr().err
