"""Replay a Bayesian calibration from its result store, simulating nothing, and print every decision it takes:
the plan (explore or verify), P(pass) and its noise-limited ceiling, the part-done verifications it was pooled into
or re-sized, and each pooled-verification twin test (|mu_x - mu_q| + sd(mu_x - mu_q) against sigma_n sqrt(2 / m)).

Every run the search asks for is read from the store; the replay stops at the first one the store does not hold
(where the original run stopped, or where today's code departs from the code that made the store).

    python tools/replay_bayes.py --store /path/store.sqlite -- calibration/fidelities=repose_small_full \\
        +scene=repose calibration.tolerance=1.22 scene.fill=place calibration.factors.B.low=1.0e5

(the overrides after ``--`` are the calibration's own, without ``task``, ``calibration`` and the store; docs/calibration.md,
the full-scale Bayesian run, replayed this way.)
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile

import numpy as np


class NotStored(BaseException):
    """The search asked for a run the store does not hold (BaseException: no handler of the batch catches it)."""


def install_probes() -> None:
    """Wrap the search's decision points with printing probes; make a store miss raise :class:`NotStored`."""
    import fjfsim.calibration.bayesian as bayesian
    import fjfsim.runs.batch as batch

    def not_stored(self, key, job, obs):
        raise NotStored(key)

    batch.SimulationBatch._submit = not_stored
    twin = bayesian.verification_twin

    def probed_twin(gp, x, part_done, noise_sd):
        for q, coded, m, done in part_done:
            mu, cov = gp.predict(np.vstack([x, coded]), full_cov=True)
            sd = math.sqrt(max(cov[0, 0] + cov[1, 1] - 2 * cov[0, 1], 0.0))
            print(f"    twin test against point {q} ({done}/{m} seeds): |dmu| {abs(mu[0] - mu[1]):.3f} + sd "
                  f"{sd:.3f} = {abs(mu[0] - mu[1]) + sd:.3f} vs {noise_sd * math.sqrt(2 / m):.3f}; "
                  f"coded distance {np.abs(x - coded).max():.3f}")
        return twin(gp, x, part_done, noise_sd)

    bayesian.verification_twin = probed_twin
    plan, resize = bayesian._Decision.plan, bayesian._SearchState.resize

    def probed_resize(self, tolerance_of, new_seeds):
        out = resize(self, tolerance_of, new_seeds)
        if out:
            print(f"  re-sized (point: [old m, new m]): {out}")
        return out

    def probed_plan(self):
        p = plan(self)
        requests = [(np.round(x, 2).tolist(), self.state.names[f], n) for x, f, n in p.requests]
        print(f"step: {p.kind}, P(pass) {p.p_pass:.3f}, ceiling {p.p_ceiling:.3f}, pooled into {p.pooled}, "
              f"noise SD {self.noise:.3g}, runs {requests}", flush=True)
        return p

    bayesian._SearchState.resize = probed_resize
    bayesian._Decision.plan = probed_plan


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--store", required=True)
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args(argv)
    install_probes()
    import fjfsim.cli

    out = tempfile.mkdtemp(prefix="replay_bayes_")
    sys.argv = ["fjfsim", "task=calibrate", "calibration=bayes", "calibration.simulator=scene",
                f"calibration.store={args.store}", "calibration.material_dir=null", f"hydra.run.dir={out}",
                *args.overrides]
    try:
        fjfsim.cli.main()
    except NotStored as missing:
        print(f"replay ends: the next run ({missing}) is not in the store")
    except SystemExit as done:
        print(f"replay ends: the calibration finished from the store (exit {done.code})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
