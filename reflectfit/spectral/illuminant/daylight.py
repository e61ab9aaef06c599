"""CIE daylight on the daylight locus, CCT 4000–25000 K (``colour.temperature.CCT_to_xy_CIE_D`` and
``colour.sd_CIE_illuminant_D_series``).

One shape parameter, the reciprocal CCT (mired), prior N(150, 60²) mired truncated to 40–250 mired; the
spectra are tabulated on 211 mired values and interpolated linearly.  Defines :func:`candidates` and
:func:`daylight_spectrum`.

References
----------
CIE 015:2018 Colorimetry, 4th ed., §4.1 (CIE daylight).
"""

from functools import lru_cache

import numpy as np

from ...spectra import GRID_NM
from ._candidate import Candidate, gp_basis
from .planck import grid_start_mired
from . import settings

__all__ = ["candidates", "daylight_spectrum"]

_MU, _SD, _LO, _HI = 150.0, 60.0, 1e6 / 25000.0, 1e6 / 4000.0


@lru_cache(maxsize=1)
def _table():
    import colour

    from ...colorimetry import from_sd
    from colour.temperature import CCT_to_xy_CIE_D

    mireds = np.linspace(_LO, _HI, 211)
    rows = []
    for m in mireds:
        sd = colour.sd_CIE_illuminant_D_series(CCT_to_xy_CIE_D(1e6 / m))
        v = from_sd(sd)(GRID_NM)
        rows.append(v / v.max())
    return mireds, np.array(rows)


def daylight_spectrum(cct_K):
    """Relative CIE daylight (peak 1) at ``cct_K`` (K) on :data:`GRID_NM` (4000–25000 K, clipped)."""
    mireds, table = _table()
    m = np.clip(1e6 / float(cct_K), mireds[0], mireds[-1])
    i = int(np.clip(np.searchsorted(mireds, m) - 1, 0, mireds.size - 2))
    f = (m - mireds[i]) / (mireds[i + 1] - mireds[i])
    return (1 - f) * table[i] + f * table[i + 1]


def candidates(A, s, sigma, **_):
    """The daylight candidate for band values ``s`` (list of one :class:`Candidate`)."""
    m0 = grid_start_mired(lambda m: daylight_spectrum(1e6 / m), A, s, sigma, _LO, _HI)
    return [Candidate(
        family="daylight", label="daylight", shape=lambda x: daylight_spectrum(1e6 / (_MU + _SD * x[0])),
        x0=[np.array([(m0 - _MU) / _SD])], lower=np.array([(_LO - _MU) / _SD]),
        upper=np.array([(_HI - _MU) / _SD]),
        correction=gp_basis(settings.CORRECTION_AMPLITUDE, settings.CORRECTION_LENGTH_NM),
        describe=lambda x: {"cct_K": float(1e6 / (_MU + _SD * x[0]))})]
