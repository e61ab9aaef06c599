"""Sampling, pdf and energy tests of the ``torrance_sparrow`` BSDF (reflectfit.plugins.torrance_sparrow_bsdf).

* χ² tests (``mitsuba.chi2``) that ``sample`` draws directions with the density ``pdf`` returns;
* ``eval_pdf`` returns exactly ``(eval, pdf)``; ``sample`` returns ``pdf(wo)`` and the weight ``eval/pdf``;
* energy: the body lobe with α S = 1/π reflects exactly what Mitsuba's ``diffuse`` (reflectance 1) does, and the
  directional albedo never exceeds the analytic bound derived in :func:`albedo_bound`.

Conventions of Mitsuba's BSDF interface: ``si.wi`` is the view direction V (θr), ``wo`` the light direction L
(θi), and ``eval`` returns f(L, V) cosθi.
"""

import math

import numpy as np
import pytest

import drjit as dr
import mitsuba as mi
from mitsuba.chi2 import BSDFAdapter, ChiSquareTest, SphericalDomain

from reflectfit.plugins.torrance_sparrow_bsdf import BODY, INTERFACE

GAMMAS = (0.05, 0.2, 0.6)
ANGLES_DEG = (0.0, 45.0, 80.0)


def _direction(theta_deg, azimuth_deg=0.0):
    t, p = math.radians(theta_deg), math.radians(azimuth_deg)
    return [math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)]


class _YPoleSphericalDomain(SphericalDomain):
    """``SphericalDomain`` with its pole on the local y axis instead of the normal.

    The stock domain bins cosθ about the normal, so a lobe around the normal (normal incidence, γ = 0.05) lands in
    one or two bins and a wrong width would pass unseen. With the pole on y, every reflected direction of interest
    (wi lies in the x–z plane, its mirror image too) sits on the domain's equator where the bins are uniform."""

    def map_forward(self, p):
        v = SphericalDomain.map_forward(self, p)
        return mi.Vector3f(v.x, v.z, v.y)

    def map_backward(self, p):
        return SphericalDomain.map_backward(self, mi.Vector3f(p.x, p.z, p.y))


def _xml(alpha, beta, gamma, n=1.5, reflectance=0.5):
    return (f'<float name="alpha" value="{alpha}"/><float name="beta" value="{beta}"/>'
            f'<float name="gamma" value="{gamma}"/><float name="n" value="{n}"/>'
            f'<spectrum name="reflectance" value="{reflectance}"/>')


def _chi2(xml, wi, seed, test_count):
    sample_func, pdf_func = BSDFAdapter("torrance_sparrow", xml, wi=wi)
    # 4M samples on 200 × 401 cells: cells are ≈ 0.03 rad wide, a third of the narrowest lobe's width (γ = 0.05);
    # with these settings a 3 % error in the sampled lobe width is rejected at every γ and angle.
    chi2 = ChiSquareTest(domain=_YPoleSphericalDomain(), sample_func=sample_func, pdf_func=pdf_func,
                         sample_dim=3, sample_count=4_000_000, res=401, ires=4, seed=seed)
    ok = chi2.run(significance_level=0.01, test_count=test_count, quiet=True)
    return ok, chi2.messages


@pytest.mark.slow
@pytest.mark.parametrize("gamma", GAMMAS)
@pytest.mark.parametrize("theta_deg", ANGLES_DEG)
def test_chi2_interface_lobe(variant, gamma, theta_deg):
    """Interface-dominated mixture (α tiny, so the lobe choice gives the interface lobe ≳ 90 % of the samples).

    α is not 0: ``BSDFAdapter`` drops samples whose weight is exactly 0, and with α = 0 a body-lobe sample far from
    a narrow highlight has f = 0 in float32 (D underflows) although its pdf is not 0 — a test artefact, not a bug.
    Each case uses its own seed: with one seed for all, the χ² statistics of the cases are strongly correlated."""
    seed = 1 + GAMMAS.index(gamma) * len(ANGLES_DEG) + ANGLES_DEG.index(theta_deg)
    ok, messages = _chi2(_xml(1e-4, 1.0, gamma), _direction(theta_deg), seed, test_count=12)
    assert ok, messages


