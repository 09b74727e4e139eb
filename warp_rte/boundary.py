"""Host side of the boundary terms (B) and (C): edge tables, velocities, launches.

`BoundaryTerms` runs `kernels.boundary` over one `DeviceScene` for a set of parameters:
- `derivative_image(param, direction)`: forward mode, ∂I/∂π·direction per pixel, from the
  velocities of the world vertices and of the camera frame (`velocities`).
- `adjoints(image_adjoint)`: reverse mode, ∂loss/∂(geometry.vertices) and
  ∂loss/∂(camera.frame), for `Differentiator.leaf_gradients` to carry through the
  scene-setup tape with the interior adjoints, in one backward pass.
Both use the same samples for the same seed, so gradient(adjoint) = Σ adjoint ·
derivative_image holds to float rounding.

Launches are row chunks (vertex terms) or sample chunks (camera edges) on a thread pool,
each chunk with its own output buffers, summed in chunk order (docs/warp-notes.md: CPU atomics
are plain +=), so results do not depend on the number of threads.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np
import warp as wp

from . import kernel_cache
from .edge_table import build_edge_arrays, build_edge_tree, vertex_range
from .kernels import boundary as K
from .kernels.edges import Cones, Edges
from .kernels.refraction import EdgeSet, Slabs
from .kernels.geometry import Geometry
from .launch import row_chunks, run_tasks
from .mirrors import MirrorWorld, Slab
from .placement import camera_frame, project, world_vertices
from .render import make_options
from .scene import Scene
from .shadows import ShadowTerms, light_velocities
from .upload import DeviceScene

__all__ = ["BoundaryTerms", "velocities", "moving_sets", "camera_edges", "make_edges",
           "EDGE_SAMPLES", "EPS", "EPS_PX", "OFFSET", "CAMERA_CHUNK", "SCRATCH_VERTICES", "LIGHT_FRAC",
           # defined in edge_table and placement, importable from here as before
           "build_edge_arrays", "vertex_range", "world_vertices", "camera_frame"]

# defaults (see README "Boundary terms")
EDGE_SAMPLES = 1          # edge samples per path vertex
EPS = 1.0e-4              # angular offset of side rays (radians)
EPS_PX = 1.0e-3           # film offset of the camera side rays (pixels)
OFFSET = 1.0e-5           # x_D⁻ sits this far (relative to the scene size) before the surface
CAMERA_CHUNK = 8192       # camera edge samples per launch
SCRATCH_VERTICES = 32     # path vertices a thread keeps in reverse mode at first (doubled as needed)
LIGHT_FRAC = 0.8          # share of vertex edge samples guided toward the area emitters

def make_edges(arrays: dict[str, np.ndarray], vertex_moves: np.ndarray, V: np.ndarray, faces: np.ndarray,
               device: str) -> Edges:
    """The kernels' Edges: the table `arrays`, which edges move (vertex_moves (V,)), and the
    edge tree built from the world vertex positions V (V, 3) and triangles faces (F, 3)
    at the current pose."""
    E = Edges()
    n = len(arrays["v0"])
    E.count = n
    pad = (lambda a: a if len(a) else np.zeros(1, np.int32))
    for k in ("v0", "v1", "f0", "f1", "crease", "hidden_back", "shape"):
        setattr(E, k, wp.array(pad(arrays[k]), dtype=int, device=device))
    mv = (vertex_moves[arrays["v0"]] | vertex_moves[arrays["v1"]]).astype(np.int32) if n else np.zeros(1, np.int32)
    E.moves = wp.array(pad(mv), dtype=int, device=device)
    tree = build_edge_tree(arrays, V, faces, mv[:n].astype(bool))
    for k in ("order", "node_begin", "node_end", "node_child", "node_skip", "node_moves", "node_flags"):
        setattr(E, k, wp.array(pad(tree[k]), dtype=int, device=device))
    for k in ("node_lo", "node_hi", "node_axis"):
        setattr(E, k, wp.array(tree[k].astype(np.float32), dtype=wp.vec3, device=device))
    E.node_sin_cone = wp.array(tree["node_sin_cone"].astype(np.float32), dtype=float, device=device)
    return E


def make_slabs(slabs: list[Slab], device: str) -> Slabs:
    """The kernels' Slabs (kernels/refraction.py) for the slabs of warp_rte.mirrors.flat_slabs.
    A separate struct, not a field of Edges: the kernels pass structs by value, and the edge
    tree's walk copies Edges at every call."""
    S = Slabs()
    S.count = len(slabs)
    rows = list(slabs) or [Slab(-1, np.array([0.0, 0.0, 1.0]), 0.0, 0.0, 1.0)]
    S.n = wp.array(np.array([sl.n for sl in rows], np.float32), dtype=wp.vec3, device=device)
    for k in ("c0", "c1", "eta"):
        setattr(S, k, wp.array(np.array([getattr(sl, k) for sl in rows], np.float32), dtype=float, device=device))
    S.shape = wp.array(np.array([sl.shape for sl in rows], np.int32), dtype=int, device=device)
    return S


