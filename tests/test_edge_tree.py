"""The edge tree (warp_rte.edge_table.build_edge_tree, kernels/edges.py walk_edges): the
edge choice at path vertices must keep the O(E) loop's distribution.

- From many points, the tree's totals equal the brute-force sums of edge_weight over all
  edges (and of the arcs' parts inside the emitters' cones): a node pruned wrongly would
  drop an edge's weight, and that edge would never be drawn.
- From a fixed point, draws follow p(e) = w_e / Σ w: the returned density is 1/Σ w, the
  probabilities sum to 1 over the edges of nonzero weight, and the counts pass a χ² test.
- On S3 with a meshed sphere of thousands of edges, the boundary derivative image agrees
  with the one of the plain O(E) loop (every table one leaf), z from per-seed standard
  errors.
"""
import numpy as np
import pytest
import warp as wp

import warp_rte as wr
import warp_rte.edge_table as ET
from warp_rte.boundary import BoundaryTerms, velocities
from warp_rte.kernels import edges as KE
from warp_rte.kernels.geometry import Geometry, face_normal
from warp_rte.upload import DeviceScene

from chi2 import chi2_p_value
from conftest import tile_sums
from test_boundary import s3_dict

SPHERE = {"type": "sphere", "center": [0, 0, 0.5], "radius": 0.3,
          "bsdf": {"type": "diffuse", "reflectance": 0.5}}
NAME = "occluder.translate"


@wp.func
def make_view(y: wp.vec3) -> KE.EdgeView:
    """A point on the floor of S3 (one-sided diffuse, normal +z) while only the occluder moves."""
    view = KE.EdgeView()
    view.y = y
    view.face = -1
    view.include_static = 0
    view.use_hemi = 1
    view.hemi_n = wp.vec3(0.0, 0.0, 1.0)
    return view


@wp.kernel(enable_backward=False)
def totals_kernel(geo: Geometry, edges: KE.Edges, cones: KE.Cones, ys: wp.array(dtype=wp.vec3),
                  faces: wp.array(dtype=int), out: wp.array(dtype=wp.vec2)):
    """The mixture's totals from ys[i]: on the floor where faces[i] < 0, else at that face
    of the sphere (its own edges excluded, edges above its plane only)."""
    i = wp.tid()
    view = make_view(ys[i])
    f = faces[i]
    if f >= 0:
        view.face = f
        view.hemi_n = face_normal(geo, f)
    acc, e0, e1, phi1, rng = KE.walk_edges(geo, edges, view, cones, 1, wp.rand_init(5, i))
    out[i] = acc


@wp.kernel(enable_backward=False)
def weights_kernel(geo: Geometry, edges: KE.Edges, cones: KE.Cones, y: wp.vec3, face: int,
                   out: wp.array(dtype=wp.vec2)):
    e = wp.tid()
    view = make_view(y)
    if face >= 0:
        view.face = face
        view.hemi_n = face_normal(geo, face)
    w = KE.edge_weight(geo, edges, e, view)
    tl = float(0.0)
    if w > 0.0:
        tl, pick, rng = KE.cone_draw(geo, edges, e, y, cones, 0.0, wp.rand_init(5, e))
    out[e] = wp.vec2(w, tl)


@wp.kernel(enable_backward=False)
def draw_kernel(geo: Geometry, edges: KE.Edges, cones: KE.Cones, y: wp.vec3, seed: int, light_frac: float,
                chosen: wp.array(dtype=int), pdf: wp.array(dtype=float)):
    i = wp.tid()
    view = make_view(y)
    e, phi, p, rng = KE.choose_arc(geo, edges, view, cones, light_frac, wp.rand_init(seed, i))
    chosen[i] = e
    pdf[i] = p


@pytest.fixture(scope="module")
def sphere_terms():
    scene = wr.load_dict(s3_dict(SPHERE, res=16))
    ds = DeviceScene(scene, grad_params={NAME})
    terms = BoundaryTerms(ds, [NAME], 0, 1, 1, 1)
    cones = terms._emitter_spheres(ds.geometry.vertices.numpy().astype(np.float64))
    return ds, terms, cones


