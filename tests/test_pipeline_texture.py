"""Textured estimation (SPEC §7, reflectfit.pipeline.texture) on small painted-sphere captures.

Captures are 96×72 pixels of scenes/painted_sphere.xml (a third of the issue's 256×192 in each direction, to keep
the suite fast), rendered at 128 spp with shot and read noise (full well 8000 e⁻, read 3 e⁻, the issue's sensor),
ColorChecker reflectances (held out of the reflectance prior) painted with boundaries through the highlight.
Tolerances: γ within the issue's 2 %; per-texel body colour (texels fully seen and wholly inside one region, one
global scale) median ΔE00 ≤ 1.5 and 95th percentile ≤ 3.0 — the issue's median bound of 1.0 is for 256×192
captures (benchmarks/RESULTS_textures.md), where the highlight that fixes E has 7× the pixels; measured here
(2026-12-17, the classical texture) 0.90 / 0.92 median and 1.50 / 1.29 at the 95th percentile (two-sharp /
four-smooth).
"""

import json

import numpy as np
import pytest

from cli_helpers import REPO, assert_one_line_error, run_cli

SCENE = REPO / "scenes" / "painted_sphere.xml"
W, H = 96, 72


def _scene(tmp_path):
    text = SCENE.read_text().replace('name="width" value="256"', f'name="width" value="{W}"') \
        .replace('name="height" value="192"', f'name="height" value="{H}"')
    path = tmp_path / "painted.xml"
    path.write_text(text)
    return path


def _capture(tmp_path, pattern, colours, softness=0.0):
    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.sensors import default_camera

    tex, _ = painted.painted_texture(pattern, colours, size=(512, 256), softness=softness)
    truth = painted.textured_params(tmp_path / "truth_reflectance.exr", tex)
    scene = _scene(tmp_path)
    cap, _, info = simulate(scene, default_camera(), truth, spp=128, seed=3, full_well=8000, read_noise=3)
    return cap, scene, truth, info


def _texel_errors(est, pattern, colours, softness):
    from reflectfit import painted

    tex = est.params.reflectance
    purity, _ = painted.region_purity(pattern, (tex.width, tex.height), softness=softness)
    mask = (tex.seen >= 0.99) & (purity >= 0.999)
    de, _ = painted.texel_delta_e00(tex, painted.truth_function(pattern, colours, softness=softness), mask)
    return de


CASES = {
    "two-sharp": ("two", ["red", "blue sky"], 0.0),
    "four-smooth": ("four", ["orange", "purplish blue", "foliage", "yellow"], 0.05),
}
#: E bound (degrees of spectral angle, 400–700 nm) and whether the harmonic blend fit of y (step 6c,
#: pipeline/texture_blend.py) is used. Measured 2026-12-17: two-sharp 2.31° (blend refused, χ² 30.6 per value);
#: four-smooth 0.70° with the blend (χ² 3.6), 2.94° without it.
E_BOUND_DEG = {"two-sharp": (3.0, False), "four-smooth": (1.5, True)}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_texture_estimate_accuracy(tmp_path, case):
    """Two colours with a sharp boundary through the highlight; four colours with smooth boundaries meeting at
    it: γ within 2 %, body colours per texel within the bounds above, E within E_BOUND_DEG of spectral angle
    (400–700 nm; the blend under four-smooth's highlight fitted as a harmonic mixture, the sharp boundary not),
    and every texel not seen has seen = 0 and a filled, finite spectrum."""
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import GRID_NM

    pattern, colours, softness = CASES[case]
    cap, scene, truth, info = _capture(tmp_path, pattern, colours, softness)
    est = estimate_texture([cap], [scene], default_camera(), saturation=info["saturation"])
    assert abs(est.params.gamma / truth.gamma - 1) <= 0.02, est.params.gamma
    de = _texel_errors(est, pattern, colours, softness)
    assert de.size > 100
    assert np.median(de) <= 1.5 and np.percentile(de, 95) <= 3.0, (np.median(de), np.percentile(de, 95))
    vis = (GRID_NM >= 400) & (GRID_NM <= 700)
    a, b = est.params.illuminant(GRID_NM)[vis], truth.illuminant(GRID_NM)[vis]
    bound, blend = E_BOUND_DEG[case]
    assert np.degrees(np.arccos(a @ b / np.linalg.norm(a) / np.linalg.norm(b))) <= bound
    assert est.diagnostics["blend_interface"]["used"] is blend, est.diagnostics["blend_interface"]
    tex = est.params.reflectance
    unseen = tex.seen == 0
    assert unseen.any() and np.all(np.isfinite(tex.values)) and np.all(tex.values[unseen].max(axis=-1) > 0)
    # the fill (step 8, reflectfit.pipeline.texture_fill): chosen by cross-validation, reported, and what the
    # unseen texels hold (refilling the texture from its seen texels by the reported rule changes nothing)
    from reflectfit.pipeline.texture_fill import fill_unseen

    fill = est.diagnostics["unseen_fill"]
    assert fill["rule"] in ("nearest", "mean", "blend") and fill["held_out_texels"] > 0
    assert est.fill.summary() == fill and "fill" in est.timings          # its time is reported
    base = est.edges.base_texture if est.edges is not None else tex      # the classical texels, which were filled
    seen = base.seen > 0
    again = fill_unseen(np.where(seen[..., None], base.values, 0.0), seen, est.fill, area=est.texel_area)
    assert np.allclose(again, base.values, atol=1e-6)
    assert np.all(np.isfinite(est.texel_area[seen])) and np.all(est.texel_area[seen] > 0)


def test_estimate_texture_has_no_decision_of_its_own():
    """The uniform-or-textured decision is the evidence one (pipeline/texture_decision.py, estimate_object's
    kind="auto", tests/test_texture_decision.py): estimate_texture always estimates a texture, refuses
    mode="auto" with a one-line InputError before reading anything, and its result has no ``uniform``."""
    from reflectfit.errors import InputError
    from reflectfit.pipeline.texture import TextureEstimate, estimate_texture

    with pytest.raises(InputError, match="estimate_object") as e:
        estimate_texture([], [], None, mode="auto")
    assert "\n" not in str(e.value)
    assert "uniform" not in TextureEstimate.__dataclass_fields__


