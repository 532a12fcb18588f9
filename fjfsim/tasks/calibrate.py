"""``task=calibrate``: calibrate material parameters with the strategy chosen by ``calibration=<name>``.

Reads the ``calibration`` config section (configs/calibration/<name>.yaml), the base ``material``,
the scene of ``+scene=<name>`` (paper, bayes) or the measured-data file (multi), runs the strategy
on a :class:`~fjfsim.calibration.simulator.Simulator` backed by the result store, and writes
calibration.json, calibration.md (tables and plots per phase) and the calibrated material
``<material_name>.yaml`` into Hydra's run dir, and the material also into ``calibration.material_dir``:
by default ("user") the ``material/`` folder of the user config folder (``$FJFSIM_CONFIG_DIR``, else
``~/.config/fjfsim``), which fjfsim's search-path plugin puts on the config search path, so that
``fjfsim material=<material_name>`` uses it. Bad input (a UserError) exits with status 2 before any
simulation; a calibration stopped on the way (e.g. an unreachable target) writes what it has and
exits with 3 (an IncompleteResult; docs/errors.md).
"""

from __future__ import annotations

import re
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from omegaconf import OmegaConf

from ..calibration import report, strategies
from ..calibration.simulator import Observable, Simulator, make_executor
from ..calibration.store import ResultStore
from ..config_search import user_config_dir
from ..errors import IncompleteResult, UserError, message_of
from ..extensions import material_of_config
from ..checks import ParameterError, check_count, check_flag
from ..runner import check_writable
from ..scenes import available_scenes, load_scene, scene_config

MATERIAL_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]*")
"""What ``calibration.material_name`` may be: a file name in material/ and a Hydra choice, never a path."""


def run(cfg):
    c = OmegaConf.to_container(cfg.calibration, resolve=True)
    out = Path(HydraConfig.get().runtime.output_dir)
    try:
        strategy, simulator, inputs = _prepare(cfg, c, out)
    except (strategies.CalibrationError, ValueError, KeyError, TypeError) as exc:
        raise UserError(message_of(exc)) from exc
    try:
        with simulator:
            result = strategy(simulator, **inputs)
    except strategies.CalibrationError as exc:
        if exc.partial is None:
            raise UserError(message_of(exc)) from exc
        partial = exc.partial | {"error": str(exc), "synthetic": c["simulator"] == "synthetic"}
        if isinstance(exc, strategies.TargetUnreachable):
            partial["reachable_interval"] = list(exc.reachable)
        files = report.write(partial, out, c["material_name"], title=f"{c['name']} (stopped)")
        raise IncompleteResult(f"calibration stopped: {exc}; partial results: {files['json']}") from exc
    except (ValueError, KeyError) as exc:
        raise UserError(message_of(exc)) from exc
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
    for o in observables:
        known = load_scene(o.scene).observables
        if known and o.key not in known:
            key = "calibration.observable" if name != "multi" else f"the observable of measurement {o.label!r}"
            raise UserError(f"{key} = {o.key!r} is not what scene {o.scene!r} measures; its observables: {sorted(known)}")
    if not isinstance(c["material_name"], str) or not MATERIAL_NAME.fullmatch(c["material_name"]):
        raise UserError(f"calibration.material_name = {c['material_name']!r} must be a plain name (letters, digits, "
                        f"_ and -), as material=<name> selects it")
    check_flag("calibration.retry_failed", c.get("retry_failed", False))
    check_count("calibration.n_jobs", c["n_jobs"])
    material_dir = _material_dir(c.get("material_dir"))
    if material_dir is not None:
        check_writable(material_dir, "calibration.material_dir")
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


