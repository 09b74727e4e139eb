"""The optimiser layer (warp_rte.optim) and the `optimize` subcommand's problem files.

Three kinds of test:
- exact ones on a FAKE renderer (warp_rte.render / warp_rte.gradient replaced by a linear
  image model with an exact gradient): the chain rule of the normalised vector, seeds,
  stopping, callbacks, checkpoints;
- the real renderer on a tiny S1-like fog box (16x16, area light above, no loader needed):
  recovering σt with LD_MMA and with Adam, resuming after an interruption, kill -9;
- problem files (TOML), with `warp_rte.load_file` replaced by the same tiny scene.
"""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import warp_rte as wr
from warp_rte import meshes, optim
from warp_rte import transforms as T
from warp_rte.optim.problem import gradient_seed
from warp_rte.optimize_cli import ProblemFileError, run_problem_file
from warp_rte.scene import BSDF, Emitter, Integrator, Medium, Phase, Scene, Sensor, Shape

RES = 16                # film of the tiny fog box
TRUE_SIGMA = 2.0


# --------------------------------------------------------------------------- the tiny scene
def _shape(id: str, mesh: meshes.Mesh, M: np.ndarray, bsdf: BSDF, **kw) -> Shape:
    m = meshes.place(mesh, M)
    return Shape(id=id, type="mesh", vertex_positions=m.positions, faces=m.faces,
                 vertex_normals=m.normals, origin=M[:3, 3].copy(), bsdf=bsdf, **kw)


def fog_box(sigma_t: float = TRUE_SIGMA, albedo: float = 0.8, res: int = RES) -> Scene:
    """S1's fog box: a cube of side 1 holding homogeneous fog behind a null boundary, lit by
    a 1x1 area light facing down at z = 1.5, seen from (0, -4, 2). Parameters include
    fog.sigma_t, fog.albedo (3,) and box.translate (geometric)."""
    fog = Medium(id="fog", type="homogeneous", sigma_t=np.full(3, sigma_t), albedo=np.full(3, albedo),
                 phase=Phase())
    null = BSDF(id="null", type="null")
    black = BSDF(id="black", type="diffuse", reflectance=np.zeros(3))
    box = _shape("box", meshes.cube(), T.scale([0.5, 0.5, 0.5]), null, interior=fog)
    M = T.compose([T.scale([0.5, 0.5, 1]), T.rotate([1, 0, 0], 180), T.translate([0, 0, 1.5])])
    light = _shape("light", meshes.rectangle(), M, black)
    light.emitter = Emitter(id="light_emitter", type="area", radiance=np.full(3, 10.0), shape=light)
    cam = Sensor(id="camera", to_world=T.look_at([0, -4, 2], [0, 0, 0], [0, 0, 1]), fov=30,
                 width=res, height=res, spp=16)
    return Scene(shapes=[box, light], bsdfs=[null, black], media=[fog], emitters=[light.emitter],
                 sensors=[cam], integrator=Integrator(max_depth=16, rr_depth=5))


@pytest.fixture(scope="module")
def fog_target() -> np.ndarray:
    """The fog box at σt = 2 rendered with 1024 spp (its noise is far below the fits')."""
    return wr.render(fog_box(), spp=1024, seed=12345)


