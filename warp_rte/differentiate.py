"""Derivatives of the image in reverse mode: `gradient`, and the `Differentiator` that
warp_rte.derivative_images runs per pixel.

Both run the same estimator, `kernels.volpath.path_segment_kernel`, in reverse mode (term
(A), docs/gradient.md): a chain of launches of GRAD_SEGMENT scattering events each, run
forward until every path has ended, then backward in reverse order, so that the gradient
differentiates paths of the same depth as the render. Chunks of pixels are launched on a
thread pool; each chunk writes its own
gradient buffers (CPU atomics are plain `+=`, docs/warp-notes.md), and the buffers are summed
in chunk order, so a gradient is deterministic whatever the number of threads. The summed
adjoints of the world-space arrays are then carried to the parameters by the backward
pass of the scene-setup kernels, recorded on a `wp.Tape`.

With `boundary=True`, geometric parameters (shape and sensor poses, vertex positions, fov)
also get terms (B) and (C) (warp_rte.boundary): in `gradient` as adjoints of the world
vertices and camera frame, added to the interior ones before that same backward pass; in
warp_rte.derivative_images in forward mode, from the velocities of those arrays.
"""
from __future__ import annotations

import threading
import warnings
from typing import Iterable, Sequence

import numpy as np
import warp as wp

from .boundary import BoundaryTerms
from .kernels.bsdf import BSDFs
from .kernels.camera import Camera
from .kernels.emitters import Emitters
from .kernels.geometry import Geometry
from .kernels.media import Media
from .kernels.walk import WALK_LOG_OFF, WALK_LOG_PRIMAL, WALK_LOG_READ, WALK_LOG_WRITE, WalkLog, WalkRecord
from .kernels.path_state import PathStates
from .kernels.volpath import WALKS_PER_PATH, PixelCopies, path_forward_kernel, path_segment_kernel
from .launch import default_threads, row_chunks, run_tasks
from .mirrors import limits as mirror_limits
from .piercings import piercing_pairs
from .render import INT32_MAX, check_film, check_finite_result, check_spp_seed, is_int, make_options
from .scene import Scene
from .upload import DeviceScene

# Fields whose change moves a visibility discontinuity: their derivative has boundary terms
# (B) and (C) of docs/estimator.md besides the interior term.
# Camera paths one chain of launches carries at most (pixels x samples): bounds the memory
# of the stored path states, (segments + 1) x 152 bytes a path, whatever spp is.
SAMPLES_PER_LAUNCH = 4096
# Paths one thread of the path kernel follows (path_segment_kernel says why).
PATHS_PER_THREAD = 64
# Memory one worker's chain may spend on walk records (kernels/walk.py, WalkRecord): the
# launches of a chain past it walk again in their adjoint instead of replaying the record.
# 4096 paths take 5.1 MB a launch, so 13 launches (52 scattering events) are recorded.
WALK_LOG_BYTES = 64 << 20

_GEOMETRIC = {"shape": ("translate", "rotate", "vertex_positions"),
              "sensor": ("translate", "rotate", "fov"),
              "emitter": ("translate", "rotate")}


def _is_geometric(scene: Scene, name: str) -> bool:
    kind = scene.params.entry(name)[0]
    return name.rsplit(".", 1)[1] in _GEOMETRIC.get(kind, ())


def _check_boundary(scene: Scene, names: Iterable[str], boundary: bool) -> list[str]:
    """The geometric names among `names` (those with boundary terms, when `boundary`).

    Warns, naming each limit, where the boundary terms of this scene still miss something
    (`_limits_hit`)."""
    names = list(names)
    if not boundary:
        return []
    geometric = [n for n in names if _is_geometric(scene, n)]
    if geometric:
        for limit in _limits_hit(scene, geometric):
            warnings.warn(f"derivative of {geometric}: {limit}", UserWarning, stacklevel=3)
    return geometric


