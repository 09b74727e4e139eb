"""The hand-written tangent/adjoint pairs of the boundary kernels, checked directly.

kernels/tangents.py (and the jump's linear form in kernels/vertex_edges.py) write each linear
map J twice: as a tangent (J v) and as an adjoint (Jᵀ w). For random inputs (fixed seed,
several trials) each pair must satisfy ⟨J v, w⟩ = ⟨v, Jᵀ w⟩ to float32 rounding, and each
tangent must match central differences of its primal, taken in float64 on a numpy copy of
the primal (itself checked against the Warp primal at the base point). The jump's linear
form has no primal of its own (it is how term (B) is defined), so only its transpose is
checked.

Measured over these trials: transposes agree to 3e-7 of Σ|terms| (tolerance 2e-5), the
tangents match the differences to 1.1e-5 relative (tolerance 2e-4): the float32 tangents'
own rounding, largest where a ray meets a triangle at a low angle.
"""
import numpy as np
import pytest
import warp as wp

from warp_rte import placement
from warp_rte.kernels.camera import Camera, camera_ray
from warp_rte.kernels.geometry import Geometry, ray_triangle
from warp_rte.kernels.tangents import (camera_ray_adjoint, camera_ray_tangent, edge_point_adjoint,
                                       edge_point_flow, hit_adjoint, hit_tangent, light_flow,
                                       light_flow_adjoint, project, project_adjoint, project_tangent)
from warp_rte.kernels.vertex_edges import EdgeJump, LightHit, jump_adjoint, jump_tangent

TRIALS = 8
DOT_RTOL = 2e-5      # ⟨J v, w⟩ against ⟨v, Jᵀ w⟩, relative to Σ|terms| (float32 rounding)
FD_H = 1e-6          # float64 central differences
FD_RTOL = 2e-4       # float32 tangent against them
PRIMAL_RTOL = 1e-4   # float64 copy of a primal against the float32 Warp primal
W, H = 64, 48        # film of the test cameras


# --------------------------------------------------------------------------- test kernels
@wp.kernel(enable_backward=False)
def camera_pair_kernel(cam: Camera, cam_vel: wp.array(dtype=wp.vec3), x: float, y: float, g_o: wp.vec3,
                       g_d: wp.vec3, tangent: wp.array(dtype=wp.vec3), g_frame: wp.array(dtype=wp.vec3)):
    o_dot, d_dot = camera_ray_tangent(cam, cam_vel, x, y)
    tangent[0] = o_dot
    tangent[1] = d_dot
    camera_ray_adjoint(cam, g_frame, x, y, g_o, g_d)


@wp.kernel(enable_backward=False)
def camera_primal_kernel(cam: Camera, x: float, y: float, out: wp.array(dtype=wp.vec3)):
    o, d = camera_ray(cam, x, y)
    out[0] = o
    out[1] = d


@wp.kernel(enable_backward=False)
def hit_pair_kernel(geo: Geometry, o: wp.vec3, d: wp.vec3, rates: wp.array(dtype=wp.vec3), g_x: wp.vec3,
                    g_t: float, tangent: wp.array(dtype=wp.vec3), g_ray: wp.array(dtype=wp.vec3),
                    g_vertices: wp.array(dtype=wp.vec3)):
    """rates: (ȯ, ḋ, ȧ, ḃ, ċ); tangent: (ẋ, (ṫ, 0, 0)); g_ray: (g_o, g_d)."""
    a = geo.vertices[0]
    b = geo.vertices[1]
    c = geo.vertices[2]
    t, b1, b2 = ray_triangle(o, d, a, b, c)
    t_dot, x_dot = hit_tangent(o, d, a, b, c, t, rates[0], rates[1], rates[2], rates[3], rates[4])
    tangent[0] = x_dot
    tangent[1] = wp.vec3(t_dot, 0.0, 0.0)
    go, gd = hit_adjoint(geo, g_vertices, 0, o, d, t, g_x, g_t)
    g_ray[0] = go
    g_ray[1] = gd


@wp.kernel(enable_backward=False)
def hit_primal_kernel(pts: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)):
    """pts: (o, d, a, b, c); out: (x, (t, 0, 0))."""
    t, b1, b2 = ray_triangle(pts[0], pts[1], pts[2], pts[3], pts[4])
    out[0] = pts[0] + t * pts[1]
    out[1] = wp.vec3(t, 0.0, 0.0)


