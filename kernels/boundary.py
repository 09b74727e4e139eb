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
"""
import warp as wp

from .bsdf import BSDFs, bsdf_eval, bsdf_pdf
from .camera import Camera, camera_ray
from .constants import (BSDF_CONDUCTOR, BSDF_DIELECTRIC, BSDF_DIFFUSE, BSDF_NULL, BSDF_PHONG,
                        BSDF_ROUGHCONDUCTOR, MEDIUM_HOMOGENEOUS, PI)
from .edges import Edges, edge_candidate, subtended_angle
from .emitters import Emitters, area_emitter_pdf, environment_pdf
from .geometry import Geometry, face_normal, find_face, medium_after, ray_triangle, shading_normal
from .media import STUCK_CROSSINGS, WALK_REACHED, WALK_SURFACE, Media, albedo_at, mean3, sigma_t_at, walk
from .phase import phase_eval, phase_sample
from .sampling import coordinate_system, power_heuristic, to_local
from .tangents import (camera_ray_adjoint, camera_ray_tangent, finite3, hit_adjoint, hit_tangent, light_flow,
                       light_flow_adjoint, project_adjoint, project_tangent)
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


# ----------------------------------------------------------------------------- edge choice
@wp.func
def edge_weight(geo: Geometry, edges: Edges, e: int, y: wp.vec3, y_face: int,
                include_static: int, use_hemi: int, hemi_n: wp.vec3) -> float:
    """Selection weight of edge e from y: the angle it subtends, 0 if it cannot contribute
    (static while nothing else moves, not a candidate, below a one-sided surface, or an edge
    of y's own face, whose arc lies in that face's plane)."""
    if include_static == 0 and edges.moves[e] == 0:
        return 0.0
    if y_face >= 0 and (edges.f0[e] == y_face or edges.f1[e] == y_face):
        return 0.0
    if edge_candidate(geo, edges, e, y) == 0:
        return 0.0
    a = geo.vertices[edges.v0[e]]
    b = geo.vertices[edges.v1[e]]
    if use_hemi == 1:
        if wp.dot(a - y, hemi_n) <= 0.0 and wp.dot(b - y, hemi_n) <= 0.0:
            return 0.0
    return subtended_angle(a, b, y)


@wp.func
def arc_frame(a: wp.vec3, b: wp.vec3, y: wp.vec3):
    """The arc of edge (a, b) on the unit sphere around y: directions cos φ â + sin φ ĉ,
    φ in [0, Θ]. Returns (â, ĉ, Θ, N̂ = unit normal of the plane (y, a, b))."""
    da = wp.normalize(a - y)
    db = wp.normalize(b - y)
    n = wp.normalize(wp.cross(a - y, b - y))
    theta = wp.atan2(wp.length(wp.cross(da, db)), wp.dot(da, db))
    c = wp.normalize(wp.cross(n, da))          # in the plane, perpendicular to â, toward b̂
    return da, c, theta, n


@wp.func
def cone_interval(da: wp.vec3, c: wp.vec3, theta: float, y: wp.vec3, center: wp.vec3,
                  radius: float):
    """The part [lo, hi] of the arc's φ-range [0, Θ] inside the cone from y around the
    sphere (center, radius) (lo >= hi: empty). The whole arc if y is inside the sphere."""
    v = center - y
    dist = wp.length(v)
    if radius <= 0.0:
        return 0.0, 0.0
    if dist <= radius * 1.0001:
        return 0.0, theta
    cl = v / dist
    s = radius / dist
    cos_t = wp.sqrt(1.0 - s * s)
    A = wp.dot(da, cl)
    B = wp.dot(c, cl)
    R = wp.sqrt(A * A + B * B)
    if R <= cos_t:
        return 0.0, 0.0
    delta = wp.acos(wp.min(cos_t / R, 1.0))
    phi0 = wp.atan2(B, A)
    lo = float(0.0)
    hi = float(0.0)
    for k in range(3):
        shift = float(k - 1) * 2.0 * PI
        l = wp.max(phi0 - delta + shift, 0.0)
        h = wp.min(phi0 + delta + shift, theta)
        if h > l:
            lo = l
            hi = h
    return lo, hi


@wp.func
def edge_light_length(geo: Geometry, edges: Edges, e: int, y: wp.vec3,
                      em_center: wp.array(dtype=wp.vec3), em_radius: wp.array(dtype=float),
                      phi: float):
    """(Σ over emitters of the length of edge e's arc inside the emitter's cone,
    the number of those cones that hold φ)."""
    a = geo.vertices[edges.v0[e]]
    b = geo.vertices[edges.v1[e]]
    da, c, theta, n = arc_frame(a, b, y)
    total = float(0.0)
    hits = int(0)
    for L in range(em_center.shape[0]):
        lo, hi = cone_interval(da, c, theta, y, em_center[L], em_radius[L])
        if hi > lo:
            total = total + (hi - lo)
            if phi >= lo and phi <= hi:
                hits = hits + 1
    return total, hits


@wp.func
def choose_edge(geo: Geometry, edges: Edges, y: wp.vec3, y_face: int, include_static: int,
                use_hemi: int, hemi_n: wp.vec3, total: float, u: float) -> int:
    """The edge whose cumulative weight first exceeds u·total (-1 if none)."""
    target = u * total
    acc = float(0.0)
    chosen = int(-1)
    last = int(-1)
    for e in range(edges.count):
        if chosen < 0:
            w = edge_weight(geo, edges, e, y, y_face, include_static, use_hemi, hemi_n)
            if w > 0.0:
                last = e
                acc = acc + w
                if acc > target:
                    chosen = e
    if chosen < 0:
        chosen = last
    return chosen


@wp.func
def choose_light_arc(geo: Geometry, edges: Edges, y: wp.vec3, y_face: int, include_static: int,
                     use_hemi: int, hemi_n: wp.vec3, em_center: wp.array(dtype=wp.vec3),
                     em_radius: wp.array(dtype=float), total: float, u: float, u2: float):
    """An (edge, φ) with density 1/total over the arcs' parts inside the emitters' cones."""
    target = u * total
    acc = float(0.0)
    chosen = int(-1)
    phi = float(0.0)
    for e in range(edges.count):
        if chosen < 0:
            if edge_weight(geo, edges, e, y, y_face, include_static, use_hemi, hemi_n) > 0.0:
                a = geo.vertices[edges.v0[e]]
                b = geo.vertices[edges.v1[e]]
                da, c, theta, n = arc_frame(a, b, y)
                for L in range(em_center.shape[0]):
                    if chosen < 0:
                        lo, hi = cone_interval(da, c, theta, y, em_center[L], em_radius[L])
                        if hi > lo:
                            acc = acc + (hi - lo)
                            if acc > target:
                                chosen = e
                                phi = lo + u2 * (hi - lo)
    return chosen, phi


@wp.func
def arc_point(a: wp.vec3, b: wp.vec3, y: wp.vec3, phi: float):
    """The direction at angle φ along the arc of edge (a, b) seen from y, and the edge point
    there. Returns (ω, N̂ (unit normal of the plane y, a, b), t (p = a + t (b - a)), r = |p - y|)."""
    da, c, theta, n = arc_frame(a, b, y)
    w = wp.cos(phi) * da + wp.sin(phi) * c
    e = b - a
    den = wp.dot(wp.cross(e, w), n)
    t = -wp.dot(wp.cross(a - y, w), n) / den
    t = wp.clamp(t, 0.0, 1.0)
    p = a + t * e
    r = wp.length(p - y)
    return w, n, t, r


# ----------------------------------------------------------------------------- side paths
@wp.func
def nee_share(geo: Geometry, media: Media, em: Emitters, y: wp.vec3, w: wp.vec3, medium: int,
              o_face: int, pdf_scatter: float, rng: wp.uint32):
    """What next-event estimation at y adds for direction w: w_NEE · Le · T of the first
    non-null surface along w if it is an emitter facing y (or of the environment).

    Returns (value RGB, light face or -1, light point, distance to it, barycentrics b1, b2,
    rng)."""
    outcome, face, t, m, logw, rng = walk(geo, media, y, w, medium, o_face, 1.0e30, 0, rng)
    value = wp.vec3(0.0)
    lface = int(-1)
    xl = y
    rl = float(0.0)
    b1 = float(0.0)
    b2 = float(0.0)
    T = wp.vec3(wp.exp(logw[0]), wp.exp(logw[1]), wp.exp(logw[2]))
    if outcome == WALK_REACHED:
        if em.env >= 0:
            value = wp.cw_mul(T, em.radiance[em.env]) * power_heuristic(environment_pdf(em), pdf_scatter)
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
                value = wp.cw_mul(T, em.radiance[e]) * power_heuristic(pdf_l, pdf_scatter)
                lface = face
                xl = x
                rl = th
                b1 = c1
                b2 = c2
    return value, lface, xl, rl, b1, b2, rng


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
def scatter_value(geo: Geometry, bsdfs: BSDFs, media: Media, kind: int, face: int, b: int,
                  frame: wp.mat33, wi_view: wp.vec3, wi_loc: wp.vec3, medium: int, w: wp.vec3):
    """(fs|cos| or fp (RGB), pdf of sampling w) of scattering from wi_view into w at y."""
    if kind == VERTEX_SURFACE:
        wl = to_local(frame, w)
        return bsdf_eval(bsdfs, b, wi_loc, wl), bsdf_pdf(bsdfs, b, wi_loc, wl)
    fp = phase_eval(media.phase_type[medium], media.g[medium], wi_view, w)
    return wp.vec3(fp), fp


@wp.func
def vertex_edges(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, edges: Edges,
                 opt: Options, bopt: BoundaryOptions, vel: wp.array(dtype=wp.vec3),
                 g_vertices: wp.array(dtype=wp.vec3), adj: wp.vec3,
                 kind: int, y: wp.vec3, wi_view: wp.vec3, n_s: wp.vec3, beta: wp.vec3,
                 medium: int, face: int, depth: int, y_dot: wp.vec3, include_static: int,
                 em_center: wp.array(dtype=wp.vec3), em_radius: wp.array(dtype=float),
                 stats: wp.array(dtype=int), rng: wp.uint32):
    """Term (B) at the path vertex y (docs/estimator.md §3.3), `edge_samples` edge samples.

    Forward mode: returns Σ W ℓ (RGB) for the velocities `vel` and ẏ = y_dot.
    Reverse mode: adds s ∂ℓ/∂(edge, light vertices) to g_vertices, s = adj·W, and returns
    the adjoint of y in the first component's place: (vec3 0, g_y).
    Returns (contribution, g_y, rng).
    """
    contrib = wp.vec3(0.0)
    g_y = wp.vec3(0.0)
    b = int(0)
    use_hemi = int(0)
    hemi_n = wp.vec3(0.0)
    frame = wp.identity(n=3, dtype=float)
    wi_loc = wi_view
    o_face = int(-1)
    nee = int(0)
    if kind == VERTEX_SURFACE:
        b = geo.shape_bsdf[geo.tri_shape[face]]
        bt = bsdfs.type[b]
        if bt == BSDF_CONDUCTOR or bt == BSDF_DIELECTRIC or bt == BSDF_NULL:
            return contrib, g_y, rng              # delta lobes: no spherical boundary
        frame = coordinate_system(n_s)
        wi_loc = to_local(frame, wi_view)
        n_g = face_normal(geo, face)
        if (bt == BSDF_DIFFUSE or bt == BSDF_ROUGHCONDUCTOR or bt == BSDF_PHONG) and bsdfs.twosided[b] == 0:
            use_hemi = 1
            hemi_n = n_g * wp.where(wp.dot(wi_view, n_g) > 0.0, 1.0, -1.0)
        o_face = face
        if depth + 1 < opt.max_depth:
            nee = 1
    else:
        if depth + 1 < opt.max_depth and media.sample_emitters[medium] == 1:
            nee = 1
    total = float(0.0)
    for e in range(edges.count):
        total = total + edge_weight(geo, edges, e, y, o_face, include_static, use_hemi, hemi_n)
    if total <= 0.0:
        return contrib, g_y, rng
    total_l = float(0.0)
    if bopt.light_frac > 0.0:
        for e in range(edges.count):
            if edge_weight(geo, edges, e, y, o_face, include_static, use_hemi, hemi_n) > 0.0:
                tl, hl = edge_light_length(geo, edges, e, y, em_center, em_radius, -1.0)
                total_l = total_l + tl
    alpha = wp.where(total_l > 0.0, bopt.light_frac, 0.0)
    inv_m = 1.0 / float(bopt.edge_samples)
    for m in range(bopt.edge_samples):
        u_s = wp.randf(rng)
        u_e = wp.randf(rng)
        u_p = wp.randf(rng)
        e = int(-1)
        phi = float(0.0)
        if u_s < alpha:
            e, phi = choose_light_arc(geo, edges, y, o_face, include_static, use_hemi, hemi_n,
                                      em_center, em_radius, total_l, u_e, u_p)
        else:
            e = choose_edge(geo, edges, y, o_face, include_static, use_hemi, hemi_n, total, u_e)
        if e < 0:
            continue
        ia = edges.v0[e]
        ib = edges.v1[e]
        a = geo.vertices[ia]
        bb = geo.vertices[ib]
        if u_s >= alpha:
            phi = u_p * subtended_angle(a, bb, y)
        # mixture density of φ on edge e (arc-length measure): uniform over all arcs, or over
        # the parts inside the emitters' cones
        pdf_arc = (1.0 - alpha) / total
        if alpha > 0.0:
            tl, hits = edge_light_length(geo, edges, e, y, em_center, em_radius, phi)
            pdf_arc = pdf_arc + alpha * float(hits) / total_l
        w, nn, t, r = arc_point(a, bb, y, phi)
        f, pdf_c = scatter_value(geo, bsdfs, media, kind, face, b, frame, wi_view, wi_loc, medium, w)
        if f[0] + f[1] + f[2] > 0.0 and r > 0.0:
            w_m = wp.normalize(w - bopt.eps * nn)
            w_p = wp.normalize(w + bopt.eps * nn)
            f_m, pdf_m = scatter_value(geo, bsdfs, media, kind, face, b, frame, wi_view, wi_loc, medium, w_m)
            f_p, pdf_p = scatter_value(geo, bsdfs, media, kind, face, b, frame, wi_view, wi_loc, medium, w_p)
            med_m = medium
            med_p = medium
            if kind == VERTEX_SURFACE:
                med_m = medium_after(geo, face, w_m, medium)
                med_p = medium_after(geo, face, w_p, medium)
            L_m, rng = radiance(geo, bsdfs, media, em, opt, y, w_m, med_m, depth + 1, o_face, 0, y, pdf_m, rng)
            L_p, rng = radiance(geo, bsdfs, media, em, opt, y, w_p, med_p, depth + 1, o_face, 0, y, pdf_p, rng)
            base = wp.cw_mul(beta, f) * (inv_m / pdf_arc)
            W = wp.cw_mul(base, L_m - L_p)
            D_m = wp.vec3(0.0)
            D_p = wp.vec3(0.0)
            lf_m = int(-1)
            lf_p = int(-1)
            xl_m = y
            xl_p = y
            rl_m = float(1.0)
            rl_p = float(1.0)
            c1m = float(0.0)
            c2m = float(0.0)
            c1p = float(0.0)
            c2p = float(0.0)
            if nee == 1:
                D_m, lf_m, xl_m, rl_m, c1m, c2m, rng = nee_share(geo, media, em, y, w_m, med_m, o_face, pdf_m, rng)
                D_p, lf_p, xl_p, rl_p, c1p, c2p, rng = nee_share(geo, media, em, y, w_p, med_p, o_face, pdf_p, rng)
                # an emitter's own outline is no boundary for its own (attached) light samples
                if lf_m >= 0 and geo.tri_shape[lf_m] == edges.shape[e]:
                    D_m = wp.vec3(0.0)
                if lf_p >= 0 and geo.tri_shape[lf_p] == edges.shape[e]:
                    D_p = wp.vec3(0.0)
            WDm = wp.cw_mul(base, D_m)
            WDp = wp.cw_mul(base, D_p)
            W_edge = W + WDm - WDp                     # weight of N̂·(ṗ - ẏ)/r
            ok = finite3(W_edge) * finite3(WDm) * finite3(WDp)
            if ok == 0:
                wp.atomic_add(stats, 0, 1)
            else:
                if bopt.mode == MODE_FORWARD:
                    p_dot = (1.0 - t) * vel[ia] + t * vel[ib]
                    contrib = contrib + W_edge * (wp.dot(nn, p_dot - y_dot) / r)
                    if lf_m >= 0:
                        contrib = contrib - WDm * (wp.dot(nn, light_flow(geo, vel, lf_m, c1m, c2m) - y_dot) / rl_m)
                    if lf_p >= 0:
                        contrib = contrib + WDp * (wp.dot(nn, light_flow(geo, vel, lf_p, c1p, c2p) - y_dot) / rl_p)
                else:
                    s = wp.dot(adj, W_edge) / r
                    wp.atomic_add(g_vertices, ia, (s * (1.0 - t)) * nn)
                    wp.atomic_add(g_vertices, ib, (s * t) * nn)
                    g_y = g_y - s * nn
                    if lf_m >= 0:
                        sm = wp.dot(adj, WDm) / rl_m
                        light_flow_adjoint(geo, g_vertices, lf_m, c1m, c2m, -sm * nn)
                        g_y = g_y + sm * nn
                    if lf_p >= 0:
                        sp = wp.dot(adj, WDp) / rl_p
                        light_flow_adjoint(geo, g_vertices, lf_p, c1p, c2p, sp * nn)
                        g_y = g_y - sp * nn
    return contrib, g_y, rng


@wp.func
def crossing_terms(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options,
                   bopt: BoundaryOptions, vel: wp.array(dtype=wp.vec3),
                   vertex_moves: wp.array(dtype=int), g_vertices: wp.array(dtype=wp.vec3),
                   adj: wp.vec3, o: wp.vec3, d: wp.vec3, o_face: int, medium: int, t_end: float,
                   beta_pre: wp.vec3, depth: int, o_dot: wp.vec3, d_dot: wp.vec3, ray_moves: int,
                   rng: wp.uint32):
    """Term (C) where the free flight from o along d crossed index-matched interfaces before
    its event at t_end: T(o, c) [σs Lins](c⁻) - [σs Lins](c⁺) times the velocity of the
    crossing distance, at each crossing c whose face moves or when the ray moves.

    beta_pre: the throughput before the free flight; T/p of the passed segments is applied
    here (homogeneous: closed form; heterogeneous, grey: 1 in the primal).
    Returns (forward contribution, adjoints (g_o, g_d) of the ray in reverse mode, rng).
    """
    contrib = wp.vec3(0.0)
    g_o = wp.vec3(0.0)
    g_d = wp.vec3(0.0)
    w = beta_pre
    t_cur = float(0.0)
    skip = o_face
    m = medium
    n_cross = int(0)
    searching = int(1)
    while searching == 1:
        face, t_hit = find_face(geo, o, d, t_cur, t_end, skip)
        if face < 0:
            searching = 0
        elif geo.shape_null[geo.tri_shape[face]] == 0:
            searching = 0                            # the surface event itself
        else:
            if m >= 0:
                if media.type[m] == MEDIUM_HOMOGENEOUS:
                    sig = sigma_t_at(media, m, o)
                    T = wp.vec3(wp.exp(-sig[0] * (t_hit - t_cur)), wp.exp(-sig[1] * (t_hit - t_cur)),
                                wp.exp(-sig[2] * (t_hit - t_cur)))
                    w = wp.cw_mul(w, T) / wp.max(mean3(T), 1.0e-30)
            m2 = medium_after(geo, face, d, m)
            ia = geo.indices[3 * face + 0]
            ib = geo.indices[3 * face + 1]
            ic = geo.indices[3 * face + 2]
            moves = ray_moves + vertex_moves[ia] + vertex_moves[ib] + vertex_moves[ic]
            if m2 != m and moves > 0 and depth + 1 < opt.max_depth:
                a = geo.vertices[ia]
                b = geo.vertices[ib]
                c = geo.vertices[ic]
                tl, b1, b2 = ray_triangle(o, d, a, b, c)
                x = o + tl * d
                dx = bopt.offset * (geo.scene_scale + tl)
                J = wp.vec3(0.0)
                if m >= 0:
                    Li, rng = lins_estimate(geo, bsdfs, media, em, opt, x - dx * d, -d, m, depth + 1, rng)
                    J = J + wp.cw_mul(wp.cw_mul(albedo_at(media, m, x - dx * d), sigma_t_at(media, m, x - dx * d)), Li)
                if m2 >= 0:
                    Lo, rng = lins_estimate(geo, bsdfs, media, em, opt, x + dx * d, -d, m2, depth + 1, rng)
                    J = J - wp.cw_mul(wp.cw_mul(albedo_at(media, m2, x + dx * d), sigma_t_at(media, m2, x + dx * d)), Lo)
                W = wp.cw_mul(w, J)
                if finite3(W) == 1:
                    if bopt.mode == MODE_FORWARD:
                        t_dot, x_dot = hit_tangent(o, d, a, b, c, tl, o_dot, d_dot, vel[ia], vel[ib], vel[ic])
                        contrib = contrib + W * t_dot
                    else:
                        go, gd = hit_adjoint(geo, g_vertices, face, o, d, tl, wp.vec3(0.0), wp.dot(adj, W))
                        g_o = g_o + go
                        g_d = g_d + gd
            m = m2
            t_cur = t_hit
            skip = face
            n_cross = n_cross + 1
            if n_cross > STUCK_CROSSINGS:
                searching = 0
    return contrib, g_o, g_d, rng


# ----------------------------------------------------------------------------- kernels
@wp.kernel(enable_backward=False)
def boundary_path_kernel(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, cam: Camera,
                         opt: Options, bopt: BoundaryOptions, edges: Edges,
                         vertex_moves: wp.array(dtype=int),
                         em_center: wp.array(dtype=wp.vec3), em_radius: wp.array(dtype=float),
                         vel: wp.array(dtype=wp.vec3), cam_vel: wp.array(dtype=wp.vec3),
                         adj_image: wp.array(dtype=wp.vec3),
                         s_o: wp.array(dtype=wp.vec3), s_d: wp.array(dtype=wp.vec3),
                         s_t: wp.array(dtype=float), s_face: wp.array(dtype=int),
                         s_gy: wp.array(dtype=wp.vec3), s_gt: wp.array(dtype=float),
                         s_go: wp.array(dtype=wp.vec3), s_gd: wp.array(dtype=wp.vec3),
                         out_image: wp.array(dtype=wp.vec3),
                         g_vertices: wp.array(dtype=wp.vec3), g_frame: wp.array(dtype=wp.vec3),
                         stats: wp.array(dtype=int)):
    """Terms (B) at path vertices and (C), `bopt.spp` camera paths per pixel.

    One thread per pixel from bopt.pixel_begin on. Forward: out_image (pixels of this
    launch,) gets ∂I/∂π·direction. Reverse: adj_image (same pixels) are the pixel adjoints;
    g_vertices (V,) and g_frame (4,) get ∂loss/∂(world vertices, camera frame).
    s_*: per-thread scratch, bopt.max_vertices entries a thread (reverse mode). Forward
    mode carries tangents and follows paths of any depth.
    """
    tid = wp.tid()
    pixel = bopt.pixel_begin + tid
    acc = wp.vec3(0.0)
    adj = adj_image[tid] / float(bopt.spp)
    base = tid * bopt.max_vertices
    for s in range(bopt.spp):
        rng = wp.rand_init(int(wp.rand_init(bopt.seed, pixel)), s)
        fx = float(pixel % cam.width) + wp.randf(rng)
        fy = float(pixel / cam.width) + wp.randf(rng)
        o, d = camera_ray(cam, fx, fy)
        x_dot = wp.vec3(0.0)
        d_dot = wp.vec3(0.0)
        if bopt.mode == MODE_FORWARD and bopt.cam_moves == 1:
            x_dot, d_dot = camera_ray_tangent(cam, cam_vel, fx, fy)
        beta = wp.vec3(1.0)
        L = wp.vec3(0.0)
        medium = cam.medium
        depth = int(0)
        alive = int(1)
        last_pos = o
        last_pdf = float(0.0)
        count_direct = int(1)
        o_face = int(-1)
        moving = bopt.cam_moves
        n_v = int(0)
        while alive == 1 and (bopt.mode == MODE_FORWARD or n_v < bopt.max_vertices):
            o_prev = o
            d_prev = d
            med_prev = medium
            depth_prev = depth
            face_prev = o_face
            beta_prev = beta
            moving_prev = moving
            (o, d, beta, L, medium, depth, alive, last_pos, last_pdf, count_direct, o_face, rng,
             v_kind, v_pos, v_beta, v_medium, v_face, v_depth) = bounce(
                geo, bsdfs, media, em, opt,
                o, d, beta, L, medium, depth, alive, last_pos, last_pdf, count_direct, o_face, rng)
            if v_kind == VERTEX_NONE:
                alive = 0
            else:
                # throughput before the free flight (bounce plays Russian roulette first)
                beta_pre = beta_prev
                if depth_prev > opt.rr_depth:
                    beta_pre = beta_prev / wp.min(wp.max(wp.max(beta_prev[0], beta_prev[1]), beta_prev[2]), 0.95)
                k = base + n_v
                rng_b = wp.rand_init(int(wp.rand_init(int(wp.rand_init(bopt.seed + VERTEX_EDGE_SEED, pixel)), s)), n_v)
                # ---------------- the vertex as a function of the parameters
                y = v_pos
                t = float(1.0e30)
                t_dot = float(0.0)
                y_dot = wp.vec3(0.0)
                n_s = wp.vec3(0.0, 0.0, 1.0)
                if v_kind == VERTEX_SURFACE:
                    ia = geo.indices[3 * v_face + 0]
                    ib = geo.indices[3 * v_face + 1]
                    ic = geo.indices[3 * v_face + 2]
                    t, b1, b2 = ray_triangle(o_prev, d_prev, geo.vertices[ia], geo.vertices[ib], geo.vertices[ic])
                    n_s = shading_normal(geo, v_face, b1, b2)
                    if vertex_moves[ia] + vertex_moves[ib] + vertex_moves[ic] > 0:
                        moving = 1
                    if bopt.mode == MODE_FORWARD and moving == 1:
                        t_dot, y_dot = hit_tangent(o_prev, d_prev, geo.vertices[ia], geo.vertices[ib],
                                                   geo.vertices[ic], t, x_dot, d_dot,
                                                   vel[ia], vel[ib], vel[ic])
                elif v_kind == VERTEX_MEDIUM:
                    t = wp.dot(v_pos - o_prev, d_prev)
                    y_dot = x_dot + t * d_dot
                g_y = wp.vec3(0.0)
                g_t = float(0.0)
                g_o = wp.vec3(0.0)
                g_d = wp.vec3(0.0)
                # ---------------- term (C) at interfaces the free flight crossed
                if bopt.do_c == 1:
                    cc, g_o, g_d, rng_b = crossing_terms(geo, bsdfs, media, em, opt, bopt, vel, vertex_moves,
                                                         g_vertices, adj, o_prev, d_prev, face_prev, med_prev,
                                                         t, beta_pre, depth_prev, x_dot, d_dot, moving_prev,
                                                         rng_b)
                    acc = acc + cc
                # ---------------- term (C): the moving end of the medium segment at a surface
                if (bopt.do_c == 1 and v_kind == VERTEX_SURFACE and v_medium >= 0 and moving == 1
                        and v_depth + 1 < opt.max_depth):
                    xc = y - (bopt.offset * (geo.scene_scale + t)) * d_prev
                    Lins, rng_b = lins_estimate(geo, bsdfs, media, em, opt, xc, -d_prev, v_medium,
                                                v_depth + 1, rng_b)
                    sig_s = wp.cw_mul(albedo_at(media, v_medium, xc), sigma_t_at(media, v_medium, xc))
                    Wc = wp.cw_mul(wp.cw_mul(v_beta, sig_s), Lins)
                    if finite3(Wc) == 0:
                        wp.atomic_add(stats, 0, 1)
                    elif bopt.mode == MODE_FORWARD:
                        acc = acc + Wc * t_dot
                    else:
                        g_t = wp.dot(adj, Wc)
                # ---------------- term (B): edges seen from the vertex
                kind_bit = wp.where(v_kind == VERTEX_SURFACE, 1, wp.where(v_kind == VERTEX_MEDIUM, 2, 0))
                if (bopt.do_vertex_edges & kind_bit) != 0 and v_depth + 1 < opt.max_depth:
                    include_static = wp.where(moving == 1 or bopt.emitters_move == 1, 1, 0)
                    c, gy, rng_b = vertex_edges(geo, bsdfs, media, em, edges, opt, bopt, vel,
                                                g_vertices, adj, v_kind, y, -d_prev, n_s, v_beta,
                                                v_medium, v_face, v_depth, y_dot, include_static,
                                                em_center, em_radius, stats, rng_b)
                    acc = acc + c
                    g_y = g_y + gy
                if bopt.mode == MODE_REVERSE:
                    s_o[k] = o_prev
                    s_d[k] = d_prev
                    s_t[k] = t
                    s_face[k] = wp.where(v_kind == VERTEX_SURFACE, v_face, wp.where(v_kind == VERTEX_MEDIUM, -1, -2))
                    s_gy[k] = g_y
                    s_gt[k] = g_t
                    s_go[k] = g_o
                    s_gd[k] = g_d
                # the next ray starts at y in a direction held fixed (sampling is detached)
                x_dot = y_dot
                d_dot = wp.vec3(0.0)
                n_v = n_v + 1
                if v_kind == VERTEX_ESCAPED:
                    alive = 0
        if alive == 1:                 # the scratch was full: the host runs this launch again
            wp.atomic_add(stats, 1, 1)
        # ---------------- reverse: carry the vertices' adjoints back to the camera
        if bopt.mode == MODE_REVERSE and n_v > 0:
            g = wp.vec3(0.0)
            g_d0 = wp.vec3(0.0)
            for j in range(n_v):
                k = base + n_v - 1 - j
                g_x = g + s_gy[k]
                g_o = wp.vec3(0.0)
                g_d = wp.vec3(0.0)
                if s_face[k] >= 0:
                    g_o, g_d = hit_adjoint(geo, g_vertices, s_face[k], s_o[k], s_d[k], s_t[k], g_x, s_gt[k])
                elif s_face[k] == -1:
                    g_o = g_x
                    g_d = s_t[k] * g_x
                g_o = g_o + s_go[k]
                g_d = g_d + s_gd[k]
                g = g_o
                g_d0 = g_d            # kept from the first segment (the camera ray) only
            camera_ray_adjoint(cam, g_frame, fx, fy, g, g_d0)
    if bopt.mode == MODE_FORWARD:
        out_image[tid] = acc / float(bopt.spp)


@wp.kernel(enable_backward=False)
def camera_edge_kernel(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, cam: Camera,
                       opt: Options, bopt: BoundaryOptions,
                       e_v0: wp.array(dtype=int), e_v1: wp.array(dtype=int),
                       q0: wp.array(dtype=wp.vec2), q1: wp.array(dtype=wp.vec2),
                       cdf: wp.array(dtype=float), total_length: float,
                       vel: wp.array(dtype=wp.vec3), cam_vel: wp.array(dtype=wp.vec3),
                       adj_image: wp.array(dtype=wp.vec3),
                       out_image: wp.array(dtype=wp.vec3),
                       g_vertices: wp.array(dtype=wp.vec3), g_frame: wp.array(dtype=wp.vec3),
                       stats: wp.array(dtype=int)):
    """Term (B) at the camera: one thread per edge sample from bopt.sample_begin on.

    e_v0/e_v1, q0/q1: the candidate edges' world endpoints and their clipped film segments;
    cdf: inclusive CDF over their film lengths (total_length pixels in all). Forward:
    out_image (all pixels) += the sample's ∂I/∂π·direction; reverse: adj_image (all pixels).
    """
    i = bopt.sample_begin + wp.tid()
    rng = wp.rand_init(int(wp.rand_init(bopt.seed + CAMERA_EDGE_SEED, 0)), i)
    u = wp.randf(rng)
    lo = int(0)
    hi = cdf.shape[0] - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if cdf[mid] < u:
            lo = mid + 1
        else:
            hi = mid
    e = lo
    qa = q0[e]
    qb = q1[e]
    q = qa + wp.randf(rng) * (qb - qa)
    seg = qb - qa
    nimg = wp.normalize(wp.vec2(-seg[1], seg[0]))
    px = int(wp.floor(q[0]))
    py = int(wp.floor(q[1]))
    if px < 0 or py < 0 or px >= cam.width or py >= cam.height:
        return
    pixel = py * cam.width + px
    qm = q - bopt.eps_px * nimg
    qp = q + bopt.eps_px * nimg
    om, dm = camera_ray(cam, qm[0], qm[1])
    op, dp = camera_ray(cam, qp[0], qp[1])
    Lm, rng = radiance(geo, bsdfs, media, em, opt, om, dm, cam.medium, 0, -1, 1, om, 0.0, rng)
    Lp, rng = radiance(geo, bsdfs, media, em, opt, op, dp, cam.medium, 0, -1, 1, op, 0.0, rng)
    W = (Lm - Lp) * (total_length / float(bopt.n_camera))
    if finite3(W) == 0:
        wp.atomic_add(stats, 0, 1)
        return
    # the edge point on the camera ray through q
    ia = e_v0[e]
    ib = e_v1[e]
    a = geo.vertices[ia]
    b = geo.vertices[ib]
    oc = cam.frame[0]
    oq, w = camera_ray(cam, q[0], q[1])
    n = wp.cross(a - oc, b - oc)
    den = wp.dot(wp.cross(b - a, w), n)
    if den == 0.0:
        return
    t = wp.clamp(-wp.dot(wp.cross(a - oc, w), n) / den, 0.0, 1.0)
    p = a + t * (b - a)
    if bopt.mode == MODE_FORWARD:
        p_dot = (1.0 - t) * vel[ia] + t * vel[ib]
        v = project_tangent(cam, cam_vel, p, p_dot)
        wp.atomic_add(out_image, pixel, W * wp.dot(nimg, v))
    else:
        s = wp.dot(adj_image[pixel], W)
        g_p = project_adjoint(cam, g_frame, p, s * nimg)
        wp.atomic_add(g_vertices, ia, (1.0 - t) * g_p)
        wp.atomic_add(g_vertices, ib, t * g_p)
