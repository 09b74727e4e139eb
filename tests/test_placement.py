"""warp_rte.placement (float64 numpy) against the Warp kernels it mirrors:
kernels/placement.py (place_vertices, place_camera) and kernels/tangents.py's `project`."""
import numpy as np
import pytest
import warp as wp

import warp_rte as wr
from warp_rte import placement
from warp_rte.kernels import tangents as K
from warp_rte.kernels.camera import Camera
from warp_rte.upload import DeviceScene


def _scene(fov_axis: str, width: int = 40, height: int = 24) -> wr.Scene:
    scene = wr.load_dict({
        "type": "scene",
        "camera": {"type": "perspective", "fov": 50.0, "fov_axis": fov_axis,
                   "to_world": {"lookat": {"origin": [1.0, 2.0, -6.0], "target": [0.0, 0.0, 0.0],
                                           "up": [0.0, 1.0, 0.0]}},
                   "film": {"type": "hdrfilm", "width": width, "height": height}},
        "box": {"type": "cube", "to_world": [{"scale": [1.0, 2.0, 0.5]},
                                             {"rotate": {"axis": [0.0, 0.0, 1.0], "angle": 30.0}},
                                             {"translate": [0.5, 0.0, 1.0]}]},
        "ball": {"type": "sphere", "center": [-1.0, 0.5, 0.0], "radius": 0.7},
    })
    scene.params["box.rotate"] = [0.3, -0.2, 0.5]
    scene.params["box.translate"] = [0.1, -0.4, 0.2]
    scene.params["ball.rotate"] = [1e-5, 0.0, 2e-5]          # the kernel's Taylor branch
    scene.params["camera.rotate"] = [0.05, -0.1, 0.02]
    scene.params["camera.translate"] = [0.2, 0.1, -0.3]
    return scene


def test_world_vertices_match_place_vertices():
    scene = _scene("x")
    ds = DeviceScene(scene)
    V, N = placement.world_vertices(scene)
    assert np.allclose(V, ds.geometry.vertices.numpy(), rtol=0, atol=2e-6 * np.max(np.abs(V)))
    assert np.allclose(N, ds.geometry.normals.numpy(), rtol=0, atol=2e-6)


@pytest.mark.parametrize("fov_axis,width,height", [("x", 40, 24), ("y", 40, 24), ("diagonal", 40, 24),
                                                   ("smaller", 24, 40), ("larger", 24, 40)])
def test_camera_frame_matches_place_camera(fov_axis, width, height):
    scene = _scene(fov_axis, width, height)
    ds = DeviceScene(scene)
    assert np.allclose(placement.camera_frame(ds.sensor), ds.camera.frame.numpy(), rtol=0, atol=2e-6 * 6.5)


@wp.kernel
def _project_kernel(cam: Camera, points: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec2)):
    i = wp.tid()
    out[i] = K.project(cam, points[i])


def test_project_matches_the_kernel():
    scene = _scene("y")
    ds = DeviceScene(scene)
    V = ds.geometry.vertices.numpy()
    out = wp.zeros(len(V), dtype=wp.vec2)
    wp.launch(_project_kernel, dim=len(V), inputs=[ds.camera, wp.array(V, dtype=wp.vec3)], outputs=[out])
    frame = ds.camera.frame.numpy().astype(np.float64)
    q = placement.project(V.astype(np.float64), frame, ds.sensor.width, ds.sensor.height)
    assert np.all(np.isfinite(q))
    assert np.allclose(q, out.numpy(), rtol=0, atol=1e-3)            # pixels, float32 rounding


def test_fov_axis_code():
    assert [placement.fov_axis_code(a, 2.0) for a in ("x", "y", "diagonal", "smaller", "larger")] == [
        placement.FOV_AXIS_X, placement.FOV_AXIS_Y, placement.FOV_AXIS_DIAGONAL,
        placement.FOV_AXIS_Y, placement.FOV_AXIS_X]
    assert placement.fov_axis_code("smaller", 0.5) == placement.FOV_AXIS_X
