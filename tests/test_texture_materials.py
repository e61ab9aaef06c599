"""``estimate --materials K`` (reflectfit.pipeline.texture_materials): a texture regularised towards K reflectances.

The factorisation is tested on synthetic texel band values with known mixtures (fast, no rendering); the whole
path on the two-colour painted-sphere capture of tests/test_pipeline_texture.py (96×72, full well 8000 e⁻, read
noise 3 e⁻); the command's refusals of an impossible K as one-line errors that leave no output behind.
"""

import json

import numpy as np
import pytest

from cli_helpers import assert_one_line_error, run_cli

BANDS = [f"F{w}" for w in (420, 465, 515, 565, 615, 665)]


def _synthetic(rng, *, T=3000, M=3, K=6, pure=0.7, rel_noise=0.015):
    """T texels: a share ``pure`` of them one of M materials, the rest Dirichlet mixtures; Gaussian noise of
    relative sd ``rel_noise`` × (0.7 … 2) per texel, with its variance as given to the fit."""
    X = rng.uniform(0.05, 1.0, (M, K))
    labels = rng.integers(0, M, T)
    W = np.eye(M)[labels]
    mixed = rng.random(T) >= pure
    W[mixed] = rng.dirichlet(np.ones(M), int(mixed.sum()))
    clean = W @ X
    sd = rel_noise * clean * rng.uniform(0.7, 2.0, (T, 1))
    x = np.maximum(clean + rng.standard_normal(clean.shape) * sd, 0.0)
    return x, sd ** 2, X, W, labels, mixed


def _match(est, true):
    """Row order of ``est`` that best matches the rows of ``true`` (relative distance)."""
    from scipy.optimize import linear_sum_assignment

    cost = np.array([[np.sum(((e - t) / t) ** 2) for t in true] for e in est])
    rows, cols = linear_sum_assignment(cost)
    order = np.empty(len(true), int)
    order[cols] = rows
    return order


def test_factorisation_recovers_known_mixtures():
    """Three materials, 70 % pure texels, 30 % random mixtures, 1.5–3 % noise per texel: each material within
    0.5 % of its band values (its ~700 pure texels' median has a standard error of ≈ 0.07 %; the mixtures just
    inside the purity threshold add a one-sided bias of the same order), the weights on the simplex, the
    mixtures' weights within 0.03 RMS (the weight noise is ≈ the texel noise over the materials' ≈ 50 %
    separation), the pure texels dominated by their own material."""
    from reflectfit.pipeline.texture_materials import factorise_materials

    rng = np.random.default_rng(4)
    x, var, X, W, labels, mixed = _synthetic(rng)
    f = factorise_materials(x, var, 3)
    order = _match(f.materials, X)
    assert np.max(np.abs(f.materials[order] / X - 1.0)) <= 0.005, f.materials[order] / X - 1.0
    w = f.weights[:, order]
    assert np.all(w >= 0) and np.allclose(w.sum(axis=1), 1.0, atol=1e-12)
    assert np.sqrt(np.mean((w[mixed] - W[mixed]) ** 2)) <= 0.03
    assert np.mean(np.argmax(w[~mixed], axis=1) == labels[~mixed]) >= 0.995
    assert f.converged and f.iterations <= 20
    assert f.objective[-1] <= f.objective[0]
    assert np.all(np.isfinite(f.stderr)) and np.all(f.stderr > 0)


def test_factorisation_is_deterministic_and_exact_without_noise():
    """Noise-free mixtures (none above the purity threshold 0.9): the materials and weights are exact (the drift
    of free least-squares materials, which would move them outwards, does not happen); two runs give the same
    result."""
    from reflectfit.pipeline.texture_materials import factorise_materials

    X = np.array([[1.0, 0.2, 0.1, 0.5], [0.1, 0.3, 1.0, 0.4]])
    w = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5], [0.25, 0.75], [0.8, 0.2]] * 10)
    a = factorise_materials(w @ X, np.full((50, 4), 1e-4), 2)
    b = factorise_materials(w @ X, np.full((50, 4), 1e-4), 2)
    assert np.array_equal(a.materials, b.materials) and np.array_equal(a.weights, b.weights)
    order = _match(a.materials, X)
    assert np.allclose(a.materials[order], X, rtol=1e-9)
    assert np.allclose(a.weights[:, order], w, atol=1e-6)


