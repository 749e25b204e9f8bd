"""``python -m rcjax.train`` end to end on a tiny budget, and its errors."""

import csv
import os

import pytest
import yaml
from cli_run import cli, stop_midway

TINY = ["env=probe-action", "hidden=[16]", "batch_size=16", "buffer_capacity=1000",
        "chunk_steps=100", "prefill_steps=200", "progress=false", "compile_cache=null"]


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_train_writes_config_metrics_tensorboard_and_checkpoints(tmp_path):
    run_dir = tmp_path / "run"
    out = cli(*TINY, "total_steps=500", "seeds=2", "w_target=[0.25,0.5]",
              f"run_dir={run_dir}")
    assert out.returncode == 0, out.stderr
    rows = read_csv(run_dir / "metrics.csv")
    assert len(rows) == 5 * 4  # chunks x runs
    for column in ("step", "run", "seed", "w_target", "w", "phase", "r_base", "r_aux",
                   "r_w_target", "episode_return", "critic_loss", "actor_loss"):
        assert column in rows[0]
    assert {(r["seed"], r["w_target"]) for r in rows} == {
        ("0", "0.25"), ("0", "0.5"), ("1", "0.25"), ("1", "0.5")}
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert config["env"] == "probe-action" and config["batch_size"] == 16
    assert len(os.listdir(run_dir / "tb")) == 4
    assert "5" in os.listdir(run_dir / "checkpoints")
    assert "r_base" in out.stdout  # the closing summary table
    # 5 chunks end before the convergence switch can fire: every run is named.
    assert out.stderr.count("never left phase 0 (switch=convergence: its 5 chunks end before "
                            "chunk 103, the earliest it can fire)") == 4


def test_resume_continues_from_the_last_checkpoint(tmp_path):
    run_dir = tmp_path / "run"
    assert cli(*TINY, "total_steps=300", f"run_dir={run_dir}").returncode == 0
    first_record = (run_dir / ".hydra" / "overrides.yaml").read_text()
    bad = cli(f"resume={run_dir}", "total_steps=500", "w_target=0.3")
    assert bad.returncode == 2 and "resume takes its config from" in bad.stderr
    out = cli(f"resume={run_dir}", "total_steps=500")
    assert out.returncode == 0, out.stderr
    # Hydra's record of the first run stays; the resume's is beside it, the
    # failed one's is gone.
    assert (run_dir / ".hydra" / "overrides.yaml").read_text() == first_record
    resumes = [d for d in os.listdir(run_dir / ".hydra") if d.startswith("resume-")]
    assert len(resumes) == 1
    assert "total_steps=500" in (run_dir / ".hydra" / resumes[0] / "overrides.yaml").read_text()
    rows = read_csv(run_dir / "metrics.csv")
    assert [int(r["chunk"]) for r in rows] == [1, 2, 3, 4, 5]
    assert [int(r["step"]) for r in rows] == [100, 200, 300, 400, 500]
    # The closing summary averages the whole run (all 5 chunks < 50k steps),
    # not only the 2 chunks of the resumed process.
    mean = sum(float(r["r_base"]) for r in rows) / 5
    run0 = next(line for line in out.stdout.splitlines() if line.split()[:2] == ["0", "0"])
    assert float(run0.split()[3]) == pytest.approx(mean, abs=5e-5)


