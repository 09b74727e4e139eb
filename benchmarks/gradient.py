"""Gradient speed and memory of warp-rte on the reference scenes, beside Mitsuba 3's `prbvolpath`.

    python benchmarks/gradient.py [FOLDER] [--spp 64] [--repeat 3] [--threads T] [--against REV]

Scenes: every `*.xml` in FOLDER (default `tests/data/refs`), then the bundled
`examples/scenes/fog_spot.xml`, each at its own
resolution with `--spp` samples per pixel and seed 0.

Per scene, in a fresh process (so the peak memory is that scene's own): warm-up renders (the
first on one thread) and one warm-up gradient at 1 spp (they compile and load the kernels,
which do not depend on spp),
then the best of `--repeat` timed `wr.render` and the best of `--repeat` timed `wr.gradient`
with `boundary=False` of the representative parameter set: every medium, BSDF and emitter
parameter of the scene except poses (`translate`, `rotate`, `vertex_positions`, `fov`).
The loss is the sum of the image (adjoint 1 per pixel and channel; for a `luminance` film,
the luminance weights per channel, so that it is the sum of the luminance Mitsuba renders).

Prints a Markdown table (paste it into the README), with a progress line per scene on
stderr. Columns: pixels; spp; the number of parameters (scalars in brackets); the render's
and the gradient's best seconds, their sum, and the sum over the render; Msamples/s of the
render and of the gradient (pixels * spp / seconds / 1e6); the peak resident memory of the
process; and, where mitsuba is importable and its `llvm_ad_rgb` variant works, Mitsuba's
forward + backward time with `prbvolpath` (same max_depth / rr_depth / hide_emitters as the
XML's integrator, same spp, seed 0, best of `--repeat` after a warm-up at the same spp) on the
same XML, with the same parameters made differentiable (those Mitsuba exposes as
differentiable: it has none for `scale`, and may merge equal BSDFs), and the ratio
ours (render + gradient) / Mitsuba (forward + backward); "n/a" otherwise. `--threads`
applies to both. Each gradient, ours and Mitsuba's, is printed on stderr for a glance.

Wall times suffer when other processes share the cores, so each time cell also gives, in
brackets, the process CPU seconds (all threads; the least over the repeats): the work done,
which competition for the cores barely changes. "gradient CPU/wall" is the best CPU time over
wall time of our gradient (the number of cores it kept busy; the thread count on an idle
machine). Dr.Jit's worker threads may spin while they wait, which counts as Mitsuba's CPU.

`--against REV` also times warp-rte at commit REV in the same run (`common.baseline_package`)
and gives its gradient time and the speed-up REV / this checkout, of the gradient alone.
Mitsuba's `llvm_ad_rgb` needs LLVM 19 (`apt-get install libllvm19`; common.py points
DRJIT_LIBLLVM_PATH at it).
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import time
import xml.etree.ElementTree as ET
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from common import (baseline_package, commit_label, have_mitsuba, isolated, markdown_table, param_entry,
                    peak_rss_mib, quiet_warp, representative_params, scene_files, threads_label)

LUMINANCE = (0.212671, 0.715160, 0.072169)   # Mitsuba's linear-sRGB luminance weights
MITSUBA_VARIANT = "llvm_ad_rgb"              # an AD variant is needed; scalar_rgb has no AD


def is_luminance_film(xml: str) -> bool:
    el = ET.parse(xml).getroot().find("./sensor/film/string[@name='pixel_format']")
    return el is not None and el.get("value") == "luminance"


def mitsuba_prefixes(scene, name: str) -> list[str]:
    """The key prefixes `mi.traverse` may give the object that owns parameter `name`.

    Mitsuba names an object nested in a shape after the shape ("box.interior_medium",
    "floor.bsdf", "light.emitter") and a top-level one after its id.
    """
    kind, obj, _ = param_entry(scene, name)
    owner = name.rsplit(".", 1)[0]
    out = [owner]
    for sh in scene.shapes:
        if kind == "medium":
            out += [f"{sh.id}.interior_medium"] if sh.interior is not None and sh.interior.id == owner else []
            out += [f"{sh.id}.exterior_medium"] if sh.exterior is not None and sh.exterior.id == owner else []
        elif kind == "bsdf" and sh.bsdf is not None and sh.bsdf.id == owner:
            out.append(f"{sh.id}.bsdf")
        elif kind == "emitter" and sh.emitter is not None and sh.emitter.id == owner:
            out.append(f"{sh.id}.emitter")
    return out


def bench_ours(xml: str, spp: int, repeat: int, threads: int | None) -> dict:
    """Best render and best gradient time of warp-rte on one scene, in this process."""
    import numpy as np
    import warp_rte as wr

    quiet_warp()
    scene = wr.load_file(xml)
    names = representative_params(scene)
    # Warm-up. The first launch of a Warp module loads it; launched first from several worker
    # threads at once, it is loaded twice and one copy is unloaded under a running launch
    # (a segfault, often, in a first wr.gradient). One thread loads it here.
    img = wr.render(scene, spp=1, seed=0, threads=1)
    wr.render(scene, spp=1, seed=0, threads=threads)
    weights = LUMINANCE if is_luminance_film(xml) else (1.0, 1.0, 1.0)
    adjoint = np.broadcast_to(np.asarray(weights, np.float32), img.shape).copy()
    wr.gradient(scene, adjoint, names, spp=1, seed=0, boundary=False, threads=threads)

    render_times, render_cpu, grad_times, grad_cpu = [], [], [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        wr.render(scene, spp=spp, seed=0, threads=threads)
        render_times.append(time.perf_counter() - t0)
        render_cpu.append(time.process_time() - c0)
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        grads = wr.gradient(scene, adjoint, names, spp=spp, seed=0, boundary=False, threads=threads)
        grad_times.append(time.perf_counter() - t0)
        grad_cpu.append(time.process_time() - c0)
    integ = scene.integrator
    return {"pixels": img.shape[0] * img.shape[1], "render": min(render_times),
            "gradient": min(grad_times), "cpu": min(render_cpu) + min(grad_cpu),
            "cpu_per_wall": max(c / t for c, t in zip(grad_cpu, grad_times)), "rss": peak_rss_mib(),
            "names": names, "scalars": sum(int(np.size(scene.params[n])) for n in names),
            "grads": {n: np.asarray(g).tolist() for n, g in grads.items()},
            "prefixes": {n: mitsuba_prefixes(scene, n) for n in names},
            "integrator": {"max_depth": int(integ.max_depth), "rr_depth": int(integ.rr_depth),
                           "hide_emitters": bool(integ.hide_emitters)}}


def bench_mitsuba(xml: str, spp: int, repeat: int, threads: int | None,
                  prefixes: dict[str, list[str]], integrator: dict) -> dict:
    """Best forward + backward time of Mitsuba's prbvolpath on one scene, in this process."""
    import drjit as dr
    import mitsuba as mi
    import numpy as np

    mi.set_variant(MITSUBA_VARIANT)
    if threads is not None:
        dr.set_thread_count(threads)
    scene = mi.load_file(xml)
    integ = mi.load_dict({"type": "prbvolpath", **integrator})
    params = mi.traverse(scene)
    keys: dict[str, str] = {}                 # our name -> Mitsuba key
    for name, owners in prefixes.items():
        field = name.rsplit(".", 1)[1]
        field = "phase_function.g" if field == "g" else field
        for owner in owners:
            pat = re.compile(re.escape(f"{owner}.{field}") + r"(\.value)*$")
            hit = [k for k in params.keys() if pat.match(k)
                   and not params.flags(k) & int(mi.ParamFlags.NonDifferentiable)]
            if hit:
                keys[name] = hit[0]
                break
    mkeys = sorted(set(keys.values()))
    for k in mkeys:
        dr.enable_grad(params[k])
    params.update()

    def forward_backward() -> dict:
        img = mi.render(scene, params, integrator=integ, spp=spp, seed=0)
        dr.backward(img)                      # loss = sum of the image: adjoint 1
        grads = {k: np.asarray(dr.grad(params[k])).ravel().tolist() for k in mkeys}
        for k in mkeys:
            dr.clear_grad(params[k])
        return grads

    forward_backward()                        # warm-up (JIT compilation) at the same spp
    times, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        grads = forward_backward()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return {"best": min(times), "cpu": min(cpu), "keys": keys, "grads": grads}


