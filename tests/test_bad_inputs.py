"""The bad-input corpus: every input a user can get wrong, and every fault a run can meet,
with the exact behaviour asserted: the error type and the words that name the problem, or
a finite, correct result.

It started as a probe of 94 inputs against the package (issue: reliability); 18 of them
gave silently wrong results or lost data, and each has a case here:
- counts past 32 bits wrapped (spp = 2^32 + 1 rendered the spp = 1 image, max_depth = 2^32
  rendered black);
- σt = 1e9 gave NaN pixels, because the "zero in value" moving-end terms of the medium walk
  were a rounding residue times σt (kernels/walk.py, `moving_end`);
- two optimisations into one folder shared `checkpoint.json.tmp`, a rerun overwrote an
  interrupted checkpoint, and history.json was written in place;
- a corrupt kernel cache entry was a dead end;
- the CLI printed tracebacks for user errors, and several messages named nothing.
The kinds that already behaved are here too, so that they stay that way.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import warp_rte as wr
from warp_rte import files
from warp_rte.cli import main
from warp_rte.loader import SceneError
from warp_rte.optimize_cli import ProblemFileError, run_problem_file
from warp_rte.render import NonFiniteResultError, check_finite_result

from conftest import REFS

S1 = str(REFS / "S1.xml")
ADJ = np.ones((64, 64, 3), np.float32)


@pytest.fixture
def s1() -> wr.Scene:
    return wr.load_file(S1)


def _entry_points(scene, **kw):
    """The three public calls, each with keyword arguments kw."""
    return (lambda: wr.render(scene, **kw),
            lambda: wr.gradient(scene, ADJ, ["fog.sigma_t"], boundary=False, **kw),
            lambda: wr.derivative_image(scene, "fog.sigma_t", direction=(1, 0, 0), boundary=False, **kw))


# =========================================================================== counts and sizes
@pytest.mark.parametrize("spp", [2**32 + 1, 2**32, 2**31, 0, -1, True, 2.0, "4"])
def test_bad_spp_is_refused_by_every_entry_point(s1, spp):
    for call in _entry_points(s1, spp=spp):
        with pytest.raises(ValueError, match=r"spp must be an integer in \[1, 2\^31 - 1\]"):
            call()


@pytest.mark.parametrize("seed", [-1, 2**31, 1.5, True])
def test_bad_seed_is_refused(s1, seed):
    for call in _entry_points(s1, spp=1, seed=seed):
        with pytest.raises(ValueError, match=r"seed must be an integer in \[0, 2\^31 - 1\]"):
            call()


@pytest.mark.parametrize("name,value", [("sppe", 2**31), ("sppe", -1), ("sppe", True), ("sppe", 2.5),
                                        ("sppse", 2**32), ("sppse", -3), ("sppse", "8")])
def test_bad_edge_sample_counts_are_refused(s1, name, value):
    """Refused before any work, also when the parameters need no boundary term."""
    for params in (["fog.sigma_t"], ["box.translate"]):
        with pytest.raises(ValueError, match=rf"{name} must be an integer in \[0, 2\^31 - 1\], got"):
            wr.gradient(s1, ADJ, params, spp=1, **{name: value})


def test_camera_edge_samples_past_32_bits_are_refused(s1):
    """sppe · pixels indexes the camera edge samples in int32: 2^20 · 4096 would wrap."""
    with pytest.raises(ValueError, match=r"sppe = 1048576 camera edge samples for each of 4096 pixels"):
        wr.gradient(s1, ADJ, ["box.translate"], spp=1, sppe=2**20)


@pytest.mark.parametrize("name,value", [("max_depth", 2**32), ("max_depth", -2), ("max_depth", True),
                                        ("rr_depth", 0), ("rr_depth", 2**31), ("rr_depth", 1.0)])
def test_integrator_depths_are_checked(s1, name, value):
    setattr(s1.integrator, name, value)
    lo = -1 if name == "max_depth" else 1
    with pytest.raises(ValueError, match=rf"integrator.{name} must be an integer in \[{lo}, 2\^31 - 1\]"):
        wr.render(s1, spp=1)


@pytest.mark.parametrize("w,h,message", [
    (0, 64, r"film width must be an integer in \[1, 2\^31 - 1\], got 0"),
    (64, -5, r"film height must be an integer in \[1, 2\^31 - 1\], got -5"),
    (64.0, 64, r"film width must be an integer"),
    (100000, 100000, r"the film 100000x100000 has 10000000000 pixels; at most 2\^31 - 1"),
    (40000, 40000, r"the film 40000x40000 needs about \d+\.\d GiB of memory; this machine has"),
])
def test_film_sizes_are_refused_before_any_work(s1, w, h, message):
    s1.sensors[0].width, s1.sensors[0].height = w, h
    t0 = time.perf_counter()
    for call in _entry_points(s1, spp=1):
        with pytest.raises(ValueError, match=message):
            call()
    assert time.perf_counter() - t0 < 30.0          # refused, not attempted


@pytest.mark.parametrize("name,value", [("max_depth", "4294967296"), ("rr_depth", "4294967296"),
                                        ("max_depth", "-2")])
def test_xml_depths_name_the_file_and_line(tmp_path, name, value):
    xml = Path(S1).read_text()
    if f'name="{name}"' not in xml:
        xml = xml.replace('<integer name="max_depth"', f'<integer name="{name}" value="{value}"/>\n'
                          '        <integer name="max_depth"', 1)
    else:
        xml = re.sub(rf'name="{name}" value="[^"]*"', f'name="{name}" value="{value}"', xml)
    path = tmp_path / "bad.xml"
    path.write_text(xml)
    with pytest.raises(SceneError, match=rf"bad.xml:\d+: integrator.{name}: .* outside the allowed range"):
        wr.load_file(str(path))


@pytest.mark.parametrize("value", ["99999999999999999999", "0", "-4"])
def test_xml_sample_count_is_checked(value):
    with pytest.raises(SceneError, match=r"sample_count: .* outside the allowed range \[1, 2147483647\]"):
        wr.load_file(S1, spp=value)


# =========================================================================== no NaN from accepted input
def test_dense_media_render_right_up_to_the_resolvable_limit(s1):
    """σt = 1e9 gave 470 NaN pixels, and 1e8 values up to 1e20: the moving-end terms of the
    walk, zero in value, were (recomputed distance - loop distance) · σt, a rounding residue
    of ~1e-7 times σt. Now they are exactly zero, and up to the limit (1.3e5 here) a dense
    box renders as the opaque box it is: image means agree with σt = 1e3 within 1 %
    (64 spp, seed 3: measured 0.04612, 0.04606, 0.04592 at 1e3, 1e4, 1e5)."""
    means = {}
    for sigma in (1e3, 1e4, 1e5):
        s1.params["fog.sigma_t"] = sigma
        img = wr.render(s1, spp=64, seed=3)
        assert np.all(np.isfinite(img))
        means[sigma] = float(img.mean())
    for sigma, m in means.items():
        assert abs(m - means[1e3]) < 0.01 * means[1e3], means


@pytest.mark.parametrize("sigma", [1e6, 1e9, 3e38])
def test_media_denser_than_float32_resolves_are_refused(s1, sigma):
    """Past ~16 float32 spacings of the coordinates per mean free path, sampled collisions
    round onto the box's faces: 1e6 rendered 4 % dark, 1e7 32 %, 3e38 black."""
    s1.params["fog.sigma_t"] = sigma
    for call in _entry_points(s1, spp=1):
        with pytest.raises(wr.ParameterError, match=r"fog.sigma_t: extinction up to .* gives a mean free path of "
                                                    r".* At most 1.31e\+05 is supported here"):
            call()


