"""Dense voxel grids: trilinear lookups that Warp can differentiate.

`wp.volume_sample_*` gives voxel values no gradient (docs/warp-notes.md), so density and
albedo grids are plain arrays, read here (kernels/media.py: `grid_density`, `albedo_at`).
"""
import warp as wp

from .autodiff import detach_f


@wp.func
def unit_cube_span(world_to_grid: wp.mat44, o: wp.vec3, d: wp.vec3):
    """(t0, t1): the stretch of the ray o + t d inside a grid's unit cube [0, 1]³, where
    grid_lookup can read nonzero values (t0 > t1: the ray misses it), widened by 1e-5 of
    its length on each side for rounding. The ray is not differentiated."""
    p4 = world_to_grid * wp.vec4(o[0], o[1], o[2], 1.0)
    q4 = world_to_grid * wp.vec4(d[0], d[1], d[2], 0.0)
    t0 = float(-1.0e30)
    t1 = float(1.0e30)
    for i in range(3):
        if wp.abs(q4[i]) < 1.0e-30:
            if p4[i] < 0.0 or p4[i] > 1.0:
                t0 = float(1.0e30)                 # parallel to the slab and outside it
        else:
            a = -p4[i] / q4[i]
            b = (1.0 - p4[i]) / q4[i]
            t0 = wp.max(t0, wp.min(a, b))
            t1 = wp.min(t1, wp.max(a, b))
    pad = 1.0e-5 * (wp.abs(t0) + wp.abs(t1))
    return detach_f(t0 - pad), detach_f(t1 + pad)


@wp.func
def grid_voxel(data: wp.array(dtype=float), offset: int, res: wp.vec3i, channels: int, c: int,
               i: int, j: int, k: int) -> float:
    i = wp.clamp(i, 0, res[0] - 1)
    j = wp.clamp(j, 0, res[1] - 1)
    k = wp.clamp(k, 0, res[2] - 1)
    return data[offset + ((k * res[1] + j) * res[0] + i) * channels + c]


@wp.func
def grid_lookup(data: wp.array(dtype=float), offset: int, res: wp.vec3i, channels: int, c: int,
                world_to_grid: wp.mat44, x: wp.vec3) -> float:
    """Trilinear value of channel c of a grid at world point x: texel centres at
    (i + 1/2)/res, clamped at the border, zero outside the grid's unit cube (Mitsuba's
    gridvolume). The grid's values start at data[offset], x fastest, `channels` values a
    voxel. One function serves the density and the albedo grids. Each lerp is
    a + t (b - a), so that a constant grid returns its value exactly."""
    p4 = world_to_grid * wp.vec4(x[0], x[1], x[2], 1.0)
    p = wp.vec3(p4[0], p4[1], p4[2])
    inside = p[0] >= 0.0 and p[0] <= 1.0 and p[1] >= 0.0 and p[1] <= 1.0 and p[2] >= 0.0 and p[2] <= 1.0
    if not inside:
        return 0.0
    gx = p[0] * float(res[0]) - 0.5
    gy = p[1] * float(res[1]) - 0.5
    gz = p[2] * float(res[2]) - 0.5
    fx = wp.floor(detach_f(gx))
    fy = wp.floor(detach_f(gy))
    fz = wp.floor(detach_f(gz))
    i = int(fx)
    j = int(fy)
    k = int(fz)
    tx = gx - fx
    ty = gy - fy
    tz = gz - fz
    v000 = grid_voxel(data, offset, res, channels, c, i, j, k)
    v100 = grid_voxel(data, offset, res, channels, c, i + 1, j, k)
    v010 = grid_voxel(data, offset, res, channels, c, i, j + 1, k)
    v110 = grid_voxel(data, offset, res, channels, c, i + 1, j + 1, k)
    v001 = grid_voxel(data, offset, res, channels, c, i, j, k + 1)
    v101 = grid_voxel(data, offset, res, channels, c, i + 1, j, k + 1)
    v011 = grid_voxel(data, offset, res, channels, c, i, j + 1, k + 1)
    v111 = grid_voxel(data, offset, res, channels, c, i + 1, j + 1, k + 1)
    c00 = v000 + tx * (v100 - v000)
    c10 = v010 + tx * (v110 - v010)
    c01 = v001 + tx * (v101 - v001)
    c11 = v011 + tx * (v111 - v011)
    c0 = c00 + ty * (c10 - c00)
    c1 = c01 + ty * (c11 - c01)
    return c0 + tz * (c1 - c0)
