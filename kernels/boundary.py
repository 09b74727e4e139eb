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
Limitation: after a delta (smooth) BSDF vertex the next direction is taken as fixed in the
tangent, so motion seen through a moving mirror or glass misses that part.

Terms
- Camera (primary) edges: `camera_edge_kernel`. Edges projected to the film, sampled
  uniformly in film length (chosen in proportion to clipped projected length, on the host);
  ΔL from two camera rays at ±eps_px across the projected edge; added to the pixel holding
  the edge point (box filter: a pixel is the mean of radiance over its square of area 1).
- Edges at path vertices: `boundary_path_kernel`. At each surface or medium vertex y the
  candidate edges (kernels/edges.py; only moving ones when neither y nor a light moves) are
  weighted by the angle their arc subtends on the unit sphere around y. A point is drawn
  from a mixture (`light_frac`): uniformly over all arcs, or uniformly over the parts of the
  arcs inside the bounding cones of the area emitters seen from y (where visibility jumps
  carry the most radiance). The density p(ω) of the mixture is exact, in the arc-length
  measure dℓ(ω), so the line Jacobian sinθ/r of docs/estimator.md is already in it. With N̂ the
  unit normal of the plane (y, a, b) and p = a + t (b - a) the edge point in direction ω,
  r = |p - y|:
      W ℓ = β fs|cos| (or β fp) / p(ω) · [L(ω - εN̂) - L(ω + εN̂)] · N̂·(ṗ - ẏ) / r.
  The side paths are full radiance estimates (`radiance`) with the MIS state of a
  BSDF/phase sample from y, so an emitter they hit is weighted like in the camera path;
  the share that next-event estimation (NEE) takes is added separately, because NEE samples
  points *attached to the light*: its jump is taken relative to that flow, N̂·(ṗ-ẏ)/r -
  N̂·(ẋ_L-ẏ)/r_L, and an emitter's own outline is not a boundary for its own light samples.
- Term (C): where a medium segment ends on a surface (x_D) whose triangle moves, or when
  the ray itself moves: T σs Lins(x_D⁻) ∂D, with Lins from a light sample plus one
  phase-sampled side path, and D the live distance along the ray. The same at the
  index-matched interfaces the free flight crossed: T [σs Lins(c⁻) - σs Lins(c⁺)] ∂D_c
  (`crossing_terms`), so that moving fog boundaries, and rays from moving vertices or a
  moving camera leaving or entering a fog box, are covered.

