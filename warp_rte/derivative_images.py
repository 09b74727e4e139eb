"""Derivative images: ∂I/∂π · direction for every pixel, by the estimator itself.

Term (A) runs the gradient's chain of launches (warp_rte.differentiate) with each pixel's
paths reading their own copies of the live arrays the parameter moves
(`kernels.volpath.PixelCopies`): one forward chain and one adjoint chain per channel for a
chunk of pixels, and pixel p's derivative is the adjoint of its copy dotted with the arrays'
velocity (docs/gradient.md, "Derivative images"). An RGB coefficient that the estimator
uses channel by channel (`channel_separable`) needs one adjoint chain for all three
channels. Terms (B) and (C) run in forward mode from the same velocities (warp_rte.boundary).
"""
from __future__ import annotations

import numpy as np
import warp as wp

from .boundary import BoundaryTerms, velocities
from .differentiate import (SAMPLES_PER_LAUNCH, Differentiator, _Adjoints, _check_boundary, _edge_counts,
                            no_copies)
from .kernels.volpath import PixelCopies
from .launch import run_tasks
from .render import check_finite_result
from .scene import Scene
from .upload import DeviceScene

# Bytes of pixel copies (values and gradients) one worker may hold.
PIXEL_COPY_BYTES = 256 * 2**20


