"""Illuminant estimation: E(λ) (up to scale) from its K band values, by Bayesian model comparison.

In the dichromatic / Torrance–Sparrow decomposition the interface (highlight) component has the colour of the
illuminant, so its band values are ``s_k = t · ∫ E(λ) c_k(λ) dλ`` with an unknown positive scale ``t``.  Six
band values say little about a spectrum of 95 samples, so :func:`estimate_illuminant` compares candidate
models of E by their **evidence** — the marginal likelihood of the band values under the sensor noise
(Laplace approximation, :mod:`reflectfit.spectral.laplace`) — and returns the posterior mean over candidates of
their MAP spectra, with posterior draws (model-averaged over candidates) from which the 68 % interval is taken;
the draws are calibrated on held-in lamps (a tempered model posterior and a widened Laplace covariance, set by
the family of the best candidate: :func:`.settings.interval_calibration`).

Methods (the registry :data:`ILLUMINANT_METHODS`, one module each, in the manner of ``colour.recovery``):

``planck`` (:mod:`.planck`)
    Planckian radiators, 1500–25000 K.
``daylight`` (:mod:`.daylight`)
    CIE daylight, 4000–25000 K.
``led`` (:mod:`.led`)
    Phosphor-converted white LEDs: a sech² blue line and a phosphor band learnt from held-in measured LEDs.
``library`` (:mod:`.library`)
    Measured lamps (colour-science and the IES TM-30-15 library), single (family ``library``) and pairwise
    mixtures (family ``mixture``).
``smooth`` (:mod:`.smooth`)
    A Gaussian-process prior on ln E — the generic nonparametric candidate for a lamp in no family or library.

Every parametric and measured candidate carries a small smooth multiplicative correction (a Gaussian process
on ln E, :mod:`._candidate`), so that every candidate can reproduce the band values; the evidence weighs how
much prior mass each needs to (for the Planckian, daylight, measured and mixture candidates the correction's
amplitude is summed over a three-point hyperprior, :func:`._candidate.correction_variants`); every setting (:mod:`.settings`) was chosen by cross-validation on held-in data
only, and the families' prior weights (:data:`.settings.FAMILY_LOG_PRIOR`) are 0 because no weight passed it.

The returned estimate reproduces the band values within their noise, or says it does not
(:attr:`IlluminantEstimate.explained`, per-band :attr:`IlluminantEstimate.chi2`).

Defines :class:`IlluminantEstimate`, :func:`estimate_illuminant`, :func:`fixed_illuminant`,
:func:`illuminant_refinement_basis` and :data:`ILLUMINANT_METHODS`.
"""

from dataclasses import dataclass, field

import numpy as np

from ...errors import InputError
from ...spectra import GRID_NM, Spectrum
from ..common import band_matrix, band_sigma, check_band_values, posterior_interval
from . import daylight, led, library, planck, settings, smooth
from .library import HELD_OUT_TEST_SPECTRA, NEAR_DUPLICATE_DEG, measured_candidates

__all__ = ["IlluminantEstimate", "estimate_illuminant", "fixed_illuminant", "illuminant_refinement_basis",
           "ILLUMINANT_METHODS", "HELD_OUT_TEST_SPECTRA", "NEAR_DUPLICATE_DEG", "measured_candidates",
           "N_SAMPLES"]

#: name -> function ``(A, s, sigma, *, measured) -> list of Candidate``.
ILLUMINANT_METHODS = {
    "planck": planck.candidates,
    "daylight": daylight.candidates,
    "led": led.candidates,
    "library": library.candidates,
    "smooth": smooth.candidates,
}

#: Posterior draws of E(λ) kept on an estimate (for intervals and for the reflectance's posterior).
N_SAMPLES = 200


