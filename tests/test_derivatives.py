"""Interior derivatives (term (A) of docs/estimator.md) against references and analytic cases."""
from pathlib import Path

import numpy as np
import pytest

import warp_rte as wr

from conftest import REFS, batch_mean_and_stderr, ref, tile_sums

SEEDS = range(100, 116)   # 16 independent batches: a t-statistic with 15 dof


def tile_adjoint(i: int, j: int) -> np.ndarray:
    """Adjoint selecting channel 0 of 8x8 tile (i, j): the gradient is that tile's sum."""
    adj = np.zeros((64, 64, 3), np.float32)
    adj[8 * i:8 * i + 8, 8 * j:8 * j + 8, 0] = 1.0
    return adj


@pytest.mark.parametrize("name,spp", [("S1", 16), ("S1env", 16), ("S2", 16)])
def test_dsigma_t_tiles_match_finite_differences(name, spp):
    """8x8 tiles of ∂I/∂σt (reverse mode, tile-indicator adjoints) against Mitsuba's FD
    reference (albedo fixed): each tile and the image sum within 3 sigma, both standard
    errors combined; ours measured over 16 seeds. The reference varies a grey σt; channel 0
    of our RGB σt gradient is the same quantity for a grey scene."""
    scene = wr.load_file(str(REFS / f"{name}.xml"))
    fd, fd_se = ref(f"{name}_dsigma_t_fd"), ref(f"{name}_dsigma_t_fd_stderr")
    fd_tiles, fd_tiles_se = tile_sums(fd), np.sqrt(tile_sums(fd_se ** 2))
    per_seed = []
    for s in SEEDS:
        t = np.zeros((8, 8))
        for i in range(8):
            for j in range(8):
                t[i, j] = wr.gradient(scene, tile_adjoint(i, j), ["fog.sigma_t"], spp=spp,
                                      seed=s, boundary=False)["fog.sigma_t"][0]
        per_seed.append(t)
    ours, ours_se = batch_mean_and_stderr(per_seed)
    z = (ours - fd_tiles) / np.sqrt(ours_se ** 2 + fd_tiles_se ** 2 + 1e-30)
    assert np.abs(z).max() < 3.0, f"worst tile z = {np.abs(z).max():.2f}"
    # image sum: seeds' sums are independent estimates
    sums = [p.sum() for p in per_seed]
    z_sum = (np.mean(sums) - fd.sum()) / np.sqrt(np.var(sums, ddof=1) / len(sums) + (fd_se ** 2).sum())
    assert abs(z_sum) < 3.0, f"image sum z = {z_sum:.2f}"


def small(xml: str, res: int = 16):
    scene = wr.load_file(xml, spp=2)
    scene.sensors[0].width = scene.sensors[0].height = res
    return scene


def random_direction(scene, name: str):
    """A fixed random direction shaped like the parameter (None for a scalar)."""
    shape = np.shape(scene.params[name])
    return None if shape == () else np.random.default_rng(2).standard_normal(shape)


SCENES = Path(__file__).resolve().parent.parent / "examples" / "scenes"


