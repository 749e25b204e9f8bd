"""``provenance.yaml``: what each process that trained a run ran with."""

import importlib.metadata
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
