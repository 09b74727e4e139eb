"""The five DTRT inverse problems of examples/paper/ (uci-rendering/dtrt's examples/*/optimize.py).

Without a checkout: every script's --help, the refusal without --dtrt, and the authors'
parameterisation (DTRT's SceneManager.set_arguments) against warp-rte's poses, on a scene of
this project's own. With DTRT_EXAMPLES pointing at a checkout of dtrt's examples/ folder:
reduced fits of glass_1 and shadow_1 must bring the variables toward the authors' targets.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import warp_rte as wr

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "examples" / "paper"
sys.path.insert(0, str(PAPER))
import dtrt_problem as dp  # noqa: E402

SCRIPTS = ["glass_1", "multilayer", "shadow_1", "camera_pose", "shadow_2"]
DTRT = os.environ.get("DTRT_EXAMPLES")
needs_dtrt = pytest.mark.skipif(
    not DTRT, reason="DTRT_EXAMPLES is not set: point it at the examples/ folder of a checkout of "
                     "https://github.com/uci-rendering/dtrt (git clone it) to run the authors' fits")


def _env_without_dtrt():
    env = dict(os.environ)
    env.pop("DTRT_EXAMPLES", None)
    return env


@pytest.mark.parametrize("script", SCRIPTS + ["make_grids", "paper_work", "dtrt_edge_samples"])
def test_help_works_without_a_checkout(script):
    r = subprocess.run([sys.executable, str(PAPER / f"{script}.py"), "--help"], capture_output=True,
                       text=True, env=_env_without_dtrt(), timeout=120)
    assert r.returncode == 0, r.stderr
    assert "--dtrt" in r.stdout


@pytest.mark.parametrize("script", SCRIPTS)
def test_settings_are_the_authors_scripts(script):
    mod = __import__(script)
    s = mod.SETTINGS
    expected = {"glass_1": ([-5.0, -3.0, -4.0, -2.5], 0.2, 150, 1024, 32768, 10, 4),
                "multilayer": ([-1.0, -2.5, -1.0], 0.1, 150, 512, 32768, 20, 10),
                "shadow_1": ([0.7, -0.7, -1.0], 0.05, 150, 1024, 32768, 10, 4),
                "camera_pose": ([-1.6, 1.2, -1.5], 0.1, 500, 512, 8192, 10, 10),
                "shadow_2": ([1.6, 1.4], 0.05, 100, 512, 32768, 50, 10)}[script]
    assert (s.target, s.lr, s.iterations, s.spp, s.sppe, s.sppse, s.max_bounces) == expected
    assert len(s.transforms) == len(s.target) == len(s.var_names)


def test_paper_flag_gives_the_same_work_per_pixel():
    import glass_1
    a = dp.command_line(glass_1.SETTINGS, glass_1.__doc__, ["--paper"])
    # 1024 paths a pixel with 10 edge samples at each vertex -> 10240 edge paths a pixel
    assert (a.res, a.spp, a.sppe, a.sppse, a.target_spp) == (256, 1024, 1, 10240, 1024)
    b = dp.command_line(glass_1.SETTINGS, glass_1.__doc__, [])
    assert (b.res, b.spp, b.iters) == (64, 8, 150)


def test_no_checkout_is_refused_naming_the_repository(tmp_path):
    r = subprocess.run([sys.executable, str(PAPER / "shadow_1.py"), "--out", str(tmp_path)], capture_output=True,
                       text=True, env=_env_without_dtrt(), timeout=120)
    assert r.returncode != 0
    assert "uci-rendering/dtrt" in r.stderr and "--dtrt" in r.stderr
    r = subprocess.run([sys.executable, str(PAPER / "shadow_1.py"), "--dtrt", str(tmp_path), "--out", str(tmp_path)],
                       capture_output=True, text=True, env=_env_without_dtrt(), timeout=120)
    assert r.returncode != 0 and "cbox.xml not found" in r.stderr


# --------------------------------------------------------------------------- parameterisation
CBOX = ROOT / "tests" / "data" / "mitsuba05" / "cbox.xml"


def _posed_vertices(scene, i):
    sh = scene.shapes[i]
    R = dp.axis_angle_matrix(*_split(np.asarray(scene.params[f"{sh.id}.rotate"], float)))
    c = np.asarray(sh.origin, float)
    return (np.asarray(sh.vertex_positions, float) - c) @ R.T + c + np.asarray(scene.params[f"{sh.id}.translate"])


def _split(r):
    th = float(np.linalg.norm(r))
    return (r / th if th > 0 else np.zeros(3)), th


def test_shape_translate_and_rotate_follow_dtrt_scene_manager():
    """DTRT: vertices += vel v for a translate; a rotate turns them about the current
    centroid by |vel| v about vel/|vel|, applied in order."""
    scene = wr.load_file(CBOX, res=8)
    i = len(scene.shapes) - 1
    base = np.asarray(scene.shapes[i].vertex_positions, float).copy()
    par = dp.Parameterisation(scene, [[dp.ShapeTranslate(i, (2.0, 0.0, 0.0))],
                                      [dp.ShapeRotate(i, (0.0, 0.5, 0.0))],
                                      [dp.ShapeTranslate(i, (0.0, 0.0, -1.0))]])
    v = np.array([0.3, 0.8, 0.25])
    par.apply(v)
    # DTRT's set_arguments, written out
    x = base + np.array([2.0, 0, 0]) * v[0]
    centre = base.mean(0) + np.array([2.0, 0, 0]) * v[0]
    R = dp.axis_angle_matrix(np.array([0.0, 1.0, 0.0]), 0.5 * v[1])
    x = (x - centre) @ R.T + centre
    x = x + np.array([0, 0, -1.0]) * v[2]
    np.testing.assert_allclose(_posed_vertices(scene, i), x, atol=1e-9 * max(1.0, np.abs(x).max()))


def test_jacobian_matches_the_map():
    scene = wr.load_file(CBOX, res=8)
    i = len(scene.shapes) - 1
    par = dp.Parameterisation(scene, [[dp.ShapeRotate(i, (0.0, 1.0, 0.0))], [dp.ShapeTranslate(i, (0, 3.0, 0))]])
    v = np.array([0.4, -0.2])
    J = par.jacobian(v)
    sid = scene.shapes[i].id
    np.testing.assert_allclose(J[f"{sid}.rotate"][:, 0], [0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(J[f"{sid}.translate"][:, 1], [0, 3, 0], atol=1e-6)
    # the rotation about the centroid moves the pivot: d t / d v0 = -(axis x R (q - c))
    q, c = np.asarray(scene.shapes[i].vertex_positions, float).mean(0), np.asarray(scene.shapes[i].origin, float)
    R = dp.axis_angle_matrix(np.array([0, 1.0, 0]), 0.4)
    np.testing.assert_allclose(J[f"{sid}.translate"][:, 0], -np.cross([0, 1.0, 0], R @ (q - c)),
                               rtol=1e-5, atol=1e-6 * np.abs(q - c).max())


def test_camera_rotate_is_about_dtrt_camera_x():
    """DTRT's look-at frame has x = normalize(d x up), the opposite of Mitsuba's; a
    CAMERA_ROTATE (0.1, 0, 0) turns by 0.1 v radians about it; translates are world space."""
    scene = wr.load_file(CBOX, res=8)
    cam = scene.sensors[0]
    M = np.asarray(cam.to_world, float)
    par = dp.Parameterisation(scene, [[dp.CameraTranslate((0.5, 0, 0))], [dp.CameraRotate((0.1, 0, 0))]])
    par.apply(np.array([-1.6, -1.5]))
    d, up = M[:3, 2], M[:3, 1]
    x = np.cross(d, up)
    x /= np.linalg.norm(x)
    np.testing.assert_allclose(scene.params[f"{cam.id}.rotate"], x * 0.1 * -1.5, atol=1e-9)
    np.testing.assert_allclose(scene.params[f"{cam.id}.translate"], [-0.8, 0, 0], atol=1e-12)


def test_rough_dielectric_alpha_is_affine_and_kept_above_dtrt_minimum(tmp_path):
    xml = tmp_path / "g.xml"
    xml.write_text('<scene version="0.5.0"><bsdf type="roughdielectric" id="rd"><float name="alpha" value="0.3"/>'
                   '</bsdf><shape type="sphere"><ref id="rd"/></shape>'
                   '<sensor type="perspective"><film type="hdrfilm"><integer name="width" value="4"/>'
                   '<integer name="height" value="4"/></film></sensor></scene>')
    scene = wr.load_file(xml)
    par = dp.Parameterisation(scene, [[dp.RoughDielectricAlpha(0, 0.1)]])
    par.apply(np.array([-2.5]))
    assert math.isclose(scene.params["rd.alpha"], 0.05, rel_tol=1e-6)
    par.apply(np.array([-5.0]))
    assert scene.params["rd.alpha"] == pytest.approx(dp.ALPHA_MIN)


def test_make_grids_writes_density_and_rgb_albedo_on_the_bounding_box(tmp_path):
    import make_grids
    from warp_rte.volgrid import read_vol
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "bounding_cube.obj").write_text(
        "".join(f"v {x} {y} {z}\n" for x in (-2, 3) for y in (-1, 1) for z in (0, 5)))
    written = make_grids.write_grids(tmp_path, res=12)
    assert [p.name for p in written] == ["density.vol", "albedo.vol"]
    dens, box = read_vol(tmp_path / "density.vol")
    alb, abox = read_vol(tmp_path / "albedo.vol", channels=(3,))
    np.testing.assert_allclose(box, (-2, -1, 0, 3, 1, 5))
    np.testing.assert_allclose(abox, box)
    assert dens.shape[:3] == (12, 12, 12) and alb.shape[-1] == 3
    assert dens.max() == pytest.approx(1.0) and dens.min() == 0.0
    assert np.all(dens[0] == 0) and np.all(dens[:, :, -1] == 0)
    assert 0.55 <= alb.min() and alb.max() <= 0.95
    # lopsided: a quarter turn about y changes it
    assert np.abs(dens - np.rot90(dens, axes=(0, 2))).max() > 0.2
    assert make_grids.write_grids(tmp_path, res=12) == []      # kept unless overwrite


# --------------------------------------------------------------------------- the authors' scenes
def _fit(script, tmp_path, *flags):
    out = tmp_path / script
    r = subprocess.run([sys.executable, str(PAPER / f"{script}.py"), "--dtrt", DTRT, "--out", str(out), *flags],
                       capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    info = json.loads((out / "history.json").read_text())
    for f in ("params.png", "target.exr", "final.png"):
        assert (out / f).is_file()
    return info


@needs_dtrt
def test_shadow_1_reduced_fit_converges(tmp_path):
    """The small box starts 100 units (v = 1) off in z: after the fit, the mean of the last
    10 iterates (Adam at a constant rate jitters about the optimum) is within SHADOW_1_TOL of
    the target in every variable."""
    info = _fit("shadow_1", tmp_path, *SHADOW_1_FLAGS)
    v = np.array([h["v"] for h in info["history"]])
    assert len(v) == int(SHADOW_1_FLAGS[-1]) and np.all(np.isfinite(v))
    err = np.abs(v[-10:].mean(0) - np.array(info["target"]))
    assert np.max(err) < SHADOW_1_TOL, err
    assert info["history"][-1]["loss"] < 0.6 * info["history"][0]["loss"]


@needs_dtrt
def test_glass_1_runs_and_draws_the_authors_trajectory(tmp_path):
    """A short glass_1 run on the authors' files: the four variables move, and params.png
    is drawn with cvg_results/param.txt read from the checkout."""
    out = tmp_path / "glass_1"
    r = subprocess.run([sys.executable, str(PAPER / "glass_1.py"), "--dtrt", DTRT, "--out", str(out),
                        "--res", "16", "--spp", "2", "--sppe", "2", "--sppse", "2", "--iters", "2"],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-4000:]
    assert "the authors' trajectory from" in r.stdout and "cvg_results/param.txt" in r.stdout
    info = json.loads((out / "history.json").read_text())
    assert info["pixels"] == 256 and info["max_depth"] == 5 and len(info["history"]) == 2
    v = np.array([h["v"] for h in info["history"]])
    # Adam's first step moves every variable by the learning rate
    np.testing.assert_allclose(np.abs(v[0]), 0.2, rtol=1e-3)
    assert (out / "params.png").stat().st_size > 0


SHADOW_1_FLAGS = ["--res", "32", "--spp", "16", "--sppe", "16", "--sppse", "16", "--iters", "80"]
SHADOW_1_TOL = 0.2


# --------------------------------------------------------------------------- DTRT's edge samples
def _simulate_dtrt_edge_samples(scene, moving, p, normal, opaque, n, rng):
    """DTRT's secondary-edge draw written out (bruteforce.cpp, Shape::sampleEdge, the
    validity and BSDF tests of volpathAD.cpp), n times at point p: the fraction kept."""
    import dtrt_edge_samples as ds
    shapes = [(s, sh) for s, sh in enumerate(scene.shapes)
              if not ((sh.bsdf is None or sh.bsdf.type == "null") and sh.emitter is None)]
    tables = [ds.dtrt_edges(np.asarray(sh.vertex_positions, float), np.asarray(sh.faces)) for _, sh in shapes]
    lengths = np.array([t[4].sum() for t in tables])
    pick = rng.choice(len(shapes), n, p=lengths / lengths.sum())
    kept = 0
    for j, ((s, sh), (a, b, n0, n1, ln)) in enumerate(zip(shapes, tables)):
        m = int((pick == j).sum())
        if m == 0 or sh.bsdf.type == "null" or s not in moving:
            continue
        e = rng.choice(len(ln), m, p=ln / ln.sum())
        x = a[e] + rng.random((m, 1)) * (b[e] - a[e])         # uniform along the edge
        f0 = ((p - a[e]) * n0[e]).sum(1) > 0
        f1 = ((p - a[e]) * np.nan_to_num(n1[e])).sum(1) > 0
        ok = np.isnan(n1[e, 0]) | (f0 != f1) | (sh.vertex_normals is None)
        if opaque:
            ok &= (x - p) @ normal > 0
        kept += int(ok.sum())
    return kept / n


@pytest.mark.parametrize("moving, opaque_box", [({2}, False), ({3}, False), ({2, 3}, False), ({3}, True)])
def test_dtrt_edge_sample_fraction_matches_a_simulation_of_its_draw(moving, opaque_box):
    """dtrt_edge_samples.acceptance sums over edges what DTRT's edge draw keeps; here that
    draw is simulated (200k draws a point) on this project's 0.5-dialect Cornell box, whose
    gem (shape 2) is smooth and whose fog cube (shape 3) is null: at surface points (the
    camera's first hits, the BSDF test included) and medium points the two agree within 4
    standard errors, and a null shape is never kept. opaque_box: the cube gets the floor's
    BSDF, a flat closed mesh, every edge of which DTRT keeps from anywhere."""
    import dtrt_edge_samples as ds
    scene = wr.load_file(str(CBOX))
    if opaque_box:
        scene.shapes[3].bsdf = scene.shapes[0].bsdf
    p, who, nrm, d = ds.first_hits(scene, 4)
    nrm = np.where(((nrm * d).sum(1) > 0)[:, None], -nrm, nrm)
    rng = np.random.default_rng(3)
    pts = [(p[k], nrm[k], True) for k in rng.choice(len(p), 3, replace=False)]
    V = np.asarray(scene.shapes[2].vertex_positions)
    pts += [(V.mean(0) + (V.max(0) - V.min(0)) * rng.uniform(-1, 1, 3), None, False) for _ in range(3)]
    for q, n, opaque in pts:
        exact = ds.acceptance(scene, moving, q[None], None if n is None else n[None], np.array([opaque]))[0]
        sim = _simulate_dtrt_edge_samples(scene, moving, q, n, opaque, 200_000, rng)
        se = math.sqrt(max(exact * (1 - exact), 1e-12) / 200_000)
        assert abs(sim - exact) < 4 * se + 1e-12, (moving, q, exact, sim)
        if moving == {3} and not opaque_box:
            assert exact == 0.0
