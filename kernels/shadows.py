"""Boundary terms of the hard shadows of point and spot lights (docs/shadows.md).

A point light at p casts, from each shadow edge (a, b) (a boundary edge, or a silhouette
seen from p: one face toward p, the other away), a planar wedge: the points p + s (q - p),
s > 1, q on the edge. Next-event estimation (NEE) toward p from a surface point x jumps
where x crosses a wedge: on the receiver, the shadow line. With the scalar triple product

    φ(x) = N · (x - p),   N = (a - p) × (b - p)

a receiver point is on the shadow line where φ = 0, and lit or shadowed by the sign of φ.
The receiver point x(ξ, π) is a function of the integration variable ξ of the vertex y
before it (a film point u for the camera, a direction ω for a path vertex) and of the
parameters; the integrand jumps on the curve φ(x(ξ, π), π) = 0 in ξ-space, which moves
with the light, the edge, the receiver and y. Sampling the curve by the edge parameter t
(q = a + t (b - a), a row (light, edge) of the host's table with probability P_k, t
uniform), docs/shadows.md derives

    ∂π I ∋ Y(x) [F(x⁻) - F(x⁺)] · (-∂π φ) · |dx/dt| J_ξ(x) / |P_r N| / P_k

    dx/dt = s (e - (q - p) (n_r·e) / (n_r·(q - p))),  e = b - a, s = |x - p| / |q - p|
    P_r N = N - n_r (n_r·N)            (the gradient of φ along the receiver's plane)
    J_ξ   = dξ/dA: |n_r·ω| / |x - y|² at a vertex y, the film's (camera_film_jacobian)
    F     = fs(x)|cos| I falloff / |x - p|² · T(x, p)  (NEE of that light; x± = x ± δ ĝ)
    Y     = T(c, x) at the camera; β_y fs(y)|cos| (or β_y fp) T(y, x) at a vertex y

∂π φ is taken at fixed ξ (sampling is detached, docs/estimator.md §3.1), so ẋ is the motion
of the hit of a fixed ray (kernels.tangents.hit_tangent), and the term is linear in the
velocities of p, a, b, the receiver's vertices and y (or the camera frame). Forward mode
evaluates it for given velocities; reverse mode adds adjoints to the vertices, the camera
frame and the lights' positions.

`shadow_camera_kernel` is the term at the camera (shadow lines on what the camera sees);
`shadow_vertex` is the term at a path vertex, called by kernels.boundary's path kernel.
The wedges crossed by medium segments (shadow volumes) are kernels/shadow_volumes.py's.
Not covered: shadow lines seen through delta (smooth) vertices.
"""
import warp as wp

from .bsdf import BSDFs, bsdf_eval
from .camera import Camera, camera_ray
from .constants import BSDF_CONDUCTOR, BSDF_DIELECTRIC, BSDF_NULL, EMITTER_SPOT
from .emitters import Emitters, spot_falloff
from .geometry import Geometry, face_normal, find_face, medium_after, ray_triangle, shading_normal
from .linear import MODE_FORWARD, BoundaryOptions, Linear, MovingVertex
from .media import Media, exp3
from .walk import STUCK_CROSSINGS, WALK_REACHED, walk
from .sampling import cdf_index, coordinate_system, to_local
from .tangents import camera_ray_adjoint, camera_ray_tangent, finite3, hit_adjoint, hit_tangent, project
from .vertex_edges import edge_vertex, scatter_value
from .path_state import VERTEX_SURFACE
from .volpath import Options

SHADOW_CAMERA_SEED = wp.constant(15485863)   # offsets of the seeds of the shadow samples' streams
SHADOW_VERTEX_SEED = wp.constant(32452843)


