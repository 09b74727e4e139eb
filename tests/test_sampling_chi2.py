"""Sampling, phase functions and BSDFs (kernels/sampling.py, phase.py, microfacet.py, bsdf.py).

- χ² goodness of fit (helpers in tests/chi2.py), as Mitsuba's `chi2.py`: sampled directions are binned on a (θ, φ)
  grid; the pdf is integrated over each cell (Gauss-Legendre); cells with low expected
  counts are pooled; Pearson's test at level 0.01, Šidák-corrected over all cases.
  The same grid checks that ∫ pdf = the fraction of successful samples (≤ 1) and that the
  mean sample weight eval/pdf equals ∫ eval.
- energy of the diffuse BSDF, pdf normalisation, reciprocity;
- spot values of eval, pdf and sample against Mitsuba 3.9.1 (`scalar_rgb`), hard-coded;
- wp.Tape gradients against central finite differences, and finite at grazing angles.
"""
import numpy as np
import pytest
import scipy.stats
import warp as wp

from chi2 import histogram, pearson_pooled, sphere_quadrature

from warp_rte.kernels import constants as C
from warp_rte.kernels.bsdf import (LOBE_REFLECTION, LOBE_TRANSMISSION, BSDFs, bsdf_delta_weight,
                                   bsdf_eval, bsdf_pdf, bsdf_sample)
from warp_rte.kernels.phase import phase_eval, phase_sample
from warp_rte.kernels.sampling import (coordinate_system, power_heuristic, square_to_cosine_hemisphere,
                                       square_to_cosine_hemisphere_pdf, square_to_uniform_cone,
                                       square_to_uniform_cone_pdf, square_to_uniform_sphere,
                                       square_to_uniform_sphere_pdf, square_to_uniform_triangle,
                                       to_local, to_world)

DEVICE = "cpu"

# what the test kernels sample / evaluate
CASE_COSINE = wp.constant(0)
CASE_SPHERE = wp.constant(1)
CASE_CONE = wp.constant(2)
CASE_HG = wp.constant(3)
CASE_BSDF = wp.constant(4)


# =========================================================================== test kernels

@wp.kernel(enable_backward=False)
def sample_kernel(what: int, b: BSDFs, g: float, cos_cutoff: float, wi: wp.vec3,
                  u: wp.array(dtype=wp.vec3), wo: wp.array(dtype=wp.vec3), pdf: wp.array(dtype=float),
                  weight: wp.array(dtype=wp.vec3), lobe: wp.array(dtype=int)):
    """One direction per uniform triple u = (u_lobe, u0, u1); BSDF weight = value / pdf."""
    t = wp.tid()
    u2 = wp.vec2(u[t][1], u[t][2])
    d = wp.vec3(0.0)
    p = float(0.0)
    w = wp.vec3(0.0)
    chosen = int(0)
    if what == CASE_COSINE:
        d = square_to_cosine_hemisphere(u2)
        p = square_to_cosine_hemisphere_pdf(d)
    elif what == CASE_SPHERE:
        d = square_to_uniform_sphere(u2)
        p = square_to_uniform_sphere_pdf()
    elif what == CASE_CONE:
        d = square_to_uniform_cone(u2, cos_cutoff)
        p = square_to_uniform_cone_pdf(cos_cutoff)
    elif what == CASE_HG:
        d = phase_sample(C.PHASE_HG, g, wi, u2)
        p = phase_eval(C.PHASE_HG, g, wi, d)
    else:
        bs = bsdf_sample(b, 0, wi, u[t][0], u2)
        d = bs.wo
        p = bs.pdf
        chosen = bs.lobe
        if bs.pdf > 0.0:
            if bs.delta == 1:
                w = bsdf_delta_weight(b, 0, wi, bs.wo, bs.lobe) / bs.pdf
            else:
                w = bsdf_eval(b, 0, wi, bs.wo) / bs.pdf
    wo[t] = d
    pdf[t] = p
    weight[t] = w
    lobe[t] = chosen


@wp.kernel(enable_backward=False)
def density_kernel(what: int, b: BSDFs, g: float, cos_cutoff: float, wi: wp.array(dtype=wp.vec3),
                   wo: wp.array(dtype=wp.vec3), value: wp.array(dtype=wp.vec3), pdf: wp.array(dtype=float)):
    """(value, pdf) at (wi[t], wo[t]) of what sample_kernel samples (BSDF index 0)."""
    t = wp.tid()
    d = wo[t]
    v = wp.vec3(0.0)
    p = float(0.0)
    if what == CASE_COSINE:
        p = square_to_cosine_hemisphere_pdf(d)
    elif what == CASE_SPHERE:
        p = square_to_uniform_sphere_pdf()
    elif what == CASE_CONE:
        p = wp.where(d[2] >= cos_cutoff, square_to_uniform_cone_pdf(cos_cutoff), 0.0)
    elif what == CASE_HG:
        p = phase_eval(C.PHASE_HG, g, wi[t], d)
        v = wp.vec3(p)
    else:
        v = bsdf_eval(b, 0, wi[t], d)
        p = bsdf_pdf(b, 0, wi[t], d)
    value[t] = v
    pdf[t] = p


