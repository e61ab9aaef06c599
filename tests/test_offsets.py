"""Per-band offsets (a black level left in, ambient light) from the capture's dark pixels (pipeline/offsets.py)."""

import numpy as np
import pytest

from reflectfit.pipeline.estimate import estimate
from reflectfit.pipeline.offsets import estimate_offset
from reflectfit.pipeline.report import _offset_lines
from reflectfit.sensors import apply_sensor_noise, default_camera

from test_pipeline_estimate import capture, scene_file, truth_params

SMALL = {"width": 48, "height": 36}


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    camera = default_camera()
    truth = truth_params()
    scene = scene_file(tmp_path_factory.mktemp("offsets") / "s.xml", illum=truth.illuminant, size=SMALL)
    img = capture(scene, camera, truth)
    clean = estimate([img], [str(scene)], camera, refine_iterations=0, progress=False)
    return camera, scene, img, clean


def test_black_level_offset_is_found_and_subtracted(case):
    camera, scene, img, clean = case
    offset = 0.02 * float(img.max())            # the case: 2 % of the brightest value left in
    r = estimate([img + offset], [str(scene)], camera, refine_iterations=0, progress=False)
    off = r.params.extra["diagnostics"]["offsets"][0]
    assert off["subtracted"] and off["dark_pixels"] >= 100
    np.testing.assert_allclose(off["offset"], offset, rtol=1e-3)
    # after the subtraction the estimate is the offset-free one (same pixels, same values up to float rounding)
    assert abs(r.params.alpha / clean.params.alpha - 1) < 1e-3
    assert abs(r.params.gamma / clean.params.gamma - 1) < 1e-3
    assert any("not consistent with zero" in w for w in r.warnings)
    assert "subtracted" in _offset_lines(r, r.params.extra["diagnostics"])[0]


def test_no_offset_no_warning(case):
    _, _, _, clean = case
    off = clean.params.extra["diagnostics"]["offsets"][0]
    assert off is not None and not off["subtracted"]
    assert not any("dark pixels" in w for w in clean.warnings)


def test_sensor_noise_alone_is_consistent_with_zero(case, rng):
    """Read and shot noise (zero mean) on the dark pixels: no false alarm at 5 standard errors, in 20 draws."""
    camera, scene, img, _ = case
    dark = np.zeros(img.shape[:2], bool)
    dark[:, :8] = True                                # the sphere does not reach the left columns
    assert np.all(img[dark] == 0)
    alarms = 0
    for seed in range(20):
        noisy = apply_sensor_noise(img, saturation=1.2 * img.max(), full_well_e=5000, read_noise_e=4, seed=seed)
        est = estimate_offset(noisy, dark, ~dark)
        alarms += est.significant
    assert alarms == 0
    # ... while a 0.5 % offset under the same noise is found
    noisy = apply_sensor_noise(img, saturation=1.2 * img.max(), full_well_e=5000, read_noise_e=4, seed=99)
    assert estimate_offset(noisy + 0.005 * img.max(), dark, ~dark).significant


def test_clipped_dark_pixels_binned(rng):
    """A sensor that clips at zero leaves σ/√(2π) in the mean of a bin of dark pixels: the offset is read from the
    full-resolution pixels as a censored normal, so zero-mean noise gives no alarm and a true offset is found."""
    from reflectfit.pipeline.binning import bin_image

    h, w, k, sigma = 64, 96, 6, 0.01
    obj = np.zeros((h, w), bool)
    obj[:, 64:] = True
    dark = ~obj
    truth = np.where(obj[..., None], 0.5, 0.0) * np.ones(k)
    # (a black level subtracted 0.5 σ too deep is an offset as well, found from the unclipped upper part)
    for mu, alarm in ((0.0, False), (-0.5 * sigma, True), (1.0 * sigma, True), (0.3 * sigma, True)):
        noisy = np.clip(truth + mu * dark[..., None] + sigma * rng.standard_normal((h, w, k)), 0.0, None)
        # the bins' own mean carries the clipping bias, ≈ 0.4 σ at μ = 0: many standard errors from zero
        binned = bin_image(noisy, 2)[bin_image(dark[..., None].astype(float), 2)[..., 0] == 1]
        if mu == 0.0:
            assert abs(np.median(binned, axis=0).mean() / sigma - 1 / np.sqrt(2 * np.pi)) < 0.08
        est = estimate_offset(noisy, dark, obj)
        assert est.significant == alarm, (mu, est.offset, est.stderr)
        # μ within 5 standard errors (the stderr from the quantiles' asymptotic covariance) and within 0.1 σ
        assert np.all(np.abs(est.offset - mu) < 5 * est.stderr), (mu, est.offset, est.stderr)
        assert np.all(np.abs(est.offset - mu) < 0.1 * sigma)


