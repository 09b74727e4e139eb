"""Time an iteration of each DTRT example at the authors' work per pixel, and print the table.

The authors' scripts fit one 256x256 view. Per iteration DTRT takes, per pixel, `spp`
interior paths with `sppse` edge samples at every path vertex, plus `sppe` camera-edge
samples for the whole film. The same work in warp-rte's terms (`--paper` of each example):
spp paths per pixel, sppse = spp x sppse edge-sampling paths per pixel (one edge sample a
vertex), sppe = ceil(sppe / 65536) camera-edge samples per pixel, and max_depth =
max_bounces + 1. Every term of that work is per pixel, so a film of --res x --res pixels
does (--res / 256)^2 of it; the table gives what was measured and that scaled to 256x256.

    python examples/paper/paper_work.py --dtrt ~/dtrt --res 16 --iters 3

With --kept, sppse is instead the number of DTRT's edge samples that survive its tests
before it traces anything: ceil(spp x sppse x P), P measured on the scene by
dtrt_edge_samples.py (DTRT draws edges without looking at the vertex and drops about
98.5 % of glass_1's, all of shadow_1's and shadow_2's), but at least spp, because DTRT's
interior paths also carry the moving ends of line integrals (term (C)), which warp-rte
computes on its edge-sampling paths.

Each example's first iteration (Warp compiles its kernels there) is left out of the mean.
CPU seconds are the process's (both cores: core-seconds).
"""
from __future__ import annotations

import argparse
import importlib
import math
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from dtrt_edge_samples import kept_fraction  # noqa: E402
from dtrt_problem import Example, command_line, find_dtrt  # noqa: E402

NAMES = ["glass_1", "multilayer", "shadow_1", "camera_pose", "shadow_2"]
# the paper's results table, core-minutes per iteration, for the example each script makes
PAPER = {"glass_1": ("Apple in a Box", "12.2"), "multilayer": ("(not in the table)", "–"),
         "shadow_1": ("(not in the table)", "–"), "camera_pose": ("camera pose", "9.3"),
         "shadow_2": ("NLOS", "7.6–9")}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dtrt", type=Path, default=None, help="checkout of uci-rendering/dtrt (default $DTRT_EXAMPLES)")
    p.add_argument("--res", type=int, default=16, help="film width measured (default 16; 256 is the paper's)")
    p.add_argument("--iters", type=int, default=3)
    p.add_argument("--only", nargs="*", default=NAMES)
    p.add_argument("--kept", action="store_true",
                   help="sppse = DTRT's edge samples that pass its tests, at least spp (see above)")
    p.add_argument("--out", type=Path, default=Path("out") / "paper" / "paper_work")
    a = p.parse_args(argv)
    d = find_dtrt(a.dtrt)
    rows = []
    for name in a.only:
        s = importlib.import_module(name).SETTINGS
        flags = ["--paper", "--res", str(a.res)]
        kept = ""
        if a.kept:
            P = kept_fraction(s, d)
            flags += ["--sppse", str(max(s.spp, math.ceil(s.spp * s.sppse * P)))]
            kept = f", P = {P:.4f}: {s.spp * s.sppse * P:.0f} kept"
        f = command_line(s, importlib.import_module(name).__doc__, flags)
        load0 = os.getloadavg()[0]
        ex = Example(s, d, f.res, f.spp, f.sppe, f.sppse, a.out / name, target_spp=f.target_spp)
        print(f"{name}: target and start rendered, load {os.getloadavg()[0]:.2f}", file=sys.stderr, flush=True)
        for _ in range(a.iters):
            r = ex.step()
            print(f"{name}: iteration {r['iteration']}: {r['seconds']:.1f} s, {r['cpu_seconds']:.1f} cpu-s, "
                  f"load {os.getloadavg()[0]:.2f}", file=sys.stderr, flush=True)
        h = ex.history[1:] if len(ex.history) > 1 else ex.history
        cpu = float(np.mean([r["cpu_seconds"] for r in h]))
        wall = float(np.mean([r["seconds"] for r in h]))
        scale = 65536 / ex.pixels
        load1 = os.getloadavg()[0]
        paper_name, paper_min = PAPER[name]
        rows.append(f"| {name} | {ex.pixels} | {f.spp} / {f.sppe} / {f.sppse} | {ex.scene.integrator.max_depth} "
                    f"| {wall:.2f} | {cpu:.1f} | {cpu * scale / 60:.1f} | 65536, {s.spp} / {s.sppe} film / "
                    f"{s.sppse} a vertex{kept}, {s.max_bounces} bounces | {paper_name} | {paper_min} "
                    f"| {load0:.2f}–{load1:.2f} |")
        print(rows[-1], flush=True)
    print("\n| example | pixels measured | spp / sppe / sppse per pixel | max_depth | wall s / it. | core-s / it. "
          "| core-min / it. at 65536 px | DTRT's work per it. | paper's example | paper core-min / it. | load (1 min) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