def brute_weights(ds, terms, cones, y, face=-1):
    """(E, 2): edge_weight of every edge from y, and the length of its arc inside the cones."""
    out = wp.zeros(terms.edges.count, dtype=wp.vec2)
    wp.launch(weights_kernel, dim=terms.edges.count,
              inputs=[ds.geometry, terms.edges, cones, wp.vec3(*y), int(face), out])
    return out.numpy().astype(np.float64)


def test_tree_is_a_tree_over_all_edges(sphere_terms):
    ds, terms, cones = sphere_terms
    E = terms.edges
    order, child = E.order.numpy(), E.node_child.numpy()
    assert E.count > 2000 and len(child) > 1                      # a real tree, not one leaf
    assert np.array_equal(np.sort(order), np.arange(E.count))
    leaves = child < 0
    b, e = E.node_begin.numpy(), E.node_end.numpy()
    assert (e[leaves] - b[leaves]).max() <= ET.LEAF_EDGES
    assert (e[leaves] - b[leaves]).sum() == E.count


def test_tree_totals_equal_brute_force_sums(sphere_terms):
    """No node that holds an edge of nonzero weight is pruned: from 400 floor points (40 of
    them under the sphere's rim) and from the centroids of 300 of the sphere's own faces."""
    ds, terms, cones = sphere_terms
    rs = np.random.default_rng(3)
    ys = np.c_[rs.uniform(-2.5, 2.5, (400, 2)), np.zeros(400)]
    ys[:40, :2] = 0.35 * np.c_[np.cos(np.arange(40)), np.sin(np.arange(40))]
    sphere = ds.scene.shapes.index(next(s for s in ds.scene.shapes if s.id == "occluder"))
    on = rs.choice(np.nonzero(ds.tri_shape_np == sphere)[0], 300, replace=False)
    V = ds.geometry.vertices.numpy().astype(np.float64)
    ys = np.concatenate([ys, V[ds.faces_np[on]].mean(axis=1)])
    faces = np.concatenate([np.full(400, -1), on]).astype(np.int32)
    out = wp.zeros(len(ys), dtype=wp.vec2)
    wp.launch(totals_kernel, dim=len(ys), inputs=[ds.geometry, terms.edges, cones,
                                                  wp.array(ys.astype(np.float32), dtype=wp.vec3),
                                                  wp.array(faces, dtype=int), out])
    tree = out.numpy().astype(np.float64)
    brute = np.array([brute_weights(ds, terms, cones, y, f).sum(axis=0) for y, f in zip(ys, faces)])
    assert (brute[:400, 0] > 0).all() and (brute[:, 1] > 0).sum() > 50
    np.testing.assert_allclose(tree, brute, rtol=2e-5, atol=1e-9)


def test_draws_follow_edge_weights(sphere_terms):
    """p(e) = w_e / Σ w from a fixed point: density, normalisation, χ² of 400k draws."""
    ds, terms, cones = sphere_terms
    y = (0.6, 0.2, 0.0)
    w = brute_weights(ds, terms, cones, y)[:, 0]
    n = 100_000
    chosen, pdf = wp.zeros(n, dtype=int), wp.zeros(n, dtype=float)
    wp.launch(draw_kernel, dim=n, inputs=[ds.geometry, terms.edges, cones, wp.vec3(*y), 11, 0.0, chosen, pdf])
    chosen, pdf = chosen.numpy(), pdf.numpy().astype(np.float64)
    assert (chosen >= 0).all() and (w[chosen] > 0).all()
    # density per arc length 1/Σw: the probability of e is pdf · Θ_e = w_e / Σw
    np.testing.assert_allclose(pdf, 1.0 / w.sum(), rtol=2e-5)
    p = np.zeros_like(w)
    p[chosen] = pdf * w[chosen]
    assert abs(p.sum() - 1.0) < 1e-4                      # every edge of nonzero weight drawn
    assert (w > 0).sum() == (p > 0).sum() > 50
    chi2, dof, p_value = chi2_p_value(np.bincount(chosen, minlength=len(w))[w > 0], n * w[w > 0] / w.sum())
    print(f"{(w > 0).sum()} edges of nonzero weight, χ² {chi2:.1f} over {dof} dof, p {p_value:.3f}")
    assert p_value > 1e-3


