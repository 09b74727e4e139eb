"""Silhouettes seen in flat smooth mirrors and through flat slabs of smooth glass
(warp_rte.mirrors, kernels/refraction.py, docs/mirrors.md).

What is compared: our derivative images against our own central finite differences of the
render (h = 1e-3, common random numbers: the same seed on both sides), with the tile and
image-sum tolerances of tests/test_boundary.py (3σ for the sum, 3.5σ a tile, σ measured
over the seeds of both sides). Each check also shows that what it checks matters: without
the mirror world (its planes removed), or with boundary=False, the same comparison fails.

The scenes are lit by a constant sky only, so that the finite differences are not buried in
the noise of light sampling: a grey box in front of a vertical perfect mirror, seen directly
and in the mirror; with a floor under both for the camera's rotation, so that the vertices of
the camera paths that reach the floor through the mirror move too (`mirror_turn`).
"""
import warnings

import numpy as np
import pytest

import warp_rte as wr
import warp_rte.mirrors as mirrors

from test_boundary import assert_agrees, assert_disagrees, fd_images, our_images


def mirror_scene(res=32, bsdf=None, floor=False, box=(0.35, 0.3, 0.5), extra=None):
    """A box (0.4 x 0.4 x 0.5) in front of a 2.4 x 1.6 mirror in the plane y = 1, under a
    sky of radiance 1; with `floor`, a diffuse floor at z = 0 below both (the mirror's lower
    edge 5 cm above it: an interpenetration line is no mesh edge, and has no term)."""
    spec = {"type": "scene", "integrator": {"type": "path", "max_depth": 3},
            "camera": {"type": "perspective", "fov": 35,
                       "to_world": {"lookat": {"origin": [-0.8, -3.0, 1.1], "target": [0.1, 1.0, 0.5],
                                               "up": [0, 0, 1]}},
                       "film": {"type": "hdrfilm", "width": res, "height": res}},
            "mirror": {"type": "rectangle",
                       "to_world": [{"scale": [1.2, 0.8, 1]}, {"rotate": {"axis": [1, 0, 0], "angle": 90}},
                                    {"translate": [0, 1.0, 0.85]}],
                       "bsdf": bsdf or {"type": "conductor"}},
            "box": {"type": "cube", "to_world": [{"scale": [0.2, 0.2, 0.25]}, {"translate": list(box)}],
                    "bsdf": {"type": "diffuse", "reflectance": 0.2}},
            "sky": {"type": "constant", "radiance": 1.0}}
    if floor:
        spec["floor"] = {"type": "rectangle", "to_world": {"scale": [3, 3, 1]},
                         "bsdf": {"type": "diffuse", "reflectance": 0.6}}
    spec.update(extra or {})
    return wr.load_dict(spec)


def test_box_seen_in_a_mirror_matches_finite_differences(monkeypatch):
    """The box translating along x: its silhouette moves in the image and in the mirror.
    Measured at 8 + 8 seeds: every tile within 1.2σ; without the mirror world the tiles
    holding the reflection are off by up to 23σ, and the interior term alone by 24σ."""
    scene = mirror_scene()
    d = (1.0, 0.0, 0.0)
    fd = fd_images(scene, "box.translate", d, 1e-3, 256, range(1000, 1008))
    ours = our_images(scene, "box.translate", d, range(8), spp=32, sppe=32, sppse=32)
    assert_agrees(ours, fd, "box.translate in a mirror")
    interior = our_images(scene, "box.translate", d, range(4), boundary=False, spp=8)
    assert_disagrees(interior, fd, "box.translate in a mirror, boundary=False")
    flat = mirrors.flat_planes
    monkeypatch.setattr(mirrors, "flat_planes", lambda scene, V: ([], flat(scene, V)[1]))
    plain = our_images(scene, "box.translate", d, range(4), spp=32, sppe=32, sppse=32)
    assert_disagrees(plain, fd, "box.translate in a mirror, no mirror world")