def test_dense_medium_gradient_is_finite(s1):
    s1.params["fog.sigma_t"] = 1e5
    g = wr.gradient(s1, ADJ, ["fog.sigma_t"], spp=2, boundary=False)["fog.sigma_t"]
    assert np.all(np.isfinite(g))


def test_a_grid_denser_than_float32_resolves_is_refused():
    """The same bound on a grid's majorant also bounds delta tracking's steps a ray: at
    scale 1e12 they fell below float32's spacing and a ray never left the grid."""
    scene = wr.load_file(str(Path(__file__).parents[1] / "examples/scenes/nlos_smoke.xml"))
    grid = [m for m in scene.media if m.type == "heterogeneous"][0]
    scene.params[f"{grid.id}.scale"] = 1e12
    with pytest.raises(wr.ParameterError, match=rf"{grid.id}.scale: extinction up to .* mean free path"):
        wr.render(scene, spp=1)


@pytest.mark.parametrize("values,count", [(np.array([[[0, 0, 0], [np.nan, 0, 0]]], np.float32), 1),
                                          (np.full((2, 3, 3), np.inf, np.float32), 6)])
def test_non_finite_results_are_raised_with_the_pixel_count(values, count):
    with pytest.raises(NonFiniteResultError, match=rf"render: {count} of {values.shape[0] * values.shape[1]} pixels"):
        check_finite_result(values, "render")
    assert check_finite_result(np.zeros((2, 2, 3)), "render").shape == (2, 2, 3)


