"""Angle of repose of a heap of spheres, measured as in the cylinder-lifting test.

The physical test (Shi et al. 2022, section 2.4) photographs the heap from the front, segments
the image, extracts the heap boundary and fits a straight line to each side of it; two photos
are taken 90 degrees apart and the four side values are averaged. This module does the same
with particle states:

1. :func:`silhouette` -- an orthographic side view: every sphere is a disc on the vertical plane
   facing the camera (a telephoto photograph; a pixel is "fruit" if its centre is covered).
2. :func:`heap_boundary` -- the top of the heap in each image column, from the connected
   component of the silhouette that stands on the floor (stray fruit are dropped).
3. :func:`fit_flank` -- a least-squares line through one flank, without the crest and the toe.
4. :func:`angle_of_repose` -- steps 1-3 for each view and each side, and the mean.

Coordinates are SI: lengths in metres, z up, the floor (the support disc) at ``floor_z``.

What a silhouette measures: in each column, the highest fruit along the line of sight. Near the
crest that line grazes the heap over a short band of its surface, near the toe over a long one,
so the gaps between surface fruit show more near the crest and a rough flank reads a little
shallower than the cone through its outer fruit. For heaps the size of the reference test
(base radius 0.2 m) of 8-12 mm spheres this is 0.4 +- 0.2 deg with a random, non-overlapping
outer layer, and under 0.1 deg with a smooth (densely overlapping) one. The measurement keeps
the effect, because the photographs of the physical test have it too: simulated and physical
heaps are measured alike.
"""

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from fjfsim.io.state_file import read_final_state

DEFAULT_CREST_FRACTION = 0.2
"""Top part of the heap height left out of the flank fit: the rounded crest."""

DEFAULT_TOE_FRACTION = 0.2
"""Bottom part of the heap height left out of the flank fit: the toe, where the outline is that
of the last fruit lying on the floor. One fruit layer (about 20 mm) is about 17 % of the heap
of the reference test (about 120 mm), so a 10 % cut would fit into it."""

PIXELS_PER_SMALLEST_RADIUS = 10
"""Default image resolution: pixel size = smallest sphere radius / 10. On heaps of 8-12 mm
spheres a flank angle then differs from that of the exact (unpixelated) silhouette by 0.04 deg
(standard deviation; 0.12 deg at radius / 4), at a few milliseconds per view."""

_EIGHT_CONNECTED = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True)
class FlankFit:
    """Straight line ``z = slope * u + intercept`` [m] fitted to one side of a heap profile.

    ``angle_deg`` is the angle of the flank to the floor, positive for a heap rising towards
    its crest. ``u_m`` and ``z_m`` are the boundary points the line was fitted to.
    """

    side: str
    angle_deg: float
    slope: float
    intercept_m: float
    u_m: np.ndarray
    z_m: np.ndarray


@dataclass(frozen=True)
class ViewMeasurement:
    """One side view: its silhouette, boundary and the fit of both flanks.

    ``image[i, j]`` is the pixel at height ``z_m[i]`` and horizontal position ``u_m[j]`` (row 0 at
    the floor: plot with ``origin="lower"``); ``boundary_z_m[j]`` is the top of the heap in
    column j [m] (NaN where the heap does not reach).
    """

    view_deg: float
    image: np.ndarray
    u_m: np.ndarray
    z_m: np.ndarray
    boundary_z_m: np.ndarray
    left: FlankFit
    right: FlankFit


@dataclass(frozen=True)
class AngleOfRepose:
    """Angle of repose of a heap, the mean of both sides of each view.

    ``angles_deg`` are ordered as ``labels``: view0-left, view0-right, view90-left, ... .
    """

    angle_of_repose_deg: float
    angles_deg: np.ndarray
    labels: tuple
    views: tuple
    center_xy_m: tuple
    pixel_size_m: float


