"""Next-event light sampling from a point x (kernels/emitters.py: `sample_emitter`,
`area_emitter_pdf`, `environment_pdf`, `spot_falloff`).

Scenes are built with `warp_rte.load_dict` + `warp_rte.upload.DeviceScene`, and a test
kernel calls `sample_emitter` from x (device "cpu").

- Area emitters (a rectangle, and a tessellated sphere with triangles of many sizes, both
  with its smooth shading normals and flat): χ² goodness of fit of the sampled directions ω
  on a (θ, φ) grid in a cone around the emitter as seen from x (helpers in tests/chi2.py).
  The expected histogram is the area-measure density (uniform on the emitter's surface,
  kept where the emitter faces x) projected to directions: a fine lattice of points on
  every triangle, each carrying its share of the area, binned like the samples. This is
  independent of the sampler's tables and handles the silhouette of the sphere, where the
  solid-angle density is singular.
  Per sample: the returned pdf equals `area_emitter_pdf` at the same point (what the
  integrator computes when a BSDF-sampled ray hits it) and the independent
  p_select · d² / (A · cos θ_y), to the resolution of the float32 area CDF (sample_emitter
  takes a face's probability as a difference of CDF entries, and so does area_emitter_pdf);
  weight · pdf = Le; E[weight] = ∫ Le cos/(p d²) dA, which
  for the flat rectangle is Le times its solid angle (Van Oosterom–Strackee).
  As in Mitsuba 3 (checked: `Shape::sample_direction` sets ds.n to the interpolated vertex
  normal), cos θ_y is taken with the shading normal, so for the smooth sphere the returned
  pdf differs slightly from the true density near the silhouette; the χ² uses the true one.
- One-sided: from behind, an area emitter gives no samples (weight 0, pdf 0).
- Constant environment: χ² against the uniform sphere, pdf = `environment_pdf`,
  weight = Le / pdf.
- Point and spot lights (delta, so not sampled by direction): weight = I · falloff / d²
  against values from Mitsuba 3.9.1 `scalar_rgb` `sample_direction` (hard-coded), pdf 0.
- Several emitters: each is chosen with probability 1/count, and pdfs and weights include it.
"""
import numpy as np
import pytest
import warp as wp

import warp_rte as wr
from chi2 import chi2_p_value, frame_around, histogram, sphere_quadrature
from warp_rte.kernels.emitters import Emitters, area_emitter_pdf, environment_pdf, sample_emitter
from warp_rte.kernels.geometry import Geometry, shading_normal
from warp_rte.upload import DeviceScene

DEVICE = "cpu"
SAMPLES = 1_000_000
N_THETA, N_PHI = 24, 48
CHI2_CASES = 4                                    # χ² tests in this file (Šidák correction)
CHI2_LEVEL = 1.0 - (1.0 - 0.01) ** (1.0 / CHI2_CASES)


# =========================================================================== test kernel

