"""Peak memory of `wr.gradient` against spp, and how many cores it keeps busy.

    python benchmarks/memory.py [--scene examples/scenes/fog_spot.xml] [--res 128]
                                [--spp 16 128 1024] [--threads 2] [--control-spp 128]

Each measurement runs in a fresh process: the scene is loaded at `--res`×`--res` (its `res`
default), a warm-up render and gradient at 1 spp compile and load the kernels, the kernel peak
(VmHWM) is reset through /proc/self/clear_refs, and then one `wr.gradient(..., boundary=False)`
runs at the given spp with seed 0, for every medium, BSDF and emitter parameter of the scene
except poses, with an adjoint of 1 per pixel and channel. Columns:

- resident MiB before: the process's resident memory just before the measured gradient
  (Python, Warp, the scene, the warm-up's leftovers);
- peak MiB during: the highest resident memory while the measured gradient ran (VmHWM after
  the reset), and its excess over "before";
- process peak MiB: getrusage's ru_maxrss, the whole process's peak (import and warm-up too);
- wall s, CPU s and CPU/wall: process CPU time (all threads) over wall time of the gradient;
  with T threads on an otherwise idle machine, T is the ideal;
- CPU s per busy thread: the CPU time of each thread that did work during the gradient
  (sampled from /proc/self/task every 50 ms): T equal shares mean the work is spread over T
  threads, even where other processes on the machine keep CPU/wall below T;
- load avg: the machine's 1-minute load average when the gradient ended (other processes).

A control row at `--control-spp` with threads=1 gives the single-thread CPU/wall (1 unless
something else is competing for the cores) and the speed-up of T threads over 1.

Then it prints the ratio of the peak at the largest spp to the peak at the smallest. Issue 3
asks for it within 10% (1024 against 16 spp at 128×128).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from common import EXAMPLE, isolated, markdown_table, peak_rss_mib, quiet_warp, representative_params


def _status_mib(field: str) -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024.0          # kB
    raise RuntimeError(f"/proc/self/status has no {field}")


def _reset_peak() -> bool:
    """Reset VmHWM to the current resident size (Linux >= 4.0); False where not allowed."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


class ThreadCPU:
    """Samples the CPU time of each of this process's threads (/proc/self/task/*/stat) every
    `period` seconds while active, so the split of the work over threads is known even when
    other processes compete for the cores (which lowers CPU/wall, but not the split)."""

    def __init__(self, period: float = 0.05):
        import threading
        self.period, self.tick = period, os.sysconf("SC_CLK_TCK")
        self.start_cpu = self._sample()
        self.last = dict(self.start_cpu)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _sample(self) -> dict[int, float]:
        out = {}
        for tid in os.listdir("/proc/self/task"):
            try:
                with open(f"/proc/self/task/{tid}/stat") as f:
                    rest = f.read().rsplit(")", 1)[1].split()
            except OSError:                  # the thread ended meanwhile
                continue
            out[int(tid)] = (int(rest[11]) + int(rest[12])) / self.tick   # utime + stime
        return out

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            self.last.update(self._sample())

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.last.update(self._sample())

    def busy(self, min_s: float = 0.05) -> list[float]:
        """CPU seconds each thread spent inside the block (those above min_s), largest first."""
        me = self._thread.native_id
        d = [c - self.start_cpu.get(t, 0.0) for t, c in self.last.items() if t != me]
        return sorted((x for x in d if x >= min_s), reverse=True)


