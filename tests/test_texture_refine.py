"""The Dr.Jit refinement of a reflectance texture (reflectfit.pipeline.texture_refine, ``estimate --refine-texture``).

Captures: the 96×72 painted sphere of tests/test_pipeline_texture.py (two ColorChecker colours, a sharp boundary
through the highlight, full well 8000 e⁻, read noise 3 e⁻), estimated classically once per module.
"""

import numpy as np
import pytest

from cli_helpers import REPO, assert_one_line_error, run_cli
from test_pipeline_texture import CASES, _capture, _texel_errors


@pytest.fixture(scope="module")
def two_sharp(tmp_path_factory):
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera

    tmp = tmp_path_factory.mktemp("refine")
    pattern, colours, softness = CASES["two-sharp"]
    cap, scene, truth, info = _capture(tmp, pattern, colours, softness)
    est = estimate_texture([cap], [scene], default_camera(), saturation=info["saturation"], sharp_edges=False)
    return cap, est, tmp


@pytest.mark.slow
def test_refinement_lowers_the_residual_and_keeps_region_colours(two_sharp):
    """The refined texture fits the capture better on the pixels it was fitted to *and* on the held-out pixels
    (χ² per value, both check renders, common seeds), so it is accepted; the texels wholly inside one colour region
    keep their colour: median ΔE00 within +0.2 of the classical texture's and the 95th percentile within +0.3
    (pure texels next to a boundary are refined from their own pixels, which are noisier than the region mean the
    classical denoising gave them: a change of a few tenths is the price, a colour off by a whole ΔE00 would be a
    fault), and within the bounds of test_pipeline_texture.py."""
    from reflectfit.pipeline.texture_refine import refine_texture
    from reflectfit.sensors import default_camera

    cap, est, _ = two_sharp
    r = refine_texture(est, [cap], default_camera(), iterations=24)
    fit, held = r.check["fit"], r.check["held_out"]
    assert all(a < b for a, b in zip(fit["refined"], fit["classical"])), fit
    assert all(a < b for a, b in zip(held["refined"], held["classical"])), held
    assert r.accepted and r.texture is r.refined_texture
    assert 0 < r.refined_texels < int((est.params.reflectance.seen > 0).sum())
    pattern, colours, softness = CASES["two-sharp"]
    de0 = _texel_errors(est, pattern, colours, softness)
    refined = type("E", (), {"params": type("P", (), {"reflectance": r.texture})()})()
    de1 = _texel_errors(refined, pattern, colours, softness)
    assert np.median(de1) <= np.median(de0) + 0.2, (np.median(de0), np.median(de1))
    assert np.percentile(de1, 95) <= np.percentile(de0, 95) + 0.3, (np.percentile(de0, 95), np.percentile(de1, 95))
    assert np.median(de1) <= 1.5 and np.percentile(de1, 95) <= 3.0
    # unseen texels keep seen = 0 and are filled from seen ones
    t = r.texture
    assert np.array_equal(t.seen, est.params.reflectance.seen) and np.all(np.isfinite(t.values))


