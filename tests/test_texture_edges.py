"""Sub-texel reconstruction of sharp colour boundaries (reflectfit.pipeline.texture_edges).

The helpers are checked against independent references (the exact area fraction of a half-plane, scipy's linear
interpolation); the method on the 96×72 painted spheres of tests/test_pipeline_texture.py (full well 8000 e⁻, read
noise 3 e⁻): a sharp two-colour boundary is reconstructed closer to the truth than the classical texels hold it,
a smooth four-colour blend is left as it was, and a three-colour checkerboard's corners are reconstructed as
junctions closer to the truth than the two-colour edges alone. The junction model on synthetic texels (exact
footprint means of a sharp truth plus noise): a three-colour corner beats the classical texels by a stated
margin, a two-colour edge is left exactly as the edge alone makes it, and the BIC choice between them.
"""

import numpy as np
import pytest

from test_pipeline_texture import CASES, SCENE, _capture


def test_edge_coverage_is_the_area_fraction_of_the_ramp():
    """A texel's coverage is the mean of the ramp φ(s) = clip(½ + s/w, 0, 1) over the texel: for a boundary along
    v (θ = 0) at d, a texel centred at x has the exact mean ∫_{x−½}^{x+½} φ(t − d) dt (integrated here on a grid
    of 20 001 points). With 64 × 64 sub-points the midpoint rule is within 1/128 for a step (w → 0) and far closer
    for a ramp: tolerance 0.008."""
    from reflectfit.pipeline.texture_edges import edge_coverage

    n = 64
    o = (np.arange(n) + 0.5) / n - 0.5
    ox, oy = [a.ravel() for a in np.meshgrid(o, o)]
    centres = np.array([-1.0, -0.5, 0.0, 0.3, 1.0, 2.0])
    q = np.stack([centres[:, None] + ox[None, :], np.zeros_like(centres)[:, None] + oy[None, :]], axis=-1)
    for d, w in ((0.0, 0.01), (0.37, 0.01), (-0.2, 0.8), (0.5, 1.7)):
        c = edge_coverage(q, np.array([0.0]), np.array([d]), np.array([w]))[0]
        t = np.linspace(-0.5, 0.5, 20001)
        exact = np.array([np.clip(0.5 + (x + t - d) / w, 0, 1).mean() for x in centres])
        assert np.allclose(c, exact, atol=0.008), (d, w, c, exact)
    # a rotated boundary: θ = π flips the sides
    c0 = edge_coverage(q, np.array([0.0]), np.array([0.3]), np.array([0.5]))[0]
    c1 = edge_coverage(q, np.array([np.pi]), np.array([-0.3]), np.array([0.5]))[0]
    assert np.allclose(c0 + c1, 1.0, atol=1e-9)


def test_local_operator_is_bilinear_interpolation():
    """Each row of the local operator, applied to texel values on the box, is the mean over the pixel's points of
    the bilinear interpolation with texel centres at integers (the ``spectral_bitmap`` filter): equal to
    ``scipy.ndimage.map_coordinates(order=1)`` to rounding, and its rows sum to 1 when every point is inside."""
    from scipy.ndimage import map_coordinates

    from reflectfit.pipeline.texture_edges import _local_operator

    rng = np.random.default_rng(4)
    side = 9
    vals = rng.random((side, side))
    origin = np.array([10.0, 20.0])
    X = origin[0] + 1.0 + rng.random((5, 16)) * (side - 3)
    Y = origin[1] + 1.0 + rng.random((5, 16)) * (side - 3)
    F = _local_operator(X, Y, origin, side)
    ref = map_coordinates(vals, [Y - origin[1], X - origin[0]], order=1).mean(axis=1)
    assert np.allclose(F @ vals.ravel(), ref, atol=1e-12)
    assert np.allclose(F.sum(axis=1), 1.0, atol=1e-12)


