"""Next-event estimation in media: transmittance to a light, the light sample at a free-flight
collision, and equiangular sampling of the distance toward a light (docs/equiangular.md).

A free flight from o along d gathers direct light in a medium at the distance t where it
collides. In the first segment [t_a, t_b] of the flight that lies in a medium (its
`FlightSpan`, found by the walk: up to the next surface or interface, after vacuum only),
a homogeneous medium samples it with p_ff(t) = mean_c σt_c exp(-σt_c (t - t_a)). Where the
light is close to the ray and the medium thin, few collisions land where the light is bright.
Equiangular sampling (Kulla & Fajardo 2012) picks a light point y first and then a distance
in the span, with a pdf proportional to 1 / |x(t) - y|²:

    t = Δ + D tan(θa + u (θb - θa)),   p_ea(t) = D / ((θb - θa) (D² + (t - Δ)²))

with Δ = (y - o)·d the foot of the perpendicular from y, D its distance from the ray, and
θa, θb the angles of t_a and t_b seen from y. Both estimate the direct part of the
in-scattered light ∫ T σs Lnee(x(t)) dt over the span; they are combined by the power
heuristic over the distance, given the light point (which both draw from the same
distribution): w_ea = p_ea² / (p_ea² + p_ff²), w_ff = 1 - w_ea (`distance_mis`). The
light-or-phase MIS inside Lnee is untouched, so phase-sampled hits of emitters keep their
weights. Environment lights have no point to aim at: for their samples w_ff = 1 and the
equiangular sample adds nothing.

Differentiation: t, the pdfs and the distance weights are detached, and the point
x = o + t d is live: the weight is f(π) / p, term (A) in the same coordinate as the free
flight's own collisions (docs/estimator.md §3.1).
"""
import warp as wp

from .autodiff import detach_v
from .constants import EMITTER_CONSTANT
from .emitters import Emitters, light_from, sample_light_point
from .geometry import Geometry
from .media import Media, albedo_at, exp3, sigma_t_at
from .phase import phase_eval
from .sampling import power_heuristic
from .walk import WALK_REACHED, FlightSpan, WalkLog, boundary_log_weight, flight_pdf, logged_walk, no_span


@wp.func
def equiangular_angles(span: FlightSpan, o: wp.vec3, d: wp.vec3, y: wp.vec3):
    """(Δ, D, θa, θb) of the light point y seen along the span of the ray o + t d (all
    detached; module docstring)."""
    v = detach_v(y) - o
    delta = wp.dot(v, d)
    D = wp.max(wp.length(v - delta * d), 1.0e-6 * (1.0 + wp.abs(delta)))
    return delta, D, wp.atan2(span.t_a - delta, D), wp.atan2(span.t_b - delta, D)


@wp.func
def equiangular_pdf(span: FlightSpan, o: wp.vec3, d: wp.vec3, y: wp.vec3, t: float) -> float:
    """p_ea(t) of the span toward y (per unit length; detached)."""
    delta, D, th_a, th_b = equiangular_angles(span, o, d, y)
    s = t - delta
    return D / (wp.max(th_b - th_a, 1.0e-30) * (D * D + s * s))


@wp.func
def free_flight_pdf(media: Media, span: FlightSpan, t: float) -> float:
    """p_ff(t) of a collision at t in the span (detached; `flight_pdf`), after no
    collision in the vacuum before t_a."""
    return flight_pdf(media, span.medium, t - span.t_a, 1)


@wp.func
def distance_mis(p_a: float, p_b: float) -> float:
    """The power heuristic p_a² / (p_a² + p_b²) of the distance pdfs, written as
    1 / (1 + (p_b / p_a)²): on a span of a few ULP p_ea reaches 1e29 and its square overflows
    (measured: NaN in fog_lamp). 0 where p_a = 0."""
    w = float(0.0)
    if p_a > 0.0:
        r = p_b / p_a
        w = 1.0 / (1.0 + r * r)
    return w


@wp.func
def equiangular_span(media: Media, on: int, span: FlightSpan) -> FlightSpan:
    """The walk's span where equiangular sampling is `on` and its medium samples emitters,
    else none."""
    if on == 0 or span.medium < 0:
        return no_span()
    if media.sample_emitters[span.medium] == 0:
        return no_span()
    return span


@wp.func
def distance_weight_ff(media: Media, span: FlightSpan, e_type: int, x: wp.vec3, d: wp.vec3,
                       y: wp.vec3, t: float) -> float:
    """w_ff of a free-flight collision x = o + t d whose light sample hit light point y of an
    emitter of type e_type: 1 outside the span or for the environment."""
    if span.medium < 0 or t >= span.t_b or e_type == EMITTER_CONSTANT:
        return 1.0
    d_d = detach_v(d)
    o_d = detach_v(x) - t * d_d
    return distance_mis(free_flight_pdf(media, span, t), equiangular_pdf(span, o_d, d_d, y, t))


