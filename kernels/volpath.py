"""The volumetric path tracer: one estimator for the image and its interior derivative.

Structure follows Mitsuba 3's `volpath` (depth counting, Russian roulette, next-event
estimation with power-heuristic MIS at surfaces and in media), written so that `wp.Tape`
can differentiate it (docs/warp-notes.md, docs/estimator.md §3):
- every sampling decision uses detached values (`detach_*` of the live ones), and every
  weight is f(π) / p_detached: its derivative is term (A);
- hit points, normals and distances are recomputed from the live vertex arrays;
- `bounce(state) -> (state, vertex)` holds one scattering event of a `PathState`
  (kernels/path_state.py): `roulette`, the free flight, and one of `escape`,
  `medium_event`, `surface_event`. The forward-only render kernel runs it in a dynamic
  loop. The differentiable kernel, `path_segment_kernel`, unrolls it `GRAD_SEGMENT` times
  (a constant loop with an `alive` flag, replayed exactly by the backward pass) and
  carries the path state in and out through `PathStates` arrays, so a path of any depth
  is a chain of launches, each one differentiated (docs/gradient.md).
"""
from typing import Any

import warp as wp

from .autodiff import detach_f, detach_v
from .bsdf import BSDFs, bsdf_delta_weight, bsdf_eval, bsdf_pdf, bsdf_sample
from .camera import Camera, camera_ray
from .emitters import Emitters, area_emitter_pdf, environment_pdf, sample_emitter
from .geometry import Geometry, medium_after, ray_triangle, shading_normal
from .media import Media, albedo_at, exp3, sigma_t_at
from .path_state import (VERTEX_ESCAPED, VERTEX_MEDIUM, VERTEX_NONE, VERTEX_SURFACE, PathState, PathStates,
                         camera_state, event_vertex, load_state, store_state)
from .walk import WALK_ESCAPED, WALK_LOG_PRIMAL, WALK_MEDIUM, FlightSpan, WalkLog, logged_walk
from .medium_nee import equiangular_nee, equiangular_span, medium_nee, transmittance
from .phase import phase_eval, phase_sample
from .sampling import coordinate_system, power_heuristic, to_local, to_world

# Scattering events one differentiable launch unrolls. A gradient of any depth chains
# launches; 4 and 8 ran about as fast, and 4 compiles faster (docs/gradient.md).
GRAD_SEGMENT = 4
wp.set_module_options({"max_unroll": GRAD_SEGMENT})
# Walks one scattering event makes (free flight, next-event transmittance, the equiangular
# sample's transmittance), and so the WalkRecord slots of one path in one differentiable launch.
WALKS_PER_EVENT = wp.constant(3)
WALKS_PER_PATH = wp.constant(WALKS_PER_EVENT * GRAD_SEGMENT)


@wp.struct
class Options:
    max_depth: int          # Mitsuba's max_depth; -1 is given as a large number
    rr_depth: int
    hide_emitters: int
    equiangular: int        # 1: equiangular sampling of NEE in homogeneous media (kernels/medium_nee.py)
    seed: int
    spp: int                # samples per pixel in all (each sample weighs 1 / spp)
    pixel_begin: int        # first pixel (row-major) of this launch
    sample_begin: int       # path_segment_kernel: first sample index of this launch
    sample_count: int       # path_segment_kernel: samples per pixel in this launch
    path_count: int         # path_segment_kernel: paths in this launch
    paths_per_thread: int   # path_segment_kernel: paths a thread