def test_least_squares_antialias_against_a_dense_reference():
    """_antialias_lsq: the accepted texels of a 10×8 raster (a column with a step in their fine blocks) equal the
    dense least-squares solution built independently with scipy's linear interpolation (map_coordinates, order 1,
    nearest at the borders) of unit images, over the same points (4×4 per texel of the accepted texels and their
    8-neighbours); other texels are unchanged; and the bilinear field of the result is closer to the fine
    raster's than that of the area averages (to 1e-9 and strictly)."""
    from scipy.ndimage import binary_dilation, map_coordinates

    from reflectfit.pipeline.texture_edges import _antialias_lsq, _upsample

    rng = np.random.default_rng(3)
    H, W, C, f, n = 8, 10, 2, 2, 4
    values0 = rng.uniform(0.2, 0.8, (H, W, C))
    accepted = np.zeros((H, W), bool)
    accepted[2:6, 4] = True
    blocks = {(y, x): np.where(np.arange(f)[None, :, None] < 1, 0.1, 0.9) * np.ones((f, f, C))
              for y, x in zip(*np.nonzero(accepted))}
    out = _antialias_lsq(values0, accepted, blocks, f, n=n)
    assert np.array_equal(out[~accepted], values0[~accepted])
    fine = _upsample(values0, f).astype(np.float64)
    for (y, x), b in blocks.items():
        fine[f * y:f * y + f, f * x:f * x + f] = b
    region = binary_dilation(accepted, structure=np.ones((3, 3), bool))
    o = (np.arange(n) + 0.5) / n - 0.5
    ty, tx = np.nonzero(region)
    Y = (ty[:, None, None] + o[None, :, None] + 0 * o[None, None, :]).ravel()
    X = (tx[:, None, None] + 0 * o[None, :, None] + o[None, None, :]).ravel()

    def field(img, X, Y):
        return np.stack([map_coordinates(img[..., c], [Y, X], order=1, mode="nearest") for c in range(C)], -1)

    target = field(fine, (X + 0.5) * f - 0.5, (Y + 0.5) * f - 0.5)
    free = np.argwhere(accepted)
    cols = []
    for y, x in free:
        unit = np.zeros((H, W, 1))
        unit[y, x] = 1.0
        cols.append(map_coordinates(unit[..., 0], [Y, X], order=1, mode="nearest"))
    A = np.stack(cols, axis=1)
    fixed = values0.copy()
    fixed[accepted] = 0.0
    ref, *_ = np.linalg.lstsq(A, target - field(fixed, X, Y), rcond=None)
    assert np.allclose(out[accepted], ref, atol=1e-9), np.abs(out[accepted] - ref).max()
    area = values0.copy()
    for (y, x), b in blocks.items():
        area[y, x] = b.mean(axis=(0, 1))
    err = [float(np.sum((field(v, X, Y) - target) ** 2)) for v in (out, area)]
    assert err[0] < err[1], err


def test_bad_factor_is_an_input_error():
    from reflectfit.errors import InputError
    from reflectfit.pipeline.texture_edges import reconstruct_edges

    for bad in (0, 5, 1.5, "2", True):
        with pytest.raises(InputError, match="edge factor"):
            reconstruct_edges(None, [], None, factor=bad)


def test_default_factor_keeps_the_raster_within_the_size_limit():
    """Factor 2 for the benchmark's 423×275 texture (846×550 ≤ 1024); 1 once doubling would pass 1024 texels a
    side (a 640×480 capture's texture), so the finer raster never exceeds the classical size limit."""
    from reflectfit.pipeline.texture import MAX_TEXTURE_SIZE
    from reflectfit.pipeline.texture_edges import EDGE_FACTOR, default_factor

    assert EDGE_FACTOR == 2 and MAX_TEXTURE_SIZE == 1024
    assert default_factor(423, 275) == 2 and default_factor(512, 100) == 2
    assert default_factor(513, 100) == 1 and default_factor(1024, 1024) == 1 and default_factor(4, 4) == 2


def test_edges_with_materials_is_an_input_error():
    """The materials' weights describe the classical texels: asking for both stops before any estimation."""
    from reflectfit.errors import InputError
    from reflectfit.pipeline.texture import estimate_texture

    with pytest.raises(InputError, match="cannot be combined"):
        estimate_texture([], [], None, materials=2, sharp_edges=True)


