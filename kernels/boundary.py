"""Boundary terms (B) and (C) of docs/estimator.md: primal-only kernels, linear in velocities.

Every boundary contribution is an RGB weight W (a primal Monte Carlo quantity: prefix
throughput, BSDF or phase value, the jump ΔL from two side paths, 1/pdf) times a scalar ℓ
that is *linear* in the velocities of world-space points: the endpoints of an edge, the
shading point y_k, the camera frame, a light's surface point. The kernels evaluate ℓ in one
of two modes (`BoundaryOptions.mode`):

- MODE_FORWARD: the velocities are given (`vel`: per world vertex, `cam_vel`: of the camera
  frame, for one parameter direction); the kernels write ∂I/∂π · direction per pixel.
- MODE_REVERSE: the pixel adjoints are given; the kernels accumulate ∂loss/∂(world vertex)
  and ∂loss/∂(camera frame) into per-launch buffers, which `warp_rte.boundary` hands to the
  scene-setup tape together with the interior adjoints.

Shading points move too: with sampling detached, a camera path's vertices are functions of
the parameters (the camera ray from the live frame; a hit at distance t(o, d, live
triangle) along a fixed direction; a medium vertex at a fixed distance along the ray). The
kernels carry that dependence along the path: tangents (ẏ_k, ḋ_k) forward, and in reverse a
sweep back over the path's vertices (kept in per-thread scratch) once the path ends.
After a mirror reflection at a flat smooth face the next direction turns with the ray,
ḋ' = R ḋ (`mirror_turn`); after a refraction it is held fixed, and so is a moving mirror's
normal (both named at the call by warp_rte.mirrors.limits). Edges seen in flat mirrors are
sampled as their reflections, which the host appends to the geometry (warp_rte.mirrors).

Terms
- Camera edges seen through flat smooth slabs: `camera_slab_kernel` (kernels/refraction.py).
- Camera (primary) edges: `camera_edge_kernel`. Edges projected to the film, sampled
  uniformly in film length (chosen in proportion to clipped projected length, on the host);
  ΔL from two camera rays at ±eps_px across the projected edge; added to the pixel holding
  the edge point (box filter: a pixel is the mean of radiance over its square of area 1).
- Edges at path vertices, term (B) of `boundary_path_kernel`: kernels/vertex_edges.py.
- Term (C) of `boundary_path_kernel`, where a free flight's length moves: kernels/crossings.py.
- The shadow lines of point and spot lights: kernels/shadows.py.

Where things are: the tangents and adjoints of the moving points (camera ray, hits,
projection, light points) in kernels/tangents.py; the linear map's records and the moving
camera path (`Linear`, `BoundaryOptions`, `Segment`s ending at `MovingVertex`es) in
kernels/linear.py; the choice of an edge point at a vertex in kernels/edges.py; here the
terms of one vertex (`vertex_terms`), the sweep back, and the two kernels.
"""
import warp as wp

from .bsdf import BSDFs
from .camera import Camera, camera_ray
from .crossings import crossing_terms, surface_end_term
from .edges import edge_view
from .emitters import Emitters
from .geometry import Geometry
from .linear import (MODE_FORWARD, MODE_REVERSE, BoundaryOptions, Linear, MovingVertex, Segment,
                     camera_segment, mirror_turn, moving_vertex)
from .media import Media
from .sampling import cdf_index
from .shadow_volumes import shadow_segment
from .shadows import SHADOW_VERTEX_SEED, Shadows, shadow_vertex
from .refraction import EdgeSet, Slabs, behind_slab, slab_point, slab_turn, slab_turn_adjoint
from .tangents import (camera_ray_adjoint, edge_point_adjoint, edge_point_flow, finite3, hit_adjoint, project,
                       project_adjoint, project_tangent)
from .vertex_edges import edge_vertex, vertex_edges
from .path_state import VERTEX_MEDIUM, VERTEX_NONE, VERTEX_SURFACE, camera_state
from .volpath import Options, bounce, film_sample, primal_log, radiance

VERTEX_EDGE_SEED = wp.constant(7919)      # offset of the seed of the vertex edge samples' streams
CAMERA_EDGE_SEED = wp.constant(104729)    # offset of the seed of the camera edge samples' streams
SLAB_CAMERA_SEED = wp.constant(15485863)  # offset of the seed of the camera slab samples' streams


