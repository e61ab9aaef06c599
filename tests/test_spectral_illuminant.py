"""Illuminant recovery from six band values (reflectfit.spectral.illuminant) on held-out test spectra.

Targets (default six-band camera, noise-free): spectral angle ≤ 2° (400–700 nm) for smooth sources; for line
spectra white point ΔE00 ≤ 1 and angle after σ = 20 nm Gaussian smoothing ≤ 3°.  Cases that do not yet meet
a target are marked xfail with the measured value and are still held to a looser regression bound (the
measured value + 0.5).

Which cases meet the targets changed with issue 7 (the evidence-based comparison of candidates with a
Gaussian-process candidate and smooth corrections, settings chosen by cross-validation on held-in lamps only,
replaced the complexity score, the name-based LED rule and the LED settings that had been picked while
looking at these test LEDs).  Before → now: LED-B1 1.50° → 2.90°, LED-B2 1.62° → 2.90°, LED-B3 2.87° → 3.39°,
LED-B4 1.46° → 1.37°, LED-B5 2.16° → 1.59°; line spectra meeting both targets 11 → 8 of 17 (FL1, FL2, FL3, FL5
newly not met, HP2 newly met; HP4's white point 1.03 → 0.46).  The estimator is now judged on lamps in no
library (tests/test_spectral_generalisation.py, benchmarks/RESULTS_generalisation.md); these per-spectrum
bounds are regression records of the measured values.
"""

import numpy as np
import pytest

from reflectfit.errors import InputError
from reflectfit.spectral import common as sc
from reflectfit.spectral import illuminant as il
from reflectfit.sensors.camera import default_camera
from reflectfit.spectra import GRID_NM, Spectrum


@pytest.fixture(scope="module")
def camera():
    return default_camera()


@pytest.fixture(scope="module")
def A(camera):
    return sc.band_matrix(camera)


def _truth(name):
    import colour

    sd = colour.SDS_ILLUMINANTS[name]
    return np.interp(GRID_NM, sd.wavelengths, sd.values)


SMOOTH = ["A", "D50", "D65", "D75"]
LEDS_MET = ["LED-B5"]
LEDS_NOT_MET = {"LED-B1": 2.93, "LED-B2": 2.91, "LED-B3": 3.27, "LED-B4": 2.15}   # measured spectral angle, degrees
LINES_MET = ["FL4", "FL5", "FL6", "FL10", "FL11", "FL12", "HP1", "HP2", "HP3"]
LINES_NOT_MET = {"FL1": (1.23, 0.65), "FL2": (1.12, 0.83), "FL3": (3.17, 4.34),     # measured white ΔE00,
                 "FL7": (3.40, 3.25), "FL8": (2.03, 3.51),                          # smoothed angle °
                 "FL9": (1.43, 4.31), "HP4": (0.49, 5.36), "HP5": (1.00, 3.16)}
# HP4's white point was 0.46 before the correction's amplitude got its hyperprior (settings.CORRECTION_SCALES,
# chosen on held-in lamps), 0.96 with it on the Planckian and daylight candidates; with the measured and mixture
# candidates given it too (the held-in scales stage's choice) these values moved (white, smoothed angle, before →
# now): FL1 (1.09, 0.92) → (1.23, 0.65), FL2 (1.43, 1.79) → (1.12, 0.83), FL3 (3.09, 4.26) → (3.17, 4.34), FL5
# (1.11, 1.02) → (0.19, 0.22) (now met), FL7 (3.71, 3.54) → (3.40, 3.25), FL8 (2.19, 4.07) → (2.03, 3.51), FL9
# (1.60, 4.57) → (1.43, 4.31), HP4 (0.96, 4.82) → (0.49, 5.36), HP5 (1.11, 3.16) → (1.00, 3.16); LED angles
# B1–B3 2.9 / 2.9 / 3.4 → 2.93 / 2.91 / 3.27°, B4 1.37° → 2.15° (no longer met: a measured TM-30 pc-LED with the
# small correction takes 0.48 of its posterior), B5 1.59° → 1.69°


@pytest.mark.parametrize("name", ("A", "D50", "D65", "D75"))
def test_cie_sources_are_recovered_by_their_family(name, camera, A):
    """A CIE daylight or illuminant A is its family's model exactly: with the correction's amplitude
    marginalised (settings.CORRECTION_SCALES) the estimate is that model (measured 0.009–0.070°, D75 the largest,
    and ≤ 0.017 ΔE00, default camera; ≤ 0.012° with the two-point hyperprior before the 0.5 factor was added; 0.5–0.64°
    for the daylights with one amplitude, when the broad correction left a Planckian 15–25 % of the posterior).
    Bound 0.1°: above the measured values (deterministic: noise-free band values), far below the old error."""
    E = _truth(name)
    e = il.estimate_illuminant(A @ E, camera, n_samples=0).spectrum.values
    assert sc.spectral_angle_deg(e, E) <= 0.1
    assert sc.white_point_delta_e00(e, E) <= 0.05