def _limits_hit(scene: Scene, geometric: list[str]) -> list[str]:
    """What the derivatives of the moving geometry `geometric` still miss in this scene
    (README, "Not covered"), one sentence each; empty where nothing is missed."""
    index = {id(sh): s for s, sh in enumerate(scene.shapes)}
    moving = {index[id(obj)] for kind, obj, _ in map(scene.params.entry, geometric) if kind == "shape"}
    cuts = [f"the shapes {a!r} and {b!r} cut through each other: the line where they meet is no "
            "mesh edge, and the boundary terms miss its motion, in the image and as seen from moving "
            "surfaces" for a, b in piercing_pairs(scene)]
    return mirror_limits(scene, moving) + cuts


def _edge_counts(spp: int, sppe: int | None, sppse: int | None, pixels: int) -> tuple[int, int]:
    """sppe and sppse (default spp) as ints in [0, 2^31 - 1], with sppe · pixels, the index
    of the last camera edge sample, in the kernels' 32-bit range too."""
    sppe = spp if sppe is None else sppe
    sppse = spp if sppse is None else sppse
    for name, v in (("sppe", sppe), ("sppse", sppse)):
        if not is_int(v) or not (0 <= v <= INT32_MAX):
            raise ValueError(f"{name} must be an integer in [0, 2^31 - 1], got {v!r}")
    if sppe * pixels > INT32_MAX:
        raise ValueError(f"sppe = {sppe} camera edge samples for each of {pixels} pixels makes "
                         f"{sppe * pixels}; at most 2^31 - 1 = {INT32_MAX} are supported")
    return int(sppe), int(sppse)


def _is_float_array(v) -> bool:
    return isinstance(v, wp.array) and getattr(v.dtype, "_wp_scalar_type_", v.dtype) == wp.float32


def _scene_structs(ds: DeviceScene) -> list:
    """(struct type, instance) of each scene struct the path kernel reads, in its order."""
    return [(Geometry, ds.geometry), (BSDFs, ds.bsdfs), (Media, ds.media), (Emitters, ds.emitters),
            (Camera, ds.camera)]


def _struct_view(cls, s):
    """A struct of type `cls` (that of `s`) whose float arrays are views of s's, each view
    of an array that requires grad with its own zeroed gradient buffer: Warp's adjoint of a
    struct argument accumulates into the `.grad` of the struct's own arrays, so one view
    per chunk is one gradient buffer per chunk.
    Returns (struct, {field: (live array, its gradient buffer)}).
    """
    out = cls()
    grads = {}
    for name in cls.vars:
        v = getattr(s, name)
        if _is_float_array(v):
            view = wp.array(ptr=v.ptr, dtype=v.dtype, shape=v.shape, device=v.device)
            if v.requires_grad:
                view.grad = wp.zeros(v.shape, dtype=v.dtype, device=v.device)
                grads[name] = (v, view.grad)
            v = view
        setattr(out, name, v)
    return out, grads


