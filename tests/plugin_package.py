"""Test helpers: the fjfsim command line, and a plugin package installed outside the repository."""

import os
import subprocess
import textwrap
from pathlib import Path


def fjfsim(*args, cwd, env=None, check=True):
    """Run the ``fjfsim`` command; with ``check`` its exit status must be 0."""
    proc = subprocess.run(["fjfsim", *args], cwd=cwd, env={**os.environ, **(env or {})}, capture_output=True, text=True,
                          timeout=300)
    if check:
        assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


def plugin_package(site: Path, name: str, source: str, group: str, entry: str, config: tuple[str, str, str]) -> dict:
    """Write package ``name`` (module ``source``, a ``group`` entry point ``entry``, and one config file
    ``config = (group folder, file name, text)`` in its ``configs`` module) under ``site``, with the
    dist-info metadata that makes its entry points visible; returns the environment that puts it on the path."""
    pkg = site / name
    (pkg / "configs" / config[0]).mkdir(parents=True)
    (pkg / "__init__.py").write_text(textwrap.dedent(source))
    (pkg / "configs" / "__init__.py").write_text("")
    (pkg / "configs" / config[0] / config[1]).write_text(config[2])
    dist = site / f"{name}-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(f"[{group}]\n{entry}\n\n[fjfsim.configs]\n{name} = {name}.configs\n")
    return {"PYTHONPATH": str(site)}
