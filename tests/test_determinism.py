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


def test_threaded_gradient_first_in_a_fresh_process():
    """Regression: a fresh process whose first call is a threaded gradient used to load the
    kernel module from two threads at once and crash (16 of 20 processes)."""
    import subprocess
    import sys
    code = ("import numpy as np, warp_rte as wr\n"
            f"s = wr.load_file({str(REFS / 'S1.xml')!r})\n"
            "g = wr.gradient(s, np.ones((64, 64, 3), np.float32), ['fog.sigma_t'], spp=1, seed=0,"
            " boundary=False, threads=2)\n"
            "print(g['fog.sigma_t'][0])\n")
    outs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
            for _ in range(3)]
    for r in outs:
        assert r.returncode == 0, r.stderr[-2000:]
    assert len({r.stdout.strip().splitlines()[-1] for r in outs}) == 1
