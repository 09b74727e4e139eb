"""Every parameter field's interior derivative against central finite differences.

Each check compares d(Σ I)/dπ·direction from `wr.gradient` with central differences
rendered with the same seed (common random numbers), Richardson-extrapolated from steps h
and h/2, (4 D(h/2) − D(h)) / 3, so that the O(h²) curvature error does not masquerade as
bias where the estimator is nearly noise-free. Both are estimated over several independent
seeds; the test takes the per-seed difference (gradient − FD), whose spread measures both
estimators' noise together, and requires |mean difference| < 4 standard errors, or a
relative difference below 1e-4: the kernels compute in float32, and linear or nearly
noise-free cases (a radiance, a pose seen through a point light) sit at that floor. Scenes are built so that no visibility edge moves
with the parameter (no silhouette, shadow or material border crosses a pixel), where the
interior term (A) is the whole derivative and boundary=False is exact.
"""
from __future__ import annotations

import numpy as np
import pytest

import warp_rte as wr

RES = 12


def camera(origin, target, up=(0, 0, 1), fov=40.0, spp=16) -> dict:
    return {"type": "perspective", "fov": fov, "id": "camera",
            "to_world": {"lookat": {"origin": list(origin), "target": list(target), "up": list(up)}},
            "film": {"type": "hdrfilm", "width": RES, "height": RES},
            "sampler": {"type": "independent", "sample_count": spp}}


def fog_scene(phase: dict) -> dict:
    """S2-like: a fog box with a null boundary lit by an area light."""
    return {
        "type": "scene", "integrator": {"type": "volpath", "max_depth": 8},
        "camera": camera((0, -4, 2), (0, 0, 0), fov=30),
        "box": {"type": "cube", "to_world": {"scale": 0.5}, "bsdf": {"type": "null"},
                "interior": {"type": "homogeneous", "id": "fog", "sigma_t": [1.5, 2.0, 2.5],
                             "albedo": [0.8, 0.7, 0.6], "scale": 1.2, "phase": phase}},
        "light": {"type": "rectangle",
                  "to_world": [{"scale": [0.5, 0.5, 1]}, {"rotate": {"axis": [1, 0, 0], "angle": 180}},
                               {"translate": [0, 0, 1.5]}],
                  "bsdf": {"type": "diffuse", "reflectance": 0.0},
                  "emitter": {"type": "area", "id": "arealight", "radiance": [10, 8, 6]}},
    }


def grid_scene() -> dict:
    """A smooth density grid (zero at its border) inside a larger null box, lit by a
    constant environment: denser smoke is darker, with little cancellation."""
    n = 8
    z, y, x = np.meshgrid(*[np.linspace(-1, 1, n)] * 3, indexing="ij")
    density = np.clip(1.0 - (x ** 2 + y ** 2 + z ** 2), 0.0, None) * (1.5 + 0.5 * x)
    density[[0, -1], :, :] = density[:, [0, -1], :] = density[:, :, [0, -1]] = 0.0
    return {
        "type": "scene", "integrator": {"type": "volpath", "max_depth": 8},
        "camera": camera((0, -4, 1), (0, 0, 0), fov=25),
        "box": {"type": "cube", "to_world": {"scale": 0.8}, "bsdf": {"type": "null"},
                "interior": {"type": "heterogeneous", "id": "smoke", "albedo": 0.3, "scale": 3.0,
                             "sigma_t": {"type": "gridvolume", "data": density.astype(np.float32),
                                         "to_world": [{"translate": [-0.5, -0.5, -0.5]},
                                                      {"scale": 1.2}]}}},
        "env": {"type": "constant", "radiance": 1.0},
    }


def albedo_grid_scene() -> dict:
    """grid_scene with an RGB albedo grid of its own resolution (5 x 4 x 3) and placement
    (covering the density grid, shifted along x), varying along each axis."""
    spec = grid_scene()
    z, y, x = np.meshgrid(np.linspace(0, 1, 3), np.linspace(0, 1, 4), np.linspace(0, 1, 5), indexing="ij")
    albedo = np.stack([0.2 + 0.6 * x, 0.7 - 0.4 * y, 0.3 + 0.3 * z + 0.2 * x * y], axis=-1)
    spec["box"]["interior"]["albedo"] = {"type": "gridvolume", "data": albedo.astype(np.float32),
                                         "to_world": [{"translate": [-0.5, -0.5, -0.5]}, {"scale": 1.4},
                                                      {"translate": [0.05, 0.0, 0.0]}]}
    return spec


