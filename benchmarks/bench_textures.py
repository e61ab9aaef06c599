"""Textured estimation against the targets of issue 9 (benchmarks/RESULTS_textures.md).

Painted spheres (scenes/painted_sphere.xml, 256×192) of ColorChecker reflectances (BabelColor Average, held out of
the reflectance prior) under CIE D65, simulated at 256 spp with full well 8000 e⁻ and read noise 3 e⁻, estimated
by ``reflectfit.pipeline.texture.estimate_texture``; per case it prints γ error, E spectral angle, per-texel body
colour ΔE00 under D65 (texels fully seen and wholly inside one region, one global scale: median and 95th
percentile), the relative RMSE of renders of the estimate against the truth in a new view with the light moved
(over the whole object, and over the part of it seen in the capture) and in the capture view under CIE A (same
seed and spp, so common Monte Carlo noise cancels), the estimate's wall-clock time and the process's peak RSS.

"dev" cases are the patterns and colours the method's settings were chosen on (tests/test_pipeline_texture.py and
the development runs); "held-out" cases use patterns/colours that were not looked at while choosing them; "fresh"
cases (a checkerboard, thin lines, a gradient over the whole object, saturated CIE TCS / NIST CQS colours meeting at
the highlight, a painted cylinder) were added on 2026-12-17, after the method was fixed, and run once
(RESULTS_textures.md, "Fresh cases"); all but three-saturated have shaped the method since and are "dev" now
(the commands in RESULTS_textures.md that say ``--set fresh --cases NAME`` were run while they were fresh).

    python benchmarks/bench_textures.py [--quick] [--classical] [--materials] [--refine] [--cases a,b] [--set S]
                                        [--texture-size W H [--edge-variants]] [--command-path] [--raster-truth]
                                        [--save DIR] [--illuminant LAMP] [--spp N]

The default rows are ``estimate_texture``'s default: the classical texels with their sharp boundaries
reconstructed (reflectfit.pipeline.texture_edges; "edges"). With ``--classical`` the classical texture (the one
the edges were reconstructed on, ``estimate --no-sharp-edges``) is printed above it, from the same estimate.

With ``--refine`` each case's classical estimate is also refined by differentiable rendering (``estimate
--refine-texture``, reflectfit.pipeline.texture_refine) and the same columns are printed for the refined texture
(the classical one when the refinement rejected itself), with the number of texels refined, the held-out pixels'
χ² per value on the check renders and the process's peak RSS so far.

With ``--texture-size W H`` the estimates have that texture size (``estimate --texture-size``: the texture written
has it, the edges fitted 2× finer and written as the least-squares approximation of that raster's bilinear field);
``--edge-variants`` then also prints, from the same classical texture, the edges fitted on the written raster itself
(factor 1) and the 2× fit area-averaged onto it.

With ``--command-path`` each case is estimated as ``reflectfit estimate`` does by default
(``reflectfit.pipeline.uniform_or_textured.estimate_object``, kind "auto": the uniform/textured decision on the
uniform fit's residual, then the texture refined by differentiable rendering and its sharp boundaries
reconstructed); a "decision" column says which it chose and the share of differing windows. An object found
uniform is scored as a texture holding its one S(λ) everywhere. ``--save DIR`` writes each case's capture
(``DIR/NAME/capture.exr``), true parameters (``truth.json``) and simulated saturation (``saturation.txt``) for the
command itself.

With ``--illuminant LAMP`` the truth is lit by another lamp than CIE D65: a colour-science name, or ``smooth:K`` /
``led:K``, the K-th synthetic smooth lamp / phosphor LED of ``benchmarks/synthetic_spectra.py`` drawn with seed
:data:`LAMP_SEED` (in no library); ``--spp N`` sets the captures' samples per pixel (under an LED use 1024 or more:
the renderer's spectral Monte Carlo noise is a colour noise real cameras do not have; RESULTS_textures.md, "Lamps in
no library").

With ``--raster-truth`` the per-texel ΔE00 is also printed against the truth as the capture rendered it — the
512×256 truth raster's bilinear field (``painted.raster_truth_function``) — rather than the sharp pattern: the two
differ within about one truth texel of a boundary, which matters only for features a few texels wide
("lines": RESULTS_textures.md, "Thin features").

With ``--materials`` each case is also regularised towards K = its number of distinct colours (``estimate
--materials K``, reflectfit.pipeline.texture_materials) and the same columns are printed for that texture, with
its departure from the free texture (ΔE00 over the seen texels).
"""

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

