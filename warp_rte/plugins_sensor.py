"""The loader's builders of the sensor and what it holds (film, reconstruction filter,
sampler), and of the integrator: one `build_<kind>` per plugin kind, called by
`warp_rte.loader.Builder.build`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .props import Props, to_bool, to_float, to_focal_length, to_int, to_str
from .scene import INT32_MAX, Integrator, Sensor, check_range

if TYPE_CHECKING:
    from .loader import Builder

_FILM_DIAGONAL_MM = float(np.sqrt(36.0 ** 2 + 24.0 ** 2))    # 35 mm film, for focal_length


def build_sensor(builder: Builder, p: Props, ident: str, type: str) -> Sensor:
    s = Sensor(id=ident, to_world=builder.transform(p))
    r = s.to_world[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), atol=1e-3):
        raise p.error("to_world must be a rigid transform (Mitsuba does not allow scale factors "
                      "in a camera's to_world)", "to_world")
    if p.has("fov"):
        if p.has("focal_length"):
            raise p.error("give either fov or focal_length, not both", "focal_length")
        fov = p.get("fov", None, to_float)
        s.fov_axis = p.get("fov_axis", "x", to_str).lower()
        if s.fov_axis not in ("x", "y", "diagonal", "smaller", "larger"):
            raise p.error(f"fov_axis '{s.fov_axis}' is not one of x, y, diagonal, smaller, larger", "fov_axis")
        key = "fov"
    else:
        if p.has("fov_axis"):
            raise p.error("fov_axis only applies together with fov", "fov_axis")
        f = p.get("focal_length", 50.0, to_focal_length)
        p.checked("focal_length", check_range, f"{ident}.focal_length", f, lo=0.0, lo_open=True)
        fov = float(np.rad2deg(2.0 * np.arctan(_FILM_DIAGONAL_MM / (2.0 * f))))
        s.fov_axis, key = "diagonal", "focal_length"
    builder.assign(p, "sensor", s, "fov", fov, key=key)
    s.near_clip = p.get("near_clip", 1e-2, to_float)
    p.checked("near_clip", check_range, f"{ident}.near_clip", s.near_clip, lo=0.0, lo_open=True)
    s.far_clip = p.get("far_clip", 1e4, to_float)
    p.checked("far_clip", check_range, f"{ident}.far_clip", s.far_clip, lo=s.near_clip, lo_open=True)
    p.get("shutter_open", 0.0, to_float)       # no motion: not applicable
    p.get("shutter_close", 0.0, to_float)
    if builder.legacy:
        p.get("focus_distance", s.far_clip, to_float)   # 0.5's pinhole: no depth of field
    nested = builder.nested(p, ident, ("film", "sampler", "medium"))
    if "film" in nested:
        s.width, s.height = nested["film"][0]
    if "sampler" in nested:
        s.spp = nested["sampler"][0]
    s.medium = nested.get("medium", (None,))[0]
    return s


def build_film(builder: Builder, p: Props, ident: str, type: str) -> tuple[int, int]:
    size = []
    for key, default in (("width", 768), ("height", 576)):
        size.append(p.get(key, default, to_int))
        p.checked(key, check_range, f"{ident}.{key}", size[-1], lo=1, hi=INT32_MAX)
    p.checked("height", check_range, f"{ident}: width x height", size[0] * size[1], hi=INT32_MAX,
              what=" (pixels are numbered in 32-bit integers)")
    for key in ("pixel_format", "component_format", "file_format"):
        p.get(key, None, to_str)               # output encoding: not applicable
    p.get("sample_border", False, to_bool)
    p.get("compensate", False, to_bool)
    if builder.legacy:                             # Mitsuba 0.5's output options: not applicable
        for key in ("banner", "attach_log", "high_quality_edges"):
            p.get(key, False, to_bool)
    builder.nested(p, ident, ("rfilter",))         # box only (refused otherwise); absent: box
    return size[0], size[1]


def build_rfilter(builder: Builder, p: Props, ident: str, type: str) -> None:
    return None


def build_sampler(builder: Builder, p: Props, ident: str, type: str) -> int:
    spp = p.get("sample_count", 4, to_int)
    p.checked("sample_count", check_range, f"{ident}.sample_count", spp, lo=1, hi=INT32_MAX)
    p.get("seed", 0, to_int)                   # render(seed=...) decides: not applicable
    if type in ("stratified", "multijitter", "orthogonal"):
        p.get("jitter", True, to_bool)
    if type == "orthogonal":
        p.get("strength", 2, to_int)
    return spp


def build_integrator(builder: Builder, p: Props, ident: str, type: str) -> Integrator:
    it = Integrator(type=type, max_depth=p.get("max_depth", -1, to_int),
                    rr_depth=p.get("rr_depth", 5, to_int),
                    hide_emitters=p.get("hide_emitters", False, to_bool),
                    equiangular=p.get("equiangular", False, to_bool))
    p.checked("max_depth", check_range, f"{ident}.max_depth", it.max_depth, lo=-1, hi=INT32_MAX)
    p.checked("rr_depth", check_range, f"{ident}.rr_depth", it.rr_depth, lo=1, hi=INT32_MAX)
    return it
