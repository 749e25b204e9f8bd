"""A run that goes non-finite is stopped on its own: the other runs of its sweep
go on unchanged, its networks stay finite, its rows say so, a resume keeps it
stopped and the CLI's exit status says that a run failed."""

import csv

import jax
import numpy as np
import pytest
from cli_run import cli

from rcjax.checkpoint import Checkpointer
from rcjax.config import resolve
from rcjax.defaults import flat_defaults
from rcjax.train import train
from rcjax.trainer import all_finite

TINY = dict(env="probe-action", hidden=[16], batch_size=16, buffer_capacity=1000,
            chunk_steps=100, prefill_steps=200, progress=False, tensorboard=False)


def _rows(run_dir):
    with open(run_dir / "metrics.csv") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """Run 1's critic learning rate makes it blow up in its first update."""
    root = tmp_path_factory.mktemp("sweep")
    exp = resolve(flat_defaults(**TINY, total_steps=500, lr_critic=[3e-4, 1e30]))
    ts, history = train(exp, str(root / "both"), progress=False, tensorboard=False)
    alone = resolve(flat_defaults(**TINY, total_steps=500, lr_critic=3e-4))
    _, solo = train(alone, str(root / "alone"), progress=False, tensorboard=False)
    return root, exp, ts, history, solo


def test_only_the_run_that_went_non_finite_stops(sweep, capfd):
    root, exp, ts, history, solo = sweep
    # Chunks 1-2 are the prefill; run 1 fails in chunk 3, its first updates.
    np.testing.assert_array_equal(history["failed"][:, 0], 0)
    np.testing.assert_array_equal(history["failed"][:, 1], [0, 0, 1, 1, 1])
    # Its networks are its last finite ones (the prefill's: it never learnt).
    agent = jax.tree.map(lambda x: x[1], ts.agent)
    assert bool(all_finite(agent))
    # Run 0 trains as it would alone.
    for key in ("critic_loss", "actor_loss", "r_base"):
        np.testing.assert_allclose(history[key][:, 0], solo[key][:, 0], rtol=1e-5, atol=1e-6)
    rows = _rows(root / "both")
    assert [r["failed"] for r in rows if r["run"] == "1"] == ["0.0", "0.0", "1.0", "1.0", "1.0"]
    # The checkpoint holds finite networks for both runs.
    _, restored = Checkpointer(str(root / "both")).restore(ts)
    assert bool(all_finite(restored.agent))


def test_a_resume_keeps_a_failed_run_stopped(sweep, capfd):
    root, exp, ts, *_ = sweep
    capfd.readouterr()
    longer = resolve({**exp.settings, "total_steps": 700, "resume": str(root / "both")})
    _, history = train(longer, str(root / "both"), resume=True, progress=False,
                       tensorboard=False)
    np.testing.assert_array_equal(history["failed"], [[0, 1], [0, 1]])
    assert "went non-finite" not in capfd.readouterr().err  # no second report


def test_the_cli_names_the_run_and_exits_3_on_a_nan_reward(tmp_path):
    out = cli("env=probe-nan-reward", "hidden=[16]", "batch_size=16", "buffer_capacity=1000",
              "chunk_steps=100", "prefill_steps=200", "total_steps=400", "seeds=2",
              "progress=false", "compile_cache=null", "tensorboard=false",
              f"run_dir={tmp_path}")
    assert out.returncode == 3, out.stderr
    reports = [line for line in out.stderr.splitlines() if "went non-finite in chunk" in line]
    assert len(reports) == 2, out.stderr
    assert reports[0].startswith("rcjax: run 0 (seed 0) went non-finite in chunk 3 (")
    assert "r_base" in reports[0] and "critic_loss" in reports[0]
    assert "2 of 2 run(s) failed" in out.stderr
