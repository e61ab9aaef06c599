"""The interface band values y under a smooth colour blend (step 6c, reflectfit.pipeline.texture_blend).

The noise-free check of benchmarks/RESULTS_textures.md ("Illuminant of smooth blends"): on the painted sphere
(scenes/painted_sphere.xml at 96×72, its pixel geometry ray cast with 3×3 sub-samples) a capture made exactly of
the model, M = A x_true + B(γ_true) y_true, x_true the blend of the dev case four-smooth (or a sharp two-colour
boundary) averaged over each pixel's sub-samples.
"""

import numpy as np
import pytest

from cli_helpers import REPO

SCENE = REPO / "scenes" / "painted_sphere.xml"
FOUR = ["orange", "purplish blue", "foliage", "yellow"]


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    from reflectfit.forward import load_scene
    from reflectfit.pipeline.geometric import ModelWeights
    from reflectfit.pipeline.geometry import pixel_geometry
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import GRID_NM, named_illuminant
    from reflectfit.spectral.common import band_matrix

    d = tmp_path_factory.mktemp("blend")
    text = SCENE.read_text().replace('name="width" value="256"', 'name="width" value="96"') \
        .replace('name="height" value="192"', 'name="height" value="72"')
    (d / "s.xml").write_text(text)
    cam = default_camera()
    g = pixel_geometry(load_scene(d / "s.xml", cam), subsamples=3)
    A = ModelWeights(g, np.arange(g.num_pixels)).body()
    rows = np.flatnonzero(A > 0.02 * A.max())
    W = ModelWeights(g, rows)
    E = named_illuminant("D65")(GRID_NM)
    E = E / np.interp(560.0, GRID_NM, E) * 60.0                 # painted.textured_params' truth
    y_true = 3.0 * band_matrix(cam) @ E                          # β = 3
    return dict(g=g, rows=rows, A=W.body(), B=W.interface(0.12, 1.5), cam=cam, E=E, y_true=y_true,
                G=0.35 * band_matrix(cam) * E[None, :])          # α = 0.35


def _capture(s, pattern, colours, softness):
    from reflectfit import painted
    from reflectfit.spectra import GRID_NM

    fn = painted.truth_function(pattern, colours, softness=softness)
    uv = s["g"].uv[s["rows"]]
    S = np.mean([fn(uv[:, j, 0], uv[:, j, 1], GRID_NM) for j in range(uv.shape[1])], axis=0)
    return s["A"][:, None] * (S @ s["G"].T) + s["B"][:, None] * s["y_true"][None, :]


def _angle_deg(y, s):
    from reflectfit.spectra import GRID_NM
    from reflectfit.spectral.illuminant import estimate_illuminant

    vis = (GRID_NM >= 400) & (GRID_NM <= 700)
    a, b = estimate_illuminant(np.maximum(y, 0.0), s["cam"]).spectrum(GRID_NM)[vis], s["E"][vis]
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def _blocks_y(s, M):
    """y of the segment fit's block model (8-pixel blocks, affine bodies) on the same values."""
    from reflectfit.pipeline import texture as T

    px = s["g"].pixels[s["rows"]].astype(float)
    seg = T._relabel(T._block_ids(s["g"], s["rows"]))
    n = np.bincount(seg)
    centre = np.stack([np.bincount(seg, px[:, i]) / n for i in range(2)], axis=1)
    return T._segment_solve(s["A"], s["B"], M, seg, np.ones(seg.size), (px - centre[seg]) / T.BLOCK_PX)[1]


def _variance(M):
    """The noise the issue's sensor would add (full well 8000 e⁻ at the brightest value, read noise 3 e⁻)."""
    gain = M.max() / 8000.0                                     # capture units per electron
    return gain * np.maximum(M, 0.0) + (3.0 * gain) ** 2


def _fit(s, M, y0):
    from reflectfit.pipeline.texture_blend import fit_blend_interface

    return fit_blend_interface(s["A"], s["B"], M, _variance(M), s["g"].pixels[s["rows"]].astype(float), y0)


