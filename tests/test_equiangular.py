"""Equiangular sampling of next-event estimation in media (kernels/medium_nee.py).

What is compared:
- the render of single scattering from a point light inside a fog box against the same
  integral computed in float64 by quadrature (an analytic case: the camera model is
  warp_rte.placement's, the line integral is taken in the equiangular angle θ, where its
  integrand is smooth), as tile sums over seeds;
- renders with and without equiangular sampling where both have finite variance (an
  area light above a fog box, a spot light outside one), tile by tile;
- the variance it removes, with fixed seeds, where free flight alone has infinite
  variance (a point light inside the fog: ∫ (1/r²)² dV diverges at the light);
- its derivatives against central finite differences (tests/test_parameters_fd.fd_check)
  for the medium, the light and the camera.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_parameters_fd import RES, camera, fd_check, fog_scene

import warp_rte as wr
from warp_rte.placement import camera_frame

SIGMA_T = np.array([0.3, 0.5, 0.8])
ALBEDO = 0.9
BULB = np.array([0.3, 0.1, -0.2])
INTENSITY = np.array([2.0, 1.5, 1.0])


def bulb_in_fog(equiangular: bool = True, max_depth: int = 2) -> dict:
    """A point light inside the fog box [-1, 1]^3 (isotropic phase, null boundary) that
    fills the camera's view; max_depth 2 keeps single scattering only."""
    return {
        "type": "scene",
        "integrator": {"type": "volpath", "max_depth": max_depth, "equiangular": equiangular},
        "camera": camera((0, -3, 0), (0, 0, 0), fov=30, spp=16),
        "box": {"type": "cube", "bsdf": {"type": "null"},
                "interior": {"type": "homogeneous", "id": "fog", "sigma_t": SIGMA_T.tolist(),
                             "albedo": ALBEDO, "phase": {"type": "isotropic"}}},
        "bulb": {"type": "point", "id": "bulb", "intensity": INTENSITY.tolist(), "position": BULB.tolist()},
    }


def single_scattering(sensor, sub: int = 24, nodes: int = 64) -> np.ndarray:
    """(RES, RES, 3) pixel means of single scattering from the bulb: for each of sub² rays
    a pixel, ∫ T(t_in, t) σs fp I / r² T(r) dt over the ray's segment in the box, in the
    angle θ of t = Δ + D tan θ (Gauss-Legendre), where the 1/r² peak is flat."""
    o, R, U, f = camera_frame(sensor)
    g = (np.arange(sub) + 0.5) / sub
    px = (np.arange(RES)[:, None] + g[None, :]).ravel()                 # film x of all columns
    x, y = np.meshgrid(px, px)                                          # (RES sub, RES sub)
    sx = 2.0 * x / RES - 1.0
    sy = 1.0 - 2.0 * y / RES
    d = f + sx[..., None] * R + sy[..., None] * U
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    with np.errstate(divide="ignore"):
        t0 = (-1.0 - o) / d
        t1 = (1.0 - o) / d
    t_in = np.max(np.minimum(t0, t1), axis=-1)
    t_out = np.min(np.maximum(t0, t1), axis=-1)
    assert np.all(t_out > t_in) and np.all(t_in > 0), "every ray must cross the box"
    v = BULB - o
    delta = d @ v
    D = np.linalg.norm(v - delta[..., None] * d, axis=-1)
    th_a, th_b = np.arctan2(t_in - delta, D), np.arctan2(t_out - delta, D)
    u, w = np.polynomial.legendre.leggauss(nodes)
    th = th_a[..., None] + (u + 1) * 0.5 * (th_b - th_a)[..., None]     # (..., nodes)
    t = delta[..., None] + D[..., None] * np.tan(th)
    r = D[..., None] / np.cos(th)                                       # distance to the bulb
    # dt / r² = dθ / D
    f_t = np.exp(-SIGMA_T * ((t - t_in[..., None]) + r)[..., None]) * (ALBEDO * SIGMA_T / (4 * np.pi)) * INTENSITY
    L = np.sum(f_t * (w * 0.5 * (th_b - th_a)[..., None] / D[..., None])[..., None], axis=-2)
    return L.reshape(RES, sub, RES, sub, 3).mean(axis=(1, 3))


