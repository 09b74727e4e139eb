"""Gradients of paths deeper than one differentiable launch (GRAD_SEGMENT events).

The gradient chains launches until every path has ended, so it differentiates the same
paths as the render, to any max_depth. Before, it stopped at 16 events while the render
went on: on this dense, bright fog box ∂ΣI/∂σt came out about 4x too large in magnitude.
Each test compares our gradient (mean over seeds) with central finite differences of the
render, with common random numbers (the same seed on both sides of σt ± h), over the
same seeds; the z-score combines both standard errors.
"""
import numpy as np

import warp_rte as wr
from warp_rte.kernels.volpath import GRAD_SEGMENT

RES = 32
SIGMA_T = 6.0
H = 0.3                 # 5 % of σt: the FD noise falls as 1/sqrt(h), its bias is O(h²)


def fog_box(max_depth: int) -> wr.Scene:
    """A cube of fog (σt 6, albedo 0.99: about 12 mean free paths across) under a constant
    sky of radiance 1. Paths scatter tens of times before they leave."""
    return wr.load_dict({
        "type": "scene",
        "integrator": {"type": "volpath", "max_depth": max_depth},
        "camera": {"type": "perspective", "fov": 45.0,
                   "to_world": {"lookat": {"origin": [0, -4.5, 0], "target": [0, 0, 0], "up": [0, 0, 1]}},
                   "film": {"type": "hdrfilm", "width": RES, "height": RES}},
        "box": {"type": "cube", "bsdf": {"type": "null"},
                "interior": {"type": "homogeneous", "id": "fog", "sigma_t": SIGMA_T, "albedo": 0.99}},
        "sky": {"type": "constant", "radiance": 1.0},
    })


def quadrant_adjoints() -> list[np.ndarray]:
    """Two adjoints that measure five numbers: channel c of the σt gradient is ∂(Σ channel c
    of the adjoint-weighted image)/∂σt_c (a grey scene: channels do not mix). The first
    picks quadrants 0, 1, 2 in channels 0, 1, 2; the second quadrant 3 and the image sum."""
    a = np.zeros((2, RES, RES, 3), np.float32)
    h = RES // 2
    quads = [(slice(0, h), slice(0, h)), (slice(0, h), slice(h, RES)),
             (slice(h, RES), slice(0, h)), (slice(h, RES), slice(h, RES))]
    for c, q in enumerate(quads[:3]):
        a[0][q + (c,)] = 1.0
    a[1][quads[3] + (0,)] = 1.0
    a[1][..., 1] = 1.0
    return [a[0], a[1]]


def gradient_vs_fd(max_depth: int, spp: int, seeds) -> tuple[np.ndarray, np.ndarray]:
    """z-scores of (4 quadrant sums, image sum) of ∂I/∂σt: ours against CRN central FD."""
    scene = fog_box(max_depth)
    adjs = quadrant_adjoints()
    ours, fd = [], []
    for seed in seeds:
        g = [wr.gradient(scene, a, ["fog.sigma_t"], spp=spp, seed=seed, boundary=False)["fog.sigma_t"]
             for a in adjs]
        ours.append([g[0][0], g[0][1], g[0][2], g[1][0], g[1][1]])
        imgs = []
        for s in (SIGMA_T + H, SIGMA_T - H):
            scene.params["fog.sigma_t"] = s
            img = wr.render(scene, spp=spp, seed=seed)[..., 0]
            imgs.append(np.array([np.sum(a[..., c] * img) for a, c in
                                  [(adjs[0], 0), (adjs[0], 1), (adjs[0], 2), (adjs[1], 0), (adjs[1], 1)]]))
        scene.params["fog.sigma_t"] = SIGMA_T
        fd.append((imgs[0] - imgs[1]) / (2 * H))
    ours, fd = np.asarray(ours), np.asarray(fd)
    n = len(ours)
    se = np.sqrt(ours.var(axis=0, ddof=1) / n + fd.var(axis=0, ddof=1) / n)
    return (ours.mean(axis=0) - fd.mean(axis=0)) / se, ours.mean(axis=0)


def test_gradient_follows_paths_of_any_depth():
    """max_depth 256: most paths here outlive several launches (GRAD_SEGMENT events each).
    Quadrants and the image sum within 3.5 sigma of the FD; truncated at 16 events, the
    sum was more than 10 sigma off at these settings."""
    z, mean = gradient_vs_fd(256, spp=16, seeds=range(12))
    assert np.abs(z).max() < 3.5, f"z = {np.round(z, 2)}, ours = {np.round(mean, 3)}"


def test_truncated_depth_matches_its_own_render():
    """max_depth 8 (< 2 launches): the gradient differentiates exactly the paths the render
    keeps, so it agrees with the FD of that truncated render."""
    assert 8 > GRAD_SEGMENT
    z, mean = gradient_vs_fd(8, spp=16, seeds=range(8))
    assert np.abs(z).max() < 3.5, f"z = {np.round(z, 2)}, ours = {np.round(mean, 3)}"


def test_boundary_terms_follow_deep_paths(monkeypatch):
    """Reverse-mode boundary terms keep each path's vertices in per-thread scratch; a path
    longer than the scratch makes the launch run again with twice as much. With a scratch
    of 2 vertices every deep path overflows it, and the gradient must still equal
    Σ adjoint · derivative_image, whose forward mode needs no scratch."""
    import warp_rte.boundary as B

    monkeypatch.setattr(B, "SCRATCH_VERTICES", 2)
    scene = fog_box(256)
    scene.sensors[0].width = scene.sensors[0].height = 8
    adj = np.random.default_rng(2).random((8, 8, 3)).astype(np.float32)
    direction = np.array([1.0, 0.0, 0.0])
    kw = dict(spp=2, seed=3, boundary=True, sppe=2, sppse=2)
    g = wr.gradient(scene, adj, ["box.translate"], **kw)["box.translate"]
    d = wr.derivative_image(scene, "box.translate", direction=direction, **kw)
    assert abs(float(np.sum(adj * d))) > 1e-3          # the fog box's motion is seen
    assert np.isclose(float(g @ direction), float(np.sum(adj * d)), rtol=1e-3, atol=1e-6)
