"""Hand-written tangents and adjoints of the boundary terms' moving points.

The boundary kernels (kernels/boundary.py) are primal-only: every contribution is a weight
times a scalar that is linear in the velocities of world-space points. The points that move
are functions of the scene's vertices and the camera frame, with sampling detached:

- the camera ray through a fixed film point, `camera_ray` (kernels/camera.py), of the
  frame F = (origin, k_x·right, k_y·up, forward), (4,) vec3;
- a hit x = o + t d on a triangle (a, b, c) along a ray (o, d);
- the film position of a world point, `project` (camera_ray inverted);
- a point at a fixed t along an edge, `edge_point_flow`, and a light point at fixed
  barycentrics on an emitter's triangle, `light_flow`.

For each there is a tangent (forward mode: velocities in, velocity of the result out) and
an adjoint (reverse mode: the adjoint of the result in, adjoints of the inputs out, added
with `wp.atomic_add` to per-launch buffers where they are scene arrays). Tangent and adjoint
are the same linear map J and its transpose, ⟨J v, w⟩ = ⟨v, Jᵀ w⟩; tests/test_tangents.py
checks that for each pair, and each tangent against central differences of its primal.
Warp's own adjoints are not used here: the kernels that call these are compiled without a
backward pass (`enable_backward=False`), which keeps their compile time down.
"""
import warp as wp

from .camera import Camera
from .geometry import Geometry


# ----------------------------------------------------------------------------- camera ray
@wp.func
def camera_ray_parts(cam: Camera, x: float, y: float):
    """camera_ray's intermediate values at film point (x, y): (sx, sy) in [-1, 1], the
    unnormalised direction's length lw and the unit direction d."""
    sx = 2.0 * x / float(cam.width) - 1.0
    sy = 1.0 - 2.0 * y / float(cam.height)
    w = cam.frame[3] + sx * cam.frame[1] + sy * cam.frame[2]
    lw = wp.length(w)
    return sx, sy, lw, w / lw


@wp.func
def camera_ray_tangent(cam: Camera, cam_vel: wp.array(dtype=wp.vec3), x: float, y: float):
    """Tangents (ȯ, ḋ) of camera_ray(cam, x, y) for the frame velocity cam_vel (4,).

    With w = F₃ + sx F₁ + sy F₂, d = w/|w| and o = F₀ + c d, c = near/(d·F₃):
    ḋ = (ẇ - d (d·ẇ))/|w|, ċ = -near (ḋ·F₃ + d·Ḟ₃)/(d·F₃)², ȯ = Ḟ₀ + ċ d + c ḋ."""
    f = cam.frame[3]
    sx, sy, lw, d = camera_ray_parts(cam, x, y)
    w_dot = cam_vel[3] + sx * cam_vel[1] + sy * cam_vel[2]
    d_dot = (w_dot - d * wp.dot(d, w_dot)) / lw
    df = wp.dot(d, f)
    c = cam.near_clip / df
    c_dot = -cam.near_clip * (wp.dot(d_dot, f) + wp.dot(d, cam_vel[3])) / (df * df)
    o_dot = cam_vel[0] + c_dot * d + c * d_dot
    return o_dot, d_dot


@wp.func
def camera_ray_adjoint(cam: Camera, g_frame: wp.array(dtype=wp.vec3), x: float, y: float,
                       g_o: wp.vec3, g_d: wp.vec3):
    """Reverse of camera_ray_tangent: adds to g_frame (4,) the frame's adjoint for the
    adjoints (g_o, g_d) of the ray (o, d)."""
    f = cam.frame[3]
    sx, sy, lw, d = camera_ray_parts(cam, x, y)
    df = wp.dot(d, f)
    c = cam.near_clip / df
    g_c = wp.dot(g_o, d)
    gd = g_d + c * g_o
    g_df = -g_c * cam.near_clip / (df * df)
    gd = gd + g_df * f
    g_f = g_df * d
    g_w = (gd - d * wp.dot(d, gd)) / lw
    wp.atomic_add(g_frame, 0, g_o)
    wp.atomic_add(g_frame, 1, sx * g_w)
    wp.atomic_add(g_frame, 2, sy * g_w)
    wp.atomic_add(g_frame, 3, g_f + g_w)


