"""Efficiency, 1 / (variance × time), of free-flight and equiangular sampling in media, beside
Mitsuba 3's `volpath` and `prbvolpath` (which sample free flight only).

    python benchmarks/efficiency.py [--res 64] [--spp 16] [--runs 32] [--threads T]

Scenes: examples/scenes/fog_spot.xml (a spot light outside a fog box) and fog_lamp.xml (a
spot light and a point light inside a thin fog). For each, warp-rte with `equiangular`
off and on, and Mitsuba (`llvm_ad_rgb`, where importable), each in a fresh process:
- render: `--runs` renders with seeds 0, 1, ... at `--spp`; the variance is each pixel's
  variance over the runs (RGB), averaged over the pixels (and its median, which a few
  fireflies do not move); seconds is the mean time of one render after a warm-up;
- gradient: d(Σ I)/dσt of the fog over the same seeds (interior term, boundary=False;
  Mitsuba: prbvolpath, forward + backward); the variance is summed over σt's channels.
Efficiency = 1 / (mean variance × seconds); the last column is its ratio to Mitsuba's.

A point light inside a medium makes free flight's next-event estimate ∝ 1/r² near the
light, whose variance is infinite (∫ r⁻⁴ dV diverges at the light): there the estimated
variance of free flight grows with the number of runs, and its efficiency is an upper bound.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures.process import BrokenProcessPool

from common import REPO, commit_label, have_mitsuba, isolated, markdown_table, peak_rss_mib, quiet_warp, threads_label
from gradient import mitsuba_prefixes

MITSUBA_VARIANT = "llvm_ad_rgb"
SCENES = ("fog_spot", "fog_lamp")
MEDIUM = "fog"                       # the fog's id in both scenes: d/dσt is taken of fog.sigma_t


def variance_stats(samples) -> tuple[float, float]:
    """(mean, median) over pixels of the per-pixel variance over runs: samples (runs, H, W, 3)."""
    import numpy as np

    v = np.asarray(samples, np.float64).var(axis=0, ddof=1)
    return float(v.mean()), float(np.median(v.mean(axis=-1)))


def run_ours(xml: str, res: int, spp: int, runs: int, threads: int | None, equiangular: bool) -> dict:
    import numpy as np
    import warp_rte as wr

    quiet_warp()
    scene = wr.load_file(xml, res=str(res))
    scene.integrator.equiangular = equiangular
    adj = np.ones((res, res, 3), np.float32)
    wr.render(scene, spp=1, seed=0, threads=1)            # warm-up: loads the modules on one thread
    wr.gradient(scene, adj, [f"{MEDIUM}.sigma_t"], spp=1, seed=0, boundary=False, threads=threads)
    imgs, grads = [], []
    t0 = time.perf_counter()
    for s in range(runs):
        imgs.append(wr.render(scene, spp=spp, seed=s, threads=threads))
    t_render = (time.perf_counter() - t0) / runs
    t0 = time.perf_counter()
    for s in range(runs):
        g = wr.gradient(scene, adj, [f"{MEDIUM}.sigma_t"], spp=spp, seed=s, boundary=False, threads=threads)
        grads.append(np.asarray(g[f"{MEDIUM}.sigma_t"], np.float64))
    t_grad = (time.perf_counter() - t0) / runs
    mean_v, median_v = variance_stats(imgs)
    return {"render": t_render, "var": mean_v, "median": median_v, "gradient": t_grad,
            "gvar": float(np.asarray(grads).var(axis=0, ddof=1).sum()), "g": np.asarray(grads).mean(axis=0).tolist(),
            "prefixes": mitsuba_prefixes(scene, f"{MEDIUM}.sigma_t"), "rss": peak_rss_mib(),
            "max_depth": int(scene.integrator.max_depth), "rr_depth": int(scene.integrator.rr_depth)}


def run_mitsuba(xml: str, res: int, spp: int, runs: int, threads: int | None, prefixes: list[str],
                integrator: dict) -> dict:
    import drjit as dr
    import mitsuba as mi
    import numpy as np

    mi.set_variant(MITSUBA_VARIANT)
    if threads is not None:
        dr.set_thread_count(threads)
    scene = mi.load_file(xml, res=res)
    np.asarray(mi.render(scene, spp=spp, seed=0))          # warm-up (JIT)
    imgs = []
    t0 = time.perf_counter()
    for s in range(runs):
        imgs.append(np.asarray(mi.render(scene, spp=spp, seed=s)))
    t_render = (time.perf_counter() - t0) / runs
    mean_v, median_v = variance_stats(imgs)

    integ = mi.load_dict({"type": "prbvolpath", **integrator})
    params = mi.traverse(scene)
    key = next(k for k in params.keys() for o in prefixes if k.startswith(f"{o}.sigma_t")
               and not params.flags(k) & int(mi.ParamFlags.NonDifferentiable))
    dr.enable_grad(params[key])
    params.update()

    def grad(seed: int):
        dr.backward(mi.render(scene, params, integrator=integ, spp=spp, seed=seed))
        g = np.asarray(dr.grad(params[key]), np.float64).ravel()
        dr.clear_grad(params[key])
        return np.broadcast_to(g, (3,)) if g.size == 1 else g

    grad(0)                                                  # warm-up
    t0 = time.perf_counter()
    grads = [grad(s) for s in range(runs)]
    t_grad = (time.perf_counter() - t0) / runs
    return {"render": t_render, "var": mean_v, "median": median_v, "gradient": t_grad,
            "gvar": float(np.asarray(grads).var(axis=0, ddof=1).sum()), "g": np.asarray(grads).mean(axis=0).tolist(),
            "rss": peak_rss_mib()}


def main() -> None:
    p = argparse.ArgumentParser(description="Efficiency of free-flight and equiangular sampling, beside Mitsuba 3.")
    p.add_argument("--res", type=int, default=64, help="film width and height (default 64)")
    p.add_argument("--spp", type=int, default=16, help="samples per pixel of one run (default 16)")
    p.add_argument("--runs", type=int, default=32, help="independent runs the variance is taken over (default 32)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: each renderer's own)")
    args = p.parse_args()
    if args.runs < 2:
        sys.exit("--runs must be at least 2 (a variance needs two runs)")

    use_mitsuba = have_mitsuba()
    render_rows, grad_rows = [], []
    for name in SCENES:
        xml = str(REPO / "examples" / "scenes" / f"{name}.xml")
        res = {}
        for label, eq in (("warp-rte free flight", False), ("warp-rte equiangular", True)):
            print(f"{name}: {label} ...", file=sys.stderr, flush=True)
            res[label] = isolated(run_ours, xml, args.res, args.spp, args.runs, args.threads, eq)
        ours = res["warp-rte free flight"]
        if use_mitsuba:
            print(f"{name}: mitsuba {MITSUBA_VARIANT} ...", file=sys.stderr, flush=True)
            try:
                res[f"Mitsuba {MITSUBA_VARIANT}"] = isolated(
                    run_mitsuba, xml, args.res, args.spp, args.runs, args.threads, ours["prefixes"],
                    {"max_depth": ours["max_depth"], "rr_depth": ours["rr_depth"]})
            except BrokenProcessPool:
                print("mitsuba crashed (Dr.Jit's LLVM backend needs LLVM 19; see DRJIT_LIBLLVM_PATH)",
                      file=sys.stderr)
                use_mitsuba = False
        mi_key = f"Mitsuba {MITSUBA_VARIANT}"
        for label, r in res.items():
            eff = 1.0 / (r["var"] * r["render"])
            geff = 1.0 / (r["gvar"] * r["gradient"])
            ratio = gratio = "n/a"
            if mi_key in res:
                ratio = f"{eff * res[mi_key]['var'] * res[mi_key]['render']:.2f}"
                gratio = f"{geff * res[mi_key]['gvar'] * res[mi_key]['gradient']:.2f}"
            msps = args.res * args.res * args.spp / r["render"] / 1e6
            render_rows.append([name, label, f"{args.res}x{args.res}", str(args.spp), f"{r['render']:.3f}",
                                f"{msps:.2f}", f"{r['rss']:.0f}", f"{r['var']:.3e}", f"{r['median']:.3e}",
                                f"{eff:.3g}", ratio])
            grad_rows.append([name, label, f"{args.res}x{args.res}", str(args.spp), f"{r['gradient']:.3f}",
                              ", ".join(f"{x:.4g}" for x in r["g"]), f"{r['gvar']:.3e}", f"{geff:.3g}", gratio])

    print(f"commit {commit_label()}, {args.runs} runs a row (seeds 0..{args.runs - 1}), threads: "
          f"{threads_label(args.threads)}; load average at the end: "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}\n")
    print("Render\n")
    print(markdown_table(["scene", "renderer", "pixels", "spp", "s a render", "Msamples/s", "peak RSS MiB",
                          "mean pixel variance", "median pixel variance", "efficiency", "vs Mitsuba"], render_rows))
    print(f"\nGradient d(Σ I)/d {MEDIUM}.sigma_t (interior term)\n")
    print(markdown_table(["scene", "renderer", "pixels", "spp", "s a gradient", "mean gradient (RGB)",
                          "variance (summed)", "efficiency", "vs Mitsuba"], grad_rows))


if __name__ == "__main__":
    main()