@wp.struct
class Shadows:
    """The shadow edges of the point and spot lights, and the lights' motion.

    Rows k = (light, edge), built on the host (warp_rte.shadows) from the live positions:
    chosen with probability pdf[k] (∝ the angle the edge subtends at the light)."""
    count: int                            # rows; 0: no term
    light: wp.array(dtype=int)            # (n,) emitter index
    v0: wp.array(dtype=int)               # (n,) edge endpoints, indices into Geometry.vertices
    v1: wp.array(dtype=int)
    cdf: wp.array(dtype=float)            # (n,) inclusive CDF of the rows
    pdf: wp.array(dtype=float)            # (n,) probability of each row
    light_vel: wp.array(dtype=wp.vec3)    # (E,) ṗ of each emitter (forward mode)
    g_light: wp.array(dtype=wp.vec3)      # (E,) ∂loss/∂p (reverse mode, one buffer a launch)
    eps: float                            # side offset on the receiver, relative to |x - p|
    samples: int                          # shadow samples per path vertex (and per medium segment)
    at_vertices: int                      # 1: the term at path vertices (shadow_vertex)
    in_media: int                         # 1: the term along medium segments (kernels/shadow_volumes.py)


@wp.struct
class ShadowPoint:
    """A point on a shadow line (sample_shadow_point): row k's edge point q = a + t (b - a)
    and the receiver point x where the ray from the light through q lands."""
    k: int                  # the row (light, edge)
    face: int               # the receiver's face, -1: the ray met no surface
    t: float
    x: wp.vec3              # on the face, live
    b1: float               # x's barycentrics on the face
    b2: float


# ----------------------------------------------------------------------------- geometry
@wp.func
def shadow_geometry(p: wp.vec3, a: wp.vec3, b: wp.vec3, t: float, x: wp.vec3, n_r: wp.vec3):
    """The shadow line of edge (a, b) from p through the receiver point x (plane normal n_r).

    Returns (N = (a - p) × (b - p), |dx/dt| (the line's speed in the edge parameter t),
    P_r N = N - n_r (n_r·N), the gradient of φ = N·(x - p) in the receiver's plane)."""
    e = b - a
    q = a + t * e
    qp = q - p
    N = wp.cross(a - p, b - p)
    s = wp.length(x - p) / wp.length(qp)
    den = wp.dot(n_r, qp)
    dxdt = s * (e - qp * (wp.dot(n_r, e) / den))
    return N, wp.length(dxdt), N - n_r * wp.dot(n_r, N)


@wp.func
def phi_dot(p: wp.vec3, a: wp.vec3, b: wp.vec3, x: wp.vec3,
            p_dot: wp.vec3, a_dot: wp.vec3, b_dot: wp.vec3, x_dot: wp.vec3) -> float:
    """∂π φ for φ = ((a - p) × (b - p))·(x - p), all four points moving."""
    ap = a - p
    bp = b - p
    xp = x - p
    return (wp.dot(wp.cross(a_dot - p_dot, bp), xp) + wp.dot(wp.cross(ap, b_dot - p_dot), xp)
            + wp.dot(wp.cross(ap, bp), x_dot - p_dot))


@wp.func
def phi_grads(p: wp.vec3, a: wp.vec3, b: wp.vec3, x: wp.vec3):
    """(∂φ/∂a, ∂φ/∂b, ∂φ/∂x, ∂φ/∂p) of phi_dot's φ."""
    ap = a - p
    bp = b - p
    xp = x - p
    ga = wp.cross(bp, xp)
    gb = wp.cross(xp, ap)
    gx = wp.cross(ap, bp)
    return ga, gb, gx, -(ga + gb + gx)


@wp.func
def camera_film_jacobian(cam: Camera, x: wp.vec3, n_r: wp.vec3) -> float:
    """du/dA: film area (pixels²) per receiver area at x (plane normal n_r), for the film
    map `project` (an orthogonal frame): (W H / 4) |n_r·ŵ| / (|x - c|² (ŵ·f)³ |R| |U|)."""
    v = x - cam.frame[0]
    r = wp.length(v)
    w = v / r
    cf = wp.dot(w, cam.frame[3])
    return (0.25 * float(cam.width) * float(cam.height) * wp.abs(wp.dot(n_r, w))
            / (r * r * cf * cf * cf * wp.length(cam.frame[1]) * wp.length(cam.frame[2])))


# ----------------------------------------------------------------------------- sampling
@wp.func
def first_surface(geo: Geometry, o: wp.vec3, d: wp.vec3, t_min: float):
    """First non-null triangle along o + t d beyond t_min: (face or -1, detached t)."""
    face = int(-1)
    t = float(t_min)
    skip = int(-1)
    n = int(0)
    searching = int(1)
    while searching == 1:
        f, th = find_face(geo, o, d, t, 1.0e30, skip)
        searching = 0
        if f >= 0:
            if geo.shape_null[geo.tri_shape[f]] == 1 and n < STUCK_CROSSINGS:
                skip = f
                t = th
                n = n + 1
                searching = 1
            else:
                face = f
                t = th
    return face, t


