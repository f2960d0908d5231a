"""`experiments.runinfo`: every output's meta names where it ran, the CPU type included (XLA:CPU's rounding,
and so a trained network, can differ between CPU types with the same seed and code)."""

import pathlib

from experiments import runinfo


def test_meta_names_the_cpu_model_and_its_vector_width():
    m = runinfo.meta()
    assert m["cpu_model"] == runinfo.cpu_model() and m["cpu_count"] >= 1
    info = pathlib.Path("/proc/cpuinfo")
    if info.exists():  # Linux: the model name and whether it has AVX-512
        name = m["cpu_model"].rsplit(" (", 1)[0]
        assert m["cpu_model"].endswith(("(avx512)", "(no avx512)")) and name in info.read_text()
    assert {"backend", "device_kind", "jax", "commit", "date", "versions"} <= set(m)


def test_the_commit_is_the_one_the_process_started_on(monkeypatch):
    """Read once at import: a later change of the checkout (or of VFS_COMMIT) does not relabel a run's output."""
    first = runinfo.commit()
    monkeypatch.setenv("VFS_COMMIT", "not-the-start")
    assert runinfo.commit() == first and runinfo.meta()["commit"] == first


def test_the_device_label_names_a_cpu_by_its_model():
    assert runinfo.device_label({"backend": "cpu", "device_kind": "cpu", "cpu_count": 2,
                                 "cpu_model": "AMD EPYC (avx512)"}) == "cpu, 2 cores AMD EPYC (avx512)"
    assert runinfo.device_label({"backend": "gpu", "device_kind": "NVIDIA H200", "cpu_model": "x"}) == "gpu NVIDIA H200"
    assert runinfo.device_label({"backend": "cpu", "device_kind": "cpu"}) == "cpu cpu"  # records before cpu_model
