"""Before/after of the edge tree (docs/edge_tree.md): term (B)'s edge choice at path vertices.

    python benchmarks/edge_tree.py [--base 27601bd] [--dtrt DIR] [--res 32] [--spp 4] [--repeat 3]
                                   [--scenes "S3 cube" "S3 sphere" glass_1]

Per scene, in fresh processes that alternate between the old commit (`--base`, installed
by common.baseline_package) and this checkout, best of `--repeat` seconds of
- `BoundaryTerms.derivative_image` (terms (B) at the camera and at path vertices, and (C);
  sppe = sppse = spp), and
- `wr.gradient(boundary=True)` (spp = sppe = sppse, adjoint 1 per pixel and channel).
Scenes: S3 with its cube occluder (20 edges: the tree is one leaf, must not get slower), S3
with a meshed sphere (4040 edges), and DTRT's glass_1 (the apple, 1164 edges) where
`--dtrt` names a checkout of uci-rendering/dtrt (`examples/` inside it, or its parent).
Prints a Markdown table; progress on stderr.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from common import REPO, best_time, baseline_package, commit_label, isolated, markdown_table, quiet_warp

SPHERE = {"type": "sphere", "center": [0, 0, 0.5], "radius": 0.3, "bsdf": {"type": "diffuse", "reflectance": 0.5}}


def _scene(which: str, res: int, dtrt: str | None):
    """(scene, the parameter moved, its direction)."""
    import warp_rte as wr
    sys.path.insert(0, str(REPO / "tests"))
    import test_boundary as T
    if which == "glass_1":
        scene = wr.load_file(str(Path(dtrt) / "glass_1" / "scene.xml"))
        cam = scene.sensors[0]
        cam.width = cam.height = res
        return scene, "shape_0.translate", [1.0, 0.0, 0.0]
    occluder = SPHERE if which == "S3 sphere" else T.MITSUBA_CUBE
    return wr.load_dict(T.s3_dict(occluder, res)), "occluder.translate", [1.0, 0.0, 0.0]


def cost(which: str, res: int, spp: int, repeat: int, dtrt: str | None) -> dict:
    """Seconds of the boundary derivative image and of the boundary=True gradient."""
    quiet_warp()
    import numpy as np
    import warp_rte as wr
    from warp_rte.boundary import BoundaryTerms
    from warp_rte.upload import DeviceScene
    scene, name, direction = _scene(which, res, dtrt)
    ds = DeviceScene(scene, grad_params={name})
    H, W = int(scene.sensors[0].height), int(scene.sensors[0].width)
    adj = np.ones((H, W, 3), np.float32)

    def derivative():
        BoundaryTerms(ds, [name], 1, spp, spp, 2).derivative_image(name, direction)

    def gradient():
        wr.gradient(scene, adj, [name], spp=spp, sppe=spp, sppse=spp, seed=1)

    derivative()
    wr.gradient(scene, adj, [name], spp=1, sppe=1, sppse=1)        # compile, load
    return {"edges": len(ds.edge_arrays["v0"]), "pixels": H * W,
            "derivative": best_time(derivative, repeat), "gradient": best_time(gradient, repeat)}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--base", default="27601bd", help="the commit before the edge tree")
    p.add_argument("--dtrt", type=Path, default=None)
    p.add_argument("--res", type=int, default=32)
    p.add_argument("--spp", type=int, default=4)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--scenes", nargs="*", default=["S3 cube", "S3 sphere", "glass_1"])
    a = p.parse_args(argv)
    dtrt = None
    if a.dtrt is not None:
        dtrt = str(a.dtrt / "examples" if (a.dtrt / "examples").is_dir() else a.dtrt)
    old_pkg = baseline_package(a.base)
    rows = []
    for which in [w for w in a.scenes if w != "glass_1" or dtrt]:
        runs = {}
        for label, pkg in (("old", old_pkg), ("new", None)):
            print(f"{which}: {label}", file=sys.stderr, flush=True)
            runs[label] = isolated(cost, which, a.res, a.spp, a.repeat, dtrt, package=pkg)
        o, n = runs["old"], runs["new"]
        rows.append([which, str(n["edges"]), str(n["pixels"]), f"{a.spp} / {a.spp} / {a.spp}",
                     f"{o['derivative']:.2f}", f"{n['derivative']:.2f}", f"{o['derivative'] / n['derivative']:.1f}",
                     f"{o['gradient']:.2f}", f"{n['gradient']:.2f}", f"{o['gradient'] / n['gradient']:.1f}"])
        print(" | ".join(rows[-1]), file=sys.stderr, flush=True)
    print(f"old: {a.base}, new: {commit_label()}; best of {a.repeat}, seconds\n")
    print(markdown_table(["scene", "edges", "pixels", "spp / sppe / sppse", "derivative image old", "new", "ratio",
                          "gradient (boundary) old", "new", "ratio"], rows))


if __name__ == "__main__":
    main()