Where things are: the tangents and adjoints of the moving points (camera ray, hits,
projection, light points) in kernels/tangents.py; the choice of an edge point at a vertex
in kernels/edges.py; here the side paths, the terms as short functions, and the two
kernels. A kernel reads its velocities and pixel adjoints from, and writes its outputs to,
one `Linear` struct; a camera path travels as `Segment`s (a ray with its tangents) ending
at `MovingVertex`es, which term (B) sees as `EdgeVertex`es.
"""
import warp as wp
import warp as wp

from .bsdf import BSDFs, bsdf_eval, bsdf_pdf
from .camera import Camera, camera_ray
from .constants import (BSDF_CONDUCTOR, BSDF_DIELECTRIC, BSDF_DIFFUSE, BSDF_NULL, BSDF_PHONG,
                        BSDF_ROUGHCONDUCTOR, MEDIUM_HOMOGENEOUS)
from .edges import Cones, Edges, EdgeView, ArcMixture, arc_mixture, arc_point, edge_endpoints, sample_arc
from .emitters import Emitters, area_emitter_pdf, environment_pdf
from .geometry import Geometry, face_normal, find_face, medium_after, ray_triangle, shading_normal
from .media import STUCK_CROSSINGS, WALK_REACHED, WALK_SURFACE, Media, albedo_at, mean3, sigma_t_at, walk
from .phase import phase_eval, phase_sample
from .sampling import coordinate_system, power_heuristic, to_local
from .tangents import (camera_ray_adjoint, camera_ray_tangent, edge_point_adjoint, edge_point_flow, finite3,
                       hit_adjoint, hit_tangent, light_flow, light_flow_adjoint, project_adjoint,
                       project_tangent)
from .volpath import (VERTEX_ESCAPED, VERTEX_MEDIUM, VERTEX_NONE, VERTEX_SURFACE, Options, bounce,
                      medium_nee, radiance)

MODE_FORWARD = wp.constant(0)
MODE_REVERSE = wp.constant(1)
VERTEX_EDGE_SEED = wp.constant(7919)      # offset of the seed of the vertex edge samples' streams
CAMERA_EDGE_SEED = wp.constant(104729)    # offset of the seed of the camera edge samples' streams


@wp.struct
class BoundaryOptions:
    mode: int               # MODE_FORWARD | MODE_REVERSE
    seed: int
    spp: int                # camera paths per pixel for the vertex terms (sppse)
    edge_samples: int       # edge samples per path vertex
    pixel_begin: int
    cam_moves: int          # 1: the camera frame moves
    emitters_move: int      # 1: an area emitter's vertices move (NEE flow)
    eps: float              # angular offset of the side rays
    eps_px: float           # film offset of the camera side rays (pixels)
    offset: float           # distance of x_D⁻ before the surface, for term (C)
    do_vertex_edges: int    # term (B) at path vertices: bit 1 surfaces, bit 2 media
    do_c: int               # term (C)
    n_camera: int           # camera edge samples in all (sppe · pixels)
    sample_begin: int       # first camera edge sample of this launch
    film_w: int
    film_h: int
    light_frac: float       # share of edge samples guided toward the emitters' cones
    max_vertices: int       # reverse mode: scratch entries a thread (a longer path is
                            # counted in stats[1]; the host runs it again with more)


@wp.struct
class Linear:
    """The linear map ℓ that a launch evaluates (forward) or transposes (reverse), and its
    counters. V: world vertices; the camera frame is (4,), as Camera.frame."""
    moves: wp.array(dtype=int)            # (V,) 1 where a world vertex moves
    vel: wp.array(dtype=wp.vec3)          # (V,) forward: the vertices' velocities
    cam_vel: wp.array(dtype=wp.vec3)      # (4,) forward: the camera frame's velocity
    adj: wp.array(dtype=wp.vec3)          # reverse: pixel adjoints (path kernel: the launch's
                                          # pixels; camera edges: all pixels)
    image: wp.array(dtype=wp.vec3)        # forward: ∂I/∂π·direction, pixels as for adj
    g_vertices: wp.array(dtype=wp.vec3)   # (V,) reverse: ∂loss/∂(world vertices)
    g_frame: wp.array(dtype=wp.vec3)      # (4,) reverse: ∂loss/∂(camera frame)
    stats: wp.array(dtype=int)            # (2,) [0] samples dropped for a non-finite weight,
                                          # [1] paths longer than the scratch (reverse)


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


@wp.struct
class Segment:
    """One free flight of a camera path as a function of the parameters (sampling
    detached): the ray o + t d, its tangents (forward mode) and the path state at its start."""
    o: wp.vec3
    d: wp.vec3
    o_dot: wp.vec3
    d_dot: wp.vec3
    moving: int         # 1 if the ray moves (the camera, or a moving surface behind it)
    face: int           # the face the ray starts on, -1: none
    medium: int
    depth: int
    beta: wp.vec3       # throughput before the free flight, Russian roulette's 1/q applied


@wp.struct
class MovingVertex:
    """The vertex that ends a Segment, as `bounce` reports it, with its dependence on the
    parameters: y = o + t d on the live triangle (surface), at a fixed t (medium)."""
    kind: int           # VERTEX_SURFACE | VERTEX_MEDIUM | VERTEX_ESCAPED
    y: wp.vec3
    beta: wp.vec3       # throughput arriving at y
    medium: int         # the medium the ray arrived through
    face: int
    depth: int
    n_s: wp.vec3        # shading normal (surface)
    t: float            # distance along the segment (1e30: escaped)
    t_dot: float        # forward: ṫ
    y_dot: wp.vec3      # forward: ẏ, the next segment's ȯ
    moving: int         # 1 if y moves (its segment, or its face)
    adj: wp.vec3        # reverse: adjoint of the path's radiance (pixel adjoint / spp)


@wp.struct
class EdgeVertex:
    """A path vertex as term (B) sees it: how it scatters, and which edges count there."""
    kind: int
    y: wp.vec3
    face: int           # surface: y's face, where the side rays start; -1 in a medium
    medium: int
    depth: int
    beta: wp.vec3
    bsdf: int
    frame: wp.mat33     # shading frame (surface)
    wi_view: wp.vec3    # toward the previous vertex (world)
    wi_loc: wp.vec3     # the same in the shading frame
    nee: int            # 1: NEE at y takes its share of the side paths separately
    y_dot: wp.vec3      # forward: ẏ
    adj: wp.vec3        # reverse: adjoint of the path's radiance (pixel adjoint / spp)
    view: EdgeView


@wp.struct
class LightHit:
    """What NEE at y adds along a side ray, and the light point that share is attached to."""
    value: wp.vec3      # w_NEE · Le · T (RGB)
    face: int           # the light's face, -1: none
    r: float            # distance from y to the light point
    b1: float           # the light point's barycentrics on face
    b2: float


@wp.struct
class EdgeJump:
    """An edge sample at y, in the terms of its linear form (vertex_edges):
    W N̂·(ṗ - ẏ)/r - W_m N̂·(ẋ_m - ẏ)/r_m + W_p N̂·(ẋ_p - ẏ)/r_p, with p = a + t (b - a)
    the edge point, x_m, x_p the light points of NEE on the two sides (ω ∓ εN̂)."""
    n: wp.vec3          # N̂, unit normal of the plane (y, a, b)
    v0: int             # the edge's world vertices (a, b)
    v1: int
    t: float
    r: float            # |p - y|
    W: wp.vec3          # the side paths' jump, NEE shares included
    W_m: wp.vec3        # NEE share on the ω - εN̂ side
    W_p: wp.vec3
    light_m: LightHit
    light_p: LightHit


# ----------------------------------------------------------------------------- side paths
@wp.func
def no_light() -> LightHit:
    h = LightHit()
    h.value = wp.vec3(0.0)
    h.face = -1
    h.r = 0.0
    h.b1 = 0.0
    h.b2 = 0.0
    return h


@wp.func
def nee_share(geo: Geometry, media: Media, em: Emitters, y: wp.vec3, w: wp.vec3, medium: int,
              o_face: int, pdf_scatter: float, rng: wp.uint32):
    """What next-event estimation at y adds for direction w: w_NEE · Le · T of the first
    non-null surface along w if it is an emitter facing y (or of the environment).
    Returns (LightHit, rng)."""
    outcome, face, t, m, logw, rng = walk(geo, media, y, w, medium, o_face, 1.0e30, 0, rng)
    hit = no_light()
    T = wp.vec3(wp.exp(logw[0]), wp.exp(logw[1]), wp.exp(logw[2]))
    if outcome == WALK_REACHED:
        if em.env >= 0:
            hit.value = wp.cw_mul(T, em.radiance[em.env]) * power_heuristic(environment_pdf(em), pdf_scatter)
    elif outcome == WALK_SURFACE and face >= 0:
        e = geo.shape_emitter[geo.tri_shape[face]]
        if e >= 0:
            th, c1, c2 = ray_triangle(y, w, geo.vertices[geo.indices[3 * face + 0]],
                                      geo.vertices[geo.indices[3 * face + 1]],
                                      geo.vertices[geo.indices[3 * face + 2]])
            x = y + th * w
            n = shading_normal(geo, face, c1, c2)
            if wp.dot(n, w) < 0.0:
                pdf_l = area_emitter_pdf(geo, em, e, face, y, x, n)
                hit.value = wp.cw_mul(T, em.radiance[e]) * power_heuristic(pdf_l, pdf_scatter)
                hit.face = face
                hit.r = th
                hit.b1 = c1
                hit.b2 = c2
    return hit, rng


@wp.func
def lins_estimate(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options,
                  x: wp.vec3, wi_view: wp.vec3, medium: int, depth: int, rng: wp.uint32):
    """In-scattered radiance Lins(x, ·) = ∫ fp L: one light sample (MIS) plus one
    phase-sampled side path, exactly as `bounce` scatters at a medium vertex at `depth`."""
    ptype = media.phase_type[medium]
    g = media.g[medium]
    L, rng = medium_nee(geo, media, em, x, wi_view, medium, rng)
    u = wp.vec2(wp.randf(rng), wp.randf(rng))
    wo = phase_sample(ptype, g, wi_view, u)
    pdf = phase_eval(ptype, g, wi_view, wo)
    Li, rng = radiance(geo, bsdfs, media, em, opt, x, wo, medium, depth, -1, 0, x, pdf, rng)
    return L + Li, rng


@wp.func
def sigma_s_lins(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options,
                 x: wp.vec3, d: wp.vec3, medium: int, depth: int, rng: wp.uint32):
    """σs(x) Lins(x, -d) in `medium` (RGB), the integrand of term (C); returns (it, rng)."""
    Li, rng = lins_estimate(geo, bsdfs, media, em, opt, x, -d, medium, depth, rng)
    return wp.cw_mul(wp.cw_mul(albedo_at(media, medium, x), sigma_t_at(media, medium, x)), Li), rng


@wp.func
def scatter_value(bsdfs: BSDFs, media: Media, ev: EdgeVertex, w: wp.vec3):
    """(fs|cos| or fp (RGB), pdf of sampling w) of scattering from ev.wi_view into w at ev.y."""
    if ev.kind == VERTEX_SURFACE:
        wl = to_local(ev.frame, w)
        return bsdf_eval(bsdfs, ev.bsdf, ev.wi_loc, wl), bsdf_pdf(bsdfs, ev.bsdf, ev.wi_loc, wl)
    fp = phase_eval(media.phase_type[ev.medium], media.g[ev.medium], ev.wi_view, w)
    return wp.vec3(fp), fp


@wp.func
def side_start(geo: Geometry, bsdfs: BSDFs, media: Media, ev: EdgeVertex, w: wp.vec3):
    """(the medium a side ray from ev.y along w starts in, the pdf of sampling w there):
    the MIS state of a BSDF/phase sample from y, as the camera path would have it."""
    f, pdf = scatter_value(bsdfs, media, ev, w)
    medium = ev.medium
    if ev.kind == VERTEX_SURFACE:
        medium = medium_after(geo, ev.face, w, ev.medium)
    return medium, pdf


# ----------------------------------------------------------------------------- term (B) at vertices
@wp.func
def edge_vertex(geo: Geometry, bsdfs: BSDFs, media: Media, opt: Options, v: MovingVertex,
                wi_view: wp.vec3, include_static: int):
    """(EdgeVertex of v, 1), or (_, 0) where v has no term (B): a delta BSDF (conductor,
    dielectric, null) has no spherical boundary."""
    ev = EdgeVertex()
    ev.kind = v.kind
    ev.y = v.y
    ev.face = -1
    ev.medium = v.medium
    ev.depth = v.depth
    ev.beta = v.beta
    ev.bsdf = 0
    ev.frame = wp.identity(n=3, dtype=float)
    ev.wi_view = wi_view
    ev.wi_loc = wi_view
    ev.nee = 0
    ev.y_dot = v.y_dot
    ev.adj = v.adj
    view = EdgeView()
    view.y = v.y
    view.face = -1
    view.include_static = include_static
    view.use_hemi = 0
    view.hemi_n = wp.vec3(0.0)
    if v.kind == VERTEX_SURFACE:
        b = geo.shape_bsdf[geo.tri_shape[v.face]]
        bt = bsdfs.type[b]
        if bt == BSDF_CONDUCTOR or bt == BSDF_DIELECTRIC or bt == BSDF_NULL:
            return ev, 0
        ev.bsdf = b
        ev.frame = coordinate_system(v.n_s)
        ev.wi_loc = to_local(ev.frame, wi_view)
        n_g = face_normal(geo, v.face)
        if (bt == BSDF_DIFFUSE or bt == BSDF_ROUGHCONDUCTOR or bt == BSDF_PHONG) and bsdfs.twosided[b] == 0:
            view.use_hemi = 1                    # one-sided: only edges above the surface
            view.hemi_n = n_g * wp.where(wp.dot(wi_view, n_g) > 0.0, 1.0, -1.0)
        ev.face = v.face
        view.face = v.face
        ev.nee = wp.where(v.depth + 1 < opt.max_depth, 1, 0)
    elif v.depth + 1 < opt.max_depth and media.sample_emitters[v.medium] == 1:
        ev.nee = 1
    ev.view = view
    return ev, 1


@wp.func
def jump_tangent(geo: Geometry, vel: wp.array(dtype=wp.vec3), jump: EdgeJump, y_dot: wp.vec3) -> wp.vec3:
    """Forward: the jump's linear form (EdgeJump) for the velocities vel (V,) and ẏ, with
    ṗ = (1 - t) ȧ + t ḃ and the light points' flow ẋ_L (light_flow)."""
    m = jump.light_m
    p = jump.light_p
    p_dot = edge_point_flow(vel, jump.v0, jump.v1, jump.t)
    c = jump.W * (wp.dot(jump.n, p_dot - y_dot) / jump.r)
    if m.face >= 0:
        c = c - jump.W_m * (wp.dot(jump.n, light_flow(geo, vel, m.face, m.b1, m.b2) - y_dot) / m.r)
    if p.face >= 0:
        c = c + jump.W_p * (wp.dot(jump.n, light_flow(geo, vel, p.face, p.b1, p.b2) - y_dot) / p.r)
    return c


