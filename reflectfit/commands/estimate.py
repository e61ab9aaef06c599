"""``reflectfit estimate`` — spectral Torrance–Sparrow parameters from multi-band capture(s) of a known scene
(SPEC §4).

    reflectfit estimate CAPTURE.exr [CAPTURE2.exr ...] --scene SCENE.xml [SCENE2.xml ...]
                        [--camera CAMERA.csv] --out DIR [--saturation V] [--mask MASK.png|.exr]
                        [--full-well E [--read-noise E] | --noise-weights] [--illuminant SPD.csv|NAME]
                        [--textured | --uniform] [--texture-size W H] [--materials K | --no-refine-texture]
                        [--no-sharp-edges]

Writes DIR/params.json, DIR/fitted.exr, DIR/residual.exr/.png, DIR/spectra.png, DIR/convergence.png,
DIR/regions.png and DIR/report.md (see :mod:`reflectfit.pipeline.report`); progress is shown on a terminal.
"""

import argparse
import sys

from ._common import nonneg_float, nonneg_int, positive_float, positive_int

__all__ = ["add_parser", "run"]


def add_parser(sub):
    from ..pipeline.refine import DEFAULT_ITERATIONS, DEFAULT_SPP

    p = sub.add_parser("estimate", help="estimate the reflection model from multi-band capture(s)",
                       description="Fit α, β, γ, n, S(λ) and E(λ) of the spectral Torrance–Sparrow model to one or "
                       "several captures of the object (BSDF id=\"object\") in the given scene(s); several "
                       "captures (light or view moved, one scene each, same order) are fitted jointly. One "
                       "reflectance S(λ) (SPEC §3) or, for an object with UVs whose body colour varies over the surface, a "
                       "reflectance texture (SPEC §7, docs/textures.md); --uniform / --textured force either.")
    p.add_argument("captures", metavar="CAPTURE.exr|MANIFEST.json", nargs="*",
                   help="capture(s) before --scene: band EXRs (a 'valid' channel marks usable pixels) or capture "
                        "manifests of camera frames (SPEC §6); after --scene, names that do not end in .xml are "
                        "taken as captures")
    p.add_argument("--scene", metavar="SCENE.xml", nargs="+", required=True,
                   help="scene file(s), one per capture, in the same order")
    p.add_argument("--camera", metavar="CAMERA.csv", default=None,
                   help="camera CSV (SPEC §2); default: the first manifest's 'camera', else the built-in "
                        "six-band camera")
    p.add_argument("--out", metavar="DIR", required=True, help="output directory (created if needed)")
    p.add_argument("--saturation", type=positive_float, default=None, metavar="V",
                   help="band value at which the sensor saturates; pixels >= V in any band are not fitted "
                        "(default: a clipping plateau is detected and reported, if any)")
    p.add_argument("--mask", metavar="MASK.png|.exr", default=None,
                   help="pixels to fit: PNG non-zero / EXR > 0.5 (first or Y channel) keeps a pixel")
    p.add_argument("--illuminant", metavar="SPD.csv|NAME", default=None,
                   help="the light's spectrum when it is known: a CSV 'wavelength,value' (e.g. a spectroradiometer "
                        "reading) or a CIE/colour-science name (A, D65, FL11, LED-B3, ...); its shape is used as "
                        "given and only its scale is estimated. Needed for a correct S on a matte object (no "
                        "highlight)")
    p.add_argument("--iterations", type=nonneg_int, default=DEFAULT_ITERATIONS,
                   help=f"autodiff refinement iterations (default {DEFAULT_ITERATIONS}; 0 skips the refinement)")
    p.add_argument("--refine-spp", type=positive_int, default=DEFAULT_SPP, metavar="N",
                   help=f"samples per pixel of each refinement render (default {DEFAULT_SPP})")
    p.add_argument("--seed", type=int, default=1, help="seed of the refinement renders")
    p.add_argument("--refine-light", action="store_true",
                   help="refine the position of every light together with the other parameters (a light measured "
                        "by hand is a few per cent off); reported as light_positions with standard errors")
    kind = p.add_mutually_exclusive_group()
    kind.add_argument("--textured", action="store_true",
                      help="estimate a reflectance texture S(λ; u, v) (SPEC §7; the object needs UVs)")
    kind.add_argument("--uniform", action="store_true",
                      help="estimate one reflectance S(λ) (SPEC §3) even if the body colour varies")
    kind.add_argument("--auto-texture", action="store_true",
                      help="the default, named for scripts: an object with UVs gets a texture when the uniform "
                           "fit's residual shows its body colour varying beyond the noise (docs/textures.md)")
    p.add_argument("--texture-size", type=positive_int, nargs=2, metavar=("W", "H"), default=None,
                   help="texture size in texels (default: follows the capture's footprint on the surface)")
    p.add_argument("--materials", type=positive_int, default=None, metavar="K",
                   help="with a texture: regularise it towards K reflectances (a few pigments): each texel a "
                        "mixture of them with weights >= 0 summing to 1; writes their spectra to params.json, "
                        "weights.exr and materials.png (docs/textures.md)")
    p.add_argument("--refine-texture", action=argparse.BooleanOptionalAction, default=None,
                   help="with a texture: refine the texels on colour boundaries by differentiable rendering "
                        "(geometry held; kept only when held-out pixels fit better; docs/textures.md); on by "
                        "default, except with --materials")
    p.add_argument("--sharp-edges", action=argparse.BooleanOptionalAction, default=None,
                   help="with a texture: reconstruct sharp colour boundaries below the texel size where the "
                        "pixels show them (on a 2x finer texture; smooth blends keep their texels; "
                        "docs/textures.md); on by default, except with --materials")
    noise = p.add_argument_group("band noise weights (default: none, uniform weights)")
    noise.add_argument("--full-well", type=positive_float, default=None, metavar="E",
                       help="weight the fits by the sensor's noise: its full well in electrons at --saturation "
                            "(as for simulate)")
    noise.add_argument("--read-noise", type=nonneg_float, default=None, metavar="E",
                       help="read noise in electrons (with --full-well; default 0)")
    noise.add_argument("--noise-weights", action="store_true",
                       help="weight the fits by a noise model fitted to the capture's flat regions")
    p.set_defaults(func=run)
    return p