# --------------------------------------------------------------------------- a fake renderer
class FakeRenderer:
    """image[..., c] = sigma_t[c] * P + albedo[c] * Q for fixed patterns P, Q (H, W): a
    linear image whose gradient is exact, so an L2 fit is a quadratic problem. Records
    the seeds of every call."""

    def __init__(self, h: int = 6, w: int = 5):
        rng = np.random.default_rng(7)
        self.P = rng.uniform(0.1, 1.0, (h, w))
        self.Q = rng.uniform(0.1, 1.0, (h, w))
        self.render_seeds: list[int] = []
        self.gradient_seeds: list[int] = []

    def scene(self) -> Scene:
        h, w = self.P.shape
        fog = Medium(id="fog", type="homogeneous", sigma_t=np.full(3, 1.0), albedo=np.full(3, 0.5))
        return Scene(media=[fog], sensors=[Sensor(id="camera", width=w, height=h),
                                           Sensor(id="side", width=w, height=h)])

    def image(self, scene: Scene, sensor: str | None) -> np.ndarray:
        s, a = scene.params["fog.sigma_t"], scene.params["fog.albedo"]
        k = 1.0 if sensor in (None, "camera") else 0.5      # a second view, dimmer
        return k * (s * self.P[..., None] + a * self.Q[..., None])      # float64: exact differences

    def render(self, scene, spp=None, seed=0, sensor=None, threads=None, progress=False, device="cpu"):
        assert device == "cpu"
        self.render_seeds.append(seed)
        return self.image(scene, sensor)

    def gradient(self, scene, image_adjoint, params, spp=None, seed=0, boundary=True,
                 sensor=None, threads=None, progress=False, sppe=None, sppse=None, device="cpu"):
        assert device == "cpu"
        self.gradient_seeds.append(seed)
        k = 1.0 if sensor in (None, "camera") else 0.5
        adj = np.asarray(image_adjoint, dtype=np.float64)
        full = {"fog.sigma_t": k * np.einsum("hwc,hw->c", adj, self.P),
                "fog.albedo": k * np.einsum("hwc,hw->c", adj, self.Q)}
        return {n: full[n] for n in params}


@pytest.fixture
def fake(monkeypatch) -> FakeRenderer:
    f = FakeRenderer()
    monkeypatch.setattr(wr, "render", f.render)
    monkeypatch.setattr(wr, "gradient", f.gradient)
    return f


def fake_problem(fake: FakeRenderer, truth=(2.0, 0.7), start=(1.0, 0.5), **kw) -> optim.InverseProblem:
    scene = fake.scene()
    scene.params["fog.sigma_t"], scene.params["fog.albedo"] = truth
    targets = {"camera": fake.image(scene, "camera")}
    scene.params["fog.sigma_t"], scene.params["fog.albedo"] = start
    kw.setdefault("reparam", {"fog.sigma_t": "log"})
    return optim.InverseProblem(scene, targets, {"fog.sigma_t": (0.1, 10.0), "fog.albedo": (0.0, 1.0)}, **kw)


# --------------------------------------------------------------------------- losses
def _fd_check(loss_fn, shape: tuple[int, int, int]) -> None:
    """The adjoint against central differences of the loss, at 12 random components."""
    rng = np.random.default_rng(3)
    image, target = rng.uniform(0, 2, shape), rng.uniform(0, 2, shape)
    _, adj = loss_fn(image, target)
    assert adj.shape == shape and adj.dtype == np.float32
    h = 1e-4
    for _ in range(12):
        i = tuple(rng.integers(0, n) for n in shape)
        up, down = image.copy(), image.copy()
        up[i] += h
        down[i] -= h
        fd = (loss_fn(up, target)[0] - loss_fn(down, target)[0]) / (2 * h)
        assert adj[i] == pytest.approx(fd, rel=1e-5, abs=1e-9)


def test_l2_adjoint_matches_finite_differences():
    _fd_check(optim.l2, (5, 7, 3))
    image = np.ones((2, 2, 3))
    assert optim.l2(image, image + 0.5)[0] == pytest.approx(0.25)


@pytest.mark.parametrize("shape,levels", [((16, 16, 3), 4), ((11, 9, 3), 3)])   # odd sizes drop a row/column
def test_pyramid_adjoint_matches_finite_differences(shape, levels):
    _fd_check(lambda a, b: optim.pyramid(a, b, levels), shape)


def test_independent_image_makes_the_loss_unbiased():
    """With a second, independent image the loss is the bilinear form: its mean over noise is
    the noise-free loss, where the squared error adds the variance. The adjoint is unchanged."""
    rng = np.random.default_rng(1)
    clean, target = rng.uniform(0, 1, (8, 8, 3)), rng.uniform(0, 1, (8, 8, 3))
    for loss_fn in (optim.l2, lambda a, b, c=None: optim.pyramid(a, b, 3, c)):
        exact = loss_fn(clean, target)[0]
        noisy = [clean + rng.normal(0, 0.3, clean.shape) for _ in range(4001)]
        paired = np.mean([loss_fn(noisy[i], target, noisy[i + 1])[0] for i in range(0, 4000, 2)])
        squared = np.mean([loss_fn(n, target)[0] for n in noisy[:2000]])
        assert paired == pytest.approx(exact, rel=0.02)
        assert squared > exact + 0.05                        # the variance, 0.09 at level 0
        np.testing.assert_array_equal(loss_fn(noisy[0], target, noisy[1])[1], loss_fn(noisy[0], target)[1])


