"""Interreflections of a concave textured object (benchmarks/RESULTS_textures.md, "A concave painted object").

The painted vase (scenes/painted_vase.xml: the vase mesh of scenes/vase.xml with UVs, ``path`` integrator, 3
bounces) in ColorChecker stripes (BabelColor Average, held out of the reflectance prior) under CIE D65, simulated
at 256 spp with full well 8000 e⁻ and read noise 3 e⁻, estimated by ``estimate_texture`` (sharp edges, no
refinement: the benchmark's default). Per case and per way of rendering the capture it prints γ error, E spectral
angle, per-texel body colour ΔE00 under D65 (texels fully seen and wholly inside one region, one global scale:
median and 95th percentile, and the median over the texels of the top stripe, around the neck), and the relative
RMSE of renders of the estimate against the truth (scene's integrator, 512 spp, common seed) from a new view with
the light moved and in the capture view under CIE A; the estimate's time and the process's peak RSS.

Rows: ``interreflections`` — the capture and the estimate with the scene's integrator; ``direct only`` — the same
object rendered and estimated with ``max_depth`` 2 (no interreflections: the bias's reference); with
``--correct`` also ``corrected`` — the first row's capture estimated with the indirect-light correction
(``estimate_texture(..., indirect_iterations=N)``; 0 is the uncorrected estimate). With ``--refine`` every estimate
also has the Dr.Jit texture refinement (``estimate_texture(..., refine_texture=True)``, the command's default), and
the row adds the refinement's seconds, whether it was accepted and the ``max_depth`` its renders used. With
``--save DIR`` each capture is written for ``reflectfit estimate`` as bench_textures.py writes them:
``DIR/<case>_<path|2>/`` holds ``capture.exr``, its ``scene.xml`` (the integrator's ``max_depth``: the scene's,
``path``, or 2), ``truth.json`` with ``truth_reflectance.exr``, and ``saturation.txt``; with ``--captures-only``
nothing is estimated. ``--score FIT_DIR CAPTURE_DIR`` prints the row's metrics of a ``reflectfit estimate`` output
(its params.json) against that capture's truth.

    python benchmarks/bench_texture_indirect.py [--size W H] [--cases a,b] [--correct] [--refine]
                                                [--save DIR [--captures-only]] [--score FIT_DIR CAPTURE_DIR]
"""

import argparse
import json
import math
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

CASES = [
    # name, pattern, colours
    ("stripes", "stripes", ["light skin", "blue", "orange yellow", "purple"]),
    ("stripes-2", "stripes", ["moderate red", "bluish green", "yellow", "blue sky"]),
]
SCENE = REPO / "scenes" / "painted_vase.xml"


def scene_variant(path, *, size, max_depth=None, moved=False):
    """painted_vase.xml at ``size``, the mesh path absolute, optionally with ``max_depth`` and with the camera
    turned 30° about the vase's axis and the light moved."""
    text = SCENE.read_text().replace('value="meshes/', f'value="{SCENE.parent}/meshes/')
    text = text.replace('name="width" value="160"', f'name="width" value="{size[0]}"')
    text = text.replace('name="height" value="120"', f'name="height" value="{size[1]}"')
    if max_depth is not None:
        text = text.replace('<integer name="max_depth" value="3"/>', f'<integer name="max_depth" value="{max_depth}"/>')
    if moved:
        a = math.radians(30.0)
        text = text.replace('origin="0, 0.5, 6"', f'origin="{6 * math.sin(a):.6f}, 0.5, {6 * math.cos(a):.6f}"')
        text = text.replace('x="2.5" y="3" z="5"', 'x="-2" y="3" z="5"')
    Path(path).write_text(text)
    return Path(path)


