"""`warp-rte optimize problem.toml`: an inverse problem described in a TOML file.

    scene = "scenes/fog_spot.xml"      # relative to this file
    output = "out/fog"                 # folder for the results, relative to this file
    method = "LD_MMA"                  # "adam" or any nlopt algorithm name (default LD_MMA)
    iterations = 30                    # default 50 (nlopt: objective evaluations)
    seed = 0                           # default 0
    spp = 8                            # default: each sensor's sample_count
    loss = "l2"                        # or "pyramid" (default l2)
    pyramid_levels = 4                 # loss "pyramid" only (default 4)
    boundary = true                    # default true: terms (B), (C) for geometric params
    sppe = 8                           # boundary terms: camera edge samples per pixel
    sppse = 8                          #   and edge-sampling paths per pixel (default: spp)
    lr = 0.02                          # Adam's rate / nlopt's initial step, normalised units
    lr_decay = 0.97                    # Adam: the step at iteration k is lr * lr_decay^k (default 1)
    xtol_rel = 1e-4                    # nlopt stopping tolerances (optional)
    ftol_rel = 1e-6
    final_spp = 64                     # the final render's spp (default: the sensor's)

    [defaults]                         # values for the scene's <default> parameters
    res = 32

    [targets.camera]                   # one table per sensor id; either a file ...
    file = "camera.exr"                # .exr or .png, relative to this file
    [targets.camera2]                  # ... or synthesised: the scene rendered with
    render_at = { "fog.sigma_t" = 2.0 }  # these parameter values
    spp = 256                          # default: the sensor's sample_count
    seed = 1                           # default 1, not the optimisation's seed

    [params."fog.sigma_t"]             # one table per parameter "<id>.<field>"
    bounds = [0.1, 10.0]               # [lower, upper]; each a number or a list per component
    start = 1.0                        # default: the scene's value
    reparam = "log"                    # "none" (default) or "log"
    lr = 0.05                          # this parameter's rate (default: the top-level lr)
    truth = 2.0                        # drawn in the plots; default: the value the first
                                       # synthesised target was rendered with

The output folder receives history.json (the run, its stop reason and the recovered values),
loss.png, params.png, target_<sensor>.png, final_<sensor>.exr and final_<sensor>.png, and
checkpoint.json (written every iteration; `--resume` continues from it). One run at a time
writes into a folder (a lock), every file is written atomically, and a folder that holds an
earlier run's checkpoint is refused unless `--resume` or `--overwrite` is given.

Every mistake in the file is a ProblemFileError (a ValueError) naming the file and the key:
    problem.toml: params."fog.sigmat": unknown scene parameter 'fog.sigmat'; ...
Unknown keys are refused, never ignored.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:                       # Python 3.10 (Ubuntu 22.04): the same parser, from PyPI
    import tomli as tomllib

import warp_rte as wr
from warp_rte import optim
from warp_rte.files import FolderLock, atomic_write_text

_TOP_KEYS = {"scene", "output", "method", "iterations", "seed", "spp", "loss", "pyramid_levels",
             "boundary", "sppe", "sppse", "lr", "lr_decay", "xtol_rel", "ftol_rel", "final_spp", "defaults", "targets", "params"}
_TARGET_KEYS = {"file", "render_at", "spp", "seed"}
_PARAM_KEYS = {"bounds", "start", "reparam", "lr", "truth"}
_MISSING = object()
TARGET_SEED = 1
CHECKPOINT = "checkpoint.json"


class ProblemFileError(ValueError):
    """A mistake in a problem file; the message names the file and the key."""


def _message(e: Exception) -> str:
    return str(e.args[0]) if isinstance(e, KeyError) and e.args else str(e)


@contextmanager
def _at(path: Path, key: str) -> Iterator[None]:
    """Turn a ValueError, KeyError or OSError (a missing target file) raised while using `key`
    into a ProblemFileError naming the file and the key."""
    try:
        yield
    except ProblemFileError:
        raise
    except (ValueError, KeyError, OSError) as e:
        raise ProblemFileError(f"{path}: {key}: {_message(e)}") from None


def _quote(name: str) -> str:
    """A TOML key as written in the file: dotted parameter names in quotes."""
    return f'"{name}"' if "." in name else name


class _Table:
    """One TOML table, with its key path for messages. Unknown keys are refused."""

    def __init__(self, path: Path, key: str, data: Any, allowed: set[str] | None):
        if not isinstance(data, dict):
            raise ProblemFileError(f"{path}: {key}: expected a table, got {type(data).__name__} {data!r}")
        self.path, self.key, self.data = path, key, data
        if allowed is not None:
            unknown = sorted(set(data) - allowed)
            if unknown:
                raise ProblemFileError(f"{path}: {self.sub(unknown[0])}: unknown key; expected one of "
                                       f"{', '.join(sorted(allowed))}")

    def sub(self, key: str) -> str:
        return f"{self.key}.{_quote(key)}" if self.key else _quote(key)

    def get(self, key: str, kinds: tuple[type, ...], default: Any = _MISSING) -> Any:
        if key not in self.data:
            if default is _MISSING:
                raise ProblemFileError(f"{self.path}: {self.sub(key)}: missing")
            return default
        v = self.data[key]
        if isinstance(v, bool) and bool not in kinds or not isinstance(v, kinds):
            want = " or ".join(k.__name__ for k in kinds)
            raise ProblemFileError(f"{self.path}: {self.sub(key)}: expected {want}, got {v!r}")
        return v

    def table(self, key: str, allowed: set[str] | None, default: Any = _MISSING) -> "_Table":
        return _Table(self.path, self.sub(key), self.get(key, (dict,), default), allowed)


def _number_or_list(value: Any) -> float | np.ndarray:
    """A TOML number or (nested) list of numbers as a float or a float64 array."""
    if isinstance(value, bool):
        raise ValueError(f"expected a number or a list of numbers, got {value!r}")
    a = np.asarray(value, dtype=np.float64)      # ValueError for strings, ragged lists
    return float(a) if a.ndim == 0 else a


def _positive_int(t: _Table, key: str, default: Any) -> int | None:
    v = t.get(key, (int,), default)
    if v is not None and v < 1:
        raise ProblemFileError(f"{t.path}: {t.sub(key)}: expected a positive integer, got {v}")
    return v


def _seed(t: _Table, key: str, default: int) -> int:
    v = t.get(key, (int,), default)
    if not 0 <= v < optim.SEED_LIMIT:
        raise ProblemFileError(f"{t.path}: {t.sub(key)}: expected an integer in [0, 2^31), got {v}")
    return v


# --------------------------------------------------------------------------- reading
def _load_scene(path: Path, top: _Table) -> wr.Scene:
    scene_path = path.parent / top.get("scene", (str,))
    defaults = top.table("defaults", None, {})
    values = {}
    for k, v in defaults.data.items():
        if isinstance(v, (dict, list)):
            raise ProblemFileError(f"{path}: {defaults.sub(k)}: expected a string or a number, got {v!r}")
        values[k] = str(v).lower() if isinstance(v, bool) else str(v)
    if not scene_path.is_file():
        raise ProblemFileError(f"{path}: scene: {scene_path}: no such scene file")
    with _at(path, "scene"):
        return wr.load_file(str(scene_path), **values)


def _targets(path: Path, top: _Table, scene: wr.Scene, threads: int | None,
             device: str = "cpu") -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """{sensor: target image}, and the parameter values the first synthesised one used."""
    targets_t = top.table("targets", None)
    if not targets_t.data:
        raise ProblemFileError(f"{path}: targets: expected at least one [targets.<sensor id>] table")
    out: dict[str, np.ndarray] = {}
    truth: dict[str, Any] = {}
    for sid in targets_t.data:
        t = targets_t.table(sid, _TARGET_KEYS)
        with _at(path, t.key):
            scene.sensor(sid)
        has_file, has_render = "file" in t.data, "render_at" in t.data
        if has_file == has_render:
            raise ProblemFileError(f"{path}: {t.key}: give either file or render_at")
        if has_file:
            for k in ("spp", "seed"):
                if k in t.data:
                    raise ProblemFileError(f"{path}: {t.sub(k)}: applies to render_at targets only")
            with _at(path, t.sub("file")):
                image = wr.read_image(path.parent / t.get("file", (str,)))
                out[sid] = optim.check_target(scene, sid, image)
            continue
        render_at = t.table("render_at", None)
        spp = _positive_int(t, "spp", None)
        seed = _seed(t, "seed", TARGET_SEED)
        saved = {}
        try:
            for name, value in render_at.data.items():
                with _at(path, render_at.sub(name)):
                    saved[name] = scene.params[name]
                    scene.params[name] = _number_or_list(value)
            with _at(path, t.key):
                out[sid] = wr.render(scene, spp=spp, seed=seed, sensor=sid, threads=threads, device=device)
            if not truth:
                truth = {name: scene.params[name] for name in scene.params}
        finally:
            for name, value in saved.items():
                scene.params[name] = value
    return out, truth


def _params(path: Path, top: _Table, scene: wr.Scene):
    """Set the start values; returns bounds, reparams, per-parameter rates and truths."""
    params_t = top.table("params", None)
    if not params_t.data:
        raise ProblemFileError(f'{path}: params: expected at least one [params."<id>.<field>"] table')
    bounds, reparam, rates, truth = {}, {}, {}, {}
    for name in params_t.data:
        key = params_t.sub(name)
        if name not in scene.params:
            raise ProblemFileError(f"{path}: {key}: unknown scene parameter {name!r}; the scene's "
                                   f"parameters: {', '.join(scene.params)}")
        p = params_t.table(name, _PARAM_KEYS)
        b = p.get("bounds", (list,))
        if len(b) != 2:
            raise ProblemFileError(f"{path}: {p.sub('bounds')}: expected [lower, upper], got {b!r}")
        with _at(path, p.sub("bounds")):
            bounds[name] = (_number_or_list(b[0]), _number_or_list(b[1]))
        if "start" in p.data:
            with _at(path, p.sub("start")):
                scene.params[name] = _number_or_list(p.data["start"])
        reparam[name] = p.get("reparam", (str,), "none")
        if reparam[name] not in optim.REPARAMS:
            raise ProblemFileError(f"{path}: {p.sub('reparam')}: unknown reparameterisation "
                                   f"{reparam[name]!r}; expected one of {', '.join(optim.REPARAMS)}")
        with _at(path, p.sub("bounds")):
            optim.make_parameter(scene, name, bounds[name], reparam[name])
        lr = p.get("lr", (int, float), None)
        if lr is not None:
            rates[name] = float(lr)
        if "truth" in p.data:
            with _at(path, p.sub("truth")):
                truth[name] = _number_or_list(p.data["truth"])
    return bounds, reparam, rates, truth


# --------------------------------------------------------------------------- running
def run_problem_file(path: str | Path, resume: bool = False, threads: int | None = None,
                     progress: bool = True, overwrite: bool = False, device: str = "cpu") -> optim.Result:
    """Read a problem file, solve it, and write the results into its output folder.

    The folder is locked for the run (a second writer is refused), and a folder that holds
    an earlier run's checkpoint is refused unless `resume` (continue it) or `overwrite`
    (start afresh) is given. `device`: the Warp device of every render and gradient."""
    return _run_file(Path(path), resume, threads, progress, overwrite, device)[0]


def _claim_output(path: Path, output: Path, resume: bool, overwrite: bool) -> None:
    """Refuse to start over an earlier run's checkpoint without --resume or --overwrite."""
    if resume and overwrite:
        raise ProblemFileError(f"{path}: give --resume or --overwrite, not both")
    ckpt = output / CHECKPOINT
    if ckpt.exists() and not (resume or overwrite):
        try:
            done = len(json.loads(ckpt.read_text()).get("history", []))
            what = f"{done} evaluations"
        except (OSError, ValueError, AttributeError):
            what = "an unreadable state"
        raise ProblemFileError(f"{path}: the output folder {output} holds the checkpoint of an earlier "
                               f"run ({what}); pass --resume to continue it or --overwrite to start afresh")


