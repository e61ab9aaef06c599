"""The fill of unseen texels (reflectfit.pipeline.texture_fill): the cross-validated choice of the fade length L on
synthetic texel arrays (no rendering), and the fill itself."""

import math

import numpy as np
import pytest

from reflectfit.pipeline.texture_fill import FillRule, choose_fill, fill_unseen

H, W = 120, 200
WL = np.arange(380.0, 781.0, 10.0)


def _seen_left(cols=110):
    """Seen: the left ``cols`` columns (as a cylinder's front); unseen: the strip to the right."""
    m = np.zeros((H, W), bool)
    m[:, :cols] = True
    return m


def _spectra(levels):
    """Reflectances (…, C): a grey level times a tilt, so that the texels differ in lightness and in hue."""
    tilt = 0.6 + 0.4 * (WL - 380.0) / 400.0
    return np.asarray(levels, float)[..., None] * tilt


@pytest.mark.parametrize("wavelengths", [WL, None], ids=["lab", "plain"])
def test_random_texture_chooses_the_mean(wavelengths):
    """Independent random texels: nothing is correlated beyond a texel, so the best prediction is the mean — the
    cross-validation gives the nearest texel a weight w(d) ≤ e^(−1) from the first held-out distance (d = 1) on,
    and its predicted error for the unseen texels is within 5 % of the mean's and below the nearest texel's by a
    factor ≥ 1.5 (≈ 2 in theory: the nearest texel's error is the difference of two independent draws)."""
    rng = np.random.default_rng(4)
    values = _spectra(rng.uniform(0.05, 0.9, (H, W)))
    rule = choose_fill(values, _seen_left(), wavelengths_nm=wavelengths)
    assert rule.name in ("mean", "blend") and np.all(rule.weight(np.arange(1.0, 90.0)) <= math.exp(-1)), \
        rule.summary()
    err = rule.cross_validation["expected_error"]
    assert err["chosen"] <= 1.05 * err["mean"] and err["nearest"] >= 1.5 * err["mean"], err


@pytest.mark.parametrize("wavelengths", [WL, None], ids=["lab", "plain"])
def test_texture_constant_along_the_unseen_direction_chooses_the_nearest(wavelengths):
    """Rows of random colours, each constant along u, the unseen strip to the right: the nearest seen texel is exact,
    so the cross-validation chooses L = ∞, and the fill reproduces the truth in the unseen strip (to float
    rounding)."""
    rng = np.random.default_rng(5)
    values = np.broadcast_to(_spectra(rng.uniform(0.05, 0.9, (H, 1))), (H, W, WL.size)).copy()
    seen = _seen_left()
    rule = choose_fill(values, seen, wavelengths_nm=wavelengths)
    assert rule.name == "nearest" and np.all(rule.weight(np.arange(0.0, 200.0)) == 1.0), rule.summary()
    held = np.where(seen[..., None], values, np.nan)
    assert np.allclose(fill_unseen(held, seen, rule)[~seen], values[~seen], atol=1e-12)


def test_smooth_texture_chooses_a_long_fade():
    """A texture smooth along u (a slow sinusoid of period 400 texels) plus small texel noise: the nearest texel
    is nearly right over the strip: the nearest texel keeps a weight w(d) ≥ 0.8 out to the strip's far side
    (d = 90), and the rule's predicted error is below half the mean's."""
    rng = np.random.default_rng(6)
    u = np.arange(W)[None, :]
    rows = rng.uniform(0.2, 0.7, (H, 1))
    level = rows + 0.1 * np.sin(2 * np.pi * u / 400.0) + 0.005 * rng.standard_normal((H, W))
    rule = choose_fill(_spectra(level), _seen_left(), wavelengths_nm=WL)
    assert float(rule.weight(np.array([90.0]))[0]) >= 0.8, rule.summary()
    err = rule.cross_validation["expected_error"]
    assert err["chosen"] <= 0.5 * err["mean"], err


def test_fill_keeps_seen_texels_and_blends_towards_the_area_weighted_mean():
    """Seen texels are unchanged; with L = 0 every unseen texel is the area-weighted mean of the seen texels (areas
    given), with L = ∞ the nearest seen texel, and with a finite L their blend with weight e^(−d/L) at the
    texel's distance d (a column at distance 3 from the seen block: d = 3 exactly)."""
    rng = np.random.default_rng(7)
    values = rng.uniform(0.0, 1.0, (H, W, 3))
    seen = _seen_left()
    area = rng.uniform(0.5, 2.0, (H, W))
    mean = np.sum(area[seen][:, None] * values[seen], axis=0) / np.sum(area[seen])
    for L in (0.0, 5.0, math.inf):
        out = fill_unseen(values, seen, FillRule.constant(L), area=area)
        assert np.array_equal(out[seen], values[seen])
        w = 0.0 if L == 0 else (1.0 if math.isinf(L) else math.exp(-3.0 / L))
        col = 110 + 2                                 # distance 3 from column 109, the last seen one
        expect = mean + w * (values[:, 109] - mean)
        assert np.allclose(out[:, col], expect, atol=1e-12), L


def test_piecewise_weight_is_continuous_and_non_increasing():
    """w(d) of a rule with a different L per bin: 1 at d = 0, continuous at the bin edges (1.5, 3, 6 texels) and
    non-increasing; an L of 0 in a bin sends it to 0 beyond that bin's edge (at the edge itself w is continuous)."""
    rule = FillRule((math.inf, 4.0, 16.0, math.inf))
    d = np.linspace(0.0, 40.0, 4001)
    w = rule.weight(d)
    assert w[0] == 1.0 and np.all(np.diff(w) <= 1e-15)
    for e in (1.5, 3.0, 6.0):
        assert abs(rule.weight(np.array([e - 1e-9]))[0] - rule.weight(np.array([e]))[0]) < 1e-8
    assert np.allclose(rule.weight(np.array([2.0, 8.0])), [math.exp(-0.5 / 4.0), math.exp(-1.5 / 4.0) *
                                                           math.exp(-3.0 / 16.0)], atol=1e-12)
    cut = FillRule((math.inf, 0.0))
    assert np.array_equal(cut.weight(np.array([1.0, 1.5, 1.5001, 5.0])), [1.0, 1.0, 0.0, 0.0])


def test_choice_is_deterministic_and_reported_json_safe():
    """The same texels give the same rule and the same errors; the summary has no infinities (params.json)."""
    import json

    rng = np.random.default_rng(8)
    values = _spectra(rng.uniform(0.05, 0.9, (H, W)))
    a = choose_fill(values, _seen_left(), wavelengths_nm=WL)
    b = choose_fill(values.copy(), _seen_left(), wavelengths_nm=WL)
    assert a.summary() == b.summary()
    text = json.dumps(a.summary(), allow_nan=False)
    assert '"rule"' in text and a.summary()["held_out_texels"] > 0


def test_degenerate_masks_fall_back_to_the_nearest_texel():
    """All seen, none seen, or too few seen texels to hold out: the nearest-texel rule, saying why."""
    values = np.ones((8, 8, 2))
    for mask in (np.ones((8, 8), bool), np.zeros((8, 8), bool)):
        assert choose_fill(values, mask).name == "nearest"
    few = np.zeros((8, 8), bool)
    few[0, 0] = True
    rule = choose_fill(values, few)
    assert rule.name == "nearest" and "too few" in rule.cross_validation["note"]
