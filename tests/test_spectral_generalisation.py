"""Generalisation of the spectral estimators (issue 7): every candidate family honours the band values, the
posterior intervals are present and calibrated, and the benchmark's key numbers hold on a small subset.

Subsets and bounds (noise-free band values, default camera unless stated):

* data consistency: band values of a spectrum from (or near) each family, 1 % noise; the estimate restricted
  to that family must reproduce them with Σχ² within the 99 % quantile of χ²₆ (16.8), the same criterion
  :attr:`IlluminantEstimate.explained` uses;
* calibration: on 16 synthetic smooth lamps and 8 synthetic LEDs (benchmark generator, a seed of its own),
  the truth lies within two half-widths of the 68 % interval at ≥ 80 % of 400–700 nm in at least 70 % of the
  lamps (the benchmark's full-set figure is in benchmarks/RESULTS_generalisation.md), with a median relative
  half-width ≤ 0.3 (not uselessly wide);
* the same on held-in measured lamps, each left out with its neighbours within 3° (every 20th by name): at
  least 60 % of them covered with the calibrated draws, 20 points more than with the plain posterior's;
* reflectance calibration: on 12 held-in TM-30 samples (prior without TM-30) and 12 synthetic reflectances of
  the training seed 1000, under a 3000 K Planckian and daylight 5500 K estimated with their draws, the truth lies
  within two half-widths at ≥ 80 % of 400–700 nm in at least 70 % of the cases (the held-in sets of
  tools/fit_reflectance_settings.py --stage interval give 84–86 %; 70 % is two binomial standard errors,
  √(0.85·0.15/24) ≈ 0.07, below that), at least 10 points more than the uncalibrated draws (which give about
  50 % on such spectra), with a median relative half-width ≤ 0.1 (about twice the held-in median: not uselessly
  wide); the estimate itself is identical with the calibration switched off; the body-colour spread report.md
  states is not overconfident: the actual ΔE00 D65 lies within the draws' 90th percentile for at least 80 % of
  the cases (nominal 90 %; 80 % is under two binomial standard errors, √(0.9·0.1/24) ≈ 0.06, below it — these 24
  give 100 %, the benchmark 98 %; draws that drop E's uncertainty and the calibration give 75 % here) and that
  percentile's median is ≤ 2.5 ΔE00 (not uselessly wide: about twice the 1.23 of these cases; 1.7 with one pooled
  calibration of E's draws; the benchmark's rows 1.1–2.1 noise-free);
* the draws' calibration by the best candidate's family: CIE D65 and A (daylight and Planckian best) take their
  group's narrower draws, the estimate unchanged, E still covered, the colour spread's 90th percentile ≤ 1.5 ΔE00
  and holding ≥ 80 % of ColorChecker patches;
* regression of benchmark numbers (synthetic smooth lamps, 16, seed 3): median angle ≤ 0.5°, 90th percentile
  white ΔE00 ≤ 0.5, and at most one lamp worse than the minimum-curvature baseline's white point by > 0.3;
  on three camera designs nobody tuned on (12 smooth lamps each), median angle ≤ 1° and white 90th ≤ 1 (twice
  the targets, for the scatter of 12 lamps).
"""

import os
import sys

import numpy as np
import pytest

from reflectfit.sensors import default_camera, load_camera
from reflectfit.spectra import GRID_NM, Spectrum, named_illuminant
from reflectfit.spectral import common as sc
from reflectfit.spectral.illuminant import ILLUMINANT_METHODS, estimate_illuminant, fixed_illuminant
from reflectfit.spectral.illuminant.daylight import daylight_spectrum
from reflectfit.spectral.illuminant.planck import planck_spectrum
from reflectfit.spectral.illuminant.smooth import minimum_curvature
from reflectfit.spectral.reflectance import (estimate_reflectance, held_out_test_reflectances,
                                             load_reflectance_basis)

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))
import synthetic_spectra  # noqa: E402
from synthetic_spectra import phosphor_leds, smooth_lamps, smooth_reflectances  # noqa: E402

CHI2_99_6 = 16.81


@pytest.fixture(scope="module")
def camera():
    return default_camera()


@pytest.fixture(scope="module")
def A(camera):
    return sc.band_matrix(camera)


def _filtered_planck():
    return planck_spectrum(3100.0) * (0.4 + 0.6 * np.exp(-0.5 * ((GRID_NM - 450.0) / 80.0) ** 2))