# Every kind of live array a derivative image copies per pixel (kernels/volpath.py,
# PixelCopies), and each way warp_rte.derivative_images.pixel_tangents finds its velocity: the
# parameter's own array (RGB, scalar, scalar stored as RGB, a density grid), the float64
# placement maths (shape and sensor poses), and the setup tape (emitter and medium poses,
# angles given in degrees).
@pytest.mark.parametrize("xml,name", [
    (REFS / "S2.xml", "fog.sigma_t"), (REFS / "S2.xml", "fog.g"), (REFS / "S2.xml", "fog.scale"),
    (REFS / "S2.xml", "light_emitter.radiance"),
    (SCENES / "fog_spot.xml", "spot.translate"), (SCENES / "fog_spot.xml", "spot.rotate"),
    (SCENES / "fog_spot.xml", "spot.cutoff_angle"), (SCENES / "fog_spot.xml", "spot.beam_width"),
    (SCENES / "fog_spot.xml", "spot.intensity"), (SCENES / "fog_spot.xml", "env.radiance"),
    (SCENES / "fog_spot.xml", "floor_bsdf.reflectance"), (SCENES / "fog_spot.xml", "box.translate"),
    (SCENES / "nlos_smoke.xml", "smoke.density"), (SCENES / "nlos_smoke.xml", "smoke.translate"),
    (SCENES / "nlos_smoke.xml", "smoke.rotate"),
    (SCENES / "glass_box.xml", "glass.alpha"), (SCENES / "glass_box.xml", "glass.eta"),
    (SCENES / "glass_box.xml", "camera.fov"), (SCENES / "glass_box.xml", "camera.rotate"),
])
def test_gradient_equals_adjoint_weighted_derivative_image(xml, name):
    """gradient(adjoint) · direction = Σ adjoint · derivative_image (term (A)): reverse mode
    and the per-pixel copies run the same estimator with the same seed, so the two agree
    to float rounding. A velocity missing or wrong for one array kind fails here."""
    scene = small(str(xml))
    adj = np.random.default_rng(1).random((16, 16, 3)).astype(np.float32)
    direction = random_direction(scene, name)
    g = wr.gradient(scene, adj, [name], spp=2, seed=4, boundary=False)[name]
    d = wr.derivative_image(scene, name, direction=direction, spp=2, seed=4, boundary=False)
    g_dir = float(np.sum(np.asarray(g) * (1.0 if direction is None else direction)))
    assert abs(g_dir) > 1e-6, f"{name}: the check needs a nonzero gradient"
    assert np.isclose(g_dir, float(np.sum(adj * d)), rtol=1e-4, atol=1e-6), name


@pytest.mark.parametrize("xml,name,separable", [
    (REFS / "S2.xml", "fog.sigma_t", True), (REFS / "S2.xml", "fog.albedo", True),
    (REFS / "S2.xml", "light_emitter.radiance", True), (SCENES / "fog_spot.xml", "spot.intensity", True),
    (SCENES / "fog_spot.xml", "floor_bsdf.reflectance", True), (SCENES / "fog_spot.xml", "env.radiance", True),
    (REFS / "S2.xml", "fog.scale", False), (REFS / "S2.xml", "fog.g", False),
    (SCENES / "fog_spot.xml", "spot.translate", False), (SCENES / "glass_box.xml", "glass.eta", False),
])
def test_one_adjoint_chain_for_rgb_coefficients(monkeypatch, xml, name, separable):
    """An RGB coefficient used channel by channel (derivative_images.channel_separable) takes
    one adjoint chain for the three channels; its image is the three-chain image to float
    rounding (image channel k depends on the coefficient's channel k alone, sample by
    sample). Scalars, poses and a dielectric's eta (which bends every channel's ray) keep
    three chains."""
    import warp_rte.derivative_images as dm
    scene = small(str(xml))
    direction = random_direction(scene, name)
    calls = []
    real = dm.channel_separable
    monkeypatch.setattr(dm, "channel_separable", lambda *a: calls.append(real(*a)) or calls[-1])
    one = wr.derivative_image(scene, name, direction=direction, spp=2, seed=4, boundary=False)
    assert calls == [separable]
    monkeypatch.setattr(dm, "channel_separable", lambda *a: False)
    three = wr.derivative_image(scene, name, direction=direction, spp=2, seed=4, boundary=False)
    assert np.abs(three).max() > 0
    np.testing.assert_allclose(one, three, rtol=1e-4, atol=1e-6 * np.abs(three).max())


