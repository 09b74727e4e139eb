"""Mirror worlds: the boundary terms of silhouettes seen in flat smooth reflectors
(docs/mirrors.md).

A flat shape whose BSDF is smooth (a `conductor`, or the reflecting lobe of a `dielectric`)
turns every path y -> m -> p that reflects at m on its plane into the straight line from y
to p' = R p, p reflected across the plane (R x = x - 2 n (n·x - c)). So an edge (a, b) seen
in the mirror from y is, for term (B), exactly the edge (R a, R b) seen directly: same
directions from y, same distance |y - p'| = |y - m| + |m - p|, and velocity R_lin ṗ for a
still mirror. Where the mirror is not in the way (the line y -> p' misses its outline, or y is
behind it), the two side paths of a sample see the same radiance, so the sample adds nothing.

`MirrorWorld` appends, for each such plane, a reflected copy of every vertex and face (with
the winding reversed, so that face normals are R_lin n and a silhouette seen from y is one
seen from R y) and of every edge not lying in the plane. The boundary kernels read the
extended arrays; the BVH and every ray query keep the real scene, whose vertices come first.
Velocities are carried to the copies (`velocities`), and adjoints back (`fold`).

Not covered here, and named by `limits` for the call that meets them: reflections of
reflections (two or more such planes), smooth shapes that are not flat, refraction (the view through a
smooth dielectric), and the motion of a mirror itself.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .placement import world_vertices

SMOOTH_BSDFS = ("conductor", "dielectric")   # delta BSDFs: their vertices see no edges of their own


@dataclass
class Plane:
    shape: int             # index of the flat smooth shape
    n: np.ndarray          # (3,) unit normal
    c: float               # n·x = c on the plane

    @property
    def R(self) -> np.ndarray:
        """(3, 3) the linear part of the reflection across the plane."""
        return np.eye(3) - 2.0 * np.outer(self.n, self.n)

    def reflect(self, x: np.ndarray) -> np.ndarray:
        return x - 2.0 * (x @ self.n - self.c)[:, None] * self.n


def smooth_shapes(scene) -> list[int]:
    """Indices of the shapes with a smooth (delta) BSDF."""
    return [s for s, sh in enumerate(scene.shapes) if sh.bsdf is not None and sh.bsdf.type in SMOOTH_BSDFS]


def scene_scale(V: np.ndarray) -> float:
    """The largest |coordinate| of the positions V (V, 3): what the flatness tolerances scale with."""
    return max(float(np.max(np.abs(V))) if len(V) else 1.0, 1e-30)


def shape_faces(scene, V: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray]:
    """(triangles (n, 3, 3), unit normals (n, 3)) of shape s's non-degenerate faces at the
    world positions V (V, 3) of all shapes' vertices, in scene order."""
    start = sum(len(sh.vertex_positions) for sh in scene.shapes[:s])
    tri = V[np.asarray(scene.shapes[s].faces, np.int64) + start]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ln = np.linalg.norm(fn, axis=1)
    return tri[ln > 0], fn[ln > 0] / ln[ln > 0, None]


def flat_planes(scene, V: np.ndarray) -> tuple[list[Plane], list[int]]:
    """(planes of the flat smooth shapes, indices of the others) at the world
    positions V (V, 3) of all shapes' vertices, in scene order. A shape is flat when all its
    faces have one normal (up to sign) and all its vertices lie in one plane, to 1e-6 of
    the scene's size."""
    scale = scene_scale(V)
    planes, curved = [], []
    for s in smooth_shapes(scene):
        tri, fn = shape_faces(scene, V, s)
        if len(tri) == 0:
            continue
        n = fn[0]
        pts = tri.reshape(-1, 3)
        c = float(np.mean(pts @ n))
        if np.all(np.abs(fn @ n) > 1.0 - 1e-6) and np.all(np.abs(pts @ n - c) <= 1e-6 * scale):
            planes.append(Plane(s, n, c))
        else:
            curved.append(s)
    return planes, curved


@dataclass
class Slab:
    shape: int             # index of the smooth dielectric
    n: np.ndarray          # (3,) unit normal of both faces
    c0: float              # n·x = c0 and n·x = c1 on them, c0 < c1
    c1: float
    eta: float             # index of refraction inside / outside


def flat_slabs(scene, V: np.ndarray) -> list[Slab]:
    """The slabs of the smooth dielectrics at the world positions V (V, 3): each pair of
    their face planes with opposite normals (a pane's front and back, a glass box's
    opposite faces), through which term (B) follows the refracted view
    (kernels/refraction.py)."""
    scale = scene_scale(V)
    out = []
    for s in smooth_shapes(scene):
        sh = scene.shapes[s]
        if sh.bsdf.type != "dielectric":
            continue
        tri, fn = shape_faces(scene, V, s)
        planes: list[tuple[np.ndarray, float]] = []
        for n, t in zip(fn, tri):
            c = float(np.mean(t @ n))
            if not any(float(n @ m) > 1.0 - 1e-6 and abs(c - d) <= 1e-6 * scale for m, d in planes):
                planes.append((n, c))
        for i, (n, c) in enumerate(planes):
            for m, d in planes[i + 1:]:
                if float(n @ m) < -1.0 + 1e-6 and abs(c + d) > 1e-6 * scale:
                    lo, hi = sorted((c, -d))
                    out.append(Slab(s, n, lo, hi, float(sh.bsdf.eta)))
    return out


