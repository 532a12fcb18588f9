"""Unit quaternions in NumPy, ordered (x, y, z, w) as Warp and the final-state file order them."""

from __future__ import annotations

import numpy as np


def rotate(q_xyzw, v) -> np.ndarray:
    """Rotate vector(s) ``v`` (3,) or (n, 3) by the unit quaternion(s) ``q`` (x, y, z, w), (4,) or (n, 4):
    v' = v + w t + u x t with t = 2 u x v (u the vector part), the expanded q v q*."""
    q = np.asarray(q_xyzw, dtype=float)
    u, w = q[..., :3], q[..., 3:4]
    v = np.asarray(v, dtype=float)
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (broadcast), the same products and differences as ``np.cross`` without its axis
    handling (a fill's placement rotates one small clump at a time)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def conjugate(q_xyzw) -> np.ndarray:
    """q* = (-x, -y, -z, w): the inverse rotation of a unit quaternion."""
    return np.asarray(q_xyzw, dtype=float) * np.array([-1.0, -1.0, -1.0, 1.0])


def rotate_inverse(q_xyzw, v) -> np.ndarray:
    """Rotate ``v`` by the inverse of ``q`` (world -> body frame when ``q`` is body -> world)."""
    return rotate(conjugate(q_xyzw), v)


def multiply(a, b) -> np.ndarray:
    """The Hamilton product a b (apply b, then a)."""
    ax, ay, az, aw = np.asarray(a, dtype=float)
    bx, by, bz, bw = np.asarray(b, dtype=float)
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def about_axis(axis, angle_rad: float) -> np.ndarray:
    """The rotation by ``angle_rad`` about ``axis`` (any length): (sin(a/2) n, cos(a/2))."""
    n = np.asarray(axis, dtype=float)
    n = n / np.linalg.norm(n)
    return np.concatenate([np.sin(0.5 * angle_rad) * n, [np.cos(0.5 * angle_rad)]])


def random_quaternions(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` rotations uniformly distributed over SO(3), shape (n, 4) (Shoemake 1992)."""
    u1, u2, u3 = rng.random((3, n))
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    return np.column_stack([a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2),
                            b * np.sin(2 * np.pi * u3), b * np.cos(2 * np.pi * u3)])
