"""Loading the package's Warp modules, healing a corrupt kernel cache once.

Warp compiles each Python module of kernels into one object file under
`wp.config.kernel_cache_dir/wp_<module>_<hash>/` (`.o`, `.meta`, `.cpp`) and loads it again
on later runs without compiling. A truncated `.o` (a full disk, a killed copy) then gives
`Failed to load CPU module` on every run, and a garbage `.meta` a `JSONDecodeError` from
inside Warp; neither names the cache, and Warp never recompiles (measured, Warp 1.19).

`load(module, device)` loads a module explicitly before its first launch. If Warp cannot
load it, the module's own cache folder is removed, one warning line says so, and the
module is compiled again, once. If that fails too, KernelCacheError names the folder and
how to clear the cache. `wp.load_module` loads the variant a CPU launch uses (block_dim 1),
so the explicit load compiles nothing that the launch would not. Loads (and Warp's
initialisation) run at log level WARNING, restored after.
"""
from __future__ import annotations

import logging
import os
import shutil
import threading
import types
from contextlib import contextmanager

import warp as wp

log = logging.getLogger("warp_rte")
_loaded: set[tuple[str, str]] = set()
_lock = threading.Lock()


class KernelCacheError(RuntimeError):
    """Warp could not load a module even after its cache entry was cleared."""


def _cache_dirs(name: str) -> list[str]:
    """The cache folders of Warp module `name` for the variants Warp has resolved."""
    m = wp.get_module(name)
    out = []
    for block_dim in list(m.resolved_options) or [None]:
        path = os.path.join(wp.config.kernel_cache_dir, m.get_module_identifier(block_dim))
        if path not in out:
            out.append(path)
    return out


@contextmanager
def quiet_init():
    """Warp's start-up banner and module-load lines (log level INFO) silenced for the
    package's own loads, and the user's log level restored after: importing or using
    warp_rte changes no global Warp setting."""
    saved = wp.config.log_level
    wp.config.log_level = max(saved, wp.LOG_WARNING)
    try:
        wp.init()
        yield
    finally:
        wp.config.log_level = saved


def load(module: types.ModuleType, device: str = "cpu") -> None:
    """Compile (or load from the cache) the Warp module `module` on `device`, healing a
    corrupt cache entry once. Cheap after the first call for a (module, device)."""
    key = (module.__name__, str(device))
    if key in _loaded:
        return
    with _lock:
        if key in _loaded:
            return
        try:
            with quiet_init():
                wp.load_module(module, device=device)
        except Exception as first:      # Warp raises bare Exception, JSONDecodeError, OSError
            dirs = [d for d in _cache_dirs(module.__name__) if os.path.isdir(d)]
            for d in dirs:
                shutil.rmtree(d, ignore_errors=True)
            log.warning("warp-rte: the Warp kernel cache entry %s could not be loaded (%s: %s); "
                        "removed it and compiling again", ", ".join(dirs) or "(none found)",
                        type(first).__name__, first)
            wp.get_module(module.__name__).mark_modified()
            try:
                with quiet_init():
                    wp.load_module(module, device=device)
            except Exception as second:
                raise KernelCacheError(
                    f"Warp cannot load the kernels of {module.__name__} on {device} even after "
                    f"recompiling ({type(second).__name__}: {second}). The kernel cache is "
                    f"{wp.config.kernel_cache_dir}; clear it with `rm -rf {wp.config.kernel_cache_dir}` "
                    "or point WARP_CACHE_PATH at another folder") from second
        _loaded.add(key)