@wp.kernel(enable_backward=False)
def project_pair_kernel(cam: Camera, cam_vel: wp.array(dtype=wp.vec3), p: wp.vec3, p_dot: wp.vec3,
                        g_q: wp.vec2, tangent: wp.array(dtype=wp.vec2), g_p: wp.array(dtype=wp.vec3),
                        g_frame: wp.array(dtype=wp.vec3)):
    tangent[0] = project_tangent(cam, cam_vel, p, p_dot)
    g_p[0] = project_adjoint(cam, g_frame, p, g_q)


@wp.kernel(enable_backward=False)
def project_primal_kernel(cam: Camera, p: wp.vec3, out: wp.array(dtype=wp.vec2)):
    out[0] = project(cam, p)


@wp.kernel(enable_backward=False)
def edge_point_pair_kernel(vel: wp.array(dtype=wp.vec3), t: float, g: wp.vec3, tangent: wp.array(dtype=wp.vec3),
                           g_vertices: wp.array(dtype=wp.vec3)):
    tangent[0] = edge_point_flow(vel, 0, 1, t)
    edge_point_adjoint(g_vertices, 0, 1, t, g)


@wp.kernel(enable_backward=False)
def light_pair_kernel(geo: Geometry, vel: wp.array(dtype=wp.vec3), b1: float, b2: float, g: wp.vec3,
                      tangent: wp.array(dtype=wp.vec3), g_vertices: wp.array(dtype=wp.vec3)):
    tangent[0] = light_flow(geo, vel, 0, b1, b2)
    light_flow_adjoint(geo, g_vertices, 0, b1, b2, g)


@wp.kernel(enable_backward=False)
def jump_pair_kernel(geo: Geometry, vel: wp.array(dtype=wp.vec3), jump: EdgeJump, y_dot: wp.vec3,
                     adj: wp.vec3, tangent: wp.array(dtype=wp.vec3), g_y: wp.array(dtype=wp.vec3),
                     g_vertices: wp.array(dtype=wp.vec3)):
    tangent[0] = jump_tangent(geo, vel, jump, y_dot)
    g_y[0] = jump_adjoint(geo, g_vertices, jump, adj)


# --------------------------------------------------------------------------- helpers
def vec3s(a):
    return wp.array(np.asarray(a, np.float32).reshape(-1, 3), dtype=wp.vec3, device="cpu")


def out(n, dtype=wp.vec3):
    return wp.zeros(n, dtype=dtype, device="cpu")


def camera(frame, width=W, height=H, near=0.01):
    cam = Camera()
    cam.frame = vec3s(frame)
    cam.width, cam.height, cam.medium, cam.near_clip = width, height, -1, near
    return cam


def random_frame(rng):
    """A camera frame (origin, k_x·right, k_y·up, forward), slightly off orthonormal."""
    axes, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    axes += 0.1 * rng.normal(size=(3, 3))
    return np.stack([rng.normal(size=3), 0.6 * axes[0], 0.45 * axes[1], axes[2]])


def geometry(vertices, faces):
    geo = Geometry()
    geo.vertices = vec3s(vertices)
    geo.indices = wp.array(np.asarray(faces, np.int32).ravel(), dtype=int, device="cpu")
    return geo


def random_hit(rng):
    """A triangle, and a ray from o that hits it at an interior point."""
    tri = rng.normal(size=(3, 3))
    bary = rng.dirichlet([2.0, 2.0, 2.0])
    target = bary @ tri
    o = target + rng.normal(size=3) * 2.0
    d = (target - o) / np.linalg.norm(target - o)
    return tri, o, d


def camera_ray64(frame, x, y, near=0.01):
    """kernels/camera.py camera_ray in float64: (o, d) through film point (x, y)."""
    sx, sy = 2 * x / W - 1, 1 - 2 * y / H
    d = frame[3] + sx * frame[1] + sy * frame[2]
    d = d / np.linalg.norm(d)
    return np.stack([frame[0] + d * (near / (d @ frame[3])), d])


def hit64(pts):
    """The hit of the ray (o, d) on the plane of (a, b, c) in float64: (x, (t, 0, 0))."""
    o, d, a, b, c = pts
    n = np.cross(b - a, c - a)
    t = n @ (a - o) / (n @ d)
    return np.stack([o + t * d, [t, 0.0, 0.0]])


def central_difference(f, x, v):
    return (f(x + FD_H * v) - f(x - FD_H * v)) / (2 * FD_H)