def _truth_on(texture, pattern, colours, *, n=4):
    """The true reflectance (the 512×256 painted texture through the bilinear filter) averaged over each texel of
    ``texture``'s raster, on its wavelengths."""
    from scipy.ndimage import map_coordinates

    from reflectfit import painted

    _, w512 = painted.painted_texture(pattern, colours, size=(512, 256))
    spectra = painted.colourchecker_spectra(colours, texture.wavelengths_nm)
    Wt, Ht = texture.width, texture.height
    o = (np.arange(n) + 0.5) / n
    u = ((np.arange(Wt)[:, None] + o[None, :]).ravel()) / Wt
    v = ((np.arange(Ht)[:, None] + o[None, :]).ravel()) / Ht
    U, V = np.meshgrid(u, v)
    X, Y = U * 512 - 0.5, V * 256 - 0.5
    w = np.stack([map_coordinates(w512[..., r], [Y, X], order=1, mode="wrap") for r in range(len(colours))], -1)
    w = w.reshape(Ht, n, Wt, n, -1).mean(axis=(1, 3))
    return w @ spectra, w


@pytest.mark.slow
def test_sharp_boundary_is_reconstructed_and_a_smooth_one_kept(tmp_path):
    """Two colours with a sharp boundary: edges are accepted on boundary texels, and on the fine texels across
    the boundary (true mixture 5–95 %) the reconstructed reflectance is closer to the truth than the classical
    texture sampled there — mean |S − S_true| at most 0.6 of the classical one's (measured 0.37 on this
    capture; the classical texels hold the boundary blurred over about two pixels), after one global scale
    (α is shared with the truth only up to a factor). Four colours blended smoothly (the blend is ~5 texels
    wide): no edge is accepted and the texture is returned unchanged."""
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.pipeline.texture_edges import _upsample, reconstruct_edges
    from reflectfit.sensors import default_camera

    cam = default_camera()
    pattern, colours, softness = CASES["two-sharp"]
    cap, scene, truth, info = _capture(tmp_path, pattern, colours, softness)
    est = estimate_texture([cap], [scene], cam, saturation=info["saturation"], sharp_edges=False)
    r = reconstruct_edges(est, [cap], cam, factor=2)
    assert r.accepted_texels > 0.5 * r.boundary_texels, r.summary()
    t = r.texture
    assert (t.width, t.height) == (2 * est.params.reflectance.width, 2 * est.params.reflectance.height)
    true_S, w = _truth_on(t, pattern, colours)
    cls = _upsample(est.params.reflectance.values, 2)
    acc = np.repeat(np.repeat(r.accepted, 2, axis=0), 2, axis=1)
    mix = acc & (w.max(axis=-1) < 0.95) & (t.seen > 0.9)
    assert mix.sum() > 50, mix.sum()
    seen = t.seen > 0.9
    err = []
    for vals in (t.values, cls):
        k = float(np.sum(vals[seen] * true_S[seen]) / np.sum(vals[seen] ** 2))
        err.append(float(np.mean(np.abs(k * vals[mix] - true_S[mix]))))
    assert err[0] <= 0.6 * err[1], err
    # apply_edge_reconstruction puts the edges on the estimate; --materials then gives them up (the classical
    # texels are what the materials describe)
    from reflectfit.pipeline.texture_edges import apply_edge_reconstruction
    from reflectfit.pipeline.texture_materials import apply_materials

    classical = est.params.reflectance
    e = apply_edge_reconstruction(est, [cap], cam)
    assert e.edges is not None and e.params.reflectance.width == 2 * classical.width
    assert e.diagnostics["texture_size"] == [2 * classical.width, 2 * classical.height]
    m = apply_materials(e, 2)
    assert m.edges is None and m.params.reflectance.values.shape == classical.values.shape
    assert m.diagnostics["texture_size"] == [classical.width, classical.height]

    pattern, colours, softness = CASES["four-smooth"]
    cap, scene, truth, info = _capture(tmp_path, pattern, colours, softness)
    est = estimate_texture([cap], [scene], cam, saturation=info["saturation"], sharp_edges=False)
    r = reconstruct_edges(est, [cap], cam, factor=2)
    assert r.accepted_texels == 0, r.summary()
    assert r.texture is est.params.reflectance