def _run_file(path: Path, resume: bool, threads: int | None, progress: bool,
              overwrite: bool = False, device: str = "cpu") -> tuple[optim.Result, Path, dict[str, Any]]:
    """run_problem_file, also returning the output folder and the known true values."""
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ProblemFileError(f"{path}: no such problem file") from None
    except tomllib.TOMLDecodeError as e:
        raise ProblemFileError(f"{path}: not valid TOML ({e})") from None
    top = _Table(path, "", data, _TOP_KEYS)
    method = top.get("method", (str,), "LD_MMA")
    with _at(path, "method"):
        optim.check_method(method)
    iterations = _positive_int(top, "iterations", 50)
    seed = _seed(top, "seed", 0)
    spp = _positive_int(top, "spp", None)
    final_spp = _positive_int(top, "final_spp", None)
    loss = top.get("loss", (str,), "l2")
    if loss not in optim.LOSSES:
        raise ProblemFileError(f"{path}: loss: unknown loss {loss!r}; expected one of {', '.join(optim.LOSSES)}")
    levels = _positive_int(top, "pyramid_levels", optim.DEFAULT_LEVELS)
    boundary = top.get("boundary", (bool,), True)
    sppe = _positive_int(top, "sppe", None)
    sppse = _positive_int(top, "sppse", None)
    lr = top.get("lr", (int, float), None)
    lr_decay = top.get("lr_decay", (int, float), 1.0)
    tolerances = {k: top.get(k, (int, float), None) for k in ("xtol_rel", "ftol_rel")}
    output = path.parent / top.get("output", (str,))
    try:
        output.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ProblemFileError(f"{path}: output: cannot create {output} ({e.strerror or e})") from None
    with FolderLock(output):           # held until the last output is written
        _claim_output(path, output, resume, overwrite)
        scene = _load_scene(path, top)
        targets, truth = _targets(path, top, scene, threads, device)
        if loss == "pyramid":
            for sid, image in targets.items():
                with _at(path, "pyramid_levels"):
                    optim.check_levels(levels, image.shape[0], image.shape[1])
        bounds, reparam, rates, given_truth = _params(path, top, scene)
        truth = {name: given_truth.get(name, truth.get(name)) for name in bounds}
        truth = {k: v for k, v in truth.items() if v is not None}
        problem = optim.InverseProblem(scene, targets, bounds, loss=loss, spp=spp, boundary=boundary,
                                       reparam=reparam, pyramid_levels=levels, threads=threads,
                                       sppe=sppe, sppse=sppse, device=device)
        if rates:
            lr = {name: rates.get(name, lr) for name in bounds if name in rates or lr is not None}
        try:
            result = optim.solve(problem, method=method, max_iter=iterations, seed=seed, lr=lr, lr_decay=lr_decay,
                                 checkpoint=output / CHECKPOINT, resume=resume, progress=progress,
                                 **{k: v for k, v in tolerances.items() if v is not None})
        except ValueError as e:       # e.g. boundary = true for a point light's pose
            raise ProblemFileError(f"{path}: {e}") from None
        _write_outputs(output, path, problem, result, truth, final_spp, threads, device)
        return result, output, truth


