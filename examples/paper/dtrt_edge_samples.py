"""How many of DTRT's edge samples at a path vertex go on to trace side paths, per scene.

    python examples/paper/dtrt_edge_samples.py --dtrt ~/dtrt [--res 64] [--inside 4096]

The paper's code (uci-rendering/dtrt, read for facts: `src/edge_manager/bruteforce.cpp`,
`Shape::sampleEdge` and `isSihoulette` in `src/shape.cpp`, the two edge-sampling loops of
`src/integrator/differential/volpathAD.cpp`) draws each of its `sppse` edge samples at a
vertex p *without looking at p*: a shape with probability its total edge length (shapes
with a null BSDF and no emitter get none), then an edge of it by length, then a point
uniformly along the edge. It then drops the sample, before any ray is traced, unless
- the edge is valid from p: a boundary edge, a silhouette (its two faces face p from
  opposite sides), or any edge of a shape without shading normals; and the edge's shape
  is not null;
- the edge point moves with the parameters (it tests the derivative of the direction to
  it, which is zero for a static edge at a static p);
- the BSDF (or phase function) at p is nonzero toward the point.
Only then does it trace the transmittance and the two side paths.

warp-rte's `sppse` edge-sampling paths take one edge sample at each vertex, drawn among
the candidate, moving edges above p's surface only (kernels/edges.py), so nearly all of
them trace side paths. So DTRT's `spp × sppse` samples a vertex match `spp × sppse × P`
of ours, P being the fraction that survives the tests above; the README's comparison with
the paper uses this. Visibility of the edge point is not tested here (both renderers trace
that ray), so P is what reaches the transmittance ray.

P is measured exactly (a sum over edges, not by sampling) at two sets of vertices:
- the first hits of the camera rays through the pixel centres of a --res² film;
- `--inside` points uniform in the bounding box of the moving shapes, scaled by 2 about
  its centre (for glass_1 the apple and the water around it: the vertices of the paths
  inside the tank), treated as medium vertices (an isotropic phase function).
Prints a Markdown table.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from warp_rte.edge_table import weld
from warp_rte.placement import camera_frame

sys.path.insert(0, str(Path(__file__).resolve().parent))
from dtrt_problem import CameraRotate, CameraTranslate, ShapeRotate, ShapeTranslate, find_dtrt  # noqa: E402

NAMES = ["glass_1", "multilayer", "shadow_1", "camera_pose", "shadow_2"]


def moving_shapes(settings):
    """The shape indices the example's variables move, or "camera" (then every vertex moves)."""
    out: set[int] = set()
    for group in settings.transforms:
        for t in group:
            if isinstance(t, (CameraTranslate, CameraRotate)):
                return "camera"
            if isinstance(t, (ShapeTranslate, ShapeRotate)):
                out.add(t.shape)
    return out


def dtrt_edges(P: np.ndarray, F: np.ndarray):
    """DTRT's edge list of a mesh (Shape::constructEdges): every edge of one face, and
    every edge of two faces that are not coplanar (normals' dot < 1 - 1e-5). Vertices
    are welded by position first, as DTRT's OBJ loader shares them. Returns
    (a (E,3), b (E,3), n0 (E,3), n1 (E,3) or NaN for a boundary edge, length (E,))."""
    ids = weld(P, 1e-9)
    Fw = ids[F]
    n = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    faces_of: dict[tuple[int, int], list[int]] = {}
    for f, tri in enumerate(Fw):
        for k in range(3):
            i, j = int(tri[k]), int(tri[(k + 1) % 3])
            faces_of.setdefault((min(i, j), max(i, j)), []).append(f)
    rep = np.zeros(ids.max() + 1, int)
    rep[ids] = np.arange(len(P))
    A, B, N0, N1 = [], [], [], []
    for (i, j), fs in faces_of.items():
        if len(fs) == 2 and float(n[fs[0]] @ n[fs[1]]) >= 1.0 - 1e-5:
            continue
        A.append(P[rep[i]])
        B.append(P[rep[j]])
        N0.append(n[fs[0]])
        N1.append(n[fs[1]] if len(fs) == 2 else np.full(3, np.nan))
    A, B = np.array(A), np.array(B)
    return A, B, np.array(N0), np.array(N1), np.linalg.norm(B - A, axis=1)