@pytest.mark.slow
def test_texture_size_given_is_written_with_edges_fitted_finer(tmp_path):
    """``texture_size`` given (``--texture-size W H``): the texture written has that size, the edges are fitted on
    the 2× finer raster and the accepted texels hold its least-squares bilinear approximation. On the two-colour
    sharp capture, at the classical size, the texels across the boundary (true mixture 5–95 %) are then closer to
    the truth's area average per texel than the classical ones: mean |S − S_true| at most 0.6 of the classical
    texels' (measured 0.017 against 0.060, after one global scale; fitting the edges on the written raster
    itself, as before, accepted 28 of 342 fitted texels and gave 0.056)."""
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera

    cam = default_camera()
    pattern, colours, softness = CASES["two-sharp"]
    cap, scene, truth, info = _capture(tmp_path, pattern, colours, softness)
    size = (160, 104)                                   # the classical size of this capture
    est = estimate_texture([cap], [scene], cam, saturation=info["saturation"], texture_size=size)
    t, classical = est.params.reflectance, est.edges.base_texture
    assert (t.width, t.height) == size == (classical.width, classical.height)
    assert est.diagnostics["texture_size"] == list(size)
    e = est.diagnostics["edge_reconstruction"]
    assert e["factor"] == 2 and e["written_factor"] == 1 and e["written_as"] == "lsq" and e["accepted_texels"] > 0.5 * e["boundary_texels"], e
    true_S, w = _truth_on(t, pattern, colours)
    seen = t.seen > 0.9
    mix = est.edges.accepted & (w.max(axis=-1) < 0.95) & seen
    assert mix.sum() > 20, mix.sum()
    err = []
    for vals in (t.values, classical.values):
        k = float(np.sum(vals[seen] * true_S[seen]) / np.sum(vals[seen] ** 2))
        err.append(float(np.mean(np.abs(k * vals[mix] - true_S[mix]))))
    assert err[0] <= 0.6 * err[1], err


@pytest.mark.slow
def test_estimate_command_writes_sharp_edges_by_default(tmp_path):
    """``reflectfit estimate --textured`` on the two-colour sharp capture writes the 2× finer texture with its
    edges (params.json's diagnostics and report.md say how many); ``--no-sharp-edges`` writes the classical
    size."""
    import json

    from cli_helpers import run_cli

    from reflectfit.params import read_params
    from reflectfit.sensors import write_exr

    pattern, colours, softness = CASES["two-sharp"]
    cap, scene, truth, info = _capture(tmp_path, pattern, colours, softness)
    write_exr(tmp_path / "cap.exr", cap, [f"F{w}" for w in (420, 465, 515, 565, 615, 665)])
    sizes = []
    for extra in ([], ["--no-sharp-edges"]):
        out = tmp_path / ("fit" + "".join(extra))
        r = run_cli("estimate", tmp_path / "cap.exr", "--scene", scene, "--out", out, "--saturation",
                    info["saturation"], "--textured", *extra)
        assert r.returncode == 0, r.stderr
        p = read_params(out / "params.json")
        sizes.append((p.reflectance.width, p.reflectance.height))
        d = json.loads((out / "params.json").read_text())["diagnostics"]
        if not extra:
            assert d["edge_reconstruction"]["accepted_texels"] > 0
            assert "## Sharp boundaries" in (out / "report.md").read_text()
        else:
            assert "edge_reconstruction" not in d
    assert sizes[0] == (2 * sizes[1][0], 2 * sizes[1][1]), sizes


def test_sharp_edges_option_checks():
    """``--sharp-edges`` with ``--materials`` or ``--uniform``: one-line InputErrors before anything is read."""
    from reflectfit.errors import InputError
    from reflectfit.pipeline.uniform_or_textured import check_options

    with pytest.raises(InputError, match="--sharp-edges and --materials cannot be combined"):
        check_options("auto", materials=2, sharp_edges=True)
    with pytest.raises(InputError, match="--sharp-edges applies to a textured estimate"):
        check_options("uniform", sharp_edges=True)
    assert check_options("auto", sharp_edges=False) == [] and check_options("textured", materials=2) == ["--materials"]