def launch(kernel, inputs):
    wp.launch(kernel, dim=1, inputs=inputs, device="cpu")


def assert_transposes(lhs_terms, rhs_terms, label):
    """⟨J v, w⟩ = ⟨v, Jᵀ w⟩, each side given as arrays whose element-wise products are summed."""
    lhs = sum(float(np.sum(np.float64(a) * np.float64(b))) for a, b in lhs_terms)
    rhs = sum(float(np.sum(np.float64(a) * np.float64(b))) for a, b in rhs_terms)
    scale = sum(float(np.sum(np.abs(np.float64(a) * np.float64(b)))) for a, b in lhs_terms + rhs_terms)
    assert abs(lhs - rhs) <= DOT_RTOL * scale, f"{label}: <Jv, w> = {lhs:.7g}, <v, J^T w> = {rhs:.7g}"


def assert_matches_fd(tangent, fd, label):
    err = np.linalg.norm(np.float64(tangent) - fd) / max(np.linalg.norm(fd), 1e-12)
    assert err < FD_RTOL, f"{label}: tangent {np.ravel(tangent)} vs central difference {np.ravel(fd)} (rel {err:.2e})"


# --------------------------------------------------------------------------- the pairs
@pytest.mark.parametrize("trial", range(TRIALS))
def test_camera_ray_tangent_and_adjoint(trial):
    rng = np.random.default_rng(100 + trial)
    frame = random_frame(rng)
    cam = camera(frame)
    x, y = float(rng.uniform(0, 64)), float(rng.uniform(0, 48))
    v = rng.normal(size=(4, 3))
    g_o, g_d = rng.normal(size=3), rng.normal(size=3)
    tangent, g_frame = out(2), out(4)
    launch(camera_pair_kernel, [cam, vec3s(v), x, y, wp.vec3(*g_o), wp.vec3(*g_d), tangent, g_frame])
    o_dot, d_dot = tangent.numpy()
    assert_transposes([(o_dot, g_o), (d_dot, g_d)], [(v, g_frame.numpy())], "camera_ray")
    ray = out(2)
    launch(camera_primal_kernel, [cam, x, y, ray])
    np.testing.assert_allclose(camera_ray64(frame, x, y), ray.numpy(), rtol=PRIMAL_RTOL, atol=PRIMAL_RTOL)
    fd = central_difference(lambda F: camera_ray64(F, x, y), frame, v)
    assert_matches_fd(tangent.numpy(), fd, "camera_ray_tangent")


@pytest.mark.parametrize("trial", range(TRIALS))
def test_hit_tangent_and_adjoint(trial):
    rng = np.random.default_rng(200 + trial)
    tri, o, d = random_hit(rng)
    rates = rng.normal(size=(5, 3))          # ȯ, ḋ, ȧ, ḃ, ċ
    g_x, g_t = rng.normal(size=3), float(rng.normal())
    tangent, g_ray, g_vertices = out(2), out(2), out(3)
    launch(hit_pair_kernel, [geometry(tri, [0, 1, 2]), wp.vec3(*o), wp.vec3(*d), vec3s(rates),
                             wp.vec3(*g_x), g_t, tangent, g_ray, g_vertices])
    x_dot, (t_dot, _, _) = tangent.numpy()
    assert_transposes([(x_dot, g_x), (t_dot, g_t)],
                      [(rates[:2], g_ray.numpy()), (rates[2:], g_vertices.numpy())], "hit")
    pts = np.concatenate([[o, d], tri])
    hit = out(2)
    launch(hit_primal_kernel, [vec3s(pts), hit])
    np.testing.assert_allclose(hit64(pts), hit.numpy(), rtol=PRIMAL_RTOL, atol=PRIMAL_RTOL)
    assert_matches_fd(tangent.numpy(), central_difference(hit64, pts, rates), "hit_tangent")


