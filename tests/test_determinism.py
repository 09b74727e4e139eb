"""The same seed gives the same image and gradient, bit for bit, whatever the thread count."""
import numpy as np

import warp_rte as wr

from conftest import REFS


def test_render_bit_identical_across_threads():
    scene = wr.load_file(str(REFS / "S1.xml"))
    a = wr.render(scene, spp=8, seed=7, threads=1)
    b = wr.render(scene, spp=8, seed=7, threads=2)
    c = wr.render(scene, spp=8, seed=8, threads=2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_gradient_identical_across_threads():
    scene = wr.load_file(str(REFS / "S1.xml"))
    adj = np.random.default_rng(0).random((64, 64, 3)).astype(np.float32)
    names = ["fog.sigma_t", "fog.albedo", "light_emitter.radiance"]
    g1 = wr.gradient(scene, adj, names, spp=4, seed=1, boundary=False, threads=1)
    g2 = wr.gradient(scene, adj, names, spp=4, seed=1, boundary=False, threads=2)
    for n in names:
        assert np.array_equal(g1[n], g2[n]), n
        assert np.all(np.isfinite(g1[n])) and np.any(g1[n] != 0), n
