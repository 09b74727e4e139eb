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

The edge choice at a path vertex y (kernels/vertex_edges.py, term (B)): candidates are
weighted by the angle their arc subtends on the unit sphere around y (`edge_weight`). A
point is drawn from a mixture (`choose_arc`): uniformly over all arcs, or, with probability
α, uniformly over the parts of the arcs inside the cones of the area emitters' bounding
spheres seen from y (`Cones`, `cone_interval`), where visibility jumps carry the most
radiance. Its density is exact in the arc-length measure, and `arc_point` turns (edge, φ)
into the direction, the edge point and the plane normal N̂.

The sums over all edges that this needs, and the draw, come from one walk of a tree over
the edges (`walk_edges`, docs/edge_tree.md) that skips every subtree none of whose edges
can have a nonzero weight from y (`node_counts`: nothing moves, below a one-sided surface,
no possible silhouette by the normal cone). The tests are conservative, so the sums are
those of a loop over all edges, at a cost that grows with the silhouette, not with E. The
walk draws while it sums (weighted reservoir sampling, one uniform an edge): a second walk
to the edge where the running sum passes u · total cost glass_1's edge choice a third more.
"""
import warp as wp

from .constants import PI
from .geometry import Geometry, face_cross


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
    # the edge tree (warp_rte.edge_table.build_edge_tree), (N,) nodes, node 0 the root:
    order: wp.array(dtype=int)      # (E,) edge indices in tree order; node n holds order[begin:end]
    node_begin: wp.array(dtype=int)
    node_end: wp.array(dtype=int)
    node_child: wp.array(dtype=int)  # first child (the second is child + 1), -1 for a leaf
    node_skip: wp.array(dtype=int)   # the node visited after n's subtree in pre-order, -1: none
    node_lo: wp.array(dtype=wp.vec3)  # box of the node's edges at the pose the tree was built for
    node_hi: wp.array(dtype=wp.vec3)
    node_moves: wp.array(dtype=int)   # how many of its edges move
    node_axis: wp.array(dtype=wp.vec3)  # cone around its edges' face normals: axis, sin of the
    node_sin_cone: wp.array(dtype=float)  # half-angle (widened by 1e-3; 1: half-angle >= π/2)
    node_flags: wp.array(dtype=int)   # bit 1: a boundary or see-through crease edge (always a
                                      # candidate); bit 2: a crease of a one-sided opaque shape


@wp.func(inline=True)
def edge_endpoints(geo: Geometry, edges: Edges, e: int):
    return geo.vertices[edges.v0[e]], geo.vertices[edges.v1[e]]


@wp.func(inline=True)
def edge_candidate(geo: Geometry, edges: Edges, e: int, y: wp.vec3) -> int:
    """1 if radiance seen from y can jump across edge e (boundary, silhouette or crease)."""
    a = geo.vertices[edges.v0[e]]
    s0 = wp.dot(face_cross(geo, edges.f0[e]), y - a)
    f1 = edges.f1[e]
    if f1 < 0:
        return 1
    s1 = wp.dot(face_cross(geo, f1), y - a)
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


# ----------------------------------------------------------------------------- edge choice
@wp.struct
class EdgeView:
    """Where the edges are seen from (a path vertex y), and which of them count there."""
    y: wp.vec3
    face: int               # y's own face, -1 in a medium: its edges' arcs lie in its plane
    include_static: int     # 1: static edges count too (y or an area emitter moves)
    use_hemi: int           # 1: one-sided surface, only edges above the plane of hemi_n count
    hemi_n: wp.vec3
    any_edge: int           # 1: every edge counts, candidate from y or not (seen through a
                            # slab, the caller tests it from where the shifted ray starts)


@wp.func
def edge_view(y: wp.vec3, include_static: int) -> EdgeView:
    """The view of every candidate edge from a point y off any surface (callers narrow it)."""
    view = EdgeView()
    view.y = y
    view.face = -1
    view.include_static = include_static
    view.use_hemi = 0
    view.hemi_n = wp.vec3(0.0)
    view.any_edge = 0
    return view


@wp.struct
class Cones:
    """Bounding spheres of the area emitters, (L,): the cones they subtend from y are where
    a visibility jump carries the most radiance. radius <= 0: no emitter (L = 1)."""
    center: wp.array(dtype=wp.vec3)
    radius: wp.array(dtype=float)


@wp.func(inline=True)
def edge_weight(geo: Geometry, edges: Edges, e: int, view: EdgeView) -> float:
    """Selection weight of edge e from view.y: the angle it subtends, 0 if it cannot
    contribute (static while nothing else moves, not a candidate, below a one-sided
    surface, or an edge of y's own face, whose arc lies in that face's plane)."""
    if view.include_static == 0 and edges.moves[e] == 0:
        return 0.0
    if view.face >= 0 and (edges.f0[e] == view.face or edges.f1[e] == view.face):
        return 0.0
    if view.any_edge == 0:
        if edge_candidate(geo, edges, e, view.y) == 0:
            return 0.0
    a, b = edge_endpoints(geo, edges, e)
    if view.use_hemi == 1:
        if wp.dot(a - view.y, view.hemi_n) <= 0.0 and wp.dot(b - view.y, view.hemi_n) <= 0.0:
            return 0.0
    return subtended_angle(a, b, view.y)


@wp.func
def arc_frame(a: wp.vec3, b: wp.vec3, y: wp.vec3):
    """The arc of edge (a, b) on the unit sphere around y: directions cos φ â + sin φ ĉ,
    φ in [0, Θ]. Returns (â, ĉ, Θ, N̂ = unit normal of the plane (y, a, b))."""
    da = wp.normalize(a - y)
    db = wp.normalize(b - y)
    n = wp.normalize(wp.cross(a - y, b - y))
    theta = wp.atan2(wp.length(wp.cross(da, db)), wp.dot(da, db))
    c = wp.normalize(wp.cross(n, da))          # in the plane, perpendicular to â, toward b̂
    return da, c, theta, n


@wp.func
def cone_interval(da: wp.vec3, c: wp.vec3, theta: float, y: wp.vec3, center: wp.vec3,
                  radius: float):
    """The part [lo, hi] of the arc's φ-range [0, Θ] inside the cone from y around the
    sphere (center, radius) (lo >= hi: empty). The whole arc if y is inside the sphere.

    With ĉ_L the cone's axis and cos τ = sqrt(1 - (radius/dist)²) its half-angle:
    cos φ (â·ĉ_L) + sin φ (ĉ·ĉ_L) = R cos(φ - φ₀) >= cos τ, so φ in φ₀ ± acos(cos τ / R)."""
    v = center - y
    dist = wp.length(v)
    if radius <= 0.0:
        return 0.0, 0.0
    if dist <= radius * 1.0001:
        return 0.0, theta
    cl = v / dist
    s = radius / dist
    cos_t = wp.sqrt(1.0 - s * s)
    A = wp.dot(da, cl)
    B = wp.dot(c, cl)
    R = wp.sqrt(A * A + B * B)
    if R <= cos_t:
        return 0.0, 0.0
    delta = wp.acos(wp.min(cos_t / R, 1.0))
    phi0 = wp.atan2(B, A)
    lo = float(0.0)
    hi = float(0.0)
    for k in range(3):
        shift = float(k - 1) * 2.0 * PI
        l = wp.max(phi0 - delta + shift, 0.0)
        h = wp.min(phi0 + delta + shift, theta)
        if h > l:
            lo = l
            hi = h
    return lo, hi


@wp.func
def cone_draw(geo: Geometry, edges: Edges, e: int, y: wp.vec3, cones: Cones, acc: float, rng: wp.uint32):
    """Adds the lengths of the parts [lo, hi] of edge e's arc inside the emitters' cones to
    the running sum acc, and keeps a part's point φ = lo + u (hi - lo) with probability
    (hi - lo) / acc (weighted reservoir sampling: over a whole walk, each part is kept with
    probability its length over the final sum). Returns (acc, φ kept here or -1, rng)."""
    a, b = edge_endpoints(geo, edges, e)
    da, c, theta, n = arc_frame(a, b, y)
    pick = float(-1.0)
    for L in range(cones.center.shape[0]):
        lo, hi = cone_interval(da, c, theta, y, cones.center[L], cones.radius[L])
        if hi > lo:
            acc = acc + (hi - lo)
            if wp.randf(rng) * acc < hi - lo:
                pick = lo + wp.randf(rng) * (hi - lo)
    return acc, pick, rng


@wp.func
def cone_hits(geo: Geometry, edges: Edges, e: int, y: wp.vec3, cones: Cones, phi: float) -> int:
    """The number of the emitters' cones that hold the point φ of edge e's arc."""
    a, b = edge_endpoints(geo, edges, e)
    da, c, theta, n = arc_frame(a, b, y)
    hits = int(0)
    for L in range(cones.center.shape[0]):
        lo, hi = cone_interval(da, c, theta, y, cones.center[L], cones.radius[L])
        if hi > lo and phi >= lo and phi <= hi:
            hits = hits + 1
    return hits


@wp.func
def cos_sum(sin_a: float, sin_b: float) -> float:
    """cos(a + b) for a, b in [0, π/2] given by their sines."""
    return wp.sqrt(wp.max(1.0 - sin_a * sin_a, 0.0)) * wp.sqrt(wp.max(1.0 - sin_b * sin_b, 0.0)) - sin_a * sin_b


@wp.func
def box_meets_cones(lo: wp.vec3, hi: wp.vec3, y: wp.vec3, cones: Cones) -> int:
    """1 if the box's bounding sphere (c, r) can meet a cone from y around an emitter's
    sphere (center, radius): the angle between their axes <= asin(r/|c - y|) +
    asin(radius/dist), compared as cosines (cos_sum)."""
    c = 0.5 * (lo + hi)
    r = 0.5001 * wp.length(hi - lo)
    w = c - y
    lw = wp.length(w)
    meets = int(0)
    for L in range(cones.center.shape[0]):
        radius = cones.radius[L]
        v = cones.center[L] - y
        dist = wp.length(v)
        if radius > 0.0:
            if lw <= r or dist <= radius:
                meets = 1
            elif wp.dot(w, v) >= lw * dist * cos_sum(r / lw, radius / dist):
                meets = 1
    return meets


@wp.func(inline=True)
def node_sees_no_jump(edges: Edges, n: int, y: wp.vec3, lo: wp.vec3, hi: wp.vec3) -> int:
    """1 if no edge of node n can be a candidate from y (edge_candidate): all its faces face
    y (no silhouette; a crease would count), or all face away. With (c, r) the box's
    bounding sphere and (â, θn) the normals' cone, the angle between a normal and y - p,
    p in the box, is within s = θn + asin(r / |y - c|) of the angle γ between â and y - c:
    all away if γ > π/2 + s, i.e. cos γ < -sin s; all toward if cos γ > sin s."""
    flags = edges.node_flags[n]
    if (flags & 1) != 0:
        return 0
    c = 0.5 * (lo + hi)
    r = 0.5 * wp.length(hi - lo)
    v = y - c
    dist = wp.length(v)
    if dist <= r * 1.001 + 1.0e-9:
        return 0
    sin_t = edges.node_sin_cone[n]
    cos_t = wp.sqrt(wp.max(1.0 - sin_t * sin_t, 0.0))
    sin_b = r / dist
    cos_b = wp.sqrt(1.0 - sin_b * sin_b)
    if cos_t * cos_b - sin_t * sin_b <= 0.0:       # s >= π/2: no conclusion
        return 0
    sin_s = sin_t * cos_b + cos_t * sin_b
    cos_g = wp.dot(edges.node_axis[n], v) / dist
    if cos_g < -sin_s:
        return 1                                   # all faces away from y
    if cos_g > sin_s and (flags & 2) == 0:
        return 1                                   # all faces toward y, no crease
    return 0


@wp.func(inline=True)
def node_counts(edges: Edges, view: EdgeView, cones: Cones, light: int, n: int) -> wp.vec2i:
    """Conservative tests of node n from view.y: (0 if no edge of it can have a nonzero
    edge_weight, 0 if n is a leaf none of whose edges can meet an emitter's cone, or an
    inner node, or light = 0; else 1). 0 where it has
    no moving edge and static ones do not count, where its box lies below a one-sided
    surface, or where no edge of it can be a candidate (node_sees_no_jump)."""
    lo = edges.node_lo[n]
    hi = edges.node_hi[n]
    if view.include_static == 0 and edges.node_moves[n] == 0:
        return wp.vec2i(0, 0)
    if view.use_hemi == 1:
        # max over the box of (x - y)·n̂ = (centre - y)·n̂ + Σ_i |n̂_i| half_i
        nh = view.hemi_n
        half = 0.5 * (hi - lo)
        top = wp.dot(0.5 * (lo + hi) - view.y, nh) + wp.abs(nh[0]) * half[0] + wp.abs(nh[1]) * half[1] \
            + wp.abs(nh[2]) * half[2]
        if top <= 0.0:
            return wp.vec2i(0, 0)
    if view.any_edge == 0 and node_sees_no_jump(edges, n, view.y, lo, hi) == 1:
        return wp.vec2i(0, 0)
    lit = int(0)
    if light == 1 and edges.node_child[n] < 0:     # only a leaf's is used
        lit = box_meets_cones(lo, hi, view.y, cones)
    return wp.vec2i(1, lit)


@wp.func(inline=True)
def leaf_walk(geo: Geometry, edges: Edges, view: EdgeView, cones: Cones, lit: int, n: int,
              acc: wp.vec2, e0: int, e1: int, phi1: float, rng: wp.uint32):
    """Adds the weights of leaf n's edges to acc = (Σ arc lengths, Σ their parts inside the
    cones, the second only where lit = 1), and keeps an edge in e0 with probability its
    arc length over the running acc[0], and an edge and point (e1, φ1) of a part inside
    the cones with probability its length over the running acc[1] (cone_draw). Returns
    (acc, e0, e1, φ1, rng)."""
    for i in range(edges.node_begin[n], edges.node_end[n]):
        e = edges.order[i]
        w = edge_weight(geo, edges, e, view)
        if w > 0.0:
            acc = acc + wp.vec2(w, 0.0)
            if wp.randf(rng) * acc[0] < w:
                e0 = e
            if lit == 1:
                tl, pick, rng = cone_draw(geo, edges, e, view.y, cones, acc[1], rng)
                acc = wp.vec2(acc[0], tl)
                if pick >= 0.0:
                    e1 = e
                    phi1 = pick
    return acc, e0, e1, phi1, rng


@wp.func
def walk_edges(geo: Geometry, edges: Edges, view: EdgeView, cones: Cones, light: int, rng: wp.uint32):
    """Runs leaf_walk over the leaves the tree does not prune from view.y (node_counts), in
    pre-order: the sums over all edges as the O(E) loop had them, but nodes that cannot
    contribute are skipped whole, and the draws of both parts of the mixture in the same
    pass. Returns (acc, e0: an edge drawn with probability w_e / acc[0], (e1, φ1): an edge
    point drawn uniformly over the arcs' parts inside the cones (light = 1), rng); -1 for
    an empty part."""
    acc = wp.vec2(0.0)
    e0 = int(-1)
    e1 = int(-1)
    phi1 = float(0.0)
    n = int(0)
    while n >= 0:                      # dynamic, never differentiated
        k = node_counts(edges, view, cones, light, n)
        child = edges.node_child[n]
        nxt = edges.node_skip[n]
        if k[0] == 1:
            if child >= 0:
                nxt = child
            else:
                acc, e0, e1, phi1, rng = leaf_walk(geo, edges, view, cones, k[1], n, acc, e0, e1, phi1, rng)
        n = nxt
    return acc, e0, e1, phi1, rng


@wp.func
def choose_arc(geo: Geometry, edges: Edges, view: EdgeView, cones: Cones, light_frac: float,
               rng: wp.uint32):
    """An edge point seen from view.y, from one walk of the tree. Its density per unit arc
    length on the unit sphere is the mixture
        p(φ on e) = (1 - α)/total + α · hits(e, φ)/total_light
    of uniform over all arcs (total: their summed length) and uniform over the arcs' parts
    inside the emitters' cones (total_light: their summed length; hits: the cones that
    hold φ), α = light_frac where some arc meets a cone, else 0. Returns (edge, -1 where
    no edge counts, φ, p(φ), rng)."""
    acc, e0, e1, phi1, rng = walk_edges(geo, edges, view, cones, wp.where(light_frac > 0.0, 1, 0), rng)
    if e0 < 0:
        return -1, 0.0, 0.0, rng
    alpha = wp.where(acc[1] > 0.0, light_frac, 0.0)
    u_part = wp.randf(rng)
    u_phi = wp.randf(rng)
    e = e0
    phi = float(0.0)
    if u_part < alpha:
        e = e1
        phi = phi1
    else:
        a, b = edge_endpoints(geo, edges, e0)
        phi = u_phi * subtended_angle(a, b, view.y)
    pdf = (1.0 - alpha) / acc[0]
    if alpha > 0.0:
        pdf = pdf + alpha * float(cone_hits(geo, edges, e, view.y, cones, phi)) / acc[1]
    return e, phi, pdf, rng


@wp.func
def arc_point(a: wp.vec3, b: wp.vec3, y: wp.vec3, phi: float):
    """The direction at angle φ along the arc of edge (a, b) seen from y, and the edge point
    there. Returns (ω, N̂ (unit normal of the plane y, a, b), t (p = a + t (b - a)), r = |p - y|)."""
    da, c, theta, n = arc_frame(a, b, y)
    w = wp.cos(phi) * da + wp.sin(phi) * c
    e = b - a
    den = wp.dot(wp.cross(e, w), n)
    t = -wp.dot(wp.cross(a - y, w), n) / den
    t = wp.clamp(t, 0.0, 1.0)
    p = a + t * e
    r = wp.length(p - y)
    return w, n, t, r