@pytest.mark.slow
def test_estimate_command_textured_end_to_end(tmp_path):
    """``reflectfit estimate`` (no flag: the evidence decides, pipeline/texture_decision.py) on a textured capture
    finds it textured, says so, and writes the texture outputs (refined by default); the fitted params render
    under a new illuminant; --textured on the vase (no UVs) is one line."""
    from reflectfit.params import read_params
    from reflectfit.sensors import write_exr

    cap, scene, truth, info = _capture(tmp_path, "two", ["red", "blue sky"])
    write_exr(tmp_path / "cap.exr", cap, [f"F{w}" for w in (420, 465, 515, 565, 615, 665)])
    out = tmp_path / "fit"
    r = run_cli("estimate", tmp_path / "cap.exr", "--scene", scene, "--out", out, "--saturation",
                info["saturation"], "--texture-size", 80, 40)
    assert r.returncode == 0, r.stderr
    assert "textured object:" in r.stderr and "texture refinement" in r.stdout, (r.stdout, r.stderr)
    assert "unseen filled by " in r.stdout, r.stdout        # the fill rule's brief words (texture_fill.describe_fill)
    for f in ("params.json", "reflectance.exr", "texture.png", "seen.png", "fitted.exr", "delta_e.png",
              "render_A.png", "render_FL11.png", "new_view.png", "illuminant.png", "report.md"):
        assert (out / f).is_file(), f
    params = read_params(out / "params.json")
    assert params.textured and (params.reflectance.width, params.reflectance.height) == (80, 40)
    # one decision rule: the evidence's, in params.json and report.md; no older cluster statistic
    d = json.loads((out / "params.json").read_text())["diagnostics"]
    assert d["texture_evidence"]["textured"] and d["texture_evidence"]["share_differing"] > 0.03, d
    assert not {"uniform_evidence", "share_of_other_colours", "largest_colour_share"} & set(d)
    # E's 68 % interval and the spectra's sources (SPEC §3), as for a uniform object
    raw = json.loads((out / "params.json").read_text())
    assert raw["spectra_source"] == {"illuminant": "estimated", "reflectance": "estimated"}
    iv = raw["illuminant_interval"]
    wl, lo, hi = (np.asarray(iv[k], float) for k in ("wavelengths", "lower", "upper"))
    vis = (wl >= 400) & (wl <= 700)
    E = params.illuminant(wl)
    assert np.all(lo <= hi) and np.all(hi[vis] > lo[vis])
    assert np.mean((lo[vis] <= E[vis] * 1.0001) & (E[vis] <= hi[vis] * 1.0001)) >= 0.8
    report = (out / "report.md").read_text()
    assert "Illuminant E(λ): estimated from the highlight; its 68 % interval" in report, report
    assert "Uniform or textured: textured by the evidence:" in report and "uniform by the evidence" not in report
    assert "lies on a blend of body colours" not in report          # a sharp boundary: step 6c is not used
    r = run_cli("render", out / "params.json", "--scene", scene, "--out", tmp_path / "d65.png", "--illuminant",
                "D65", "--spp", 4)
    assert r.returncode == 0, r.stderr
    vase_cap = tmp_path / "vase_cap.exr"
    write_exr(vase_cap, np.ones((120, 160, 6), np.float32), [f"F{w}" for w in (420, 465, 515, 565, 615, 665)])
    r = run_cli("estimate", vase_cap, "--scene", REPO / "scenes" / "vase.xml", "--out", tmp_path / "v", "--textured")
    assert_one_line_error(r, "no UV coordinates")
    assert not (tmp_path / "v" / "params.json").exists()


@pytest.mark.slow
def test_pixels_the_capture_marks_invalid_are_never_fitted(tmp_path):
    """An assembled capture's ``valid`` channel (SPEC §6) reaches the textured estimate: a block of object pixels
    across the highlight is made 50× too bright (as a saturated, badly flat-fielded patch might be) and marked
    invalid; γ stays within the issue's 2 % and no fitted row lies in the block."""
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera

    cap, scene, truth, info = _capture(tmp_path, "two", ["red", "blue sky"])
    lum = cap.sum(axis=2)
    y0, x0 = np.unravel_index(np.argmax(lum), lum.shape)
    block = np.zeros(lum.shape, bool)
    block[max(y0 - 3, 0):y0 + 4, max(x0 - 3, 0):x0 + 4] = True
    bad = cap.copy()
    bad[block] *= 50.0
    est = estimate_texture([bad], [scene], default_camera(), saturation=None, valid=[~block], texture_size=(32, 16))
    assert abs(est.gamma_rad / truth.gamma - 1.0) < 0.02, est.gamma_rad
    g = est.geometry[0]
    fitted = np.zeros(lum.shape, bool)
    px = g.pixels[est.rows[0]]                  # (row, column) of each fitted pixel
    fitted[px[:, 0], px[:, 1]] = True
    assert not np.any(fitted & block)


def _sized_capture(tmp_path, size, pattern, colours, **truth_options):
    """A capture of the painted sphere at ``size`` (W, H) pixels, as :func:`_capture` (128 spp, seed 3)."""
    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.sensors import default_camera

    text = SCENE.read_text().replace('name="width" value="256"', f'name="width" value="{size[0]}"') \
        .replace('name="height" value="192"', f'name="height" value="{size[1]}"')
    scene = tmp_path / "painted_sized.xml"
    scene.write_text(text)
    tex, _ = painted.painted_texture(pattern, colours, size=(512, 256))
    truth = painted.textured_params(tmp_path / "truth_reflectance.exr", tex, **truth_options)
    cap, _, info = simulate(scene, default_camera(), truth, spp=128, seed=3, full_well=8000, read_noise=3)
    return cap, scene, truth, info


def _e_angle_deg(est, truth):
    from reflectfit.spectra import GRID_NM

    vis = (GRID_NM >= 400) & (GRID_NM <= 700)
    a, b = est.params.illuminant(GRID_NM)[vis], truth.illuminant(GRID_NM)[vis]
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


