"""Emitters: area (one-sided, Mitsuba), point, spot, constant environment.

Next-event estimation picks an emitter uniformly (as Mitsuba does), then a point on it:
area emitters choose a triangle by area and a uniform point on it, parameterised by
barycentrics, so the sample moves with the emitter (docs/estimator.md (A)). The returned
weight is Le·G/p in the solid-angle sense, differentiable in the live emitter parameters;
the returned pdf is for multiple importance sampling only, and live in the geometry
(area_emitter_pdf explains why).
"""
import warp as wp

from .autodiff import detach_f
from .constants import EMITTER_AREA, EMITTER_CONSTANT, EMITTER_SPOT, INV_FOUR_PI
from .geometry import Geometry, face_area, face_point, shading_normal
from .sampling import cdf_index, square_to_uniform_sphere, square_to_uniform_triangle


@wp.struct
class Emitters:
    count: int
    env: int                              # index of the constant emitter, -1 if none
    type: wp.array(dtype=int)             # (E,) EMITTER_* code
    radiance: wp.array(dtype=wp.vec3)     # (E,) area/constant radiance, point/spot intensity
    position: wp.array(dtype=wp.vec3)     # (E,) point/spot position
    frame: wp.array(dtype=wp.mat33)       # (E,) spot: columns (x, y, beam axis z)
    cutoff: wp.array(dtype=float)         # (E,) spot cut-off angle, radians
    beam_width: wp.array(dtype=float)     # (E,) spot full-intensity angle, radians
    tri_begin: wp.array(dtype=int)        # (E,) area: range of its faces in tri_face
    tri_end: wp.array(dtype=int)
    tri_face: wp.array(dtype=int)         # faces of all area emitters
    tri_cdf: wp.array(dtype=float)        # per-emitter area CDF over its faces (inclusive)
    area: wp.array(dtype=float)           # (E,) total area of an area emitter


@wp.func
def spot_falloff(em: Emitters, e: int, w_local: wp.vec3) -> float:
    """Mitsuba's spot profile: 1 inside beam_width, linear in angle down to 0 at cutoff."""
    cos_theta = w_local[2]
    cutoff = em.cutoff[e]
    beam = em.beam_width[e]
    f = float(0.0)
    if cos_theta > wp.cos(detach_f(cutoff)):
        if cos_theta >= wp.cos(detach_f(beam)):
            f = 1.0
        else:
            theta = wp.acos(wp.clamp(cos_theta, -1.0, 1.0))
            f = (cutoff - theta) / wp.max(cutoff - beam, 1.0e-7)
    return f


@wp.func
def sample_face(em: Emitters, e: int, u: float) -> int:
    """Face of area emitter e with probability proportional to its area (binary search)."""
    return cdf_index(em.tri_cdf, em.tri_begin[e], em.tri_end[e] - 1, u)


@wp.func
def face_probability(em: Emitters, k: int, e: int) -> float:
    prev = float(0.0)
    if k > em.tri_begin[e]:
        prev = em.tri_cdf[k - 1]
    return em.tri_cdf[k] - prev


@wp.func
def area_emitter_pdf(geo: Geometry, em: Emitters, e: int, face: int, x_prev: wp.vec3,
                     y: wp.vec3, n: wp.vec3) -> float:
    """Solid-angle pdf with which NEE from x_prev samples the point y on `face`.

    Live in the geometry: MIS weights must be the same function of the path in both
    techniques for every parameter value, or their sum is 1 only at the current one and
    the derivative of a moving vertex or light is biased. NEE samples are attached to the
    light, BSDF/phase samples to directions, so frozen weights would not sum to 1 as the
    path moves."""
    v = y - x_prev
    d2 = wp.dot(v, v)
    cos_y = wp.abs(wp.dot(n, v)) / wp.sqrt(d2)
    # the same formula as sample_emitter: an emitter's faces are contiguous in tri_face
    k = em.tri_begin[e] + face - em.tri_face[em.tri_begin[e]]
    p_area = face_probability(em, k, e) / (float(em.count) * face_area(geo, face))
    return p_area * d2 / wp.max(cos_y, 1.0e-12)