@dataclass
class IlluminantEstimate:
    """Result of :func:`estimate_illuminant` or :func:`fixed_illuminant`.

    Attributes
    ----------
    spectrum : Spectrum
        E(λ) on :data:`GRID_NM` (nm): the posterior mean over candidates of their MAP spectra (weights: posterior
        probabilities), in band units per unit of ``∫E c dλ`` (so ``∫ E c_k dλ ≈ s_k``).
    family : str
        ``planck``, ``daylight``, ``led``, ``library``, ``mixture``, ``smooth`` or ``given``.
    parameters : dict
        The winner's parameters (``cct_K``; LED parameters; ``name`` / ``names``, ``weights``; the norm of the
        smooth correction's coefficients, ``correction_norm``).
    residual : float
        Relative band residual ``‖s − ∫E c‖ / ‖s‖`` (dimensionless).
    candidates : list of (str, float)
        Every candidate fitted with its log evidence (natural log, common terms dropped), best first.
    posterior : list of (str, float)
        Posterior probability of each candidate (evidence × prior, normalised), best first.
    chi2 : array of shape (K,)
        Per-band ``((∫E c − s) / σ)²`` of the returned spectrum.
    explained : bool
        Whether Σ χ² is within the 99 % quantile of χ²_K: the band values are reproduced within their noise.
    samples : array of shape (N, W)
        Posterior draws of E(λ) on :data:`GRID_NM` (model-averaged over candidates, calibrated: see
        :func:`.settings.interval_calibration`), same scale as ``spectrum``.
    sigma : array of shape (K,)
        The band standard deviations used (band units).
    """

    spectrum: Spectrum
    family: str
    parameters: dict
    residual: float
    candidates: list = field(default_factory=list)
    posterior: list = field(default_factory=list)
    chi2: np.ndarray = None
    explained: bool = True
    samples: np.ndarray = None
    sigma: np.ndarray = None

    def interval(self, level=0.68):
        """Central ``level`` posterior interval of E(λ): (lower, upper), arrays of shape (W,).

        The draws' central interval, widened where needed to contain the estimate itself: the estimate is the
        exact posterior's model average, the draws the calibrated (tempered) one's, which can leave it outside
        where one candidate dominates the posterior."""
        E = self.spectrum(GRID_NM)
        lo, hi = posterior_interval(self.samples, E, level)
        return np.minimum(lo, E), np.maximum(hi, E)


def estimate_illuminant(band_values, camera, *, noise=None, exclude=HELD_OUT_TEST_SPECTRA,
                        methods=tuple(ILLUMINANT_METHODS), near_duplicate_deg=NEAR_DUPLICATE_DEG,
                        n_samples=N_SAMPLES, seed=0, calibrated=True, conditional=True):
    """Estimate an illuminant's spectral power distribution from its band values.

    Parameters
    ----------
    band_values : array_like of shape (K,)
        ``s_k = t ∫ E(λ) c_k(λ) dλ`` (λ in nm) for an unknown positive ``t``, e.g. the interface component of
        a highlight. Non-negative, finite, not all zero.
    camera : reflectfit.sensors.camera.Camera
        The K-band camera that measured them.
    noise : float or array of shape (K,), optional
        Relative standard deviation of the band values (one number, e.g. 0.02 for 2 %) or absolute per-band
        standard deviations (band units); default: none beyond the model floor
        (:data:`reflectfit.spectral.common.MODEL_FLOOR`).
    exclude : iterable of str, optional
        Measured spectra (and their near-duplicates) not to use as candidates; default
        :data:`HELD_OUT_TEST_SPECTRA`. ``()`` uses every measured spectrum (for real captures).
    methods : iterable of str, optional
        Which of :data:`ILLUMINANT_METHODS` to compare.
    near_duplicate_deg : float, optional
        Spectral angle (degrees, 400–700 nm) within which a measured spectrum counts as a duplicate of an
        excluded one.
    n_samples : int, optional
        Posterior draws kept on the estimate.
    seed : int, optional
        Seed of those draws.
    calibrated : bool, optional
        Calibrate the draws (:func:`.settings.interval_calibration` of the best candidate's family:
        :data:`.settings.INTERVAL_BY_GROUP`, else :data:`.settings.INTERVAL_TEMPERATURE`,
        :data:`.settings.INTERVAL_INFLATION`, :data:`.settings.INTERVAL_INFLATION_MEASURED`);
        ``False`` gives the plain Laplace posterior's. The estimate is the same either way.
    conditional : bool, optional
        With ``calibrated``: the calibration of the best candidate's family (:data:`.settings.INTERVAL_BY_GROUP`;
        default), or (``False``) the pooled one for every family — for band values whose stated noise does not
        describe their errors (the textured pipeline's highlight values, which carry no standard errors and a
        model bias of a few per cent per band): the family-conditional draws trust the noise model where a
        family fits, and cover such values less (benchmarks/RESULTS_textures.md).

    Returns
    -------
    IlluminantEstimate

    Raises
    ------
    reflectfit.errors.InputError
        Band values of the wrong length, NaN/inf, negative or all zero; unknown names in ``exclude`` or
        ``methods``.
    """
    fits, A, s, sigma = _fit_candidates(band_values, camera, noise, exclude, methods, near_duplicate_deg)
    calibration = (settings.interval_calibration(fits[0].candidate.family if conditional else None) if calibrated
                   else (1.0, 1.0, 1.0))
    return _summarise(fits, A, s, sigma, n_samples, seed, calibration)


