"""Lamp technologies as Gaussian populations: the principal components of the measured lamps of one technology.

A lamp in no library is still usually *of a known technology*: a new fluorescent tube has the mercury lines at
405, 436, 546 and 578 nm and rare-earth phosphor lines near 490, 545 and 611 nm; a new metal-halide or sodium lamp
shares its family's lines; a new LED has a pump and broad phosphor or colour-chip bands.  Six band values cannot
place those lines, but the *population* of measured lamps of that technology says how band values and lines go
together.  For each technology ``t`` (:func:`reflectfit.spectral.illuminant.library.technology`) with enough
measured candidates, the candidate is the Gaussian model fitted to them (each normalised to unit mean over
400–700 nm):

    e(λ; x) = softplus(μ_t(λ) + Σ_j x_j σ_j v_j(λ)),   x_j ~ N(0, 1),

with the population mean μ_t, the leading :data:`~.settings.STATISTICAL_COMPONENTS` principal directions
``v_j`` and their standard deviations ``σ_j`` (scaled by :data:`~.settings.STATISTICAL_PRIOR_SCALE`), and the
softplus (of scale 1 % of the mean level) keeping the spectrum positive.  Under this prior the MAP spectrum is
the Wiener (linear minimum mean-square error) estimate of the lamp from its band values, up to the positivity
map and the shared smooth correction of :mod:`._candidate`; its evidence says whether the technology explains
the band values.

The population is built from the *current* measured candidates, so a lamp held out (with its near-duplicates)
is also out of its technology's statistics.  Prior probability: the family shares one unit of prior mass
among its technologies, like ``library`` among its spectra.

Defines :func:`candidates` and :func:`population`.
"""

from functools import lru_cache

import numpy as np

from ...spectra import GRID_NM
from ..common import VISIBLE
from ._candidate import Candidate, gp_basis
from .library import technology
from . import settings

__all__ = ["candidates", "population", "TECHNOLOGIES"]

#: Technologies modelled as populations (the classes of :func:`technology` other than ``other``).
TECHNOLOGIES = ("fluorescent", "discharge", "led", "filament")

#: Fewest measured spectra for a technology to get a population candidate.
MIN_MEMBERS = 4

#: Softplus scale relative to the population mean level (unit mean over 400–700 nm).
SOFTPLUS_SCALE = 0.01


def _softplus(y, h):
    return h * np.logaddexp(0.0, y / h)


@lru_cache(maxsize=64)
def _population(names, components, prior_scale):
    from .library import all_measured

    allm = all_measured()
    X = np.array([allm[n] / np.mean(allm[n][VISIBLE]) for n in names])
    mu = X.mean(axis=0)
    _, sv, Vt = np.linalg.svd(X - mu, full_matrices=False)
    k = int(min(components, len(names) - 1, np.count_nonzero(sv > 1e-9 * sv[0])))
    B = (Vt[:k].T * (sv[:k] / np.sqrt(max(len(names) - 1, 1)))) * prior_scale
    mu.setflags(write=False)
    B.setflags(write=False)
    return mu, B


def population(measured, tech, *, components=None, prior_scale=None):
    """Mean and scaled principal directions of technology ``tech`` among ``measured`` (dict name -> spectrum).

    Returns ``(mu, B)``, arrays of shape (W,) and (W, k) (``k`` ≤ components; ``e = mu + B x``), or ``None``
    when fewer than :data:`MIN_MEMBERS` measured spectra are of that technology.
    """
    names = tuple(sorted(n for n in measured if technology(n) == tech))
    if len(names) < MIN_MEMBERS:
        return None
    comps = settings.STATISTICAL_COMPONENTS if components is None else components
    scale = settings.STATISTICAL_PRIOR_SCALE if prior_scale is None else prior_scale
    return _population(names, int(comps), float(scale))


def candidates(A, s, sigma, *, measured, **_):
    """One candidate (family ``statistical``) per technology with enough measured spectra."""
    pops = [(t, population(measured, t)) for t in TECHNOLOGIES]
    pops = [(t, p) for t, p in pops if p is not None]
    if not pops:
        return []
    Phi = gp_basis(settings.CORRECTION_AMPLITUDE, settings.CORRECTION_LENGTH_NM)
    out = []
    for tech, (mu, B) in pops:
        k = B.shape[1]

        def shape(x, mu=mu, B=B):
            return _softplus(mu + B @ x, SOFTPLUS_SCALE) if x.size else _softplus(mu, SOFTPLUS_SCALE)

        out.append(Candidate(
            family="statistical", label=f"{tech} lamps (principal components)", shape=shape,
            x0=[np.zeros(k)], lower=np.full(k, -np.inf), upper=np.full(k, np.inf), correction=Phi,
            log_prior=-np.log(len(pops)),
            describe=lambda x, tech=tech, k=k: {"technology": tech, "components": k}))
    return out
