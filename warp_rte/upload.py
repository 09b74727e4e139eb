"""Scene (numpy) -> Warp arrays and structs for the kernels.

`DeviceScene` holds one scene on one device. Its *leaves* (`leaf(name)` for each
"<id>.<field>") are the arrays that gradients flow to; `place()` runs the
scene-setup kernels that turn them into the world-space arrays of `kernels.geometry`,
`kernels.camera`, `kernels.emitters`, `kernels.media` and `kernels.bsdf` (docs/estimator.md §2,
data flow in docs/architecture.md §2). Record `place()` on a `wp.Tape` to differentiate poses.
"""
from __future__ import annotations

from functools import cached_property

import numpy as np
import warp as wp

from .kernels import constants as C
from . import kernel_cache
from .edge_table import build_edge_arrays
from .kernels import placement, volpath
from .kernels.bsdf import BSDFs
from .kernels.camera import Camera
from .kernels.emitters import Emitters
from .kernels.geometry import Geometry
from .kernels.media import Media
from .kernels.placement import place_camera, place_emitters, place_media, place_vertices
from .placement import fov_axis_code, world_vertices
from .scene import ParameterError, Scene

_BSDF_CODE = {"diffuse": C.BSDF_DIFFUSE, "conductor": C.BSDF_CONDUCTOR,
              "roughconductor": C.BSDF_ROUGHCONDUCTOR, "dielectric": C.BSDF_DIELECTRIC,
              "roughdielectric": C.BSDF_ROUGHDIELECTRIC, "null": C.BSDF_NULL, "phong": C.BSDF_PHONG}
_EMITTER_CODE = {"area": C.EMITTER_AREA, "point": C.EMITTER_POINT, "spot": C.EMITTER_SPOT,
                 "constant": C.EMITTER_CONSTANT}


def _rgb(v) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    return np.full(3, a[0]) if a.size == 1 else a.reshape(3)


# The shortest mean free path the float32 kernels resolve, in float32 spacings of the scene's
# coordinates: S1 (camera 4.5 from the origin) rendered 0.3 % dark at 18 spacings
# (σt 1e5), 4 % at 1.9 (1e6) and 32 % at 0.19 (1e7), where collisions round onto the
# medium's boundary (measured; issue: reliability).
MIN_FREE_PATH_SPACINGS = 16.0
FLOAT32_SPACING = float(np.finfo(np.float32).eps)


def check_media_resolvable(scene: Scene) -> None:
    """Refuse media so dense that their mean free path is below MIN_FREE_PATH_SPACINGS
    float32 spacings of the scene's coordinates: distances sampled there round onto the
    medium's boundary, and the image comes out biased (then, before the fix of
    `kernels/walk.py:moving_end`, NaN). For a grid the bound applies to the majorant,
    which also bounds delta tracking's steps a ray."""
    reach = max([float(np.max(np.abs(sh.vertex_positions))) + float(np.max(np.abs(sh.translate)))
                 for sh in scene.shapes if len(sh.vertex_positions)] +
                [float(np.max(np.abs(np.asarray(c.to_world)[:3, 3]))) + float(np.max(np.abs(c.translate)))
                 for c in scene.sensors] + [1.0])
    limit = 1.0 / (MIN_FREE_PATH_SPACINGS * FLOAT32_SPACING * reach)
    for m in scene.media:
        if m.type == "heterogeneous":
            densest, name = float(m.scale) * float(np.max(m.density)), f"{m.id}.scale"
        else:
            densest, name = float(m.scale) * float(np.max(m.sigma_t)), f"{m.id}.sigma_t"
        if densest > limit:
            raise ParameterError(
                f"{name}: extinction up to {densest:.3g} (sigma_t x scale) gives a mean free path of "
                f"{1 / densest:.2g}, below {MIN_FREE_PATH_SPACINGS:g} float32 spacings of this scene's "
                f"coordinates (which reach {reach:.3g}); the kernels would return a biased image. "
                f"At most {limit:.3g} is supported here: rescale the scene's units or lower {name}")