def _fit_candidates(band_values, camera, noise, exclude, methods, near_duplicate_deg):
    """Every candidate's Laplace fit, best evidence first: ``(fits, A, s, sigma)``."""
    s = check_band_values(band_values, camera, "illuminant band values")
    methods = tuple(methods)
    unknown = set(methods) - set(ILLUMINANT_METHODS)
    if unknown or not methods:
        raise InputError(f"methods: unknown or empty ({', '.join(sorted(unknown))}); "
                         f"choose from {', '.join(ILLUMINANT_METHODS)}")
    sigma = band_sigma(s, noise)
    A = band_matrix(camera)
    measured = measured_candidates(tuple(exclude), near_duplicate_deg=near_duplicate_deg)
    from ._candidate import candidate_variants, fit_candidate

    cands = candidate_variants([c for m in methods for c in ILLUMINANT_METHODS[m](A, s, sigma, measured=measured)])

    fits = [fit_candidate(c, A, s, sigma) for c in cands]
    for f in fits:
        f.log_evidence += settings.FAMILY_LOG_PRIOR.get(f.candidate.family, 0.0)
    fits.sort(key=lambda f: -f.log_evidence)
    return fits, A, s, sigma


def _summarise(fits, A, s, sigma, n_samples, seed, calibration=(1.0, 1.0, 1.0)):
    """The estimate from the fits; ``calibration`` = (temperature, inflation, inflation of the measured and mixture
    candidates) of the draws only."""
    from scipy.stats import chi2 as chi2_dist

    logz = np.array([f.log_evidence for f in fits])
    w = np.exp(logz - logz.max())
    w /= w.sum()
    best = fits[0]
    # the posterior mean over candidates (Bayes model averaging of their MAP spectra, each fitted to the same
    # band values, so on a common scale): when two families explain the data about equally well (a Planckian
    # and a daylight behind a filter) the estimate does not jump to one of them
    keep = w >= 1e-4
    E = np.sum([wi * f.spectrum for f, wi in zip(fits, w) if wi >= 1e-4], axis=0) / w[keep].sum()
    m = A @ E
    chi2 = ((m - s) / sigma) ** 2
    rng = np.random.default_rng(seed)
    draws = []
    # the draws are calibrated (settings.interval_calibration of the best candidate's family: a temperature, an
    # inflation and, for the measured and mixture candidates, an inflation of their own); the estimate is not
    tau, g, g_measured = calibration
    wd = np.exp(tau * (logz - logz.max()))
    wd /= wd.sum()
    counts = rng.multinomial(int(n_samples), wd) if n_samples > 0 else np.zeros(len(fits), int)
    for f, n in zip(fits, counts):
        if n:
            measured = f.candidate.family in ("library", "mixture")
            draws.append(f.sample_spectra(int(n), rng, inflation=g_measured if measured else g))
    samples = np.concatenate(draws) if draws else None
    return IlluminantEstimate(
        spectrum=Spectrum(GRID_NM, np.maximum(E, 0.0), name=f"estimated illuminant ({best.candidate.family})"),
        family=best.candidate.family, parameters=dict(best.parameters, label=best.candidate.label),
        residual=float(np.linalg.norm(s - m) / np.linalg.norm(s)),
        candidates=[(f.candidate.label, float(f.log_evidence)) for f in fits],
        posterior=[(f.candidate.label, float(p)) for f, p in zip(fits, w)],
        chi2=chi2, explained=bool(chi2.sum() <= chi2_dist.ppf(0.99, s.size)), samples=samples, sigma=sigma)


