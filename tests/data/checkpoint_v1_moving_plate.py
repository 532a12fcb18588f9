"""Wrote tests/data/checkpoint_v1_moving_plate.npz with fjfsim 0.3.1 (commit 8294fad, checkpoint format version 1) and
the bodies 600 steps on (..._600_steps_on.npz): `python tests/data/checkpoint_v1_moving_plate.py tests/data` run with
that version installed. The same simulation as tests/test_checkpoint_restart.py's piled_clumps_on_a_moving_plate."""
import sys
sys.path.insert(0, str(__import__("pathlib").Path(__file__).parents[1]))
import numpy as np
from fjfsim import shapes, __version__
from fjfsim.io.checkpoint import write_checkpoint, FORMAT_VERSION
from fjfsim.model import ModelBuilder, Wall
from fjfsim.simulation import Simulation, time_step
from fjfsim_scenes._geometry import plate
from shipped import default_materials
assert FORMAT_VERSION == 1, FORMAT_VERSION

def piled_clumps_on_a_moving_plate():
    """Three stacks of jujube clumps (one laid across two) on a plate sliding at 10 mm/s: clumps resting on clumps."""
    b = ModelBuilder(default_materials())
    b.add_wall(Wall.from_trimesh("plate", plate(0.4, 0.3), "steel"))
    shape = shapes.jujube(0.0287, 0.0219)
    across = (0.0, 0.0, 0.7071068, 0.7071068)  # a quarter turn about z
    for x in (-0.1, 0.0, 0.1):
        b.add_clump(shape, "fjf", (x - 0.012, 0.0, 0.011), orientation=across)
        b.add_clump(shape, "fjf", (x + 0.012, 0.0, 0.011), orientation=across)
        b.add_clump(shape, "fjf", (x, 0.0, 0.034))
    model = b.finalize("cpu", body_capacity=12, sphere_capacity=60)
    sim = Simulation(model, time_step(model, 0.11, materials=["fjf"]))
    sim.set_wall_motion("plate", velocity=(0.01, 0.0, 0.0))
    return sim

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
