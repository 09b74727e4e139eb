"""Inverse glass box: recover a rough glass box's roughness and the position of the object inside.

The paper's case (a). The scene, examples/scenes/glass_box.xml: a rough dielectric box (GGX,
IOR 1.5) of side 1 holding thin fog (σt 0.6, albedo 0.9) and a diffuse orange cube of side
0.36, on a floor, under a large dim area light and a constant environment. The fit recovers
- `glass.alpha`, the box's GGX roughness (bounds 0.05 to 0.5; truth 0.2, start 0.4);
- `object.translate`, the inner cube's offset from the box's centre (bounds ±0.3 per axis,
  which keeps it inside the box; truth (0.10, -0.08, 0.06), start (-0.08, 0.10, -0.06)).

Moving the cube moves its silhouette, seen through the rough glass and through the fog, and
its shadow: the derivative needs the boundary terms (B) at surface and medium vertices and
(C) at the cube's faces (boundary=True, warp_rte.boundary). The roughness is an interior
parameter (term (A)).

    python examples/inverse_glass_box.py --headless      # 2 views of 64x64, 16 spp, 80 iterations

The scene has two sensors, the camera and a side view from -x: from one view only, the
cube's position along the line of sight is poorly determined behind the rough glass (one
view, 80 iterations: 11.6 % of the range off in depth). Adam's step decays by 0.97 an
iteration, so that the noisy iterate settles.

Writes loss.png, params.png, target.png, start.png and recovered.png (the camera's view) into
--out and prints the recovered values against the truth, with their errors in % of the bound
range, and the cost per iteration (wall and core seconds).

Measured on this project's 2-core machine, defaults (optimiser seed 0): roughness 0.2020
(0.45 % of the range), cube offset (0.0992, -0.0702, 0.0528) (1.64 %); 3.4-3.6 s and
6.5-6.8 core-seconds per iteration (two runs). At 8 spp, 2.24 %, 3.6 core-seconds: the boundary terms seen
through rough glass are the noisy part (edges are chosen by angle, not by the GGX lobe).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

import warp_rte as wr
import fit

SCENE = Path(__file__).parent / "scenes" / "glass_box.xml"
BOUNDARY = True   # warp_rte.gradient's boundary flag for this fit
TRUTH = {"glass.alpha": 0.2, "object.translate": np.array([0.10, -0.08, 0.06])}
START = {"glass.alpha": 0.4, "object.translate": np.array([-0.08, 0.10, -0.06])}
BOUNDS = {"glass.alpha": (0.05, 0.5), "object.translate": (-0.3, 0.3)}


def load_scene(res: int = 64) -> wr.Scene:
    """The glass box at res x res pixels, with its optimised parameters at the truth."""
    return fit.load_scene_at(SCENE, res, TRUTH)


def errors(params: dict) -> dict[str, float]:
    """{name: the largest error over its components, in % of the bound range}."""
    out = {}
    for name, true in TRUTH.items():
        lo, hi = BOUNDS[name]
        out[name] = float(np.max(np.abs(np.asarray(params[name]) - true))) / (hi - lo) * 100
    return out


def report(params: dict) -> dict[str, str]:
    pct = errors(params)
    return {name: f"{np.round(np.asarray(params[name]), 4).tolist()}  true "
                  f"{np.round(np.asarray(TRUTH[name]), 4).tolist()}  error {pct[name]:.2f} % of the range"
            for name in TRUTH}


def describe(params: dict) -> str:
    return (f"alpha {params['glass.alpha']:.4f}  "
            f"object {np.round(params['object.translate'], 3).tolist()}")


def main() -> None:
    fit.run_from_command_line(__doc__, "inverse glass box", load_scene, TRUTH, START, BOUNDS, describe,
                              report, iterations=80, res=64, spp=16, lr=0.03, lr_decay=0.97,
                              out="out/inverse_glass_box", boundary=BOUNDARY)

if __name__ == "__main__":
    main()
