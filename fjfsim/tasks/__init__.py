"""Tasks selectable with ``task=<name>``; each is ``run(cfg) -> dict``."""

from __future__ import annotations

from importlib import import_module

TASKS = {
    "simulate": "fjfsim.tasks.simulate",
    "calibrate": "fjfsim.tasks.calibrate",
    "paper_tables": "fjfsim.tasks.paper_tables",
    "collect": "fjfsim.tasks.collect",
    "measure": "fjfsim.tasks.measure",
    "diagnose": "fjfsim.tasks.diagnose",
}


def run_task(cfg):
    name = cfg.task.name
    if name not in TASKS:
        raise KeyError(f"unknown task {name!r}; tasks: {sorted(TASKS)}")
    return import_module(TASKS[name]).run(cfg)
