"""fjfsim: discrete element simulation and calibration of fallen jujube fruit, on NVIDIA Warp.

Layers: :mod:`fjfsim.materials` and :mod:`fjfsim.shapes` (what things are),
:mod:`fjfsim.model` (the static model, the per-step state, the control), :mod:`fjfsim.contact`
(the contact law's sub-models), :mod:`fjfsim.contacts` (neighbour lists with history),
:mod:`fjfsim.kernels_forces`, :mod:`fjfsim.kernels_integration`, :mod:`fjfsim.kernels_neighbors` and
:mod:`fjfsim.solver` (one time step), :mod:`fjfsim.simulation` (the clock
and its safety checks), :mod:`fjfsim.scenes` (plugins that build, drive and measure a test).
"""

__version__ = "0.3.3"
"""The one statement of the version (pyproject reads it). A result-store key holds it, so a store never
serves results of an engine whose physics changed: bump it with every such change."""

import os as _os  # noqa: E402

import warp as _wp  # noqa: E402

# Warp's start-up banner and per-module "load ... (cached)" lines, once per process and kernel, drown the
# run's own output; FJFSIM_WARP_VERBOSE=1 brings them back.
if _os.environ.get("FJFSIM_WARP_VERBOSE", "0") in ("", "0"):
    _wp.config.quiet = True
    _wp.config.log_level = _wp.LOG_WARNING
    from .console import init_warp_quietly  # noqa: E402

    init_warp_quietly(_wp)  # without "Warp CUDA warning: ... driver" on a machine without a GPU

from .checks import ParameterError  # noqa: E402
from .materials import ContactPair, Material, MaterialTable, paper_calibrated_materials  # noqa: E402
from .contacts import Contacts, collide  # noqa: E402
from .model import Control, Model, ModelBuilder, State, Wall  # noqa: E402
from .simulation import Simulation, SimulationBlowUp, time_step  # noqa: E402
from .solver import Solver  # noqa: E402

__all__ = [
    "ContactPair", "Material", "MaterialTable", "ParameterError", "paper_calibrated_materials",
    "Model", "ModelBuilder", "State", "Control", "Wall", "Contacts", "collide", "Simulation", "SimulationBlowUp",
    "time_step", "Solver",
]
