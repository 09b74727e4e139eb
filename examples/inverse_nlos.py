"""Inverse NLOS: recover a hidden smoke plume's density scale and orientation from a wall.

The paper's non-line-of-sight case (c). The scene, examples/scenes/nlos_smoke.xml: a
heterogeneous smoke (a 24^3 grid, two blobs in an L) floats beside the camera, outside its
view; a spot light behind it shines through it onto a diffuse wall, and the camera sees only
the wall. What reaches the camera went light -> smoke -> wall -> camera: the smoke's shadow and
the glow it scatters onto the wall. From one image of the wall, the fit recovers
- `smoke.scale`, the density's multiplier (bounds 1 to 12), and
- `smoke.rotate`, the grid's pose, an axis-angle about the fixed axis y (the light's direction,
  so the shadow turns in the wall's plane). Its x and z components are held at zero by bounds
  of +-1e-6 rad; the y component, the angle, has bounds +-0.5 rad. Like every medium pose in
  warp_rte, the rotation turns the grid about its own origin, the grid's minimum corner, so it
  also swings the plume about that corner.
Truth: scale 6, angle +10 degrees; start: scale 3, angle -10 degrees. The target is rendered at
the truth with 1024 spp; the fit renders at --spp per evaluation.

boundary=False is exact here, not an approximation: the grid's density is zero on its border
and the grid moves inside a fixed null box, so no surface and no density discontinuity moves
with scale or rotate, and the boundary terms (B) and (C) vanish. warp_rte.gradient does not
count a medium's pose as geometric, so boundary=True is accepted too and today gives the same
numbers (checked); the example passes False to state that term (A) is the whole derivative,
so that it will not pay for edge sampling once the boundary terms land.

Each `step()` is one Adam iteration with a fresh seed (seed + k): the gradient's noise then
averages out over iterations. It continues the run from its checkpoint
(`optim.solve(..., resume=True)`), so the loop below is the same run as one long solve. Steps
are in normalised units: lr = 0.02 moves a parameter by up to 2 % of its bound range per step.

    python examples/inverse_nlos.py --headless                 # 64x64, 16 spp, 100 iterations
    python examples/inverse_nlos.py --headless --res 128 --spp 8
    python examples/inverse_nlos.py --write-grid               # rewrite scenes/nlos_smoke.vol

Writes loss.png, params.png, target.png, start.png and recovered.png into --out, and prints the
recovered values against the truth, the errors (in % of the bound range, and in degrees for
the angle) and the cost per iteration (wall and core seconds). Without --headless it also
shows them in a window. The same problem as a file: examples/problems/nlos.toml.

Measured on this project's 2-core machine (shared with other jobs), defaults (64x64, 16 spp,
lr 0.02, 100 iterations), optimiser seeds 0-3: scale 6.030 to 6.034 (at most 0.31 % of the
range off), angle 10.00 to 10.06 degrees; 0.93 to 1.00 core-seconds per iteration. The error
left is Adam's slow swing about the optimum, not noise (the seeds agree to 0.005): at 80
iterations the scale is 5.90 (0.94 %), at 60 about 6.21 (1.9 %).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import warp_rte as wr
from warp_rte import optim
from warp_rte.image_io import to_srgb8
from warp_rte.volgrid import write_vol

SCENE = Path(__file__).parent / "scenes" / "nlos_smoke.xml"
GRID = SCENE.with_name("nlos_smoke.vol")
GRID_RES = 24
FIX = 1e-6                                 # half-width of the bounds that fix a component at 0

TRUTH = {"smoke.scale": 6.0, "smoke.rotate": np.array([0.0, np.deg2rad(10.0), 0.0])}
START = {"smoke.scale": 3.0, "smoke.rotate": np.array([0.0, np.deg2rad(-10.0), 0.0])}
BOUNDS = {"smoke.scale": (1.0, 12.0),
          "smoke.rotate": (np.array([-FIX, -0.5, -FIX]), np.array([FIX, 0.5, FIX]))}
ANGLE = 1                                  # the component of smoke.rotate that is optimised


def smoke_density(n: int = GRID_RES) -> np.ndarray:
    """The plume, (n, n, n) float32 indexed (z, y, x) over the grid's [0,1]^3: an elongated blob
    along x low down, and a taller one at its +x end, making an L (no mirror symmetry in the
    xz plane, so a turn about y changes the shadow's shape, not only its place). A window
    sin(πx) sin(πy) sin(πz) takes it to zero at the border, and the border voxels are 0."""
    z, y, x = np.meshgrid(*[(np.arange(n) + 0.5) / n] * 3, indexing="ij")

    def blob(c, s, w):
        return w * np.exp(-0.5 * (((x - c[0]) / s[0]) ** 2 + ((y - c[1]) / s[1]) ** 2 + ((z - c[2]) / s[2]) ** 2))

    d = blob((0.45, 0.5, 0.40), (0.20, 0.12, 0.08), 1.0) + blob((0.70, 0.5, 0.62), (0.07, 0.10, 0.14), 0.9)
    d = d * np.sqrt(np.sin(np.pi * x) * np.sin(np.pi * y) * np.sin(np.pi * z))
    d[[0, -1]] = 0.0
    d[:, [0, -1]] = 0.0
    d[:, :, [0, -1]] = 0.0
    return d.astype(np.float32)


def write_grid(path: Path = GRID) -> None:
    """Write `smoke_density()` as the scene's Mitsuba .vol grid."""
    write_vol(path, smoke_density())


def load_scene(res: int = 64) -> wr.Scene:
    """The NLOS scene at res x res pixels, with its optimised parameters at the truth."""
    scene = wr.load_file(str(SCENE), res=str(res))
    for name, value in TRUTH.items():
        scene.params[name] = value
    return scene


def hidden_from_camera(scene: wr.Scene, box: str = "smoke_box") -> bool:
    """True when the smoke's container lies wholly outside the camera's view: all 8 corners
    of its bounding box on the outer side of one plane of the view frustum."""
    cam = scene.sensor("camera")
    shape = next(s for s in scene.shapes if s.id == box)
    lo, hi = shape.vertex_positions.min(axis=0), shape.vertex_positions.max(axis=0)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    R, o = cam.to_world[:3, :3], cam.to_world[:3, 3]
    local = (corners - o) @ R                     # camera space: x left, y up, z forward
    tx = np.tan(np.deg2rad(cam.fov) / 2)          # fov_axis x; a square film
    ty = tx * cam.height / cam.width
    sx, sy = local[:, 0] / local[:, 2], local[:, 1] / local[:, 2]
    ahead = np.all(local[:, 2] > 0)
    return bool(not ahead or np.all(sx > tx) or np.all(sx < -tx) or np.all(sy > ty) or np.all(sy < -ty))


def errors(params: dict) -> dict[str, str]:
    """Each recovered parameter's error against the truth, in words: % of the bound range, and
    degrees for the angle."""
    s = params["smoke.scale"]
    lo, hi = BOUNDS["smoke.scale"]
    a = float(np.asarray(params["smoke.rotate"])[ANGLE])
    alo, ahi = BOUNDS["smoke.rotate"][0][ANGLE], BOUNDS["smoke.rotate"][1][ANGLE]
    at = TRUTH["smoke.rotate"][ANGLE]
    return {"smoke.scale": f"{s:.3f} (true {TRUTH['smoke.scale']:g}): "
                           f"{abs(s - TRUTH['smoke.scale']) / (hi - lo):.2%} of the range",
            "smoke.rotate": f"{np.rad2deg(a):.2f} deg (true {np.rad2deg(at):g}): {np.rad2deg(abs(a - at)):.2f} deg, "
                            f"{abs(a - at) / (ahi - alo):.2%} of the range"}


class Example:
    """The fit as a loop of `step()`s; `render()` writes the current state's pictures."""

    def __init__(self, out: Path, res: int = 64, spp: int = 16, target_spp: int = 1024,
                 method: str = "adam", lr: float = 0.02, seed: int = 0):
        self.out = out
        self.method = method
        self.lr = lr if method == "adam" else None
        self.seed = seed
        self.out.mkdir(parents=True, exist_ok=True)
        self.checkpoint = out / "checkpoint.json"
        self.checkpoint.unlink(missing_ok=True)          # a fresh run each time the script starts

        self.scene = load_scene(res)
        if not hidden_from_camera(self.scene):
            raise RuntimeError("the smoke's box is in the camera's view; this is not an NLOS scene")
        self.target = wr.render(self.scene, spp=target_spp, seed=12345)
        for name, value in START.items():
            self.scene.params[name] = value
        self.start = wr.render(self.scene, spp=256, seed=1)
        self.problem = optim.InverseProblem(self.scene, {"camera": self.target}, BOUNDS, loss="l2",
                                            spp=spp, boundary=False)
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
        """Render the recovered scene; write it, the target, the start and the plots as PNGs."""
        image = wr.render(self.scene, spp=256, seed=1)
        wr.write_image(self.out / "recovered.png", image)
        wr.write_image(self.out / "target.png", self.target)
        wr.write_image(self.out / "start.png", self.start)
        optim.plot_loss(self.result.history, self.out / "loss.png", title=f"inverse NLOS: {self.method}")
        optim.plot_params(self.result.history, self.out / "params.png", truth=TRUTH)
        return image


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--headless", action="store_true", help="write PNGs only, open no window")
    parser.add_argument("--method", default="adam", help='"adam" or an nlopt algorithm, e.g. LD_MMA')
    parser.add_argument("--iterations", type=int, default=100)
    parser.add_argument("--res", type=int, default=64)
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument("--lr", type=float, default=0.02, help="Adam's step in normalised units")
    parser.add_argument("--seed", type=int, default=0, help="the optimiser's seed")
    parser.add_argument("--out", type=Path, default=Path("out/inverse_nlos"))
    parser.add_argument("--write-grid", action="store_true",
                        help=f"write the density grid to {GRID} and exit")
    args = parser.parse_args()
    if args.write_grid:
        write_grid()
        print(f"wrote {GRID}")
        return

    example = Example(args.out, res=args.res, spp=args.spp, method=args.method, lr=args.lr,
                      seed=args.seed)
    t0 = time.perf_counter()
    for _ in range(args.iterations):
        if not example.step():
            break
        rec = example.result.history[-1]
        if rec["iteration"] % 10 == 0:
            print(f"iteration {rec['iteration']:3d}  loss {rec['loss']:.4e}  "
                  f"scale {rec['params']['smoke.scale']:.3f}  "
                  f"angle {np.rad2deg(rec['params']['smoke.rotate'][ANGLE]):.2f} deg")
    seconds = time.perf_counter() - t0
    image = example.render()

    r = example.result
    wall = np.mean([h["seconds"] for h in r.history])
    core = np.mean([h["core_seconds"] for h in r.history])
    print(f"{args.method}: {len(r.history)} iterations ({r.stop_reason}), {wall:.2f} s and "
          f"{core:.2f} core-s per iteration, {seconds:.1f} s in all")
    for name, line in errors(r.params).items():
        print(f"  {name:13s} {line}")
    print(f"wrote {args.out}/loss.png, params.png, target.png, start.png, recovered.png")

    if not args.headless:
        import matplotlib.pyplot as plt
        from matplotlib.image import imread
        fig, axes = plt.subplots(1, 5, figsize=(20, 4))
        shown = [("start", to_srgb8(example.start)), ("target", to_srgb8(example.target)),
                 ("recovered", to_srgb8(image)), ("loss", imread(args.out / "loss.png")),
                 ("parameters", imread(args.out / "params.png"))]
        for ax, (title, picture) in zip(axes, shown):
            ax.imshow(picture)
            ax.set_title(title)
            ax.axis("off")
        plt.show()


if __name__ == "__main__":
    main()
