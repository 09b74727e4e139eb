"""Inverse camera: recover the camera's position and orientation from one image of a foggy scene.

The paper's case (b). The scene, examples/scenes/camera_fog.xml: a fog box (index-matched
boundary, σt 0.6, albedo 0.85) holding a pillar, beside an orange block, on a floor in
front of a back wall, under a square area light. The fit recovers the camera's pose
relative to the file's:
- `camera.translate` (bounds ±0.5 per axis; truth (0.12, -0.15, 0.08));
- `camera.rotate`, an axis-angle in world space about the camera's position (bounds ±0.2
  rad, 11.5 degrees, per axis; truth (0.04, -0.05, 0.06) rad, 5.0 degrees).
Both start at zero: the file's pose.

Every edge in view moves with the camera: silhouettes on the film (term (B) at the camera),
and the shadow and outline edges seen from every floor, wall and fog point of every path,
whose positions move too (term (B) at surface and medium vertices, (C) where segments end
on a surface or cross the fog's boundary). boundary=True.

    python examples/inverse_camera.py --headless             # 64x64, 8 spp, 220 iterations

Writes loss.png, params.png, target.png, start.png and recovered.png into --out and prints
the recovered pose against the truth: the translation's error in % of the bound range and
the angle between the recovered and the true orientation, in degrees; then the cost per
iteration (wall and core seconds).

Translation and rotation nearly trade for each other in one view (a sideways step looks
like a turn, but for parallax), so the fit first lines the image up and then creeps along
that valley; a large first step (lr 0.05, decaying by 0.99 an iteration) gets it there
within 220 iterations. Measured on this project's 2-core machine, defaults (optimiser seed
0): translation (0.103, -0.161, 0.076), 1.67 % of the range off; orientation 0.26 degrees
off; 2.07 core-seconds per iteration (1.07 s wall). With lr 0.02 and
no decay: 2.0 %; LD_MMA (one seed for all evaluations, 16 spp) stalls after 40
evaluations, at 13 %.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

import warp_rte as wr
import fit
from warp_rte.transforms import rodrigues

SCENE = Path(__file__).parent / "scenes" / "camera_fog.xml"
BOUNDARY = True   # warp_rte.gradient's boundary flag for this fit
TRUTH = {"camera.translate": np.array([0.12, -0.15, 0.08]), "camera.rotate": np.array([0.04, -0.05, 0.06])}
START = {"camera.translate": np.zeros(3), "camera.rotate": np.zeros(3)}
BOUNDS = {"camera.translate": (-0.5, 0.5), "camera.rotate": (-0.2, 0.2)}


def load_scene(res: int = 64) -> wr.Scene:
    """The foggy scene at res x res pixels, with the camera at the true pose."""
    return fit.load_scene_at(SCENE, res, TRUTH)


def errors(params: dict) -> dict[str, float]:
    """{"camera.translate": largest error in % of the bound range, "camera.rotate": angle in
    degrees between the recovered and the true orientation}."""
    lo, hi = BOUNDS["camera.translate"]
    t = float(np.max(np.abs(np.asarray(params["camera.translate"]) - TRUTH["camera.translate"]))) / (hi - lo) * 100
    R = rodrigues(np.asarray(params["camera.rotate"], np.float64)).T @ rodrigues(TRUTH["camera.rotate"])
    angle = float(np.rad2deg(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))
    return {"camera.translate": t, "camera.rotate": angle}


def report(params: dict) -> dict[str, str]:
    e = errors(params)
    return {"camera.translate": f"{np.round(params['camera.translate'], 4).tolist()}  true "
                                f"{TRUTH['camera.translate'].tolist()}  error {e['camera.translate']:.2f} % of the range",
            "camera.rotate": f"{np.round(params['camera.rotate'], 4).tolist()} rad  true "
                             f"{TRUTH['camera.rotate'].tolist()}  off by {e['camera.rotate']:.3f} deg"}


def describe(params: dict) -> str:
    return (f"translate {np.round(params['camera.translate'], 3).tolist()}  "
            f"rotate {np.round(params['camera.rotate'], 3).tolist()}")


def main() -> None:
    fit.run_from_command_line(__doc__, "inverse camera", load_scene, TRUTH, START, BOUNDS, describe, report,
                              iterations=220, res=64, spp=8, lr=0.05, lr_decay=0.99,
                              out="out/inverse_camera", boundary=BOUNDARY)

if __name__ == "__main__":
    main()
