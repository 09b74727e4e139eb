"""The scene model: plain Python objects holding numpy values.

A `Scene` is what the loaders (`load_file`, `load_dict`) build and what `render`,
`derivative_image` and `gradient` consume. Nothing here touches Warp; `warp_rte.upload`
turns a scene into the flat Warp arrays the kernels take.

Conventions (Mitsuba 3's):
- colours are linear RGB, shape (3,), float64;
- transforms are 4x4 float64 matrices mapping object space to world space;
- `translate` (3,) is a world-space offset added after `to_world`, and `rotate` (3,) an
  axis-angle vector in radians about the object's own origin (the point `to_world` maps the
  origin to). Both start at zero and exist so that poses can be differentiated.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterator, MutableMapping

import numpy as np

# --------------------------------------------------------------------------- type codes
# Shared with the kernels (kernels/constants.py holds the same numbers).
BSDF_TYPES = ("diffuse", "conductor", "roughconductor", "dielectric", "roughdielectric", "null", "phong")
MEDIUM_TYPES = ("homogeneous", "heterogeneous")
PHASE_TYPES = ("isotropic", "hg")
EMITTER_TYPES = ("area", "point", "spot", "constant")


def _vec3(x) -> np.ndarray:
    return np.zeros(3) if x is None else np.asarray(x, dtype=np.float64).reshape(3).copy()


@dataclass
class Phase:
    type: str = "isotropic"          # "isotropic" | "hg"
    g: float = 0.0                   # Henyey-Greenstein mean cosine, |g| < 1


@dataclass
class Medium:
    id: str
    type: str                        # "homogeneous" | "heterogeneous"
    sigma_t: np.ndarray = field(default_factory=lambda: np.ones(3))   # (3,), homogeneous
    albedo: np.ndarray = field(default_factory=lambda: np.full(3, 0.75))  # (3,), unless albedo_grid
    scale: float = 1.0               # multiplier of sigma_t (Mitsuba's `scale`)
    density: np.ndarray | None = None  # (Z, Y, X) float32 grid of sigma_t, heterogeneous
    to_world: np.ndarray = field(default_factory=lambda: np.eye(4))  # grid's [0,1]^3 -> world
    # heterogeneous: an albedo grid replacing `albedo`, (Z, Y, X) grey or (Z, Y, X, 3) RGB
    # float32 in [0, 1], with its own [0,1]^3 -> world (before translate and rotate, which
    # move both grids about the density grid's origin); scene.params["<id>.albedo"] is the grid
    albedo_grid: np.ndarray | None = None
    albedo_to_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    translate: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotate: np.ndarray = field(default_factory=lambda: np.zeros(3))
    phase: Phase = field(default_factory=Phase)
    sample_emitters: bool = True


@dataclass
class BSDF:
    id: str
    type: str                        # one of BSDF_TYPES
    twosided: bool = False
    reflectance: np.ndarray = field(default_factory=lambda: np.full(3, 0.5))  # diffuse; phong's diffuse part
    alpha: float = 0.1               # microfacet roughness of rough* BSDFs
    exponent: float = 30.0           # phong: the Phong exponent (Mitsuba 0.5's default 30)
    distribution: str = "beckmann"   # rough*: "beckmann" (Mitsuba's default) or "ggx"
    eta: Any = 1.5046                # dielectric: float int_ior/ext_ior; conductor: (3,) real part
    k: np.ndarray = field(default_factory=lambda: np.zeros(3))  # conductor: imaginary part
    specular_reflectance: np.ndarray = field(default_factory=lambda: np.ones(3))  # phong: 0.2 (loader)
    specular_transmittance: np.ndarray = field(default_factory=lambda: np.ones(3))


@dataclass
class Emitter:
    id: str
    type: str                        # one of EMITTER_TYPES
    radiance: np.ndarray = field(default_factory=lambda: np.ones(3))   # area, constant
    intensity: np.ndarray = field(default_factory=lambda: np.ones(3))  # point, spot
    to_world: np.ndarray = field(default_factory=lambda: np.eye(4))    # point, spot
    translate: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotate: np.ndarray = field(default_factory=lambda: np.zeros(3))
    cutoff_angle: float = 20.0       # spot, degrees
    beam_width: float = 15.0         # spot, degrees (Mitsuba: 3/4 of the cut-off by default)
    shape: "Shape | None" = None     # area: the shape it is attached to


@dataclass
class Shape:
    id: str
    type: str                        # the plugin: obj, ply, rectangle, cube, sphere, disk
    vertex_positions: np.ndarray     # (N, 3) float64, to_world already applied (as Mitsuba)
    faces: np.ndarray                # (M, 3) int32
    vertex_normals: np.ndarray | None = None  # (N, 3) world-space shading normals, None: flat
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))  # to_world(0): rotation pivot
    translate: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotate: np.ndarray = field(default_factory=lambda: np.zeros(3))
    bsdf: BSDF | None = None
    emitter: Emitter | None = None
    interior: Medium | None = None
    exterior: Medium | None = None


@dataclass
class Sensor:
    id: str
    to_world: np.ndarray = field(default_factory=lambda: np.eye(4))  # camera looks along +z
    fov: float = 39.3077             # degrees, along fov_axis
    fov_axis: str = "x"
    width: int = 768
    height: int = 576
    spp: int = 4
    near_clip: float = 1e-2
    far_clip: float = 1e4
    translate: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotate: np.ndarray = field(default_factory=lambda: np.zeros(3))
    medium: Medium | None = None


@dataclass
class Integrator:
    type: str = "volpath"
    max_depth: int = -1              # Mitsuba's meaning; -1 is unlimited
    rr_depth: int = 5
    hide_emitters: bool = False
    # warp-rte's own: equiangular sampling of next-event estimation in homogeneous media,
    # MIS-combined with free flight (kernels/medium_nee.py, docs/equiangular.md)
    equiangular: bool = False


# --------------------------------------------------------------------------- validation
class ParameterError(ValueError):
    """A parameter value outside its allowed range, or of the wrong shape."""


FLOAT32_MAX = float(np.finfo(np.float32).max)


def _numbers(name: str, value, dtype=np.float64) -> np.ndarray:
    """`value` as a numeric array, refusing None, strings and booleans by name (numpy would
    turn None into NaN and report "could not convert string to float" without the name)."""
    if value is None or isinstance(value, (str, bytes, bool, np.bool_)):
        raise ParameterError(f"{name}: expected a number or an array of numbers, got {value!r}")
    if isinstance(value, int):                 # past int64 numpy makes an object array
        return np.asarray(float(value), dtype=dtype)
    try:
        a = np.asarray(value)
        if a.dtype.kind not in "iuf":          # strings, booleans, ragged or object arrays
            raise ValueError
        return a.astype(dtype)
    except (TypeError, ValueError):
        shown = repr(value) if len(repr(value)) <= 80 else f"a {type(value).__name__}"
        raise ParameterError(f"{name}: expected a number or an array of numbers, got {shown}") from None


def _where(a: np.ndarray, bad: np.ndarray) -> str:
    """The offending value: the whole value when small, else the first bad element's index."""
    if a.size <= 4:
        return f"value {a.tolist()}"
    i = tuple(int(k) for k in np.argwhere(bad)[0])
    return f"element {i} of the {'x'.join(map(str, a.shape))} array, {float(a[i])!r},"


