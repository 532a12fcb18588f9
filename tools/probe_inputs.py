"""Probe the ``fjfsim`` command with bad inputs of the kinds issue 23 lists; print each row's exit status and
the first line it printed about it.

    python tools/probe_inputs.py            # the short table (CI: tests/test_bad_input.py runs it, < 60 s)
    python tools/probe_inputs.py --long     # every row (a benchmark: minutes)
    python tools/probe_inputs.py --json     # one JSON object per row

A row is (name, expected exit status, the command's arguments); ``{dir}`` in an argument is the row's own
scratch folder (files the row needs are made there first). The statuses are docs/errors.md's: 2 a refusal
before anything is simulated, 3 an incomplete result, 4 an output that could not be written. The command exits
1 if a row's status is not the expected one, and prints which.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

IMPACT = ("+scene=impact", "output.rerun=false", "output.final_state=false")
TINY_HEAP = ("+scene=repose", "scene.n_particles=50", "scene.cylinder_inner_diameter_m=0.1",
             "scene.cylinder_height_m=0.3", "output.rerun=false")

SHORT = [
    ("modulus beyond float32", 2, (*IMPACT, "material.fjf.shear_modulus=1e300")),
    ("time step without end", 2, (*IMPACT, "timestep.rayleigh_fraction=1e-9")),
    ("measure views absurd", 2, ("task=measure", "task.file={dir}/heap.csv", "task.views=1000000")),
    ("data from /dev/zero", 2, ("task=diagnose", "data=/dev/zero", "diagnosis.store=null")),
]
"""Rows that are refused before anything is simulated: seconds each."""

LONG = SHORT + [
    ("seed not whole", 2, (*IMPACT, "seed=1.5")),
    ("400-digit density", 2, (*IMPACT, "material.fjf.density=" + "9" * 400)),
    ("5000-digit seed", 2, (*IMPACT, "seed=" + "9" * 5000)),
    ("100 kB value", 2, (*IMPACT, "material.fjf.density=x" + "y" * 100_000)),
    ("cylinder segments absurd", 2, (*TINY_HEAP, "scene.cylinder_segments=10000000")),
    ("heap beyond memory", 2, ("+scene=repose", "scene.n_particles=100000000", "scene.disc_diameter_m=10",
                               "scene.cylinder_inner_diameter_m=9", "scene.cylinder_height_m=10",
                               "scene.fill_region_height_m=5", "output.rerun=false")),
    ("max_steps too small", 2, (*IMPACT, "run.max_steps=10")),
    ("length unit zero", 2, ("task=measure", "task.file={dir}/heap.csv", "task.length_unit_m=0")),
    ("floor nan", 2, ("task=measure", "task.file={dir}/heap.csv", "task.floor_z_m=nan")),
    ("duplicate key in data", 2, ("task=diagnose", "data={dir}/twice.yaml", "diagnosis.store=null")),
    ("pair under both names", 2, (*IMPACT, "+material.steel_fjf.restitution=0.5",
                                  "+material.steel_fjf.static_friction=0.3", "+material.steel_fjf.rolling_friction=0")),
    # refused before simulating since the soft-material check (issue 19): the Hertz overlap at the scene's speed
    ("tunnelling, G = 0.465 Pa", 2, (*IMPACT, "material.fjf.shear_modulus=0.465")),
    ("tunnelling, G = 10 Pa at 5 m/s", 2, (*IMPACT, "material.fjf.shear_modulus=10", "scene.impact_speed_m_s=5")),
]
"""Every row: the short ones, numbers no simulation can hold, sizes beyond memory, runs that simulate."""

TWICE = ("provenance: a probe\nmeasurements:\n  - scene: repose\n    conditions: {}\n"
         "    observable: angle_of_repose_deg\n    mean: 29.85\n    mean: 31.0\n    sd: 1.0\n    n: 3\n")


def _first_line(stderr: str) -> str:
    """The first line the command printed about the input: its ``error:`` / ``incomplete:`` line, else the last."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    for line in lines:
        if line.startswith(("error:", "incomplete:")) or "Error" in line.split(":")[0]:
            return line
    return lines[-1] if lines else ""


def probe(name: str, expected: int, args, root: Path, timeout_s: float = 300.0) -> dict:
    """Run one row in its own folder under ``root``; its status, first line and wall time."""
    folder = root / "".join(c if c.isalnum() else "_" for c in name)
    folder.mkdir(parents=True)
    (folder / "heap.csv").write_text("x,y,z,radius\n0,0,0.01,0.01\n")
    (folder / "twice.yaml").write_text(TWICE)
    argv = [a.replace("{dir}", str(folder)) for a in args]
    t0 = time.perf_counter()
    try:
        done = subprocess.run([sys.executable, "-m", "fjfsim.cli", *argv, f"hydra.run.dir={folder / 'run'}"],
                              cwd=folder, capture_output=True, text=True, timeout=timeout_s)
        status, line = done.returncode, _first_line(done.stderr)
    except subprocess.TimeoutExpired:
        status, line = None, f"no end within {timeout_s:g} s"
    line = line if len(line) <= 200 else line[:197] + "..."
    return {"name": name, "expected": expected, "status": status, "first_line": line,
            "wall_s": round(time.perf_counter() - t0, 1)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--long", action="store_true", help="every row (a benchmark), not only the short table")
    parser.add_argument("--json", action="store_true", help="one JSON object per row")
    parser.add_argument("--jobs", type=int, default=2, help="rows run at once (default 2)")
    args = parser.parse_args(argv)
    rows = LONG if args.long else SHORT
    with tempfile.TemporaryDirectory(prefix="fjfsim-probe-") as root, ThreadPoolExecutor(args.jobs) as pool:
        results = list(pool.map(lambda row: probe(*row, Path(root)), rows))
    wrong = [r for r in results if r["status"] != r["expected"]]
    for r in results:
        if args.json:
            print(json.dumps(r))
        else:
            mark = "" if r["status"] == r["expected"] else f"  (expected {r['expected']})"
            print(f"{r['status']!s:>4}  {r['name']:<32} {r['first_line']}{mark}")
    if wrong:
        print(f"{len(wrong)} of {len(results)} rows ended with another status than expected", file=sys.stderr)
    return 1 if wrong else 0


if __name__ == "__main__":
    sys.exit(main())