# ----------------------------------------------------------------------------- ray hits
@wp.func
def hit_tangent(o: wp.vec3, d: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3, t: float,
                o_dot: wp.vec3, d_dot: wp.vec3, a_dot: wp.vec3, b_dot: wp.vec3, c_dot: wp.vec3):
    """Tangents (ṫ, ẋ) of the hit x = o + t d on the plane of triangle (a, b, c).

    From n·(a - o - t d) = 0, n = (b - a) × (c - a):
    ṫ = [ṅ·(a - o) + n·(ȧ - ȯ) - t (ṅ·d + n·ḋ)] / (n·d), ẋ = ȯ + ṫ d + t ḋ."""
    e1 = b - a
    e2 = c - a
    n = wp.cross(e1, e2)
    n_dot = wp.cross(b_dot - a_dot, e2) + wp.cross(e1, c_dot - a_dot)
    nd = wp.dot(n, d)
    t_dot = (wp.dot(n_dot, a - o) + wp.dot(n, a_dot - o_dot) - t * (wp.dot(n_dot, d) + wp.dot(n, d_dot))) / nd
    return t_dot, o_dot + t_dot * d + t * d_dot


@wp.func
def hit_adjoint(geo: Geometry, g_vertices: wp.array(dtype=wp.vec3), face: int,
                o: wp.vec3, d: wp.vec3, t: float, g_x: wp.vec3, g_t_extra: float):
    """Reverse of hit_tangent on triangle `face` of geo, for the adjoints g_x of x and
    g_t_extra of t: the adjoints of the face's vertices are added to g_vertices (V,);
    returns the adjoints (g_o, g_d) of the ray."""
    ia = geo.indices[3 * face + 0]
    ib = geo.indices[3 * face + 1]
    ic = geo.indices[3 * face + 2]
    a = geo.vertices[ia]
    b = geo.vertices[ib]
    c = geo.vertices[ic]
    e1 = b - a
    e2 = c - a
    n = wp.cross(e1, e2)
    nd = wp.dot(n, d)
    g_t = g_t_extra + wp.dot(g_x, d)
    g_o = g_x
    g_d = t * g_x
    k = g_t / nd
    g_n = k * (a - o - t * d)
    g_a = k * n
    g_o = g_o - k * n
    g_d = g_d - (k * t) * n
    g_e1 = wp.cross(e2, g_n)
    g_e2 = wp.cross(g_n, e1)
    wp.atomic_add(g_vertices, ia, g_a - g_e1 - g_e2)
    wp.atomic_add(g_vertices, ib, g_e1)
    wp.atomic_add(g_vertices, ic, g_e2)
    return g_o, g_d


# ----------------------------------------------------------------------------- projection
@wp.func
def project(cam: Camera, p: wp.vec3):
    """Film position (x, y) of the world point p (pixels; y down), as camera_ray inverts:
    with v = p - F₀ and λ = v·F₃, sx = v·F₁/(λ|F₁|²), sy = v·F₂/(λ|F₂|²)."""
    v = p - cam.frame[0]
    lam = wp.dot(v, cam.frame[3])
    R = cam.frame[1]
    U = cam.frame[2]
    sx = wp.dot(v, R) / (lam * wp.dot(R, R))
    sy = wp.dot(v, U) / (lam * wp.dot(U, U))
    return wp.vec2((sx + 1.0) * 0.5 * float(cam.width), (1.0 - sy) * 0.5 * float(cam.height))


@wp.func
def project_tangent(cam: Camera, cam_vel: wp.array(dtype=wp.vec3), p: wp.vec3, p_dot: wp.vec3) -> wp.vec2:
    """Film velocity (pixels) of project(cam, p) for the velocities p_dot of p and cam_vel
    (4,) of the frame: ṡx = [v̇·R + v·Ṙ - sx (λ̇|R|² + 2λ R·Ṙ)] / (λ|R|²), likewise sy."""
    v = p - cam.frame[0]
    v_dot = p_dot - cam_vel[0]
    F3 = cam.frame[3]
    lam = wp.dot(v, F3)
    lam_dot = wp.dot(v_dot, F3) + wp.dot(v, cam_vel[3])
    R = cam.frame[1]
    R_dot = cam_vel[1]
    B = lam * wp.dot(R, R)
    sx = wp.dot(v, R) / B
    sx_dot = (wp.dot(v_dot, R) + wp.dot(v, R_dot) - sx * (lam_dot * wp.dot(R, R) + 2.0 * lam * wp.dot(R, R_dot))) / B
    U = cam.frame[2]
    U_dot = cam_vel[2]
    B2 = lam * wp.dot(U, U)
    sy = wp.dot(v, U) / B2
    sy_dot = (wp.dot(v_dot, U) + wp.dot(v, U_dot) - sy * (lam_dot * wp.dot(U, U) + 2.0 * lam * wp.dot(U, U_dot))) / B2
    return wp.vec2(sx_dot * 0.5 * float(cam.width), -sy_dot * 0.5 * float(cam.height))


