"""Illuminant recovery from six band values (reflectfit.pipeline.illuminant) on held-out test spectra.

Targets (default six-band camera, noise-free): spectral angle ≤ 2° (400–700 nm) for smooth sources; for line
spectra white point ΔE00 ≤ 1 and angle after σ = 20 nm Gaussian smoothing ≤ 3°.  Cases that do not yet meet
a target are marked xfail with the measured value (see benchmarks/RESULTS_spectral_priors.md) and are still
held to a looser regression bound.
"""

import numpy as np
import pytest

from reflectfit.errors import InputError
from reflectfit.pipeline import illuminant as il
from reflectfit.sensors.camera import default_camera
from reflectfit.spectra import GRID_NM, Spectrum


@pytest.fixture(scope="module")
def camera():
    return default_camera()


@pytest.fixture(scope="module")
def A(camera):
    return il.band_matrix(camera)


def _truth(name):
    import colour

    sd = colour.SDS_ILLUMINANTS[name]
    return np.interp(GRID_NM, sd.wavelengths, sd.values)


SMOOTH = ["A", "D50", "D65", "D75"]
LEDS_MET = ["LED-B1", "LED-B2", "LED-B4"]
LEDS_NOT_MET = {"LED-B3": 2.9, "LED-B5": 2.2}            # measured spectral angle, degrees
LINES_MET = ["FL1", "FL2", "FL3", "FL4", "FL5", "FL6", "FL10", "FL11", "FL12", "HP1", "HP3"]
LINES_NOT_MET = {"FL7": (1.33, 1.25), "FL8": (1.13, 0.63), "FL9": (3.65, 3.64),   # measured white ΔE00,
                 "HP2": (1.70, 1.04), "HP4": (1.03, 5.54), "HP5": (2.58, 3.30)}    # smoothed angle °


def test_held_out_spectra_are_not_candidates():
    cands = il.measured_candidates()
    assert not set(il.HELD_OUT_TEST_SPECTRA) & set(cands)
    for name in ("A", "D65", "FL2", "FL11", "LED-B3"):
        ref = _truth(name)
        assert min(il.spectral_angle_deg(v, ref) for v in cands.values()) >= il.NEAR_DUPLICATE_DEG
    assert "FL11" in il.measured_candidates(exclude=())


@pytest.mark.parametrize("name", SMOOTH)
def test_smooth_sources(name, camera, A):
    E = _truth(name)
    est = il.estimate_illuminant(A @ E, camera)
    assert il.spectral_angle_deg(est.spectrum.values, E) <= 2.0
    assert est.family in ("planck", "daylight")
    assert all(not str(c[0]).endswith(f" {name}") for c in est.candidates)


@pytest.mark.parametrize("name", LEDS_MET)
def test_phosphor_leds(name, camera, A):
    E = _truth(name)
    e = il.estimate_illuminant(A @ E, camera).spectrum.values
    assert il.spectral_angle_deg(e, E) <= 2.0


@pytest.mark.parametrize("name", sorted(LEDS_NOT_MET))
def test_phosphor_leds_not_yet_within_target(name, camera, A):
    E = _truth(name)
    e = il.estimate_illuminant(A @ E, camera).spectrum.values
    angle = il.spectral_angle_deg(e, E)
    assert angle <= LEDS_NOT_MET[name] + 0.5            # regression bound on the measured value
    assert il.smoothed_angle_deg(e, E) <= 2.0 and il.white_point_delta_e00(e, E) <= 1.5
    if angle > 2.0:
        pytest.xfail(f"{name}: spectral angle {angle:.2f}° > 2° target (six bands do not fix the blue line)")


@pytest.mark.parametrize("name", LINES_MET)
def test_line_spectra(name, camera, A):
    E = _truth(name)
    e = il.estimate_illuminant(A @ E, camera).spectrum.values
    assert il.white_point_delta_e00(e, E) <= 1.0
    assert il.smoothed_angle_deg(e, E) <= 3.0


@pytest.mark.parametrize("name", sorted(LINES_NOT_MET))
def test_line_spectra_not_yet_within_target(name, camera, A):
    E = _truth(name)
    e = il.estimate_illuminant(A @ E, camera).spectrum.values
    de, sm = il.white_point_delta_e00(e, E), il.smoothed_angle_deg(e, E)
    de0, sm0 = LINES_NOT_MET[name]
    assert de <= de0 + 0.5 and sm <= sm0 + 0.5          # regression bound on the measured values
    if de > 1.0 or sm > 3.0:
        pytest.xfail(f"{name}: white point ΔE00 {de:.2f}, smoothed angle {sm:.2f}° (targets 1, 3°)")


@pytest.mark.parametrize("name", SMOOTH)
def test_robust_to_two_percent_noise(name, camera, A):
    E = _truth(name)
    rng = np.random.default_rng(7)
    angles = []
    for _ in range(3):
        s = (A @ E) * (1 + 0.02 * rng.standard_normal(camera.num_bands))
        angles.append(il.spectral_angle_deg(il.estimate_illuminant(s, camera, noise=0.02).spectrum.values, E))
    assert np.median(angles) <= 2.5


def test_scale_matches_band_values(camera, A):
    s = A @ _truth("D65") * 123.0
    est = il.estimate_illuminant(s, camera)
    assert np.allclose(A @ est.spectrum.values, s, rtol=1e-3)
    assert est.residual < 1e-3
    est2 = il.estimate_illuminant(2 * s, camera)
    assert np.allclose(est2.spectrum.values, 2 * est.spectrum.values, rtol=1e-6)
    assert np.array_equal(est.spectrum.wavelengths_nm, GRID_NM)


def test_exclude_none_recovers_a_measured_spectrum(camera, A):
    E = _truth("FL11")
    est = il.estimate_illuminant(A @ E, camera, exclude=())
    assert il.white_point_delta_e00(est.spectrum.values, E) <= 0.5


def test_refinement_basis():
    e0 = Spectrum(GRID_NM, _truth("D65"))
    B = il.illuminant_refinement_basis(e0, degree=3)
    assert B.shape == (GRID_NM.size, 4)
    assert np.allclose(B[:, 0], e0.values)
    assert np.linalg.matrix_rank(B) == 4


@pytest.mark.parametrize("bad", [[np.nan] * 6, [0.0] * 6, [1.0] * 5, [[1.0] * 6], [1, 2, 3, -4, 5, 6]])
def test_bad_band_values(bad, camera):
    with pytest.raises(InputError) as info:
        il.estimate_illuminant(bad, camera)
    assert "\n" not in str(info.value)


def test_bad_exclude(camera, A):
    with pytest.raises(InputError):
        il.estimate_illuminant(A @ _truth("D65"), camera, exclude=("no such lamp",))
