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
import sys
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
EXAMPLE = REPO / "examples" / "scenes" / "fog_spot.xml"

# Fields that move geometry (a visibility discontinuity) or a medium's grid: left out of the
# "representative" parameter set, which times the interior term of everything else.
POSE_FIELDS = ("translate", "rotate", "vertex_positions", "fov")


def peak_rss_mib() -> float:
    """Peak resident memory of this process so far, MiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # Linux: KiB


def isolated(fn, *args):
    """fn(*args) in a fresh process: clean peak memory, and a crash (Dr.Jit's LLVM backend
    can abort the process) raises BrokenProcessPool here instead of ending the benchmark."""
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(fn, *args).result()


def scene_files(folder: Path | None) -> list[Path]:
    """The *.xml files of the folder (or of the default one), then the bundled example.

    The default folder is `../shared/refs` next to the repository, else `tests/data/refs`.
    """
    if folder is None:
        candidates = [REPO.parent / "shared" / "refs", REPO / "tests" / "data" / "refs"]
        folder = next((c for c in candidates if c.is_dir()), None)
    elif not folder.is_dir():
        sys.exit(f"{folder}: no such folder")
    found = sorted(folder.glob("*.xml")) if folder is not None else []
    return found + [EXAMPLE]


def have_mitsuba() -> bool:
    return importlib.util.find_spec("mitsuba") is not None


def threads_label(threads: int | None) -> str:
    return str(threads) if threads is not None else f"default ({os.cpu_count()} cores)"


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def quiet_warp() -> None:
    """Keep Warp's start-up banner and module-load lines off stdout, where the table goes."""
    import warp as wp

    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING


def representative_params(scene) -> list[str]:
    """Every medium, BSDF and emitter parameter of the scene except poses: the set whose
    interior derivative `wr.gradient(..., boundary=False)` computes without moving geometry."""
    out = []
    for name in scene.params:
        kind = scene.params._lookup(name)[0]
        if kind in ("medium", "bsdf", "emitter") and name.rsplit(".", 1)[1] not in POSE_FIELDS:
            out.append(name)
    return out
