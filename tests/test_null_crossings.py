"""Rays that cross many index-matched (null) interfaces: every crossing's motion is
differentiated.

The walk records the first MAX_LIVE_CROSSINGS crossings of a ray and adds the motion of
their faces after its loop; crossings past those are found again, one by one, by
`kernels/walk.py:nth_crossing`. Before, their motion was dropped.

The scene: eight nested cubes of homogeneous fog, denser inwards, under a constant sky.
A camera inside the innermost cube sees the sky through all eight (eight crossings a
primary ray), with max_depth 1: the image is the sky's transmittance, and the derivative
by the camera's translation is the motion of the crossings alone, with no silhouette in
view. Our gradient of three image sums is compared with central finite differences of the
render with common random numbers, over the same seeds.
"""
from __future__ import annotations

import warnings

import numpy as np

import warp_rte as wr
from warp_rte.kernels.walk import MAX_LIVE_CROSSINGS

RES = 24
N_BOXES = 8
H = 0.02                 # camera translation step of the FD
DIRECTION = np.array([0.4, 1.0, 0.3])


def nested_boxes(n: int = N_BOXES, origin=(0.05, -0.08, 0.03), target=(0.3, 1.0, 0.2), fov: float = 70.0,
                 max_depth: int = 1, inside: bool = True) -> wr.Scene:
    """n nested fog cubes (half-sizes 1, 0.9, ...); `inside`: the camera sits in the innermost."""
    d = {"type": "scene",
         "integrator": {"type": "volpath", "max_depth": max_depth},
         "camera": {"type": "perspective", "fov": fov,
                    "to_world": {"lookat": {"origin": list(origin), "target": list(target), "up": [0, 0, 1]}},
                    "film": {"type": "hdrfilm", "width": RES, "height": RES}},
         "sky": {"type": "constant", "radiance": 1.0}}
    for i in range(n):
        box = {"type": "cube", "to_world": {"scale": 1.0 - 0.1 * i}, "bsdf": {"type": "null"},
               "interior": {"type": "homogeneous", "id": f"m{i}", "sigma_t": 0.25 + 0.2 * i, "albedo": 0.6}}
        if i > 0:
            box["exterior"] = {"type": "ref", "id": f"m{i - 1}"}
        d[f"box{i}"] = box
    scene = wr.load_dict(d)
    if inside:
        scene.sensors[0].medium = scene.media[-1]      # the camera sits in the innermost fog
    return scene


def test_the_scene_crosses_more_faces_than_are_recorded():
    assert 2 * N_BOXES > MAX_LIVE_CROSSINGS


def test_no_warning_about_crossings_or_nested_media():
    """gradient warned that crossings past the fourth were not differentiated, and later
    that the boundary terms across nested media's silhouettes were biased (that was the
    camera lying in a face's plane, test_camera_translation_outside_two_nested_media...)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        wr.gradient(nested_boxes(), np.ones((RES, RES, 3), np.float32), ["camera.translate"],
                    spp=1, sppe=1, sppse=1)
    messages = [str(w.message) for w in caught]
    assert not [m for m in messages if "not differentiated" in m or "nested" in m], messages


def _adjoints() -> list[np.ndarray]:
    """Three functionals of the image: its sum, its left half and its top half."""
    total = np.ones((RES, RES, 3), np.float32)
    left, top = np.zeros_like(total), np.zeros_like(total)
    left[:, :RES // 2] = 1.0
    top[:RES // 2] = 1.0
    return [total, left, top]


def translation_z(scene: wr.Scene, seeds: range, edge_spp: int, fd_spp: int) -> tuple:
    """z-scores of the three functionals' derivatives along DIRECTION: our gradient (16 spp,
    `edge_spp` edge samples) against CRN central FD of `fd_spp` renders, over `seeds`."""
    adjs = _adjoints()
    ours, fd = [], []
    for seed in seeds:
        ours.append([float(np.dot(wr.gradient(scene, a, ["camera.translate"], spp=16, seed=seed, sppe=edge_spp,
                                              sppse=edge_spp)["camera.translate"], DIRECTION)) for a in adjs])
        sums = []
        for sign in (1, -1):
            scene.params["camera.translate"] = sign * H * DIRECTION
            img = wr.render(scene, spp=fd_spp, seed=seed)
            sums.append([float(np.sum(a * img)) for a in adjs])
        scene.params["camera.translate"] = np.zeros(3)
        fd.append((np.array(sums[0]) - np.array(sums[1])) / (2 * H))
    ours, fd = np.array(ours), np.array(fd)
    se = np.sqrt(ours.var(axis=0, ddof=1) / len(ours) + fd.var(axis=0, ddof=1) / len(fd))
    return (ours.mean(axis=0) - fd.mean(axis=0)) / se, ours.mean(axis=0), fd.mean(axis=0)


def test_camera_translation_inside_eight_nested_media_matches_fd():
    """Measured: z = (-0.7, -1.7, 0.5) on seeds 0-7 and (-0.2, 0.5, 0.4) on 0-23. Without the
    crossings past the fourth the gradient was half the FD: z = (-21, -25, -12)."""
    z, ours, fd = translation_z(nested_boxes(), range(8), edge_spp=4, fd_spp=16)
    assert np.all(np.abs(z) < 4.0), (ours, fd, z)


def test_camera_translation_outside_two_nested_media_matches_fd():
    """The camera outside two nested fog cubes, their silhouettes in view (single and double
    scattering). Measured on seeds 0-15: z = (0.29, 0.37, -0.00), gradient (-99.7, -118.7,
    13.1) against FD (-100.6, -119.4, 13.1).

    This test was an expected failure, read as a 5-15 % bias of nested media, with the
    camera at z = 0.9: in the plane of the inner cube's top face. There the image has a
    kink, and no derivative exists. Moving up shows that face from above, while moving
    down hides it, so the outline moves differently on the two sides. Central differences
    average the two one-sided slopes (z = (-4.7, -2.7, -5.9) there). A single cube of
    half-size 0.9 seen from z = 0.9 does the same, and one of half-size 1 does not."""
    scene = nested_boxes(2, origin=(0.6, -4.0, 0.95), target=(0, 0, 0), fov=40.0, max_depth=3, inside=False)
    z, ours, fd = translation_z(scene, range(16), edge_spp=16, fd_spp=64)
    assert np.all(np.abs(z) < 4.0), (ours, fd, z)
