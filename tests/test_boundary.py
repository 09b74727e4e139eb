"""Boundary terms (B) and (C) of docs/estimator.md: moving occluders, cameras, vertices, lights.

References: the S3 finite-difference image in tests/data/refs (Mitsuba 3), and our own
central finite differences with common random numbers (the same seed on both sides, a
small step) for everything else. Our standard errors are measured over independent
seeds; the FD's likewise, over its own seeds. Tile statistics combine both.

Against our own FD, image sums must agree within 3σ and each tile within 3.5σ (a dozen
to sixteen tiles a check, several checks, and estimates with somewhat heavy tails measured
over 12-16 seeds: 3σ per tile fails by chance now and then). Where a finite difference sees
no change at all in a tile (the outer tail of a penumbra, where the derivative is tiny and a
step of 1e-3 flips no sample), its measured standard error is 0 while ours is not: tile
checks therefore allow |Δ| <= 3.5σ + 1e-3·max|tile|. The S3 check against Mitsuba's FD uses
3σ for the sum and every tile, as specified.
"""
import warnings

import numpy as np
import pytest

import warp_rte as wr
from warp_rte.boundary import BoundaryTerms, build_edge_arrays, velocities
from warp_rte.upload import DeviceScene

from conftest import REFS, batch_mean_and_stderr, ref, sum_z, tile_sums, tile_z


# --------------------------------------------------------------------------- helpers
def fd_images(scene, name, direction, h, spp, seeds, channel=0):
    """Central differences (I(π + h d) - I(π - h d)) / 2h, same seed on both sides."""
    v0 = np.asarray(scene.params[name], np.float64).copy()
    d = np.asarray(direction, np.float64)
    out = []
    try:
        for s in seeds:
            scene.params[name] = v0 + h * d
            ip = wr.render(scene, spp=spp, seed=s)[..., channel].astype(np.float64)
            scene.params[name] = v0 - h * d
            im = wr.render(scene, spp=spp, seed=s)[..., channel].astype(np.float64)
            out.append((ip - im) / (2.0 * h))
    finally:
        scene.params[name] = v0
    return np.array(out)


def our_images(scene, name, direction, seeds, boundary=True, channel=0, **kw):
    return np.array([wr.derivative_image(scene, name, direction=direction, seed=s,
                                         boundary=boundary, **kw)[..., channel].astype(np.float64)
                     for s in seeds])


def agreement(ours, fd, tile=8):
    """(image-sum z, tile z, tile tolerance test) for two stacks of independent estimates."""
    so, sf = ours.sum(axis=(1, 2)), fd.sum(axis=(1, 2))
    z_sum = (so.mean() - sf.mean()) / np.sqrt(so.var(ddof=1) / len(so) + sf.var(ddof=1) / len(sf) + 1e-30)
    to = np.array([tile_sums(x, tile) for x in ours])
    tf = np.array([tile_sums(x, tile) for x in fd])
    diff = to.mean(0) - tf.mean(0)
    sig = np.sqrt(to.var(0, ddof=1) / len(to) + tf.var(0, ddof=1) / len(tf))
    z = diff / np.maximum(sig, 1e-30)
    ok = np.abs(diff) <= 3.5 * sig + 1e-3 * np.abs(tf.mean(0)).max()
    return float(z_sum), z, ok


def assert_agrees(ours, fd, label, tile=8, image_sum=True):
    """Every tile within 3.5σ (agreement), and the image sum within 3σ unless image_sum is
    False (where a known missed term sits in the sum: the caller says which)."""
    z_sum, z, ok = agreement(ours, fd, tile)
    bad = np.argwhere(~ok)
    assert not image_sum or abs(z_sum) < 3.0, f"{label}: image sum z = {z_sum:.2f}"
    assert ok.all(), f"{label}: tiles {bad.tolist()} off, z = {z[~ok].round(2).tolist()}"


def assert_disagrees(ours, fd, label, tile=8):
    z_sum, z, ok = agreement(ours, fd, tile)
    assert abs(z_sum) > 5.0 or np.abs(z).max() > 8.0, \
        f"{label}: should disagree, but sum z = {z_sum:.2f}, worst tile z = {np.abs(z).max():.2f}"


def s3_small(res=32):
    scene = wr.load_file(str(REFS / "S3.xml"))
    scene.sensors[0].width = scene.sensors[0].height = res
    return scene