@wp.struct
class Scratch:
    """Reverse mode: the vertices of each thread's current camera path, for the sweep back
    to the camera. bopt.max_vertices entries a thread: vertex k of thread i at
    i·max_vertices + k."""
    o: wp.array(dtype=wp.vec3)      # the ray of the segment that ends at the vertex
    d: wp.array(dtype=wp.vec3)
    t: wp.array(dtype=float)        # the vertex's distance along it
    face: wp.array(dtype=int)       # the vertex's face (surface), -1 (medium), -2 (escaped)
    g_y: wp.array(dtype=wp.vec3)    # adjoint of its position from term (B) there
    g_t: wp.array(dtype=float)      # adjoint of t from term (C) at a surface end
    g_o: wp.array(dtype=wp.vec3)    # adjoints of the ray from term (C) at its crossings
    g_d: wp.array(dtype=wp.vec3)


@wp.struct
class CameraEdges:
    """The candidate edges seen from the camera, (E,), and the CDF that picks them."""
    v0: wp.array(dtype=int)         # world endpoint indices
    v1: wp.array(dtype=int)
    q0: wp.array(dtype=wp.vec2)     # their clipped film segments (pixels)
    q1: wp.array(dtype=wp.vec2)
    cdf: wp.array(dtype=float)      # inclusive CDF over the segments' film lengths
    total_length: float             # their summed film length (pixels)
    slabs: Slabs                    # the slabs: a straight view behind one is refracted away


@wp.func
def vertex_terms(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options,
                 bopt: BoundaryOptions, es: EdgeSet, lin: Linear, seg: Segment, v: MovingVertex, rng: wp.uint32):
    """The terms of one camera path segment seg and of the vertex v at its end: (C) at the
    interfaces it crossed and at its moving end on a surface, (B) at v. Returns (forward:
    their sum (RGB); reverse: the adjoints (g_y, g_t, g_o, g_d) they give v's position, its
    distance t and the segment's ray, for the sweep back; rng)."""
    contrib = wp.vec3(0.0)
    g_y = wp.vec3(0.0)
    g_t = float(0.0)
    g_o = wp.vec3(0.0)
    g_d = wp.vec3(0.0)
    # (C) at the index-matched interfaces the free flight crossed
    if bopt.do_c == 1:
        contrib, g_o, g_d, rng = crossing_terms(geo, bsdfs, media, em, opt, bopt, lin, seg, v, rng)
    # (C) at the moving end of a medium segment on a surface
    if (bopt.do_c == 1 and v.kind == VERTEX_SURFACE and v.medium >= 0 and v.moving == 1
            and v.depth + 1 < opt.max_depth):
        c, g_t, rng = surface_end_term(geo, bsdfs, media, em, opt, bopt, lin, seg, v, rng)
        contrib = contrib + c
    # (B): the edges seen from the vertex
    kind_bit = wp.where(v.kind == VERTEX_SURFACE, 1, wp.where(v.kind == VERTEX_MEDIUM, 2, 0))
    if (bopt.do_vertex_edges & kind_bit) != 0 and v.depth + 1 < opt.max_depth:
        include_static = wp.where(v.moving == 1 or bopt.emitters_move == 1, 1, 0)
        ev, has_edges = edge_vertex(geo, bsdfs, media, opt, v, -seg.d, include_static)
        if has_edges == 1:
            c, g_y, rng = vertex_edges(geo, bsdfs, media, em, opt, bopt, es, lin, ev, rng)
            contrib = contrib + c
    return contrib, g_y, g_t, g_o, g_d, rng


# ----------------------------------------------------------------------------- camera paths


@wp.func
def remember(scratch: Scratch, k: int, seg: Segment, v: MovingVertex, g_y: wp.vec3, g_t: float,
             g_o: wp.vec3, g_d: wp.vec3):
    """Reverse mode: keeps vertex v and the adjoints its terms gave in scratch entry k."""
    scratch.o[k] = seg.o
    scratch.d[k] = seg.d
    scratch.t[k] = v.t
    scratch.face[k] = wp.where(v.kind == VERTEX_SURFACE, v.face, wp.where(v.kind == VERTEX_MEDIUM, -1, -2))
    scratch.g_y[k] = g_y
    scratch.g_t[k] = g_t
    scratch.g_o[k] = g_o
    scratch.g_d[k] = g_d