def test_phong_reflectance_takes_three_adjoint_chains(monkeypatch):
    """Phong's reflectances set its lobe probabilities, which enter the live MIS weights:
    channel k of the image moves with every channel of them, sample by sample, so one
    adjoint chain for the three channels would give another image."""
    from test_parameters_fd import glossy_scene
    import warp_rte.derivative_images as dm
    scene = wr.load_dict(glossy_scene())
    scene.sensors[0].width = scene.sensors[0].height = 16
    name, direction = "plastic.reflectance", np.array([1.0, -0.5, 0.3])
    assert not dm.channel_separable(scene, name, {"bsdfs_reflectance": None})
    three = wr.derivative_image(scene, name, direction=direction, spp=2, seed=4, boundary=False)
    monkeypatch.setattr(dm, "channel_separable", lambda *a: True)
    forced = wr.derivative_image(scene, name, direction=direction, spp=2, seed=4, boundary=False)
    assert not np.allclose(forced, three, rtol=1e-3, atol=1e-6 * np.abs(three).max())


def test_derivative_image_is_the_same_whatever_the_chunking(monkeypatch):
    """One pixel a chain (the copies' memory cap) and two samples a chain (sample batches)
    give the image of the default chunking, to float rounding: the chunks only regroup
    the same paths."""
    import warp_rte.derivative_images as dm
    scene = small(str(SCENES / "fog_spot.xml"), 8)
    kw = dict(direction=(1.0, 0.0, 0.5), spp=4, seed=3, boundary=False, threads=1)
    ref_img = wr.derivative_image(scene, "spot.translate", **kw)
    monkeypatch.setattr(dm, "PIXEL_COPY_BYTES", 1)
    one_pixel = wr.derivative_image(scene, "spot.translate", **kw)
    monkeypatch.setattr(dm, "SAMPLES_PER_LAUNCH", 2)
    batches = wr.derivative_image(scene, "spot.translate", **kw)
    assert np.abs(ref_img).max() > 0
    np.testing.assert_allclose(one_pixel, ref_img, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(batches, ref_img, rtol=1e-5, atol=1e-6)


def beer_lambert_scene(sigma_t: float, thickness: float, spp: int = 64) -> dict:
    """An absorbing slab (albedo 0, null boundary) between an orthogonal-looking camera and
    an emitter of radiance 2 that fills the view: every pixel sees Le · exp(-σt d)."""
    return {
        "type": "scene",
        "integrator": {"type": "volpath", "max_depth": 8},
        "camera": {"type": "perspective", "fov": 0.5,
                   "to_world": {"lookat": {"origin": [0, 0, 10], "target": [0, 0, 0], "up": [0, 1, 0]}},
                   "film": {"type": "hdrfilm", "width": 8, "height": 8},
                   "sampler": {"type": "independent", "sample_count": spp}},
        "slab": {"type": "cube", "to_world": {"scale": [5.0, 5.0, thickness / 2]},
                 "bsdf": {"type": "null"},
                 "interior": {"type": "homogeneous", "id": "ink", "sigma_t": sigma_t, "albedo": 0.0}},
        "light": {"type": "rectangle", "to_world": [{"scale": [5.0, 5.0, 1.0]}, {"translate": [0, 0, -3]}],
                  "emitter": {"type": "area", "radiance": 2.0}},
    }


def test_beer_lambert():
    """I = Le exp(-σt d) within binomial noise, and ∂I/∂σt = -d I exactly, sample by sample
    (each surviving sample carries weight Le and derivative -d Le)."""
    sigma_t, d, spp = 0.7, 1.3, 256
    scene = wr.load_dict(beer_lambert_scene(sigma_t, d, spp))
    img = wr.render(scene, spp=spp, seed=0)
    p = np.exp(-sigma_t * d)
    n = img.shape[0] * img.shape[1] * spp
    assert abs(img.mean() / 2.0 - p) < 4 * np.sqrt(p * (1 - p) / n)
    dimg = wr.derivative_image(scene, "ink.sigma_t", direction=np.ones(3), spp=spp, seed=0,
                               boundary=False)
    prim = wr.gradient(scene, np.ones(img.shape, np.float32), ["ink.sigma_t"], spp=spp, seed=0,
                       boundary=False)["ink.sigma_t"]
    # the differentiable kernel's own image equals the render's (same samples)
    np.testing.assert_allclose(dimg, -d * img, rtol=5e-5, atol=1e-6)
    np.testing.assert_allclose(prim.sum(), -d * img.sum(), rtol=5e-5)


def test_white_furnace():
    """Albedo 1 inside a constant environment of radiance 1: every pixel is 1 in expectation
    (pixels outside the medium exactly 1); ∂I/∂σt = 0 within noise."""
    spec = {
        "type": "scene",
        "integrator": {"type": "volpath", "max_depth": -1},
        "camera": {"type": "perspective", "fov": 40.0,
                   "to_world": {"lookat": {"origin": [0, -4, 0], "target": [0, 0, 0], "up": [0, 0, 1]}},
                   "film": {"type": "hdrfilm", "width": 16, "height": 16}},
        "box": {"type": "cube", "bsdf": {"type": "null"},
                "interior": {"type": "homogeneous", "id": "fog", "sigma_t": 1.5, "albedo": 1.0}},
        "env": {"type": "constant", "radiance": 1.0},
    }
    scene = wr.load_dict(spec)
    batches = [wr.render(scene, spp=32, seed=s)[..., 0] for s in range(8)]
    mean, se = batch_mean_and_stderr(batches)
    z = (mean.mean() - 1.0) / np.sqrt((se ** 2).sum() / se.size ** 2)
    assert abs(z) < 4.0, f"furnace mean {mean.mean():.5f}, z = {z:.2f}"
    grads = [wr.gradient(scene, np.ones((16, 16, 3), np.float32), ["fog.sigma_t"], spp=16, seed=s,
                         boundary=False)["fog.sigma_t"].sum() for s in range(6)]
    z_g = np.mean(grads) / (np.std(grads, ddof=1) / np.sqrt(len(grads)))
    assert abs(z_g) < 4.0, f"furnace dI/dsigma_t = {np.mean(grads):.4f}, z = {z_g:.2f}"


def test_unknown_parameter_is_refused():
    scene = wr.load_file(str(REFS / "S3.xml"))
    with pytest.raises(KeyError, match="unknown scene parameter"):
        wr.gradient(scene, np.ones((64, 64, 3), np.float32), ["occluder.sigma_t"], spp=1,
                    boundary=False)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["S1", "S1env", "S2"])