@wp.func(inline=True)
def sample_light_point(geo: Geometry, em: Emitters, rng: wp.uint32):
    """The first half of `sample_emitter`: an emitter, chosen uniformly, and a point on it,
    none of which depends on the receiving point (so equiangular sampling can aim at the
    point before it picks the receiver, kernels/medium_nee.py).

    Returns (e (-1: no emitters), k (area: the face's index in tri_face, else -1), u (area:
    the point's barycentrics; environment: the uniform numbers of its direction), y (the
    live point: area, point and spot emitters), rng).
    """
    e = int(-1)
    k = int(-1)
    u = wp.vec2(0.0)
    y = wp.vec3(0.0)
    if em.count > 0:
        e = wp.min(int(wp.randf(rng) * float(em.count)), em.count - 1)
        u = wp.vec2(wp.randf(rng), wp.randf(rng))
        y = em.position[e]
        if em.type[e] == EMITTER_AREA:
            k = sample_face(em, e, wp.randf(rng))
            u = square_to_uniform_triangle(u)
            y = face_point(geo, em.tri_face[k], u[0], u[1])
    return e, k, u, y, rng


@wp.func(inline=True)
def light_from(geo: Geometry, em: Emitters, e: int, k: int, u: wp.vec2, y: wp.vec3, x: wp.vec3):
    """The second half of `sample_emitter`: the light point (e, k, u, y) of
    `sample_light_point` seen from x. Returns sample_emitter's (wi, dist, weight, pdf)."""
    wi = wp.vec3(0.0, 0.0, 1.0)
    dist = float(1.0e30)
    weight = wp.vec3(0.0)
    pdf = float(0.0)
    if e >= 0:
        p_select = 1.0 / float(em.count)
        kind = em.type[e]
        if kind == EMITTER_AREA:
            face = em.tri_face[k]
            n = shading_normal(geo, face, u[0], u[1])
            v = y - x
            dist = wp.length(v)
            wi = v / dist
            cos_y = -wp.dot(n, wi)
            if cos_y > 0.0:
                # area-measure sample on the live triangle: the Jacobian of the barycentric
                # parameterisation is area(π) / area_detached (1 in the primal)
                area_d = detach_f(face_area(geo, face))
                jac = face_area(geo, face) / area_d
                p_area_d = p_select * face_probability(em, k, e) / area_d
                weight = em.radiance[e] * (cos_y * jac / (dist * dist * p_area_d))
                pdf = area_emitter_pdf(geo, em, e, face, x, y, n)
        elif kind == EMITTER_CONSTANT:
            wi = square_to_uniform_sphere(u)
            pdf = p_select * INV_FOUR_PI
            weight = em.radiance[e] / pdf
        else:
            v = y - x
            dist = wp.length(v)
            wi = v / dist
            weight = em.radiance[e] / (dist * dist * p_select)
            if kind == EMITTER_SPOT:
                w_local = wp.transpose(em.frame[e]) * (-wi)
                weight = weight * spot_falloff(em, e, w_local)
    return wi, dist, weight, pdf


@wp.func(inline=True)
def sample_emitter(geo: Geometry, em: Emitters, x: wp.vec3, rng: wp.uint32):
    """Next-event estimation from the point x (live): `sample_light_point`, then `light_from`.

    Returns (wi: unit direction from x to the emitter (live), dist: distance (live; 1e30
    for the environment), weight: Le · G / p as RGB (live; the receiving cosine and the
    BSDF or phase function are the caller's), pdf: solid-angle pdf, for MIS only (live, as
    `area_emitter_pdf`; 0 for delta lights), rng).
    """
    e, k, u, y, rng = sample_light_point(geo, em, rng)
    wi, dist, weight, pdf = light_from(geo, em, e, k, u, y, x)
    return wi, dist, weight, pdf, rng


@wp.func
def environment_pdf(em: Emitters) -> float:
    return INV_FOUR_PI / float(em.count)
