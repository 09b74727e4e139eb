"""Differentiable ray-triangle geometry from vertex arrays.

`wp.mesh_query_ray` finds the hit triangle but gives no gradient to the mesh vertices
(docs/warp-notes.md). So the BVH is used only to pick the face; the distance, barycentrics and
normals are then recomputed here from `Geometry.vertices`, which makes the hit point
a differentiable function of the triangle (docs/estimator.md (A): "hit points on moving
surfaces move with π").
"""
import warp as wp


@wp.struct
class Geometry:
    mesh: wp.uint64                       # BVH over `vertices` (world space)
    vertices: wp.array(dtype=wp.vec3)     # (V,) world positions, differentiable
    normals: wp.array(dtype=wp.vec3)      # (V,) world shading normals, used where smooth
    indices: wp.array(dtype=int)          # (3F,) flat triangle indices
    tri_shape: wp.array(dtype=int)        # (F,) shape of each triangle
    shape_bsdf: wp.array(dtype=int)       # (S,) BSDF index
    shape_emitter: wp.array(dtype=int)    # (S,) emitter index or -1
    shape_interior: wp.array(dtype=int)   # (S,) medium index or -1 (vacuum)
    shape_exterior: wp.array(dtype=int)   # (S,) medium index or -1
    shape_smooth: wp.array(dtype=int)     # (S,) 1: interpolate vertex normals
    shape_null: wp.array(dtype=int)       # (S,) 1: null BSDF, an index-matched interface
    shape_transition: wp.array(dtype=int) # (S,) 1: interior or exterior medium is set
    scene_scale: float                    # bounding-box extent, sets float tolerances


@wp.func
def ray_triangle(o: wp.vec3, d: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3):
    """Möller–Trumbore: returns (t, b1, b2) with o + t d = (1-b1-b2) a + b1 b + b2 c.

    Differentiable in all inputs. The caller knows the ray hits the triangle (the BVH said
    so), so the determinant is non-zero up to grazing incidence, where it is guarded.
    """
    e1 = b - a
    e2 = c - a
    p = wp.cross(d, e2)
    det = wp.dot(e1, p)
    det = wp.where(wp.abs(det) < 1.0e-20, 1.0e-20, det)
    inv_det = 1.0 / det
    s = o - a
    b1 = wp.dot(s, p) * inv_det
    q = wp.cross(s, e1)
    b2 = wp.dot(d, q) * inv_det
    t = wp.dot(e2, q) * inv_det
    return t, b1, b2


@wp.func
def face_distance(geo: Geometry, face: int, o: wp.vec3, d: wp.vec3) -> float:
    """Distance along the ray (o, d) to the plane of triangle `face` (differentiable)."""
    a = geo.vertices[geo.indices[3 * face + 0]]
    b = geo.vertices[geo.indices[3 * face + 1]]
    c = geo.vertices[geo.indices[3 * face + 2]]
    t, b1, b2 = ray_triangle(o, d, a, b, c)
    return t


@wp.func(inline=True)
def face_cross(geo: Geometry, face: int) -> wp.vec3:
    """(b - a) × (c - a): the geometric normal times twice the area, front by the winding
    (counter-clockwise). Its sign tests need no normalisation (edge_candidate)."""
    a = geo.vertices[geo.indices[3 * face + 0]]
    return wp.cross(geo.vertices[geo.indices[3 * face + 1]] - a, geo.vertices[geo.indices[3 * face + 2]] - a)


@wp.func
def face_normal(geo: Geometry, face: int) -> wp.vec3:
    """Geometric normal, from the winding (counter-clockwise is the front)."""
    return wp.normalize(face_cross(geo, face))


@wp.func
def face_area(geo: Geometry, face: int) -> float:
    return 0.5 * wp.length(face_cross(geo, face))


@wp.func
def face_point(geo: Geometry, face: int, b1: float, b2: float) -> wp.vec3:
    a = geo.vertices[geo.indices[3 * face + 0]]
    b = geo.vertices[geo.indices[3 * face + 1]]
    c = geo.vertices[geo.indices[3 * face + 2]]
    return (1.0 - b1 - b2) * a + b1 * b + b2 * c


@wp.func
def shading_normal(geo: Geometry, face: int, b1: float, b2: float) -> wp.vec3:
    """Interpolated vertex normal where the shape is smooth, else the face normal."""
    n_g = face_normal(geo, face)
    if geo.shape_smooth[geo.tri_shape[face]] == 0:
        return n_g
    na = geo.normals[geo.indices[3 * face + 0]]
    nb = geo.normals[geo.indices[3 * face + 1]]
    nc = geo.normals[geo.indices[3 * face + 2]]
    n_s = (1.0 - b1 - b2) * na + b1 * nb + b2 * nc
    return wp.normalize(n_s)


@wp.func
def find_face(geo: Geometry, o: wp.vec3, d: wp.vec3, t_min: float, t_max: float, skip_face: int):
    """First triangle along o + t d with t in (t_min, t_max), other than `skip_face` (the
    surface the ray starts on; a ray meets a planar triangle once, so skipping it is exact).
    Returns (face or -1, t). Not differentiable: the caller recomputes t from the vertices.
    """
    face = int(-1)
    t = float(t_max)
    start = t_min
    searching = int(1)
    while searching == 1:
        q = wp.mesh_query_ray(geo.mesh, o + start * d, d, t_max - start)
        searching = 0
        if q.result:
            if q.face == skip_face:
                start = start + q.t + 1.0e-7 * (geo.scene_scale + start + q.t)
                searching = 1
            else:
                face = q.face
                t = start + q.t
    return face, t


@wp.func_grad(find_face)
def _adj_find_face(geo: Geometry, o: wp.vec3, d: wp.vec3, t_min: float, t_max: float,
                   skip_face: int, adj_face: int, adj_t: float):
    """find_face is detached, so its adjoint is empty. Without this, Warp's adjoint of every
    caller replays the BVH queries again (each adjoint function replays its own forward
    pass, so nested callers multiply them); measured in benchmarks/profile.py."""
    pass


@wp.func
def medium_after(geo: Geometry, face: int, w: wp.vec3, current: int) -> int:
    """Medium a ray in direction w is in after leaving triangle `face` (normals point out)."""
    shape = geo.tri_shape[face]
    if geo.shape_transition[shape] == 0:
        return current
    if wp.dot(face_normal(geo, face), w) < 0.0:
        return geo.shape_interior[shape]
    return geo.shape_exterior[shape]