class MirrorWorld:
    """The real scene's vertices, faces and edge table, followed by one reflected copy per
    flat smooth shape's plane (module docstring).

    V (V + P·V0, 3), normals (the same), faces (F + P·F0, 3), tri_shape (F + P·F0,): the
    extended geometry; arrays: the extended edge table (warp_rte.edge_table's fields).
    Copy j's vertex i is vertex V0·(j + 1) + i; V0, F0: the real counts.
    """

    def __init__(self, ds, V: np.ndarray, normals: np.ndarray, arrays: dict[str, np.ndarray]):
        self.planes, _ = flat_planes(ds.scene, V)
        self.slabs = flat_slabs(ds.scene, V)
        V0, F0 = len(V), len(ds.faces_np)
        self.V0 = V0
        Vs, Ns, Fs, Ts = [V], [normals], [ds.faces_np], [ds.tri_shape_np]
        edges = {k: [np.asarray(v)] for k, v in arrays.items()}
        scale = scene_scale(V)
        a, b = V[arrays["v0"]], V[arrays["v1"]]
        for j, pl in enumerate(self.planes):
            off_v, off_f = V0 * (j + 1), F0 * (j + 1)
            Vs.append(pl.reflect(V))
            Ns.append(normals @ pl.R)
            Fs.append(ds.faces_np[:, [0, 2, 1]] + off_v)          # reversed winding: normal R_lin n
            Ts.append(ds.tri_shape_np)
            # the mirror's own edges, and edges lying in its plane (a shape resting on it):
            # their reflections are themselves
            in_plane = (np.abs(a @ pl.n - pl.c) <= 1e-6 * scale) & (np.abs(b @ pl.n - pl.c) <= 1e-6 * scale)
            keep = (arrays["shape"] != pl.shape) & ~in_plane
            for k in ("v0", "v1"):
                edges[k].append(arrays[k][keep] + off_v)
            for k in ("f0", "f1"):
                f = arrays[k][keep]
                edges[k].append(np.where(f >= 0, f + off_f, -1))
            for k in ("crease", "hidden_back", "shape"):
                edges[k].append(arrays[k][keep])
        self.V = np.concatenate(Vs)
        self.normals = np.concatenate(Ns)
        self.faces = np.concatenate(Fs).astype(np.int32)
        self.tri_shape = np.concatenate(Ts).astype(np.int32)
        self.arrays = {k: np.concatenate(v).astype(np.int32) for k, v in edges.items()}

    @property
    def active(self) -> bool:
        return bool(self.planes)

    def extend(self, x: np.ndarray, linear: bool = True) -> np.ndarray:
        """(V + P·V0, ...) per-vertex values for the copies: vectors are reflected with
        R_lin (velocities, `linear`), flags are copied."""
        parts = [x]
        for pl in self.planes:
            parts.append(x @ pl.R if linear else x)
        return np.concatenate(parts)

    def fold(self, g: np.ndarray) -> np.ndarray:
        """(V0, 3): the adjoints g (V + P·V0, 3) of the extended vertices carried back to
        the real ones, g_real += R_lin g_copy (R_lin is symmetric)."""
        out = np.array(g[:self.V0], np.float64)
        for j, pl in enumerate(self.planes):
            out += g[self.V0 * (j + 1):self.V0 * (j + 2)] @ pl.R
        return out


def limits(scene, moving_shapes: set[int]) -> list[str]:
    """What the boundary terms still miss at smooth (delta) vertices in this scene, one
    sentence each (README, "Not covered"); moving_shapes: the indices of the shapes that
    move."""
    out = []
    V = world_vertices(scene)[0] if scene.shapes else np.zeros((0, 3))
    planes, others = flat_planes(scene, V) if scene.shapes else ([], [])
    slabs = flat_slabs(scene, V) if scene.shapes else []
    ids = (lambda idx: sorted({scene.shapes[s].id for s in idx}))
    is_glass = (lambda s: scene.shapes[s].bsdf.type == "dielectric")
    flat_glass = [p.shape for p in planes if is_glass(p.shape)]
    slab_glass = sorted({sl.shape for sl in slabs})
    curved = [s for s in others if s not in slab_glass]
    if curved:
        out.append(f"edges seen in or through the smooth shapes {ids(curved)}, which are neither flat nor "
                   "slabs, get no boundary term")
    if flat_glass:
        out.append(f"edges seen through the flat smooth dielectrics {ids(flat_glass)} (one refracting "
                   "face) get no boundary term; their reflections are covered")
    if slab_glass:
        out.append(f"of the views through the smooth dielectrics {ids(slab_glass)}, only those through "
                   "two parallel faces (a slab) are covered: their reflections, views through faces that "
                   "are not parallel, and views from inside get no boundary term")
    chain = [p.shape for p in planes] + slab_glass
    if len(chain) > 1:
        out.append(f"edges seen through or in more than one of the mirrors and slabs {ids(chain)} in a "
                   "row get no boundary term")
    moving = [s for s in chain if s in moving_shapes]
    if moving:
        out.append(f"the smooth shapes {ids(moving)} move: what is seen in or through them is not moved "
                   "with their own motion")
    return out