@wp.func
def shadow_row(sh: Shadows, u: float) -> int:
    """The row k whose inclusive CDF value is the first >= u (binary search): probability sh.pdf[k]."""
    return cdf_index(sh.cdf, 0, sh.count - 1, u)


@wp.func
def sample_shadow_point(geo: Geometry, em: Emitters, sh: Shadows, u: float, u_t: float):
    """A point on a shadow line: row k by its CDF, q = a + t (b - a) with
    t = u_t, and the receiver: the first non-null surface along the ray from the light
    through q, past q.

    Returns a ShadowPoint (face -1: none)."""
    sp = ShadowPoint()
    k = shadow_row(sh, u)
    p = em.position[sh.light[k]]
    a = geo.vertices[sh.v0[k]]
    b = geo.vertices[sh.v1[k]]
    q = a + u_t * (b - a)
    rq = wp.length(q - p)
    dq = (q - p) / rq
    face, th = first_surface(geo, p, dq, rq * (1.0 + 1.0e-5) + 1.0e-6 * geo.scene_scale)
    sp.k = k
    sp.face = face
    sp.t = u_t
    sp.x = p
    if face >= 0:
        ts, b1, b2 = ray_triangle(p, dq, geo.vertices[geo.indices[3 * face + 0]],
                                  geo.vertices[geo.indices[3 * face + 1]],
                                  geo.vertices[geo.indices[3 * face + 2]])
        sp.x = p + ts * dq
        sp.b1 = b1
        sp.b2 = b2
    return sp


@wp.func
def point_light_value(em: Emitters, e: int, x: wp.vec3):
    """What point or spot light e sends to x, I falloff / |x - p|² (RGB), with the unit
    direction wl from x to its position p and r = |x - p|. Returns (value, wl, r)."""
    v = em.position[e] - x
    r = wp.length(v)
    wl = v / r
    I = em.radiance[e] / (r * r)
    if em.type[e] == EMITTER_SPOT:
        I = I * spot_falloff(em, e, wp.transpose(em.frame[e]) * (-wl))
    return I, wl, r


@wp.func
def side_transmittance(geo: Geometry, media: Media, p: wp.vec3, x: wp.vec3, offset: wp.vec3,
                       medium: int, face: int, rng: wp.uint32):
    """T(x⁻, p) - T(x⁺, p), x± = x ± offset: the jump of the transmittance toward the light
    at p across a shadow wedge, from points in `medium` (on `face`, or -1).
    Returns (jump RGB, rng)."""
    T = wp.vec3(0.0)
    for side in range(2):
        sgn = wp.where(side == 0, -1.0, 1.0)
        xs = x + sgn * offset
        vs = p - xs
        rs = wp.length(vs)
        outcome, fo, to, mo, logw, rng = walk(geo, media, xs, vs / rs, medium, face, rs * (1.0 - 1.0e-5), 0, rng)
        if outcome == WALK_REACHED:
            T = T - sgn * exp3(logw)
    return T, rng


@wp.func
def nee_jump(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, sh: Shadows, sp: ShadowPoint,
             wi_view: wp.vec3, medium: int, g_dir: wp.vec3, rng: wp.uint32):
    """F(x⁻) - F(x⁺) for NEE toward the point or spot light of row sp.k at the receiver
    point sp.x (seen from wi_view through `medium`): F = fs|cos| I falloff / |x - p|² ·
    T(x±, p) with x± = x ± δ g_dir in the receiver's plane (δ = sh.eps |x - p|),
    g_dir the unit direction in which φ grows. fs, I, falloff and 1/r² are continuous across
    the line and taken at x; only the transmittance (visibility) is taken on both sides.
    Returns (jump RGB, rng)."""
    e = sh.light[sp.k]
    face = sp.face
    x = sp.x
    b = geo.shape_bsdf[geo.tri_shape[face]]
    I, wl, r = point_light_value(em, e, x)
    n_s = shading_normal(geo, face, sp.b1, sp.b2)
    frame = coordinate_system(n_s)
    f = bsdf_eval(bsdfs, b, to_local(frame, wi_view), to_local(frame, wl))
    jump = wp.vec3(0.0)
    if f[0] + f[1] + f[2] <= 0.0:
        return jump, rng
    if I[0] + I[1] + I[2] <= 0.0:
        return jump, rng
    n_g = face_normal(geo, face)
    lift = n_g * (wp.where(wp.dot(n_g, wl) > 0.0, 1.0, -1.0) * 1.0e-6 * (geo.scene_scale + r))
    T, rng = side_transmittance(geo, media, em.position[e], x + lift, (sh.eps * r) * g_dir,
                                medium_after(geo, face, wl, medium), face, rng)
    return wp.cw_mul(wp.cw_mul(f, I), T), rng


