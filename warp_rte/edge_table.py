"""The edge table of a scene's meshes (kernels/edges.py's `Edges`, as numpy arrays): the
mesh edges whose projections can be visibility discontinuities, for the boundary terms.
`DeviceScene.edge_arrays` builds it once per DeviceScene; `build_edge_tree` builds the
tree the kernels descend to pick an edge from a path vertex (docs/edge_tree.md), once per
`BoundaryTerms`, at the current pose.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .upload import DeviceScene

_OPAQUE_ONE_SIDED = ("diffuse", "conductor", "roughconductor")

LEAF_EDGES = 4       # edges per leaf of the edge tree: weighed exactly in the kernels
BRUTE_EDGES = 64     # up to this many edges the tree is one leaf: the exact O(E) choice


def vertex_range(ds: DeviceScene, shape_id: str) -> tuple[int, int]:
    """[begin, end) of a shape's vertices in geometry.vertices."""
    _, start, count = ds.leaf(f"{shape_id}.vertex_positions")
    return start, start + count


def weld(positions: np.ndarray, tol: float) -> np.ndarray:
    """Welded id of each position: positions closer than about `tol` get the same id."""
    q = np.round(np.asarray(positions, np.float64) / tol).astype(np.int64)
    _, ids = np.unique(q, axis=0, return_inverse=True)
    return ids.reshape(-1)


def build_edge_arrays(ds: DeviceScene) -> dict[str, np.ndarray]:
    """The edge table (kernels/edges.py) of a scene as numpy arrays, from welded positions.

    Per shape (null shapes skipped): welded undirected edges with their one or two faces;
    coplanar pairs and zero-length edges dropped; `crease` for flat-shaded shapes.
    """
    scene = ds.scene
    V = np.concatenate([np.asarray(sh.vertex_positions, np.float64) for sh in scene.shapes]) \
        if scene.shapes else np.zeros((0, 3))
    F = ds.faces_np.astype(np.int64)
    out = {k: [] for k in ("v0", "v1", "f0", "f1", "crease", "hidden_back", "shape")}
    scale = max(float(np.max(np.abs(V))) if len(V) else 1.0, 1e-30)
    for s, sh in enumerate(scene.shapes):
        if sh.bsdf is not None and sh.bsdf.type == "null":
            continue
        faces = np.nonzero(ds.tri_shape_np == s)[0]
        if len(faces) == 0:
            continue
        b0, b1 = vertex_range(ds, sh.id)
        wid = np.full(len(V), -1, np.int64)
        wid[b0:b1] = weld(V[b0:b1], 1e-7 * scale)
        fv = F[faces]                                       # (n, 3) global indices
        fw = wid[fv]                                        # welded ids
        nrm = np.cross(V[fv[:, 1]] - V[fv[:, 0]], V[fv[:, 2]] - V[fv[:, 0]])
        ln = np.linalg.norm(nrm, axis=1)
        nrm = nrm / np.maximum(ln, 1e-300)[:, None]
        groups: dict[tuple[int, int], list[tuple[int, int, int]]] = {}
        for i in range(len(faces)):
            if ln[i] <= 0.0:
                continue                                    # a degenerate triangle has no edges
            for c in range(3):
                a, b = fw[i, c], fw[i, (c + 1) % 3]
                if a == b:
                    continue                                # zero length
                groups.setdefault((min(a, b), max(a, b)), []).append((i, fv[i, c], fv[i, (c + 1) % 3]))
        flat = sh.vertex_normals is None
        bs = sh.bsdf
        hidden = int(bs is not None and bs.type in _OPAQUE_ONE_SIDED and not bs.twosided)
        for key, lst in groups.items():
            if np.linalg.norm(V[lst[0][1]] - V[lst[0][2]]) <= 1e-9 * scale:
                continue
            pairs = [lst] if len(lst) <= 2 else [[x] for x in lst]   # non-manifold: boundaries
            for grp in pairs:
                i0, a0, a1 = grp[0]
                i1 = grp[1][0] if len(grp) == 2 else -1
                crease = 0
                if i1 >= 0:
                    if float(np.dot(nrm[i0], nrm[i1])) > 1.0 - 1e-6:
                        continue                            # coplanar: never a jump
                    crease = int(flat)
                out["v0"].append(a0)
                out["v1"].append(a1)
                out["f0"].append(faces[i0])
                out["f1"].append(faces[i1] if i1 >= 0 else -1)
                out["crease"].append(crease)
                out["hidden_back"].append(hidden)
                out["shape"].append(s)
    return {k: np.asarray(v, np.int32).reshape(-1) for k, v in out.items()}


