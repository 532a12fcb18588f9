"""``task=calibrate``: calibrate material parameters with the strategy chosen by ``calibration=<name>``.

Reads the ``calibration`` config section (configs/calibration/<name>.yaml), the base ``material``,
the scene of ``+scene=<name>`` (paper, bayes) or the measured-data file (multi), runs the strategy
on a :class:`~fjfsim.calibration.simulator.Simulator` backed by the result store, and writes
calibration.json, calibration.md (tables and plots per phase) and the calibrated material
``<material_name>.yaml`` into Hydra's run dir, and the material also into ``calibration.material_dir``:
by default ("user") the ``material/`` folder of the user config folder (``$FJFSIM_CONFIG_DIR``, else
``~/.config/fjfsim``), which fjfsim's search-path plugin puts on the config search path, so that
``fjfsim material=<material_name>`` uses it. Bad input exits with status 2 before any simulation;
a calibration stopped on the way (e.g. an unreachable target) writes what it has and exits with 1.
"""

from __future__ import annotations

import sys
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from ..config_search import user_config_dir
from omegaconf import OmegaConf

from ..calibration import report, strategies
from ..batch import Observable, make_executor
from ..calibration.simulator import Simulator
from ..calibration.store import ResultStore
from ..extensions import material_of_config
from ..scenes import available_scenes, scene_config
from ..materials import ParameterError


def run(cfg):
    c = OmegaConf.to_container(cfg.calibration, resolve=True)
    out = Path(HydraConfig.get().runtime.output_dir)
    try:
        strategy, simulator, inputs = _prepare(cfg, c, out)
    except (ParameterError, strategies.CalibrationError, ValueError, KeyError, TypeError) as exc:
        _fail(f"error: {exc}", 2)
    try:
        with simulator:
            result = strategy(simulator, **inputs)
    except strategies.CalibrationError as exc:
        if exc.partial is None:
            _fail(f"error: {exc}", 2)
        partial = exc.partial | {"error": str(exc), "synthetic": c["simulator"] == "synthetic"}
        if isinstance(exc, strategies.TargetUnreachable):
            partial["reachable_interval"] = list(exc.reachable)
        files = report.write(partial, out, c["material_name"], title=f"{c['name']} (stopped)")
        _fail(f"calibration stopped: {exc}\n  partial results: {files['json']}", 1)
    except (ParameterError, ValueError, KeyError) as exc:
        _fail(f"error: {exc}", 2)
    result["synthetic"] = c["simulator"] == "synthetic"
    files = report.write(result, out, c["material_name"], _material_dir(c.get("material_dir")), title=c["name"])
    _summary(result, files)
    return result


def _prepare(cfg, c: dict, out: Path):
    name = c["name"]
    if name not in strategies.STRATEGIES:
        raise strategies.CalibrationError(f"unknown calibration {name!r}; strategies: {sorted(strategies.STRATEGIES)}")
    function = strategies.STRATEGIES[name][0]
    settings = strategies.settings_from_config(name, c.get("settings") or {})
    factors = strategies.factors_from_config(c["factors"], c.get("use"))
    if name == "multi":
        measurements = strategies.load_measurements(c["data_file"])
        observables = strategies.observables_for(measurements, lambda scene: _scene_defaults(cfg, scene))
        inputs = {"factors": factors, "measurements": measurements}
    else:
        if cfg.get("scene") is None:
            raise strategies.CalibrationError("no scene chosen; add +scene=<name> (e.g. +scene=repose)")
        params = OmegaConf.to_container(cfg.scene, resolve=True)
        observables = [Observable(params.pop("name"), c["observable"], params)]
        inputs = {"factors": factors, "target": c["target"], "tolerance": c["tolerance"]}
    inputs |= {"verification_seeds": c["verification_seeds"], "settings": settings}
    if c["simulator"] == "synthetic":
        from ..calibration.synthetic import SyntheticSimulator

        run_fn = SyntheticSimulator()
    elif c["simulator"] == "scene":
        run_fn = None
    else:
        raise strategies.CalibrationError(
            f"calibration.simulator must be 'scene' or 'synthetic', got {c['simulator']!r}")
    store = ResultStore(c["store"]) if c.get("store") else None
    simulator = Simulator(
        material_of_config(cfg), observables, store=store, run_fn=run_fn,
        output_dir=out / "simulations", base_seed=int(cfg.seed), rayleigh_fraction=cfg.timestep.rayleigh_fraction,
        solver=OmegaConf.to_container(cfg.solver, resolve=True), device=cfg.device, n_jobs=c["n_jobs"],
        executor=make_executor(c.get("executor", "local"), c["n_jobs"], c.get("executor_options")),
        retry_failed=c.get("retry_failed", False),
    )
    return function, simulator, inputs


def _material_dir(value) -> Path | None:
    """Where else the calibrated material goes: "user" the user config folder's material/, null nowhere."""
    if value is None:
        return None
    return user_config_dir() / "material" if value == "user" else Path(value)


def _scene_defaults(cfg, scene: str) -> dict:
    """The scene's parameters: the +scene config when it is that scene, else scene/<name>.yaml."""
    if cfg.get("scene") is not None and cfg.scene.get("name") == scene:
        params = OmegaConf.to_container(cfg.scene, resolve=True)
    else:
        try:
            params = scene_config(scene)
        except KeyError as exc:
            raise strategies.CalibrationError(f"{exc.args[0]}; registered scenes: {sorted(available_scenes())}") from None
    params.pop("name", None)
    return params


def _summary(result: dict, files: dict) -> None:
    sims = result["simulations"]
    print(f"calibrate ({result['strategy']}): {sims['used']} simulations ({sims['new']} new, "
          f"{sims['from_store']} from the store, {sims['failed']} failed)")
    print("  optimum: " + ", ".join(f"{k} = {v:.5g}" for k, v in result["optimum"]["actual"].items()))
    verification = result.get("verification") or {}
    items = verification.items() if result["strategy"] == "multi" else [("", verification)] if verification else []
    for name, v in items:
        print(f"  verification{' ' + name if name else ''}: {v['mean']:.4g} +/- {v['sd'] or 0:.3g} over "
              f"{v['completed']} seeds, target {v['target']:.4g}, error {v['error']:+.3g}: "
              f"{'met' if v['met'] else 'NOT met'}")
    for f in result.get("failures", []):
        print(f"  FAILED twice: seed {f['seed']} at {f['point']}: {f['error'].splitlines()[0]}")
    print(f"  outputs: {files['json']}, {files['markdown']}" +
          (f", material {files['material'][-1]}" if files.get("material") else ""))
    if len(files.get("material", [])) > 1:
        print(f"  use it with: fjfsim material={Path(files['material'][-1]).stem} ..."
              + ("" if Path(files["material"][-1]).parent == user_config_dir() / "material"
                 else f" --config-dir {Path(files['material'][-1]).parent.parent}"))


def _fail(message: str, status: int):
    print(message, file=sys.stderr)
    sys.exit(status)
