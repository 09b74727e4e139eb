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
import pytest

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


def test_warnings_name_nested_media_but_no_crossing_limit():
    """gradient warned that crossings past the fourth were not differentiated; it still
    warns about the bias of nested media's silhouettes (the xfail test below)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        wr.gradient(nested_boxes(), np.ones((RES, RES, 3), np.float32), ["camera.translate"],
                    spp=1, sppe=1, sppse=1)
    messages = [str(w.message) for w in caught]
    assert not [m for m in messages if "not differentiated" in m], messages
    assert [m for m in messages if "bound media nested in other media" in m and "box1" in m], messages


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


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="known bias: camera motion seen across nested media "
                   "(README, Not covered); found while testing the crossings")
def test_camera_translation_outside_two_nested_media_matches_fd():
    """The camera outside two nested fog cubes (their silhouettes in view, single and double
    scattering): the gradient misses the FD by 5-15 % (measured on seeds 0-15: z = (-4.7,
    -2.7, -5.9), gradient (-112.8, -125.1, -0.2) against FD (-97.6, -118.8, 12.8)). With
    one cube the camera-pose tests pass, and the crossing limit plays no part here (at most
    four crossings a ray): the cause lies in the boundary terms of nested media."""
    scene = nested_boxes(2, origin=(0.6, -4.0, 0.9), target=(0, 0, 0), fov=40.0, max_depth=3, inside=False)
    z, ours, fd = translation_z(scene, range(16), edge_spp=16, fd_spp=64)
    assert np.all(np.abs(z) < 4.0), (ours, fd, z)