FAMILY_CASES = {
    "planck": lambda: planck_spectrum(4200.0) * (1 + 0.05 * np.sin(GRID_NM / 60.0)),
    "daylight": lambda: named_illuminant("D65")(GRID_NM),
    "led": lambda: named_illuminant("LED-B2")(GRID_NM),
    "library": lambda: named_illuminant("FL11")(GRID_NM),
    "smooth": _filtered_planck,
}


@pytest.mark.parametrize("method", sorted(ILLUMINANT_METHODS))
def test_every_family_reproduces_band_values_within_noise(method, camera, A):
    rng = np.random.default_rng(5)
    s = A @ FAMILY_CASES[method]() * (1 + 0.01 * rng.standard_normal(camera.num_bands))
    est = estimate_illuminant(s, camera, noise=0.01, methods=(method,), n_samples=0)
    assert est.chi2.shape == (camera.num_bands,)
    assert est.chi2.sum() <= CHI2_99_6 and est.explained
    assert np.all(est.spectrum.values >= 0)


def test_unexplained_band_values_are_flagged(camera, A):
    """A given lamp shape that is wrong is scaled, and its misfit reported, not hidden."""
    s = A @ named_illuminant("D65")(GRID_NM)
    wrong = fixed_illuminant(named_illuminant("A"), camera, s, noise=0.01)
    assert not wrong.explained and wrong.chi2.sum() > CHI2_99_6
    right = fixed_illuminant(named_illuminant("D65"), camera, s, noise=0.01)
    assert right.explained and np.allclose(A @ right.spectrum.values, s, rtol=1e-6)


def test_filtered_halogen_is_not_worse_than_the_smooth_baseline(camera, A):
    """The issue's first case: a 3100 K halogen behind a smooth bluish filter (in no family or library)."""
    E = _filtered_planck()
    s = A @ E
    e = estimate_illuminant(s, camera).spectrum.values
    b = minimum_curvature(A, s)
    assert sc.white_point_delta_e00(e, E) <= sc.white_point_delta_e00(b, E) + 0.3
    assert sc.smoothed_angle_deg(e, E) <= 1.5


def _coverage(truth, est, lo, hi):
    half = 0.5 * (hi - lo)
    v = sc.VISIBLE
    return float(np.mean(np.abs(truth - est)[v] <= 2 * half[v] + 1e-12)), \
        float(np.median(half[v] / np.maximum(est[v], 1e-12)))


def test_illuminant_intervals_are_calibrated(camera, A):
    lamps = list(smooth_lamps(16, 11)) + list(phosphor_leds(8, 12))
    cov, width = [], []
    for E in lamps:
        s = A @ E
        est = estimate_illuminant(s, camera)
        p = A @ E
        c, w = _coverage(E * float(p @ s) / float(p @ p), est.spectrum.values, *est.interval())
        cov.append(c)
        width.append(w)
    assert np.mean(np.array(cov) >= 0.8) >= 0.7
    assert np.median(width) <= 0.3


def test_illuminant_intervals_are_calibrated_on_held_in_measured_lamps(camera, A):
    """Every 20th held-in measured lamp (sorted names; the defaults' candidates, so no test spectrum), each with
    every candidate within 3° left out: with the calibrated draws (settings.INTERVAL_TEMPERATURE,
    INTERVAL_INFLATION, INTERVAL_INFLATION_MEASURED) at least 60 % of them have the truth within two half-widths at
    ≥ 80 % of 400–700 nm — the stage chose the setting for 80 % on 140 such lamps on two cameras, and 60 % is two
    binomial standard errors (√(0.8·0.2/19) ≈ 0.09) below that; these 19 give 79 % (89 % with one pooled
    calibration for every best family) — and at least 20 points more
    than with the plain posterior's draws (37 % of these 19 lamps); not uselessly wide (median relative half-width
    ≤ 0.3; these give 0.118); the estimate itself is the same."""
    from reflectfit.spectral.illuminant.library import measured_candidates

    allm = measured_candidates()
    cov = {True: [], False: []}
    width = []
    for name in sorted(allm)[3::20]:
        E = allm[name]
        exclude = tuple(k for k, v in allm.items() if sc.spectral_angle_deg(v, E) < 3.0)
        s = A @ E                       # noise-free: E itself is on the estimate's scale
        values = []
        for calibrated in (True, False):
            est = estimate_illuminant(s, camera, exclude=exclude, near_duplicate_deg=3.0, calibrated=calibrated)
            c, w = _coverage(E, est.spectrum.values, *est.interval())
            cov[calibrated].append(c)
            values.append(est.spectrum.values)
            if calibrated:
                width.append(w)
        assert np.array_equal(values[0], values[1])
    calibrated, plain = np.mean(np.array(cov[True]) >= 0.8), np.mean(np.array(cov[False]) >= 0.8)
    assert calibrated >= 0.6 and calibrated >= plain + 0.2, (calibrated, plain)
    assert np.median(width) <= 0.3


