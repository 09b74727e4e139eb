"""Isotropic Beckmann and GGX microfacet distributions (Mitsuba 3's `microfacet.h`).

Local shading frame, z = macro normal. `alpha` is clamped to >= 1e-4, as Mitsuba does.
Sampling draws visible normals (Heitz & d'Eon 2014; Mitsuba's default
`sample_visible=true`): the density of m, given wi with wi.z > 0, is

    D_wi(m) = D(m) G1(wi, m) |wi·m| / wi.z.
"""
import warp as wp

from .constants import MF_BECKMANN, PI
from .sampling import safe_sqrt, square_to_uniform_disk_concentric

INV_SQRT_PI = wp.constant(0.56418958354775628695)


@wp.func
def clamp_alpha(alpha: float) -> float:
    return wp.max(alpha, 1.0e-4)


@wp.func
def microfacet_D(distribution: int, alpha: float, m: wp.vec3) -> float:
    """Normal distribution D(m), normalised so that ∫ D(m) m.z dω_m = 1.

    Beckmann: exp(-tan²θ / α²) / (π α² cos⁴θ);  GGX: 1 / (π α² (x²/α² + y²/α² + z²)²).
    0 where m.z <= 0 or where D cos θ <= 1e-20 (as Mitsuba)."""
    a = clamp_alpha(alpha)
    a2 = a * a
    upper = m[2] > 0.0
    ms = wp.where(upper, m, wp.vec3(0.0, 0.0, 1.0))    # m.z <= 0: a finite stand-in, result discarded
    cos2 = wp.max(ms[2] * ms[2], 1.0e-8)
    xy2 = ms[0] * ms[0] + ms[1] * ms[1]
    result = float(0.0)
    if distribution == MF_BECKMANN:
        result = wp.exp(-xy2 / (a2 * cos2)) / (PI * a2 * cos2 * cos2)
    else:
        t = xy2 / a2 + ms[2] * ms[2]
        result = 1.0 / (PI * a2 * t * t)
    return wp.where(upper and result * ms[2] > 1.0e-20, result, 0.0)


@wp.func
def microfacet_G1(distribution: int, alpha: float, v: wp.vec3, m: wp.vec3) -> float:
    """Smith masking G1(v, m); 0 when v sees the back of m (v·m and v.z differ in sign).

    GGX: 2 / (1 + sqrt(1 + α² tan²θv)); Beckmann: Mitsuba's rational fit in c = 1/(α tanθv)."""
    a = clamp_alpha(alpha)
    xy_alpha2 = a * a * (v[0] * v[0] + v[1] * v[1])
    tan_alpha2 = xy_alpha2 / wp.max(v[2] * v[2], 1.0e-12)
    result = float(1.0)
    if distribution == MF_BECKMANN:
        c = 1.0 / wp.sqrt(wp.max(tan_alpha2, 1.0e-12))
        result = wp.where(c >= 1.6, 1.0, (3.535 * c + 2.181 * c * c) / (1.0 + 2.276 * c + 2.577 * c * c))
    else:
        result = 2.0 / (1.0 + wp.sqrt(1.0 + tan_alpha2))
    result = wp.where(xy_alpha2 == 0.0, 1.0, result)        # normal incidence: no masking
    return wp.where(wp.dot(v, m) * v[2] <= 0.0, 0.0, result)


@wp.func
def microfacet_pdf(distribution: int, alpha: float, wi: wp.vec3, m: wp.vec3) -> float:
    """Visible-normal density D_wi(m) = D(m) G1(wi, m) |wi·m| / wi.z, for wi.z > 0."""
    return (microfacet_D(distribution, alpha, m) * microfacet_G1(distribution, alpha, wi, m)
            * wp.abs(wp.dot(wi, m)) / wp.max(wi[2], 1.0e-12))