def _check_finite(name: str, v: np.ndarray) -> None:
    """Finite, and finite as float32 too: the kernels compute in float32, where 1e39 is inf."""
    v = np.asarray(v)
    bad = ~np.isfinite(v)
    if np.any(bad):
        raise ParameterError(f"{name}: {_where(v, bad)} is NaN or inf")
    big = np.abs(v) > FLOAT32_MAX
    if np.any(big):
        raise ParameterError(f"{name}: {_where(v, big)} does not fit in float32 (|x| <= {FLOAT32_MAX:.4g}), "
                             "in which the kernels compute")


# The kernels count pixels, samples and depths in 32-bit integers: larger counts would wrap.
INT32_MAX = 2**31 - 1


def check_range(name: str, v, lo=None, hi=None, lo_open=False, hi_open=False, what="") -> None:
    """Raise ParameterError naming `name` unless every element of `v` is a finite number in
    the range lo..hi (open where lo_open / hi_open; None: unbounded); `what` ends the message."""
    a = _numbers(name, v)
    _check_finite(name, a)
    bad = np.zeros(a.shape, bool)
    if lo is not None:
        bad |= (a <= lo) if lo_open else (a < lo)
    if hi is not None:
        bad |= (a >= hi) if hi_open else (a > hi)
    if np.any(bad):
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        rng = f"{lb}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{rb}"
        raise ParameterError(f"{name}: {_where(a, bad)} is outside the allowed range {rng}{what}")


