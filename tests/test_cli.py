"""The `warp-rte` command line (warp_rte.cli.main).

Most tests replace `warp_rte.load_file`, `warp_rte.render` and `warp_rte.derivative_image`
(the names the CLI calls) by fakes, so they check the CLI's own work: arguments, files,
messages and exit codes. The last two tests run the real loader and renderer at a tiny
size on the bundled example; they run as soon as the package exports those functions.
"""
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import warp_rte
from warp_rte import read_image
from warp_rte.cli import main
from warp_rte.image_io import diverging_rgb8, to_srgb8
from warp_rte.scene import Medium, Phase, Scene, Sensor

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "scenes" / "fog_spot.xml"
IMAGE = np.linspace(0.0, 2.0, 4 * 5 * 3, dtype=np.float32).reshape(4, 5, 3)   # (H, W, 3)
DERIVATIVE = IMAGE - 1.0


class FakeAPI:
    """Stands in for load_file / render / derivative_image and records how they were called."""

    def __init__(self):
        self.calls: list[tuple[str, tuple, dict]] = []

    def load_file(self, path, **defaults):
        self.calls.append(("load_file", (path,), defaults))
        return Scene(sensors=[Sensor(id="camera", width=5, height=4, spp=7)],
                     media=[Medium(id="fog", type="homogeneous", phase=Phase(type="hg", g=0.3))],
                     source=path)

    def render(self, scene, **kwargs):
        self.calls.append(("render", (scene,), kwargs))
        return IMAGE.copy()

    def derivative_image(self, scene, param, **kwargs):
        self.calls.append(("derivative_image", (scene, param), kwargs))
        return DERIVATIVE.copy()

    def last(self, name: str) -> tuple[tuple, dict]:
        return next((a, k) for n, a, k in reversed(self.calls) if n == name)


@pytest.fixture
def fake(monkeypatch) -> FakeAPI:
    api = FakeAPI()
    for name in ("load_file", "render", "derivative_image"):
        monkeypatch.setattr(warp_rte, name, getattr(api, name), raising=False)
    return api


@pytest.fixture
def scene_file(tmp_path) -> Path:
    path = tmp_path / "scene.xml"
    path.write_text("<scene version='3.0.0'/>")    # only its existence matters to the fakes
    return path


def _single_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


# --------------------------------------------------------------------------- render
def test_render_writes_exr_and_png(fake, scene_file, tmp_path, capsys):
    out = tmp_path / "out" / "r.exr"                  # the folder is created
    rc = main(["render", str(scene_file), "--spp", "3", "--seed", "5", "-o", str(out),
               "-D", "res=16", "-D", "sigma_t=2.5", "--sensor", "camera", "--threads", "2"])
    assert rc == 0
    assert np.array_equal(read_image(out), IMAGE)
    assert np.array_equal(np.asarray(Image.open(out.with_suffix(".png"))), to_srgb8(IMAGE))
    (path,), defaults = fake.last("load_file")
    assert path == str(scene_file) and defaults == {"res": "16", "sigma_t": "2.5"}
    _, kwargs = fake.last("render")
    assert kwargs == {"spp": 3, "seed": 5, "sensor": "camera", "threads": 2, "progress": True, "device": "cpu"}
    stdout = capsys.readouterr().out
    assert "rendered 5x4 at 3 spp in" in stdout
    assert str(out) in stdout and str(out.with_suffix(".png")) in stdout


def test_render_defaults_to_the_scene_spp(fake, scene_file, tmp_path, capsys):
    assert main(["render", str(scene_file), "-o", str(tmp_path / "r.exr")]) == 0
    _, kwargs = fake.last("render")
    assert kwargs == {"spp": None, "seed": 0, "sensor": None, "threads": None, "progress": True,
                      "device": "cpu"}
    assert "at 7 spp" in capsys.readouterr().out