def test_clipped_noise_no_alarm_when_binned(case):
    """Through estimate, fitted on 2×2 bins: a sensor clipping at zero with a high read noise (20 e⁻ of a 5000 e⁻
    well: the clipped bins' mean is ≈ 0.2 % of the object's signal, above the 0.1 % threshold) raises no offset."""
    camera, scene, img, _ = case
    noisy = apply_sensor_noise(img, saturation=1.2 * img.max(), full_well_e=5000, read_noise_e=20, seed=3)
    assert np.mean(noisy[img == 0] == 0) > 0.3                      # clipped at zero
    r = estimate([noisy], [str(scene)], camera, refine_iterations=0, progress=False, bin_factor=2)
    off = r.params.extra["diagnostics"]["offsets"][0]
    assert r.params.extra["diagnostics"]["bin_factor"] == [2]
    assert off is not None and not off["subtracted"], off
    assert not any("not consistent with zero" in w for w in r.warnings)


def test_textured_capture_offset_is_subtracted_before_the_texture(tmp_path):
    """A black level left in a painted object's capture, whether the evidence decides it is textured or
    ``--textured`` says so: the texture pipeline finds the offset in the dark pixels as the uniform one does,
    subtracts it before fitting, warns and records it, and the texture is the offset-free capture's (up to the
    offset's estimation error, ≈ 2e-5 of the brightest value)."""
    from test_pipeline_texture import _capture

    from reflectfit.forward import load_scene
    from reflectfit.pipeline.uniform_or_textured import estimate_object

    cap, scene, truth, info = _capture(tmp_path, "two", ["red", "blue sky"])
    camera = default_camera()
    offset = 0.02 * float(cap.max())
    runs = [estimate_object([c], [load_scene(str(scene), camera)], camera, saturation=info["saturation"] + offset,
                            refine_texture=False, sharp_edges=False, progress=False, kind=kind)
            for c, kind in ((cap, "auto"), (cap + offset, "auto"), (cap + offset, "textured"))]
    clean, shifted, forced = runs
    assert forced.params.textured and forced.params.gamma == shifted.params.gamma
    assert forced.params.extra["diagnostics"]["offsets"][0]["subtracted"]
    assert clean.params.textured and shifted.params.textured
    off = shifted.params.extra["diagnostics"]["offsets"][0]
    assert off["subtracted"]
    # the dark pixels carry read noise (clipped at zero): the offset within 5 of its standard errors
    assert np.all(np.abs(np.asarray(off["offset"]) - offset) < 5 * np.asarray(off["stderr"]) + 1e-9), off
    assert any("not consistent with zero" in w for w in shifted.warnings)
    assert not clean.params.extra["diagnostics"]["offsets"][0]["subtracted"]
    assert abs(shifted.params.gamma / clean.params.gamma - 1) < 1e-4
    a, b = clean.params.reflectance.values, shifted.params.reflectance.values
    ok = np.isfinite(a) & np.isfinite(b)
    assert np.max(np.abs(a[ok] - b[ok])) < 1e-3 * np.max(np.abs(a[ok]))
