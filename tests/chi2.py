"""χ² goodness-of-fit helpers shared by test_sampling_chi2.py and test_light_sampling_chi2.py.

As Mitsuba's `chi2.py`: sampled directions are binned on a (θ, φ) grid; the expected count
of every cell comes from the density (integrated per cell); cells with low expected counts
are pooled; Pearson's test. θ may be restricted to [0, theta_max] (a cone around +z) when
the density lives there, e.g. a light seen from a point, in a frame whose z axis points at it.
"""
from __future__ import annotations

import numpy as np
import scipy.stats


def sphere_quadrature(n_theta=40, n_phi=80, order=5, theta_max=np.pi):
    """Gauss-Legendre nodes in every cell of a (θ, φ) grid over θ in [0, theta_max]:
    directions (cells, order², 3) and solid-angle weights (cells, order²), cells in
    row-major (θ, φ) order."""
    x, w = np.polynomial.legendre.leggauss(order)
    d_theta, d_phi = theta_max / n_theta, 2.0 * np.pi / n_phi
    theta = (np.arange(n_theta)[:, None] + 0.5 * (x + 1.0)) * d_theta          # (n_theta, order)
    phi = (np.arange(n_phi)[:, None] + 0.5 * (x + 1.0)) * d_phi                # (n_phi, order)
    th = theta[:, None, :, None]
    ph = phi[None, :, None, :]
    dirs = np.stack(np.broadcast_arrays(np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)), -1)
    dw = np.sin(th) * (0.5 * d_theta * w)[None, None, :, None] * (0.5 * d_phi * w)[None, None, None, :]
    dw = np.broadcast_to(dw, dirs.shape[:-1])
    return dirs.reshape(n_theta * n_phi, order * order, 3), dw.reshape(n_theta * n_phi, order * order)


def cell_index(wo, n_theta=40, n_phi=80, theta_max=np.pi):
    """(θ, φ) cell of each direction (row-major), -1 where θ > theta_max."""
    wo = np.asarray(wo, dtype=np.float64)
    theta = np.arctan2(np.hypot(wo[:, 0], wo[:, 1]), wo[:, 2])
    phi = np.mod(np.arctan2(wo[:, 1], wo[:, 0]), 2.0 * np.pi)
    i = np.clip((theta / theta_max * n_theta).astype(int), 0, n_theta - 1)
    j = np.clip((phi / (2.0 * np.pi) * n_phi).astype(int), 0, n_phi - 1)
    return np.where(theta <= theta_max, i * n_phi + j, -1)


def histogram(wo, n_theta=40, n_phi=80, theta_max=np.pi, weights=None):
    """Counts (or sums of `weights`) per (θ, φ) cell; directions beyond theta_max are an
    error (the grid must cover the density's support)."""
    k = cell_index(wo, n_theta, n_phi, theta_max)
    assert np.all(k >= 0), f"{np.sum(k < 0)} directions outside the grid (θ > {theta_max})"
    return np.bincount(k, weights=weights, minlength=n_theta * n_phi).astype(np.float64)


def pearson_pooled(observed, expected, pool_threshold=5.0):
    """Mitsuba's `math::chi2`: cells sorted by expected count; those below the threshold are
    pooled in that order until each pool expects more than it. Returns (χ², dof)."""
    order = np.argsort(expected, kind="stable")
    obs, exp = observed[order], expected[order]
    high = exp >= pool_threshold
    chi2 = float(np.sum((obs[high] - exp[high]) ** 2 / exp[high]))
    dof = int(high.sum())
    pooled_obs = pooled_exp = 0.0
    for o, e in zip(obs[~high], exp[~high]):
        pooled_obs, pooled_exp = pooled_obs + o, pooled_exp + e
        if pooled_exp > pool_threshold:
            chi2 += (pooled_obs - pooled_exp) ** 2 / pooled_exp
            dof += 1
            pooled_obs = pooled_exp = 0.0
    return chi2, dof - 1


def chi2_p_value(observed, expected, pool_threshold=5.0):
    """(χ², dof, p-value) of Pearson's test on pooled cells."""
    chi2, dof = pearson_pooled(observed, expected, pool_threshold)
    return chi2, dof, float(scipy.stats.chi2.sf(chi2, dof))


def frame_around(axis):
    """Orthonormal rows (s, t, n) with n = axis: world -> local is `v @ F.T`."""
    n = np.asarray(axis, dtype=np.float64)
    n = n / np.linalg.norm(n)
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    s = np.cross(a, n)
    s /= np.linalg.norm(s)
    return np.stack([s, np.cross(n, s), n])
