"""Unit quaternions (x, y, z, w) rotating body-frame vectors into the world frame, in NumPy."""

from __future__ import annotations

import numpy as np


def rotate(q, v) -> np.ndarray:
    """v' = q v q* for quaternions q (4,) or (n, 4) and vectors v (3,) or (n, 3); returns (n, 3).

    With u = (x, y, z): v' = v + w t + u x t, t = 2 u x v.
    """
    q = np.asarray(q, dtype=float)
    v = np.atleast_2d(np.asarray(v, dtype=float))
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def rotate_inverse(q, v) -> np.ndarray:
    """q* v q: world-frame vectors into the body frame of q."""
    qc = np.array(q, dtype=float, copy=True)
    qc[..., :3] *= -1.0
    return rotate(qc, v)