@wp.func
def jump_adjoint(geo: Geometry, g_vertices: wp.array(dtype=wp.vec3), jump: EdgeJump, adj: wp.vec3) -> wp.vec3:
    """Reverse of jump_tangent for the adjoint adj (RGB) of its value: adds the edge's and
    the light points' vertex adjoints to g_vertices (V,), returns the adjoint of y."""
    m = jump.light_m
    p = jump.light_p
    s = wp.dot(adj, jump.W) / jump.r
    edge_point_adjoint(g_vertices, jump.v0, jump.v1, jump.t, s * jump.n)
    g_y = -(s * jump.n)
    if m.face >= 0:
        sm = wp.dot(adj, jump.W_m) / m.r
        light_flow_adjoint(geo, g_vertices, m.face, m.b1, m.b2, -sm * jump.n)
        g_y = g_y + sm * jump.n
    if p.face >= 0:
        sp = wp.dot(adj, jump.W_p) / p.r
        light_flow_adjoint(geo, g_vertices, p.face, p.b1, p.b2, sp * jump.n)
        g_y = g_y - sp * jump.n
    return g_y


@wp.func
def edge_sample(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options,
                bopt: BoundaryOptions, edges: Edges, cones: Cones, lin: Linear, ev: EdgeVertex,
                mix: ArcMixture, rng: wp.uint32):
    """One edge sample of term (B) at ev.y: a point ω on an edge's arc from the mixture
    `mix` (density p(ω) per arc length), then
        W ℓ = β f / p(ω) · [L(ω - εN̂) - L(ω + εN̂)] · N̂·(ṗ - ẏ)/r
    with NEE's shares of the two side paths taken relative to their light points' flow.
    Returns (forward: W ℓ (RGB), reverse: the adjoint of y, rng)."""
    zero = wp.vec3(0.0)
    u_s = wp.randf(rng)
    u_e = wp.randf(rng)
    u_p = wp.randf(rng)
    e, phi, pdf_arc = sample_arc(geo, edges, ev.view, cones, mix, wp.vec3(u_s, u_e, u_p))
    if e < 0:
        return zero, zero, rng
    a, b = edge_endpoints(geo, edges, e)
    w, nn, t, r = arc_point(a, b, ev.y, phi)
    f, pdf_c = scatter_value(bsdfs, media, ev, w)
    if not (f[0] + f[1] + f[2] > 0.0 and r > 0.0):
        return zero, zero, rng
    # the two side paths, at ω ∓ εN̂, with the MIS state of a BSDF/phase sample from y
    w_m = wp.normalize(w - bopt.eps * nn)
    w_p = wp.normalize(w + bopt.eps * nn)
    med_m, pdf_m = side_start(geo, bsdfs, media, ev, w_m)
    med_p, pdf_p = side_start(geo, bsdfs, media, ev, w_p)
    L_m, rng = radiance(geo, bsdfs, media, em, opt, ev.y, w_m, med_m, ev.depth + 1, ev.face, 0, ev.y, pdf_m, rng)
    L_p, rng = radiance(geo, bsdfs, media, em, opt, ev.y, w_p, med_p, ev.depth + 1, ev.face, 0, ev.y, pdf_p, rng)
    base = wp.cw_mul(ev.beta, f) * ((1.0 / float(bopt.edge_samples)) / pdf_arc)
    jump = EdgeJump()
    jump.n = nn
    jump.v0 = edges.v0[e]
    jump.v1 = edges.v1[e]
    jump.t = t
    jump.r = r
    jump.light_m = no_light()
    jump.light_p = no_light()
    if ev.nee == 1:
        lm, rng = nee_share(geo, media, em, ev.y, w_m, med_m, ev.face, pdf_m, rng)
        lp, rng = nee_share(geo, media, em, ev.y, w_p, med_p, ev.face, pdf_p, rng)
        # an emitter's own outline is no boundary for its own (attached) light samples
        if lm.face >= 0:
            if geo.tri_shape[lm.face] == edges.shape[e]:
                lm.value = zero
        if lp.face >= 0:
            if geo.tri_shape[lp.face] == edges.shape[e]:
                lp.value = zero
        jump.light_m = lm
        jump.light_p = lp
    jump.W_m = wp.cw_mul(base, jump.light_m.value)
    jump.W_p = wp.cw_mul(base, jump.light_p.value)
    jump.W = wp.cw_mul(base, L_m - L_p) + jump.W_m - jump.W_p
    if finite3(jump.W) * finite3(jump.W_m) * finite3(jump.W_p) == 0:
        wp.atomic_add(lin.stats, 0, 1)
        return zero, zero, rng
    if bopt.mode == MODE_FORWARD:
        return jump_tangent(geo, lin.vel, jump, ev.y_dot), zero, rng
    return zero, jump_adjoint(geo, lin.g_vertices, jump, ev.adj), rng