def test_camera_rotation_in_front_of_a_mirror_matches_finite_differences():
    """The camera rotating: every pixel moves, the box's reflected silhouette with the
    camera (camera edges of the reflected box), and the floor points seen in the mirror turn
    with the ray (ḋ' = R ḋ). Measured: worst tile 2.1σ; the interior term alone 71σ."""
    scene = mirror_scene(floor=True, box=(0.2, 0.2, 0.25))
    d = (0.3, -0.2, 0.5)
    fd = fd_images(scene, "camera.rotate", d, 1e-3, 1024, range(1000, 1008))
    ours = our_images(scene, "camera.rotate", d, range(8), spp=32, sppe=32, sppse=32)
    assert_agrees(ours, fd, "camera.rotate with a mirror")
    interior = our_images(scene, "camera.rotate", d, range(4), boundary=False, spp=8)
    assert_disagrees(interior, fd, "camera.rotate with a mirror, boundary=False")


@pytest.mark.parametrize("name,direction", [("box.translate", (1.0, 0.4, -0.3)),
                                            ("camera.rotate", (0.3, -0.2, 0.5)),
                                            ("camera.translate", (0.2, 0.5, -0.1))])
def test_gradient_equals_adjoint_weighted_derivative_image_in_a_mirror(name, direction):
    """Reverse mode folds the reflected vertices' adjoints back (g += R g_copy) and turns
    the camera paths' direction adjoints at the mirror; forward mode reflects velocities
    and turns ḋ: with the same samples, gradient · v = Σ adjoint · derivative_image."""
    scene = mirror_scene(16, floor=True)
    adj = np.random.default_rng(4).random((16, 16, 3)).astype(np.float32)
    g = wr.gradient(scene, adj, [name], spp=2, seed=3)[name]
    img = wr.derivative_image(scene, name, direction=direction, spp=2, seed=3)
    assert np.isclose(float(np.sum(np.asarray(g) * np.asarray(direction))), float(np.sum(adj * img)),
                      rtol=1e-4, atol=1e-5), name


def slab_scene(res=32):
    """The box behind a 3 x 2.4 pane of glass (IOR 1.5) 0.4 thick, turned 30° about z, so
    that the view through it is shifted by about 1.5 pixels."""
    return wr.load_dict({
        "type": "scene", "integrator": {"type": "path", "max_depth": 6},
        "camera": {"type": "perspective", "fov": 30,
                   "to_world": {"lookat": {"origin": [0.3, -3.0, 0.7], "target": [0.0, 1.0, 0.5], "up": [0, 0, 1]}},
                   "film": {"type": "hdrfilm", "width": res, "height": res}},
        "pane": {"type": "cube", "to_world": [{"scale": [1.5, 0.2, 1.2]}, {"rotate": {"axis": [0, 0, 1], "angle": 30}},
                                              {"translate": [-0.2, -0.5, 0.5]}],
                 "bsdf": {"type": "dielectric", "int_ior": 1.5}},
        "box": {"type": "cube", "to_world": [{"scale": [0.2, 0.2, 0.25]}, {"translate": [0.0, 0.8, 0.5]}],
                "bsdf": {"type": "diffuse", "reflectance": 0.2}},
        "sky": {"type": "constant", "radiance": 1.0}})


def test_box_seen_through_a_glass_slab_matches_finite_differences(monkeypatch):
    """The box translating along x behind a thick, turned pane: its silhouette is seen
    through the slab's two faces, shifted sideways. Every 8×8 tile within 3.5σ (measured:
    2.0-2.7σ at the worst tile over two sets of 32 seeds); without the slab terms (the
    straight view only) tiles are off by up to 53σ, and the interior term alone by 54σ.

    The image sum is not tested: refraction through the pane's rim (faces that are not
    parallel, warp_rte.mirrors.limits) is missed, and it shows in the sum. Measured, 4 × 32
    seeds of ours (at cb28000 and d2fdae3) against 3 × 32 of the FD: 3.8 ± 0.5 against
    8.5 ± 1.2 (per FD set 10.9, 6.7, 7.9), 3.6σ apart; the one FD set this test uses put
    the sum at -2.3σ to -3.2σ, so the earlier 3σ bound held or failed by chance."""
    scene = slab_scene()
    d = (1.0, 0.0, 0.0)
    fd = fd_images(scene, "box.translate", d, 1e-3, 512, range(1000, 1032))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")       # the pane's rim and reflections are not covered
        ours = our_images(scene, "box.translate", d, range(32), spp=32, sppe=32, sppse=32)
        assert_agrees(ours, fd, "box.translate behind a slab", image_sum=False)
        interior = our_images(scene, "box.translate", d, range(4), boundary=False, spp=8)
        assert_disagrees(interior, fd, "box.translate behind a slab, boundary=False")
        monkeypatch.setattr(mirrors, "flat_slabs", lambda scene, V: [])
        plain = our_images(scene, "box.translate", d, range(8), spp=32, sppe=32, sppse=32)
    assert_disagrees(plain, fd, "box.translate behind a slab, no slab terms")