def _threads(opt) -> int:
    """Threads of a path_segment_kernel launch."""
    return -(-opt.path_count // opt.paths_per_thread)


_STATE_FLOATS = ("o", "d", "beta", "L", "last_pos", "last_pdf")


def _path_states(n: int, device: str) -> tuple[PathStates, wp.array]:
    """Path states of n paths, and one float array that holds the gradients of all their
    float fields (see PathStates), so that one call zeroes them."""
    st = PathStates()
    sizes = {name: wp.types.type_size(PathStates.vars[name].type.dtype) for name in _STATE_FLOATS}
    grads = wp.zeros(n * sum(sizes.values()), dtype=float, device=device)
    offset = 0
    for name, var in PathStates.vars.items():
        a = wp.zeros(n, dtype=var.type.dtype, device=device)
        if name in sizes:
            a.grad = wp.array(ptr=grads.ptr + 4 * offset, dtype=var.type.dtype, shape=n, device=device)
            offset += n * sizes[name]
        setattr(st, name, a)
    return st, grads


class _ChainArrays:
    """One worker thread's path states and walk records for chains of launches, reused
    by all the chains and chunks the thread runs (chains on one thread run one after the
    other). Fresh arrays for every chunk cost more than the launches of a short chain:
    allocating twelve arrays cost 0.27 ms, and the first writes to fresh walk records
    fault in their pages (S1: 520 ns a sample)."""

    def __init__(self, device: str):
        self.device = device
        self._states: dict[tuple[int, int], tuple[PathStates, wp.array]] = {}
        self._walk_logs: dict[tuple[int, int], tuple[WalkLog, WalkLog]] = {}

    def states(self, k: int, n: int) -> PathStates:
        """The k-th path states of a chain of n paths (its contents are the last chain's)."""
        if (k, n) not in self._states:
            self._states[k, n] = _path_states(n, self.device)
        return self._states[k, n][0]

    def zero_state_grads(self, k: int, n: int) -> None:
        self._states[k, n][1].zero_()

    def walk_logs(self, k: int, n: int) -> tuple[WalkLog, WalkLog]:
        """(the forward launch's, the adjoint launch's) WalkLog of launch k of a chain of
        n paths: one record array, written by the one and read by the other; past the
        chain's WALK_LOG_BYTES, no records (WALK_LOG_PRIMAL, WALK_LOG_OFF)."""
        if (k, n) not in self._walk_logs:
            slots = n * WALKS_PER_PATH
            record = (k + 1) * slots * wp.types.type_size_in_bytes(WalkRecord) <= WALK_LOG_BYTES
            walks = wp.empty(slots if record else 0, dtype=WalkRecord, device=self.device)
            empty = wp.empty(0, dtype=WalkRecord, device=self.device)
            logs = []
            for mode, out, inp in ((WALK_LOG_WRITE if record else WALK_LOG_PRIMAL, walks, empty),
                                   (WALK_LOG_READ if record else WALK_LOG_OFF, empty, walks)):
                log = WalkLog()
                log.mode = mode
                log.base = 0
                log.walks_out = out
                log.walks_in = inp
                logs.append(log)
            self._walk_logs[k, n] = (logs[0], logs[1])
        return self._walk_logs[k, n]


class _Adjoints:
    """One chunk's (or one worker's) copies of the path kernel's live inputs, each with its
    own gradients, and the launches recorded with them, kept from one chain of launches to
    the next. Path states and walk records come from `chain`, the worker thread's
    (Differentiator.chain_arrays)."""

    def __init__(self, ds: DeviceScene, chain: _ChainArrays, copies: PixelCopies | None = None,
                 copies_of: dict[str, tuple[wp.array, np.ndarray]] | None = None):
        made = [_struct_view(cls, s) for cls, s in _scene_structs(ds)]
        self.structs = [m[0] for m in made]
        self._grads = [g for m in made for g in m[1].values()]
        self.copies = no_copies(ds.device) if copies is None else copies
        self.copies_of = copies_of or {}      # derivative_image: {field: (rows array, velocity)}
        self.chain = chain
        self.launches: dict[tuple[int, int, bool], wp.Launch] = {}   # see Differentiator._launch

    def zero(self) -> None:
        for _, g in self._grads:
            g.zero_()

    def pairs(self):
        """(live array, this chunk's gradient of it) for every array that needs a gradient."""
        return list(self._grads)


class Differentiator:
    """Reverse-mode passes of the path kernel over one scene, for a set of parameters."""

    def __init__(self, scene: Scene, params: Sequence[str], spp: int | None, seed: int,
                 sensor: str | None, threads: int | None, device: str):
        for n in params:
            scene.params.entry(n)       # unknown names raise here, naming the known ones
        self.scene = scene
        self.params = list(params)
        self._shapes = {n: np.shape(scene.params[n]) for n in self.params}
        self.device = device
        self.ds = DeviceScene(scene, sensor=sensor, device=device, grad_params=set(params))
        self.tape = wp.Tape()
        with self.tape:
            self.ds.place()
        cam = self.ds.sensor
        self.spp = cam.spp if spp is None else spp
        check_spp_seed(self.spp, seed)
        self.seed = seed
        self.W, self.H = check_film(cam.width, cam.height, cam.id)
        self.threads = default_threads() if threads is None else int(threads)
        self._chains: dict[int, _ChainArrays] = {}
        self._chains_lock = threading.Lock()

    def chain_arrays(self) -> _ChainArrays:
        """The calling worker thread's _ChainArrays, made at its first call."""
        with self._chains_lock:
            return self._chains.setdefault(threading.get_ident(), _ChainArrays(self.device))

    def trace(self, p0: int, p1: int, s0: int, count: int, buf: _Adjoints) -> list:
        """Forward launches of the path kernel for pixels [p0, p1), samples [s0, s0 + count)
        of each, until every path has ended. Returns (opt, states): states[k + 1] is the
        state after launch k (states[0] is a placeholder: launch 0 starts at the camera)."""
        n = (p1 - p0) * count
        opt = make_options(self.scene, self.spp, self.seed, p0, s0, count)
        opt.path_count = n
        opt.paths_per_thread = PATHS_PER_THREAD
        states = [buf.chain.states(0, 1)]           # a placeholder: launch 0 starts at the camera
        while True:
            self._launch(buf, opt, len(states) - 1, n, adjoint=False)
            states.append(buf.chain.states(len(states), n))
            if not states[-1].alive.numpy().any():
                return opt, states

    def backprop(self, opt, states: list, adj_paths: np.ndarray, buf: _Adjoints) -> None:
        """Add ∂(Σ adj_paths · L)/∂(live arrays) into `buf`'s gradients: the adjoint
        launches of `trace`'s chain, last first. adj_paths: (paths, 3) adjoint of each
        path's radiance (the pixel's adjoint / spp)."""
        n = len(states[-1].L)
        for k in range(1, len(states)):       # states[0], the placeholder, is never read
            buf.chain.zero_state_grads(k, n)
        states[-1].L.grad.assign(adj_paths)
        for k in range(len(states) - 2, -1, -1):
            self._launch(buf, opt, k, n, adjoint=True)

    def accumulate(self, p0: int, p1: int, adj_pixels: np.ndarray, buf: _Adjoints) -> None:
        """Add ∂(Σ adj_pixels · I)/∂(live arrays) over pixels [p0, p1) into `buf`'s
        gradients, in batches of at most SAMPLES_PER_LAUNCH paths. adj_pixels: (p1 - p0, 3)."""
        count = max(1, min(self.spp, SAMPLES_PER_LAUNCH // (p1 - p0)))
        for s0 in range(0, self.spp, count):
            c = min(count, self.spp - s0)
            opt, states = self.trace(p0, p1, s0, c, buf)
            self.backprop(opt, states, np.repeat(adj_pixels / self.spp, c, axis=0), buf)

    def _launch(self, buf: _Adjoints, opt, k: int, n: int, adjoint: bool) -> None:
        """Launch k of a chain of n paths (forward, or its adjoint), from buf's states.

        The launch is recorded once per (k, n, adjoint) in `buf` and launched again with
        new options: packing the arguments costs more than a short launch runs."""
        key = (k, n, adjoint)
        cmd = buf.launches.get(key)
        if cmd is None:
            g, b, m, e, c = buf.structs
            s_in = buf.chain.states(0, 1) if k == 0 else buf.chain.states(k, n)
            # struct adjoints go to the .grad of the structs' own arrays (see _struct_view)
            log = buf.chain.walk_logs(k, n)[1 if adjoint else 0]
            args = [g, b, m, e, c, opt, int(k == 0), s_in, buf.chain.states(k + 1, n), buf.copies, log]
            kernel = path_segment_kernel if adjoint else path_forward_kernel   # same values
            cmd = wp.launch(kernel, dim=_threads(opt), device=self.device, inputs=args,
                            adj_inputs=args if adjoint else [], adjoint=adjoint, record_cmd=True)
            buf.launches[key] = cmd
        else:
            cmd.set_param_by_name("opt", opt)
        cmd.launch()

    def leaf_gradients(self, live_adjoints: dict[int, np.ndarray]) -> dict[str, np.ndarray | float]:
        """Carry adjoints of the live arrays (by id) to the parameters, through the tape."""
        self.tape.zero()
        for live in self._live_arrays():
            if id(live) in live_adjoints:
                live.grad.assign(live_adjoints[id(live)])
        self.tape.backward()
        return {name: self.extract(name, self.ds.leaf(name)[0].grad.numpy()) for name in self.params}

    def extract(self, name: str, leaf_grad: np.ndarray) -> np.ndarray | float:
        """The gradient of parameter `name`, shaped like its value, from its array's gradient."""
        _, i0, count = self.ds.leaf(name)
        grad = leaf_grad[i0:i0 + count]
        shape = self._shapes[name]
        if shape == ():
            return float(np.sum(grad))        # a scalar stored as RGB: sum the channels
        return grad.reshape(shape).astype(np.float64)

    def _live_arrays(self):
        for cls, s in _scene_structs(self.ds):
            for name in cls.vars:
                v = getattr(s, name)
                if isinstance(v, wp.array) and v.requires_grad:
                    yield v


def gradient(scene: Scene, image_adjoint: np.ndarray, params: Sequence[str],
             spp: int | None = None, seed: int = 0, boundary: bool = True,
             sensor: str | None = None, threads: int | None = None, progress: bool = False,
             device: str = "cpu", sppe: int | None = None,
             sppse: int | None = None) -> dict[str, np.ndarray | float]:
    """∂loss/∂π for every name in `params`, in one backward pass.

    image_adjoint: (H, W, 3) ∂loss/∂I. Returns {name: gradient}, each shaped like
    `scene.params[name]` (a float for scalars). `boundary=False` keeps only term (A).
    With `boundary=True`, geometric parameters get terms (B) and (C) (warp_rte.boundary):
    `sppe` camera edge samples per pixel and `sppse` edge-sampling camera paths per pixel
    (both default to spp); their adjoints of the world vertices and camera frame join the
    interior ones in the same backward pass.
    """
    if isinstance(params, str):
        raise TypeError(f"params must be a list of parameter names, got the string {params!r} "
                        f"(write [{params!r}])")
    geometric = _check_boundary(scene, params, boundary)
    D = Differentiator(scene, params, spp, seed, sensor, threads, device)
    e, se = _edge_counts(D.spp, sppe, sppse, D.W * D.H)
    adj = np.asarray(image_adjoint, dtype=np.float32)
    if adj.shape != (D.H, D.W, 3):
        raise ValueError(f"image_adjoint has shape {adj.shape}; the film is {(D.H, D.W, 3)}")
    if not np.all(np.isfinite(adj)):
        raise ValueError("image_adjoint contains NaN or inf")
    flat = adj.reshape(-1, 3)
    chunks = [(r0 * D.W, r1 * D.W) for r0, r1 in row_chunks(D.H)]

    def work(chunk: tuple[int, int]) -> _Adjoints:
        p0, p1 = chunk
        buf = _Adjoints(D.ds, D.chain_arrays())
        if np.any(flat[p0:p1] != 0):         # rows without adjoint contribute nothing
            D.accumulate(p0, p1, flat[p0:p1], buf)
        return buf

    total: dict[int, np.ndarray] = {}
    for buf in run_tasks(work, chunks, threads, progress, "gradient"):   # chunk order: deterministic sums
        for live, a in buf.pairs():
            g = a.numpy()
            total[id(live)] = total[id(live)] + g if id(live) in total else g
    if geometric:
        terms = BoundaryTerms(D.ds, geometric, seed, e, se, D.threads)
        for key, g in terms.adjoints(adj).items():
            total[key] = total[key] + g if key in total else g
    grads = D.leaf_gradients(total)
    for name, g in grads.items():
        check_finite_result(np.asarray(g), f"gradient by {name}")
    return grads


def no_copies(device: str, fresh: bool = False) -> PixelCopies:
    """A PixelCopies with no rows: the path kernel reads the scene's arrays (`gradient`)."""
    if not fresh and device in _EMPTY_COPIES:
        return _EMPTY_COPIES[device]
    pc = PixelCopies()
    pc.rows = 0
    for name in PixelCopies.vars:
        if name != "rows":
            setattr(pc, name, wp.zeros((0, 1), dtype=PixelCopies.vars[name].type.dtype, device=device))
    if not fresh:
        _EMPTY_COPIES[device] = pc
    return pc


_EMPTY_COPIES: dict[str, PixelCopies] = {}
