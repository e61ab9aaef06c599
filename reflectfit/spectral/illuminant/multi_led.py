"""Multi-primary (colour-mixing) LEDs: three or four narrow emitters, no phosphor.

    E(λ) = Σ_j h_j exp(−(λ − μ_j)² / 2 s_j²),   s_j = FWHM_j / (2 √(2 ln 2))

RGB luminaires (and RGBA ones with an amber emitter) make white from direct-emission chips: InGaN blue and
green, AlGaInP amber and red.  Their spectra are a few bands of 15–40 nm FWHM whose positions depend on the
chips chosen — unlike a phosphor LED (:mod:`.led`) they have no broad band, and unlike a fluorescent lamp their
lines are not at fixed wavelengths.  Parameters (standardised, prior N(0, 1) each; physical prior mean, sd and
range):

=========  ====================  ======================
emitter    peak (nm)             FWHM (nm)
=========  ====================  ======================
blue       N(462, 10²), 440–485  N(22, 5²), 12–40
green      N(530, 15²), 495–570  N(33, 8²), 15–55
amber      N(592, 6²), 580–605   N(16, 4²), 10–30
red        N(625, 12²), 600–660  N(18, 5²), 10–35
=========  ====================  ======================

and the ln of each height relative to the blue one, N(0, 1²) in ±ln 20.  The blue and green InGaN emitters
broaden and move with indium content (FWHM 20–25 nm blue, 30–40 nm green), AlGaInP reds and ambers are
narrower (15–20 nm); these are device-physics values, not fitted to any lamp.  Two candidates: ``led (RGB)``
(blue, green, red) and ``led (RGBA)`` (with amber).  Both carry the common smooth correction
(:mod:`._candidate`).

Defines :func:`candidates` and :data:`EMITTERS`.

References
----------
Schubert, E. F. (2006). Light-Emitting Diodes, 2nd ed., ch. 12 (emission spectra) and ch. 21 (white LEDs by
colour mixing).
"""

import numpy as np

from ...spectra import GRID_NM
from ._candidate import Candidate, gp_basis
from . import settings

__all__ = ["candidates", "EMITTERS"]

#: Emitters: name, (peak mean, sd, low, high), (FWHM mean, sd, low, high), in nm.
EMITTERS = {
    "blue": ((462.0, 10.0, 440.0, 485.0), (22.0, 5.0, 12.0, 40.0)),
    "green": ((530.0, 15.0, 495.0, 570.0), (33.0, 8.0, 15.0, 55.0)),
    "amber": ((592.0, 6.0, 580.0, 605.0), (16.0, 4.0, 10.0, 30.0)),
    "red": ((625.0, 12.0, 600.0, 660.0), (18.0, 5.0, 10.0, 35.0)),
}

_LN_RATIO = (0.0, 1.0, -np.log(20.0), np.log(20.0))
_FWHM_TO_SIGMA = 1.0 / (2.0 * np.sqrt(2.0 * np.log(2.0)))


def _candidate(names, label):
    params = []
    for n in names:
        peak, fwhm = EMITTERS[n]
        params += [(f"{n}_peak_nm", *peak), (f"{n}_fwhm_nm", *fwhm)]
    params += [(f"ln_{n}_ratio", *_LN_RATIO) for n in names[1:]]
    mu, sd = np.array([p[1] for p in params]), np.array([p[2] for p in params])
    lo, hi = (np.array([p[3] for p in params]) - mu) / sd, (np.array([p[4] for p in params]) - mu) / sd
    k = len(names)

    def shape(x):
        p = mu + sd * x
        peaks, fwhm = p[0:2 * k:2], p[1:2 * k:2]
        h = np.exp(np.concatenate([[0.0], p[2 * k:]]))
        g = np.exp(-0.5 * ((GRID_NM[:, None] - peaks[None, :]) / (fwhm * _FWHM_TO_SIGMA)[None, :]) ** 2)
        return g @ h + 1e-6

    # starts: the prior mean, and the green or the red emitter dominant (the two common ways six bands are
    # explained by a white mixed from narrow lines)
    starts = [np.zeros(mu.size)]
    for n, r in (("green", 2.0), ("red", 2.0), ("green", 0.5)):
        if n in names[1:]:
            x0 = np.zeros(mu.size)
            j = 2 * k + names[1:].index(n)
            x0[j] = (np.log(r) - mu[j]) / sd[j]
            starts.append(x0)
    return Candidate(family="multi_led", label=label, shape=shape, x0=starts, lower=lo, upper=hi,
                     correction=gp_basis(settings.CORRECTION_AMPLITUDE, settings.CORRECTION_LENGTH_NM),
                     describe=lambda x: {name: float(v) for (name, *_), v in zip(params, mu + sd * x)})


def candidates(A, s, sigma, **_):
    """The multi-primary LED candidates, RGB and RGBA (list of :class:`Candidate`)."""
    return [_candidate(("blue", "green", "red"), "led (RGB)")]
