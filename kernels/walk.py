"""Walks along a ray through media and index-matched interfaces: free flight and
transmittance, with their derivatives, recorded for the adjoint launch.

Differentiation (docs/warp-notes.md): the tracking loops are dynamic, so nothing that carries
gradient may be carried from one iteration to the next. Every weight of the walk along one
ray is therefore accumulated as a *sum of logarithms*; the caller takes `exp` of the sum.
Warp's adjoint of a dynamic loop replays the body with loop-carried values at their
*updated* values (measured: a sum of g(prev), prev the previous iteration's index, came
out as a sum of g(prev + 1); a segment's -σt length got the next segment's medium). So:
- a homogeneous segment's log weight is detached in the loop, which records the segment's
  medium and length; after the loop, `logged_walk` adds -(σt(π) - σt_detached) · length
  for each segment (zero in value, the derivative of -σt length, docs/estimator.md (A));
- in a heterogeneous medium the tracking terms stay live in the loop, at live points
  x = o + t d with t detached (the spatial form of (A)). The tracking loop is written out
  in `walk_loop`: in a function, even only its body, Warp's adjoint replays it with the
  wrong random numbers (tests/test_parameters_fd.py). It reads the segment's medium from a
  copy taken at the top of the iteration (`m_seg`): the adjoint runs the tracking loop
  after replaying the whole outer iteration, when `medium` holds the next segment's
  (tests/test_walk_records.py);
- the distances to the crossed faces depend on the loop-carried face index, so they are
  detached in the loop and their motion is added after it: a segment boundary b between
  media with extinction σ⁻ and σ⁺ contributes (σ⁺(x_b) - σ⁻(x_b)) (b(π) - b_detached) to
  the log weight (zero in value; its derivative is ∂T/∂b = -σ T at each end of each
  segment).
- Warp's adjoint of code *after* a dynamic loop, in the same function, sees the loop's
  variables at their initial values (measured); returned from a call, they are
  recomputed. So the loop is a function of its own, `walk_loop`.
The loop records the first MAX_LIVE_CROSSINGS crossings and WALK_SEGMENTS segments; later
ones are found again after it, one by one (`nth_crossing`): a dynamic `for k in
range(...)` loop whose body depends only on k and the walk's inputs replays correctly in
the adjoint (measured), so every crossing and segment is differentiated.

A differentiable launch records each walk (`WalkRecord`, `WalkLog`) and its adjoint
launch replays the record instead of walking again (docs/gradient.md, "Recorded walks").
"""
import warp as wp

from .autodiff import detach_f, detach_v
from .constants import MEDIUM_HOMOGENEOUS
from .geometry import Geometry, face_distance, find_face, medium_after
from .grids import unit_cube_span
from .media import Media, exp3, log3, mean3, medium_sigma, sigma_t_at

# Crossings of index-matched interfaces a walk records in its loop; any later ones are
# found again after it (nth_crossing), which costs O(k) BVH queries for the k-th.
MAX_LIVE_CROSSINGS = wp.constant(4)
STUCK_CROSSINGS = wp.constant(1024)   # a ray that crosses more is stuck in coplanar faces
crossing_faces = wp.types.vector(length=4, dtype=int)      # (MAX_LIVE_CROSSINGS,) face or -1
crossing_jumps = wp.types.matrix(shape=(4, 3), dtype=float)  # a row per crossing: σ⁺ - σ⁻ (RGB)
WALK_SEGMENTS = wp.constant(5)          # segments of a walk with MAX_LIVE_CROSSINGS crossings
segment_media = wp.types.vector(length=5, dtype=int)       # (WALK_SEGMENTS,) medium or -1
segment_lengths = wp.types.vector(length=5, dtype=float)   # (WALK_SEGMENTS,) weighted length

# What `walk` does with its WalkLog.
WALK_LOG_OFF = wp.constant(0)      # walk, record nothing
WALK_LOG_WRITE = wp.constant(1)    # walk, write a WalkRecord to walks_out[slot] (forward only)
WALK_LOG_READ = wp.constant(2)     # replay walks_in[slot] instead of walking, where it has one
WALK_LOG_PRIMAL = wp.constant(3)   # walk, record nothing (forward only)
# Forward-only modes (WRITE, PRIMAL) leave out the terms after the walk's loop that are
# zero in value and carry its derivative: the adjoint launch, in READ or OFF, has them.


