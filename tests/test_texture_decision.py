"""Uniform or textured from the uniform fit's residual (reflectfit.pipeline.texture_decision, estimate's default).

Synthetic fits (no rendering): a 64×64 disc of pixels with a Lambertian body weight A_p and a small highlight,
band values m = A x_p (1 + ε) + B y. The noise cases are the ones that made the texture pipeline's cluster rule
call uniform objects textured (per-band noise proportional to the signal, 2–14 % per pixel, as a 32-spp render
has); the end-to-end cases (accuracy-table captures, full-resolution noisy spheres, misplaced lights, painted
spheres) are in benchmarks/bench_texture_decision.py.
"""

from types import SimpleNamespace

import numpy as np
import pytest

from reflectfit.pipeline import texture_decision as TD

N = 64
X = np.array([0.2, 0.3, 0.5, 0.6, 0.55, 0.4])      # body band values of the dominant colour
Y = np.full(6, 0.8)                                 # interface band values


LIGHT = np.array([3.0, 2.5, 5.0])


def _shading(pos, nrm, light):
    """(A, light_dir, light_distance, visible) of a point light at ``light``: A = max(cosθ_i, 0) / d²."""
    v = light[None, :] - pos
    d = np.linalg.norm(v, axis=1)
    ldir = v / d[:, None]
    cos = np.sum(nrm * ldir, axis=1)
    return np.maximum(cos, 0.0) / d ** 2, ldir, d, cos > 0


def _fit(colour_of, *, rel_noise=(0.02,) * 6, seed=0, level=None, log_noise=False, broad=False, interface=None,
         light_error=None):
    """values, fit, geometry, rows, shapes for the disc; ``colour_of(i, j)`` gives a pixel's body colour. The
    geometry is a unit sphere seen along −z with a point light at :data:`LIGHT`; the body weight A is a smooth
    made-up shading lit everywhere, except with ``light_error``: then A is the light's own (max(cosθ_i, 0) / d²)
    and the truth's light is moved by ``light_error`` (the fit's A keeps :data:`LIGHT`: a light stated off its
    place)."""
    rng = np.random.default_rng(seed)
    ii, jj = np.mgrid[0:N, 0:N]
    r2 = ((ii - N / 2 + 0.5) ** 2 + (jj - N / 2 + 0.5) ** 2) / (N / 2) ** 2
    inside = r2 < 1.0
    pix = np.stack([ii[inside], jj[inside]], axis=1)
    nz = np.sqrt(1.0 - r2[inside])
    nrm = np.stack([(jj[inside] - N / 2 + 0.5) / (N / 2), -(ii[inside] - N / 2 + 0.5) / (N / 2), nz], axis=1)
    A, ldir, dist, vis = _shading(nrm, nrm, LIGHT)
    scale = 1.0 / A.max()
    A = A * scale
    if light_error is None:
        A = A_true = np.clip(0.3 + 0.7 * nz * (0.6 + 0.4 * (jj[inside] / N)), 0, None)
    else:
        A_true = _shading(nrm, nrm, LIGHT + np.asarray(light_error))[0] * scale
    B = 2.0 * np.exp(-((ii[inside] - 20) ** 2 + (jj[inside] - 40) ** 2) / 8.0)
    if broad:                                       # a flat object's lobe: 20–50 % of the body everywhere
        B = A * X.sum() / Y.sum() * (0.2 + 0.3 * np.exp(-r2[inside]))
    if interface is not None:                       # the fitted interface, over this share of the body
        B = A * X.sum() / Y.sum() * interface * (1.0 + 0.5 * np.exp(-r2[inside]))
    xs = np.array([colour_of(i, j) for i, j in pix])
    truth = A_true[:, None] * xs + B[:, None] * Y[None, :]
    if level is not None:
        truth = truth * level(pix[:, 0], pix[:, 1])[:, None]
    eps = rng.normal(size=truth.shape) * np.asarray(rel_noise)[None, :]
    values = truth * (np.exp(eps) if log_noise else 1.0 + eps)
    fit = SimpleNamespace(x=X, y=Y, body=[A], interface=[B])
    geometry = [SimpleNamespace(pixels=pix, normal=nrm[:, None, :], light_dir=ldir[:, None, None, :],
                                light_distance=dist[:, None, None], visible=vis[:, None, None])]
    return [values], fit, geometry, [np.arange(len(pix))], [(N, N, 6)]


