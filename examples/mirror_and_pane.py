"""A box seen directly and in a flat mirror, another seen through a slab of glass, and the
derivatives by each box's translation along x: the boundary terms of docs/mirrors.md and
docs/refraction.md. Writes out/mirror_and_pane.{exr,png} and
out/mirror_and_pane_d{box,box2}.{exr,png}.

    python examples/mirror_and_pane.py [--res 128] [--spp 64] [--out out]
"""
from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

import warp_rte as wr
from warp_rte.image_io import save_derivative_png

SCENE = Path(__file__).parent / "scenes" / "mirror_and_pane.xml"


class Example:
    """Render `mirror_and_pane.xml` and differentiate it by each box's translation along x."""

    def __init__(self, res: int = 128, spp: int = 64, out: str = "out"):
        self.scene = wr.load_file(str(SCENE), res=str(res))
        self.spp = spp
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)

    def render(self) -> np.ndarray:
        img = wr.render(self.scene, spp=self.spp, seed=0, progress=True)
        wr.write_image(self.out / "mirror_and_pane.exr", img)
        wr.write_image(self.out / "mirror_and_pane.png", img)
        return img

    def step(self, shape: str) -> np.ndarray:
        """∂I/∂x of `shape`: the interior term and the boundary terms (B) of its silhouette,
        seen directly and in the mirror (box) or through the pane (box2). The call warns
        about what the scene still makes it miss (the pane's rim and reflections, chains of
        mirror and pane); each sentence is printed once."""
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            d = wr.derivative_image(self.scene, f"{shape}.translate", direction=(1.0, 0.0, 0.0),
                                    spp=self.spp, seed=0, progress=True)
        for w in sorted({str(w.message) for w in caught}):
            print("note:", w)
        stem = self.out / f"mirror_and_pane_d{shape}"
        wr.write_image(stem.with_suffix(".exr"), d)
        scale = save_derivative_png(stem.with_suffix(".png"), d)
        print(f"derivative by {shape}.translate x: {stem}.exr and .png (±{scale:.3g} full scale)")
        return d


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--out", default="out")
    a = ap.parse_args()
    ex = Example(a.res, a.spp, a.out)
    t = time.time()
    ex.render()
    print(f"image: {ex.out / 'mirror_and_pane.exr'} and .png ({time.time() - t:.1f} s)")
    for shape in ("box", "box2"):
        t = time.time()
        ex.step(shape)
        print(f"({time.time() - t:.1f} s)")


if __name__ == "__main__":
    main()
