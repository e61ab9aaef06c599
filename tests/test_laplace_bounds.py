"""The Laplace evidence of a MAP on a bound (reflectfit.spectral.laplace._bound_correction).

For a linear Gaussian model the truncated integral is known in closed form, so the corrected Laplace evidence must
equal it to quadrature accuracy (the integral below is evaluated by the trapezoidal rule on 200 001 points over
±12 posterior standard deviations: error < 1e-8 in ln Z); an inactive bound leaves the plain formula, and a
one-sided bound far from the MAP adds nothing. Known approximation, not tested: a MAP a hair inside its bound
(the unconstrained optimum exactly at it) is treated as interior, so its evidence keeps the plain formula's
excess of up to ln 2.
"""

import math

import numpy as np
import pytest

from reflectfit.spectral.laplace import laplace_fit

SIGMA = 0.5


def _model(s):
    """One parameter θ with prior N(0, 1) and one datum s = θ + N(0, σ²): r = [(θ − s)/σ, θ]."""
    def resid_jac(u):
        r = np.array([(u[0] - s) / SIGMA, u[0]])
        return r, np.array([[1.0 / SIGMA], [1.0]])
    return resid_jac


def _exact_log_z(s, lower, upper):
    """ln ∫_lower^upper exp(−½ ‖r(θ)‖²) dθ − ½ ln 2π (the normalisation laplace_fit's formula uses)."""
    h = 1.0 / SIGMA ** 2 + 1.0
    mu = (s / SIGMA ** 2) / h
    lo, hi = max(lower, mu - 12 / math.sqrt(h)), min(upper, mu + 12 / math.sqrt(h))
    t = np.linspace(lo, hi, 200001)
    f = np.exp(-0.5 * (((t - s) / SIGMA) ** 2 + t ** 2))
    return math.log(np.trapezoid(f, t)) - 0.5 * math.log(2 * math.pi)


@pytest.mark.parametrize("s, upper", [(2.0, 0.5), (2.0, 1.0), (2.0, 1.5), (-1.0, 2.0)])
def test_a_map_on_the_upper_bound_gets_the_truncated_evidence(s, upper):
    """The unconstrained optimum (s/σ²)/(1/σ²+1) = 1.6 for s = 2 lies beyond the bounds 0.5, 1.0, 1.5 (the plain
    formula is off by 1.94 / 1.51 / 0.86 in ln Z there); for s = −1 the bound is inactive. Agreement to 2e-3 (the
    optimiser stops within ~1e-5 of the bound)."""
    fit = laplace_fit(_model(s), [np.array([0.0])], 1, lower=np.array([-10.0]), upper=np.array([upper]))
    assert fit.u[0] == pytest.approx(min(upper, (s / SIGMA ** 2) / (1 / SIGMA ** 2 + 1)), abs=1e-4)
    assert fit.log_evidence == pytest.approx(_exact_log_z(s, -10.0, upper), abs=2e-3)


def test_an_inactive_or_one_sided_far_bound_changes_nothing():
    """Bounds far from the MAP (and a lower bound with no upper one) give the plain Laplace value, exact here."""
    s = 1.0
    plain = laplace_fit(_model(s), [np.array([0.0])], 1)
    far = laplace_fit(_model(s), [np.array([0.0])], 1, lower=np.array([-20.0]), upper=np.array([20.0]))
    one_sided = laplace_fit(_model(s), [np.array([0.0])], 1, lower=np.array([-20.0]), upper=np.array([np.inf]))
    exact = _exact_log_z(s, -np.inf, np.inf)
    for f in (plain, far, one_sided):
        assert f.log_evidence == pytest.approx(exact, abs=1e-6)