def test_draws_are_calibrated_by_the_best_candidates_family(camera, A, monkeypatch):
    """The draws' calibration depends on the family of the best candidate (settings.interval_calibration): a CIE
    illuminant that its family recovers (D65: daylight, A: Planckian; test spectra, which the stage never saw) gets
    the narrower draws of that group, the estimate is unchanged, E's interval still covers the truth, and the colour
    spread report.md states (ColorChecker patches, every third, under D65) is not uselessly wide and not
    overconfident: its 90th percentile's median ≤ 1.5 ΔE00 (measured 0.86 / 1.19 for D65 / A, against 1.71 / 4.35
    with the pooled calibration of every group; the actual errors' 90th percentile is 0.63 / 0.82) and the actual
    ΔE00 within it for ≥ 80 % of the patches (measured 100 %)."""
    from reflectfit.spectral.illuminant import settings

    assert settings.interval_calibration("mixture") == (settings.INTERVAL_TEMPERATURE, settings.INTERVAL_INFLATION,
                                                        settings.INTERVAL_INFLATION_MEASURED)
    for family in ("planck", "daylight"):
        assert settings.interval_calibration(family) == settings.INTERVAL_BY_GROUP[("planck", "daylight")]
    d65 = named_illuminant("D65")
    held = held_out_test_reflectances()
    patches = [v for k, v in held.items() if k.startswith(("BabelColor", "ColorChecker", "ISO"))][::3]
    for light, family in (("D65", "daylight"), ("A", "planck")):
        E = named_illuminant(light)(GRID_NM)
        ill = estimate_illuminant(A @ E, camera)
        assert ill.family == family
        with monkeypatch.context() as m:
            m.setattr(settings, "INTERVAL_BY_GROUP", {})
            pooled = estimate_illuminant(A @ E, camera)
        assert np.array_equal(ill.spectrum.values, pooled.spectrum.values)
        assert np.array_equal(estimate_illuminant(A @ E, camera, conditional=False).samples, pooled.samples)
        lo, hi = ill.interval()
        plo, phi = pooled.interval()
        assert np.median(hi - lo) < np.median(phi - plo)
        assert _coverage(E, ill.spectrum.values, lo, hi)[0] >= 0.8     # noise-free: E is on the estimate's scale
        inside, p90 = [], []
        for i, S in enumerate(patches):
            est = estimate_reflectance(A @ (E * S), ill.spectrum, camera, illuminant_samples=ill.samples, seed=i)
            v = est.spectrum.values
            p90.append(float(np.percentile(sc.body_colour_delta_e00(est.samples, v, d65), 90)))
            inside.append(sc.body_colour_delta_e00(v, S, d65) <= p90[-1])
        assert np.median(p90) <= 1.5, (light, np.median(p90))
        assert np.mean(inside) >= 0.8, (light, np.mean(inside))


def test_reflectance_intervals_carry_the_illuminant_uncertainty(camera, A):
    E_true = named_illuminant("A")(GRID_NM)
    ill = estimate_illuminant(A @ E_true, camera)
    refl = list(held_out_test_reflectances().values())[::9]
    cov, wide_known, wide_post = [], [], []
    for S in refl:
        b = A @ (E_true * S)
        est = estimate_reflectance(b, ill.spectrum, camera, illuminant_samples=ill.samples)
        known = estimate_reflectance(b, ill.spectrum, camera)
        lo, hi = est.interval()
        v = est.spectrum.values
        assert np.all(lo >= 0) and np.all(hi <= 1)
        cov.append(_coverage(S * sc.best_scale(S, v), v, lo, hi)[0])
        wide_post.append(np.mean(hi - lo))
        klo, khi = known.interval()
        wide_known.append(np.mean(khi - klo))
    assert np.mean(np.array(cov) >= 0.8) >= 0.7
    assert np.median(wide_post) >= np.median(wide_known)      # E's uncertainty widens S's interval


