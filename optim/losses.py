"""Image losses, each returning the loss and its image adjoint ∂loss/∂image.

Every loss takes a rendered image and a target, both (H, W, 3), and returns
`(loss: float, adjoint: (H, W, 3) float32)`. Sums are taken in float64.

- `l2`: the mean squared error over pixels and channels.
- `pyramid`: the sum over the levels of an image pyramid of each level's `l2`. Level 0 is
  the image itself; level k+1 averages 2x2 blocks of level k (an odd last row or column is
  dropped). Coarse levels see low-frequency differences (overall brightness, where the fog
  is) with less noise, so they pull a far-off start in the right direction.
"""
from __future__ import annotations

import numpy as np

DEFAULT_LEVELS = 4


def _check_pair(image: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    image = np.asarray(image, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an image of shape (H, W, 3), got {image.shape}")
    if image.shape != target.shape:
        raise ValueError(f"image has shape {image.shape} but the target has shape {target.shape}")
    return image, target


def l2(image: np.ndarray, target: np.ndarray) -> tuple[float, np.ndarray]:
    """mean((image - target)^2) and its adjoint 2 (image - target) / N, N = H * W * 3."""
    image, target = _check_pair(image, target)
    diff = image - target
    return float(np.mean(diff * diff)), (2.0 / diff.size * diff).astype(np.float32)


def check_levels(levels: int, height: int, width: int) -> None:
    """Raise ValueError unless an (height, width) image has `levels` pyramid levels."""
    if not isinstance(levels, (int, np.integer)) or levels < 1:
        raise ValueError(f"pyramid levels must be a positive integer, got {levels!r}")
    need = 2 ** (levels - 1)
    if min(height, width) < need:
        raise ValueError(f"a pyramid of {levels} levels needs images at least {need} pixels on each "
                         f"side; this one is {width}x{height}")


def _down(a: np.ndarray) -> np.ndarray:
    """(H, W, 3) -> (H // 2, W // 2, 3): the mean of each 2x2 block."""
    h, w = a.shape[0] // 2, a.shape[1] // 2
    return a[:2 * h, :2 * w].reshape(h, 2, w, 2, 3).mean(axis=(1, 3))


def _down_adjoint(adj: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """The transpose of `_down`: each block's adjoint / 4 to its 4 pixels; dropped ones get 0."""
    out = np.zeros(shape)
    h, w = adj.shape[:2]
    out[:2 * h, :2 * w] = np.repeat(np.repeat(adj / 4.0, 2, axis=0), 2, axis=1)
    return out


def pyramid(image: np.ndarray, target: np.ndarray, levels: int = DEFAULT_LEVELS) -> tuple[float, np.ndarray]:
    """Σ_k l2(level k of image, level k of target), k = 0 .. levels-1, and its adjoint."""
    image, target = _check_pair(image, target)
    check_levels(levels, image.shape[0], image.shape[1])
    diffs = [image - target]               # the pyramid is linear: level k of the difference
    for _ in range(levels - 1):
        diffs.append(_down(diffs[-1]))
    loss = sum(float(np.mean(d * d)) for d in diffs)
    adj = 2.0 / diffs[-1].size * diffs[-1]
    for k in range(levels - 2, -1, -1):    # coarse to fine: carry the adjoint down a level
        adj = _down_adjoint(adj, diffs[k].shape) + 2.0 / diffs[k].size * diffs[k]
    return loss, adj.astype(np.float32)
