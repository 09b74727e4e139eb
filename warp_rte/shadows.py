"""Host side of the shadow terms of point and spot lights (kernels/shadows.py, docs/shadows.md).

`ShadowTerms` builds the table of shadow edges (rows: a point or spot light, and an edge
that is a boundary edge or a silhouette seen from it), chosen in proportion to the angle
the edge subtends at the light, and runs the camera term (`shadow_camera_kernel`) in
sample chunks. The term at path vertices, and the term of the wedges that medium segments
cross (kernels/shadow_volumes.py), run inside kernels.boundary's path kernel, which
`warp_rte.boundary.BoundaryTerms` launches with the `Shadows` struct made here; the
lights' velocities travel in the velocity dict under id(emitters.position), their adjoints
come back under the same key.
"""
from __future__ import annotations

import numpy as np
import warp as wp

from . import kernel_cache
from .kernels import shadows as K
from .render import make_options
from .scene import Scene
from .upload import DeviceScene

__all__ = ["ShadowTerms", "shadow_table", "light_velocities", "moving_lights", "has_media", "EPS_SIDE"]

EPS_SIDE = 1.0e-4         # side offset across a shadow line, relative to the distance to the light
CHUNK = 8192              # camera shadow samples per launch


def _index(items, obj) -> int:
    """Position of obj in items by identity (dataclasses holding arrays cannot be compared)."""
    return next(i for i, x in enumerate(items) if x is obj)


def has_media(scene: Scene) -> bool:
    """Whether a shape bounds a medium or the camera sits in one."""
    return (any(sh.interior is not None or sh.exterior is not None for sh in scene.shapes)
            or any(getattr(s, "medium", None) is not None for s in scene.sensors))


def moving_lights(scene: Scene, params) -> list[int]:
    """Indices of the point and spot lights whose position moves with `params`."""
    out = []
    for name in params:
        kind, obj, field = scene.params.entry(name)
        if kind == "emitter" and field == "translate" and obj.type in ("point", "spot"):
            out.append(_index(scene.emitters, obj))
    return out


def light_velocities(ds: DeviceScene, name: str, direction) -> dict[int, np.ndarray]:
    """{id(emitters.position): (E, 3) ∂position/∂π · direction}: the translate of a point or
    spot light moves its position one for one; a rotation moves only its beam.

    For a translate, the emitters' frame, cut-off and beam width do not move: their zero
    velocities are included too, so that derivative_image can dot the interior adjoints
    with velocities instead of running the setup tape pixel by pixel."""
    E = ds.emitters
    out = {id(E.position): np.zeros((len(E.position), 3))}
    kind, obj, field = ds.scene.params.entry(name)
    if kind == "emitter" and field == "translate" and obj.type in ("point", "spot"):
        out[id(E.position)][_index(ds.scene.emitters, obj)] = np.asarray(direction, np.float64).reshape(3)
        out[id(E.frame)] = np.zeros((len(E.frame), 3, 3))
        out[id(E.cutoff)] = np.zeros(len(E.cutoff))
        out[id(E.beam_width)] = np.zeros(len(E.beam_width))
    return out