def _synthetic_boundary_texel(quadrant_colours, junction, angles, *, f=2, noise=0.003, seed=0):
    """A boundary texel b = (10, 10) of a 21 × 21 classical grid (texel centres at integers) whose true texture is
    two crossing sharp lines through ``junction`` (x, y) with normal angles ``angles`` (θ₁, θ₂), quadrant 2a + b
    (a, b: the sides of lines 1 and 2) painted ``quadrant_colours[2a + b]`` (band values = reflectance, 3 bands).
    Pixels: 1.2-texel squares on a 0.8-texel grid, their values the exact (16 × 16-point) mean of the sharp truth
    over the footprint plus Gaussian noise σ = ``noise``; the classical texels: the truth averaged over 2 × 2
    texels around each (the two-footprint blur of the classical pooling). Returns what :func:`reconstruct_edges`
    hands its fits for b, and the truth on b's own fine texels."""
    from reflectfit.pipeline import texture_edges as te

    rng = np.random.default_rng(seed)
    cols = np.asarray(quadrant_colours, float)

    def truth(X, Y):
        a = (X - junction[0]) * np.cos(angles[0]) + (Y - junction[1]) * np.sin(angles[0]) > 0
        b = (X - junction[0]) * np.cos(angles[1]) + (Y - junction[1]) * np.sin(angles[1]) > 0
        return cols[2 * a.astype(int) + b.astype(int)]

    def box_mean(cx, cy, half, n=16):
        o = ((np.arange(n) + 0.5) / n - 0.5) * 2 * half
        ox, oy = [a.ravel() for a in np.meshgrid(o, o)]
        return truth(cx[:, None] + ox[None, :], cy[:, None] + oy[None, :]).mean(axis=1)

    H = W = 21
    by = bx = 10
    gy, gx = np.mgrid[0:H, 0:W]
    tx = box_mean(gx.ravel().astype(float), gy.ravel().astype(float), 1.0).reshape(H, W, -1)
    valid = np.ones((H, W), bool)
    c = np.arange(bx - 3.4, bx + 3.41, 0.8)
    px, py = [a.ravel() for a in np.meshgrid(c, c)]
    x_pix = box_mean(px, py, 0.6) + rng.normal(0.0, noise, (px.size, cols.shape[1]))
    v_pix = np.full_like(x_pix, noise ** 2)
    n = te.FOOTPRINT_POINTS
    o = ((np.arange(n) + 0.5) / n - 0.5) * 1.2
    ox, oy = [a.ravel() for a in np.meshgrid(o, o)]
    Xf = (px[:, None] + ox[None, :] + 0.5) * f - 0.5
    Yf = (py[:, None] + oy[None, :] + 0.5) * f - 0.5
    R, margin = te.NEIGHBOURHOOD_TEXELS, 1
    side = f * (2 * (R + margin) + 1)
    origin = np.array([f * (bx - R - margin), f * (by - R - margin)], float)
    pix = np.arange(px.size)
    Fb = te._local_operator(Xf, Yf, origin, side)
    box_x = te._upsample(tx, f).astype(np.float64)[int(origin[1]):int(origin[1]) + side,
                                                   int(origin[0]):int(origin[0]) + side].reshape(-1, cols.shape[1])
    # sub-points of the box's fine texels, as reconstruct_edges makes them
    sp = max(2, te._SUBPOINTS // f)
    o = (np.arange(sp) + 0.5) / sp - 0.5
    fi = np.arange(side)
    fx, fy = np.meshgrid(fi, fi)
    sx, sy = np.meshgrid(o, o)
    qx = (fx.ravel()[:, None] + sx.ravel()[None, :] + 0.5) / f - 0.5 - (R + margin)
    qy = (fy.ravel()[:, None] + sy.ravel()[None, :] + 0.5) / f - 0.5 - (R + margin)
    q_sub = np.stack([qx, qy], axis=-1)
    q_cen = q_sub.mean(axis=1)
    own = (np.abs(q_cen[:, 0]) < 0.5) & (np.abs(q_cen[:, 1]) < 0.5)
    own_true = box_mean(q_cen[own, 0] + bx, q_cen[own, 1] + by, 0.5 / f)
    classical_own = box_x[own]
    return dict(tx=tx, valid=valid, x_pix=x_pix, v_pix=v_pix, pix=pix, Fb=Fb, box_x=box_x, q_sub=q_sub,
                q_cen=q_cen, own=own, own_true=own_true, classical_own=classical_own, b=(by, bx))


def _reconstruct_texel(s, colours):
    """The two-colour edge and (≥ 3 colours) the junction fitted to a synthetic texel, and the choice between
    them and the classical texels (the steps of reconstruct_edges, on one texel whose region colours are known:
    the first two of ``colours`` are the edge's)."""
    from reflectfit.pipeline import texture_edges as te

    C = np.asarray(colours, float)
    by, bx = s["b"]
    job = (by, bx, s["pix"], s["Fb"], C[0], C[1], C[0], C[1], s["box_x"])
    edge = te._fit_chunk([job], s["x_pix"], s["v_pix"], s["q_sub"], s["q_cen"])[0]
    junction = None
    if len(C) >= 3:
        jjob = (0, C, C, te._nearest_colour_votes(s["tx"], s["valid"], C, by, bx))
        junction = (C,) + te._fit_junction_chunk([job], [jjob], s["x_pix"], s["v_pix"], s["q_sub"])[0]
    return te._decide(C[0], C[1], edge, "edge", junction, s["q_sub"][s["own"]]), edge, junction


def test_three_colour_junction_beats_the_classical_texels():
    """A checkerboard corner of three colours (A | B over B | C: two crossing lines, 0.3 and −0.2 texels off b's
    centre, 5° from the texel axes): the junction is chosen, and on b's own fine texels its mean |S − S_true| is at
    most 0.35 of the classical texels' (measured 0.075–0.093 over seeds 0–2); the two-colour edge alone cannot
    fit it (its χ² is above the junction's by more than the BIC penalty, and above the classical texels')."""
    A, B, Cc = [0.7, 0.2, 0.3], [0.2, 0.6, 0.2], [0.3, 0.3, 0.8]
    for seed in range(3):
        s = _synthetic_boundary_texel([A, B, B, Cc], (10.3, 9.8), (np.radians(5), np.radians(95)), seed=seed)
        chosen, edge, junction = _reconstruct_texel(s, [A, B, Cc])
        assert chosen is not None and chosen[0] == "junction", (seed, edge, junction[6])
        err = np.mean(np.abs(chosen[1] - s["own_true"]))
        err_cl = np.mean(np.abs(s["classical_own"] - s["own_true"]))
        assert err <= 0.15 * err_cl, (seed, err, err_cl)          # measured 0.075-0.093 on seeds 0-2


def test_two_colour_edge_is_unchanged_by_the_junction_model():
    """A straight two-colour boundary (A | B, 0.3 texels off b's centre) with a third colour C beyond the
    fitted pixels, 4.5 texels away: the junction fit is made (three colours are offered) but its start finds
    only two colours around b, so it is discarded, and b's values are exactly the edge's without the junction
    model."""
    A, B, Cc = [0.7, 0.2, 0.3], [0.2, 0.6, 0.2], [0.3, 0.3, 0.8]
    for seed in range(3):
        # line 2 at y = 14.5 (beyond the pixels, which reach y = 13.4 + 0.6): C below it on B's side
        s = _synthetic_boundary_texel([A, A, B, Cc], (10.3, 14.5), (np.radians(3), np.radians(90)), seed=seed)
        chosen, edge, junction = _reconstruct_texel(s, [A, B, Cc])
        alone, _, _ = _reconstruct_texel(s, [A, B])
        assert junction is not None
        assert chosen is not None and chosen[0] == "edge", (seed, edge, junction[6])
        assert np.array_equal(chosen[1], alone[1])


def test_junction_needs_to_beat_the_edge_by_the_bic_penalty():
    """_decide: a junction whose χ² is below the edge's by less than 2 ln N (two parameters more; N = 300 fitted
    values: 11.4) keeps the edge; by more, the junction is used (against a strip, one parameter fewer than the
    junction, the penalty is ln N); a junction worse than the classical texels, or
    with a ramp at the width bound, is not used."""
    from reflectfit.pipeline import texture_edges as te

    S = np.array([[0.7, 0.2], [0.2, 0.6], [0.3, 0.8]])
    q_own = np.zeros((4, 4, 2))
    edge = (0.0, 0.2, 0.5, 1000.0, 5000.0, np.nan)
    penalty = 2.0 * np.log(300.0)

    def junction(chi, w=0.5):
        return (S, 0.0, 0.2, np.pi / 2, 0.1, w, chi, np.array([0, 1, 1, 2]), 300.0)

    assert te._decide(S[0], S[1], edge, "edge", junction(1000.0 - penalty + 0.5), q_own)[0] == "edge"
    assert te._decide(S[0], S[1], edge, "edge", junction(1000.0 - penalty - 0.5), q_own)[0] == "junction"
    worse_than_classical = (0.0, 0.2, 0.5, 9000.0, 5000.0, np.nan)
    assert te._decide(S[0], S[1], worse_than_classical, "edge", junction(6000.0), q_own) is None
    assert te._decide(S[0], S[1], worse_than_classical, "edge", junction(4000.0), q_own)[0] == "junction"
    assert te._decide(S[0], S[1], edge, "edge", junction(100.0, w=te.MAX_WIDTH), q_own)[0] == "edge"
    # against a strip (four parameters: one fewer than the junction) the penalty is ln N
    strip = (0.0, 0.2, 0.5, 1000.0, 5000.0, 1.0)
    assert te._decide(S[0], S[1], strip, "strip", junction(1000.0 - penalty / 2 + 0.5), q_own)[0] == "strip"
    assert te._decide(S[0], S[1], strip, "strip", junction(1000.0 - penalty / 2 - 0.5), q_own)[0] == "junction"


@pytest.mark.slow
def test_checkerboard_corners_are_reconstructed_as_junctions(tmp_path, monkeypatch):
    """The three-colour checkerboard (colours of the checker-3 benchmark case) on the 96×72 test sphere: with the
    junction model some boundary texels take a junction, and on the fine texels of the texels that changed
    (those whose value differs from the two-colour-only reconstruction) the mean |S − S_true| after one global
    scale is at most 0.8 of the two-colour-only texture's (measured 0.024 against 0.046, i.e. 0.52, on 1864 changed
    fine texels; 598 junctions used of 1032 fitted)."""
    from reflectfit.pipeline import texture_edges as te
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera

    cam = default_camera()
    pattern, colours = "checker", ["magenta", "yellow green", "neutral 8 (.23 D)"]
    cap, scene, truth, info = _capture(tmp_path, pattern, colours, 0.0)
    est = estimate_texture([cap], [scene], cam, saturation=info["saturation"], sharp_edges=False)
    monkeypatch.setattr(te, "JUNCTIONS", False)
    two = te.reconstruct_edges(est, [cap], cam, factor=2)
    monkeypatch.setattr(te, "JUNCTIONS", True)
    r = te.reconstruct_edges(est, [cap], cam, factor=2)
    assert r.junction_accepted > 0, r.summary()
    assert two.junction_fitted == 0 and r.accepted_texels >= two.accepted_texels, (two.summary(), r.summary())
    true_S, _ = _truth_on(r.texture, pattern, colours)
    changed = np.any(np.abs(r.texture.values - two.texture.values) > 1e-9, axis=-1) & (r.texture.seen > 0.9)
    assert changed.sum() > 20, changed.sum()
    seen = r.texture.seen > 0.9
    err = []
    for vals in (r.texture.values, two.texture.values):
        k = float(np.sum(vals[seen] * true_S[seen]) / np.sum(vals[seen] ** 2))
        err.append(float(np.mean(np.abs(k * vals[changed] - true_S[changed]))))
    assert err[0] <= 0.8 * err[1], (err, int(changed.sum()), r.summary())


def _line_errors(tex, truth_tex, pattern):
    """ΔE00 (against the truth as rendered) of the texels of ``tex`` seen fully and lying wholly inside a line,
    and of those wholly inside the background."""
    from reflectfit import painted

    purity, label = painted.region_purity(pattern, (tex.width, tex.height))
    mask = (np.asarray(tex.seen) >= 0.99) & (purity >= 0.999)
    de, _ = painted.texel_delta_e00(tex, painted.raster_truth_function(truth_tex), mask)
    lab = label[mask]
    return de[lab == 1], de[lab == 0]


@pytest.mark.slow
def test_thin_lines_keep_their_colour(tmp_path, monkeypatch):
    """Lines about 3 pixels wide (the bench's lines-thin pattern at twice its width and period on a 128×96 capture):
    every texel of such a line is a boundary texel, so its colour has no interior texel and the two-colour edge
    has no second colour; without the strip model the written (2× finer) texture holds the classical texels
    sampled bilinearly, blurred towards the background. With it the lines' texels must keep their colour.
    Measured (2026-12-17, seed 3; ΔE00 against the truth as rendered, painted.raster_truth_function): line texels'
    median 2.93 with strips, 10.26 without; the background's 95th percentile (its texels beside the lines) 2.33 /
    11.21. Bounds: line median ≤ 5.0 and background p95 ≤ 4.0 (about 1.7× the measured values, under half the
    failure's), and the fix at least halves the line median."""
    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.pipeline import texture_edges
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera

    monkeypatch.setattr(painted, "LINE_WIDTH_V", 0.022)
    monkeypatch.setattr(painted, "LINE_PERIOD_V", 0.11)
    colours = ["yellow", "purplish blue"]
    text = SCENE.read_text().replace('name="width" value="256"', 'name="width" value="128"') \
        .replace('name="height" value="192"', 'name="height" value="96"')
    scene = tmp_path / "painted_128.xml"
    scene.write_text(text)
    truth_tex, _ = painted.painted_texture("lines", colours, size=(512, 256))
    truth = painted.textured_params(tmp_path / "truth_reflectance.exr", truth_tex)
    cam = default_camera()
    cap, _, info = simulate(scene, cam, truth, spp=128, seed=3, full_well=8000, read_noise=3)
    est = estimate_texture([cap], [scene], cam, saturation=info["saturation"], sharp_edges=False)
    results = {}
    for thin in (True, False):
        monkeypatch.setattr(texture_edges, "THIN_FEATURES", thin)
        edges = texture_edges.reconstruct_edges(est, [cap], cam)
        results[thin] = (edges,) + _line_errors(edges.texture, truth_tex, "lines")
    edges, line, background = results[True]
    _, line_off, background_off = results[False]
    assert edges.strip_texels > 0 and results[False][0].strip_texels == 0
    assert np.median(line) <= 5.0, (np.median(line), np.median(line_off))
    assert np.median(line) <= 0.5 * np.median(line_off), (np.median(line), np.median(line_off))
    assert np.percentile(background, 95) <= 4.0, (np.percentile(background, 95), np.percentile(background_off, 95))



def test_strip_coverage_is_two_edges():
    """A strip of half-width h at d is the half-plane beyond d − h less the half-plane beyond d + h (also when its
    ramps overlap, 2h < w), within 0..1; a strip wider than the box covers what the edge at d − h covers."""
    from reflectfit.pipeline.texture_edges import edge_coverage, strip_coverage

    rng = np.random.default_rng(0)
    q = rng.uniform(-3, 3, size=(50, 16, 2))
    for theta, d, h, w in ((0.3, 0.2, 0.8, 0.5), (2.0, -1.0, 1.5, 1.0), (1.1, 0.0, 0.25, 0.5), (0.7, 0.3, 0.1, 2.0)):
        t, dd, hh, ww = (np.array([v]) for v in (theta, d, h, w))
        ref = edge_coverage(q, t, dd - hh, ww) - edge_coverage(q, t, dd + hh, ww)
        got = strip_coverage(q, t, dd, hh, ww)
        np.testing.assert_allclose(got, ref, atol=1e-12)
        assert np.all((got >= 0) & (got <= 1))
    wide = strip_coverage(q, np.array([0.4]), np.array([10.0]), np.array([9.0]), np.array([0.5]))
    np.testing.assert_allclose(wide, edge_coverage(q, np.array([0.4]), np.array([1.0]), np.array([0.5])), atol=1e-12)


def test_strip_jacobian_against_finite_differences():
    from reflectfit.pipeline.texture_edges import _strip_jacobian, strip_coverage

    rng = np.random.default_rng(1)
    q = rng.uniform(-3, 3, size=(40, 64, 2))
    p = np.array([[0.4, 0.3, np.log(0.9), np.log(0.7)], [2.2, -0.8, np.log(1.6), np.log(1.4)]])
    c, J = _strip_jacobian(q, p)
    np.testing.assert_allclose(c, strip_coverage(q, p[:, 0], p[:, 1], np.exp(p[:, 2]), np.exp(p[:, 3])), atol=1e-12)
    for k in range(4):
        e = np.zeros(4)
        e[k] = 1e-6
        fd = (_strip_jacobian(q, p + e)[0] - _strip_jacobian(q, p - e)[0]) / 2e-6
        # the coverage is piecewise linear: central differences agree to rounding except for a texel with a
        # sub-point within ±1e-6 of a kink, off by at most that sub-point's share (1/64) of its slope (measured:
        # ≤ 2 of the 80 values per parameter, ≤ 0.0035)
        err = np.abs(J[:, :, k] - fd)
        assert np.mean(err < 1e-6) >= 0.95 and err.max() < 0.05, (k, err.max())