def test_reflectance_intervals_are_calibrated_held_in(camera, A):
    """Held-in spectra unlike the training set (TM-30 with its set left out, synthetic humps and edges): the
    calibrated draws cover the truth; the uncalibrated Wiener posterior does not; the estimate is unchanged."""
    basis = load_reflectance_basis()
    rng = np.random.default_rng(1000)
    R = basis.spectra()
    tm = np.clip(R[rng.choice(np.flatnonzero(basis.source == 1), 100, replace=False)[:12]], 0.0, 1.0)
    cases = [(S, basis.without_source("TM-30")) for S in tm] + [(S, basis) for S in smooth_reflectances(12, 1000)]
    lamps = [planck_spectrum(3000.0), daylight_spectrum(5500.0)]
    ests = [estimate_illuminant(A @ E, camera) for E in lamps]
    cov = {True: [], False: []}
    width = {True: [], False: []}
    spread = []
    for i, (S, bas) in enumerate(cases):
        E, ill = lamps[i % 2], ests[i % 2]
        b = A @ (E * S)
        runs = {cal: estimate_reflectance(b, ill.spectrum, camera, basis=bas, illuminant_samples=ill.samples,
                                          seed=i, calibrated=cal) for cal in (True, False)}
        on, off = runs[True], runs[False]
        assert np.array_equal(on.spectrum.values, off.spectrum.values)
        assert on.scale == off.scale and on.residual == off.residual
        assert np.array_equal(on.coefficients, off.coefficients)
        for cal, est in runs.items():
            v = est.spectrum.values
            lo, hi = est.interval()
            assert np.all(lo >= 0) and np.all(hi <= 1)
            c, w = _coverage(S * sc.best_scale(S, v), v, lo, hi)
            cov[cal].append(c >= 0.8)
            width[cal].append(w)
            if cal:     # the colour spread report.md states: the actual ΔE00 D65 within the draws' 90th percentile
                p90 = float(np.percentile(sc.body_colour_delta_e00(est.samples, v), 90))
                spread.append((sc.body_colour_delta_e00(v, S) <= p90, p90))
    assert np.mean([inside for inside, _ in spread]) >= 0.8
    assert np.median([p90 for _, p90 in spread]) <= 2.5
    assert np.mean(cov[True]) >= 0.7
    assert np.mean(cov[True]) >= np.mean(cov[False]) + 0.1
    assert np.median(width[True]) <= 0.1
    assert np.median(width[True]) >= np.median(width[False])


def test_benchmark_subset_smooth_lamps(camera, A):
    angles, whites, worse = [], [], 0
    for E in smooth_lamps(16, 3):
        s = A @ E
        e = estimate_illuminant(s, camera, n_samples=0).spectrum.values
        b = minimum_curvature(A, s)
        angles.append(sc.spectral_angle_deg(e, E))
        whites.append(sc.white_point_delta_e00(e, E))
        worse += whites[-1] > sc.white_point_delta_e00(b, E) + 0.3
    assert np.median(angles) <= 0.5
    assert np.percentile(whites, 90) <= 0.5
    assert worse <= 1


@pytest.mark.parametrize("design", ["narrow", "box", "wide"])
def test_smooth_lamps_on_cameras_nobody_tuned_on(design):
    """Smooth lamps on filter sets that no setting was chosen on (benchmarks/synthetic_spectra.py: narrow FWHM
    25 nm with gaps between the bands, flat-topped band-pass, wide FWHM 90 nm); 12 synthetic smooth lamps of a
    seed of their own (21).  On 80 lamps of that seed the angle median is 0.46 / 0.33 / 0.50° and the white ΔE00
    90th percentile 0.61 / 0.23 / 0.35 (narrow / box / wide; RESULTS_generalisation.md, "Cameras nobody tuned
    on"), at or near the issue's targets of 0.5° and 0.5; a median over 12 lamps scatters up to 0.70–0.90°
    (97.5 % bootstrap point), so the bounds are twice the targets: a regression that doubles the error fails."""
    cam = getattr(synthetic_spectra, f"{design}_camera")()
    A2 = sc.band_matrix(cam)
    angles, whites = [], []
    for E in smooth_lamps(12, 21):
        e = estimate_illuminant(A2 @ E, cam, n_samples=0).spectrum.values
        angles.append(sc.spectral_angle_deg(e, E))
        whites.append(sc.white_point_delta_e00(e, E))
    assert np.median(angles) <= 1.0
    assert np.percentile(whites, 90) <= 1.0