@wp.func
def sweep_back(geo: Geometry, bsdfs: BSDFs, lin: Linear, scratch: Scratch, base: int, n_v: int):
    """Reverse mode: carries the adjoints of a path's n_v vertices (scratch entries from
    base on) back to its camera ray. Vertex k is y_k = o_k + t_k d_k with o_k = y_{k-1};
    d_k = R d_{k-1} after a mirror reflection (`mirror_turn`), else held fixed for k >= 1.
    The triangles' adjoints go to lin.g_vertices. Returns the adjoints (g_o, g_d) of the
    camera ray."""
    g = wp.vec3(0.0)
    g_dn = wp.vec3(0.0)       # adjoint of the next segment's direction, turned by a mirror
    g_d0 = wp.vec3(0.0)
    for j in range(n_v):
        k = base + n_v - 1 - j
        g_x = g + scratch.g_y[k]
        g_o = wp.vec3(0.0)
        g_d = wp.vec3(0.0)
        if scratch.face[k] >= 0:
            g_o, g_d = hit_adjoint(geo, lin.g_vertices, scratch.face[k], scratch.o[k], scratch.d[k],
                                   scratch.t[k], g_x, scratch.g_t[k])
        elif scratch.face[k] == -1:
            g_o = g_x
            g_d = scratch.t[k] * g_x
        g_o = g_o + scratch.g_o[k]
        g_d = g_d + scratch.g_d[k] + g_dn
        g = g_o
        g_d0 = g_d            # kept from the first segment (the camera ray) only
        g_dn = wp.vec3(0.0)
        if k > base:
            g_dn = mirror_turn(geo, bsdfs, scratch.face[k - 1], scratch.d[k - 1], scratch.d[k], g_d)
    return g, g_d0


# ----------------------------------------------------------------------------- kernels


@wp.kernel(enable_backward=False)
def boundary_path_kernel(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, cam: Camera,
                         opt: Options, bopt: BoundaryOptions, es: EdgeSet, lin: Linear, sh: Shadows,
                         scratch: Scratch):
    """Terms (B) at path vertices and (C), `bopt.spp` camera paths per pixel.

    One thread per pixel from bopt.pixel_begin on; lin.adj and lin.image hold this
    launch's pixels. Forward mode carries tangents and follows paths of any depth; reverse
    mode keeps each path's vertices in `scratch` and sweeps back over them at its end.
    sh: the shadow edges of point and spot lights (kernels/shadows.py; sh.count = 0: none),
    whose light adjoints go to sh.g_light.
    """
    tid = wp.tid()
    pixel = bopt.pixel_begin + tid
    acc = wp.vec3(0.0)
    adj = lin.adj[tid] / float(bopt.spp)
    base = tid * bopt.max_vertices
    for s in range(bopt.spp):
        fx, fy, rng = film_sample(cam, bopt.seed, pixel, s)
        seg = camera_segment(cam, bopt, lin, fx, fy)
        st = camera_state(seg.o, seg.d, cam.medium, rng)
        n_v = int(0)
        while st.alive == 1 and (bopt.mode == MODE_FORWARD or n_v < bopt.max_vertices):
            seg.o = st.o
            seg.d = st.d
            seg.face = st.o_face
            seg.medium = st.medium
            seg.depth = st.depth
            st, vtx = bounce(geo, bsdfs, media, em, opt, primal_log(), st)
            seg.beta = vtx.flight_beta
            if vtx.kind != VERTEX_NONE:
                v = moving_vertex(geo, lin, bopt.mode, seg, vtx, adj)
                # the vertex's own random stream, so that its terms leave the path's alone
                rng_b = wp.rand_init(int(wp.rand_init(int(wp.rand_init(bopt.seed + VERTEX_EDGE_SEED, pixel)), s)), n_v)
                c, g_y, g_t, g_o, g_d, rng_b = vertex_terms(geo, bsdfs, media, em, opt, bopt, es, lin, seg, v,
                                                            rng_b)
                acc = acc + c
                # the shadow lines of point and spot lights seen from the vertex, and their
                # wedges crossed by the segment (kernels/shadow_volumes.py)
                rng_s = wp.rand_init(int(wp.rand_init(int(wp.rand_init(bopt.seed + SHADOW_VERTEX_SEED, pixel)), s)), n_v)
                if sh.count > 0 and sh.at_vertices == 1 and (v.kind == VERTEX_SURFACE or v.kind == VERTEX_MEDIUM):
                    c, gy, rng_s = shadow_vertex(geo, bsdfs, media, em, opt, bopt, sh, lin, v, -seg.d, rng_s)
                    acc = acc + c
                    g_y = g_y + gy
                if sh.count > 0 and sh.in_media == 1:
                    c, go, gd, rng_s = shadow_segment(geo, media, em, opt, sh, bopt.mode, lin, seg, v, rng_s)
                    acc = acc + c
                    g_o = g_o + go
                    g_d = g_d + gd
                if bopt.mode == MODE_REVERSE:
                    remember(scratch, base + n_v, seg, v, g_y, g_t, g_o, g_d)
                # the next ray starts at y in a direction held fixed (sampling is detached),
                # or turned by a mirror: ḋ' = R ḋ
                seg.d_dot = mirror_turn(geo, bsdfs, wp.where(v.kind == VERTEX_SURFACE, v.face, -1), seg.d, st.d,
                                        seg.d_dot)
                seg.o_dot = v.y_dot
                seg.moving = v.moving
                n_v = n_v + 1
        if st.alive == 1:                 # the scratch was full: the host runs this launch again
            wp.atomic_add(lin.stats, 1, 1)
        if bopt.mode == MODE_REVERSE and n_v > 0:
            g_o, g_d = sweep_back(geo, bsdfs, lin, scratch, base, n_v)
            camera_ray_adjoint(cam, lin.g_frame, fx, fy, g_o, g_d)
    if bopt.mode == MODE_FORWARD:
        lin.image[tid] = acc / float(bopt.spp)


