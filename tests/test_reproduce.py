"""experiments.paper.reproduce: the paper's experiments as configs, their runner and
their report (SPEC sections 2 and 7)."""

import csv
import dataclasses
import os
import re
import shutil

import jax
import numpy as np
import pytest
import yaml
from cli_run import cpu_env, group_commands, wait_for_rows
from scipy.signal import savgol_filter

import envs
from envs.host import usable_cpus
from experiments.paper import estimate, reproduce
from rcjax import provenance
from rcjax.config import CHOICES, ConfigError, resolve

EXPERIMENTS = reproduce.names()


def test_every_paper_figure_and_table_has_a_config():
    assert EXPERIMENTS == ["fig_ms_weights", "fig_rc_improve", "fig_resets",
                           "fig_reward_formulations", "fig_switch", "fig_transition"]


@pytest.fixture(scope="module")
def compose():
    """Hydra's composition of rcjax.train's config, as the CLI makes it."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import OmegaConf

    import rcjax

    conf = os.path.join(os.path.dirname(rcjax.__file__), "conf")
    with initialize_config_dir(conf, version_base=None):
        yield lambda overrides: OmegaConf.to_container(
            hydra_compose("config", overrides=overrides), resolve=True)


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_every_job_is_a_valid_rcjax_config(name, compose):
    """Each job resolves as rcjax.train would resolve it, with one env of each
    family in the experiment (and every env that has its own overrides)."""
    exp = reproduce.load(name)
    assert set(exp.envs) <= set(envs.names()), name
    firsts = {}
    for env in exp.envs:
        firsts.setdefault(envs.family(env), env)
    for env in sorted(set(firsts.values()) | set(exp.per_env)):
        for job in exp.jobs:
            args = exp.overrides(env, job) + ["run_dir=/unused"]
            try:
                resolve(compose(args))
            except ConfigError as e:
                pytest.fail(f"{name}, {env}, {job}: {e}")


def test_overrides_are_applied_in_order_and_dirs_are_safe_names(tmp_path):
    exp = reproduce.load("fig_rc_improve")
    args = exp.overrides("mobile-robot", "RC-TD3", ["total_steps=1000"])
    assert args == ["env=mobile-robot", "seeds=3", "w_target=[0.25,0.5,0.75]",
                    "algo=td3", "curriculum=rc", "total_steps=1000"]
    # A key given again (``--seed``'s seeds=1, a --set) replaces the earlier one.
    assert exp.overrides("mobile-robot", "SAC", ["seeds=1", "curriculum=rc", "seed=2"]) == [
        "env=mobile-robot", "w_target=[0.25,0.5,0.75]", "algo=sac", "seeds=1",
        "curriculum=rc", "seed=2"]
    # The DM Control tasks take their family's overrides: r_aux on the table's scale.
    assert exp.overrides("walker-run", "SAC") == [
        "env=walker-run", "seeds=3", "aux_formulation=normalized", "algo=sac", "curriculum=none"]
    exp = reproduce.load("fig_resets")
    assert exp.run_dir("r", "finger-spin", "RC-SAC reset buffer") == \
        os.path.join("r", "fig_resets", "finger-spin", "RC-SAC_reset_buffer")


def test_jobs_that_differ_only_in_their_curriculum_are_one_program():
    exp = reproduce.load("fig_rc_improve")
    assert [(p.label, p.jobs) for p in exp.programs()] == [
        ("SAC+RC-SAC", {"none": "SAC", "rc": "RC-SAC"}),
        ("TD3+RC-TD3", {"none": "TD3", "rc": "RC-TD3"})]
    assert exp.program_overrides("walker-run", exp.programs()[1], ["total_steps=1000"]) == [
        "env=walker-run", "seeds=3", "aux_formulation=normalized", "algo=td3",
        "total_steps=1000", "curriculum=[none,rc]"]
    resets = reproduce.load("fig_resets")
    assert [p.label for p in resets.programs()] == [
        "RC-SAC+SAC", "RC-SAC reset buffer", "RC-SAC reset networks"]
    assert resets.run_dir("r", "finger-spin", "RC-SAC+SAC") == \
        os.path.join("r", "fig_resets", "finger-spin", "RC-SAC+SAC")
    # A job that names no curriculum (the switch variants) is a program of its own.
    switch = reproduce.load("fig_switch")
    assert [p.label for p in switch.programs()] == list(switch.jobs)


def test_an_unknown_experiment_fails_in_one_line(capsys):
    assert reproduce.main(["run", "fig_nope", "--dry-run"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("reproduce: error: experiment 'fig_nope' is not known; allowed: ")
    assert "fig_resets" in err and "\n" not in err


def test_a_bad_override_fails_in_one_line_before_any_program_starts(tmp_path, capsys):
    argv = ["run", "fig_rc_improve", "--env", "walker-run", "--root", str(tmp_path),
            "--set", "total_steps=2000"]
    assert reproduce.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("reproduce: error: ") and "\n" not in err
    assert "total_steps=2000 is shorter than prefill_steps=10000" in err
    assert not list(tmp_path.iterdir())  # nothing started


def test_run_names_the_device_without_holding_it():
    """A JAX client in the sweep's own process would keep 75 % of a GPU from
    the programs it starts; the device is named by a child process."""
    import subprocess
    import sys

    code = ("from experiments.paper import reproduce; from jax._src import xla_bridge; "
            "print(reproduce.device_name(), xla_bridge.backends_are_initialized())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=cpu_env())
    assert out.stdout.split() == ["cpu", "False"]


def test_smoothing_is_scipys_savitzky_golay_with_the_papers_window():
    y = np.random.default_rng(0).normal(size=500).cumsum()
    np.testing.assert_array_equal(reproduce.smooth(y, 200), savgol_filter(y, 200, 2))
    np.testing.assert_array_equal(reproduce.smooth(y, 100), savgol_filter(y, 100, 2))
    np.testing.assert_array_equal(reproduce.smooth(y[:150], 200), y[:150])  # too short


def test_a_shortened_run_is_smoothed_over_the_same_share_of_its_curve():
    # 200 chunks over the paper's 2M steps; a 200k-step run spans a tenth of it.
    assert reproduce.smooth_window(200, 2_000_000, 2_000_000) == 200
    assert reproduce.smooth_window(200, 200_000, 2_000_000) == 20
    assert reproduce.smooth_window(200, 500_000, 2_000_000) == 50
    assert reproduce.smooth_window(100, 3_000_000, 2_000_000) == 100  # never above the paper's
    assert reproduce.smooth_window(200, 5_000, 2_000_000) == 1  # smooth() leaves it raw
    y = np.random.default_rng(1).normal(size=200).cumsum()
    np.testing.assert_array_equal(reproduce.smooth(y, 1), y)


def _write_run(run_dir, rows):
    os.makedirs(run_dir)
    with open(os.path.join(run_dir, "config.yaml"), "w") as f:
        yaml.safe_dump({"total_steps": max(r["step"] for r in rows)}, f)
    with open(os.path.join(run_dir, "metrics.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def test_report_means_the_last_steps_then_seeds(tmp_path):
    """Hand-computed: chunks of 1000 steps, the last 2000 steps are chunks 5
    and 6; seed s, chunk c has r_base = 10 s + c and r_aux = -c."""
    exp = reproduce.Experiment(
        name="synthetic", title="Synthetic", envs=("walker-run",),
        jobs={"A": (), "B one": ()}, metrics=("r_base", "r_w=0.5", "success_rate"),
        smooth=5, last_steps=2000)
    for job, offset in (("A", 0.0), ("B one", 100.0)):
        _write_run(exp.run_dir(str(tmp_path), "walker-run", job), [
            {"chunk": c, "step": 1000 * c, "run": s, "seed": s, "w_target": 0.5,
             "r_base": 10 * s + c + offset, "r_aux": -c, "success_rate": ""}
            for c in range(1, 7) for s in range(2)])
    path = reproduce.report(exp, str(tmp_path))
    groups, missing = reproduce.collect(exp, str(tmp_path))
    assert missing == []
    assert groups[("walker-run", "A", 0.5)]["final"]["r_base"] == [5.5, 15.5]
    # r_w at w = 0.5: (r_base + r_aux) / 2 = 5 s (+ offset / 2), whatever the chunk.
    assert groups[("walker-run", "B one", 0.5)]["final"]["r_w=0.5"] == [50.0, 55.0]
    text = open(path).read()
    assert "Shortened" not in text
    std = np.std([5.5, 15.5], ddof=1)  # 7.071
    # 6,000 of walker-run's 2M steps: every cell says it is shortened.
    assert f"| walker-run | 10.500 ± {std:.3f}* | 110.500 ± {std:.3f}* |" in text
    assert "| walker-run | 2.500 ± 3.536* | 52.500 ± 3.536* |" in text
    assert "Cells marked * are shortened runs: 6,000 of the protocol's 2,000,000 steps per run." \
        in text
    # No success rate on DM Control: no row and no plot.
    assert text.split("## success_rate")[1].strip() == "No run logs it."
    assert os.path.exists(tmp_path / "synthetic" / "r_base.png")
    assert os.path.exists(tmp_path / "synthetic" / "r_w0.5.png")
    assert not os.path.exists(tmp_path / "synthetic" / "success_rate.png")


def _write_flat_runs(exp, root, columns):
    """Each job of ``exp`` on walker-run: seeds 0 and 1, six 1000-step chunks of
    r_base 1, and the ``columns(job, seed, chunk)`` of each row."""
    for job in exp.jobs:
        _write_run(exp.run_dir(str(root), "walker-run", job), [
            {"chunk": c, "step": 1000 * c, "run": s, "seed": s, "w_target": 0.5, "r_base": 1.0,
             **columns(job, s, c)} for c in range(1, 7) for s in range(2)])


def test_a_cell_with_a_run_that_went_non_finite_is_marked_and_named(tmp_path):
    # Seed 1 of job A fails in chunk 4: its networks froze there, and its
    # numbers stay in the mean, so the cell says so.
    exp = reproduce.Experiment(name="nan", title="NaN", envs=("walker-run",),
                               jobs={"A": (), "B": ()}, metrics=("r_base",), last_steps=2000)
    _write_flat_runs(exp, tmp_path, lambda job, s, c: {
        "failed": float(job == "A" and s == 1 and c >= 4)})
    text = open(reproduce.report(exp, str(tmp_path))).read()
    assert "| walker-run | 1.000 ± 0.000*† | 1.000 ± 0.000* |" in text
    assert ("Cells marked † hold a run that went non-finite; it kept its last finite networks "
            "from then on, and its numbers are in the cell's mean: walker-run A, seed 1 at "
            "step 4,000.") in text
    assert "‡" not in text and "Switch steps" not in text  # no t_switch column: no switch


def test_switch_steps_are_listed_and_a_curriculum_run_that_never_switched_is_marked(tmp_path):
    # Job RC: seed 0 switches at step 3,000, seed 1 never (phase 0, t_switch -1
    # throughout). Job base: baselines, t_switch 0, neither listed nor marked.
    exp = reproduce.Experiment(name="sw", title="Switch", envs=("walker-run",),
                               jobs={"RC": (), "base": ()}, metrics=("r_base",),
                               last_steps=2000)
    _write_flat_runs(exp, tmp_path, lambda job, s, c: {
        "t_switch": 0 if job == "base" else (3000 if s == 0 and c >= 3 else -1)})
    text = open(reproduce.report(exp, str(tmp_path))).read()
    assert "| walker-run | 1.000 ± 0.000*‡ | 1.000 ± 0.000* |" in text
    assert text.count("‡") == 2  # the cell and the sentence saying what it means
    assert ("Switch steps of the curriculum runs (t_switch, by seed): walker-run RC 3,000, "
            "never. Cells marked ‡ hold a curriculum run that never left phase 0: it trained "
            "on r_base alone (w = 0) throughout.") in text


def test_a_curriculum_run_still_annealing_at_its_end_is_marked_with_its_w(tmp_path):
    # Job RC, w rising 0.2 a chunk after the switch: seed 0 switched at 2,000
    # and reached w_target 0.5 in chunk 5; seed 1 switched at 4,000 and ends
    # (chunk 6) at w = 0.4. Baselines sit at w_target.
    exp = reproduce.Experiment(name="an", title="Annealing", envs=("walker-run",),
                               jobs={"RC": (), "base": ()}, metrics=("r_base",),
                               last_steps=2000)

    def columns(job, s, c):
        if job == "base":
            return {"t_switch": 0, "w": 0.5}
        t = 2000 if s == 0 else 4000
        return {"t_switch": t if 1000 * c >= t else -1,
                "w": min(0.5, max(0.0, 0.2 * (c - t // 1000)))}

    _write_flat_runs(exp, tmp_path, columns)
    text = open(reproduce.report(exp, str(tmp_path))).read()
    assert "| walker-run | 1.000 ± 0.000*§ | 1.000 ± 0.000* |" in text
    assert ("Cells marked § hold a curriculum run that switched but had not reached w_target "
            "at its last chunk, so its last steps trained on a smaller w: walker-run RC, "
            "seed 1 at w = 0.400.") in text
    assert "‡" not in text


TINY = ["hidden=[16]", "batch_size=16", "buffer_capacity=1000", "chunk_steps=100",
        "prefill_steps=200", "progress=false", "compile_cache=null", "tensorboard=false"]


def test_run_trains_skips_what_is_done_resumes_what_is_not_and_reports(tmp_path, capsys):
    exp = reproduce.Experiment(
        name="tiny", title="Tiny", envs=("probe-action",),
        jobs={"RC-SAC": ("curriculum=rc",)}, common=("seeds=2", *TINY),
        smooth=5, last_steps=200)
    root = str(tmp_path)
    run_dir = exp.run_dir(root, "probe-action", "RC-SAC")
    assert reproduce.run(exp, root, ["total_steps=300"]) == 0
    assert reproduce._last_step(run_dir) == 300
    capsys.readouterr()
    assert reproduce.run(exp, root, ["total_steps=300"]) == 0
    assert capsys.readouterr().out.strip() == f"done already: {run_dir}"
    # Started again for longer: a resume, which keeps the first 300 steps' rows.
    assert reproduce.commands(exp, root, ["total_steps=500"])[0][1] == \
        [f"resume={run_dir}", "total_steps=500"]
    capsys.readouterr()
    assert reproduce.run(exp, root, ["total_steps=500", "seeds=5"]) == 0
    assert f"resuming {run_dir} with its own config.yaml; not applied: seeds=5" in \
        capsys.readouterr().err
    with open(os.path.join(run_dir, "metrics.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    assert sorted({int(r["step"]) for r in rows}) == [100, 200, 300, 400, 500]
    assert sorted({r["seed"] for r in rows}) == ["0", "1"]
    # The report's cell, recomputed here from the CSV: steps 400 and 500.
    finals = [np.mean([float(r["r_base"]) for r in rows
                       if r["seed"] == s and int(r["step"]) > 300]) for s in ("0", "1")]
    text = open(reproduce.report(exp, root)).read()
    # 500 of the probe family's 20,000 steps: marked shortened; and 5 chunks end
    # before the convergence switch can fire, so the curriculum runs never switched.
    assert f"| probe-action | {np.mean(finals):.3f} ± {np.std(finals, ddof=1):.3f}*‡ |" in text
    assert "(t_switch, by seed): probe-action RC-SAC never, never." in text
    # What trained it, from provenance.yaml: the start and the resume.
    cpu = f"CPU {provenance.cpu_model()}; " if provenance.cpu_model() else ""
    assert (f"- probe-action/RC-SAC: 2 processes (a start and 1 resume); "
            f"1 x cpu; {usable_cpus()} CPU cores; {cpu}jax {jax.__version__}; flax ") in text



def test_seed_parts_train_one_seed_each_and_report_as_the_whole_program(tmp_path, capsys):
    """``run --seed 0 1``: a program per seed in ``<program>/seed<K>/``; the
    report gathers them into the cells one program of both seeds fills, with
    the same numbers to its 3 decimals on this short probe (a run of a
    program of another size equals it to float32 rounding, README "Sweeps")."""
    exp = reproduce.Experiment(
        name="parts", title="Parts", envs=("probe-action",),
        jobs={"SAC": ("curriculum=none",), "RC-SAC": ("curriculum=rc",)},
        common=("seeds=3", "switch=fixed", "t_fixed=200", *TINY), smooth=5, last_steps=200)
    parts, whole = str(tmp_path / "parts"), str(tmp_path / "whole")
    program = exp.run_dir(parts, "probe-action", "SAC+RC-SAC")
    assert [d for d, _ in reproduce.commands(exp, parts, ["total_steps=300"], seeds=[0, 1])] \
        == [os.path.join(program, "seed0"), os.path.join(program, "seed1")]
    assert reproduce.run(exp, parts, ["total_steps=300"], seeds=[0, 1]) == 0
    for k in (0, 1):
        with open(os.path.join(program, f"seed{k}", "config.yaml")) as f:
            config = yaml.safe_load(f)
        assert (config["seed"], config["seeds"]) == (k, 1)
    capsys.readouterr()
    assert reproduce.run(exp, parts, ["total_steps=300"], seeds=[1]) == 0
    assert capsys.readouterr().out.strip() == f"done already: {program}/seed1"
    assert reproduce.run(exp, whole, ["total_steps=300", "seeds=2"]) == 0
    gathered, joint = (open(reproduce.report(exp, root)).read() for root in (parts, whole))
    assert "seeds per cell: 2." in gathered
    for metric in ("r_base", "r_w_target"):
        table = _tables_of(gathered)[metric]
        assert table == _tables_of(joint)[metric] and "± " in table
    assert "- probe-action/SAC+RC-SAC/seed0: 1 process;" in gathered
    assert "- probe-action/SAC+RC-SAC/seed1: 1 process;" in gathered
    # --seed sets the seeds itself.
    with pytest.raises(reproduce.ReproduceError, match="drop seed= and seeds= from --set"):
        reproduce.commands(exp, parts, ["seeds=2"], seeds=[0])
    with pytest.raises(reproduce.ReproduceError, match=r"--seed \[1, 1\] must be distinct"):
        reproduce.commands(exp, parts, [], seeds=[1, 1])


def _tables_of(report: str) -> dict:
    """The report's table under each ``## metric`` heading."""
    return {part.split("\n", 1)[0]: "\n".join(
        line for line in part.splitlines() if line.startswith("|"))
        for part in report.split("## ")[1:]}


