"""Step 6 of the texture pipeline (:func:`reflectfit.pipeline.texture._denoise`) on synthetic texel arrays: a colour
ramp cut into k-means-like bands keeps its ramp, a uniform noisy region still gets (nearly) its mean colour."""

import numpy as np

from reflectfit.pipeline.texture import _denoise

K = 6
SIGMA = 0.04          # per-band texel noise (log units), as measured on the benchmark's 256×192 sphere captures


def _noisy(truth, seed):
    rng = np.random.default_rng(seed)
    return truth + SIGMA * rng.standard_normal(truth.shape), np.full(truth.shape, SIGMA ** 2)


def test_ramp_cut_into_bands_keeps_its_ramp():
    # 60 × 60 texels, log colour linear in the row (0.6 log units top to bottom in band 0, opposite sign in band
    # 5: a blend between two colours), labelled in 5 bands of 12 rows as k-means cuts a gradient
    H = W = 60
    rows = np.repeat(np.arange(H), W).astype(float)
    t = (rows - (H - 1) / 2) / (H - 1)
    truth = np.column_stack([0.6 * t * (1 - 2 * k / (K - 1)) for k in range(K)]) - 1.0
    z, nz = _noisy(truth, 0)
    labels = (rows // 12).astype(int)
    out = _denoise(z, nz, labels, np.ones((H, W), bool))
    err = np.sqrt(np.mean((out - truth) ** 2, axis=1))
    # a band's ramp spans 0.12 log units in bands 0 and 5; shrinking towards the band's mean would err by up to
    # half of that at the band edges. Bound: 95 % of texels within SIGMA / 3 (0.013) RMS over bands, the mean
    # within SIGMA / 5 (noise-limited: a 13 × 13 window's plane has noise ≈ SIGMA / 8 inside, more at the edges)
    assert np.quantile(err, 0.95) < SIGMA / 3, np.quantile(err, 0.95)
    assert np.mean(err) < SIGMA / 5, np.mean(err)
    # and no band is pulled to its mean: the fitted slope within each band is the true one within 10 %
    for b in range(5):
        s = labels == b
        slope = np.polyfit(rows[s], out[s, 0], 1)[0]
        assert abs(slope / (0.6 / (H - 1)) - 1) < 0.10, (b, slope)


def test_uniform_noisy_region_is_denoised():
    # two uniform regions (left / right halves) of different colour, noise SIGMA
    H, W = 48, 64
    cols = np.tile(np.arange(W), H)
    labels = (cols >= W // 2).astype(int)
    truth = np.where(labels[:, None] == 0, -1.2, -0.4) + 0.1 * np.arange(K)[None, :]
    z, nz = _noisy(truth, 1)
    out = _denoise(z, nz, labels, np.ones((H, W), bool))
    for c in (0, 1):
        s = labels == c
        spread_in = np.std(z[s] - truth[s])
        spread_out = np.std(out[s] - truth[s])
        # the noise falls by at least a factor 5 over the whole region, boundary and grid edges included (their
        # truncated windows dominate what is left; 6.5-9.5 measured over three noise seeds)
        assert spread_out < spread_in / 5, (c, spread_in, spread_out)
        # no bias: the region's mean error within 4 standard errors of a mean of its noisy texels
        assert np.all(np.abs(np.mean(out[s] - truth[s], axis=0)) < 4 * SIGMA / np.sqrt(s.sum()))


def test_unseen_texels_and_a_boundary_outlier():
    # a region with holes (unseen texels are simply absent from z) and one texel of another colour inside it:
    # the seen texels are denoised, the outlier keeps its value (χ² beyond OUTLIER_CHI2)
    H = W = 40
    seen = np.ones((H, W), bool)
    seen[10:14, 5:30] = False
    n = int(seen.sum())
    truth = np.full((n, K), -0.7)
    truth[500] += 0.5
    z, nz = _noisy(truth, 2)
    out = _denoise(z, nz, np.zeros(n, int), seen)
    assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(out[500], z[500])
    rest = np.arange(n) != 500
    assert np.std(out[rest] - truth[rest]) < np.std(z[rest] - truth[rest]) / 5


def test_excluded_texels_do_not_bend_their_neighbours_planes():
    # a ramp with a 6 × 6 patch raised by 0.1 (a highlight's residue in the texels' body values). Left out of the
    # planes (``exclude``), it no longer pulls the texels around it: their mean error (over the 15 × 15 ring round
    # the patch and the bands) stays below SIGMA / 10, while with the patch kept it is above 0.006 (measured
    # 0.001-0.002 and 0.008-0.010 over six noise seeds)
    H = W = 48
    rows = np.repeat(np.arange(H), W).astype(float)
    cols = np.tile(np.arange(W), H).astype(float)
    truth = np.column_stack([0.01 * rows * (1 - 2 * k / (K - 1)) for k in range(K)]) - 1.0
    patch = (np.abs(rows - 24) < 3) & (np.abs(cols - 24) < 3)
    ring = ~patch & (np.abs(rows - 24) < 8) & (np.abs(cols - 24) < 8)
    z, nz = _noisy(truth + 0.1 * patch[:, None], 3)
    labels = np.zeros(H * W, int)
    bias = {}
    for key, exclude in (("kept", None), ("left out", patch)):
        out = _denoise(z, nz, labels, np.ones((H, W), bool), exclude=exclude)
        bias[key] = np.mean(out[ring] - truth[ring])
    assert abs(bias["left out"]) < SIGMA / 10, bias
    assert bias["kept"] > 0.006, bias                          # the test sees the effect it guards against
