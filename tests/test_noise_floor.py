"""The reference estimators of benchmarks/noise_floor.py (issue 7's noise floor).

What is checked, each with its tolerance:

* the linear MMSE map from exact second moments equals least squares on many explicit noise draws of the
  benchmark's noise model (white points within 0.05 ΔE00), and plain least squares at zero noise (1e-6);
* the vectorised metrics equal the project's (:mod:`reflectfit.spectral.common`) to 1e-9;
* the oracle fit reproduces the noisy band values (1e-9 relative) and is the truth itself without noise;
* the Bayes weights do not depend on the lamp's intensity and, at a small noise, sit on the training spectrum
  that made the band values;
* the local linear regression reproduces a target that is linear in the centred log band values (1e-8).
"""

import os
import sys

import numpy as np

from reflectfit.colorimetry import XYZ_on_grid
from reflectfit.spectra import GRID_NM
from reflectfit.spectral import common as sc

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))
import noise_floor as nf  # noqa: E402
from synthetic_spectra import phosphor_leds, smooth_lamps, smooth_reflectances  # noqa: E402


def _A():
    return sc.band_matrix(nf.bg.cameras(("default",))["default"])


def test_lmmse_equals_least_squares_on_explicit_noise_draws():
    A = _A()
    train = smooth_lamps(300, 11)
    a = train @ A.T
    xyz = XYZ_on_grid(train, GRID_NM)
    Y = xyz[:, 1:2]
    W = nf.lmmse(xyz / Y, a / Y, 0.02)
    rng = np.random.default_rng(3)
    reps = 200
    s = np.repeat(a / Y, reps, axis=0) * (1.0 + 0.02 * rng.standard_normal((len(a) * reps, a.shape[1])))
    W_draws = np.linalg.lstsq(s, np.repeat(xyz / Y, reps, axis=0), rcond=None)[0].T
    test = smooth_lamps(20, 12) @ A.T
    d = nf.delta_e00(nf.white_lab(test @ W.T), nf.white_lab(test @ W_draws.T))
    assert d.max() < 0.05, d.max()
    # zero noise: ordinary least squares
    W0 = nf.lmmse(xyz / Y, a / Y, 0.0, ridge=0.0)
    W_ls = np.linalg.lstsq(a / Y, xyz / Y, rcond=None)[0].T
    assert np.allclose(W0, W_ls, rtol=1e-6, atol=1e-9 * np.abs(W_ls).max())


def test_vectorised_metrics_equal_the_project_metrics():
    E = smooth_lamps(5, 21)
    F = phosphor_leds(5, 22)
    lab_e, lab_f = nf.white_lab(XYZ_on_grid(E, GRID_NM)), nf.white_lab(XYZ_on_grid(F, GRID_NM))
    d = nf.delta_e00(lab_e, lab_f)
    ref = [sc.white_point_delta_e00(e, f) for e, f in zip(E, F)]
    assert np.allclose(d, ref, atol=1e-9)
    assert np.allclose(nf.angles_deg(E, F), [sc.spectral_angle_deg(e, f) for e, f in zip(E, F)], atol=1e-9)
    assert np.allclose(nf.angles_deg(E, F, 20.0), [sc.smoothed_angle_deg(e, f) for e, f in zip(E, F)], atol=1e-9)


def test_oracle_fit_reproduces_the_band_values():
    A = _A()
    S = smooth_reflectances(6, 31)
    s = nf.noisy_bands(S @ A.T, 0.02, range(6))
    o = nf.oracle_fit(S, s, A)
    assert np.allclose(o @ A.T, s, rtol=1e-9, atol=0)
    assert np.allclose(nf.oracle_fit(S, S @ A.T, A), S, atol=1e-9)


def test_bayes_weights_are_scale_free_and_find_the_source():
    A = _A()
    train = phosphor_leds(500, 41)
    a = train @ A.T
    s = nf.noisy_bands(a[[7, 123]], 1e-4, [1, 2])
    (_, w, _), = list(nf.posterior(s, a, 1e-3))
    (_, w7, _), = list(nf.posterior(7.0 * s, a, 1e-3))
    assert np.allclose(w, w7, atol=1e-12)
    assert w[0, 7] > 0.99 and w[1, 123] > 0.99, (w[0, 7], w[1, 123])


def test_local_linear_reproduces_a_linear_function():
    A = _A()
    train = smooth_lamps(2000, 51)
    a = train @ A.T
    x = nf._centred_log(a)
    B = np.random.default_rng(5).standard_normal((a.shape[1], 2))
    q = smooth_lamps(5, 52) @ A.T
    est = nf.local_linear(q, a, x @ B + 3.0, 0.0, 100)
    assert np.allclose(est, nf._centred_log(q) @ B + 3.0, atol=1e-8)


def test_our_numbers_are_read_from_the_recorded_full_run(tmp_path):
    """noise_floor's "ours" column comes from benchmarks/RESULTS_generalisation.md (its full-run tables), not from
    a copy in the script: every population the script compares, on the three cameras, at 0 and 2 %, each a
    (median, 90th) with the median below the 90th; and a file without those tables gives nothing."""
    ours = nf.ours_from_results()
    for pop in ("synthetic smooth", "smooth measured", "measured LOO", "synthetic LED", "synthetic", "Munsell",
                "TM-30 R4880", "ColorChecker", "CIE TCS + CQS VS", "reflectances (all sets)"):
        for noise in (0.0, 0.02):
            metrics = ours[(pop, noise)]
            assert set(metrics) == ({"d65"} if pop in ("synthetic", "Munsell", "TM-30 R4880", "ColorChecker",
                                                       "CIE TCS + CQS VS", "reflectances (all sets)")
                                    else {"angle", "smoothed", "white"}), (pop, metrics)
            for per_cam in metrics.values():
                assert len(per_cam) == 3 and all(c is not None for c in per_cam), (pop, noise, per_cam)
                assert all(c[0] is None or c[0] <= c[1] for c in per_cam), (pop, noise, per_cam)
    (tmp_path / "empty.md").write_text("# nothing here\n")
    assert nf.ours_from_results(tmp_path / "empty.md") == {}
    assert nf.ours_from_results(tmp_path / "missing.md") == {}
