"""Shared pytest fixtures for reflectfit (generic only; put module-specific fixtures in the test module).

* ``variant`` — the Mitsuba variant a test runs in. It is ``llvm_ad_spectral`` (the project's default, see
  :mod:`reflectfit._variant`) unless the test is parametrised indirectly, e.g.
  ``@pytest.mark.parametrize("variant", ["llvm_ad_spectral", "scalar_spectral"], indirect=True)``. Variants that
  are not installed are skipped. The variant that was active before the test is restored afterwards, so one test
  switching to ``scalar_spectral`` never leaks into the next.
* ``rng`` — a seeded numpy generator (the seed is fixed so that failures reproduce).
"""

import numpy as np
import pytest

import reflectfit  # noqa: F401  - selects llvm_ad_spectral and registers torrance_sparrow

DEFAULT_VARIANT = "llvm_ad_spectral"


@pytest.fixture
def variant(request):
    """Activate a Mitsuba variant (default ``llvm_ad_spectral``) with the plugin registered; restore afterwards."""
    import mitsuba as mi

    from reflectfit import set_variant

    wanted = getattr(request, "param", DEFAULT_VARIANT)
    if wanted not in mi.variants():
        pytest.skip(f"Mitsuba variant {wanted} is not installed")
    previous = mi.variant()
    set_variant(wanted)
    yield wanted
    if previous is not None and previous != mi.variant():
        set_variant(previous)


@pytest.fixture
def rng():
    """A numpy random generator with a fixed seed."""
    return np.random.default_rng(20261214)