def test_factorisation_weights_by_precision():
    """Material 0's texels are 60 % corrupted (+20 % in one band) but say so through their variance (×10⁴): the
    fit follows the reliable 40 % (within 0.5 %); told that all are equally reliable it is pulled by ≥ 10 %."""
    from reflectfit.pipeline.texture_materials import factorise_materials

    rng = np.random.default_rng(7)
    x, var, X, W, labels, mixed = _synthetic(rng, M=2, pure=1.0, rel_noise=0.005)
    bad = (labels == 0) & (rng.random(labels.size) < 0.6)
    x[bad, 2] *= 1.2
    var[bad] *= 1e4
    good = factorise_materials(x, var, 2)
    naive = factorise_materials(x, np.ones_like(var) * np.median(var), 2)
    err_good = np.abs(good.materials[_match(good.materials, X)] / X - 1.0)
    err_naive = np.abs(naive.materials[_match(naive.materials, X)] / X - 1.0)
    assert err_good.max() <= 0.005, err_good
    assert err_naive[0, 2] >= 0.10, err_naive


def test_one_material_and_bad_counts():
    """K = 1: every weight 1, the material the precision-weighted median; K of 0, −1, 2.5, True or more than the
    texels is a one-line InputError."""
    from reflectfit.errors import InputError
    from reflectfit.pipeline.texture_materials import factorise_materials

    rng = np.random.default_rng(1)
    x = rng.uniform(0.2, 0.3, (40, 6))
    f = factorise_materials(x, np.full_like(x, 1e-4), 1)
    assert np.all(f.weights == 1.0)
    assert np.allclose(f.materials[0], [np.quantile(x[:, k], 0.5, method="inverted_cdf") for k in range(6)])
    for bad in (0, -1, 2.5, True, 41):
        with pytest.raises(InputError, match="materials"):
            factorise_materials(x, np.full_like(x, 1e-4), bad)
    with pytest.raises(InputError, match="variances"):
        factorise_materials(x, np.zeros_like(x), 2)


# -- the whole path on a rendered capture -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def two_colour(tmp_path_factory):
    from test_pipeline_texture import _capture

    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera

    tmp = tmp_path_factory.mktemp("two_colour")
    cap, scene, truth, info = _capture(tmp, "two", ["red", "blue sky"])
    est = estimate_texture([cap], [scene], default_camera(), saturation=info["saturation"], sharp_edges=False)
    return {"tmp": tmp, "cap": cap, "scene": scene, "truth": truth, "info": info, "free": est}


@pytest.mark.slow
def test_two_colour_capture_gives_its_two_reflectances(two_colour):
    """materials=2 on the two-colour sphere: each material within ΔE00 3.0 of its true reflectance under D65 and
    within 0.03 spectral RMSE over 400–700 nm (one global scale for both, as the per-texel metric) — the bounds
    of the free texture's 95th-percentile texel, since a material is the median of its pure texels (measured:
    ≈ 1.5 and 0.9; the error is E's, which the factorisation does not touch); on the texels wholly inside one
    region the matching material has weight ≥ 0.9 in ≥ 99 % of them and the largest weight in all; the weights
    sum to 1 everywhere, unseen texels keep seen = 0; the texture is weights × spectra and per texel as close to
    the truth as the free texture's bounds (tests/test_pipeline_texture.py); K above the seen texels is refused."""
    from test_pipeline_texture import _texel_errors

    from reflectfit import painted
    from reflectfit.errors import InputError
    from reflectfit.pipeline.texture_materials import apply_materials, material_delta_e00

    colours = ["red", "blue sky"]
    free = two_colour["free"]
    est = apply_materials(free, 2)
    assert free.materials is None and free.params.reflectance is not est.params.reflectance
    m = est.materials
    wl = m.wavelengths_nm
    true = painted.colourchecker_spectra(colours, wl)
    order = _match(m.spectra + 1e-3, true + 1e-3)
    S = m.spectra[order]
    vis = (wl >= 400) & (wl <= 700)
    k = float(np.sum(S[:, vis] * true[:, vis]) / np.sum(S[:, vis] ** 2))
    de = material_delta_e00(k * S, true, wl)
    rmse = np.sqrt(np.mean((k * S[:, vis] - true[:, vis]) ** 2, axis=1))
    assert np.all(de <= 3.0) and np.all(rmse <= 0.03), (de, rmse)
    assert np.all((m.spectra >= 0) & (m.spectra <= 1))

    tex = est.params.reflectance
    purity, region = painted.region_purity("two", (tex.width, tex.height))
    inside = (tex.seen >= 0.99) & (purity >= 0.999)
    w = m.weights[..., order]
    for r in range(2):
        sel = inside & (region == r)
        assert sel.sum() > 100
        assert np.mean(w[sel][:, r] >= 0.9) >= 0.99
        assert np.all(np.argmax(w[sel], axis=1) == r)
    assert np.allclose(m.weights.sum(axis=-1), 1.0, atol=1e-6) and np.all(m.weights >= 0)
    assert np.allclose(tex.values, m.weights @ m.spectra, atol=1e-6)
    assert np.array_equal(tex.seen, free.params.reflectance.seen)
    assert np.all(tex.seen[~m.seen] == 0)
    # unseen weights by the free texture's fill rule (reflectfit.pipeline.texture_fill), from the seen weights
    from reflectfit.pipeline.texture_fill import fill_unseen

    refill = fill_unseen(np.where(m.seen[..., None], m.weights, 0.0), m.seen, free.fill, area=free.texel_area)
    assert np.allclose(m.weights, refill, atol=1e-6)
    assert 0.99 <= m.dominant_share.sum() <= 1.0 + 1e-12

    de_tex = _texel_errors(est, "two", colours, 0.0)
    assert np.median(de_tex) <= 1.5 and np.percentile(de_tex, 95) <= 3.0

    with pytest.raises(InputError, match="texel"):
        apply_materials(free, int(m.seen.sum()) + 1)


