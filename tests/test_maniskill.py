"""ManiSkill3 through the host-callback bridge (SPEC section 6, issue 5).

Oracles: ManiSkill stepped directly in this process with the same seeds and
actions (observations, ``r_base``, success), the paper's ``r_aux`` computed by
hand in numpy from the directly stepped env's joint velocities, and the
trainer's own loop for auto-reset. CI installs the ``maniskill`` extra, so
nothing here is skipped. Few envs, few steps: each task's rollout compiles
once (module fixture) and the worker processes are shared by every test.
"""

import os
import signal
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_run import cli, cpu_env

import envs
from envs.maniskill import bridge, worker
from envs.maniskill.tasks import TASKS, aux_terms
from rcjax import trainer
from rcjax.config import resolve
from rcjax.defaults import flat_defaults
from rcjax.trainer import Runner

# ManiSkill's own numpy 2 deprecation notes, from the directly stepped envs.
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
NAMES = list(TASKS)
L = 50  # episode length
STEPS = 2 * L + 5  # two full episodes and the start of a third


def rollout(env, steps):
    """``steps`` random steps as the trainer takes them (prepare, act, step,
    reset from a fresh pending state on done), recording what the oracle needs."""

    def run(key):
        def body(s, k):
            s = env.prepare(s)
            k_act, k_reset = jax.random.split(k)
            a = jax.random.uniform(k_act, (env.action_size,), minval=-1.0, maxval=1.0)
            n = env.step(s, a)
            done = jnp.maximum(n.terminated, n.truncated) > 0
            fresh = env.reset(k_reset)
            nxt = jax.tree.map(lambda x, y: jnp.where(done, x, y), fresh, n)
            rec = dict(obs=s.obs, seed=s.data.seed, t=s.t, action=a, next_obs=n.obs,
                       r_base=n.r_base, r_aux=n.r_aux, truncated=n.truncated,
                       terminated=n.terminated, success=n.info["success"])
            return nxt, rec

        return jax.lax.scan(body, env.reset(key), jax.random.split(key, steps))[1]

    return jax.jit(jax.vmap(run))


@pytest.fixture(scope="module")
def direct():
    """ManiSkill itself, one env per task, made lazily in this process."""
    made = {}

    def get(name):
        if name not in made:
            made[name] = worker.make_env(TASKS[name].maniskill_id)
        return made[name]

    yield get
    for env, _ in made.values():
        env.close()


@pytest.fixture(scope="module")
def rollouts():
    """Per task: the jitted rollout and its records for 2 runs (PickCube) or 1."""
    out = {}
    for name in NAMES:
        env = envs.make(name)
        n = 2 if name == "PickCubeMO-v1" else 1
        fn = rollout(env, STEPS)
        keys = jax.random.split(jax.random.PRNGKey(7), n)
        out[name] = (env, fn, keys, jax.device_get(fn(keys)))
    return out


def test_task_sizes_match_maniskill(direct):
    for name, task in TASKS.items():
        env, arm = direct(name)
        obs, _ = worker.reset(env, arm, 0)
        assert obs.shape == (task.observation_size,), name
        assert env.action_space.shape[-1] == task.action_size, name
        assert len(arm) == task.arm_joints and "finger" not in str(arm), name
        made = envs.make(name)
        assert (made.observation_size, made.action_size, made.episode_length) == (
            task.observation_size, task.action_size, 50)


@pytest.mark.parametrize("name", NAMES)
def test_bridge_matches_maniskill_stepped_directly(name, rollouts, direct):
    """Every step of two episodes (per run): obs, r_base and success equal ManiSkill
    stepped directly with the same seed and actions; r_aux equals the paper's
    formula by hand over the direct env's arm joint velocities."""
    _, _, _, rec = rollouts[name]
    env, arm = direct(name)
    for run in range(rec["obs"].shape[0]):
        r = {k: v[run] for k, v in rec.items()}
        assert np.all(np.isfinite(r["obs"])) and np.all(np.isfinite(r["r_aux"]))
        prev_a = prev_q = None
        for i in range(STEPS):
            if r["t"][i] == 0:  # an episode starts: its first obs is the reset obs
                obs, qvel = worker.reset(env, arm, int(r["seed"][i]))
                np.testing.assert_allclose(r["obs"][i], obs, atol=1e-6, err_msg=f"{name} {i}")
                prev_a, prev_q = np.zeros(TASKS[name].action_size), qvel
            obs, rb, success, _, qvel = worker.step(env, arm, r["action"][i])
            np.testing.assert_allclose(r["next_obs"][i], obs, atol=1e-5, err_msg=f"{name} {i}")
            assert abs(r["r_base"][i] - rb) < 1e-6 and r["success"][i] == success
            a = r["action"][i].astype(np.float64)
            by_hand = (-np.sqrt(np.sum((a - prev_a) ** 2)) - np.sqrt(np.sum((qvel - prev_q) ** 2))
                       - np.sqrt(np.sum(a**2)))
            assert abs(r["r_aux"][i] - by_hand) < 1e-4 * max(1.0, abs(by_hand)), (name, i)
            prev_a, prev_q = a, qvel
        assert 0.0 <= r["r_base"].min() and r["r_base"].max() <= 1.0