@wp.struct
class PixelCopies:
    """Per-pixel copies of the live arrays one derivative image differentiates
    (warp_rte.derivative_images). Row r of a field is the copy that the paths of
    pixel opt.pixel_begin + r read, so the adjoint that lands in row r is that pixel's alone,
    and one adjoint launch gives every pixel's derivative. A field with no rows (shape
    (0, 1)) is not copied: the paths read the scene's own array. Fields are named
    <struct>_<field> after the scene arrays they copy; `rows` = 0 switches copying off."""
    rows: int
    geo_vertices: wp.array2d(dtype=wp.vec3)
    geo_normals: wp.array2d(dtype=wp.vec3)
    bsdfs_reflectance: wp.array2d(dtype=wp.vec3)
    bsdfs_alpha: wp.array2d(dtype=float)
    bsdfs_eta: wp.array2d(dtype=wp.vec3)
    bsdfs_k: wp.array2d(dtype=wp.vec3)
    bsdfs_specular_reflectance: wp.array2d(dtype=wp.vec3)
    media_sigma_t: wp.array2d(dtype=wp.vec3)
    media_albedo: wp.array2d(dtype=wp.vec3)
    media_scale: wp.array2d(dtype=float)
    media_g: wp.array2d(dtype=float)
    media_density: wp.array2d(dtype=float)
    media_albedo_grid: wp.array2d(dtype=float)
    media_world_to_grid: wp.array2d(dtype=wp.mat44)
    media_albedo_to_grid: wp.array2d(dtype=wp.mat44)
    em_radiance: wp.array2d(dtype=wp.vec3)
    em_position: wp.array2d(dtype=wp.vec3)
    em_frame: wp.array2d(dtype=wp.mat33)
    em_cutoff: wp.array2d(dtype=float)
    em_beam_width: wp.array2d(dtype=float)
    cam_frame: wp.array2d(dtype=wp.vec3)


@wp.func
def row_or(a: wp.array(dtype=Any), rows: wp.array2d(dtype=Any), r: int):
    """Row r of `rows` (an array view), or `a` where `rows` has no rows."""
    if rows.shape[0] > 0:
        return rows[r]
    return a


@wp.func
def read_pixel_copies(pc: PixelCopies, r: int, geo: Geometry, bsdfs: BSDFs, media: Media,
                      em: Emitters, cam: Camera):
    """The scene structs with their arrays replaced by pixel row r of `pc` where copied."""
    geo.vertices = row_or(geo.vertices, pc.geo_vertices, r)
    geo.normals = row_or(geo.normals, pc.geo_normals, r)
    bsdfs.reflectance = row_or(bsdfs.reflectance, pc.bsdfs_reflectance, r)
    bsdfs.alpha = row_or(bsdfs.alpha, pc.bsdfs_alpha, r)
    bsdfs.eta = row_or(bsdfs.eta, pc.bsdfs_eta, r)
    bsdfs.k = row_or(bsdfs.k, pc.bsdfs_k, r)
    bsdfs.specular_reflectance = row_or(bsdfs.specular_reflectance, pc.bsdfs_specular_reflectance, r)
    media.sigma_t = row_or(media.sigma_t, pc.media_sigma_t, r)
    media.albedo = row_or(media.albedo, pc.media_albedo, r)
    media.scale = row_or(media.scale, pc.media_scale, r)
    media.g = row_or(media.g, pc.media_g, r)
    media.density = row_or(media.density, pc.media_density, r)
    media.albedo_grid = row_or(media.albedo_grid, pc.media_albedo_grid, r)
    media.world_to_grid = row_or(media.world_to_grid, pc.media_world_to_grid, r)
    media.albedo_to_grid = row_or(media.albedo_to_grid, pc.media_albedo_to_grid, r)
    em.radiance = row_or(em.radiance, pc.em_radiance, r)
    em.position = row_or(em.position, pc.em_position, r)
    em.frame = row_or(em.frame, pc.em_frame, r)
    em.cutoff = row_or(em.cutoff, pc.em_cutoff, r)
    em.beam_width = row_or(em.beam_width, pc.em_beam_width, r)
    cam.frame = row_or(cam.frame, pc.cam_frame, r)
    return geo, bsdfs, media, em, cam


