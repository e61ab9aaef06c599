"""Goniospectral measurements (SPEC §5): reading and validation, the plugin-evaluated model, both fits.

The fits run on synthetic data of each model (:func:`reflectfit.gonio.synthesize_measurements`) with 1 %
multiplicative Gaussian noise. The noise level is the rms of the noise actually added, σ = rms(y − π f_true), in
radiance factor. A model that contains the truth fits at least as well as the truth does (least squares), so
its residual rms is ≤ σ. It absorbs at most about p of the noise's dimensions; since the noise is
multiplicative and the fit unweighted, the noise energy sits in few (bright, specular, grazing) rows, whose
effective number is N_eff = (Σσᵢ²)² / Σσᵢ⁴, so the residual is ≳ σ (1 − p/N_eff)^½ (p = 11 parameters);
[σ (1 − p/N_eff)^½ − 0.05 σ, σ] is asserted.
"""

import json
import math

import numpy as np
import pytest

from cli_helpers import assert_one_line_error, run_cli
from reflectfit import gonio
from reflectfit.errors import InputError
from reflectfit.plugins.torrance_sparrow_bsdf import BODY, INTERFACE

NOISE = 0.01
# the test grid: 6 incidences x 17 views x 5 azimuths x 8 wavelengths = 4 080 rows
WAVELENGTHS = np.arange(400.0, 700.0 + 1e-9, 40.0)
TS_TRUTH = dict(alpha=1 / math.pi, beta=1.0, gamma=0.15, n=1.5)
PHONG_TRUTH = dict(alpha=1 / math.pi, beta=0.05, exponent=40.0)


def _noise_level(meas):
    """rms of the noise that was added (radiance factor)."""
    return float(np.sqrt(np.mean((meas.radiance_factor - meas.noise_free) ** 2)))


def _residual_bounds(meas, n_params):
    s2 = (NOISE * meas.noise_free) ** 2
    n_eff = float(s2.sum() ** 2 / np.sum(s2 ** 2))
    sigma = _noise_level(meas)
    return sigma * (math.sqrt(max(1 - n_params / n_eff, 0.0)) - 0.05), sigma * (1 + 1e-6)


def _body_rmse(fit, meas):
    """RMSE of π α S(λ) (the body's diffuse reflectance, independent of how α and S are split)."""
    truth = math.pi * meas.truth["alpha"] * meas.truth["reflectance"](fit.wavelengths_nm)
    return float(np.sqrt(np.mean((fit.body_reflectance - truth) ** 2)))


@pytest.fixture(scope="module")
def ts_data():
    meas = gonio.synthesize_measurements("torrance_sparrow", **TS_TRUTH, wavelengths=WAVELENGTHS, noise=NOISE,
                                         seed=11)
    return meas, gonio.fit_torrance_sparrow(meas), gonio.fit_phong(meas)


@pytest.fixture(scope="module")
def phong_data():
    meas = gonio.synthesize_measurements("phong", **PHONG_TRUTH, wavelengths=WAVELENGTHS, noise=NOISE, seed=12)
    return meas, gonio.fit_torrance_sparrow(meas), gonio.fit_phong(meas)


# -- the model through the plugin, against an independent copy of eq. (1) -----------------------------------
def _reference_eq1(theta_i, theta_r, phi, alpha, beta, gamma, n, S):
    """π f of SPEC §1 written out here (test-only reference): own geometry, D, G and Fresnel from r_s, r_p."""
    ti, tr, ph = np.radians(theta_i), np.radians(theta_r), np.radians(phi)
    L = np.stack([np.sin(ti), 0 * ti, np.cos(ti)], -1)
    V = np.stack([np.sin(tr) * np.cos(ph), np.sin(tr) * np.sin(ph), np.cos(tr)], -1)
    H = L + V
    H /= np.linalg.norm(H, axis=-1, keepdims=True)
    nh, nv, nl, vh = H[:, 2], V[:, 2], L[:, 2], np.sum(V * H, -1)
    D = np.exp(-math.log(2) * np.arccos(np.clip(nh, -1, 1)) ** 2 / gamma ** 2)
    G = np.minimum(1, np.minimum(2 * nh * nv / vh, 2 * nh * nl / vh))
    sin_t = np.sqrt(1 - vh ** 2) / n                       # Snell
    cos_t = np.sqrt(1 - sin_t ** 2)
    rs = (vh - n * cos_t) / (vh + n * cos_t)
    rp = (n * vh - cos_t) / (n * vh + cos_t)
    F = 0.5 * (rs ** 2 + rp ** 2)
    return math.pi * (alpha * S + beta * D * G * F / (nl * nv))