CASES = [
    # name, pattern, colours, softness, set
    ("two-sharp", "two", ["red", "blue sky"], 0.0, "dev"),
    ("four-sharp", "four", ["orange", "purplish blue", "foliage", "yellow"], 0.0, "dev"),
    ("four-smooth", "four", ["orange", "purplish blue", "foliage", "yellow"], 0.05, "dev"),
    ("stripes-smooth", "stripes", ["dark skin", "bluish green", "moderate red", "yellow green"], 0.04, "dev"),
    ("disc-sharp", "disc", ["cyan", "magenta"], 0.0, "held-out"),
    ("stripes-sharp", "stripes", ["light skin", "blue", "orange yellow", "purple"], 0.0, "held-out"),
    ("four-smooth-2", "four", ["green", "red", "blue flower", "neutral 6.5 (.44 D)"], 0.03, "held-out"),
    # added after the method was fixed (2026-12-17) as the set "fresh", run once each: patterns and colours nobody
    # had looked at. Four of them have shaped the method since and are dev cases now: checker-3 and lines-thin (the
    # level fit of the highlight, the strips, the junction radii), gradient-v (the denoising of step 6),
    # cylinder-checker (the fill of unseen texels was measured on it twice).
    ("checker-3", "checker", ["magenta", "yellow green", "neutral 8 (.23 D)"], 0.0, "dev"),
    ("lines-thin", "lines", ["white 9.5 (.05 D)", "purplish blue"], 0.0, "dev"),
    ("gradient-v", "gradient", ["blue sky", "orange"], 0.0, "dev"),
    ("three-saturated", "three", ["VS15", "VS8", "TCS12"], 0.0, "fresh"),
    ("cylinder-checker", "checker", ["red", "cyan", "neutral 5 (.70 D)"], 0.0, "dev", "painted_cylinder.xml"),
    # smooth blends added (2026-12-17, fifth session) as fresh cases before step 6c (the interface colour under
    # blends) was judged on them, run once each with 6c off and on; since then 6c's merge was decided on them and
    # four-smooth-3 was used to diagnose it, so they are dev cases now.
    ("stripes-smooth-2", "stripes", ["VS2", "VS9", "TCS05", "neutral 8 (.23 D)"], 0.05, "dev"),
    ("four-smooth-3", "four", ["VS12", "VS4", "TCS09", "yellow"], 0.04, "dev"),
    ("two-smooth-2", "two", ["VS1", "TCS10"], 0.05, "dev"),
    ("two-smooth", "two", ["purple", "VS13"], 0.06, "dev"),
    ("disc-smooth", "disc", ["VS5", "TCS11"], 0.04, "dev"),
    # a continuous random field blending two colours (stone, wood, a mottled glaze), added (2026-12-17, eighth
    # session) as fresh cases and run once each: a blend almost everywhere, mostly plateaus with soft transitions
    # ("mottle", softness 0.5 of the field) and soft throughout ("mottle-soft", 2.0)
    ("mottle", "mottle", ["VS3", "TCS08"], 0.5, "dev"),
    ("mottle-soft", "mottle", ["VS14", "TCS06"], 2.0, "dev"),
    # a correction of y for them (step 6d, a Gaussian process of the body round the highlight; branch gpy, not
    # merged) was tried on those two, so they are dev cases; three more, with other fields and colours, were added
    # as fresh cases to judge it and run once each with it off (main's code) and on
    ("mottle-b", "mottle-b", ["VS7", "TCS03"], 1.0, "fresh"),
    ("mottle-c", "mottle-c", ["VS10", "TCS14"], 3.0, "fresh"),
    ("mottle-c-sharp", "mottle-c", ["VS11", "TCS01"], 0.5, "fresh"),
]


