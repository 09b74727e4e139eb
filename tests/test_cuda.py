"""device="cuda" against the CPU, on the same scene, seed and spp. Skipped where Warp finds
no CUDA device (this project's CI machines have none).

The kernels draw the same random numbers on both devices (wp.rand_init of the pixel and
sample), so render, gradient and derivative image agree to float rounding; the tolerances
allow for the GPU's fused multiply-adds and its atomics' summation order.
"""
from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import warp_rte as wr
from conftest import REFS

pytestmark = [pytest.mark.cuda,
              pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device")]


def small(name: str, res: int = 16) -> wr.Scene:
    scene = wr.load_file(str(REFS / f"{name}.xml"))
    scene.sensors[0].width = scene.sensors[0].height = res
    return scene


@pytest.mark.parametrize("name", ["S1", "S3"])
def test_render_matches_the_cpu(name):
    scene = small(name)
    cpu = wr.render(scene, spp=8, seed=3)
    gpu = wr.render(scene, spp=8, seed=3, device="cuda")
    np.testing.assert_allclose(gpu, cpu, rtol=1e-3, atol=1e-4 * np.abs(cpu).max())


def test_gradient_matches_the_cpu():
    scene = small("S1")
    adj = np.random.default_rng(0).random((16, 16, 3)).astype(np.float32)
    names = ["fog.sigma_t", "fog.albedo"]
    cpu = wr.gradient(scene, adj, names, spp=4, seed=1, boundary=False)
    gpu = wr.gradient(scene, adj, names, spp=4, seed=1, boundary=False, device="cuda")
    for n in names:
        np.testing.assert_allclose(gpu[n], cpu[n], rtol=1e-3, atol=1e-5, err_msg=n)


def test_boundary_gradient_matches_the_cpu():
    scene = small("S3")
    adj = np.ones((16, 16, 3), np.float32)
    cpu = wr.gradient(scene, adj, ["occluder.translate"], spp=4, seed=1)["occluder.translate"]
    gpu = wr.gradient(scene, adj, ["occluder.translate"], spp=4, seed=1, device="cuda")["occluder.translate"]
    np.testing.assert_allclose(gpu, cpu, rtol=1e-3, atol=1e-4 * np.abs(cpu).max())


def test_derivative_image_matches_the_cpu():
    scene = small("S1")
    cpu = wr.derivative_image(scene, "fog.sigma_t", direction=(1.0, 1.0, 1.0), spp=4, seed=2, boundary=False)
    gpu = wr.derivative_image(scene, "fog.sigma_t", direction=(1.0, 1.0, 1.0), spp=4, seed=2, boundary=False,
                              device="cuda")
    np.testing.assert_allclose(gpu, cpu, rtol=1e-3, atol=1e-4 * np.abs(cpu).max())