def above_fraction(a, b, p, nrm):
    """Fraction of segment a-b (per unit length, t uniform) with (x - p)·n > 0."""
    da = (a - p) @ nrm
    db = (b - p) @ nrm
    out = np.where((da > 0) & (db > 0), 1.0, 0.0)
    mixed = (da > 0) != (db > 0)
    t0 = np.where(mixed, da / np.where(mixed, da - db, 1.0), 0.0)   # where the sign flips
    return np.where(mixed, np.where(da > 0, t0, 1.0 - t0), out)


def first_hits(scene, res: int):
    """(points (K,3), shape index (K,), face normal (K,3), incoming direction (K,3)) of the
    camera rays (warp_rte.placement.camera_frame) through the centres of a res x res grid
    over the film at their first non-null surface
    (brute-force ray/triangle; media on the way are not sampled)."""
    o, R, U, f = camera_frame(scene.sensors[0])
    u = (np.arange(res) + 0.5) / res * 2 - 1
    X, Y = np.meshgrid(u, -u)                    # film x right, y up, in [-1, 1]
    d = X.reshape(-1, 1) * R + Y.reshape(-1, 1) * U + f
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    best = np.full(len(d), np.inf)
    who = np.full(len(d), -1)
    nrm = np.zeros((len(d), 3))
    for s, sh in enumerate(scene.shapes):
        if sh.bsdf is None or sh.bsdf.type == "null":
            continue                               # index-matched: the ray goes on
        P, F = np.asarray(sh.vertex_positions, float), np.asarray(sh.faces)
        v0, e1, e2 = P[F[:, 0]], P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]]
        fn = np.cross(e1, e2)
        fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-30)
        for c in range(0, len(F), 256):            # Möller-Trumbore, rays x faces
            sl = slice(c, c + 256)
            h = np.cross(d[:, None], e2[None, sl])
            det = np.einsum("rfk,fk->rf", h, e1[sl])
            inv = 1 / np.where(np.abs(det) < 1e-12, np.nan, det)
            sv = o - v0[sl]
            uu = np.einsum("rfk,fk->rf", h, sv) * inv
            q = np.cross(sv, e1[sl])
            vv = np.einsum("rk,fk->rf", d, q) * inv
            tt = np.einsum("fk,fk->f", e2[sl], q)[None] * inv
            ok = (uu >= 0) & (vv >= 0) & (uu + vv <= 1) & (tt > 1e-6)
            tt = np.where(ok, tt, np.inf)
            k = np.argmin(tt, axis=1)
            tk = tt[np.arange(len(d)), k]
            better = tk < best
            best[better] = tk[better]
            who[better] = s
            nrm[better] = fn[sl][k[better]]
    hit = who >= 0
    return o + best[hit, None] * d[hit], who[hit], nrm[hit], d[hit]