def velocities(ds: DeviceScene, name: str, direction) -> dict[int, np.ndarray]:
    """{id(live array): ∂(live array)/∂π · direction} for the world-space arrays a shape,
    sensor or light pose moves: geometry.vertices and geometry.normals (V, 3), camera.frame
    (4, 3), emitters.position (E, 3) (warp_rte.shadows.light_velocities).

    Central differences of the float64 placement maths (warp_rte.placement), step 1e-6: exact for
    translations and vertex offsets (linear), O(1e-12) relative for rotations and fov."""
    scene = ds.scene
    kind, obj, field = scene.params.entry(name)
    value = np.asarray(scene.params[name], np.float64)
    direction = np.asarray(direction, np.float64).reshape(value.shape)
    G = ds.geometry
    out = {id(G.vertices): np.zeros((len(G.vertices), 3)), id(G.normals): np.zeros((len(G.vertices), 3)),
           id(ds.camera.frame): np.zeros((4, 3))}
    out.update(light_velocities(ds, name, direction))
    if kind not in ("shape", "sensor") or (kind == "sensor" and obj is not ds.sensor):
        return out
    h = 1e-6
    old = getattr(obj, field)
    try:
        res = []
        for sgn in (1.0, -1.0):
            v = value + sgn * h * direction
            setattr(obj, field, v if value.ndim else float(v))
            res.append((*world_vertices(scene), camera_frame(ds.sensor)))
    finally:
        setattr(obj, field, old)
    (vp, np_, cp), (vm, nm, cm) = res
    if scene.shapes:
        out[id(G.vertices)] = (vp - vm) / (2 * h)
        out[id(G.normals)] = (np_ - nm) / (2 * h)
    out[id(ds.camera.frame)] = (cp - cm) / (2 * h)
    return out


# --------------------------------------------------------------------------- which things move
def moving_sets(scene: Scene, ds: DeviceScene, params) -> tuple[np.ndarray, int, int]:
    """(vertex_moves (V,) int32, camera moves, an area emitter moves) for `params`."""
    vm = np.zeros(len(ds.geometry.vertices), np.int32)
    cam = 0
    emit = 0
    for name in params:
        kind, obj, field = scene.params.entry(name)
        if kind == "shape" and field in ("translate", "rotate", "vertex_positions"):
            b0, b1 = vertex_range(ds, obj.id)
            vm[b0:b1] = 1
            if obj.emitter is not None:
                emit = 1
        elif kind == "sensor" and field in ("translate", "rotate", "fov") and obj is ds.sensor:
            cam = 1
    return vm, cam, emit


# --------------------------------------------------------------------------- camera edges
def _clip_film(p0: np.ndarray, p1: np.ndarray, W: float, H: float):
    """Liang-Barsky clip of film segments p0-p1 (n, 2) to [0, W] x [0, H].

    Returns (t0, t1) (n,): the kept parameter range, empty where t0 >= t1."""
    d = p1 - p0
    t0 = np.zeros(len(p0))
    t1 = np.ones(len(p0))
    for p, q in ((-d[:, 0], p0[:, 0]), (d[:, 0], W - p0[:, 0]), (-d[:, 1], p0[:, 1]), (d[:, 1], H - p0[:, 1])):
        with np.errstate(divide="ignore", invalid="ignore"):
            r = q / p
        par = p == 0.0
        t1 = np.where(par & (q < 0.0), -1.0, t1)          # parallel and outside
        t0 = np.where(~par & (p < 0.0), np.maximum(t0, r), t0)
        t1 = np.where(~par & (p > 0.0), np.minimum(t1, r), t1)
    return t0, t1