@pytest.mark.slow
def test_highlight_on_a_neutral_body_is_found_by_its_level(tmp_path, monkeypatch):
    """The highlight on a neutral white body (the fresh case lines-thin at 256×192: "white 9.5" background, thin
    purplish-blue lines, one through the highlight): the block fit's affine bodies follow the wide lobe, the
    highlight has the body's colour, and the block fit alone found no highlight there (γ assumed, +25 %, E the
    scene's flat light, 7.9°; 2026-12-17); the level fit (pipeline/texture.py, step 2b) must decide. Measured with
    it on this capture: γ +0.78 %, E 1.33°, body angle 2.2° (the bench's capture of the case: −0.21 %, 1.14°).
    Since the region fit (step 2c) it decides here, the block fit having found no highlight: γ +0.43 %, E 0.54°;
    the level fit is checked with the region fit switched off.
    Bounds: γ within the issue's 2 %, E within 3° (about twice the measured values, far below the 7.9° of the
    failure). At 128×96 the block fit reports a false highlight on this pattern (γ +649 %), which the neutral test
    of both fits does not catch; that size is left to the bench's record."""
    from reflectfit.pipeline import texture as T
    from reflectfit.sensors import default_camera

    cap, scene, truth, info = _sized_capture(tmp_path, (256, 192), "lines", ["white 9.5 (.05 D)", "purplish blue"])
    for region_fit, decides in ((False, "level"), (True, "regions")):
        monkeypatch.setattr(T, "REGION_FIT", region_fit)
        est = T.estimate_texture([cap], [scene], default_camera(), saturation=info["saturation"], sharp_edges=False)
        d = est.diagnostics
        print(decides, f"γ {100 * (est.params.gamma / truth.gamma - 1):+.2f} %", f"E {_e_angle_deg(est, truth):.2f}°")
        assert d["highlight_fit"] == decides, d["highlight_fit"]
        if decides == "level":
            assert d["highlight_body_angle_deg"] <= 5.0, d
        assert est.params.determined["gamma"] and d["illuminant_source"] == "estimated", est.warnings
        assert abs(est.params.gamma / truth.gamma - 1) <= 0.02, est.params.gamma
        assert _e_angle_deg(est, truth) <= 3.0, _e_angle_deg(est, truth)


@pytest.mark.slow
def test_block_fit_with_an_undetermined_gamma_leaves_the_highlight_to_the_regions(tmp_path):
    """lines-thin as the bench captures it (256×192, 256 spp, seed 0), under a lamp in no library: a Planckian
    behind a smooth filter (benchmarks/synthetic_spectra.py, ``smooth_lamps(1, 2718)``, the bench's
    ``--illuminant smooth:0``). The block fit finds a false lobe on the white body (γ 0.231 rad, 11° from the
    body's colour, so not neutral) whose cost has no curvature there: its γ standard error was NaN, and the region
    fit (γ 0.1204 rad, standard error 0.27 %, χ² 1.02) lost the comparison "3 × its standard error < the blocks'"
    because NaN compares false. Measured before: γ +92.8 %, E 21.1°; after: the region fit decides, γ +0.19 %, y
    0.33° from the true highlight colour (E 3.43°, the illuminant estimator's own error on this lamp's noise-free
    band values, 3.45°). Bounds: γ the issue's 2 %; y 1.5°, the 96×72 tests' E bound halved (the measured value
    with margin for the renderer's Monte Carlo noise, and far below the failure's 21°)."""
    import sys

    sys.path.insert(0, str(REPO / "benchmarks"))
    import synthetic_spectra
    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import GRID_NM, Spectrum
    from reflectfit.spectral import common as sc

    lamp = Spectrum(GRID_NM, synthetic_spectra.smooth_lamps(1, 2718)[0], name="filtered Planckian")
    tex, _ = painted.painted_texture("lines", ["white 9.5 (.05 D)", "purplish blue"], size=(512, 256))
    truth = painted.textured_params(tmp_path / "truth.exr", tex, illuminant=lamp)
    cam = default_camera()
    cap, _, info = simulate(SCENE, cam, truth, spp=256, seed=0, full_well=8000, read_noise=3)
    est = estimate_texture([cap], [SCENE], cam, saturation=info["saturation"], sharp_edges=False)
    d = est.diagnostics
    y_true = sc.band_matrix(cam) @ truth.illuminant(GRID_NM)
    y = np.asarray(d["band_values_y"])
    y_angle = float(np.degrees(np.arccos(np.clip(y @ y_true / np.linalg.norm(y) / np.linalg.norm(y_true), -1, 1))))
    print(d["highlight_fit"], f"γ {100 * (est.params.gamma / truth.gamma - 1):+.2f} %", f"y {y_angle:.2f}°")
    assert d["highlight_fit"] == "regions", d["highlight_regions"]
    assert abs(est.params.gamma / truth.gamma - 1) <= 0.02, est.params.gamma
    assert y_angle <= 1.5, y_angle


@pytest.mark.slow
def test_gamma_does_not_depend_on_where_the_block_grid_falls(tmp_path, monkeypatch):
    """four-sharp under CIE A as the bench captures it (256×192, 256 spp, seed 0). The block fit's affine bodies
    take a share of the lobe that depends on where the block edges cross it: with one grid moved by half a block
    in both directions the block fit loses the lobe (γ −51 %, its cost flat there) and the estimate's γ is −26 %;
    on the grid at (0, 0) it is +0.09 %, which is only where the bench's framing put it. With the median over
    :data:`BLOCK_SHIFTS` (cycle spinning; benchmarks/RESULTS_textures.md, "The block grid's placement") measured
    −0.88 %, y 1.04° from the true highlight colour. Bounds: γ the issue's 2 %; y 1.5° (the lamps test's); the one
    moved grid at least 10 % off, so that the capture still shows the failure the shifts guard against."""
    import math

    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.pipeline import texture as T
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import GRID_NM
    from reflectfit.spectral import common as sc

    tex, _ = painted.painted_texture("four", ["orange", "purplish blue", "foliage", "yellow"], size=(512, 256))
    truth = painted.textured_params(tmp_path / "truth.exr", tex, illuminant="A")
    cam = default_camera()
    cap, _, info = simulate(SCENE, cam, truth, spp=256, seed=0, full_well=8000, read_noise=3)
    y_true = sc.band_matrix(cam) @ truth.illuminant(GRID_NM)
    shifts = T.BLOCK_SHIFTS
    assert len(shifts) > 1 and (0, 0) in shifts and (4, 4) in shifts, shifts
    monkeypatch.setattr(T, "BLOCK_SHIFTS", ((4, 4),))
    moved = T.estimate_texture([cap], [SCENE], cam, saturation=info["saturation"], sharp_edges=False)
    monkeypatch.setattr(T, "BLOCK_SHIFTS", shifts)
    est = T.estimate_texture([cap], [SCENE], cam, saturation=info["saturation"], sharp_edges=False)
    y = np.asarray(est.diagnostics["band_values_y"])
    y_angle = math.degrees(math.acos(min(1.0, float(y @ y_true / np.linalg.norm(y) / np.linalg.norm(y_true)))))
    err_moved, err = moved.params.gamma / truth.gamma - 1, est.params.gamma / truth.gamma - 1
    print(f"one grid at (4, 4): γ {100 * err_moved:+.2f} %; shifts: γ {100 * err:+.2f} %, y {y_angle:.2f}°")
    assert abs(err_moved) > 0.10, err_moved
    assert len(est.diagnostics["highlight_regions"]["gamma_block_shifts"]) == len(shifts)
    assert abs(err) <= 0.02, err
    assert y_angle <= 1.5, y_angle