@wp.kernel(enable_backward=False)
def nee_kernel(geo: Geometry, em: Emitters, xs: wp.array(dtype=wp.vec3), seed: int,
               wi_out: wp.array(dtype=wp.vec3), dist_out: wp.array(dtype=float),
               weight_out: wp.array(dtype=wp.vec3), pdf_out: wp.array(dtype=float),
               face_out: wp.array(dtype=int), bary_out: wp.array(dtype=wp.vec2),
               pdf_check_out: wp.array(dtype=float)):
    """One sample_emitter call from xs[t]. For a sample on a surface, the triangle it lies on
    is found again by tracing x + s wi up to the sample's distance, and `pdf_check` is
    `area_emitter_pdf` there, with the shading normal (as the integrator computes it when a
    BSDF-sampled ray hits that point); for the environment it is `environment_pdf`."""
    t = wp.tid()
    x = xs[t]
    rng = wp.rand_init(seed, t)
    wi, dist, weight, pdf, rng = sample_emitter(geo, em, x, rng)
    face = int(-1)
    bary = wp.vec2(0.0)
    pdf_check = float(0.0)
    if dist >= 1.0e29:
        if em.env >= 0:
            pdf_check = environment_pdf(em)
    else:
        start = float(0.0)
        for it in range(64):
            if face < 0:
                q = wp.mesh_query_ray(geo.mesh, x + start * wi, wi, dist * 1.01 + 1.0e-4 - start)
                if q.result:
                    t_hit = start + q.t
                    if wp.abs(t_hit - dist) <= 1.0e-4 * wp.max(dist, 1.0):
                        face = q.face
                    else:
                        start = t_hit + 1.0e-6 * wp.max(dist, 1.0)
                else:
                    start = 1.0e30
        if face >= 0:
            a = geo.vertices[geo.indices[3 * face + 0]]
            b = geo.vertices[geo.indices[3 * face + 1]]
            c = geo.vertices[geo.indices[3 * face + 2]]
            # barycentrics of the sample point y in the face's plane (well conditioned,
            # unlike the ray's, at grazing incidence)
            y = x + dist * wi
            e0 = b - a
            e1 = c - a
            v = y - a
            d00 = wp.dot(e0, e0)
            d01 = wp.dot(e0, e1)
            d11 = wp.dot(e1, e1)
            den = d00 * d11 - d01 * d01
            b1 = (d11 * wp.dot(v, e0) - d01 * wp.dot(v, e1)) / den
            b2 = (d00 * wp.dot(v, e1) - d01 * wp.dot(v, e0)) / den
            bary = wp.vec2(b1, b2)
            e = geo.shape_emitter[geo.tri_shape[face]]
            pdf_check = area_emitter_pdf(geo, em, e, face, x, y, shading_normal(geo, face, b1, b2))
    wi_out[t] = wi
    dist_out[t] = dist
    weight_out[t] = weight
    pdf_out[t] = pdf
    face_out[t] = face
    bary_out[t] = bary
    pdf_check_out[t] = pdf_check


# =========================================================================== helpers

SENSOR = {"type": "perspective", "film": {"type": "hdrfilm", "width": 4, "height": 4}}


def scene_of(**objects):
    return wr.load_dict({"type": "scene", "camera": SENSOR, **objects})


def device_scene(scene, flat=False):
    if flat:                                     # a test-only variant: face normals everywhere
        for sh in scene.shapes:
            sh.vertex_normals = None
    return DeviceScene(scene, device=DEVICE)


def run_nee(ds, x, n=SAMPLES, seed=5):
    """sample_emitter from x (one point (3,) for all n samples, or an (n, 3) array)."""
    xs = np.broadcast_to(np.asarray(x, dtype=np.float32), (n, 3)) if np.ndim(x) == 1 else np.asarray(x, np.float32)
    n = len(xs)
    out = dict(wi=wp.zeros(n, dtype=wp.vec3, device=DEVICE), dist=wp.zeros(n, dtype=float, device=DEVICE),
               weight=wp.zeros(n, dtype=wp.vec3, device=DEVICE), pdf=wp.zeros(n, dtype=float, device=DEVICE),
               face=wp.zeros(n, dtype=int, device=DEVICE), bary=wp.zeros(n, dtype=wp.vec2, device=DEVICE),
               pdf_check=wp.zeros(n, dtype=float, device=DEVICE))
    wp.launch(nee_kernel, dim=n, device=DEVICE,
              inputs=[ds.geometry, ds.emitters, wp.array(np.ascontiguousarray(xs), dtype=wp.vec3, device=DEVICE), seed]
              + list(out.values()))
    res = {k: a.numpy() for k, a in out.items()}
    return {k: v if k == "face" else v.astype(np.float64) for k, v in res.items()}


def triangles(shape):
    """World-space (F, 3, 3) corners and (F, 3, 3) vertex normals or None, from the Scene."""
    v = np.asarray(shape.vertex_positions, np.float64)
    f = np.asarray(shape.faces)
    return v[f], (None if shape.vertex_normals is None else np.asarray(shape.vertex_normals, np.float64)[f])