@wp.func
def project_adjoint(cam: Camera, g_frame: wp.array(dtype=wp.vec3), p: wp.vec3, g_q: wp.vec2) -> wp.vec3:
    """Reverse of project_tangent for the adjoint g_q of the film position: adds the frame's
    adjoint to g_frame (4,), returns the adjoint of p."""
    v = p - cam.frame[0]
    F3 = cam.frame[3]
    lam = wp.dot(v, F3)
    R = cam.frame[1]
    U = cam.frame[2]
    B = lam * wp.dot(R, R)
    sx = wp.dot(v, R) / B
    B2 = lam * wp.dot(U, U)
    sy = wp.dot(v, U) / B2
    g_sx = g_q[0] * 0.5 * float(cam.width)
    g_sy = -g_q[1] * 0.5 * float(cam.height)
    gA = g_sx / B
    gB = -g_sx * sx / B
    gA2 = g_sy / B2
    gB2 = -g_sy * sy / B2
    g_v = gA * R + gA2 * U
    g_R = gA * v + (gB * lam * 2.0) * R
    g_U = gA2 * v + (gB2 * lam * 2.0) * U
    g_lam = gB * wp.dot(R, R) + gB2 * wp.dot(U, U)
    g_v = g_v + g_lam * F3
    wp.atomic_add(g_frame, 0, -g_v)
    wp.atomic_add(g_frame, 1, g_R)
    wp.atomic_add(g_frame, 2, g_U)
    wp.atomic_add(g_frame, 3, g_lam * v)
    return g_v


# ----------------------------------------------------------------------------- edge and light points
@wp.func
def edge_point_flow(vel: wp.array(dtype=wp.vec3), v0: int, v1: int, t: float) -> wp.vec3:
    """Velocity ṗ = (1 - t) ȧ + t ḃ of the point p = a + t (b - a) of the edge between world
    vertices v0 (a) and v1 (b), at a fixed t, for the vertex velocities vel (V,)."""
    return (1.0 - t) * vel[v0] + t * vel[v1]


@wp.func
def edge_point_adjoint(g_vertices: wp.array(dtype=wp.vec3), v0: int, v1: int, t: float, g: wp.vec3):
    """Reverse of edge_point_flow: adds the endpoints' adjoints for the adjoint g of ṗ."""
    wp.atomic_add(g_vertices, v0, (1.0 - t) * g)
    wp.atomic_add(g_vertices, v1, t * g)


@wp.func
def light_flow(geo: Geometry, vel: wp.array(dtype=wp.vec3), lface: int, b1: float, b2: float) -> wp.vec3:
    """Velocity ẋ_L = (1 - b1 - b2) ȧ + b1 ḃ + b2 ċ of the light point with barycentrics
    (b1, b2) on face lface, for the vertex velocities vel (V,)."""
    return ((1.0 - b1 - b2) * vel[geo.indices[3 * lface + 0]] + b1 * vel[geo.indices[3 * lface + 1]]
            + b2 * vel[geo.indices[3 * lface + 2]])


@wp.func
def light_flow_adjoint(geo: Geometry, g_vertices: wp.array(dtype=wp.vec3), lface: int,
                       b1: float, b2: float, g: wp.vec3):
    """Reverse of light_flow: adds the vertices' adjoints for the adjoint g of ẋ_L."""
    wp.atomic_add(g_vertices, geo.indices[3 * lface + 0], (1.0 - b1 - b2) * g)
    wp.atomic_add(g_vertices, geo.indices[3 * lface + 1], b1 * g)
    wp.atomic_add(g_vertices, geo.indices[3 * lface + 2], b2 * g)


@wp.func
def finite3(v: wp.vec3) -> int:
    """1 if the three components of v are finite. A boundary weight that is not (a side
    path through a degenerate configuration) is dropped before it meets a tangent, and
    counted in the kernels' stats[0]."""
    ok = int(1)
    for i in range(3):
        if not wp.isfinite(v[i]):
            ok = 0
    return ok