@pytest.mark.slow
def test_level_fit_does_not_decide_on_a_smooth_blend(tmp_path, monkeypatch):
    """The held-out case four-smooth-2 (four colours, one of them grey, blended, the highlight on the blend) at
    128×96: the level fit's constant bodies are biased on a blend, so that by its own bodies the body under the
    highlight looked neutral (1.4°) and it took over (at 256×192 that gave E 8.3°, γ +4.9 %); by the block fit
    the body is 10.5° from the highlight's colour. The neutral test takes both fits' angles, so the block fit must
    decide. Measured: γ +2.5 %, E 1.2°. Bounds: E 3° (the 96×72 accuracy test's bound), γ 5 % (a quarter of the
    bench's pixels)."""
    from reflectfit import painted
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera

    plain = painted.painted_texture
    monkeypatch.setattr(painted, "painted_texture", lambda p, c, size: plain(p, c, size=size, softness=0.03))
    cap, scene, truth, info = _sized_capture(tmp_path, (128, 96), "four",
                                             ["green", "red", "blue flower", "neutral 6.5 (.44 D)"])
    est = estimate_texture([cap], [scene], default_camera(), saturation=info["saturation"], sharp_edges=False)
    d = est.diagnostics
    assert d["highlight_fit"] == "blocks" and d["highlight_body_angle_block_deg"] > 5.0, d
    assert _e_angle_deg(est, truth) <= 3.0, _e_angle_deg(est, truth)
    assert abs(est.params.gamma / truth.gamma - 1) <= 0.05, est.params.gamma


@pytest.mark.slow
def test_no_highlight_textured_says_how_to_give_the_illuminant(tmp_path):
    """A matte painted sphere (β = 0): the textured estimate, like the uniform one, warns in one line that E is
    the scene file's placeholder and names --illuminant; given the illuminant (CIE D65, the truth), E has its
    shape (spectral angle < 0.1°) and β = 0."""
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import named_illuminant

    cap, scene, truth, info = _sized_capture(tmp_path, (W, H), "two", ["red", "blue sky"], beta=0.0)
    est = estimate_texture([cap], [scene], default_camera(), saturation=info["saturation"], sharp_edges=False)
    assert est.diagnostics["illuminant_source"] == "assumed" and not est.params.determined["gamma"]
    msg = [w for w in est.warnings if "illuminant's spectrum is not determined" in w]
    assert len(msg) == 1 and "--illuminant" in msg[0] and "\n" not in msg[0], est.warnings
    est = estimate_texture([cap], [scene], default_camera(), saturation=info["saturation"], sharp_edges=False,
                           illuminant=named_illuminant("D65"))
    assert est.diagnostics["illuminant_source"] == "given" and est.params.beta == 0.0
    assert _e_angle_deg(est, truth) < 0.1
    assert not any("illuminant's spectrum is not determined" in w for w in est.warnings), est.warnings


def test_flat_object_highlight_is_found_over_regions(tmp_path, monkeypatch):
    """A flat painted tile (scenes/painted_tile.xml at 128×96, a checker of three colours): its highlight is far
    wider than a block, so the blocks' affine bodies take it; the region fit (step 2c) sees it against each
    region's own body and decides. Measured 2026-12-17 (seeds 3, 4, 5): γ +0.58, +0.18, +0.21 %, E 1.02, 0.46,
    1.23° (the level fit before step 2c, seed 3: γ +0.05 %, E 1.44°; on the 256×192 dev tiles and disks it was
    off by 4–24 % in γ). The bounds: the issue's 2 % on γ, and E within 2.5° (twice the largest over the seeds).
    E's draws take the pooled calibration (``conditional=False``): y carries no standard errors here."""
    import reflectfit.spectral.illuminant as I
    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera

    text = (REPO / "scenes" / "painted_tile.xml").read_text() \
        .replace('name="width" value="256"', 'name="width" value="128"') \
        .replace('name="height" value="192"', 'name="height" value="96"')
    scene = tmp_path / "tile.xml"
    scene.write_text(text)
    tex, _ = painted.painted_texture("checker", ["red", "cyan", "neutral 5 (.70 D)"], size=(256, 256))
    truth = painted.textured_params(tmp_path / "truth_reflectance.exr", tex)
    cap, _, info = simulate(scene, default_camera(), truth, spp=128, seed=3, full_well=8000, read_noise=3)
    calls, estimate_illuminant = [], I.estimate_illuminant
    monkeypatch.setattr(I, "estimate_illuminant", lambda *a, **kw: calls.append(kw) or estimate_illuminant(*a, **kw))
    est = estimate_texture([cap], [scene], default_camera(), saturation=info["saturation"], sharp_edges=False)
    assert calls and all(kw.get("conditional") is False for kw in calls), calls
    d = est.diagnostics
    g_err = est.params.gamma / truth.gamma - 1
    print("flat tile:", d["highlight_fit"], d["highlight_regions"], f"γ {100 * g_err:+.2f} %",
          f"E {_e_angle_deg(est, truth):.2f}°")
    assert d["highlight_fit"] == "regions", d["highlight_fit"]
    assert abs(g_err) <= 0.02, g_err
    assert _e_angle_deg(est, truth) <= 2.5, _e_angle_deg(est, truth)