def _as_shape(name: str, v, shape: tuple, broadcast_scalar: bool = False) -> np.ndarray:
    a = _numbers(name, v)
    if broadcast_scalar and a.size == 1 and shape == (3,):
        a = np.full(3, float(a.reshape(-1)[0]))
    if a.shape != shape:
        raise ParameterError(f"{name}: expected shape {shape}, got {a.shape}")
    return a.copy()


def validate(kind: str, obj, fname: str, name: str, value) -> np.ndarray | float:
    """`value` checked as the new obj.<fname> of an object of `kind` ("medium", "bsdf", ...),
    named `name` in errors: the current value's shape (a scalar broadcasts to RGB), the
    field's range, finite in float32. Returns it converted; raises ParameterError."""
    cur = getattr(obj, fname)
    if fname in ("density", "albedo_grid"):
        a = _numbers(name, value)
        if cur is not None and a.shape != cur.shape:
            raise ParameterError(f"{name}: expected shape {cur.shape}, got {a.shape}")
        if a.size == 0:
            raise ParameterError(f"{name}: the grid is empty (shape {a.shape})")
        if fname == "albedo_grid" and not (a.ndim == 3 or (a.ndim == 4 and a.shape[3] == 3)):
            raise ParameterError(f"{name}: an albedo grid is (Z, Y, X) or (Z, Y, X, 3), got shape {a.shape}")
        check_range(name, a, lo=0.0, hi=1.0 if fname == "albedo_grid" else None)
        return a.astype(np.float32)
    if fname == "vertex_positions":
        a = _as_shape(name, value, cur.shape)
        _check_finite(name, a)
        return a
    scalar = np.ndim(cur) == 0
    if scalar:
        a = _numbers(name, value)
        if a.size != 1:
            raise ParameterError(f"{name}: expected a scalar, got shape {a.shape}")
        a = float(a.reshape(-1)[0])
    else:
        a = _as_shape(name, value, np.shape(cur), broadcast_scalar=True)
    rules = {
        ("medium", "sigma_t"): dict(lo=0.0),
        ("medium", "albedo"): dict(lo=0.0, hi=1.0),
        ("medium", "scale"): dict(lo=0.0),
        ("medium", "g"): dict(lo=-1.0, hi=1.0, lo_open=True, hi_open=True),
        ("bsdf", "reflectance"): dict(lo=0.0, hi=1.0),
        ("bsdf", "alpha"): dict(lo=0.0, lo_open=True),
        ("bsdf", "specular_reflectance"): dict(lo=0.0, hi=1.0),
        ("bsdf", "exponent"): dict(lo=0.0),
        ("bsdf", "eta"): dict(lo=0.0, lo_open=True),
        ("emitter", "radiance"): dict(lo=0.0),
        ("emitter", "intensity"): dict(lo=0.0),
        ("emitter", "cutoff_angle"): dict(lo=0.0, hi=90.0, lo_open=True),
        ("emitter", "beam_width"): dict(lo=0.0, hi=90.0, lo_open=True),
        ("sensor", "fov"): dict(lo=0.0, hi=180.0, lo_open=True, hi_open=True),
    }
    rule = rules.get((kind, fname), {})
    if kind == "bsdf" and obj.type in ("conductor", "roughconductor") and fname in ("eta", "k"):
        rule = dict(lo=0.0)     # a conductor's complex IOR: Mitsuba's default mirror is eta 0, k 1
    check_range(name, a, **rule)
    return a


