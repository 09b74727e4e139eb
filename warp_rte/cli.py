"""The `warp-rte` command line.

    warp-rte render scene.xml -o out.exr [--spp N] [--seed S] [-D name=value ...]
                              [--sensor ID] [--threads T]
    warp-rte derivative scene.xml --param fog.sigma_t -o d.exr [--direction 1,0,0]
                              [--no-boundary] [--spp N] [--seed S] [-D ...] [--sensor ID] [--threads T]

Each writes a float32 RGB EXR and a PNG preview beside it (same name, `.png`): tone-mapped
sRGB for a render, a blue-white-red colour map for a derivative.

A subcommand is a pair: `_add_<name>(subparsers, common)` declares its arguments and
`_cmd_<name>(args) -> int` runs it. Errors a user can make (a missing file, bad -D syntax,
an unknown parameter or sensor, a value the scene refuses, a film too large for the memory)
print one line to stderr and exit with status 2. A non-finite result or a kernel cache that
cannot be healed prints one line and exits with 1; anything else is a bug and keeps its
traceback.
"""
from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

import warp_rte as wr
from warp_rte.files import check_writable
from warp_rte.image_io import save_derivative_png, write_image
from warp_rte.kernel_cache import KernelCacheError
from warp_rte.optimize_cli import add_optimize_subcommand
from warp_rte.render import NonFiniteResultError
from warp_rte.scene import Scene

EXIT_USAGE = 2
EXIT_FAILURE = 1
_DEFINE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


class UsageError(Exception):
    """A mistake in the command line or its inputs; reported in one line, exit status 2."""


# --------------------------------------------------------------------------- argument types
def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def _vector(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers such as 1,0,0, got {text!r}") from None


def parse_defines(items: list[str]) -> dict[str, str]:
    """['spp=16', 'sigma_t=2'] -> {'spp': '16', 'sigma_t': '2'}: values for the XML's `<default>`s."""
    out: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not _DEFINE_NAME.match(name):
            raise UsageError(f"bad -D {item!r}: expected name=value, with a name of letters, digits and _")
        if name in out:
            raise UsageError(f"-D {name} is given twice")
        out[name] = value
    return out


# --------------------------------------------------------------------------- shared steps
def _load(args: argparse.Namespace) -> Scene:
    defaults = parse_defines(args.define)
    path = Path(args.scene)
    if not path.is_file():
        raise UsageError(f"{path}: no such scene file")
    scene = wr.load_file(str(path), **defaults)
    if args.equiangular:
        scene.integrator.equiangular = True
    return scene


def _outputs(out: str) -> tuple[Path, Path]:
    """The EXR path the user asked for and the PNG preview beside it; creates the folder and
    checks that it can write there (before rendering, so that no render is lost to a folder
    it cannot write)."""
    exr = Path(out)
    if exr.suffix.lower() != ".exr":
        raise UsageError(f"{exr}: the output must be an .exr file (a .png preview is written beside it)")
    try:
        exr.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"{exr}: cannot create the folder {exr.parent} ({e.strerror or e})") from None
    if exr.is_dir():
        raise UsageError(f"{exr}: is a folder; give the name of the .exr file to write")
    check_writable(exr.parent)
    return exr, exr.with_suffix(".png")


def _spp(args: argparse.Namespace, scene: Scene) -> int:
    """The sample count the render will use; looking the sensor up also checks --sensor."""
    sensor = scene.sensor(args.sensor)
    return args.spp if args.spp is not None else sensor.spp