@wp.struct
class FlightSpan:
    """The first segment of a walk inside a medium, [t_a, t_b] along its ray (detached),
    entered across face_a (-1: the ray starts in it): equiangular sampling's span
    (kernels/medium_nee.py). medium = -1: none (a vacuum walk, or a heterogeneous medium)."""
    t_a: float
    t_b: float
    face_a: int
    medium: int


@wp.struct
class WalkRecord:
    """What a walk found, for the adjoint launch to replay without walking again
    (`walk`, docs/gradient.md "Recorded walks"): 104 bytes."""
    outcome: int                   # WALK_*; -1: not replayable, the adjoint walks again
    face: int
    t: float
    rng: wp.uint32                 # the random state after the walk
    n_cross: int
    c_face: crossing_faces
    logw: wp.vec3                  # the log weight's value
    seg_medium: segment_media      # medium of each segment (-1: vacuum)
    seg_length: segment_lengths    # the length each segment's weight -σt length was taken over
    span: FlightSpan


@wp.struct
class WalkLog:
    """The walk records of one differentiable launch: slot base + j is the j-th walk of the
    path whose slots start at `base` (kernels/volpath.py sets it per path). Two arrays,
    so that no kernel reads an array it writes (docs/warp-notes.md, array overwrites)."""
    mode: int                                 # WALK_LOG_*
    base: int
    walks_out: wp.array(dtype=WalkRecord)     # WALK_LOG_WRITE: (paths x walks a path,)
    walks_in: wp.array(dtype=WalkRecord)      # WALK_LOG_READ: the forward launch's records



# ----------------------------------------------------------------- walking along a ray
# Outcomes of `walk`.
WALK_ESCAPED = wp.constant(0)    # left the scene (free-flight mode)
WALK_SURFACE = wp.constant(1)    # stopped at a non-null surface (blocked, in transmittance mode)
WALK_MEDIUM = wp.constant(2)     # a real collision in a medium (free-flight mode)
WALK_REACHED = wp.constant(3)    # reached t_max unblocked (transmittance mode)


@wp.func
def flight_pdf(media: Media, m: int, length: float, collided: int) -> float:
    """The detached pdf of a free flight over `length` in homogeneous medium m, one RGB
    channel chosen uniformly (`homogeneous_flight`): passed, P_d = mean_c exp(-σt_c,d length);
    collided at the end, p_d = mean_c σt_c,d exp(-σt_c,d length)."""
    sig_d = detach_v(sigma_t_at(media, m, wp.vec3(0.0)))
    tr_d = exp3(-sig_d * length)
    if collided == 1:
        tr_d = wp.cw_mul(tr_d, sig_d)
    return mean3(tr_d)


@wp.func
def segment_log_weight(media: Media, m: int, length: float, sampled: int,
                       collided: int):
    """log of the weight of one homogeneous segment of detached `length` (the motion of its
    ends is added by `walk`):
      transmittance mode:        log T(π),  T = exp(-σt length)  (docs/estimator.md (A): ∂T = -T Σt)
      free flight, passed:       log T(π) - log P_d,  P_d = mean_c exp(-σt_c,d length)
      free flight, collided:     log T(π) - log p_d,  p_d = mean_c σt_c,d exp(-σt_c,d length)
        (spectral MIS over the channel that was used to sample; σs is applied by the caller)
    Heterogeneous segments are weighted inside `walk` by the null-collision loop.
    Returns the log weight (RGB, differentiable in the medium's parameters).
    """
    logw = -sigma_t_at(media, m, wp.vec3(0.0)) * length    # a homogeneous σt does not depend on x
    if sampled == 1:
        logw = logw - wp.vec3(wp.log(wp.max(flight_pdf(media, m, length, collided), 1.0e-30)))
    return logw