def _moved(scene_text):
    """The scene with the camera turned 30° about the object (world y) and the light moved (the painted sphere's
    and the painted cylinder's camera and light)."""
    import math
    import re

    d = float(re.search(r'origin="0, 0, ([0-9.]+)"', scene_text).group(1))
    a = math.radians(30.0)
    ox, oz = d * math.sin(a), d * math.cos(a)
    out = scene_text.replace(f'origin="0, 0, {d:g}"', f'origin="{ox:.6f}, 0, {oz:.6f}"') \
        .replace('x="3" y="2.5" z="5"', 'x="-2" y="3" z="5"').replace('x="-3" y="1.5" z="5"', 'x="2" y="2.5" z="5"')
    assert out.count("origin=") == 1 and out != scene_text
    return out


def _uniform_as_texture(params, size=(423, 275)):
    """A copy of a uniform estimate whose reflectance is a texture holding its one S(λ) everywhere (for scoring)."""
    import copy

    from reflectfit.textures import TEXTURE_WAVELENGTHS_NM, ReflectanceTexture

    q = copy.copy(params)
    S = np.asarray(params.reflectance(TEXTURE_WAVELENGTHS_NM), float)
    W, H = size
    q.reflectance = ReflectanceTexture(TEXTURE_WAVELENGTHS_NM, np.broadcast_to(S, (H, W, S.size)).copy(),
                                       np.ones((H, W)))
    return q


def _rel_rmse(a, b, mask):
    d = (a - b)[mask]
    return float(np.sqrt(np.mean(d ** 2)) / np.sqrt(np.mean(b[mask] ** 2)))


def _seen_fraction(path, cam, params, tmp):
    import copy

    from reflectfit.forward import load_scene, render_bands
    from reflectfit.textures import ReflectanceTexture

    t = params.reflectance
    sums = []
    for name, values in (("seen", np.repeat(t.seen[..., None], t.wavelengths_nm.size, axis=-1)),
                         ("one", np.ones_like(t.values))):
        q = copy.copy(params)
        q.beta = 0.0
        q.reflectance = ReflectanceTexture(t.wavelengths_nm, values, t.seen)
        q.reflectance.write(tmp / f"{name}.exr")
        sums.append(render_bands(load_scene(path, cam, q), spp=16, seed=5).sum(-1))
    return np.where(sums[1] > 0, sums[0] / np.maximum(sums[1], 1e-30), 0.0)


def _refined(est, cap, cam):
    """A copy of the classical estimate with the texture refinement applied (the classical one left as it is)."""
    import copy

    from reflectfit.pipeline.texture import apply_texture_refinement

    e = copy.copy(est)
    e.params = copy.copy(est.params)
    e.diagnostics, e.timings, e.warnings = dict(est.diagnostics), dict(est.timings), list(est.warnings)
    return apply_texture_refinement(e, [cap], cam)


def _classical(est):
    """A copy of the estimate with the texture its edges were reconstructed on (the classical texture)."""
    import copy

    e = copy.copy(est)
    e.params = copy.copy(est.params)
    e.params.reflectance = est.edges.base_texture
    e.diagnostics = dict(est.diagnostics, texture_size=[est.edges.base_texture.width, est.edges.base_texture.height])
    return e


def _edges_variant(est, cap, cam, **options):
    """A copy of the estimate with its edges made again from the classical texture with ``options``
    (:func:`reflectfit.pipeline.texture_edges.apply_edge_reconstruction`)."""
    import copy

    from reflectfit.pipeline.texture_edges import apply_edge_reconstruction

    e = _classical(est)
    e.diagnostics, e.timings = dict(e.diagnostics), dict(est.timings)
    return apply_edge_reconstruction(e, [cap], cam, **options)


#: ``--edge-variants``: the ways of writing the edges at a fixed texture size (the classical one).
EDGE_VARIANTS = (("edges fitted on the written raster (factor 1)", {"factor": 1}),
                 ("edges fitted 2x finer, area-averaged", {"factor": 2, "keep_size": True}),
                 ("edges fitted 2x finer, least-squares bilinear", {"factor": 2, "keep_size": "lsq"}))


LAMP_SEED = 2718     # --illuminant smooth:K / led:K draw from this seed, used nowhere else