@pytest.mark.parametrize("command", [["render"], ["derivative", "--param", "fog.sigma_t"]])
def test_device_flag(fake, scene_file, tmp_path, command):
    """--device goes to the renderer as given (which refuses a device Warp has not got)."""
    assert main([command[0], str(scene_file), *command[1:], "-o", str(tmp_path / "r.exr"), "--device", "cuda:1"]) == 0
    _, kwargs = fake.last("render" if command[0] == "render" else "derivative_image")
    assert kwargs["device"] == "cuda:1"


@pytest.mark.parametrize("command", [["render"], ["derivative", "--param", "fog.sigma_t"]])
def test_equiangular_flag(fake, scene_file, tmp_path, command):
    """--equiangular switches the loaded scene's integrator to equiangular sampling; without
    it the scene's own setting (here the default, off) stays."""
    for flag, expected in (([], False), (["--equiangular"], True)):
        assert main([command[0], str(scene_file), *command[1:], "-o", str(tmp_path / "r.exr"), *flag]) == 0
        (scene, *_), _ = fake.last("render" if command[0] == "render" else "derivative_image")
        assert scene.integrator.equiangular is expected


# --------------------------------------------------------------------------- derivative
def test_derivative_writes_exr_and_diverging_png(fake, scene_file, tmp_path, capsys):
    out = tmp_path / "d.exr"
    rc = main(["derivative", str(scene_file), "--param", "fog.sigma_t", "--direction", "1,0,0.5",
               "--spp", "4", "--seed", "1", "--no-boundary", "-o", str(out)])
    assert rc == 0
    assert np.array_equal(read_image(out), DERIVATIVE)
    rgb, scale = diverging_rgb8(DERIVATIVE)
    assert np.array_equal(np.asarray(Image.open(tmp_path / "d.png")), rgb)
    (_, param), kwargs = fake.last("derivative_image")
    assert param == "fog.sigma_t"
    assert kwargs == {"direction": (1.0, 0.0, 0.5), "spp": 4, "seed": 1, "boundary": False,
                      "sensor": None, "threads": None, "progress": True, "device": "cpu"}
    stdout = capsys.readouterr().out
    assert "without boundary terms" in stdout and f"+{scale:.3g}" in stdout


def test_derivative_defaults(fake, scene_file, tmp_path):
    assert main(["derivative", str(scene_file), "--param", "fog.albedo", "-o", str(tmp_path / "d.exr")]) == 0
    _, kwargs = fake.last("derivative_image")
    assert kwargs["direction"] is None and kwargs["boundary"] is True and kwargs["spp"] is None


# --------------------------------------------------------------------------- errors: one line, status 2
@pytest.mark.parametrize("args, message", [
    (["render", "{missing}", "-o", "{out}"], r"missing\.xml: no such scene file"),
    (["render", "{scene}", "-o", "{out}", "-D", "spp"], r"bad -D 'spp': expected name=value"),
    (["render", "{scene}", "-o", "{out}", "-D", "=4"], r"bad -D '=4': expected name=value"),
    (["render", "{scene}", "-o", "{out}", "-D", "1x=4"], r"bad -D '1x=4': expected name=value"),
    (["render", "{scene}", "-o", "{out}", "-D", "a=1", "-D", "a=2"], r"-D a is given twice"),
    (["render", "{scene}", "-o", "{tmp}/r.png"], r"r\.png: the output must be an \.exr file"),
    (["render", "{scene}", "-o", "{out}", "--sensor", "top"], r"no sensor with id 'top'; sensors: \['camera'\]"),
    (["derivative", "{scene}", "--param", "fog.nope", "-o", "{out}"],
     r"unknown parameter 'fog\.nope'; the scene's parameters: fog\.albedo, .*fog\.sigma_t"),
])
def test_user_errors(fake, scene_file, tmp_path, capsys, args, message):
    subs = {"scene": str(scene_file), "missing": str(tmp_path / "missing.xml"),
            "out": str(tmp_path / "r.exr"), "tmp": str(tmp_path)}
    assert main([a.format(**subs) for a in args]) == 2
    line = _single_error_line(capsys)
    assert line.startswith(f"warp-rte {args[0]}: error: ")
    assert re.search(message, line), line
    assert not (tmp_path / "r.exr").exists()


