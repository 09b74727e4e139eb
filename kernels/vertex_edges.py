"""Term (B) at the vertices of a camera path (docs/estimator.md §3.3).

At each surface or medium vertex y the candidate edges (kernels/edges.py; only moving ones
when neither y nor a light moves) are weighted by the angle their arc subtends on the unit
sphere around y. A point is drawn from a mixture (`light_frac`): uniformly over all arcs, or
uniformly over the parts of the arcs inside the bounding cones of the area emitters seen
from y (where visibility jumps carry the most radiance). The density p(ω) of the mixture is
exact, in the arc-length measure dℓ(ω), so the line Jacobian sinθ/r of docs/estimator.md is
already in it. With N̂ the unit normal of the plane (y, a, b) and p = a + t (b - a) the edge
point in direction ω, r = |p - y|:
    W ℓ = β fs|cos| (or β fp) / p(ω) · [L(ω - εN̂) - L(ω + εN̂)] · N̂·(ṗ - ẏ) / r.
The side paths are full radiance estimates (`radiance`) with the MIS state of a BSDF/phase
sample from y, so an emitter they hit is weighted like in the camera path; the share that
next-event estimation (NEE) takes is added separately, because NEE samples points
*attached to the light*: its jump is taken relative to that flow, N̂·(ṗ-ẏ)/r -
N̂·(ẋ_L-ẏ)/r_L, and an emitter's own outline is not a boundary for its own light samples.
A vertex is seen as an `EdgeVertex`; an edge sample as an `EdgeJump`.
"""
import warp as wp

from .bsdf import BSDFs, bsdf_eval, bsdf_pdf
from .constants import BSDF_CONDUCTOR, BSDF_DIELECTRIC, BSDF_DIFFUSE, BSDF_NULL, BSDF_PHONG, BSDF_ROUGHCONDUCTOR
from .edges import EdgeView, arc_point, choose_arc, edge_endpoints, edge_view
from .emitters import Emitters, area_emitter_pdf, environment_pdf
from .geometry import Geometry, face_normal, medium_after, ray_triangle, shading_normal
from .linear import MODE_FORWARD, BoundaryOptions, Linear, MovingVertex
from .media import Media, exp3
from .walk import WALK_REACHED, WALK_SURFACE, walk
from .phase import phase_eval
from .refraction import EdgeSet, behind_slab, slab_point
from .sampling import coordinate_system, power_heuristic, to_local
from .tangents import edge_point_adjoint, edge_point_flow, finite3, light_flow, light_flow_adjoint
from .path_state import VERTEX_SURFACE, scattered_state
from .volpath import Options, radiance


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
    T = exp3(logw)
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