@wp.func
def receiver_ok(bsdfs: BSDFs, geo: Geometry, face: int) -> int:
    """1 where NEE runs at a hit of `face` with a non-delta BSDF."""
    bt = bsdfs.type[geo.shape_bsdf[geo.tri_shape[face]]]
    if bt == BSDF_CONDUCTOR or bt == BSDF_DIELECTRIC or bt == BSDF_NULL:
        return 0
    return 1


# ----------------------------------------------------------------------------- the terms
@wp.func
def shadow_sample_weight(geo: Geometry, em: Emitters, sh: Shadows, sp: ShadowPoint, n_r: wp.vec3, J: float):
    """|dx/dt| J_ξ / |P_r N| / P_k at the shadow point sp (receiver plane normal n_r), and the
    unit direction ĝ in which φ grows along the receiver (the rest of the weight, Y ΔF, is
    the caller's). Returns (weight, ĝ)."""
    k = sp.k
    p = em.position[sh.light[k]]
    a = geo.vertices[sh.v0[k]]
    b = geo.vertices[sh.v1[k]]
    N, speed, g = shadow_geometry(p, a, b, sp.t, sp.x, n_r)
    lg = wp.length(g)
    if lg <= 0.0 or not wp.isfinite(speed):
        return 0.0, wp.vec3(0.0)
    return speed * J / (lg * sh.pdf[k]), g / lg


@wp.func
def wedge_tangent(geo: Geometry, em: Emitters, sh: Shadows, vel: wp.array(dtype=wp.vec3), k: int,
                  x: wp.vec3, x_dot: wp.vec3) -> float:
    """-∂π φ of row k's wedge at the point x moving with ẋ, the edge and the light with
    their velocities (vel (V,), sh.light_vel)."""
    e = sh.light[k]
    return -phi_dot(em.position[e], geo.vertices[sh.v0[k]], geo.vertices[sh.v1[k]], x,
                    sh.light_vel[e], vel[sh.v0[k]], vel[sh.v1[k]], x_dot)


@wp.func
def wedge_adjoint(geo: Geometry, em: Emitters, sh: Shadows, g_vertices: wp.array(dtype=wp.vec3), k: int,
                  x: wp.vec3, s: float) -> wp.vec3:
    """Reverse of wedge_tangent for the adjoint s of its value: adds to the edge's vertices
    (g_vertices (V,)) and the light (sh.g_light); returns the adjoint of x."""
    e = sh.light[k]
    ga, gb, gx, gp = phi_grads(em.position[e], geo.vertices[sh.v0[k]], geo.vertices[sh.v1[k]], x)
    wp.atomic_add(g_vertices, sh.v0[k], -s * ga)
    wp.atomic_add(g_vertices, sh.v1[k], -s * gb)
    wp.atomic_add(sh.g_light, e, -s * gp)
    return -s * gx


@wp.func
def shadow_forward(geo: Geometry, em: Emitters, sh: Shadows, vel: wp.array(dtype=wp.vec3),
                   k: int, face: int, x: wp.vec3, o: wp.vec3, d: wp.vec3, t_hit: float,
                   o_dot: wp.vec3, d_dot: wp.vec3) -> float:
    """-∂π φ at the receiver point x = o + t_hit d on `face`, the ray (o, d) moving with
    (ȯ, ḋ) and the face, edge and light with their velocities."""
    ia = geo.indices[3 * face + 0]
    ib = geo.indices[3 * face + 1]
    ic = geo.indices[3 * face + 2]
    td, x_dot = hit_tangent(o, d, geo.vertices[ia], geo.vertices[ib], geo.vertices[ic], t_hit,
                            o_dot, d_dot, vel[ia], vel[ib], vel[ic])
    return wedge_tangent(geo, em, sh, vel, k, x, x_dot)


