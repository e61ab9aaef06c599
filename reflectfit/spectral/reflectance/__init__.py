"""Surface-reflectance estimation: S(λ) (0..1) from K band values, with the illuminant's uncertainty carried in.

The body component of a capture gives ``b_k = t · ∫ E(λ) S(λ) c_k(λ) dλ`` — only the product E·S is seen, so an
error in E is an error in S.  :func:`estimate_reflectance` returns the MAP reflectance under the illuminant
estimate and a posterior sample of S that integrates over the illuminant's posterior: for each posterior draw
of E (:attr:`reflectfit.spectral.illuminant.IlluminantEstimate.samples`) the Gaussian posterior of S given
that E and the band noise is computed, and S is drawn from it and clipped to 0..1.  The 68 % interval is taken
from those draws.  The draws are calibrated (:data:`INTERVAL_INFLATION`, :data:`INTERVAL_ADAPTIVE`): each
posterior covariance is widened where the local prior does not explain the band values; the estimate itself is
not changed by it.

Methods (the registry :data:`REFLECTANCE_METHODS`):

``wiener_local`` (:mod:`.wiener`)
    Locally weighted Wiener (MAP) estimation with statistics of measured reflectances (Munsell + TM-30,
    :mod:`.data`).
``wiener_global``
    The same with all training spectra (no locality): the textbook Wiener baseline.

Scale: S is reported in 0..1 with max ≤ 1 over 400–700 nm (the whole spectrum scaled down if it would exceed
1); the reported ``scale`` t gives ``b ≈ t ∫ E S c dλ``; the draws are scaled by the same factor.

Defines :class:`ReflectanceEstimate`, :func:`estimate_reflectance`, :data:`REFLECTANCE_METHODS`,
:data:`DEFAULT_NOISE`, and re-exports :mod:`.data`.
"""

from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ...spectra import GRID_NM, Spectrum
from ..common import VISIBLE, band_matrix, band_sigma, posterior_interval
from . import wiener
from .data import BASIS_PATH, ReflectanceBasis, held_out_test_reflectances, load_reflectance_basis

__all__ = ["ReflectanceEstimate", "estimate_reflectance", "REFLECTANCE_METHODS", "DEFAULT_NOISE",
           "ReflectanceBasis", "load_reflectance_basis", "held_out_test_reflectances", "BASIS_PATH",
           "N_SAMPLES", "INTERVAL_INFLATION", "INTERVAL_ADAPTIVE"]

#: Relative band-value noise assumed when ``noise`` is not given (dimensionless).
DEFAULT_NOISE = 0.005

#: Draws of S kept on an estimate (spread over the illuminant's draws).
N_SAMPLES = 200

#: Calibration of the posterior draws of S (not of the estimate): each posterior covariance is multiplied by
#: ``INTERVAL_INFLATION² · max(1, s²)`` (the second factor only with :data:`INTERVAL_ADAPTIVE`), s² being the
#: variance factor of the local prior's innovation (:func:`.wiener.local_posterior`): ≈ 1 when the nearest
#: training spectra explain the band values, large when they do not.  Chosen by
#: ``tools/fit_reflectance_settings.py --stage interval`` (held-in Munsell / TM-30 samples with their set left
#: out, synthetic spectra of the training seed, held-in estimated lamps, noise-free and 2 %): the smallest factor
#: with ≥ 80 % of held-in cases at coverage ≥ 0.8 in every held-in set and noise level (grid ≥ 1: never narrower
#: than the Wiener posterior), then the smaller median half-width: the adaptive rule at 1 (TM-30 49 → 86 %,
#: synthetic 74 → 84 % of cases, noise-free; a global factor needs 2 and is wider); the table is in
#: benchmarks/RESULTS_generalisation.md, "Settings: reflectance interval calibration".
INTERVAL_INFLATION = 1.0
INTERVAL_ADAPTIVE = True

#: name -> function ``(b, sigma_b, G, basis) -> (S, cov, level, s2)``.
REFLECTANCE_METHODS = {
    "wiener_local": wiener.local_posterior,
    "wiener_global": lambda b, sb, G, basis, **kw: wiener.local_posterior(
        b, sb, G, basis, neighbours=basis.coefficients.shape[0], **kw),
}


@dataclass
class ReflectanceEstimate:
    """Result of :func:`estimate_reflectance`.

    Attributes
    ----------
    spectrum : Spectrum
        S(λ) on :data:`GRID_NM`, 0..1, max over 400–700 nm ≤ 1.
    scale : float
        t such that ``band_values ≈ t ∫ E S c dλ`` (least squares; units of band values per unit of ∫E c dλ).
    coefficients : array of shape (M,)
        Projection of S on :class:`ReflectanceBasis` components.
    residual : float
        Relative band residual ``‖b − t ∫E S c‖ / ‖b‖`` (dimensionless).
    samples : array of shape (N, W) or None
        Posterior draws of S (0..1, the same scale as ``spectrum``), over the illuminant's posterior.
    """

    spectrum: Spectrum
    scale: float
    coefficients: np.ndarray
    residual: float
    samples: np.ndarray = None

    def interval(self, level=0.68):
        """Central ``level`` posterior interval of S(λ): (lower, upper), arrays of shape (W,)."""
        return posterior_interval(self.samples, self.spectrum(GRID_NM), level)


