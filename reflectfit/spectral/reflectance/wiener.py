"""Locally weighted Wiener (MAP) estimation of a surface reflectance under a given illuminant.

The body component gives ``b_k = t · ∫ E(λ) S(λ) c_k(λ) dλ`` with an unknown positive scale ``t``.

1. Every training reflectance R_i is seen through the camera under E (``p_i = G R_i``, ``G = A·diag(E)``),
   scaled to the band values by least squares (``a_i``) and ranked by its relative residual
   ``‖b − a_i p_i‖ / ‖b‖``.
2. The nearest training spectra (:data:`NEIGHBOURS`, weighted by a Gaussian kernel in that residual) give a
   local mean μ and covariance C of ``a_i R_i`` (plus a small ridge), divided by the neighbours' typical scale
   (the weighted geometric mean of ``a_i``) so that the estimate has a plausible absolute level.
3. Under that Gaussian prior and Gaussian band noise N the posterior of S is Gaussian with mean
   ``μ + C Gᵀ (G C Gᵀ + N)⁻¹ (y − G μ)`` and covariance ``C − C Gᵀ (G C Gᵀ + N)⁻¹ G C``; if the mean leaves 0..1
   by more than 0.01 the same objective, plus a second-difference smoothness term, is solved with the bounds
   0 ≤ S ≤ 1 (``scipy.optimize.lsq_linear``).
4. The innovation ``r = y − G μ`` has, under that prior, the covariance ``M = G C Gᵀ + N``; its normalised
   square ``s² = rᵀ M⁻¹ r / K`` is the maximum-likelihood factor of a common scale of C and N (the a-posteriori
   variance factor of least squares).  s² ≫ 1 says that even the nearest training spectra do not explain b:
   the local prior is too narrow for this surface.  It is returned for the calibration of the posterior draws
   (:data:`reflectfit.spectral.reflectance.INTERVAL_INFLATION`); it does not change the estimate.

Defines :func:`local_posterior`, :data:`NEIGHBOURS`.

References
----------
Shen, H.-L., Cai, P.-Q., Shao, S.-J. & Xin, J. H. (2007). Reflectance reconstruction for multispectral imaging
by adaptive Wiener estimation. Optics Express 15(23), 15545–15554.
Pratt, W. K. & Mancill, C. E. (1976). Spectral estimation techniques for the spectral calibration of a color
image scanner. Applied Optics 15(1), 73–75.
"""

import numpy as np

__all__ = ["local_posterior", "NEIGHBOURS"]

#: Training spectra in the local statistics: chosen by tools/fit_reflectance_settings.py (held-in Munsell and
#: TM-30 sets left out in turn, synthetic spectra of a training seed, held-in lamps; mean ΔE00 under D65:
#: 50 → 0.748, 150 → 0.661, 400 → 0.622, all → 0.623; the ridge 1e-6…1e-4 changed it by < 0.011).
NEIGHBOURS = 400
_RIDGE = 1e-5             # added to the local covariance (reflectance², per wavelength)
_SMOOTH = 2e-3            # weight of the second-difference prior (relative to the covariance prior)
_BOUND_TOL = 0.01         # an unconstrained estimate this far outside 0..1 is redone with the bounds


def _second_difference(W):
    return np.diff(np.eye(W), 2, axis=0)


def local_posterior(b, sigma_b, G, basis, *, neighbours=None, bounded=True):
    """Posterior mean and covariance of S for band values ``b`` (K,) with std. deviations ``sigma_b`` (K,).

    Parameters
    ----------
    b, sigma_b : arrays of shape (K,)
        Band values and their standard deviations (band units).
    G : array of shape (K, W)
        ``A · diag(E)``: band values of a reflectance under the illuminant.
    basis : ReflectanceBasis
    neighbours : int, optional
        Training spectra in the local statistics (default :data:`NEIGHBOURS`).
    bounded : bool
        Redo an out-of-bounds mean with the bounds 0 ≤ S ≤ 1.

    Returns
    -------
    (S, cov, level, s2): the MAP reflectance (W,), the posterior covariance (W, W) (reflectance²), the scale
    ``level`` (band units per unit reflectance under G) that relates them to ``b``, and the variance factor
    ``s2 = rᵀ M⁻¹ r / K`` of the innovation (dimensionless, ≈ 1 when the local prior explains b).
    """
    from scipy.optimize import lsq_linear

    neighbours = NEIGHBOURS if neighbours is None else neighbours
    R = basis.spectra()
    P = (G @ basis.mean)[None, :] + basis.coefficients @ (G @ basis.components).T   # (N, K) = R Gᵀ
    a = (P @ b) / np.maximum(np.einsum("ij,ij->i", P, P), 1e-300)
    err = np.linalg.norm(b[None, :] - a[:, None] * P, axis=1) / np.linalg.norm(b)
    err[a <= 0] = np.inf
    k = int(min(max(neighbours, 2), R.shape[0]))
    idx = np.argpartition(err, k - 1)[:k]
    rel = float(np.median(sigma_b / np.maximum(np.abs(b), 1e-300)))
    h = max(float(np.median(err[idx])), rel, 1e-6)
    w = np.exp(-0.5 * (err[idx] / h) ** 2)
    w /= w.sum()
    level = float(np.exp(np.sum(w * np.log(a[idx]))))
    X = R[idx] * (a[idx] / level)[:, None]
    mu = w @ X
    dX = X - mu
    C = (dX * w[:, None]).T @ dX + _RIDGE * np.eye(R.shape[1])
    y = b / level
    sd = np.maximum(sigma_b / level, 1e-6 * np.abs(y).max())
    CGt = C @ G.T
    M = G @ CGt + np.diag(sd ** 2)
    gain = np.linalg.solve(M, CGt.T).T                    # C Gᵀ M⁻¹
    innovation = y - G @ mu
    S = mu + gain @ innovation
    cov = C - gain @ CGt.T
    s2 = float(innovation @ np.linalg.solve(M, innovation)) / y.size
    if bounded and (S.min() < -_BOUND_TOL or S.max() > 1.0 + _BOUND_TOL):
        evals, evecs = np.linalg.eigh(C)
        Ci_half = (evecs / np.sqrt(np.maximum(evals, _RIDGE))).T
        D = _second_difference(R.shape[1]) * np.sqrt(_SMOOTH / _RIDGE)
        Mls = np.vstack([G / sd[:, None], Ci_half, D])
        rhs = np.concatenate([y / sd, Ci_half @ mu, np.zeros(D.shape[0])])
        S = lsq_linear(Mls, rhs, bounds=(0.0, 1.0), method="bvls").x
    return S, 0.5 * (cov + cov.T), level, s2