@pytest.mark.slow
@pytest.mark.parametrize("gamma,theta_deg", [(0.05, 45.0), (0.2, 80.0), (0.6, 0.0)])
def test_chi2_mixture(variant, gamma, theta_deg):
    """A real mixture (α = 0.3, β = 0.5, n = 1.7): the interface lobe is chosen with probability from the lower
    clamp 0.05 (γ = 0.05) to ≈ 0.3 (γ = 0.6); whatever the mix, ``pdf`` must be the density of ``sample``."""
    seed = 100 + GAMMAS.index(gamma)
    ok, messages = _chi2(_xml(0.3, 0.5, gamma, n=1.7), _direction(theta_deg), seed, test_count=12)
    assert ok, messages


# -- helpers for direct evaluation --------------------------------------------------------------------------------
def _load(alpha, beta, gamma, n=1.5, reflectance=0.5):
    return mi.load_dict({"type": "torrance_sparrow", "alpha": alpha, "beta": beta, "gamma": gamma, "n": n,
                         "reflectance": reflectance})


def _interaction(wi, wavelengths=(450.0, 520.0, 610.0, 700.0)):
    wi = np.asarray(wi, dtype=np.float64)
    si = dr.zeros(mi.SurfaceInteraction3f, wi.shape[1])
    si.wi = mi.Vector3f(wi)
    si.n = mi.Normal3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(si.n)
    if "spectral" in mi.variant():
        si.wavelengths = mi.UnpolarizedSpectrum(*wavelengths)
    return si


def _random_directions(rng, count, *, upper=True):
    v = rng.normal(size=(3, count))
    v /= np.linalg.norm(v, axis=0)
    if upper:
        v[2] = np.abs(v[2])
    return v


def _spectral_bsdf():
    """A BSDF with a non-constant reflectance and a spectral n, both as spectra over 360–830 nm."""
    wl = np.linspace(360.0, 830.0, 20)
    return mi.load_dict({
        "type": "torrance_sparrow", "alpha": 0.25, "beta": 0.7, "gamma": 0.15,
        "n": {"type": "spectrum", "value": [(float(w), float(1.45 + 6000.0 / w ** 2)) for w in wl]},
        "reflectance": {"type": "spectrum", "value": [(float(w), float(0.2 + 0.6 * w / 830.0)) for w in wl]},
    })


@pytest.mark.parametrize("variant", ["llvm_ad_spectral", "scalar_spectral"], indirect=True)
def test_eval_pdf_matches_eval_and_pdf(variant, rng):
    """``eval_pdf`` must return the same values as ``eval`` and ``pdf`` (same code path; float32 rounding only)."""
    bsdf = _spectral_bsdf()
    ctx = mi.BSDFContext()
    count = 4096 if "llvm" in variant else 64
    wi = _random_directions(rng, count, upper=False)      # includes below-horizon views: everything must be 0
    wo = _random_directions(rng, count, upper=False)
    if variant.startswith("scalar"):
        for k in range(count):
            si = dr.zeros(mi.SurfaceInteraction3f)
            si.wi = mi.Vector3f(*wi[:, k])
            si.wavelengths = mi.UnpolarizedSpectrum(450.0, 520.0, 610.0, 700.0)
            w = mi.Vector3f(*wo[:, k])
            value, pdf = bsdf.eval_pdf(ctx, si, w)
            assert np.allclose(np.array(value), np.array(bsdf.eval(ctx, si, w)), rtol=1e-6, atol=0)
            assert math.isclose(float(pdf), float(bsdf.pdf(ctx, si, w)), rel_tol=1e-6, abs_tol=0)
        return
    si = _interaction(wi)
    w = mi.Vector3f(wo)
    value, pdf = bsdf.eval_pdf(ctx, si, w)
    np.testing.assert_allclose(np.array(value), np.array(bsdf.eval(ctx, si, w)), rtol=1e-6, atol=0)
    np.testing.assert_allclose(np.array(pdf), np.array(bsdf.pdf(ctx, si, w)), rtol=1e-6, atol=0)
    below = (wi[2] <= 0) | (wo[2] <= 0)
    assert np.all(np.array(value)[:, below] == 0) and np.all(np.array(pdf)[below] == 0)
    upper = ~below
    assert np.all(np.array(pdf)[upper] > 0) and np.all(np.array(value)[:, upper] > 0)


