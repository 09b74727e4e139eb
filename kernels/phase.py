"""Phase functions: isotropic and Henyey-Greenstein, in Mitsuba 3's convention.

`wi` points from the scattering point toward the previous vertex (minus the ray
direction), `wo` toward the next one. Both functions sample exactly what they evaluate,
so the value is also the pdf and the sampling weight is 1.

    isotropic:  p = 1 / (4π)
    HG:         p(wi, wo) = (1 - g²) / (4π (1 + g² + 2 g wi·wo)^{3/2})

g > 0 scatters forward: wo ≈ -wi.
"""
import warp as wp

from .constants import INV_FOUR_PI, PHASE_HG, PI
from .sampling import coordinate_system, safe_sqrt, square_to_uniform_sphere, to_world


@wp.func
def hg_value(g: float, cos_wi_wo: float) -> float:
    temp = wp.max(1.0 + g * g + 2.0 * g * cos_wi_wo, 1.0e-12)   # 0 only for |g| = 1
    return INV_FOUR_PI * (1.0 - g * g) / (temp * wp.sqrt(temp))


@wp.func
def phase_eval(phase_type: int, g: float, wi: wp.vec3, wo: wp.vec3) -> float:
    """Phase function value, equal to the pdf of `phase_sample` (solid angle)."""
    value = INV_FOUR_PI
    if phase_type == PHASE_HG:
        value = hg_value(g, wp.dot(wi, wo))
    return value


@wp.func
def phase_sample(phase_type: int, g: float, wi: wp.vec3, u: wp.vec2) -> wp.vec3:
    """Direction wo with density phase_eval(phase_type, g, wi, wo)."""
    wo = square_to_uniform_sphere(u)
    if phase_type == PHASE_HG:
        # Inverse CDF of HG in cos θ, θ measured from the forward direction -wi. With
        # ξ = 2 u0 - 1, Mitsuba's (1 + g² - ((1 - g²) / (1 + g ξ))²) / (2g) equals
        #     cos θ = (ξ (1 + g²) + g (3 + ξ² + g² (ξ² - 1)) / 2) / (1 + g ξ)²,
        # which has no 1/g and tends to the uniform ξ as g -> 0. (At g = 0 exactly, Mitsuba
        # switches to cos θ = -ξ: the mirror image, equally uniform.)
        xi = 2.0 * u[0] - 1.0
        d = 1.0 + g * xi
        cos_theta = (xi * (1.0 + g * g) + 0.5 * g * (3.0 + xi * xi + g * g * (xi * xi - 1.0))) / (d * d)
        cos_theta = wp.clamp(cos_theta, -1.0, 1.0)
        sin_theta = safe_sqrt(1.0 - cos_theta * cos_theta)
        phi = 2.0 * PI * u[1]
        # Mitsuba: local z = wi, so wo_local.z = -cos θ
        local = wp.vec3(sin_theta * wp.cos(phi), sin_theta * wp.sin(phi), -cos_theta)
        wo = to_world(coordinate_system(wi), local)
    return wo