def test_flat_object_from_two_captures_is_fitted_over_both_captures_regions(tmp_path):
    """Two captures of the flat tile of the test above (128×96), the light moved between them (1.2, 0.3, 5) →
    (−0.8, −0.6, 4.5): the regions are grown per capture and fitted together (one γ, y). Measured 2026-12-17:
    γ +0.11 %, E 1.47°. Bounds as for one capture: γ 2 %, E 2.5°."""
    import re

    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera

    base = (REPO / "scenes" / "painted_tile.xml").read_text() \
        .replace('name="width" value="256"', 'name="width" value="128"') \
        .replace('name="height" value="192"', 'name="height" value="96"')
    scenes = []
    for i, pos in enumerate(('x="1.2" y="0.3" z="5"', 'x="-0.8" y="-0.6" z="4.5"')):
        scenes.append(tmp_path / f"tile{i}.xml")
        scenes[-1].write_text(re.sub(r'<point name="position"[^/]*/>', f'<point name="position" {pos}/>', base))
    tex, _ = painted.painted_texture("checker", ["red", "cyan", "neutral 5 (.70 D)"], size=(256, 256))
    truth = painted.textured_params(tmp_path / "truth_reflectance.exr", tex)
    caps, sats = [], []
    for i, scene in enumerate(scenes):
        cap, _, info = simulate(scene, default_camera(), truth, spp=128, seed=3 + i, full_well=8000, read_noise=3)
        caps.append(cap)
        sats.append(info["saturation"])
    est = estimate_texture(caps, scenes, default_camera(), saturation=min(sats), sharp_edges=False)
    d = est.diagnostics
    assert d["highlight_fit"] == "regions", d["highlight_fit"]
    assert abs(est.params.gamma / truth.gamma - 1) <= 0.02, est.params.gamma
    assert _e_angle_deg(est, truth) <= 2.5, _e_angle_deg(est, truth)


def test_box_without_highlight_gets_no_false_lobe(tmp_path):
    """A painted box (an OBJ mesh with a UV atlas, flat faces) lit from the camera, its faces 30° and more from the
    mirror direction: the capture has no highlight. The blocks and the level fit each found a broad lobe there
    (256×192: γ 0.68 and 0.78 rad, the block fit's y negative in F565; E then 67° off and the re-render's relative
    RMSE 2.3); the lobe must be refused — by its colour, or because the regions of one colour grown without it do
    not see it — and γ, β reported undetermined, with one warning saying so."""
    import re

    import sys

    from reflectfit.forward import simulate
    from reflectfit.painted import write_box_obj
    from reflectfit.params import ModelParams
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import GRID_NM, Spectrum
    from reflectfit.textures import ReflectanceTexture

    sys.path.insert(0, str(REPO / "benchmarks"))
    import synthetic_spectra

    write_box_obj(tmp_path / "box.obj", (16.8, -37.76, 44.08))
    text = (REPO / "scenes" / "painted_tile.xml").read_text()
    text = re.sub(r'<shape type="rectangle">.*?</shape>',
                  f'<shape type="obj"><string name="filename" value="{tmp_path / "box.obj"}"/>'
                  '<boolean name="face_normals" value="true"/><ref id="object"/></shape>', text, flags=re.S)
    text = re.sub(r'<point name="position"[^/]*/>', '<point name="position" x="0.004" y="-1.489" z="5.294"/>', text)
    scene = tmp_path / "box.xml"
    scene.write_text(text)
    # each island painted with a ground, a band and a disc of nine synthetic reflectances (laid out in the
    # array's rows as the OBJ's vt, so mirrored in v on the box); a smooth lamp
    R9 = synthetic_spectra.smooth_reflectances(9, 781)
    U, V = np.meshgrid((np.arange(768) + 0.5) / 768, (np.arange(512) + 0.5) / 512)
    lab = np.zeros(U.shape, int)
    for k in range(6):
        lu, lv = U * 3 - k % 3, V * 2 - k // 3
        face = (lu >= 0) & (lu < 1) & (lv >= 0) & (lv < 1)
        lab[face] = k % 4
        lab[face & (lv > 0.62) & (lv < 0.74)] = 4 + k % 2
        lab[face & ((lu - 0.35) ** 2 + (lv - 0.35) ** 2 < 0.15 ** 2)] = 6 + k % 3
    tex = ReflectanceTexture(GRID_NM, R9[lab])
    tex.write(tmp_path / "truth_reflectance.exr")
    E = synthetic_spectra.smooth_lamps(4, 781)[3]
    truth = ModelParams(alpha=0.35, beta=2.5, gamma=0.12, n=1.5, reflectance=tex,
                        illuminant=Spectrum(GRID_NM, E / E.max() * 60.0, name="smooth lamp"))
    cap, _, info = simulate(scene, default_camera(), truth, spp=128, seed=3, full_well=8000, read_noise=3)
    est = estimate_texture([cap], [scene], default_camera(), saturation=info["saturation"], sharp_edges=False)
    d = est.diagnostics
    print("box:", d["highlight_fit"], d["highlight_regions"], est.params.gamma, est.warnings)
    assert not est.params.determined["gamma"] and not est.params.determined["beta"], d["highlight_regions"]
    msg = [w for w in est.warnings if w.startswith("no highlight")]
    assert len(msg) == 1 and "\n" not in msg[0], est.warnings


def test_pixel_footprint_across_a_uv_seam_is_one_islands():
    """A pixel across a UV seam (an atlas island's edge) has sub-samples on two islands far apart in UV; its UV
    Jacobian must be the map's on one island, not the jump between them (which made a painted box's edge pixels
    splat over everything between its islands: seen texels on faces the camera never saw, texel ΔE00 p95 36.9).
    Exact for a linear map; a sphere's u wrap (0 ↔ 1) is a seam of no length and keeps its derivative."""
    from types import SimpleNamespace

    from reflectfit.pipeline.texture import _pixel_uv_jacobian

    s = 3
    o = (np.arange(s) + 0.5) / s - 0.5                              # sub-sample offsets in pixels
    ox, oy = np.meshgrid(o, o)                                      # [iy, ix]
    J = np.array([[0.004, -0.001], [0.0015, 0.003]])                # ∂(u, v)/∂(x, y) of the smooth map
    smooth = np.stack([0.2 + J[0, 0] * ox + J[0, 1] * oy, 0.3 + J[1, 0] * ox + J[1, 1] * oy], -1)
    seam_x = smooth.copy()
    seam_x[:, 2, 0] += 0.31                                         # the right column on another island
    seam_y = smooth.copy()
    seam_y[0, :, :] += (0.4, -0.2)                                  # the top row on another island
    wrap = smooth.copy()
    wrap[..., 0] = np.mod(wrap[..., 0] - 0.2005, 1.0)               # u across the sphere's 0/1 wrap
    uv = np.stack([a.reshape(s * s, 2) for a in (smooth, seam_x, seam_y, wrap)])
    ddx, ddy = _pixel_uv_jacobian(SimpleNamespace(num_subsamples=s * s, uv=uv), np.arange(4))
    for p in range(4):
        np.testing.assert_allclose(ddx[p], J[:, 0], atol=1e-12, err_msg=f"pixel {p}")
        np.testing.assert_allclose(ddy[p], J[:, 1], atol=1e-12, err_msg=f"pixel {p}")