@pytest.mark.parametrize("direction,message", [
    ((np.nan, 0, 0), r"direction \[nan, 0.0, 0.0\] for fog.sigma_t contains NaN or inf"),
    ((np.inf, 0, 0), r"direction \[inf, 0.0, 0.0\] for fog.sigma_t contains NaN or inf"),
    ((1, 0), r"direction has shape \(2,\); fog.sigma_t has shape \(3,\)"),
    (None, r"fog.sigma_t has shape \(3,\): pass a direction of that shape"),
])
def test_directions_are_validated_like_parameters(s1, direction, message):
    with pytest.raises(ValueError, match=message):
        wr.derivative_image(s1, "fog.sigma_t", direction=direction, spp=1, boundary=False)


@pytest.mark.parametrize("adjoint,message", [
    (np.full((64, 64, 3), np.nan, np.float32), r"image_adjoint contains NaN or inf"),
    (np.ones((64, 64), np.float32), r"image_adjoint has shape \(64, 64\); the film is \(64, 64, 3\)"),
    (np.ones((3, 3, 3), np.float32), r"image_adjoint has shape \(3, 3, 3\); the film is \(64, 64, 3\)"),
])
def test_adjoints_are_validated(s1, adjoint, message):
    with pytest.raises(ValueError, match=message):
        wr.gradient(s1, adjoint, ["fog.sigma_t"], spp=1, boundary=False)


# =========================================================================== parameter values
@pytest.mark.parametrize("value,message", [
    ("abc", r"fog.sigma_t: expected a number or an array of numbers, got 'abc'"),
    (None, r"fog.sigma_t: expected a number or an array of numbers, got None"),
    (True, r"fog.sigma_t: expected a number or an array of numbers, got True"),
    ([1, "a", 3], r"fog.sigma_t: expected a number or an array of numbers, got \[1, 'a', 3\]"),
    ({}, r"fog.sigma_t: expected a number or an array of numbers, got \{\}"),
    (np.ones(5), r"fog.sigma_t: expected shape \(3,\), got \(5,\)"),
    (-1.0, r"fog.sigma_t: value \[-1.0, -1.0, -1.0\] is outside the allowed range \[0.0, inf\]"),
    (np.nan, r"fog.sigma_t: value \[nan, nan, nan\] is NaN or inf"),
    (1e39, r"fog.sigma_t: value \[1e\+39, 1e\+39, 1e\+39\] does not fit in float32"),
])
def test_bad_parameter_values_name_the_parameter(s1, value, message):
    before = s1.params["fog.sigma_t"]
    with pytest.raises(wr.ParameterError, match=message):
        s1.params["fog.sigma_t"] = value
    assert np.array_equal(s1.params["fog.sigma_t"], before)        # unchanged


@pytest.mark.parametrize("name,value,message", [
    ("fog.albedo", 1.5, r"fog.albedo: value \[1.5, 1.5, 1.5\] is outside the allowed range \[0.0, 1.0\]"),
    ("camera.fov", 180.0, r"camera.fov: value 180.0 is outside the allowed range \(0.0, 180.0\)"),
    ("fog.scale", "x", r"fog.scale: expected a number or an array of numbers, got 'x'"),
    ("fog.scale", [1.0, 2.0], r"fog.scale: expected a scalar, got shape \(2,\)"),
    ("box.vertex_positions", np.zeros((3, 3)), r"box.vertex_positions: expected shape \(\d+, 3\), got \(3, 3\)"),
    ("light_emitter.radiance", -1, r"light_emitter.radiance: value .* outside the allowed range"),
])
def test_parameter_ranges_and_shapes(s1, name, value, message):
    with pytest.raises(wr.ParameterError, match=message):
        s1.params[name] = value


