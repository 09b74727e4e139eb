"""The benchmark scripts run and print their tables (a smoke test: timings are not checked;
speed is measured by running the scripts, never by a test)."""
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_profile_prints_every_part():
    """benchmarks/profile.py on S1 at 1 spp: one table row per part of the cost. Slow: its
    part kernels are modules of their own, and their cold compile took 196 s of a 19-minute
    run of the tests on 2 cores."""
    out = subprocess.run([sys.executable, str(REPO / "benchmarks" / "profile.py"),
                          str(REPO / "tests" / "data" / "refs" / "S1.xml"), "--spp", "1", "--repeat", "1"],
                         capture_output=True, text=True, timeout=600, cwd=REPO)
    assert out.returncode == 0, out.stderr[-2000:]
    for part in ("camera rays", "+ first BVH query", "+ hit recomputation", "+ first free flight (walk)",
                 "+ first NEE", "render kernel (whole paths)", "gradient: forward segments",
                 "gradient: adjoint segments", "gradient: host overhead", "gradient, whole (wr.gradient)"):
        assert f"| {part}" in out.stdout, part


def test_derivative_image_benchmark_prints_its_table(tmp_path):
    """benchmarks/derivative_image.py on S3 (and the bundled fog_spot) at 1 spp: a row a scene."""
    (tmp_path / "S3.xml").write_text((REPO / "tests" / "data" / "refs" / "S3.xml").read_text())
    (tmp_path / "occluder_box.obj").write_text((REPO / "tests" / "data" / "refs" / "occluder_box.obj").read_text())
    out = subprocess.run([sys.executable, str(REPO / "benchmarks" / "derivative_image.py"), str(tmp_path),
                          "--spp", "1", "--repeat", "1"], capture_output=True, text=True, timeout=600, cwd=REPO)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "| S3 | ground_bsdf.reflectance | 4096 | 1 |" in out.stdout, out.stdout
    assert "| fog_spot | fog.sigma_t | 16384 | 1 |" in out.stdout, out.stdout


def test_derivative_image_benchmark_skips_scenes_without_the_parameter(tmp_path):
    """--param scale: S3 has no medium, so only fog_spot gets a row, and stderr says why."""
    (tmp_path / "S3.xml").write_text((REPO / "tests" / "data" / "refs" / "S3.xml").read_text())
    (tmp_path / "occluder_box.obj").write_text((REPO / "tests" / "data" / "refs" / "occluder_box.obj").read_text())
    out = subprocess.run([sys.executable, str(REPO / "benchmarks" / "derivative_image.py"), str(tmp_path),
                          "--spp", "1", "--repeat", "1", "--param", "scale"],
                         capture_output=True, text=True, timeout=600, cwd=REPO)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "| fog_spot | fog.scale | 16384 | 1 |" in out.stdout, out.stdout
    assert "| S3 |" not in out.stdout and "S3.xml: no parameter <id>.scale, skipped" in out.stderr


def test_efficiency_benchmark_prints_both_tables():
    """benchmarks/efficiency.py at 8x8, 1 spp, 2 runs: a render row and a gradient row for
    each scene and each of warp-rte's two samplers (Mitsuba's rows where it is installed)."""
    out = subprocess.run([sys.executable, str(REPO / "benchmarks" / "efficiency.py"), "--res", "8", "--spp", "1",
                          "--runs", "2"], capture_output=True, text=True, timeout=600, cwd=REPO)
    assert out.returncode == 0, out.stderr[-2000:]
    for scene in ("fog_spot", "fog_lamp"):
        for sampler in ("free flight", "equiangular"):
            assert out.stdout.count(f"| {scene} | warp-rte {sampler} | 8x8 | 1 |") == 2, out.stdout