@wp.func
def camera_edge_point(cam: Camera, a: wp.vec3, b: wp.vec3, q: wp.vec2):
    """The point p = a + t (b - a) of edge (a, b) on the camera ray through film point q:
    where that ray meets the plane (camera origin, a, b). Returns (t, 1), or (0, 0) if the
    ray is parallel to the edge."""
    oc = cam.frame[0]
    oq, w = camera_ray(cam, q[0], q[1])
    n = wp.cross(a - oc, b - oc)
    den = wp.dot(wp.cross(b - a, w), n)
    if den == 0.0:
        return 0.0, 0
    return wp.clamp(-wp.dot(wp.cross(a - oc, w), n) / den, 0.0, 1.0), 1


@wp.func
def film_pixel(cam: Camera, q: wp.vec2) -> int:
    """The pixel holding film point q, -1 outside the film."""
    px = int(wp.floor(q[0]))
    py = int(wp.floor(q[1]))
    if px < 0 or py < 0 or px >= cam.width or py >= cam.height:
        return -1
    return py * cam.width + px


@wp.func
def film_jump(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options, cam: Camera,
              bopt: BoundaryOptions, q: wp.vec2, nimg: wp.vec2, rng: wp.uint32):
    """ΔL = L(q - ε n̂) - L(q + ε n̂) across a curve on the film at q, unit normal n̂ = nimg,
    from two camera rays (ε = bopt.eps_px). Returns (ΔL, rng)."""
    qm = q - bopt.eps_px * nimg
    qp = q + bopt.eps_px * nimg
    om, dm = camera_ray(cam, qm[0], qm[1])
    op, dp = camera_ray(cam, qp[0], qp[1])
    Lm, rng = radiance(geo, bsdfs, media, em, opt, camera_state(om, dm, cam.medium, rng))
    Lp, rng = radiance(geo, bsdfs, media, em, opt, camera_state(op, dp, cam.medium, rng))
    return Lm - Lp, rng