def test_plugin_radiance_factor_matches_independent_eq1(rng):
    N = 2000
    meas = gonio.Measurements(rng.uniform(0, 85, N), rng.uniform(0, 85, N), rng.uniform(0, 360, N),
                              rng.uniform(400, 700, N), np.zeros(N))
    S = gonio.default_reflectance()
    got = gonio.torrance_sparrow_radiance_factor(meas, alpha=0.3, beta=0.7, gamma=0.2, n=1.6, reflectance=S)
    want = _reference_eq1(meas.theta_i_deg, meas.theta_r_deg, meas.phi_deg, 0.3, 0.7, 0.2, 1.6,
                          S(meas.wavelength_nm))
    # the plugin runs in float32 and S is put on the 5 nm grid (linear interpolation of a smooth curve:
    # error < 1e-4 relative); 1e-4 relative + 1e-6 absolute covers both
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-6)
    # the lobes add up, and component selection gives them separately
    body = gonio.torrance_sparrow_radiance_factor(meas, alpha=0.3, beta=0.7, gamma=0.2, n=1.6, reflectance=S,
                                                  component=BODY)
    lobe = gonio.torrance_sparrow_radiance_factor(meas, alpha=0.3, beta=0.7, gamma=0.2, n=1.6, reflectance=S,
                                                  component=INTERFACE)
    np.testing.assert_allclose(body, math.pi * 0.3 * S(meas.wavelength_nm), rtol=1e-4)
    np.testing.assert_allclose(body + lobe, got, rtol=1e-5, atol=1e-7)


def test_phi_180_is_the_mirror_side():
    """SPEC §5: φ = 180 puts the view on the far side of the normal, where the specular peak is."""
    meas = gonio.Measurements(np.full(3, 40.0), np.full(3, 40.0), np.array([0.0, 90.0, 180.0]),
                              np.full(3, 550.0), np.zeros(3))
    lobe = gonio.torrance_sparrow_radiance_factor(meas, alpha=0, beta=1, gamma=0.1, n=1.5, reflectance=0,
                                                  component=INTERFACE)
    assert lobe[2] > 100 * max(lobe[0], lobe[1])
    phong = gonio.phong_radiance_factor(meas, alpha=0, beta=1, exponent=50, reflectance=0)
    assert phong[2] == pytest.approx(math.pi / math.cos(math.radians(40)))
    assert phong[0] < 1e-30  # cos ψ = cos 80°, to the 50th power


# -- fits ------------------------------------------------------------------------------------------------------
def test_torrance_sparrow_fit_recovers_parameters(ts_data):
    meas, ts, _ = ts_data
    assert abs(ts.params["gamma"] / TS_TRUTH["gamma"] - 1) < 0.02
    assert abs(ts.params["n"] - TS_TRUTH["n"]) < 0.03
    assert _body_rmse(ts, meas) < 0.005
    assert abs(ts.params["beta"] / TS_TRUTH["beta"] - 1) < 0.05
    assert ts.notes == []
    lo, hi = _residual_bounds(meas, WAVELENGTHS.size + 3)
    assert lo < ts.rms <= hi
    # the reported standard errors are consistent with the actual errors (within 4 sigma)
    assert abs(ts.params["gamma"] - TS_TRUTH["gamma"]) < 4 * ts.stderr["gamma"] + 1e-6
    assert abs(ts.params["n"] - TS_TRUTH["n"]) < 4 * ts.stderr["n"] + 1e-5


def test_phong_cannot_fit_torrance_sparrow_data(ts_data):
    meas, ts, phong = ts_data
    # measured: Phong leaves ~70x the noise level on this data; 10x is a clear, robust margin
    assert phong.rms > 10 * _noise_level(meas)
    assert phong.rms > 10 * ts.rms


def test_phong_fit_recovers_phong_data_and_ts_does_not(phong_data):
    meas, ts, phong = phong_data
    assert abs(phong.params["exponent"] / PHONG_TRUTH["exponent"] - 1) < 0.02
    assert abs(phong.params["beta"] / PHONG_TRUTH["beta"] - 1) < 0.02
    assert _body_rmse(phong, meas) < 0.005
    lo, hi = _residual_bounds(meas, WAVELENGTHS.size + 2)
    assert lo < phong.rms <= hi
    # the other way round: Torrance–Sparrow cannot reproduce the Phong lobe (measured ~8x the noise level,
    # with n driven to its upper search bound); 3x is the asserted margin
    assert ts.rms > 3 * _noise_level(meas)
    assert any(note.startswith("n = ") for note in ts.notes)  # n runs to its search bound, and says so
    assert phong.notes == []