def measure(xml: str, res: int, spp: int, threads: int) -> dict:
    """One gradient at `spp` in this (fresh) process: its memory and CPU use."""
    import numpy as np
    import warp_rte as wr

    quiet_warp()
    scene = wr.load_file(xml, res=str(res))
    names = representative_params(scene)
    cam = scene.sensor()
    adjoint = np.ones((cam.height, cam.width, 3), np.float32)
    # Warm-up. The first launch of a Warp module loads it; launched first from several worker
    # threads at once (as a first wr.gradient does), it is loaded twice and one copy is
    # unloaded under a running launch: a segfault, often. One thread loads it here.
    wr.render(scene, spp=1, seed=0, threads=1)
    wr.gradient(scene, adjoint, names, spp=1, seed=0, boundary=False, threads=threads)
    before = _status_mib("VmRSS")
    reset = _reset_peak()
    with ThreadCPU() as per_thread:
        t0, c0 = time.perf_counter(), time.process_time()
        wr.gradient(scene, adjoint, names, spp=spp, seed=0, boundary=False, threads=threads)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"pixels": cam.width * cam.height, "before": before,
            "during": _status_mib("VmHWM") if reset else float("nan"),
            "process_peak": peak_rss_mib(), "wall": wall, "cpu": cpu, "params": len(names),
            "load": os.getloadavg()[0], "per_thread": per_thread.busy()}


def main() -> None:
    p = argparse.ArgumentParser(description="Peak memory and CPU use of wr.gradient against spp.")
    p.add_argument("--scene", type=Path, default=EXAMPLE, help="scene XML with a `res` default (default: fog_spot)")
    p.add_argument("--res", type=int, default=128, help="film width and height (default 128)")
    p.add_argument("--spp", type=int, nargs="+", default=[16, 128, 1024], help="spp values (default 16 128 1024)")
    p.add_argument("--threads", type=int, default=2, help="threads of the measured gradients (default 2)")
    p.add_argument("--control-spp", type=int, default=128,
                   help="spp of the threads=1 control row (0: none; default 128)")
    args = p.parse_args()

    runs = [(spp, args.threads) for spp in args.spp]
    if args.control_spp > 0 and args.threads != 1:
        runs.append((args.control_spp, 1))
    results = {}
    for spp, threads in runs:
        print(f"{args.scene.name} {args.res}x{args.res}: spp {spp}, threads {threads} ...", file=sys.stderr, flush=True)
        results[spp, threads] = isolated(measure, str(args.scene), args.res, spp, threads)

    rows = []
    for (spp, threads), r in results.items():
        speedup = ""
        if threads == 1 and (spp, args.threads) in results:
            speedup = f"{r['wall'] / results[spp, args.threads]['wall']:.2f}× ({args.threads} vs 1 thread)"
        rows.append([str(spp), str(threads), f"{r['before']:.0f}",
                     f"{r['during']:.0f} (+{r['during'] - r['before']:.0f})", f"{r['process_peak']:.0f}",
                     f"{r['wall']:.2f}", f"{r['cpu']:.2f}", f"{r['cpu'] / r['wall']:.2f}",
                     " + ".join(f"{x:.2f}" for x in r["per_thread"]), f"{r['load']:.2f}", speedup])

    first = results[min(args.spp), args.threads]
    print(f"{args.scene.stem} at {args.res}x{args.res} ({first['pixels']} pixels), "
          f"{first['params']} parameters (every medium/BSDF/emitter one but poses), boundary=False, seed 0, "
          f"{os.cpu_count()} cores\n")
    header = ["spp", "threads", "resident MiB before", "peak MiB during (+ over before)", "process peak MiB",
              "wall s", "CPU s", "CPU/wall", "CPU s per busy thread", "load avg (1 min) at end", "speed-up"]
    print(markdown_table(header, rows))
    lo, hi = min(args.spp), max(args.spp)
    a, b = results[lo, args.threads], results[hi, args.threads]
    ratio = b["during"] / a["during"]
    verdict = "within" if abs(ratio - 1) <= 0.10 else "NOT within"
    print(f"\npeak during the gradient at {hi} spp / at {lo} spp: {b['during']:.0f} / {a['during']:.0f} MiB "
          f"= {ratio:.3f} ({verdict} 10%); growth over 'before': +{a['during'] - a['before']:.0f} MiB "
          f"at {lo} spp, +{b['during'] - b['before']:.0f} MiB at {hi} spp; "
          f"process peak ratio {b['process_peak'] / a['process_peak']:.3f}")


if __name__ == "__main__":
    main()