@pytest.mark.parametrize("trial", range(TRIALS))
def test_project_tangent_and_adjoint(trial):
    rng = np.random.default_rng(300 + trial)
    frame = random_frame(rng)
    cam = camera(frame)
    # a point in front of the camera, inside the field of view
    p = frame[0] + 3.0 * frame[3] + rng.uniform(-1, 1) * frame[1] + rng.uniform(-1, 1) * frame[2]
    p_dot, v = rng.normal(size=3), rng.normal(size=(4, 3))
    g_q = rng.normal(size=2)
    tangent, g_p, g_frame = out(1, wp.vec2), out(1), out(4)
    launch(project_pair_kernel, [cam, vec3s(v), wp.vec3(*p), wp.vec3(*p_dot), wp.vec2(*g_q), tangent, g_p, g_frame])
    assert_transposes([(tangent.numpy(), g_q)], [(p_dot, g_p.numpy()), (v, g_frame.numpy())], "project")
    q = out(1, wp.vec2)
    launch(project_primal_kernel, [cam, wp.vec3(*p), q])
    q64 = (lambda x: placement.project(x[4:5], x[:4], W, H))          # x: (frame, p) stacked
    np.testing.assert_allclose(q64(np.vstack([frame, p])), q.numpy(), rtol=PRIMAL_RTOL, atol=1e-3)
    fd = central_difference(q64, np.vstack([frame, p]), np.vstack([v, p_dot]))
    assert_matches_fd(tangent.numpy(), fd, "project_tangent")


@pytest.mark.parametrize("trial", range(TRIALS))
def test_edge_point_flow_and_adjoint(trial):
    rng = np.random.default_rng(600 + trial)
    ends, t = rng.normal(size=(2, 3)), float(rng.uniform())
    vel, g = rng.normal(size=(2, 3)), rng.normal(size=3)
    tangent, g_vertices = out(1), out(2)
    launch(edge_point_pair_kernel, [vec3s(vel), t, wp.vec3(*g), tangent, g_vertices])
    assert_transposes([(tangent.numpy(), g)], [(vel, g_vertices.numpy())], "edge_point_flow")
    point = (lambda V: V[0] + t * (V[1] - V[0]))                     # the edge point, float64
    assert_matches_fd(tangent.numpy()[0], central_difference(point, ends, vel), "edge_point_flow")


@pytest.mark.parametrize("trial", range(TRIALS))
def test_light_flow_and_adjoint(trial):
    rng = np.random.default_rng(400 + trial)
    tri = rng.normal(size=(3, 3))
    b1, b2 = rng.dirichlet([2.0, 2.0, 2.0])[1:]
    vel, g = rng.normal(size=(3, 3)), rng.normal(size=3)
    tangent, g_vertices = out(1), out(3)
    launch(light_pair_kernel, [geometry(tri, [0, 1, 2]), vec3s(vel), float(b1), float(b2), wp.vec3(*g),
                               tangent, g_vertices])
    assert_transposes([(tangent.numpy(), g)], [(vel, g_vertices.numpy())], "light_flow")
    point = (lambda V: (1 - b1 - b2) * V[0] + b1 * V[1] + b2 * V[2])      # the light point, float64
    assert_matches_fd(tangent.numpy()[0], central_difference(point, tri, vel), "light_flow")


@pytest.mark.parametrize("trial", range(TRIALS))
def test_jump_tangent_and_adjoint(trial):
    """The edge sample's linear form: edge point on (v0, v1), both NEE light points on a
    triangle each, RGB weights; vertices 0-1 the edge, 2-4 and 5-7 the light faces."""
    rng = np.random.default_rng(500 + trial)
    V = rng.normal(size=(8, 3))
    geo = geometry(V, [2, 3, 4, 5, 6, 7])
    jump = EdgeJump()
    n = rng.normal(size=3)
    jump.n = wp.vec3(*(n / np.linalg.norm(n)))
    jump.v0, jump.v1 = 0, 1
    jump.t, jump.r = float(rng.uniform()), float(rng.uniform(0.5, 2.0))
    jump.W, jump.W_m, jump.W_p = (wp.vec3(*rng.normal(size=3)) for _ in range(3))
    for side, face in (("light_m", 0), ("light_p", 1)):
        h = LightHit()
        h.value = wp.vec3(0.0)
        h.face = face
        h.r = float(rng.uniform(0.5, 2.0))
        h.b1, h.b2 = (float(b) for b in rng.dirichlet([2.0, 2.0, 2.0])[1:])
        setattr(jump, side, h)
    vel, y_dot, adj = rng.normal(size=(8, 3)), rng.normal(size=3), rng.normal(size=3)
    tangent, g_y, g_vertices = out(1), out(1), out(8)
    launch(jump_pair_kernel, [geo, vec3s(vel), jump, wp.vec3(*y_dot), wp.vec3(*adj), tangent, g_y, g_vertices])
    assert_transposes([(tangent.numpy(), adj)], [(vel, g_vertices.numpy()), (y_dot, g_y.numpy())], "jump")
