"""The derivative of transmittance through index-matched media with respect to the ray and
the interface's vertices, against the closed form.

This guards a Warp trap (kernels/walk.py): code after a dynamic loop, in the same function,
sees the loop's variables at their initial values in the adjoint, so distances to crossed
faces computed there had no derivative at all (∂T/∂origin came out exactly 0).
"""
import numpy as np
import warp as wp

import warp_rte as wr
from warp_rte.kernels.geometry import Geometry
from warp_rte.kernels.media import Media
from warp_rte.kernels.walk import WalkLog
from warp_rte.kernels.medium_nee import transmittance
from warp_rte.upload import DeviceScene

SIGMA = 1.0


@wp.kernel
def transmittance_kernel(geo: Geometry, media: Media, o: wp.array(dtype=wp.vec3),
                         d: wp.array(dtype=wp.vec3), out: wp.array(dtype=float)):
    i = wp.tid()
    rng = wp.rand_init(1, i)
    T, rng = transmittance(geo, media, WalkLog(), 0, o[i], wp.normalize(d[i]), 100.0, -1, -1, rng)
    out[i] = T[0]


def box_transmittance(o: np.ndarray, d: np.ndarray) -> float:
    """exp(-σ chord) of the ray o + t d through the cube [-1, 1]^3."""
    d = d / np.linalg.norm(d)
    with np.errstate(divide="ignore"):
        a, b = (-1 - o) / d, (1 - o) / d
    t0, t1 = np.max(np.minimum(a, b)), np.min(np.maximum(a, b))
    return float(np.exp(-SIGMA * max(t1 - max(t0, 0.0), 0.0)))


def test_transmittance_gradient_through_a_null_box_is_the_closed_form():
    """Rays through a null cube holding an absorber (one entering and leaving by different
    faces, one entering by the top and leaving by a side, one missing): T and ∂T/∂origin to 1e-4 of central
    differences of the closed form; the vertices' adjoint sums to -∂T/∂origin (moving the
    box is moving the ray the other way)."""
    scene = wr.load_dict({"type": "scene",
                          "camera": {"type": "perspective", "film": {"type": "hdrfilm", "width": 4, "height": 4}},
                          "box": {"type": "cube", "bsdf": {"type": "null"},
                                  "interior": {"type": "homogeneous", "id": "fog", "sigma_t": SIGMA,
                                               "albedo": 0.0}}})
    ds = DeviceScene(scene, grad_params={"box.translate"})
    origins = np.array([[-3.0, 0.2, 0.1], [-3.0, -0.4, 2.5], [-3.0, 0.2, 0.1]])
    directions = np.array([[1.0, 0.3, 0.2], [1.0, 0.25, -0.5], [1.0, -0.1, 0.5]])
    o = wp.array(origins.astype(np.float32), dtype=wp.vec3, requires_grad=True)
    d = wp.array(directions.astype(np.float32), dtype=wp.vec3, requires_grad=True)
    out = wp.zeros(3, dtype=float, requires_grad=True)
    tape = wp.Tape()
    with tape:
        wp.launch(transmittance_kernel, dim=3, inputs=[ds.geometry, ds.media, o, d], outputs=[out])
    tape.backward(grads={out: wp.array(np.ones(3, np.float32), dtype=float)})
    h = 1e-5
    for i, (oi, di) in enumerate(zip(origins, directions)):
        assert abs(out.numpy()[i] - box_transmittance(oi, di)) < 1e-5
        fd = [(box_transmittance(oi + h * e, di) - box_transmittance(oi - h * e, di)) / (2 * h) for e in np.eye(3)]
        np.testing.assert_allclose(o.grad.numpy()[i], fd, atol=1e-4)
    assert np.abs(o.grad.numpy()[0]).max() > 0.1                    # the check has teeth
    np.testing.assert_allclose(ds.geometry.vertices.grad.numpy().sum(axis=0), -o.grad.numpy().sum(axis=0),
                               atol=1e-4)


@wp.kernel
def transmittance_to_point_kernel(geo: Geometry, media: Media, o: wp.array(dtype=wp.vec3),
                                  p: wp.array(dtype=wp.vec3), out: wp.array(dtype=float)):
    i = wp.tid()
    rng = wp.rand_init(1, i)
    v = p[i] - o[i]
    dist = wp.length(v)
    T, rng = transmittance(geo, media, WalkLog(), 0, o[i], v / dist, dist, 0, -1, rng)
    out[i] = T[0]


def test_transmittance_gradient_to_a_point_inside_a_medium():
    """T = exp(-σ |p - o|) between two points inside fog (a light sample's shadow ray): the
    live distance is the segment's end, differentiated once (it was counted twice, in the
    loop and after it: 2x the closed form)."""
    scene = wr.load_dict({"type": "scene",
                          "camera": {"type": "perspective", "film": {"type": "hdrfilm", "width": 4, "height": 4}},
                          "box": {"type": "cube", "to_world": {"scale": 3.0}, "bsdf": {"type": "null"},
                                  "interior": {"type": "homogeneous", "id": "fog", "sigma_t": SIGMA,
                                               "albedo": 0.0}}})
    ds = DeviceScene(scene)
    o_np, p_np = np.array([0.1, 0.2, -0.5]), np.array([0.5, 0.3, 0.4])
    o = wp.array(o_np[None].astype(np.float32), dtype=wp.vec3, requires_grad=True)
    p = wp.array(p_np[None].astype(np.float32), dtype=wp.vec3, requires_grad=True)
    out = wp.zeros(1, dtype=float, requires_grad=True)
    tape = wp.Tape()
    with tape:
        wp.launch(transmittance_to_point_kernel, dim=1, inputs=[ds.geometry, ds.media, o, p], outputs=[out])
    tape.backward(grads={out: wp.array(np.ones(1, np.float32), dtype=float)})
    r = np.linalg.norm(p_np - o_np)
    T = np.exp(-SIGMA * r)
    # the shadow ray stops 1e-5 of the distance short of p (kernels/volpath.py transmittance)
    assert abs(out.numpy()[0] / T - 1.0) < 2e-5
    np.testing.assert_allclose(o.grad.numpy()[0], SIGMA * T * (p_np - o_np) / r, atol=1e-5)
    np.testing.assert_allclose(p.grad.numpy()[0], -SIGMA * T * (p_np - o_np) / r, atol=1e-5)
