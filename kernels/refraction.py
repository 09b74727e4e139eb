"""Term (B) for edges seen through a flat smooth slab (docs/refraction.md).

A slab is two parallel faces of one smooth dielectric, n·x = c0 and n·x = c1 (a glass pane,
a box of glass seen through two opposite faces). A ray from y outside it in direction ω
leaves it parallel to ω, shifted sideways by s(ω) (`slab_shift`): after the slab it runs on
the line y + s(ω) + λ ω. An edge point p seen from y through the slab is thus in the
direction ω with p - y - s(ω) ∥ ω, found by the fixed-point iteration of `slab_solve`.

Sampling: a point p on an edge is drawn as term (B) draws one directly (the arcs seen from
y, kernels/edges.py), its density converted to edge length, p_len = p(φ) sinθ / r. With F
the 2×2 map from a change of ω (in T_ω) to the sideways change of the shifted ray at p,
F = L I + P Ds (L the distance along the ray to p), the curve that the edge draws on y's
sphere moves across itself, per unit edge length, by

    ℓ = (ṗ - ẏ)·(ω × ê) / det F,

(ê the edge's unit direction). Its side directions are ω ∓ εN̂, N̂ = ω × τ/|τ|, τ = F⁻¹ê⊥.
Without the slab F = r I, and this is term (B)'s own N̂·(ṗ - ẏ)/r per arc length.
The edges are taken whatever their faces (`EdgeView.any_edge`), and a sample counts only
where the edge is a candidate from the shifted line's origin y + s(ω).
"""
import warp as wp

from .edges import Cones, EdgeView, Edges, arc_point, choose_arc, edge_candidate, edge_endpoints
from .geometry import Geometry, find_face

SLAB_ITERATIONS = wp.constant(32)          # fixed-point steps of slab_solve (a thin slab needs 3-6)


@wp.struct
class Slabs:
    """The flat smooth slabs edges are also seen through, (count,)
    (warp_rte.mirrors.flat_slabs): two parallel faces of one smooth dielectric."""
    count: int
    n: wp.array(dtype=wp.vec3)      # unit normal of both faces
    c0: wp.array(dtype=float)       # n·x = c0 and n·x = c1 on the faces, c0 < c1
    c1: wp.array(dtype=float)
    eta: wp.array(dtype=float)      # index of refraction inside / outside
    shape: wp.array(dtype=int)      # the dielectric shape it belongs to


@wp.struct
class EdgeSet:
    """What edge sampling at a point reads: the edge table with its tree, the emitters'
    cones that guide the choice, and the slabs edges are also seen through. Functions that
    walk the tree take `edges` and `cones` alone: structs are passed by value, and the walk
    copies its arguments at every call (docs/warp-notes.md)."""
    edges: Edges
    cones: Cones
    slabs: Slabs


@wp.func
def behind_slab(geo: Geometry, sl: Slabs, y: wp.vec3, p: wp.vec3, skip_face: int) -> int:
    """1 if the straight segment from y to p first meets a face of a slab's shape. The
    straight view of p is then refracted away, and a direct edge sample would count the
    slab's image of the edge once more where it overlaps the straight one (an edge along
    the shift); the slab samples take that image."""
    d = p - y
    L = wp.length(d)
    if sl.count == 0 or L <= 0.0:
        return 0
    face, t = find_face(geo, y, d / L, 0.0, L * (1.0 - 1.0e-4), skip_face)
    hit = int(0)
    if face >= 0:
        for j in range(sl.count):
            if sl.shape[j] == geo.tri_shape[face]:
                hit = 1
    return hit


@wp.struct
class SlabView:
    """An edge point p seen from y through slab j (slab_solve)."""
    ok: int
    w: wp.vec3          # the direction at y
    u1: wp.vec3         # an orthonormal basis of T_ω, u1 × u2 = ω
    u2: wp.vec3
    Finv: wp.mat22      # F⁻¹ in that basis
    det: float          # det F
    n_side: wp.vec3     # N̂, the side of the curve the + side ray takes
    tau: wp.vec3        # τ = F⁻¹ ê⊥, the curve's tangent per unit edge length
    origin: wp.vec3     # y + s(ω)


@wp.func
def slab_shift(sl: Slabs, j: int, w: wp.vec3) -> wp.vec3:
    """s(ω): where the ray of direction ω leaves slab j, minus where the straight line
    would have: h ω_t (1/(η cos θt) - 1/cos θi), ω_t the part of ω along the faces."""
    n = sl.n[j]
    cos_i = wp.abs(wp.dot(w, n))
    eta = sl.eta[j]
    wt = w - wp.dot(w, n) * n
    cos_t = wp.sqrt(wp.max(1.0 - wp.length_sq(wt) / (eta * eta), 0.0))
    return (sl.c1[j] - sl.c0[j]) * (1.0 / (eta * cos_t) - 1.0 / cos_i) * wt