@wp.func
def vertex_edges(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options,
                 bopt: BoundaryOptions, edges: Edges, cones: Cones, lin: Linear, ev: EdgeVertex,
                 rng: wp.uint32):
    """Term (B) at the path vertex ev.y (docs/estimator.md §3.3), bopt.edge_samples samples.

    Forward mode: returns Σ W ℓ (RGB) for the velocities lin.vel and ẏ = ev.y_dot.
    Reverse mode: adds s ∂ℓ/∂(edge, light vertices) to lin.g_vertices, s = ev.adj·W, and
    returns the adjoint of y. Returns (contribution, g_y, rng).
    """
    contrib = wp.vec3(0.0)
    g_y = wp.vec3(0.0)
    mix = arc_mixture(geo, edges, ev.view, cones, bopt.light_frac)
    if mix.total <= 0.0:
        return contrib, g_y, rng
    for m in range(bopt.edge_samples):
        c, g, rng = edge_sample(geo, bsdfs, media, em, opt, bopt, edges, cones, lin, ev, mix, rng)
        contrib = contrib + c
        g_y = g_y + g
    return contrib, g_y, rng


# ----------------------------------------------------------------------------- term (C)
@wp.func
def face_moves(geo: Geometry, moves: wp.array(dtype=int), face: int) -> int:
    """How many of the face's vertices move (0: the face is static)."""
    return moves[geo.indices[3 * face + 0]] + moves[geo.indices[3 * face + 1]] + moves[geo.indices[3 * face + 2]]


