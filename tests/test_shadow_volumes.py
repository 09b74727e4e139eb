"""The shadow volumes of point and spot lights in media (kernels/shadow_volumes.py,
docs/shadows.md, "Shadow volumes in media").

Unit checks: where a line crosses a shadow wedge, and how fast that crossing moves
(ṫ* = -∂π φ / (N·d)), against float64 finite differences of the plain geometry; lines that
pass beside the wedge or between the light and the edge do not cross it.

Statistical checks: a spot light above a fog box shines on a thin occluder inside it; the
shadow volume below the occluder is seen by the camera through the fog (homogeneous, and
a density grid). The derivative of the image sum and of four tiles by the light's, the
occluder's and the camera's translation, against
central finite differences with common random numbers, z-scores from per-seed standard
errors; the same estimate without the new term fails the comparison.
"""
import warnings

import numpy as np
import pytest
import warp as wp

import warp_rte as wr
from warp_rte.boundary import BoundaryTerms, velocities
from warp_rte.kernels import shadow_volumes as SV
from warp_rte.kernels import shadows as S
from warp_rte.upload import DeviceScene

from test_point_shadows import _report, _tiles, _z, fd_stats, our_stats

RNG = np.random.default_rng(11)


@wp.kernel
def _crossing_kernel(pts: wp.array2d(dtype=wp.vec3), vel: wp.array2d(dtype=wp.vec3),
                     t: wp.array(dtype=float), t_dot: wp.array(dtype=float), hit: wp.array(dtype=int)):
    """Rows: (p, a, b, o, d) and their velocities; t*, ṫ* = -∂π φ(x*) / (N·d), hit."""
    i = wp.tid()
    p = pts[i, 0]
    a = pts[i, 1]
    b = pts[i, 2]
    o = pts[i, 3]
    d = pts[i, 4]
    ts, nd, h = SV.wedge_crossing(p, a, b, o, d)
    t[i] = ts
    hit[i] = h
    if h == 1:
        x_dot = vel[i, 3] + ts * vel[i, 4]
        t_dot[i] = -S.phi_dot(p, a, b, o + ts * d, vel[i, 0], vel[i, 1], vel[i, 2], x_dot) / nd


def _crossings(pts, vel):
    m = len(pts)
    t = wp.zeros(m, dtype=float, device="cpu")
    td = wp.zeros(m, dtype=float, device="cpu")
    hit = wp.zeros(m, dtype=int, device="cpu")
    wp.launch(_crossing_kernel, dim=m, device="cpu",
              inputs=[wp.array(pts.astype(np.float32), dtype=wp.vec3, device="cpu"),
                      wp.array(vel.astype(np.float32), dtype=wp.vec3, device="cpu")], outputs=[t, td, hit])
    return t.numpy().astype(np.float64), td.numpy().astype(np.float64), hit.numpy()


def _plane_t(pts):
    """t* of the line o + t d on the plane through p, a, b (float64)."""
    p, a, b, o, d = (pts[:, j] for j in range(5))
    N = np.cross(a - p, b - p)
    return -np.einsum("ij,ij->i", N, o - p) / np.einsum("ij,ij->i", N, d)