@wp.func(inline=True)
def roulette(opt: Options, s: PathState) -> PathState:
    """Russian roulette past rr_depth (Mitsuba: survival q = min(max β, 0.95), β ← β / q), and
    the end of the path at max_depth."""
    if s.depth > opt.rr_depth:
        rng = s.rng
        q = wp.min(detach_f(wp.max(wp.max(s.beta[0], s.beta[1]), s.beta[2])), 0.95)
        if wp.randf(rng) >= q:
            s.alive = 0
        else:
            s.beta = s.beta / q
        s.rng = rng
    if s.depth >= opt.max_depth:
        s.alive = 0
    return s


@wp.func
def shows_emitters(opt: Options, depth: int) -> int:
    """0 where emitters seen directly from the camera are hidden (hide_emitters)."""
    return wp.where(depth == 0 and opt.hide_emitters == 1, 0, 1)


@wp.func(inline=True)
def escape(em: Emitters, opt: Options, s: PathState, flight_beta: wp.vec3):
    """The free flight left the scene: environment emission, MIS against NEE. Returns (s, vertex)."""
    if em.env >= 0 and shows_emitters(opt, s.depth) == 1:
        mis = float(1.0)
        if s.count_direct == 0:
            mis = power_heuristic(s.last_pdf, environment_pdf(em))
        s.L = s.L + wp.cw_mul(s.beta, em.radiance[em.env]) * mis
    s.alive = 0
    return s, event_vertex(VERTEX_ESCAPED, s.o, s, flight_beta, -1)


@wp.func(inline=True)
def medium_event(geo: Geometry, media: Media, em: Emitters, opt: Options, log: WalkLog, slot: int,
                 s: PathState, t: float, span: FlightSpan, flight_beta: wp.vec3):
    """A real collision at x = o + t d in a medium: weight σs(x) (the walk gave T / p), NEE,
    and phase sampling with weight fp(π) / fp_detached. Returns (s, vertex)."""
    x = s.o + t * s.d
    wi_view = -s.d                                 # toward the previous vertex
    medium = s.medium
    s.beta = wp.cw_mul(s.beta, wp.cw_mul(albedo_at(media, medium, x), sigma_t_at(media, medium, x)))
    v = event_vertex(VERTEX_MEDIUM, x, s, flight_beta, -1)
    s.depth = s.depth + 1
    if s.depth >= opt.max_depth:
        s.alive = 0
        return s, v
    g = media.g[medium]
    g_d = detach_f(g)
    ptype = media.phase_type[medium]
    rng = s.rng
    nee, rng = medium_nee(geo, media, em, log, slot + 1, x, wi_view, medium, span, t, rng)
    s.L = s.L + wp.cw_mul(s.beta, nee)
    u = wp.vec2(wp.randf(rng), wp.randf(rng))
    wo = phase_sample(ptype, g_d, detach_v(wi_view), u)
    pdf_p = phase_eval(ptype, g_d, detach_v(wi_view), wo)
    fp_wo = phase_eval(ptype, g, wi_view, wo)
    s.beta = s.beta * (fp_wo / pdf_p)
    # MIS state for an emitter hit next: live, like NEE's weight (area_emitter_pdf)
    s.last_pos = x
    s.last_pdf = fp_wo
    s.count_direct = 0
    s.o = x
    s.d = wo
    s.o_face = -1
    s.rng = rng
    return s, v