@wp.func
def side_radiance(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options, ev: EdgeVertex,
                  w: wp.vec3, rng: wp.uint32):
    """A side path's radiance from ev.y along w, with the MIS state of a BSDF/phase sample
    from y (side_start). Returns (L, the medium it starts in, the pdf of w, rng)."""
    medium, pdf = side_start(geo, bsdfs, media, ev, w)
    L, rng = radiance(geo, bsdfs, media, em, opt, scattered_state(ev.y, w, medium, ev.depth + 1, ev.face, pdf, rng))
    return L, medium, pdf, rng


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
    view = edge_view(v.y, include_static)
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
                bopt: BoundaryOptions, es: EdgeSet, lin: Linear, ev: EdgeVertex, rng: wp.uint32):
    """One edge sample of term (B) at ev.y: a point ω on an edge's arc from the mixture of
    `choose_arc` (density p(ω) per arc length), then
        W ℓ = β f / p(ω) · [L(ω - εN̂) - L(ω + εN̂)] · N̂·(ṗ - ẏ)/r
    with NEE's shares of the two side paths taken relative to their light points' flow.
    Returns (forward: W ℓ (RGB), reverse: the adjoint of y, rng)."""
    zero = wp.vec3(0.0)
    edges = es.edges
    e, phi, pdf_arc, rng = choose_arc(geo, edges, ev.view, es.cones, bopt.light_frac, rng)
    if e < 0:
        return zero, zero, rng
    a, b = edge_endpoints(geo, edges, e)
    w, nn, t, r = arc_point(a, b, ev.y, phi)
    f, pdf_c = scatter_value(bsdfs, media, ev, w)
    if not (f[0] + f[1] + f[2] > 0.0 and r > 0.0):
        return zero, zero, rng
    if es.slabs.count > 0:
        if behind_slab(geo, es.slabs, ev.y, a + t * (b - a), ev.face) == 1:
            return zero, zero, rng
    # the two side paths, at ω ∓ εN̂, with the MIS state of a BSDF/phase sample from y
    w_m = wp.normalize(w - bopt.eps * nn)
    w_p = wp.normalize(w + bopt.eps * nn)
    L_m, med_m, pdf_m, rng = side_radiance(geo, bsdfs, media, em, opt, ev, w_m, rng)
    L_p, med_p, pdf_p, rng = side_radiance(geo, bsdfs, media, em, opt, ev, w_p, rng)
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
def slab_sample(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options,
                bopt: BoundaryOptions, es: EdgeSet, lin: Linear, ev: EdgeVertex, rng: wp.uint32):
    """One edge sample of term (B) at ev.y seen through a slab (kernels/refraction.py):
        W ℓ = β f / p_len · [L(ω - εN̂) - L(ω + εN̂)] · (ṗ - ẏ)·(ω × ê) / det F.
    No NEE share: a light sample from y stops at the slab's smooth dielectric.
    Returns (forward: W ℓ (RGB), reverse: the adjoint of y, rng)."""
    zero = wp.vec3(0.0)
    view = ev.view
    view.use_hemi = 0              # f = 0 below the surface; the shift can lift an edge above it
    e, t, sv, pdf, rng = slab_point(geo, es, view, rng)
    if sv.ok == -1:
        wp.atomic_add(lin.stats, 0, 1)
    if e < 0 or sv.ok != 1 or pdf <= 0.0:
        return zero, zero, rng
    f, pdf_c = scatter_value(bsdfs, media, ev, sv.w)
    if not (f[0] + f[1] + f[2] > 0.0):
        return zero, zero, rng
    w_m = wp.normalize(sv.w - bopt.eps * sv.n_side)
    w_p = wp.normalize(sv.w + bopt.eps * sv.n_side)
    L_m, med_m, pdf_m, rng = side_radiance(geo, bsdfs, media, em, opt, ev, w_m, rng)
    L_p, med_p, pdf_p, rng = side_radiance(geo, bsdfs, media, em, opt, ev, w_p, rng)
    W = wp.cw_mul(wp.cw_mul(ev.beta, f), L_m - L_p) * (1.0 / (float(bopt.edge_samples) * pdf))
    if finite3(W) == 0:
        wp.atomic_add(lin.stats, 0, 1)
        return zero, zero, rng
    a, b = edge_endpoints(geo, es.edges, e)
    u = wp.cross(sv.w, wp.normalize(b - a)) / sv.det
    v0 = es.edges.v0[e]
    v1 = es.edges.v1[e]
    if bopt.mode == MODE_FORWARD:
        return W * wp.dot(edge_point_flow(lin.vel, v0, v1, t) - ev.y_dot, u), zero, rng
    s = wp.dot(ev.adj, W)
    edge_point_adjoint(lin.g_vertices, v0, v1, t, s * u)
    return zero, -s * u, rng


@wp.func
def vertex_edges(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options,
                 bopt: BoundaryOptions, es: EdgeSet, lin: Linear, ev: EdgeVertex, rng: wp.uint32):
    """Term (B) at the path vertex ev.y (docs/estimator.md §3.3), bopt.edge_samples samples,
    and as many again through the slabs (slab_sample) where the scene has any.

    Forward mode: returns Σ W ℓ (RGB) for the velocities lin.vel and ẏ = ev.y_dot.
    Reverse mode: adds s ∂ℓ/∂(edge, light vertices) to lin.g_vertices, s = ev.adj·W, and
    returns the adjoint of y. Returns (contribution, g_y, rng).
    """
    contrib = wp.vec3(0.0)
    g_y = wp.vec3(0.0)
    for m in range(bopt.edge_samples):
        c, g, rng = edge_sample(geo, bsdfs, media, em, opt, bopt, es, lin, ev, rng)
        contrib = contrib + c
        g_y = g_y + g
    if es.slabs.count > 0:
        for m in range(bopt.edge_samples):
            c, g, rng = slab_sample(geo, bsdfs, media, em, opt, bopt, es, lin, ev, rng)
            contrib = contrib + c
            g_y = g_y + g
    return contrib, g_y, rng
