"""Edge tables: which mesh edges can carry a jump of radiance, seen from a point.

The table (`Edges`) is built once per scene on the host (`warp_rte.boundary.build_edges`)
from *welded* positions, so that a mesh whose faces do not share vertex indices (Mitsuba's
24-vertex `cube`) has the same edges as a watertight one. It holds indices only: endpoint
positions and face normals are read from the live `Geometry.vertices` at every launch, so
the table stays valid when vertices move (refit) and adjoints land on those vertices.

An edge is kept if it is a boundary edge (one face), or its two faces are not coplanar
(it can be a silhouette; `crease` = 1 where the shape is flat-shaded, so that the normal, and
with it the shading, jumps across it). Coplanar pairs, zero-length edges and the edges of
null (index-matched) shapes are dropped: radiance is continuous across them.

From a point y (docs/estimator.md §3, item 3) an edge is a candidate if it is a boundary edge, a
silhouette (exactly one face faces y) or a crease with at least one face facing y (also with
both faces away from y, unless the shape is opaque and one-sided: then it is hidden).
"""
import warp as wp

from .geometry import Geometry, face_normal


@wp.struct
class Edges:
    count: int
    v0: wp.array(dtype=int)         # (E,) endpoint indices into Geometry.vertices, as face f0 has them
    v1: wp.array(dtype=int)
    f0: wp.array(dtype=int)         # (E,) adjacent faces; f1 = -1 for a boundary edge
    f1: wp.array(dtype=int)
    crease: wp.array(dtype=int)     # (E,) 1: flat shading, the normal jumps across the edge
    hidden_back: wp.array(dtype=int)  # (E,) 1: opaque one-sided shape, both faces away -> hidden
    shape: wp.array(dtype=int)      # (E,) shape index
    moves: wp.array(dtype=int)      # (E,) 1: an endpoint moves with the parameters of this pass


@wp.func
def edge_endpoints(geo: Geometry, edges: Edges, e: int):
    return geo.vertices[edges.v0[e]], geo.vertices[edges.v1[e]]


@wp.func
def edge_candidate(geo: Geometry, edges: Edges, e: int, y: wp.vec3) -> int:
    """1 if radiance seen from y can jump across edge e (boundary, silhouette or crease)."""
    a = geo.vertices[edges.v0[e]]
    s0 = wp.dot(face_normal(geo, edges.f0[e]), y - a)
    f1 = edges.f1[e]
    if f1 < 0:
        return 1
    s1 = wp.dot(face_normal(geo, f1), y - a)
    if (s0 > 0.0 and s1 <= 0.0) or (s0 <= 0.0 and s1 > 0.0):
        return 1                                   # silhouette
    if edges.crease[e] == 1:
        if s0 > 0.0 or edges.hidden_back[e] == 0:
            return 1                               # crease facing y (or a see-through back)
    return 0


@wp.func
def subtended_angle(a: wp.vec3, b: wp.vec3, y: wp.vec3) -> float:
    """Angle between the directions from y to a and to b: the length of the edge's arc on
    the unit sphere around y. 0 for a degenerate configuration (y on the edge's line)."""
    da = a - y
    db = b - y
    la = wp.length(da)
    lb = wp.length(db)
    if la < 1.0e-12 or lb < 1.0e-12:
        return 0.0
    c = wp.length(wp.cross(da, db)) / (la * lb)      # sin of the angle
    if c < 1.0e-7:
        return 0.0
    return wp.atan2(c, wp.dot(da, db) / (la * lb))
