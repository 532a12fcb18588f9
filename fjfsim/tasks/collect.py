"""``task=collect``: gather the results.json files under a multirun directory into results.csv and a PNG plot.

The swept parameters are the overrides Hydra recorded for each job
(``.hydra/overrides.yaml``); the plotted value is ``task.value`` or the scene's main
observable (:attr:`fjfsim.scenes.Scene.main_observable`).
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import yaml

from ..scenes import load_scene


def collect(directory: Path, value: str | None = None):
    """Rows (overrides + results) of every job under ``directory``, the swept keys, and the plotted value key."""
    rows, swept = [], []
    for path in sorted(Path(directory).rglob("results.json")):
        results = json.loads(path.read_text())
        overrides_file = path.parent / ".hydra" / "overrides.yaml"
        overrides = yaml.safe_load(overrides_file.read_text()) if overrides_file.exists() else []
        params = {}
        for item in overrides or []:
            key, _, val = str(item).lstrip("+~").partition("=")
            if key != "scene" and not key.startswith("hydra"):
                params[key] = yaml.safe_load(val)
                if key not in swept:
                    swept.append(key)
        flat = {k: v for k, v in results.items() if not isinstance(v, (dict, list))}
        rows.append({"job_dir": str(path.parent), **params, **flat})
    if not rows:
        raise ValueError(f"no results.json under {directory}")
    value = value or main_observable(rows[0].get("scene"))
    varying = [k for k in swept if len({str(r.get(k)) for r in rows}) > 1]
    return rows, varying or swept, value


def main_observable(scene: str | None) -> str:
    """The scene's declared :attr:`~fjfsim.scenes.Scene.main_observable`; ValueError if it has none."""
    try:
        key = load_scene(str(scene)).main_observable
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{exc.args[0]}; name the value to plot with task.value=<results key>") from None
    if key is None:
        raise ValueError(f"scene {scene!r} declares no observables; name the value to plot with task.value=<results key>")
    return key


def write_outputs(rows, swept, value, out: Path):
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    if swept:
        x_key = swept[0]
        groups = {}
        for r in rows:
            label = ", ".join(f"{k}={r.get(k)}" for k in swept[1:])
            groups.setdefault(label, []).append((r.get(x_key), r.get(value)))
        for label, pts in groups.items():
            pts = sorted((x, y) for x, y in pts if x is not None and y is not None)
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=label or None)
        ax.set_xlabel(x_key)
        if len(groups) > 1:
            ax.legend()
    else:
        ax.plot(range(len(rows)), [r.get(value) for r in rows], "o")
        ax.set_xlabel("job")
    ax.set_ylabel(value)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / f"{value}.png", dpi=120)
    plt.close(fig)


def run(cfg):
    from hydra.core.hydra_config import HydraConfig

    directory = Path(str(cfg.task.dir))
    try:
        rows, swept, value = collect(directory, cfg.task.get("value"))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    out = Path(HydraConfig.get().runtime.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_outputs(rows, swept, value, out)
    print(f"collected {len(rows)} runs, swept {swept}: {out / 'results.csv'}, {out / (value + '.png')}")
    return {"n_runs": len(rows), "swept": swept, "value": value}