def test_episodes_are_50_steps_and_runs_differ(rollouts):
    _, _, _, rec = rollouts["PickCubeMO-v1"]
    for run in range(2):
        assert np.flatnonzero(rec["truncated"][run]).tolist() == [L - 1, 2 * L - 1]
        assert rec["t"][run].tolist() == [*range(L), *range(L), *range(5)]
        assert not rec["terminated"][run].any()  # success does not end an episode
        seeds = rec["seed"][run][[0, L, 2 * L]]
        assert len(set(seeds.tolist())) == 3  # a fresh start per episode
    assert not np.allclose(rec["obs"][0, 0], rec["obs"][1, 0])  # one host env per run


def test_aux_terms_at_hand_computed_points():
    a, pa = jnp.array([0.3, -0.4, 0, 0, 0, 0, 0, 1.0]), jnp.zeros(8)
    q, pq = jnp.array([1.0, 2.0, 2.0, 0, 0, 0, 0]), jnp.array([1.0, 0, 0, 0, 0, 0, 0])
    terms = aux_terms(a, pa, q, pq)
    np.testing.assert_allclose(terms["r_effort"], -np.sqrt(0.09 + 0.16 + 1.0), rtol=1e-6)
    np.testing.assert_allclose(terms["r_smooth"], -np.sqrt(1.25), rtol=1e-6)
    np.testing.assert_allclose(terms["r_jerk"], -np.sqrt(8.0), rtol=1e-6)
    assert float(aux_terms(a, a, q, q)["r_smooth"]) == 0.0


def test_trainer_auto_resets_at_50_steps_from_the_pool(direct):
    """The trainer's own collection loop (120 random steps, 2 runs): truncation
    at steps 50 and 100, and each new episode starts at the reset obs of its
    pool entry's seed (ManiSkill stepped directly as the oracle)."""
    exp = resolve(flat_defaults(env="PullCubeMO-v1", hidden=[16], batch_size=16,
                                buffer_capacity=400, chunk_steps=120, prefill_steps=120,
                                total_steps=240, seeds=2, reset_pool=3, progress=False,
                                tensorboard=False))
    env = envs.make(exp.env_name)
    ts = Runner(exp.train, env).init(exp.hparams, exp.keys())
    collect = jax.jit(jax.vmap(lambda hp, ts, k: trainer._collect(exp.train, env, hp, ts, k,
                                                                  True)))
    _, _, _, rows, _, ended = jax.device_get(
        collect(exp.hparams, ts, jax.random.split(jax.random.PRNGKey(3), 2)))
    first_seeds, pool_seeds = np.asarray(ts.env_state.data.seed), np.asarray(ts.pool.data.seed)
    env_direct, arm = direct("PullCubeMO-v1")
    for run in range(2):
        assert np.flatnonzero(rows.truncated[run]).tolist() == [49, 99]
        assert np.flatnonzero(ended["episodes"][run]).tolist() == [49, 99]
        starts = [(0, first_seeds[run]), (50, pool_seeds[run, 0]), (100, pool_seeds[run, 1])]
        for row, seed in starts:
            obs, _ = worker.reset(env_direct, arm, int(seed))
            np.testing.assert_allclose(rows.obs[run, row], obs, atol=1e-6)
        # within an episode each obs is the previous step's next obs
        np.testing.assert_array_equal(rows.obs[run, 51:100], rows.next_obs[run, 50:99])
        assert not np.allclose(rows.obs[run, 50], rows.next_obs[run, 49])


def test_wrong_action_shape_is_one_clear_error(rollouts):
    env = rollouts["PullCubeMO-v1"][0]
    with pytest.raises(ValueError, match=r"action has shape \(7,\), expected \(8,\)"):
        jax.jit(env.step)(env.reset(jax.random.PRNGKey(0)), jnp.zeros(7))
    with pytest.raises(bridge.HostEnvError, match=r"actions of shape \(7,\)"):
        env.pool.step(env.pool.tokens[:1].copy(), np.zeros((1, 7), np.float32))