def test_pyramid_levels():
    rng = np.random.default_rng(0)
    a, b = rng.uniform(size=(8, 8, 3)), rng.uniform(size=(8, 8, 3))
    assert optim.pyramid(a, b, 1)[0] == pytest.approx(optim.l2(a, b)[0])
    # a constant offset is seen equally at every level
    assert optim.pyramid(b + 0.1, b, 3)[0] == pytest.approx(3 * 0.01)
    with pytest.raises(ValueError, match="pyramid of 5 levels needs images at least 16 pixels"):
        optim.pyramid(a, b, 5)


# --------------------------------------------------------------------------- the problem
def test_normalised_units_and_chain_rule(fake):
    """x is in units of the bound range (log for σt); ∂loss/∂x = ∂loss/∂value · ∂value/∂x."""
    p = fake_problem(fake)
    sig, alb = p.parameters
    assert p.size == 6 and p.names == ["fog.sigma_t", "fog.albedo"]
    np.testing.assert_allclose(p.x0, [0.5] * 3 + [0.5] * 3)      # log(1/0.1)/log(100); (0.5-0)/1
    x = np.linspace(0.1, 0.9, 6)
    v = p.values(x)
    np.testing.assert_allclose(v["fog.sigma_t"], 0.1 * 100.0 ** x[:3])
    np.testing.assert_allclose(v["fog.albedo"], x[3:])
    loss, g = p.evaluate(x, seed=5)
    h = 1e-6
    for i in range(6):
        e = np.zeros(6)
        e[i] = h
        fd = (p.evaluate(x + e, 5)[0] - p.evaluate(x - e, 5)[0]) / (2 * h)
        assert g[i] == pytest.approx(fd, rel=1e-6)
    # the image with `seed`; the second image and the gradient with an independent stream
    assert fake.render_seeds[:2] == [5, gradient_seed(5)] and fake.gradient_seeds[0] == gradient_seed(5) != 5


def test_several_sensors_sum(fake):
    p1 = fake_problem(fake)
    scene = p1.scene
    both = {"camera": p1.targets["camera"], "side": 0.5 * p1.targets["camera"]}
    p2 = optim.InverseProblem(scene, both, {"fog.sigma_t": (0.1, 10.0), "fog.albedo": (0.0, 1.0)},
                              reparam={"fog.sigma_t": "log"})
    l1, g1 = p1.evaluate(p1.x0, 0)
    l2, g2 = p2.evaluate(p2.x0, 0)
    assert l2 == pytest.approx(1.25 * l1)
    np.testing.assert_allclose(g2, 1.25 * g1)