def test_fits_are_evaluated_on_every_row(ts_data):
    meas, ts, phong = ts_data
    for fit in (ts, phong):
        assert fit.predicted.shape == meas.radiance_factor.shape
        assert fit.rms == pytest.approx(float(np.sqrt(np.mean((fit.predicted - meas.radiance_factor) ** 2))))


# -- files -----------------------------------------------------------------------------------------------------
def test_csv_round_trip(tmp_path):
    meas = gonio.synthesize_measurements("phong", theta_i=(10, 50), theta_r=(0, 30, 60), phi=(0, 180),
                                         wavelengths=(450, 550), noise=0.0)
    path = tmp_path / "m.csv"
    gonio.write_measurements(path, meas)
    back = gonio.read_measurements(path)
    for name in ("theta_i_deg", "theta_r_deg", "phi_deg", "wavelength_nm"):
        np.testing.assert_array_equal(getattr(back, name), getattr(meas, name))
    np.testing.assert_allclose(back.radiance_factor, meas.radiance_factor, rtol=1e-6)  # written with 7 digits


GOOD_HEADER = "theta_i_deg,theta_r_deg,phi_deg,wavelength,radiance_factor\n"
BAD_FILES = {
    "missing_column": ("theta_i_deg,theta_r_deg,wavelength,radiance_factor\n10,20,550,0.3\n", "phi_deg"),
    "theta_i_90": (GOOD_HEADER + "90,20,180,550,0.3\n", "theta_i_deg"),
    "theta_r_negative": (GOOD_HEADER + "10,-5,180,550,0.3\n", "theta_r_deg"),
    "phi_361": (GOOD_HEADER + "10,20,361,550,0.3\n", "phi_deg"),
    "negative_value": (GOOD_HEADER + "10,20,180,550,-0.1\n", "radiance_factor"),
    "nan": (GOOD_HEADER + "10,20,180,550,nan\n", "NaN"),
    "empty": ("", "empty"),
    "header_only": (GOOD_HEADER, "no data"),
    "non_numeric": (GOOD_HEADER + "10,twenty,180,550,0.3\n", "non-numeric"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_measurement_file_reader(tmp_path, case):
    text, needle = BAD_FILES[case]
    path = tmp_path / f"{case}.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=needle) as info:
        gonio.read_measurements(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["missing_column", "theta_i_90", "phi_361", "nan", "empty"])
def test_bad_measurement_file_cli(tmp_path, case):
    text, needle = BAD_FILES[case]
    path = tmp_path / f"{case}.csv"
    path.write_text(text)
    out = tmp_path / "out"
    result = run_cli("gonio", path, "--out", out)
    assert_one_line_error(result, str(path), needle)
    assert not out.exists()


@pytest.mark.slow
def test_gonio_command_writes_spec_outputs(tmp_path):
    meas = gonio.synthesize_measurements("torrance_sparrow", **TS_TRUTH, theta_i=(15, 45, 65),
                                         phi=(0, 120, 180), wavelengths=(450, 550, 650), noise=NOISE, seed=3)
    path = tmp_path / "meas.csv"
    gonio.write_measurements(path, meas)
    out = tmp_path / "out"
    result = run_cli("gonio", path, "--out", out)
    assert result.returncode == 0, result.stderr
    assert "torrance_sparrow" in result.stdout and "phong" in result.stdout
    obj = json.loads((out / "gonio.json").read_text())
    assert set(obj) == {"torrance_sparrow", "phong"}
    assert set(obj["torrance_sparrow"]) == {"alpha", "beta", "gamma", "n", "reflectance", "rms", "stderr"}
    assert set(obj["phong"]) == {"alpha", "beta", "exponent", "reflectance", "rms", "stderr"}
    assert obj["torrance_sparrow"]["reflectance"]["wavelengths"] == [450.0, 550.0, 650.0]
    assert abs(obj["torrance_sparrow"]["gamma"] - TS_TRUTH["gamma"]) < 0.01
    assert obj["torrance_sparrow"]["rms"] < obj["phong"]["rms"]
    for png in ("gonio_fit.png", "gonio_reflectance.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