def test_seed_parts_of_one_cell_must_differ_only_in_their_seeds(tmp_path):
    exp = reproduce.Experiment(name="mixed", title="Mixed", envs=("walker-run",),
                               jobs={"A": ()}, metrics=("r_base",), last_steps=1000)
    program = exp.run_dir(str(tmp_path), "walker-run", "A")

    def part(name, seed, chunks=2, **config):
        _write_run(os.path.join(program, name), [
            {"chunk": c, "step": 1000 * c, "run": 0, "seed": seed, "w_target": 0.5,
             "r_base": float(seed)} for c in range(1, chunks + 1)])
        with open(os.path.join(program, name, "config.yaml"), "w") as f:
            yaml.safe_dump({"total_steps": 1000 * chunks, "seed": seed, "lr_critic": 3e-4,
                            "run_dir": os.path.join(program, name), **config}, f)

    part("seed0", 0)
    part("seed1", 1, checkpoint_every=7)  # where and how often it saved: no matter
    groups, _ = reproduce.collect(exp, str(tmp_path))
    assert groups["walker-run", "A", 0.5]["final"]["r_base"] == [0.0, 1.0]
    part("seed2", 2, lr_critic=1e-3)
    with pytest.raises(reproduce.ReproduceError,
                       match=r"seed2 and .*seed0 are parts of one program but differ in "
                             r"lr_critic \(0\.001 against 0\.0003\)"):
        reproduce.collect(exp, str(tmp_path))
    shutil.rmtree(os.path.join(program, "seed2"))
    part("seed3", 3, chunks=3)
    with pytest.raises(reproduce.ReproduceError, match="differ in total_steps"):
        reproduce.collect(exp, str(tmp_path))
    shutil.rmtree(os.path.join(program, "seed3"))
    part("seed4", 4, chunks=1, total_steps=2000)  # configured alike, but unfinished
    with pytest.raises(reproduce.ReproduceError,
                       match=r"seed4 logged 1 chunks to step 1,000 and its other seeds 2 to "
                             r"2,000; a cell's seeds must log the same chunks"):
        reproduce.collect(exp, str(tmp_path))
    shutil.rmtree(os.path.join(program, "seed4"))
    part("seed10", 1)  # a seed logged twice
    with pytest.raises(reproduce.ReproduceError,
                       match=r"walker-run A w_target 0.5: seed 1 is in both .*seed1 and "
                             r".*seed10"):
        reproduce.collect(exp, str(tmp_path))

