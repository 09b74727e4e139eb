"""The placement maths of `kernels/placement.py` (and the film projection of
`kernels/tangents.py`) in float64 numpy, for the host: emitter area tables, the edge
velocities of the boundary terms and the camera-edge table. tests/test_placement.py checks
each function against its Warp kernel.

A pose is (translate t, axis-angle rotate r) about a pivot c: x_world = R(r) (x - c) + c + t.
"""
from __future__ import annotations

import numpy as np

from .scene import Scene, Sensor
from .transforms import rodrigues

# place_camera's fov_axis codes
FOV_AXIS_X, FOV_AXIS_Y, FOV_AXIS_DIAGONAL = 0, 1, 2


def fov_axis_code(axis: str, aspect: float) -> int:
    """place_camera's code of Mitsuba's fov_axis ("smaller" and "larger" resolved by the
    film's aspect = width / height)."""
    if axis == "smaller":
        axis = "x" if aspect <= 1.0 else "y"
    elif axis == "larger":
        axis = "x" if aspect >= 1.0 else "y"
    return {"x": FOV_AXIS_X, "y": FOV_AXIS_Y, "diagonal": FOV_AXIS_DIAGONAL}[axis]


def world_vertices(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """World vertices and normals (V, 3) of all shapes with their current poses, as
    place_vertices makes them; (3, 3) zeros for a scene without shapes."""
    vs, ns = [], []
    for sh in scene.shapes:
        R = rodrigues(np.asarray(sh.rotate, np.float64))
        c = np.asarray(sh.origin, np.float64)
        vs.append((np.asarray(sh.vertex_positions, np.float64) - c) @ R.T + c + np.asarray(sh.translate))
        n = np.zeros_like(vs[-1]) if sh.vertex_normals is None else np.asarray(sh.vertex_normals, np.float64)
        ns.append(n @ R.T)
    if not vs:
        return np.zeros((3, 3)), np.zeros((3, 3))
    return np.concatenate(vs), np.concatenate(ns)


def camera_frame(sensor: Sensor) -> np.ndarray:
    """(4, 3): origin, k_x right, k_y up, forward, as place_camera computes them."""
    M = np.asarray(sensor.to_world, np.float64)
    R = rodrigues(np.asarray(sensor.rotate, np.float64))
    left, up, fwd = (M[:3, i] / np.linalg.norm(M[:3, i]) for i in range(3))
    aspect = sensor.width / sensor.height
    axis = fov_axis_code(sensor.fov_axis, aspect)
    k = np.tan(0.5 * np.radians(float(sensor.fov)))
    if axis == FOV_AXIS_X:
        kx, ky = k, k / aspect
    elif axis == FOV_AXIS_Y:
        kx, ky = k * aspect, k
    else:
        kx, ky = k * aspect / np.sqrt(1 + aspect ** 2), k / np.sqrt(1 + aspect ** 2)
    return np.stack([M[:3, 3] + np.asarray(sensor.translate), (R @ -left) * kx, (R @ up) * ky, R @ fwd])


def project(points: np.ndarray, frame: np.ndarray, width: int, height: int) -> np.ndarray:
    """(n, 2) film positions (pixels, y down) of world points (n, 3) seen by the camera
    `frame` (camera_frame's layout), as kernels/tangents.py `project` computes them. Points
    in the camera's plane give inf or NaN (no warning)."""
    o, R, U, f = frame
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        v = points - o
        lam = v @ f
        sx = (v @ R) / (lam * np.dot(R, R))
        sy = (v @ U) / (lam * np.dot(U, U))
        return np.stack([(sx + 1) * 0.5 * width, (1 - sy) * 0.5 * height], axis=1)
