"""Derivatives of the image: `gradient` (reverse mode) and `derivative_image` (per pixel).

Both run the same estimator, `kernels.volpath.path_kernel`, in reverse mode (term (A) of
estimator.md). Chunks of pixels are launched on a thread pool; each chunk writes its own
gradient buffers (CPU atomics are plain `+=`, warp-notes.md), and the buffers are summed
in chunk order, so a gradient is deterministic whatever the number of threads. The summed
adjoints of the world-space arrays are then carried to the parameters by the backward
pass of the scene-setup kernels, recorded on a `wp.Tape`.

With `boundary=True`, geometric parameters (shape and sensor poses, vertex positions, fov)
also get terms (B) and (C) (warp_rte.boundary): in `gradient` as adjoints of the world
vertices and camera frame, added to the interior ones before that same backward pass; in
`derivative_image` in forward mode, from the velocities of those arrays.
"""
from __future__ import annotations

import warnings
from concurrent.futures import ThreadPoolExecutor
from typing import Iterable, Sequence

import numpy as np
import warp as wp

from .boundary import BoundaryTerms, velocities
from .boundary import unsupported as unsupported_boundary
from .kernels.volpath import path_kernel
from .render import check_spp_seed, default_threads, make_options, row_chunks, run_chunks
from .scene import Scene
from .upload import DeviceScene

# Fields whose change moves a visibility discontinuity: their derivative has boundary terms
# (B) and (C) of estimator.md besides the interior term.
_GEOMETRIC = {"shape": ("translate", "rotate", "vertex_positions"),
              "sensor": ("translate", "rotate", "fov"),
              "emitter": ("translate", "rotate")}


def _is_geometric(scene: Scene, name: str) -> bool:
    kind = scene.params._lookup(name)[0]
    return name.rsplit(".", 1)[1] in _GEOMETRIC.get(kind, ())


def _check_boundary(scene: Scene, names: Iterable[str], boundary: bool) -> list[str]:
    """The geometric names among `names` (those with boundary terms, when `boundary`).

    Raises for the poses of point and spot lights with boundary=True: their hard shadows
    move discontinuities that are not projections of mesh edges, which warp_rte.boundary
    does not sample."""
    names = list(names)
    if not boundary:
        return []
    bad = unsupported_boundary(scene, names)
    if bad:
        raise ValueError(
            f"boundary=True for {bad}: the boundary terms of a moving point or spot light (its "
            "hard shadow edges) are not available in this version; pass boundary=False for the "
            "interior term (A) alone (it misses the derivative along those shadow edges)")
    geometric = [n for n in names if _is_geometric(scene, n)]
    if geometric and any(e.type in ("point", "spot") for e in scene.emitters):
        warnings.warn(
            f"boundary terms for {geometric}: the hard shadows of point and spot lights are "
            "discontinuities that are not projections of mesh edges; their motion is not "
            "included (area lights and the environment are)", UserWarning, stacklevel=3)
    return geometric


def _edge_counts(spp: int, sppe: int | None, sppse: int | None) -> tuple[int, int]:
    sppe = spp if sppe is None else int(sppe)
    sppse = spp if sppse is None else int(sppse)
    if sppe < 0 or sppse < 0:
        raise ValueError(f"sppe and sppse must be >= 0, got {sppe}, {sppse}")
    return sppe, sppse


def _is_float_array(v) -> bool:
    return isinstance(v, wp.array) and getattr(v.dtype, "_wp_scalar_type_", v.dtype) == wp.float32


def _struct_view(s, with_grads: bool):
    """A struct of the same type whose float arrays are views of the same data.

    With `with_grads`, every view of an array that requires grad gets its own zeroed
    gradient buffer: Warp's adjoint of a struct argument accumulates into the `.grad` of
    the struct's own arrays, so one view per chunk is one gradient buffer per chunk.
    Without, the views carry no gradient at all: a detached copy.
    Returns (struct, {field: (live array, its gradient buffer)}).
    """
    out = s._cls()
    grads = {}
    for name in s._cls.vars:
        v = getattr(s, name)
        if _is_float_array(v):
            view = wp.array(ptr=v.ptr, dtype=v.dtype, shape=v.shape, device=v.device)
            if with_grads and v.requires_grad:
                view.grad = wp.zeros(v.shape, dtype=v.dtype, device=v.device)
                grads[name] = (v, view.grad)
            v = view
        setattr(out, name, v)
    return out, grads