def metrics(p, truth, pattern, colours, views, r_true, cam):
    from bench_textures import _rel_rmse

    from reflectfit import painted
    from reflectfit.forward import illuminant_for, load_scene, render_bands
    from reflectfit.spectra import GRID_NM, named_illuminant

    t = p.reflectance
    purity, label = painted.region_purity(pattern, (t.width, t.height))
    mask = (t.seen >= 0.99) & (purity >= 0.999)
    de, _ = painted.texel_delta_e00(t, painted.truth_function(pattern, colours), mask)
    top = label[mask] == label.max()
    vis = (GRID_NM >= 400) & (GRID_NM <= 700)
    a, b = p.illuminant(GRID_NM)[vis], truth.illuminant(GRID_NM)[vis]
    angle = float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))
    out = {}
    for label_v, path, ill in views:
        E = p.illuminant if ill is None else illuminant_for(p, named_illuminant(ill))
        r_est = render_bands(load_scene(path, cam, p, illuminant=E), spp=512, seed=5).astype(float)
        out[label_v] = _rel_rmse(r_est, r_true[label_v], r_true[label_v].sum(-1) > 0)
    return {"gamma_err_pct": 100 * (p.gamma / truth.gamma - 1), "E_angle_deg": angle, "texels": int(mask.sum()),
            "dE_median": float(np.median(de)), "dE_p95": float(np.percentile(de, 95)),
            "dE_top_median": float(np.median(de[top])) if top.any() else float("nan"),
            "new_view_pct": 100 * out["new view+light"], "new_illuminant_pct": 100 * out["new illuminant A"]}


def truth_renders(truth, views, cam):
    """The truth rendered in each of ``views`` ((label, scene path, illuminant name or None), 512 spp, seed 5)."""
    from reflectfit.forward import illuminant_for, load_scene, render_bands
    from reflectfit.spectra import named_illuminant

    r_true = {}
    for label, path, ill in views:
        E = truth.illuminant if ill is None else illuminant_for(truth, named_illuminant(ill))
        r_true[label] = render_bands(load_scene(path, cam, truth, illuminant=E), spp=512, seed=5).astype(float)
    return r_true


def score(fit_dir, capture_dir):
    """The row's metrics of a ``reflectfit estimate`` output (``fit_dir/params.json``) against the truth saved with
    its capture by ``--save`` (``capture_dir``); views and renders as in :func:`run_case`."""
    from reflectfit.params import read_params
    from reflectfit.sensors import default_camera

    meta = json.loads((capture_dir / "case.json").read_text())
    _, pattern, colours = next(c for c in CASES if c[0] == meta["case"])
    cam = default_camera()
    truth = read_params(capture_dir / "truth.json")
    p = read_params(fit_dir / "params.json")
    if not p.textured:
        raise SystemExit(f"{fit_dir}: the estimate is uniform; this scores a texture")
    with tempfile.TemporaryDirectory() as tmp:
        size, depth = tuple(meta["size"]), meta["max_depth"]
        scene = scene_variant(Path(tmp) / "scene.xml", size=size, max_depth=depth)
        moved = scene_variant(Path(tmp) / "moved.xml", size=size, max_depth=depth, moved=True)
        views = (("new view+light", moved, None), ("new illuminant A", scene, "A"))
        return metrics(p, truth, pattern, colours, views, truth_renders(truth, views, cam), cam)