def normals_at(tri, tri_n, face, b1, b2):
    """Unit shading normals at barycentrics (b1, b2) of the given faces (numpy, independent
    of the kernels): interpolated vertex normals, or the face normal of a flat shape."""
    if tri_n is None:
        p = tri[face]
        n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    else:
        m = tri_n[face]
        n = (1.0 - b1 - b2)[:, None] * m[:, 0] + b1[:, None] * m[:, 1] + b2[:, None] * m[:, 2]
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def lattice(m):
    """Barycentrics (b1, b2) of the centroids of the m² equal sub-triangles of a triangle."""
    i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    up = i + j <= m - 1
    down = i + j <= m - 2
    b1 = np.concatenate([(i[up] + 1.0 / 3.0), (i[down] + 2.0 / 3.0)]) / m
    b2 = np.concatenate([(j[up] + 1.0 / 3.0), (j[down] + 2.0 / 3.0)]) / m
    return b1, b2


def projected_area_density(x, tri, tri_n, frame, theta_max, m, radiance, p_select=1.0):
    """The sampler's distribution of directions, from a lattice over the emitter's surface:
    (expected probability per (θ, φ) cell, E[weight] (RGB), total area).

    Each lattice point y carries p_select · its area share / A; it counts where the emitter
    faces x there (shading normal · (x - y) > 0), with the weight Le cos/(d² p_area)."""
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    n_face = np.cross(e1, e2)
    area = 0.5 * np.linalg.norm(n_face, axis=1)
    n_face /= 2.0 * area[:, None]
    total = area.sum()
    b1, b2 = lattice(m)
    bary = np.stack([1.0 - b1 - b2, b1, b2], axis=1)                      # (P, 3)
    expected = np.zeros(N_THETA * N_PHI)
    mean_weight = 0.0
    chunk = max(1, 1_000_000 // len(b1))
    for f0 in range(0, len(tri), chunk):
        f = slice(f0, f0 + chunk)
        y = np.einsum("pk,fkc->fpc", bary, tri[f])                        # (C, P, 3)
        v = y - x
        d2 = np.sum(v * v, axis=2)
        w = v / np.sqrt(d2)[..., None]
        if tri_n is None:
            n = n_face[f][:, None, :]
        else:
            n = np.einsum("pk,fkc->fpc", bary, tri_n[f])
            n /= np.linalg.norm(n, axis=2, keepdims=True)
        cos_y = -np.sum(n * w, axis=2)
        ok = cos_y > 0.0
        mass = (p_select * area[f] / (len(b1) * total))[:, None] * np.ones_like(cos_y)
        expected += histogram(w[ok] @ frame.T, N_THETA, N_PHI, theta_max, weights=mass[ok])
        mean_weight += np.sum(mass[ok] * cos_y[ok] * total / (d2[ok] * p_select))
    return expected, np.asarray(radiance, np.float64) * mean_weight, total


def solid_angle_triangle(x, a, b, c):
    """Van Oosterom–Strackee: solid angle of the triangle (a, b, c) seen from x."""
    r = [np.asarray(p, np.float64) - x for p in (a, b, c)]
    l = [np.linalg.norm(v) for v in r]
    num = np.dot(r[0], np.cross(r[1], r[2]))
    den = l[0] * l[1] * l[2] + np.dot(r[0], r[1]) * l[2] + np.dot(r[0], r[2]) * l[1] + np.dot(r[1], r[2]) * l[0]
    return abs(2.0 * np.arctan2(num, den))


def cone_around(x, tri):
    """Frame with z towards the emitter's vertex centroid, and the largest vertex angle
    (the triangles lie in that cone, which is convex)."""
    corners = tri.reshape(-1, 3) - x
    frame = frame_around(corners.mean(axis=0))
    local = corners @ frame.T
    theta = np.arctan2(np.hypot(local[:, 0], local[:, 1]), local[:, 2])
    return frame, float(theta.max()) * 1.0001


# =========================================================================== area emitters

LE = [2.0, 1.0, 0.5]
RECT = {"type": "rectangle",
        "to_world": [{"scale": [0.8, 0.5, 1.0]}, {"rotate": {"axis": [0.957826, 0.287348, 0.0], "angle": 150}},
                     {"translate": [0.3, 0.2, 1.5]}],
        "emitter": {"type": "area", "radiance": LE}}
SPHERE = {"type": "sphere", "center": [0.5, -0.3, 2.0], "radius": 0.8,
          "to_world": {"rotate": {"axis": [1, 0, 0], "angle": 60}},    # the pole's small triangles face x
          "emitter": {"type": "area", "radiance": LE}}

# (name, shape dict, flat shading, lattice subdivisions m)
AREA_CASES = [("rectangle", RECT, False, 1000),
              ("sphere smooth", SPHERE, False, 24),
              ("sphere flat", SPHERE, True, 24)]


@pytest.mark.parametrize("name,shape,flat,m", AREA_CASES, ids=[c[0] for c in AREA_CASES])
def test_area_emitter_chi2(name, shape, flat, m):
    x = np.array([0.05, -0.1, 0.0])
    scene = scene_of(light=shape)
    ds = device_scene(scene, flat)
    tri, tri_n = triangles(scene.shapes[0])
    s = run_nee(ds, x)
    ok = s["pdf"] > 0.0
    assert np.all(s["weight"][~ok] == 0.0), "a sample with pdf 0 has a weight"

    # ---- χ² of the directions against the projected area density
    frame, theta_max = cone_around(x, tri)
    expected_p, mean_weight, total_area = projected_area_density(x, tri, tri_n, frame, theta_max, m, LE)
    observed = histogram(s["wi"][ok] @ frame.T, N_THETA, N_PHI, theta_max)
    expected = SAMPLES * expected_p
    assert not np.any((expected == 0.0) & (observed > 0.0)), "samples where the density is 0"
    chi2, dof, p_value = chi2_p_value(observed, expected)
    assert p_value >= CHI2_LEVEL, f"{name}: χ²={chi2:.1f}, dof={dof}, p={p_value:.2e}"
    # the fraction of samples facing x
    fraction = expected_p.sum()
    assert abs(ok.mean() - fraction) < 5.0 * np.sqrt(max(fraction * (1.0 - fraction), 0.0) / SAMPLES) + 1e-6

    # ---- per sample: the point lies on the emitter, pdf = area_emitter_pdf = independent value
    found = s["face"] >= 0
    assert found[ok].all(), f"{np.sum(~found[ok])} samples not found on the emitter"
    face, b1, b2 = s["face"][ok], s["bary"][ok, 0], s["bary"][ok, 1]
    n_y = normals_at(tri, tri_n, face, b1, b2)
    cos_y = -np.sum(n_y * s["wi"][ok], axis=1)
    pdf_ref = s["dist"][ok] ** 2 / (total_area * cos_y)
    # sample_emitter and area_emitter_pdf use the same formula (the face's float32 CDF step
    # over its area); pdf_ref uses 1 / A: it agrees to the CDF's resolution, ~2^-24 / P(face)
    # (1e-3 for the sphere's smallest faces, P = 3.8e-5)
    edge = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    p_face = 0.5 * np.linalg.norm(edge, axis=1)[face] / total_area
    # (plus float32 rounding of cos θ_y at grazing angles)
    rel_cdf = 2.0 ** -23 / p_face + 1e-5
    # (on a shared edge the re-traced face may be the neighbour, with its own P / area)
    inside = np.minimum(np.minimum(b1, b2), 1.0 - b1 - b2) > 1e-3
    rel = np.abs(s["pdf"][ok] / s["pdf_check"][ok] - 1.0)[inside]
    assert inside.mean() > 0.95
    assert np.all(rel <= 1e-5 + 1e-6 / np.abs(cos_y[inside])), \
        f"pdf != area_emitter_pdf: worst relative difference {rel.max():.2e}"
    good = cos_y > 1e-3                          # away from grazing, where cos is ill-conditioned
    assert good.mean() > 0.99
    rel = np.abs(s["pdf"][ok][good] / pdf_ref[good] - 1.0)
    assert np.all(rel <= rel_cdf[good] + 2e-3), f"pdf != d²/(A cos): worst relative difference {rel.max():.2e}"
    # weight = Le / pdf, the two written with different float32 roundings of cos θ_y
    # (weight: -n·wi; pdf: |n·v| / |v|, as area_emitter_pdf computes it for MIS)
    rel = np.abs(s["weight"][ok] * s["pdf"][ok, None] / LE - 1.0).max(axis=1)
    assert np.all(rel <= 1e-5 + 1e-6 / np.abs(cos_y)), f"weight · pdf != Le: worst {rel.max():.2e}"

    # ---- E[weight] = ∫ Le cos / (p d²) dA over the part facing x
    w = s["weight"]
    sem = w.std(axis=0) / np.sqrt(SAMPLES)
    assert np.all(np.abs(w.mean(axis=0) - mean_weight) < 5.0 * sem + 1e-3 * mean_weight), \
        f"{name}: E[weight] {w.mean(axis=0)}, expected {mean_weight} ± {sem}"
    if name == "rectangle":
        omega = sum(solid_angle_triangle(x, *t) for t in tri)
        np.testing.assert_allclose(mean_weight, np.asarray(LE) * omega, rtol=1e-3)


def test_area_emitter_is_one_sided():
    """From behind the rectangle every sample is rejected: no weight, pdf 0."""
    scene = scene_of(light=RECT)
    ds = device_scene(scene)
    tri, _ = triangles(scene.shapes[0])
    n = np.cross(tri[0, 1] - tri[0, 0], tri[0, 2] - tri[0, 0])
    x = tri.reshape(-1, 3).mean(axis=0) + 0.7 * n / np.linalg.norm(n)    # in front: the normal side
    assert np.all(run_nee(ds, x, n=20000)["pdf"] > 0.0)
    x = tri.reshape(-1, 3).mean(axis=0) - 0.7 * n / np.linalg.norm(n)
    s = run_nee(ds, x, n=20000)
    assert np.all(s["pdf"] == 0.0) and np.all(s["weight"] == 0.0)


# =========================================================================== environment

def test_constant_environment_chi2():
    scene = scene_of(env={"type": "constant", "radiance": [0.3, 0.6, 0.9]})
    ds = device_scene(scene)
    s = run_nee(ds, np.array([0.2, -0.4, 0.7]))
    assert np.all(s["dist"] >= 1e29)
    np.testing.assert_allclose(s["pdf"], 1.0 / (4.0 * np.pi), rtol=1e-6)
    np.testing.assert_allclose(s["pdf_check"], s["pdf"], rtol=1e-6)
    np.testing.assert_allclose(s["weight"], np.broadcast_to(np.array([0.3, 0.6, 0.9]) * 4.0 * np.pi, s["weight"].shape),
                               rtol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(s["wi"], axis=1), 1.0, atol=1e-5)
    _, dw = sphere_quadrature(40, 80, 2)
    expected = SAMPLES * dw.sum(axis=1) / (4.0 * np.pi)
    observed = histogram(s["wi"], 40, 80)
    chi2, dof, p_value = chi2_p_value(observed, expected)
    assert p_value >= CHI2_LEVEL, f"environment: χ²={chi2:.1f}, dof={dof}, p={p_value:.2e}"


# =========================================================================== point and spot

def look_at_dict(origin, target, up):
    return {"lookat": {"origin": origin, "target": target, "up": up}}


SPOTS = [dict(to_world=look_at_dict([0.3, -0.2, 2.0], [0.3, -0.2, 0.0], [0, 1, 0]),
              intensity=[10.0, 5.0, 2.0], cutoff_angle=30.0, beam_width=20.0),
         dict(to_world=look_at_dict([1.0, 2.0, 3.0], [0.0, 0.0, 0.5], [0, 0, 1]),
              intensity=[4.0, 4.0, 4.0])]                    # Mitsuba's defaults: cutoff 20°, beam 15°

# (spot, x, Mitsuba's sample_direction value = intensity · falloff / d²): angles from the axis
# 0, beam/2, beam - 0.3°, beam + 0.3°, (beam + cutoff)/2, cutoff - 0.4°, cutoff + 0.4°, 60°.
# mi.load_dict({'type': 'spot', 'to_world': T().look_at(...), 'intensity': ..., ...})
#   .sample_direction(it (it.p = x), [0.5, 0.5])[1], Mitsuba 3.9.1 scalar_rgb (ds.pdf = 1)
SPOT_REFS = [
    (0, [0.3, -0.2, 0.5], [4.444445, 2.222222, 0.888889]),
    (0, [0.049395, -0.37188, 0.276586], [3.265305, 1.632653, 0.653061]),
    (0, [-0.216159, 0.23372, 0.117059], [2.5, 1.25, 0.5]),
    (0, [0.624013, 0.510183, -0.11025], [1.916051, 0.9580255, 0.3832102]),
    (0, [1.343512, -0.365441, -0.265769], [0.8000022, 0.4000011, 0.1600004]),
    (0, [0.453925, -1.549591, -0.391111], [0.05289253, 0.02644626, 0.01057851]),
    (0, [-1.107339, -0.769234, -0.587541], [0, 0, 0]),
    (0, [-1.414874, 2.031833, 0.375], [0, 0, 0]),
    (1, [0.552786, 1.105573, 1.881966], [1.777778, 1.777778, 1.777778]),
    (1, [0.560623, 1.116818, 1.554511], [1.306122, 1.306122, 1.306122]),
    (1, [0.905501, 0.714928, 1.470405], [0.9999998, 0.9999998, 0.9999998]),
    (1, [0.452289, 0.230093, 1.723309], [0.7427181, 0.7427181, 0.7427181]),
    (1, [-0.357935, 0.450798, 1.583672], [0.3200011, 0.3200011, 0.3200011]),
    (1, [-0.351529, 1.110845, 0.776203], [0.04231476, 0.04231476, 0.04231476]),
    (1, [0.710534, 0.898277, 0.224677], [0, 0, 0]),
    (1, [3.072871, -0.141396, 1.703802], [0, 0, 0]),
]


@pytest.mark.parametrize("k", range(len(SPOTS)))
def test_spot_weight_matches_mitsuba(k):
    ds = device_scene(scene_of(spot={"type": "spot", **SPOTS[k]}))
    refs = [(x, v) for i, x, v in SPOT_REFS if i == k]
    xs = np.array([x for x, _ in refs])
    s = run_nee(ds, xs)
    origin = np.asarray(SPOTS[k]["to_world"]["lookat"]["origin"], np.float64)
    d = origin - xs
    np.testing.assert_allclose(s["dist"], np.linalg.norm(d, axis=1), rtol=1e-5)
    np.testing.assert_allclose(s["wi"], d / np.linalg.norm(d, axis=1, keepdims=True), atol=1e-5)
    assert np.all(s["pdf"] == 0.0), "a delta light has no solid-angle pdf"
    np.testing.assert_allclose(s["weight"], np.array([v for _, v in refs]), rtol=2e-4, atol=1e-7)


def test_spot_falloff_profile():
    """Le · G / p = I f(θ) / d² on a sweep of angles: f = 1 up to beam_width, linear in θ to
    0 at the cut-off (Mitsuba's spot), and 0 beyond."""
    ds = device_scene(scene_of(spot={"type": "spot", **SPOTS[0]}))
    theta = np.radians(np.linspace(0.0, 40.0, 401))
    r = 1.7
    xs = np.stack([0.3 + r * np.sin(theta), -0.2 + 0.0 * theta, 2.0 - r * np.cos(theta)], axis=1)
    s = run_nee(ds, xs)
    f = np.clip((np.radians(30.0) - theta) / np.radians(10.0), 0.0, 1.0)
    f[theta >= np.radians(30.0)] = 0.0
    np.testing.assert_allclose(s["weight"], np.outer(f, [10.0, 5.0, 2.0]) / r ** 2, rtol=1e-4, atol=2e-5)


def test_point_weight():
    I = [3.0, 2.0, 1.0]
    p = np.array([0.4, -0.5, 1.2])
    ds = device_scene(scene_of(light={"type": "point", "position": p.tolist(), "intensity": I}))
    xs = np.random.default_rng(3).normal(size=(1000, 3))
    s = run_nee(ds, xs)
    d = p - xs
    d2 = np.sum(d * d, axis=1)
    np.testing.assert_allclose(s["dist"], np.sqrt(d2), rtol=1e-5)
    np.testing.assert_allclose(s["wi"], d / np.sqrt(d2)[:, None], atol=1e-5)
    np.testing.assert_allclose(s["weight"], np.outer(1.0 / d2, I), rtol=1e-5)
    assert np.all(s["pdf"] == 0.0)


# =========================================================================== several emitters

def test_emitter_selection():
    """Four emitters: each is picked with probability 1/4, and pdfs and weights include it."""
    I, L_env = [3.0, 2.0, 1.0], [0.3, 0.6, 0.9]
    spot = SPOTS[0]
    scene = scene_of(light=RECT, point={"type": "point", "position": [0.0, 0.3, 1.0], "intensity": I},
                     spot={"type": "spot", **spot}, env={"type": "constant", "radiance": L_env})
    ds = device_scene(scene)
    tri, _ = triangles(scene.shapes[0])
    total_area = 0.5 * np.sum(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1))
    x = np.array([0.3, -0.2, 0.6])               # on the spot's axis, in front of the rectangle
    n = 200_000
    s = run_nee(ds, x, n=n)
    env = s["dist"] >= 1e29
    on_area = s["face"] >= 0
    point = ~env & ~on_area & (np.abs(s["dist"] - np.linalg.norm([-0.3, 0.5, 0.4])) < 1e-5)
    spot_ = ~env & ~on_area & ~point
    for kind in (env, on_area, point, spot_):
        assert abs(kind.mean() - 0.25) < 5.0 * np.sqrt(0.25 * 0.75 / n)
    np.testing.assert_allclose(s["pdf"][env], 1.0 / (16.0 * np.pi), rtol=1e-6)
    np.testing.assert_allclose(s["weight"][env], np.broadcast_to(np.array(L_env) * 16.0 * np.pi, (env.sum(), 3)), rtol=1e-5)
    a = on_area & (s["pdf"] > 0.0)
    assert a.sum() == on_area.sum()              # x faces the whole rectangle
    np.testing.assert_allclose(s["pdf"][a], s["pdf_check"][a], rtol=1e-4)
    n_rect = np.cross(tri[0, 1] - tri[0, 0], tri[0, 2] - tri[0, 0])
    cos_y = -s["wi"][a] @ (n_rect / np.linalg.norm(n_rect))
    np.testing.assert_allclose(s["pdf"][a], 0.25 * s["dist"][a] ** 2 / (total_area * cos_y), rtol=1e-3)
    np.testing.assert_allclose(s["weight"][a] * s["pdf"][a, None], np.broadcast_to(LE, (a.sum(), 3)), rtol=1e-4)
    assert np.all(s["pdf"][point | spot_] == 0.0)
    np.testing.assert_allclose(s["weight"][point], np.broadcast_to(4.0 * np.array(I) / 0.5, (point.sum(), 3)), rtol=1e-5)
    np.testing.assert_allclose(s["weight"][spot_], np.broadcast_to(4.0 * np.array(spot["intensity"]) / 1.4 ** 2,
                                                                  (spot_.sum(), 3)), rtol=1e-5)
