"""warp_rte.image_io: EXR and PNG round trips, the sRGB curve, the derivative colour map,
and every error message."""
import numpy as np
import OpenEXR
import pytest
from PIL import Image

from warp_rte import read_image, write_image
from warp_rte.image_io import (diverging_rgb8, linear_to_srgb, save_derivative_png, srgb_to_linear,
                               to_srgb8)


def _random_image(h=5, w=7, seed=0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0.0, 1.0, (h, w, 3)).astype(np.float32)


def _write_exr_channels(path, channels: dict) -> None:
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    OpenEXR.File(header, channels).write(str(path))


# --------------------------------------------------------------------------- EXR
def test_exr_round_trip_is_exact(tmp_path):
    img = _random_image() * 100.0 - 20.0          # negative and large values survive too
    img[0, 0] = [1e-30, 3e38, -0.0]
    write_image(tmp_path / "a.exr", img)
    back = read_image(tmp_path / "a.exr")
    assert back.dtype == np.float32 and back.shape == img.shape
    assert np.array_equal(back, img)


def test_exr_accepts_str_path_and_float64(tmp_path):
    img = _random_image().astype(np.float64)
    write_image(str(tmp_path / "a.EXR"), img)
    assert np.array_equal(read_image(str(tmp_path / "a.EXR")), img.astype(np.float32))


def test_exr_separate_rgb_channels(tmp_path):
    r, g, b = (np.full((3, 4), v, np.float32) for v in (1.0, 2.0, 3.0))
    _write_exr_channels(tmp_path / "sep.exr", {"R": r, "G": g, "B": b})
    back = read_image(tmp_path / "sep.exr")
    assert back.shape == (3, 4, 3)
    assert np.array_equal(back[..., 0], r) and np.array_equal(back[..., 1], g) and np.array_equal(back[..., 2], b)


def test_exr_luminance_channel_is_broadcast(tmp_path):
    y = np.arange(12, dtype=np.float32).reshape(3, 4)
    _write_exr_channels(tmp_path / "y.exr", {"Y": y})
    back = read_image(tmp_path / "y.exr")
    assert back.shape == (3, 4, 3)
    for c in range(3):
        assert np.array_equal(back[..., c], y)


def test_exr_alpha_dropped_and_half_read_as_float32(tmp_path):
    rgba = np.random.default_rng(1).uniform(0, 1, (3, 4, 4)).astype(np.float16)
    _write_exr_channels(tmp_path / "h.exr", {"RGBA": rgba})
    back = read_image(tmp_path / "h.exr")
    assert back.dtype == np.float32
    assert np.array_equal(back, rgba[..., :3].astype(np.float32))


def test_exr_without_colour_channels(tmp_path):
    _write_exr_channels(tmp_path / "z.exr", {"Z": np.zeros((2, 2), np.float32)})
    with pytest.raises(ValueError, match=r"z\.exr: expected channels R, G, B or Y, found \['Z'\]"):
        read_image(tmp_path / "z.exr")


def test_exr_corrupt_file(tmp_path):
    (tmp_path / "bad.exr").write_text("not an exr")
    with pytest.raises(ValueError, match=r"bad\.exr: not a readable OpenEXR file"):
        read_image(tmp_path / "bad.exr")


def test_exr_refuses_exposure(tmp_path):
    with pytest.raises(ValueError, match=r"a\.exr: exposure applies to PNG previews only"):
        write_image(tmp_path / "a.exr", _random_image(), exposure=1.0)


# --------------------------------------------------------------------------- PNG
def test_png_round_trip_within_8_bit_quantisation(tmp_path):
    img = _random_image(16, 16)
    img[0, :3] = [0.0, 1.0, 0.002]                 # the ends and the linear segment of the curve
    write_image(tmp_path / "a.png", img)
    back = read_image(tmp_path / "a.png")
    assert back.dtype == np.float32 and back.shape == img.shape
    # One half step of 8 bits in the encoded domain, and re-encoding gives the same bytes.
    assert np.max(np.abs(linear_to_srgb(back) - linear_to_srgb(img))) <= 0.5 / 255 + 1e-6
    assert np.array_equal(to_srgb8(back), to_srgb8(img))


def test_png_clips_and_applies_exposure(tmp_path):
    img = np.array([[[-1.0, 0.25, 7.0]]], np.float32)
    write_image(tmp_path / "a.png", img, exposure=1.0)         # x2: -2, 0.5, 14
    back = read_image(tmp_path / "a.png")
    assert back[0, 0, 0] == 0.0 and back[0, 0, 2] == 1.0
    assert abs(back[0, 0, 1] - 0.5) < 0.003
    assert np.array_equal(np.asarray(Image.open(tmp_path / "a.png")), to_srgb8(img, exposure=1.0))


