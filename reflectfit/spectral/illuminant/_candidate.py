"""The shared form of every illuminant candidate and its Laplace fit (see :mod:`reflectfit.spectral.laplace`).

A candidate is a positive shape ``e(x)`` with standardised parameters ``x`` (prior N(0, I); none for a fixed
measured spectrum), a smooth multiplicative correction ``exp(Φ z)`` of the log spectrum (a Gaussian process
with squared-exponential covariance, amplitude ``σ_c`` and length scale ``ℓ_c``, represented by its leading
eigenvectors ``Φ`` scaled by the square roots of their eigenvalues; ``z`` ~ N(0, I)) and a free scale
``exp(ℓ)`` (flat prior on ``ℓ``):

    E(λ) = exp(ℓ) · e(λ; x) · exp((Φ z)(λ)).

The band values are ``m = A E`` and the likelihood is Gaussian with per-band standard deviations σ.  Every
candidate therefore can reproduce the band values; how much prior mass it has to spend to do so is what its
evidence measures.

Defines :class:`Candidate`, :class:`CandidateFit`, :func:`gp_basis` and :func:`fit_candidate`.
"""

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ...spectra import GRID_NM
from ..laplace import laplace_fit

__all__ = ["Candidate", "CandidateFit", "gp_basis", "fit_candidate", "correction_variants", "envelope_variants",
           "envelope_transmission", "candidate_variants"]


@lru_cache(maxsize=32)
def gp_basis(amplitude, length_nm, *, rel_eig=1e-4, max_components=30):
    """Leading eigenvectors of the SE covariance ``σ² exp(−(λ−λ')² / 2ℓ²)`` on :data:`GRID_NM`, scaled.

    Returns an array Φ of shape (W, q) with ``Φ Φᵀ ≈`` the covariance (eigenvalues below ``rel_eig`` of the
    largest are dropped), so that ``f = Φ z`` with ``z ~ N(0, I)`` is a draw of the process.
    """
    if amplitude <= 0:
        return np.zeros((GRID_NM.size, 0))
    d = GRID_NM[:, None] - GRID_NM[None, :]
    K = amplitude ** 2 * np.exp(-0.5 * (d / length_nm) ** 2)
    w, V = np.linalg.eigh(K)
    order = np.argsort(w)[::-1]
    w, V = w[order], V[:, order]
    keep = int(min(max_components, np.count_nonzero(w > rel_eig * w[0])))
    Phi = V[:, :keep] * np.sqrt(w[:keep])
    Phi.setflags(write=False)
    return Phi


@dataclass
class Candidate:
    """One candidate spectrum family member, ready for :func:`fit_candidate`.

    Attributes
    ----------
    family : str
        Registry name of the method that made it (``planck``, ``daylight``, ``led``, ``library``, ``mixture``,
        ``smooth``).
    label : str
        Human-readable description.
    shape : callable
        ``x -> e`` of shape (W,), positive, any scale.
    x0 : list of arrays
        Starting points of ``x`` (standardised; an empty array for none).
    lower, upper : arrays
        Bounds on ``x``.
    correction : array of shape (W, q)
        Φ of the log-spectrum correction (``gp_basis``); q = 0 for none.
    log_prior : float
        ln of the prior probability of this discrete choice within all candidates.
    describe : callable
        ``x -> dict`` of physical parameters (JSON-able).
    """

    family: str
    label: str
    shape: object
    x0: list
    lower: np.ndarray
    upper: np.ndarray
    correction: np.ndarray
    log_prior: float = 0.0
    describe: object = field(default=lambda x: {})