def test_dead_worker_is_one_clear_error_and_the_pool_recovers(rollouts, capfd):
    env, fn, keys, _ = rollouts["PickCubeMO-v1"]
    victim = env.pool.workers[1].proc
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait()
    with pytest.raises(Exception, match=r"ManiSkill worker 1 \(PickCube-v1, pid \d+\) died "
                                        r"\(exit code -9\)"):
        jax.block_until_ready(fn(keys))
    errors = [ln for ln in capfd.readouterr().err.splitlines() if ln.startswith("rcjax: error")]
    assert errors and "worker 1" in errors[0] and "resume=" in errors[0]
    again = jax.device_get(fn(keys))  # a fresh worker takes the slot; stale states reset
    assert np.all(np.isfinite(again["r_base"])) and again["t"][1, 0] == 0


def test_missing_maniskill_is_one_line_from_the_cli(tmp_path):
    # A sitecustomize that hides the installed package, as if the extra were missing.
    (tmp_path / "sitecustomize.py").write_text("import sys\nsys.modules['mani_skill'] = None\n")
    path = os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])
    out = cli("env=PickCubeMO-v1", f"run_dir={tmp_path / 'run'}", "progress=false",
              PYTHONPATH=path)
    assert out.returncode == 2, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "ManiSkill3 is not installed (missing: mani_skill)" in lines[0]
    assert "pip install -e '.[maniskill]'" in lines[0]


def test_cli_trains_and_resumes(tmp_path):
    """A tiny run from the CLI (prefill, then SAC updates), then a resume in a
    new process: the restored env states are stale there and are reset."""
    import csv

    run_dir = tmp_path / "run"
    tiny = ["env=PullCubeToolMO-v1", "hidden=[16]", "batch_size=16", "buffer_capacity=1000",
            "chunk_steps=120", "prefill_steps=120", "progress=false", "tensorboard=false",
            "compile_cache=null"]
    out = cli(*tiny, "total_steps=240", f"run_dir={run_dir}")
    assert out.returncode == 0, out.stderr[-3000:]
    out = cli(f"resume={run_dir}", "total_steps=360")
    assert out.returncode == 0, out.stderr[-3000:]
    with open(run_dir / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == [120, 240, 360]
    assert all(0.0 < float(r["r_base"]) <= 1.0 and float(r["r_aux"]) < 0.0 for r in rows)
    assert "success_rate" in rows[0]
    # Episodes end at 50, 100, 150, 200; the checkpoint at 240 is mid-episode (t = 40),
    # and the resumed process resets that stale state: its episodes end at 290 and 340
    # (without the reset they would end at 250, 300 and 350).
    assert [float(r["episodes"]) for r in rows] == [2.0, 2.0, 2.0]


def _workers_of(pid: int) -> list[int]:
    """Pids of the ManiSkill worker processes the process ``pid`` started."""
    out = subprocess.run(["pgrep", "-P", str(pid), "-f", "worker.py"], capture_output=True,
                         text=True)
    return [int(p) for p in out.stdout.split()]


def test_cli_dead_worker_is_one_line_and_the_checkpoint_resumes(tmp_path):
    """A worker killed mid-run: the CLI prints one error line (no traceback) and
    exits 1; the last checkpoint resumes to the result's usual row layout."""
    import csv
    import time

    run_dir = tmp_path / "run"
    tiny = ["env=PickCubeMO-v1", "hidden=[16]", "batch_size=16", "buffer_capacity=2000",
            "chunk_steps=100", "prefill_steps=100", "progress=false", "tensorboard=false",
            "checkpoint_every=1", "compile_cache=null"]
    proc = subprocess.Popen([sys.executable, "-m", "rcjax.train", *tiny, "total_steps=3000",
                             f"run_dir={run_dir}"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=cpu_env())
    try:
        deadline = time.time() + 600
        while not (run_dir / "metrics.csv").exists() and time.time() < deadline:
            assert proc.poll() is None, proc.communicate()[1][-3000:]
            time.sleep(0.5)
        # The first row is the prefill chunk's; the kill lands while the train
        # program (chunk 2) compiles or runs, so the checkpoint is at step 100.
        workers = _workers_of(proc.pid)
        assert workers, "no ManiSkill worker found"
        os.kill(workers[0], signal.SIGKILL)
        _, err = proc.communicate(timeout=600)
    finally:
        proc.kill()
    assert proc.returncode == 1, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    errors = [ln for ln in err.splitlines() if ln.startswith("rcjax: error")]
    assert len(errors) == 1 and "died" in errors[0], err[-3000:]
    out = cli(f"resume={run_dir}", "total_steps=300")
    assert out.returncode == 0, out.stderr[-3000:]
    with open(run_dir / "metrics.csv") as f:
        assert [int(r["step"]) for r in csv.DictReader(f)] == [100, 200, 300]