@wp.func
def segment_hit_tangent(geo: Geometry, vel: wp.array(dtype=wp.vec3), seg: Segment, face: int, t: float):
    """Tangents (ṫ, ẋ) of the hit x = o + t d of seg's ray on the live triangle `face`."""
    ia = geo.indices[3 * face + 0]
    ib = geo.indices[3 * face + 1]
    ic = geo.indices[3 * face + 2]
    return hit_tangent(seg.o, seg.d, geo.vertices[ia], geo.vertices[ib], geo.vertices[ic], t,
                       seg.o_dot, seg.d_dot, vel[ia], vel[ib], vel[ic])


@wp.func
def passed_weight(media: Media, m: int, x: wp.vec3, w: wp.vec3, length: float) -> wp.vec3:
    """w · T/p over a stretch of `length` in medium m that the free flight passed:
    homogeneous, T/mean(T) in closed form; heterogeneous (grey), 1 in the primal."""
    if m >= 0:
        if media.type[m] == MEDIUM_HOMOGENEOUS:
            sig = sigma_t_at(media, m, x)
            T = wp.vec3(wp.exp(-sig[0] * length), wp.exp(-sig[1] * length), wp.exp(-sig[2] * length))
            return wp.cw_mul(w, T) / wp.max(mean3(T), 1.0e-30)
    return w


