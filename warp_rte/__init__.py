"""warp-rte: differentiable volumetric light transport on NVIDIA Warp.

    scene = load_file("scene.xml")
    img = render(scene, spp=64, seed=0)                      # (H, W, 3) float32
    d = derivative_image(scene, "fog.sigma_t", direction=(1, 0, 0), spp=64,
                         boundary=False)                     # (H, W, 3): dI/dσt · direction
    g = gradient(scene, image_adjoint, ["fog.sigma_t"], spp=64, boundary=False)
    image = render_wp(scene, {"fog.sigma_t": s}, spp=64)  # a wp.array, on the active wp.Tape
"""
from .derivative_images import derivative_image
from .differentiate import gradient
from .image_io import read_image, write_image
from .loader import SceneError, load_dict, load_file
from .render import NonFiniteResultError, render
from .scene import ParameterError, Scene
from .tape import render_wp
from .upload import check_device

try:
    from importlib.metadata import PackageNotFoundError, version as _version
    __version__ = _version("warp-rte")
except PackageNotFoundError:      # imported from a source folder that was never installed
    __version__ = "unknown"

__all__ = ["__version__", "Scene", "ParameterError", "SceneError", "NonFiniteResultError", "load_file", "load_dict", "render",
           "derivative_image", "gradient", "render_wp", "read_image", "write_image", "check_device"]