def test_one_bad_voxel_is_named_by_its_index_in_a_short_message():
    """A 64³ grid with one negative voxel gave a 1.3 MB message that did not say which."""
    scene = wr.load_file(str(Path(__file__).parents[1] / "examples/scenes/nlos_smoke.xml"))
    grid = [m for m in scene.media if m.type == "heterogeneous"][0]
    d = scene.params[f"{grid.id}.density"].copy()
    d[1, 2, 3] = -0.5
    with pytest.raises(wr.ParameterError) as e:
        scene.params[f"{grid.id}.density"] = d
    msg = str(e.value)
    assert re.search(r"element \(1, 2, 3\) of the \d+x\d+x\d+ array, -0.5, is outside the allowed range", msg), msg
    assert len(msg) < 300


def test_unknown_and_string_parameter_names(s1):
    with pytest.raises(KeyError, match=r"unknown scene parameter 'fog.sigmat'"):
        s1.params["fog.sigmat"] = 1.0
    with pytest.raises(TypeError, match=r"params must be a list of parameter names, got the string 'fog.sigma_t'"):
        wr.gradient(s1, ADJ, "fog.sigma_t", spp=1, boundary=False)
    with pytest.raises(KeyError, match=r"unknown scene parameter 'nope'"):
        wr.gradient(s1, ADJ, ["nope"], spp=1, boundary=False)
    with pytest.raises(TypeError, match=r"scene parameters cannot be removed"):
        del s1.params["fog.sigma_t"]


def test_the_package_docstring_example_runs(s1):
    """warp_rte's docstring called derivative_image on a (3,) parameter without a direction."""
    doc = wr.__doc__
    call = re.search(r"derivative_image\((.*?)\)\s+#", doc, re.S).group(1)
    assert "direction=(1, 0, 0)" in call
    d = wr.derivative_image(s1, "fog.sigma_t", direction=(1, 0, 0), spp=1, boundary=False)
    assert d.shape == (64, 64, 3) and np.all(np.isfinite(d))


# =========================================================================== scene files
_GOOD_XML = Path(S1).read_text()


@pytest.mark.parametrize("edit,message", [
    (("</scene>", ""), r"bad.xml:\d+: .*(malformed|not well-formed|no element found|unclosed)"),
    (('<scene version="3.0.0">', '<scene version="x.y">'), r"bad.xml:\d+: .*version"),
    (('type="volpath"', 'type="volpathh"'), r"bad.xml:\d+: .*'volpathh'"),
    (('type="homogeneous"', 'type="homogenous"'), r"bad.xml:\d+: .*'homogenous'"),
    (('<float name="fov" value="30"/>', '<float name="fov" value="abc"/>'), r"bad.xml:\d+: .*fov.*'abc'"),
    (('<float name="fov" value="30"/>', '<float name="fov" value="200"/>'), r"bad.xml:\d+: .*fov.*outside the allowed range"),
    (('<float name="near_clip" value="0.01"/>', '<float name="near_clipp" value="0.01"/>'), r"bad.xml:\d+: .*near_clipp"),
    (('<integer name="width" value="64"/>', '<integer name="width" value="0"/>'), r"bad.xml:\d+: .*width.*outside the allowed range"),
    (('<rgb name="albedo" value="0.8, 0.8, 0.8"/>', '<rgb name="albedo" value="0.8, 0.8"/>'), r"bad.xml:\d+: .*albedo"),
    (('<rgb name="albedo" value="0.8, 0.8, 0.8"/>', '<rgb name="albedo" value="2, 0.8, 0.8"/>'), r"bad.xml:\d+: .*albedo.*outside the allowed range"),
    (('value="$sigma_t"', 'value="$sigma"'), r"bad.xml:\d+: .*\$sigma"),
    (('value="$sigma_t"', 'value="-1"'), r"bad.xml:\d+: .*sigma_t.*outside the allowed range"),
    (('<scale value="0.5"/>', '<scale value="0"/>'), r"bad.xml:\d+: .*(singular|scale|degenerate)"),
    (('<lookat origin="0, -4, 2" target="0, 0, 0" up="0, 0, 1"/>',
      '<lookat origin="0, 0, 0" target="0, 0, 0" up="0, 0, 1"/>'), r"bad.xml:\d+: .*lookat"),
    (('<shape type="cube" id="box">', '<shape type="cube" id="light">'), r"bad.xml:\d+: .*'light'"),
    (('<shape type="cube" id="box">', '<shape type="obj" id="box"><string name="filename" value="missing.obj"/>'),
     r"bad.xml:\d+: .*missing.obj"),
])
def test_malformed_scenes_name_the_file_and_line(tmp_path, edit, message):
    assert edit[0] in _GOOD_XML
    path = tmp_path / "bad.xml"
    path.write_text(_GOOD_XML.replace(edit[0], edit[1], 1))
    with pytest.raises(SceneError, match=message):
        wr.load_file(str(path))