def _lines(m, s_range, u_range):
    """m lines through x = p + s (q - p), q = a + u (b - a), and their crossing t0."""
    p = RNG.normal(size=(m, 3)) * 0.3 + [0, 0, 3]
    a = RNG.normal(size=(m, 3)) * 0.4 + [0, 0, 1.2]
    b = a + RNG.normal(size=(m, 3)) * 0.5
    u = RNG.uniform(*u_range, m)
    s = RNG.uniform(*s_range, m)
    x = p + s[:, None] * (a + u[:, None] * (b - a) - p)
    d = RNG.normal(size=(m, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t0 = RNG.uniform(0.5, 2.0, m)
    return np.stack([p, a, b, x - t0[:, None] * d, d], 1), t0


def test_wedge_crossing_and_its_velocity_match_finite_differences():
    """t* where the line meets the wedge, and ṫ* for all of p, a, b, o, d moving."""
    pts, t0 = _lines(16, (1.2, 3.0), (0.05, 0.95))
    vel = RNG.normal(size=pts.shape)
    t, t_dot, hit = _crossings(pts, vel)
    assert np.all(hit == 1)
    np.testing.assert_allclose(t, t0, rtol=1e-4, atol=1e-4)
    h = 1e-6
    fd = (_plane_t(pts + h * vel) - _plane_t(pts - h * vel)) / (2 * h)
    np.testing.assert_allclose(t_dot, fd, rtol=2e-3, atol=2e-3)


@pytest.mark.parametrize("s_range,u_range", [((0.1, 0.9), (0.05, 0.95)),     # between the light and the edge
                                             ((1.2, 3.0), (1.1, 2.0)),       # beside the ray p -> b
                                             ((1.2, 3.0), (-1.0, -0.1))])    # beside the ray p -> a
def test_lines_beside_the_wedge_do_not_cross_it(s_range, u_range):
    pts, t0 = _lines(16, s_range, u_range)
    t, t_dot, hit = _crossings(pts, np.zeros_like(pts))
    assert np.all(hit == 0)


# --------------------------------------------------------------------------- against FD
HOMOGENEOUS = {"type": "homogeneous", "sigma_t": 1.0, "albedo": 0.8}


def density_grid():
    """A heterogeneous fog of the same box: σt from 0.1 to 1.4 over a 6³ grid."""
    z, y, x = np.meshgrid(*[np.linspace(-1, 1, 6)] * 3, indexing="ij")
    return {"type": "heterogeneous", "id": "smoke", "albedo": 0.8,
            "sigma_t": {"type": "gridvolume", "data": (0.6 + 0.5 * x + 0.3 * z * z).astype(np.float32),
                        "to_world": [{"translate": [-0.5, -0.5, -0.5]}, {"scale": [2.0, 2.0, 1.8]},
                                     {"translate": [0, 0, 0.5]}]}}


def fog_spot(res=16, max_depth=2, interior=HOMOGENEOUS):
    """A spot light above a fog box (null boundary, σt = 1, albedo 0.8) lights a thin
    occluder inside it; the camera sees the fog and the shadow volume below the occluder.
    The light is outside the fog: NEE from fog points near a point light has infinite
    variance (1/r² integrated over the volume around it), and so would both estimates."""
    return wr.load_dict({
        "type": "scene", "integrator": {"type": "volpath", "max_depth": max_depth},
        "camera": {"type": "perspective", "fov": 40,
                   "to_world": {"lookat": {"origin": [0, -4.5, 1.2], "target": [0, 0, 0.5], "up": [0, 0, 1]}},
                   "film": {"type": "hdrfilm", "width": res, "height": res}},
        "box": {"type": "cube", "to_world": [{"scale": [1.0, 1.0, 0.9]}, {"translate": [0, 0, 0.5]}],
                "bsdf": {"type": "null"}, "interior": interior},
        "occluder": {"type": "cube", "to_world": [{"scale": [0.3, 0.3, 0.1]}, {"translate": [0.1, 0, 0.8]}],
                     "bsdf": {"type": "diffuse", "reflectance": 0.5}},
        "light": {"type": "spot", "intensity": 40.0, "cutoff_angle": 50, "beam_width": 35,
                  "to_world": {"lookat": {"origin": [0.2, 0.1, 2.1], "target": [0, 0, 0], "up": [0, 1, 0]}}}})


def _volume_term(scene, name, d, seeds, tile):
    """(image sums, tile sums) of the shadow-volume term alone, with the random numbers the
    full estimate gives it (its stream is its own)."""
    ds = DeviceScene(scene, grad_params={name})
    ds.place()
    sums, tiles = [], []
    for s in seeds:
        img = BoundaryTerms(ds, [name], s, 16, 4, 1, terms=("shadow_volume",)) \
            .derivative_image_from(velocities(ds, name, d))[..., 0].astype(np.float64)
        sums.append(img.sum())
        tiles.append(_tiles(img, tile))
    return np.array(sums), np.array(tiles)


# light: down toward the occluder (its shadow widens); occluder: up toward the light;
# camera: its rays cross the wedges elsewhere (slow: the fog box's own edges make it
# noisy); the density grid (slow: delta and ratio tracking)
SLOW = pytest.mark.slow


@pytest.mark.parametrize("name,direction,grid,n", [
    ("light.translate", (0.3, 0.0, -1.0), False, 12),
    ("occluder.translate", (0.3, 0.0, 1.0), False, 12),
    pytest.param("camera.translate", (0.3, 0.2, 0.5), False, 12, marks=SLOW),
    pytest.param("light.translate", (0.3, 0.0, -1.0), True, 24, marks=SLOW),
    pytest.param("occluder.translate", (0.3, 0.0, 1.0), True, 16, marks=SLOW)])
def test_shadow_volume_derivative_matches_finite_differences(name, direction, grid, n):
    """∂/∂π of the image sum and of the four 8x8 tiles agree with FD (|z| < 4); without
    the shadow-volume term the same estimate fails (|z| > 6 somewhere)."""
    scene = fog_spot(16, interior=density_grid() if grid else HOMOGENEOUS)
    d = np.asarray(direction, np.float64)
    seeds = range(n)
    fd = fd_stats(scene, name, d, 1e-2, 1024, [100 + s for s in seeds], 8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")                # nothing in this scene is missed
        ours = our_stats(scene, name, d, seeds, 8, spp=32, sppe=16, sppse=4)
    _report(name, ours, fd)
    assert abs(_z(ours[0], fd[0])) < 4.0
    assert np.all(np.abs(_z(ours[1], fd[1])) < 4.0)
    term = _volume_term(scene, name, d, seeds, 8)
    without = (ours[0] - term[0], ours[1] - term[1])
    _report(name + ", without the shadow volumes", without, fd)
    assert max(abs(_z(without[0], fd[0])), np.abs(_z(without[1], fd[1])).max()) > 6.0


@pytest.mark.parametrize("name,direction", [("light.translate", (0.3, 0.0, -1.0)),
                                            ("occluder.translate", (0.3, 0.0, 1.0)),
                                            ("camera.translate", (0.3, 0.2, 0.5))])
def test_gradient_equals_adjoint_weighted_derivative_image(name, direction):
    """Reverse mode (gradient) runs the same shadow-volume samples as forward mode, the
    camera's motion included (the segments' rays move): gradient·direction = Σ adjoint ·
    derivative image."""
    scene = fog_spot(8, max_depth=3)
    adj = np.random.default_rng(3).random((8, 8, 3)).astype(np.float32)
    g = wr.gradient(scene, adj, [name], spp=2, seed=5, sppe=4, sppse=4)[name]
    img = wr.derivative_image(scene, name, direction=direction, spp=2, seed=5, sppe=4, sppse=4)
    lhs = float(np.sum(np.asarray(g) * np.asarray(direction)))
    assert np.isclose(lhs, float(np.sum(adj * img)), rtol=1e-4, atol=1e-5), (lhs, float(np.sum(adj * img)))
    # the same for the shadow-volume term alone: Σ adjoint · velocity = Σ adjoint · its image
    ds = DeviceScene(scene, grad_params={name})
    ds.place()
    vel = velocities(ds, name, np.asarray(direction))
    term = BoundaryTerms(ds, [name], 5, 4, 4, 1, terms=("shadow_volume",))
    part = term.derivative_image_from(vel)
    back = sum(float(np.sum(g.astype(np.float64) * vel[key])) for key, g in term.adjoints(adj).items())
    assert np.abs(part).sum() > 0.0, "the shadow-volume term should take part here"
    assert np.isclose(back, float(np.sum(adj * part)), rtol=1e-4, atol=1e-6), (back, float(np.sum(adj * part)))