def test_single_scattering_from_a_point_light_matches_quadrature():
    """Tile sums (4 x 4 tiles of 3 x 3 pixels, RGB) of 16 seeds at 64 spp against the
    quadrature: |z| < 4 in every tile, and the image sum within 4 standard errors."""
    scene = wr.load_dict(bulb_in_fog())
    ref = single_scattering(scene.sensors[0])
    imgs = np.array([wr.render(scene, spp=64, seed=s) for s in range(16)], np.float64)
    tiles = imgs.reshape(16, 4, 3, 4, 3, 3).sum(axis=(2, 4))
    ref_tiles = ref.reshape(4, 3, 4, 3, 3).sum(axis=(1, 3))
    se = tiles.std(axis=0, ddof=1) / 4.0
    z = (tiles.mean(axis=0) - ref_tiles) / se
    assert np.abs(z).max() < 4.0, f"tile z-scores {np.round(z[..., 0], 2)}"
    sums = imgs.sum(axis=(1, 2, 3))
    z_sum = (sums.mean() - ref.sum()) / (sums.std(ddof=1) / 4.0)
    assert abs(z_sum) < 4.0, f"image sum {sums.mean():.5g} vs quadrature {ref.sum():.5g} (z = {z_sum:.2f})"


def test_variance_of_a_point_light_in_fog_drops():
    """Per-pixel variance over 16 seeds at 16 spp, with and without equiangular sampling,
    of single scattering from the bulb. The median over pixels of the ratio (without /
    with) was measured 9.4; the test asks for 4. (The mean is dominated by the pixel the
    bulb projects into, whose pixel integral of π / D varies with either distance sampler.)"""
    var = {}
    for eq in (False, True):
        scene = wr.load_dict(bulb_in_fog(eq))
        imgs = np.array([wr.render(scene, spp=16, seed=s) for s in range(16)], np.float64)
        var[eq] = imgs.var(axis=0, ddof=1).mean(axis=-1)
    ratio = np.median(var[False] / var[True])
    assert ratio > 4.0, f"median variance ratio {ratio:.3g}"


