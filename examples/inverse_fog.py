"""Inverse fog: recover the extinction σt and the albedo of S1's fog box from one image.

The scene (S1): a cube of side 1 filled with homogeneous fog behind an index-matched
(null) boundary, lit by a 1x1 area light facing down from z = 1.5, seen from (0, -4, 2).
A target is synthesised at the true values (σt = 2, albedo = 0.8, 1024 spp); the fit starts
from σt = 1, albedo = 0.5 and renders at 16 spp per iteration.

Each `step()` is one iteration of the optimiser: it continues the run from its checkpoint
(`optim.solve(..., resume=True)`), so the loop below is the same run as one long solve.
σt takes a log reparameterisation (bounds 0.1 to 10); steps are in units of each bound range.

    python examples/inverse_fog.py --headless                 # Adam, 60 iterations
    python examples/inverse_fog.py --headless --method LD_MMA --iterations 30

Writes loss.png, params.png, target.png and recovered.png into --out, and prints the
recovered values against the truth. Without --headless it also shows them in a window.

Measured on 2 CPU cores: Adam, 60 iterations, about 0.08 s each: σt 1.96, albedo 0.81.
LD_MMA, 30 evaluations, seeds 0-3: σt 1.96 to 2.30, albedo 0.77 to 0.80; its common random
numbers fix one noise sample for the whole run, so its error shrinks only with --spp.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import warp_rte as wr
from warp_rte import optim
from warp_rte.image_io import to_srgb8

TRUTH = {"fog.sigma_t": 2.0, "fog.albedo": 0.8}
START = {"fog.sigma_t": 1.0, "fog.albedo": 0.5}
BOUNDS = {"fog.sigma_t": (0.1, 10.0), "fog.albedo": (0.05, 0.95)}


def s1_scene(res: int) -> wr.Scene:
    """S1's fog box at the true values, res x res pixels."""
    return wr.load_dict({
        "type": "scene",
        "integrator": {"type": "volpath", "max_depth": 16, "rr_depth": 5},
        "camera": {"type": "perspective", "fov": 30,
                   "to_world": {"lookat": {"origin": [0, -4, 2], "target": [0, 0, 0], "up": [0, 0, 1]}},
                   "film": {"type": "hdrfilm", "width": res, "height": res},
                   "sampler": {"type": "independent", "sample_count": 16}},
        "box": {"type": "cube", "to_world": {"scale": 0.5}, "bsdf": {"type": "null"},
                "interior": {"type": "homogeneous", "id": "fog", "sigma_t": TRUTH["fog.sigma_t"],
                             "albedo": TRUTH["fog.albedo"], "phase": {"type": "isotropic"}}},
        "light": {"type": "rectangle",
                  "to_world": [{"scale": [0.5, 0.5, 1]}, {"rotate": {"axis": [1, 0, 0], "angle": 180}},
                               {"translate": [0, 0, 1.5]}],
                  "bsdf": {"type": "diffuse", "reflectance": 0.0},
                  "emitter": {"type": "area", "radiance": 10.0}},
    })


class Example:
    """The fit as a loop of `step()`s; `render()` writes the current state's pictures."""

    def __init__(self, out: Path, res: int = 32, spp: int = 16, target_spp: int = 1024,
                 method: str = "adam", lr: float = 0.03, seed: int = 0):
        self.out = out
        self.method = method
        self.lr = lr if method == "adam" else None
        self.seed = seed
        self.out.mkdir(parents=True, exist_ok=True)
        self.checkpoint = out / "checkpoint.json"
        self.checkpoint.unlink(missing_ok=True)          # a fresh run each time the script starts

        self.scene = s1_scene(res)
        self.target = wr.render(self.scene, spp=target_spp, seed=12345)
        for name, value in START.items():
            self.scene.params[name] = value
        self.problem = optim.InverseProblem(self.scene, {"camera": self.target}, BOUNDS,
                                            reparam={"fog.sigma_t": "log"}, loss="l2", spp=spp)
        self.result: optim.Result | None = None
        self.iteration = 0

    def step(self) -> bool:
        """One more iteration; False once the optimiser has stopped on its own."""
        self.iteration += 1
        self.result = optim.solve(self.problem, method=self.method, max_iter=self.iteration,
                                  seed=self.seed, lr=self.lr, checkpoint=self.checkpoint,
                                  resume=True, progress=False)
        return len(self.result.history) == self.iteration

    def render(self) -> np.ndarray:
        """Render the recovered scene; write it, the target and the plots as PNGs."""
        image = wr.render(self.scene, spp=64, seed=1)
        wr.write_image(self.out / "recovered.png", image)
        wr.write_image(self.out / "target.png", self.target)
        optim.plot_loss(self.result.history, self.out / "loss.png", title=f"inverse fog: {self.method}")
        optim.plot_params(self.result.history, self.out / "params.png", truth=TRUTH)
        return image


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--headless", action="store_true", help="write PNGs only, open no window")
    parser.add_argument("--method", default="adam", help='"adam" or an nlopt algorithm, e.g. LD_MMA')
    parser.add_argument("--iterations", type=int, default=60)
    parser.add_argument("--res", type=int, default=32)
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument("--lr", type=float, default=0.03, help="Adam's step in normalised units")
    parser.add_argument("--seed", type=int, default=0, help="the optimiser's seed")
    parser.add_argument("--out", type=Path, default=Path("inverse_fog_output"))
    args = parser.parse_args()

    example = Example(args.out, res=args.res, spp=args.spp, method=args.method, lr=args.lr,
                      seed=args.seed)
    t0 = time.perf_counter()
    for _ in range(args.iterations):
        if not example.step():
            break
        rec = example.result.history[-1]
        if rec["iteration"] % 10 == 0:
            print(f"iteration {rec['iteration']:3d}  loss {rec['loss']:.4e}  "
                  f"sigma_t {np.mean(rec['params']['fog.sigma_t']):.3f}  "
                  f"albedo {np.mean(rec['params']['fog.albedo']):.3f}")
    seconds = time.perf_counter() - t0
    image = example.render()

    r = example.result
    per_iteration = np.mean([h["seconds"] for h in r.history])
    print(f"{args.method}: {len(r.history)} iterations ({r.stop_reason}), {per_iteration:.3f} s per "
          f"evaluation, {seconds:.1f} s in all")
    for name, true in TRUTH.items():
        got = np.asarray(r.params[name])
        print(f"  {name:12s} recovered {np.round(got, 3).tolist()}  true {true}  "
              f"relative error {np.max(np.abs(got - true)) / true:.1%}")
    print(f"wrote {args.out}/loss.png, params.png, target.png, recovered.png")

    if not args.headless:
        import matplotlib.pyplot as plt
        from matplotlib.image import imread
        fig, axes = plt.subplots(1, 4, figsize=(16, 4))
        shown = [("target", to_srgb8(example.target)), ("recovered", to_srgb8(image)),
                 ("loss", imread(args.out / "loss.png")), ("parameters", imread(args.out / "params.png"))]
        for ax, (title, picture) in zip(axes, shown):
            ax.imshow(picture)
            ax.set_title(title)
            ax.axis("off")
        plt.show()


if __name__ == "__main__":
    main()
