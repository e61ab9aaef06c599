"""The textured pipeline's pixel-noise model (reflectfit.pipeline.texture._noise_model): one var = a m + b for all
bands by default, one per band with the experimental ``PER_BAND_NOISE`` (benchmarks/RESULTS_textures.md,
"Per-band noise of the bench captures")."""

import numpy as np
import pytest

import reflectfit.pipeline.texture as T


def _residuals(a_k, b, n_seg=3000, per=8, seed=0):
    """Segments of ``per`` pixels with a constant true value per band and Gaussian noise var = a_k m + b; the
    residuals about each segment's mean (what the segment fit leaves)."""
    rng = np.random.default_rng(seed)
    K = len(a_k)
    level = rng.uniform(0.5, 5.0, size=(n_seg, 1, K)) * np.ones((1, per, 1))
    M = level + rng.normal(size=level.shape) * np.sqrt(np.asarray(a_k) * level + b)
    r = M - M.mean(axis=1, keepdims=True)
    seg = np.repeat(np.arange(n_seg), per)
    return M.reshape(-1, K), r.reshape(-1, K), seg


def test_shared_model_recovers_a_common_sensor():
    M, r, seg = _residuals([0.002] * 6, 5e-4)
    a, b = T._noise_model(M, r, seg)
    assert np.ndim(a) == 0
    assert a == pytest.approx(0.002, rel=0.08)            # 48000 values: the binned-median fit's scatter is ≈ 2 %


def test_per_band_model_follows_each_band(monkeypatch):
    a_true = np.array([0.004, 0.002, 0.002, 0.002, 0.003, 0.008])   # an edge band 4× the inner ones
    M, r, seg = _residuals(a_true, 5e-4, seed=1)
    a_shared, _ = T._noise_model(M, r, seg)
    monkeypatch.setattr(T, "PER_BAND_NOISE", True)
    a, b = T._noise_model(M, r, seg)
    assert np.shape(a) == (6,) and np.shape(b) == (6,)
    np.testing.assert_allclose(a, a_true, rtol=0.12)       # 8000 values per band: scatter ≈ 4 %
    # the shared model cannot: it is off by more than 40 % in the last band
    assert abs(a_shared / a_true[-1] - 1) > 0.4
