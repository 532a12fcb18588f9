"""Wall meshes and helpers shared by the built-in scenes (trimesh, metres)."""

from __future__ import annotations

import numpy as np
import trimesh

from fjfsim.rotations import about_axis, rotate


def plate(size_x: float, size_y: float, thickness: float = 0.01) -> trimesh.Trimesh:
    """A flat box whose top face is the plane z = 0, centred on the origin."""
    mesh = trimesh.creation.box(extents=(size_x, size_y, thickness))
    mesh.apply_translation((0.0, 0.0, -0.5 * thickness))
    return mesh


def tilt_about_y(angle_deg: float) -> np.ndarray:
    """Quaternion (x, y, z, w) of a rotation by ``angle_deg`` about +y.

    Applied to a plate, its +x direction then points downhill:
    R x = (cos a, 0, -sin a) and its normal R z = (sin a, 0, cos a).
    """
    return about_axis((0.0, 1.0, 0.0), np.radians(angle_deg))


def inclined_plate(angle_deg: float, length: float, width: float = 0.5):
    """A plate tilted by ``angle_deg`` about +y: its mesh, orientation (x, y, z, w), downhill and normal unit vectors."""
    q = tilt_about_y(angle_deg)
    return plate(length, width), q, rotate(q, [1.0, 0.0, 0.0]), rotate(q, [0.0, 0.0, 1.0])


def fit_acceleration(t: np.ndarray, s: np.ndarray) -> float:
    """Least-squares a of s(t) = s0 + v0 t + a t^2 / 2 [m/s^2]."""
    coeff = np.polyfit(np.asarray(t, float), np.asarray(s, float), 2)
    return float(2.0 * coeff[0])
