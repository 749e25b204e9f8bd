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


AMD = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 25
model\t\t: 1
model name\t: AMD EPYC
flags\t\t: fpu sse4_2 avx avx2 fma

processor\t: 1
model name\t: Another CPU
flags\t\t: avx512f
"""
ARM = """processor\t: 0
BogoMIPS\t: 50.00
Features\t: fp asimd evtstrm
CPU part\t: 0xd0c
"""


def test_the_cpu_model_names_its_generation_and_vector_width(tmp_path):
    # Two machines both called "AMD EPYC" differ in family/model and in AVX-512,
    # which set XLA's CPU kernels: the record tells them apart.
    for text, want in ((AMD, "AMD EPYC (family 25, model 1; avx2)"),
                       (AMD.replace("avx2 fma", "avx2 avx512f"),
                        "AMD EPYC (family 25, model 1; avx512f)"),
                       (ARM, "0xd0c (asimd)"), ("processor\t: 0\n", None)):
        (tmp_path / "cpuinfo").write_text(text)
        assert provenance.cpu_model(str(tmp_path / "cpuinfo")) == want
    assert provenance.cpu_model(str(tmp_path / "missing")) is None
    host = provenance.entry(CPU, 0)["host"]
    assert host["cpu"] == provenance.cpu_model()