def shadow_table(ds: DeviceScene, arrays: dict[str, np.ndarray]):
    """Rows (light, edge) of shadow edges at the current positions (vectorised over edges).

    An edge casts a hard shadow from the point p if it is a boundary edge or a silhouette
    seen from p (one adjacent face toward p, the other away). Weight: the angle the edge
    subtends at p. Returns (light, v0, v1, pdf) (int32, int32, int32, float64), empty if none."""
    scene = ds.scene
    lights = [i for i, e in enumerate(scene.emitters) if e.type in ("point", "spot")]
    v0, v1, f0, f1 = arrays["v0"], arrays["v1"], arrays["f0"], arrays["f1"]
    empty = (np.zeros(0, np.int32),) * 3 + (np.zeros(0),)
    if not lights or len(v0) == 0:
        return empty
    V = ds.geometry.vertices.numpy().astype(np.float64)
    P = ds.emitters.position.numpy().astype(np.float64)
    tri = V[ds.faces_np]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    a, b = V[v0], V[v1]
    rows = []
    for li in lights:
        p = P[li]
        s0 = np.einsum("ij,ij->i", fn[f0], p - a)
        s1 = np.einsum("ij,ij->i", fn[np.maximum(f1, 0)], p - a)
        keep = (f1 < 0) | ((s0 > 0) != (s1 > 0))
        da, db = a - p, b - p
        la, lb = np.linalg.norm(da, axis=1), np.linalg.norm(db, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            ang = np.arctan2(np.linalg.norm(np.cross(da, db), axis=1), np.einsum("ij,ij->i", da, db))
        keep &= (la > 1e-12) & (lb > 1e-12) & np.isfinite(ang) & (ang > 1e-7)
        idx = np.nonzero(keep)[0]
        rows.append((np.full(len(idx), li), v0[idx], v1[idx], ang[idx]))
    light = np.concatenate([r[0] for r in rows]).astype(np.int32)
    if len(light) == 0:
        return empty
    w = np.concatenate([r[3] for r in rows])
    return (light, np.concatenate([r[1] for r in rows]).astype(np.int32),
            np.concatenate([r[2] for r in rows]).astype(np.int32), w / w.sum())


class ShadowTerms:
    """The shadow terms over one DeviceScene for a set of parameters.

    active: a point or spot light exists, has shadow edges, and something that moves a
    shadow line moves (a light's position, a vertex, the camera). samples: shadow samples
    per path vertex; the camera term takes `n_camera` samples in all."""

    def __init__(self, ds: DeviceScene, params, vertex_moves: np.ndarray, cam_moves: int,
                 samples: int = 1, eps: float = EPS_SIDE):
        self.ds = ds
        self.device = ds.device
        self.samples = int(samples)
        self.eps = float(eps)
        self.lights_move = bool(moving_lights(ds.scene, params))
        self.in_media = int(has_media(ds.scene))
        light, v0, v1, pdf = shadow_table(ds, ds.edge_arrays)
        self.count = len(light)
        self.active = self.count > 0 and (self.lights_move or bool(cam_moves) or bool(np.any(vertex_moves)))
        dev = self.device
        pad = (lambda x, dt: wp.array(x if len(x) else np.zeros(1, dt), device=dev))
        self._light = pad(light, np.int32)
        self._v0 = pad(v0, np.int32)
        self._v1 = pad(v1, np.int32)
        cdf = np.cumsum(pdf)
        if len(cdf):
            cdf[-1] = 1.0
        self._cdf = pad(cdf.astype(np.float32), np.float32)
        self._pdf = pad(pdf.astype(np.float32), np.float32)

    def struct(self, light_vel: np.ndarray | None) -> tuple[K.Shadows, wp.array]:
        """A Shadows struct for one launch, with its own zeroed light adjoint buffer
        (returned too: CPU atomics are plain +=, so each chunk has its own)."""
        dev = self.device
        nE = len(self.ds.emitters.position)
        s = K.Shadows()
        s.count = self.count if self.active else 0
        s.light, s.v0, s.v1, s.cdf, s.pdf = self._light, self._v0, self._v1, self._cdf, self._pdf
        lv = np.zeros((nE, 3)) if light_vel is None else light_vel
        s.light_vel = wp.array(lv.astype(np.float32), dtype=wp.vec3, device=dev)
        s.g_light = wp.zeros(nE, dtype=wp.vec3, device=dev)
        s.eps = self.eps
        s.samples = self.samples
        s.at_vertices = 1
        s.in_media = self.in_media
        return s, s.g_light

    def load(self) -> None:
        kernel_cache.load(K, self.device)

    def launch_camera(self, bopt, n: int, sh: K.Shadows, lin) -> None:
        """shadow_camera_kernel over n camera shadow samples from bopt.sample_begin on, with
        the velocities, pixel adjoints and outputs of `lin` (kernels/linear.py's Linear)."""
        ds = self.ds
        opt = make_options(ds.scene, 1, bopt.seed, 0)
        wp.launch(K.shadow_camera_kernel, dim=n, device=self.device,
                  inputs=[ds.geometry, ds.bsdfs, ds.media, ds.emitters, ds.camera, opt, bopt, sh, lin])