@dataclass
class CandidateFit:
    """A fitted candidate: MAP spectrum, Laplace posterior and evidence.

    Attributes
    ----------
    candidate : Candidate
    spectrum : array of shape (W,)
        MAP E(λ) (band units per unit of ∫E c dλ).
    log_evidence : float
        Laplace log evidence (common terms dropped) plus the candidate's ``log_prior``.
    chi2 : array of shape (K,)
        Per-band ``((A E − s)/σ)²``.
    laplace : LaplaceFit
    parameters : dict
    """

    candidate: Candidate
    spectrum: np.ndarray
    log_evidence: float
    chi2: np.ndarray
    laplace: object
    parameters: dict

    def sample_spectra(self, n, rng, inflation=1.0):
        """``n`` draws of E(λ) from the Laplace posterior, its covariance times ``inflation²``; shape (n, W)."""
        c = self.candidate
        p = len(c.lower)
        lo = np.concatenate([[-np.inf], c.lower, np.full(c.correction.shape[1], -np.inf)])
        hi = np.concatenate([[np.inf], c.upper, np.full(c.correction.shape[1], np.inf)])
        U = self.laplace.samples(n, rng, lo, hi, inflation=inflation)
        return np.array([_spectrum(c, u, p) for u in U])


def correction_variants(cands):
    """The candidates with the correction's amplitude marginalised over :data:`.settings.CORRECTION_SCALES`.

    Each candidate of a family in :data:`.settings.CORRECTION_SCALED_FAMILIES` is replaced by one copy per
    factor f — its correction Φ scaled by f (the same process with f times the amplitude), its prior
    ``log_prior − ln n`` — so that the candidate's evidence is the sum over the amplitude's discrete prior.
    Others are returned as they are."""
    from dataclasses import replace

    from . import settings

    scales = tuple(settings.CORRECTION_SCALES)
    if scales == (1.0,):
        return list(cands)
    out = []
    for c in cands:
        if c.family not in settings.CORRECTION_SCALED_FAMILIES or c.correction.shape[1] == 0:
            out.append(c)
            continue
        for f in scales:
            label = c.label if f == 1.0 else f"{c.label}, correction ×{f:g}"
            out.append(replace(c, label=label, correction=c.correction * f,
                               log_prior=c.log_prior - np.log(len(scales))))
    return out


def envelope_transmission(edge_nm, width_nm):
    """A short-wavelength cut-off on :data:`GRID_NM`: the logistic ``1 / (1 + exp(−(λ − λ_c) / w))``.

    The transmission of a lamp's envelope or of a UV-blocking filter (a halogen capsule's UV-stop quartz, a
    glass bulb, window glass in front of daylight), which falls from 1 to 0 around ``λ_c`` over a few ``w``."""
    return 1.0 / (1.0 + np.exp(-(GRID_NM - float(edge_nm)) / max(float(width_nm), 1e-3)))


def envelope_variants(cands):
    """The candidates of the families in :data:`.settings.ENVELOPE_FAMILIES` with and without an envelope.

    Each such candidate is kept, and a copy is added whose shape is multiplied by
    :func:`envelope_transmission` with two more standardised parameters: the edge
    ``λ_c = μ_c + σ_c x`` (nm) and the width ``w = w₀ exp(σ_w x')`` (nm), priors N(0, 1) on x, x'
    (:data:`.settings.ENVELOPE_EDGE_NM`, :data:`.settings.ENVELOPE_WIDTH_NM`); the copy has prior probability
    :data:`.settings.ENVELOPE_PRIOR` and the original the rest, so that the family's evidence is the sum over the
    two.  Others are returned as they are; with ``ENVELOPE_FAMILIES`` empty (the default: the held-in stage refused
    the variant) the candidates are unchanged."""
    from dataclasses import replace

    from . import settings

    fams = tuple(settings.ENVELOPE_FAMILIES)
    if not fams:
        return list(cands)
    mu_c, sd_c, lo_c, hi_c = settings.ENVELOPE_EDGE_NM
    w0, sd_w, lo_w, hi_w = settings.ENVELOPE_WIDTH_NM
    out = []
    for c in cands:
        if c.family not in fams:
            out.append(c)
            continue
        p = len(c.lower)

        def shape(x, c=c, p=p):
            return c.shape(x[:p]) * envelope_transmission(mu_c + sd_c * x[p], w0 * np.exp(sd_w * x[p + 1]))

        def describe(x, c=c, p=p):
            return dict(c.describe(x[:p]), envelope_edge_nm=float(mu_c + sd_c * x[p]),
                        envelope_width_nm=float(w0 * np.exp(sd_w * x[p + 1])))

        extra_lo = np.array([(lo_c - mu_c) / sd_c, np.log(lo_w / w0) / sd_w])
        extra_hi = np.array([(hi_c - mu_c) / sd_c, np.log(hi_w / w0) / sd_w])
        out.append(replace(c, log_prior=c.log_prior + np.log1p(-settings.ENVELOPE_PRIOR)))
        out.append(replace(c, label=f"{c.label} × envelope", shape=shape, describe=describe,
                           x0=[np.concatenate([np.asarray(x0, float), [0.0, 0.0]]) for x0 in (c.x0 or [np.zeros(0)])],
                           lower=np.concatenate([c.lower, extra_lo]), upper=np.concatenate([c.upper, extra_hi]),
                           log_prior=c.log_prior + np.log(settings.ENVELOPE_PRIOR)))
    return out