def probe_lamp(spec, seed=LAMP_SEED):
    """The truth's illuminant for ``--illuminant``: a colour-science name, or ``smooth:K`` / ``led:K``, the K-th
    lamp of ``synthetic_spectra.smooth_lamps`` / ``phosphor_leds`` drawn with ``seed`` (default :data:`LAMP_SEED`;
    in no library)."""
    from reflectfit.spectra import GRID_NM, Spectrum

    kind, _, k = spec.partition(":")
    if kind in ("smooth", "led") and k.isdigit():
        from synthetic_spectra import phosphor_leds, smooth_lamps

        draw = smooth_lamps if kind == "smooth" else phosphor_leds
        return Spectrum(GRID_NM, draw(int(k) + 1, seed)[int(k)], name=spec)
    return spec


def own_floor_deg(spec):
    """Spectral angle (400–700 nm) of ``estimate_illuminant`` from the lamp's noise-free band values under the
    default camera (0.5 % declared noise): what any estimate of E from a highlight of that lamp starts from."""
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import GRID_NM, named_illuminant
    from reflectfit.spectral import common as sc
    from reflectfit.spectral.illuminant import estimate_illuminant

    lamp = probe_lamp(spec)
    E = (named_illuminant(lamp) if isinstance(lamp, str) else lamp)(GRID_NM)
    cam = default_camera()
    est = estimate_illuminant(sc.band_matrix(cam) @ E, cam, noise=0.005)
    return sc.spectral_angle_deg(est.spectrum.values, E)


def capture(name, pattern, colours, softness, tmp, *, scene_name="painted_sphere.xml", illuminant="D65", spp=256,
            seed=0, camera=None):
    """The bench's capture of one case: the painted texture (512×256 texels), the truth (its reflectance written
    under ``tmp``, lit by :func:`probe_lamp` of ``illuminant``) and its simulated capture (full well 8000 e⁻, read
    noise 3 e⁻, ``spp`` samples per pixel, noise ``seed``) through ``camera`` (default: the default camera).
    Returns (scene path, texture, truth ModelParams, capture (H, W, K), simulate's info)."""
    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.sensors import default_camera

    scene = REPO / "scenes" / scene_name
    tex, _ = painted.painted_texture(pattern, colours, size=(512, 256), softness=softness)
    truth = painted.textured_params(tmp / f"{name}_truth.exr", tex, illuminant=probe_lamp(illuminant))
    cap, _, info = simulate(scene, camera or default_camera(), truth, spp=spp, seed=seed, full_well=8000,
                            read_noise=3)
    return scene, tex, truth, cap, info


def run_case(name, pattern, colours, softness, tmp, *, spp=256, materials=False, refine=False, classical=False,
             texture_size=None, edge_variants=False, scene_name="painted_sphere.xml", command_path=False, save=None,
             illuminant="D65"):
    """The metrics of one case for the free texture, and (``materials``) for the texture regularised towards the
    true number of colours (the same estimate, then ``apply_materials``): a list of one or two dicts."""
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.pipeline.texture_materials import apply_materials
    from reflectfit.sensors import default_camera

    cam = default_camera()
    scene, tex, truth, cap, info = capture(name, pattern, colours, softness, tmp, scene_name=scene_name,
                                           illuminant=illuminant, spp=spp, camera=cam)
    if save is not None:
        from reflectfit.params import write_params
        from reflectfit.sensors import write_exr

        d = Path(save) / name
        d.mkdir(parents=True, exist_ok=True)
        write_exr(d / "capture.exr", cap, cam.band_names)
        truth.reflectance.write(d / "truth_reflectance.exr")
        write_params(d / "truth.json", truth)
        (d / "saturation.txt").write_text(f"{info['saturation']!r}\n")
    t0 = time.perf_counter()
    decision = None
    if command_path:
        from reflectfit.forward.scene import load_scene as load
        from reflectfit.pipeline.uniform_or_textured import estimate_object

        est = estimate_object([cap], [load(scene, cam)], cam, kind="auto", saturation=info["saturation"],
                              texture_size=texture_size, seed=1)
        ev = est.params.extra.get("diagnostics", {}).get("texture_evidence")
        if est.params.textured:
            decision = "textured" + (f" ({ev['share_differing']:.2f})" if ev else "")
        else:
            decision = "uniform" + (f" ({ev['share_differing']:.2f})" if ev else "")
            est.params = _uniform_as_texture(est.params)
            est.diagnostics = dict(getattr(est, "diagnostics", None) or {}, texture_size=[423, 275])
            for attr in ("materials", "refinement"):
                setattr(est, attr, None)
    else:
        est = estimate_texture([cap], [scene], cam, saturation=info["saturation"], texture_size=texture_size)
    seconds = time.perf_counter() - t0
    variants = [("command" if command_path else "edges", est, seconds)]
    if edge_variants:
        for label, options in EDGE_VARIANTS:
            e = _edges_variant(est, cap, cam, **options)
            variants.append((label, e, e.edges.seconds))
    if classical:
        variants.insert(0, ("classical", _classical(est), seconds - est.timings.get("edges", 0.0)))
    if materials:
        t0 = time.perf_counter()
        k = len(set(colours))
        variants.append((f"K={k}", apply_materials(est, k), time.perf_counter() - t0))
    if refine:
        r = _refined(est, cap, cam)
        variants.append(("refined" if r.refinement.accepted else "refined (rejected)", r, r.refinement.seconds))

    return score(name, pattern, colours, softness, tmp, scene, cam, truth, tex, variants, decision=decision)