def s3_dict(occluder, res=32):
    """S3 as a dict, with the occluder given: a `cube` or the watertight OBJ box."""
    return {"type": "scene", "integrator": {"type": "path", "max_depth": 2},
            "camera": {"type": "perspective", "fov": 40,
                       "to_world": {"lookat": {"origin": [0, -3, 3], "target": [0, 0, 0], "up": [0, 0, 1]}},
                       "film": {"type": "hdrfilm", "width": res, "height": res}},
            "ground": {"type": "rectangle", "to_world": {"scale": [5, 5, 1]},
                       "bsdf": {"type": "diffuse", "reflectance": 0.5}},
            "occluder": occluder,
            "light": {"type": "rectangle",
                      "to_world": [{"scale": [0.5, 0.5, 1]}, {"rotate": {"axis": [1, 0, 0], "angle": 180}},
                                   {"translate": [-0.75, 0.5, 2]}],
                      "bsdf": {"type": "diffuse", "reflectance": 0.0},
                      "emitter": {"type": "area", "radiance": 10.0}}}


MITSUBA_CUBE = {"type": "cube", "to_world": [{"scale": [0.25, 0.25, 0.25]}, {"translate": [0, 0, 0.5]}],
                "bsdf": {"type": "diffuse", "reflectance": 0.5}}
OBJ_BOX = {"type": "obj", "filename": str(REFS / "occluder_box.obj"), "face_normals": True,
           "to_world": {"translate": [0, 0, 0.5]}, "bsdf": {"type": "diffuse", "reflectance": 0.5}}


def fog_shadow(res=32):
    """A fog box (null boundary, σt 1.5, albedo 0.8) holding a diffuse box that shadows the
    fog and the floor from a square light above; the camera sees the box's +x face through
    the fog, so that moving the box in x moves the end of those medium segments (term (C))."""
    return {"type": "scene", "integrator": {"type": "volpath", "max_depth": 6},
            "camera": {"type": "perspective", "fov": 35,
                       "to_world": {"lookat": {"origin": [4.0, -1.2, 2.2], "target": [0, 0, 0.6], "up": [0, 0, 1]}},
                       "film": {"type": "hdrfilm", "width": res, "height": res}},
            "ground": {"type": "rectangle", "to_world": {"scale": [3, 3, 1]},
                       "bsdf": {"type": "diffuse", "reflectance": 0.5}},
            "fogbox": {"type": "cube", "to_world": [{"scale": [1.0, 1.0, 0.7]}, {"translate": [0, 0, 0.7]}],
                       "bsdf": {"type": "null"},
                       "interior": {"type": "homogeneous", "id": "fog", "sigma_t": 1.5, "albedo": 0.8}},
            "occluder": {"type": "cube", "to_world": [{"scale": [0.2, 0.2, 0.2]}, {"translate": [0, 0, 0.75]}],
                         "bsdf": {"type": "diffuse", "reflectance": 0.5}},
            "light": {"type": "rectangle",
                      "to_world": [{"scale": [0.5, 0.5, 1]}, {"rotate": {"axis": [1, 0, 0], "angle": 180}},
                                   {"translate": [-0.3, 0.2, 2.2]}],
                      "bsdf": {"type": "diffuse", "reflectance": 0.0},
                      "emitter": {"type": "area", "radiance": 12.0}}}


def fog_wall(res=16):
    """A diffuse wall inside a fog box, seen through the fog, moving along its normal: no
    edge in view, so the derivative is the interior term plus term (C), and (B) from medium
    vertices that see the wall's outline."""
    return {"type": "scene", "integrator": {"type": "volpath", "max_depth": 4},
            "camera": {"type": "perspective", "fov": 20,
                       "to_world": {"lookat": {"origin": [0, -6.0, 1.0], "target": [0, 0, 1.0], "up": [0, 0, 1]}},
                       "film": {"type": "hdrfilm", "width": res, "height": res}},
            "fogbox": {"type": "cube", "to_world": [{"scale": [2.5, 2.5, 2.5]}, {"translate": [0, 0, 1.0]}],
                       "bsdf": {"type": "null"},
                       "interior": {"type": "homogeneous", "id": "fog", "sigma_t": 0.8, "albedo": 0.9}},
            "wall": {"type": "rectangle",
                     "to_world": [{"scale": [1.5, 1.5, 1]}, {"rotate": {"axis": [1, 0, 0], "angle": 90}},
                                  {"translate": [0, 0.5, 1.0]}],
                     "bsdf": {"type": "diffuse", "reflectance": 0.7}},
            "light": {"type": "rectangle",
                      "to_world": [{"scale": [1.0, 1.0, 1]}, {"rotate": {"axis": [1, 0, 0], "angle": 180}},
                                   {"translate": [0, -1.0, 3.0]}],
                      "bsdf": {"type": "diffuse", "reflectance": 0.0},
                      "emitter": {"type": "area", "radiance": 8.0}}}