class _Adjoints:
    """One chunk's copies of the path kernel's live inputs, each with its own gradients."""

    def __init__(self, ds: DeviceScene):
        made = [_struct_view(s, True) for s in (ds.geometry, ds.bsdfs, ds.media, ds.emitters, ds.camera)]
        self.structs = [m[0] for m in made]
        self._grads = [g for m in made for g in m[1].values()]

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
            scene.params._lookup(n)     # unknown names raise here, naming the known ones
        self.scene = scene
        self.params = list(params)
        self.device = device
        self.ds = DeviceScene(scene, sensor=sensor, device=device, grad_params=set(params))
        self.tape = wp.Tape()
        with self.tape:
            self.ds.place()
        cam = self.ds.sensor
        self.spp = cam.spp if spp is None else spp
        check_spp_seed(self.spp, seed)
        self.seed = seed
        self.W, self.H = int(cam.width), int(cam.height)
        self.threads = default_threads() if threads is None else int(threads)
        # detached copies of the BSDFs and media, for sampling (no gradient flows into them)
        self.bsdfs_d = _struct_view(self.ds.bsdfs, False)[0]
        self.media_d = _struct_view(self.ds.media, False)[0]

    def adjoint_launch(self, p0: int, p1: int, buf: _Adjoints):
        """A recorded reverse-mode launch of the path kernel over pixels [p0, p1).

        Launching it adds ∂(Σ adj_image · I)/∂(live arrays) into `buf`'s gradients.
        Returns (launch, opt, adj_image): `adj_image` ((p1 - p0,) vec3) may be refilled and
        `opt.pixel_begin` moved (then `launch.set_param_by_name("opt", opt)`) between launches.
        """
        n = p1 - p0
        opt = make_options(self.scene, self.spp, self.seed, p0, differentiable=True)
        img = wp.zeros(n, dtype=wp.vec3, device=self.device)
        adj_img = wp.zeros(n, dtype=wp.vec3, device=self.device)
        g, b, m, e, c = buf.structs
        args = [g, b, self.bsdfs_d, m, self.media_d, e, c, opt]
        # struct adjoints go to the .grad of the structs' own arrays (see _struct_view)
        launch = wp.launch(path_kernel, dim=n, device=self.device, inputs=args, outputs=[img],
                           adj_inputs=args, adj_outputs=[adj_img], adjoint=True, record_cmd=True)
        return launch, opt, adj_img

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
        value = self.scene.params[name]
        if np.ndim(value) == 0:
            return float(np.sum(grad))        # a scalar stored as RGB: sum the channels
        return grad.reshape(np.shape(value)).astype(np.float64)

    def _live_arrays(self):
        for s in (self.ds.geometry, self.ds.bsdfs, self.ds.media, self.ds.emitters, self.ds.camera):
            for name in s._cls.vars:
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
    geometric = _check_boundary(scene, params, boundary)
    D = Differentiator(scene, params, spp, seed, sensor, threads, device)
    adj = np.asarray(image_adjoint, dtype=np.float32)
    if adj.shape != (D.H, D.W, 3):
        raise ValueError(f"image_adjoint has shape {adj.shape}; the film is {(D.H, D.W, 3)}")
    if not np.all(np.isfinite(adj)):
        raise ValueError("image_adjoint contains NaN or inf")
    flat = adj.reshape(-1, 3)
    chunks = [(r0 * D.W, r1 * D.W) for r0, r1 in row_chunks(D.H)]
    bufs: dict[int, _Adjoints] = {}

    def work(p0: int, p1: int) -> None:
        buf = _Adjoints(D.ds)
        if np.any(flat[p0:p1] != 0):         # rows without adjoint contribute nothing
            launch, _, adj_img = D.adjoint_launch(p0, p1, buf)
            adj_img.assign(flat[p0:p1])
            launch.launch()
        bufs[p0] = buf

    run_chunks(work, chunks, threads, progress, "gradient")
    total: dict[int, np.ndarray] = {}
    for p0, _ in chunks:                      # fixed order: deterministic sums
        for live, a in bufs[p0].pairs():
            g = a.numpy()
            total[id(live)] = total[id(live)] + g if id(live) in total else g
    if geometric:
        e, se = _edge_counts(D.spp, sppe, sppse)
        terms = BoundaryTerms(D.ds, geometric, seed, e, se, D.threads)
        for key, g in terms.adjoints(adj).items():
            total[key] = total[key] + g if key in total else g
    return D.leaf_gradients(total)


