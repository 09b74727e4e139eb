"""Primal images against the independent renderer (Mitsuba 3, tests/data/refs).

Each scene is rendered as 16 independent batches (seeds 0..15) so that our own per-pixel
standard error is measured, then compared with Mitsuba's image and its standard error:
the image sum within 3 sigma and every 8x8 tile within |z| < 4 (refs README: values are
grey, so each RGB channel is compared with the single reference value).
"""
import numpy as np
import pytest

import warp_rte as wr

from conftest import REFS, batch_mean_and_stderr, ref, sum_z, tile_z

BATCHES = 16


def render_batches(scene, spp_per_batch: int, channel: int):
    return batch_mean_and_stderr([wr.render(scene, spp=spp_per_batch, seed=s)[..., channel]
                                  for s in range(BATCHES)])


@pytest.mark.parametrize("name,spp", [("S1", 64), ("S1env", 64), ("S2", 64), ("S3", 16)])
def test_primal_matches_mitsuba(name, spp):
    scene = wr.load_file(str(REFS / f"{name}.xml"))
    theirs, theirs_se = ref(f"{name}_primal"), ref(f"{name}_primal_stderr")
    for channel in (0, 2):
        ours, ours_se = render_batches(scene, spp, channel)
        z_sum = sum_z(ours, ours_se, theirs, theirs_se)
        z_tiles = tile_z(ours, ours_se, theirs, theirs_se)
        assert abs(z_sum) < 3.0, f"{name} channel {channel}: image sum z = {z_sum:.2f}"
        assert np.abs(z_tiles).max() < 4.0, f"{name} channel {channel}: worst tile z = {np.abs(z_tiles).max():.2f}"


def test_channels_identical_for_grey_scene():
    """A grey scene gives identical channels sample by sample (same paths, equal weights)."""
    scene = wr.load_file(str(REFS / "S2.xml"))
    img = wr.render(scene, spp=4, seed=3)
    assert np.array_equal(img[..., 0], img[..., 1]) and np.array_equal(img[..., 0], img[..., 2])


def test_coloured_fog_spot_matches_mitsuba():
    """The bundled example (RGB fog, HG, spot light, floor, environment) against Mitsuba 3
    (benchmarks/make_mitsuba_refs.py: 64x64, 1024 spp, stderr from 16 batches), per channel."""
    scene = wr.load_file("examples/scenes/fog_spot.xml", res="64")
    theirs = np.load("tests/data/fog_spot_mitsuba_64.npy").astype(np.float64)
    theirs_se = np.load("tests/data/fog_spot_mitsuba_64_stderr.npy").astype(np.float64)
    batches = [wr.render(scene, spp=16, seed=s) for s in range(BATCHES)]
    ours, ours_se = batch_mean_and_stderr(batches)
    for c in range(3):
        z_sum = sum_z(ours[..., c], ours_se[..., c], theirs[..., c], theirs_se[..., c])
        z_tiles = tile_z(ours[..., c], ours_se[..., c], theirs[..., c], theirs_se[..., c])
        assert abs(z_sum) < 3.0, f"channel {c}: image sum z = {z_sum:.2f}"
        assert np.abs(z_tiles).max() < 4.0, f"channel {c}: worst tile z = {np.abs(z_tiles).max():.2f}"


@pytest.mark.parametrize("name", ["glass_fog", "glass_fog_smooth"])
def test_glass_box_with_fog_matches_mitsuba(name):
    """A glass box (glass_fog: roughdielectric GGX α = 0.2; glass_fog_smooth: dielectric;
    int_ior 1.5) whose interior is a homogeneous HG fog, on a diffuse floor, lit by an area
    light and a weak constant environment, max_depth 12, against Mitsuba 3
    (benchmarks/make_mitsuba_refs.py: 64x64, 4096 spp, stderr from 16 batches), per channel."""
    data = REFS.parent
    scene = wr.load_file(str(data / "scenes" / f"{name}.xml"), res="64")
    theirs = np.load(data / f"{name}_mitsuba_64.npy").astype(np.float64)
    theirs_se = np.load(data / f"{name}_mitsuba_64_stderr.npy").astype(np.float64)
    batches = [wr.render(scene, spp=64, seed=s) for s in range(BATCHES)]
    ours, ours_se = batch_mean_and_stderr(batches)
    for c in range(3):
        z_sum = sum_z(ours[..., c], ours_se[..., c], theirs[..., c], theirs_se[..., c])
        z_tiles = tile_z(ours[..., c], ours_se[..., c], theirs[..., c], theirs_se[..., c])
        assert abs(z_sum) < 3.0, f"{name} channel {c}: image sum z = {z_sum:.2f}"
        assert np.abs(z_tiles).max() < 4.0, f"{name} channel {c}: worst tile z = {np.abs(z_tiles).max():.2f}"