def test_held_out_spectra_are_not_candidates():
    cands = il.measured_candidates()
    assert not set(il.HELD_OUT_TEST_SPECTRA) & set(cands)
    for name in ("A", "D65", "FL2", "FL11", "LED-B3"):
        ref = _truth(name)
        assert min(sc.spectral_angle_deg(v, ref) for v in cands.values()) >= il.NEAR_DUPLICATE_DEG
    assert "FL11" in il.measured_candidates(exclude=())


@pytest.mark.parametrize("name", SMOOTH)
def test_smooth_sources(name, camera, A):
    E = _truth(name)
    est = il.estimate_illuminant(A @ E, camera)
    assert sc.spectral_angle_deg(est.spectrum.values, E) <= 2.0
    assert est.family in ("planck", "daylight")
    assert all(not str(c[0]).endswith(f" {name}") for c in est.candidates)


@pytest.mark.parametrize("name", LEDS_MET)
def test_phosphor_leds(name, camera, A):
    E = _truth(name)
    e = il.estimate_illuminant(A @ E, camera).spectrum.values
    assert sc.spectral_angle_deg(e, E) <= 2.0


@pytest.mark.parametrize("name", sorted(LEDS_NOT_MET))
def test_phosphor_leds_not_yet_within_target(name, camera, A):
    E = _truth(name)
    e = il.estimate_illuminant(A @ E, camera).spectrum.values
    angle = sc.spectral_angle_deg(e, E)
    assert angle <= LEDS_NOT_MET[name] + 0.5            # regression bound on the measured value
    assert sc.smoothed_angle_deg(e, E) <= 2.0 and sc.white_point_delta_e00(e, E) <= 1.5
    if angle > 2.0:
        pytest.xfail(f"{name}: spectral angle {angle:.2f}° > 2° target (six bands do not fix the blue line)")


@pytest.mark.parametrize("name", LINES_MET)
def test_line_spectra(name, camera, A):
    E = _truth(name)
    e = il.estimate_illuminant(A @ E, camera).spectrum.values
    assert sc.white_point_delta_e00(e, E) <= 1.0
    assert sc.smoothed_angle_deg(e, E) <= 3.0


@pytest.mark.parametrize("name", sorted(LINES_NOT_MET))
def test_line_spectra_not_yet_within_target(name, camera, A):
    E = _truth(name)
    e = il.estimate_illuminant(A @ E, camera).spectrum.values
    de, sm = sc.white_point_delta_e00(e, E), sc.smoothed_angle_deg(e, E)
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
        angles.append(sc.spectral_angle_deg(il.estimate_illuminant(s, camera, noise=0.02).spectrum.values, E))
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
    assert sc.white_point_delta_e00(est.spectrum.values, E) <= 0.5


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


def test_a_planckian_is_not_pulled_by_a_family_pinned_at_its_range():
    """CIE A (2856 K, held out of the candidates) through the default camera, noise-free: the daylight family can
    reach it only at its 4000 K bound with a large correction. Before the backward difference at the end of a
    shape's range and the Laplace bound correction it kept 16 % of the posterior and the estimate was 0.556° off;
    now 0.196° (deterministic: noise-free band values, no sampling). Bound 0.35°, between the two."""
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import GRID_NM, named_illuminant
    from reflectfit.spectral import common as sc
    from reflectfit.spectral.illuminant import estimate_illuminant

    cam = default_camera()
    E = named_illuminant("A")(GRID_NM)
    est = estimate_illuminant(sc.band_matrix(cam) @ E, cam, n_samples=0)
    assert sc.spectral_angle_deg(est.spectrum.values, E) < 0.35
    daylight = sum(p for label, p in est.posterior if label == "daylight")
    assert daylight < 0.08, est.posterior[:4]


def test_smooth_length_hyperprior_gives_one_candidate_per_length(camera, A, monkeypatch):
    """settings.SMOOTH_LENGTH_SCALES (tried by ``--stage smooth-lengths``, kept at (1,)): one smooth candidate per
    length, each with prior 1/n, so the family's prior mass is the same; with (1,) one candidate at
    SMOOTH_LENGTH_NM with prior 1, the estimator as before."""
    from reflectfit.spectral.illuminant import settings, smooth

    s = A @ _truth("D65")
    (one,) = smooth.candidates(A, s, None)
    assert one.log_prior == 0.0 and one.describe(None)["length_nm"] == settings.SMOOTH_LENGTH_NM
    monkeypatch.setattr(settings, "SMOOTH_LENGTH_SCALES", (0.5, 1.0))
    two = smooth.candidates(A, s, None)
    assert [c.describe(None)["length_nm"] for c in two] == [0.5 * settings.SMOOTH_LENGTH_NM,
                                                            settings.SMOOTH_LENGTH_NM]
    assert np.allclose(np.logaddexp.reduce([c.log_prior for c in two]), 0.0)
    assert two[0].correction.shape != two[1].correction.shape or not np.allclose(two[0].correction,
                                                                                 two[1].correction)
