"""Inverse spotlights: recover two spot lights' direction, colour and falloff from one image.

The paper's lighting-design case (d). The scene, examples/scenes/spotlights.xml: two spot
lights 2.6 above a diffuse floor in front of a diffuse back wall, one warm, one cool. For each
spot `s` the fit recovers
- `s.rotate`, its direction: an axis-angle in world space about the light's position, from the
  file's pose, which points straight down. The x and y components tilt the beam (bounds
  +-0.4 rad, about 23 degrees); the z component would only spin the round beam about its own
  axis, which changes nothing in the image, so bounds of +-1e-6 rad hold it at zero;
- `s.intensity`, its RGB colour (bounds 1 to 50 per channel);
- `s.cutoff_angle` and `s.beam_width`, its falloff: full intensity inside beam_width, falling
  linearly in angle to zero at cutoff_angle (bounds 22-45 and 5-20 degrees, disjoint, so that
  every point in the box has beam_width < cutoff_angle).
14 numbers in all (16 components, two held at zero). Truth: spot1 tilted (0.12, -0.15) rad,
colour (30, 18, 6), cutoff 30, beam 14; spot2 tilted (0.25, 0.10) rad, colour (6, 14, 30),
cutoff 35, beam 18. Start: both pointing straight down, grey (15, 15, 15), cutoff 25, beam 10.

boundary=False is exact here: nothing occludes the lights, so turning a spot or changing its
colour or falloff moves no shadow or silhouette (the spot profile is continuous in angle), and
the boundary terms (B) and (C) vanish, and boundary=False skips their cost.

Each `step()` is one Adam iteration with a fresh seed (seed + k); it continues the run from
its checkpoint (`optim.solve(..., resume=True)`), so the loop below is the same run as one long
solve. Steps are in normalised units: lr = 0.02 moves a parameter by up to 2 % of its bound
range per step.

    python examples/inverse_spotlights.py --headless             # 128x128, 4 spp, 110 iterations
    python examples/inverse_spotlights.py --headless --res 64 --spp 8

Writes loss.png, params.png, target.png, start.png and recovered.png into --out, and prints for
each parameter the recovered value against the truth, its error in % of the bound range, and
for the directions the angle between the recovered and the true beam axis, in degrees; then
the cost per iteration (wall and core seconds). The same problem as a file:
examples/problems/spotlights.toml (`warp-rte optimize` on it follows the same trajectory).

Measured on this project's 2-core machine (shared with other jobs), defaults (128x128, 4 spp,
lr 0.02, 110 iterations), optimiser seeds 0-3: colours within 0.93 % of the range, beam axes
within 0.22 degrees of the truth, cut-off and beam widths within 0.17 degrees (1.1 % of the
range); 0.58 to 0.61 core-seconds per iteration.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

import warp_rte as wr
import fit
from warp_rte.transforms import rodrigues

SCENE = Path(__file__).parent / "scenes" / "spotlights.xml"
SPOTS = ("spot1", "spot2")
FIX = 1e-6                                 # half-width of the bounds that fix a component at 0

BOUNDARY = False   # warp_rte.gradient's boundary flag for this fit
TRUTH = {
    "spot1.rotate": np.array([0.12, -0.15, 0.0]), "spot1.intensity": np.array([30.0, 18.0, 6.0]),
    "spot1.cutoff_angle": 30.0, "spot1.beam_width": 14.0,
    "spot2.rotate": np.array([0.25, 0.10, 0.0]), "spot2.intensity": np.array([6.0, 14.0, 30.0]),
    "spot2.cutoff_angle": 35.0, "spot2.beam_width": 18.0,
}
START = {}
BOUNDS = {}
for _s in SPOTS:
    START.update({f"{_s}.rotate": np.zeros(3), f"{_s}.intensity": np.full(3, 15.0),
                  f"{_s}.cutoff_angle": 25.0, f"{_s}.beam_width": 10.0})
    BOUNDS.update({f"{_s}.rotate": (np.array([-0.4, -0.4, -FIX]), np.array([0.4, 0.4, FIX])),
                   f"{_s}.intensity": (1.0, 50.0), f"{_s}.cutoff_angle": (22.0, 45.0),
                   f"{_s}.beam_width": (5.0, 20.0)})


def load_scene(res: int = 128) -> wr.Scene:
    """The two-spot scene at res x res pixels, with its optimised parameters at the truth."""
    return fit.load_scene_at(SCENE, res, TRUTH)


def beam_axis(scene: wr.Scene, spot: str, rotate) -> np.ndarray:
    """The world direction of `spot`'s beam when its `rotate` is `rotate` (a unit (3,))."""
    e = next(e for e in scene.emitters if e.id == spot)
    return rodrigues(np.asarray(rotate, dtype=np.float64)) @ (e.to_world[:3, 2] / np.linalg.norm(e.to_world[:3, 2]))


def errors(scene: wr.Scene, params: dict, truth: dict = TRUTH,
           bounds: dict = BOUNDS) -> dict[str, tuple[float, float | None]]:
    """{name: (largest error over the components in % of the bound range, angle in degrees
    or None)}. The angle is the one between the recovered and the true beam axis for `rotate`,
    the error itself for cutoff_angle and beam_width. Components held fixed are left out."""
    out = {}
    for name, true in truth.items():
        if name not in params:
            continue
        lo, hi = (np.broadcast_to(np.asarray(b, np.float64), np.shape(true)) for b in bounds[name])
        got = np.asarray(params[name], np.float64)
        free = (hi - lo) > 4 * FIX
        pct = float(np.max((np.abs(got - true) / (hi - lo))[free])) * 100
        angle = None
        if name.endswith(".rotate"):
            spot = name.split(".")[0]
            c = np.clip(beam_axis(scene, spot, got) @ beam_axis(scene, spot, true), -1.0, 1.0)
            angle = float(np.rad2deg(np.arccos(c)))
        elif name.endswith(("cutoff_angle", "beam_width")):
            angle = abs(float(got) - float(true))
        out[name] = (pct, angle)
    return out


def report(params: dict) -> dict[str, str]:
    out = {}
    scene = load_scene(8)
    for name, (pct, angle) in errors(scene, params).items():
        got = np.asarray(params[name])
        shown = np.rad2deg(got[:2]) if name.endswith(".rotate") else got
        true = np.rad2deg(TRUTH[name][:2]) if name.endswith(".rotate") else TRUTH[name]
        unit = " (tilt, deg)" if name.endswith(".rotate") else ""
        line = f"{np.round(shown, 2).tolist()}  true {np.round(true, 2).tolist()}{unit}  error {pct:.2f} % of the range"
        if angle is not None:
            line += f", {angle:.2f} deg" + (" between the beam axes" if name.endswith(".rotate") else "")
        out[name] = line
    return out


def describe(params: dict) -> str:
    return "  ".join(f"{s}: tilt {np.round(np.rad2deg(params[f'{s}.rotate'][:2]), 1).tolist()} deg, "
                     f"cutoff {params[f'{s}.cutoff_angle']:.1f}" for s in SPOTS)


def main() -> None:
    fit.run_from_command_line(__doc__, "inverse spotlights", load_scene, TRUTH, START, BOUNDS, describe,
                              report, iterations=110, res=128, spp=4, lr=0.02, out="out/inverse_spotlights",
                              boundary=BOUNDARY)

if __name__ == "__main__":
    main()