@pytest.mark.slow
def test_render_gradient_wrt_texture_coefficients_matches_finite_difference(two_sharp):
    """∂/∂z of a fixed weighted sum of the rendered bands, f(z) = Σ w·I(z), through the scene's ``spectral_bitmap``
    data (S = S⁰ + L z Pᵀ): nonzero at refined texels, and equal to the central finite difference of f with the
    same seed. With a fixed seed both see the same Monte Carlo samples and the render is linear in S (no texel
    reaches the clip at 0 or 1 for the step taken), so they agree up to float32 rounding of sums over ~10⁵ values:
    tolerance 2 % of the derivative plus 1e-4 of f's scale."""
    import drjit as dr
    import mitsuba as mi

    from reflectfit.pipeline import texture_refine as TR
    from reflectfit.sensors import default_camera

    cap, est, tmp = two_sharp
    cam = default_camera()
    tex0 = est.params.reflectance
    tex0.write(tmp / "classical.exr")
    t = TR._Target(est.scenes[0], est.params, cap, cam, est.geometry[0], est.rows[0], est.noise,
                   np.random.default_rng(0))
    basis = TR.texture_basis(tex0)
    active = TR.boundary_texels(est.texel_x, est.texel_var, tex0.seen > 0) & (tex0.seen >= TR.SEEN_MIN)
    coef = TR._Coefficients(tex0, basis, active, TR._band_operator(est, cam, basis, tex0.wavelengths_nm),
                            est.texel_var)
    H, W = t.capture.shape[:2]
    w = mi.TensorXf(np.random.default_rng(1).random((H, W, cam.num_bands)).astype(np.float32))

    def f(z_np):
        with dr.suspend_grad():
            t.set(coef.data(mi.Float(z_np)))
            return float(dr.sum(w * t.render(16, 77), axis=None).array[0])

    n = coef.N * coef.J                                                        # coordinates of the refined texels only
    z = mi.Float(np.zeros(n, np.float32))
    dr.enable_grad(z)
    t.set(coef.data(z))
    dr.backward(dr.sum(w * t.render(16, 77), axis=None))
    grad = np.array(dr.grad(z))
    texels = np.arange(coef.N)[::max(1, coef.N // 5)][:5]
    f0 = abs(f(np.zeros(n, np.float32)))
    h = 0.5
    for ti in texels:
        for j in (0, 1):
            e = np.zeros(n, np.float32)
            e[j * coef.N + ti] = h
            fd = (f(e) - f(-e)) / (2 * h)
            ad = grad[j * coef.N + ti]
            assert ad != 0.0
            assert abs(ad - fd) <= 0.02 * abs(fd) + 1e-4 * f0, (ti, j, ad, fd)
    # the texels not refined hold the classical values whatever z, and the tensor the renderer gets is the numpy
    # texture of the same z (float32 rounding)
    assert coef.N == int(active.sum())
    zr = (0.3 * np.random.default_rng(2).standard_normal(n)).astype(np.float32)
    with dr.suspend_grad():
        data = np.array(coef.data(mi.Float(zr))).reshape(tex0.values.shape)
    keep = ~active
    assert np.array_equal(data[keep], np.clip(tex0.values, 0, 1)[keep])
    assert np.max(np.abs(data[active] - np.clip(tex0.values, 0, 1)[active])) > 1e-3      # z moves them
    assert np.allclose(data, coef.values(zr), rtol=0, atol=1e-5)


def test_refine_texture_without_boundary_texels_keeps_the_classical_texture(two_sharp, monkeypatch):
    """A texture with no colour boundary (a smooth blend: the bench's gradient-v) has no texel to refine; the
    classical texture is kept, not accepted, with 0 refined texels (Dr.Jit had raised on the empty index)."""
    from reflectfit.pipeline import texture_refine as TR
    from reflectfit.sensors import default_camera

    cap, est, _ = two_sharp
    monkeypatch.setattr(TR, "boundary_texels", lambda x, v, seen: np.zeros(seen.shape, bool))
    res = TR.refine_texture(est, [cap], default_camera(), iterations=2)
    assert res.texture is est.params.reflectance and not res.accepted and res.refined_texels == 0


def test_refine_texture_needs_a_texture(tmp_path):
    """--refine-texture with --uniform, or with --materials: one line on stderr, exit 2, and nothing written."""
    scene = REPO / "scenes" / "painted_sphere.xml"
    out = tmp_path / "fit"
    r = run_cli("estimate", tmp_path / "cap.exr", "--scene", scene, "--out", out, "--uniform", "--refine-texture")
    assert r.returncode == 2
    assert_one_line_error(r, "--refine-texture applies to a textured estimate")
    r = run_cli("estimate", tmp_path / "cap.exr", "--scene", scene, "--out", out, "--textured", "--refine-texture",
                "--materials", "2")
    assert r.returncode == 2
    assert_one_line_error(r, "--refine-texture and --materials cannot be combined")
    assert not out.exists()


def test_refine_texture_refuses_a_uniform_estimate():
    """refine_texture on parameters without a texture: a one-line InputError."""
    from reflectfit.errors import InputError
    from reflectfit.pipeline.texture_refine import refine_texture

    class Uniform:
        params = type("P", (), {"textured": False})()
        scenes = []

    with pytest.raises(InputError, match="needs a textured estimate"):
        refine_texture(Uniform(), [], None)