@wp.func(inline=True)
def surface_event(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options, log: WalkLog,
                  slot: int, s: PathState, face: int, flight_beta: wp.vec3):
    """A surface hit, recomputed from the live vertices: emission of a hit emitter (MIS
    against NEE), NEE, and BSDF sampling. Returns (s, vertex)."""
    t, b1, b2 = ray_triangle(s.o, s.d, geo.vertices[geo.indices[3 * face + 0]],
                             geo.vertices[geo.indices[3 * face + 1]], geo.vertices[geo.indices[3 * face + 2]])
    x = s.o + t * s.d
    wi_view = -s.d
    n_s = shading_normal(geo, face, b1, b2)
    shape = geo.tri_shape[face]
    v = event_vertex(VERTEX_SURFACE, x, s, flight_beta, face)
    # emission of a hit emitter (one-sided)
    e = geo.shape_emitter[shape]
    if e >= 0 and shows_emitters(opt, s.depth) == 1:
        if wp.dot(n_s, wi_view) > 0.0:
            mis = float(1.0)
            if s.count_direct == 0:
                mis = power_heuristic(s.last_pdf, area_emitter_pdf(geo, em, e, face, s.last_pos, x, n_s))
            s.L = s.L + wp.cw_mul(s.beta, em.radiance[e]) * mis
    b = geo.shape_bsdf[shape]
    frame = coordinate_system(n_s)
    wi_loc = to_local(frame, wi_view)
    rng = s.rng
    # next-event estimation: fs|cos| · Le G / p · T · w_mis
    if s.depth + 1 < opt.max_depth:
        wl, dist, le_w, pdf_l, rng = sample_emitter(geo, em, x, rng)
        wl_loc = to_local(frame, wl)
        f = bsdf_eval(bsdfs, b, wi_loc, wl_loc)
        if le_w[0] + le_w[1] + le_w[2] > 0.0 and f[0] + f[1] + f[2] > 0.0:
            T, rng = transmittance(geo, media, log, slot + 1, x, wl, dist,
                                   medium_after(geo, face, detach_v(wl), s.medium), face, rng)
            mis = float(1.0)
            if pdf_l > 0.0:
                mis = power_heuristic(pdf_l, bsdf_pdf(bsdfs, b, wi_loc, wl_loc))   # live, as pdf_l
            s.L = s.L + wp.cw_mul(wp.cw_mul(s.beta, f), wp.cw_mul(T, le_w)) * mis
    # BSDF sampling: weight f(π)|cos| / p_detached
    u_lobe = wp.randf(rng)
    u = wp.vec2(wp.randf(rng), wp.randf(rng))
    bs = bsdf_sample(bsdfs, b, detach_v(wi_loc), u_lobe, u)
    bs.wo = detach_v(bs.wo)
    bs.pdf = detach_f(bs.pdf)
    s.rng = rng
    if bs.pdf <= 0.0:
        s.alive = 0
        return s, v
    wo = to_world(coordinate_system(detach_v(n_s)), bs.wo)
    if bs.delta == 1:
        # a deterministic direction: follows the live normal and live wi
        bs_live = bsdf_sample(bsdfs, b, wi_loc, u_lobe, u)
        wo = to_world(frame, bs_live.wo)
        s.beta = wp.cw_mul(s.beta, bsdf_delta_weight(bsdfs, b, wi_loc, bs_live.wo, bs.lobe)) / bs.pdf
        s.last_pdf = bs.pdf            # unused: count_direct = 1
    else:
        wo_loc = to_local(frame, wo)
        s.beta = wp.cw_mul(s.beta, bsdf_eval(bsdfs, b, wi_loc, wo_loc)) / bs.pdf
        s.last_pdf = bsdf_pdf(bsdfs, b, wi_loc, wo_loc)     # live MIS state, as for media
    s.medium = medium_after(geo, face, detach_v(wo), s.medium)
    s.depth = s.depth + 1
    s.last_pos = x
    s.count_direct = bs.delta
    s.o = x
    s.d = wo
    s.o_face = face
    return s, v


