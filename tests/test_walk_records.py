"""Recorded walks (kernels/walk.py, `WalkRecord`; docs/gradient.md, "Recorded walks").

The forward launches of term (A) record every homogeneous walk, and the adjoint launches
replay the records instead of walking again. The replay must give the gradient that
walking again gives: the same outcome, random state and log weight, and the derivative of
the log weight through the terms -(σt(π) - σt_detached) · length of each segment. These
tests compare the two on scenes whose walks cross several media (nested fog cubes, so
that each segment has its own σt), with the records switched off by a zero budget
(`WALK_LOG_BYTES`), and check that the records are really written and read.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import warp as wp
import warp_rte as wr
from warp_rte import differentiate
from warp_rte.kernels.walk import MAX_LIVE_CROSSINGS, WalkRecord

from test_null_crossings import nested_boxes
from test_parameters_fd import grid_scene

RECORD_BYTES = wp.types.type_size_in_bytes(WalkRecord)
PARAMS = ["m0.sigma_t", "m1.sigma_t", "m2.sigma_t", "m1.albedo", "m2.scale", "camera.translate"]


def _scene() -> wr.Scene:
    """Three nested fog cubes seen from outside, depth 6: camera rays cross up to six null
    faces, some within MAX_LIVE_CROSSINGS (replayed), some past it (walked again)."""
    return nested_boxes(n=3, origin=(0.3, -3.5, 0.4), target=(0.0, 0.0, 0.0), fov=40.0,
                        max_depth=6, inside=False)


def _gradient(scene: wr.Scene, monkeypatch, budget: int) -> dict:
    """The gradient of a random functional with a walk-record budget of `budget` bytes."""
    with monkeypatch.context() as m:
        m.setattr(differentiate, "WALK_LOG_BYTES", budget)
        W, H = scene.sensors[0].width, scene.sensors[0].height
        adj = np.random.default_rng(3).uniform(0.5, 1.5, (H, W, 3)).astype(np.float32)
        return wr.gradient(scene, adj, PARAMS, spp=8, seed=5, boundary=False, threads=2)


@pytest.mark.parametrize("budget", [1 << 40, 4096 * differentiate.WALKS_PER_PATH * RECORD_BYTES])
def test_replayed_walks_give_the_gradient_of_walking_again(monkeypatch, budget):
    """Same gradient with records (in all launches, or in the first ones of each chain only:
    one launch's worth of bytes mixes both kinds in a chain) and without, to float
    rounding (the sums run in the same order: on this machine they agree bit for bit)."""
    scene = _scene()
    walked = _gradient(scene, monkeypatch, 0)
    replayed = _gradient(scene, monkeypatch, budget)
    for name in PARAMS:
        a, b = np.asarray(walked[name], np.float64), np.asarray(replayed[name], np.float64)
        assert np.all(np.abs(a) > 0), f"{name}: a zero derivative tests nothing"
        np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-6 * np.max(np.abs(a)), err_msg=name)


def test_sigma_t_of_nested_media_matches_finite_differences():
    """∂(Σ I)/∂σt of each of three nested fog cubes against central FD of the render with
    common random numbers, over 8 seeds. Walks cross up to six faces, so both replayed
    walks and walks done again (past MAX_LIVE_CROSSINGS crossings) count. Before the
    segments' derivatives moved out of the walk's loop, Warp's adjoint of that loop gave
    (0.3, -488, ...) here against FD's (-211, -145, -281)."""
    scene = _scene()
    W, H = scene.sensors[0].width, scene.sensors[0].height
    adj = np.ones((H, W, 3), np.float32)
    names = ["m0.sigma_t", "m1.sigma_t", "m2.sigma_t"]
    h = 0.02
    diffs = []
    for seed in range(8):
        g = wr.gradient(scene, adj, names, spp=32, seed=seed, boundary=False)
        row = []
        for name in names:
            v0 = np.array(scene.params[name])
            scene.params[name] = v0 + h
            plus = float(wr.render(scene, spp=32, seed=seed).sum())
            scene.params[name] = v0 - h
            minus = float(wr.render(scene, spp=32, seed=seed).sum())
            scene.params[name] = v0
            row.append(float(np.sum(g[name])) - (plus - minus) / (2 * h))
        diffs.append(row)
    diffs = np.asarray(diffs)
    z = diffs.mean(0) / (diffs.std(0, ddof=1) / np.sqrt(len(diffs)))
    assert np.all(np.abs(z) < 4.0), f"z-scores of ours - FD: {z}"


def _first_launch_records(scene: wr.Scene) -> np.ndarray:
    """The WalkRecords (structured numpy) of launch 0 of one chain over the whole film."""
    D = differentiate.Differentiator(scene, ["m0.sigma_t"] if scene.media[0].id == "m0" else
                                     ["smoke.scale"], 2, 0, None, 1, "cpu")
    buf = differentiate._Adjoints(D.ds, D.chain_arrays())
    n_pix = D.W * D.H
    opt, states = D.trace(0, n_pix, 0, 2, buf)
    log = buf.chain.walk_logs(0, n_pix * 2)[0]
    assert log.mode == differentiate.WALK_LOG_WRITE
    return log.walks_out.numpy()


def test_records_are_written_and_marked_replayable_only_where_they_can_be():
    """Homogeneous walks with at most MAX_LIVE_CROSSINGS crossings are replayable (outcome
    >= 0); walks past that are marked -1. A density grid's walks are never replayable.
    Slot 0 of each path is its camera ray's free flight, which every path makes."""
    rec = _first_launch_records(_scene())[::differentiate.WALKS_PER_PATH]
    replayable = rec["outcome"] >= 0
    assert 0.2 * len(rec) < replayable.sum() < len(rec)
    assert np.all(rec["n_cross"][replayable] <= MAX_LIVE_CROSSINGS)
    assert np.all(rec["outcome"][rec["n_cross"] > MAX_LIVE_CROSSINGS] == -1)
    assert np.any(rec["n_cross"] > MAX_LIVE_CROSSINGS)

    rec = _first_launch_records(wr.load_dict(grid_scene()))[::differentiate.WALKS_PER_PATH]
    crossed = rec["n_cross"] > 0                  # camera rays that entered the smoke's box
    assert crossed.sum() > 100
    assert np.all(rec["outcome"][crossed] == -1)
    assert np.all(rec["outcome"][~crossed] >= 0)  # rays that missed it: one query, replayable


def test_heterogeneous_media_walk_again_in_the_adjoint(monkeypatch):
    """A density grid's walks are not recorded, so the records change nothing there."""
    grid = wr.load_dict(grid_scene())
    W, H = grid.sensors[0].width, grid.sensors[0].height
    adj = np.ones((H, W, 3), np.float32)
    ref = wr.gradient(grid, adj, ["smoke.scale"], spp=4, seed=1, boundary=False, threads=1)
    monkeypatch.setattr(differentiate, "WALK_LOG_BYTES", 0)
    g = wr.gradient(grid, adj, ["smoke.scale"], spp=4, seed=1, boundary=False, threads=1)
    assert np.isfinite(g["smoke.scale"]) and g["smoke.scale"] != 0.0
    np.testing.assert_allclose(g["smoke.scale"], ref["smoke.scale"], rtol=1e-6)


def smoke_in_fog() -> dict:
    """grid_scene's smoke (a density grid) nested in a homogeneous fog cube: walks go from
    vacuum into the fog, into the smoke and back, and the smoke's walks are walked again in
    the adjoint while the fog-only ones are replayed."""
    spec = grid_scene()
    spec["fog_box"] = {"type": "cube", "to_world": {"scale": 1.1}, "bsdf": {"type": "null"},
                       "interior": {"type": "homogeneous", "id": "fog", "sigma_t": [0.3, 0.4, 0.5], "albedo": 0.7}}
    spec["box"]["exterior"] = {"type": "ref", "id": "fog"}
    return spec


@pytest.mark.parametrize("name,h", [("fog.sigma_t", 0.05), ("fog.albedo", 0.05), ("smoke.scale", 0.3)])
def test_heterogeneous_medium_nested_in_a_homogeneous_one(name, h):
    """d(Σ I)/dπ of both media against central differences (fd_check, 16 seeds at 64 spp).
    Before the tracking loop read its own segment's medium (kernels/walk.py, m_seg), Warp's
    adjoint ran it with the next segment's: measured (12 seeds, 32 spp) ∂/∂σt of the fog
    -413 against FD's -92, and ∂/∂scale of the smoke -27.6 against -7.7; now -93.7 and -8.9."""
    from test_parameters_fd import fd_check
    fd_check(smoke_in_fog(), name, h, spp=64, seeds=16)


def test_a_ray_leaving_a_heterogeneous_medium_without_a_face_escapes(tmp_path):
    """The camera sits in grid_scene's smoke with no shape around it, so its rays leave the
    medium without meeting a face. Delta tracking toward t = 1e30 hung there (seen as a
    hang of DTRT's shadow_2 at 8192 edge-sampling paths a pixel, whose term (C) evaluates
    points just off a rotated cube); it now tracks only inside the grid's box, outside
    which σt is zero. The image must come back (a subprocess with a time limit) and equal,
    within noise, that of the same smoke with its null box grown to hold the camera: the
    mean of the pixel differences of two independent 64-spp renders within 4 standard
    errors."""
    import subprocess
    import sys
    code = f"""
import sys, numpy as np
sys.path.insert(0, {str(Path(__file__).resolve().parent)!r})
import warp_rte as wr
from test_parameters_fd import grid_scene
spec = grid_scene()
spec["box"]["to_world"] = {{"scale": 10.0}}
images = []
for seed, keep_box in ((1, False), (2, True)):
    scene = wr.load_dict(spec)
    scene.sensors[0].medium = scene.media[0]
    if not keep_box:
        scene.shapes = [s for s in scene.shapes if s.id != "box"]
    images.append(wr.render(scene, spp=64, seed=seed))
np.save(sys.argv[1], np.stack(images))
"""
    out = tmp_path / "ab.npy"
    r = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    a, b = np.load(out)
    assert np.isfinite(a).all() and (a >= 0).all() and a.mean() > 0.01
    d = (a - b).reshape(-1)
    assert abs(d.mean()) < 4 * d.std() / np.sqrt(d.size), (a.mean(), b.mean())