def test_problem_validation(fake):
    scene = fake.scene()
    target = {"camera": np.zeros((6, 5, 3))}
    cases = [
        ({"fog.sigmat": (0.1, 10)}, {}, "unknown scene parameter 'fog.sigmat'"),
        ({"fog.sigma_t": (1.5, 10)}, {}, r"fog.sigma_t: the start value 1 \(component 0 of 3\) is outside the bounds \[1.5, 10\]"),
        ({"fog.sigma_t": (10, 0.1)}, {}, "is not below the upper bound"),
        ({"fog.sigma_t": ((0.1, 0.1), 10)}, {}, r"lower bound has shape \(2,\)"),
        ({"fog.albedo": (0.0, 1.5)}, {}, "the upper bound is outside the values the scene accepts"),
        ({"fog.albedo": (0.0, 1.0)}, {"reparam": {"fog.albedo": "log"}}, "needs a positive lower bound"),
        ({"fog.albedo": (0.0, 1.0)}, {"reparam": {"fog.albedo": "sqrt"}}, "unknown reparameterisation"),
        ({"fog.albedo": (0.0, 1.0)}, {"loss": "l1"}, "unknown loss 'l1'"),
        ({"fog.albedo": (0.0, 1.0)}, {"loss": "pyramid", "pyramid_levels": 4}, "sensor 'camera': a pyramid of 4 levels"),
    ]
    for params, kw, message in cases:
        with pytest.raises(ValueError, match=message):
            optim.InverseProblem(scene, target, params, **kw)
    with pytest.raises(ValueError, match=r"target for sensor 'camera' has shape \(5, 6, 3\); the sensor's film is 5x6"):
        optim.InverseProblem(scene, {"camera": np.zeros((5, 6, 3))}, {"fog.albedo": (0, 1)})
    with pytest.raises(ValueError, match="no sensor with id 'top'"):
        optim.InverseProblem(scene, {"top": np.zeros((6, 5, 3))}, {"fog.albedo": (0, 1)})
    # per-component bounds are fine, and the scene is untouched by the checks
    p = optim.InverseProblem(scene, target, {"fog.albedo": ((0, 0, 0.2), (1, 1, 0.9))})
    np.testing.assert_allclose(p.x0, [0.5, 0.5, 3 / 7])
    np.testing.assert_allclose(scene.params["fog.albedo"], 0.5)


# --------------------------------------------------------------------------- solve (fake renderer)
def test_mma_on_an_exact_problem_stops_by_tolerance(fake):
    r = optim.solve(fake_problem(fake), method="LD_MMA", max_iter=200, xtol_rel=1e-8, progress=False)
    assert r.stop_reason in ("xtol_rel reached", "ftol_rel reached") or r.stop_reason.startswith("nlopt roundoff-limited")
    np.testing.assert_allclose(r.params["fog.sigma_t"], 2.0, rtol=1e-4)
    np.testing.assert_allclose(r.params["fog.albedo"], 0.7, rtol=1e-4)
    assert set(fake.render_seeds) == {0, gradient_seed(0)}    # common random numbers


def test_history_fields_and_adam_seeds(fake):
    p = fake_problem(fake)
    r = optim.solve(p, method="adam", max_iter=5, seed=10, progress=False)
    assert r.stop_reason == "reached max_iter=5"
    assert [h["iteration"] for h in r.history] == [0, 1, 2, 3, 4]
    assert [h["seed"] for h in r.history] == fake.render_seeds[::2] == [10, 11, 12, 13, 14]
    for h in r.history:
        assert set(h) == {"iteration", "seed", "loss", "params", "seconds", "core_seconds"}
        assert isinstance(h["loss"], float) and h["seconds"] >= 0 and h["core_seconds"] >= 0
        assert len(h["params"]["fog.sigma_t"]) == 3
    assert r.history[0]["params"]["fog.sigma_t"] == pytest.approx([1.0] * 3)
    np.testing.assert_allclose(p.values(r.x)["fog.sigma_t"], r.params["fog.sigma_t"])
    assert np.asarray(p.scene.params["fog.sigma_t"]) == pytest.approx(r.params["fog.sigma_t"])


def test_adam_first_step_and_per_parameter_rate(fake):
    p = fake_problem(fake)
    _, g = p.evaluate(p.x0, 0)
    r = optim.solve(p, method="adam", max_iter=1, lr={"fog.albedo": 0.1}, progress=False)
    np.testing.assert_allclose(r.x, p.x0 - np.r_[[0.02] * 3, [0.1] * 3] * np.sign(g), atol=1e-6)


