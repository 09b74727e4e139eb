"""The path state: what a camera path carries from one scattering event to the next.

`PathState` is one path between two events and `Vertex` the event `bounce` reached
(kernels/volpath.py). Between the launches of a differentiable chain the states live in
`PathStates` arrays (`load_state`, `store_state`), whose float fields require grad: the
adjoint of one launch's outputs is the next (earlier) launch's incoming adjoint
(docs/gradient.md). Paths start at the camera (`camera_state`) or, as the side paths of the
boundary terms, at a scattering vertex (`scattered_state`).
"""
import warp as wp

from .autodiff import detach_v

# Kinds of the Vertex `bounce` reports.
VERTEX_NONE = wp.constant(0)
VERTEX_SURFACE = wp.constant(1)
VERTEX_MEDIUM = wp.constant(2)
VERTEX_ESCAPED = wp.constant(3)   # no vertex: the free flight left the scene

@wp.struct
class PathState:
    """A camera path between two scattering events: all that `bounce` carries from one to
    the next. The MIS fields serve an emitter hit by the next free flight."""
    o: wp.vec3              # the ray of the next free flight
    d: wp.vec3
    beta: wp.vec3           # throughput
    L: wp.vec3              # radiance gathered so far (RGB)
    medium: int             # the medium o lies in (-1: vacuum)
    depth: int              # scattering events behind the path (Mitsuba's depth)
    alive: int
    last_pos: wp.vec3       # MIS: the last scattering position,
    last_pdf: float         # the pdf of the direction sampled there,
    count_direct: int       # and 1 where an emitter hit is not also found by NEE (camera, delta lobe)
    o_face: int             # the triangle o lies on (-1: in a medium, or at the camera)
    rng: wp.uint32


@wp.struct
class Vertex:
    """The scattering vertex one `bounce` reached, for the boundary terms (kernels/boundary.py;
    the other kernels ignore it). It is reported even where the path ends at it."""
    kind: int               # VERTEX_NONE: the path ended before the free flight; VERTEX_ESCAPED:
                            # the flight left the scene; VERTEX_SURFACE; VERTEX_MEDIUM
    pos: wp.vec3
    beta: wp.vec3           # throughput arriving at pos, before the scattering weight (after the
                            # flight's T / p; σs included at a medium vertex)
    flight_beta: wp.vec3    # throughput the free flight started with (Russian roulette's 1/q applied)
    medium: int             # the medium the ray arrived through
    face: int               # -1 in a medium
    depth: int              # the depth before this event


@wp.struct
class PathStates:
    """The state of n camera paths between two differentiable launches: each array is
    (n,), path i = (pixel_begin + i // sample_count, sample_begin + i % sample_count).
    The float arrays require grad: the adjoint of one launch's outputs is the next
    (earlier) launch's incoming adjoint. Field meanings: see `bounce`."""
    o: wp.array(dtype=wp.vec3)
    d: wp.array(dtype=wp.vec3)
    beta: wp.array(dtype=wp.vec3)
    L: wp.array(dtype=wp.vec3)
    last_pos: wp.array(dtype=wp.vec3)
    last_pdf: wp.array(dtype=float)
    medium: wp.array(dtype=int)
    depth: wp.array(dtype=int)
    alive: wp.array(dtype=int)
    count_direct: wp.array(dtype=int)
    o_face: wp.array(dtype=int)
    rng: wp.array(dtype=wp.uint32)


@wp.func
def camera_state(o: wp.vec3, d: wp.vec3, medium: int, rng: wp.uint32) -> PathState:
    """The state of a path that starts at the camera with the ray (o, d)."""
    s = PathState()
    s.o = o
    s.d = d
    s.beta = wp.vec3(1.0)
    s.L = wp.vec3(0.0)
    s.medium = medium
    s.depth = 0
    s.alive = 1
    s.last_pos = detach_v(o)
    s.last_pdf = 0.0
    s.count_direct = 1
    s.o_face = -1
    s.rng = rng
    return s


@wp.func
def scattered_state(x: wp.vec3, w: wp.vec3, medium: int, depth: int, face: int, pdf: float,
                    rng: wp.uint32) -> PathState:
    """The state of a side path that leaves the vertex x (on `face`, -1 in a medium) along w,
    sampled there by the BSDF or phase function with density pdf, after `depth` events."""
    s = camera_state(x, w, medium, rng)
    s.depth = depth
    s.last_pdf = pdf
    s.count_direct = 0
    s.o_face = face
    return s


@wp.func
def load_state(ps: PathStates, i: int) -> PathState:
    """Path i of the arrays ps."""
    s = PathState()
    s.o = ps.o[i]
    s.d = ps.d[i]
    s.beta = ps.beta[i]
    s.L = ps.L[i]
    s.medium = ps.medium[i]
    s.depth = ps.depth[i]
    s.alive = ps.alive[i]
    s.last_pos = ps.last_pos[i]
    s.last_pdf = ps.last_pdf[i]
    s.count_direct = ps.count_direct[i]
    s.o_face = ps.o_face[i]
    s.rng = ps.rng[i]
    return s


@wp.func
def store_state(ps: PathStates, i: int, s: PathState):
    """Writes s as path i of the arrays ps."""
    ps.o[i] = s.o
    ps.d[i] = s.d
    ps.beta[i] = s.beta
    ps.L[i] = s.L
    ps.medium[i] = s.medium
    ps.depth[i] = s.depth
    ps.alive[i] = s.alive
    ps.last_pos[i] = s.last_pos
    ps.last_pdf[i] = s.last_pdf
    ps.count_direct[i] = s.count_direct
    ps.o_face[i] = s.o_face
    ps.rng[i] = s.rng


@wp.func
def event_vertex(kind: int, pos: wp.vec3, s: PathState, flight_beta: wp.vec3, face: int) -> Vertex:
    """The Vertex of kind at pos, reached by the flight of the state s (its throughput, medium
    and depth as the flight left them)."""
    v = Vertex()
    v.kind = kind
    v.pos = pos
    v.beta = s.beta
    v.flight_beta = flight_beta
    v.medium = s.medium
    v.face = face
    v.depth = s.depth
    return v