def test_made_with_names_what_the_record_misses_and_each_value_once(tmp_path):
    run_dir = str(tmp_path)
    assert reproduce.made_with(run_dir) is None
    (tmp_path / "config.yaml").write_text("chunk_steps: 1000\n")
    gpu = {"packages": {"jax": "0.11.0", "mujoco": "3.3.1"}, "devices": ["gpu: NVIDIA H200"],
           "host": {"cpu_count": 16, "cpus_usable": 16}}
    cpu = {"packages": {"jax": "0.10.2", "mujoco": "3.3.1", "mani_skill": "3.0.1"},
           "devices": ["cpu: cpu"], "host": {"cpu_count": 2}}  # before cpus_usable was kept
    (tmp_path / "provenance.yaml").write_text(yaml.safe_dump(
        [dict(gpu, from_chunk=120), dict(gpu, from_chunk=144), dict(cpu, from_chunk=160)]))
    assert reproduce.made_with(run_dir) == (
        "3 processes from step 120,000 (the steps before it: not recorded); "
        "1 x gpu: NVIDIA H200, 1 x cpu; 16, 2 CPU cores; jax 0.11.0, 0.10.2; mujoco 3.3.1; "
        "mani_skill 3.0.1")
    # The CPU's model where a process recorded it.
    epyc = dict(cpu, host={"cpu_count": 2, "cpus_usable": 2,
                           "cpu": "AMD EPYC (family 25, model 1; avx2)"})
    (tmp_path / "provenance.yaml").write_text(yaml.safe_dump(
        [dict(cpu, from_chunk=0), dict(epyc, from_chunk=50)]))
    assert reproduce.made_with(run_dir) == (
        "2 processes (a start and 1 resume); 1 x cpu; 2 CPU cores; "
        "CPU not recorded, AMD EPYC (family 25, model 1; avx2); jax 0.10.2; mujoco 3.3.1; "
        "mani_skill 3.0.1")


