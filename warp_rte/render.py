"""Rendering: the forward image, launched as row chunks on a thread pool (`launch.run_tasks`).

The chunking does not depend on the number of threads and every sample's random numbers
depend only on (seed, pixel, sample index), so an image is bit-identical whatever
`threads` is. Also the checks and kernel options that render, gradient and
derivative_image share.
"""
from __future__ import annotations

import numpy as np
import warp as wp

from .kernels.volpath import Options, render_kernel
from .launch import row_chunks, run_tasks
from .scene import INT32_MAX, Scene
from .upload import DeviceScene

__all__ = ["render", "make_options", "check_spp_seed", "check_film", "check_finite_result", "is_int",
           "available_memory", "NonFiniteResultError", "INT32_MAX", "UNLIMITED_DEPTH",
           "FILM_BYTES_PER_PIXEL"]

UNLIMITED_DEPTH = 1 << 30


def make_options(scene: Scene, spp: int, seed: int, pixel_begin: int,
                 sample_begin: int = 0, sample_count: int | None = None) -> Options:
    """Kernel options for a launch that starts at pixel `pixel_begin` (row-major).

    The render, gradient and boundary kernels all trace to the integrator's max_depth (any
    depth: the gradient chains launches, warp_rte.differentiate). sample_begin and
    sample_count (default spp) pick the samples of a path_segment_kernel launch."""
    integ = scene.integrator
    for name, v, lo in (("max_depth", integ.max_depth, -1), ("rr_depth", integ.rr_depth, 1)):
        if not is_int(v) or not (lo <= v <= INT32_MAX):
            raise ValueError(f"scene.integrator.{name} must be an integer in [{lo}, 2^31 - 1], got {v!r}")
    opt = Options()
    opt.max_depth = UNLIMITED_DEPTH if integ.max_depth < 0 else int(integ.max_depth)
    opt.rr_depth = int(integ.rr_depth)
    opt.hide_emitters = int(integ.hide_emitters)
    if not isinstance(integ.equiangular, (bool, np.bool_)):
        raise ValueError(f"scene.integrator.equiangular must be True or False, got {integ.equiangular!r}")
    opt.equiangular = int(integ.equiangular)
    opt.seed = int(seed)
    opt.spp = int(spp)
    opt.pixel_begin = int(pixel_begin)
    opt.sample_begin = int(sample_begin)
    opt.sample_count = int(spp if sample_count is None else sample_count)
    return opt


def is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def check_spp_seed(spp: int, seed: int) -> None:
    """spp in [1, 2^31 - 1] and seed in [0, 2^31 - 1], as integers (not bools): the kernels
    hold both in 32-bit integers, where a larger value would wrap around silently."""
    if not is_int(spp) or not (1 <= spp <= INT32_MAX):
        raise ValueError(f"spp must be an integer in [1, 2^31 - 1], got {spp!r}")
    if not is_int(seed) or not (0 <= seed <= INT32_MAX):
        raise ValueError(f"seed must be an integer in [0, 2^31 - 1], got {seed!r}")


# Host bytes a film pixel may need at once: the float32 image, the float64 sums of the
# boundary terms, a derivative image's copies and the PNG preview, with room to spare.
FILM_BYTES_PER_PIXEL = 96


class NonFiniteResultError(FloatingPointError):
    """A rendered or differentiated result holds NaN or inf. Accepted inputs should never
    produce one; the error is raised instead of returning the values."""


def available_memory() -> int | None:
    """Bytes the machine can still give (Linux MemAvailable), None where unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def check_film(width, height, sensor_id: str) -> tuple[int, int]:
    """The film (width, height) as ints, refused before any work where the kernels' 32-bit
    pixel index would wrap or the host could not hold it."""
    for name, v in (("width", width), ("height", height)):
        if not is_int(v) or not (1 <= v <= INT32_MAX):
            raise ValueError(f"sensor {sensor_id!r}: film {name} must be an integer in [1, 2^31 - 1], got {v!r}")
    pixels = int(width) * int(height)
    if pixels > INT32_MAX:
        raise ValueError(f"sensor {sensor_id!r}: the film {width}x{height} has {pixels} pixels; "
                         f"at most 2^31 - 1 = {INT32_MAX} are supported")
    need, avail = pixels * FILM_BYTES_PER_PIXEL, available_memory()
    if avail is not None and need > avail:
        raise ValueError(f"sensor {sensor_id!r}: the film {width}x{height} needs about {need / 2**30:.1f} GiB "
                         f"of memory; this machine has {avail / 2**30:.1f} GiB available")
    return int(width), int(height)


def check_finite_result(values: np.ndarray, what: str) -> np.ndarray:
    """Raise NonFiniteResultError naming `what` and the count of non-finite entries."""
    bad = ~np.isfinite(values)
    if np.any(bad):
        if values.ndim == 3:               # an (H, W, 3) image: count pixels
            n, total, unit = int(np.any(bad, axis=2).sum()), values.shape[0] * values.shape[1], "pixels"
        else:
            n, total, unit = int(bad.sum()), bad.size, "values"
        raise NonFiniteResultError(f"{what}: {n} of {total} {unit} are NaN or inf; no accepted input "
                                   "should give that, please report the scene")
    return values


def render(scene: Scene, spp: int | None = None, seed: int = 0, sensor: str | None = None,
           threads: int | None = None, progress: bool = False, device: str = "cpu") -> np.ndarray:
    """Render `scene` as seen by `sensor` (default: the first).

    spp: samples per pixel (default: the sensor's sample_count). seed: fixes every random
    number. Returns linear radiance, numpy float32 of shape (H, W, 3).
    """
    ds = DeviceScene(scene, sensor=sensor, device=device)
    cam = ds.sensor
    spp = cam.spp if spp is None else spp
    check_spp_seed(spp, seed)
    W, H = check_film(cam.width, cam.height, cam.id)
    out = np.zeros((H, W, 3), np.float32)

    def work(rows: tuple[int, int]) -> None:
        r0, r1 = rows
        img = wp.zeros((r1 - r0) * W, dtype=wp.vec3, device=device)
        wp.launch(render_kernel, dim=(r1 - r0) * W, device=device,
                  inputs=[ds.geometry, ds.bsdfs, ds.media, ds.emitters, ds.camera,
                          make_options(scene, spp, seed, r0 * W)],
                  outputs=[img])
        out[r0:r1] = img.numpy().reshape(r1 - r0, W, 3)

    run_tasks(work, row_chunks(H), threads, progress, "render")
    return check_finite_result(out, f"render of sensor {cam.id!r}")