def test_adam_step_decays_geometrically(fake):
    """lr_decay: step k is lr · lr_decay^k. The fake problem is exact, so two steps can be
    replayed by hand: the first is -lr·sign(g0), the second -lr·decay·m̂/√v̂."""
    p = fake_problem(fake)
    _, g0 = p.evaluate(p.x0, 0)
    r1 = optim.solve(fake_problem(fake), method="adam", max_iter=1, lr=0.02, lr_decay=0.5, progress=False)
    np.testing.assert_allclose(r1.x, p.x0 - 0.02 * np.sign(g0), atol=1e-6)
    _, g1 = fake_problem(fake).evaluate(r1.x, 1)
    b1, b2 = 0.9, 0.999
    m = (1 - b1) * (b1 * g0 + g1) / (1 - b1 ** 2)
    v = (1 - b2) * (b2 * g0 ** 2 + g1 ** 2) / (1 - b2 ** 2)
    r2 = optim.solve(fake_problem(fake), method="adam", max_iter=2, lr=0.02, lr_decay=0.5, progress=False)
    np.testing.assert_allclose(r2.x, r1.x - 0.02 * 0.5 * m / (np.sqrt(v) + 1e-8), atol=1e-6)
    for bad in (0.0, 1.5, -0.1, "0.9"):
        with pytest.raises(ValueError, match="lr_decay must be a number in"):
            optim.solve(p, method="adam", max_iter=2, lr_decay=bad, progress=False)
    with pytest.raises(ValueError, match="nlopt methods take no schedule"):
        optim.solve(p, method="LD_MMA", max_iter=2, lr_decay=0.9, progress=False)


def test_bounds_are_respected(fake):
    """The truth σt = 2 lies above the upper bound 1.5: both drivers stop at the bound."""
    for method in ("LD_MMA", "adam"):
        scene = fake.scene()
        scene.params["fog.sigma_t"] = 2.0
        target = {"camera": fake.image(scene, "camera")}
        scene.params["fog.sigma_t"] = 1.0
        p = optim.InverseProblem(scene, target, {"fog.sigma_t": (0.5, 1.5)})
        r = optim.solve(p, method=method, max_iter=60, lr=0.1 if method == "adam" else None, progress=False)
        values = np.array([h["params"]["fog.sigma_t"] for h in r.history])
        assert values.min() >= 0.5 and values.max() <= 1.5
        np.testing.assert_allclose(r.params["fog.sigma_t"], 1.5, atol=1e-3)


def test_derivative_free_methods_render_only(fake):
    r = optim.solve(fake_problem(fake), method="LN_BOBYQA", max_iter=40, progress=False)
    assert fake.gradient_seeds == [] and len(r.history) == 40
    assert r.history[-1]["loss"] < 0.05 * r.history[0]["loss"]


def test_callback_stops(fake):
    seen = []
    for method in ("LD_MMA", "adam"):
        r = optim.solve(fake_problem(fake), method=method, max_iter=50, progress=False,
                        callback=lambda rec: seen.append(rec["iteration"]) or rec["iteration"] == 2)
        assert r.stop_reason == "stopped by callback at iteration 2" and len(r.history) == 3
    assert seen == [0, 1, 2, 0, 1, 2]


def test_bad_methods_and_arguments(fake):
    p = fake_problem(fake)
    with pytest.raises(ValueError, match="unknown method 'LD_MMMA'; expected 'adam' or an nlopt algorithm: .*LD_CCSAQ"):
        optim.solve(p, method="LD_MMMA", progress=False)
    with pytest.raises(ValueError, match="nlopt refused G_MLSL"):
        optim.solve(p, method="G_MLSL", max_iter=5, progress=False)
    with pytest.raises(ValueError, match="adam stops at max_iter"):
        optim.solve(p, method="adam", xtol_rel=1e-3, progress=False)
    with pytest.raises(ValueError, match=r"lr given for \['fog.g'\]"):
        optim.solve(p, method="adam", lr={"fog.g": 0.1}, progress=False)