def test_png_grey_file_is_broadcast(tmp_path):
    Image.fromarray(np.array([[0, 128, 255]], np.uint8), mode="L").save(tmp_path / "g.png")
    back = read_image(tmp_path / "g.png")
    assert back.shape == (1, 3, 3)
    assert np.allclose(back[0, :, 0], srgb_to_linear(np.array([0, 128, 255]) / 255))
    assert np.array_equal(back[..., 0], back[..., 2])


def test_png_not_a_png(tmp_path):
    (tmp_path / "text.png").write_text("hello")
    with pytest.raises(ValueError, match=r"text\.png: not a readable PNG file"):
        read_image(tmp_path / "text.png")
    Image.fromarray(np.zeros((2, 2, 3), np.uint8)).save(tmp_path / "jpeg.png", format="JPEG")
    with pytest.raises(ValueError, match=r"jpeg\.png: not a PNG file \(it is JPEG\)"):
        read_image(tmp_path / "jpeg.png")


def test_png_16_bit_refused(tmp_path):
    Image.fromarray(np.zeros((2, 2), np.uint16)).save(tmp_path / "deep.png")
    with pytest.raises(ValueError, match=r"deep\.png: unsupported PNG pixel mode"):
        read_image(tmp_path / "deep.png")


# --------------------------------------------------------------------------- sRGB curve
def test_srgb_curve_values():
    x = np.array([0.0, 0.0031308, 0.18, 0.5, 1.0])
    expected = np.array([0.0, 0.04045, 0.461356, 0.735357, 1.0])
    assert np.allclose(linear_to_srgb(x), expected, atol=2e-6)
    assert linear_to_srgb(0.001) == pytest.approx(0.01292)
    assert np.allclose(srgb_to_linear(expected), x, atol=2e-6)
    grid = np.linspace(0.0, 1.0, 1001)
    assert np.allclose(srgb_to_linear(linear_to_srgb(grid)), grid, atol=1e-12)
    assert np.all(np.diff(linear_to_srgb(grid)) > 0)


def test_to_srgb8_values():
    img = np.array([[[0.0, 0.001, 0.18], [0.5, 1.0, 2.0]]], np.float32)
    assert to_srgb8(img).tolist() == [[[0, 3, 118], [188, 255, 255]]]
    assert to_srgb8(img, exposure=-1.0)[0, 1].tolist() == [137, 188, 255]   # 0.25, 0.5, 1.0
    assert to_srgb8(img).dtype == np.uint8


# --------------------------------------------------------------------------- derivative colour map
def test_diverging_colour_map():
    d = np.random.default_rng(2).uniform(-1.0, 1.0, (20, 20, 3)).astype(np.float32)
    d[0, 0] = 5.0                     # beyond the 99th percentile: clipped to full red
    d[0, 1] = -5.0
    d[5, 5] = 0.0
    rgb, scale = diverging_rgb8(d)
    assert rgb.dtype == np.uint8 and rgb.shape == (20, 20, 3)
    assert 0.0 < scale < 1.0
    assert rgb[0, 0].tolist() == [255, 0, 0]
    assert rgb[0, 1].tolist() == [0, 0, 255]
    assert rgb[5, 5].tolist() == [255, 255, 255]
    rgb_neg, scale_neg = diverging_rgb8(-d)            # symmetric: red and blue swap
    assert scale_neg == scale
    assert np.array_equal(rgb_neg, rgb[..., ::-1])


def test_diverging_scale_and_half_colours():
    # 201 pixels, so the 99th percentile of |d| is exactly the 199th smallest: 2.
    v = np.array([1.0, -1.0] + [2.0, -2.0] * 98 + [-2.0, 10.0, -10.0], np.float64)
    d = v.reshape(1, 201, 1) * np.array([1.0, 2.0, 3.0]) / 2.0   # channel mean = v
    rgb, scale = diverging_rgb8(d)
    assert scale == 2.0
    assert rgb[0, 0].tolist() == [255, 128, 128]      # +scale/2
    assert rgb[0, 1].tolist() == [128, 128, 255]      # -scale/2
    assert rgb[0, 2].tolist() == [255, 0, 0] and rgb[0, 3].tolist() == [0, 0, 255]
    rgb2, scale2 = diverging_rgb8(v.reshape(1, 201))  # (H, W) gives the same
    assert scale2 == scale and np.array_equal(rgb2, rgb)