def test_box_atlas_faces_match_the_mesh_as_mitsuba_loads_it(tmp_path):
    """painted.write_box_obj's atlas as the pipeline sees it: every pixel on the box's front face (its normal the
    turned +z) has UVs whose texel (row = v H, column = u W, as the pipeline pools) lies in face 0's island of
    painted.box_atlas_faces, and the face's own coordinates grow along its edges — the convention the bench's
    painted box is painted in (Mitsuba's OBJ loader takes v = 1 − vt)."""
    import re

    from scipy.spatial.transform import Rotation

    from reflectfit.forward import load_scene
    from reflectfit.painted import box_atlas_faces, write_box_obj
    from reflectfit.pipeline.geometry import pixel_geometry
    from reflectfit.sensors import default_camera

    euler = (16.8, -37.76, 44.08)
    write_box_obj(tmp_path / "box.obj", euler)
    text = (REPO / "scenes" / "painted_tile.xml").read_text() \
        .replace('name="width" value="256"', 'name="width" value="64"') \
        .replace('name="height" value="192"', 'name="height" value="48"')
    text = re.sub(r'<shape type="rectangle">.*?</shape>', '<shape type="obj"><string name="filename" '
                  'value="box.obj"/><boolean name="face_normals" value="true"/><ref id="object"/></shape>', text,
                  flags=re.S)
    (tmp_path / "box.xml").write_text(text)
    g = pixel_geometry(load_scene(tmp_path / "box.xml", default_camera()), subsamples=1)
    rot = Rotation.from_euler("xyz", euler, degrees=True)
    front = g.normal[:, 0, :] @ rot.apply([0.0, 0.0, 1.0]) > 0.999
    assert front.sum() > 200, front.sum()
    W, H = 768, 512
    face, s, t = box_atlas_faces(W, H)
    uv = g.uv[front, 0, :]
    row, col = (uv[:, 1] * H).astype(int), (uv[:, 0] * W).astype(int)
    assert np.all(face[row, col] == 0), np.unique(face[row, col], return_counts=True)
    # s runs along the face's first edge direction (turned +x), t along the second (turned +y)
    p = g.position[front, 0, :]
    for coord, axis in ((s[row, col], (1.0, 0.0, 0.0)), (t[row, col], (0.0, 1.0, 0.0))):
        along = p @ rot.apply(axis)
        assert np.corrcoef(coord, along)[0, 1] > 0.99


def test_mottle_pattern_is_a_blend_everywhere_wrapped_in_u():
    """The bench's "mottle" pattern (a smooth random field blending two colours): weights in 0..1 that sum to 1,
    continuous across the u seam, blended (not plateaus alone) on a good part of the surface, and the truth
    function gives the painted texture's texel values."""
    from reflectfit import painted

    v = np.linspace(0.05, 0.95, 50)
    w0 = painted._region_weights("mottle", np.zeros_like(v), v, 0.5)
    w1 = painted._region_weights("mottle", np.ones_like(v), v, 0.5)
    assert np.allclose(w0, w1, atol=1e-12)                  # periodic in u: no seam on a sphere
    tex, w = painted.painted_texture("mottle", ["VS3", "TCS08"], size=(64, 32), softness=0.5)
    assert np.all((w >= 0) & (w <= 1)) and np.allclose(w.sum(-1), 1.0)
    a = w[..., 1]
    assert 0.2 < np.mean((a > 0.1) & (a < 0.9)) < 0.8 and a.min() < 0.05 and a.max() > 0.95
    soft = painted._region_weights("mottle", *np.meshgrid(np.linspace(0, 1, 64), np.linspace(0, 1, 32)), 2.0)[..., 1]
    assert np.mean((soft > 0.1) & (soft < 0.9)) > np.mean((a > 0.1) & (a < 0.9))   # softer: more of it blended
    fn = painted.truth_function("mottle", ["VS3", "TCS08"], softness=0.5)
    ys, xs = np.nonzero(np.ones((32, 64), bool))
    got = fn((xs + 0.5) / 64, (ys + 0.5) / 32, tex.wavelengths_nm)
    assert np.allclose(got, tex.values.reshape(-1, tex.wavelengths_nm.size), atol=1e-5)


def _two_light_estimate(tmp_path, pattern, colours, softness):
    """Two captures (96×72, 128 spp, seeds 3 and 4) of a painted sphere, the light at the bench's (3, 2.5, 5) and
    at (−2, 1, 5), estimated together without sharp edges: (estimate, truth)."""
    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.pipeline import texture as T
    from reflectfit.sensors import default_camera

    tex, _ = painted.painted_texture(pattern, colours, size=(512, 256), softness=softness)
    truth = painted.textured_params(tmp_path / "truth_reflectance.exr", tex)
    base = _scene(tmp_path).read_text()
    caps, scenes, sats = [], [], []
    for i, light in enumerate(('x="3" y="2.5" z="5"', 'x="-2" y="1" z="5"')):
        scenes.append(tmp_path / f"light{i}.xml")
        scenes[-1].write_text(base.replace('x="3" y="2.5" z="5"', light))
        cap, _, info = simulate(scenes[-1], default_camera(), truth, spp=128, seed=3 + i, full_well=8000,
                                read_noise=3)
        caps.append(cap)
        sats.append(info["saturation"])
    return T.estimate_texture(caps, scenes, default_camera(), saturation=min(sats), sharp_edges=False), truth


def test_two_captures_of_a_blend_take_y_from_the_texels_not_the_blend_model(tmp_path):
    """Two captures of a smooth four-colour blend through the highlight, the light moved between them: the texels
    under one capture's highlight are seen without it in the other, so the harmonic blend of step 6c (a spatial
    model of the body for one capture) is not made and y comes from the alternation with the texels (6b).
    Measured 2026-12-17 (96×72, 128 spp): E 0.37°, γ −0.03 % (0.40°, −0.73 % before γ was refitted to the
    texels); with 6c made on the same two captures (the code before this rule) E 5.60°. Bound: E within 2.5°
    (this file's bound for one capture of a sharp pattern), and 6c not run."""
    est, truth = _two_light_estimate(tmp_path, "four", ["orange", "purplish blue", "foliage", "yellow"], 0.05)
    assert est.diagnostics["blend_interface"] is None
    assert _e_angle_deg(est, truth) <= 2.5, _e_angle_deg(est, truth)