def albedo_pose_scene() -> dict:
    """A fog box whose extinction is a constant grid reaching past it, so that moving the
    medium changes the image only through its albedo grid (0.1 to 0.9 along x), which moves
    with it."""
    spec = grid_scene()
    placement = [{"translate": [-0.5, -0.5, -0.5]}, {"scale": 2.4}]
    x = np.linspace(0, 1, 4)
    albedo = np.broadcast_to((0.1 + 0.8 * x)[None, None, :], (3, 3, 4)).astype(np.float32)
    spec["box"]["interior"]["sigma_t"] = {"type": "gridvolume", "data": np.full((2, 2, 2), 1.5, np.float32),
                                          "to_world": placement}
    spec["box"]["interior"]["scale"] = 1.0
    spec["box"]["interior"]["albedo"] = {"type": "gridvolume", "data": albedo, "to_world": placement}
    return spec


def glossy_scene() -> dict:
    """Mitsuba 0.5's phong on a floor filling the view, under a point light and a small area
    light whose glossy reflection is in view (phong's lobe sampling and MIS at work)."""
    return {
        "type": "scene", "integrator": {"type": "path", "max_depth": 3},
        "camera": camera((0, -1.0, 3), (0, 0, 0), up=(0, 1, 0), fov=30),
        "floor": {"type": "rectangle", "to_world": {"scale": 20},
                  "bsdf": {"type": "phong", "id": "plastic", "diffuse_reflectance": [0.5, 0.4, 0.3],
                           "specular_reflectance": [0.3, 0.35, 0.4], "exponent": 30.0}},
        "bulb": {"type": "point", "id": "bulb", "intensity": [4, 4, 4], "position": [0.4, 0.3, 1.2]},
        "lamp": {"type": "rectangle",
                 "to_world": [{"scale": 0.3}, {"rotate": {"axis": [1, 0, 0], "angle": 180}},
                              {"translate": [0, 1.2, 2.5]}],
                 "bsdf": {"type": "diffuse", "reflectance": 0.0},
                 "emitter": {"type": "area", "radiance": [8, 8, 8]}},
    }


def surface_scene() -> dict:
    """Camera looking down through a rough-glass sheet onto a floor that fills the view,
    lit by a spot light between them and a point light; a rough-metal floor beside."""
    return {
        "type": "scene", "integrator": {"type": "path", "max_depth": 4},
        "camera": camera((0, -0.3, 4), (0, 0, 0), up=(0, 1, 0), fov=30),
        "floor": {"type": "rectangle", "to_world": {"scale": 20},
                  "bsdf": {"type": "diffuse", "id": "paint", "reflectance": [0.6, 0.5, 0.4]}},
        "sheet": {"type": "rectangle", "to_world": [{"scale": 20}, {"translate": [0, 0, 2.5]}],
                  "bsdf": {"type": "roughdielectric", "id": "glass", "alpha": 0.3,
                           "distribution": "ggx", "int_ior": 1.4}},
        "spot": {"type": "spot", "id": "spot", "intensity": [30, 25, 20], "cutoff_angle": 30,
                 "beam_width": 20,
                 "to_world": {"lookat": {"origin": [0.3, 0, 1.5], "target": [0, 0.1, 0], "up": [0, 1, 0]}}},
        "bulb": {"type": "point", "id": "bulb", "intensity": [3, 3, 3], "position": [-1, 0.5, 1.0]},
    }


def metal_scene() -> dict:
    """A rough-metal floor filling the view, under a point light: camera and floor poses."""
    return {
        "type": "scene", "integrator": {"type": "path", "max_depth": 3},
        "camera": camera((0, -1.0, 3), (0, 0, 0), up=(0, 1, 0), fov=30),
        "floor": {"type": "rectangle", "to_world": {"scale": 20},
                  "bsdf": {"type": "roughconductor", "id": "metal", "alpha": 0.25,
                           "distribution": "ggx", "eta": [0.2, 0.9, 1.1], "k": [3.9, 2.4, 2.2]}},
        "bulb": {"type": "point", "id": "bulb", "intensity": [6, 6, 6], "position": [0.4, 0.3, 1.2]},
    }


