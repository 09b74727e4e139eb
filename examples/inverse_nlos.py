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
count a medium's pose as geometric, so boundary=True is accepted too and gives the same
numbers; the example passes False to state that term (A) is the whole derivative.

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

from pathlib import Path

import numpy as np

import warp_rte as wr
import fit
from warp_rte.volgrid import write_vol

SCENE = Path(__file__).parent / "scenes" / "nlos_smoke.xml"
GRID = SCENE.with_name("nlos_smoke.vol")
GRID_RES = 24
FIX = 1e-6                                 # half-width of the bounds that fix a component at 0

BOUNDARY = False   # warp_rte.gradient's boundary flag for this fit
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
    return fit.load_scene_at(SCENE, res, TRUTH)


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


def nlos_scene(res: int) -> wr.Scene:
    """load_scene, refusing a scene whose smoke the camera can see."""
    scene = load_scene(res)
    if not hidden_from_camera(scene):
        raise RuntimeError("the smoke's box is in the camera's view; this is not an NLOS scene")
    return scene


def describe(params: dict) -> str:
    return f"scale {params['smoke.scale']:.3f}  angle {np.rad2deg(params['smoke.rotate'][ANGLE]):.2f} deg"


def main() -> None:
    def grid_flag(parser):
        parser.add_argument("--write-grid", action="store_true", help=f"write the density grid to {GRID} and exit")

    def write_grid_only(args) -> bool:
        if args.write_grid:
            write_grid()
            print(f"wrote {GRID}")
        return args.write_grid

    fit.run_from_command_line(__doc__, "inverse NLOS", nlos_scene, TRUTH, START, BOUNDS, describe, errors,
                              iterations=100, res=64, spp=16, lr=0.02, out="out/inverse_nlos",
                              boundary=BOUNDARY, extra=grid_flag, before=write_grid_only)

if __name__ == "__main__":
    main()