@pytest.mark.parametrize("gamma", GAMMAS)
def test_sample_returns_pdf_and_eval_over_pdf(variant, rng, gamma):
    """For each sampled direction: ``bs.pdf == pdf(wo)`` and ``weight == eval(wo) / pdf(wo)`` (float32: 1e-5
    relative); the sampled component's flags match the lobe; below-horizon samples have weight 0."""
    bsdf = _load(0.2, 0.8, gamma, n=1.6)
    ctx = mi.BSDFContext()
    count = 100_000
    wi = _random_directions(rng, count)
    si = _interaction(wi)
    s1 = mi.Float(rng.random(count))
    s2 = mi.Point2f(rng.random(count), rng.random(count))
    bs, weight = bsdf.sample(ctx, si, s1, s2)
    value = np.array(bsdf.eval(ctx, si, bs.wo))
    pdf = np.array(bsdf.pdf(ctx, si, bs.wo))
    bs_pdf = np.array(bs.pdf)
    weight = np.array(weight)
    np.testing.assert_allclose(bs_pdf, pdf, rtol=1e-5, atol=0)
    ok = pdf > 0
    # most samples are above the horizon (at γ = 0.6 about a quarter of the half-vector samples reflect below it)
    assert ok.mean() > 0.6
    np.testing.assert_allclose(weight[:, ok], value[:, ok] / pdf[ok], rtol=1e-5, atol=0)
    assert np.all(weight[:, ~ok] == 0)
    comp = np.array(bs.sampled_component)
    types = np.array(bs.sampled_type)
    assert set(np.unique(comp)) <= {BODY, INTERFACE}
    assert np.all(types[comp == BODY] == int(mi.BSDFFlags.DiffuseReflection))
    assert np.all(types[comp == INTERFACE] == int(mi.BSDFFlags.GlossyReflection))


# -- energy -------------------------------------------------------------------------------------------------------
def _mc_albedo_uniform(bsdf, wi_vec, count, seed):
    """∫ eval(V, L) dω_L by uniform hemisphere sampling: mean and standard error (sample std / √N)."""
    rng = np.random.default_rng(seed)
    u = rng.random((2, count))
    cos_t = u[0]
    sin_t = np.sqrt(1.0 - cos_t ** 2)
    phi = 2.0 * math.pi * u[1]
    wo = np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t])
    wi = np.repeat(np.asarray(wi_vec, float)[:, None], count, axis=1)
    si = _interaction(wi)
    value = np.array(bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(wo)), dtype=np.float64)[0] * (2.0 * math.pi)
    return value.mean(), value.std(ddof=1) / math.sqrt(count), wo, si


def _mc_albedo_sampled(bsdf, wi_vec, count, seed):
    """∫ eval dω_L as the mean of ``sample``'s weights: mean and standard error."""
    rng = np.random.default_rng(seed)
    wi = np.repeat(np.asarray(wi_vec, float)[:, None], count, axis=1)
    si = _interaction(wi)
    _, weight = bsdf.sample(mi.BSDFContext(), si, mi.Float(rng.random(count)),
                            mi.Point2f(rng.random(count), rng.random(count)))
    w = np.array(weight, dtype=np.float64)[0]
    return w.mean(), w.std(ddof=1) / math.sqrt(count)