def fd_check(spec: dict, name: str, h: float, direction=None, spp: int = 16, seeds: int = 8,
             weights: np.ndarray | None = None, boundary: bool = False) -> None:
    """weights: (RES, RES) pixel weights of the loss Σ w I (default 1); a ramp makes a
    sideways motion, which leaves the plain image sum unchanged, visible. boundary: add the
    boundary terms (a moving medium interface, whose term (C) the interior leaves out)."""
    scene = wr.load_dict(spec)
    v0 = scene.params[name]
    u = np.ones(np.shape(v0)) if direction is None else np.asarray(direction, np.float64)
    w = np.ones((RES, RES)) if weights is None else np.asarray(weights, np.float64)
    adj = np.repeat(w[:, :, None], 3, axis=2).astype(np.float32)

    def central(step: float, seed: int) -> float:
        scene.params[name] = v0 + step * u
        plus = float(np.sum(adj * wr.render(scene, spp=spp, seed=seed).astype(np.float64)))
        scene.params[name] = v0 - step * u
        minus = float(np.sum(adj * wr.render(scene, spp=spp, seed=seed).astype(np.float64)))
        scene.params[name] = v0
        return (plus - minus) / (2 * step)

    diffs, grads = [], []
    for s in range(seeds):
        g = wr.gradient(scene, adj, [name], spp=spp, seed=s, boundary=boundary)[name]
        g_dir = float(np.sum(np.asarray(g) * u))
        assert np.isfinite(g_dir)
        fd = (4.0 * central(h / 2, s) - central(h, s)) / 3.0
        grads.append(g_dir)
        diffs.append(g_dir - fd)
    diffs = np.asarray(diffs)
    se = diffs.std(ddof=1) / np.sqrt(seeds)
    scale = abs(np.mean(grads))
    assert scale > 10 * se, f"{name}: derivative {scale:.4g} not resolved (se {se:.3g})"
    z = diffs.mean() / se
    assert abs(z) < 4.0 or abs(diffs.mean()) < 1e-4 * scale, f"{name}: gradient {np.mean(grads):.5g}, gradient - FD = {diffs.mean():.4g} ± {se:.3g} (z = {z:.2f})"


@pytest.mark.parametrize("name,h", [("fog.sigma_t", 0.1), ("fog.albedo", 0.02),
                                    ("fog.scale", 0.05), ("fog.g", 0.05),
                                    ("arealight.radiance", 0.1)])
def test_homogeneous_medium_and_area_light(name, h):
    fd_check(fog_scene({"type": "hg", "g": 0.4}), name, h, spp=64, seeds=24)


RAMP = np.tile(np.linspace(-1.0, 1.0, RES), (RES, 1))


@pytest.mark.parametrize("name,h,direction,weights", [
    ("smoke.scale", 0.1, None, None),
    ("smoke.translate", 0.05, (1.0, 0.0, 0.0), RAMP),
    ("smoke.rotate", 0.05, (0.0, 0.0, 1.0), RAMP),
])
def test_heterogeneous_medium(name, h, direction, weights):
    fd_check(grid_scene(), name, h, direction, spp=64, seeds=24, weights=weights)


def test_density_voxels():
    """A random relative perturbation of every voxel (per-voxel gradient through trilinear
    lookups); relative, so that densities stay non-negative on both sides."""
    spec = grid_scene()
    density = spec["box"]["interior"]["sigma_t"]["data"]
    u = np.random.default_rng(0).uniform(0.0, 2.0, size=density.shape) * density
    fd_check(spec, "smoke.density", 0.05, u, spp=64, seeds=24)


@pytest.mark.parametrize("name,h,direction", [
    ("paint.reflectance", 0.01, None), ("glass.alpha", 0.05, None), ("glass.eta", 0.01, None),
    ("spot.intensity", 0.2, None), ("spot.cutoff_angle", 0.2, None), ("spot.beam_width", 0.2, None),
    ("spot.translate", 0.01, (1.0, 0.5, 0.0)), ("spot.rotate", 0.005, (0.0, 1.0, 0.0)),
    ("bulb.intensity", 0.05, None), ("bulb.translate", 0.01, (0.0, 0.0, 1.0)),
])
def test_surfaces_and_point_lights(name, h, direction):
    fd_check(surface_scene(), name, h, direction, spp=64, seeds=24)


