"""The linear map ℓ of the boundary terms, and the points it is linear in.

Every boundary contribution is an RGB weight W (a primal Monte Carlo quantity) times a scalar
ℓ that is *linear* in the velocities of world-space points (kernels/boundary.py). A launch
evaluates ℓ (MODE_FORWARD: the velocities are given) or its transpose (MODE_REVERSE: the
pixel adjoints are given), reading and writing one `Linear` struct, with the options of
`BoundaryOptions`.

Shading points move too: with sampling detached, a camera path's vertices are functions of
the parameters. A path travels as `Segment`s (a ray with its tangents, `camera_segment` for
the first) ending at `MovingVertex`es (`moving_vertex`: the Vertex `bounce` reported, with
its distance along the segment and, forward, its tangent).
"""
import warp as wp

from .bsdf import BSDFs
from .camera import Camera, camera_ray
from .constants import BSDF_CONDUCTOR, BSDF_DIELECTRIC
from .geometry import Geometry, face_normal, ray_triangle, shading_normal
from .tangents import camera_ray_tangent, hit_tangent
from .path_state import VERTEX_MEDIUM, VERTEX_SURFACE, Vertex

MODE_FORWARD = wp.constant(0)
MODE_REVERSE = wp.constant(1)


@wp.struct
class BoundaryOptions:
    mode: int               # MODE_FORWARD | MODE_REVERSE
    seed: int
    spp: int                # camera paths per pixel for the vertex terms (sppse)
    edge_samples: int       # edge samples per path vertex
    pixel_begin: int
    cam_moves: int          # 1: the camera frame moves
    emitters_move: int      # 1: an area emitter's vertices move (NEE flow)
    eps: float              # angular offset of the side rays
    eps_px: float           # film offset of the camera side rays (pixels)
    offset: float           # distance of x_D⁻ before the surface, for term (C)
    do_vertex_edges: int    # term (B) at path vertices: bit 1 surfaces, bit 2 media
    do_c: int               # term (C)
    n_camera: int           # camera edge samples in all (sppe · pixels)
    sample_begin: int       # first camera edge sample of this launch
    film_w: int
    film_h: int
    light_frac: float       # share of edge samples guided toward the emitters' cones
    max_vertices: int       # reverse mode: scratch entries a thread (a longer path is
                            # counted in stats[1]; the host runs it again with more)


@wp.struct
class Linear:
    """The linear map ℓ that a launch evaluates (forward) or transposes (reverse), and its
    counters. V: world vertices; the camera frame is (4,), as Camera.frame."""
    moves: wp.array(dtype=int)            # (V,) 1 where a world vertex moves
    vel: wp.array(dtype=wp.vec3)          # (V,) forward: the vertices' velocities
    cam_vel: wp.array(dtype=wp.vec3)      # (4,) forward: the camera frame's velocity
    adj: wp.array(dtype=wp.vec3)          # reverse: pixel adjoints (path kernel: the launch's
                                          # pixels; camera edges: all pixels)
    image: wp.array(dtype=wp.vec3)        # forward: ∂I/∂π·direction, pixels as for adj
    g_vertices: wp.array(dtype=wp.vec3)   # (V,) reverse: ∂loss/∂(world vertices)
    g_frame: wp.array(dtype=wp.vec3)      # (4,) reverse: ∂loss/∂(camera frame)
    stats: wp.array(dtype=int)            # (2,) [0] samples dropped for a non-finite weight (or an
                                          # unsettled slab solve, kernels/refraction.py),
                                          # [1] paths longer than the scratch (reverse)


@wp.struct
class Segment:
    """One free flight of a camera path as a function of the parameters (sampling
    detached): the ray o + t d, its tangents (forward mode) and the path state at its start."""
    o: wp.vec3
    d: wp.vec3
    o_dot: wp.vec3
    d_dot: wp.vec3
    moving: int         # 1 if the ray moves (the camera, or a moving surface behind it)
    face: int           # the face the ray starts on, -1: none
    medium: int
    depth: int
    beta: wp.vec3       # throughput before the free flight, Russian roulette's 1/q applied


@wp.struct
class MovingVertex:
    """The vertex that ends a Segment, as `bounce` reports it, with its dependence on the
    parameters: y = o + t d on the live triangle (surface), at a fixed t (medium)."""
    kind: int           # VERTEX_SURFACE | VERTEX_MEDIUM | VERTEX_ESCAPED
    y: wp.vec3
    beta: wp.vec3       # throughput arriving at y
    medium: int         # the medium the ray arrived through
    face: int
    depth: int
    n_s: wp.vec3        # shading normal (surface)
    t: float            # distance along the segment (1e30: escaped)
    t_dot: float        # forward: ṫ
    y_dot: wp.vec3      # forward: ẏ, the next segment's ȯ
    moving: int         # 1 if y moves (its segment, or its face)
    adj: wp.vec3        # reverse: adjoint of the path's radiance (pixel adjoint / spp)