@wp.kernel
def grad_kernel(mode: int, b: BSDFs, g: wp.array(dtype=float), wi: wp.array(dtype=wp.vec3),
                wo: wp.array(dtype=wp.vec3), lobe: wp.array(dtype=int), u: wp.array(dtype=wp.vec3),
                out: wp.array(dtype=float)):
    """Entry t uses BSDF t. mode 0: a weighted sum of bsdf_eval, bsdf_delta_weight and HG;
    mode 1: of the direction bsdf_sample draws (the integrator follows delta lobes live)."""
    t = wp.tid()
    c = wp.vec3(1.0, 0.5, 0.25)           # gives each channel its own weight
    if mode == 0:
        f = bsdf_eval(b, t, wi[t], wo[t]) + bsdf_delta_weight(b, t, wi[t], wo[t], lobe[t])
        out[t] = wp.dot(c, f) + phase_eval(C.PHASE_HG, g[t], wi[t], wo[t])
    else:
        bs = bsdf_sample(b, t, wi[t], u[t][0], wp.vec2(u[t][1], u[t][2]))
        out[t] = wp.dot(c, bs.wo)


@wp.kernel(enable_backward=False)
def helpers_kernel(n: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3), pdfs: wp.array(dtype=wp.vec2),
                   frame: wp.array(dtype=wp.mat33), local: wp.array(dtype=wp.vec3),
                   roundtrip: wp.array(dtype=wp.vec3), bary: wp.array(dtype=wp.vec2),
                   mis: wp.array(dtype=float)):
    t = wp.tid()
    f = coordinate_system(n[t])
    frame[t] = f
    local[t] = to_local(f, v[t])
    roundtrip[t] = to_world(f, to_local(f, v[t]))
    bary[t] = square_to_uniform_triangle(pdfs[t])
    mis[t] = power_heuristic(pdfs[t][0], pdfs[t][1])


# =========================================================================== helpers

FLOAT_FIELDS = ("alpha",)
VEC3_FIELDS = ("reflectance", "eta", "k", "specular_reflectance", "specular_transmittance")
TYPE_CODES = {"diffuse": C.BSDF_DIFFUSE, "conductor": C.BSDF_CONDUCTOR,
              "roughconductor": C.BSDF_ROUGHCONDUCTOR, "dielectric": C.BSDF_DIELECTRIC,
              "roughdielectric": C.BSDF_ROUGHDIELECTRIC, "null": C.BSDF_NULL}


def make_bsdfs(specs, requires_grad=False, overrides=None):
    """BSDFs struct from Mitsuba-style dicts (colours as plain RGB lists), one entry each,
    with Mitsuba's defaults for missing keys. `overrides` replaces whole field arrays."""
    rows = []
    for d in specs:
        twosided = d["type"] == "twosided"
        d = d["bsdf"] if twosided else d
        if "int_ior" in d:
            eta = [d["int_ior"] / d["ext_ior"]] * 3
        else:
            eta = d.get("eta", [0.0] * 3)       # conductor "none": eta = 0, k = 1, a mirror
        rows.append(dict(
            type=TYPE_CODES[d["type"]], twosided=int(twosided),
            distribution=C.MF_GGX if d.get("distribution") == "ggx" else C.MF_BECKMANN,
            reflectance=d.get("reflectance", [0.5] * 3), alpha=d.get("alpha", 0.1), eta=eta,
            k=d.get("k", [1.0] * 3), specular_reflectance=d.get("specular_reflectance", [1.0] * 3),
            specular_transmittance=d.get("specular_transmittance", [1.0] * 3)))
    arrays = {name: np.array([r[name] for r in rows], dtype=np.float32)
              for name in FLOAT_FIELDS + VEC3_FIELDS}
    arrays.update(overrides or {})
    b = BSDFs()
    for name in ("type", "twosided", "distribution"):
        setattr(b, name, wp.array(np.array([r[name] for r in rows], dtype=np.int32), dtype=int, device=DEVICE))
    for name in FLOAT_FIELDS:
        setattr(b, name, wp.array(arrays[name], dtype=float, device=DEVICE, requires_grad=requires_grad))
    for name in VEC3_FIELDS:
        setattr(b, name, wp.array(arrays[name], dtype=wp.vec3, device=DEVICE, requires_grad=requires_grad))
    return b, arrays


def unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def vec3_array(x):
    return wp.array(np.asarray(x, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device=DEVICE)


def run_sampling(case, b, wi, u, g=0.0, cos_cutoff=0.0):
    n = len(u)
    out = dict(wo=wp.zeros(n, dtype=wp.vec3, device=DEVICE), pdf=wp.zeros(n, dtype=float, device=DEVICE),
               weight=wp.zeros(n, dtype=wp.vec3, device=DEVICE), lobe=wp.zeros(n, dtype=int, device=DEVICE))
    wp.launch(sample_kernel, dim=n, device=DEVICE,
              inputs=[case, b, g, cos_cutoff, wp.vec3(*np.asarray(wi, dtype=np.float32)), vec3_array(u),
                      out["wo"], out["pdf"], out["weight"], out["lobe"]])
    return {k: a.numpy() for k, a in out.items()}


def run_density(case, b, wi, wo, g=0.0, cos_cutoff=0.0):
    """(value (n, 3), pdf (n,)); wi is one direction or one per wo."""
    wo = np.asarray(wo, dtype=np.float32).reshape(-1, 3)
    wi = np.broadcast_to(np.asarray(wi, dtype=np.float32), wo.shape)
    value = wp.zeros(len(wo), dtype=wp.vec3, device=DEVICE)
    pdf = wp.zeros(len(wo), dtype=float, device=DEVICE)
    wp.launch(density_kernel, dim=len(wo), device=DEVICE,
              inputs=[case, b, g, cos_cutoff, vec3_array(wi), vec3_array(wo), value, pdf])
    return value.numpy(), pdf.numpy()


# =========================================================================== χ² cases

def polar(theta_deg, phi_deg=30.0):
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return [np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)]


CHI2_CASES = [("cosine hemisphere", CASE_COSINE, None, dict(), polar(0)),
              ("uniform sphere", CASE_SPHERE, None, dict(), polar(0)),
              ("uniform cone", CASE_CONE, None, dict(cos_cutoff=float(np.cos(np.radians(36.0)))), polar(0))]
for _g in (-0.7, 0.0, 0.3, 0.9):
    for _theta in (35.0, 120.0):
        CHI2_CASES.append((f"hg g={_g} wi theta={_theta:g}", CASE_HG, None, dict(g=_g), polar(_theta)))
CHI2_CASES.append(("diffuse", CASE_BSDF, {"type": "diffuse"}, dict(), polar(40)))
CHI2_CASES.append(("twosided diffuse, back", CASE_BSDF,
                   {"type": "twosided", "bsdf": {"type": "diffuse"}}, dict(), polar(140)))
for _dist in ("beckmann", "ggx"):
    for _alpha in (0.1, 0.5):
        for _theta in (0.0, 45.0, 80.0):
            CHI2_CASES.append((f"roughconductor {_dist} alpha={_alpha} wi theta={_theta:g}", CASE_BSDF,
                               {"type": "roughconductor", "distribution": _dist, "alpha": _alpha,
                                "eta": [0.2, 0.9, 1.1], "k": [3.9, 2.4, 2.2]}, dict(), polar(_theta)))
    for _int_ior, _ext_ior in ((1.5, 1.0), (1.0, 1.5)):
        for _theta in (10.0, 60.0, 130.0):
            CHI2_CASES.append((f"roughdielectric {_dist} eta={_int_ior / _ext_ior:.3f} wi theta={_theta:g}", CASE_BSDF,
                               {"type": "roughdielectric", "distribution": _dist, "alpha": 0.3,
                                "int_ior": _int_ior, "ext_ior": _ext_ior}, dict(), polar(_theta)))

CHI2_SAMPLES = 1_000_000
CHI2_LEVEL = 1.0 - (1.0 - 0.01) ** (1.0 / len(CHI2_CASES))     # Šidák over all cases


@pytest.mark.parametrize("name,case,spec,params,wi", CHI2_CASES, ids=[c[0] for c in CHI2_CASES])
def test_chi2(name, case, spec, params, wi):
    b, _ = make_bsdfs([spec or {"type": "diffuse"}])
    u = np.random.default_rng(7).random((CHI2_SAMPLES, 3), dtype=np.float32)
    s = run_sampling(case, b, wi, u, **params)
    ok = s["pdf"] > 0.0
    observed = histogram(s["wo"][ok])

    dirs, dw = sphere_quadrature()
    value, pdf = run_density(case, b, wi, dirs.reshape(-1, 3), **params)
    pdf = pdf.reshape(dw.shape).astype(np.float64)
    expected = CHI2_SAMPLES * np.sum(pdf * dw, axis=1)

    assert not np.any((expected == 0.0) & (observed > 0.0)), "samples where the pdf is 0"
    chi2, dof = pearson_pooled(observed, expected)
    p_value = scipy.stats.chi2.sf(chi2, dof)
    assert p_value >= CHI2_LEVEL, f"{name}: χ²={chi2:.1f}, dof={dof}, p={p_value:.2e}"

    # ∫ pdf = fraction of successful samples (≤ 1: visible-normal samples can leave the hemisphere)
    pdf_integral = expected.sum() / CHI2_SAMPLES
    fraction = ok.mean()
    assert pdf_integral <= 1.0 + 1e-3
    assert abs(pdf_integral - fraction) < 5.0 * np.sqrt(fraction * (1.0 - fraction) / CHI2_SAMPLES) + 1e-3

    if case == CASE_BSDF:
        # the returned pdf is bsdf_pdf at the sampled direction ...
        _, pdf_at_wo = run_density(case, b, wi, s["wo"][ok][:20000])
        np.testing.assert_allclose(s["pdf"][ok][:20000], pdf_at_wo, rtol=1e-3)
        # ... and E[eval / pdf] = ∫ eval: eval has no support where the sampler cannot go
        eval_integral = np.sum(value[:, 0].reshape(dw.shape) * dw)
        weights = s["weight"][:, 0].astype(np.float64)
        sem = weights.std() / np.sqrt(CHI2_SAMPLES)
        assert abs(weights.mean() - eval_integral) < 5.0 * sem + 2e-3 * eval_integral