def _inflation(s2, calibrated):
    """Factor on a posterior covariance of S (:data:`INTERVAL_INFLATION`, :data:`INTERVAL_ADAPTIVE`)."""
    if not calibrated:
        return 1.0
    return INTERVAL_INFLATION ** 2 * (max(1.0, s2) if INTERVAL_ADAPTIVE else 1.0)


def _check(b, camera):
    b = np.asarray(b, dtype=float)
    if b.ndim != 1 or b.size != camera.num_bands:
        raise InputError(f"reflectance band values: expected {camera.num_bands} values (one per band of "
                         f"{camera.name}), got shape {b.shape}")
    if not np.all(np.isfinite(b)):
        raise InputError("reflectance band values: contains NaN or infinite values")
    if np.any(b < 0) or not np.any(b > 0):
        raise InputError("reflectance band values: must be non-negative and not all zero")
    return b


def estimate_reflectance(band_values, illuminant, camera, *, noise=None, basis=None, method="wiener_local",
                         illuminant_samples=None, n_samples=N_SAMPLES, seed=0, calibrated=True):
    """Estimate a surface reflectance from its band values under an illuminant.

    Parameters
    ----------
    band_values : array_like of shape (K,)
        ``b_k = t ∫ E(λ) S(λ) c_k(λ) dλ`` (λ in nm) for an unknown positive ``t``; finite, ≥ 0, not all zero.
    illuminant : Spectrum
        E(λ) (any positive scale; put on :data:`GRID_NM`): the point estimate.
    camera : reflectfit.sensors.camera.Camera
        The K-band camera.
    noise : float or array of shape (K,), optional
        Relative standard deviation of the band values (one number) or per-band absolute standard deviations
        (band units); default :data:`DEFAULT_NOISE` (relative).
    basis : ReflectanceBasis, optional
        Training statistics; default :func:`load_reflectance_basis`.
    method : str
        One of :data:`REFLECTANCE_METHODS`.
    illuminant_samples : array of shape (N, W), optional
        Posterior draws of E(λ) on :data:`GRID_NM` (any common scale); the draws of S integrate over them.
        ``None``: E is taken as known (the draws reflect the band noise and the prior only).
    n_samples : int
        Number of draws of S (0: none).
    seed : int
        Seed of the draws.
    calibrated : bool
        Widen the draws' covariance by the calibration (:data:`INTERVAL_INFLATION`, :data:`INTERVAL_ADAPTIVE`);
        ``False``: the plain Wiener posterior.  The estimate ``spectrum`` does not depend on it.

    Returns
    -------
    ReflectanceEstimate

    Raises
    ------
    reflectfit.errors.InputError
        Band values of the wrong length, NaN/inf, negative or all zero; an illuminant that is zero or negative;
        an unknown method.
    """
    b = _check(band_values, camera)
    if not isinstance(illuminant, Spectrum):
        raise InputError("illuminant: expected a reflectfit.spectra.Spectrum")
    if method not in REFLECTANCE_METHODS:
        raise InputError(f"method: unknown '{method}'; choose from {', '.join(REFLECTANCE_METHODS)}")
    E = illuminant(GRID_NM)
    if np.any(E < 0) or not np.any(E[VISIBLE] > 0):
        raise InputError("illuminant: must be non-negative and not zero over 400–700 nm")
    sigma_b = band_sigma(b, DEFAULT_NOISE if noise is None else noise)
    sigma_b = np.maximum(sigma_b, 1e-4 * np.abs(b))
    basis = load_reflectance_basis() if basis is None else basis
    fn = REFLECTANCE_METHODS[method]
    A = band_matrix(camera)

    G = A * E[None, :]
    S, cov, _, s2 = fn(b, sigma_b, G, basis)
    S = np.clip(S, 0.0, 1.0)
    peak = S[VISIBLE].max()
    if peak <= 0:
        raise InputError("reflectance: the estimate is zero over 400–700 nm (band values inconsistent with the "
                         "illuminant)")
    norm = 1.0 / peak if peak > 1.0 else 1.0
    S = S * norm
    q = G @ S
    t = float(q @ b) / float(q @ q)
    residual = float(np.linalg.norm(b - t * q) / np.linalg.norm(b))

    samples = None
    if n_samples > 0:
        rng = np.random.default_rng(seed)
        draws = []
        if illuminant_samples is None or len(illuminant_samples) == 0:
            groups = [(int(n_samples), S / norm, cov, s2)]
        else:
            Es = np.asarray(illuminant_samples, float)
            n_e = min(len(Es), 40)
            pick = rng.choice(len(Es), n_e, replace=False)
            per = np.full(n_e, n_samples // n_e)
            per[: n_samples - per.sum()] += 1
            groups = []
            for j, n in zip(pick, per):
                Gj = A * np.maximum(Es[j], 0.0)[None, :]
                Sj, cj, _, s2j = fn(b, sigma_b, Gj, basis, bounded=False)
                groups.append((int(n), Sj, cj, s2j))
        for n, mean, c, s2j in groups:
            if n <= 0:
                continue
            w, V = np.linalg.eigh(c)
            L = V * np.sqrt(np.maximum(w, 0.0) * _inflation(s2j, calibrated))
            draws.append(np.clip((mean + rng.standard_normal((n, mean.size)) @ L.T) * norm, 0.0, 1.0))
        samples = np.concatenate(draws)
    return ReflectanceEstimate(Spectrum(GRID_NM, S, name="estimated reflectance"), t, basis.project(S),
                               residual, samples)
