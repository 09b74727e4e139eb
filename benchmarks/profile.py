"""Where a render and a gradient spend their time, per sample, on one CPU thread.

    python benchmarks/profile.py [SCENE.xml ...] [--spp 64] [--repeat 3]

Default scenes: S1, S3 (tests/data/refs) and the bundled fog_spot. Each part is timed on
one thread (one Warp CPU launch is one thread), best of `--repeat`, and given in ns per
sample and as a share of the full render:

- camera rays: `camera_sample` alone (random state, pixel jitter, the camera ray);
- + first BVH query: the camera ray and `find_face` (one `wp.mesh_query_ray`, or more
  where a ray starts on a face it must skip);
- + hit recomputation: and the distance, barycentrics and normal recomputed from the
  vertex array (`ray_triangle`, `shading_normal`), as the differentiable kernels do;
- + first free flight: instead, one `walk` along the camera ray (null interfaces,
  free-flight sampling, the BVH queries it makes);
- + first NEE: and, at the event the walk reached, a light sample and its shadow ray
  (`sample_emitter`, `transmittance`);
- render kernel: the whole path (all bounces, NEE, BSDF and phase sampling and
  evaluation); what it costs beyond the first free flight and NEE is the deeper bounces
  and the BSDF and phase work;
- gradient, forward segments: `Differentiator.trace`, `path_forward_kernel` run forward
  until every path has ended (docs/gradient.md);
- gradient, adjoint segments: `Differentiator.backprop`, Warp's adjoint of the same
  launches, replaying each segment's forward code first;
- host overhead: the wall time of a one-thread `wr.gradient` less the two above (uploads,
  the scene-setup tape, state allocation, launches, copies to numpy).

Also printed: the mean number of scattering events per camera path and the number of
differentiable launches a chunk of rows needed. Prints Markdown tables (paste them into the README).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from common import REPO, commit_label, markdown_table, quiet_warp, representative_params  # first: see common.py

import numpy as np  # noqa: E402
import warp as wp  # noqa: E402

from warp_rte.kernels.camera import Camera  # noqa: E402
from warp_rte.kernels.emitters import Emitters, sample_emitter  # noqa: E402
from warp_rte.kernels.geometry import Geometry, find_face, ray_triangle, shading_normal  # noqa: E402
from warp_rte.kernels.media import Media  # noqa: E402
from warp_rte.kernels.walk import WalkLog, walk  # noqa: E402
from warp_rte.kernels.volpath import Options, camera_sample, render_kernel, transmittance  # noqa: E402


@wp.kernel(enable_backward=False)
def camera_kernel(cam: Camera, opt: Options, out: wp.array(dtype=wp.vec3)):
    tid = wp.tid()
    s = camera_sample(cam, opt, opt.pixel_begin + tid / opt.spp, tid % opt.spp)
    out[tid] = s.d


@wp.kernel(enable_backward=False)
def query_kernel(geo: Geometry, cam: Camera, opt: Options, recompute: int, out: wp.array(dtype=wp.vec3)):
    tid = wp.tid()
    s = camera_sample(cam, opt, opt.pixel_begin + tid / opt.spp, tid % opt.spp)
    o = s.o
    d = s.d
    face, t = find_face(geo, o, d, 0.0, 1.0e30, -1)
    r = wp.vec3(t, 0.0, 0.0)
    if recompute == 1 and face >= 0:
        t2, b1, b2 = ray_triangle(o, d, geo.vertices[geo.indices[3 * face + 0]],
                                  geo.vertices[geo.indices[3 * face + 1]],
                                  geo.vertices[geo.indices[3 * face + 2]])
        r = shading_normal(geo, face, b1, b2) * t2
    out[tid] = r


@wp.kernel(enable_backward=False)
def flight_kernel(geo: Geometry, media: Media, em: Emitters, cam: Camera, opt: Options, nee: int,
                  out: wp.array(dtype=wp.vec3)):
    tid = wp.tid()
    s = camera_sample(cam, opt, opt.pixel_begin + tid / opt.spp, tid % opt.spp)
    o = s.o
    d = s.d
    outcome, face, t, medium, logw, rng = walk(geo, media, o, d, cam.medium, -1, 1.0e30, 1, s.rng)
    r = logw
    if nee == 1 and t < 1.0e29:
        x = o + t * d
        wl, dist, le_w, pdf_l, rng = sample_emitter(geo, em, x, rng)
        T, rng = transmittance(geo, media, WalkLog(), 0, x, wl, dist, medium, face, rng)
        r = r + wp.cw_mul(T, le_w)
    out[tid] = r


def best_of(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def profile(xml: Path, spp: int, repeat: int) -> tuple[list[list[str]], dict]:
    import warp_rte as wr
    from warp_rte import differentiate as dm
    from warp_rte.render import make_options, row_chunks

    scene = wr.load_file(str(xml))
    D = dm.Differentiator(scene, representative_params(scene), spp, 0, None, 1, "cpu")
    ds = D.ds
    n_pix = D.W * D.H
    # the part kernels: one launch over the whole film, thread = (pixel, sample)
    part_pix = n_pix
    n = part_pix * spp
    opt = make_options(scene, spp, 0, 0)
    out = wp.zeros(n, dtype=wp.vec3)
    img = wp.zeros(part_pix, dtype=wp.vec3)
    G, B, M, E, C = ds.geometry, ds.bsdfs, ds.media, ds.emitters, ds.camera

    parts = {
        "camera rays": lambda: wp.launch(camera_kernel, dim=n, inputs=[C, opt, out]),
        "+ first BVH query": lambda: wp.launch(query_kernel, dim=n, inputs=[G, C, opt, 0, out]),
        "+ hit recomputation": lambda: wp.launch(query_kernel, dim=n, inputs=[G, C, opt, 1, out]),
        "+ first free flight (walk)": lambda: wp.launch(flight_kernel, dim=n, inputs=[G, M, E, C, opt, 0, out]),
        "+ first NEE (light sample, shadow ray)": lambda: wp.launch(flight_kernel, dim=n,
                                                                    inputs=[G, M, E, C, opt, 1, out]),
        "render kernel (whole paths)": lambda: wp.launch(render_kernel, dim=part_pix,
                                                         inputs=[G, B, M, E, C, opt], outputs=[img]),
    }
    ns = {k: best_of(f, repeat) / n * 1e9 for k, f in parts.items()}
    wp.synchronize()

    # the gradient on one thread, the whole film: forward segments, adjoint segments, the rest
    buf = dm._Adjoints(ds, D.chain_arrays())
    adj = np.ones((n_pix, 3), np.float32)
    chunks = [(r0 * D.W, r1 * D.W) for r0, r1 in row_chunks(D.H)]
    for _ in range(2):                 # the first pass loads the module and warms the caches
        t_fwd = t_adj = 0.0
        launches, depth_sum, paths = 0, 0.0, 0
        for p0, p1 in chunks:
            count = max(1, min(spp, dm.SAMPLES_PER_LAUNCH // (p1 - p0)))
            for s0 in range(0, spp, count):
                c = min(count, spp - s0)
                t0 = time.perf_counter()
                o, states = D.trace(p0, p1, s0, c, buf)
                t1 = time.perf_counter()
                D.backprop(o, states, np.repeat(adj[p0:p1] / spp, c, axis=0), buf)
                t2 = time.perf_counter()
                t_fwd += t1 - t0
                t_adj += t2 - t1
                launches += len(states) - 1
                depth_sum += float(states[-1].depth.numpy().sum())
                paths += len(states[-1].depth)
    names = representative_params(scene)
    t_grad = best_of(lambda: wr.gradient(scene, adj.reshape(D.H, D.W, 3), names, spp=spp, seed=0,
                                         boundary=False, threads=1), repeat)
    t_render = best_of(lambda: wr.render(scene, spp=spp, seed=0, threads=1), repeat)
    total = n_pix * spp
    ns["render, whole film (wr.render)"] = t_render / total * 1e9
    ns["gradient: forward segments"] = t_fwd / total * 1e9
    ns["gradient: adjoint segments"] = t_adj / total * 1e9
    ns["gradient: host overhead"] = max(0.0, t_grad - t_fwd - t_adj) / total * 1e9
    ns["gradient, whole (wr.gradient)"] = t_grad / total * 1e9
    ref = ns["render kernel (whole paths)"]
    rows = [[k, f"{v:.0f}", f"{v / ref:.2f}"] for k, v in ns.items()]
    info = {"events": depth_sum / max(paths, 1), "launches": launches / max(len(chunks), 1),
            "pixels": n_pix, "spp": spp, "params": len(names)}
    return rows, info


def main() -> None:
    p = argparse.ArgumentParser(description="Per-sample cost of each part of a render and a gradient.")
    p.add_argument("scenes", type=Path, nargs="*", help="scene XML files (default: S1, S3, fog_spot)")
    p.add_argument("--spp", type=int, default=64)
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()
    quiet_warp()
    scenes = args.scenes or [REPO / "tests/data/refs/S1.xml", REPO / "tests/data/refs/S3.xml",
                             REPO / "examples/scenes/fog_spot.xml"]
    commit = commit_label()
    for xml in scenes:
        print(f"{xml.name} ...", file=sys.stderr, flush=True)
        rows, info = profile(xml, args.spp, args.repeat)
        print(f"\n{xml.stem}: {info['pixels']} pixels, {info['spp']} spp, {info['params']} parameters, "
              f"{info['events']:.2f} scattering events a path, {info['launches']:.1f} differentiable "
              f"launches a chunk; one thread, commit {commit}\n")
        print(markdown_table(["part", "ns / sample", "÷ render kernel"], rows))


if __name__ == "__main__":
    main()