@wp.func
def shadow_reverse(geo: Geometry, em: Emitters, sh: Shadows, g_vertices: wp.array(dtype=wp.vec3),
                   k: int, face: int, x: wp.vec3, o: wp.vec3, d: wp.vec3, t_hit: float,
                   s: float):
    """Reverse of shadow_forward for the adjoint s of -∂π φ: adds to the edge's vertices,
    the face's vertices and the light; returns the adjoints (g_o, g_d) of the ray."""
    return hit_adjoint(geo, g_vertices, face, o, d, t_hit, wedge_adjoint(geo, em, sh, g_vertices, k, x, s), 0.0)


@wp.kernel(enable_backward=False)
def shadow_camera_kernel(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, cam: Camera,
                         opt: Options, bopt: BoundaryOptions, sh: Shadows, lin: Linear):
    """Shadow lines seen from the camera: one thread per sample from bopt.sample_begin on,
    bopt.n_camera samples in all; each adds to the pixel that holds its receiver point.

    Forward: lin.image (all pixels) += ∂I/∂π·direction for the velocities lin.vel and
    lin.cam_vel; reverse: lin.adj (all pixels) are the pixel adjoints, and lin.g_vertices
    (V,), lin.g_frame (4,), sh.g_light (E,) get theirs."""
    i = bopt.sample_begin + wp.tid()
    if opt.max_depth <= 1:                         # NEE at the first hit needs depth 0 + 1 < max_depth
        return
    rng = wp.rand_init(int(wp.rand_init(bopt.seed + SHADOW_CAMERA_SEED, 0)), i)
    u = wp.randf(rng)
    u_t = wp.randf(rng)
    sp = sample_shadow_point(geo, em, sh, u, u_t)
    face = sp.face
    x = sp.x
    k = sp.k
    if face < 0:
        return
    if receiver_ok(bsdfs, geo, face) == 0:
        return
    # the film point of x, and whether the camera ray through it reaches x
    q = project(cam, x)
    if not (q[0] >= 0.0 and q[1] >= 0.0 and q[0] < float(cam.width) and q[1] < float(cam.height)):
        return
    px = int(wp.floor(q[0]))
    py = int(wp.floor(q[1]))
    pixel = py * cam.width + px
    o, d = camera_ray(cam, q[0], q[1])
    ia = geo.indices[3 * face + 0]
    ib = geo.indices[3 * face + 1]
    ic = geo.indices[3 * face + 2]
    t_hit, c1, c2 = ray_triangle(o, d, geo.vertices[ia], geo.vertices[ib], geo.vertices[ic])
    if t_hit <= 0.0:
        return
    outcome, fo, to, m, logw, rng = walk(geo, media, o, d, cam.medium, -1, t_hit * (1.0 - 1.0e-5), 0, rng)
    if outcome != WALK_REACHED:
        return
    Y = exp3(logw)
    n_r = face_normal(geo, face)
    wgt, g_dir = shadow_sample_weight(geo, em, sh, sp, n_r, camera_film_jacobian(cam, x, n_r))
    if wgt <= 0.0:
        return
    dF, rng = nee_jump(geo, bsdfs, media, em, sh, sp, -d, m, g_dir, rng)
    W = wp.cw_mul(Y, dF) * (wgt / float(bopt.n_camera))
    if finite3(W) == 0:
        wp.atomic_add(lin.stats, 0, 1)
        return
    if W[0] == 0.0 and W[1] == 0.0 and W[2] == 0.0:
        return
    xh = o + t_hit * d
    if bopt.mode == MODE_FORWARD:
        o_dot = wp.vec3(0.0)
        d_dot = wp.vec3(0.0)
        if bopt.cam_moves == 1:
            o_dot, d_dot = camera_ray_tangent(cam, lin.cam_vel, q[0], q[1])
        wp.atomic_add(lin.image, pixel, W * shadow_forward(geo, em, sh, lin.vel, k, face, xh, o, d, t_hit, o_dot,
                                                           d_dot))
    else:
        g_o, g_d = shadow_reverse(geo, em, sh, lin.g_vertices, k, face, xh, o, d, t_hit, wp.dot(lin.adj[pixel], W))
        camera_ray_adjoint(cam, lin.g_frame, q[0], q[1], g_o, g_d)