def part(scene, name, direction, terms, seeds, spp):
    """One part of the boundary derivative image (warp_rte.boundary.BoundaryTerms terms)."""
    ds = DeviceScene(scene, grad_params={name})
    vel = velocities(ds, name, direction)
    return np.array([BoundaryTerms(ds, [name], s, spp, spp, 2, terms=terms).derivative_image_from(vel)[..., 0]
                     for s in seeds])


# --------------------------------------------------------------------------- S3 (Mitsuba FD)
def test_s3_occluder_translate_matches_mitsuba_fd():
    """∂I/∂x of the S3 occluder against the Mitsuba FD reference (h = 1e-3, 262k spp a side):
    image sum and every 8x8 tile within 3σ, both standard errors combined, ours over 12
    seeds. With boundary=False the interior term alone is exactly 0 here: it fails by far."""
    scene = wr.load_file(str(REFS / "S3.xml"))
    fd, fd_se = ref("S3_dx_fd_h1e-3"), ref("S3_dx_fd_h1e-3_stderr")
    ours = our_images(scene, "occluder.translate", (1.0, 0.0, 0.0), range(12), spp=1, sppe=32, sppse=32)
    mean, se = batch_mean_and_stderr(list(ours))
    z_sum = sum_z(mean, se, fd, fd_se)
    z_tiles = tile_z(mean, se, fd, fd_se)
    assert abs(z_sum) < 3.0, f"image sum z = {z_sum:.2f}"
    assert np.abs(z_tiles).max() < 3.0, f"worst tile z = {np.abs(z_tiles).max():.2f}"
    rel = np.linalg.norm(mean - fd) / np.linalg.norm(fd)
    assert rel < 0.05, f"relative L2 over pixels {rel:.3f}"
    interior = wr.derivative_image(scene, "occluder.translate", direction=(1.0, 0.0, 0.0), spp=1,
                                   seed=0, boundary=False)[..., 0]
    assert np.all(interior == 0.0)
    z_int = tile_z(interior.astype(np.float64), np.zeros_like(fd), fd, fd_se)
    assert abs(sum_z(interior.astype(np.float64), np.zeros_like(fd), fd, fd_se)) > 30.0
    assert np.abs(z_int).max() > 100.0


# --------------------------------------------------------------------------- camera (fast)
def test_camera_translate_matches_finite_differences():
    """Camera translation on S3 (32x32): every pixel moves, so the primary edges, the edges
    seen from the moving floor points (and their NEE share, relative to the light samples'
    flow) all contribute. Against central FD (h = 1e-3, common random numbers); the
    interior term alone is visibly wrong."""
    scene = s3_small()
    d = np.array([1.0, 0.0, 0.0])
    fd = fd_images(scene, "camera.translate", d, 1e-3, 512, range(1000, 1008))
    ours = our_images(scene, "camera.translate", d, range(8), spp=32, sppe=32, sppse=32)
    assert_agrees(ours, fd, "camera.translate")
    interior = our_images(scene, "camera.translate", d, range(4), boundary=False, spp=4)
    assert_disagrees(interior, fd, "camera.translate, boundary=False")


# --------------------------------------------------------------------------- consistency
@pytest.mark.parametrize("name,direction", [
    ("occluder.translate", (1.0, 0.3, -0.2)), ("occluder.rotate", (0.3, 0.5, 0.1)),
    ("camera.translate", (0.2, 0.1, 0.3)), ("camera.rotate", (0.1, -0.2, 0.3)), ("camera.fov", None),
    ("light.translate", (0.4, -0.2, 0.1))])