def fixed_illuminant(spectrum, camera, band_values=None, *, noise=None):
    """An illuminant whose shape is given (a measured SPD or a CIE name), scaled to band values if any.

    Parameters
    ----------
    spectrum : Spectrum
        The relative SPD (any grid; put on :data:`GRID_NM`, held constant beyond its ends).
    camera : Camera
    band_values : array of shape (K,), optional
        Highlight band values; when given, E is scaled to them by weighted least squares and χ² per band is
        reported (a given shape that does not explain them is flagged ``explained = False``).
    noise : float or array, optional
        As for :func:`estimate_illuminant`.

    Returns
    -------
    IlluminantEstimate
        family ``given``, no posterior spread (``samples`` None: the shape is taken as known).
    """
    from scipy.stats import chi2 as chi2_dist

    e = np.maximum(spectrum(GRID_NM), 0.0)
    if not np.any(e[(GRID_NM >= 400) & (GRID_NM <= 700)] > 0):
        raise InputError(f"{spectrum.name}: the given illuminant is zero over 400–700 nm")
    out = IlluminantEstimate(spectrum=Spectrum(GRID_NM, e, name=f"given illuminant ({spectrum.name})"),
                             family="given", parameters={"name": spectrum.name}, residual=float("nan"))
    if band_values is not None:
        s = check_band_values(band_values, camera, "illuminant band values")
        sigma = band_sigma(s, noise)
        p = band_matrix(camera) @ e
        t = float((p / sigma) @ (s / sigma)) / float((p / sigma) @ (p / sigma))
        out.spectrum = out.spectrum.scaled(t)
        m = t * p
        out.chi2 = ((m - s) / sigma) ** 2
        out.sigma = sigma
        out.residual = float(np.linalg.norm(s - m) / np.linalg.norm(s))
        out.explained = bool(out.chi2.sum() <= chi2_dist.ppf(0.99, s.size - 1))
    return out


def _legendre_factors(degree):
    from numpy.polynomial import legendre

    x = 2.0 * (GRID_NM - GRID_NM[0]) / (GRID_NM[-1] - GRID_NM[0]) - 1.0
    return np.array([legendre.legval(x, np.eye(degree + 1)[j]) for j in range(degree + 1)]).T


def illuminant_refinement_basis(spectrum, degree=3):
    """A low-dimensional linear basis around an illuminant estimate (for the autodiff refinement).

    Columns are ``E0(λ) · P_j(x)``, ``j = 0..degree``, with ``P_j`` the Legendre polynomials of
    ``x = 2 (λ − 360 nm) / 470 nm − 1`` (−1..1 over :data:`GRID_NM`); ``E = basis @ a`` with ``a = (1, 0, …)``
    gives back ``E0``.

    Parameters
    ----------
    spectrum : Spectrum
        The estimate E0 (any grid; it is put on :data:`GRID_NM`).
    degree : int
        Highest polynomial degree (≥ 0).

    Returns
    -------
    ndarray of shape (len(GRID_NM), degree + 1)
    """
    if int(degree) < 0:
        raise InputError("degree: must be ≥ 0")
    return spectrum(GRID_NM)[:, None] * _legendre_factors(int(degree))
