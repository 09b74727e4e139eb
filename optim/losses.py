"""Image losses, each returning the loss and its image adjoint ∂loss/∂image.

Every loss takes a rendered image and a target, both (H, W, 3), and returns
`(loss: float, adjoint: (H, W, 3) float32)`. Sums are taken in float64.

Both losses are quadratic forms q(image - target). The squared error of a Monte Carlo image
I overestimates the noise-free loss q(E[I] - target) by its variance term, which depends on
the parameters and so moves the minimum. Given a second image J rendered with independent
samples (`independent=J`), the loss returned is instead the bilinear form
b(I - target, J - target), whose expectation is exactly q(E[I] - target). The adjoint is
always that of q at `image`: paired with a derivative ∂J from J's samples, it gives an
unbiased estimate of the noise-free loss's gradient.

- `l2`: the mean squared error over pixels and channels.
- `pyramid`: the sum over the levels of an image pyramid of each level's `l2`. Level 0 is
  the image itself; level k+1 averages 2x2 blocks of level k (an odd last row or column is
  dropped). Coarse levels see low-frequency differences (overall brightness, where the fog
  is) with less noise, so they pull a far-off start in the right direction.
"""
from __future__ import annotations

import numpy as np

DEFAULT_LEVELS = 4


def _differences(image: np.ndarray, target: np.ndarray,
                 independent: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(image - target, independent - target), the second the first when there is none."""
    image = np.asarray(image, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an image of shape (H, W, 3), got {image.shape}")
    if image.shape != target.shape:
        raise ValueError(f"image has shape {image.shape} but the target has shape {target.shape}")
    if independent is None:
        return image - target, image - target
    independent = np.asarray(independent, dtype=np.float64)
    if independent.shape != image.shape:
        raise ValueError(f"the independent image has shape {independent.shape}; the image {image.shape}")
    return image - target, independent - target


def l2(image: np.ndarray, target: np.ndarray,
       independent: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """mean((image - target)^2) (with `independent`: mean((image - target)(independent -
    target))) and the adjoint 2 (image - target) / N, N = H * W * 3."""
    a, b = _differences(image, target, independent)
    return float(np.mean(a * b)), (2.0 / a.size * a).astype(np.float32)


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


def pyramid(image: np.ndarray, target: np.ndarray, levels: int = DEFAULT_LEVELS,
            independent: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """Σ_k l2(level k of image, level k of target, level k of independent), k = 0 ..
    levels-1, and the adjoint at `image`."""
    a, b = _differences(image, target, independent)
    check_levels(levels, a.shape[0], a.shape[1])
    diffs, others = [a], [b]               # the pyramid is linear: level k of the difference
    for _ in range(levels - 1):
        diffs.append(_down(diffs[-1]))
        others.append(_down(others[-1]))
    loss = sum(float(np.mean(d * e)) for d, e in zip(diffs, others))
    adj = 2.0 / diffs[-1].size * diffs[-1]
    for k in range(levels - 2, -1, -1):    # coarse to fine: carry the adjoint down a level
        adj = _down_adjoint(adj, diffs[k].shape) + 2.0 / diffs[k].size * diffs[k]
    return loss, adj.astype(np.float32)
