"""The simulator as a calibration callback: samples x parameters in, samples x replicates out.

:class:`Simulator` maps an (n, k) matrix of actual factor values (factors named by material
paths such as ``"fjf_fjf.static_friction"``) to an (n, replicates) matrix of one observable
(e.g. ``angle_of_repose_deg``), the shape contract GrainLearning uses for its callbacks:

    responses = simulator(["fjf.poisson", "fjf_fjf.static_friction"], values, replicates=5)

Seeds. Replicate r of a point runs with seed ``base_seed + r``; rows repeated within one call
(a design's centre points) are further replicates, the m-th copy of a row using seeds
``base_seed + m * replicates + r``. Every point therefore sees the same seed sequence (common
random numbers), and a verification run at a point reuses the runs already made there.

Deduplication. Each simulation's spec (scene, resolved scene parameters, material dict, Rayleigh
fraction, solver options, seed, fjfsim version) is looked up in the :class:`ResultStore` first and
in this simulator's memory; only missing ones run. A run that raises or returns
``complete: false`` (or lacks the observable) is retried once; a second failure is stored as
``failed`` with its error, gives NaN in the responses and is listed in :attr:`Simulator.failures`,
so it is reported, never dropped. A spec stored as failed is not run again unless
``retry_failed=True``.

Parallelism. Missing simulations of one call run concurrently on an executor: by default a
``concurrent.futures.ProcessPoolExecutor`` with ``n_jobs`` (2) spawned workers, kept for the
simulator's life; ``n_jobs=1`` runs them in this process. Any object with
``submit(fn, *args) -> future`` (``future.result()``) can be passed as ``executor``:

* SLURM, with submitit (the library behind ``hydra-submitit-launcher``)::

      import submitit
      executor = submitit.AutoExecutor(folder="outputs/slurm")
      executor.update_parameters(slurm_partition="gpu", gpus_per_node=1, timeout_min=60)
      Simulator(..., executor=executor)          # each simulation is one SLURM job

* Ray (the runtime behind ``hydra-ray-launcher``), through :class:`RayExecutor`.

A Hydra launcher (``hydra/launcher=submitit_slurm`` or ``ray``) parallelises the *jobs of a
multirun*, e.g. ``fjfsim -m task=calibrate calibration=paper,bayes hydra/launcher=submitit_slurm``
runs each calibration as its own job. A calibration itself is sequential (each phase needs the
last one's responses), so its design points go through ``executor`` inside the job; the driver
process alone writes the store. Jobs of one multirun may share a store only on a local disk of one
host (SQLite WAL, see :mod:`fjfsim.calibration.store`); otherwise give each its own.

The function that runs one simulation is injectable (``run_fn``): by default
:class:`SceneRunner`, which calls :func:`fjfsim.runner.run_scene` without recording; tests and
benchmarks pass a cheap synthetic one (:mod:`fjfsim.calibration.synthetic`). It is called as
``run_fn(scene, scene_params, material, output_dir, seed=..., rayleigh_fraction=..., solver=...,
device=...)`` and returns a results dict; it must be picklable for the process pool. If it has a
``check(scene, scene_params)`` method, strategies call it before any simulation.
"""

from __future__ import annotations

import copy
import traceback
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fjfsim.calibration.store import ResultStore, simulation_key, simulation_spec
from fjfsim.checks import check_count
from fjfsim.interrupts import worker_pool
from fjfsim.materials import materials_from_config

MAX_ATTEMPTS = 2
"""A crashed simulation is run at most twice (retried once)."""


@dataclass(frozen=True)
class Observable:
    """What a simulation measures: ``key`` of the results dict of ``scene`` run with ``scene_params``."""

    scene: str
    key: str
    scene_params: Mapping = field(default_factory=dict)
    name: str = ""

    @property
    def label(self) -> str:
        return self.name or self.key


class SceneRunner:
    """Runs one simulation with :func:`fjfsim.runner.run_scene` (no recording, no final state)."""

    def __call__(self, scene, scene_params, material, output_dir, *, seed, rayleigh_fraction, solver, device):
        from fjfsim.runner import run_scene

        return run_scene(scene, dict(scene_params), dict(material), Path(output_dir), seed=seed, device=device,
                         rayleigh_fraction=rayleigh_fraction, solver=dict(solver or {}), rerun=False,
                         final_state=False, progress_interval_s=0.0)

    def check(self, scene: str, scene_params: Mapping) -> None:
        """Raise KeyError for an unregistered scene (its parameters are checked when it is built)."""
        from fjfsim.scenes import load_scene

        load_scene(scene)


