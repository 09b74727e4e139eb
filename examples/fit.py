"""What the inverse-problem examples share: the fit as a loop of steps, its pictures, its
command line and its report.

Each example (inverse_*.py) defines its scene, the true values, the start and the bounds,
and hands them to `Fit`; `main(...)` then runs the loop, prints a line every 10 iterations,
writes the pictures and the cost per iteration, and shows them in a window unless
--headless.

A step is one iteration of the optimiser: it continues the run from its checkpoint
(`optim.solve(..., resume=True)`), so the loop is the same run as one long solve. Adam draws
a fresh seed each iteration; nlopt methods evaluate every point with one fixed seed.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

import warp_rte as wr
from warp_rte import optim
from warp_rte.image_io import to_srgb8


def load_scene_at(path: Path, res: int, truth: Mapping) -> wr.Scene:
    """The example scene file at res x res pixels, with its optimised parameters at `truth`."""
    scene = wr.load_file(str(path), res=str(res))
    for name, value in truth.items():
        scene.params[name] = value
    return scene


class Fit:
    """An inverse problem on `scene` whose target is rendered at `truth`, fitted from `start`.

    truth, start: {name: value}; bounds: {name: (lower, upper)}, the parameters to recover.
    A target is rendered for each of the scene's sensors at target_spp, with a seed the fit
    never uses; the `start` and `recovered` previews are of the first sensor, at preview_spp. Other arguments go to optim.InverseProblem and
    optim.solve.
    """

    def __init__(self, title: str, out: Path, scene: wr.Scene, truth: Mapping, start: Mapping,
                 bounds: Mapping, spp: int, method: str = "adam", lr: float = 0.02,
                 lr_decay: float = 1.0, seed: int = 0,
                 target_spp: int = 1024, preview_spp: int = 256, loss: str = "l2",
                 reparam: Mapping | None = None, boundary: bool = False,
                 sppe: int | None = None, sppse: int | None = None):
        self.title = title
        self.out = Path(out)
        self.truth = dict(truth)
        self.method = method
        self.lr = lr if method == "adam" else None
        self.lr_decay = lr_decay if method == "adam" else 1.0
        self.seed = seed
        self.preview_spp = preview_spp
        self.out.mkdir(parents=True, exist_ok=True)
        self.checkpoint = self.out / "checkpoint.json"
        self.checkpoint.unlink(missing_ok=True)          # a fresh run each time the script starts

        self.scene = scene
        for name, value in self.truth.items():
            scene.params[name] = value
        # one target per sensor (a multi-view fit when the scene has several)
        self.targets = {s.id: wr.render(scene, spp=target_spp, seed=12345, sensor=s.id) for s in scene.sensors}
        self.target = self.targets[scene.sensors[0].id]
        for name, value in start.items():
            scene.params[name] = value
        self.start = wr.render(scene, spp=preview_spp, seed=1)
        self.problem = optim.InverseProblem(scene, self.targets, bounds,
                                            loss=loss, spp=spp, reparam=reparam, boundary=boundary,
                                            sppe=sppe, sppse=sppse)
        self.result: optim.Result | None = None
        self.iteration = 0

    def step(self) -> bool:
        """One more iteration; False once the optimiser has stopped on its own."""
        self.iteration += 1
        self.result = optim.solve(self.problem, method=self.method, max_iter=self.iteration,
                                  seed=self.seed, lr=self.lr, lr_decay=self.lr_decay,
                                  checkpoint=self.checkpoint,
                                  resume=True, progress=False)
        return len(self.result.history) == self.iteration

    def cost(self) -> tuple[float, float]:
        """Mean (wall seconds, core-seconds) per iteration so far."""
        h = self.result.history
        return float(np.mean([r["seconds"] for r in h])), float(np.mean([r["core_seconds"] for r in h]))

    def render(self) -> np.ndarray:
        """Render the recovered scene; write it, the target, the start and the plots as PNGs."""
        image = wr.render(self.scene, spp=self.preview_spp, seed=1)
        wr.write_image(self.out / "recovered.png", image)
        wr.write_image(self.out / "target.png", self.target)
        wr.write_image(self.out / "start.png", self.start)
        optim.plot_loss(self.result.history, self.out / "loss.png", title=f"{self.title}: {self.method}")
        optim.plot_params(self.result.history, self.out / "params.png", truth=self.truth)
        return image

    def show(self, image: np.ndarray) -> None:
        """Start, target, recovered image and the two plots in one window."""
        import matplotlib.pyplot as plt
        from matplotlib.image import imread
        fig, axes = plt.subplots(1, 5, figsize=(20, 4))
        shown = [("start", to_srgb8(self.start)), ("target", to_srgb8(self.target)),
                 ("recovered", to_srgb8(image)), ("loss", imread(self.out / "loss.png")),
                 ("parameters", imread(self.out / "params.png"))]
        for ax, (title, picture) in zip(axes, shown):
            ax.imshow(picture)
            ax.set_title(title)
            ax.axis("off")
        plt.show()


def arguments(doc: str, iterations: int, res: int, spp: int, lr: float, out: str, lr_decay: float = 1.0,
              extra: Callable[[argparse.ArgumentParser], None] | None = None) -> argparse.Namespace:
    """The examples' common command line, with their own defaults."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--headless", action="store_true", help="write PNGs only, open no window")
    parser.add_argument("--method", default="adam", help='"adam" or an nlopt algorithm, e.g. LD_MMA')
    parser.add_argument("--iterations", type=int, default=iterations)
    parser.add_argument("--res", type=int, default=res)
    parser.add_argument("--spp", type=int, default=spp)
    parser.add_argument("--lr", type=float, default=lr, help="Adam's step in normalised units")
    parser.add_argument("--lr-decay", type=float, default=lr_decay,
                        help="Adam's step at iteration k is lr * lr_decay^k")
    parser.add_argument("--seed", type=int, default=0, help="the optimiser's seed")
    parser.add_argument("--out", type=Path, default=Path(out))
    if extra is not None:
        extra(parser)
    return parser.parse_args()