@pytest.mark.parametrize("theta_deg", (0.0, 30.0, 60.0, 85.0))
def test_body_lobe_is_lambertian(variant, theta_deg):
    """β = 0 and α S = 1/π: ``eval`` equals Mitsuba's ``diffuse`` (reflectance 1) direction by direction, and the
    albedo is 1 (white furnace) both by integrating ``eval`` and as the mean of ``sample``'s weights.

    Tolerance: 5 standard errors of the Monte Carlo mean (SE = sample std / √N, N = 2^20); for the uniform
    estimator of cosθ/π over the hemisphere SE = sqrt(1/3 / N) ≈ 5.6e-4."""
    bsdf = _load(1.0 / math.pi, 0.0, 0.1, reflectance=1.0)
    lambert = mi.load_dict({"type": "diffuse", "reflectance": 1.0})
    wi = _direction(theta_deg, 30.0)
    count = 1 << 20
    a_eval, se_eval, wo, si = _mc_albedo_uniform(bsdf, wi, count, seed=7)
    ref = np.array(lambert.eval(mi.BSDFContext(), si, mi.Vector3f(wo)))
    ours = np.array(bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(wo)))
    np.testing.assert_allclose(ours, ref, rtol=1e-6, atol=1e-9)
    assert abs(a_eval - 1.0) < 5.0 * se_eval, (a_eval, se_eval)
    a_sampled, se_sampled = _mc_albedo_sampled(bsdf, wi, count, seed=8)
    assert abs(a_sampled - 1.0) < 5.0 * se_sampled + 1e-6, (a_sampled, se_sampled)


@pytest.mark.slow
def test_body_lobe_white_furnace_render(variant):
    """Render-level white furnace: a sphere with the body lobe only (α S = 1/π, β = 0) inside a constant
    environment of radiance 1, one bounce (``path``, max_depth 2). Every pixel — sphere or background — then has
    the expected band value ∫ 1 · c_k dλ = camera.integrals(), exactly as with Mitsuba's white ``diffuse``.

    Tolerance: the image mean of each band must agree within 5 standard errors, SE estimated from 8 seeds
    (SE = std over seeds / √8) plus 1e-4 relative for the film's float32 accumulation."""
    from reflectfit.sensors import default_camera

    camera = default_camera()

    def scene_with(bsdf):
        return mi.load_dict({
            "type": "scene", "integrator": {"type": "path", "max_depth": 2},
            "sensor": {"type": "perspective", "fov": 20.0,
                       "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 4], target=[0, 0, 0], up=[0, 1, 0]),
                       "sampler": {"type": "independent"}, "film": camera.film_dict(16, 16)},
            "sphere": {"type": "sphere", "bsdf": bsdf},
            "env": {"type": "constant", "radiance": {"type": "uniform", "value": 1.0}},
        })

    expected = camera.integrals()
    for bsdf in ({"type": "torrance_sparrow", "alpha": 1.0 / math.pi, "beta": 0.0, "gamma": 0.1,
                  "reflectance": {"type": "uniform", "value": 1.0}},
                 {"type": "diffuse", "reflectance": {"type": "uniform", "value": 1.0}}):
        scene = scene_with(bsdf)
        means = np.array([np.array(mi.render(scene, spp=64, seed=s), dtype=np.float64).mean(axis=(0, 1))
                          for s in range(8)])                       # (seeds, K), bands in alphabetical order
        order = list(scene.sensors()[0].film().bitmap().struct_().dtype().names)
        means = means[:, [order.index(b) for b in camera.band_names]]
        mean = means.mean(axis=0)
        se = means.std(axis=0, ddof=1) / math.sqrt(len(means))
        assert np.all(np.abs(mean - expected) <= 5.0 * se + 1e-4 * expected), (bsdf["type"], mean, expected, se)