def test_a_misspelt_key_in_a_config_fails_in_one_line(tmp_path, monkeypatch, capsys):
    (tmp_path / "fig_typo.yaml").write_text(
        "title: t\nenvs: [walker-run]\njobs:\n  A: [reset_bufer=true]\n")
    monkeypatch.setattr(reproduce, "PAPER_DIR", str(tmp_path))
    assert reproduce.main(["run", "fig_typo", "--dry-run"]) == 2
    err = capsys.readouterr().err.strip()
    assert "fig_typo.yaml: unknown key 'reset_bufer'; allowed keys: " in err
    assert "\n" not in err


def test_a_partial_experiment_reports_what_has_run_and_names_the_rest(tmp_path):
    exp = reproduce.Experiment(name="part", title="Part", envs=("walker-run", "cheetah-run"),
                               jobs={"A": ()}, metrics=("r_base",), last_steps=5000)
    with pytest.raises(reproduce.ReproduceError, match="no run of part under .* has metrics"):
        reproduce.report(exp, str(tmp_path))
    _write_run(exp.run_dir(str(tmp_path), "walker-run", "A"), [
        {"chunk": 1, "step": 1000, "run": 0, "seed": 0, "w_target": 0.5, "r_base": 2.0}])
    text = open(reproduce.report(exp, str(tmp_path))).read()
    assert "Not run yet (1, left out): cheetah-run/A." in text
    assert "**Shortened**: runs of 1,000 steps or fewer are averaged over the whole run" in text
    assert "| walker-run | 2.000 (1 seed)* |" in text


