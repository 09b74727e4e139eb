"""Cost and variance of the boundary terms (B) and (C): `boundary=True` against the primal.

    python benchmarks/boundary.py [--spp 16] [--repeat 2] [--threads T] [--seeds 6]

Part 1, cost, per scene and geometric parameter (each in a fresh process): best of
`--repeat` seconds of `wr.render` (spp), `wr.gradient(boundary=False)` and
`wr.gradient(boundary=True)` (spp = sppe = sppse; adjoint 1 per pixel and channel), the
boundary part alone (`warp_rte.boundary.BoundaryTerms.adjoints`), and the ratios of the
boundary part and of the whole boundary=True gradient to the render. Scenes: S3 (occluder
and camera translation), the fog box shadowed by a moving occluder and the wall moving in
fog of tests/test_boundary.py. Where mitsuba is importable, Mitsuba 3's `prb_projective`
forward-mode derivative of S3 w.r.t. the occluder's x, same spp, is timed in its
`llvm_ad_rgb` variant; "n/a" when that variant cannot run (its LLVM backend aborts on some
machines).

Part 2, variance against the number of edge samples on S3 (∂I/∂x of the occluder): for
sppe (camera edge samples per pixel) and sppse (edge-sampling camera paths per pixel), over
`--seeds` seeds: seconds per evaluation, the standard deviation of the image sum, the
root of the summed per-pixel variances, and the relative L2 error of the mean against the
Mitsuba FD reference (whose own relative noise is about 1.3%).

Prints Markdown tables (paste them into the README), progress on stderr.
"""
from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures.process import BrokenProcessPool

import numpy as np

from common import REPO, best_time, have_mitsuba, isolated, markdown_table, quiet_warp, threads_label

sys.path.insert(0, str(REPO / "tests"))

S3 = REPO / "tests" / "data" / "refs" / "S3.xml"


def _scene(which: str):
    import warp_rte as wr
    if which == "S3":
        return wr.load_file(str(S3))
    import test_boundary as T                     # the scenes of the tests
    return wr.load_dict({"fog_shadow": T.fog_shadow, "fog_wall": T.fog_wall}[which]())


def cost(which: str, param: str, spp: int, repeat: int, threads: int | None) -> dict:
    quiet_warp()
    import warp_rte as wr
    from warp_rte.boundary import BoundaryTerms
    from warp_rte.upload import DeviceScene
    scene = _scene(which)
    sensor = scene.sensors[0]
    H, W = int(sensor.height), int(sensor.width)
    adj = np.ones((H, W, 3), np.float32)
    wr.render(scene, spp=1, threads=threads)
    wr.gradient(scene, adj, [param], spp=1, sppe=1, sppse=1, threads=threads)     # compile, load
    t_render = best_time(lambda: wr.render(scene, spp=spp, threads=threads), repeat)
    t_false = best_time(lambda: wr.gradient(scene, adj, [param], spp=spp, boundary=False, threads=threads), repeat)
    t_true = best_time(lambda: wr.gradient(scene, adj, [param], spp=spp, boundary=True, threads=threads), repeat)
    ds = DeviceScene(scene, grad_params={param})
    from warp_rte.launch import default_threads
    terms = BoundaryTerms(ds, [param], 0, spp, spp, default_threads() if threads is None else threads)
    t_b = best_time(lambda: terms.adjoints(adj), repeat)
    return {"pixels": H * W, "render": t_render, "false": t_false, "true": t_true, "boundary": t_b}


def mitsuba_projective(spp: int, repeat: int) -> float:
    """Seconds of Mitsuba's prb_projective forward-mode ∂I/∂x of the S3 occluder."""
    import drjit as dr
    import mitsuba as mi
    mi.set_variant("llvm_ad_rgb")
    scene = mi.load_file(str(S3), spp=spp)
    integ = mi.load_dict({"type": "prb_projective", "max_depth": 2})
    params = mi.traverse(scene)
    key = "occluder.vertex_positions"
    v0 = dr.unravel(mi.Point3f, params[key])

    def once():
        x = mi.Float(0.0)
        dr.enable_grad(x)
        params[key] = dr.ravel(v0 + mi.Vector3f(x, 0.0, 0.0))
        params.update()
        img = mi.render(scene, params, integrator=integ, spp=spp, seed=0)
        dr.forward(x)
        g = dr.grad(img)
        dr.eval(g)
        return g

    once()
    return best_time(once, repeat)


