"""An inverse problem: which scene parameters to recover, from which images, by which loss.

The optimisers work on a flat vector x in NORMALISED units: every component of every
parameter is mapped from its bound range [lower, upper] to [0, 1], so a step of 0.01 is 1 %
of that component's range whatever its physical unit (a position in metres and a
coefficient in 1/m take the same learning rate). With reparameterisation "log" the map is
logarithmic, u = log(v / lower) / log(upper / lower): equal steps are equal ratios, which
suits positive coefficients spanning decades (σt in (0.1, 10)).

The starting point is the scene's parameter values when the problem is made (`x0`).
`evaluate(x, seed)` writes the values of x into the scene, renders every target's sensor,
and returns the loss and ∂loss/∂x.

Seeds and bias: per sensor, an image I is rendered with `seed`, and a second image J and
the derivative ∂J with `gradient_seed(seed)`, an independent stream. The gradient is
2 (I - T) · ∂J (for L2): unbiased, as I and ∂J share no samples (from one stream it would
carry their covariance). The loss is (I - T) · (J - T) (optim.losses, `independent`):
unbiased for the noise-free loss |E[I] - T|^2, where |I - T|^2 would add the image's
variance. That variance depends on the parameters, so an optimiser that compares loss
values (nlopt's) would be drawn towards low-variance parameters: on the S1 fog box at
32x32, 16 spp, LD_MMA recovered (σt, albedo) = (2.43, 0.74) on average over 4 seeds with
|I - T|^2 and (2.15, 0.79) with the independent product (truth (2, 0.8)). The price is one
extra render per sensor and evaluation. The loss may be slightly negative near the optimum.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Mapping

import numpy as np

import warp_rte as wr

from . import losses

LOSSES = ("l2", "pyramid")
REPARAMS = ("none", "log")
SEED_LIMIT = 2 ** 31                  # seeds are integers in [0, 2^31) (warp_rte.render)


def gradient_seed(seed: int) -> int:
    """The seed of the gradient pass that goes with an image rendered with `seed`."""
    return (seed + SEED_LIMIT // 2) % SEED_LIMIT


@dataclass(frozen=True)
class Parameter:
    """One scene parameter's slice of x, its bounds and its map to [0, 1].

    lower, upper: flat (size,) float64 arrays, one bound per component of the value.
    """
    name: str
    shape: tuple[int, ...]            # () for a scalar
    dtype: type                       # numpy dtype of the scene's value (float64, float32)
    lower: np.ndarray
    upper: np.ndarray
    reparam: str                      # "none" | "log"
    offset: int                       # where the parameter starts in x

    @property
    def size(self) -> int:
        return self.lower.size

    def to_unit(self, value) -> np.ndarray:
        """A scene value -> its normalised components (size,) in [0, 1] when in bounds."""
        v = np.asarray(value, dtype=np.float64).reshape(-1)
        if self.reparam == "log":
            return np.log(v / self.lower) / np.log(self.upper / self.lower)
        return (v - self.lower) / (self.upper - self.lower)

    def to_value(self, u: np.ndarray) -> float | np.ndarray:
        """Normalised components (size,) in [0, 1] -> the scene value (a float for scalars)."""
        if self.reparam == "log":
            v = self.lower * np.exp(u * np.log(self.upper / self.lower))
        else:
            v = self.lower + u * (self.upper - self.lower)
        v = np.clip(v, self.lower, self.upper)        # no rounding past a bound
        return float(v[0]) if self.shape == () else v.reshape(self.shape).astype(self.dtype)

    def value_per_unit(self, u: np.ndarray) -> np.ndarray:
        """∂value/∂u per component (size,): the chain-rule factor from value to x."""
        if self.reparam == "log":
            return self.lower * np.exp(u * np.log(self.upper / self.lower)) * np.log(self.upper / self.lower)
        return self.upper - self.lower


def _bound_array(name: str, which: str, bound, shape: tuple[int, ...]) -> np.ndarray:
    b = np.asarray(bound, dtype=np.float64)
    if b.ndim == 0:
        b = np.full(shape, float(b))
    if b.shape != shape:
        raise ValueError(f"{name}: the {which} bound has shape {b.shape}; expected a number or "
                         f"shape {shape}, the shape of the parameter")
    if not np.all(np.isfinite(b)):
        raise ValueError(f"{name}: the {which} bound {b.tolist()} is not finite")
    return b.reshape(-1)


def make_parameter(scene: wr.Scene, name: str, bounds, reparam: str = "none", offset: int = 0) -> Parameter:
    """Validate one parameter of `scene` and its bounds; raises ValueError naming it.

    bounds: (lower, upper), each a number or an array shaped like the parameter's value.
    Checks that the name exists, lower < upper per component, the scene accepts both bounds
    (an albedo above 1 is refused), "log" has lower > 0, and the scene's current value (the
    start) lies within the bounds.
    """
    try:
        start = scene.params[name]
    except KeyError as e:
        raise ValueError(e.args[0]) from None
    if reparam not in REPARAMS:
        raise ValueError(f"{name}: unknown reparameterisation {reparam!r}; expected one of {REPARAMS}")
    try:
        lower, upper = bounds
    except (TypeError, ValueError):
        raise ValueError(f"{name}: bounds must be a pair (lower, upper), got {bounds!r}") from None
    shape = np.shape(start)
    lo = _bound_array(name, "lower", lower, shape)
    hi = _bound_array(name, "upper", upper, shape)
    if np.any(lo >= hi):
        raise ValueError(f"{name}: the lower bound {lo.tolist()} is not below the upper bound {hi.tolist()}")
    if reparam == "log" and np.any(lo <= 0.0):
        raise ValueError(f"{name}: reparameterisation 'log' needs a positive lower bound, got {lo.tolist()}")
    for which, b in (("lower", lo), ("upper", hi)):
        try:
            scene.params[name] = b[0] if shape == () else b.reshape(shape)
        except ValueError as e:
            raise ValueError(f"{name}: the {which} bound is outside the values the scene accepts ({e})") from None
        finally:
            scene.params[name] = start
    s = np.asarray(start, dtype=np.float64).reshape(-1)
    outside = np.flatnonzero((s < lo) | (s > hi))
    if outside.size:
        i = int(outside[0])
        where = "" if shape == () else f" (component {i} of {s.size})"
        raise ValueError(f"{name}: the start value {s[i]:g}{where} is outside the bounds "
                         f"[{lo[i]:g}, {hi[i]:g}]")
    dtype = np.float32 if isinstance(start, np.ndarray) and start.dtype == np.float32 else np.float64
    return Parameter(name, shape, dtype, lo, hi, reparam, offset)


def check_target(scene: wr.Scene, sensor: str, image) -> np.ndarray:
    """Validate a target image for `sensor`; returns it as (H, W, 3) float32."""
    try:
        cam = scene.sensor(sensor)
    except KeyError as e:
        raise ValueError(e.args[0]) from None
    a = np.asarray(image, dtype=np.float32)
    want = (cam.height, cam.width, 3)
    if a.shape != want:
        raise ValueError(f"the target for sensor {sensor!r} has shape {a.shape}; the sensor's film "
                         f"is {cam.width}x{cam.height}, so expected {want}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"the target for sensor {sensor!r} contains NaN or inf")
    return a


class InverseProblem:
    """Recover `params` of `scene` so that its renders match `targets`.

    scene: a warp_rte.Scene; its current values are the start, and `evaluate` overwrites
        the optimised parameters.
    targets: {sensor id: (H, W, 3) image}; the loss sums over sensors.
    params: {"<id>.<field>": (lower, upper)}; each bound a number or an array shaped like the
        value (per-component bounds).
    reparam: {"<id>.<field>": "log" | "none"}; parameters not named use "none".
    loss: "l2" or "pyramid" (`pyramid_levels` levels; see optim.losses).
    spp: samples per pixel of every render and gradient (default: each sensor's own).
    boundary: passed to warp_rte.gradient: True adds the boundary terms (B) and (C) for
        geometric parameters (shape and sensor poses, vertex positions, fov); False keeps the
        interior term (A) alone, which is exact for parameters that move no edge.
    sppe, sppse: the boundary terms' camera edge samples and edge-sampling paths per pixel
        (warp_rte.gradient; default spp).
    threads: CPU threads of the renderer (default: its choice).
    device: the Warp device of every render and gradient ("cpu", or "cuda", "cuda:N":
        tests/test_cuda.py; untested on this project's machines, which have no GPU).
    executor: where each evaluation's views (one per target sensor) run: None, in this
        process, one after another; or an optim.RayExecutor, on the workers of a Ray
        cluster. The results are summed in the same order either way, so they are the same
        bit for bit.
    """

    def __init__(self, scene: wr.Scene, targets: Mapping[str, np.ndarray],
                 params: Mapping[str, tuple], loss: str = "l2", spp: int | None = None,
                 boundary: bool = True, reparam: Mapping[str, str] | None = None,
                 pyramid_levels: int = losses.DEFAULT_LEVELS, threads: int | None = None,
                 sppe: int | None = None, sppse: int | None = None, executor=None, device: str = "cpu"):
        if not targets:
            raise ValueError("an inverse problem needs at least one target image")
        if not params:
            raise ValueError("an inverse problem needs at least one parameter")
        if loss not in LOSSES:
            raise ValueError(f"unknown loss {loss!r}; expected one of {LOSSES}")
        reparam = dict(reparam or {})
        extra = sorted(set(reparam) - set(params))
        if extra:
            raise ValueError(f"reparameterisation given for {extra}, which are not among the parameters {list(params)}")
        for key, v in (("spp", spp), ("sppe", sppe), ("sppse", sppse)):
            if v is not None and (not isinstance(v, (int, np.integer)) or v < 1):
                raise ValueError(f"{key} must be a positive integer, got {v!r}")
        self.scene = scene
        self.targets = {sid: check_target(scene, sid, img) for sid, img in targets.items()}
        if loss == "pyramid":
            for sid, img in self.targets.items():
                try:
                    losses.check_levels(pyramid_levels, img.shape[0], img.shape[1])
                except ValueError as e:
                    raise ValueError(f"sensor {sid!r}: {e}") from None
        self.parameters: list[Parameter] = []
        offset = 0
        for name, bounds in params.items():
            p = make_parameter(scene, name, bounds, reparam.get(name, "none"), offset)
            self.parameters.append(p)
            offset += p.size
        self.size = offset
        self.loss = loss
        self.pyramid_levels = pyramid_levels
        self.spp = spp
        self.boundary = boundary
        self.sppe = sppe
        self.sppse = sppse
        self.threads = threads
        self.device = wr.check_device(device)
        self.executor = executor
        self.x0 = np.concatenate([p.to_unit(scene.params[p.name]) for p in self.parameters])
        self.x0 = np.clip(self.x0, 0.0, 1.0)

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.parameters]

    # ---------------------------------------------------------------- x <-> values
    def _check_x(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (self.size,):
            raise ValueError(f"x has shape {x.shape}; this problem has {self.size} components")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"x contains NaN or inf: {x.tolist()}")
        return np.clip(x, 0.0, 1.0)

    def values(self, x) -> dict[str, float | np.ndarray]:
        """Normalised x (size,) -> {name: scene value}. x is clipped to [0, 1]."""
        x = self._check_x(x)
        return {p.name: p.to_value(x[p.offset:p.offset + p.size]) for p in self.parameters}

    def apply(self, x) -> None:
        """Write the values of x into the scene."""
        for name, v in self.values(x).items():
            self.scene.params[name] = v

    # ---------------------------------------------------------------- evaluation
    def image_loss(self, image: np.ndarray, target: np.ndarray,
                   independent: np.ndarray | None = None) -> tuple[float, np.ndarray]:
        """The problem's loss of one image against one target, and its image adjoint."""
        if self.loss == "pyramid":
            return losses.pyramid(image, target, self.pyramid_levels, independent)
        return losses.l2(image, target, independent)

    def evaluate(self, x, seed: int, gradient: bool = True) -> tuple[float, np.ndarray | None]:
        """The loss at x and ∂loss/∂x (size,) float64, or None when `gradient` is False.

        Leaves the scene at the values of x. x is clipped to [0, 1].
        """
        x = self._check_x(x)
        self.apply(x)
        sensors = list(self.targets)
        if self.executor is None:
            views = [self.view(sid, seed, gradient) for sid in sensors]
        else:                                 # the same views elsewhere, returned in this order
            views = self.executor.run_views(self, self.values(x), sensors, seed, gradient)
        total = 0.0
        grads = {p.name: np.zeros(p.size) for p in self.parameters}
        for loss, g in views:                 # a fixed order: the sums are bit for bit the same
            total += loss
            if gradient:
                for name in grads:
                    grads[name] += g[name]
        if not gradient:
            return total, None
        out = np.empty(self.size)
        for p in self.parameters:
            u = x[p.offset:p.offset + p.size]
            out[p.offset:p.offset + p.size] = grads[p.name] * p.value_per_unit(u)
        return total, out

    def view(self, sensor: str, seed: int, gradient: bool) -> tuple[float, dict[str, np.ndarray] | None]:
        """One sensor's share of `evaluate` at the scene's current values: its loss, and
        ∂loss/∂value for every parameter as flat float64 arrays (None without gradient).
        Executors run this where the views are sent (optim.executors)."""
        image = wr.render(self.scene, spp=self.spp, seed=seed, sensor=sensor, threads=self.threads,
                          device=self.device)
        second = wr.render(self.scene, spp=self.spp, seed=gradient_seed(seed), sensor=sensor,
                           threads=self.threads, device=self.device)
        loss, adjoint = self.image_loss(image, self.targets[sensor], second)
        if not gradient:
            return loss, None
        g = wr.gradient(self.scene, adjoint, self.names, spp=self.spp, seed=gradient_seed(seed),
                        boundary=self.boundary, sensor=sensor, threads=self.threads,
                        sppe=self.sppe, sppse=self.sppse, device=self.device)
        return loss, {name: np.asarray(g[name], dtype=np.float64).reshape(-1) for name in self.names}

    def __getstate__(self) -> dict:
        """What an executor ships to its workers: everything but the executor itself."""
        state = dict(self.__dict__)
        state["executor"] = None
        return state

    def signature(self) -> dict:
        """What fixes the problem's trajectory, as JSON data: a checkpoint must match it."""
        h = hashlib.sha256()
        for sid in sorted(self.targets):
            h.update(sid.encode())
            h.update(self.targets[sid].tobytes())
        return {"params": [{"name": p.name, "lower": p.lower.tolist(), "upper": p.upper.tolist(),
                            "reparam": p.reparam} for p in self.parameters],
                "x0": self.x0.tolist(), "loss": self.loss, "pyramid_levels": self.pyramid_levels,
                "spp": self.spp, "boundary": self.boundary, "sppe": self.sppe,
                "sppse": self.sppse, "targets_sha256": h.hexdigest()}