def test_uniform_object_with_strong_per_band_noise_is_uniform():
    """Per-band noise 9 / 2 / 1 / 3 / 7 / 14 % per pixel (a 32-spp 640×480 render's Monte Carlo noise, measured on
    bench_scaling's sphere): no window differs, and the measured pixel noise follows the bands' (within 15 %: a
    MAD over ~6000 pixel pairs)."""
    noise = (0.09, 0.018, 0.01, 0.026, 0.068, 0.143)
    ev = TD.texture_evidence(*_fit(lambda i, j: X, rel_noise=noise))
    assert not ev.textured and ev.share == 0.0, ev
    assert ev.windows > 1000
    assert np.allclose(ev.noise, noise, rtol=0.15), ev.noise


def test_two_colours_are_textured():
    """Left half another colour, 8 % apart in chromaticity (about 2–3 ΔE00): textured, about half the windows."""
    other = X * np.array([1.1, 1.05, 1.0, 0.95, 0.92, 0.9])
    ev = TD.texture_evidence(*_fit(lambda i, j: other if j < N // 2 else X))
    assert ev.textured and 0.3 < ev.share < 0.7, ev


def test_a_light_stated_off_its_place_is_not_a_texture():
    """The light stated 10 % and 20 % of its distance off its true place: the shading's level error (up to 0.5 in
    log at 20 % on this disc) is what moving the light explains, projected out before the level threshold
    (×1.22), so uniform; without the projection the 20 % light would be called textured."""
    d = np.linalg.norm(LIGHT)
    for frac in (0.1, 0.2):
        direction = np.array([0.6, -0.6, 0.53]) / np.linalg.norm([0.6, -0.6, 0.53])
        data = _fit(lambda i, j: X, light_error=frac * d * direction)
        ev = TD.texture_evidence(*data)
        assert not ev.textured and ev.share == 0.0 and ev.level_p97 < 0.05, (frac, ev)
    saved = TD.PROJECT_LIGHT
    try:
        TD.PROJECT_LIGHT = False
        assert TD.texture_evidence(*data).textured
    finally:
        TD.PROJECT_LIGHT = saved


def test_a_level_only_mottle_is_textured():
    """Two greys ×1.45 apart in a mottle (a level-only pattern: the soft dark-grey mottle of
    benchmarks/probe_texture_geometry.py case 19 was called uniform under the former ×1.5 threshold): textured
    at ×1.22, uniform at the former threshold."""
    def colour(i, j):
        w = 0.5 * (1.0 + np.tanh(3.0 * np.sin(i / 7.0) * np.cos(j / 9.0)))
        return X * (1.0 + 0.45 * w)

    data = _fit(colour)
    ev = TD.texture_evidence(*data)
    assert ev.textured and ev.share > 0.1, ev
    saved = TD.LEVEL_LOG_DIFF
    try:
        TD.LEVEL_LOG_DIFF = 0.4
        assert not TD.texture_evidence(*data).textured
    finally:
        TD.LEVEL_LOG_DIFF = saved


def test_grey_print_on_a_paint_is_textured():
    """A black-ish print (×0.2 in level, same chromaticity) on a quarter of the surface: textured by level."""
    ev = TD.texture_evidence(*_fit(lambda i, j: 0.2 * X if i < N // 2 and j < N // 2 else X))
    assert ev.textured and ev.share > 0.1, ev


def test_a_tiny_patch_is_not_a_texture():
    """A 6×6-pixel patch of another colour (< 3 % of the windows): uniform, and its share is reported."""
    other = X * np.array([1.3, 1.0, 0.8, 1.0, 1.0, 1.2])
    ev = TD.texture_evidence(*_fit(lambda i, j: other if 30 <= i < 36 and 30 <= j < 36 else X))
    assert not ev.textured and 0.0 < ev.share < TD.MIN_SHARE, ev


def test_a_difference_within_the_noise_is_not_significant():
    """Halves 25 % apart in band 1 only (chromatic deviation 0.083), with log-normal pixel noise of 0.6 in every
    band: the windows' means (25 pixels: 0.12 noise) do not tell them apart at the 0.999 level, so uniform on three
    noise draws (shares measured 0.001–0.012, below 0.03); with 0.2 or 0.02 noise the same halves are textured
    (shares 0.41–0.51)."""
    other = X * np.array([1.25, 1.0, 1.0, 1.0, 1.0, 1.0])
    for seed in range(3):
        ev = TD.texture_evidence(*_fit(lambda i, j: other if j < N // 2 else X, rel_noise=(0.6,) * 6,
                                       log_noise=True, seed=seed))
        assert not ev.textured, ev
    for noise in (0.2, 0.02):
        ev = TD.texture_evidence(*_fit(lambda i, j: other if j < N // 2 else X, rel_noise=(noise,) * 6,
                                       log_noise=True))
        assert ev.textured and ev.share > 0.3, ev


@pytest.mark.parametrize("painted", [False, True])
def test_a_highlight_over_the_whole_object_is_tested_where_the_body_dominates(painted):
    """The fitted interface is 20–50 % of the body on every pixel (a flat tile under a light near the camera), so
    no pixel passes the 5 % bound: the test is made again up to an interface equal to the body, and tells two
    colours 14 % apart in chromaticity from one (before, no window was tested and the object was called uniform;
    the interface dilutes the difference, here to 9–12 %: the 8 % of the last test becomes 5–6 %, at the
    threshold)."""
    other = X * np.array([1.2, 1.1, 1.0, 0.9, 0.85, 0.8])
    ev = TD.texture_evidence(*_fit(lambda i, j: other if painted and j < N // 2 else X, broad=True))
    assert ev.interface_share_max == TD.FALLBACK_INTERFACE_SHARE and ev.windows > 1000, ev
    assert ev.textured == painted and (0.3 < ev.share < 0.7 if painted else ev.share == 0.0), ev


@pytest.mark.parametrize("painted", [False, True])
def test_an_interface_over_the_body_everywhere_compares_the_image_regions(painted):
    """The fitted interface is 1.5–2.25× the body on every pixel (a uniform fit that took a painted panel's colour
    variation for a broad highlight: seen on an obliquely lit panel, γ +338 %): not even the fallback leaves a
    window, so the regions the image falls into (grown on log(m/A), the uniform fit's interface unused) are
    compared. Two halves 40 % apart in chromaticity (diluted by the interface to ~15 %) are two regions that
    differ; one colour is one region."""
    other = X * np.array([1.6, 1.3, 1.0, 0.8, 0.7, 0.6])
    values, fit, geometry, rows, shapes = _fit(lambda i, j: other if painted and j < N // 2 else X, interface=1.5)
    ev = TD.texture_evidence(values, fit, geometry, rows, shapes)
    assert ev.basis == "regions" and ev.windows >= (2 if painted else 1), ev
    assert ev.textured == painted and (0.3 < ev.share < 0.7 if painted else ev.share == 0.0), ev


def test_too_few_pixels_say_uniform_with_no_windows():
    values, fit, geometry, rows, shapes = _fit(lambda i, j: X)
    keep = np.arange(5)
    fit.body, fit.interface = [fit.body[0][keep]], [fit.interface[0][keep]]
    ev = TD.texture_evidence([values[0][keep]], fit, geometry, [keep], shapes)
    assert not ev.textured and ev.windows == 0
    assert set(ev.to_json()) >= {"textured", "share_differing", "windows", "rule"}


@pytest.mark.slow
def test_estimate_records_the_evidence_and_raises_on_a_painted_sphere(tmp_path):
    """estimate(texture_check=True): a painted capture raises TexturedObject before the refinement; a uniform
    capture of the same scene records share 0 in its diagnostics."""
    from test_pipeline_texture import _capture

    from reflectfit.pipeline.estimate import TexturedObject, estimate
    from reflectfit.sensors import default_camera

    cap, scene, truth, info = _capture(tmp_path, "two", ["red", "blue sky"])
    with pytest.raises(TexturedObject) as found:
        estimate([cap], [scene], default_camera(), saturation=info["saturation"], progress=False,
                 texture_check=True, refine_iterations=0)
    assert found.value.evidence.share > 0.3
    cap, scene, truth, info = _capture(tmp_path, "two", ["red", "red"])
    r = estimate([cap], [scene], default_camera(), saturation=info["saturation"], progress=False,
                 texture_check=True, refine_iterations=0)
    ev = r.classical.extra["diagnostics"]["texture_evidence"]
    assert not ev["textured"] and ev["share_differing"] == 0.0, ev