def silhouette(
    sphere_positions,
    sphere_radii,
    view_azimuth_rad: float,
    pixel_size_m: float,
    floor_z_m: float = 0.0,
    center_xy_m=(0.0, 0.0),
):
    """Rasterise the orthographic side view of spheres standing on the floor.

    The camera stands at azimuth ``view_azimuth_rad`` around the vertical axis through
    ``center_xy_m`` (measured from +x towards +y) and looks horizontally at that axis. The image
    plane is vertical; its horizontal coordinate ``u`` increases to the camera's right, along
    ``(-sin(az), cos(az), 0)``, with u = 0 on the axis. Each sphere projects to a disc of its
    radius; a pixel is set if its centre lies in a disc (exact point sampling, no anti-aliasing).
    Pixel centres lie on a fixed lattice, ``u = (j + 1/2) * pixel_size_m`` and
    ``z = floor_z_m + (i + 1/2) * pixel_size_m``, so that adding particles only extends the image.
    Parts below the floor are cut off.

    Args:
        sphere_positions: sphere centres [m], shape (M, 3).
        sphere_radii: sphere radii [m], shape (M,).
        view_azimuth_rad: azimuth of the camera [rad].
        pixel_size_m: side of a square pixel [m].
        floor_z_m: height of the floor [m].
        center_xy_m: (x, y) of the vertical axis the camera looks at [m].

    Returns:
        ``(image, u, z)``: boolean image of shape (len(z), len(u)), row 0 at the floor; the
        pixel-centre coordinates u [m], shape (columns,), and z [m], shape (rows,).
    """
    positions = np.asarray(sphere_positions, dtype=np.float64)
    radii = np.asarray(sphere_radii, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[1] != 3 or radii.shape != positions.shape[:1]:
        raise ValueError(
            f"sphere_positions must be (M, 3) and sphere_radii (M,), got {positions.shape} "
            f"and {radii.shape}"
        )
    if not pixel_size_m > 0.0:
        raise ValueError(f"pixel_size_m must be > 0, got {pixel_size_m}")
    across = np.array([-np.sin(view_azimuth_rad), np.cos(view_azimuth_rad)])
    u_sphere = (positions[:, :2] - np.asarray(center_xy_m, dtype=np.float64)) @ across
    height = positions[:, 2] - floor_z_m
    above_floor = height + radii > 0.0
    if not np.any(above_floor):
        raise ValueError("no sphere reaches above the floor")
    u_sphere, height, radii = u_sphere[above_floor], height[above_floor], radii[above_floor]

    # Columns whose centre lies in each disc's horizontal extent [u - r, u + r].
    first_column = np.ceil((u_sphere - radii) / pixel_size_m - 0.5).astype(np.int64)
    last_column = np.floor((u_sphere + radii) / pixel_size_m - 0.5).astype(np.int64)
    column_count_per_sphere = np.maximum(last_column - first_column + 1, 0)
    column_origin = first_column.min()
    column_total = int(last_column.max() - column_origin + 1)
    row_total = int(np.floor((height + radii).max() / pixel_size_m - 0.5)) + 1

    # One vertical run of covered pixels per (sphere, column) pair.
    sphere_of_run = np.repeat(np.arange(radii.shape[0]), column_count_per_sphere)
    run_start = np.cumsum(column_count_per_sphere) - column_count_per_sphere
    rank_in_sphere = np.arange(sphere_of_run.shape[0]) - run_start[sphere_of_run]
    column = first_column[sphere_of_run] + rank_in_sphere
    offset = (column + 0.5) * pixel_size_m - u_sphere[sphere_of_run]
    half_chord = np.sqrt(np.maximum(radii[sphere_of_run] ** 2 - offset**2, 0.0))
    centre_height = height[sphere_of_run]
    first_row = np.maximum(np.ceil((centre_height - half_chord) / pixel_size_m - 0.5), 0)
    last_row = np.minimum(
        np.floor((centre_height + half_chord) / pixel_size_m - 0.5), row_total - 1
    )
    covered = first_row <= last_row
    column = column[covered] - column_origin
    first_row = first_row[covered].astype(np.int64)
    last_row = last_row[covered].astype(np.int64)

    # Difference array along z: +1 where a run starts, -1 just past its end, then a running sum.
    shape = (row_total + 1, column_total)
    size = shape[0] * shape[1]
    starts = np.bincount(np.ravel_multi_index((first_row, column), shape), minlength=size)
    ends = np.bincount(np.ravel_multi_index((last_row + 1, column), shape), minlength=size)
    coverage = np.cumsum((starts - ends).reshape(shape), axis=0)[:-1]
    image = coverage > 0
    u = (column_origin + np.arange(column_total) + 0.5) * pixel_size_m
    z = floor_z_m + (np.arange(row_total) + 0.5) * pixel_size_m
    return image, u, z


def heap_boundary(image, u, z) -> np.ndarray:
    """Top of the heap in each column of a silhouette: the heap profile z_top(u) [m].

    The heap is the largest 8-connected component of the image that touches the floor (row 0);
    other components -- fruit that rolled away, fruit in flight -- are ignored. In each column the
    top is the upper edge of the highest heap pixel, ``z + pixel/2``.

    Args:
        image: boolean silhouette, shape (rows, columns), row 0 at the floor (see silhouette).
        u: column centres [m], shape (columns,).
        z: row centres [m], shape (rows,), evenly spaced, at least 2.

    Returns:
        z_top [m], shape (columns,); NaN in columns the heap does not cover.
    """
    image = np.asarray(image, dtype=bool)
    u = np.asarray(u, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    if image.ndim != 2 or image.shape != (z.shape[0], u.shape[0]) or z.shape[0] < 2:
        raise ValueError(
            f"image must have shape (len(z), len(u)) with len(z) >= 2, got {image.shape} for "
            f"{z.shape[0]} rows and {u.shape[0]} columns"
        )
    labels, _ = ndimage.label(image, structure=_EIGHT_CONNECTED)
    on_floor = np.unique(labels[0][labels[0] > 0])
    if on_floor.size == 0:
        raise ValueError("no part of the silhouette touches the floor; check floor_z")
    sizes = np.bincount(labels.ravel())
    heap = labels == on_floor[np.argmax(sizes[on_floor])]
    has_heap = heap.any(axis=0)
    top_row = heap.shape[0] - 1 - np.argmax(heap[::-1], axis=0)
    return np.where(has_heap, z[top_row] + 0.5 * (z[1] - z[0]), np.nan)


def fit_flank(
    u,
    z_top,
    side: str,
    crest_fraction: float = DEFAULT_CREST_FRACTION,
    toe_fraction: float = DEFAULT_TOE_FRACTION,
    floor_z: float = 0.0,
) -> FlankFit:
    """Fit a straight line to one flank of a heap profile and return its angle to the floor.

    The heap height H is the highest point of the profile above ``floor_z``; the crest is the
    column of that point (the mean position if several). The flank of ``side`` ("left": u below
    the crest, "right": above) is fitted between the heights ``floor_z + toe_fraction * H`` and
    ``floor_z + (1 - crest_fraction) * H``, in two passes:

    1. least squares ``z = slope * u + intercept`` through the profile points between those
       heights;
    2. the heights are turned into a range of u with the first line, and the fit is repeated on
       every profile point in that range.

    The second pass selects points by u, the regressor, instead of by z, the response: cutting
    on z drops the high points near the crest cut and the low points near the toe cut, which
    flattens the fitted line.

    Args:
        u: column positions [m], shape (columns,), increasing.
        z_top: heap profile [m], shape (columns,), NaN where there is no heap.
        side: "left" or "right".
        crest_fraction: fraction of H at the top left out (0 <= f < 1).
        toe_fraction: fraction of H at the bottom left out (0 <= f < 1 - crest_fraction).
        floor_z: floor height [m].
    """
    if side not in ("left", "right"):
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    if not (0.0 <= crest_fraction and 0.0 <= toe_fraction and toe_fraction + crest_fraction < 1.0):
        raise ValueError(
            f"need 0 <= toe_fraction, 0 <= crest_fraction and toe_fraction + crest_fraction < 1, "
            f"got {toe_fraction} and {crest_fraction}"
        )
    u = np.asarray(u, dtype=np.float64)
    z_top = np.asarray(z_top, dtype=np.float64)
    valid = np.isfinite(z_top)
    if not np.any(valid):
        raise ValueError("the heap profile is empty")
    heap_height = np.nanmax(z_top) - floor_z
    crest_u = u[valid & (z_top == np.nanmax(z_top))].mean()
    on_side = valid & ((u < crest_u) if side == "left" else (u > crest_u))
    z_low = floor_z + toe_fraction * heap_height
    z_high = floor_z + (1.0 - crest_fraction) * heap_height

    between_heights = on_side & (z_top > z_low) & (z_top < z_high)
    slope, intercept = _line_fit(u[between_heights], z_top[between_heights], side)
    u_limits = sorted(((z_low - intercept) / slope, (z_high - intercept) / slope))
    in_range = on_side & (u >= u_limits[0]) & (u <= u_limits[1])
    slope, intercept = _line_fit(u[in_range], z_top[in_range], side)
    inward = 1.0 if side == "left" else -1.0
    return FlankFit(
        side=side,
        angle_deg=float(np.degrees(np.arctan(inward * slope))),
        slope=slope,
        intercept_m=intercept,
        u_m=u[in_range],
        z_m=z_top[in_range],
    )


def angle_of_repose(
    sphere_positions,
    sphere_radii,
    center_xy=None,
    floor_z: float = 0.0,
    pixel_size_m: float | None = None,
    views_deg=(0.0, 90.0),
    crest_fraction: float = DEFAULT_CREST_FRACTION,
    toe_fraction: float = DEFAULT_TOE_FRACTION,
) -> AngleOfRepose:
    """Angle of repose of a heap of spheres, as the image analysis of the cylinder-lifting test.

    For each camera azimuth in ``views_deg`` the heap is rendered with :func:`silhouette`, its
    profile taken with :func:`heap_boundary` and both flanks fitted with :func:`fit_flank`; the
    angle of repose is the mean of the 2 * len(views_deg) flank angles (four for the default two
    views 90 degrees apart, as in the paper).

    Args:
        sphere_positions: sphere centres [m], shape (M, 3).
        sphere_radii: sphere radii [m], shape (M,).
        center_xy: (x, y) of the heap axis [m]; None uses the median of the sphere centres,
            which a few stray fruit barely move. The axis only sets the origin of u: an
            orthographic view gives the same angles for any axis.
        floor_z: height of the floor (the support disc) [m].
        pixel_size_m: image pixel size [m]; None uses the smallest radius / 10.
        views_deg: camera azimuths [deg].
        crest_fraction, toe_fraction: parts of the heap height left out of the fits.
    """
    positions = np.asarray(sphere_positions, dtype=np.float64)
    radii = np.asarray(sphere_radii, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[1] != 3 or positions.shape[0] == 0:
        raise ValueError(
            f"sphere_positions must have shape (M, 3) with M > 0, got {positions.shape}"
        )
    if radii.shape != positions.shape[:1] or np.any(~(radii > 0.0)):
        raise ValueError(f"sphere_radii must be positive with shape ({positions.shape[0]},)")
    if center_xy is None:
        center_xy = np.median(positions[:, :2], axis=0)
    center_xy = (float(center_xy[0]), float(center_xy[1]))
    if pixel_size_m is None:
        pixel_size_m = float(radii.min()) / PIXELS_PER_SMALLEST_RADIUS

    views = []
    for view_deg in views_deg:
        image, u, z = silhouette(
            positions, radii, np.radians(view_deg), pixel_size_m, floor_z, center_xy
        )
        boundary = heap_boundary(image, u, z)
        fits = {
            side: fit_flank(u, boundary, side, crest_fraction, toe_fraction, floor_z)
            for side in ("left", "right")
        }
        views.append(
            ViewMeasurement(float(view_deg), image, u, z, boundary, fits["left"], fits["right"])
        )
    angles = np.array([fit.angle_deg for view in views for fit in (view.left, view.right)])
    labels = tuple(f"view{view.view_deg:g}-{side}" for view in views for side in ("left", "right"))
    return AngleOfRepose(
        angle_of_repose_deg=float(angles.mean()),
        angles_deg=angles,
        labels=labels,
        views=tuple(views),
        center_xy_m=center_xy,
        pixel_size_m=float(pixel_size_m),
    )


def angle_of_repose_from_file(path, *, length_unit_m: float = 1.0, **options) -> AngleOfRepose:
    """:func:`angle_of_repose` of the spheres in a final-state ``.npz`` or a sphere ``.csv``.

    ``length_unit_m`` scales CSV lengths to metres (see ``fjfsim.io.state_file``); ``options``
    are passed to :func:`angle_of_repose`.
    """
    state = read_final_state(path, length_unit_m=length_unit_m)
    return angle_of_repose(state.sphere_position, state.sphere_radius, **options)


def _line_fit(u: np.ndarray, z: np.ndarray, side: str) -> tuple[float, float]:
    if u.shape[0] < 3:
        raise ValueError(
            f"only {u.shape[0]} boundary points on the {side} flank; the heap is too small for "
            "the pixel size, or the crest/toe fractions leave nothing"
        )
    slope, intercept = np.polyfit(u, z, 1)
    if slope == 0.0:
        raise ValueError(f"the {side} flank is flat")
    return float(slope), float(intercept)
