"""Term (C) of docs/estimator.md: where a free flight's length moves.

Where a medium segment ends on a surface (x_D) whose triangle moves, or when the ray itself
moves: T σs Lins(x_D⁻) ∂D (`surface_end_term`), with Lins from a light sample plus one
phase-sampled side path, and D the live distance along the ray. The same at the
index-matched interfaces the free flight crossed: T [σs Lins(c⁻) - σs Lins(c⁺)] ∂D_c
(`crossing_terms`), so that moving fog boundaries, and rays from moving vertices or a moving
camera leaving or entering a fog box, are covered. Linear in the velocities like the other
boundary terms (kernels/linear.py); called per path vertex by kernels/boundary.py.
"""
import warp as wp

from .bsdf import BSDFs
from .constants import MEDIUM_HOMOGENEOUS
from .emitters import Emitters
from .geometry import Geometry, find_face, medium_after, ray_triangle
from .linear import MODE_FORWARD, BoundaryOptions, Linear, MovingVertex, Segment, face_moves, segment_hit_tangent
from .media import Media, albedo_at, mean3, sigma_t_at
from .walk import STUCK_CROSSINGS
from .phase import phase_eval, phase_sample
from .tangents import finite3, hit_adjoint
from .medium_nee import medium_nee, no_span
from .path_state import scattered_state
from .volpath import Options, primal_log, radiance


@wp.func
def lins_estimate(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options,
                  x: wp.vec3, wi_view: wp.vec3, medium: int, depth: int, rng: wp.uint32):
    """In-scattered radiance Lins(x, ·) = ∫ fp L: one light sample (MIS) plus one
    phase-sampled side path, exactly as `bounce` scatters at a medium vertex at `depth`."""
    ptype = media.phase_type[medium]
    g = media.g[medium]
    L, rng = medium_nee(geo, media, em, primal_log(), 0, x, wi_view, medium, no_span(), 0.0, rng)
    u = wp.vec2(wp.randf(rng), wp.randf(rng))
    wo = phase_sample(ptype, g, wi_view, u)
    pdf = phase_eval(ptype, g, wi_view, wo)
    Li, rng = radiance(geo, bsdfs, media, em, opt, scattered_state(x, wo, medium, depth, -1, pdf, rng))
    return L + Li, rng


@wp.func
def sigma_s_lins(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options,
                 x: wp.vec3, d: wp.vec3, medium: int, depth: int, rng: wp.uint32):
    """σs(x) Lins(x, -d) in `medium` (RGB), the integrand of term (C); returns (it, rng)."""
    Li, rng = lins_estimate(geo, bsdfs, media, em, opt, x, -d, medium, depth, rng)
    return wp.cw_mul(wp.cw_mul(albedo_at(media, medium, x), sigma_t_at(media, medium, x)), Li), rng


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