def _fmt_grad(g) -> str:
    import numpy as np
    a = np.atleast_1d(np.asarray(g, dtype=float)).ravel()
    return "[" + ", ".join(f"{x:.4g}" for x in a) + "]"


def main() -> None:
    p = argparse.ArgumentParser(description="Gradient timings of warp-rte (and Mitsuba 3's prbvolpath) as a Markdown table.")
    p.add_argument("folder", type=Path, nargs="?", default=None, help="folder of scene XML files")
    p.add_argument("--spp", type=int, default=64, help="samples per pixel (default 64)")
    p.add_argument("--repeat", type=int, default=3, help="timed runs per scene, the best counts (default 3)")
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
        for n in ours["names"]:
            print(f"  ours    {n} = {_fmt_grad(ours['grads'][n])}", file=sys.stderr)
        mitsuba, ratio, n_mi = "n/a", "n/a", None
        if use_mitsuba:
            print(f"{xml.name}: mitsuba {MITSUBA_VARIANT} prbvolpath ...", file=sys.stderr, flush=True)
            try:
                mi_res = isolated(bench_mitsuba, str(xml), args.spp, args.repeat, args.threads,
                                  ours["prefixes"], ours["integrator"])
            except BrokenProcessPool:
                print(f"mitsuba {MITSUBA_VARIANT} crashed (Dr.Jit's LLVM backend needs an LLVM it can "
                      "use; see DRJIT_LIBLLVM_PATH); no Mitsuba column from now on", file=sys.stderr)
                use_mitsuba = False
            else:
                for n, k in mi_res["keys"].items():
                    print(f"  mitsuba {k} = {_fmt_grad(mi_res['grads'][k])}", file=sys.stderr)
                n_mi = len(set(mi_res["keys"].values()))
                total = ours["render"] + ours["gradient"]
                mitsuba = f"{mi_res['best']:.3f} ({mi_res['cpu']:.2f})"
                ratio = f"{total / mi_res['best']:.2f} ({ours['cpu'] / mi_res['cpu']:.2f})"
        total = ours["render"] + ours["gradient"]
        samples = ours["pixels"] * args.spp / 1e6
        n_params = f"{len(ours['names'])} ({ours['scalars']})"
        if n_mi is not None:
            n_params += f"; Mitsuba {n_mi}"
        row = [xml.stem, str(ours["pixels"]), str(args.spp), n_params,
               f"{ours['render']:.3f}", f"{ours['gradient']:.3f}", f"{total:.3f} ({ours['cpu']:.2f})",
               f"{total / ours['render']:.1f}",
               f"{samples / ours['render']:.2f} / {samples / ours['gradient']:.3f}",
               f"{ours['cpu_per_wall']:.2f}", f"{ours['rss']:.0f}", mitsuba, ratio]
        if old_pkg is not None:
            print(f"{xml.name}: warp-rte at {args.against} ...", file=sys.stderr, flush=True)
            old = isolated(bench_ours, str(xml), args.spp, args.repeat, args.threads, package=old_pkg)
            row += [f"{old['gradient']:.3f}", f"{old['gradient'] / ours['gradient']:.2f}"]
        rows.append(row)

    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"commit {commit_label()}, spp {args.spp}, best of {args.repeat} after a warm-up, threads: {threads_label(args.threads)}, "
          f"boundary=False, Mitsuba: {MITSUBA_VARIANT} prbvolpath; load average at the end: {load}\n")
    header = ["scene", "pixels", "spp", "params (scalars)", "render s", "gradient s",
              "render+gradient s (CPU s)", "(render+gradient)/render", "Msamples/s render / gradient",
              "gradient CPU/wall", "peak RSS MiB", "Mitsuba fwd+bwd s (CPU s)", "ours/Mitsuba wall (CPU)"]
    if old_pkg is not None:
        header += [f"gradient s at {commit_label(args.against)}", f"gradient speed-up vs {commit_label(args.against)}"]
    print(markdown_table(header, rows))


if __name__ == "__main__":
    main()