@wp.func
def bounce(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options, log: WalkLog,
           s: PathState):
    """One step of the path s: from its ray (o, d) to the next scattering event and past it.
    Returns (the state after the event, the Vertex it reached).

    Callers call it for live paths only (s.alive = 1). The event's free flight, its
    next-event walk and its equiangular sample's walk are slots 3 (depth mod GRAD_SEGMENT)
    + 0, 1, 2 of `log` (logged_walk): distinct for the GRAD_SEGMENT events of a launch.
    """
    s = roulette(opt, s)
    flight_beta = s.beta
    if s.alive == 0:
        return s, event_vertex(VERTEX_NONE, s.o, s, flight_beta, -1)
    # free flight to the next event through null interfaces: β ← β T / p, and the
    # equiangular sample of direct light in its first medium segment
    slot = WALKS_PER_EVENT * (s.depth % GRAD_SEGMENT)
    rng = s.rng
    outcome, face, t, medium, logw, span, rng = logged_walk(geo, media, log, slot, s.o, s.d, s.medium, s.o_face,
                                                            1.0e30, 1, rng)
    span = equiangular_span(media, wp.where(s.depth + 1 < opt.max_depth, opt.equiangular, 0), span)
    if span.medium >= 0:
        ea, rng = equiangular_nee(geo, media, em, log, slot + 2, s.o, s.d, span, rng)
        s.L = s.L + wp.cw_mul(s.beta, ea)
    s.beta = wp.cw_mul(s.beta, exp3(logw))
    s.medium = medium
    s.rng = rng
    # the event: its outputs are bounce's (not replayed in bounce's adjoint, see below)
    if outcome == WALK_ESCAPED:
        s, v = escape(em, opt, s, flight_beta)
        return s, v
    if outcome == WALK_MEDIUM:
        s, v = medium_event(geo, media, em, opt, log, slot, s, t, span, flight_beta)
        return s, v
    s, v = surface_event(geo, bsdfs, media, em, opt, log, slot, s, face, flight_beta)
    return s, v


# The events' outputs are bounce's outputs, so in bounce's adjoint nothing reads them: their
# replay there would only repeat the forward pass that their own adjoints replay again
# (docs/warp-notes.md, "Every level of nesting replays").
for _event in (escape, medium_event, surface_event):
    _event.skip_replay = True

# The same bounce, force-inlined, for the forward-only dynamic loop of `radiance`: an
# inlined call copies none of the scene structs (several KB a call when it is not).
bounce_inlined = wp.func(bounce.func, name="bounce_inlined", inline=True)


@wp.func
def film_sample(cam: Camera, seed: int, pixel: int, s: int):
    """Random state and film point of sample s of a pixel (box filter over the pixel):
    (x, y, rng), in pixels."""
    rng = wp.rand_init(int(wp.rand_init(seed, pixel)), s)
    x = float(pixel % cam.width) + wp.randf(rng)
    y = float(pixel / cam.width) + wp.randf(rng)
    return x, y, rng


@wp.func
def camera_sample(cam: Camera, opt: Options, pixel: int, s: int) -> PathState:
    """The state of sample s of a pixel at the camera."""
    x, y, rng = film_sample(cam, opt.seed, pixel, s)
    o, d = camera_ray(cam, x, y)
    return camera_state(o, d, cam.medium, rng)


@wp.func
def primal_log() -> WalkLog:
    """The WalkLog of forward-only kernels (WALK_LOG_PRIMAL)."""
    log = WalkLog()
    log.mode = WALK_LOG_PRIMAL
    return log


@wp.func
def radiance(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, opt: Options, s: PathState):
    """Primal radiance estimate arriving at s.o from direction -s.d: the path s on to its end
    (forward only, dynamic loop). Used for camera paths and for the side paths of boundary
    terms (`camera_state`, `scattered_state`). Returns (L (RGB), rng)."""
    log = primal_log()                             # forward only: nothing recorded or differentiated
    while s.alive == 1:
        s, v = bounce_inlined(geo, bsdfs, media, em, opt, log, s)
    return s.L, s.rng


# radiance, force-inlined into the render kernel's loop over samples: one call a sample
# otherwise copies the scene structs.
radiance_inlined = wp.func(radiance.func, name="radiance_inlined", inline=True)