def test_a_rerun_loads_its_programs_from_the_compile_cache(tmp_path):
    cache = tmp_path / "cache"
    tiny = [a for a in TINY if not a.startswith("compile_cache=")]
    args = [*tiny, "total_steps=300", f"compile_cache={cache}", "tensorboard=false"]
    # JAX caches only compiles slower than 1 s by default; these tiny ones are not.
    quick = {"JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    first = cli(*args, f"run_dir={tmp_path}/a", **quick)
    assert first.returncode == 0, first.stderr
    entries = sorted(os.listdir(cache))
    assert any(e.startswith("jit_train") for e in entries), entries
    assert any(e.startswith("jit_prefill") for e in entries), entries
    second = cli(*args, f"run_dir={tmp_path}/b", **quick)
    assert second.returncode == 0, second.stderr
    assert sorted(os.listdir(cache)) == entries  # every program was a hit
    a, b = read_csv(tmp_path / "a" / "metrics.csv"), read_csv(tmp_path / "b" / "metrics.csv")
    assert [r["r_base"] for r in a] == [r["r_base"] for r in b]


@pytest.mark.parametrize("args, message", [
    (["env=walker-runn"], "env='walker-runn' is not known; allowed: "),
    (["w_target=1.5"], "w_target=1.5 is outside [0, 1)"),
    (["algo=ppo"], "algo='ppo' is not allowed; choose one of: sac, td3"),
    (["colour=red"], "unknown key 'colour'; allowed keys: "),
    (["resume={tmp}/not-a-run"], "has no config.yaml"),
    (["compile_cache=5"], "compile_cache=5 is not allowed; choose a directory path or null"),
])
def test_bad_input_fails_at_once_with_one_line(tmp_path, args, message):
    out = cli(*(a.format(tmp=tmp_path) for a in args), f"run_dir={tmp_path / 'x'}")
    assert out.returncode == 2
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert lines == [lines[0]] and message in lines[0], out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.parametrize("signum", ["SIGINT", "SIGTERM"])  # a terminal's Ctrl-C; kill, a scheduler
def test_a_stop_signal_checkpoints_the_last_chunk_and_resume_finishes(tmp_path, signum):
    import signal

    run_dir = tmp_path / "run"
    code, err, _ = stop_midway(*TINY, "total_steps=1000000", "checkpoint_every=100000",
                               run_dir=run_dir, signum=getattr(signal, signum), after_rows=4)
    assert code == 130, err  # stopped early: the shell's code for SIGINT
    assert f"resume={run_dir}" in err
    assert "never left phase 0" not in err  # said of finished runs only
    metrics = run_dir / "metrics.csv"
    chunks = len(read_csv(metrics))
    assert sorted(int(p) for p in os.listdir(run_dir / "checkpoints")) == [chunks]
    out = cli(f"resume={run_dir}", f"total_steps={(chunks + 2) * 100}")
    assert out.returncode == 0, out.stderr
    assert [int(r["chunk"]) for r in read_csv(metrics)] == list(range(1, chunks + 3))


@pytest.mark.parametrize("first", ["SIGTERM", "SIGINT"])
def test_a_sigterm_after_a_stop_signal_changes_nothing_and_a_second_ctrl_c_aborts(capsys, first):
    # A scheduler's SIGTERM or a terminal's Ctrl-C reaches every process, and a
    # sweep sends a SIGTERM on: a program may get both, and must still
    # checkpoint its chunk.
    import signal

    from rcjax.train import _Interrupt

    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    with _Interrupt() as stop:
        signal.raise_signal(getattr(signal, first))
        signal.raise_signal(signal.SIGTERM)
        assert stop.requested
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before
    assert capsys.readouterr().err.count("stopping after this chunk (Ctrl-C") == 1


def test_hydra_multirun_runs_each_job_in_its_own_directory(tmp_path):
    # Sweeps over static keys (env, algo) go through Hydra's launchers: one job
    # per combination, each with its own run directory.
    tiny = [a for a in TINY if not a.startswith("env=")]
    out = cli("-m", *tiny, "total_steps=300", "env=probe-action,probe-two-step",
              f"hydra.sweep.dir={tmp_path}/sweep", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    for job, env_name in (("0", "probe-action"), ("1", "probe-two-step")):
        job_dir = tmp_path / "sweep" / job
        assert yaml.safe_load((job_dir / "config.yaml").read_text())["env"] == env_name
        assert len(read_csv(job_dir / "metrics.csv")) == 3


@pytest.mark.parametrize("curriculum", ["rc", "none"])  # RC-SAC, RC-TD3 / SAC, TD3
def test_mobile_robot_trains_with_sac_and_td3_and_reports_success(tmp_path, curriculum):
    # No prefill: its program is the env-agnostic one the probe runs test, and
    # compiling it for this env's planner-heavy reset cost ~17 s of each job.
    tiny = [a for a in TINY if not a.startswith(("env=", "prefill_steps="))]
    out = cli("-m", *tiny, "env=mobile-robot", "algo=sac,td3", f"curriculum={curriculum}",
              "prefill_steps=0", "total_steps=300", "reset_pool=4",
              f"hydra.sweep.dir={tmp_path}/sweep",
              cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    for job in ("0", "1"):
        rows = read_csv(tmp_path / "sweep" / job / "metrics.csv")
        assert len(rows) == 3 and "success_rate" in rows[0]
        assert all(r["r_base"] != "nan" for r in rows)
        # The reward's terms are logged apart, and make up r_base and r_aux.
        for r in rows:
            t = {k: float(r[f"term_{k}"]) for k in ("r_g", "r_p", "r_v", "r_a", "r_x")}
            assert float(r["r_aux"]) == pytest.approx(0.5 * (t["r_v"] + t["r_a"] + t["r_x"]),
                                                      abs=1e-5)
            assert float(r["r_base"]) == pytest.approx(0.02 * t["r_p"], abs=1e-6)


def test_a_run_written_before_a_key_existed_resumes_as_it_was_trained(tmp_path):
    # Runs written before the physics key existed ran MJX with dm_control's
    # solver (physics=faithful), and runs written before reset_every=10 for
    # DM Control refilled their pool every chunk (its shape is in the
    # checkpoint): those resume unchanged.
    from rcjax.config import resolve
    from rcjax.defaults import flat_defaults
    from rcjax.train import _resume_settings

    saved = flat_defaults(env="walker-run", run_dir=str(tmp_path))
    del saved["physics"], saved["reset_every"]
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(saved))
    settings = flat_defaults(resume=str(tmp_path))
    assert (settings["physics"], settings["reset_every"]) == ("mujoco", None)
    resumed = _resume_settings(settings, ["resume"])
    assert (resumed["physics"], resumed["reset_every"]) == ("faithful", 1)
    assert (resolve(resumed).train.reset_every, resolve(resumed).train.reset_pool) == (1, 2)