class _DeferredFuture(Future):
    """A future whose call runs in this process when its result is first asked for."""

    def __init__(self, fn, args, kwargs):
        super().__init__()
        self._call = (fn, args, kwargs)

    def result(self, timeout=None):
        if self._call is not None:
            fn, args, kwargs = self._call
            self._call = None
            try:
                self.set_result(fn(*args, **kwargs))
            except BaseException as exc:  # noqa: BLE001 - handed to the caller through the future
                self.set_exception(exc)
        return super().result(timeout)


class InlineExecutor:
    """Runs each submitted call in this process (``n_jobs=1``), when its result is asked for: a batch's
    simulations then run one by one and each is stored as soon as it is done, so an interrupted batch
    keeps the finished ones."""

    def submit(self, fn, *args, **kwargs) -> Future:
        return _DeferredFuture(fn, args, kwargs)

    def shutdown(self, wait: bool = True) -> None:
        pass


class RayExecutor:
    """``submit`` as a Ray remote task; its ObjectRef's ``future()`` is a concurrent.futures.Future.

    Connects with ``ray.init(address)`` (None: a local Ray, "auto": the running cluster)."""

    def __init__(self, address: str | None = "auto", **remote_options):
        import ray

        if not ray.is_initialized():
            ray.init(address=address)
        self._ray, self._options = ray, remote_options

    def submit(self, fn, *args, **kwargs) -> Future:
        task = self._ray.remote(**self._options)(fn) if self._options else self._ray.remote(fn)
        return task.remote(*args, **kwargs).future()

    def shutdown(self, wait: bool = True) -> None:
        pass


def local_executor(n_jobs: int):
    """This process for ``n_jobs = 1`` (:class:`InlineExecutor`), else a pool of ``n_jobs`` spawned
    processes that end with the run (:func:`fjfsim.interrupts.worker_pool`)."""
    if n_jobs == 1:
        return InlineExecutor()
    return worker_pool(n_jobs)


def make_executor(kind: str, n_jobs: int = 2, options: Mapping | None = None):
    """An executor by name: "local" (None: the simulator makes a process pool of ``n_jobs``),
    "submitit" (SLURM; ``options`` go to ``AutoExecutor.update_parameters``, ``folder`` to its
    constructor) or "ray" (``options``: ``address`` and ``ray.remote`` options)."""
    options = dict(options or {})
    if kind == "local":
        if options:
            raise ValueError(f"the local executor takes no options, got {sorted(options)}")
        return None
    if kind == "submitit":
        import submitit

        executor = submitit.AutoExecutor(folder=options.pop("folder", "outputs/submitit"))
        executor.update_parameters(**options)
        return executor
    if kind == "ray":
        return RayExecutor(options.pop("address", "auto"), **options)
    raise ValueError(f"executor must be 'local', 'submitit' or 'ray', got {kind!r}")


@dataclass(frozen=True)
class Failure:
    """A simulation that failed twice: which point, which seed, why."""

    key: str
    point: dict
    seed: int
    observable: str
    error: str
    attempts: int


def _attempt(run_fn, scene, scene_params, material, output_dir, seed, rayleigh_fraction, solver, device,
             response_key) -> tuple[str, dict | None, str | None]:
    """One attempt in a worker: ("ok", results, None) or ("failed", None, error)."""
    try:
        results = run_fn(scene, scene_params, material, output_dir, seed=seed, rayleigh_fraction=rayleigh_fraction,
                         solver=solver, device=device)
    except Exception as exc:  # noqa: BLE001 - a crashed simulation is data, reported by the caller
        return "failed", None, f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}"
    if not isinstance(results, Mapping):
        return "failed", None, f"the simulation returned {type(results).__name__}, not a results dict"
    if results.get("complete") is False:
        return "failed", None, f"incomplete simulation: {results.get('error')}"
    value = results.get(response_key)
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not np.isfinite(value):
        return "failed", None, f"results have no finite {response_key!r} (got {value!r})"
    return "ok", dict(results), None


def set_path(material: dict, path: str, value: float) -> None:
    """Set ``material["fjf_fjf"]["static_friction"] = value`` for path ``"fjf_fjf.static_friction"``."""
    node = material
    *parents, leaf = path.split(".")
    for name in parents:
        if not isinstance(node.get(name), dict):
            raise KeyError(f"factor {path!r}: the material has no section {name!r} (sections: {sorted(node)})")
        node = node[name]
    if leaf not in node:
        raise KeyError(f"factor {path!r}: material section {'.'.join(parents)!r} has no field {leaf!r} "
                       f"(fields: {sorted(node)})")
    node[leaf] = float(value)