def main(fit: Fit, iterations: int, headless: bool, describe: Callable[[dict], str],
         report: Callable[[dict], Mapping[str, str]]) -> optim.Result:
    """Run `fit` for up to `iterations`, print progress and the result, write the pictures.

    describe(params) -> the text of a progress line; report(params) -> {name: "recovered
    against true, error"} for the final lines.
    """
    t0 = time.perf_counter()
    for _ in range(iterations):
        if not fit.step():
            break
        rec = fit.result.history[-1]
        if rec["iteration"] % 10 == 0:
            print(f"iteration {rec['iteration']:3d}  loss {rec['loss']:.4e}  {describe(rec['params'])}",
                  flush=True)
    seconds = time.perf_counter() - t0
    image = fit.render()
    r = fit.result
    wall, core = fit.cost()
    print(f"{fit.method}: {len(r.history)} iterations ({r.stop_reason}), {wall:.2f} s and "
          f"{core:.2f} core-s per iteration, {seconds:.1f} s in all")
    for name, line in report(r.params).items():
        print(f"  {name:22s} {line}")
    print(f"wrote {fit.out}/loss.png, params.png, target.png, start.png, recovered.png")
    if not headless:
        fit.show(image)
    return r


def run_from_command_line(doc: str, title: str, load_scene: Callable[[int], wr.Scene], truth: Mapping,
                          start: Mapping, bounds: Mapping, describe: Callable[[dict], str],
                          report: Callable[[dict], Mapping[str, str]], *, iterations: int, res: int,
                          spp: int, lr: float, out: str, lr_decay: float = 1.0, boundary: bool = False,
                          preview_spp: int = 256, reparam: Mapping | None = None,
                          extra: Callable[[argparse.ArgumentParser], None] | None = None,
                          before: Callable[[argparse.Namespace], bool] | None = None) -> optim.Result | None:
    """An example's whole `main`: parse the command line (its defaults given here), build the
    Fit on load_scene(--res) and run it. before(args) -> True ends the program first (e.g. an
    example's own flag that only writes a file)."""
    args = arguments(doc, iterations, res, spp, lr, out, lr_decay, extra)
    if before is not None and before(args):
        return None
    f = Fit(title, args.out, load_scene(args.res), truth, start, bounds, spp=args.spp, method=args.method,
            lr=args.lr, lr_decay=args.lr_decay, seed=args.seed, preview_spp=preview_spp, reparam=reparam,
            boundary=boundary)
    return main(f, args.iterations, args.headless, describe, report)