@pytest.mark.parametrize("data,message", [
    ("abc", r"\['data'\]: gridvolume volume 'smoke_sigma_t': data must be a \(Z, Y, X\) array of numbers, got 'abc'"),
    ([[1.0, 2.0]], r"data must be a \(Z, Y, X\) array, got shape \(1, 2\)"),
])
def test_bad_grid_data_in_a_dict_scene_names_the_key(data, message):
    """`could not convert string to float: 'abc'` named neither the volume nor the key."""
    scene = {"type": "scene", "cam": {"type": "perspective", "film": {"type": "hdrfilm", "width": 8, "height": 8}},
             "box": {"type": "cube", "bsdf": {"type": "null"},
                     "interior": {"type": "heterogeneous", "id": "smoke",
                                  "sigma_t": {"type": "gridvolume", "data": data}}}}
    with pytest.raises(SceneError, match=message):
        wr.load_dict(scene)


def test_missing_and_unreadable_scene_files(tmp_path):
    with pytest.raises(SceneError, match=r"nope.xml: cannot read the scene file"):
        wr.load_file(str(tmp_path / "nope.xml"))
    with pytest.raises(SceneError, match=rf"{re.escape(str(tmp_path))}: cannot read the scene file"):
        wr.load_file(str(tmp_path))


def _scene_with_obj(tmp_path: Path, obj_text: str) -> Path:
    (tmp_path / "m.obj").write_text(obj_text)
    xml = _GOOD_XML.replace('<shape type="cube" id="box">',
                            '<shape type="obj" id="box"><string name="filename" value="m.obj"/>', 1)
    path = tmp_path / "bad.xml"
    path.write_text(xml)
    return path


