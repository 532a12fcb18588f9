"""Bias of flank-fit rules on rough synthetic cones (fjfsim.measure.synthetic), for docs/measurement.md.

Each heap is a rough 30 deg cone of 8-12 mm spheres, base radius 0.2 m; its two headline views (0 and
90 deg) give four independent flanks. Every flank is fitted with crest and toe fractions 0.2 by:

* ``true_band``: least squares over the columns where the cone's trend lies between the cut heights
  (a window that does not depend on the noise: it checks that the synthetic silhouette keeps 30 deg);
* ``fjfsim``: fjfsim.measure.repose.fit_flank: windows from the line, no point below the toe cut;
* ``both_cuts_on_profile``: the same, but no point above the crest cut either;
* ``line_only``: the same, windows from the line alone (the profile not cut);
* ``heights``: every flank point between the cut heights (selection by height);
* ``two_pass``: the rule before fit_flank's: heights, then every point in the line's range of u.

Prints and writes a JSON summary: per rule the mean bias of the heap angle (mean of 4 flanks) against
30 deg, its standard error over heaps, and the mean difference from ``true_band`` (paired) with its.
``--rim-figure`` draws the right flank of a heap cut off at the disc edge with rim fruit beyond its
foot (fjfsim.measure.synthetic.heap_with_rim_fruit), fitted by ``fjfsim`` and by ``two_pass``.

    python tools/repose_fit_rules.py --heaps 600 --seed 1000 --out docs/measurement/fit_rules.json
    python tools/repose_fit_rules.py --heaps 0 --rim-figure docs/measurement/rim_fruit.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from fjfsim.measure.repose import fit_flank, heap_boundary, silhouette
from fjfsim.measure.synthetic import DEFAULT_ROUGHNESS_M, cone, heap_with_rim_fruit, rough_heap

ANGLE_DEG, BASE_RADIUS_M, RHO_MAX_M = 30.0, 0.2, 0.22
CREST = TOE = 0.2
RULES = ("true_band", "fjfsim", "both_cuts_on_profile", "line_only", "heights", "two_pass")


def flank_angles(u, z, side, trend):
    """Angle [deg] of one flank under each rule of :data:`RULES`."""
    valid = np.isfinite(z)
    height = np.nanmax(z)
    crest_u = u[valid & (z == height)].mean()
    on_side = valid & ((u < crest_u) if side == "left" else (u > crest_u))
    z_toe, z_crest = TOE * height, (1 - CREST) * height
    inward = 1.0 if side == "left" else -1.0

    def line(selection):
        return np.polyfit(u[selection], z[selection], 1)

    def angle(selection):
        return float(np.degrees(np.arctan(inward * line(selection)[0])))

    def fixed_point(eligible):
        """Longest run of ``eligible`` columns where the line lies between the cuts, to a fixed point."""
        slope, intercept = line(between_heights)
        seen = []
        for _ in range(100):
            low, high = sorted(((z_toe - intercept) / slope, (z_crest - intercept) / slope))
            index = np.flatnonzero(eligible & (u >= low) & (u <= high))
            runs = np.split(index, np.flatnonzero(np.diff(index) > 1) + 1)
            run = max(runs, key=len)
            if (run[0], run[-1]) in seen:
                break
            seen.append((run[0], run[-1]))
            slope, intercept = line(run)
        return float(np.degrees(np.arctan(inward * slope)))

    between_heights = on_side & (z >= z_toe) & (z <= z_crest)
    slope, intercept = line(between_heights)
    low, high = sorted(((z_toe - intercept) / slope, (z_crest - intercept) / slope))
    trend_z = trend(np.abs(u))
    return {
        "true_band": angle(on_side & (trend_z >= z_toe) & (trend_z <= z_crest)),
        "fjfsim": fit_flank(u, z, side, CREST, TOE).angle_deg,
        "both_cuts_on_profile": fixed_point(between_heights),
        "line_only": fixed_point(on_side),
        "heights": angle(between_heights),
        "two_pass": angle(on_side & (u >= low) & (u <= high)),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--heaps", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0, help="first seed; heaps use seed, seed + 1, ...")
    parser.add_argument("--roughness-m", type=float, default=DEFAULT_ROUGHNESS_M,
                        help="SD of the surface roughness profile [m]")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--rim-figure", type=Path, default=None, help="PNG of a heap with rim fruit, both rules")
    args = parser.parse_args()
    if args.rim_figure is not None:
        rim_figure(args.rim_figure)
    if args.heaps < 1:
        return

    trend = cone(ANGLE_DEG, BASE_RADIUS_M)
    angles = {rule: [] for rule in RULES}  # per heap: mean of its four flanks
    residual_rms = []
    for seed in range(args.seed, args.seed + args.heaps):
        centres, radii = rough_heap(seed, trend, RHO_MAX_M, roughness_m=args.roughness_m)
        pixel = radii.min() / 10
        per_flank = {rule: [] for rule in RULES}
        for azimuth in (0.0, np.pi / 2):
            image, u, z = silhouette(centres, radii, azimuth, pixel)
            top = heap_boundary(image, u, z)
            for side in ("left", "right"):
                for rule, value in flank_angles(u, top, side, trend).items():
                    per_flank[rule].append(value)
                sign = -1.0 if side == "left" else 1.0
                mid = np.isfinite(top) & (sign * u > 0.2 * BASE_RADIUS_M) & (sign * u < 0.8 * BASE_RADIUS_M)
                line = np.polyfit(u[mid], top[mid], 1)
                residual_rms.append(float(np.std(top[mid] - np.polyval(line, u[mid]))))
        for rule in RULES:
            angles[rule].append(float(np.mean(per_flank[rule])))

    reference = np.array(angles["true_band"])
    summary = {
        "heaps": args.heaps,
        "first_seed": args.seed,
        "roughness_m": args.roughness_m,
        "outline_rms_about_line_m": float(np.mean(residual_rms)),
        "true_angle_deg": ANGLE_DEG,
        "rules": {},
    }
    for rule in RULES:
        heap = np.array(angles[rule])
        paired = heap - reference
        summary["rules"][rule] = {
            "bias_deg": float(heap.mean() - ANGLE_DEG),
            "bias_se_deg": float(heap.std(ddof=1) / np.sqrt(heap.size)),
            "minus_true_band_deg": float(paired.mean()),
            "minus_true_band_se_deg": float(paired.std(ddof=1) / np.sqrt(heap.size)),
        }
    print(f"{args.heaps} heaps, outline {1e3 * summary['outline_rms_about_line_m']:.2f} mm RMS about its line")
    for rule, row in summary["rules"].items():
        print(f"  {rule:10s} bias {row['bias_deg']:+.3f} +- {row['bias_se_deg']:.3f} deg, "
              f"minus true band {row['minus_true_band_deg']:+.3f} +- {row['minus_true_band_se_deg']:.3f} deg")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(summary, indent=2) + "\n")


def rim_figure(path: Path, seed: int = 4):
    """The right flank of view 0 of ``heap_with_rim_fruit(seed)``: its profile, the cut heights, and
    the points and line of ``fjfsim`` and of ``two_pass``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    centres, radii = heap_with_rim_fruit(seed)
    image, u, z = silhouette(centres, radii, 0.0, radii.min() / 10)
    top = heap_boundary(image, u, z)
    fit = fit_flank(u, top, "right", CREST, TOE)
    between_heights = (u > 0) & (top >= fit.toe_cut_m) & (top <= fit.crest_cut_m)
    slope, intercept = np.polyfit(u[between_heights], top[between_heights], 1)
    low, high = sorted(((fit.toe_cut_m - intercept) / slope, (fit.crest_cut_m - intercept) / slope))
    old = (u > 0) & (u >= low) & (u <= high) & np.isfinite(top)
    old_slope, old_intercept = np.polyfit(u[old], top[old], 1)

    fig, ax = plt.subplots(figsize=(8, 5.2))
    ax.imshow(image, origin="lower", extent=(u[0], u[-1], z[0], z[-1]), cmap="Greys", vmax=3.0, interpolation="nearest")
    ax.plot(u, top, color="black", lw=0.8, label="heap profile")
    for height, style, name in ((fit.toe_cut_m, ":", "toe cut"), (fit.crest_cut_m, "--", "crest cut")):
        ax.axhline(height, color="grey", ls=style, lw=0.8, label=name)
    for rule, points, line, colour in (
        ("two-pass (before)", old, (old_slope, old_intercept), "tab:red"),
        ("fjfsim", np.isin(u, fit.u_m), (fit.slope, fit.intercept_m), "tab:blue"),
    ):
        angle = np.degrees(np.arctan(-line[0]))
        ax.plot(u[points], top[points], ".", ms=2, color=colour)
        span = np.array([u[points].min(), u[points].max()])
        ax.plot(span, line[0] * span + line[1], color=colour, lw=1.4, label=f"{rule}: {angle:.2f} deg")
    ax.set_xlim(0.0, 0.235)
    ax.set_ylim(0.0, 0.17)
    ax.set_aspect("equal")
    ax.set_xlabel("u [m]")
    ax.set_ylabel("z [m]")
    ax.set_title(f"heap_with_rim_fruit({seed}), view 0: a 30 deg rough cone cut off at 0.201 m, "
                 "fruit lying on the disc rim beyond its foot", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
