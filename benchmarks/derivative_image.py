"""Derivative-image cost of warp-rte, in renders of the same scene at the same spp.

    python benchmarks/derivative_image.py [FOLDER] [--spp 16] [--repeat 2] [--threads T] [--against REV]
                                          [--param FIELD]

Scenes: every `*.xml` in FOLDER (default `tests/data/refs`), then the bundled
`examples/scenes/fog_spot.xml`, each at its own resolution with seed 0 and
`boundary=False`. The parameter is the scene's first medium σt (RGB direction (1, 1, 1)),
else its first BSDF reflectance: a parameter of term (A) alone, so the number is the
interior estimator's (the boundary terms run in forward mode, once, either way). Both are
RGB coefficients, which take one adjoint chain for the three channels
(`warp_rte.derivative_images.channel_separable`); `--param scale` (or `g`, ...) times the
first parameter of that field instead, a scalar taking three chains. Scenes without it
are skipped.

Per scene, in a fresh process: a warm-up render and derivative image at 1 spp (they compile
and load the kernels), then the best of `--repeat` timed `wr.render` and the best of
`--repeat` timed `wr.derivative_image`. Prints a Markdown table: pixels; spp; the render's
and the derivative image's best seconds with, in brackets, the process CPU seconds (the
work done, which other load on the cores barely changes); the derivative image in renders
(wall and CPU); its peak resident memory. `--against REV` also times warp-rte at commit
REV in the same run (`common.baseline_package`): its derivative image's seconds and the
speed-up REV / this checkout. No other renderer has a forward-mode derivative image to
compare with (Mitsuba's prbvolpath is reverse mode).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from common import (baseline_package, commit_label, isolated, markdown_table, peak_rss_mib, quiet_warp,
                    scene_files, threads_label)


def pick_param(scene, field: str | None) -> str | None:
    """The first parameter named <id>.<field>; by default the first medium's sigma_t, else the
    first BSDF's reflectance. None where the scene has none."""
    names = list(scene.params)
    for suffix in ((f".{field}",) if field else (".sigma_t", ".reflectance")):
        for n in names:
            if n.endswith(suffix):
                return n
    return None


def bench(xml: str, spp: int, repeat: int, threads: int | None, field: str | None) -> dict | None:
    """Best render and best derivative-image time (wall, CPU) on one scene, in this process
    (None: the scene has no such parameter)."""
    import numpy as np
    import warp_rte as wr

    quiet_warp()
    scene = wr.load_file(xml)
    name = pick_param(scene, field)
    if name is None:
        return None
    direction = np.ones(np.shape(scene.params[name]))
    img = wr.render(scene, spp=1, seed=0, threads=1)          # one thread loads the modules
    wr.derivative_image(scene, name, direction=direction, spp=1, boundary=False, threads=threads)

    def best(fn) -> tuple[float, float]:
        wall, cpu = [], []
        for _ in range(repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        return min(wall), min(cpu)

    render = best(lambda: wr.render(scene, spp=spp, seed=0, threads=threads))
    dimg = best(lambda: wr.derivative_image(scene, name, direction=direction, spp=spp, seed=0,
                                            boundary=False, threads=threads))
    return {"pixels": img.shape[0] * img.shape[1], "name": name, "render": render, "dimg": dimg,
            "rss": peak_rss_mib()}


def main() -> None:
    p = argparse.ArgumentParser(description="Derivative-image cost of warp-rte in renders, as a Markdown table.")
    p.add_argument("folder", type=Path, nargs="?", default=None, help="folder of scene XML files")
    p.add_argument("--spp", type=int, default=16, help="samples per pixel (default 16)")
    p.add_argument("--repeat", type=int, default=2, help="timed runs, the best counts (default 2)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: all cores)")
    p.add_argument("--against", metavar="REV", default=None,
                   help="also time warp-rte at this git commit, in the same run")
    p.add_argument("--param", metavar="FIELD", default=None,
                   help="time the first parameter <id>.FIELD (default: sigma_t, else reflectance)")
    args = p.parse_args()

    old_pkg = baseline_package(args.against) if args.against else None
    rows = []
    for xml in scene_files(args.folder):
        print(f"{xml.name}: warp-rte ...", file=sys.stderr, flush=True)
        r = isolated(bench, str(xml), args.spp, args.repeat, args.threads, args.param)
        if r is None:
            print(f"{xml.name}: no parameter <id>.{args.param}, skipped", file=sys.stderr)
            continue
        (rw, rc), (dw, dc) = r["render"], r["dimg"]
        row = [xml.stem, r["name"], str(r["pixels"]), str(args.spp), f"{rw:.3f} ({rc:.2f})",
               f"{dw:.3f} ({dc:.2f})", f"{dw / rw:.1f} ({dc / rc:.1f})", f"{r['rss']:.0f}"]
        if old_pkg is not None:
            print(f"{xml.name}: warp-rte at {args.against} ...", file=sys.stderr, flush=True)
            old = isolated(bench, str(xml), args.spp, args.repeat, args.threads, args.param, package=old_pkg)
            (ow, oc) = old["dimg"]
            row += [f"{ow:.3f} ({oc:.2f})", f"{ow / dw:.2f} ({oc / dc:.2f})"]
        rows.append(row)

    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"commit {commit_label()}, best of {args.repeat} after a warm-up, threads: {threads_label(args.threads)}, "
          f"boundary=False; load average at the end: {load}\n")
    header = ["scene", "parameter", "pixels", "spp", "render s (CPU s)", "derivative image s (CPU s)",
              "derivative image in renders (CPU)", "peak RSS MiB"]
    if old_pkg is not None:
        label = commit_label(args.against)
        header += [f"derivative image s at {label} (CPU s)", f"speed-up vs {label} (CPU)"]
    print(markdown_table(header, rows))


if __name__ == "__main__":
    main()