def test_checkpoint_resume_exact_on_fake(fake, tmp_path):
    for method in ("LD_MMA", "adam", "LN_BOBYQA"):
        ck = tmp_path / f"{method}.json"
        full = optim.solve(fake_problem(fake), method=method, max_iter=8, progress=False)
        optim.solve(fake_problem(fake), method=method, max_iter=3, checkpoint=ck, progress=False)
        n_before = len(fake.render_seeds)
        resumed = optim.solve(fake_problem(fake), method=method, max_iter=8, checkpoint=ck, resume=True,
                              progress=False)
        assert len(fake.render_seeds) - n_before == 2 * 5         # only the 5 new iterations render
        assert [h["loss"] for h in resumed.history] == [h["loss"] for h in full.history]
        assert [h["params"] for h in resumed.history] == [h["params"] for h in full.history]
        np.testing.assert_array_equal(resumed.x, full.x)
        assert json.loads(ck.read_text())["history"] == resumed.history
        assert not (tmp_path / f"{method}.json.tmp").exists()
    with pytest.raises(optim.CheckpointError, match="its 'seed' differs"):
        optim.solve(fake_problem(fake), method="adam", max_iter=8, seed=1, checkpoint=tmp_path / "adam.json",
                    resume=True, progress=False)
    with pytest.raises(optim.CheckpointError, match="its 'lr_decay' differs"):
        optim.solve(fake_problem(fake), method="adam", max_iter=8, lr_decay=0.9, checkpoint=tmp_path / "adam.json",
                    resume=True, progress=False)
    with pytest.raises(optim.CheckpointError, match="its 'problem' differs"):
        optim.solve(fake_problem(fake, truth=(3.0, 0.7)), method="adam", max_iter=8,
                    checkpoint=tmp_path / "adam.json", resume=True, progress=False)


def test_objective_errors_are_not_nlopt_errors():
    """More camera edge samples than the kernels' 32-bit indices hold (sppe · pixels past
    2^31 - 1): the gradient's own ValueError comes out."""
    scene = wr.load_dict({"type": "scene",
                          "camera": {"type": "perspective", "film": {"type": "hdrfilm", "width": 4, "height": 4}},
                          "floor": {"type": "rectangle", "to_world": {"translate": [0, 0, 3]}},
                          "bulb": {"type": "point", "position": [0, 0, 1], "intensity": 1.0}})
    p = optim.InverseProblem(scene, {"camera": np.zeros((4, 4, 3))},
                             {"bulb.translate": (-0.1, 0.1)}, spp=1, boundary=True, sppe=2 ** 30)
    with pytest.raises(ValueError, match="camera edge samples"):
        optim.solve(p, method="LD_MMA", max_iter=3, progress=False)


# --------------------------------------------------------------------------- the real renderer
# Tolerances: the recovered σt scatters from seed to seed because every estimate is noisy.
# Measured over 10 seeds (0, 100, ..., 900) on this scene (16x16, spp 32, target 1024 spp,
# start 1.0):
#   LD_MMA, 15 evaluations:        mean 2.09, standard deviation 0.067
#   adam, 40 iterations, lr 0.03:  mean 2.12, standard deviation 0.091
# so |σt - 2| < 0.4 holds at 3 standard deviations (0.27) plus the mean offset (0.12), for
# any random stream, while a fit that did not move (error 1.0) fails.
SIGMA_TOL = 0.4


def _sigma_problem(target: np.ndarray, start: float = 1.0) -> optim.InverseProblem:
    scene = fog_box(sigma_t=start)
    return optim.InverseProblem(scene, {"camera": target}, {"fog.sigma_t": (0.1, 10.0)},
                                reparam={"fog.sigma_t": "log"}, spp=32)


def test_recover_sigma_t_mma(fog_target):
    r = optim.solve(_sigma_problem(fog_target), method="LD_MMA", max_iter=15, seed=0, progress=False)
    assert r.stop_reason == "reached max_iter=15" and len(r.history) == 15
    np.testing.assert_allclose(r.params["fog.sigma_t"], TRUE_SIGMA, atol=SIGMA_TOL)
    assert min(h["loss"] for h in r.history) < 0.5 * r.history[0]["loss"]
    assert all(0.1 <= s <= 10.0 for h in r.history for s in h["params"]["fog.sigma_t"])


def test_recover_sigma_t_adam(fog_target):
    r = optim.solve(_sigma_problem(fog_target), method="adam", max_iter=40, seed=0, lr=0.03, progress=False)
    assert r.stop_reason == "reached max_iter=40"
    np.testing.assert_allclose(r.params["fog.sigma_t"], TRUE_SIGMA, atol=SIGMA_TOL)