def score(name, pattern, colours, softness, tmp, scene, cam, truth, tex, variants, *, decision=None, moved=None,
          new_illuminant="A"):
    """The bench's metrics of estimates of one case (``variants``: (label, estimate, seconds), an estimate having
    ``params`` and ``diagnostics``): γ error, E angle, per-texel ΔE00 under D65 (fully seen texels wholly inside one
    region, one global scale), renders against the truth in the ``moved`` scene (default: :func:`_moved` of
    ``scene``) and in the capture view under ``new_illuminant``; a list of dicts, one per variant."""
    from reflectfit import painted
    from reflectfit.forward import illuminant_for, load_scene, render_bands
    from reflectfit.spectra import GRID_NM, named_illuminant
    from reflectfit.spectral import common as sc

    if moved is None:
        moved = tmp / "moved.xml"
        moved.write_text(_moved(scene.read_text()))
    views = (("new view+light", moved, None), ("new illuminant A", scene, new_illuminant))

    def E_for(params, ill):
        return params.illuminant if ill is None else illuminant_for(params, named_illuminant(ill))

    r_true = {label: render_bands(load_scene(path, cam, truth, illuminant=E_for(truth, ill)), spp=512,
                                  seed=5).astype(float) for label, path, ill in views}
    rows = []
    for which, e, secs in variants:
        p = e.params
        p.reflectance.write(tmp / f"{name}_{which}_est.exr")
        t = p.reflectance
        purity, _ = painted.region_purity(pattern, (t.width, t.height), softness=softness)
        if pattern in painted.BLENDED_PATTERNS:          # a blend everywhere: every fully seen texel
            purity = np.ones_like(purity)
        mask = (t.seen >= 0.99) & (purity >= 0.999)
        de, _ = painted.texel_delta_e00(t, painted.truth_function(pattern, colours, softness=softness), mask)
        de_r, _ = painted.texel_delta_e00(t, painted.raster_truth_function(tex), mask)
        angle = sc.spectral_angle_deg(p.illuminant(GRID_NM), truth.illuminant(GRID_NM))
        out = {}
        for label, path, ill in views:
            r_est = render_bands(load_scene(path, cam, p, illuminant=E_for(p, ill)), spp=512, seed=5).astype(float)
            m = r_true[label].sum(-1) > 0
            out[label] = _rel_rmse(r_est, r_true[label], m)
            if ill is None:
                # the same, over the pixels whose surface was seen in the capture (seen > 0.9 there): renders of
                # the matte object with the seen map, and with 1, as its texture
                frac = _seen_fraction(path, cam, p, tmp)
                out["seen only"] = _rel_rmse(r_est, r_true[label], m & (frac > 0.9))
        row = {"case": name, "variant": which, "gamma_err_pct": 100 * (p.gamma / truth.gamma - 1),
               "E_angle_deg": angle, "texels": int(mask.sum()), "dE_median": float(np.median(de)),
               "dE_p95": float(np.percentile(de, 95)),
               "dE_raster": (float(np.median(de_r)), float(np.percentile(de_r, 95))),
               "new_view_pct": 100 * out["new view+light"],
               "new_view_seen_pct": 100 * out["seen only"], "new_illuminant_pct": 100 * out["new illuminant A"],
               "size": e.diagnostics["texture_size"], "seconds": secs, "decision": decision,
               "fill": (e.diagnostics or {}).get("unseen_fill"),
               "edges": (e.diagnostics or {}).get("edge_reconstruction")}
        if getattr(e, "materials", None) is not None:
            row["residual"] = e.materials.residual_delta_e00
        if getattr(e, "refinement", None) is not None:
            row["refinement"] = e.refinement
        row["peak_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        rows.append(row)
    return rows


def _texels(x):
    return "∞" if x is None else f"{x:g}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only the first two cases")
    ap.add_argument("--classical", action="store_true",
                    help="also print the classical texture's row (the same estimate without its reconstructed "
                         "edges, estimate --no-sharp-edges) above the default one; its time column excludes the "
                         "edges")
    ap.add_argument("--materials", action="store_true",
                    help="also regularise each estimate towards K = the case's number of colours (--materials K) "
                         "and print its row under the free texture's; its time column is apply_materials alone")
    ap.add_argument("--refine", action="store_true",
                    help="also refine each estimate's texture by differentiable rendering (estimate --refine-texture) "
                         "and print its row under the classical one; its time column is the refinement alone")
    ap.add_argument("--cases", default=None, help="comma-separated case names (default: all)")
    ap.add_argument("--set", default=None, help="comma-separated sets: dev, held-out, fresh (default: all)")
    ap.add_argument("--command-path", action="store_true",
                    help="estimate as `reflectfit estimate` does by default (estimate_object, kind auto: the "
                         "uniform/textured decision, refinement, sharp edges) and print the decision")
    ap.add_argument("--raster-truth", action="store_true",
                    help="also print the ΔE00 median / p95 against the truth as it was rendered (the 512×256 truth "
                         "raster's bilinear field, painted.raster_truth_function) instead of the sharp pattern")
    ap.add_argument("--save", default=None, metavar="DIR",
                    help="write each case's capture, true parameters and saturation to DIR/NAME/")
    ap.add_argument("--texture-size", type=int, nargs=2, metavar=("W", "H"), default=None,
                    help="texture size of the estimates (estimate --texture-size W H; default: the capture's "
                         "footprint)")
    ap.add_argument("--spp", type=int, default=256,
                    help="samples per pixel of the simulated captures (default 256; the renderer's spectral Monte "
                         "Carlo noise under an LED lamp is a colour noise real cameras do not have, so such "
                         "lamps need more: RESULTS_textures.md, \"Lamps in no library\")")
    ap.add_argument("--illuminant", default="D65", metavar="LAMP",
                    help="the truth's illuminant: a colour-science name, or smooth:K / led:K, the K-th synthetic "
                         "smooth lamp / phosphor LED of benchmarks/synthetic_spectra.py drawn with seed "
                         f"{LAMP_SEED} (default D65); the last line then gives the illuminant estimator's own "
                         "angle for it, the floor of the E column")
    ap.add_argument("--edge-variants", action="store_true",
                    help="also print rows for the edges made from the same classical texture in each way of "
                         "keeping its size: fitted on that raster (factor 1), or fitted on a 2x finer one and "
                         "area-averaged onto it, or least-squares projected onto its bilinear field; their time column is the edges alone")
    ap.add_argument("--one-grid", action="store_true",
                    help="fit the highlight on the block grid at (0, 0) only, not on the shifts of "
                         "reflectfit.pipeline.texture.BLOCK_SHIFTS (the code before cycle spinning, for comparison)")
    args = ap.parse_args(argv)
    import reflectfit  # noqa: F401

    if args.one_grid:
        from reflectfit.pipeline import texture

        texture.BLOCK_SHIFTS = ((0, 0),)

    cases = CASES[:2] if args.quick else CASES
    if args.cases:
        cases = [c for c in CASES if c[0] in args.cases.split(",")]
    if args.set:
        cases = [c for c in cases if c[4] in args.set.split(",")]
    extra = " ΔE00 to free (median / p95) |" if args.materials else ""
    if args.raster_truth:
        extra += " ΔE00 vs rendered truth (median / p95) |"
    if args.refine:
        extra += " refined texels | held-out χ²/value classical → refined | peak RSS MiB |"
    kinds = args.materials or args.refine or args.classical or args.edge_variants
    dec = " decision (share) |" if args.command_path else ""
    print("| case | set | texture |" + dec + (" texture kind |" if kinds else "") + " γ err % | E angle ° | texels "
          "| ΔE00 median | ΔE00 p95 | new view+light % | new view+light, seen surface % | new illuminant % | "
          "estimate s |" + extra)
    print("|---" * (12 + args.command_path + bool(kinds) + args.materials + args.raster_truth + 3 * args.refine)
          + "|")
    fills, edges = [], []
    with tempfile.TemporaryDirectory() as d:
        for name, pattern, colours, softness, which, *scene in cases:
            for r in run_case(name, pattern, colours, softness, Path(d), materials=args.materials,
                              refine=args.refine, classical=args.classical, texture_size=args.texture_size,
                              edge_variants=args.edge_variants, scene_name=(scene or ["painted_sphere.xml"])[0],
                              command_path=args.command_path, save=args.save, illuminant=args.illuminant,
                              spp=args.spp):
                kind = f" {r['variant']} |" if kinds else ""
                kind = (f" {r['decision']} |" if args.command_path else "") + kind
                res = ""
                if args.materials:
                    res = (f" {r['residual']['median']:.2f} / {r['residual']['p95']:.2f} |" if "residual" in r
                           else " — |")
                if args.raster_truth:
                    res += f" {r['dE_raster'][0]:.2f} / {r['dE_raster'][1]:.2f} |"
                if args.refine:
                    if "refinement" in r:
                        ref = r["refinement"]
                        h = ref.check["held_out"]
                        res += (f" {ref.refined_texels} | {np.mean(h['classical']):.3f} → {np.mean(h['refined']):.3f} |"
                                f" {r['peak_mib']:.0f} |")
                    else:
                        res += f" — | — | {r['peak_mib']:.0f} |"
                print(f"| {name} | {which} | {r['size'][0]}×{r['size'][1]} |{kind} {r['gamma_err_pct']:+.2f} | "
                      f"{r['E_angle_deg']:.2f} | {r['texels']} | {r['dE_median']:.2f} | {r['dE_p95']:.2f} | "
                      f"{r['new_view_pct']:.2f} | {r['new_view_seen_pct']:.2f} | {r['new_illuminant_pct']:.2f} | "
                      f"{r['seconds']:.1f} |{res}", flush=True)
                if r["fill"] is not None and r["variant"] in ("edges", "command"):
                    fills.append((name, r["fill"]))
                if r["edges"] is not None and r["variant"] in ("edges", "command"):
                    edges.append((name, r["edges"]))
    for name, f in fills:                            # the unseen texels' fill rule (texture_fill), per case
        bins = ", ".join(f"{b['from_texels']:g}–{_texels(b['to_texels'])}: {_texels(b['length_texels'])}"
                         for b in f["bins"])
        err = f.get("expected_error")
        print(f"\nfill of unseen texels, {name}: {f['rule']}; L per distance bin (texels) {bins}; "
              + (f"band {f['band_texels']:g} texels, {f['held_out_texels']} held out; predicted ΔE*ab² on the "
                 f"unseen texels {err['chosen']:.3g} (nearest {err['nearest']:.3g}, mean {err['mean']:.3g})"
                 if err else f.get("note", "")))
    for name, e in edges:                            # the sharp boundaries (texture_edges), per case
        print(f"\nsharp boundaries, {name}: {e['accepted_texels']} of {e['boundary_texels']} boundary texels "
              f"accepted (fitted {e['fitted_texels']}), of them {e.get('junction_accepted', 0)} junctions "
              f"(fitted {e.get('junction_fitted', 0)}); {e['seconds']:.1f} s")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\npeak RSS of this process: {peak:.0f} MiB")
    if args.illuminant != "D65":
        print(f"the illuminant estimator's own angle for {args.illuminant} from its noise-free band values (0.5 % "
              f"declared), the floor of the E column: {own_floor_deg(args.illuminant):.2f}°")


if __name__ == "__main__":
    main()