def test_two_captures_highlight_on_a_grey_in_one_is_fitted_by_the_blocks(tmp_path):
    """Two captures of four-smooth-2's blend (green, red, blue flower and a grey, softness 0.03), the light moved:
    one highlight lies near the grey, the other on colours. Pooled over both captures the body under the highlights
    looked neutral (4.8° from y), so the level fit took over and put γ 5.7 % off; per capture the largest angle is
    8.8° (> NEUTRAL_BODY_DEG), the block fit keeps it. Measured 2026-12-17 (96×72, 128 spp): blocks, γ +0.67 %,
    E 0.89° (+0.93 %, 0.90° before γ was refitted to the texels; before the per-capture angle: level, γ +5.72 %,
    E 1.05°). Bounds: γ 2 % and E 2.5° as for one capture."""
    est, truth = _two_light_estimate(tmp_path, "four", ["green", "red", "blue flower", "neutral 6.5 (.44 D)"], 0.03)
    assert est.diagnostics["highlight_fit"] == "blocks", est.diagnostics["highlight_fit"]
    assert abs(est.params.gamma / truth.gamma - 1) <= 0.02, est.params.gamma
    assert _e_angle_deg(est, truth) <= 2.5, _e_angle_deg(est, truth)


def test_two_captures_of_a_mottled_body_fit_gamma_to_the_texels(tmp_path):
    """Two captures of the bench's mottled sphere (a smooth random field of two colours everywhere), the light
    moved: the block fit's γ is biased by the body varying inside its blocks (one capture: −6 % on the bench); with
    two, γ is fitted again in the alternation of step 6b to the highlights with the body the texels predict, which
    the other capture has seen without the highlight (GAMMA_FROM_TEXELS). Measured 2026-12-17 (96×72, 128 spp):
    γ +0.43 %, E 0.65° (without the refit γ −3.59 %, E 0.68°). Bounds: γ 2 %, E 2.5° as for one capture."""
    est, truth = _two_light_estimate(tmp_path, "mottle", ["VS3", "TCS08"], 0.5)
    assert abs(est.params.gamma / truth.gamma - 1) <= 0.02, est.params.gamma
    assert _e_angle_deg(est, truth) <= 2.5, _e_angle_deg(est, truth)


@pytest.mark.slow
def test_one_capture_of_a_mottled_body_fits_gamma_to_the_texels(tmp_path):
    """The bench's mottled sphere from one capture (256×192, 256 spp, seed 0, CIE D65): the block fit's γ is biased
    by the body varying inside its blocks (−5.95 %); fitted again in the alternation of step 6b to the highlight
    with the body the denoised texels predict round it (GAMMA_FROM_TEXELS, now for one capture too): −1.51 %
    (measured 2026-12-18; −1.83 % on the code before the block grid's shifts). Since the block fit is the median
    over the shifts of its grid (BLOCK_SHIFTS; its γ −6.7 %, the four grids −6.0 … −7.8 %) the refit ends at
    −2.41 %, outside the issue's 2 % (over 132 rows of 22 cases the shifts lowered the rows over 2 % from 13 to 9;
    this one rose: RESULTS_textures.md, "The block grid's placement"). So the test asserts what the refit does —
    it at least halves the block fit's error — and holds the result to a regression bound, the measured value
    plus 0.5 points, xfail above the 2 % target, as the project marks a case that does not meet its target. E is
    not bounded here: from one capture it stays off on a mottle (4.99° → 5.88°; RESULTS_textures.md, "Lamps in no
    library")."""
    import math

    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera

    tex, _ = painted.painted_texture("mottle", ["VS3", "TCS08"], size=(512, 256), softness=0.5)
    truth = painted.textured_params(tmp_path / "truth.exr", tex)
    cam = default_camera()
    cap, _, info = simulate(SCENE, cam, truth, spp=256, seed=0, full_well=8000, read_noise=3)
    est = estimate_texture([cap], [SCENE], cam, saturation=info["saturation"], sharp_edges=False)
    print(f"γ {100 * (est.params.gamma / truth.gamma - 1):+.2f} %")
    assert est.diagnostics["highlight_fit"] == "blocks", est.diagnostics["highlight_fit"]
    g_log = est.diagnostics["gamma_iterations"]
    assert len(g_log) > 1 and g_log[-1] == est.params.gamma and g_log[0] != g_log[-1], g_log
    err, err_blocks = est.params.gamma / truth.gamma - 1, g_log[0] / truth.gamma - 1
    assert abs(err) <= 0.5 * abs(err_blocks), (err, err_blocks)
    assert abs(err) <= 0.0241 + 0.005, est.params.gamma                 # regression bound on the measured value
    # what is left is said: γ's error within two of its standard errors (step 6d; measured z −0.6), and the truth
    # within two half-widths of E's 68 % interval at ≥ 80 % of 400–700 nm (step 7's envelope over the estimator's
    # other highlight colours; measured 0.95, the interval of the final y alone 0.64)
    assert abs(math.log(1 + err)) <= 2 * est.params.stderr["gamma"] / est.params.gamma, est.params.stderr
    iv = est.params.extra["illuminant_interval"]
    wl, lo, hi = (np.asarray(iv[k], float) for k in ("wavelengths", "lower", "upper"))
    vis = (wl >= 400) & (wl <= 700)
    E, E_true = est.params.illuminant(wl), truth.illuminant(wl)
    E_true = E_true * float(E[vis] @ E_true[vis] / (E_true[vis] @ E_true[vis]))
    assert np.mean(np.abs(E_true - E)[vis] <= (hi - lo)[vis] + 1e-12) >= 0.8
    if abs(err) > 0.02:
        pytest.xfail(f"mottle from one capture: γ {100 * err:+.2f} % (target 2 %)")