@wp.func(inline=True)
def transmittance(geo: Geometry, media: Media, log: WalkLog, slot: int, x: wp.vec3, w: wp.vec3,
                  dist: float, medium: int, x_face: int, rng: wp.uint32):
    """Transmittance from x (on triangle x_face, or -1) along w over `dist`, through null
    interfaces, recorded in `log` at `slot` (logged_walk): (T (RGB), rng)."""
    outcome, face, t, m, logw, span, rng = logged_walk(geo, media, log, slot, x, w, medium, x_face,
                                                       dist * (1.0 - 1.0e-5), 0, rng)
    T = wp.vec3(0.0)
    if outcome == WALK_REACHED:
        T = exp3(logw)
    return T, rng


@wp.func(inline=True)
def light_at_medium_point(geo: Geometry, media: Media, log: WalkLog, slot: int,
                          x: wp.vec3, wi_view: wp.vec3, medium: int, wl: wp.vec3, dist: float,
                          le_w: wp.vec3, pdf_l: float, rng: wp.uint32):
    """fp · Le G / p · T · w_mis for the light sample (wl, dist, le_w, pdf_l) of `light_from`
    at medium point x: (RGB, rng). The light-or-phase MIS weight is live, as pdf_l."""
    out = wp.vec3(0.0)
    if le_w[0] + le_w[1] + le_w[2] > 0.0:
        T, rng = transmittance(geo, media, log, slot, x, wl, dist, medium, -1, rng)
        fp = phase_eval(media.phase_type[medium], media.g[medium], wi_view, wl)
        mis = float(1.0)
        if pdf_l > 0.0:
            mis = power_heuristic(pdf_l, fp)
        out = wp.cw_mul(T, le_w) * (fp * mis)
    return out, rng


@wp.func(inline=True)
def medium_nee(geo: Geometry, media: Media, em: Emitters, log: WalkLog, slot: int, x: wp.vec3,
               wi_view: wp.vec3, medium: int, span: FlightSpan, t: float, rng: wp.uint32):
    """Next-event estimation at a free-flight collision x = o + t d of `span`'s flight (or a
    point with no span): the light sample's contribution times w_ff (RGB, the throughput's
    to multiply; 0 where the medium does not sample emitters)."""
    out = wp.vec3(0.0)
    if media.sample_emitters[medium] == 1:
        e, k, u, y, rng = sample_light_point(geo, em, rng)
        wl, dist, le_w, pdf_l = light_from(geo, em, e, k, u, y, x)
        out, rng = light_at_medium_point(geo, media, log, slot, x, wi_view, medium, wl, dist, le_w, pdf_l, rng)
        if e >= 0:
            out = out * distance_weight_ff(media, span, em.type[e], x, -wi_view, y, t)
    return out, rng


@wp.func(inline=True)
def equiangular_nee(geo: Geometry, media: Media, em: Emitters, log: WalkLog, slot: int,
                    o: wp.vec3, d: wp.vec3, span: FlightSpan, rng: wp.uint32):
    """The equiangular sample of the span's direct light (module docstring):
    T(0, t) σs(x) · Lnee(x) · w_ea / p_ea at x = o + t d (RGB, the throughput at o's to
    multiply), with o, d the live ray of the span. T(0, t) = exp(-σt (t - t_a(π))): the
    span's start moves with the face it enters by, as in the walk. Returns (it, rng)."""
    out = wp.vec3(0.0)
    medium = span.medium
    if medium >= 0:
        e, k, u, y, rng = sample_light_point(geo, em, rng)
        u_t = wp.randf(rng)
        if e >= 0:
            if em.type[e] != EMITTER_CONSTANT:
                o_d = detach_v(o)
                d_d = detach_v(d)
                delta, D, th_a, th_b = equiangular_angles(span, o_d, d_d, y)
                t = wp.clamp(delta + D * wp.tan(th_a + u_t * (th_b - th_a)), span.t_a, span.t_b)
                p_ea = equiangular_pdf(span, o_d, d_d, y, t)
                w_ea = distance_mis(p_ea, free_flight_pdf(media, span, t))
                x = o + t * d
                wl, dist, le_w, pdf_l = light_from(geo, em, e, k, u, y, x)
                Lnee, rng = light_at_medium_point(geo, media, log, slot, x, -d, medium, wl, dist,
                                                  le_w, pdf_l, rng)
                sig = sigma_t_at(media, medium, x)
                logT = -sig * (t - span.t_a) + boundary_log_weight(geo, span.face_a, o, d, detach_v(sig))
                T0 = exp3(logT)
                sigma_s = wp.cw_mul(albedo_at(media, medium, x), sig)
                out = wp.cw_mul(wp.cw_mul(T0, sigma_s), Lnee) * (w_ea / p_ea)
    return out, rng
