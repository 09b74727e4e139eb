"""Shapes that cut through each other: a visibility discontinuity that is no mesh edge.

Where two surfaces intersect, for example a box sunk into a floor, the line where they meet
is a jump in the radiance seen from the camera and from every path vertex. It moves when
either shape or the camera moves. The boundary terms sample mesh edges (kernels/edges.py),
and that line is not one of them, so its share of the derivative is missing. At 32×32, a
mirror reaching 20 cm into a floor put tiles up to 16σ off when the camera rotated.

`piercing_pairs` finds such pairs on the host, in float64: an edge of one shape that
crosses a face of another strictly, its endpoints on opposite sides of the face's plane,
each more than 1e-6 of the scene's size from it, at a point as far inside the face. A box resting on a floor (edges in the
floor's plane, or ending on it) is contact, not a cut, and is not reported. Null shapes are
skipped: radiance is continuous across an index-matched interface.
"""
from __future__ import annotations

import numpy as np

from .mirrors import scene_scale
from .placement import world_vertices

PAIR_TESTS_PER_CHUNK = 1 << 22    # edge x face tests held in memory at once


def _edges(faces: np.ndarray) -> np.ndarray:
    """(E, 2) the undirected edges of triangles faces (F, 3)."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def _crosses(a: np.ndarray, b: np.ndarray, tri: np.ndarray, tol: float) -> bool:
    """Whether any segment (a, b) (E, 3) crosses any triangle tri (F, 3, 3) strictly."""
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ln = np.linalg.norm(n, axis=1)
    ok = ln > 0
    tri, n = tri[ok], n[ok] / ln[ok, None]
    step = max(1, PAIR_TESTS_PER_CHUNK // max(len(tri), 1))
    for i in range(0, len(a), step):
        A, B = a[i:i + step, None, :], b[i:i + step, None, :]
        da = np.einsum("fk,efk->ef", n, A - tri[None, :, 0])
        db = np.einsum("fk,efk->ef", n, B - tri[None, :, 0])
        strict = (da * db < 0) & (np.abs(da) > tol) & (np.abs(db) > tol)
        if not strict.any():
            continue
        e, f = np.nonzero(strict)
        s = da[e, f] / (da[e, f] - db[e, f])
        x = a[i + e] + s[:, None] * (b[i + e] - a[i + e])
        p0, p1, p2 = tri[f, 0], tri[f, 1], tri[f, 2]
        # inside the triangle, more than tol from each of its edges (a shape standing on
        # another's outline, like a wall on a floor's edge, is contact too)
        inside = np.ones(len(f), bool)
        for u, v in ((p0, p1), (p1, p2), (p2, p0)):
            side = np.einsum("ik,ik->i", np.cross(v - u, x - u), n[f]) / np.linalg.norm(v - u, axis=1)
            inside &= side > tol
        if inside.any():
            return True
    return False


def piercing_pairs(scene) -> list[tuple[str, str]]:
    """The pairs of shape ids (non-null) whose surfaces cut through each other."""
    shapes = [sh for sh in scene.shapes if not (sh.bsdf is not None and sh.bsdf.type == "null")]
    if len(shapes) < 2:
        return []
    V, _ = world_vertices(scene)
    starts = dict(zip(map(id, scene.shapes), np.cumsum([0] + [len(sh.vertex_positions) for sh in scene.shapes])))
    tol = 1e-6 * scene_scale(V)
    parts = []
    for sh in shapes:
        F = np.asarray(sh.faces, np.int64) + starts[id(sh)]
        parts.append((sh.id, F, _edges(F), V[F].min(axis=(0, 1)), V[F].max(axis=(0, 1))))
    out = []
    for i, (ia, Fa, Ea, loa, hia) in enumerate(parts):
        for ib, Fb, Eb, lob, hib in parts[i + 1:]:
            lo, hi = np.maximum(loa, lob) - tol, np.minimum(hia, hib) + tol
            if np.any(lo > hi):
                continue                                   # bounding boxes apart
            if _cut(V, Ea, Fb, lo, hi, tol) or _cut(V, Eb, Fa, lo, hi, tol):
                out.append((ia, ib))
    return out


def _cut(V: np.ndarray, E: np.ndarray, F: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float) -> bool:
    """Whether an edge of E crosses a face of F, both cut down to the box [lo, hi]."""
    a, b = V[E[:, 0]], V[E[:, 1]]
    keep = np.all(np.minimum(a, b) <= hi, axis=1) & np.all(np.maximum(a, b) >= lo, axis=1)
    tri = V[F]
    keep_f = np.all(tri.min(axis=1) <= hi, axis=1) & np.all(tri.max(axis=1) >= lo, axis=1)
    if not keep.any() or not keep_f.any():
        return False
    return _crosses(a[keep], b[keep], tri[keep_f], tol)