LOSSLESS = [("cosine", CASE_COSINE, None, dict(), polar(0)),
            ("sphere", CASE_SPHERE, None, dict(), polar(0)),
            ("cone", CASE_CONE, None, dict(cos_cutoff=float(np.cos(np.radians(72.0)))), polar(0)),
            ("hg g=-0.7", CASE_HG, None, dict(g=-0.7), polar(70)),
            ("hg g=0.9", CASE_HG, None, dict(g=0.9), polar(20)),
            ("diffuse", CASE_BSDF, {"type": "diffuse"}, dict(), polar(30)),
            ("twosided diffuse, back", CASE_BSDF, {"type": "twosided", "bsdf": {"type": "diffuse"}}, dict(),
             polar(160))]


@pytest.mark.parametrize("name,case,spec,params,wi", LOSSLESS, ids=[c[0] for c in LOSSLESS])
def test_pdf_integrates_to_one(name, case, spec, params, wi):
    b, _ = make_bsdfs([spec or {"type": "diffuse"}])
    dirs, dw = sphere_quadrature(90, 180, 4)
    _, pdf = run_density(case, b, wi, dirs.reshape(-1, 3), **params)
    assert abs(np.sum(pdf.reshape(dw.shape) * dw) - 1.0) < 2e-3


@pytest.mark.parametrize("spec,wi", [({"type": "diffuse", "reflectance": [0.2, 0.5, 0.7]}, polar(50)),
                                     ({"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": [0.2, 0.5, 0.7]}},
                                      polar(110))])
def test_diffuse_energy(spec, wi):
    """Monte Carlo over the hemisphere of wi: ∫ f |cos θo| dωo = reflectance."""
    b, _ = make_bsdfs([spec])
    n = 200_000
    u = np.random.default_rng(3).random((n, 2))
    z = u[:, 0]                                            # uniform hemisphere, pdf 1 / 2π
    r = np.sqrt(1.0 - z * z)
    wo = np.stack([r * np.cos(2 * np.pi * u[:, 1]), r * np.sin(2 * np.pi * u[:, 1]), z * np.sign(wi[2])], -1)
    value, _ = run_density(CASE_BSDF, b, wi, wo)
    estimate = 2.0 * np.pi * value.mean(axis=0)
    sem = 2.0 * np.pi * value.std(axis=0) / np.sqrt(n)
    assert np.all(np.abs(estimate - [0.2, 0.5, 0.7]) < 5.0 * sem + 1e-6)


RECIPROCAL = [{"type": "diffuse", "reflectance": [0.2, 0.5, 0.7]},
              {"type": "twosided", "bsdf": {"type": "diffuse"}},
              {"type": "roughconductor", "distribution": "beckmann", "alpha": 0.3, "eta": [0.2, 0.9, 1.1], "k": [3.9, 2.4, 2.2]},
              {"type": "roughconductor", "distribution": "ggx", "alpha": 0.2, "eta": [0.2, 0.9, 1.1], "k": [3.9, 2.4, 2.2]},
              {"type": "roughdielectric", "distribution": "ggx", "alpha": 0.4, "int_ior": 1.5, "ext_ior": 1.0},
              {"type": "roughdielectric", "distribution": "beckmann", "alpha": 0.3, "int_ior": 1.33, "ext_ior": 1.0}]


@pytest.mark.parametrize("spec", RECIPROCAL, ids=lambda d: d["type"] + " " + d.get("distribution", ""))
def test_reflection_reciprocity(spec):
    """f(wi, wo) = f(wo, wi), i.e. eval(wi, wo) / |cos θo| = eval(wo, wi) / |cos θi|; the
    dielectrics also from inside."""
    b, _ = make_bsdfs([spec])
    rng = np.random.default_rng(5)
    wi, wo = unit(rng.normal(size=(2000, 3))), unit(rng.normal(size=(2000, 3)))
    wi[:, 2] = np.maximum(np.abs(wi[:, 2]), 0.1)
    wo[:, 2] = np.maximum(np.abs(wo[:, 2]), 0.1)
    wi, wo = unit(wi), unit(wo)
    if spec["type"] in ("roughdielectric", "twosided"):
        wi[1000:, 2] *= -1.0
        wo[1000:, 2] *= -1.0
    forward, _ = run_density(CASE_BSDF, b, wi, wo)
    backward, _ = run_density(CASE_BSDF, b, wo, wi)
    f_forward = forward / np.abs(wo[:, 2:3])
    f_backward = backward / np.abs(wi[:, 2:3])
    assert np.all(f_forward >= 0.0) and np.any(f_forward > 0.0)
    np.testing.assert_allclose(f_forward, f_backward, rtol=2e-4, atol=1e-6 * f_forward.max())


# =========================================================================== Mitsuba 3 references

