"""Surface-reflectance estimation: S(λ) (0..1) from K band values, with the illuminant's uncertainty carried in.

The body component of a capture gives ``b_k = t · ∫ E(λ) S(λ) c_k(λ) dλ`` — only the product E·S is seen, so an
error in E is an error in S.  :func:`estimate_reflectance` returns the MAP reflectance under the illuminant
estimate and a posterior sample of S that integrates over the illuminant's posterior: for each posterior draw
of E (:attr:`reflectfit.spectral.illuminant.IlluminantEstimate.samples`) the Gaussian posterior of S given
that E and the band noise is computed, and S is drawn from it and clipped to 0..1.  The 68 % interval is taken
from those draws.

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
           "N_SAMPLES"]

#: Relative band-value noise assumed when ``noise`` is not given (dimensionless).
DEFAULT_NOISE = 0.005

#: Draws of S kept on an estimate (spread over the illuminant's draws).
N_SAMPLES = 200

#: name -> function ``(b, sigma_b, G, basis) -> (S, cov, level)``.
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
                         illuminant_samples=None, n_samples=N_SAMPLES, seed=0):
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
    S, cov, _ = fn(b, sigma_b, G, basis)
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
            groups = [(G, int(n_samples), S / norm, cov)]
        else:
            Es = np.asarray(illuminant_samples, float)
            n_e = min(len(Es), 40)
            pick = rng.choice(len(Es), n_e, replace=False)
            per = np.full(n_e, n_samples // n_e)
            per[: n_samples - per.sum()] += 1
            groups = []
            for j, n in zip(pick, per):
                Gj = A * np.maximum(Es[j], 0.0)[None, :]
                Sj, cj, _ = fn(b, sigma_b, Gj, basis, bounded=False)
                groups.append((Gj, int(n), Sj, cj))
        for _, n, mean, c in groups:
            if n <= 0:
                continue
            w, V = np.linalg.eigh(c)
            L = V * np.sqrt(np.maximum(w, 0.0))
            draws.append(np.clip((mean + rng.standard_normal((n, mean.size)) @ L.T) * norm, 0.0, 1.0))
        samples = np.concatenate(draws)
    return ReflectanceEstimate(Spectrum(GRID_NM, S, name="estimated reflectance"), t, basis.project(S),
                               residual, samples)