def test_dsigma_t_derivative_image_matches_finite_differences(name):
    """The same comparison through the per-pixel `derivative_image` itself: 8x8 tiles and
    the image sum within 3 sigma of Mitsuba's FD reference (ours over 16 seeds)."""
    scene = wr.load_file(str(REFS / f"{name}.xml"))
    fd, fd_se = ref(f"{name}_dsigma_t_fd"), ref(f"{name}_dsigma_t_fd_stderr")
    images = [wr.derivative_image(scene, "fog.sigma_t", direction=(1.0, 0.0, 0.0), spp=16,
                                  seed=s, boundary=False)[..., 0] for s in SEEDS]
    per_seed_tiles = [tile_sums(d) for d in images]
    ours, ours_se = batch_mean_and_stderr(per_seed_tiles)
    z = (ours - tile_sums(fd)) / np.sqrt(ours_se ** 2 + tile_sums(fd_se ** 2) + 1e-30)
    assert np.abs(z).max() < 3.0, f"worst tile z = {np.abs(z).max():.2f}"
    sums = [d.sum() for d in images]
    z_sum = (np.mean(sums) - fd.sum()) / np.sqrt(np.var(sums, ddof=1) / len(sums) + (fd_se ** 2).sum())
    assert abs(z_sum) < 3.0, f"image sum z = {z_sum:.2f}"
