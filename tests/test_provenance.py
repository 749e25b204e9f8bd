"""``provenance.yaml``: what each process that trained a run ran with."""

import importlib.metadata
import os
import types

import jax

from rcjax import provenance

CPU = [types.SimpleNamespace(platform="cpu", device_kind="cpu")]


def test_versions_are_the_installed_distributions_and_skip_the_missing():
    assert provenance.versions(("jax", "no-such-distribution")) == {"jax": jax.__version__}
    assert provenance.versions()["numpy"] == importlib.metadata.version("numpy")


def test_a_resume_appends_and_a_fresh_start_replaces(tmp_path):
    run_dir = str(tmp_path)
    assert provenance.read(run_dir) == []
    provenance.record(run_dir, CPU, 0, resume=False)
    provenance.record(run_dir, CPU, 7, resume=True)
    assert [e["from_chunk"] for e in provenance.read(run_dir)] == [0, 7]
    assert provenance.read(run_dir)[1]["devices"] == ["cpu: cpu"]
    provenance.record(run_dir, CPU, 0, resume=False)
    assert [e["from_chunk"] for e in provenance.read(run_dir)] == [0]
    assert not (tmp_path / "provenance.yaml.tmp").exists()


def test_the_cores_counted_are_the_ones_the_process_may_use(monkeypatch):
    # A container or taskset gives a process fewer cores than the machine
    # has: the physics workers, the split between programs and the record
    # all go by the process's affinity, and the record keeps both counts.
    from envs import host
    from envs.dmc import native
    from experiments.paper import reproduce

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2}, raising=False)
    monkeypatch.setattr(os, "cpu_count", lambda: 8)
    assert host.usable_cpus() == 3
    assert native.check_workers(None) == 3
    assert reproduce._worker_share("mujoco", [], 2) == ["physics_workers=1"]
    assert reproduce._worker_share("mujoco", [], 1) == []
    entry = provenance.entry(CPU, 0)
    assert (entry["host"]["cpu_count"], entry["host"]["cpus_usable"]) == (8, 3)
