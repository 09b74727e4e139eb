"""The hard shadows of point and spot lights (kernels/shadows.py, docs/shadows.md).

Unit checks: each hand-written Jacobian and velocity of the shadow term against central
finite differences of the plain geometry (numpy, float64), in the measures the estimator
integrates in: the film for the camera, directions for a path vertex.

Statistical checks: a cube's shadow under a spot light on a floor, the derivative of the
image sum and of tiles by the light's and the occluder's translation, against central
finite differences of the render with common random numbers (the same seed on both
sides), z-scores from standard errors measured over fixed seeds on both sides. The
interior term alone (boundary=False) must fail the same comparison.
"""
import warnings

import numpy as np
import pytest
import warp as wp

import warp_rte as wr
from warp_rte.kernels import shadows as S
from warp_rte.kernels.camera import Camera
from warp_rte.kernels.tangents import project
from warp_rte.boundary import BoundaryTerms, velocities
from warp_rte.upload import DeviceScene

RNG = np.random.default_rng(7)


# --------------------------------------------------------------------------- unit checks
@wp.kernel
def _geometry_kernel(p: wp.array(dtype=wp.vec3), a: wp.array(dtype=wp.vec3), b: wp.array(dtype=wp.vec3),
                     t: wp.array(dtype=float), x: wp.array(dtype=wp.vec3), n: wp.array(dtype=wp.vec3),
                     speed: wp.array(dtype=float), g: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    N, s, gA = S.shadow_geometry(p[i], a[i], b[i], t[i], x[i], n[i])
    speed[i] = s
    g[i] = gA


@wp.kernel
def _phi_kernel(p: wp.array(dtype=wp.vec3), a: wp.array(dtype=wp.vec3), b: wp.array(dtype=wp.vec3),
                x: wp.array(dtype=wp.vec3), pd: wp.array(dtype=wp.vec3), ad: wp.array(dtype=wp.vec3),
                bd: wp.array(dtype=wp.vec3), xd: wp.array(dtype=wp.vec3),
                dot: wp.array(dtype=float), grads: wp.array(dtype=float)):
    i = wp.tid()
    dot[i] = S.phi_dot(p[i], a[i], b[i], x[i], pd[i], ad[i], bd[i], xd[i])
    ga, gb, gx, gp = S.phi_grads(p[i], a[i], b[i], x[i])
    grads[i] = wp.dot(ga, ad[i]) + wp.dot(gb, bd[i]) + wp.dot(gx, xd[i]) + wp.dot(gp, pd[i])


@wp.kernel
def _film_kernel(cam: Camera, x: wp.array(dtype=wp.vec3), n: wp.array(dtype=wp.vec3),
                 J: wp.array(dtype=float), q: wp.array(dtype=wp.vec2)):
    i = wp.tid()
    J[i] = S.camera_film_jacobian(cam, x[i], n[i])
    q[i] = project(cam, x[i])


def _v3(a):
    return wp.array(np.asarray(a, np.float32), dtype=wp.vec3, device="cpu")


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _plane_hit(o, d, n, c):
    """o + s d on the plane n·(x - c) = 0 (rows)."""
    s = np.einsum("ij,ij->i", n, c - o) / np.einsum("ij,ij->i", n, d)
    return o + s[:, None] * d


def _configs(m=16):
    """m random (p, a, b, t, receiver plane (n, c)) with the receiver beyond the edge."""
    p = RNG.normal(size=(m, 3)) * 0.3 + [0, 0, 3]
    a = RNG.normal(size=(m, 3)) * 0.4 + [0, 0, 1.2]
    b = a + RNG.normal(size=(m, 3)) * 0.5
    t = RNG.uniform(0.1, 0.9, m)
    n = _unit(RNG.normal(size=(m, 3)) * 0.3 + [0, 0, 1])
    c = RNG.normal(size=(m, 3)) * 0.2
    return p, a, b, t, n, c


def _shadow_point(p, a, b, t, n, c):
    q = a + t[:, None] * (b - a)
    return _plane_hit(p, q - p, n, c)


def _run_geometry(p, a, b, t, x, n):
    m = len(p)
    speed = wp.zeros(m, dtype=float, device="cpu")
    g = wp.zeros(m, dtype=wp.vec3, device="cpu")
    wp.launch(_geometry_kernel, dim=m, device="cpu",
              inputs=[_v3(p), _v3(a), _v3(b), wp.array(t.astype(np.float32), device="cpu"), _v3(x), _v3(n)],
              outputs=[speed, g])
    return speed.numpy().astype(np.float64), g.numpy().astype(np.float64)


def test_shadow_line_speed_matches_finite_differences():
    """|dx/dt|: the speed of the shadow point on the receiver per unit edge parameter."""
    p, a, b, t, n, c = _configs()
    x = _shadow_point(p, a, b, t, n, c)
    h = 1e-5
    fd = np.linalg.norm(_shadow_point(p, a, b, t + h, n, c) - _shadow_point(p, a, b, t - h, n, c), axis=1) / (2 * h)
    speed, g = _run_geometry(p, a, b, t, x, n)
    np.testing.assert_allclose(speed, fd, rtol=2e-4)
    # P_r N lies in the receiver's plane and across the shadow line
    T = _shadow_point(p, a, b, t + h, n, c) - _shadow_point(p, a, b, t - h, n, c)
    assert np.abs(np.einsum("ij,ij->i", g, n)).max() < 1e-4 * np.abs(g).max()
    assert np.abs(np.einsum("ij,ij->i", _unit(g), _unit(T))).max() < 1e-3


def test_phi_tangent_and_adjoint_match_finite_differences():
    """∂π φ (forward) and the gradients of φ (reverse), for all four points moving."""
    m = 16
    P = [RNG.normal(size=(m, 3)) for _ in range(4)]          # p, a, b, x
    V = [RNG.normal(size=(m, 3)) for _ in range(4)]          # their velocities

    def phi(pts):
        p, a, b, x = pts
        return np.einsum("ij,ij->i", np.cross(a - p, b - p), x - p)

    h = 1e-6
    fd = (phi([u + h * v for u, v in zip(P, V)]) - phi([u - h * v for u, v in zip(P, V)])) / (2 * h)
    dot = wp.zeros(m, dtype=float, device="cpu")
    grads = wp.zeros(m, dtype=float, device="cpu")
    wp.launch(_phi_kernel, dim=m, device="cpu", inputs=[*map(_v3, P), *map(_v3, V)], outputs=[dot, grads])
    np.testing.assert_allclose(dot.numpy(), fd, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(grads.numpy(), fd, rtol=1e-4, atol=1e-5)


def test_normal_velocity_of_the_shadow_line():
    """-∂π φ / |P_r N| is the speed of the shadow line across itself on the receiver, when
    the light and the edge move: against the line rebuilt from the moved points."""
    p, a, b, t, n, c = _configs()
    x = _shadow_point(p, a, b, t, n, c)
    vp, va, vb = (RNG.normal(size=(len(p), 3)) for _ in range(3))
    speed, g = _run_geometry(p, a, b, t, x, n)
    N = np.cross(a - p, b - p)
    phidot = (np.einsum("ij,ij->i", np.cross(va - vp, b - p), x - p)
              + np.einsum("ij,ij->i", np.cross(a - p, vb - vp), x - p) - np.einsum("ij,ij->i", N, vp))
    v_n = -phidot / np.linalg.norm(g, axis=1)
    h = 1e-5
    moved = []
    for sgn in (1, -1):
        p2, a2, b2 = p + sgn * h * vp, a + sgn * h * va, b + sgn * h * vb
        # the new shadow line: the receiver plane cut by the plane (p2, a2, b2); its
        # distance from x along ĝ (the unit normal of the line in the receiver's plane)
        N2 = _unit(np.cross(a2 - p2, b2 - p2))
        gh = _unit(g)
        s = -np.einsum("ij,ij->i", N2, x - p2) / np.einsum("ij,ij->i", N2, gh)
        moved.append(s)
    fd = (moved[0] - moved[1]) / (2 * h)
    np.testing.assert_allclose(v_n, fd, rtol=1e-3, atol=1e-5)


def test_direction_measure_weight():
    """|dω/dt| / |∇_ω φ| = |dx/dt| (|n·ω| / r²) / |P_r N| at a vertex y: both sides by
    finite differences of ω(t) and of φ(x(ω)) on the sphere around y."""
    p, a, b, t, n, c = _configs()
    x = _shadow_point(p, a, b, t, n, c)
    y = RNG.normal(size=(len(p), 3)) * 0.5 + [2.0, -2.0, 2.5]
    speed, g = _run_geometry(p, a, b, t, x, n)
    v = x - y
    r = np.linalg.norm(v, axis=1)
    w = v / r[:, None]
    J = np.abs(np.einsum("ij,ij->i", n, w)) / r ** 2
    ours = speed * J / np.linalg.norm(g, axis=1)
    h = 1e-5
    dw = (_unit(_shadow_point(p, a, b, t + h, n, c) - y) - _unit(_shadow_point(p, a, b, t - h, n, c) - y)) / (2 * h)
    N = np.cross(a - p, b - p)

    def phi_of(wd):
        return np.einsum("ij,ij->i", N, _plane_hit(y, wd, n, c) - p)

    # two tangent directions of the sphere at ω
    e1 = _unit(np.cross(w, [[0.3, 0.5, 0.8]]))
    e2 = np.cross(w, e1)
    grad = np.stack([(phi_of(_unit(w + h * e)) - phi_of(_unit(w - h * e))) / (2 * h) for e in (e1, e2)], 1)
    fd = np.linalg.norm(dw, axis=1) / np.linalg.norm(grad, axis=1)
    np.testing.assert_allclose(ours, fd, rtol=1e-3)


def _camera_scene(res=48):
    return wr.load_dict({"type": "scene", "camera": {
        "type": "perspective", "fov": 50,
        "to_world": {"lookat": {"origin": [0.4, -3.0, 3.5], "target": [0, 0, 0], "up": [0, 0, 1]}},
        "film": {"type": "hdrfilm", "width": res, "height": res // 2 * 3 // 2}},
        "floor": {"type": "rectangle", "bsdf": {"type": "diffuse"}}})


def test_film_jacobian_and_film_measure_weight():
    """du/dA of the camera (film pixels² per receiver area), by finite differences of
    `project` over a square on the receiver; and |du/dt| / |∇_u φ| = |dx/dt| J / |P_r N|
    with u(t) = project(x(t)) and φ(x(u)) on the camera ray through u."""
    ds = DeviceScene(_camera_scene())
    ds.place()
    cam = ds.camera
    frame = cam.frame.numpy().astype(np.float64)
    W, H = cam.width, cam.height
    m = 12
    x = np.column_stack([RNG.uniform(-0.8, 0.8, m), RNG.uniform(-0.8, 0.8, m), np.zeros(m)])
    n = _unit(RNG.normal(size=(m, 3)) * 0.3 + [0, 0, 1])
    h = 1e-3
    t1 = _unit(np.cross(n, [[0.2, 0.9, 0.1]]))
    t2 = np.cross(n, t1)

    def film(pts):                 # project() in float64 (kernels.boundary.project's formula)
        v = pts - frame[0]
        lam = v @ frame[3]
        sx = (v @ frame[1]) / (lam * (frame[1] @ frame[1]))
        sy = (v @ frame[2]) / (lam * (frame[2] @ frame[2]))
        return np.column_stack([(sx + 1) * 0.5 * W, (1 - sy) * 0.5 * H])

    J = wp.zeros(m, dtype=float, device="cpu")
    q = wp.zeros(m, dtype=wp.vec2, device="cpu")
    wp.launch(_film_kernel, dim=m, device="cpu", inputs=[cam, _v3(x), _v3(n)], outputs=[J, q])
    np.testing.assert_allclose(q.numpy(), film(x), rtol=1e-4, atol=1e-3)
    d1 = (film(x + h * t1) - film(x - h * t1)) / (2 * h)
    d2 = (film(x + h * t2) - film(x - h * t2)) / (2 * h)
    fd = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    np.testing.assert_allclose(J.numpy(), fd, rtol=1e-3)

    # the film-measure weight of a shadow line through these points
    p = np.tile([0.3, 0.2, 3.0], (m, 1))
    a = x + (p - x) * 0.6 + RNG.normal(size=(m, 3)) * 0.1
    b = a + _unit(RNG.normal(size=(m, 3))) * 0.3
    # t of the edge point whose shadow is nearest x: a plane through p, a, b contains x only
    # approximately, so rebuild x as the shadow point of that edge at t = 0.5
    t = np.full(m, 0.5)
    c = x.copy()
    xs = _shadow_point(p, a, b, t, n, c)
    speed, g = _run_geometry(p, a, b, t, xs, n)
    wp.launch(_film_kernel, dim=m, device="cpu", inputs=[cam, _v3(xs), _v3(n)], outputs=[J, q])
    ours = speed * J.numpy().astype(np.float64) / np.linalg.norm(g, axis=1)
    du = (film(_shadow_point(p, a, b, t + 1e-5, n, c)) - film(_shadow_point(p, a, b, t - 1e-5, n, c))) / 2e-5
    N = np.cross(a - p, b - p)
    u0 = film(xs)

    def phi_at(u):                 # the camera ray through film point u, cut by the receiver plane
        sx = 2 * u[:, 0] / W - 1
        sy = 1 - 2 * u[:, 1] / H
        d = frame[3] + sx[:, None] * frame[1] + sy[:, None] * frame[2]
        return np.einsum("ij,ij->i", N, _plane_hit(np.tile(frame[0], (m, 1)), d, n, c) - p)

    hu = 1e-4
    grad = np.stack([(phi_at(u0 + hu * e) - phi_at(u0 - hu * e)) / (2 * hu) for e in np.eye(2)], 1)
    fd = np.linalg.norm(du, axis=1) / np.linalg.norm(grad, axis=1)
    np.testing.assert_allclose(ours, fd, rtol=2e-3)


# --------------------------------------------------------------------------- against FD
def spot_shadow(res=16, max_depth=2):
    """A cube's shadow under a spot light on a diffuse floor, seen from above."""
    return wr.load_dict({
        "type": "scene", "integrator": {"type": "path", "max_depth": max_depth},
        "camera": {"type": "perspective", "fov": 45,
                   "to_world": {"lookat": {"origin": [0, -3.0, 3.5], "target": [0, 0, 0], "up": [0, 0, 1]}},
                   "film": {"type": "hdrfilm", "width": res, "height": res}},
        "floor": {"type": "rectangle", "to_world": {"scale": [3, 3, 1]},
                  "bsdf": {"type": "diffuse", "reflectance": 0.6}},
        "occluder": {"type": "cube", "to_world": [{"scale": [0.3, 0.3, 0.3]}, {"translate": [0.1, 0, 0.8]}],
                     "bsdf": {"type": "diffuse", "reflectance": 0.5}},
        "light": {"type": "spot", "intensity": 20.0, "cutoff_angle": 50, "beam_width": 35,
                  "to_world": {"lookat": {"origin": [0.3, 0.2, 2.5], "target": [0, 0, 0], "up": [0, 1, 0]}}}})


def wall_shadow(res=16):
    """The same kind of shadow next to a diffuse wall, max_depth 3: the wall and the floor
    also see the floor's shadow lines after one bounce (the term at path vertices)."""
    return wr.load_dict({
        "type": "scene", "integrator": {"type": "path", "max_depth": 3},
        "camera": {"type": "perspective", "fov": 50,
                   "to_world": {"lookat": {"origin": [0, -3.5, 1.2], "target": [0, 1.0, 0.8], "up": [0, 0, 1]}},
                   "film": {"type": "hdrfilm", "width": res, "height": res}},
        "floor": {"type": "rectangle", "to_world": {"scale": [3, 3, 1]},
                  "bsdf": {"type": "diffuse", "reflectance": 0.8}},
        "wall": {"type": "rectangle", "to_world": [{"scale": [3, 1.5, 1]}, {"rotate": {"axis": [1, 0, 0], "angle": 90}},
                                                   {"translate": [0, 1.2, 1.5]}],
                 "bsdf": {"type": "diffuse", "reflectance": 0.8}},
        "occluder": {"type": "cube", "to_world": [{"scale": [0.3, 0.3, 0.3]}, {"translate": [0.0, 0.4, 0.7]}],
                     "bsdf": {"type": "diffuse", "reflectance": 0.5}},
        "light": {"type": "spot", "intensity": 20.0, "cutoff_angle": 60, "beam_width": 45,
                  "to_world": {"lookat": {"origin": [0.2, 0.0, 2.2], "target": [0, 0.4, 0], "up": [0, 1, 0]}}}})


def fd_stats(scene, name, d, h, spp, seeds, tile):
    """(image sums, tile sums) of central differences, channel 0, common random numbers."""
    v0 = np.asarray(scene.params[name], np.float64).copy()
    sums, tiles = [], []
    try:
        for s in seeds:
            scene.params[name] = v0 + h * d
            ip = wr.render(scene, spp=spp, seed=s)[..., 0].astype(np.float64)
            scene.params[name] = v0 - h * d
            im = wr.render(scene, spp=spp, seed=s)[..., 0].astype(np.float64)
            img = (ip - im) / (2 * h)
            sums.append(img.sum())
            tiles.append(_tiles(img, tile))
    finally:
        scene.params[name] = v0
    return np.array(sums), np.array(tiles)


def our_stats(scene, name, d, seeds, tile, **kw):
    sums, tiles = [], []
    for s in seeds:
        img = wr.derivative_image(scene, name, direction=d, seed=s, **kw)[..., 0].astype(np.float64)
        sums.append(img.sum())
        tiles.append(_tiles(img, tile))
    return np.array(sums), np.array(tiles)


def _tiles(img, tile):
    H, W = img.shape
    return img.reshape(H // tile, tile, W // tile, tile).sum(axis=(1, 3)).ravel()


def _z(a, b):
    """z-scores of mean(a) - mean(b) (last axis: quantities) from per-seed standard errors."""
    se2 = a.var(axis=0, ddof=1) / len(a) + b.var(axis=0, ddof=1) / len(b)
    return (a.mean(axis=0) - b.mean(axis=0)) / np.sqrt(se2 + 1e-30)


def _report(label, ours, fd):
    print(f"{label}: ours {ours[0].mean():.3f} ± {ours[0].std(ddof=1) / np.sqrt(len(ours[0])):.3f}, "
          f"FD {fd[0].mean():.3f} ± {fd[0].std(ddof=1) / np.sqrt(len(fd[0])):.3f}, z = {_z(ours[0], fd[0]):.2f}; "
          f"tiles z = {np.round(_z(ours[1], fd[1]), 2).tolist()}")


# light: down toward the cube (the shadow grows) and sideways; occluder: up toward the light
CASES = [("light.translate", (0.3, 0.0, -1.0)), ("occluder.translate", (0.3, 0.0, 1.0))]


@pytest.mark.parametrize("name,direction", CASES + [("camera.translate", (0.3, 0.2, 0.5)),
                                                    ("floor.translate", (0.0, 0.0, 1.0))])
def test_spot_shadow_derivative_matches_finite_differences(name, direction):
    """∂/∂π of the image sum and of the four 8x8 tiles, with the shadow on the floor seen
    by the camera, for the light's, the occluder's, the camera's and the receiver's motion;
    boundary=False (the interior term alone) fails the same comparison."""
    scene = spot_shadow(16)
    d = np.asarray(direction, np.float64)
    fd = fd_stats(scene, name, d, 1e-2, 1024, range(100, 108), 8)
    ours = our_stats(scene, name, d, range(8), 8, spp=4, sppe=64, sppse=2)
    _report(name, ours, fd)
    assert abs(_z(ours[0], fd[0])) < 4.0
    assert np.all(np.abs(_z(ours[1], fd[1])) < 4.0)
    interior = our_stats(scene, name, d, range(4), 8, spp=4, boundary=False)
    _report(name + ", boundary=False", interior, fd)
    assert abs(_z(interior[0], fd[0])) > 6.0 or np.abs(_z(interior[1], fd[1])).max() > 6.0


@pytest.mark.parametrize("name,direction", CASES)
def test_shadow_seen_after_a_bounce_matches_finite_differences(name, direction):
    """The wall scene at max_depth 3: the floor's shadow lines are also seen from the wall
    and the floor after a bounce (the term at path vertices, measured here on its own)."""
    scene = wall_shadow(16)
    d = np.asarray(direction, np.float64)
    fd = fd_stats(scene, name, d, 5e-3, 1024, range(100, 108), 8)
    ours = our_stats(scene, name, d, range(8), 8, spp=8, sppe=32, sppse=16)
    _report(name, ours, fd)
    assert abs(_z(ours[0], fd[0])) < 4.0
    assert np.all(np.abs(_z(ours[1], fd[1])) < 4.0)
    ds = DeviceScene(scene, grad_params={name})
    ds.place()
    part = np.array([BoundaryTerms(ds, [name], s, 32, 16, 1, terms=("shadow_vertex",))
                     .derivative_image_from(velocities(ds, name, d))[..., 0].sum() for s in range(8)])
    print(f"{name}: the term at path vertices {part.mean():.3f} ± {part.std(ddof=1) / np.sqrt(8):.3f}")
    assert abs(part.mean()) > 4.0 * part.std(ddof=1) / np.sqrt(8), "the term at path vertices should not vanish here"


@pytest.mark.parametrize("name,direction", CASES)
def test_gradient_equals_adjoint_weighted_derivative_image(name, direction):
    """Reverse (gradient) and forward (derivative_image) mode run the same shadow samples,
    at the camera and at path vertices: gradient·direction = Σ adjoint · derivative image."""
    scene = wall_shadow(8)
    adj = np.random.default_rng(2).random((8, 8, 3)).astype(np.float32)
    g = wr.gradient(scene, adj, [name], spp=2, seed=5, sppe=8, sppse=4)[name]
    img = wr.derivative_image(scene, name, direction=direction, spp=2, seed=5, sppe=8, sppse=4)
    lhs = float(np.sum(np.asarray(g) * np.asarray(direction)))
    assert np.isclose(lhs, float(np.sum(adj * img)), rtol=1e-4, atol=1e-5), (lhs, float(np.sum(adj * img)))


def test_light_poses_are_accepted_and_media_do_not_warn():
    """No error for the poses of point and spot lights with boundary=True, and no warning,
    with or without media: their shadow volumes in homogeneous and in grid media are
    covered (tests/test_shadow_volumes.py)."""
    scene = spot_shadow(8)

    def fog(interior):
        return wr.load_dict({
            "type": "scene", "integrator": {"type": "volpath", "max_depth": 3},
            "camera": {"type": "perspective", "film": {"type": "hdrfilm", "width": 4, "height": 4},
                       "to_world": {"lookat": {"origin": [0, -3, 3], "target": [0, 0, 0], "up": [0, 0, 1]}}},
            "floor": {"type": "rectangle", "bsdf": {"type": "diffuse"}},
            "box": {"type": "cube", "to_world": {"scale": [0.5, 0.5, 0.5]}, "bsdf": {"type": "null"},
                    "interior": interior},
            "light": {"type": "point", "position": [0, 0, 2], "intensity": 5.0}})

    grid = {"type": "heterogeneous", "id": "smoke", "albedo": 0.5,
            "sigma_t": {"type": "gridvolume", "data": np.full((3, 3, 3), 1.0, np.float32)}}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        wr.derivative_image(scene, "light.translate", direction=(1, 0, 0), spp=1, sppe=1, sppse=1)
        wr.derivative_image(scene, "light.rotate", direction=(0.1, 0, 0), spp=1, sppe=1, sppse=1)
        wr.derivative_image(scene, "occluder.translate", direction=(1, 0, 0), spp=1, sppe=1, sppse=1)
        for interior in ({"type": "homogeneous", "sigma_t": 1.0, "albedo": 0.5}, grid):
            wr.derivative_image(fog(interior), "light.translate", direction=(1, 0, 0), spp=1, sppe=1, sppse=1)
