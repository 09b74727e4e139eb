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

Writes loss.png, params.png, target.png, start.png and recovered.png into --out, and prints the
recovered values against the truth. Without --headless it also shows them in a window.

Measured on 2 CPU cores: Adam, 60 iterations, about 0.08 s each: σt 1.96, albedo 0.81.
LD_MMA, 30 evaluations, seeds 0-3: σt 1.96 to 2.30, albedo 0.77 to 0.80; its common random
numbers fix one noise sample for the whole run, so its error shrinks only with --spp.
"""
from __future__ import annotations

import numpy as np

import warp_rte as wr
import fit

BOUNDARY = False   # warp_rte.gradient's boundary flag for this fit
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


def report(params: dict) -> dict[str, str]:
    out = {}
    for name, true in TRUTH.items():
        got = np.asarray(params[name])
        out[name] = (f"recovered {np.round(got, 3).tolist()}  true {true}  "
                     f"relative error {np.max(np.abs(got - true)) / true:.1%}")
    return out


def describe(params: dict) -> str:
    return f"sigma_t {np.mean(params['fog.sigma_t']):.3f}  albedo {np.mean(params['fog.albedo']):.3f}"


def main() -> None:
    fit.run_from_command_line(__doc__, "inverse fog", s1_scene, TRUTH, START, BOUNDS, describe, report,
                              iterations=60, res=32, spp=16, lr=0.03, out="out/inverse_fog",
                              preview_spp=64, reparam={"fog.sigma_t": "log"}, boundary=BOUNDARY)

if __name__ == "__main__":
    main()