@wp.func
def moving_end(geo: Geometry, face: int, o: wp.vec3, d: wp.vec3) -> float:
    """b(π) - b_detached for the distance b to `face` along o + t d: exactly zero in value,
    with the derivative ∂b. Subtracting the *same* computation detached keeps it exactly
    zero: subtracting the loop's own distance to the face, which rounds differently, left
    a residue of ~1e-7 that σt = 1e8 turned into a factor exp(±10) (issue: reliability)."""
    b = face_distance(geo, face, o, d)
    return b - detach_f(b)


@wp.func
def boundary_log_weight(geo: Geometry, face: int, o: wp.vec3, d: wp.vec3,
                        jump: wp.vec3) -> wp.vec3:
    """jump · (b(π) - b_detached): zero in value, the derivative of the log transmittance for
    a crossing of `face` where σt jumps by `jump` (-1: no crossing)."""
    if face < 0:
        return wp.vec3(0.0)
    return jump * moving_end(geo, face, o, d)


@wp.func(inline=True)
def homogeneous_flight(media: Media, m: int, o_d: wp.vec3, t_cur: float, t_end: float,
                       face: int, sampled: int, rng: wp.uint32):
    """One segment [t_cur, t_end] of a walk in homogeneous medium m (detached distances).
    Free flight samples a distance with one RGB channel chosen uniformly.
    Returns (log weight (`segment_log_weight`), collided (1: a real collision at t_col),
    t_col, the weighted length (0: no weight, on escaping), rng)."""
    collided = int(0)
    t_col = t_end
    if sampled == 1:
        sig_d = detach_v(sigma_t_at(media, m, o_d))
        c = wp.min(int(wp.randf(rng) * 3.0), 2)
        s = -wp.log(1.0 - wp.randf(rng)) / wp.max(sig_d[c], 1.0e-30)
        if t_cur + s < t_end:
            collided = 1
            t_col = t_cur + s
    length = float(0.0)
    logw = wp.vec3(0.0)
    if collided == 1 or face >= 0 or sampled == 0:
        length = t_col - t_cur
        logw = segment_log_weight(media, m, length, sampled, collided)
    return logw, collided, t_col, length, rng


@wp.func
def no_span() -> FlightSpan:
    """The FlightSpan of a walk that met no homogeneous medium (or of a point no walk reached)."""
    span = FlightSpan()
    span.medium = -1
    return span


@wp.func(inline=True)
def segment_end(geo: Geometry, face: int, sampled: int, d_d: wp.vec3, medium: int):
    """The end of a walk's segment at `face` where nothing in the medium ended it: the walk
    escapes or reaches t_max (face = -1), stops at a non-null surface, or goes on across an
    index-matched interface. Returns (outcome, -1 where it goes on; the face it stopped at,
    -1: none; the medium after the face)."""
    if face < 0:
        return wp.where(sampled == 1, WALK_ESCAPED, WALK_REACHED), -1, medium
    if geo.shape_null[geo.tri_shape[face]] == 0:
        return WALK_SURFACE, face, medium
    return -1, -1, medium_after(geo, face, d_d, medium)