def _jsonable(v: Any) -> Any:
    return v.tolist() if isinstance(v, np.ndarray) else v


def _write_outputs(output: Path, path: Path, problem: optim.InverseProblem, result: optim.Result,
                   truth: dict[str, Any], final_spp: int | None, threads: int | None, device: str) -> None:
    summary = {"problem": str(path), "method": result.method, "stop_reason": result.stop_reason,
               "params": {k: _jsonable(v) for k, v in result.params.items()},
               "truth": {k: _jsonable(v) for k, v in truth.items()}, "history": result.history}
    atomic_write_text(output / "history.json", json.dumps(summary, indent=1))
    optim.plot_loss(result.history, output / "loss.png", title=f"{path.name}: {result.method}")
    optim.plot_params(result.history, output / "params.png", truth=truth)
    for sid, target in problem.targets.items():
        wr.write_image(output / f"target_{sid}.png", target)
        image = wr.render(problem.scene, spp=final_spp, seed=0, sensor=sid, threads=threads, device=device)
        wr.write_image(output / f"final_{sid}.exr", image)
        wr.write_image(output / f"final_{sid}.png", image)


# --------------------------------------------------------------------------- the subcommand
def add_optimize_subcommand(subparsers: argparse._SubParsersAction) -> None:
    """Declare `warp-rte optimize PROBLEM.toml [--resume] [--threads T] [--device D]`."""
    p = subparsers.add_parser("optimize", help="solve an inverse problem described in a TOML file")
    p.add_argument("problem", help="TOML problem file (see warp_rte.optimize_cli)")
    p.add_argument("--resume", action="store_true",
                   help="continue from the output folder's checkpoint.json")
    p.add_argument("--overwrite", action="store_true",
                   help="start afresh even though the output folder holds an earlier run's checkpoint")
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: the renderer's choice)")
    p.add_argument("--device", default="cpu",
                   help="Warp device: cpu (default) or cuda, cuda:N (tests/test_cuda.py; untested here, no GPU)")
    p.set_defaults(func=cmd_optimize)


def cmd_optimize(args: argparse.Namespace) -> int:
    """Run `warp-rte optimize`; prints the recovered values and where the results went."""
    t0 = time.perf_counter()
    result, output, truth = _run_file(Path(args.problem), args.resume, args.threads, progress=True,
                                      overwrite=args.overwrite, device=args.device)
    seconds = time.perf_counter() - t0
    h = result.history
    print(f"{result.method}: {len(h)} iterations, {result.stop_reason}; final loss {h[-1]['loss']:.6g}; "
          f"{np.mean([r['seconds'] for r in h]):.3f} s per iteration, {seconds:.1f} s in all")
    for name, value in result.params.items():
        line = f"  {name} = {np.round(np.asarray(value), 4).tolist()}"
        if name in truth:
            line += f"  (truth {np.round(np.asarray(truth[name]), 4).tolist()})"
        print(line)
    print(f"wrote {output}")
    return 0
