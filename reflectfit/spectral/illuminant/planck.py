"""Planckian radiators, CCT 1500–25000 K (Planck's law, ``colour.colorimetry.planck_law``).

One shape parameter, the reciprocal colour temperature in MK⁻¹ (mired), with a broad Gaussian prior
N(300, 170²) mired truncated to 40–667 mired.  Defines :func:`candidates` and :func:`planck_spectrum`.

References
----------
CIE 015:2018 Colorimetry, 4th ed., §4.1 (Planckian radiator).
"""

import numpy as np

from ...spectra import GRID_NM
from ._candidate import Candidate, gp_basis
from . import settings

__all__ = ["candidates", "planck_spectrum", "grid_start_mired"]

_MU, _SD, _LO, _HI = 300.0, 170.0, 1e6 / 25000.0, 1e6 / 1500.0


def planck_spectrum(cct_K):
    """Relative spectral radiance (peak 1) of a Planckian radiator at ``cct_K`` (K) on :data:`GRID_NM`."""
    from colour.colorimetry import planck_law

    v = np.asarray(planck_law(GRID_NM * 1e-9, float(cct_K)), float).ravel()
    return v / v.max()


def grid_start_mired(shape_of_mired, A, s, sigma, lo, hi):
    best, best_x = np.inf, None
    for m in np.linspace(lo, hi, 40):
        p = A @ shape_of_mired(m)
        t = float(p @ (s / sigma ** 2)) / float(p @ (p / sigma ** 2))
        c = float(np.sum(((s - t * p) / sigma) ** 2))
        if c < best:
            best, best_x = c, m
    return best_x


def candidates(A, s, sigma, **_):
    """The Planck candidate for band values ``s`` (list of one :class:`Candidate`)."""
    m0 = grid_start_mired(lambda m: planck_spectrum(1e6 / m), A, s, sigma, _LO, _HI)
    return [Candidate(
        family="planck", label="planck", shape=lambda x: planck_spectrum(1e6 / (_MU + _SD * x[0])),
        x0=[np.array([(m0 - _MU) / _SD])], lower=np.array([(_LO - _MU) / _SD]),
        upper=np.array([(_HI - _MU) / _SD]),
        correction=gp_basis(settings.CORRECTION_AMPLITUDE, settings.CORRECTION_LENGTH_NM),
        describe=lambda x: {"cct_K": float(1e6 / (_MU + _SD * x[0]))})]