@wp.kernel(enable_backward=False)
def camera_edge_kernel(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, cam: Camera,
                       opt: Options, bopt: BoundaryOptions, ce: CameraEdges, lin: Linear):
    """Term (B) at the camera: one thread per edge sample from bopt.sample_begin on.

    An edge point q is drawn uniformly in film length; ΔL from two camera rays at ±eps_px
    across the projected edge, times the film velocity of the edge point across it, goes to
    the pixel holding q. lin.image and lin.adj hold all pixels.
    """
    i = bopt.sample_begin + wp.tid()
    rng = wp.rand_init(int(wp.rand_init(bopt.seed + CAMERA_EDGE_SEED, 0)), i)
    e = cdf_index(ce.cdf, 0, ce.cdf.shape[0] - 1, wp.randf(rng))
    qa = ce.q0[e]
    qb = ce.q1[e]
    q = qa + wp.randf(rng) * (qb - qa)
    along = qb - qa
    nimg = wp.normalize(wp.vec2(-along[1], along[0]))
    pixel = film_pixel(cam, q)
    if pixel < 0:
        return
    # W = ΔL across the edge / p(q), p(q) = 1 / (total film length) per sample
    dL, rng = film_jump(geo, bsdfs, media, em, opt, cam, bopt, q, nimg, rng)
    W = dL * (ce.total_length / float(bopt.n_camera))
    if finite3(W) == 0:
        wp.atomic_add(lin.stats, 0, 1)
        return
    ia = ce.v0[e]
    ib = ce.v1[e]
    t, ok = camera_edge_point(cam, geo.vertices[ia], geo.vertices[ib], q)
    if ok == 0:
        return
    p = geo.vertices[ia] + t * (geo.vertices[ib] - geo.vertices[ia])
    if ce.slabs.count > 0:
        if behind_slab(geo, ce.slabs, cam.frame[0], p, -1) == 1:
            return
    # ℓ = n̂_film · q̇, the film velocity of the edge point across the projected edge
    if bopt.mode == MODE_FORWARD:
        v = project_tangent(cam, lin.cam_vel, p, edge_point_flow(lin.vel, ia, ib, t))
        wp.atomic_add(lin.image, pixel, W * wp.dot(nimg, v))
    else:
        s = wp.dot(lin.adj[pixel], W)
        edge_point_adjoint(lin.g_vertices, ia, ib, t, project_adjoint(cam, lin.g_frame, p, s * nimg))


@wp.kernel(enable_backward=False)
def camera_slab_kernel(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, cam: Camera,
                       opt: Options, bopt: BoundaryOptions, es: EdgeSet, lin: Linear):
    """Term (B) at the camera through the slabs es.slabs (kernels/refraction.py): one thread per
    sample from bopt.sample_begin on, bopt.n_camera in all. An edge point seen from the camera's
    origin through a slab gives the film point q of its direction; ΔL from two camera rays
    at ±eps_px across the curve's film tangent T = DΠ τ, times ℓ = rot(T)·q̇, with q̇ the
    film velocity of the direction's unit point o + ω moving at ȯ + ω̇, goes to q's pixel."""
    i = bopt.sample_begin + wp.tid()
    rng = wp.rand_init(int(wp.rand_init(bopt.seed + SLAB_CAMERA_SEED, 0)), i)
    o = cam.frame[0]
    e, t, sv, pdf, rng = slab_point(geo, es, edge_view(o, bopt.cam_moves), rng)
    if sv.ok == -1:
        wp.atomic_add(lin.stats, 0, 1)
    if e < 0 or sv.ok != 1 or pdf <= 0.0 or wp.dot(sv.w, cam.frame[3]) <= 0.0:
        return
    P = o + sv.w
    q = project(cam, P)
    pixel = film_pixel(cam, q)
    if pixel < 0:
        return
    h = 1.0e-3
    T = (project(cam, P + h * sv.tau) - project(cam, P - h * sv.tau)) / (2.0 * h)
    rT = wp.vec2(-T[1], T[0])
    dL, rng = film_jump(geo, bsdfs, media, em, opt, cam, bopt, q, wp.normalize(rT), rng)
    W = dL / (float(bopt.n_camera) * pdf)
    if finite3(W) == 0:
        wp.atomic_add(lin.stats, 0, 1)
        return
    ia = es.edges.v0[e]
    ib = es.edges.v1[e]
    if bopt.mode == MODE_FORWARD:
        o_dot = lin.cam_vel[0]
        w_dot = slab_turn(sv, edge_point_flow(lin.vel, ia, ib, t) - o_dot)
        q_dot = project_tangent(cam, lin.cam_vel, P, o_dot + w_dot)
        wp.atomic_add(lin.image, pixel, W * wp.dot(rT, q_dot))
    else:
        s = wp.dot(lin.adj[pixel], W)
        g_P = project_adjoint(cam, lin.g_frame, P, s * rT)
        g_x = slab_turn_adjoint(sv, g_P)
        edge_point_adjoint(lin.g_vertices, ia, ib, t, g_x)
        wp.atomic_add(lin.g_frame, 0, g_P - g_x)