# --------------------------------------------------------------------------- render
def _add_render(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser("render", parents=[common], help="render an image")
    p.set_defaults(func=_cmd_render)


def _cmd_render(args: argparse.Namespace) -> int:
    scene = _load(args)
    spp = _spp(args, scene)
    exr, png = _outputs(args.output)
    t0 = time.perf_counter()
    img = wr.render(scene, spp=args.spp, seed=args.seed, sensor=args.sensor,
                    threads=args.threads, progress=True, device=args.device)
    seconds = time.perf_counter() - t0
    write_image(exr, img)
    write_image(png, img)
    h, w = img.shape[:2]
    print(f"rendered {w}x{h} at {spp} spp in {seconds:.2f} s")
    print(f"wrote {exr}")
    print(f"wrote {png}")
    return 0


# --------------------------------------------------------------------------- derivative
def _add_derivative(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser("derivative", parents=[common], help="render the derivative image dI/dparam")
    p.add_argument("--param", required=True, help='scene parameter "<id>.<field>", e.g. fog.sigma_t')
    p.add_argument("--direction", type=_vector, default=None,
                   help="perturbation direction of a vector parameter, e.g. 1,0,0")
    p.add_argument("--no-boundary", dest="boundary", action="store_false",
                   help="drop the boundary terms (interior derivative only)")
    p.set_defaults(func=_cmd_derivative)


def _cmd_derivative(args: argparse.Namespace) -> int:
    scene = _load(args)
    if args.param not in scene.params:
        raise UsageError(f"unknown parameter {args.param!r}; the scene's parameters: {', '.join(scene.params)}")
    spp = _spp(args, scene)
    exr, png = _outputs(args.output)
    t0 = time.perf_counter()
    d = wr.derivative_image(scene, args.param, direction=args.direction, spp=args.spp, seed=args.seed,
                            boundary=args.boundary, sensor=args.sensor, threads=args.threads,
                            progress=True, device=args.device)
    seconds = time.perf_counter() - t0
    write_image(exr, d)
    scale = save_derivative_png(png, d)
    h, w = d.shape[:2]
    terms = "with" if args.boundary else "without"
    print(f"derivative by {args.param} ({w}x{h}, {spp} spp, {terms} boundary terms) in {seconds:.2f} s")
    print(f"wrote {exr}")
    print(f"wrote {png} (blue -{scale:.3g}, white 0, red +{scale:.3g}; channel mean)")
    return 0


# --------------------------------------------------------------------------- entry point
def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("warp-rte")
    except PackageNotFoundError:
        return "unknown (not installed)"


def _build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("scene", help="Mitsuba 3 XML scene file")
    common.add_argument("-o", "--output", required=True, help="output .exr (a .png preview goes beside it)")
    common.add_argument("--spp", type=_positive_int, default=None,
                        help="samples per pixel (default: the scene's sample_count)")
    common.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    common.add_argument("-D", dest="define", action="append", default=[], metavar="NAME=VALUE",
                        help="set an XML <default> parameter; repeatable")
    common.add_argument("--sensor", default=None, help="sensor id (default: the first sensor)")
    common.add_argument("--threads", type=_positive_int, default=None,
                        help="CPU threads (default: the renderer's choice)")
    common.add_argument("--device", default="cpu",
                        help="Warp device: cpu (default) or cuda, cuda:N (tests/test_cuda.py; untested here, no GPU)")
    common.add_argument("--equiangular", action="store_true",
                        help="equiangular sampling of light in homogeneous media, combined with free flight "
                             "by MIS (docs/equiangular.md); the integrator property 'equiangular' does the same")

    parser = argparse.ArgumentParser(prog="warp-rte", description="Differentiable volumetric rendering on NVIDIA Warp.")
    parser.add_argument("--version", action="version", version=f"warp-rte {_package_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_render(sub, common)
    _add_derivative(sub, common)
    add_optimize_subcommand(sub)
    return parser


def _message(e: Exception) -> str:
    # str(KeyError('x')) is "'x'" with quotes; its argument is the message itself.
    return str(e.args[0]) if isinstance(e, KeyError) and e.args else str(e)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (argparse exits with 2 on bad arguments)."""
    args = _build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (UsageError, OSError, ValueError, KeyError) as e:
        print(f"warp-rte {args.command}: error: {_message(e)}", file=sys.stderr)
        return EXIT_USAGE
    except MemoryError:
        print(f"warp-rte {args.command}: error: out of memory; lower the resolution (-D), spp or "
              "--threads", file=sys.stderr)
        return EXIT_USAGE
    except (NonFiniteResultError, KernelCacheError) as e:     # not the user's doing: exit 1
        print(f"warp-rte {args.command}: error: {e}", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