@pytest.mark.parametrize("method", ["LD_MMA", "adam"])
def test_resume_after_interruption(fog_target, tmp_path, method):
    """3 iterations with a checkpoint, then resume=True to 6 == 6 uninterrupted, exactly."""
    full = optim.solve(_sigma_problem(fog_target), method=method, max_iter=6, progress=False)
    ck = tmp_path / "ck.json"
    optim.solve(_sigma_problem(fog_target), method=method, max_iter=3, checkpoint=ck, progress=False)
    resumed = optim.solve(_sigma_problem(fog_target), method=method, max_iter=6, checkpoint=ck,
                          resume=True, progress=False)
    assert [h["loss"] for h in resumed.history] == [h["loss"] for h in full.history]
    assert [h["params"] for h in resumed.history] == [h["params"] for h in full.history]
    np.testing.assert_array_equal(resumed.params["fog.sigma_t"], full.params["fog.sigma_t"])


_KILLED_RUN = """
import os, signal, sys
import numpy as np
sys.path.insert(0, {tests!r})
from test_optim import _sigma_problem
from warp_rte import optim
target = np.load({target!r})
def die(rec):
    if rec["iteration"] == 3:
        os.kill(os.getpid(), signal.SIGKILL)
optim.solve(_sigma_problem(target), method={method!r}, max_iter=6, checkpoint={ck!r}, progress=False, callback=die)
"""


@pytest.mark.parametrize("method", ["LD_MMA", "adam"])
def test_resume_after_kill_9(fog_target, tmp_path, method):
    """A run killed by SIGKILL during iteration 3, resumed, follows the uninterrupted run."""
    np.save(tmp_path / "target.npy", fog_target)
    ck = tmp_path / "ck.json"
    script = _KILLED_RUN.format(tests=str(Path(__file__).parent), target=str(tmp_path / "target.npy"),
                                method=method, ck=str(ck))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
    assert len(json.loads(ck.read_text())["history"]) == 3
    resumed = optim.solve(_sigma_problem(fog_target), method=method, max_iter=6, checkpoint=ck,
                          resume=True, progress=False)
    full = optim.solve(_sigma_problem(fog_target), method=method, max_iter=6, progress=False)
    assert [h["loss"] for h in resumed.history] == [h["loss"] for h in full.history]
    assert [h["params"] for h in resumed.history] == [h["params"] for h in full.history]


# --------------------------------------------------------------------------- problem files
@pytest.fixture
def scene_loader(monkeypatch):
    """warp_rte.load_file -> the tiny fog box at 8x8 (the loader is tested elsewhere)."""
    calls = []

    def load_file(path, **defaults):
        calls.append((path, defaults))
        return fog_box(sigma_t=1.0, res=8)
    monkeypatch.setattr(wr, "load_file", load_file, raising=False)
    return calls


GOOD = """
scene = "fog.xml"
output = "out"
method = "adam"
iterations = 3
spp = 4
lr = 0.05
[defaults]
res = 8
[targets.camera]
render_at = { "fog.sigma_t" = 2.0 }
spp = 16
[params."fog.sigma_t"]
bounds = [0.1, 10.0]
start = 1.5
reparam = "log"
[params."fog.albedo"]
bounds = [0.05, 0.95]
lr = 0.01
"""


def _write(tmp_path: Path, text: str) -> Path:
    (tmp_path / "fog.xml").write_text("<scene/>")
    p = tmp_path / "problem.toml"
    p.write_text(textwrap.dedent(text))
    return p


def test_problem_file_runs_and_writes_outputs(scene_loader, tmp_path):
    r = run_problem_file(_write(tmp_path, GOOD), progress=False)
    assert scene_loader == [(str(tmp_path / "fog.xml"), {"res": "8"})]
    assert len(r.history) == 3 and r.stop_reason == "reached max_iter=3"
    assert r.history[0]["params"]["fog.sigma_t"] == pytest.approx([1.5] * 3)
    out = tmp_path / "out"
    summary = json.loads((out / "history.json").read_text())
    assert summary["truth"] == {"fog.sigma_t": [2.0] * 3, "fog.albedo": [0.8] * 3}
    assert summary["stop_reason"] == r.stop_reason and len(summary["history"]) == 3
    for name in ("loss.png", "params.png", "target_camera.png", "final_camera.png"):
        with Image.open(out / name) as im:
            assert im.format == "PNG"
    assert wr.read_image(out / "final_camera.exr").shape == (8, 8, 3)
    # resume from the output folder's checkpoint: nothing new to do, the same run
    again = run_problem_file(tmp_path / "problem.toml", resume=True, progress=False)
    assert again.history == r.history