def build_edge_tree(arrays: dict[str, np.ndarray], V: np.ndarray, faces: np.ndarray,
                    moving: np.ndarray) -> dict[str, np.ndarray]:
    """A binary tree over the edge table `arrays`, for kernels/edges.py's `walk_edges`, from
    the world vertex positions V (V, 3) at the current pose, the triangles faces (F, 3)
    and moving (E,) bool.

    Shapes are split apart first, then at the median of the edge midpoints along the
    widest axis of their spread, down to LEAF_EDGES edges a leaf; a single leaf, the
    edges in table order, when E <= BRUTE_EDGES (read at each call, so that a test can
    make every table one leaf: the plain O(E) loop). Children are stored next to each other
    (child, child + 1), so a node needs one index. The kernels read the endpoints live;
    the nodes' boxes and normal cones hold at this pose (slightly widened) and prune
    nodes that cannot contribute, so the tree must be rebuilt when the vertices move
    (once per BoundaryTerms).

    Returns order (E,) and per node (N,): begin, end (order[begin:end] are its edges),
    child (-1: a leaf), skip (the next node in pre-order after its subtree), lo, hi (N, 3)
    its box, moves (how many of its edges move), axis (N, 3), sin_cone: the cone of its
    faces' normals, flags (kernels/edges.py, Edges).
    """
    a, b = V[arrays["v0"]], V[arrays["v1"]]
    E = len(a)
    mid = 0.5 * (a + b)
    order = np.arange(E)
    ranges = [(0, E)]
    child = [-1]
    i = 0
    while i < len(ranges):
        b0, b1 = ranges[i]
        if b1 - b0 > LEAF_EDGES and E > BRUTE_EDGES:
            idx = order[b0:b1]
            shapes = arrays["shape"][idx]
            if shapes.min() < shapes.max():
                # shapes apart first: a big floor's edges would widen every box they share
                idx = idx[np.argsort(shapes, kind="stable")]
                cuts = np.nonzero(np.diff(arrays["shape"][idx]))[0] + 1
                m = b0 + int(cuts[np.argmin(np.abs(cuts - len(idx) / 2))])
            else:
                axis = int(np.argmax(np.ptp(mid[idx], axis=0)))
                idx = idx[np.argsort(mid[idx, axis], kind="stable")]
                m = (b0 + b1) // 2
            order[b0:b1] = idx
            child[i] = len(ranges)
            ranges += [(b0, m), (m, b1)]
            child += [-1, -1]
        i += 1
    child = np.asarray(child, np.int32)
    skip = np.full(len(child), -1, np.int32)          # pre-order successor of each subtree
    for n in range(len(child)):                         # parents come before their children
        if child[n] >= 0:
            skip[child[n]] = child[n] + 1
            skip[child[n] + 1] = skip[n]
    out = {"order": order.astype(np.int32), "node_child": child, "node_skip": skip}
    r = np.asarray(ranges, np.int64).reshape(-1, 2)
    out["node_begin"], out["node_end"] = r[:, 0].astype(np.int32), r[:, 1].astype(np.int32)
    out.update(_node_bounds(arrays, V, faces, moving, order, r))
    return out


def _node_bounds(arrays, V, faces, moving, order, ranges) -> dict[str, np.ndarray]:
    """Per node: box, moving edges, normal cone and flags (build_edge_tree)."""
    a, b = V[arrays["v0"]], V[arrays["v1"]]
    tri = V[np.asarray(faces, np.int64).reshape(-1, 3)]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fn = fn / np.maximum(np.linalg.norm(fn, axis=1), 1e-300)[:, None]
    f1 = arrays["f1"]
    n0, n1 = fn[arrays["f0"]], np.where((f1 >= 0)[:, None], fn[np.maximum(f1, 0)], fn[arrays["f0"]])
    crease = arrays["crease"] == 1
    flags = ((f1 < 0) | (crease & (arrays["hidden_back"] == 0))).astype(np.int32) \
        | 2 * (crease & (arrays["hidden_back"] == 1)).astype(np.int32)
    pad = 1e-5 * max(float(np.max(np.abs(V))) if len(V) else 1.0, 1e-30)
    N = len(ranges)
    res = {"node_lo": np.zeros((N, 3)), "node_hi": np.zeros((N, 3)), "node_moves": np.zeros(N, np.int32),
           "node_axis": np.zeros((N, 3)), "node_sin_cone": np.ones(N),
           "node_flags": np.zeros(N, np.int32)}
    for n, (b0, b1) in enumerate(ranges):
        idx = order[b0:b1]
        if len(idx) == 0:
            continue
        res["node_lo"][n] = np.minimum(a[idx], b[idx]).min(axis=0) - pad
        res["node_hi"][n] = np.maximum(a[idx], b[idx]).max(axis=0) + pad
        res["node_moves"][n] = int(moving[idx].sum())
        res["node_flags"][n] = np.bitwise_or.reduce(flags[idx])
        nrm = np.concatenate([n0[idx], n1[idx]])
        s = nrm.sum(axis=0)
        if np.linalg.norm(s) > 1e-9 * len(nrm):
            axis = s / np.linalg.norm(s)
            res["node_axis"][n] = axis
            half_angle = float(np.arccos(np.clip(nrm @ axis, -1.0, 1.0)).max()) + 1e-3
            res["node_sin_cone"][n] = np.sin(half_angle) if half_angle < 0.5 * np.pi else 1.0
    return res
