"""4x4 transforms with Mitsuba 3's meaning: float64 matrices acting on column vectors,
mapping object space to world space.

The builders match `mitsuba.ScalarTransform4f().translate/scale/rotate/look_at` (checked
numerically against Mitsuba 3.9.1 in tests/test_loader.py). A scene file's `<transform>`
applies its children in order, each one after the previous: `M = T_n @ ... @ T_1`
(`compose`).
"""
from __future__ import annotations

from typing import Iterable

import numpy as np


def translate(v) -> np.ndarray:
    """Translation by v (3,)."""
    m = np.eye(4)
    m[:3, 3] = np.asarray(v, dtype=np.float64).reshape(3)
    return m


def scale(v) -> np.ndarray:
    """Scaling by a scalar or per axis (3,)."""
    s = np.asarray(v, dtype=np.float64).reshape(-1)
    m = np.eye(4)
    m[[0, 1, 2], [0, 1, 2]] = np.broadcast_to(s, (3,))
    return m


def rodrigues(axis_angle) -> np.ndarray:
    """3x3 rotation by the axis-angle vector `axis_angle` (3,): angle |v| radians about v/|v|.

    Right-handed (counter-clockwise looking down the axis); the zero vector gives the identity.
    """
    v = np.asarray(axis_angle, dtype=np.float64).reshape(3)
    theta = float(np.linalg.norm(v))
    if theta == 0.0:
        return np.eye(3)
    k = v / theta
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.cos(theta) * np.eye(3) + np.sin(theta) * kx + (1.0 - np.cos(theta)) * np.outer(k, k)


def rotate(axis, angle_deg: float) -> np.ndarray:
    """Rotation by `angle_deg` degrees about the unit vector `axis` (Mitsuba's `rotate`).

    Mitsuba uses the axis as given, so only a unit axis gives it a rotation; the loader
    refuses other axes rather than guess.
    """
    a = np.asarray(axis, dtype=np.float64).reshape(3)
    m = np.eye(4)
    m[:3, :3] = rodrigues(a / np.linalg.norm(a) * np.deg2rad(angle_deg))
    return m


def coordinate_system_tangent(n) -> np.ndarray:
    """The first tangent of Mitsuba's `coordinate_system(n)` (Duff et al. 2017), n a unit (3,)."""
    x, y, z = np.asarray(n, dtype=np.float64).reshape(3)
    sign = 1.0 if z >= 0.0 else -1.0
    a = -1.0 / (sign + z)
    b = x * y * a
    return np.array([sign * x * x * a + 1.0, sign * b, -sign * x])


def look_at(origin, target, up=None) -> np.ndarray:
    """Mitsuba's look_at: the object's +z looks from `origin` toward `target`.

    Columns: x = normalize(cross(up, dir)), y = cross(dir, x), z = dir, translation = origin.
    Without `up`, Mitsuba takes the first tangent of coordinate_system(dir).
    Raises ValueError when target == origin or up is parallel to the view direction.
    """
    o = np.asarray(origin, dtype=np.float64).reshape(3)
    d = np.asarray(target, dtype=np.float64).reshape(3) - o
    if np.linalg.norm(d) == 0.0:
        raise ValueError("lookat: target equals origin")
    d = d / np.linalg.norm(d)
    u = coordinate_system_tangent(d) if up is None else np.asarray(up, dtype=np.float64).reshape(3)
    left = np.cross(u, d)
    if np.linalg.norm(left) <= 1e-9 * max(np.linalg.norm(u), 1e-300):
        raise ValueError(f"lookat: up {u.tolist()} is parallel to the view direction {d.tolist()}")
    left = left / np.linalg.norm(left)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = left, np.cross(d, left), d, o
    return m


def compose(transforms: Iterable[np.ndarray]) -> np.ndarray:
    """The product applying `transforms` in order (first one first): T_n @ ... @ T_1."""
    m = np.eye(4)
    for t in transforms:
        m = np.asarray(t, dtype=np.float64) @ m
    return m


def transform_points(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Apply the affine 4x4 `m` to points p (N, 3)."""
    return np.asarray(p, dtype=np.float64) @ m[:3, :3].T + m[:3, 3]


def transform_normals(m: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Apply the inverse transpose of `m`'s linear part to normals n (N, 3) and renormalise.

    Raises numpy.linalg.LinAlgError when `m` is singular.
    """
    out = np.asarray(n, dtype=np.float64) @ np.linalg.inv(m[:3, :3])
    return out / np.linalg.norm(out, axis=1, keepdims=True)
