"""Sample warps, their densities, the MIS power heuristic and local frames.

The warps are Mitsuba 3's (`include/mitsuba/core/warp.h`): the same uniform numbers give
the same directions. Every function is safe to differentiate: no square root or division
ever sees 0, because Warp's adjoints of `sqrt` and `/` divide by the result or the
denominator even where that branch is not taken (0 * inf = NaN).
"""
import warp as wp

from .constants import INV_FOUR_PI, INV_PI, PI

SQRT_EPS = wp.constant(1.0e-12)   # below this, safe_sqrt returns exactly 0


@wp.func
def safe_sqrt(x: float) -> float:
    """sqrt(max(x, 0)) with a finite derivative everywhere."""
    return wp.where(x > SQRT_EPS, wp.sqrt(wp.max(x, SQRT_EPS)), 0.0)


# --------------------------------------------------------------------------- disk, hemisphere, sphere

@wp.func
def square_to_uniform_disk_concentric(u: wp.vec2) -> wp.vec2:
    """Shirley-Chiu concentric map of [0,1]^2 onto the unit disk."""
    r1 = 2.0 * u[0] - 1.0
    r2 = 2.0 * u[1] - 1.0
    upper_lower = wp.abs(r1) < wp.abs(r2)          # the wedges around the y axis
    r = wp.where(upper_lower, r2, r1)
    rp = wp.where(upper_lower, r1, r2)
    is_zero = r == 0.0
    phi = 0.25 * PI * rp / wp.where(is_zero, 1.0, r)
    phi = wp.where(upper_lower, 0.5 * PI - phi, phi)
    return wp.vec2(r * wp.cos(phi), r * wp.sin(phi))


@wp.func
def square_to_cosine_hemisphere(u: wp.vec2) -> wp.vec3:
    """Malley's method: lift the concentric disk to z = sqrt(1 - x² - y²). pdf = cos θ / π."""
    p = square_to_uniform_disk_concentric(u)
    return wp.vec3(p[0], p[1], safe_sqrt(1.0 - wp.dot(p, p)))


@wp.func
def square_to_cosine_hemisphere_pdf(v: wp.vec3) -> float:
    return INV_PI * wp.max(v[2], 0.0)


@wp.func
def square_to_uniform_sphere(u: wp.vec2) -> wp.vec3:
    """z = 1 - 2 u0, φ = 2π u1."""
    z = 1.0 - 2.0 * u[0]
    r = safe_sqrt(1.0 - z * z)
    phi = 2.0 * PI * u[1]
    return wp.vec3(r * wp.cos(phi), r * wp.sin(phi), z)


@wp.func
def square_to_uniform_sphere_pdf() -> float:
    return INV_FOUR_PI


@wp.func
def square_to_uniform_cone(u: wp.vec2, cos_cutoff: float) -> wp.vec3:
    """Uniform over the cone θ < acos(cos_cutoff) around +z (Mitsuba's low-distortion map:
    the concentric disk point p goes to z = 1 - (1 - cos_cutoff) |p|²)."""
    p = square_to_uniform_disk_concentric(u)
    one_minus_cos = 1.0 - cos_cutoff
    r2 = wp.dot(p, p)
    xy_scale = safe_sqrt(one_minus_cos * (2.0 - one_minus_cos * r2))
    return wp.vec3(p[0] * xy_scale, p[1] * xy_scale, 1.0 - one_minus_cos * r2)


@wp.func
def square_to_uniform_cone_pdf(cos_cutoff: float) -> float:
    """1 / (2π (1 - cos_cutoff))."""
    return 1.0 / (2.0 * PI * wp.max(1.0 - cos_cutoff, 1.0e-12))


@wp.func
def square_to_uniform_triangle(u: wp.vec2) -> wp.vec2:
    """Uniform barycentrics (b1, b2) of vertices 1 and 2; b0 = 1 - b1 - b2."""
    t = safe_sqrt(1.0 - u[0])
    return wp.vec2(1.0 - t, t * u[1])


# --------------------------------------------------------------------------- multiple importance sampling

@wp.func
def power_heuristic(pdf_a: float, pdf_b: float) -> float:
    """Veach's power heuristic, β = 2: a² / (a² + b²); 0 when both densities are 0."""
    a2 = pdf_a * pdf_a
    b2 = pdf_b * pdf_b
    denom = a2 + b2
    return wp.where(denom > 0.0, a2 / wp.where(denom > 0.0, denom, 1.0), 0.0)


# --------------------------------------------------------------------------- frames

@wp.func
def coordinate_system(n: wp.vec3) -> wp.mat33:
    """Orthonormal frame with columns (s, t, n) for a unit n (Duff et al. 2017, as Mitsuba's
    Frame3f). Continuous except across the plane n.z = 0, where the sign flips."""
    sign = wp.where(n[2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + n[2])
    b = n[0] * n[1] * a
    s = wp.vec3(1.0 + sign * n[0] * n[0] * a, sign * b, -sign * n[0])
    t = wp.vec3(b, sign + n[1] * n[1] * a, -n[1])
    return wp.matrix_from_cols(s, t, n)


@wp.func
def to_local(frame: wp.mat33, v: wp.vec3) -> wp.vec3:
    """Coordinates of world vector v in the frame: (v·s, v·t, v·n)."""
    return wp.transpose(frame) * v


@wp.func
def to_world(frame: wp.mat33, v: wp.vec3) -> wp.vec3:
    """v.x s + v.y t + v.z n."""
    return frame * v


@wp.func
def cdf_index(cdf: wp.array(dtype=float), lo: int, hi: int, u: float) -> int:
    """The first index k in [lo, hi] with cdf[k] >= u (an inclusive CDF, binary search;
    hi where none is)."""
    while lo < hi:
        mid = (lo + hi) // 2
        if cdf[mid] < u:
            lo = mid + 1
        else:
            hi = mid
    return lo