def test_gradient_equals_adjoint_weighted_derivative_image(name, direction):
    """Reverse mode (gradient, adjoints through the placement tape) and forward mode
    (derivative_image, velocities) run the same boundary samples for the same seed:
    gradient(adjoint)·direction = Σ adjoint · derivative_image to float rounding."""
    scene = s3_small(16)
    adj = np.random.default_rng(1).random((16, 16, 3)).astype(np.float32)
    g = wr.gradient(scene, adj, [name], spp=2, seed=3, boundary=True)[name]
    d = wr.derivative_image(scene, name, direction=direction, spp=2, seed=3, boundary=True)
    dirn = 1.0 if direction is None else np.asarray(direction)
    lhs = float(np.sum(np.asarray(g) * dirn))
    assert np.isclose(lhs, float(np.sum(adj * d)), rtol=1e-4, atol=1e-5), name


def test_gradient_in_media_equals_adjoint_weighted_derivative_image():
    """The same with media: term (C) at surfaces and at interfaces, and (B) at medium
    vertices, in reverse mode through the path prefix."""
    adj = np.random.default_rng(2).random((8, 8, 3)).astype(np.float32)
    for spec, name, d in ((fog_wall(8), "wall.translate", np.array([0.1, 1.0, 0.2])),
                          (fog_wall(8), "camera.translate", np.array([0.3, 0.5, -0.2])),
                          (fog_shadow(8), "occluder.translate", np.array([1.0, 0.2, 0.1]))):
        scene = wr.load_dict(spec)
        g = wr.gradient(scene, adj, [name], spp=2, seed=5)[name]
        img = wr.derivative_image(scene, name, direction=d, spp=2, seed=5)
        assert np.isclose(float(np.sum(g * d)), float(np.sum(adj * img)), rtol=1e-4, atol=1e-5), name


def test_boundary_estimate_is_deterministic_and_thread_independent():
    scene = s3_small(16)
    a = wr.derivative_image(scene, "occluder.translate", direction=(1, 0, 0), spp=1, sppe=8, sppse=8, seed=7, threads=1)
    b = wr.derivative_image(scene, "occluder.translate", direction=(1, 0, 0), spp=1, sppe=8, sppse=8, seed=7, threads=2)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)


# --------------------------------------------------------------------------- edge tables
def test_edge_tables_from_welded_positions():
    """Mitsuba's 24-vertex cube and the 8-vertex OBJ box give the same edges: 12 creases
    (the 6 face diagonals are coplanar and dropped); the rectangles have 4 boundary edges."""
    tables = []
    for occ in (MITSUBA_CUBE, OBJ_BOX):
        scene = wr.load_dict(s3_dict(occ))
        e = build_edge_arrays(DeviceScene(scene))
        occ_id = [sh.id for sh in scene.shapes].index("occluder")
        on = e["shape"] == occ_id
        assert on.sum() == 12 and e["crease"][on].all() and (e["f1"][on] >= 0).all()
        assert ((e["shape"] != occ_id) & (e["f1"] < 0)).sum() == 8      # ground and light outlines
        tables.append(e)
    assert len(tables[0]["v0"]) == len(tables[1]["v0"]) == 20


def test_degenerate_edges_are_dropped_and_derivatives_finite():
    """Vertex positions as an optimiser may leave them: one vertex of the box moved onto
    another (a zero-length edge, two zero-area triangles; the loader refuses such files,
    but a parameter update may produce them). The table has no zero-length edge, and every
    derivative is finite."""
    scene = wr.load_dict(s3_dict(OBJ_BOX, res=16))
    vp = scene.params["occluder.vertex_positions"]
    vp[7] = vp[5]                                          # collapse the edge 5-7
    scene.params["occluder.vertex_positions"] = vp
    ds = DeviceScene(scene)
    e = build_edge_arrays(ds)
    V = ds.geometry.vertices.numpy()
    assert np.all(np.linalg.norm(V[e["v0"]] - V[e["v1"]], axis=1) > 0)
    for name, d in (("occluder.translate", (1, 0, 0)), ("occluder.vertex_positions", np.eye(8, 3, 0) * 0 + 0.1)):
        img = wr.derivative_image(scene, name, direction=d, spp=2, sppe=16, sppse=16)
        assert np.all(np.isfinite(img)) and np.abs(img).sum() > 0, name
    g = wr.gradient(scene, np.ones((16, 16, 3), np.float32), ["occluder.translate", "occluder.vertex_positions"],
                    spp=2, sppe=16, sppse=16)
    assert all(np.all(np.isfinite(v)) for v in g.values())


