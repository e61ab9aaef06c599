"""The indirect-light correction of a textured estimate (reflectfit.pipeline.texture step 11,
reflectfit.pipeline.indirect) on a small capture of the painted vase (scenes/painted_vase.xml: a concave mesh with
UVs, ``path`` integrator, 3 bounces).

The capture is 128×96 pixels, 128 spp, full well 8000 e⁻, read noise 3 e⁻, the vase painted in four ColorChecker
stripes along its height (the top one around the neck, where the vase lights itself most). Measured (2026-12-17)
on this capture (seed 3) and on seeds 4–6: the top stripe's median texel ΔE00 (one global scale over all compared
texels) is 0.80 / 1.20 / 0.87 / 0.90 uncorrected, 0.27 / 0.67 / 0.40 / 0.37 with the correction, and 0.20 / 0.24 /
0.46 / 0.55 for the same object rendered and estimated without interreflections (``max_depth`` 2). The medians
themselves move by up to 0.4 between capture seeds, but the gain of the correction on one capture does not:
0.53 / 0.52 / 0.47 / 0.53.
"""

import numpy as np
import pytest

from cli_helpers import REPO

SCENE = REPO / "scenes" / "painted_vase.xml"
W, H = 128, 96
COLOURS = ["moderate red", "bluish green", "yellow", "blue sky"]


def _scene(tmp_path, max_depth=None, size=(W, H)):
    text = SCENE.read_text().replace('value="meshes/', f'value="{SCENE.parent}/meshes/') \
        .replace('name="width" value="160"', f'name="width" value="{size[0]}"') \
        .replace('name="height" value="120"', f'name="height" value="{size[1]}"')
    if max_depth is not None:
        text = text.replace('<integer name="max_depth" value="3"/>', f'<integer name="max_depth" value="{max_depth}"/>')
    path = tmp_path / f"vase_{max_depth}_{size[0]}x{size[1]}.xml"
    path.write_text(text)
    return path


def _top_stripe_delta_e(est):
    from reflectfit import painted

    tex = est.params.reflectance
    purity, label = painted.region_purity("stripes", (tex.width, tex.height))
    mask = (tex.seen >= 0.99) & (purity >= 0.999)           # one global scale over all compared texels
    de, _ = painted.texel_delta_e00(tex, painted.truth_function("stripes", COLOURS), mask)
    top = label[mask] == label.max()
    return float(np.median(de[top])), int(top.sum())


@pytest.fixture(scope="module")
def estimates(tmp_path_factory):
    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera

    tmp = tmp_path_factory.mktemp("vase")
    cam = default_camera()
    tex, _ = painted.painted_texture("stripes", COLOURS, size=(512, 256))
    truth = painted.textured_params(tmp / "truth.exr", tex)
    out = {"truth": truth}
    for depth in (None, 2):
        scene = _scene(tmp, depth)
        cap, _, info = simulate(scene, cam, truth, spp=128, seed=3, full_well=8000, read_noise=3)
        variants = {"direct": {}} if depth == 2 else {"uncorrected": {"indirect_iterations": 0}, "corrected": {}}
        for name, kw in variants.items():
            out[name] = estimate_texture([cap], [scene], cam, saturation=info["saturation"], sharp_edges=False, **kw)
    return out


def test_correction_brings_the_self_lit_texels_to_the_direct_light_truth(estimates):
    """Texels the vase lights itself are biased by its interreflections unless corrected. The corrected top stripe
    must be at least 0.25 ΔE00 closer to the truth than the uncorrected one (the gain measured on four capture
    seeds is 0.47–0.53; without the correction it is 0) and within 0.5 of the same object estimated without
    interreflections (measured −0.18 … +0.43 over the four seeds, the direct-only medians spreading 0.20–0.55)."""
    unc, n_unc = _top_stripe_delta_e(estimates["uncorrected"])
    cor, n_cor = _top_stripe_delta_e(estimates["corrected"])
    ref, _ = _top_stripe_delta_e(estimates["direct"])
    assert n_unc > 200 and n_cor > 200
    assert cor <= unc - 0.25, (unc, cor, ref)
    assert cor <= ref + 0.5, (unc, cor, ref)


def test_correction_runs_only_where_the_integrator_interreflects(estimates):
    corr = estimates["corrected"]
    summary = corr.diagnostics["indirect_correction"]
    assert summary["iterations"] == 3 and len(summary["log"]) == 3
    share = [step["indirect_share"][0] for step in summary["log"]]
    assert all(0.002 < s < 0.2 for s in share), share                 # a few % of the signal, positive
    assert corr.indirect_light is not None and corr.indirect_light[0].shape == (H, W, 6)
    assert abs(corr.params.gamma / estimates["truth"].gamma - 1) < 0.02
    for name in ("uncorrected", "direct"):
        assert estimates[name].indirect_light is None
        assert "indirect_correction" not in estimates[name].diagnostics


def test_negative_iterations_are_refused_in_one_line(tmp_path):
    from reflectfit.errors import InputError
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera

    with pytest.raises(InputError, match="indirect_iterations -1") as e:
        estimate_texture([np.ones((H, W, 6))], [_scene(tmp_path)], default_camera(), indirect_iterations=-1)
    assert "\n" not in str(e.value)


def test_refinement_after_the_correction_fits_the_direct_light(tmp_path, monkeypatch):
    """After the indirect-light correction the Dr.Jit refinement fits the captures minus the interreflected light the
    correction subtracted, rendering with the path tracer limited to direct light (``max_depth`` 2, differentiable
    ``prb``); without a correction (``indirect_iterations=0``) it fits the captures as they are with the scene's own
    3 bounces. A 64×48 capture, one correction step and two refinement iterations at few spp: what is checked is
    what the refinement rendered and fitted, not its accuracy (benchmarks/RESULTS_textures.md)."""
    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.pipeline import texture_refine as TR
    from reflectfit.pipeline.texture import direct_captures, estimate_texture
    from reflectfit.sensors import default_camera

    cam = default_camera()
    tex, _ = painted.painted_texture("stripes", COLOURS, size=(256, 128))
    truth = painted.textured_params(tmp_path / "truth.exr", tex)
    scene = _scene(tmp_path, size=(64, 48))
    cap, _, info = simulate(scene, cam, truth, spp=32, seed=3, full_well=8000, read_noise=3)
    fitted = []
    init = TR._Target.__init__

    def spy(self, loaded, params, capture, *args, **kwargs):
        fitted.append(np.array(capture, np.float64))
        init(self, loaded, params, capture, *args, **kwargs)

    monkeypatch.setattr(TR._Target, "__init__", spy)
    quick = dict(iterations=2, spp=1, check_spp=2, reference_spp=4)
    for steps, depth in ((1, 2), (0, 3)):
        fitted.clear()
        est = estimate_texture([cap], [scene], cam, saturation=info["saturation"], sharp_edges=False,
                               indirect_iterations=steps)
        r = TR.refine_texture(est, [cap], cam, **quick)
        assert r.integrators == [{"type": "prb", "max_depth": depth}], (steps, r.integrators)
        assert r.summary()["integrators"] == r.integrators
        assert len(fitted) == 1
        if steps:
            assert r.direct_captures and est.indirect_light[0] is not None
            expected = direct_captures(est, [cap])[0]
            assert np.array_equal(fitted[0], expected)
            assert np.abs(fitted[0] - cap).max() > 0           # the interreflected light was taken out
        else:
            assert not r.direct_captures and est.indirect_light is None
            assert np.array_equal(fitted[0], np.asarray(cap, np.float64))