@pytest.mark.parametrize("edit,message", [
    (('"fog.albedo"]', '"fog.albedoo"]'),
     r'params\."fog\.albedoo": unknown scene parameter \'fog\.albedoo\'; the scene\'s parameters: fog\.albedo'),
    (("start = 1.5", "start = 20.0"),
     r'params\."fog\.sigma_t"\.bounds: fog\.sigma_t: the start value 20 \(component 0 of 3\) is outside the bounds \[0\.1, 10\]'),
    (('method = "adam"', 'method = "MMA"'), r"method: unknown method 'MMA'"),
    (("render_at = { \"fog.sigma_t\" = 2.0 }\nspp = 16", 'file = "small.exr"'),
     r"targets\.camera\.file: the target for sensor 'camera' has shape \(4, 4, 3\); the sensor's film is 8x8"),
    (("render_at = { \"fog.sigma_t\" = 2.0 }\nspp = 16", 'file = "missing.exr"'),
     r"targets\.camera\.file: .*missing\.exr: no such file"),
    (("[targets.camera]", "[targets.top]"), r"targets\.top: no sensor with id 'top'"),
    (('"fog.sigma_t" = 2.0', '"fog.sigmat" = 2.0'), r'targets\.camera\.render_at\."fog\.sigmat": unknown scene parameter'),
    (("iterations = 3", "iteratons = 3"), r"iteratons: unknown key; expected one of"),
    (("bounds = [0.1, 10.0]", "bounds = [0.1]"), r'params\."fog\.sigma_t"\.bounds: expected \[lower, upper\]'),
    (('reparam = "log"', 'reparam = "exp"'), r'params\."fog\.sigma_t"\.reparam: unknown reparameterisation'),
    (("iterations = 3", 'iterations = "3"'), r"iterations: expected int, got '3'"),
    (('scene = "fog.xml"', 'scene = "nope.xml"'), r"scene: .*nope\.xml: no such scene file"),
    (("spp = 4", "spp = 4\nloss = \"pyramid\"\npyramid_levels = 5"), r"pyramid_levels: a pyramid of 5 levels needs"),
    (("lr = 0.05", "lr = 0.05 x"), r"not valid TOML"),
])
def test_bad_problem_files(scene_loader, tmp_path, edit, message):
    wr.write_image(tmp_path / "small.exr", np.zeros((4, 4, 3), np.float32))
    text = textwrap.dedent(GOOD)
    assert edit[0] in text
    path = _write(tmp_path, text.replace(edit[0], edit[1]))
    with pytest.raises(ProblemFileError, match=message) as e:
        run_problem_file(path, progress=False)
    assert str(e.value).startswith(str(path))


def test_optimize_subcommand(scene_loader, tmp_path, capsys):
    import argparse
    from warp_rte.optimize_cli import add_optimize_subcommand
    parser = argparse.ArgumentParser()
    add_optimize_subcommand(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["optimize", str(_write(tmp_path, GOOD))])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "adam: 3 iterations, reached max_iter=3" in out and "(truth [2.0, 2.0, 2.0])" in out
    (tmp_path / "other").mkdir()
    bad = parser.parse_args(["optimize", str(_write(tmp_path / "other", GOOD)), "--device", "gpu"])
    with pytest.raises(ValueError, match=r"device='gpu': Warp has no such device here"):
        bad.func(bad)


def test_inverse_problem_refuses_an_unknown_device():
    """InverseProblem(device=...) is checked when it is made, naming the machine's devices;
    the default is the CPU."""
    scene = fog_box(sigma_t=1.0)
    target = np.zeros((scene.sensors[0].height, scene.sensors[0].width, 3), np.float32)
    assert optim.InverseProblem(scene, {"camera": target}, {"fog.sigma_t": (0.1, 10.0)}).device == "cpu"
    with pytest.raises(ValueError, match=r"device='gpu': Warp has no such device here"):
        optim.InverseProblem(scene, {"camera": target}, {"fog.sigma_t": (0.1, 10.0)}, device="gpu")