def _split_captures_after_scenes(args):
    """``estimate --scene a.xml cap.exr``: --scene takes every name after it, so trailing names that are not
    scene files (.xml) are the captures. Without any capture, say how to write the command."""
    from ..errors import InputError

    if args.captures:
        return
    scenes = list(args.scene)
    k = len(scenes)
    while k > 0 and not scenes[k - 1].lower().endswith(".xml"):
        k -= 1
    if k == len(scenes) or k == 0:
        raise InputError("no capture given: write the capture(s) first, e.g. 'reflectfit estimate CAPTURE.exr "
                         "--scene SCENE.xml --out DIR'")
    args.scene, args.captures = scenes[:k], scenes[k:]


def run(args):
    from pathlib import Path

    from ..errors import InputError
    from ..pipeline.estimate import load_inputs
    from ..pipeline.regions import read_mask
    from ..pipeline.uniform_or_textured import check_options, estimate_object, write_object_outputs
    from ..sensors import NoiseModel, load_camera
    from ..sensors.frames import manifest_camera_of

    _split_captures_after_scenes(args)
    kind = "textured" if args.textured else "uniform" if args.uniform else "auto"
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: --out must be a directory")
    if args.noise_weights and (args.full_well is not None or args.read_noise is not None):
        raise InputError("--noise-weights and --full-well/--read-noise exclude each other")
    if args.read_noise is not None and args.full_well is None:
        raise InputError("--read-noise needs --full-well (electrons per band unit)")
    if args.full_well is not None and args.saturation is None:
        raise InputError("--full-well needs --saturation (the band value of the full well)")
    check_options(kind, texture_size=args.texture_size, materials=args.materials,
                  refine_texture=args.refine_texture, refine_light=args.refine_light, sharp_edges=args.sharp_edges,
                  warn=False)
    camera = load_camera(args.camera if args.camera is not None else manifest_camera_of(args.captures))
    given = None
    if args.illuminant is not None:
        from ..spectra import resolve_illuminant

        given = resolve_illuminant(args.illuminant)
    noise = "capture" if args.noise_weights else None
    if args.full_well is not None:
        noise = NoiseModel.from_sensor(camera.num_bands, saturation=args.saturation, full_well_e=args.full_well,
                                       read_noise_e=args.read_noise or 0.0)
    captures, scenes, valid = load_inputs(args.captures, args.scene, camera, with_valid=True)
    mask = None
    if args.mask is not None:
        mask = read_mask(args.mask, (scenes[0].width, scenes[0].height))
        if any((s.width, s.height) != (scenes[0].width, scenes[0].height) for s in scenes):
            raise InputError(f"{args.mask}: one mask for captures of different sizes")
    notices = []
    result = estimate_object(captures, scenes, camera, kind=kind, texture_size=args.texture_size,
                             materials=args.materials, refine_texture=args.refine_texture,
                             sharp_edges=args.sharp_edges, notices=notices,
                             saturation=args.saturation, mask=mask, valid=valid, refine_iterations=args.iterations,
                             refine_spp=args.refine_spp, seed=args.seed, refine_light=args.refine_light,
                             capture_names=list(args.captures), noise=noise, illuminant=given)
    for line in notices:
        print(f"reflectfit estimate: {line}", file=sys.stderr)
    if result.params.textured:
        return _write_texture(result, captures, camera, out)
    files, quality = write_object_outputs(result, captures, camera, out)
    p = result.params
    flags = "".join(f", {k} undetermined" for k, v in p.determined.items() if not v)
    print(f"reflectfit estimate: wrote {out}/ ({', '.join(files)}); α={p.alpha:.4g} β={p.beta:.4g} "
          f"γ={p.gamma:.4g} rad n={f'{p.n:.4g}' if isinstance(p.n, float) else 'spectrum'}{flags}; re-render rel. RMSE "
          + ", ".join(f"{q:.3g}" for q in quality), file=sys.stdout)
    for w in result.warnings:
        print(f"reflectfit estimate: warning: {w}", file=sys.stderr)
    return 0