@pytest.mark.parametrize("name,direction", [("box.translate", (1.0, 0.4, -0.3)),
                                            ("camera.rotate", (0.3, -0.2, 0.5)),
                                            ("camera.translate", (0.2, 0.5, -0.1))])
def test_gradient_equals_adjoint_weighted_derivative_image_through_a_slab(name, direction):
    """The slab terms' reverse forms (camera_slab_kernel, slab_sample) against their
    forward forms, on the same samples: gradient · v = Σ adjoint · derivative_image."""
    scene = slab_scene(16)
    adj = np.random.default_rng(5).random((16, 16, 3)).astype(np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        g = wr.gradient(scene, adj, [name], spp=2, seed=3)[name]
        img = wr.derivative_image(scene, name, direction=direction, spp=2, seed=3)
    assert np.isclose(float(np.sum(np.asarray(g) * np.asarray(direction))), float(np.sum(adj * img)),
                      rtol=1e-4, atol=1e-5), name


def _warnings(scene, name):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        wr.derivative_image(scene, name, direction=(1.0, 0.0, 0.0), spp=1, sppe=1, sppse=1)
    return [str(x.message) for x in w if issubclass(x.category, UserWarning)]


def test_what_mirrors_and_slabs_still_miss_is_named_at_the_call():
    """A still, flat mirror is covered: no warning. What is not is named by the call that
    meets it: refraction by a single flat face, a smooth shape that is neither flat nor a
    slab, the other views through a slab's shape, two mirrors (reflections of
    reflections), and a mirror that moves."""
    assert _warnings(mirror_scene(8), "box.translate") == []
    glass = _warnings(mirror_scene(8, bsdf={"type": "dielectric"}), "box.translate")
    assert len(glass) == 1 and "one refracting face" in glass[0] and "'mirror'" in glass[0]
    ball = {"ball": {"type": "sphere", "radius": 0.2, "center": [-0.5, 0.3, 0.4], "bsdf": {"type": "conductor"}}}
    curved = _warnings(mirror_scene(8, extra=ball), "box.translate")
    assert len(curved) == 1 and "neither flat nor slabs" in curved[0] and "'ball'" in curved[0]
    pane = _warnings(slab_scene(8), "box.translate")
    assert len(pane) == 1 and "only those through two parallel faces" in pane[0] and "'pane'" in pane[0]
    second = {"mirror2": {"type": "rectangle", "to_world": [{"rotate": {"axis": [0, 1, 0], "angle": 90}},
                                                            {"translate": [1.5, 0.0, 0.8]}],
                          "bsdf": {"type": "conductor"}}}
    two = _warnings(mirror_scene(8, extra=second), "box.translate")
    assert len(two) == 1 and "more than one of the mirrors and slabs" in two[0]
    moving = _warnings(mirror_scene(8), "mirror.translate")
    assert len(moving) == 1 and "move" in moving[0] and "'mirror'" in moving[0]


def test_the_mirror_and_pane_example_runs(tmp_path):
    """examples/mirror_and_pane.py at 16x16: it writes its images, the derivative images are
    finite and not zero, and no two of the scene's shapes cut through each other."""
    import importlib.util
    from pathlib import Path

    from warp_rte.piercings import piercing_pairs
    path = Path(__file__).resolve().parent.parent / "examples" / "mirror_and_pane.py"
    spec = importlib.util.spec_from_file_location("mirror_and_pane", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    ex = mod.Example(res=16, spp=2, out=str(tmp_path))
    assert piercing_pairs(ex.scene) == []
    ex.render()
    for shape in ("box", "box2"):
        d = ex.step(shape)
        assert np.all(np.isfinite(d)) and np.abs(d).sum() > 0.0, shape
        assert (tmp_path / f"mirror_and_pane_d{shape}.png").is_file()
    assert (tmp_path / "mirror_and_pane.exr").is_file()