class SceneParams(MutableMapping):
    """Mapping "<id>.<field>" -> numpy value (a float, a (3,) array or a grid).

    Assignment validates the value (range, shape, NaN) and writes it into the scene
    object. Keys cannot be added or removed: the set of parameters is fixed by the scene.
    """

    def __init__(self, scene: "Scene"):
        self._scene = scene

    def _entries(self) -> dict[str, tuple[str, Any, str]]:
        s = self._scene
        out: dict[str, tuple[str, Any, str]] = {}
        for m in s.media:
            fields = ["albedo", "scale", "translate", "rotate"]
            fields += ["sigma_t"] if m.type == "homogeneous" else ["density"]
            if m.phase.type == "hg":
                fields.append("g")
            for f in fields:
                out[f"{m.id}.{f}"] = ("medium", m.phase if f == "g" else m, f)
            if m.albedo_grid is not None:       # "<id>.albedo" is the grid
                out[f"{m.id}.albedo"] = ("medium", m, "albedo_grid")
        for b in s.bsdfs:
            fields = {"diffuse": ["reflectance"], "conductor": ["eta", "k"],
                      "roughconductor": ["alpha", "eta", "k"], "dielectric": ["eta"],
                      "roughdielectric": ["alpha", "eta"], "null": [],
                      "phong": ["reflectance", "specular_reflectance", "exponent"]}[b.type]
            for f in fields:
                out[f"{b.id}.{f}"] = ("bsdf", b, f)
        for e in s.emitters:
            fields = {"area": ["radiance"], "constant": ["radiance"],
                      "point": ["intensity", "translate", "rotate"],
                      "spot": ["intensity", "translate", "rotate", "cutoff_angle", "beam_width"]}[e.type]
            for f in fields:
                out[f"{e.id}.{f}"] = ("emitter", e, f)
        for sh in s.shapes:
            for f in ("translate", "rotate", "vertex_positions"):
                out[f"{sh.id}.{f}"] = ("shape", sh, f)
        for c in s.sensors:
            for f in ("translate", "rotate", "fov"):
                out[f"{c.id}.{f}"] = ("sensor", c, f)
        return out

    def entry(self, key: str) -> tuple[str, Any, str]:
        """(kind, object, field) that parameter `key` lives in: kind is "medium", "bsdf",
        "emitter", "shape" or "sensor"; the value is getattr(object, field) (for "<id>.g",
        the object is the medium's phase). Raises KeyError naming the known parameters."""
        e = self._entries()
        if key not in e:
            close = [k for k in e if k.split(".")[0] == key.split(".")[0]]
            hint = f"; parameters of that object: {close}" if close else f"; known ids: {sorted({k.split('.')[0] for k in e})}"
            raise KeyError(f"unknown scene parameter {key!r}{hint}")
        return e[key]

    def __getitem__(self, key: str):
        kind, obj, f = self.entry(key)
        v = getattr(obj, f)
        return v.copy() if isinstance(v, np.ndarray) else v

    def __setitem__(self, key: str, value) -> None:
        kind, obj, f = self.entry(key)
        v = validate(kind, obj, f, key, value)
        if f == "eta" and kind == "bsdf" and obj.type in ("conductor", "roughconductor"):
            v = np.asarray(v, dtype=np.float64)
        setattr(obj, f, v)

    def __delitem__(self, key: str) -> None:
        raise TypeError("scene parameters cannot be removed")

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries())

    def __len__(self) -> int:
        return len(self._entries())

    def __repr__(self) -> str:
        return "SceneParams(" + ", ".join(self._entries()) + ")"


@dataclass
class Scene:
    shapes: list[Shape] = field(default_factory=list)
    bsdfs: list[BSDF] = field(default_factory=list)
    media: list[Medium] = field(default_factory=list)
    emitters: list[Emitter] = field(default_factory=list)   # area emitters included
    sensors: list[Sensor] = field(default_factory=list)
    integrator: Integrator = field(default_factory=Integrator)
    source: str = "<dict>"           # file the scene came from, for messages

    @property
    def params(self) -> SceneParams:
        return SceneParams(self)

    def sensor(self, id: str | None = None) -> Sensor:
        if not self.sensors:
            raise ValueError(f"{self.source}: the scene has no sensor")
        if id is None:
            return self.sensors[0]
        for s in self.sensors:
            if s.id == id:
                return s
        raise KeyError(f"no sensor with id {id!r}; sensors: {[s.id for s in self.sensors]}")
