"""Participating media: the Media struct and its extinction and albedo lookups.

Homogeneous media use closed-form exponential sampling; heterogeneous media (a dense
density grid, trilinear, times `scale`) use delta tracking for free flight and ratio
tracking for transmittance, with a constant majorant (docs/estimator.md §3.5); the walks
along rays that do so are kernels/walk.py. A heterogeneous medium's albedo is a constant
or a grid of its own (`albedo_at`), read by the same trilinear `grid_lookup` as the density.
"""
import warp as wp

from .constants import MEDIUM_HOMOGENEOUS
from .grids import grid_lookup


@wp.struct
class Media:
    type: wp.array(dtype=int)             # (M,) MEDIUM_* code
    sigma_t: wp.array(dtype=wp.vec3)      # (M,) homogeneous extinction (before scale)
    albedo: wp.array(dtype=wp.vec3)       # (M,) single-scattering albedo
    scale: wp.array(dtype=float)          # (M,) multiplier of sigma_t
    phase_type: wp.array(dtype=int)       # (M,) PHASE_* code
    g: wp.array(dtype=float)              # (M,) Henyey–Greenstein g
    sample_emitters: wp.array(dtype=int)  # (M,) next-event estimation at medium vertices
    density: wp.array(dtype=float)        # all grids, concatenated, x fastest
    grid_offset: wp.array(dtype=int)      # (M,) first voxel of the medium's grid
    grid_res: wp.array(dtype=wp.vec3i)    # (M,) (X, Y, Z) resolution
    world_to_grid: wp.array(dtype=wp.mat44)  # (M,) world -> grid [0,1]^3
    majorant: wp.array(dtype=float)       # (M,) max sigma_t (detached by construction)
    albedo_grid: wp.array(dtype=float)    # all albedo grids, concatenated, x fastest, channels innermost
    albedo_channels: wp.array(dtype=int)  # (M,) 0: the constant `albedo`; 1 or 3: a grid's channels
    albedo_offset: wp.array(dtype=int)    # (M,) first value of the medium's albedo grid
    albedo_res: wp.array(dtype=wp.vec3i)  # (M,) (X, Y, Z) resolution of the albedo grid
    albedo_to_grid: wp.array(dtype=wp.mat44)  # (M,) world -> albedo grid [0,1]^3


# ----------------------------------------------------------------- grid lookups
@wp.func
def grid_density(media: Media, m: int, x: wp.vec3) -> float:
    """The density grid of medium m at world point x (`grid_lookup`, one channel)."""
    return grid_lookup(media.density, media.grid_offset[m], media.grid_res[m], 1, 0,
                       media.world_to_grid[m], x)


@wp.func
def albedo_at(media: Media, m: int, x: wp.vec3) -> wp.vec3:
    """Single-scattering albedo of medium m at world point x: the constant `albedo`, or its
    albedo grid (`grid_lookup`; one channel is grey, three are R, G, B)."""
    n = media.albedo_channels[m]
    if n == 0:
        return media.albedo[m]
    off = media.albedo_offset[m]
    res = media.albedo_res[m]
    w2g = media.albedo_to_grid[m]
    r = grid_lookup(media.albedo_grid, off, res, n, 0, w2g, x)
    if n == 1:
        return wp.vec3(r, r, r)
    return wp.vec3(r, grid_lookup(media.albedo_grid, off, res, n, 1, w2g, x),
                   grid_lookup(media.albedo_grid, off, res, n, 2, w2g, x))


@wp.func
def sigma_t_at(media: Media, m: int, x: wp.vec3) -> wp.vec3:
    """Extinction σt(x) = scale · (σt or grid density) (RGB)."""
    if media.type[m] == MEDIUM_HOMOGENEOUS:
        return media.scale[m] * media.sigma_t[m]
    d = media.scale[m] * grid_density(media, m, x)
    return wp.vec3(d, d, d)


@wp.func
def mean3(v: wp.vec3) -> float:
    # each third first: the sum of three σt near the float32 maximum would overflow to inf
    return v[0] / 3.0 + v[1] / 3.0 + v[2] / 3.0


@wp.func
def log3(v: wp.vec3) -> wp.vec3:
    return wp.vec3(wp.log(v[0]), wp.log(v[1]), wp.log(v[2]))


@wp.func
def exp3(v: wp.vec3) -> wp.vec3:
    """exp of each channel: a transmittance (RGB) from its log weight."""
    return wp.vec3(wp.exp(v[0]), wp.exp(v[1]), wp.exp(v[2]))


@wp.func
def medium_sigma(media: Media, m: int, x: wp.vec3) -> wp.vec3:
    """σt(x) of medium m, 0 outside any medium (m = -1)."""
    if m < 0:
        return wp.vec3(0.0)
    return sigma_t_at(media, m, x)