def candidate_variants(cands):
    """Every candidate variant that is fitted: :func:`envelope_variants`, then :func:`correction_variants`."""
    return correction_variants(envelope_variants(cands))


def _spectrum(c, u, p):
    ell, x, z = u[0], u[1:1 + p], u[1 + p:]
    log_corr = c.correction @ z if z.size else 0.0
    return np.exp(ell + log_corr) * c.shape(x)


def fit_candidate(c, A, s, sigma):
    """MAP and Laplace evidence of candidate ``c`` for band values ``s`` (K,) with std. deviations ``sigma``.

    ``A`` is the (K, W) band matrix.  Returns a :class:`CandidateFit`.
    """
    p = len(c.lower)
    Phi = c.correction
    q = Phi.shape[1]
    K = s.size

    def resid_jac(u):
        ell, x, z = u[0], u[1:1 + p], u[1 + p:]
        e = c.shape(x)
        corr = np.exp(ell + (Phi @ z if q else 0.0))
        E = corr * e
        m = A @ E
        r = np.concatenate([(m - s) / sigma, x, z])
        J = np.zeros((K + p + q, 1 + p + q))
        J[:K, 0] = m / sigma
        if p:
            h = 1e-6 * np.maximum(1.0, np.abs(x))
            for j in range(p):
                # a backward difference at the upper end of the range: the shapes are held beyond their range
                # (e.g. daylight's table), so a forward step there would read a zero derivative
                step = -h[j] if x[j] + h[j] > c.upper[j] else h[j]
                xp = x.copy()
                xp[j] += step
                J[:K, 1 + j] = (A @ (corr * c.shape(xp)) - m) / step / sigma
            J[K:K + p, 1:1 + p] = np.eye(p)
        if q:
            J[:K, 1 + p:] = (A @ (E[:, None] * Phi)) / sigma[:, None]
            J[K + p:, 1 + p:] = np.eye(q)
        return r, J

    starts = []
    for x0 in (c.x0 or [np.zeros(0)]):
        x0 = np.asarray(x0, float)
        m0 = A @ c.shape(x0)
        t0 = float(m0 @ s) / max(float(m0 @ m0), 1e-300)
        starts.append(np.concatenate([[np.log(max(t0, 1e-300))], x0, np.zeros(q)]))
    lo = np.concatenate([[-np.inf], c.lower, np.full(q, -np.inf)])
    hi = np.concatenate([[np.inf], c.upper, np.full(q, np.inf)])
    bounded = p > 0 and (np.any(np.isfinite(c.lower)) or np.any(np.isfinite(c.upper)))
    fit = laplace_fit(resid_jac, starts, K, lower=lo if bounded else None, upper=hi if bounded else None)
    E = _spectrum(c, fit.u, p)
    return CandidateFit(c, E, fit.log_evidence + c.log_prior, fit.chi2, fit,
                        dict(c.describe(fit.u[1:1 + p]), correction_norm=float(np.linalg.norm(fit.u[1 + p:]))))