def tile_means(spec: dict, seeds: int, spp: int, first_seed: int) -> tuple[np.ndarray, np.ndarray]:
    scene = wr.load_dict(spec)
    imgs = np.array([wr.render(scene, spp=spp, seed=first_seed + s) for s in range(seeds)], np.float64)
    tiles = imgs.reshape(seeds, 4, RES // 4, 4, RES // 4, 3).sum(axis=(2, 4))
    return tiles.mean(axis=0), tiles.std(axis=0, ddof=1) / np.sqrt(seeds)


def spot_outside_fog() -> dict:
    """fog_scene's box lit by a spot light beside it and above, with hg scattering."""
    spec = fog_scene({"type": "hg", "g": 0.4})
    del spec["light"]
    spec["spot"] = {"type": "spot", "id": "spot", "intensity": [20, 16, 12], "cutoff_angle": 25, "beam_width": 15,
                    "to_world": {"lookat": {"origin": [1.2, -0.6, 1.4], "target": [0, 0, 0], "up": [0, 0, 1]}}}
    return spec


@pytest.mark.parametrize("make", [lambda: fog_scene({"type": "hg", "g": 0.4}), spot_outside_fog],
                         ids=["area_light", "spot_light"])
def test_equiangular_agrees_with_free_flight(make):
    """Both estimators, 16 seeds at 64 spp each (other seeds for each), tile by tile:
    |z| < 4 in every lit tile."""
    means, ses = {}, {}
    for eq in (False, True):
        spec = make()
        spec["integrator"]["equiangular"] = eq
        means[eq], ses[eq] = tile_means(spec, 16, 64, 100 * eq)
    lit = ses[False] > 0                       # the box leaves the film's corners black
    assert lit.mean() >= 0.25
    z = (means[True] - means[False])[lit] / np.sqrt(ses[True] ** 2 + ses[False] ** 2)[lit]
    assert np.abs(z).max() < 4.0, f"lit tiles' z-scores {np.round(z, 2)}"


def spot_above_fog() -> dict:
    """bulb_in_fog's box, which fills the view (no silhouette moves), with multiple
    scattering and hg, lit by a spot light above it and out of view instead of the bulb. A
    light inside the fog gives the image a 1/D peak around it, whose derivatives in the
    pose of the light or camera have infinite variance (with either distance sampling)."""
    spec = bulb_in_fog(True, max_depth=4)
    spec["box"]["interior"]["phase"] = {"type": "hg", "g": 0.3}
    del spec["bulb"]
    spec["spot"] = {"type": "spot", "id": "spot", "intensity": [20, 16, 12], "cutoff_angle": 35, "beam_width": 25,
                    "to_world": {"lookat": {"origin": [0.4, -0.2, 1.5], "target": [0, 0.2, -1], "up": [0, 1, 0]}}}
    return spec


@pytest.mark.parametrize("name,h,direction", [
    ("fog.sigma_t", 0.1, None), ("fog.albedo", 0.02, None), ("fog.g", 0.1, None),
    ("spot.translate", 0.05, (0.5, 0.0, 1.0)), ("spot.rotate", 0.02, (0.0, 1.0, 0.0)),
])
def test_derivatives_with_equiangular_sampling(name, h, direction):
    """d(Σ I)/dπ with equiangular sampling on, against central differences (fd_check)."""
    fd_check(spot_above_fog(), name, h, direction, spp=64, seeds=16)


def test_camera_pose_with_equiangular_sampling():
    """The camera moves against the fog box: the span's start moves with the face the ray
    enters by (equiangular_nee's T), and the segments' moving ends need the boundary
    terms' (C) (measured, 8 seeds: gradient - FD = -3.3 ± 0.4 without them, -0.3 ± 0.5 with)."""
    fd_check(spot_above_fog(), "camera.translate", 0.05, (0.3, 0.5, 0.2), spp=64, seeds=16, boundary=True)


def test_area_light_derivatives_with_equiangular_sampling():
    spec = fog_scene({"type": "hg", "g": 0.4})
    spec["integrator"]["equiangular"] = True
    fd_check(spec, "fog.sigma_t", 0.1, spp=64, seeds=16)


def test_equiangular_must_be_a_boolean():
    scene = wr.load_dict(bulb_in_fog())
    scene.integrator.equiangular = "yes"
    with pytest.raises(ValueError, match="equiangular must be True or False"):
        wr.render(scene, spp=1)


def test_equiangular_is_an_integrator_property(tmp_path):
    """<boolean name="equiangular"> on the integrator of an XML scene; off by default."""
    xml = (Path(__file__).resolve().parent.parent / "examples" / "scenes" / "fog_lamp.xml").read_text()
    on = xml.replace('<integer name="max_depth" value="8"/>',
                     '<integer name="max_depth" value="8"/><boolean name="equiangular" value="true"/>')
    assert on != xml
    (tmp_path / "off.xml").write_text(xml)
    (tmp_path / "on.xml").write_text(on)
    assert wr.load_file(str(tmp_path / "off.xml")).integrator.equiangular is False
    assert wr.load_file(str(tmp_path / "on.xml")).integrator.equiangular is True


@pytest.mark.parametrize("name,direction", [("fog.sigma_t", (1.0, -0.5, 0.3)), ("spot.translate", (0.5, 0.0, 1.0))])
def test_derivative_image_with_equiangular_sampling(name, direction):
    """gradient(adjoint) · direction = Σ adjoint · derivative_image with equiangular sampling
    on (one adjoint chain for σt, three for the pose): the per-pixel copies and the third
    walk slot of each event serve the derivative image as they serve the gradient."""
    scene = wr.load_dict(spot_above_fog())
    adj = np.random.default_rng(1).random((RES, RES, 3)).astype(np.float32)
    g = wr.gradient(scene, adj, [name], spp=4, seed=2, boundary=False)[name]
    d = wr.derivative_image(scene, name, direction=np.array(direction), spp=4, seed=2, boundary=False)
    g_dir = float(np.sum(np.asarray(g) * np.array(direction)))
    assert abs(g_dir) > 1e-3
    assert np.isclose(g_dir, float(np.sum(adj * d)), rtol=1e-4, atol=1e-6), (g_dir, float(np.sum(adj * d)))