def albedo_bound(alpha, beta, gamma, reflectance_max, cos_r):
    r"""Upper bound of the directional albedo a(V) = ∫_{Ω+} f(L, V) cosθi dω_L of eq. (1).

    Derivation. With f = α S + β D G F / (cosθi cosθr),

        a(V) = π α S + (β / cosθr) ∫_{Ω+} D G F dω_L .

    Change variables from L to the half vector H = (L + V)/|L + V|: dω_L = 4 (V·H) dω_H, and since L and V both lie
    in the upper hemisphere so does H (N·H > 0). Use F ≤ 1 (a reflectance) and G ≤ min(1, 2 (N·H)(N·V)/(V·H))
    (two of the three terms of the min); then, for each H,

        (β / cosθr) D G F · 4 (V·H) ≤ β D(φ) · min(4 (V·H)/cosθr, 8 cosφ) ≤ β D(φ) · min(4/cosθr, 8 cosφ) ,

    and integrating over the upper hemisphere of H (∫ min ≤ min ∫), with dω_H = sinφ dφ dψ,

        a(V) ≤ π α S_max + β min( 4 I0 / cosθr , 8 I1 ),
        I0 = 2π ∫_0^{π/2} D(φ) sinφ dφ ,   I1 = 2π ∫_0^{π/2} D(φ) cosφ sinφ dφ .

    (Both I0, I1 ≤ 2π ∫_0^∞ e^{−ln2 φ²/γ²} φ dφ = π γ²/ln2, so a(V) ≤ π α S_max + 8 β π γ²/ln2 for every view.)
    The bound is nearly reached at normal view for small γ and F → 1 (large n), which is what makes the test able to
    fail: a lobe too bright by 10 % exceeds it."""
    from scipy.integrate import quad

    D = lambda p: math.exp(-math.log(2.0) * p * p / (gamma * gamma))      # noqa: E731
    I0 = 2.0 * math.pi * quad(lambda p: D(p) * math.sin(p), 0.0, math.pi / 2, points=[gamma], limit=200)[0]
    I1 = 2.0 * math.pi * quad(lambda p: D(p) * math.cos(p) * math.sin(p), 0.0, math.pi / 2,
                              points=[gamma], limit=200)[0]
    return math.pi * alpha * reflectance_max + beta * min(4.0 * I0 / cos_r, 8.0 * I1)


@pytest.mark.slow
@pytest.mark.parametrize("gamma", GAMMAS)
@pytest.mark.parametrize("n", (1.5, 50.0))
def test_albedo_never_exceeds_bound(variant, gamma, n):
    """Over view angles 0–89°, the MC albedo (integrating ``eval`` with the plugin's own importance sampling,
    cross-checked against uniform sampling of ``eval``) stays below :func:`albedo_bound` + 5 SE.

    The two estimators must agree within 5 combined standard errors (that checks ``sample``'s weights in
    expectation, for every view). With n = 50 (F ≥ 0.92) and normal view the bound is within ~10 % of the
    albedo, so a mis-scaled lobe does not pass."""
    alpha, beta, smax = 0.05, 1.0, 0.8
    bsdf = _load(alpha, beta, gamma, n=n, reflectance=smax)
    count = 1 << 20
    for k, theta_deg in enumerate((0.0, 20.0, 45.0, 60.0, 75.0, 85.0, 89.0)):
        wi = _direction(theta_deg, 10.0)
        cos_r = math.cos(math.radians(theta_deg))
        bound = albedo_bound(alpha, beta, gamma, smax, cos_r)
        a_s, se_s = _mc_albedo_sampled(bsdf, wi, count, seed=10 + k)
        a_u, se_u, _, _ = _mc_albedo_uniform(bsdf, wi, count, seed=50 + k)
        assert abs(a_s - a_u) <= 5.0 * math.hypot(se_s, se_u), (theta_deg, a_s, se_s, a_u, se_u)
        assert a_s <= bound + 5.0 * se_s, (theta_deg, a_s, se_s, bound)
        if theta_deg == 0.0 and n == 50.0 and gamma < 0.5:
            assert a_s > 0.8 * bound, (a_s, bound)      # the bound is tight here, so the test has teeth