@wp.func
def crossing_weight(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options,
                    bopt: BoundaryOptions, seg: Segment, face: int, m: int, m2: int, w: wp.vec3,
                    rng: wp.uint32):
    """W = w [σs Lins(c⁻) - σs Lins(c⁺)] where seg's ray crosses `face` from medium m into
    m2 (-1: vacuum, no term), c∓ just before and after it. Returns (W, c's distance, rng)."""
    tl, b1, b2 = ray_triangle(seg.o, seg.d, geo.vertices[geo.indices[3 * face + 0]],
                              geo.vertices[geo.indices[3 * face + 1]], geo.vertices[geo.indices[3 * face + 2]])
    x = seg.o + tl * seg.d
    dx = bopt.offset * (geo.scene_scale + tl)
    J = wp.vec3(0.0)
    if m >= 0:
        S, rng = sigma_s_lins(geo, bsdfs, media, em, opt, x - dx * seg.d, seg.d, m, seg.depth + 1, rng)
        J = J + S
    if m2 >= 0:
        S, rng = sigma_s_lins(geo, bsdfs, media, em, opt, x + dx * seg.d, seg.d, m2, seg.depth + 1, rng)
        J = J - S
    return wp.cw_mul(w, J), tl, rng


@wp.func
def hit_term(geo: Geometry, lin: Linear, mode: int, seg: Segment, face: int, t: float, W: wp.vec3,
             adj: wp.vec3):
    """W ṫ for the distance t at which seg's ray meets the live triangle `face`. Returns
    (forward: W ṫ, reverse: the ray's adjoints (g_o, g_d) for the adjoint adj·W of t,
    with the triangle's added to lin.g_vertices); nothing for a non-finite W."""
    zero = wp.vec3(0.0)
    if finite3(W) == 0:
        return zero, zero, zero
    if mode == MODE_FORWARD:
        t_dot, x_dot = segment_hit_tangent(geo, lin.vel, seg, face, t)
        return W * t_dot, zero, zero
    g_o, g_d = hit_adjoint(geo, lin.g_vertices, face, seg.o, seg.d, t, zero, wp.dot(adj, W))
    return zero, g_o, g_d


@wp.func
def crossing_terms(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options,
                   bopt: BoundaryOptions, lin: Linear, seg: Segment, v: MovingVertex, rng: wp.uint32):
    """Term (C) where seg's free flight crossed index-matched interfaces before its event
    v: T(o, c) [σs Lins](c⁻) - [σs Lins](c⁺) times the velocity of the crossing distance,
    at each crossing c whose face moves, or all of them when the ray moves.

    seg.beta is the throughput before the free flight; T/p of the passed stretches is
    applied here. Returns (forward contribution, adjoints (g_o, g_d) of the ray in reverse
    mode, rng).
    """
    contrib = wp.vec3(0.0)
    g_o = wp.vec3(0.0)
    g_d = wp.vec3(0.0)
    w = seg.beta
    t_cur = float(0.0)
    skip = seg.face
    m = seg.medium
    n_cross = int(0)
    searching = int(1)
    while searching == 1:
        face, t_hit = find_face(geo, seg.o, seg.d, t_cur, v.t, skip)
        if face < 0:
            searching = 0
        elif geo.shape_null[geo.tri_shape[face]] == 0:
            searching = 0                            # the surface event itself
        else:
            w = passed_weight(media, m, seg.o, w, t_hit - t_cur)
            m2 = medium_after(geo, face, seg.d, m)
            moves = seg.moving + face_moves(geo, lin.moves, face)
            if m2 != m and moves > 0 and seg.depth + 1 < opt.max_depth:
                W, tl, rng = crossing_weight(geo, bsdfs, media, em, opt, bopt, seg, face, m, m2, w, rng)
                c, go, gd = hit_term(geo, lin, bopt.mode, seg, face, tl, W, v.adj)
                contrib = contrib + c
                g_o = g_o + go
                g_d = g_d + gd
            m = m2
            t_cur = t_hit
            skip = face
            n_cross = n_cross + 1
            if n_cross > STUCK_CROSSINGS:
                searching = 0
    return contrib, g_o, g_d, rng


@wp.func
def surface_end_term(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options,
                     bopt: BoundaryOptions, lin: Linear, seg: Segment, v: MovingVertex, rng: wp.uint32):
    """Term (C) at the moving end y of a medium segment on a surface: W = β σs Lins(x_D⁻),
    x_D⁻ just before y, times ṫ. Returns (forward: W ṫ, reverse: the adjoint adj·W of t, rng)."""
    xc = v.y - (bopt.offset * (geo.scene_scale + v.t)) * seg.d
    S, rng = sigma_s_lins(geo, bsdfs, media, em, opt, xc, seg.d, v.medium, v.depth + 1, rng)
    W = wp.cw_mul(v.beta, S)
    if finite3(W) == 0:
        wp.atomic_add(lin.stats, 0, 1)
        return wp.vec3(0.0), 0.0, rng
    if bopt.mode == MODE_FORWARD:
        return W * v.t_dot, 0.0, rng
    return wp.vec3(0.0), wp.dot(v.adj, W), rng