# Computed with mitsuba 3.9.1, scalar_rgb: bsdf = mi.load_dict(spec) (RGB lists given as
# {'type': 'rgb', 'value': ...}), si.wi = wi, then bsdf.eval(ctx, si, wo), bsdf.pdf(ctx, si, wo).
AU_ETA, AU_K = [0.2, 0.9, 1.1], [3.9, 2.4, 2.2]
EVAL_REFS = [
    ("diffuse", {"type": "diffuse", "reflectance": [0.2, 0.5, 0.7]},
     [0.30942637, 0.20628425, 0.92827912], [-0.52704628, 0.10540926, 0.84327404],
     [0.0536845, 0.1342112, 0.1878957], 0.2684225),
    ("twosided diffuse, back side", {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": [0.2, 0.5, 0.7]}},
     [0.30942637, 0.20628425, -0.92827912], [-0.52704628, 0.10540926, -0.84327404],
     [0.0536845, 0.1342112, 0.1878957], 0.2684225),
    ("roughconductor ggx", {"type": "roughconductor", "distribution": "ggx", "alpha": 0.3, "eta": AU_ETA, "k": AU_K},
     [0.71713717, -0.35856858, 0.5976143], [-0.52704628, 0.10540926, 0.84327404],
     [0.6244319, 0.4045879, 0.3460232], 0.6629391),
    ("roughconductor beckmann", {"type": "roughconductor", "distribution": "beckmann", "alpha": 0.2,
                                 "eta": AU_ETA, "k": AU_K, "specular_reflectance": [0.9, 0.8, 0.7]},
     [0.71713717, -0.35856858, 0.5976143], [-0.5976143, 0.35856858, 0.71713717],
     [2.351691, 1.357909, 1.019881], 2.752502),
    ("roughdielectric ggx R", {"type": "roughdielectric", "distribution": "ggx", "alpha": 0.3, "int_ior": 1.5, "ext_ior": 1.0},
     [0.71713717, -0.35856858, 0.5976143], [-0.52704628, 0.10540926, 0.84327404],
     [0.03132192, 0.03132192, 0.03132192], 0.03160565),
    ("roughdielectric ggx T in", {"type": "roughdielectric", "distribution": "ggx", "alpha": 0.3, "int_ior": 1.5, "ext_ior": 1.0},
     [0.71713717, -0.35856858, 0.5976143], [-0.42399915, 0.31799936, -0.8479983],
     [2.495632, 2.495632, 2.495632], 5.664097),
    ("roughdielectric ggx T out", {"type": "roughdielectric", "distribution": "ggx", "alpha": 0.3, "int_ior": 1.5, "ext_ior": 1.0},
     [0.24077171, 0.48154341, -0.84270097], [-0.35856858, -0.5976143, 0.71713717],
     [9.611141, 9.611141, 9.611141], 4.36054),
    ("roughdielectric beckmann R inside", {"type": "roughdielectric", "distribution": "beckmann", "alpha": 0.5,
                                           "int_ior": 1.33, "ext_ior": 1.0, "specular_reflectance": [0.9, 0.6, 0.3]},
     [0.24077171, 0.48154341, -0.84270097], [-0.10482848, -0.31448545, -0.94345635],
     [0.007381772, 0.004921182, 0.002460591], 0.008201969),
    ("roughdielectric beckmann T coloured", {"type": "roughdielectric", "distribution": "beckmann", "alpha": 0.5,
                                             "int_ior": 1.33, "ext_ior": 1.0, "specular_transmittance": [0.9, 0.6, 0.3]},
     [0.71713717, -0.35856858, 0.5976143], [-0.42399915, 0.31799936, -0.8479983],
     [1.388149, 0.9254327, 0.4627163], 2.72833),
]

# bs, weight = bsdf.sample(ctx, si, u[0], [u[1], u[2]]): (bs.wo, bs.pdf, weight, bs.sampled_component)
SAMPLE_REFS = [
    ("roughconductor beckmann", {"type": "roughconductor", "distribution": "beckmann", "alpha": 0.2, "eta": AU_ETA, "k": AU_K},
     [0.71713717, -0.35856858, 0.5976143], [0.5, 0.3, 0.7],
     [-0.642674, 0.2107111, 0.736594], 2.335717, [0.9495151, 0.6164708, 0.5288041], 0),
    ("roughconductor ggx", {"type": "roughconductor", "distribution": "ggx", "alpha": 0.5, "eta": AU_ETA, "k": AU_K},
     [0.30942637, 0.20628425, 0.92827912], [0.5, 0.8, 0.15],
     [0.7295915, -0.1986911, 0.6543843], 0.09369883, [0.8834686, 0.5715003, 0.4866843], 0),
    ("roughdielectric ggx T", {"type": "roughdielectric", "distribution": "ggx", "alpha": 0.3, "int_ior": 1.5, "ext_ior": 1.0},
     [0.71713717, -0.35856858, 0.5976143], [0.7, 0.4, 0.6],
     [-0.5107598, 0.234384, -0.8271569], 14.3992, [0.4399221, 0.4399221, 0.4399221], 1),
    ("roughdielectric beckmann R inside", {"type": "roughdielectric", "distribution": "beckmann", "alpha": 0.3,
                                           "int_ior": 1.5, "ext_ior": 1.0},
     [0.24077171, 0.48154341, -0.84270097], [0.01, 0.2, 0.9],
     [0.3317079, -0.3750613, -0.8656203], 0.01650711, [1.0, 1.0, 1.0], 0),
    ("dielectric T", {"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0},
     [0.71713717, -0.35856858, 0.5976143], [0.9, 0.0, 0.0],
     [-0.4780914, 0.2390457, -0.8451542], 0.935038, [0.4444445, 0.4444445, 0.4444445], 1),
    ("dielectric T out", {"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0},
     [0.10783277, 0.21566555, -0.97049496], [0.9, 0.0, 0.0],
     [-0.1617492, -0.3234983, 0.9323015], 0.9596596, [2.25, 2.25, 2.25], 1),
    ("dielectric R", {"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0},
     [0.71713717, -0.35856858, 0.5976143], [0.01, 0.0, 0.0],
     [-0.7171372, 0.3585686, 0.5976143], 0.06496195, [1.0, 1.0, 1.0], 0),
    ("conductor", {"type": "conductor", "eta": AU_ETA, "k": AU_K},
     [0.71713717, -0.35856858, 0.5976143], [0.5, 0.5, 0.5],
     [-0.7171372, 0.3585686, 0.5976143], 1.0, [0.9481411, 0.6182774, 0.5328711], 0),
    ("diffuse", {"type": "diffuse", "reflectance": [0.2, 0.5, 0.7]},
     [0.30942637, 0.20628425, 0.92827912], [0.5, 0.3, 0.8],
     [-0.3, 0.5196152, 0.8], 0.2546479, [0.2, 0.5, 0.7], 0),
]

# hg = mi.load_dict({'type': 'hg', 'g': g}); mei.wi = wi, mei.sh_frame = mi.Frame3f(wi):
# hg.eval_pdf(ctx, mei, wo)[0] and hg.sample(ctx, mei, 0.5, u)[0]
HG_REFS = [
    (0.7, [0.71713717, -0.35856858, 0.5976143], [-0.42399915, 0.31799936, -0.8479983], 0.4706328,
     [0.3, 0.6], [-0.961809, -0.2219459, -0.160198]),
    (-0.4, [0.24077171, 0.48154341, -0.84270097], [-0.52704628, 0.10540926, 0.84327404], 0.02792566,
     [0.8, 0.1], [0.7995706, -0.6001278, -0.02309843]),
]


@pytest.mark.parametrize("name,spec,wi,wo,value,pdf", EVAL_REFS, ids=[r[0] for r in EVAL_REFS])
def test_eval_pdf_match_mitsuba(name, spec, wi, wo, value, pdf):
    b, _ = make_bsdfs([spec])
    v, p = run_density(CASE_BSDF, b, wi, wo)
    np.testing.assert_allclose(v[0], value, rtol=2e-4)
    np.testing.assert_allclose(p[0], pdf, rtol=2e-4)


@pytest.mark.parametrize("name,spec,wi,u,wo,pdf,weight,lobe", SAMPLE_REFS, ids=[r[0] for r in SAMPLE_REFS])
def test_sample_matches_mitsuba(name, spec, wi, u, wo, pdf, weight, lobe):
    """Same uniform numbers, same direction, pdf, weight and lobe as Mitsuba's sample()."""
    b, _ = make_bsdfs([spec])
    s = run_sampling(CASE_BSDF, b, wi, np.array([u]))
    np.testing.assert_allclose(s["wo"][0], wo, atol=2e-5)
    np.testing.assert_allclose(s["pdf"][0], pdf, rtol=2e-4)
    np.testing.assert_allclose(s["weight"][0], weight, rtol=2e-4)
    assert s["lobe"][0] == (LOBE_TRANSMISSION if lobe == 1 else LOBE_REFLECTION)


@pytest.mark.parametrize("g,wi,wo,value,u,wo_sampled", HG_REFS)
def test_hg_matches_mitsuba(g, wi, wo, value, u, wo_sampled):
    b, _ = make_bsdfs([{"type": "diffuse"}])
    v, p = run_density(CASE_HG, b, wi, wo, g=g)
    np.testing.assert_allclose([v[0, 0], p[0]], [value, value], rtol=2e-4)
    s = run_sampling(CASE_HG, b, wi, np.array([[0.5] + u]), g=g)
    np.testing.assert_allclose(s["wo"][0], wo_sampled, atol=2e-5)


# =========================================================================== gradients

WI, WO_R = unit([0.6, -0.3, 0.5]), unit([-0.5, 0.3, 0.6])
WO_T, WI_IN = unit([-0.4, 0.3, -0.8]), unit([0.2, 0.4, -0.7])
# (spec, wi, wo, lobe, u = (u_lobe, u0, u1), g)
GRAD_CASES = [
    ({"type": "diffuse", "reflectance": [0.2, 0.5, 0.7]}, WI, WO_R, 0, [0.5, 0.3, 0.7], 0.3),
    ({"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": [0.2, 0.5, 0.7]}},
     WI * [1, 1, -1], WO_R * [1, 1, -1], 0, [0.5, 0.3, 0.7], -0.5),
    ({"type": "roughconductor", "distribution": "ggx", "alpha": 0.3, "eta": AU_ETA, "k": AU_K,
      "specular_reflectance": [0.9, 0.8, 0.7]}, WI, WO_R, 0, [0.5, 0.3, 0.7], 0.8),
    ({"type": "roughconductor", "distribution": "beckmann", "alpha": 0.5, "eta": AU_ETA, "k": AU_K},
     unit([0.9, 0.1, 0.35]), WO_R, 0, [0.5, 0.6, 0.2], 0.0),
    ({"type": "roughdielectric", "distribution": "ggx", "alpha": 0.3, "int_ior": 1.5, "ext_ior": 1.0},
     WI, WO_R, 0, [0.02, 0.3, 0.7], 0.1),
    ({"type": "roughdielectric", "distribution": "ggx", "alpha": 0.3, "int_ior": 1.5, "ext_ior": 1.0,
      "specular_transmittance": [0.9, 0.6, 0.3]}, WI, WO_T, 0, [0.7, 0.4, 0.6], 0.1),
    ({"type": "roughdielectric", "distribution": "beckmann", "alpha": 0.5, "int_ior": 1.33, "ext_ior": 1.0},
     WI_IN, unit([-0.3, -0.5, 0.6]), 0, [0.6, 0.5, 0.5], 0.1),
    ({"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0, "specular_transmittance": [0.9, 0.6, 0.3]},
     WI, WO_T, 1, [0.9, 0.0, 0.0], 0.5),
    ({"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0, "specular_reflectance": [0.9, 0.6, 0.3]},
     WI_IN, WO_R, 0, [0.01, 0.0, 0.0], 0.5),
    ({"type": "conductor", "eta": AU_ETA, "k": AU_K}, WI, WO_R, 0, [0.5, 0.5, 0.5], 0.5),
]


def launch_grad(mode, specs, wi, wo, lobe, u, g, overrides=None, tape=False):
    """out (n,), and with tape=True the gradients {field: (n, ...)} of sum(out)."""
    b, arrays = make_bsdfs(specs, requires_grad=tape, overrides=overrides)
    n = len(specs)
    g_arr = wp.array(np.asarray(g, dtype=np.float32), dtype=float, device=DEVICE, requires_grad=tape)
    wi_arr = wp.array(np.asarray(wi, dtype=np.float32), dtype=wp.vec3, device=DEVICE, requires_grad=tape)
    wo_arr = wp.array(np.asarray(wo, dtype=np.float32), dtype=wp.vec3, device=DEVICE, requires_grad=tape)
    out = wp.zeros(n, dtype=float, device=DEVICE, requires_grad=tape)
    inputs = [mode, b, g_arr, wi_arr, wo_arr, wp.array(np.asarray(lobe, dtype=np.int32), dtype=int, device=DEVICE),
              vec3_array(u), out]
    if not tape:
        wp.launch(grad_kernel, dim=n, inputs=inputs, device=DEVICE)
        return out.numpy(), None
    t = wp.Tape()
    with t:
        wp.launch(grad_kernel, dim=n, inputs=inputs, device=DEVICE)
    t.backward(grads={out: wp.ones(n, dtype=float, device=DEVICE)})
    grads = {name: getattr(b, name).grad.numpy() for name in FLOAT_FIELDS + VEC3_FIELDS}
    grads.update(g=g_arr.grad.numpy(), wi=wi_arr.grad.numpy(), wo=wo_arr.grad.numpy())
    return out.numpy(), grads


def case_arrays(cases):
    specs, wi, wo, lobe, u, g = zip(*cases)
    return list(specs), np.array(wi), np.array(wo), np.array(lobe), np.array(u), np.array(g)


@pytest.mark.parametrize("mode", [0, 1], ids=["eval", "sampled direction"])
def test_gradients_match_finite_differences(mode):
    """d/dπ by wp.Tape = central differences, for every parameter array and for wi, wo."""
    specs, wi, wo, lobe, u, g = case_arrays(GRAD_CASES)
    out, grads = launch_grad(mode, specs, wi, wo, lobe, u, g, tape=True)
    _, arrays = make_bsdfs(specs)
    base = dict(arrays, g=g.astype(np.float32), wi=wi.astype(np.float32), wo=wo.astype(np.float32))
    h = 1e-3
    for name in list(FLOAT_FIELDS + VEC3_FIELDS) + ["g", "wi", "wo"]:
        for c in range(base[name].shape[1] if base[name].ndim == 2 else 1):
            def shifted(delta):
                x = {k: v.copy() for k, v in base.items()}
                if x[name].ndim == 2:
                    x[name][:, c] += delta
                else:
                    x[name] += delta
                overrides = {k: x[k] for k in FLOAT_FIELDS + VEC3_FIELDS}
                return launch_grad(mode, specs, x["wi"], x["wo"], lobe, u, x["g"], overrides=overrides)[0]
            fd = (shifted(h).astype(np.float64) - shifted(-h)) / (2.0 * h)
            tape = grads[name][:, c] if grads[name].ndim == 2 else grads[name]
            bad = np.abs(tape - fd) > 1e-2 * np.abs(fd) + 5e-3 * (1.0 + np.abs(out))
            assert not bad.any(), (f"d/d{name}[{c}], mode {mode}, cases {np.flatnonzero(bad)}: "
                                   f"tape {tape[bad]}, finite differences {fd[bad]}")


def test_gradients_finite_at_grazing():
    """Values and gradients stay finite in degenerate configurations: grazing and exactly
    horizontal directions, wo = ±wi, normal incidence, total internal reflection, α → 0,
    an index-matched smooth dielectric and Mitsuba's default mirror conductor."""
    specs = [{"type": "diffuse"},
             {"type": "twosided", "bsdf": {"type": "diffuse"}},
             {"type": "roughconductor", "distribution": "ggx", "alpha": 0.3, "eta": AU_ETA, "k": AU_K},
             {"type": "roughconductor", "distribution": "beckmann", "alpha": 1e-6},
             {"type": "roughdielectric", "distribution": "ggx", "alpha": 1e-6, "int_ior": 1.5, "ext_ior": 1.0},
             {"type": "roughdielectric", "distribution": "beckmann", "alpha": 0.3, "int_ior": 1.0, "ext_ior": 1.5},
             {"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0},
             {"type": "dielectric", "int_ior": 1.0, "ext_ior": 1.0},
             {"type": "conductor"},
             {"type": "null"}]
    dirs = [unit([0.6, 0.8, 0.0]), unit([1.0, 0.0, 1e-7]), unit([1.0, 0.0, -1e-7]), unit([0.3, -0.9, 1e-3]),
            np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0]), unit([0.9, 0.2, -0.3]), unit([-0.2, 0.5, 0.8])]
    cases = []
    for spec in specs:
        for wi in dirs:
            for wo in dirs + [-wi, wi * [-1, -1, 1]]:
                for lobe in (0, 1):
                    cases.append((spec, wi, wo, lobe, [0.5, 0.999, 0.0], 0.999))
                    cases.append((spec, wi, wo, lobe, [0.0, 0.0, 0.5], -0.999))
    specs, wi, wo, lobe, u, g = case_arrays(cases)
    for mode in (0, 1):
        out, grads = launch_grad(mode, specs, wi, wo, lobe, u, g, tape=True)
        assert np.all(np.isfinite(out)), f"mode {mode}: non-finite values"
        for name, grad in grads.items():
            bad = ~np.isfinite(grad.reshape(len(cases), -1)).all(axis=1)
            assert not bad.any(), f"mode {mode}: non-finite d/d{name} in case {np.flatnonzero(bad)[:5]}"


# =========================================================================== helpers

def test_frames_mis_and_triangle():
    rng = np.random.default_rng(11)
    n_dirs = unit(np.concatenate([rng.normal(size=(500, 3)), [[0, 0, 1], [0, 0, -1], [1, 0, 0], [0, 1, 1e-9]]]))
    v = rng.normal(size=n_dirs.shape)
    pdfs = np.concatenate([rng.random((len(n_dirs) - 2, 2)), [[0.0, 0.0], [0.0, 2.0]]])
    outs = dict(frame=wp.zeros(len(n_dirs), dtype=wp.mat33, device=DEVICE),
                local=wp.zeros(len(n_dirs), dtype=wp.vec3, device=DEVICE),
                roundtrip=wp.zeros(len(n_dirs), dtype=wp.vec3, device=DEVICE),
                bary=wp.zeros(len(n_dirs), dtype=wp.vec2, device=DEVICE),
                mis=wp.zeros(len(n_dirs), dtype=float, device=DEVICE))
    wp.launch(helpers_kernel, dim=len(n_dirs), device=DEVICE,
              inputs=[vec3_array(n_dirs), vec3_array(v), wp.array(pdfs.astype(np.float32), dtype=wp.vec2, device=DEVICE)]
              + list(outs.values()))
    frame, local, roundtrip, bary, mis = (a.numpy() for a in outs.values())
    # columns (s, t, n): orthonormal, right-handed, third column n
    np.testing.assert_allclose(np.einsum("kij,kil->kjl", frame, frame), np.broadcast_to(np.eye(3), frame.shape), atol=1e-5)
    np.testing.assert_allclose(np.linalg.det(frame), 1.0, atol=1e-5)
    np.testing.assert_allclose(frame[:, :, 2], n_dirs, atol=1e-6)
    np.testing.assert_allclose(local[:, 2], np.sum(v * n_dirs, axis=1), atol=1e-5)
    np.testing.assert_allclose(roundtrip, v, atol=1e-5)
    # power heuristic a² / (a² + b²), 0 when both are 0
    a, b = pdfs[:-2, 0], pdfs[:-2, 1]
    np.testing.assert_allclose(mis[:-2], a * a / (a * a + b * b), rtol=1e-5)
    assert mis[-2] == 0.0 and mis[-1] == 0.0
    # uniform triangle: inside, mean barycentrics (1/3, 1/3)
    bary = bary[:-2]
    assert np.all(bary >= 0.0) and np.all(bary.sum(axis=1) <= 1.0 + 1e-6)
    np.testing.assert_allclose(bary.mean(axis=0), [1.0 / 3.0, 1.0 / 3.0], atol=0.04)
