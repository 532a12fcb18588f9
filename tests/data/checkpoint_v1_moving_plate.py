"""Wrote tests/data/checkpoint_v1_moving_plate.npz with fjfsim 0.3.1 (commit 8294fad, checkpoint format version 1) and
the bodies 600 steps on (..._600_steps_on.npz): `python tests/data/checkpoint_v1_moving_plate.py tests/data` run with
that version installed. The simulation is tests/test_checkpoint_restart.py's piled_clumps_on_a_moving_plate."""
import sys
sys.path.insert(0, str(__import__("pathlib").Path(__file__).parents[1]))
import numpy as np
from fjfsim import __version__
from fjfsim.io.checkpoint import write_checkpoint, FORMAT_VERSION
from test_checkpoint_restart import piled_clumps_on_a_moving_plate  # the test's own simulation
assert FORMAT_VERSION == 1, FORMAT_VERSION


sim = piled_clumps_on_a_moving_plate()
sim.step(3000)
sim.remove_bodies([3])
sim.step(1000)
idx, cnt = sim.contacts.pair_index.numpy(), sim.contacts.pair_count.numpy()
print('touching pair entries', sum(int((idx[i, :cnt[i]] < 0).sum()) for i in range(len(cnt))), 'dt', sim.dt, 't', sim.time)
out = sys.argv[1]
write_checkpoint(sim, out + "/checkpoint_v1_moving_plate.npz", scene="test", phase="p", phase_state={},
                 scene_params={}, material={}, seed=0)
sim.step(600)
np.savez_compressed(out + "/checkpoint_v1_moving_plate_600_steps_on.npz",
                    **{f: sim.body(f) for f in ("position", "orientation", "velocity", "angular_velocity")},
                    time=sim.time, steps=sim.steps)
print(__version__, sim.steps)