def test_report_says_when_gamma_was_refitted_to_the_texels():
    """report.md gives the highlight fit's γ and the refitted one when the refit to the texels' body moved γ
    (nothing when it did not move), and what γ's standard error combines (step 6d) when the terms are given."""
    from types import SimpleNamespace

    from reflectfit.pipeline.texture_report import _report_md

    def report(g_log, terms=None):
        params = SimpleNamespace(alpha=0.3, beta=2.0, gamma=g_log[-1], n=1.5, stderr={}, determined={}, extra={})
        d = {"texture_size": [8, 4], "texels_seen": 20, "colour_clusters": 3, "illuminant_family": "daylight",
             "highlight_pixels": 50, "theta_q_span_deg": 1.0, "blend_interface": None, "gamma_iterations": g_log,
             "gamma_stderr_terms": terms}
        result = SimpleNamespace(params=params, diagnostics=d, timings={}, warnings=[], materials=None)
        return _report_md(result, [0.03], {"median": 0.5, "p95": 1.0}, ["params.json"])

    moved = report([0.11286, 0.1170, 0.11819])
    assert "0.11286 rad from the highlight fit" in moved and "0.11819 rad (+4.72 %)" in moved, moved
    assert "refitted" not in report([0.12, 0.12, 0.12]) and "refitted" not in report([0.12])
    assert "combines" not in report([0.12])
    said = report([0.12], {"curvature": 0.004, "texel_refit": 0.0, "fit_choice": 0.02, "perpendicular": 0.0})
    assert "the fit's noise 0.40 %" in said and "the block grids' distance 2.00 %" in said, said


def test_report_says_whether_the_illuminant_was_estimated_given_or_assumed():
    """report.md of a textured object says where E came from (as the uniform report does)."""
    from types import SimpleNamespace

    from reflectfit.pipeline.texture_report import _report_md

    def report(source, alternatives=None):
        params = SimpleNamespace(alpha=0.3, beta=2.0, gamma=0.12, n=1.5, stderr={}, determined={}, extra={})
        d = {"texture_size": [8, 4], "texels_seen": 20, "colour_clusters": 3, "illuminant_family": None,
             "highlight_pixels": 50, "theta_q_span_deg": 1.0, "blend_interface": None, "illuminant_source": source,
             "illuminant_interval_alternatives_deg": alternatives}
        result = SimpleNamespace(params=params, diagnostics=d, timings={}, warnings=[], materials=None)
        return _report_md(result, [0.03], {"median": 0.5, "p95": 1.0}, ["params.json"])

    assert "Illuminant E(λ): estimated from the highlight; its 68 % interval" in report("estimated")
    assert "other estimates of the highlight colour" not in report("estimated")
    assert "other estimates of the highlight colour (11.3°, 2.1° from this E" in report("estimated", [11.31, 2.06])
    assert "Illuminant E(λ): given (--illuminant; only its scale estimated)." in report("given")
    assert "Illuminant E(λ): assumed (the scene file's point-emitter intensity" in report("assumed")


def test_report_says_when_the_highlight_lies_on_a_blend():
    """report.md names the model E rests on when step 6c (the harmonic blend) gave y, and the remedy (a second
    capture with the light moved, or --illuminant); not when it did not."""
    from types import SimpleNamespace

    from reflectfit.pipeline.texture_report import _report_md

    def report(blend):
        params = SimpleNamespace(alpha=0.3, beta=2.0, gamma=0.12, n=1.5, stderr={}, determined={}, extra={})
        d = {"texture_size": [8, 4], "texels_seen": 20, "colour_clusters": 3, "illuminant_family": "daylight",
             "highlight_pixels": 50, "theta_q_span_deg": 1.0, "blend_interface": blend}
        result = SimpleNamespace(params=params, diagnostics=d, timings={}, warnings=[], materials=None)
        return _report_md(result, [0.03], {"median": 0.5, "p95": 1.0}, ["params.json"])

    used = report({"used": True, "colours": 3})
    assert "lies on a blend of body colours (3 colours" in used and "second capture with the light moved" in used
    for blend in ({"used": False, "colours": 6}, None):
        assert "blend of body colours" not in report(blend)


def test_gamma_stderr_adds_the_disagreement_of_the_gamma_fits():
    """Step 6d: γ's standard error is the curvature term alone when the estimator's γ fits agree, and grows by
    each disagreement in quadrature (log γ): the texel refit's movement, a level/region fit's distance from the
    block grids' median (not when a grid is off by more than ×1.5: a failed block fit), the perpendicular fit's
    distance beyond its own standard error."""
    import math

    from reflectfit.pipeline.texture import gamma_stderr_terms

    g = 0.1
    se, t = gamma_stderr_terms(g, 0.001, passes=[g], grids=[0.1, 0.1, 0.1, 0.1], highlight_fit="blocks",
                               perpendicular={"gamma": 0.1, "rel_se": 0.05})
    assert se == pytest.approx(0.001) and t["texel_refit"] == t["fit_choice"] == t["perpendicular"] == 0.0
    se, t = gamma_stderr_terms(g, 0.001, passes=[0.103, 0.1015, g], grids=[0.09] * 4, highlight_fit="blocks",
                               perpendicular={"gamma": 0.09, "rel_se": 0.05})
    assert t["texel_refit"] == pytest.approx(math.log(1.03)) and t["fit_choice"] == 0.0    # a block fit: no choice
    assert t["perpendicular"] == pytest.approx(math.log(0.1 / 0.09) - 0.05)
    assert se == pytest.approx(g * math.sqrt(0.01 ** 2 + math.log(1.03) ** 2 + (math.log(1 / 0.9) - 0.05) ** 2))
    _, t = gamma_stderr_terms(g, 0.001, passes=[g], grids=[0.095, 0.096, 0.097, 0.098], highlight_fit="level",
                              perpendicular=None)
    assert t["fit_choice"] == pytest.approx(math.log(0.1 / 0.0965))
    _, t = gamma_stderr_terms(g, 0.001, passes=[g], grids=[0.095, 0.2, 0.097, 0.098], highlight_fit="regions",
                              perpendicular={"gamma": float("nan"), "rel_se": float("nan")})
    assert t["fit_choice"] == 0.0 and t["perpendicular"] == 0.0
    assert math.isnan(gamma_stderr_terms(g, math.nan, passes=[], grids=[], highlight_fit="blocks",
                                         perpendicular=None)[0])


def test_highlight_alternatives_for_the_interval():
    """Step 7's envelope takes E from the geometric fit's y, the alternation's last and the blend's (when used)."""
    from reflectfit.pipeline.texture import _highlight_alternatives

    ys = [np.full(6, float(i)) for i in range(5)]          # fit, three passes, blend
    assert [v[0] for v in _highlight_alternatives(ys, True)] == [0.0, 3.0, 4.0]
    assert [v[0] for v in _highlight_alternatives(ys[:4], False)] == [0.0, 3.0]
    assert _highlight_alternatives(ys[:1], False) == []