@wp.func(inline=True)
def walk_loop(geo: Geometry, media: Media,
              o: wp.vec3, d: wp.vec3, medium: int, start_face: int, t_max: float, sampled: int,
              rng: wp.uint32):
    """The dynamic loop of `walk` (t_max detached: walk differentiates the end; traps: the
    module docstring). Returns walk's outputs, the first MAX_LIVE_CROSSINGS crossings (face
    or -1, jump of σt), their number, the segments' media and weighted lengths, whether a
    WalkRecord can replay the walk (homogeneous segments only, at most MAX_LIVE_CROSSINGS
    crossings), and the FlightSpan. Its body stays in one piece: the tracking loop must be
    written out (module docstring), and the segment records, the span or the crossing
    records moved into functions made renders 2-9 % slower (aggregates copied and selected
    at every segment, measured against 5fc38e2)."""
    o_d = detach_v(o)
    d_d = detach_v(d)
    logw = wp.vec3(0.0)
    outcome = int(-1)
    t_cur = float(0.0)        # detached distance of the current segment's start
    skip = start_face
    face_out = int(-1)
    t_out = float(t_max)
    n_cross = int(0)
    c_face = crossing_faces(-1, -1, -1, -1)
    c_jump = crossing_jumps()
    seg_medium = segment_media(-1, -1, -1, -1, -1)
    seg_length = segment_lengths()
    replayable = int(1)
    span = no_span()
    span_found = int(0)
    while outcome < 0:
        m_seg = medium          # this segment's medium (see the tracking below)
        face, t_hit = find_face(geo, o_d, d_d, t_cur, t_max, skip)
        t_end = wp.where(face < 0 and sampled == 1, 1.0e30, t_hit)     # detached end of this segment
        if medium >= 0 and span_found == 0:
            span_found = 1
            if media.type[medium] == MEDIUM_HOMOGENEOUS:
                span.t_a = t_cur
                span.t_b = t_end
                span.face_a = wp.where(n_cross > 0, skip, -1)
                span.medium = medium
        length = float(-1.0)    # the weighted length of a homogeneous segment; -1: not one
        if medium >= 0:
            if media.type[medium] == MEDIUM_HOMOGENEOUS:
                w, collided, t_col, length, rng = homogeneous_flight(media, medium, o_d, t_cur, t_end,
                                                                     face, sampled, rng)
                outcome = wp.where(collided == 1, WALK_MEDIUM, outcome)
                t_out = wp.where(collided == 1, t_col, t_out)
                logw = logw + detach_v(w)          # its derivative: after the loop (logged_walk)
            else:
                # delta (sampled) / ratio (transmittance) tracking, majorant μ: written out, reads m_seg;
                # only in the grid's box, where σt can be nonzero (docs/estimator.md §3.5)
                replayable = 0
                mu = wp.max(media.majorant[m_seg], 1.0e-30)
                g0, g1 = unit_cube_span(media.world_to_grid[m_seg], o_d, d_d)
                t = wp.max(t_cur, g0)
                t_stop = wp.min(t_end, g1)
                tracking = int(1)
                while tracking == 1:
                    t = t - wp.log(1.0 - wp.randf(rng)) / mu
                    if t >= t_stop:
                        tracking = 0
                    else:
                        sig = sigma_t_at(media, m_seg, o + t * d)
                        sig_d = detach_v(sigma_t_at(media, m_seg, o_d + t * d_d))
                        if sampled == 0:
                            # ratio tracking: T *= 1 - σt/μ
                            if 1.0 - mean3(sig_d) / mu <= 1.0e-12:
                                outcome = WALK_SURFACE     # transmittance 0
                                tracking = 0
                            else:
                                logw = logw + log3(wp.vec3(1.0) - sig / mu)
                        else:
                            p_real = mean3(sig_d) / mu
                            if wp.randf(rng) < p_real:
                                # real collision: weight 1 / (μ P_real); σs applied by the caller
                                logw = logw - wp.vec3(wp.log(mu * p_real))
                                outcome = WALK_MEDIUM
                                t_out = t
                                tracking = 0
                            else:
                                # null collision: weight (μ - σt(π)) / (μ (1 - P_real))
                                logw = logw + log3((wp.vec3(mu) - sig) / (mu * (1.0 - p_real)))
        # the segment's medium and weighted length: any segment in the last slot, elsewhere only
        # homogeneous ones (a write in every tracking walk cost its adjoint 10 %, density grid)
        seg = wp.min(n_cross, WALK_SEGMENTS - 1)
        if length >= 0.0 or seg == WALK_SEGMENTS - 1:
            seg_medium[seg] = medium
            seg_length[seg] = wp.max(length, 0.0)
        if outcome < 0:
            outcome, face_out, m_next = segment_end(geo, face, sampled, d_d, medium)
            t_out = wp.where(face_out >= 0, t_hit, t_out)
            if outcome < 0:
                # cross the index-matched interface
                if n_cross < MAX_LIVE_CROSSINGS:
                    x_c = o_d + t_hit * d_d
                    c_face[n_cross] = face
                    c_jump[n_cross] = detach_v(medium_sigma(media, m_next, x_c) - medium_sigma(media, medium, x_c))
                medium = m_next
                n_cross = n_cross + 1
                outcome = wp.where(n_cross > STUCK_CROSSINGS, WALK_SURFACE, outcome)   # stuck in coplanar faces
        t_cur = t_hit
        skip = face
    replayable = wp.where(n_cross > MAX_LIVE_CROSSINGS, 0, replayable)
    return (outcome, face_out, t_out, medium, logw, rng, c_face, c_jump, n_cross,
            seg_medium, seg_length, replayable, span)