@wp.func
def slab_solve(sl: Slabs, j: int, y: wp.vec3, p: wp.vec3, e_dir: wp.vec3) -> SlabView:
    """The direction ω at y whose ray through slab j passes p, and the map F at p
    (module docstring). ok = 0 where y and p are not on opposite sides of the slab, outside
    it, or the view grazes it; ok = -1 where the iteration does not settle."""
    sv = SlabView()
    sv.ok = 0
    n = sl.n[j]
    hy = wp.dot(n, y)
    hp = wp.dot(n, p)
    if not ((hy < sl.c0[j] and hp > sl.c1[j]) or (hy > sl.c1[j] and hp < sl.c0[j])):
        return sv
    w = wp.normalize(p - y)
    settled = int(0)
    for k in range(SLAB_ITERATIONS):
        if settled == 0:
            w_new = wp.normalize(p - y - slab_shift(sl, j, w))
            if wp.length(w_new - w) < 1.0e-7:
                settled = 1
            w = w_new
    if settled == 0:
        sv.ok = -1                 # counted by the caller: a dropped sample
        return sv
    if wp.abs(wp.dot(w, n)) < 1.0e-3:
        return sv
    s = slab_shift(sl, j, w)
    L = wp.dot(p - y - s, w)
    u1 = wp.normalize(wp.cross(w, wp.where(wp.abs(w[0]) < 0.9, wp.vec3(1.0, 0.0, 0.0), wp.vec3(0.0, 1.0, 0.0))))
    u2 = wp.cross(w, u1)
    # F = L I + P Ds in (u1, u2); Ds by central differences (s is smooth and small)
    h = 1.0e-3
    d1 = (slab_shift(sl, j, wp.normalize(w + h * u1)) - slab_shift(sl, j, wp.normalize(w - h * u1))) / (2.0 * h)
    d2 = (slab_shift(sl, j, wp.normalize(w + h * u2)) - slab_shift(sl, j, wp.normalize(w - h * u2))) / (2.0 * h)
    F = wp.mat22(L + wp.dot(u1, d1), wp.dot(u1, d2), wp.dot(u2, d1), L + wp.dot(u2, d2))
    det = wp.determinant(F)
    if not (det > 0.0):
        return sv
    Finv = wp.inverse(F)
    te = Finv * wp.vec2(wp.dot(e_dir, u1), wp.dot(e_dir, u2))
    tau = te[0] * u1 + te[1] * u2
    if wp.length(tau) <= 0.0:
        return sv
    sv.ok = 1
    sv.w = w
    sv.u1 = u1
    sv.u2 = u2
    sv.Finv = Finv
    sv.det = det
    sv.tau = tau
    sv.n_side = wp.normalize(wp.cross(w, tau))
    sv.origin = y + s
    return sv


@wp.func
def slab_turn(sv: SlabView, x: wp.vec3) -> wp.vec3:
    """ω̇ = F⁻¹ P_ω x: how the direction to an edge point moves when the point moves
    sideways by x relative to the ray."""
    a = sv.Finv * wp.vec2(wp.dot(x, sv.u1), wp.dot(x, sv.u2))
    return a[0] * sv.u1 + a[1] * sv.u2


@wp.func
def slab_turn_adjoint(sv: SlabView, g: wp.vec3) -> wp.vec3:
    """Reverse of slab_turn: P_ω F⁻ᵀ applied to the adjoint g of ω̇."""
    a = wp.transpose(sv.Finv) * wp.vec2(wp.dot(g, sv.u1), wp.dot(g, sv.u2))
    return a[0] * sv.u1 + a[1] * sv.u2


@wp.func
def slab_point(geo: Geometry, es: EdgeSet, view: EdgeView, rng: wp.uint32):
    """An edge point seen from view.y through one of the slabs es.slabs, picked uniformly: (edge
    or -1, t on it, the SlabView, its density in slab × edge length, rng). Every edge is
    drawn (any_edge); a sample whose edge is no candidate from the shifted ray's origin has
    ok = 0."""
    edges = es.edges
    sl = es.slabs
    view.any_edge = 1
    sv = SlabView()
    sv.ok = 0
    j = wp.min(int(wp.randf(rng) * float(sl.count)), sl.count - 1)
    e, phi, pdf_arc, rng = choose_arc(geo, edges, view, es.cones, 0.0, rng)
    if e < 0:
        return -1, 0.0, sv, 0.0, rng
    a, b = edge_endpoints(geo, edges, e)
    w0, nn, t, r = arc_point(a, b, view.y, phi)
    e_dir = wp.normalize(b - a)
    sin_th = wp.length(wp.cross(e_dir, w0))
    sv = slab_solve(sl, j, view.y, a + t * (b - a), e_dir)
    if sv.ok == 1:
        if edge_candidate(geo, edges, e, sv.origin) == 0:
            sv.ok = 0
    return e, t, sv, pdf_arc * sin_th / r / float(sl.count), rng