def camera_edges(arrays, V: np.ndarray, frame: np.ndarray, width: int, height: int,
                 near: float, edge_moves: np.ndarray, cam_moves: int, faces: np.ndarray,
                 hidden: np.ndarray):
    """Candidate edges seen from the camera, clipped to the near plane and the film
    (vectorised over edges).

    Returns (v0, v1, q0, q1, cdf, total length in pixels), or None if there is none."""
    o, f = frame[0], frame[3]
    v0, v1, f0, f1 = arrays["v0"], arrays["v1"], arrays["f0"], arrays["f1"]
    if len(v0) == 0:
        return None
    tri = V[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fn = fn / np.maximum(np.linalg.norm(fn, axis=1), 1e-300)[:, None]
    a, b = V[v0], V[v1]
    s0 = np.einsum("ij,ij->i", fn[f0], o - a)
    s1 = np.einsum("ij,ij->i", fn[np.maximum(f1, 0)], o - a)
    boundary = f1 < 0
    silhouette = (s0 > 0) != (s1 > 0)
    crease = (arrays["crease"] == 1) & ((s0 > 0) | (hidden == 0))
    keep = (boundary | silhouette | crease) & (edge_moves.astype(bool) | bool(cam_moves))
    la, lb = (a - o) @ f, (b - o) @ f
    keep &= ~((la < near) & (lb < near))
    # rows that are dropped may divide by zero here (an edge in the near plane, or through
    # the camera's origin); they are masked out below
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ta = np.where(la < near, (near - la) / (lb - la), 0.0)[:, None]
        tb = np.where(lb < near, (near - lb) / (la - lb), 0.0)[:, None]
        pa = a + ta * (b - a)
        pb = b + tb * (a - b)
    qa, qb = project(pa, frame, width, height), project(pb, frame, width, height)
    keep &= np.all(np.isfinite(qa), axis=1) & np.all(np.isfinite(qb), axis=1)
    qa, qb = np.where(keep[:, None], qa, 0.0), np.where(keep[:, None], qb, 0.0)
    t0, t1 = _clip_film(qa, qb, float(width), float(height))
    c0 = qa + t0[:, None] * (qb - qa)
    c1 = qa + t1[:, None] * (qb - qa)
    L = np.linalg.norm(c1 - c0, axis=1)
    keep &= (t1 > t0) & (L > 1e-9)
    if not keep.any():
        return None
    lengths = L[keep]
    cdf = np.cumsum(lengths) / lengths.sum()
    cdf[-1] = 1.0
    return (v0[keep].astype(np.int32), v1[keep].astype(np.int32), c0[keep].astype(np.float32),
            c1[keep].astype(np.float32), cdf.astype(np.float32), float(lengths.sum()))


# --------------------------------------------------------------------------- the terms
@dataclass
class _LaunchInputs:
    """What every boundary launch of one `BoundaryTerms._run` reads besides the scene."""
    edge_set: EdgeSet            # the edges, the area emitters' cones (_emitter_spheres), the slabs
    vel: wp.array                # velocities of the world vertices (forward mode)
    cam_vel: wp.array            # velocity of the camera frame (forward mode)
    light_vel: np.ndarray | None # velocity of the emitters' positions (forward mode)
    adj_flat: np.ndarray | None  # (pixels, 3) image adjoint (reverse mode)
    full_adj: wp.array | None    # the same as a Warp array, for the camera edges
    camera_edges: K.CameraEdges | None   # _camera_edge_table()


class BoundaryTerms:
    """Terms (B) and (C) over one DeviceScene, for a set of geometric parameters.

    sppe: camera edge samples per pixel (sppe · W · H in all); sppse: camera paths per pixel
    whose vertices sample edges (and term (C)); edge_samples: edge samples per vertex.
    Edges seen in flat mirrors and through flat slabs of smooth glass come with "camera"
    and "vertex" (warp_rte.mirrors, kernels/refraction.py).
    terms: any of "camera", "vertex" (= "surface" + "medium": term (B) at surface and at
    medium vertices), "C"; for measuring what each part is worth. The shadow lines of
    point and spot lights (warp_rte.shadows) come with "camera" and "vertex", or alone as
    "shadow_camera" and "shadow_vertex"; their wedges crossed by medium segments of the
    camera paths (kernels/shadow_volumes.py) are "shadow_volume".
    """

    def __init__(self, ds: DeviceScene, params, seed: int, sppe: int, sppse: int,
                 threads: int, edge_samples: int = EDGE_SAMPLES, terms=("camera", "vertex", "C", "shadow_volume"),
                 light_frac: float = LIGHT_FRAC):
        self.ds = ds
        self.scene = ds.scene
        self.device = ds.device
        self.seed = int(seed)
        self.sppe = int(sppe)
        self.sppse = int(sppse)
        self.threads = threads
        self.edge_samples = int(edge_samples)
        self.terms = set(terms)
        self.light_frac = float(light_frac)
        self.W, self.H = int(ds.sensor.width), int(ds.sensor.height)
        self.vertex_moves, self.cam_moves, self.emit_moves = moving_sets(self.scene, ds, params)
        self.mirrors = MirrorWorld(ds, ds.geometry.vertices.numpy().astype(np.float64),
                                   ds.geometry.normals.numpy().astype(np.float64), ds.edge_arrays)
        self.geometry = self._mirror_geometry() if self.mirrors.active else ds.geometry
        self.arrays = self.mirrors.arrays
        moves = self.mirrors.extend(self.vertex_moves, linear=False)
        self.edges = make_edges(self.arrays, moves, self.mirrors.V, self.mirrors.faces, self.device)
        self.slabs = make_slabs(self.mirrors.slabs, self.device)
        self.vmoves_wp = wp.array(moves, dtype=int, device=self.device)
        n_e = len(self.arrays["v0"])
        self.edge_moves = (moves[self.arrays["v0"]] | moves[self.arrays["v1"]]) if n_e else np.zeros(0, np.int32)
        self.stats = np.zeros(1, np.int64)
        self.shadows = ShadowTerms(ds, params, self.vertex_moves, self.cam_moves, edge_samples)

    def _mirror_geometry(self) -> Geometry:
        """The scene's Geometry with the mirror world's vertices, normals and faces
        (warp_rte.mirrors): the same BVH, whose real vertices and faces come first."""
        G, dev, mw = self.ds.geometry, self.device, self.mirrors
        out = Geometry()
        for name in Geometry.vars:
            setattr(out, name, getattr(G, name))
        out.vertices = wp.array(mw.V.astype(np.float32), dtype=wp.vec3, device=dev)
        out.normals = wp.array(mw.normals.astype(np.float32), dtype=wp.vec3, device=dev)
        out.indices = wp.array(mw.faces.reshape(-1), dtype=int, device=dev)
        out.tri_shape = wp.array(mw.tri_shape, dtype=int, device=dev)
        return out

    # ---------------------------------------------------------------- options
    def _bopt(self, mode: int, pixel_begin: int = 0, sample_begin: int = 0) -> K.BoundaryOptions:
        b = K.BoundaryOptions()
        b.mode = mode
        b.seed = self.seed
        b.spp = self.sppse
        b.edge_samples = self.edge_samples
        b.pixel_begin = pixel_begin
        b.cam_moves = int(self.cam_moves)
        b.emitters_move = int(self.emit_moves)
        b.eps = EPS
        b.eps_px = EPS_PX
        b.offset = OFFSET
        b.do_vertex_edges = (int("vertex" in self.terms or "surface" in self.terms)
                             | 2 * int("vertex" in self.terms or "medium" in self.terms))
        b.do_c = int("C" in self.terms)
        b.n_camera = self.sppe * self.W * self.H
        b.sample_begin = sample_begin
        b.film_w = self.W
        b.film_h = self.H
        b.light_frac = self.light_frac
        b.max_vertices = SCRATCH_VERTICES
        return b

    def _edge_set(self, V: np.ndarray) -> EdgeSet:
        """The kernels' EdgeSet: the edges, the slabs, and the emitters' cones at the world
        vertices V."""
        es = EdgeSet()
        es.edges = self.edges
        es.cones = self._emitter_spheres(V)
        es.slabs = self.slabs
        return es

    def _emitter_spheres(self, V: np.ndarray) -> Cones:
        """Bounding spheres (centres, radii) of the area emitters' live triangles."""
        centres, radii = [], []
        F = self.ds.faces_np
        for s, sh in enumerate(self.scene.shapes):
            if sh.emitter is None:
                continue
            idx = np.unique(F[self.ds.tri_shape_np == s])
            p = V[idx]
            c = 0.5 * (p.min(0) + p.max(0))
            centres.append(c)
            radii.append(float(np.max(np.linalg.norm(p - c, axis=1))) * 1.0001 + 1e-9)
        if not centres:
            centres, radii = [np.zeros(3)], [-1.0]
        cones = Cones()
        cones.center = wp.array(np.asarray(centres, np.float32), dtype=wp.vec3, device=self.device)
        cones.radius = wp.array(np.asarray(radii, np.float32), dtype=float, device=self.device)
        return cones

    def _anything_moves(self) -> bool:
        return bool(self.cam_moves or self.vertex_moves.any() or self.shadows.active)

    # ---------------------------------------------------------------- launches
    def _camera_edge_table(self) -> K.CameraEdges | None:
        """The candidate edges seen from the camera (`camera_edges`) for the kernel, or None
        if there is none."""
        ds, dev = self.ds, self.device
        frame = ds.camera.frame.numpy().astype(np.float64)
        cam_list = camera_edges(self.arrays, self.mirrors.V, frame, self.W, self.H, float(ds.sensor.near_clip),
                                self.edge_moves, self.cam_moves, self.mirrors.faces, self.arrays["hidden_back"])
        if cam_list is None:
            return None
        ce = K.CameraEdges()
        ce.v0, ce.v1, ce.q0, ce.q1, ce.cdf = (wp.array(a, dtype=t, device=dev) for a, t in
                                              zip(cam_list[:5], (int, int, wp.vec2, wp.vec2, float)))
        ce.total_length = cam_list[5]
        ce.slabs = self.slabs
        return ce

    def _path_chunk(self, mode: int, b0: int, b1: int, io: _LaunchInputs, outputs: list) -> None:
        """boundary_path_kernel over pixels [b0, b1) into outputs (image, gV, gF, stats,
        light adjoints)."""
        ds, dev, n = self.ds, self.device, b1 - b0
        opt = make_options(self.scene, self.sppse, self.seed, b0)
        bopt = self._bopt(mode, pixel_begin=b0)
        a = wp.array(io.adj_flat[b0:b1] if io.adj_flat is not None else np.zeros((n, 3), np.float32),
                     dtype=wp.vec3, device=dev)
        sh, outputs[4] = self.shadows.struct(io.light_vel)
        sh.at_vertices = int(bool(self.terms & {"vertex", "surface", "medium", "shadow_vertex"}))
        sh.in_media = sh.in_media * int("shadow_volume" in self.terms)
        while True:
            # reverse mode keeps each path's vertices; a path longer than the scratch is
            # counted in stats[1], and the launch runs again with twice as many (same random
            # numbers), so any depth is differentiated
            m = n * bopt.max_vertices if mode == K.MODE_REVERSE else 1
            scratch = K.Scratch()
            for field, t in (("o", wp.vec3), ("d", wp.vec3), ("t", float), ("face", int), ("g_y", wp.vec3),
                             ("g_t", float), ("g_o", wp.vec3), ("g_d", wp.vec3)):
                setattr(scratch, field, wp.zeros(m, dtype=t, device=dev))
            wp.launch(K.boundary_path_kernel, dim=n, device=dev,
                      inputs=[self.geometry, ds.bsdfs, ds.media, ds.emitters, ds.camera, opt, bopt,
                              io.edge_set, self._linear(io, a, outputs[:4]), sh, scratch])
            if int(outputs[3].numpy()[1]) == 0:
                return
            bopt.max_vertices *= 2
            for buf in outputs[1:]:
                buf.zero_()

    def _camera_chunk(self, mode: int, b0: int, b1: int, io: _LaunchInputs, outputs: list,
                      through_slabs: bool = False) -> None:
        """camera_edge_kernel (or, through_slabs, camera_slab_kernel) over camera samples
        [b0, b1) into outputs (image, gV, gF, stats, light adjoints (unused))."""
        ds, dev = self.ds, self.device
        opt = make_options(self.scene, 1, self.seed, 0)
        bopt = self._bopt(mode, sample_begin=b0)
        kernel, table = ((K.camera_slab_kernel, [io.edge_set]) if through_slabs
                         else (K.camera_edge_kernel, [io.camera_edges]))
        wp.launch(kernel, dim=b1 - b0, device=dev,
                  inputs=[self.geometry, ds.bsdfs, ds.media, ds.emitters, ds.camera, opt, bopt, *table,
                          self._linear(io, self._film_adjoint(io), outputs[:4])])

    def _shadow_chunk(self, mode: int, b0: int, b1: int, io: _LaunchInputs, outputs: list) -> None:
        """warp_rte.shadows' camera term over samples [b0, b1) into outputs (image, gV, gF,
        stats, light adjoints)."""
        bopt = self._bopt(mode, sample_begin=b0)
        sh, outputs[4] = self.shadows.struct(io.light_vel)
        self.shadows.launch_camera(bopt, b1 - b0, sh, self._linear(io, self._film_adjoint(io), outputs[:4]))

    def _film_adjoint(self, io: _LaunchInputs) -> wp.array:
        """The adjoints of all pixels for the camera terms (reverse mode), or a stand-in."""
        return io.full_adj if io.full_adj is not None else wp.zeros(1, dtype=wp.vec3, device=self.device)

    def _linear(self, io: _LaunchInputs, adj: wp.array, outputs: list) -> K.Linear:
        """The kernels' Linear struct: what moves, the velocities, the pixel adjoints `adj`,
        and the launch's outputs (image, gV, gF, stats)."""
        lin = K.Linear()
        lin.moves, lin.vel, lin.cam_vel, lin.adj = self.vmoves_wp, io.vel, io.cam_vel, adj
        lin.image, lin.g_vertices, lin.g_frame, lin.stats = outputs
        return lin

    def _run(self, mode: int, vel: np.ndarray | None, cam_vel: np.ndarray | None,
             adj: np.ndarray | None, light_vel: np.ndarray | None = None):
        """All terms; forward: returns the (H, W, 3) image; reverse: (gV (V,3), gF (4,3),
        gL (E,3), the adjoint of the emitters' positions)."""
        ds, dev = self.ds, self.device
        kernel_cache.load(K, dev)      # once, before the threads launch its kernels
        self.shadows.load()
        nV = len(self.geometry.vertices)
        zeros_v = np.zeros((len(ds.geometry.vertices), 3), np.float32)
        adj_flat = None if adj is None else np.ascontiguousarray(adj.reshape(-1, 3), np.float32)
        tasks = []
        if self._anything_moves() and self.terms & {"vertex", "surface", "medium", "C", "shadow_vertex", "shadow_volume"} \
                and self.sppse > 0:
            tasks += [("path", r0 * self.W, r1 * self.W) for r0, r1 in row_chunks(self.H)]
        cam_table = None
        if self._anything_moves() and "camera" in self.terms and self.sppe > 0:
            cam_table = self._camera_edge_table()
            if cam_table is not None:
                n_cam = self.sppe * self.W * self.H
                tasks += [("camera", s0, min(s0 + CAMERA_CHUNK, n_cam)) for s0 in range(0, n_cam, CAMERA_CHUNK)]
        if self._anything_moves() and "camera" in self.terms and self.sppe > 0 and self.mirrors.slabs:
            n_cam = self.sppe * self.W * self.H
            tasks += [("slab", s0, min(s0 + CAMERA_CHUNK, n_cam)) for s0 in range(0, n_cam, CAMERA_CHUNK)]
        if self.shadows.active and self.terms & {"camera", "shadow_camera"} and self.sppe > 0:
            n_cam = self.sppe * self.W * self.H
            tasks += [("shadow", s0, min(s0 + CAMERA_CHUNK, n_cam)) for s0 in range(0, n_cam, CAMERA_CHUNK)]
        io = _LaunchInputs(
            edge_set=self._edge_set(ds.geometry.vertices.numpy().astype(np.float64)),
            vel=wp.array(self.mirrors.extend(vel if vel is not None else zeros_v).astype(np.float32),
                         dtype=wp.vec3, device=dev),
            cam_vel=wp.array((cam_vel if cam_vel is not None else np.zeros((4, 3))).astype(np.float32),
                             dtype=wp.vec3, device=dev),
            light_vel=light_vel,
            adj_flat=adj_flat,
            full_adj=None if adj_flat is None else wp.array(adj_flat, dtype=wp.vec3, device=dev),
            camera_edges=cam_table)

        def work(task: tuple[str, int, int]) -> tuple:
            kind, b0, b1 = task
            outputs = [wp.zeros(b1 - b0 if kind == "path" else self.H * self.W, dtype=wp.vec3, device=dev),
                       wp.zeros(nV, dtype=wp.vec3, device=dev), wp.zeros(4, dtype=wp.vec3, device=dev),
                       wp.zeros(2, dtype=int, device=dev), None]
            {"path": self._path_chunk, "camera": self._camera_chunk,
             "slab": partial(self._camera_chunk, through_slabs=True),
             "shadow": self._shadow_chunk}[kind](mode, b0, b1, io, outputs)
            out, gV, gF, st, gL = outputs
            rev = mode == K.MODE_REVERSE
            return (None if rev else out.numpy(), gV.numpy() if rev else None, gF.numpy() if rev else None,
                    gL.numpy() if rev and gL is not None else None, int(st.numpy()[0]))

        results = run_tasks(work, tasks, self.threads, desc="boundary")
        image = np.zeros((self.H * self.W, 3), np.float64)
        gV_tot = np.zeros((nV, 3), np.float64)
        gF_tot = np.zeros((4, 3), np.float64)
        gL_tot = np.zeros((len(ds.emitters.position), 3), np.float64)
        for (kind, b0, b1), (res, gV, gF, gL, st) in zip(tasks, results):   # task order: deterministic sums
            self.stats[0] += st
            if mode == K.MODE_FORWARD:
                if kind == "path":
                    image[b0:b1] += res
                else:
                    image += res
            else:
                gV_tot += gV
                gF_tot += gF
                if gL is not None:
                    gL_tot += gL
        if mode == K.MODE_FORWARD:
            return image.reshape(self.H, self.W, 3).astype(np.float32)
        return self.mirrors.fold(gV_tot), gF_tot, gL_tot

    def derivative_image(self, name: str, direction) -> np.ndarray:
        """(H, W, 3): the boundary part of ∂I/∂π · direction."""
        return self.derivative_image_from(velocities(self.ds, name, direction))

    def derivative_image_from(self, vel: dict[int, np.ndarray]) -> np.ndarray:
        """The same, for the velocities `velocities()` returned."""
        return self._run(K.MODE_FORWARD, vel[id(self.ds.geometry.vertices)],
                         vel[id(self.ds.camera.frame)], None, vel.get(id(self.ds.emitters.position)))

    def adjoints(self, image_adjoint: np.ndarray) -> dict[int, np.ndarray]:
        """{id(live array): adjoint} for geometry.vertices, camera.frame and emitters.position."""
        gV, gF, gL = self._run(K.MODE_REVERSE, None, None, image_adjoint)
        out = {}
        if self.ds.geometry.vertices.requires_grad:
            out[id(self.ds.geometry.vertices)] = gV.astype(np.float32)
        if self.ds.camera.frame.requires_grad:
            out[id(self.ds.camera.frame)] = gF.astype(np.float32)
        if self.ds.emitters.position.requires_grad:
            out[id(self.ds.emitters.position)] = gL.astype(np.float32)
        return out
