"""Render a Mitsuba 3 reference image of a scene XML, with its per-pixel standard error.

    python benchmarks/make_mitsuba_refs.py examples/scenes/fog_spot.xml --res 64 --spp 1024 \
        --batches 16 -o tests/data/fog_spot_mitsuba_64.npy

writes `fog_spot_mitsuba_64.npy`, the mean image, float32 (H, W, 3), row 0 at the top, and
`fog_spot_mitsuba_64_stderr.npy` beside it: the standard error of that mean, from the spread
of `--batches` independent renders (seeds 0, 1, ...) of spp/batches samples each.

The film's width and height are set to `--res` (WxH or one number for a square) in a copy
of the XML, so any scene works, whether or not it has a `$res` default. Needs mitsuba
(`pip install -e '.[bench]'`). The default variant is `scalar_rgb`: it runs everywhere
(`llvm_ad_rgb` is faster, but Dr.Jit's LLVM backend does not work with every system LLVM).
"""
from __future__ import annotations

import argparse
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np


def parse_res(text: str) -> tuple[int, int]:
    """'64' -> (64, 64); '96x64' -> (96, 64): (width, height)."""
    parts = text.lower().split("x")
    if len(parts) not in (1, 2) or not all(p.isdigit() and int(p) > 0 for p in parts):
        raise argparse.ArgumentTypeError(f"expected a resolution such as 64 or 96x64, got {text!r}")
    w = int(parts[0])
    return w, int(parts[-1])


def xml_with_resolution(xml_path: Path, width: int, height: int) -> str:
    """The scene XML's text with every sensor's film set to width x height."""
    root = ET.parse(xml_path).getroot()
    films = root.findall("./sensor/film")
    if not films:
        raise ValueError(f"{xml_path}: no <sensor><film> to set the resolution of")
    for film in films:
        for name, value in (("width", width), ("height", height)):
            el = film.find(f"./integer[@name='{name}']")
            if el is None:
                el = ET.SubElement(film, "integer", name=name)
            el.set("value", str(value))
    return ET.tostring(root, encoding="unicode")


def render_batches(xml_path: Path, width: int, height: int, spp: int, batches: int,
                   variant: str) -> tuple[np.ndarray, np.ndarray]:
    """Mean image (H, W, 3) float32 and its standard error (H, W, 3) float32."""
    import mitsuba as mi

    mi.set_variant(variant)
    mi.file_resolver().prepend(str(xml_path.resolve().parent))
    scene = mi.load_string(xml_with_resolution(xml_path, width, height))
    per_batch = spp // batches
    images = []
    for seed in range(batches):
        img = np.array(mi.render(scene, spp=per_batch, seed=seed), dtype=np.float64)
        if img.ndim == 2 or img.shape[2] == 1:          # a luminance film
            img = np.repeat(img.reshape(height, width, 1), 3, axis=2)
        images.append(img[:, :, :3])                     # drop alpha if the film has one
    stack = np.stack(images)                             # (batches, H, W, 3)
    mean = stack.mean(axis=0)
    stderr = stack.std(axis=0, ddof=1) / np.sqrt(batches)
    return mean.astype(np.float32), stderr.astype(np.float32)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("xml", type=Path, help="scene file (Mitsuba 3 XML)")
    p.add_argument("--res", type=parse_res, required=True, help="film resolution: 64 or WxH")
    p.add_argument("--spp", type=int, default=1024, help="total samples per pixel (default 1024)")
    p.add_argument("--batches", type=int, default=16, help="independent batches, at least 2 (default 16)")
    p.add_argument("--variant", default="scalar_rgb", help="Mitsuba variant, an RGB one (default scalar_rgb)")
    p.add_argument("-o", "--output", type=Path, required=True, help="mean image .npy; the stderr goes beside it")
    args = p.parse_args()
    if args.batches < 2 or args.spp % args.batches != 0:
        p.error(f"--spp {args.spp} must be a multiple of --batches {args.batches}, and --batches at least 2")
    if args.output.suffix != ".npy":
        p.error(f"{args.output}: the output must be a .npy file")

    width, height = args.res
    t0 = time.perf_counter()
    mean, stderr = render_batches(args.xml, width, height, args.spp, args.batches, args.variant)
    seconds = time.perf_counter() - t0
    err_path = args.output.with_name(args.output.stem + "_stderr.npy")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    np.save(args.output, mean)
    np.save(err_path, stderr)
    print(f"{args.xml}: {width}x{height}, {args.spp} spp in {args.batches} batches, {args.variant}, {seconds:.1f} s")
    print(f"mean radiance per channel {mean.mean(axis=(0, 1))}, median stderr/mean "
          f"{np.median(stderr / np.maximum(mean, 1e-6)):.3%}")
    print(f"wrote {args.output}")
    print(f"wrote {err_path}")


if __name__ == "__main__":
    main()