def acceptance(scene, moving, points, surf_normal, opaque):
    """P(a DTRT edge sample at each point passes its tests), (K,). surf_normal (K,3) is
    the surface's normal facing the incoming ray, or None for medium vertices; opaque
    (K,) bool: the BSDF there is zero below the surface (reflection only)."""
    weights, parts = [], []
    for s, sh in enumerate(scene.shapes):
        null = sh.bsdf is None or sh.bsdf.type == "null"
        if null and sh.emitter is None:
            continue
        a, b, n0, n1, ln = dtrt_edges(np.asarray(sh.vertex_positions, float), np.asarray(sh.faces))
        weights.append(ln.sum())
        parts.append((s, a, b, n0, n1, ln, null, sh.vertex_normals is not None))
    total = float(np.sum(weights))
    acc = np.zeros(len(points))
    for s, a, b, n0, n1, ln, null, smooth in parts:
        if null or (moving != "camera" and s not in moving):
            continue
        for k, p in enumerate(points):
            boundary = np.isnan(n1[:, 0])
            f0 = ((p - a) * n0).sum(1) > 0
            f1 = ((p - a) * np.nan_to_num(n1)).sum(1) > 0
            valid = boundary | (f0 != f1) | (not smooth)
            frac = np.ones(len(ln))
            if surf_normal is not None and opaque[k]:
                frac = above_fraction(a, b, p, surf_normal[k])
            acc[k] += float((ln * valid * frac).sum()) / total
    return acc


def kept_fractions(scene, moving, res: int = 64, inside: int = 4096, seed: int = 0):
    """(P at the camera rays' first non-null hits, or None where none hits; P at `inside`
    points around the moving shapes, treated as medium vertices; surface vertices counted)."""
    p, who, n, d = first_hits(scene, res)
    n = np.where(((n * d).sum(1) > 0)[:, None], -n, n)     # facing the ray
    opaque = np.array([scene.shapes[s].bsdf.type in ("diffuse", "phong", "conductor", "roughconductor")
                       for s in who], bool)
    P_hit = float(acceptance(scene, moving, p, n, opaque).mean()) if len(p) else None
    ids = range(len(scene.shapes)) if moving == "camera" else sorted(moving)
    V = np.concatenate([np.asarray(scene.shapes[s].vertex_positions) for s in ids])
    c, h = 0.5 * (V.min(0) + V.max(0)), V.max(0) - V.min(0)
    q = c + (np.random.default_rng(seed).random((inside, 3)) - 0.5) * 2 * h
    return P_hit, float(acceptance(scene, moving, q, None, None).mean()), len(p)


def kept_fraction(settings, examples: Path, res: int = 32, inside: int = 1024) -> float:
    """The larger of the two fractions of kept_fractions: what paper_work.py --kept uses."""
    import warp_rte as wr
    scene = wr.load_file(str(examples / settings.name / settings.scene_file))
    P_hit, P_in, _ = kept_fractions(scene, moving_shapes(settings), res, inside)
    return max(P_in, P_hit or 0.0)


def main(argv=None) -> None:
    import importlib
    import warp_rte as wr
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dtrt", type=Path, default=None, help="checkout of uci-rendering/dtrt (default $DTRT_EXAMPLES)")
    ap.add_argument("--res", type=int, default=64)
    ap.add_argument("--inside", type=int, default=4096)
    ap.add_argument("--only", nargs="*", default=NAMES)
    a = ap.parse_args(argv)
    root = find_dtrt(a.dtrt)
    print("| DTRT example | moving | sppse (a vertex) | kept at the camera rays' first hits (pixels hit) "
          "| kept a vertex there | kept at points around the moving shapes | kept a vertex there |")
    print("|---|---|---|---|---|---|---|")
    for name in a.only:
        s = importlib.import_module(name).SETTINGS
        moving = moving_shapes(s)
        scene = wr.load_file(str(root / name / s.scene_file))
        P_hit, P_in, hits = kept_fractions(scene, moving, a.res, a.inside)
        what = "camera" if moving == "camera" else ", ".join(
            f"shape_{i} ({scene.shapes[i].bsdf.type if scene.shapes[i].bsdf else 'no bsdf'})" for i in sorted(moving))
        hit = "–" if P_hit is None else f"{P_hit:.4f}"
        kept = "–" if P_hit is None else f"{s.sppse * P_hit:.2f}"
        print(f"| {name} | {what} | {s.sppse} | {hit} ({hits} of {a.res ** 2}) | {kept} | {P_in:.4f} | "
              f"{s.sppse * P_in:.2f} |", flush=True)


if __name__ == "__main__":
    main()