@pytest.mark.parametrize("name,h,direction", [
    ("metal.alpha", 0.01, None), ("metal.eta", 0.01, None), ("metal.k", 0.02, None),
    ("camera.translate", 0.01, (0.3, 0.2, 1.0)), ("camera.rotate", 0.005, (1.0, 0.0, 0.3)),
    ("camera.fov", 0.2, None),
    ("floor.translate", 0.01, (0.0, 0.0, 1.0)), ("floor.rotate", 0.005, (1.0, 0.0, 0.0)),
])
def test_metal_and_poses(name, h, direction):
    fd_check(metal_scene(), name, h, direction)


def test_vertex_positions():
    """One floor vertex moved up: the floor's shading normal tilts (interior term only;
    the crease it creates has no jump at the undisplaced position)."""
    spec = metal_scene()
    scene = wr.load_dict(spec)
    u = np.zeros(np.shape(scene.params["floor.vertex_positions"]))
    u[0, 2] = 1.0
    fd_check(spec, "floor.vertex_positions", 0.05, u)


def test_spot_cutoff_with_default_beam_width():
    """Without an explicit beam_width the loader fixes Mitsuba's default, 3/4 of the cut-off,
    at load time; the cut-off's derivative then holds the beam width fixed, as renders do."""
    spec = surface_scene()
    del spec["spot"]["beam_width"]
    assert wr.load_dict(spec).params["spot.beam_width"] == 22.5
    fd_check(spec, "spot.cutoff_angle", 0.2, spp=64, seeds=24)


def test_albedo_voxels():
    """Per-voxel derivatives of an RGB albedo grid (its own resolution and placement, read
    by the same trilinear lookup as the density), along a random relative perturbation of
    every value. Measured (24 seeds, spp 64): gradient 36.48, gradient - FD = 0.016 ± 0.048
    (z = 0.3), so 4 standard errors allow about 0.5 % of the derivative."""
    spec = albedo_grid_scene()
    albedo = spec["box"]["interior"]["albedo"]["data"]
    u = np.random.default_rng(0).uniform(0.0, 2.0, size=albedo.shape) * albedo
    fd_check(spec, "smoke.albedo", 0.05, u, spp=64, seeds=24)


@pytest.mark.parametrize("name,direction,weights", [
    ("smoke.translate", (1.0, 0.0, 0.0), None), ("smoke.rotate", (0.0, 0.0, 1.0), RAMP)])
def test_albedo_grid_moves_with_its_medium(name, direction, weights):
    """The albedo grid follows the medium's translate and rotate (the density, constant
    past the box, does not change the image). Measured (24 seeds, spp 64): translate
    -131.06, gradient - FD = 0.09 ± 0.21; rotate 16.22, -0.10 ± 0.11. Without the albedo
    grid's pose derivative the gradient would be 0."""
    fd_check(albedo_pose_scene(), name, 0.05, direction, spp=64, seeds=24, weights=weights)


_y, _x = np.mgrid[0:RES, 0:RES] - (RES - 1) / 2
PEAK = np.exp(-(_x ** 2 + _y ** 2) / (2 * 1.5 ** 2))
PEAK -= PEAK.mean()            # zero mean: a sharper highlight raises Σ w I


@pytest.mark.parametrize("name,h,weights", [
    ("plastic.reflectance", 0.01, None), ("plastic.specular_reflectance", 0.01, None),
    ("plastic.exponent", 1.0, PEAK)])
def test_phong(name, h, weights):
    """Mitsuba 0.5's phong, each of its three parameters, from a scene. The lobe is
    normalised, so the image sum hardly depends on the exponent: its loss weighs the
    highlight's centre against the rest (PEAK). Measured (24 seeds, spp 64), gradient and
    gradient - FD: reflectance 268.0, 0.08 ± 0.23; specular_reflectance 414.6,
    0.01 ± 0.25; exponent 0.330, -0.0002 ± 0.0009: 4 standard errors are 0.3 %, 0.2 % and
    1.1 % of the derivatives."""
    fd_check(glossy_scene(), name, h, spp=64, seeds=24, weights=weights)