def _write_texture(tex, captures, camera, out):
    from ..pipeline.texture_fill import describe_fill
    from ..pipeline.uniform_or_textured import write_object_outputs

    files, quality = write_object_outputs(tex, captures, camera, out)
    p = tex.params
    d = p.extra["diagnostics"]
    flags = "".join(f", {k} undetermined" for k, v in p.determined.items() if not v)
    print(f"reflectfit estimate: textured object; wrote {out}/ ({', '.join(files)}); "
          f"texture {d['texture_size'][0]}×{d['texture_size'][1]} ({d['texels_seen']} texels seen"
          + (f"; unseen filled by {describe_fill(d['unseen_fill'], brief=True)}" if d.get("unseen_fill") else "") + "), "
          f"α={p.alpha:.4g} β={p.beta:.4g} γ={p.gamma:.4g} rad n={p.n:.4g}{flags}; re-render rel. RMSE "
          + ", ".join(f"{q:.3g}" for q in quality)
          + (f"; texture refinement {'accepted' if tex.refinement.accepted else 'not accepted'}"
             if tex.refinement is not None else "")
          + (f"; {tex.edges.accepted_texels} boundary texels with a sharp edge"
             + (f" ({tex.edges.junction_accepted} at junctions)" if tex.edges.junction_accepted else "")
             if tex.edges is not None else "")
          + (f"; {tex.materials.count} materials, ΔE00 to the free texture median "
             f"{tex.materials.residual_delta_e00['median']:.2f} / 95th "
             f"{tex.materials.residual_delta_e00['p95']:.2f}" if tex.materials is not None else ""),
          file=sys.stdout)
    for w in tex.warnings:
        print(f"reflectfit estimate: warning: {w}", file=sys.stderr)
    return 0