def get_path(material: Mapping, path: str) -> float:
    node = material
    for name in path.split("."):
        node = node[name]
    return float(node)


def material_at(base: Mapping, factors: Sequence[str], values: Sequence[float]) -> dict:
    """A deep copy of ``base`` with each factor path set to its value."""
    material = copy.deepcopy(dict(base))
    for path, value in zip(factors, values):
        set_path(material, path, value)
    return material


class Simulator:
    """Responses of one or more observables at design points, with dedup, retry and parallel runs.

    ``base_material`` is a material dict in the shape of ``configs/material/*.yaml``;
    ``observables`` the observables by name (the first is the default).
    """

    def __init__(
        self,
        base_material: Mapping,
        observables: Observable | Sequence[Observable],
        *,
        store: ResultStore | None = None,
        run_fn: Callable | None = None,
        output_dir: str | Path = "outputs/simulations",
        base_seed: int = 0,
        rayleigh_fraction: float = 0.22,
        solver: Mapping | None = None,
        device: str = "cpu",
        n_jobs: int = 2,
        executor=None,
        retry_failed: bool = False,
    ):
        self.base_material = copy.deepcopy(dict(base_material))
        materials_from_config(self.base_material)  # a bad base material fails here, before any run
        observables = [observables] if isinstance(observables, Observable) else list(observables)
        if not observables:
            raise ValueError("a simulator needs at least one observable")
        self.observables = {o.label: o for o in observables}
        if len(self.observables) != len(observables):
            raise ValueError(f"observable names must be unique, got {[o.label for o in observables]}")
        self.store = store
        self.run_fn = SceneRunner() if run_fn is None else run_fn
        self.output_dir = Path(output_dir)
        if isinstance(base_seed, bool) or not isinstance(base_seed, (int, np.integer)):
            raise TypeError(f"base_seed must be an integer, got {base_seed!r}")
        self.base_seed = int(base_seed)
        self.rayleigh_fraction = float(rayleigh_fraction)
        self.solver = dict(solver or {})
        self.device = device
        self.n_jobs = check_count("n_jobs", n_jobs)
        self._executor = executor
        self._owns_executor = executor is None
        self.retry_failed = bool(retry_failed)
        self._memory: dict[str, tuple[str, dict | None, str | None, int]] = {}
        self.used_keys: set[str] = set()
        """Distinct simulations this simulator's callers have asked for (run, stored or remembered)."""
        self.new_simulations = 0
        """Simulations run to completion or to their last failure by this simulator (retries not counted)."""
        self.attempts = 0
        """Attempts made, retries included."""
        self.store_hits = 0
        self.failures: list[Failure] = []
        self.calls = 0

    # -- lifecycle -----------------------------------------------------------------------------

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        if self._owns_executor and self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None

    @property
    def executor(self):
        if self._executor is None:
            self._executor = local_executor(self.n_jobs)
        return self._executor

    # -- checks --------------------------------------------------------------------------------

    def observable(self, name: str | None = None) -> Observable:
        if name is None:
            return next(iter(self.observables.values()))
        if name not in self.observables:
            raise KeyError(f"unknown observable {name!r}; this simulator measures {sorted(self.observables)}")
        return self.observables[name]

    def check(self, factors: Sequence[str], values: np.ndarray) -> None:
        """Raise before any simulation if a factor path is unknown, a value is outside its physical
        range (the engine's ParameterError), or an observable's scene is unknown to ``run_fn``."""
        values = self._matrix(factors, values)
        for row in values:
            materials_from_config(material_at(self.base_material, factors, row))
        check = getattr(self.run_fn, "check", None)
        if check is not None:
            for o in self.observables.values():
                check(o.scene, o.scene_params)

    def seeds(self, replicates: int) -> list[int]:
        return [self.base_seed + r for r in range(replicates)]

    # -- the callback --------------------------------------------------------------------------

    def __call__(self, factors: Sequence[str], values: np.ndarray, replicates: int = 1,
                 observable: str | None = None, seed_offset: int = 0) -> np.ndarray:
        """Responses, shape (n, replicates); NaN where a simulation failed twice."""
        return self.evaluate(factors, values, replicates, observable, seed_offset)["responses"]

    def evaluate(self, factors: Sequence[str], values: np.ndarray, replicates: int = 1,
                 observable: str | None = None, seed_offset: int = 0) -> dict:
        """Like ``__call__``, also returning the seeds (n, replicates), the simulation keys and the
        failures of this call: {"responses", "seeds", "keys", "failures"}. ``seed_offset`` shifts
        the seeds (more replicates at points already run: offset = replicates run there so far)."""
        self.calls += 1
        obs = self.observable(observable)
        values = self._matrix(factors, values)
        check_count("replicates", replicates)
        n = len(values)
        seen: dict[bytes, int] = {}
        seeds = np.zeros((n, replicates), dtype=int)
        for i, row in enumerate(values):
            copy_index = seen.get(row.tobytes(), 0)
            seen[row.tobytes()] = copy_index + 1
            seeds[i] = self.base_seed + int(seed_offset) + copy_index * replicates + np.arange(replicates)
        jobs: dict[str, dict] = {}
        keys = np.empty((n, replicates), dtype=object)
        for i, row in enumerate(values):
            material = material_at(self.base_material, factors, row)
            for r in range(replicates):
                spec = simulation_spec(obs.scene, obs.scene_params, material, seed=int(seeds[i, r]),
                                       rayleigh_fraction=self.rayleigh_fraction, solver=self.solver)
                key = simulation_key(spec)
                keys[i, r] = key
                jobs.setdefault(key, {"spec": spec, "material": material, "point": dict(zip(factors, map(float, row)))})
        self.used_keys.update(jobs)
        self._resolve(jobs, obs)
        responses = np.full((n, replicates), np.nan)
        failures: dict[str, Failure] = {}
        for (i, r), key in np.ndenumerate(keys):
            status, results, error, attempts = self._memory[key]
            if status == "ok":
                responses[i, r] = float(results[obs.key])
            else:
                failures[key] = Failure(key, jobs[key]["point"], int(seeds[i, r]), obs.label, error, attempts)
        known = {f.key for f in self.failures}
        self.failures.extend(f for k, f in failures.items() if k not in known)
        return {"responses": responses, "seeds": seeds, "keys": keys, "failures": list(failures.values())}

    # -- internals -----------------------------------------------------------------------------

    def _matrix(self, factors: Sequence[str], values: np.ndarray) -> np.ndarray:
        factors = list(factors)
        if not factors or len(set(factors)) != len(factors):
            raise ValueError(f"factors must be distinct material paths, got {factors}")
        for path in factors:
            set_path(copy.deepcopy(self.base_material), path, 0.0)  # unknown paths raise KeyError
        values = np.atleast_2d(np.asarray(values, dtype=float))
        if values.ndim != 2 or values.shape[1] != len(factors):
            raise ValueError(f"values must have shape (n, {len(factors)}) for factors {factors}, got {values.shape}")
        if not np.all(np.isfinite(values)):
            raise ValueError("factor values must be finite")
        return values

    def _resolve(self, jobs: dict[str, dict], obs: Observable) -> None:
        """Fill self._memory for every key of ``jobs``: memory, then store, then simulation."""
        missing = [k for k in jobs if k not in self._memory
                   or self._memory[k][0] == "ok" and obs.key not in self._memory[k][1]]
        stored = self.store.get_many(missing) if self.store is not None and missing else {}
        pending = []
        for key in missing:
            row = stored.get(key)
            usable = row is not None and (row.ok and obs.key in (row.results or {}) or
                                          not row.ok and not self.retry_failed)
            if usable:
                self.store_hits += 1
                self._memory[key] = (row.status, row.results, row.error, row.attempts)
            else:
                pending.append(key)
        attempts = {key: 0 for key in pending}
        while pending:
            futures = {key: self._submit(key, jobs[key], obs) for key in pending}
            pending = []
            for key, future in futures.items():
                attempts[key] += 1
                self.attempts += 1
                try:
                    status, results, error = future.result()
                except Exception as exc:  # noqa: BLE001 - a worker that died: the same as a crash
                    status, results, error = "failed", None, f"{type(exc).__name__}: {exc}"
                if status == "failed" and attempts[key] < MAX_ATTEMPTS:
                    pending.append(key)
                    continue
                self.new_simulations += 1
                self._memory[key] = (status, results, error, attempts[key])
                if self.store is not None:
                    self.store.put(jobs[key]["spec"], status, results=results, error=error, attempts=attempts[key])

    def _submit(self, key: str, job: dict, obs: Observable):
        spec = job["spec"]
        return self.executor.submit(
            _attempt, self.run_fn, spec["scene"], dict(obs.scene_params), job["material"],
            str(self.output_dir / key[:16]), spec["seed"], self.rayleigh_fraction, self.solver, self.device, obs.key,
        )
