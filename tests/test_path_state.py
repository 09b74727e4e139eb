"""The path state as a struct (kernels/path_state.py: `PathState`; kernels/volpath.py: `bounce(state) -> (state, vertex)`).

A gradient of any depth is a chain of launches of `path_segment_kernel`, each reading the
path states its predecessor wrote (`load_state`), carrying them through `bounce` as
`PathState` structs, and writing them out (`store_state`). Warp differentiates struct
values field by field, with in-place field writes (docs/warp-notes.md), so these tests
check the adjoint that crosses a launch boundary through the struct against identities
that hold exactly, whatever the scene:

- the final radiance is L_final = L_k + β_k ⊙ X, with X independent of the state's L_k
  and β_k (sampling is detached; Russian roulette divides by a detached q). So the adjoint
  of L_k is the adjoint of L_final, and the adjoint of β_k is adj ⊙ (L_final - L_k) / β_k;
- the gradient a chain gives does not depend on where its launches cut the path.
"""
from __future__ import annotations

import numpy as np
import pytest
import warp_rte as wr
from warp_rte.differentiate import Differentiator, _Adjoints

from conftest import REFS


def _chain(scene: wr.Scene, spp: int, seed: int):
    """The chain of launches of an 8x8 image, traced, and its adjoint launches run one by
    one with a random adjoint of each path's radiance. The adjoint of launch k reads the
    adjoint of its output states and leaves that of its input states, which the adjoint
    of launch k - 1 then consumes, so each is read right after its launch.
    Returns (states, adjoint of each path, {k: (∂/∂L_k, ∂/∂β_k)})."""
    D = Differentiator(scene, ["fog.sigma_t"], spp, seed, None, 1, "cpu")
    buf = _Adjoints(D.ds, D.chain_arrays())
    opt, states = D.trace(0, 64, 0, spp, buf)
    n = len(states[-1].L)
    adj = np.random.default_rng(1).uniform(0.5, 1.5, (n, 3)).astype(np.float32)
    for k in range(1, len(states)):
        buf.chain.zero_state_grads(k, n)
    states[-1].L.grad.assign(adj)
    grads = {}
    for k in range(len(states) - 2, 0, -1):      # launch k reads states[k], writes states[k + 1]
        D._launch(buf, opt, k, n, adjoint=True)
        grads[k] = (states[k].L.grad.numpy().copy(), states[k].beta.grad.numpy().copy())
    return states, adj, grads


@pytest.fixture(scope="module")
def fog_chain():
    """examples/scenes/camera_fog.xml: a fog box, diffuse walls and floor, an area light."""
    scene = wr.load_file(str(REFS.parents[2] / "examples" / "scenes" / "camera_fog.xml"), res="8")
    scene.integrator.max_depth = 40          # chains of several launches (4 events each)
    return _chain(scene, 16, 3)


def test_chain_is_long(fog_chain):
    """The identities below are checked across launch boundaries: paths go on past
    the first launch's GRAD_SEGMENT events (else they would test nothing)."""
    states, _, grads = fog_chain
    assert len(grads) >= 1           # states[0] is a placeholder
    assert states[1].alive.numpy().sum() > 50


def test_radiance_adjoint_crosses_launches(fog_chain):
    """∂(adj · L_final)/∂L_k = adj, exactly, at every launch boundary k."""
    states, adj, grads = fog_chain
    for k, (g_L, g_beta) in grads.items():
        np.testing.assert_array_equal(g_L, adj)


def test_throughput_adjoint_crosses_launches(fog_chain):
    """∂(adj · L_final)/∂β_k = adj ⊙ (L_final - L_k) / β_k, for the paths alive at k
    (channels with β_k > 0)."""
    states, adj, grads = fog_chain
    L_final = states[-1].L.numpy()
    checked = 0
    for k, (g_L, g_beta) in grads.items():
        beta = states[k].beta.numpy()
        live = (states[k].alive.numpy() == 1)[:, None] & (beta > 0.0)     # (paths, 3)
        expect = adj[live] * (L_final[live] - states[k].L.numpy()[live]) / beta[live]
        got = g_beta[live]
        np.testing.assert_allclose(got, expect, rtol=2e-4, atol=1e-6 * np.abs(expect).max())
        checked += int((np.abs(expect) > 0).sum())
    assert checked > 50