def test_noise_free_four_colour_blend_gives_y(sphere):
    """four-smooth's blend under the highlight, noise-free: the harmonic blend gives y within 1.5 % per band and E
    within 0.8° (measured 2026-12-17: see RESULTS_textures.md), where the block model is off by more than 2 %
    in some band; the fit finds several colours and explains the window to within BLEND_MAX_CHI2 of the issue's
    sensor noise."""
    M = _capture(sphere, "four", FOUR, 0.05)
    f = _fit(sphere, M, 0.9 * sphere["y_true"])            # the colours' pixels picked with a wrong y
    err = f.y / sphere["y_true"] - 1
    blocks = _blocks_y(sphere, M) / sphere["y_true"] - 1
    assert np.max(np.abs(err)) <= 0.015, err
    assert _angle_deg(f.y, sphere) <= 0.8
    assert np.max(np.abs(blocks)) > 0.02, blocks
    assert f.usable() and f.colours >= 2


def test_sharp_boundary_is_not_taken_for_a_blend(sphere):
    """A sharp two-colour boundary through the highlight is not harmonic: the fit's χ² per value is far above
    BLEND_MAX_CHI2 in units of the noise the issue's sensor would add, so the pipeline keeps its y."""
    from reflectfit.pipeline.texture_blend import BLEND_MAX_CHI2

    f = _fit(sphere, _capture(sphere, "two", ["red", "blue sky"], 0.0), sphere["y_true"])
    assert not f.usable() and f.chi2 > 2 * BLEND_MAX_CHI2


def test_uniform_body_is_one_colour(sphere):
    """One colour under the highlight: BIC chooses one colour, and the fit is not used (the texels' denoised
    region colour already predicts the body)."""
    M = _capture(sphere, "two", ["red", "red"], 0.0)
    f = _fit(sphere, M, sphere["y_true"])
    assert f.colours == 1 and not f.usable()
    assert np.allclose(f.y, sphere["y_true"], rtol=1e-6)


def test_no_interface_and_two_lobes_are_reported():
    """No interface signal, or a highlight in two places (two lights): no fit, and the reason says why."""
    from reflectfit.pipeline.texture_blend import fit_blend_interface

    yy, xx = np.mgrid[0:40, 0:80].reshape(2, -1).astype(float)
    M = np.full((yy.size, 3), 0.2)
    f = fit_blend_interface(np.ones(yy.size), np.zeros(yy.size), M, np.ones_like(M), np.stack([yy, xx], 1),
                            np.ones(3))
    assert not f.usable() and f.reason == "no interface signal" and np.all(np.isnan(f.y))
    two = np.exp(-((xx - 15) ** 2 + (yy - 20) ** 2) / 8) + np.exp(-((xx - 65) ** 2 + (yy - 20) ** 2) / 8)
    f = fit_blend_interface(np.ones(yy.size), two, M + two[:, None], np.ones_like(M), np.stack([yy, xx], 1),
                            np.ones(3))
    assert not f.usable() and f.reason == "no highlight in one window" and f.lobe_share < 0.9