def test_a_joint_program_trains_both_jobs_and_the_report_splits_them(tmp_path):
    exp = reproduce.Experiment(
        name="joint", title="Joint", envs=("probe-action",),
        jobs={"SAC": ("curriculum=none",), "RC-SAC": ("curriculum=rc",)},
        common=("seeds=2", "switch=fixed", "t_fixed=300", *TINY), smooth=5, last_steps=200)
    root = str(tmp_path)
    assert [p.label for p in exp.programs()] == ["SAC+RC-SAC"]
    assert reproduce.run(exp, root, ["total_steps=500"]) == 0
    run_dir = exp.run_dir(root, "probe-action", "SAC+RC-SAC")
    with open(os.path.join(run_dir, "metrics.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    assert {(r["seed"], r["curriculum"]) for r in rows} == {
        ("0", "none"), ("0", "rc"), ("1", "none"), ("1", "rc")}
    text = open(reproduce.report(exp, root)).read()
    cells = []
    for mode in ("none", "rc"):  # the report's columns: SAC, then RC-SAC
        finals = [np.mean([float(r["r_base"]) for r in rows if r["seed"] == s
                           and r["curriculum"] == mode and int(r["step"]) > 300])
                  for s in ("0", "1")]
        cells.append(f"{np.mean(finals):.3f} ± {np.std(finals, ddof=1):.3f}*")
    # RC-SAC switched at 300 (t_fixed) and anneals over 200k steps: still annealing (§).
    assert f"| probe-action | {cells[0]} | {cells[1]}§ |" in text


def test_jobs_run_programs_side_by_side_with_the_same_results(tmp_path, capsys):
    exp = reproduce.Experiment(
        name="two", title="Two", envs=("probe-action",),
        jobs={"A": ("w_target=0.25",), "B": ("w_target=0.5",)}, common=TINY)
    root = str(tmp_path / "together")
    assert reproduce.run(exp, root, ["total_steps=300"], jobs=2, progress_every=0.5) == 0
    out = capsys.readouterr().out
    assert out.startswith("2 program(s) to run, 2 at a time, on cpu.")
    # While they run, a line now and then gives each one's steps.
    lines = [line for line in out.splitlines() if line.startswith("progress (0:00 h): ")]
    assert any(re.search(r"probe-action/A (starting|\d+/300)", line) for line in lines)
    alone = reproduce.Experiment(name="two", title="Two", envs=("probe-action",),
                                 jobs={"B": ("w_target=0.5",)}, common=TINY)
    assert reproduce.run(alone, str(tmp_path / "alone"), ["total_steps=300"]) == 0
    for job in ("A", "B"):
        run_dir = exp.run_dir(root, "probe-action", job)
        assert f"finished: {run_dir}" in out
        assert os.path.getsize(os.path.join(run_dir, "output.log")) > 0
        assert reproduce._last_step(run_dir) == 300
    same = [open(os.path.join(exp.run_dir(r, "probe-action", "B"), "metrics.csv")).read()
            for r in (root, str(tmp_path / "alone"))]
    assert same[0] == same[1]
    with pytest.raises(reproduce.ReproduceError, match="--jobs 0 must be an integer >= 1"):
        reproduce.run(exp, root, jobs=0)


def test_the_progress_line_gives_each_running_programs_steps(tmp_path):
    base = tmp_path / "fig"
    _write_run(str(base / "walker-run" / "P"), [{"step": s, "run": 0} for s in (1000, 120000)])
    with open(base / "walker-run" / "P" / "config.yaml", "w") as f:
        yaml.safe_dump({"total_steps": 500000}, f)
    status = {str(base / "walker-run" / "P"): "running",
              str(base / "cheetah-run" / "P"): "running",  # nothing written yet
              str(base / "finger-spin" / "P"): "queued", str(base / "fish-swim" / "P"): "ended"}
    assert reproduce.progress_line(status, str(base), 3720.0) == (
        "progress (1:02 h): walker-run/P 120k/500k, cheetah-run/P starting; 1 queued, 1 ended")


def test_a_program_that_stopped_before_its_first_checkpoint_starts_afresh(tmp_path, capsys):
    # As one that ran out of device memory while it started: config.yaml and
    # a log are there, no checkpoint, so there is nothing to resume.
    exp = reproduce.Experiment(name="fresh", title="Fresh", envs=("probe-action",),
                               jobs={"A": ()}, common=TINY)
    root = str(tmp_path)
    run_dir = exp.run_dir(root, "probe-action", "A")
    os.makedirs(os.path.join(run_dir, "checkpoints"))
    with open(os.path.join(run_dir, "config.yaml"), "w") as f:
        yaml.safe_dump({"total_steps": 300}, f)
    assert reproduce.commands(exp, root, ["total_steps=300"])[0][1][-1] == f"run_dir={run_dir}"
    assert reproduce.run(exp, root, ["total_steps=300"]) == 0
    assert f"starting {run_dir} afresh: it stopped before its first checkpoint" in \
        capsys.readouterr().err
    assert reproduce._last_step(run_dir) == 300
    assert reproduce.commands(exp, root, ["total_steps=300"])[0][1] is None


def _fake_programs(monkeypatch, wait):
    """reproduce's programs replaced by stand-ins whose ``wait()`` returns
    ``wait(process)``; returns the stand-ins, in the order they started."""
    started = []

    class Process:
        def __init__(self, cmd, **kwargs):
            self.cmd, self.signals = cmd, []
            started.append(self)

        def wait(self):
            return wait(self)

        def poll(self):
            return None

        def send_signal(self, signum):
            self.signals.append(signum)

    monkeypatch.setattr(reproduce.subprocess, "Popen", Process)
    monkeypatch.setattr(reproduce, "device_name", lambda: "cpu")  # its own child, not a program
    return started


def test_a_program_stopped_by_ctrl_c_is_named_and_counts_as_unfinished(tmp_path, monkeypatch,
                                                                      capsys):
    import signal
    import threading
    import time

    exp = reproduce.Experiment(name="stop", title="Stop", envs=("probe-action",),
                               jobs={"A": ("w_target=0.25",), "B": ("w_target=0.5",)},
                               common=TINY)

    def ctrl_c(process):  # the terminal's Ctrl-C reaches reproduce and the program
        time.sleep(0.2)
        signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
        time.sleep(0.5)
        return reproduce.STOPPED

    started = _fake_programs(monkeypatch, ctrl_c)
    # Python's own Ctrl-C handler, whatever an earlier test in this process left.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        assert reproduce.run(exp, str(tmp_path), ["total_steps=300"]) == 2
    finally:
        signal.signal(signal.SIGINT, previous)
    out, err = capsys.readouterr()
    assert len(started) == 1  # B, still waiting, is not started
    # The program had the Ctrl-C itself, and a SIGTERM after it changes nothing;
    # had only the sweep been sent it (kill -INT), the SIGTERM stops the program.
    assert started[0].signals == [signal.SIGTERM]
    assert f"stopped: {exp.run_dir(str(tmp_path), 'probe-action', 'A')} (checkpointed" in out
    assert err.strip().endswith("reproduce: stopped; run the same command again to resume")


def test_a_program_stopped_while_starting_is_named_stopped_not_failed(tmp_path, monkeypatch,
                                                                     capsys):
    # ``kill <sweep pid>`` while the program still imports JAX, before its own
    # handler is set: the forwarded SIGTERM ends it (-15) with nothing to lose.
    import signal
    import threading
    import time

    exp = reproduce.Experiment(name="stop", title="Stop", envs=("probe-action",),
                               jobs={"A": ("w_target=0.25",), "B": ("w_target=0.5",)},
                               common=TINY)

    def killed_while_starting(process):
        signal.pthread_kill(threading.main_thread().ident, signal.SIGTERM)  # to the sweep
        deadline = time.monotonic() + 10
        while not process.signals and time.monotonic() < deadline:
            time.sleep(0.05)
        return -process.signals[0]

    started = _fake_programs(monkeypatch, killed_while_starting)
    assert reproduce.run(exp, str(tmp_path), ["total_steps=300"]) == 2
    out, err = capsys.readouterr()
    assert len(started) == 1 and started[0].signals == [signal.SIGTERM]
    assert f"stopped: {exp.run_dir(str(tmp_path), 'probe-action', 'A')} while starting" in out
    assert "failed:" not in err
    assert err.strip().endswith(reproduce.STOPPED_LINE)


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_program_stopped_alone_stops_the_sweep(tmp_path, monkeypatch, capsys, jobs):
    # SIGTERM to one program (no Ctrl-C here): it checkpoints and exits 130, and
    # the programs still waiting are not started.
    exp = reproduce.Experiment(name="stop", title="Stop", envs=("probe-action",),
                               jobs={k: (f"w_target={w}",) for k, w in
                                     zip("ABCD", (0.125, 0.25, 0.5, 0.75))},
                               common=TINY)
    started = _fake_programs(monkeypatch, lambda process: reproduce.STOPPED)
    assert reproduce.run(exp, str(tmp_path), ["total_steps=300"], jobs=jobs) == 4
    assert 1 <= len(started) <= jobs  # only those already running when the first stopped
    out, err = capsys.readouterr()
    assert out.count("stopped: ") == len(started)
    assert err.strip().endswith("reproduce: stopped; run the same command again to resume")


_SWEEP = """
import signal
import sys
from experiments.paper import reproduce
signal.signal(signal.SIGINT, signal.default_int_handler)  # as at a terminal, whatever is inherited
exp = reproduce.Experiment(name="term", title="Term", envs=("probe-action",),
                           jobs={"A": ("w_target=0.25",), "B": ("w_target=0.5",)},
                           common=%r)
sys.exit(reproduce.run(exp, %r, ["total_steps=1000000", "checkpoint_every=100000"]))
"""


@pytest.mark.parametrize("signum", ["SIGTERM", "SIGINT"])  # kill <pid>; kill -INT <pid>
def test_a_stop_signal_to_the_sweep_alone_stops_its_program_with_a_checkpoint(tmp_path, signum):
    # The signal reaches the sweep alone, not its programs, which would
    # otherwise train on with nobody waiting for them.
    import signal
    import subprocess
    import sys

    root = str(tmp_path)
    exp = reproduce.Experiment(name="term", title="Term", envs=("probe-action",),
                               jobs={"A": ("w_target=0.25",), "B": ("w_target=0.5",)},
                               common=TINY)  # as _SWEEP's
    a, b = (exp.run_dir(root, "probe-action", j) for j in "AB")
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    sweep = subprocess.Popen([sys.executable, "-c", _SWEEP % (TINY, root)], cwd=repo,
                             env=cpu_env(), text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             start_new_session=True)
    wait_for_rows(sweep, os.path.join(a, "metrics.csv"), 3, timeout=300)
    assert "rcjax.train" in group_commands(sweep.pid)  # A is training
    sweep.send_signal(getattr(signal, signum))  # the sweep alone
    out, err = sweep.communicate(timeout=300)
    assert sweep.returncode == 2, err  # two programs unfinished
    assert f"stopped: {a} (checkpointed" in out
    assert err.strip().endswith(reproduce.STOPPED_LINE)
    assert "rcjax.train" not in group_commands(sweep.pid)  # nothing left training
    assert not os.path.exists(b)  # B, still waiting, never started
    assert os.listdir(os.path.join(a, "checkpoints"))
    assert reproduce.commands(exp, root)[0][1][0] == f"resume={a}"


def test_programs_side_by_side_share_the_card_s_memory():
    assert reproduce.memory_share(1, {}) == {}
    assert reproduce.memory_share(2, {}) == {"XLA_PYTHON_CLIENT_PREALLOCATE": "false",
                                             "XLA_PYTHON_CLIENT_MEM_FRACTION": "0.450"}
    assert reproduce.memory_share(4, {})["XLA_PYTHON_CLIENT_MEM_FRACTION"] == "0.225"
    assert reproduce.memory_share(2, {"XLA_PYTHON_CLIENT_MEM_FRACTION": "0.3"}) == {}


def test_the_estimate_interpolates_the_measured_rates_log_log():
    """Hand-computed: 1 run at 100 agent-steps/s, 4 runs at 400 (aggregate);
    2 runs: exp(mean(log 100, log 400)) = 200/s, so 2 x 1000 steps take 10 s
    plus the larger compile (3 s) and the larger init (0.5 s)."""
    rates = [estimate.Rate("card", "walker-run", "mujoco", 1, 100.0, 2.0, init_s=0.5),
             estimate.Rate("card", "walker-run", "mujoco", 4, 400.0, 3.0, init_s=0.25),
             estimate.Rate("card", "walker-run", "fast", 2, 1.0, 0.0),
             estimate.Rate("other", "walker-run", "mujoco", 2, 1.0, 0.0)]
    r = estimate.rate(rates, "card", "walker-run", "mujoco", 2)
    assert r.agent_steps_per_s == pytest.approx(200.0)
    assert estimate.program_seconds(r, 2, 1000) == pytest.approx(13.5)
    # Outside the measured N the nearest end's aggregate rate holds.
    assert estimate.rate(rates, "card", "walker-run", "mujoco", 16).agent_steps_per_s == 400.0
    assert estimate.rate(rates, "card", "cheetah-run", "mujoco", 1) is None
    todo = [("/unused", ["env=walker-run", "seeds=2", "total_steps=1000", "chunk_steps=100",
                         "prefill_steps=100", "run_dir=/unused"]),
            ("/unused", ["env=cheetah-run", "total_steps=1000", "chunk_steps=100",
                         "prefill_steps=100", "run_dir=/unused"])]
    lines = reproduce.estimate_lines(todo, 2, rates=rates, device="card")
    assert lines == [
        "2 program(s) to run, 2 at a time, on card.",
        "estimated wall time of the 1 with a measured rate: 0 min one after another, "
        "about 0 min with 2 at a time if they do not slow each other "
        "(rates: experiments/bench/results)",
        "no measured rate on card for: cheetah-run (mujoco) x1 "
        "(python -m experiments.bench.bench_agent_steps adds one)"]
    assert reproduce._hours(13.0 * 3600) == "13.0 h"
    # Every CPU is "cpu" to JAX: its estimate says whose rates it reads.
    cpu = [dataclasses.replace(r, device="cpu") for r in rates]
    assert reproduce.estimate_lines(todo, 1, rates=cpu, device="cpu", others=[])[2] == \
        "the CPU rates are one machine's; other CPUs differ"


def test_a_cpu_estimate_says_how_far_other_cpus_records_lie_from_its_own():
    """Only records of the same env, physics, algorithm and N pair up; two of
    one N average first."""
    rates = [estimate.Rate("cpu", "walker-run", "mujoco", 2, 100.0, 1.0),
             estimate.Rate("cpu", "walker-run", "mujoco", 2, 300.0, 1.0),
             estimate.Rate("cpu", "cheetah-run", "mujoco", 2, 100.0, 1.0, "td3")]
    others = [estimate.Rate("cpu", "walker-run", "mujoco", 2, 500.0, 1.0),      # 2.5x
              estimate.Rate("cpu", "cheetah-run", "mujoco", 2, 350.0, 1.0, "td3"),  # 3.5x
              estimate.Rate("cpu", "cheetah-run", "mujoco", 2, 1e4, 1.0),  # no SAC of its own
              estimate.Rate("cpu", "walker-run", "mujoco", 1, 1e4, 1.0),   # another N
              estimate.Rate("cpu", "walker-run", "fast", 2, 1e4, 1.0),     # another physics
              estimate.Rate("card", "walker-run", "mujoco", 2, 1e4, 1.0)]  # another device
    assert estimate.spread(rates, others, "cpu") == (2.5, 3.5, 2)
    assert estimate.spread(rates, others[2:], "cpu") is None
    assert reproduce.cpu_rates_line(rates, others) == (
        "the CPU rates are one machine's: on other CPUs the same benchmark measured "
        "2.5-3.5x them (2 records, experiments/bench/other_machines)")
    assert reproduce.cpu_rates_line(rates, others[:1]).endswith(
        "measured 2.5x them (1 record, experiments/bench/other_machines)")
    # The committed records pair up with the committed rates.
    assert estimate.spread(estimate.load_rates(),
                           estimate.load_rates(estimate.OTHER_MACHINES_DIR), "cpu") is not None


def test_the_estimate_takes_the_programs_own_algorithm_where_measured():
    """A TD3 record is used for a TD3 program; with none, SAC's stands in and
    the estimate says so."""
    rates = [estimate.Rate("card", "walker-run", "mujoco", 1, 100.0, 2.0, "sac"),
             estimate.Rate("card", "walker-run", "mujoco", 1, 50.0, 4.0, "td3")]
    assert estimate.rate(rates, "card", "walker-run", "mujoco", 1, "td3").agent_steps_per_s == 50.0
    assert estimate.rate(rates, "card", "walker-run", "mujoco", 1, "sac").agent_steps_per_s == 100.0
    r = estimate.rate(rates[:1], "card", "walker-run", "mujoco", 1, "td3")
    assert (r.agent_steps_per_s, r.algo) == (100.0, "sac")
    todo = [("/unused", ["env=walker-run", "algo=td3", "total_steps=1000", "chunk_steps=100",
                         "prefill_steps=100", "run_dir=/unused"])]
    lines = reproduce.estimate_lines(todo, 1, rates=rates[:1], device="card")
    assert lines[-1] == "no rate of their own algorithm for: walker-run td3 (timed as sac)"


def test_the_estimate_reads_rcjax_s_records_only(tmp_path):
    # bench_brax_sac's records have no "kind"; Brax's rate is not rcjax's.
    import json

    rcjax = {"env": "mobile-robot", "physics": None, "algo": "sac", "runs": 1,
             "agent_steps_per_s": 123.0, "compile_s": 57.0, "device": "cpu"}
    (tmp_path / "suite.jsonl").write_text("\n".join(json.dumps(r) for r in [
        {"kind": "rcjax", **rcjax}, {"kind": "floor", **rcjax, "agent_steps_per_s": 9e9},
        {"kind": "training_run", **rcjax, "agent_steps_per_s": 1.0}]))
    (tmp_path / "brax.json").write_text(json.dumps(
        [{**rcjax, "algo": "brax-sac", "agent_steps_per_s": 113.9}]))
    assert estimate.load_rates(str(tmp_path)) == [
        estimate.Rate("cpu", "mobile-robot", None, 1, 123.0, 57.0, "sac")]
    assert {r.algo for r in estimate.load_rates()} <= set(CHOICES["algo"])


def test_the_estimate_reads_records_of_the_protocol_only(tmp_path):
    """A record at a smaller buffer or at bfloat16 matmuls times another
    program than ``reproduce run``'s; one without the keys predates them (and
    one without ``init_s`` counts no init)."""
    import json

    base = {"env": "walker-run", "physics": "mujoco", "algo": "sac", "runs": 1,
            "compile_s": 1.0, "device": "cpu"}
    (tmp_path / "agent_steps.json").write_text(json.dumps([
        {**base, "agent_steps_per_s": 100.0, "buffer_capacity": 1_000_000,
         "matmul_dtype": "float32", "init_s": 3.0},
        {**base, "agent_steps_per_s": 200.0, "buffer_capacity": 100_000,
         "matmul_dtype": "float32"},
        {**base, "agent_steps_per_s": 300.0, "buffer_capacity": 1_000_000,
         "matmul_dtype": "bfloat16"},
        {**base, "agent_steps_per_s": 50.0}]))
    assert estimate.PROTOCOL == {"buffer_capacity": 1_000_000, "matmul_dtype": "float32"}
    assert [(r.agent_steps_per_s, r.init_s) for r in estimate.load_rates(str(tmp_path))] == \
        [(100.0, 3.0), (50.0, 0.0)]
    assert [r.agent_steps_per_s for r in estimate.load_rates(
        str(tmp_path), {"buffer_capacity": 100_000})] == [200.0, 50.0]
    # The repository's own: its 100k-buffer CPU walker-run records are left out.
    assert not [r for r in estimate.load_rates()
                if (r.device, r.env, r.agent_steps_per_s) == ("cpu", "walker-run", 172.0)]


def test_the_speedup_curve_is_linear_between_the_measured_k_and_capped():
    """Hand values: 1 at n = 1; measured 3 at 1.5 gives 1.25 at 2 and holds
    1.5 beyond 3; a measured value above n is cut to n."""
    curve = estimate.SpeedupCurve(((3, 1.5),))
    assert [curve(n) for n in (1, 2, 3, 5)] == [1.0, 1.25, 1.5, 1.5]
    assert estimate.SpeedupCurve(((2, 0.9), (4, 1.7)))(3) == pytest.approx(1.3)
    assert estimate.SpeedupCurve(((2, 2.5),))(2) == 2.0
    assert str(estimate.SpeedupCurve(((2, 1.88), (4, 2.74)))) == "2 at 1.88x, 4 at 2.74x"


def test_the_speedup_curve_is_the_cards_and_physics_own_and_prefers_long_programs():
    shared = [estimate.Sharing("card", "mujoco", 2, 1.9, 30000),
              estimate.Sharing("card", "mujoco", 2, 1.5, 500000),
              estimate.Sharing("card", "mujoco", 2, 1.7, 500000),
              estimate.Sharing("card", None, 2, 0.9, 500000),
              estimate.Sharing("other", "mujoco", 4, 3.0, 500000)]
    assert estimate.speedup_curve(shared, "card", "mujoco").points == ((2, pytest.approx(1.6)),)
    assert estimate.speedup_curve(shared, "card", None).points == ((2, 0.9),)
    assert estimate.speedup_curve(shared, "card", "fast") is None
    assert estimate.speedup_curve(shared, "nothing", "mujoco") is None


def test_a_sweep_plays_out_k_at_a_time_at_the_measured_pace():
    """Hand-computed. 100, 50 and 80 s alone, 2 at a time, no slowing: the
    50 ends at 50, the 80 starts, the 100 ends at 100, the 80 (30 left) at
    130. With 2 side by side at 1.0x (each at half pace): 100 and 50 s end at
    100 (the 50) and 100 + 50 = 150, as one after the other."""
    assert estimate.sweep_seconds([100.0, 50.0, 80.0], 2) == pytest.approx(130.0)
    assert estimate.sweep_seconds([100.0, 50.0], 2, estimate.SpeedupCurve(((2, 1.0),))) == \
        pytest.approx(150.0)
    assert estimate.sweep_seconds([100.0, 50.0, 80.0], 1) == pytest.approx(230.0)
    assert estimate.sweep_seconds([], 3) == 0.0


def test_the_estimate_with_jobs_uses_the_measured_slowing():
    """Two 1-run walker-run programs of 6000 steps at 100 agent-steps/s (no
    compile): 60 s each, 120 s in a row; measured 2 at 1.5x: each at 0.75
    pace, both end at 80 s (1 min)."""
    rates = [estimate.Rate("card", "walker-run", "mujoco", 1, 100.0, 0.0)]
    todo = [("/unused", ["env=walker-run", "total_steps=6000", "chunk_steps=100",
                         "prefill_steps=100", f"run_dir=/unused{i}"]) for i in range(2)]
    sharing = [estimate.Sharing("card", "mujoco", 2, 1.5, 1000)]
    lines = reproduce.estimate_lines(todo, 2, rates=rates, device="card", sharing=sharing)
    assert lines[1] == ("estimated wall time of the 2 with a measured rate: 2 min one after "
                        "another, about 1 min with 2 at a time (programs side by side on this "
                        "card, measured: 2 at 1.50x one alone) (rates: experiments/bench/results)")
    lines = reproduce.estimate_lines(todo, 2, rates=rates, device="card", sharing=[])
    assert lines[1].endswith("about 1 min with 2 at a time if they do not slow each other "
                             "(rates: experiments/bench/results)")


def test_the_sharing_records_are_read_apart_from_the_rates(tmp_path):
    import json

    rec = {"kind": "jobs", "device": "card", "physics": "mujoco", "jobs": 3, "speedup": 1.72,
           "steps": 500000}
    (tmp_path / "jobs.jsonl").write_text(json.dumps(rec) + "\n" + json.dumps(
        {"kind": "rcjax", "env": "walker-run", "runs": 1, "agent_steps_per_s": 5.0,
         "device": "card"}))
    assert estimate.load_sharing(str(tmp_path)) == [
        estimate.Sharing("card", "mujoco", 3, 1.72, 500000)]
    assert [r.env for r in estimate.load_rates(str(tmp_path))] == ["walker-run"]
    # The repository's own: three host-physics programs on an H100.
    h100 = estimate.speedup_curve(estimate.load_sharing(), "NVIDIA H100 80GB HBM3", "mujoco")
    assert h100 is not None and h100(3) == pytest.approx(1.72)
    # And an H200's, the mean of three pairs: reacher SAC at 607 and 600 per
    # run (749 and 834 alone), ball_in_cup-catch and fish-upright SAC at 397
    # and 390 (571 and 514 alone), reacher TD3 at 623 and 630 (740 and 692).
    h200 = estimate.speedup_curve(estimate.load_sharing(), "NVIDIA H200", "mujoco")
    pairs = (607 / 749.3 + 600 / 834.1, 396.7 / 571.2 + 390.0 / 513.6,
             623.3 / 739.8 + 630.0 / 691.6)
    assert h200 is not None and h200(2) == pytest.approx(sum(pairs) / 3, abs=0.005)


def test_the_report_prints_the_papers_value_beside_ours(tmp_path):
    exp = reproduce.Experiment(
        name="beside", title="Beside", envs=("walker-run", "mobile-robot"),
        jobs={"SAC": (), "RC-SAC": ()}, metrics=("r_w_target",), last_steps=1000,
        paper={"metric": "r_w_target", "w_target": {"mobile-robot": 0.75},
               "values": {"walker-run": {"SAC": "0.45 ± 0.00"},
                          "mobile-robot": {"SAC": "0.12 ± 0.15"}}})
    for env, ws in (("walker-run", [0.5]), ("mobile-robot", [0.25, 0.75])):
        for job in exp.jobs:
            _write_run(exp.run_dir(str(tmp_path), env, job), [
                {"chunk": 1, "step": 1000, "run": i, "seed": 0, "w_target": w,
                 "r_w_target": w} for i, w in enumerate(ws)])
    text = open(reproduce.report(exp, str(tmp_path))).read()
    assert "| walker-run | 0.5 | 0.500 (1 seed)* (paper 0.45 ± 0.00) | 0.500 (1 seed)* |" in text
    assert "| mobile-robot | 0.25 | 0.250 (1 seed)* | 0.250 (1 seed)* |" in text
    assert "| mobile-robot | 0.75 | 0.750 (1 seed)* (paper 0.12 ± 0.15) | 0.750 (1 seed)* |" in text
    table = reproduce.load("fig_rc_improve").paper
    assert table["values"]["finger-spin"] == {"TD3": "0.46 ± 0.00", "RC-TD3": "0.77 ± 0.05",
                                              "SAC": "0.44 ± 0.00", "RC-SAC": "0.83 ± 0.00"}
    assert len(table["values"]) == 17


def test_env_and_only_pick_part_of_an_experiment(capsys):
    exp = reproduce.subset(reproduce.load("fig_rc_improve"), ["mobile-robot"], ["RC-SAC"])
    assert exp.envs == ("mobile-robot",)
    assert [p.label for p in exp.programs()] == ["SAC+RC-SAC"]  # the whole program
    assert reproduce.main(["run", "fig_rc_improve", "--only", "PPO", "--dry-run"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("reproduce: error: --only PPO is not a program or job of "
                          "fig_rc_improve; allowed: RC-SAC, RC-TD3, SAC, SAC+RC-SAC, TD3")
    assert reproduce.main(["report", "fig_resets", "--env", "walker-run"]) == 2
    assert "--env walker-run is not in fig_resets; allowed: finger-spin, PullCubeToolMO-v1" \
        in capsys.readouterr().err
