"""Boundary term of the shadow volumes of point and spot lights in media (docs/shadows.md).

Along a free flight o + t d of a camera path, next-event estimation (NEE) toward a point or
spot light at p contributes to the line integral

    ∫ T(o, x_t) σs(x_t) F(x_t) dt,   F(x) = fp(-d, wl) I falloff / |x - p|² · T(x, p)

and F jumps where the ray crosses a shadow wedge (kernels/shadows.py): the plane
φ(x) = N·(x - p) = 0, N = (a - p) × (b - p), between the rays p→a and p→b, beyond the edge.
The crossing t* solves φ(o + t d) = 0, so ṫ* = -∂π φ / (N·d) with ∂π φ taken at
x* = o + t* d moving with ȯ + t* ḋ (phi_dot), and the derivative of the integral gains

    [f(t*⁻) - f(t*⁺)] ṫ* = T(o, x*) σs(x*) [F(x⁻) - F(x⁺)] · (-∂π φ) / |N·d|

with x∓ = x* ∓ δ N̂ (the sides φ < 0 and φ > 0). One sample picks a row (light, edge) of
the host's table with probability P_k and divides by it: every wedge a ray can cross has
P_k > 0, so the sum over the crossings is estimated without bias.
"""
import warp as wp

from .linear import MODE_FORWARD, Linear, MovingVertex, Segment
from .emitters import Emitters
from .geometry import Geometry
from .media import Media, albedo_at, exp3, sigma_t_at
from .walk import WALK_REACHED, walk
from .phase import phase_eval
from .shadows import Shadows, point_light_value, shadow_row, side_transmittance, wedge_adjoint, wedge_tangent
from .tangents import finite3
from .volpath import Options


@wp.func
def wedge_crossing(p: wp.vec3, a: wp.vec3, b: wp.vec3, o: wp.vec3, d: wp.vec3):
    """Where the line o + t d crosses the shadow wedge of edge (a, b) seen from p.

    t* = -N·(o - p) / (N·d) on the plane; x* - p = α (a - p) + β (b - p) with
    α = ((x* - p) × (b - p))·N / |N|², β = ((a - p) × (x* - p))·N / |N|², and the wedge is
    α, β ≥ 0, α + β ≥ 1. Returns (t*, N·d, 1), or (0, 0, 0) where the line misses it."""
    ap = a - p
    bp = b - p
    N = wp.cross(ap, bp)
    nd = wp.dot(N, d)
    nn = wp.dot(N, N)
    if nd == 0.0 or nn == 0.0:
        return 0.0, 0.0, 0
    t = -wp.dot(N, o - p) / nd
    r = o + t * d - p
    alpha = wp.dot(wp.cross(r, bp), N) / nn
    beta = wp.dot(wp.cross(ap, r), N) / nn
    if alpha >= 0.0 and beta >= 0.0 and alpha + beta >= 1.0:
        return t, nd, 1
    return 0.0, 0.0, 0


@wp.func
def medium_nee_jump(geo: Geometry, media: Media, em: Emitters, e: int, x: wp.vec3, wi_view: wp.vec3,
                    medium: int, n_hat: wp.vec3, eps: float, rng: wp.uint32):
    """F(x⁻) - F(x⁺) for NEE toward point or spot light e at the medium point x (seen from
    wi_view): F = fp(wi_view, wl) I falloff / r² · T(x±, p), x± = x ± δ n̂, δ = eps r.
    Only the transmittance is taken on both sides. Returns (jump RGB, rng)."""
    I, wl, r = point_light_value(em, e, x)
    if I[0] + I[1] + I[2] <= 0.0:
        return wp.vec3(0.0), rng
    fp = phase_eval(media.phase_type[medium], media.g[medium], wi_view, wl)
    T, rng = side_transmittance(geo, media, em.position[e], x, (eps * r) * n_hat, medium, -1, rng)
    return wp.cw_mul(I, T) * fp, rng


@wp.func
def shadow_segment(geo: Geometry, media: Media, em: Emitters, opt: Options, sh: Shadows, mode: int,
                   lin: Linear, seg: Segment, v: MovingVertex, rng: wp.uint32):
    """The shadow wedges crossed by seg's free flight (throughput seg.beta before it; v is
    its end, whose v.adj the reverse mode reads): `sh.samples` rows, each with its crossing.

    W = β T(o, x*) σs(x*) [F(x⁻) - F(x⁺)] / (|N·d| P_k), times -∂π φ at x*.
    Forward: returns Σ W (-∂π φ) for lin.vel, the lights' velocities and ẋ* = ȯ + t* ḋ.
    Reverse: adds to lin.g_vertices and sh.g_light, and returns the ray's adjoints.
    Returns (contribution RGB, g_o, g_d, rng)."""
    contrib = wp.vec3(0.0)
    g_o = wp.vec3(0.0)
    g_d = wp.vec3(0.0)
    if seg.depth + 1 >= opt.max_depth:           # NEE at a medium vertex of seg needs depth + 1 < max_depth
        return contrib, g_o, g_d, rng
    inv_m = 1.0 / float(sh.samples)
    for m in range(sh.samples):
        k = shadow_row(sh, wp.randf(rng))
        e = sh.light[k]
        t, nd, hit = wedge_crossing(em.position[e], geo.vertices[sh.v0[k]], geo.vertices[sh.v1[k]], seg.o, seg.d)
        if hit == 1 and t > 0.0:
            # the medium at x*, and T(o, x*) (nothing opaque before it)
            outcome, fo, to, med, logw, rng = walk(geo, media, seg.o, seg.d, seg.medium, seg.face, t, 0, rng)
            if outcome == WALK_REACHED and med >= 0:
                if media.sample_emitters[med] == 1:
                    x = seg.o + t * seg.d
                    N = wp.cross(geo.vertices[sh.v0[k]] - em.position[e], geo.vertices[sh.v1[k]] - em.position[e])
                    dF, rng = medium_nee_jump(geo, media, em, e, x, -seg.d, med, wp.normalize(N), sh.eps, rng)
                    T = exp3(logw)
                    S = wp.cw_mul(albedo_at(media, med, x), sigma_t_at(media, med, x))
                    W = wp.cw_mul(wp.cw_mul(seg.beta, T), wp.cw_mul(S, dF)) * (inv_m / (wp.abs(nd) * sh.pdf[k]))
                    if finite3(W) == 0:
                        wp.atomic_add(lin.stats, 0, 1)
                    elif mode == MODE_FORWARD:
                        contrib = contrib + W * wedge_tangent(geo, em, sh, lin.vel, k, x, seg.o_dot + t * seg.d_dot)
                    else:
                        g_x = wedge_adjoint(geo, em, sh, lin.g_vertices, k, x, wp.dot(v.adj, W))
                        g_o = g_o + g_x
                        g_d = g_d + t * g_x
    return contrib, g_o, g_d, rng