@wp.func
def face_moves(geo: Geometry, moves: wp.array(dtype=int), face: int) -> int:
    """How many of the face's vertices move (0: the face is static)."""
    return moves[geo.indices[3 * face + 0]] + moves[geo.indices[3 * face + 1]] + moves[geo.indices[3 * face + 2]]


@wp.func
def segment_hit_tangent(geo: Geometry, vel: wp.array(dtype=wp.vec3), seg: Segment, face: int, t: float):
    """Tangents (ṫ, ẋ) of the hit x = o + t d of seg's ray on the live triangle `face`."""
    ia = geo.indices[3 * face + 0]
    ib = geo.indices[3 * face + 1]
    ic = geo.indices[3 * face + 2]
    return hit_tangent(seg.o, seg.d, geo.vertices[ia], geo.vertices[ib], geo.vertices[ic], t,
                       seg.o_dot, seg.d_dot, vel[ia], vel[ib], vel[ic])


@wp.func
def camera_segment(cam: Camera, bopt: BoundaryOptions, lin: Linear, fx: float, fy: float) -> Segment:
    """The first segment of a camera path: the camera ray through film point (fx, fy),
    with its tangents when the camera moves (forward mode)."""
    seg = Segment()
    o, d = camera_ray(cam, fx, fy)
    seg.o = o
    seg.d = d
    seg.o_dot = wp.vec3(0.0)
    seg.d_dot = wp.vec3(0.0)
    if bopt.mode == MODE_FORWARD and bopt.cam_moves == 1:
        o_dot, d_dot = camera_ray_tangent(cam, lin.cam_vel, fx, fy)
        seg.o_dot = o_dot
        seg.d_dot = d_dot
    seg.moving = bopt.cam_moves
    return seg


@wp.func
def mirror_turn(geo: Geometry, bsdfs: BSDFs, face: int, d_in: wp.vec3, d_out: wp.vec3, v: wp.vec3) -> wp.vec3:
    """R v if a camera path turned from d_in to d_out by a mirror reflection at `face`, a
    flat face of a smooth (delta) BSDF: d_out = R d_in, R = I - 2 n nᵀ, so that the next
    direction moves as ḋ_out = R ḋ_in (the face standing still), and in reverse its adjoint
    goes back as Rᵀ = R. Else 0: the next direction was sampled (held fixed), or refracted
    (held fixed too: warp_rte.mirrors.limits)."""
    zero = wp.vec3(0.0)
    if face < 0:
        return zero
    s = geo.tri_shape[face]
    bt = bsdfs.type[geo.shape_bsdf[s]]
    if (bt != BSDF_CONDUCTOR and bt != BSDF_DIELECTRIC) or geo.shape_smooth[s] == 1:
        return zero
    n = face_normal(geo, face)
    if wp.length(d_in - 2.0 * wp.dot(n, d_in) * n - d_out) > 1.0e-4:
        return zero
    return v - 2.0 * wp.dot(n, v) * n


@wp.func
def moving_vertex(geo: Geometry, lin: Linear, mode: int, seg: Segment, vtx: Vertex, adj: wp.vec3) -> MovingVertex:
    """The Vertex `bounce` reported at the end of seg, as a function of the parameters:
    on a surface t = t(o, d, live triangle), in a medium t fixed; ẏ = ȯ + ṫ d + t ḋ."""
    kind = vtx.kind
    face = vtx.face
    y = vtx.pos
    v = MovingVertex()
    v.kind = kind
    v.y = y
    v.beta = vtx.beta
    v.medium = vtx.medium
    v.face = face
    v.depth = vtx.depth
    v.n_s = wp.vec3(0.0, 0.0, 1.0)
    v.t = 1.0e30
    v.t_dot = 0.0
    v.y_dot = wp.vec3(0.0)
    v.moving = seg.moving
    v.adj = adj
    if kind == VERTEX_SURFACE:
        t, b1, b2 = ray_triangle(seg.o, seg.d, geo.vertices[geo.indices[3 * face + 0]],
                                 geo.vertices[geo.indices[3 * face + 1]], geo.vertices[geo.indices[3 * face + 2]])
        v.t = t
        v.n_s = shading_normal(geo, face, b1, b2)
        if face_moves(geo, lin.moves, face) > 0:
            v.moving = 1
        if mode == MODE_FORWARD and v.moving == 1:
            t_dot, y_dot = segment_hit_tangent(geo, lin.vel, seg, face, t)
            v.t_dot = t_dot
            v.y_dot = y_dot
    elif kind == VERTEX_MEDIUM:
        v.t = wp.dot(y - seg.o, seg.d)
        v.y_dot = seg.o_dot + v.t * seg.d_dot
    return v
