"""Laplace approximation of a candidate model's evidence (marginal likelihood) for band values.

A candidate illuminant or reflectance model is written in *standardised* coordinates: parameters ``u`` whose
prior is N(0, I) (a flat prior for the columns listed in ``flat``, e.g. a log scale), and a stacked residual
``r(u) = [(m(u) − s) / σ ; u_prior]`` with ``m(u)`` the model's band values, ``s`` the measured ones and ``σ``
their standard deviations.  Then ``−ln p(s, u) = ½ ‖r(u)‖² + const`` and, at the maximum a posteriori
``u*`` with Jacobian ``J`` (Gauss–Newton Hessian ``H = JᵀJ``),

    ln p(s) ≈ −½ ‖r(u*)‖² − ½ ln det H  (+ terms common to all candidates: −Σ ln σ_k − K/2 ln 2π and the
                                           flat priors' normalisation).

For a Gaussian linear model this is exact.  The posterior is approximated by N(u*, H⁻¹). A MAP on a bound of
a parameter's range (a daylight fitted to a 2856 K lamp stops at 4000 K) has its evidence corrected for the
truncation (:func:`_bound_correction`): the plain formula would credit the family with mass outside its range.

Defines :class:`LaplaceFit` and :func:`laplace_fit`.

References
----------
MacKay, D. J. C. (2003). Information Theory, Inference, and Learning Algorithms, ch. 27–28 (Laplace's method,
Occam factors). Rasmussen, C. E. & Williams, C. K. I. (2006). Gaussian Processes for Machine Learning, §3.4, §5.4.
"""

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["LaplaceFit", "laplace_fit"]


@dataclass
class LaplaceFit:
    """MAP point, its Gauss–Newton posterior covariance and the Laplace log evidence.

    Attributes
    ----------
    u : array of shape (P,)
        MAP parameters (standardised coordinates).
    cov : array of shape (P, P)
        Posterior covariance H⁻¹.
    log_evidence : float
        ``−½‖r*‖² − ½ ln det H`` (natural log; see the module docstring for the dropped common terms).
    chi2 : array of shape (K,)
        Per-band ``((m − s)/σ)²`` at the MAP.
    """

    u: np.ndarray
    cov: np.ndarray
    log_evidence: float
    chi2: np.ndarray

    def samples(self, n, rng, lower=None, upper=None, inflation=1.0):
        """``n`` draws of ``u`` from N(u*, inflation² · H⁻¹), clipped to the bounds; array of shape (n, P)."""
        L = np.linalg.cholesky(self.cov + 1e-12 * np.eye(self.u.size))
        draws = self.u + float(inflation) * (rng.standard_normal((n, self.u.size)) @ L.T)
        if lower is not None:
            draws = np.clip(draws, lower, upper)
        return draws


def laplace_fit(resid_jac, u0_list, n_data, *, lower=None, upper=None):
    """MAP by trust-region least squares (scipy) from several starts, then the Laplace evidence.

    Parameters
    ----------
    resid_jac : callable
        ``u -> (r, J)``: the stacked standardised residual (first ``n_data`` entries: the data) and its
        Jacobian.
    u0_list : list of arrays
        Starting points; the lowest cost wins.
    n_data : int
        Number of data residuals at the top of ``r``.
    lower, upper : arrays, optional
        Bounds on ``u``.

    Returns
    -------
    LaplaceFit
    """
    from scipy.optimize import least_squares

    best = None
    bounds = (-np.inf, np.inf) if lower is None else (lower, upper)
    for u0 in u0_list:
        u0 = np.asarray(u0, float)
        if lower is not None:
            u0 = np.clip(u0, lower + 1e-9, upper - 1e-9)
        sol = least_squares(lambda u: resid_jac(u)[0], u0, jac=lambda u: resid_jac(u)[1], bounds=bounds,
                            method="trf", x_scale=1.0, max_nfev=200, xtol=1e-10, ftol=1e-12, gtol=1e-10)
        if best is None or sol.cost < best.cost:
            best = sol
    r, J = resid_jac(best.x)
    H = J.T @ J
    sign, logdet = np.linalg.slogdet(H)
    if sign <= 0 or not np.isfinite(logdet):
        H = H + 1e-9 * np.eye(H.shape[0])
        sign, logdet = np.linalg.slogdet(H)
    cov = np.linalg.inv(H)
    log_z = float(-0.5 * r @ r - 0.5 * logdet)
    if lower is not None:
        log_z += _bound_correction(best.x, r, J, cov, np.asarray(lower, float), np.asarray(upper, float))
    return LaplaceFit(best.x, 0.5 * (cov + cov.T), log_z, r[:n_data] ** 2)


def _bound_correction(u, r, J, cov, lower, upper, tol=1e-6):
    """Correction of the Laplace log evidence for coordinates whose MAP lies on a bound.

    Along such a coordinate (the others at their conditional optimum) the negative log posterior is
    ``f_b + g t + ½ h t²`` with ``g`` the gradient at the bound, pointing out of the feasible side, and
    ``h = 1 / cov_jj`` the profile curvature; the Gaussian of the plain Laplace formula counts the infeasible
    side's mass and ignores that the posterior still rises towards the bound. Integrating over the feasible side
    only gives ``ln Z = ln Z_Laplace + a²/2 + ln Φ(−a)`` with ``a = |g| / √h`` (−ln 2 when the gradient vanishes;
    about −ln(a √(2π)) when the family's best member lies well beyond its range). Summed over the bounded
    coordinates (independently, an approximation).
    """
    from scipy.special import log_ndtr

    grad = J.T @ r
    out = 0.0
    for j in np.flatnonzero(np.isfinite(lower) | np.isfinite(upper)):
        at_lower = bool(np.isfinite(lower[j]) and u[j] - lower[j] <= tol * max(1.0, abs(float(lower[j]))))
        at_upper = bool(np.isfinite(upper[j]) and upper[j] - u[j] <= tol * max(1.0, abs(float(upper[j]))))
        if not (at_lower or at_upper):
            continue
        outward = -grad[j] if at_upper else grad[j]          # > 0: the posterior rises beyond the bound
        a = max(float(outward), 0.0) * math.sqrt(max(float(cov[j, j]), 0.0))
        out += 0.5 * a * a + float(log_ndtr(-a))
    return out