GRAZING = {
    # the camera in the plane of the box's top face, looking along +y at it
    "edge_on_camera": {"camera.translate": (0.0, 0.0, -2.25), "camera.rotate": (np.pi / 4, 0.0, 0.0)},
    # the box's top face in the plane of the light, touching the light's edge
    "edge_on_light": {"occluder.translate": (0.0, 0.0, 1.25)},
    # the camera on the line of the box's top front edge, looking along +x
    "camera_on_edge_line": {"camera.translate": (-3.0, 2.75, -2.25),
                            "camera.rotate": tuple(np.pi / 2 * np.array([0.0, -1.0, -1.0]) / np.sqrt(2.0))},
}


@pytest.mark.parametrize("case", sorted(GRAZING))
def test_grazing_configurations_give_finite_derivatives(case):
    """Faces seen exactly edge-on from the camera or lying in the light's plane, and the
    camera on the line of an edge: every derivative stays finite, and no boundary sample is
    rejected as non-finite."""
    scene = s3_small(16)
    for k, v in GRAZING[case].items():
        scene.params[k] = np.asarray(v, np.float64)
    for name, d in (("occluder.translate", (1, 0, 0)), ("camera.translate", (0, 0, 1)), ("camera.rotate", (0, 1, 0))):
        img = wr.derivative_image(scene, name, direction=d, spp=2, sppe=16, sppse=16)
        assert np.all(np.isfinite(img)), (case, name)
        g = wr.gradient(scene, np.ones((16, 16, 3), np.float32), [name], spp=2, sppe=16, sppse=16)[name]
        assert np.all(np.isfinite(g)), (case, name)
    ds = DeviceScene(scene, grad_params={"occluder.translate"})
    bt = BoundaryTerms(ds, ["occluder.translate"], 0, 16, 16, 2)
    img = bt.derivative_image("occluder.translate", (1, 0, 0))
    assert np.all(np.isfinite(img)) and bt.stats[0] == 0