@pytest.mark.parametrize("obj,message", [
    ("", r"m.obj.*(no faces|empty|no triangles)"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", r"m.obj.*(index|out of range|9)"),
    ("v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n", r"m.obj.*(NaN|nan|finite)"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", r"m.obj"),
])
def test_broken_meshes_name_the_file(tmp_path, obj, message):
    with pytest.raises(SceneError, match=message):
        wr.load_file(str(_scene_with_obj(tmp_path, obj)))


@pytest.mark.parametrize("mutate,message", [
    (lambda b: b"XYZ" + b[3:], r"not a Mitsuba .vol file"),
    (lambda b: b[:40], r"truncated .vol header"),
    (lambda b: b[:-4], r".vol data truncated"),
    (lambda b: b[:3] + bytes([2]) + b[4:], r".vol version 2 is not supported"),
])
def test_broken_grids_name_the_file(tmp_path, mutate, message):
    from warp_rte.volgrid import VolError, read_vol, write_vol
    good = tmp_path / "g.vol"
    write_vol(good, np.ones((2, 3, 4), np.float32))
    assert read_vol(good)[0].shape == (2, 3, 4)
    bad = tmp_path / "bad.vol"
    bad.write_bytes(mutate(good.read_bytes()))
    with pytest.raises(VolError, match=rf"bad.vol: {message}"):
        read_vol(bad)


# =========================================================================== image files
@pytest.mark.parametrize("cut", [0, 10, 100, -5, -40])
def test_truncated_exr_names_the_file(tmp_path, cut):
    good = tmp_path / "good.exr"
    wr.write_image(good, np.ones((8, 8, 3), np.float32))
    data = good.read_bytes()
    bad = tmp_path / "bad.exr"
    bad.write_bytes(data[:cut] if cut >= 0 else data[:len(data) + cut])
    with pytest.raises(ValueError, match=r"bad\.exr: not a readable OpenEXR file"):
        wr.read_image(bad)


@pytest.mark.parametrize("name,content,error,message", [
    ("x.png", b"not a png", ValueError, r"x\.png: not a readable PNG file"),
    ("x.jpg", b"", ValueError, r"x\.jpg: unknown image extension '\.jpg'"),
    ("missing.exr", None, FileNotFoundError, r"missing\.exr: no such file"),
])
def test_bad_image_files(tmp_path, name, content, error, message):
    if content is not None:
        (tmp_path / name).write_bytes(content)
    with pytest.raises(error, match=message):
        wr.read_image(tmp_path / name)


@pytest.mark.parametrize("img,error,message", [
    (np.full((2, 2, 3), np.nan, np.float32), ValueError, r"4 of 4 pixels are NaN or inf"),
    (np.full((2, 2, 3), 1e300), ValueError, r"4 of 4 pixels exceed the float32 range"),
    (np.ones((2, 2), np.float32), ValueError, r"expected an image of shape \(H, W, 3\)"),
    (np.ones((2, 2, 3), np.int32), TypeError, r"expected a floating-point image"),
    ([[1.0]], TypeError, r"expected a numpy array"),
])
def test_bad_images_are_not_written(tmp_path, img, error, message):
    with pytest.raises(error, match=message):
        wr.write_image(tmp_path / "x.exr", img)
    assert list(tmp_path.iterdir()) == []


def test_image_writes_are_atomic(tmp_path, monkeypatch):
    """A writer that dies half-way leaves the previous file and no temporary file."""
    path = tmp_path / "x.exr"
    wr.write_image(path, np.zeros((4, 4, 3), np.float32))
    before = path.read_bytes()

    def dies(self, name):
        Path(name).write_bytes(b"half")
        raise KeyboardInterrupt
    import OpenEXR
    monkeypatch.setattr(OpenEXR.File, "write", dies)
    with pytest.raises(KeyboardInterrupt):
        wr.write_image(path, np.ones((4, 4, 3), np.float32))
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.exr"]


def test_temporary_names_are_unique_to_the_process_and_call(tmp_path):
    a, b = files.temporary_name(tmp_path / "c.json"), files.temporary_name(tmp_path / "c.json")
    assert a != b and str(os.getpid()) in a.name and a.suffix == ".json" and a.name.startswith(".")


# =========================================================================== output folders
@pytest.fixture
def problem(tmp_path, monkeypatch):
    """A problem file of the tiny fog box (tests/test_optim.py), 3 Adam iterations."""
    from test_optim import GOOD, fog_box
    monkeypatch.setattr(wr, "load_file", lambda path, **d: fog_box(sigma_t=1.0, res=8))
    (tmp_path / "fog.xml").write_text("<scene/>")
    path = tmp_path / "problem.toml"
    path.write_text(textwrap.dedent(GOOD))
    return path


def test_a_second_writer_of_an_output_folder_is_refused(problem, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    with files.FolderLock(out):
        with pytest.raises(files.FolderBusyError, match=rf"out: another warp-rte run \(process {os.getpid()}\) "
                                                        r"is writing into this folder"):
            run_problem_file(problem, progress=False)
    run_problem_file(problem, progress=False)          # released: the run goes ahead


def test_a_lock_dies_with_its_process(tmp_path):
    """kill -9 of the holder releases the lock: no stale lock blocks the next run."""
    code = (f"import time, warp_rte.files as f\nwith f.FolderLock({str(tmp_path)!r}):\n"
            "    print('locked', flush=True)\n    time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "locked"
    with pytest.raises(files.FolderBusyError, match=rf"process {proc.pid}"):
        files.FolderLock(tmp_path).__enter__()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    with files.FolderLock(tmp_path):
        pass


def test_a_folder_with_a_checkpoint_needs_resume_or_overwrite(problem, tmp_path):
    first = run_problem_file(problem, progress=False)
    ckpt = tmp_path / "out" / "checkpoint.json"
    saved = ckpt.read_bytes()
    with pytest.raises(ProblemFileError, match=r"holds the checkpoint of an earlier run \(3 evaluations\); "
                                               r"pass --resume to continue it or --overwrite to start afresh"):
        run_problem_file(problem, progress=False)
    assert ckpt.read_bytes() == saved                  # nothing touched
    with pytest.raises(ProblemFileError, match=r"give --resume or --overwrite, not both"):
        run_problem_file(problem, progress=False, resume=True, overwrite=True)
    again = run_problem_file(problem, progress=False, overwrite=True)
    assert again.history[0]["loss"] == first.history[0]["loss"]
    assert run_problem_file(problem, progress=False, resume=True).history == again.history


def test_outputs_are_complete_and_leave_no_temporary_files(problem, tmp_path):
    run_problem_file(problem, progress=False)
    out = tmp_path / "out"
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([".warp-rte.lock", "checkpoint.json", "history.json", "loss.png", "params.png",
                            "target_camera.png", "final_camera.exr", "final_camera.png"]), names
    assert json.loads((out / "history.json").read_text())["stop_reason"] == "reached max_iter=3"


def test_optimize_cli_refuses_a_checkpoint_in_one_line(problem, tmp_path, capsys):
    assert main(["optimize", str(problem)]) == 0
    capsys.readouterr()
    assert main(["optimize", str(problem)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pass --resume to continue it or --overwrite" in err[0], err
    assert main(["optimize", str(problem), "--overwrite"]) == 0


# =========================================================================== the command line
@pytest.mark.parametrize("args,message", [
    (["render", "{scene}", "-o", "/proc/warp-rte-test/x.exr"], r"cannot create the folder /proc/warp-rte-test"),
    (["render", "{scene}", "-o", "/proc/x.exr"], r"/proc: cannot write into this folder"),
    (["render", "{scene}", "-o", "{tmp}"], r"the output must be an \.exr file"),
    (["render", "{scene}", "-o", "{tmp}/d.exr"], r"d\.exr: is a folder"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "-D", "spp=0"], r"sample_count: .* outside the allowed range"),
    (["render", "{tmp}/nope.xml", "-o", "{tmp}/x.exr"], r"nope\.xml: no such scene file"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "-D", "sigma_t=abc"], r"S1\.xml:\d+: .*'abc'"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "-D", "sigma_t=1e39"], r"does not fit in float32"),
    (["derivative", "{scene}", "-o", "{tmp}/x.exr", "--param", "fog.sigma_t", "--direction", "nan,0,0"],
     r"contains NaN or inf"),
    (["derivative", "{scene}", "-o", "{tmp}/x.exr", "--param", "fog.sigma_t", "--direction", "1,0"],
     r"direction has shape \(2,\)"),
    (["derivative", "{scene}", "-o", "{tmp}/x.exr", "--param", "fog.sigma_t"],
     r"fog\.sigma_t has shape \(3,\): pass a direction"),
    (["optimize", "{tmp}/nope.toml"], r"nope\.toml: no such problem file"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "--device", "gpu"], r"device='gpu': Warp has no such device here"),
    (["derivative", "{scene}", "-o", "{tmp}/x.exr", "--param", "fog.scale", "--device", "gpu"],
     r"device='gpu': Warp has no such device here"),
])
def test_cli_user_errors_are_one_line_and_exit_2(tmp_path, capsys, args, message):
    (tmp_path / "d.exr").mkdir()
    subs = {"scene": S1, "tmp": str(tmp_path)}
    t0 = time.perf_counter()
    assert main([a.format(**subs) for a in args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"warp-rte {args[0]}: error: "), err
    assert re.search(message, err[0]), err[0]
    assert time.perf_counter() - t0 < 60.0             # before rendering 4096 spp


def test_cli_film_too_large_is_one_line(tmp_path, capsys):
    """-D res=100000 gave a MemoryError traceback."""
    xml = _GOOD_XML.replace('<integer name="width" value="64"/>', '<integer name="width" value="$res"/>') \
                   .replace('<integer name="height" value="64"/>', '<integer name="height" value="$res"/>') \
                   .replace('<default name="spp"', '<default name="res" value="64"/>\n    <default name="spp"')
    (tmp_path / "s.xml").write_text(xml)
    for res, message in (("100000", r"outside the allowed range"), ("40000", r"GiB of memory")):
        assert main(["render", str(tmp_path / "s.xml"), "-o", str(tmp_path / "x.exr"), "-D", f"res={res}"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and re.search(message, err[0]), err


def test_cli_memory_error_is_one_line(tmp_path, capsys, monkeypatch):
    def out_of_memory(*a, **k):
        raise MemoryError
    monkeypatch.setattr(wr, "render", out_of_memory)
    assert main(["render", S1, "-o", str(tmp_path / "x.exr"), "--spp", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["warp-rte render: error: out of memory; lower the resolution (-D), spp or --threads"]


def test_cli_non_finite_result_is_one_line_exit_1(tmp_path, capsys, monkeypatch):
    def nan_render(*a, **k):
        return check_finite_result(np.full((2, 2, 3), np.nan), "render of sensor 'camera'")
    monkeypatch.setattr(wr, "render", nan_render)
    assert main(["render", S1, "-o", str(tmp_path / "x.exr"), "--spp", "1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "4 of 4 pixels are NaN or inf" in err[0]
    assert not (tmp_path / "x.exr").exists()


# =========================================================================== the kernel cache
_TINY_MODULE = """
import warp as wp

@wp.kernel
def double(a: wp.array(dtype=float)):
    i = wp.tid()
    a[i] = a[i] * 2.0
"""

_RUN_TINY = """
import sys
sys.path.insert(0, {folder!r})
import warp as wp
from warp_rte import kernel_cache
import tiny_kernels
kernel_cache.load(tiny_kernels, "cpu")
a = wp.ones(3, dtype=float, device="cpu")
wp.launch(tiny_kernels.double, dim=3, inputs=[a], device="cpu")
print("result", a.numpy().tolist())
"""


def _run_tiny(folder: Path, cache: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, WARP_CACHE_PATH=str(cache))
    return subprocess.run([sys.executable, "-c", _RUN_TINY.format(folder=str(folder))], env=env,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("damage", ["truncated .o", "garbage .meta", "empty .meta"])
def test_a_corrupt_kernel_cache_entry_heals_itself(tmp_path, damage):
    """A truncated .o gave "Failed to load CPU module" on every later run, and a garbage .meta
    a JSONDecodeError from inside Warp. Now the entry is removed, one line says so, and the
    module compiles again."""
    (tmp_path / "tiny_kernels.py").write_text(_TINY_MODULE)
    cache = tmp_path / "cache"
    first = _run_tiny(tmp_path, cache)
    assert "result [2.0, 2.0, 2.0]" in first.stdout, first.stderr
    suffix = ".o" if damage.endswith(".o") else ".meta"
    (target,) = [p for p in cache.rglob(f"wp_tiny_kernels_*/*{suffix}")]
    target.write_bytes(target.read_bytes()[:100] if suffix == ".o" else
                       (b"{not json" if damage.startswith("garbage") else b""))
    healed = _run_tiny(tmp_path, cache)
    assert "result [2.0, 2.0, 2.0]" in healed.stdout, healed.stderr
    lines = [l for l in healed.stderr.splitlines() if l.startswith("warp-rte:")]
    assert len(lines) == 1 and "kernel cache entry" in lines[0] and "compiling again" in lines[0], healed.stderr
    again = _run_tiny(tmp_path, cache)                 # healed for good: no message
    assert "result [2.0, 2.0, 2.0]" in again.stdout and "warp-rte:" not in again.stderr


def test_a_cache_that_cannot_heal_names_the_folder(monkeypatch):
    import types

    from warp_rte import kernel_cache
    calls = []

    def always_fails(module, device=None):
        calls.append(module)
        raise Exception("Failed to load CPU module")
    monkeypatch.setattr(kernel_cache.wp, "load_module", always_fails)
    monkeypatch.setattr(kernel_cache, "_cache_dirs", lambda name: [])
    monkeypatch.setattr(kernel_cache.wp, "get_module", lambda name: types.SimpleNamespace(mark_modified=lambda: None))
    fake = types.ModuleType("never_loads")
    with pytest.raises(kernel_cache.KernelCacheError, match=r"even after recompiling .*The kernel cache is .*; "
                                                            r"clear it with `rm -rf .*` or point WARP_CACHE_PATH"):
        kernel_cache.load(fake, "cpu")
    assert len(calls) == 2                             # one retry, not a loop


@pytest.mark.parametrize("device", ["gpu", "cuda:7", 3])
def test_an_unknown_device_is_refused_by_name(device, capsys):
    """A device Warp does not have here is a ValueError naming it and the machine's devices,
    from render, gradient and derivative_image alike; the kernel cache is not touched (it
    used to take the failure for a corrupt cache entry and remove that entry)."""
    scene = wr.load_file(str(REFS / "S1.xml"))
    adj = np.ones((64, 64, 3), np.float32)
    calls = [lambda: wr.render(scene, spp=1, device=device),
             lambda: wr.gradient(scene, adj, ["fog.sigma_t"], spp=1, boundary=False, device=device),
             lambda: wr.derivative_image(scene, "fog.sigma_t", direction=(1, 1, 1), spp=1, boundary=False,
                                         device=device)]
    for call in calls:
        with pytest.raises(ValueError, match=rf"device={device!r}: Warp has no such device here .*this machine has cpu(, cuda:\d+)*$"):
            call()
    assert "removed it" not in capsys.readouterr().err