def test_y_stderr_matches_the_scatter_over_noise_draws():
    """The blend fit's y standard error (least-squares covariance) agrees with the scatter of y over 40 noise draws
    of a two-colour ramp under a Gaussian lobe (within 35 %: the scatter of 40 draws has a relative sd of ≈ 11 %),
    the fit is unbiased there (mean within 4 standard errors of the mean), and a forced number of colours is used
    and every count tried is reported."""
    from reflectfit.pipeline.texture_blend import fit_blend_interface

    yy, xx = np.mgrid[0:40, 0:40].reshape(2, -1).astype(float)
    lobe = np.exp(-((xx - 20) ** 2 + (yy - 20) ** 2) / (2 * 3.0 ** 2))
    t = np.clip((xx - 10) / 20, 0, 1)[:, None]
    body = (1 - t) * [0.2, 0.5, 0.1] + t * [0.6, 0.1, 0.3]
    y_true = np.array([1.0, 0.9, 0.8])
    M0 = body + lobe[:, None] * y_true
    sigma = 0.01
    rng = np.random.default_rng(7)
    ys, ses = [], []
    for _ in range(40):
        M = M0 + sigma * rng.standard_normal(M0.shape)
        f = fit_blend_interface(np.ones(1600), lobe, M, np.full(M.shape, sigma ** 2), np.stack([yy, xx], 1), y_true)
        assert f.colours == 2 and f.y_stderr.shape == (3,)
        ys.append(f.y)
        ses.append(f.y_stderr)
    ys, se = np.array(ys), np.mean(ses, axis=0)
    ratio = ys.std(axis=0, ddof=1) / se
    assert np.all((ratio > 0.65) & (ratio < 1.35)), ratio
    assert np.all(np.abs(ys.mean(axis=0) - y_true) < 4 * se / np.sqrt(len(ys))), (ys.mean(axis=0), se)
    forced = fit_blend_interface(np.ones(1600), lobe, M, np.full(M.shape, sigma ** 2), np.stack([yy, xx], 1),
                                 y_true, colours=3)
    assert forced.colours == 3
    assert [t_["colours"] for t_ in forced.trials] == [1, 2, 3]
    assert forced.summary()["y_stderr"] is not None


def test_gamma_perpendicular_is_not_biased_by_a_body_varying_on_the_lobe_scale():
    """A soft disc of a second body colour concentric with the lobe, twice the lobe's scale (the disc-smooth case
    that biases the block fit's affine bodies): in the band directions neither body colour takes only the lobe is
    left, and γ comes back within 0.5 % from a start 15 % off, noise 0.1 % of the signal; with one colour allowed
    (the disc's colour outside the body's span) the body leaks into that fit and γ does not. (The disc's colour
    must show round the highlight, where the colours are taken: a disc wholly under the lobe, here of the lobe's
    own scale, leaves its colour out of the span and γ 6 % off.)"""
    from reflectfit.pipeline.texture_blend import gamma_perpendicular

    yy, xx = np.mgrid[0:80, 0:80].reshape(2, -1).astype(float)
    r = np.hypot(xx - 40, yy - 40)
    theta = 0.01 * r                                    # the facet angle of each pixel (rad)

    def B_of(g):
        return np.exp(-(theta / g) ** 2)

    gamma_true = 0.1
    w = np.exp(-0.5 * (r / 16.0) ** 2)                 # a body blob (the lobe's B has σ ≈ 7 px)
    c1, c2 = np.array([0.2, 0.5, 0.1, 0.3, 0.4]), np.array([0.6, 0.1, 0.3, 0.2, 0.1])
    A = 0.8 + 0.2 * np.cos(xx / 30.0)
    y_true = np.array([1.0, 0.9, 0.8, 0.85, 0.95])
    M0 = A[:, None] * ((1 - w)[:, None] * c1 + w[:, None] * c2) + B_of(gamma_true)[:, None] * y_true
    sigma = 1e-3 * M0.mean()
    M = M0 + np.random.default_rng(1).normal(0.0, sigma, M0.shape)
    V = np.full(M.shape, sigma ** 2)
    f = gamma_perpendicular(A, M, V, np.stack([yy, xx], 1), y_true, B_of, 1.15 * gamma_true)
    assert f["colours"] == 2 and abs(f["gamma"] / gamma_true - 1) <= 0.005, f
    assert 0 < f["rel_se"] < 0.005 and f["perpendicular_share"] > 0.1
    g1 = gamma_perpendicular(A, M, V, np.stack([yy, xx], 1), y_true, B_of, 1.15 * gamma_true, max_chi2=1e9)
    assert g1["colours"] == 1 and abs(g1["gamma"] / gamma_true - 1) > 0.02, g1