def test_point_light_poses_accepted_without_warning():
    """Point light shadows have their boundary term (warp_rte.shadows, tests/test_point_shadows.py):
    neither the light's pose nor a moving occluder raises or warns in a scene without media."""
    spec = s3_dict(OBJ_BOX, res=8)
    spec["spot"] = {"type": "point", "position": [0, 0, 3], "intensity": 5.0}
    scene = wr.load_dict(spec)
    pid = [e.id for e in scene.emitters if e.type == "point"][0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        wr.derivative_image(scene, f"{pid}.translate", direction=(1, 0, 0), spp=1, sppe=1, sppse=1)
        wr.derivative_image(scene, "occluder.translate", direction=(1, 0, 0), spp=1, sppe=1, sppse=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        wr.derivative_image(scene, f"{pid}.translate", direction=(1, 0, 0), spp=1, boundary=False)


# --------------------------------------------------------------------------- slow: FD checks
@pytest.mark.slow
@pytest.mark.parametrize("name,direction,h", [
    ("camera.rotate", (0.3, 0.2, 1.0), 1e-3),
    ("camera.fov", None, 1e-2),
    ("occluder.rotate", (0.2, 0.5, 1.0), 1e-3),
    ("occluder.vertex_positions", "vertex 7", 1e-3),
    ("light.translate", (1.0, 0.5, 0.0), 1e-3),
])
def test_pose_derivatives_match_finite_differences(name, direction, h):
    """Camera rotation and fov, a box rotation, one vertex of the box, and the light's
    translation, on S3 at 32x32 against central FD with common random numbers. The camera
    is offset by (0.03, 0.02, 0.05): in S3 the box's far top edge projects to 1/4 of the
    film height, on a pixel boundary, where an FD step is biased."""
    scene = s3_small()
    scene.params["camera.translate"] = np.array([0.03, 0.02, 0.05])
    if direction == "vertex 7":
        direction = np.zeros((8, 3))
        direction[7] = (0.3, -0.2, 0.6)
    d = 1.0 if direction is None else np.asarray(direction, np.float64)
    fd = fd_images(scene, name, d, h, 1024, range(1000, 1012))
    ours = our_images(scene, name, None if direction is None else d, range(12), spp=4, sppe=32, sppse=32)
    assert_agrees(ours, fd, name)
    interior = our_images(scene, name, None if direction is None else d, range(4), boundary=False, spp=4)
    assert_disagrees(interior, fd, f"{name}, boundary=False")


@pytest.mark.slow
def test_mitsuba_cube_and_watertight_box_agree_with_finite_differences():
    """The same occluder as Mitsuba's 24-vertex cube and as the 8-vertex OBJ: both
    derivatives agree with the FD of the cube scene (the two scenes render identically)."""
    cube, box = wr.load_dict(s3_dict(MITSUBA_CUBE)), wr.load_dict(s3_dict(OBJ_BOX))
    np.testing.assert_array_equal(wr.render(cube, spp=16, seed=0), wr.render(box, spp=16, seed=0))
    fd = fd_images(cube, "occluder.translate", (1, 0, 0), 1e-3, 1024, range(1000, 1016))
    for scene, label in ((cube, "cube"), (box, "box")):
        ours = our_images(scene, "occluder.translate", (1, 0, 0), range(16), spp=1, sppe=64, sppse=64)
        assert_agrees(ours, fd, label)


@pytest.mark.slow
def test_fog_box_shadowed_by_moving_occluder():
    """∂I/∂x of a box inside a fog box that shadows the fog and the floor, against FD. Term
    (B) at medium vertices (the shadow's edges seen from inside the fog) is essential:
    without it the comparison fails; term (C) (the end of the medium segments on the
    box's +x face) is significantly nonzero on its own."""
    scene = wr.load_dict(fog_shadow())
    name, d = "occluder.translate", np.array([1.0, 0.0, 0.0])
    fd = fd_images(scene, name, d, 4e-3, 1024, range(1000, 1012))
    ours = our_images(scene, name, d, range(12), spp=4, sppe=32, sppse=32)
    assert_agrees(ours, fd, "fog shadow")
    medium_b = part(scene, name, d, ("medium",), range(12), 32)
    assert_disagrees(ours - medium_b, fd, "fog shadow without (B) at medium vertices")
    c = part(scene, name, d, ("C",), range(12), 32).sum(axis=(1, 2))
    assert abs(c.mean()) > 5.0 * c.std(ddof=1) / np.sqrt(len(c)), f"(C) sum {c.mean():.3f}"


@pytest.mark.slow
def test_moving_wall_in_fog_needs_term_c():
    """A wall inside fog moving along its normal: no edge in view, the derivative is the
    interior term plus (C) (and (B) from medium vertices). With (C) it agrees with FD;
    without it the image sum is off by many σ."""
    scene = wr.load_dict(fog_wall())
    name, d = "wall.translate", np.array([0.0, 1.0, 0.0])
    fd = fd_images(scene, name, d, 1e-2, 2048, range(1000, 1016))
    ours = our_images(scene, name, d, range(16), spp=16, sppe=64, sppse=64)
    assert_agrees(ours, fd, "fog wall", tile=4)
    c = part(scene, name, d, ("C",), range(16), 64)
    assert_disagrees(ours - c, fd, "fog wall without (C)", tile=4)


def camera_fog(res=24):
    """examples/scenes/camera_fog.xml: a fog box beside a block on a floor before a wall,
    every edge in view moving with the camera."""
    return wr.load_file(str(REFS.parents[2] / "examples" / "scenes" / "camera_fog.xml"), res=str(res))


def light_in_fog(res=16):
    """fog_wall without the wall: the light hangs inside the fog, so phase-sampled paths hit
    it within the medium, where MIS weights vary fastest with the vertex position."""
    spec = fog_wall(res)
    del spec["wall"]
    return wr.load_dict(spec)


@pytest.mark.slow
@pytest.mark.parametrize("which,direction", [("camera_fog", (1.0, 0.0, 0.0)), ("camera_fog", (0.0, 0.0, 1.0)),
                                             ("light_in_fog", (0.0, 0.0, 1.0))])
def test_camera_translation_in_media_matches_finite_differences(which, direction):
    """Camera translation where the view crosses a fog box's faces (camera_fog) and where a
    light sits inside the fog (light_in_fog), against FD (h = 1e-2, common random numbers),
    image sum within 3σ and tiles. Before two fixes the sums were off by 12-54σ: distances to
    crossed null faces carried no derivative (a Warp adjoint trap, tests/test_walk_gradient.py),
    and frozen MIS weights do not sum to 1 once a vertex moves (kernels/emitters.py)."""
    scene = camera_fog() if which == "camera_fog" else light_in_fog()
    d = np.asarray(direction)
    fd = fd_images(scene, "camera.translate", d, 1e-2, 512, range(3000, 3012))
    ours = our_images(scene, "camera.translate", d, range(12), spp=32, sppe=32, sppse=32)
    assert_agrees(ours, fd, f"{which} camera.translate {direction}")
