"""tools/bench_engine.py: ``--parallel-contact off`` builds its cases without the parallel-contact share (what the
share costs is measured with it, docs/benchmarks.md); the timing itself is a benchmark, not a test."""

import importlib.util
from pathlib import Path

import pytest

spec = importlib.util.spec_from_file_location("bench_engine", Path(__file__).parents[1] / "tools" / "bench_engine.py")
tool = importlib.util.module_from_spec(spec)
spec.loader.exec_module(tool)


@pytest.mark.parametrize("setting, expected", [("on", True), ("off", False)])
def test_the_bench_builds_its_clumps_with_the_parallel_contact_share_it_is_asked_for(monkeypatch, setting, expected):
    monkeypatch.setenv("FJFSIM_BENCH_PARALLEL_CONTACT", setting)
    sim = tool.build("clumps", 0, "cpu", n_bodies=4)
    assert sim.model.multisphere
    assert sim.solver.parallel_contact_damping is expected