@wp.func
def vertex_terms(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options,
                 bopt: BoundaryOptions, edges: Edges, cones: Cones, lin: Linear, seg: Segment,
                 v: MovingVertex, rng: wp.uint32):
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
            c, g_y, rng = vertex_edges(geo, bsdfs, media, em, opt, bopt, edges, cones, lin, ev, rng)
            contrib = contrib + c
    return contrib, g_y, g_t, g_o, g_d, rng


# ----------------------------------------------------------------------------- camera paths
@wp.func
def camera_segment(cam: Camera, bopt: BoundaryOptions, lin: Linear, fx: float, fy: float) -> Segment:
    """The first segment of a camera path: the camera ray through film point (fx, fy),
    with its tangents when the camera moves (forward mode)."""
    seg = Segment()
    o, d = camera_ray(cam, fx, fy)
    seg.o = o
    seg.d = d
    seg.o_dot = wp.vec3(0.0)
    seg.d_dot = wp.vec3(0.0)
    if bopt.mode == MODE_FORWARD and bopt.cam_moves == 1:
        o_dot, d_dot = camera_ray_tangent(cam, lin.cam_vel, fx, fy)
        seg.o_dot = o_dot
        seg.d_dot = d_dot
    seg.moving = bopt.cam_moves
    return seg


@wp.func
def beta_before_flight(opt: Options, beta: wp.vec3, depth: int) -> wp.vec3:
    """The throughput the boundary terms of the next free flight carry: `bounce` plays
    Russian roulette (q = min(max β, 0.95) past rr_depth) before the flight, and only the
    survivors go on, so their weight is β/q."""
    if depth > opt.rr_depth:
        return beta / wp.min(wp.max(wp.max(beta[0], beta[1]), beta[2]), 0.95)
    return beta


@wp.func
def moving_vertex(geo: Geometry, lin: Linear, mode: int, seg: Segment, kind: int, y: wp.vec3,
                  beta: wp.vec3, medium: int, face: int, depth: int, adj: wp.vec3) -> MovingVertex:
    """The vertex `bounce` reported at the end of seg, as a function of the parameters:
    on a surface t = t(o, d, live triangle), in a medium t fixed; ẏ = ȯ + ṫ d + t ḋ."""
    v = MovingVertex()
    v.kind = kind
    v.y = y
    v.beta = beta
    v.medium = medium
    v.face = face
    v.depth = depth
    v.n_s = wp.vec3(0.0, 0.0, 1.0)
    v.t = 1.0e30
    v.t_dot = 0.0
    v.y_dot = wp.vec3(0.0)
    v.moving = seg.moving
    v.adj = adj
    if kind == VERTEX_SURFACE:
        t, b1, b2 = ray_triangle(seg.o, seg.d, geo.vertices[geo.indices[3 * face + 0]],
                                 geo.vertices[geo.indices[3 * face + 1]], geo.vertices[geo.indices[3 * face + 2]])
        v.t = t
        v.n_s = shading_normal(geo, face, b1, b2)
        if face_moves(geo, lin.moves, face) > 0:
            v.moving = 1
        if mode == MODE_FORWARD and v.moving == 1:
            t_dot, y_dot = segment_hit_tangent(geo, lin.vel, seg, face, t)
            v.t_dot = t_dot
            v.y_dot = y_dot
    elif kind == VERTEX_MEDIUM:
        v.t = wp.dot(y - seg.o, seg.d)
        v.y_dot = seg.o_dot + v.t * seg.d_dot
    return v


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
def sweep_back(geo: Geometry, lin: Linear, scratch: Scratch, base: int, n_v: int):
    """Reverse mode: carries the adjoints of a path's n_v vertices (scratch entries from
    base on) back to its camera ray. Vertex k is y_k = o_k + t_k d_k with o_k = y_{k-1} and
    d_k held fixed for k >= 1; the triangles' adjoints go to lin.g_vertices. Returns the
    adjoints (g_o, g_d) of the camera ray."""
    g = wp.vec3(0.0)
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
        g_d = g_d + scratch.g_d[k]
        g = g_o
        g_d0 = g_d            # kept from the first segment (the camera ray) only
    return g, g_d0


# ----------------------------------------------------------------------------- kernels
# the shadow lines of point and spot lights (kernels/shadows.py uses the functions above)
from .shadows import SHADOW_VERTEX_SEED, Shadows, shadow_vertex  # noqa: E402
from .shadow_volumes import shadow_segment  # noqa: E402