def run_case(name, pattern, colours, tmp, *, size, correct=False, iterations=None, refine=False, save=None,
             captures_only=False):
    from reflectfit import painted
    from reflectfit.forward import illuminant_for, load_scene, render_bands, simulate
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import named_illuminant

    cam = default_camera()
    tex, _ = painted.painted_texture(pattern, colours, size=(512, 256))
    truth = painted.textured_params(tmp / f"{name}_truth.exr", tex)
    rows = []
    for which, depth in (("interreflections", None), ("direct only", 2)):
        scene = scene_variant(tmp / f"{name}_{depth}.xml", size=size, max_depth=depth)
        moved = scene_variant(tmp / f"{name}_{depth}_moved.xml", size=size, max_depth=depth, moved=True)
        views = (("new view+light", moved, None), ("new illuminant A", scene, "A"))
        r_true = {} if captures_only else truth_renders(truth, views, cam)
        cap, _, info = simulate(scene, cam, truth, spp=256, seed=0, full_well=8000, read_noise=3)
        if save is not None:
            from reflectfit.params import write_params
            from reflectfit.sensors.exr import write_exr

            d = save / f"{name}_{depth or 'path'}"
            d.mkdir(parents=True, exist_ok=True)
            write_exr(d / "capture.exr", cap, cam.band_names)
            scene_variant(d / "scene.xml", size=size, max_depth=depth)
            truth.reflectance.write(d / "truth_reflectance.exr")
            write_params(d / "truth.json", truth)
            (d / "saturation.txt").write_text(f"{info['saturation']!r}\n")
            (d / "case.json").write_text(json.dumps({"case": name, "max_depth": depth, "size": list(size)}) + "\n")
        if captures_only:
            continue
        variants = [(which, {})]
        if correct and depth is None:
            variants = [(which, {"indirect_iterations": 0}),
                        ("corrected", {} if iterations is None else {"indirect_iterations": iterations})]
        for label, kw in variants:
            t0 = time.perf_counter()
            est = estimate_texture([cap], [scene], cam, saturation=info["saturation"], refine_texture=refine, **kw)
            seconds = time.perf_counter() - t0
            est.params.reflectance.write(tmp / f"{name}_{label}_est.exr")
            row = {"case": name, "variant": label, **metrics(est.params, truth, pattern, colours, views, r_true, cam),
                   "seconds": seconds, "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                   "indirect": est.diagnostics.get("indirect_correction"),
                   "refinement": est.diagnostics.get("texture_refinement"), "refine_s": est.timings.get("refine")}
            rows.append(row)
            ref = row["refinement"]
            tail = "" if ref is None else (f" {row['refine_s']:.1f} | {'yes' if ref['accepted'] else 'no'} | "
                                           f"{(ref.get('integrators') or [{}])[0].get('max_depth')} |")
            print(f"| {name} | {label} | {row['gamma_err_pct']:+.2f} | {row['E_angle_deg']:.2f} | {row['texels']} | "
                  f"{row['dE_median']:.2f} | {row['dE_p95']:.2f} | {row['dE_top_median']:.2f} | "
                  f"{row['new_view_pct']:.2f} | {row['new_illuminant_pct']:.2f} | {seconds:.1f} | "
                  f"{row['peak_mib']:.0f} |{tail}", flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, nargs=2, default=(256, 192), metavar=("W", "H"))
    ap.add_argument("--cases", default=None, help="comma-separated case names (default: all)")
    ap.add_argument("--correct", action="store_true", help="also the estimate with the indirect-light correction")
    ap.add_argument("--iterations", type=int, default=None, help="steps of the correction (default: the pipeline's)")
    ap.add_argument("--refine", action="store_true", help="also the Dr.Jit texture refinement (the command's default)")
    ap.add_argument("--save", type=Path, default=None, help="write each capture and its scene into this folder")
    ap.add_argument("--captures-only", action="store_true", help="with --save: write the captures, estimate nothing")
    ap.add_argument("--score", type=Path, nargs=2, default=None, metavar=("FIT_DIR", "CAPTURE_DIR"),
                    help="print the metrics of a reflectfit estimate output against a --save capture's truth")
    args = ap.parse_args(argv)
    if args.score is not None:
        m = score(*args.score)
        print(" | ".join(f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}" for k, v in m.items()))
        return
    cases = [c for c in CASES if args.cases is None or c[0] in args.cases.split(",")]
    print(f"painted vase {args.size[0]}×{args.size[1]}, 256 spp, full well 8000 e-, read noise 3 e-")
    print("| case | capture / estimate | γ err % | E angle ° | texels | ΔE00 median | ΔE00 p95 | ΔE00 median top "
          "stripe | new view+light % | new illuminant A % | time s | peak RSS MiB |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for name, pattern, colours in cases:
            run_case(name, pattern, colours, Path(tmp), size=tuple(args.size), correct=args.correct,
                     iterations=args.iterations, refine=args.refine, save=args.save,
                     captures_only=args.captures_only)


if __name__ == "__main__":
    main()
