"""Render the bundled fog-and-spotlight scene and its derivative with respect to the fog's
density scale; write EXR and PNG files (the README's main job).

    python examples/render_fog.py [--res 128] [--spp 64] [--out out] [--headless]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import warp_rte as wr
from warp_rte.image_io import save_derivative_png

SCENE = Path(__file__).parent / "scenes" / "fog_spot.xml"


class Example:
    """Render and differentiate `fog_spot.xml` with respect to `fog.scale` (term (A))."""

    def __init__(self, res: int = 128, spp: int = 64, out: str = "out"):
        self.scene = wr.load_file(str(SCENE), res=str(res))
        self.spp = spp
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)

    def render(self) -> np.ndarray:
        t = time.time()
        img = wr.render(self.scene, spp=self.spp, seed=0, progress=True)
        wr.write_image(self.out / "fog_spot.exr", img)
        wr.write_image(self.out / "fog_spot.png", img)
        print(f"image: {self.out / 'fog_spot.exr'} and .png ({time.time() - t:.1f} s)")
        return img

    def step(self) -> np.ndarray:
        """∂I/∂(fog.scale): the fog's density multiplier; a non-geometric parameter, so the
        interior term is the whole derivative."""
        t = time.time()
        d = wr.derivative_image(self.scene, "fog.scale", spp=max(1, self.spp // 4), seed=0,
                                boundary=True, progress=True)
        wr.write_image(self.out / "fog_spot_dscale.exr", d)
        save_derivative_png(self.out / "fog_spot_dscale.png", d)
        print(f"derivative: {self.out / 'fog_spot_dscale.exr'} and .png ({time.time() - t:.1f} s)")
        return d


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--out", default="out")
    ap.add_argument("--headless", action="store_true", help="no windows (nothing is shown anyway)")
    args = ap.parse_args()
    ex = Example(args.res, args.spp, args.out)
    ex.render()
    ex.step()


if __name__ == "__main__":
    main()