@wp.func
def sample_visible_11(distribution: int, cos_theta_i: float, u: wp.vec2) -> wp.vec2:
    """Slope (x, y) of a visible normal of the α = 1 distribution seen from angle θi."""
    sin_theta_i = safe_sqrt(1.0 - cos_theta_i * cos_theta_i)
    slope = wp.vec2(0.0)
    if distribution == MF_BECKMANN:
        # Jakob 2014, "An Improved Visible Normal Sampling Routine for the Beckmann
        # Distribution": invert the x-slope CDF numerically, in the erf() domain.
        tan_theta_i = sin_theta_i / wp.max(cos_theta_i, 1.0e-7)
        cot_theta_i = cos_theta_i / wp.max(sin_theta_i, 1.0e-7)
        maxval = wp.erf(cot_theta_i)
        ux = wp.clamp(u[0], 1.0e-6, 1.0 - 1.0e-6)
        uy = wp.clamp(u[1], 1.0e-6, 1.0 - 1.0e-6)
        # initial guess: the analytic solution for θi = π/2
        x = maxval - (maxval + 1.0) * wp.erf(wp.sqrt(-wp.log(ux)))
        # CDF(x) = 1 + x + tan θi exp(-erfinv(x)²) / sqrt(π), normalised to [0, CDF(maxval)]
        target = ux * (1.0 + maxval + INV_SQRT_PI * tan_theta_i * wp.exp(-cot_theta_i * cot_theta_i))
        for _newton in range(3):
            s = wp.erfinv(wp.clamp(x, -0.9999999, 0.9999999))
            value = 1.0 + x + INV_SQRT_PI * tan_theta_i * wp.exp(-s * s) - target
            derivative = wp.max(1.0 - s * tan_theta_i, 1.0e-6)
            x = x - value / derivative
        slope = wp.vec2(wp.erfinv(wp.clamp(x, -0.9999999, 0.9999999)), wp.erfinv(2.0 * uy - 1.0))
    else:
        # GGX: a point on the disk, warped toward the visible half (Heitz 2017,
        # "A Simpler and Exact Sampling Routine for the GGX Distribution of Visible Normals")
        p = square_to_uniform_disk_concentric(u)
        s = 0.5 * (1.0 + cos_theta_i)
        py = (1.0 - s) * safe_sqrt(1.0 - p[0] * p[0]) + s * p[1]
        z = safe_sqrt(1.0 - p[0] * p[0] - py * py)
        norm = 1.0 / wp.max(sin_theta_i * py + cos_theta_i * z, 1.0e-12)
        slope = wp.vec2((cos_theta_i * py - sin_theta_i * z) * norm, p[0] * norm)
    return slope


@wp.func
def microfacet_sample(distribution: int, alpha: float, wi: wp.vec3, u: wp.vec2) -> wp.vec3:
    """Visible normal m ~ D_wi(m), for wi.z > 0 (stretch, sample α = 1, rotate, unstretch)."""
    a = clamp_alpha(alpha)
    wi_s = wp.normalize(wp.vec3(a * wi[0], a * wi[1], wi[2]))
    # azimuth of the stretched wi; (sin, cos) = (0, 1) at normal incidence
    r2 = wi_s[0] * wi_s[0] + wi_s[1] * wi_s[1]
    r = wp.sqrt(wp.max(r2, 1.0e-12))
    degenerate = r2 <= 2.3841858e-07            # Mitsuba: 4 ε, ε = 2^-24
    sin_phi = wp.where(degenerate, 0.0, wp.clamp(wi_s[1] / r, -1.0, 1.0))
    cos_phi = wp.where(degenerate, 1.0, wp.clamp(wi_s[0] / r, -1.0, 1.0))
    slope = sample_visible_11(distribution, wi_s[2], u)
    sx = (cos_phi * slope[0] - sin_phi * slope[1]) * a
    sy = (sin_phi * slope[0] + cos_phi * slope[1]) * a
    return wp.normalize(wp.vec3(-sx, -sy, 1.0))