def variance(sppe: int, sppse: int, seeds: int) -> dict:
    quiet_warp()
    import warp_rte as wr
    from warp_rte.boundary import BoundaryTerms
    from warp_rte.upload import DeviceScene
    scene = wr.load_file(str(S3))
    ref = np.load(REPO / "tests" / "data" / "refs" / "S3_dx_fd_h1e-3.npy").astype(np.float64)
    ds = DeviceScene(scene, grad_params={"occluder.translate"})
    BoundaryTerms(ds, ["occluder.translate"], 0, 1, 1, 2).derivative_image("occluder.translate", (1, 0, 0))
    imgs, t0 = [], time.perf_counter()
    for s in range(seeds):
        bt = BoundaryTerms(ds, ["occluder.translate"], s, sppe, sppse, 2)
        imgs.append(bt.derivative_image("occluder.translate", (1, 0, 0))[..., 0].astype(np.float64))
    dt = (time.perf_counter() - t0) / seeds
    a = np.array(imgs)
    return {"s": dt, "sd_sum": float(a.sum(axis=(1, 2)).std(ddof=1)),
            "px": float(np.sqrt(a.var(0, ddof=1).sum())),
            "rel": float(np.linalg.norm(a.mean(0) - ref) / np.linalg.norm(ref))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--seeds", type=int, default=6)
    args = ap.parse_args()

    cases = [("S3", "occluder.translate"), ("S3", "camera.translate"),
             ("fog_shadow", "occluder.translate"), ("fog_wall", "wall.translate")]
    rows = []
    for which, param in cases:
        print(f"cost: {which} {param}", file=sys.stderr)
        r = isolated(cost, which, param, args.spp, args.repeat, args.threads)
        rows.append([which, param, str(r["pixels"]), str(args.spp), f"{r['render']:.3f}",
                     f"{r['false']:.3f}", f"{r['true']:.3f}", f"{r['boundary']:.3f}",
                     f"{r['boundary'] / r['render']:.1f}", f"{r['true'] / r['render']:.1f}"])
    mts = "n/a (mitsuba not installed)"
    if have_mitsuba():
        print("cost: Mitsuba prb_projective on S3", file=sys.stderr)
        try:
            t = isolated(mitsuba_projective, args.spp, args.repeat)
            s3 = rows[0]
            mts = f"{t:.3f} s; ours (boundary=True gradient) / Mitsuba = {float(s3[6]) / t:.2f}"
        except BrokenProcessPool:
            mts = "n/a (Mitsuba's llvm_ad_rgb variant aborted the process)"
        except Exception as err:                          # noqa: BLE001 - report, do not fail
            mts = f"n/a ({type(err).__name__}: {str(err).splitlines()[0][:80]})"
    print(f"threads: {threads_label(args.threads)}\n")
    print(markdown_table(["scene", "parameter", "pixels", "spp = sppe = sppse", "render s",
                          "gradient s, boundary=False", "gradient s, boundary=True",
                          "boundary part s", "boundary / render", "boundary=True gradient / render"], rows))
    print(f"\nMitsuba 3 prb_projective, S3, ∂I/∂x of the occluder, {args.spp} spp: {mts}\n")

    vrows = []
    for sppe, sppse in ((4, 4), (16, 16), (64, 64), (16, 64), (64, 16)):
        print(f"variance: sppe {sppe} sppse {sppse}", file=sys.stderr)
        v = isolated(variance, sppe, sppse, args.seeds)
        vrows.append([str(sppe), str(sppse), f"{v['s']:.2f}", f"{v['sd_sum']:.2f}", f"{v['px']:.2f}",
                      f"{100 * v['rel']:.1f}%"])
    print(f"S3, ∂I/∂x of the occluder (Mitsuba FD image sum 20.13 ± 0.39), {args.seeds} seeds:\n")
    print(markdown_table(["sppe", "sppse", "s / evaluation", "sd of image sum",
                          "√Σ pixel variance", "rel. L2 of the mean vs FD"], vrows))


if __name__ == "__main__":
    main()