def check_device(device) -> str:
    """`device` as Warp names it, refused with the devices this machine has where Warp has
    no such device. Before this check, a wrong name reached the kernel cache's loader,
    which took it for a corrupt entry and removed that entry."""
    with kernel_cache.quiet_init():
        known = [str(d) for d in wp.get_devices()]
    try:
        return str(wp.get_device(device))
    except (RuntimeError, ValueError) as e:
        raise ValueError(f"device={device!r}: Warp has no such device here ({e}); this machine has "
                         f"{', '.join(known)}") from None


class DeviceScene:
    """One scene's arrays on `device`.

    Parameter arrays hold one kind of parameter for all objects (every medium's albedo, all
    vertices); they require grad when a name in `grad_params` lies in them.
    """

    def __init__(self, scene: Scene, sensor: str | None = None, device: str = "cpu",
                 grad_params: set[str] | frozenset = frozenset()):
        self.scene = scene
        self.device = device = check_device(device)
        # Load (compile) the tracer here, on the calling thread: Warp's module loading is not
        # thread-safe, and the row chunks launch it from worker threads. kernel_cache.load
        # heals a corrupt cache entry.
        kernel_cache.load(placement, device)
        kernel_cache.load(volpath, device)
        self.sensor = scene.sensor(sensor)
        check_media_resolvable(scene)
        self._grad = set(grad_params)
        self._leaves: dict[str, tuple[wp.array, int, int]] = {}
        self._build_media()
        self._build_bsdfs()
        self._build_shapes()
        self._build_emitters()
        self._build_camera()
        self.place()

    # ------------------------------------------------------------------ helpers
    def _parameters(self, names: list[str | None], blocks: list, dtype, default) -> wp.array:
        """One array holding the parameters `names`: blocks[i] (a sequence of elements, e.g.
        one RGB value, or all vertices of a shape) is parameter names[i], or no parameter
        where names[i] is None (a placeholder entry). It requires grad if any of them is
        differentiated. `default` (one block) fills an empty array."""
        data = [np.asarray(b, dtype=np.float64) for b in blocks] or [np.asarray(default, np.float64)]
        a = wp.array(np.concatenate(data), dtype=dtype, device=self.device,
                     requires_grad=any(n in self._grad for n in names if n is not None))
        start = 0
        for n, b in zip(names, data):
            if n is not None:
                self._leaves[n] = (a, start, len(b))
            start += len(b)
        return a

    def _stacked(self, objs, field, dtype, conv, default) -> wp.array:
        """One array of `field` over all objects of a kind, e.g. every medium's albedo."""
        return self._parameters([f"{o.id}.{field}" for o in objs],
                                [[conv(getattr(o, field))] for o in objs], dtype, [default])

    # ------------------------------------------------------------------ media
    def _build_media(self) -> None:
        media = self.scene.media
        self.medium_index = {m.id: i for i, m in enumerate(media)}
        grid_names, grids, res, w2g, pivot, major = [], [], [], [], [], []
        albedo_names, albedo_grids, albedo_res, albedo_channels, albedo_w2g = [], [], [], [], []
        for m in media:
            if m.albedo_grid is not None:
                a = np.asarray(m.albedo_grid, dtype=np.float32)
                if a.size == 0 or not (a.ndim == 3 or (a.ndim == 4 and a.shape[3] == 3)):
                    raise ParameterError(f"{m.id}.albedo: an albedo grid is a non-empty (Z, Y, X) or "
                                         f"(Z, Y, X, 3) array, got shape {a.shape}")
                albedo_names.append(f"{m.id}.albedo")
                albedo_grids.append(a.reshape(-1))        # x fastest, channels innermost
                albedo_res.append((a.shape[2], a.shape[1], a.shape[0]))
                albedo_channels.append(1 if a.ndim == 3 else int(a.shape[3]))
                albedo_w2g.append(np.linalg.inv(np.asarray(m.albedo_to_world, dtype=np.float64)))
            else:
                albedo_res.append((1, 1, 1))
                albedo_channels.append(0)
                albedo_w2g.append(np.eye(4))
            if m.type == "heterogeneous":
                g = np.asarray(m.density, dtype=np.float32)
                grid_names.append(f"{m.id}.density")
                grids.append(g.reshape(-1))
                res.append((g.shape[2], g.shape[1], g.shape[0]))
                major.append(float(m.scale) * float(g.max()) * 1.0001 + 1e-6)
            else:
                res.append((1, 1, 1))
                major.append(float(m.scale) * float(np.max(_rgb(m.sigma_t))))
            w2g.append(np.linalg.inv(np.asarray(m.to_world, dtype=np.float64)))
            pivot.append(np.asarray(m.to_world, dtype=np.float64)[:3, 3])
        M = Media()
        M.type = wp.array([C.MEDIUM_HOMOGENEOUS if m.type == "homogeneous" else C.MEDIUM_HETEROGENEOUS
                           for m in media] or [0], dtype=int, device=self.device)
        M.sigma_t = self._stacked(media, "sigma_t", wp.vec3, _rgb, np.ones(3))
        # a medium with an albedo grid keeps a placeholder here: "<id>.albedo" is its grid
        M.albedo = self._parameters([None if m.albedo_grid is not None else f"{m.id}.albedo" for m in media],
                                    [[_rgb(m.albedo)] for m in media], wp.vec3, [np.zeros(3)])
        M.scale = self._stacked(media, "scale", float, float, 1.0)
        M.phase_type = wp.array([C.PHASE_HG if m.phase.type == "hg" else C.PHASE_ISOTROPIC
                                 for m in media] or [0], dtype=int, device=self.device)
        M.g = self._parameters([f"{m.id}.g" for m in media],
                               [[m.phase.g if m.phase.type == "hg" else 0.0] for m in media], float, [0.0])
        M.sample_emitters = wp.array([int(m.sample_emitters) for m in media] or [1], dtype=int,
                                     device=self.device)
        M.density = self._parameters(grid_names, grids, float, [0.0])
        offsets = [self._leaves[f"{m.id}.density"][1] if m.type == "heterogeneous" else 0 for m in media]
        M.grid_offset = wp.array(offsets or [0], dtype=int, device=self.device)
        M.grid_res = wp.array(res or [(1, 1, 1)], dtype=wp.vec3i, device=self.device)
        M.majorant = wp.array(major or [1.0], dtype=float, device=self.device)
        M.albedo_grid = self._parameters(albedo_names, albedo_grids, float, [0.0])
        M.albedo_offset = wp.array([self._leaves[f"{m.id}.albedo"][1] if m.albedo_grid is not None else 0
                                    for m in media] or [0], dtype=int, device=self.device)
        M.albedo_res = wp.array(albedo_res or [(1, 1, 1)], dtype=wp.vec3i, device=self.device)
        M.albedo_channels = wp.array(albedo_channels or [0], dtype=int, device=self.device)
        self._media_pose = (
            wp.array(np.asarray(w2g or [np.eye(4)], np.float32), dtype=wp.mat44, device=self.device),
            wp.array(np.asarray(pivot or [np.zeros(3)], np.float32), dtype=wp.vec3, device=self.device),
            self._stacked(media, "translate", wp.vec3, np.asarray, np.zeros(3)),
            self._stacked(media, "rotate", wp.vec3, np.asarray, np.zeros(3)),
        )
        M.world_to_grid = wp.zeros(max(len(media), 1), dtype=wp.mat44, device=self.device,
                                   requires_grad=self._media_pose[2].requires_grad or self._media_pose[3].requires_grad)
        # albedo grids move with their medium: the same pose about the same pivot
        self._albedo_base = wp.array(np.asarray(albedo_w2g or [np.eye(4)], np.float32), dtype=wp.mat44,
                                     device=self.device)
        M.albedo_to_grid = wp.zeros(max(len(media), 1), dtype=wp.mat44, device=self.device,
                                    requires_grad=M.world_to_grid.requires_grad)
        self.media = M

    # ------------------------------------------------------------------ BSDFs
    def _build_bsdfs(self) -> None:
        bsdfs = list(self.scene.bsdfs)
        for sh in self.scene.shapes:        # shapes may hold BSDFs not listed at top level
            if sh.bsdf is not None and all(sh.bsdf is not b for b in bsdfs):
                bsdfs.append(sh.bsdf)
        self.bsdf_list = bsdfs
        B = BSDFs()
        dev = self.device
        B.type = wp.array([_BSDF_CODE[b.type] for b in bsdfs] or [0], dtype=int, device=dev)
        B.twosided = wp.array([int(b.twosided) for b in bsdfs] or [0], dtype=int, device=dev)
        B.distribution = wp.array([C.MF_GGX if b.distribution == "ggx" else C.MF_BECKMANN
                                   for b in bsdfs] or [0], dtype=int, device=dev)
        B.reflectance = self._stacked(bsdfs, "reflectance", wp.vec3, _rgb, np.full(3, 0.5))
        # alpha: a rough BSDF's roughness, or phong's exponent (parameter "<id>.exponent")
        B.alpha = self._parameters([f"{b.id}.exponent" if b.type == "phong" else f"{b.id}.alpha" for b in bsdfs],
                                   [[float(b.exponent if b.type == "phong" else b.alpha)] for b in bsdfs],
                                   float, [0.1])
        B.eta = self._stacked(bsdfs, "eta", wp.vec3, _rgb, np.full(3, 1.5))
        B.k = self._stacked(bsdfs, "k", wp.vec3, _rgb, np.zeros(3))
        B.specular_reflectance = self._stacked(bsdfs, "specular_reflectance", wp.vec3, _rgb, np.ones(3))
        B.specular_transmittance = wp.array([_rgb(b.specular_transmittance) for b in bsdfs] or [np.ones(3)],
                                            dtype=wp.vec3, device=dev)
        self.bsdfs = B

    # ------------------------------------------------------------------ shapes
    def _build_shapes(self) -> None:
        shapes = self.scene.shapes
        dev = self.device
        bsdf_index = {id(b): i for i, b in enumerate(self.bsdf_list)}
        verts, normals, faces, vshape, tshape = [], [], [], [], []
        base = 0
        smooth, null, emitter, interior, exterior, transition = [], [], [], [], [], []
        for s, sh in enumerate(shapes):
            v = np.asarray(sh.vertex_positions, np.float64)
            verts.append(v)
            normals.append(np.zeros_like(v) if sh.vertex_normals is None else sh.vertex_normals)
            faces.append(np.asarray(sh.faces, np.int64) + base)
            vshape.append(np.full(len(v), s))
            tshape.append(np.full(len(sh.faces), s))
            base += len(v)
            smooth.append(int(sh.vertex_normals is not None))
            null.append(int(sh.bsdf is not None and sh.bsdf.type == "null"))
            emitter.append(-1)  # filled by _build_emitters
            interior.append(self.medium_index[sh.interior.id] if sh.interior is not None else -1)
            exterior.append(self.medium_index[sh.exterior.id] if sh.exterior is not None else -1)
            transition.append(int(sh.interior is not None or sh.exterior is not None))
        if not shapes:
            # wp.Mesh needs a triangle: one far away, degenerate, belonging to no shape's BSDF
            verts.append(np.full((3, 3), 1e30))
            normals.append(np.zeros((3, 3)))
            faces.append(np.array([[0, 1, 2]]))
            vshape.append(np.zeros(3, int))
            tshape.append(np.zeros(1, int))
            smooth, null, emitter, interior, exterior, transition = [0], [1], [-1], [-1], [-1], [0]
        self._shape_bsdf = [bsdf_index[id(sh.bsdf)] if sh.bsdf is not None else 0 for sh in shapes] or [0]
        V = np.concatenate(verts)
        self._base_vertices = self._parameters([f"{sh.id}.vertex_positions" for sh in shapes],
                                               verts, wp.vec3, verts[0])
        self._base_normals = wp.array(np.concatenate(normals), dtype=wp.vec3, device=dev)
        self._vertex_shape = wp.array(np.concatenate(vshape), dtype=int, device=dev)
        self._shape_pivot = wp.array(np.asarray([sh.origin for sh in shapes] or [np.zeros(3)]),
                                     dtype=wp.vec3, device=dev)
        self._shape_translate = self._stacked(shapes, "translate", wp.vec3, np.asarray, np.zeros(3))
        self._shape_rotate = self._stacked(shapes, "rotate", wp.vec3, np.asarray, np.zeros(3))
        F = np.concatenate(faces).astype(np.int32)
        self.faces_np = F
        self.tri_shape_np = np.concatenate(tshape).astype(np.int32)
        rg = self._base_vertices.requires_grad or self._shape_translate.requires_grad or self._shape_rotate.requires_grad
        G = Geometry()
        G.vertices = wp.zeros(len(V), dtype=wp.vec3, device=dev, requires_grad=rg)
        G.normals = wp.zeros(len(V), dtype=wp.vec3, device=dev, requires_grad=rg)
        G.indices = wp.array(F.reshape(-1), dtype=int, device=dev)
        G.tri_shape = wp.array(self.tri_shape_np, dtype=int, device=dev)
        G.shape_bsdf = wp.array(self._shape_bsdf, dtype=int, device=dev)
        G.shape_interior = wp.array(interior, dtype=int, device=dev)
        G.shape_exterior = wp.array(exterior, dtype=int, device=dev)
        G.shape_smooth = wp.array(smooth, dtype=int, device=dev)
        G.shape_null = wp.array(null, dtype=int, device=dev)
        G.shape_transition = wp.array(transition, dtype=int, device=dev)
        finite = V[np.all(np.abs(V) < 1e29, axis=1)]
        G.scene_scale = float(np.max(np.abs(finite))) if len(finite) else 1.0
        self._shape_emitter = emitter
        self.geometry = G
        self.mesh: wp.Mesh | None = None

    # ------------------------------------------------------------------ emitters
    def _build_emitters(self) -> None:
        ems = self.scene.emitters
        dev = self.device
        shape_index = {id(sh): i for i, sh in enumerate(self.scene.shapes)}
        tri_begin, tri_end, tri_face, tri_cdf, area = [], [], [], [], []
        base_pos, base_frame = [], []
        env = -1
        V = world_vertices(self.scene)[0]           # with the current poses
        for e, em in enumerate(ems):
            b = len(tri_face)
            if em.type == "area":
                s = shape_index[id(em.shape)]
                self._shape_emitter[s] = e
                fs = np.nonzero(self.tri_shape_np == s)[0]
                tri = V[self.faces_np[fs]]
                a = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
                tri_face.extend(fs.tolist())
                cdf = np.cumsum(a) / a.sum()
                cdf[-1] = 1.0
                tri_cdf.extend(cdf.tolist())
                area.append(a.sum())
            else:
                area.append(0.0)
            if em.type == "constant":
                env = e
            tri_begin.append(b)
            tri_end.append(len(tri_face))
            M = np.asarray(em.to_world, dtype=np.float64)
            base_pos.append(M[:3, 3])
            fr = M[:3, :3] / np.maximum(np.linalg.norm(M[:3, :3], axis=0), 1e-30)
            base_frame.append(fr)
        self.geometry.shape_emitter = wp.array(self._shape_emitter, dtype=int, device=dev)
        E = Emitters()
        E.count = len(ems)
        E.env = env
        E.type = wp.array([_EMITTER_CODE[e.type] for e in ems] or [0], dtype=int, device=dev)
        # one RGB per emitter: the radiance of area and constant emitters, the intensity of
        # point and spot lights
        rgb_field = ["intensity" if e.type in ("point", "spot") else "radiance" for e in ems]
        E.radiance = self._parameters([f"{e.id}.{f}" for e, f in zip(ems, rgb_field)],
                                      [[_rgb(getattr(e, f))] for e, f in zip(ems, rgb_field)],
                                      wp.vec3, [np.zeros(3)])
        E.tri_begin = wp.array(tri_begin or [0], dtype=int, device=dev)
        E.tri_end = wp.array(tri_end or [0], dtype=int, device=dev)
        E.tri_face = wp.array(tri_face or [0], dtype=int, device=dev)
        E.tri_cdf = wp.array(tri_cdf or [1.0], dtype=float, device=dev)
        E.area = wp.array(area or [0.0], dtype=float, device=dev)
        self._emitter_pose = (
            wp.array(np.asarray(base_pos or [np.zeros(3)]), dtype=wp.vec3, device=dev),
            wp.array(np.asarray(base_frame or [np.eye(3)]), dtype=wp.mat33, device=dev),
            self._stacked(ems, "translate", wp.vec3, np.asarray, np.zeros(3)),
            self._stacked(ems, "rotate", wp.vec3, np.asarray, np.zeros(3)),
            self._stacked(ems, "cutoff_angle", float, float, 20.0),
            self._stacked(ems, "beam_width", float, float, 15.0),
        )
        n = max(len(ems), 1)
        rg = any(a.requires_grad for a in self._emitter_pose[2:])
        E.position = wp.zeros(n, dtype=wp.vec3, device=dev, requires_grad=rg)
        E.frame = wp.zeros(n, dtype=wp.mat33, device=dev, requires_grad=rg)
        E.cutoff = wp.zeros(n, dtype=float, device=dev, requires_grad=rg)
        E.beam_width = wp.zeros(n, dtype=float, device=dev, requires_grad=rg)
        self.emitters = E

    # ------------------------------------------------------------------ camera
    def _build_camera(self) -> None:
        s = self.sensor
        dev = self.device
        cam = Camera()
        cam.width = int(s.width)
        cam.height = int(s.height)
        cam.medium = self.medium_index[s.medium.id] if s.medium is not None else -1
        cam.near_clip = float(s.near_clip)
        self._cam_fov = self._stacked([s], "fov", float, float, 0.0)
        self._cam_translate = self._stacked([s], "translate", wp.vec3, np.asarray, np.zeros(3))
        self._cam_rotate = self._stacked([s], "rotate", wp.vec3, np.asarray, np.zeros(3))
        cam.frame = wp.zeros(4, dtype=wp.vec3, device=dev,
                             requires_grad=any(a.requires_grad for a in
                                               (self._cam_fov, self._cam_translate, self._cam_rotate)))
        self.camera = cam

    # ------------------------------------------------------------------ placement
    def place(self) -> None:
        """Run the scene-setup kernels (record on a tape to differentiate poses)."""
        dev = self.device
        G = self.geometry
        wp.launch(place_vertices, dim=len(G.vertices), device=dev,
                  inputs=[self._base_vertices, self._base_normals, self._vertex_shape,
                          self._shape_pivot, self._shape_translate, self._shape_rotate],
                  outputs=[G.vertices, G.normals])
        if self.mesh is None:
            self.mesh = wp.Mesh(points=G.vertices, indices=G.indices)
        else:
            self.mesh.refit()
        G.mesh = self.mesh.id
        E = self.emitters
        wp.launch(place_emitters, dim=len(E.position), device=dev,
                  inputs=list(self._emitter_pose), outputs=[E.position, E.frame, E.cutoff, E.beam_width])
        M = self.media
        wp.launch(place_media, dim=len(M.world_to_grid), device=dev,
                  inputs=list(self._media_pose), outputs=[M.world_to_grid])
        wp.launch(place_media, dim=len(M.albedo_to_grid), device=dev,
                  inputs=[self._albedo_base] + list(self._media_pose[1:]), outputs=[M.albedo_to_grid])
        s = self.sensor
        aspect = s.width / s.height
        wp.launch(place_camera, dim=1, device=dev,
                  inputs=[wp.mat44(*np.asarray(s.to_world, np.float32).reshape(-1)), aspect,
                          fov_axis_code(s.fov_axis, aspect), self._cam_fov, self._cam_translate,
                          self._cam_rotate],
                  outputs=[self.camera.frame])

    # ------------------------------------------------------------------ gradients
    def leaf(self, name: str) -> tuple[wp.array, int, int]:
        """(array, first element, element count) holding parameter `name`."""
        return self._leaves[name]

    @cached_property
    def edge_arrays(self) -> dict[str, np.ndarray]:
        """The edge table of the scene's meshes (warp_rte.edge_table), built at first use:
        from the base vertex positions, so the same whatever the poses."""
        return build_edge_arrays(self)