def derivative_image(scene: Scene, param: str, direction=None, spp: int | None = None,
                     seed: int = 0, boundary: bool = True, sensor: str | None = None,
                     threads: int | None = None, progress: bool = False,
                     device: str = "cpu", sppe: int | None = None,
                     sppse: int | None = None) -> np.ndarray:
    """Per-pixel derivative ∂I/∂π · direction, computed by the estimator (not by finite
    differences): each pixel and channel is one reverse pass of the path kernel.

    direction: required for a vector parameter (same shape as the value); a scalar
    parameter's direction defaults to 1. Returns (H, W, 3) float32.
    With `boundary=True`, a geometric parameter also gets terms (B) and (C), in forward
    mode from the velocities of the world vertices and camera frame (`sppe`, `sppse`: see
    `gradient`). The interior part of a pose is then dotted with the same velocities
    instead of going through the setup tape pixel by pixel (the same numbers, faster).
    """
    geometric = _check_boundary(scene, [param], boundary)
    value = scene.params[param]
    if direction is None:
        if np.ndim(value) != 0:
            raise ValueError(f"{param} has shape {np.shape(value)}: pass a direction of that shape")
        direction = 1.0
    direction = np.asarray(direction, dtype=np.float64)
    if direction.shape != np.shape(value):
        raise ValueError(f"direction has shape {direction.shape}; {param} has shape {np.shape(value)}")
    D = Differentiator(scene, [param], spp, seed, sensor, threads, device)
    leaf = D.ds.leaf(param)[0]
    vel = velocities(D.ds, param, direction) if geometric else None
    n_pix = D.W * D.H
    out = np.zeros((n_pix, 3), np.float32)
    batch = 4 * D.threads
    pool = ThreadPoolExecutor(max_workers=D.threads) if D.threads > 1 else None
    bufs = [_Adjoints(D.ds) for _ in range(batch)]
    launches = [D.adjoint_launch(0, 1, buf) for buf in bufs]
    unit = np.eye(3, dtype=np.float32)
    jobs = [(p, c) for p in range(n_pix) for c in range(3)]
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(jobs), desc="derivative image", unit="px·ch")

    def work(k: int, p: int, c: int) -> None:
        launch, opt, adj_img = launches[k]
        bufs[k].zero()
        adj_img.assign(unit[c:c + 1])
        opt.pixel_begin = p
        launch.set_param_by_name("opt", opt)
        launch.launch()

    try:
        for j0 in range(0, len(jobs), batch):
            part = jobs[j0:j0 + batch]
            if pool is None:
                for k, (p, c) in enumerate(part):
                    work(k, p, c)
            else:
                list(pool.map(lambda a: work(*a), [(k, p, c) for k, (p, c) in enumerate(part)]))
            for k, (p, c) in enumerate(part):
                grads = {id(live): a.numpy() for live, a in bufs[k].pairs()}
                if id(leaf) in grads:       # a parameter the path kernel reads directly
                    g = D.extract(param, grads[id(leaf)])
                elif vel is not None and all(key in vel for key in grads):
                    # a pose with known velocities of the live arrays: J·direction
                    out[p, c] = float(sum(np.sum(g64 * vel[key]) for key, g64 in grads.items()))
                    continue
                else:                       # a pose: through the setup tape, serially
                    g = D.leaf_gradients(grads)[param]
                out[p, c] = float(np.sum(np.asarray(g) * direction))
            if bar is not None:
                bar.update(len(part))
    finally:
        if pool is not None:
            pool.shutdown()
        if bar is not None:
            bar.close()
    out = out.reshape(D.H, D.W, 3)
    if geometric:
        e, se = _edge_counts(D.spp, sppe, sppse)
        terms = BoundaryTerms(D.ds, geometric, seed, e, se, D.threads)
        out = out + terms.derivative_image_from(vel)
    return out