def test_draws_follow_the_light_mixture(sphere_terms):
    """With α = 0.8 of the draws inside the emitter's cone: the edges are drawn with
    probability (1 - α) w_e / Σ w + α l_e / Σ l (l_e: the length of e's arc inside the
    cone), the walk's two reservoirs together; χ² of 100k draws against the brute-force
    weights (p 0.98 measured at 400k; a reservoir that kept the cone parts with twice their
    probability gave χ² = 1.1e5 on 99 dof there)."""
    ds, terms, cones = sphere_terms
    y = (0.6, 0.2, 0.0)
    wl = brute_weights(ds, terms, cones, y)
    w, l = wl[:, 0], wl[:, 1]
    assert (l > 0).sum() > 10 and (l > 0).sum() < (w > 0).sum()    # the cone holds some arcs, not all
    n = 100_000
    chosen, pdf = wp.zeros(n, dtype=int), wp.zeros(n, dtype=float)
    wp.launch(draw_kernel, dim=n, inputs=[ds.geometry, terms.edges, cones, wp.vec3(*y), 13, 0.8, chosen, pdf])
    chosen, pdf = chosen.numpy(), pdf.numpy().astype(np.float64)
    assert (chosen >= 0).all() and (w[chosen] > 0).all() and (pdf > 0).all()
    p_edge = 0.2 * w / w.sum() + 0.8 * l / l.sum()
    chi2, dof, p_value = chi2_p_value(np.bincount(chosen, minlength=len(w))[w > 0], n * p_edge[w > 0])
    print(f"{(w > 0).sum()} edges, {(l > 0).sum()} in the cone, χ² {chi2:.1f} over {dof} dof, p {p_value:.3f}")
    assert p_value > 1e-3
    # off the cone the density is the uniform part's alone
    off = l[chosen] == 0
    np.testing.assert_allclose(pdf[off], 0.2 / w.sum(), rtol=2e-5)


def derivative_sums(scene, seeds, spp):
    """(per seed) image sums and 4x4-pixel tile sums of the term-(B) derivative image."""
    ds = DeviceScene(scene, grad_params={NAME})
    vel = velocities(ds, NAME, [1.0, 0.0, 0.0])
    imgs = np.array([BoundaryTerms(ds, [NAME], s, spp, spp, 2, terms=("vertex",)).derivative_image_from(vel)[..., 0]
                     for s in seeds], np.float64)
    return np.array([tile_sums(x, 4) for x in imgs])


def z_scores(a, b):
    """z of the difference of the means of two stacks of independent estimates (seeds first)."""
    se = np.sqrt(a.var(0, ddof=1) / len(a) + b.var(0, ddof=1) / len(b))
    return (a.mean(0) - b.mean(0)) / np.maximum(se, 1e-30)


def test_vertex_edge_derivative_matches_brute_force_loop(monkeypatch):
    """∂I/∂x of a meshed sphere (4040 edges) over a floor, term (B) at path vertices: the
    tree against the O(E) loop (BRUTE_EDGES above E), 12 seeds each, different seeds."""
    scene = wr.load_dict(s3_dict(SPHERE, res=16))
    tree = derivative_sums(scene, range(100, 112), 8)
    monkeypatch.setattr(ET, "BRUTE_EDGES", 10**9)
    brute = derivative_sums(scene, range(200, 212), 8)
    z_sum = z_scores(tree.sum(axis=(1, 2)), brute.sum(axis=(1, 2)))
    z_tile = z_scores(tree, brute)
    print(f"z(sum) {z_sum:.2f}, max |z(tile)| {np.abs(z_tile).max():.2f} of {z_tile.size}; std of the sum: "
          f"tree {tree.sum(axis=(1, 2)).std(ddof=1):.3f}, loop {brute.sum(axis=(1, 2)).std(ddof=1):.3f}")
    assert abs(z_sum) < 4.0
    assert np.abs(z_tile).max() < 4.0