def test_loader_error_is_one_line(fake, scene_file, tmp_path, capsys, monkeypatch):
    def refuse(path, **defaults):
        raise ValueError(f"{path}:3: unknown tag <foo>")
    monkeypatch.setattr(warp_rte, "load_file", refuse)
    assert main(["render", str(scene_file), "-o", str(tmp_path / "r.exr")]) == 2
    assert _single_error_line(capsys).endswith("scene.xml:3: unknown tag <foo>")


def test_renderer_value_error_is_one_line(fake, scene_file, tmp_path, capsys, monkeypatch):
    def bad_direction(scene, param, **kwargs):
        raise ValueError("direction must have 3 components")
    monkeypatch.setattr(warp_rte, "derivative_image", bad_direction)
    rc = main(["derivative", str(scene_file), "--param", "fog.albedo", "--direction", "1,2", "-o",
               str(tmp_path / "d.exr")])
    assert rc == 2
    assert _single_error_line(capsys).endswith("error: direction must have 3 components")


@pytest.mark.parametrize("args", [
    ["render", "{scene}"],                                          # no -o
    ["render", "{scene}", "-o", "{out}", "--spp", "0"],
    ["render", "{scene}", "-o", "{out}", "--threads", "x"],
    ["derivative", "{scene}", "-o", "{out}"],                       # no --param
    ["derivative", "{scene}", "-o", "{out}", "--param", "fog.g", "--direction", "1,a,0"],
    ["optimize"],                                                   # no problem file
    [],
])
def test_bad_arguments_exit_2(fake, scene_file, tmp_path, capsys, args):
    subs = {"scene": str(scene_file), "out": str(tmp_path / "r.exr")}
    with pytest.raises(SystemExit) as exc:
        main([a.format(**subs) for a in args])
    assert exc.value.code == 2
    assert "Traceback" not in capsys.readouterr().err


# --------------------------------------------------------------------------- the real renderer
def _has(*names: str) -> bool:
    # callable: the submodule warp_rte.render is an attribute too once imported, before
    # __init__ exports the function of the same name over it.
    return all(callable(getattr(warp_rte, n, None)) for n in names)


@pytest.mark.skipif(not _has("load_file", "render"), reason="warp_rte.load_file / render not written yet")
def test_real_render_tiny(tmp_path):
    out = tmp_path / "r.exr"
    assert main(["render", str(EXAMPLE), "-D", "res=8", "--spp", "2", "-o", str(out)]) == 0
    img = read_image(out)
    assert img.shape == (8, 8, 3) and np.all(img >= 0.0) and img.max() > 0.0
    assert read_image(out.with_suffix(".png")).shape == (8, 8, 3)


@pytest.mark.skipif(not _has("load_file", "derivative_image"),
                    reason="warp_rte.load_file / derivative_image not written yet")
def test_real_derivative_tiny(tmp_path):
    out = tmp_path / "d.exr"
    assert main(["derivative", str(EXAMPLE), "--param", "fog.scale", "-D", "res=8", "--spp", "2",
                 "-o", str(out)]) == 0
    d = read_image(out)
    assert d.shape == (8, 8, 3) and np.any(d != 0.0)
    assert read_image(out.with_suffix(".png")).shape == (8, 8, 3)


def test_version():
    """`warp-rte --version` and `warp_rte.__version__` give the installed version."""
    import subprocess
    import sys
    from importlib.metadata import version

    import warp_rte
    out = subprocess.run([sys.executable, "-m", "warp_rte.cli", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == f"warp-rte {version('warp-rte')}", out
    assert warp_rte.__version__ == version("warp-rte")