def test_diverging_sparse_and_zero_images():
    d = np.zeros((20, 20), np.float32)
    rgb, scale = diverging_rgb8(d)
    assert scale == 1.0 and np.all(rgb == 255)
    d[3, 4] = -2.0                    # fewer than 1% of the pixels: the percentile is 0
    rgb, scale = diverging_rgb8(d)
    assert scale == 2.0 and rgb[3, 4].tolist() == [0, 0, 255]


def test_save_derivative_png(tmp_path):
    d = np.zeros((4, 6, 3), np.float32)
    d[1, 2] = 1.0
    d[2, 3] = -1.0
    scale = save_derivative_png(tmp_path / "d.png", d)
    rgb, expected_scale = diverging_rgb8(d)
    assert scale == expected_scale
    assert np.array_equal(np.asarray(Image.open(tmp_path / "d.png")), rgb)
    save_derivative_png(tmp_path / "d2.png", d[..., 0])            # (H, W)
    assert np.asarray(Image.open(tmp_path / "d2.png")).shape == (4, 6, 3)


def test_save_derivative_png_errors(tmp_path):
    with pytest.raises(ValueError, match=r"d\.exr: a derivative preview is a \.png file"):
        save_derivative_png(tmp_path / "d.exr", np.zeros((2, 2, 3), np.float32))
    with pytest.raises(ValueError, match=r"d\.png: expected an image of shape \(H, W, 3\), got shape \(2, 2, 4\)"):
        save_derivative_png(tmp_path / "d.png", np.zeros((2, 2, 4), np.float32))
    bad = np.zeros((2, 2), np.float32)
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match=r"d\.png: 1 of 4 pixels are NaN or inf"):
        save_derivative_png(tmp_path / "d.png", bad)


# --------------------------------------------------------------------------- bad input
def re_shape(shape: tuple) -> str:
    return str(shape).replace("(", r"\(").replace(")", r"\)")


@pytest.mark.parametrize("shape", [(4, 4), (4, 4, 4), (4, 4, 1), (0, 4, 3), (2, 4, 4, 3)])
def test_write_wrong_shape(tmp_path, shape):
    with pytest.raises(ValueError, match=rf"a\.exr: expected an image of shape \(H, W, 3\), got shape {re_shape(shape)}"):
        write_image(tmp_path / "a.exr", np.zeros(shape, np.float32))


@pytest.mark.parametrize("dtype", [np.uint8, np.int32, bool, np.complex64])
def test_write_wrong_dtype(tmp_path, dtype):
    with pytest.raises(TypeError, match=rf"a\.png: expected a floating-point image, got dtype {np.dtype(dtype)}"):
        write_image(tmp_path / "a.png", np.zeros((2, 2, 3), dtype))


def test_write_not_an_array(tmp_path):
    with pytest.raises(TypeError, match=r"a\.exr: expected a numpy array of shape \(H, W, 3\), got list"):
        write_image(tmp_path / "a.exr", [[[0.0, 0.0, 0.0]]])


def test_write_nan_and_inf_counts_pixels(tmp_path):
    img = np.zeros((3, 4, 3), np.float32)
    img[0, 0, 0] = np.nan
    img[0, 0, 1] = np.inf             # same pixel: counted once
    img[2, 3, 2] = -np.inf
    with pytest.raises(ValueError, match=r"a\.exr: 2 of 12 pixels are NaN or inf"):
        write_image(tmp_path / "a.exr", img)
    with pytest.raises(ValueError, match=r"to_srgb8: 2 of 12 pixels are NaN or inf"):
        to_srgb8(img)


def test_write_float32_overflow(tmp_path):
    img = np.zeros((1, 2, 3), np.float64)
    img[0, 1, 0] = 1e300
    with pytest.raises(ValueError, match=r"a\.exr: 1 of 2 pixels exceed the float32 range"):
        write_image(tmp_path / "a.exr", img)


@pytest.mark.parametrize("name", ["a.jpg", "a", "a.exr.gz"])
def test_unknown_extension(tmp_path, name):
    msg = rf"{name}: unknown image extension .*; use one of \.exr, \.png"
    with pytest.raises(ValueError, match=msg):
        write_image(tmp_path / name, _random_image())
    (tmp_path / name).write_bytes(b"x")
    with pytest.raises(ValueError, match=msg):
        read_image(tmp_path / name)


def test_read_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"missing\.exr: no such file"):
        read_image(tmp_path / "missing.exr")
    with pytest.raises(FileNotFoundError, match=r"missing\.png: no such file"):
        read_image(tmp_path / "missing.png")


def test_write_into_missing_directory(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"a\.png: the directory .*nodir' does not exist"):
        write_image(tmp_path / "nodir" / "a.png", _random_image())
