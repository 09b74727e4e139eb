"""Render speed and memory of warp-rte on the reference scenes, beside Mitsuba 3's.

    python benchmarks/render.py [FOLDER] [--spp 64] [--repeat 3] [--threads T] [--against REV]

Scenes: every `*.xml` in FOLDER (default `tests/data/refs`), then the bundled
`examples/scenes/fog_spot.xml`. Each is rendered at its
own resolution with `--spp` samples per pixel and seed 0: one warm-up render (it includes
kernel compilation), then the best of `--repeat` timed renders.

Prints a Markdown table (paste it into the README), with a progress line per scene on
stderr. Columns: pixels; spp; the warm-up time; the best time; Msamples/s = pixels * spp /
best / 1e6; the peak resident memory of the process that rendered it (each scene runs in a
fresh process, so the number is that scene's own); and, where mitsuba is importable,
Mitsuba's best time on the same XML (its own integrator, same spp and resolution, warm-up
first) and the ratio ours / Mitsuba, "n/a" otherwise. Mitsuba runs `llvm_ad_rgb`, the
variant its users run (`pip install -e '.[bench]'`; it needs LLVM 19: `apt-get install
libllvm19` and DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1). `--threads`
applies to both. `--against REV` also times warp-rte at commit REV in the same run
(`common.baseline_package`) and gives its time and the speed-up REV / this checkout.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from common import (baseline_package, commit_label, have_mitsuba, isolated, markdown_table, peak_rss_mib,
                    scene_files, threads_label)

MITSUBA_VARIANT = "llvm_ad_rgb"     # the variant Mitsuba's users run; scalar_rgb is no baseline


def bench_ours(xml: str, spp: int, repeat: int, threads: int | None) -> dict:
    """Warm-up and best render time of warp-rte on one scene, in this process."""
    import warp_rte as wr

    scene = wr.load_file(xml)
    t0 = time.perf_counter()
    img = wr.render(scene, spp=spp, seed=0, threads=threads)
    warmup = time.perf_counter() - t0
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        wr.render(scene, spp=spp, seed=0, threads=threads)
        times.append(time.perf_counter() - t0)
    return {"pixels": img.shape[0] * img.shape[1], "warmup": warmup, "best": min(times),
            "rss": peak_rss_mib()}


def bench_mitsuba(xml: str, spp: int, repeat: int, threads: int | None, variant: str) -> float:
    """Best render time of Mitsuba on one scene (after a warm-up render), in this process."""
    import drjit as dr
    import mitsuba as mi
    import numpy as np

    mi.set_variant(variant)
    if threads is not None:
        dr.set_thread_count(threads)
    scene = mi.load_file(xml)
    np.asarray(mi.render(scene, spp=spp, seed=0))          # warm-up; asarray forces evaluation
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        np.asarray(mi.render(scene, spp=spp, seed=0))
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    p = argparse.ArgumentParser(description="Render timings of warp-rte (and Mitsuba 3) as a Markdown table.")
    p.add_argument("folder", type=Path, nargs="?", default=None, help="folder of scene XML files")
    p.add_argument("--spp", type=int, default=64, help="samples per pixel (default 64)")
    p.add_argument("--repeat", type=int, default=3, help="timed renders per scene, the best counts (default 3)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: each renderer's own)")
    p.add_argument("--against", metavar="REV", default=None,
                   help="also time warp-rte at this git commit, in the same run")
    args = p.parse_args()

    use_mitsuba = have_mitsuba()
    old_pkg = baseline_package(args.against) if args.against else None
    rows = []
    for xml in scene_files(args.folder):
        print(f"{xml.name}: warp-rte ...", file=sys.stderr, flush=True)
        ours = isolated(bench_ours, str(xml), args.spp, args.repeat, args.threads)
        mitsuba, ratio = "n/a", "n/a"
        if use_mitsuba:
            print(f"{xml.name}: mitsuba {MITSUBA_VARIANT} ...", file=sys.stderr, flush=True)
            try:
                mi_best = isolated(bench_mitsuba, str(xml), args.spp, args.repeat, args.threads, MITSUBA_VARIANT)
            except BrokenProcessPool:
                print(f"mitsuba {MITSUBA_VARIANT} crashed (Dr.Jit's LLVM backend needs LLVM 19; see "
                      "DRJIT_LIBLLVM_PATH); no Mitsuba column from now on", file=sys.stderr)
                use_mitsuba = False
            else:
                mitsuba, ratio = f"{mi_best:.3f}", f"{ours['best'] / mi_best:.2f}"
        msps = ours["pixels"] * args.spp / ours["best"] / 1e6
        row = [xml.stem, str(ours["pixels"]), str(args.spp), f"{ours['warmup']:.2f}",
               f"{ours['best']:.3f}", f"{msps:.2f}", f"{ours['rss']:.0f}", mitsuba, ratio]
        if old_pkg is not None:
            print(f"{xml.name}: warp-rte at {args.against} ...", file=sys.stderr, flush=True)
            old = isolated(bench_ours, str(xml), args.spp, args.repeat, args.threads, package=old_pkg)
            row += [f"{old['best']:.3f}", f"{old['best'] / ours['best']:.2f}"]
        rows.append(row)

    print(f"commit {commit_label()}, spp {args.spp}, best of {args.repeat} after a warm-up, threads: "
          f"{threads_label(args.threads)}, Mitsuba: {MITSUBA_VARIANT}; load average at the end: "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}\n")
    header = ["scene", "pixels", "spp", "warm-up s", f"best s (of {args.repeat})", "Msamples/s",
              "peak RSS MiB", "Mitsuba s", "ours/Mitsuba"]
    if old_pkg is not None:
        header += [f"{commit_label(args.against)} s", f"speed-up vs {commit_label(args.against)}"]
    print(markdown_table(header, rows))

if __name__ == "__main__":
    main()