@wp.func
def shadow_vertex(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options,
                  bopt: BoundaryOptions, sh: Shadows, lin: Linear, vx: MovingVertex,
                  wi_view: wp.vec3, rng: wp.uint32):
    """Shadow lines seen from the path vertex vx.y (surface or medium, vx.depth events
    before it, throughput vx.beta arriving): `sh.samples` samples, in the direction measure
    of y.

    Forward: returns Σ W (-∂π φ) for the velocities lin.vel, the lights' and ẏ = vx.y_dot.
    Reverse: adds to lin.g_vertices and sh.g_light, and returns the adjoint of y.
    Returns (contribution RGB, g_y, rng)."""
    vel = lin.vel
    g_vertices = lin.g_vertices
    stats = lin.stats
    adj = vx.adj
    kind = vx.kind
    y = vx.y
    beta = vx.beta
    medium = vx.medium
    y_face = vx.face
    depth = vx.depth
    y_dot = vx.y_dot
    contrib = wp.vec3(0.0)
    g_y = wp.vec3(0.0)
    if sh.count == 0 or depth + 2 >= opt.max_depth:    # NEE at x (depth + 1) needs depth + 2 < max_depth
        return contrib, g_y, rng
    ev, scatters = edge_vertex(geo, bsdfs, media, opt, vx, wi_view, 0)   # its BSDF frame, as term (B)'s
    if scatters == 0:
        return contrib, g_y, rng                        # a delta vertex: no direction integral
    inv_m = 1.0 / float(sh.samples)
    for m in range(sh.samples):
        u = wp.randf(rng)
        u_t = wp.randf(rng)
        sp = sample_shadow_point(geo, em, sh, u, u_t)
        k = sp.k
        face = sp.face
        x = sp.x
        if face >= 0 and face != y_face:
            if receiver_ok(bsdfs, geo, face) == 1:
                v = x - y
                r = wp.length(v)
                w = v / r
                f, pdf_w = scatter_value(bsdfs, media, ev, w)
                if f[0] + f[1] + f[2] > 0.0:
                    med = medium
                    if kind == VERTEX_SURFACE:
                        med = medium_after(geo, y_face, w, medium)
                    ia = geo.indices[3 * face + 0]
                    ib = geo.indices[3 * face + 1]
                    ic = geo.indices[3 * face + 2]
                    t_hit, c1, c2 = ray_triangle(y, w, geo.vertices[ia], geo.vertices[ib], geo.vertices[ic])
                    outcome, fo, to, m_x, logw, rng = walk(geo, media, y, w, med, wp.where(kind == VERTEX_SURFACE, y_face, -1),
                                                           t_hit * (1.0 - 1.0e-5), 0, rng)
                    if outcome == WALK_REACHED:
                        Y = wp.cw_mul(wp.cw_mul(beta, f), exp3(logw))
                        n_r = face_normal(geo, face)
                        wgt, g_dir = shadow_sample_weight(geo, em, sh, sp, n_r, wp.abs(wp.dot(n_r, w)) / (r * r))
                        if wgt > 0.0:
                            dF, rng = nee_jump(geo, bsdfs, media, em, sh, sp, -w, m_x, g_dir, rng)
                            W = wp.cw_mul(Y, dF) * (wgt * inv_m)
                            if finite3(W) == 0:
                                wp.atomic_add(stats, 0, 1)
                            elif bopt.mode == MODE_FORWARD:
                                contrib = contrib + W * shadow_forward(geo, em, sh, vel, k, face, y + t_hit * w, y, w,
                                                                       t_hit, y_dot, wp.vec3(0.0))
                            else:
                                g_o, g_d = shadow_reverse(geo, em, sh, g_vertices, k, face, y + t_hit * w, y, w, t_hit,
                                                          wp.dot(adj, W))
                                g_y = g_y + g_o
    return contrib, g_y, rng