@wp.func
def nth_crossing(geo: Geometry, media: Media, o: wp.vec3, d: wp.vec3, medium: int,
                 start_face: int, t_max: float, k: int):
    """The k-th (from 0) index-matched crossing of the walk along o + t d (all detached)
    from `medium` and `start_face`: its face, the jump σ⁺ - σ⁻ there, and the segment that
    ends there (its medium and length). It follows the same crossings as walk_loop, which
    only counted it, so that walk can differentiate its motion, and the -σt length of
    the segment before it, with k as the only loop-carried input."""
    t_cur = float(0.0)
    skip = start_face
    face_k = int(-1)
    jump_k = wp.vec3(0.0)
    medium_k = int(-1)
    length_k = float(0.0)
    n = int(0)
    while n <= k:
        face, t_hit = find_face(geo, o, d, t_cur, t_max, skip)
        m_next = medium_after(geo, face, d, medium)
        if n == k:
            x_c = o + t_hit * d
            face_k = face
            jump_k = medium_sigma(media, m_next, x_c) - medium_sigma(media, medium, x_c)
            medium_k = medium
            length_k = t_hit - t_cur
        medium = m_next
        t_cur = t_hit
        skip = face
        n = n + 1
    return face_k, jump_k, medium_k, length_k


@wp.func_grad(nth_crossing)
def _adj_nth_crossing(geo: Geometry, media: Media, o: wp.vec3, d: wp.vec3, medium: int,
                      start_face: int, t_max: float, k: int, adj_face: int, adj_jump: wp.vec3,
                      adj_medium: int, adj_length: float):
    """Detached: an empty adjoint, so that the adjoint of walk does not replay its queries."""
    pass


@wp.func(inline=True)
def segment_derivative(media: Media, m: int, length: float) -> wp.vec3:
    """-(σt(π) - σt_detached) · length for a segment of detached `length` in medium m (0 in
    vacuum and in heterogeneous media, whose weights are live in the tracking loop): zero
    in value, with the derivative of the segment's -σt length; the other terms of
    `segment_log_weight` are detached."""
    if m < 0:
        return wp.vec3(0.0)
    if media.type[m] != MEDIUM_HOMOGENEOUS:
        return wp.vec3(0.0)
    sig = sigma_t_at(media, m, wp.vec3(0.0))
    return -(sig - detach_v(sig)) * length


@wp.func(inline=True)
def replay_walk(media: Media, rec: WalkRecord):
    """walk_loop's outputs (but `replayable`) from a WalkRecord, without walking: the
    recorded values, and the σt jumps at the crossings recomputed from the segments'
    media as walk_loop computed them (homogeneous media: σt does not depend on x)."""
    c_jump = crossing_jumps()
    x = wp.vec3(0.0)
    for k in range(MAX_LIVE_CROSSINGS):
        if k < rec.n_cross:
            c_jump[k] = detach_v(medium_sigma(media, rec.seg_medium[k + 1], x)
                                 - medium_sigma(media, rec.seg_medium[k], x))
    return (rec.outcome, rec.face, rec.t, rec.seg_medium[rec.n_cross], rec.logw, rec.rng,
            rec.c_face, c_jump, rec.n_cross, rec.seg_medium, rec.seg_length, rec.span)