@wp.kernel(enable_backward=False)
def render_kernel(geo: Geometry, bsdfs: BSDFs, media: Media, em: Emitters, cam: Camera,
                  opt: Options, image: wp.array(dtype=wp.vec3)):
    """Forward-only: one thread per pixel from pixel_begin on, all spp samples.

    image: (pixels of this launch,) mean radiance per pixel.
    """
    tid = wp.tid()
    pixel = opt.pixel_begin + tid
    acc = wp.vec3(0.0)
    for s in range(opt.spp):
        L, rng = radiance_inlined(geo, bsdfs, media, em, opt, camera_sample(cam, opt, pixel, s))
        acc = acc + L
    image[tid] = acc / float(opt.spp)


def _path_segment_kernel(forward_only: bool):
    """`path_segment_kernel` (forward_only = False) or `path_forward_kernel` (True), made
    from one Python function: they differ only in how they run the GRAD_SEGMENT events."""

    def path_segment(geo: Geometry, bsdfs: BSDFs, media: Media,
                     em: Emitters, cam: Camera, opt: Options, first: int,
                     s_in: PathStates, s_out: PathStates, pc: PixelCopies, log: WalkLog):
        for j in range(opt.paths_per_thread):
            i = wp.tid() * opt.paths_per_thread + j
            if i < opt.path_count:
                log.base = i * WALKS_PER_PATH
                if pc.rows > 0:
                    geo, bsdfs, media, em, cam = read_pixel_copies(pc, i / opt.sample_count, geo, bsdfs,
                                                                   media, em, cam)
                if first == 1:
                    s = camera_sample(cam, opt, opt.pixel_begin + i / opt.sample_count,
                                      opt.sample_begin + i % opt.sample_count)
                else:
                    s = load_state(s_in, i)
                if wp.static(forward_only):
                    # a dynamic loop of the inlined bounce: no struct copies, one copy of the code
                    k = int(0)
                    while k < GRAD_SEGMENT and s.alive == 1:
                        s, v = bounce_inlined(geo, bsdfs, media, em, opt, log, s)
                        k = k + 1
                else:
                    # unrolled, which Warp's adjoint replays exactly; bounce out of line (compile time)
                    for k in range(GRAD_SEGMENT):
                        if s.alive == 1:    # an ended path costs nothing more (structs are passed by value)
                            s, v = bounce(geo, bsdfs, media, em, opt, log, s)
                store_state(s_out, i, s)

    name = "path_forward_kernel" if forward_only else "path_segment_kernel"
    return wp.kernel(path_segment, name=name, enable_backward=not forward_only)


path_segment_kernel = _path_segment_kernel(False)
path_segment_kernel.__doc__ = """Differentiable: GRAD_SEGMENT scattering events of `opt.paths_per_thread` camera paths
a thread (path i = tid * paths_per_thread + j < opt.path_count).

first = 1: the paths start at the camera (s_in is not read); else they go on from
s_in. Writes the state after the last event to s_out (alive = 0 once a path ends; its
L is then final). The chain of launches runs forward with `path_forward_kernel` until no
path is alive, then this kernel with adjoint=True in reverse order (warp_rte.differentiate):
term (A) for paths of any depth.
With pc.rows > 0 each path reads its pixel's copies of the differentiated arrays
(PixelCopies): a derivative image in one adjoint launch a channel.
The forward launch records its walks in `log` (WALK_LOG_WRITE, WALKS_PER_PATH slots a
path) and the adjoint launch replays them (WALK_LOG_READ) instead of walking again.
The loop over a thread's paths is dynamic, which the adjoint replays correctly: its
body carries nothing from one path to the next. Several paths a thread, because each
thread copies the launch's structs (several KB, twice in the adjoint) before it starts.
"""
path_forward_kernel = _path_segment_kernel(True)
path_forward_kernel.__doc__ = """Forward-only: the same GRAD_SEGMENT events as path_segment_kernel, with the same
values, run by the inlined bounce in a dynamic loop (S1: 0.97 -> 0.89 us a sample against the
differentiable kernel's forward code, which calls bounce out of line). It writes the walk
records that the adjoint launches of path_segment_kernel replay."""
