"""The generic nonparametric candidate: a Gaussian-process prior on ln E(λ), and the minimum-curvature baseline.

``smooth``: ln E(λ) = ℓ + f(λ) with f a zero-mean Gaussian process of squared-exponential covariance
(amplitude :data:`~.settings.SMOOTH_AMPLITUDE`, length scale :data:`~.settings.SMOOTH_LENGTH_NM`) — positive by
construction, as smooth as the prior says, and able to reproduce any positive band values.  It is the candidate
that explains a lamp that is in no family and no library (a filtered lamp, a mixture, a new LED).

:func:`minimum_curvature` is the honest baseline every benchmark compares against: the spectrum of least
squared second difference through the band values (equality-constrained least squares, clipped at 0).

Defines :func:`candidates` and :func:`minimum_curvature`.

References
----------
Rasmussen, C. E. & Williams, C. K. I. (2006). Gaussian Processes for Machine Learning, ch. 2, 5.
"""

import numpy as np

from ...spectra import GRID_NM
from ._candidate import Candidate, gp_basis
from . import settings

__all__ = ["candidates", "minimum_curvature"]


def candidates(A, s, sigma, **_):
    """The smooth candidate: a list of one :class:`Candidate` (no shape parameters), or one per length scale of
    the hyperprior :data:`~.settings.SMOOTH_LENGTH_SCALES`, each with prior weight 1 / n."""
    ones = np.ones(GRID_NM.size)
    scales = tuple(settings.SMOOTH_LENGTH_SCALES)
    out = []
    for f in scales:
        length = settings.SMOOTH_LENGTH_NM * f
        out.append(Candidate(family="smooth", label="smooth (Gaussian process on ln E)" + (
                                 "" if len(scales) == 1 else f", length {length:g} nm"),
                             shape=lambda x: ones, x0=[np.zeros(0)], lower=np.zeros(0), upper=np.zeros(0),
                             correction=gp_basis(settings.SMOOTH_AMPLITUDE, length),
                             log_prior=-float(np.log(len(scales))),
                             describe=lambda x, length=length: {"amplitude": settings.SMOOTH_AMPLITUDE,
                                                                "length_nm": length}))
    return out


def minimum_curvature(A, s):
    """The spectrum E on :data:`GRID_NM` that minimises ‖D² E‖² subject to ``A E = s``, clipped at 0.

    Parameters
    ----------
    A : array of shape (K, W)
        Band matrix (:func:`reflectfit.spectral.common.band_matrix`).
    s : array of shape (K,)
        Band values.

    Returns
    -------
    array of shape (W,)
    """
    W = A.shape[1]
    D = np.diff(np.eye(W), 2, axis=0)
    Q = D.T @ D + 1e-10 * np.eye(W)
    K = A.shape[0]
    M = np.block([[Q, A.T], [A, np.zeros((K, K))]])
    sol = np.linalg.solve(M, np.concatenate([np.zeros(W), np.asarray(s, float)]))
    return np.maximum(sol[:W], 0.0)