@wp.func(inline=True)
def logged_walk(geo: Geometry, media: Media, log: WalkLog, slot: int,
                o: wp.vec3, d: wp.vec3, medium: int, start_face: int, t_max: float, sampled: int,
                rng: wp.uint32):
    """`walk`, which records itself in `log` (WALK_LOG_WRITE) or is replayed from the
    record (WALK_LOG_READ) at slot log.base + slot.

    Why: Warp's adjoint of a function replays its forward code, at every level of nesting,
    so the adjoint launch of the path kernel ran each walk's BVH queries and tracking
    about five times (docs/gradient.md). Replayed from its record, a walk costs a read.
    Returns walk's outputs with, before rng, the walk's FlightSpan.
    """
    medium_start = medium
    i = log.base + slot
    replay = int(0)
    if log.mode == WALK_LOG_READ:
        if log.walks_in[i].outcome >= 0:
            replay = 1
    if replay == 1:
        (outcome, face_out, t_out, medium, logw, rng, c_face, c_jump, n_cross,
         seg_medium, seg_length, span) = replay_walk(media, log.walks_in[i])
    else:
        (outcome, face_out, t_out, medium, logw, rng, c_face, c_jump, n_cross,
         seg_medium, seg_length, replayable, span) = walk_loop(geo, media, o, d, medium, start_face,
                                                                   detach_f(t_max), sampled, rng)
        if log.mode == WALK_LOG_WRITE:
            rec = WalkRecord()
            rec.outcome = wp.where(replayable == 1, outcome, -1)
            rec.face = face_out
            rec.t = t_out
            rec.rng = rng
            rec.n_cross = n_cross
            rec.c_face = c_face
            rec.logw = detach_v(logw)
            rec.seg_medium = seg_medium
            rec.seg_length = seg_length
            rec.span = span
            log.walks_out[i] = rec
    if log.mode == WALK_LOG_PRIMAL or log.mode == WALK_LOG_WRITE:
        return outcome, face_out, t_out, medium, logw, span, rng   # forward only: the terms below are 0
    o_d = detach_v(o)
    d_d = detach_v(d)
    # ---------------- outside the loop (see the module docstring): the derivative of each
    # homogeneous segment's -σt length, and the motion of the segment ends (all zero in value)
    for k in range(wp.min(n_cross, WALK_SEGMENTS - 1) + 1):    # dynamic, summed linearly
        logw = logw + segment_derivative(media, seg_medium[k], seg_length[k])
    for j in range(MAX_LIVE_CROSSINGS):
        logw = logw + boundary_log_weight(geo, c_face[j], o, d, c_jump[j])
    for k in range(MAX_LIVE_CROSSINGS, wp.min(n_cross, STUCK_CROSSINGS)):   # crossings past those
        face_k, jump_k, medium_k, length_k = nth_crossing(geo, media, o_d, d_d, medium_start,
                                                          start_face, detach_f(t_max), k)
        logw = logw + boundary_log_weight(geo, face_k, o, d, jump_k)
        logw = logw + segment_derivative(media, medium_k, length_k)   # segment k, not in seg_*
    if medium >= 0:
        sig_end = detach_v(medium_sigma(media, medium, o_d + t_out * d_d))
        if outcome == WALK_SURFACE and face_out >= 0:
            logw = logw - sig_end * moving_end(geo, face_out, o, d)     # the end is a surface
        elif outcome == WALK_REACHED:
            logw = logw - sig_end * (t_max - detach_f(t_max))                    # the end is t_max
    return outcome, face_out, t_out, medium, logw, span, rng


@wp.func(inline=True)
def walk(geo: Geometry, media: Media,
         o: wp.vec3, d: wp.vec3, medium: int, start_face: int, t_max: float, sampled: int,
         rng: wp.uint32):
    """Follow the ray o + t d from t = 0 through index-matched (null) interfaces.

    start_face: the triangle the origin lies on (-1 for a point inside a medium); it is
    never hit again, and crossed interfaces likewise.

    sampled = 1: free-flight sampling; stops at a real collision in a medium, at the first
                 non-null surface, or on escaping.
    sampled = 0: transmittance to t_max; stops at t_max or at a blocking surface.
    Returns (outcome, face, t (detached distance of the event), medium at the event,
    log weight (RGB, differentiable), rng).
    """
    outcome, face, t, m, logw, span, rng = logged_walk(geo, media, WalkLog(), 0, o, d, medium, start_face,
                                                          t_max, sampled, rng)
    return outcome, face, t, m, logw, rng