def test_other_camera_measured_lamp_left_out(A):
    """Leave-one-out on a measured lamp with every candidate within 3° removed, on the second camera: FL2
    (measured: white ΔE00 1.56, smoothed angle 1.57°; the minimum-curvature baseline 1.55 and 5.52°).  Bounds:
    the baseline's white point + 0.3 (the issue's rule) and a smoothed angle ≤ 3° (the measured-lamp target)."""
    cam = load_camera(os.path.join(os.path.dirname(__file__), "..", "scenes", "cameras", "alt_six_band.csv"))
    A2 = sc.band_matrix(cam)
    E = named_illuminant("FL2")(GRID_NM)
    s = A2 @ E
    est = estimate_illuminant(s, cam, exclude=("FL2",), near_duplicate_deg=3.0, n_samples=0)
    assert not any(n.endswith(" FL2") for n, _ in est.candidates)
    b = minimum_curvature(A2, s)
    assert sc.white_point_delta_e00(est.spectrum.values, E) <= sc.white_point_delta_e00(b, E) + 0.3
    assert sc.smoothed_angle_deg(est.spectrum.values, E) <= 3.0


def test_measured_candidates_get_the_small_correction_too(camera, A, monkeypatch):
    """The correction's amplitude hyperprior covers the measured and mixture candidates
    (settings.CORRECTION_SCALED_FAMILIES, chosen by the held-in scales stage): on every 20th held-in measured lamp
    (sorted names, offset 7; the defaults' candidates, so no test spectrum), each with every candidate within 3°
    left out, the mean white-point ΔE00 is lower than with the setting before (the hyperprior (0.25, 1) on the
    Planckian and daylight candidates only): measured 1.458 → 1.350 on these 18 lamps (−7.4 %; 5 better by > 0.1,
    3 worse), the stage's 140 held-in measured lamps 1.940 → 1.804 (−7.0 %).  Bound: at least 3 % lower — under
    half the measured gain, a margin for the scatter of a mean over 18 lamps dominated by two of them."""
    from reflectfit.spectral.illuminant import settings
    from reflectfit.spectral.illuminant.library import measured_candidates

    allm = measured_candidates()
    names = sorted(allm)[7::20]

    def mean_white():
        out = []
        for name in names:
            E = allm[name]
            exclude = tuple(k for k, v in allm.items() if sc.spectral_angle_deg(v, E) < 3.0)
            est = estimate_illuminant(A @ E, camera, exclude=exclude, near_duplicate_deg=3.0, n_samples=0)
            out.append(sc.white_point_delta_e00(est.spectrum.values, E))
        return float(np.mean(out))

    assert set(settings.CORRECTION_SCALED_FAMILIES) >= {"library", "mixture"}
    shipped = mean_white()
    monkeypatch.setattr(settings, "CORRECTION_SCALED_FAMILIES", ("planck", "daylight"))
    monkeypatch.setattr(settings, "CORRECTION_SCALES", (0.25, 1.0))
    before = mean_white()
    assert shipped <= 0.97 * before, (shipped, before)


def test_envelope_variant_recovers_a_uv_cut_planckian(camera, A, monkeypatch):
    """The envelope variant (settings.ENVELOPE_FAMILIES; not applied by default: the held-in stage refused it) works
    when switched on: a 2900 K Planckian behind a logistic cut-off at 405 nm, width 11 nm (a halogen capsule's
    UV-stop, as measured halogens show), noise-free.  With the variant the estimate is within 0.3° of the truth
    (measured 0.12°) and the variant takes most of the posterior (measured 0.95) with its edge within 10 nm of 405
    (measured 403.9 nm); without it the Planckian's correction cannot follow the edge (measured 1.1°).  Bounds:
    0.3° (the smooth-lamp target of 0.5° with a margin below it) and an improvement by at least a factor 2."""
    from reflectfit.spectral.illuminant import settings
    from reflectfit.spectral.illuminant._candidate import envelope_transmission

    E = planck_spectrum(2900.0) * envelope_transmission(405.0, 11.0)
    s = A @ E
    plain = estimate_illuminant(s, camera, methods=("planck",), n_samples=0)
    monkeypatch.setattr(settings, "ENVELOPE_FAMILIES", ("planck",))
    est = estimate_illuminant(s, camera, methods=("planck",), n_samples=0)
    a_env = sc.spectral_angle_deg(est.spectrum.values, E)
    a_plain = sc.spectral_angle_deg(plain.spectrum.values, E)
    assert a_env <= 0.3 and a_env <= 0.5 * a_plain, (a_env, a_plain)
    assert "envelope" in est.parameters["label"]
    assert abs(est.parameters["envelope_edge_nm"] - 405.0) <= 10.0
    assert sum(p for n, p in est.posterior if "envelope" in n) >= 0.5