@pytest.mark.slow
def test_estimate_command_writes_the_materials(two_colour, tmp_path):
    """``estimate --textured --materials 2`` writes weights.exr (w0, w1, seen), materials.png, a "materials" entry in
    params.json beside "reflectance" (the spectra on the texture's wavelengths, weights.exr) and a report section;
    the params render; a K above the seen texels is a one-line error after the estimate, with no output."""
    from reflectfit.params import read_params
    from reflectfit.sensors import write_exr
    from reflectfit.sensors.exr import read_exr

    write_exr(tmp_path / "cap.exr", two_colour["cap"], BANDS)
    scene = two_colour["scene"]
    sat = two_colour["info"]["saturation"]
    out = tmp_path / "fit"
    r = run_cli("estimate", tmp_path / "cap.exr", "--scene", scene, "--out", out, "--saturation", sat,
                "--textured", "--texture-size", 80, 40, "--materials", 2)
    assert r.returncode == 0, r.stderr
    assert "2 materials" in r.stdout
    for f in ("weights.exr", "materials.png", "reflectance.exr", "params.json", "report.md"):
        assert (out / f).is_file(), f
    obj = json.loads((out / "params.json").read_text())
    mat = obj["materials"]
    assert mat["count"] == 2 and mat["weights"] == "weights.exr"
    assert np.array(mat["spectra"]).shape == (2, len(mat["wavelengths"]))
    assert mat["wavelengths"] == obj["reflectance"]["wavelengths"]
    ch = read_exr(out / "weights.exr")
    assert set(ch) == {"w0", "w1", "seen"} and ch["w0"].shape == (40, 80)
    assert np.allclose(ch["w0"] + ch["w1"], 1.0, atol=1e-5)
    params = read_params(out / "params.json")
    spectra = np.array(mat["spectra"])
    mixed = np.stack([ch["w0"], ch["w1"]], axis=-1) @ spectra
    assert np.allclose(params.reflectance.values, mixed, atol=1e-5)
    assert "## Materials" in (out / "report.md").read_text()
    r = run_cli("render", out / "params.json", "--scene", scene, "--out", tmp_path / "a.png", "--illuminant", "A",
                "--spp", 4)
    assert r.returncode == 0, r.stderr

    bad = tmp_path / "bad"
    r = run_cli("estimate", tmp_path / "cap.exr", "--scene", scene, "--out", bad, "--saturation", sat,
                "--textured", "--texture-size", 100, 60, "--materials", 5000)
    assert r.returncode == 2
    assert_one_line_error(r, "5000 materials", "texel(s) are seen")
    assert not bad.exists()


@pytest.mark.parametrize("args, message", [
    (["--textured", "--materials", "0"], "'0' must be > 0"),
    (["--textured", "--materials", "-3"], "'-3' must be > 0"),
    (["--textured", "--materials", "two"], "'two' is not an integer"),
    (["--uniform", "--materials", "2"], "--materials applies to a textured estimate"),
    (["--auto-texture", "--refine-light", "--materials", "2"], "--refine-light"),
    (["--textured", "--texture-size", "2", "1", "--materials", "3"], "more materials than the 2 texels"),
])
def test_bad_materials_are_one_line_errors(tmp_path, args, message):
    """An impossible --materials (0, negative, not a number, with a uniform fit, more than the texture's texels)
    is refused on one line with status 2 before anything is estimated or written."""
    from test_pipeline_texture import H, W, _scene

    from reflectfit.sensors import write_exr

    write_exr(tmp_path / "cap.exr", np.ones((H, W, 6), np.float32), BANDS)
    out = tmp_path / "out"
    r = run_cli("estimate", tmp_path / "cap.exr", "--scene", _scene(tmp_path), "--out", out, *args)
    assert r.returncode == 2
    assert_one_line_error(r, message)
    assert not out.exists()
