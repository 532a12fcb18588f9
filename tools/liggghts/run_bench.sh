#!/usr/bin/env bash
# Side-by-side speed reference: LIGGGHTS-PUBLIC (Debian package `liggghts`; not needed by fjfsim) on the case of
# `python tools/bench_engine.py --cases 10k`: same material, radii, box, skin (3 mm) and time step (fjfsim's default fraction of
# the Rayleigh step of the smallest sphere; PYTHON names an interpreter with fjfsim installed). Prints LIGGGHTS' loop times; sphere-steps/s = 10000 x steps / loop time.
#   apt-get install liggghts && bash tools/liggghts/run_bench.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
work="$(mktemp -d)"
cd "$work"
python3 -c "
import trimesh
box = trimesh.creation.box(extents=(0.585, 0.585, 2.0))
box.apply_translation((0, 0, 1.0))
box.export('box.stl')"
# the time step as fjfsim sizes it (its default fraction of the Rayleigh step of the 8 mm sphere), from fjfsim itself
dt=$("${PYTHON:-python3}" -c "
from fjfsim.materials import paper_calibrated_materials, rayleigh_time_step
from fjfsim.simulation import DEFAULT_RAYLEIGH_FRACTION
m = paper_calibrated_materials()
print(DEFAULT_RAYLEIGH_FRACTION * rayleigh_time_step(m.materials[m.index('fjf')], 0.008))")
liggghts -in "$here/in.bench10k" -var dt "$dt" -var n 10000 -var settle 8000 -var steps 1000 -log log.bench > out.txt
grep "Loop time" out.txt
python3 - <<'PY'
import re
loops = [float(m.group(1)) for m in re.finditer(r"Loop time of ([0-9.]+) on 1 procs for (\d+) steps", open("out.txt").read())]
print(f"pour + settle: {10000 * 8000 / loops[0] / 1e6:.2f} M sphere-steps/s; settled: {10000 * 1000 / loops[1] / 1e6:.2f} M sphere-steps/s")
PY