def derivative_image(scene: Scene, param: str, direction=None, spp: int | None = None,
                     seed: int = 0, boundary: bool = True, sensor: str | None = None,
                     threads: int | None = None, progress: bool = False,
                     device: str = "cpu", sppe: int | None = None,
                     sppse: int | None = None) -> np.ndarray:
    """Per-pixel derivative ∂I/∂π · direction, computed by the estimator (not by finite
    differences). Returns (H, W, 3) float32.

    direction: required for a vector parameter (same shape as the value); a scalar
    parameter's direction defaults to 1.
    Term (A) takes one adjoint launch per channel for a chain of pixels: each pixel's paths
    read their own copies of the live arrays the parameter moves (`PixelCopies`), and
    pixel p's derivative is Σ_k ∂I_p/∂x_k · ẋ_k over the adjoint of its copy, with ẋ the
    velocity of the live arrays (`pixel_tangents`). With `boundary=True`, a geometric
    parameter also gets terms (B) and (C), in forward mode from the same velocities of the
    world vertices and camera frame (`sppe`, `sppse`: see `gradient`).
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
    if not np.all(np.isfinite(direction)):
        raise ValueError(f"direction {direction.tolist()} for {param} contains NaN or inf")
    D = Differentiator(scene, [param], spp, seed, sensor, threads, device)
    e, se = _edge_counts(D.spp, sppe, sppse, D.W * D.H)
    vel = velocities(D.ds, param, direction)    # the world arrays' velocities, float64 placement
    tangents = pixel_tangents(D, param, direction, vel)
    channels = [None] if channel_separable(scene, param, tangents) else [0, 1, 2]
    n_pix = D.W * D.H
    out = np.zeros((n_pix, 3), np.float64)
    row_bytes = sum(2 * live.capacity for live, _ in tangents.values())   # a row's values and gradients
    rows = max(1, min(n_pix, SAMPLES_PER_LAUNCH // min(D.spp, SAMPLES_PER_LAUNCH),
                      PIXEL_COPY_BYTES // max(row_bytes, 1)))
    chunks = [(p, min(p + rows, n_pix)) for p in range(0, n_pix, rows)]

    def work(chunk: tuple[int, int], buf: _Adjoints) -> None:
        p0, p1 = chunk
        count = max(1, min(D.spp, SAMPLES_PER_LAUNCH // (p1 - p0)))
        for s0 in range(0, D.spp, count):
            c = min(count, D.spp - s0)
            opt, states = D.trace(p0, p1, s0, c, buf)
            for ch in channels:                    # an adjoint chain a channel, or one for all
                for rows_arr, _ in buf.copies_of.values():
                    rows_arr.grad.zero_()
                seed_ch = np.zeros(((p1 - p0) * c, 3), np.float32)
                seed_ch[:, slice(None) if ch is None else ch] = 1.0 / D.spp
                D.backprop(opt, states, seed_ch, buf)
                for rows_arr, v in buf.copies_of.values():
                    g = rows_arr.grad.numpy()[:p1 - p0].astype(np.float64)
                    if ch is None:                 # channel k of the copy is image channel k
                        out[p0:p1] += np.einsum("pnk,nk->pk", g, v)
                    else:
                        out[p0:p1, ch] += g.reshape(p1 - p0, -1) @ v.reshape(-1)

    if tangents:                               # else the interior term is zero
        run_tasks(work, chunks, D.threads, progress, "derivative image",
                  worker_state=lambda: _Adjoints(D.ds, D.chain_arrays(), *_pixel_copies(D.ds, tangents, rows)))
    img = out.reshape(D.H, D.W, 3).astype(np.float32)
    if geometric:
        terms = BoundaryTerms(D.ds, geometric, seed, e, se, D.threads)
        img = img + terms.derivative_image_from(vel)
    return check_finite_result(img, f"derivative image by {param}")


# RGB coefficients that the estimator uses channel by channel, so that image channel k
# depends on channel k alone, sample by sample: the σt and constant albedo of a homogeneous
# medium, an emitter's radiance or intensity, a diffuse BSDF's reflectance. (Phong's
# reflectances set its lobe probabilities, which enter the live MIS weights: not these.)
_SEPARABLE = {"media_sigma_t": None, "media_albedo": None, "em_radiance": None, "bsdfs_reflectance": ("diffuse",)}


def channel_separable(scene: Scene, param: str, tangents: dict) -> bool:
    """Whether every array the parameter moves is an RGB coefficient used channel by
    channel (`_SEPARABLE`): then one adjoint chain with all three channels seeded gives each
    pixel's three channels at once, in the copy's own channels (tests/test_derivatives.py
    checks it against gradient · direction with a different adjoint per channel)."""
    kind, obj, _ = scene.params.entry(param)
    for name in tangents:
        if name not in _SEPARABLE:
            return False
        types = _SEPARABLE[name]
        if types is not None and (kind != "bsdf" or obj.type not in types):
            return False
    return bool(tangents)


_STRUCT_OF = {"geo": "geometry", "bsdfs": "bsdfs", "media": "media", "em": "emitters", "cam": "camera"}
# Live arrays whose velocity comes from the float64 placement maths (warp_rte.boundary.velocities)
# when a shape or sensor parameter moves them: the others are small, and go through the tape.
_PLACED = ("geo_vertices", "geo_normals", "cam_frame")
# At most this many elements of one live array are differentiated through the setup tape,
# one backward pass each.
TAPE_TANGENT_LIMIT = 4096


def _copied_arrays(ds: DeviceScene):
    """(PixelCopies field, the scene's live array it copies) for every field."""
    for name in PixelCopies.vars:
        if name != "rows":
            prefix, field = name.split("_", 1)
            yield name, getattr(getattr(ds, _STRUCT_OF[prefix]), field)


def pixel_tangents(D: Differentiator, param: str, direction: np.ndarray,
                   vel: dict[int, np.ndarray]) -> dict[str, tuple[wp.array, np.ndarray]]:
    """{PixelCopies field: (live array, ẋ)}: the velocity ẋ = ∂x/∂π · direction (float64,
    shaped like x.numpy()) of each live array x that the parameter moves, nonzero ones only.
    vel: `velocities(D.ds, param, direction)`.

    - x is the parameter's own array: ẋ is `direction` at its entries (a scalar stored as
      RGB moves all three channels);
    - vertices, normals and camera frame under a shape or sensor pose: `velocities`
      (float64 placement maths);
    - any other x (emitter and medium poses, angles in degrees): one backward pass of the
      scene-setup tape per element of x, ẋ_k = ∂x_k/∂leaf · direction (exact, as the tape).
    """
    ds = D.ds
    kind = D.scene.params.entry(param)[0]
    leaf, i0, count = ds.leaf(param)
    placed = vel if kind in ("shape", "sensor") else {}
    out = {}
    for name, live in _copied_arrays(ds):
        if not live.requires_grad:
            continue
        if live is leaf:
            v = np.zeros(live.numpy().shape)
            v[i0:i0 + count] = direction.reshape(v[i0:i0 + count].shape) if direction.ndim else direction
        elif name in _PLACED and id(live) in placed:
            v = np.asarray(placed[id(live)], np.float64).reshape(live.numpy().shape)
        elif name in _PLACED:
            continue                            # not moved by this parameter
        else:
            v = _tape_tangent(D, live, leaf, i0, count, direction, f"{param}: {name}")
        if np.any(v != 0):
            out[name] = (live, v)
    return out


def _tape_tangent(D: Differentiator, live: wp.array, leaf: wp.array, i0: int, count: int,
                  direction: np.ndarray, what: str) -> np.ndarray:
    """ẋ = ∂x/∂leaf[i0:i0+count] · direction for the live array x, row by row of the Jacobian
    (one backward pass of the setup tape per element of x)."""
    shape = live.numpy().shape
    size = int(np.prod(shape))
    if size > TAPE_TANGENT_LIMIT:
        raise ValueError(f"{what}: {size} elements to differentiate through the scene-setup tape; "
                         f"at most {TAPE_TANGENT_LIMIT} are supported")
    v = np.zeros(size)
    for k in range(size):
        seed = np.zeros(size, np.float32)
        seed[k] = 1.0
        D.tape.zero()
        live.grad.assign(seed.reshape(shape))
        D.tape.backward()
        g = leaf.grad.numpy()[i0:i0 + count].astype(np.float64)
        g = g.reshape(direction.shape) if direction.ndim else g.sum()   # a scalar as RGB: all channels
        v[k] = float(np.sum(g * direction))
    D.tape.zero()
    return v.reshape(shape)


def _pixel_copies(ds: DeviceScene, tangents: dict, rows: int) -> tuple[PixelCopies, dict]:
    """A PixelCopies of `rows` rows for the fields in `tangents` (each row the live array's
    values, with a gradient), empty elsewhere. Returns (copies, {field: (rows array, ẋ)})."""
    pc = no_copies(ds.device, fresh=True)
    pc.rows = rows
    copies_of = {}
    for name, live in _copied_arrays(ds):
        if name in tangents:
            a = live.numpy()
            arr = wp.array(np.broadcast_to(a, (rows,) + a.shape).copy(), dtype=live.dtype,
                           device=ds.device, requires_grad=True)
            setattr(pc, name, arr)
            copies_of[name] = (arr, tangents[name][1])
    return pc, copies_of
