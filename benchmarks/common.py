"""Helpers shared by the benchmark scripts (render.py, gradient.py, memory.py).

The scripts are run as `python benchmarks/NAME.py`, which puts this folder on sys.path, so
they import this module as `common`. Each measurement runs in a fresh process (`isolated`),
so the peak resident memory it reports is that measurement's own.
"""
from __future__ import annotations

import importlib.util
import multiprocessing
import os
import resource
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def _load_stdlib_profile() -> None:
    """Import the standard library's `profile` while this folder is off the module path.

    benchmarks/profile.py has the same name, and cProfile, which Warp imports, imports
    `profile`: with this folder first on sys.path (as for every script run from here) it
    would get our script. Once the standard module is in sys.modules, it is the one used."""
    here = Path(__file__).resolve().parent
    saved = sys.path[:]
    sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != here]
    try:
        import cProfile  # noqa: F401  (imports the standard `profile`)
    finally:
        sys.path[:] = saved


_load_stdlib_profile()

# Mitsuba's llvm_ad_rgb variant needs LLVM 19 (LLVM 15 aborts its volpath); Debian's
# libllvm19 puts it here. An explicit DRJIT_LIBLLVM_PATH wins.
LLVM19 = "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1"
if os.path.exists(LLVM19):
    os.environ.setdefault("DRJIT_LIBLLVM_PATH", LLVM19)
EXAMPLE = REPO / "examples" / "scenes" / "fog_spot.xml"

# Fields that move geometry (a visibility discontinuity) or a medium's grid: left out of the
# "representative" parameter set, which times the interior term of everything else.
POSE_FIELDS = ("translate", "rotate", "vertex_positions", "fov")


def peak_rss_mib() -> float:
    """Peak resident memory of this process so far, MiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # Linux: KiB


def isolated(fn, *args, package: Path | None = None):
    """fn(*args) in a fresh process: clean peak memory, and a crash (Dr.Jit's LLVM backend
    can abort the process) raises BrokenProcessPool here instead of ending the benchmark.
    package: a folder holding another warp_rte (`baseline_package`), imported instead of
    this checkout's."""
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(_call_with_package, package, fn, *args).result()


def _call_with_package(package: Path | None, fn, *args):
    if package is not None:
        sys.path.insert(0, str(package))
    return fn(*args)


def baseline_package(rev: str) -> Path:
    """warp-rte as of commit `rev`, installed into a folder of its own, so that a benchmark
    times the old and the new code in one run (on one machine, in one load).

    A `git worktree` of `rev` is made under the system's temporary folder and installed
    there with `pip install --no-deps --target` (the package maps kernels/ and optim/ into
    warp_rte, so the source folder itself is not importable). Both are reused by later runs.
    """
    sha = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", rev], capture_output=True,
                         text=True, check=True).stdout.strip()
    root = Path(tempfile.gettempdir()) / f"warp-rte-baseline-{sha}"
    pkg = root / "pkg"
    if not (pkg / "warp_rte").is_dir():
        if not (root / "src").is_dir():
            subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(root / "src"), sha],
                           check=True, capture_output=True)
        subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(pkg),
                        str(root / "src")], check=True)
    return pkg


def commit_label(rev: str = "HEAD") -> str:
    """The short hash of `rev`, with "+changes" when the work tree differs from HEAD."""
    try:
        sha = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", rev], capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = rev == "HEAD" and subprocess.run(["git", "-C", str(REPO), "diff", "--quiet", "HEAD"]).returncode
        return sha + ("+changes" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def scene_files(folder: Path | None) -> list[Path]:
    """The *.xml files of the folder (default: tests/data/refs), then the bundled example."""
    if folder is None:
        folder = REPO / "tests" / "data" / "refs"
    if not folder.is_dir():
        sys.exit(f"{folder}: no such folder")
    found = sorted(folder.glob("*.xml"))
    return found + [EXAMPLE]


def have_mitsuba() -> bool:
    return importlib.util.find_spec("mitsuba") is not None


def threads_label(threads: int | None) -> str:
    return str(threads) if threads is not None else f"default ({os.cpu_count()} cores)"


def best_time(fn, repeat: int) -> float:
    """The least wall-clock seconds over `repeat` calls of fn()."""
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def quiet_warp() -> None:
    """Keep Warp's start-up banner and module-load lines off stdout, where the table goes."""
    import warp as wp

    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING


def param_entry(scene, name: str):
    """scene.params.entry(name): (kind, object, field). Commits before SceneParams.entry
    (`--against 969a861`) called it `_lookup`."""
    entry = getattr(scene.params, "entry", None) or getattr(scene.params, "_lookup")
    return entry(name)


def representative_params(scene) -> list[str]:
    """Every medium, BSDF and emitter parameter of the scene except poses: the set whose
    interior derivative `wr.gradient(..., boundary=False)` computes without moving geometry."""
    out = []
    for name in scene.params:
        kind = param_entry(scene, name)[0]
        if kind in ("medium", "bsdf", "emitter") and name.rsplit(".", 1)[1] not in POSE_FIELDS:
            out.append(name)
    return out