@wp.kernel(enable_backward=False)
def boundary_path_kernel(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, cam: Camera,
                         opt: Options, bopt: BoundaryOptions, edges: Edges, cones: Cones, lin: Linear,
                         sh: Shadows, scratch: Scratch):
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
        rng = wp.rand_init(int(wp.rand_init(bopt.seed, pixel)), s)
        fx = float(pixel % cam.width) + wp.randf(rng)
        fy = float(pixel / cam.width) + wp.randf(rng)
        seg = camera_segment(cam, bopt, lin, fx, fy)
        o = seg.o
        d = seg.d
        beta = wp.vec3(1.0)
        L = wp.vec3(0.0)
        medium = cam.medium
        depth = int(0)
        alive = int(1)
        last_pos = o
        last_pdf = float(0.0)
        count_direct = int(1)
        o_face = int(-1)
        n_v = int(0)
        while alive == 1 and (bopt.mode == MODE_FORWARD or n_v < bopt.max_vertices):
            seg.o = o
            seg.d = d
            seg.face = o_face
            seg.medium = medium
            seg.depth = depth
            seg.beta = beta_before_flight(opt, beta, depth)
            (o, d, beta, L, medium, depth, alive, last_pos, last_pdf, count_direct, o_face, rng,
             v_kind, v_pos, v_beta, v_medium, v_face, v_depth) = bounce(
                geo, bsdfs, media, em, opt,
                o, d, beta, L, medium, depth, alive, last_pos, last_pdf, count_direct, o_face, rng)
            if v_kind == VERTEX_NONE:
                alive = 0
            else:
                v = moving_vertex(geo, lin, bopt.mode, seg, v_kind, v_pos, v_beta, v_medium, v_face, v_depth, adj)
                # the vertex's own random stream, so that its terms leave the path's alone
                rng_b = wp.rand_init(int(wp.rand_init(int(wp.rand_init(bopt.seed + VERTEX_EDGE_SEED, pixel)), s)), n_v)
                c, g_y, g_t, g_o, g_d, rng_b = vertex_terms(geo, bsdfs, media, em, opt, bopt, edges, cones, lin,
                                                            seg, v, rng_b)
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
                # the next ray starts at y in a direction held fixed (sampling is detached)
                seg.o_dot = v.y_dot
                seg.d_dot = wp.vec3(0.0)
                seg.moving = v.moving
                n_v = n_v + 1
                if v.kind == VERTEX_ESCAPED:
                    alive = 0
        if alive == 1:                 # the scratch was full: the host runs this launch again
            wp.atomic_add(lin.stats, 1, 1)
        if bopt.mode == MODE_REVERSE and n_v > 0:
            g_o, g_d = sweep_back(geo, lin, scratch, base, n_v)
            camera_ray_adjoint(cam, lin.g_frame, fx, fy, g_o, g_d)
    if bopt.mode == MODE_FORWARD:
        lin.image[tid] = acc / float(bopt.spp)


@wp.func
def pick_camera_edge(cdf: wp.array(dtype=float), u: float) -> int:
    """The first index whose inclusive CDF value is >= u (binary search)."""
    lo = int(0)
    hi = cdf.shape[0] - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if cdf[mid] < u:
            lo = mid + 1
        else:
            hi = mid
    return lo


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
    e = pick_camera_edge(ce.cdf, wp.randf(rng))
    qa = ce.q0[e]
    qb = ce.q1[e]
    q = qa + wp.randf(rng) * (qb - qa)
    along = qb - qa
    nimg = wp.normalize(wp.vec2(-along[1], along[0]))
    px = int(wp.floor(q[0]))
    py = int(wp.floor(q[1]))
    if px < 0 or py < 0 or px >= cam.width or py >= cam.height:
        return
    pixel = py * cam.width + px
    # W = ΔL across the edge / p(q), p(q) = 1 / (total film length) per sample
    qm = q - bopt.eps_px * nimg
    qp = q + bopt.eps_px * nimg
    om, dm = camera_ray(cam, qm[0], qm[1])
    op, dp = camera_ray(cam, qp[0], qp[1])
    Lm, rng = radiance(geo, bsdfs, media, em, opt, om, dm, cam.medium, 0, -1, 1, om, 0.0, rng)
    Lp, rng = radiance(geo, bsdfs, media, em, opt, op, dp, cam.medium, 0, -1, 1, op, 0.0, rng)
    W = (Lm - Lp) * (ce.total_length / float(bopt.n_camera))
    if finite3(W) == 0:
        wp.atomic_add(lin.stats, 0, 1)
        return
    ia = ce.v0[e]
    ib = ce.v1[e]
    t, ok = camera_edge_point(cam, geo.vertices[ia], geo.vertices[ib], q)
    if ok == 0:
        return
    p = geo.vertices[ia] + t * (geo.vertices[ib] - geo.vertices[ia])
    # ℓ = n̂_film · q̇, the film velocity of the edge point across the projected edge
    if bopt.mode == MODE_FORWARD:
        v = project_tangent(cam, lin.cam_vel, p, edge_point_flow(lin.vel, ia, ib, t))
        wp.atomic_add(lin.image, pixel, W * wp.dot(nimg, v))
    else:
        s = wp.dot(lin.adj[pixel], W)
        edge_point_adjoint(lin.g_vertices, ia, ib, t, project_adjoint(cam, lin.g_frame, p, s * nimg))
