"""The interface band values y of a textured estimate under its highlight: the block model against the harmonic
blend of reflectfit.pipeline.texture_blend (step 6c), noise-free and on the capture.

For benchmark cases of bench_textures.py (same capture: 256×192, 256 spp, seed 0, full well 8000 e⁻, read 3 e⁻;
``--small``: the 96×72, 128 spp, seed 3 capture of tests/test_pipeline_texture.py) this prints
(benchmarks/RESULTS_textures.md, "The body under the highlight as a harmonic blend"):

* the E spectral angle (400–700 nm) from y_true (the illuminant estimator's own floor) and from the estimate's y
  without step 6c (``texture.BLEND_INTERFACE`` off);
* on a noise-free synthetic capture M = A x_true + B(γ_true) y_true (x_true the painted truth averaged over each
  pixel's 3×3 sub-samples): y of the segment fit's block model (8-pixel blocks, affine bodies, one grid, not cut
  by colour, so a floor on blends only; on a sharp boundary the pipeline's blocks are cut by colour) and of the
  harmonic blend for window radii and degrees;
* the same blend fits on the capture itself (B at the estimate's γ, n; noise model and starting y the
  estimate's): E angle, number of colours chosen by BIC, χ² per value (the gate of step 6c).

    python benchmarks/diag_texture_y.py [--cases four-smooth,stripes-smooth] [--small] [--radii 2.5,3,4]
                                        [--degrees 2,3,4]
"""

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="four-smooth,stripes-smooth,two-sharp,four-sharp")
    ap.add_argument("--small", action="store_true", help="the 96×72 capture of tests/test_pipeline_texture.py")
    ap.add_argument("--radii", default="2.5,3,4")
    ap.add_argument("--degrees", default="2,3,4")
    args = ap.parse_args(argv)

    from bench_textures import CASES
    from reflectfit import painted
    from reflectfit.errors import InputError
    from reflectfit.forward import simulate
    from reflectfit.pipeline import texture as T
    from reflectfit.pipeline.geometric import ModelWeights
    from reflectfit.pipeline.texture_blend import fit_blend_interface
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import GRID_NM
    from reflectfit.spectral.common import band_matrix
    from reflectfit.spectral.illuminant import estimate_illuminant

    known = {c[0]: c for c in CASES}
    names = args.cases.split(",")
    for name in names:
        if name not in known:
            raise SystemExit(f"unknown case {name!r} (one of {', '.join(known)})")
    try:
        radii = [float(v) for v in args.radii.split(",")]
        degrees = [int(v) for v in args.degrees.split(",")]
    except ValueError:
        raise SystemExit("--radii takes numbers and --degrees integers, comma-separated")
    cam = default_camera()
    vis = (GRID_NM >= 400) & (GRID_NM <= 700)
    for name in names:
        _, pattern, colours, softness, which = known[name][:5]
        with tempfile.TemporaryDirectory() as d:
            scene = REPO / "scenes" / (known[name][5] if len(known[name]) > 5 else "painted_sphere.xml")
            spp, seed = 256, 0
            if args.small:
                text = scene.read_text().replace('name="width" value="256"', 'name="width" value="96"') \
                    .replace('name="height" value="192"', 'name="height" value="72"')
                scene = Path(d) / "painted.xml"
                scene.write_text(text)
                spp, seed = 128, 3
            tex, _ = painted.painted_texture(pattern, colours, size=(512, 256), softness=softness)
            truth = painted.textured_params(Path(d) / "truth.exr", tex)
            cap, _, info = simulate(scene, cam, truth, spp=spp, seed=seed, full_well=8000, read_noise=3)
            E_true = truth.illuminant(GRID_NM)[vis]

            def angle(y):
                if not np.all(np.isfinite(y)):
                    return float("nan")
                try:
                    E = estimate_illuminant(np.maximum(y, 0), cam).spectrum(GRID_NM)[vis]
                except InputError:
                    return float("nan")
                c = E @ E_true / np.linalg.norm(E) / np.linalg.norm(E_true)
                return float(np.degrees(np.arccos(np.clip(c, -1, 1))))

            before = T.BLEND_INTERFACE
            T.BLEND_INTERFACE = False
            try:
                est = T.estimate_texture([cap], [scene], cam, saturation=info["saturation"], sharp_edges=False)
            finally:
                T.BLEND_INTERFACE = before
            y_true = truth.beta * band_matrix(cam) @ truth.illuminant(GRID_NM)
            g, rows = est.geometry[0], est.rows[0]
            W = ModelWeights(g, rows)
            A, B, Bt = W.body(), W.interface(est.gamma_rad, est.n), W.interface(truth.gamma, truth.n)
            good = A > 0.02 * A.max()
            rows, A, B, Bt = rows[good], A[good], B[good], Bt[good]
            px = g.pixels[rows].astype(float)
            M = cap[g.pixels[rows, 0], g.pixels[rows, 1]].astype(float)
            fn = painted.truth_function(pattern, colours, softness=softness)
            uv = g.uv[rows]
            S = np.mean([fn(uv[:, j, 0], uv[:, j, 1], GRID_NM) for j in range(uv.shape[1])], axis=0)
            x_true = truth.alpha * S @ (band_matrix(cam) * truth.illuminant(GRID_NM)[None, :]).T
            Msyn = A[:, None] * x_true + Bt[:, None] * y_true
            var = est.noise[0] * np.maximum(M, 0) + est.noise[1]
            seg = T._relabel(T._block_ids(g, rows))
            n = np.bincount(seg)
            centre = np.stack([np.bincount(seg, px[:, i]) / n for i in range(2)], axis=1)
            y_blocks = T._segment_solve(A, Bt, Msyn, seg, np.ones(seg.size), (px - centre[seg]) / T.BLOCK_PX)[1]
            label = f"{name} ({which}{', 96×72' if args.small else ''})"
            print(f"{label}: γ error {100 * (est.gamma_rad / truth.gamma - 1):+.2f} %; "
                  f"E from y_true {angle(y_true):.2f}°, from the estimate's y without step 6c {angle(est.y):.2f}° "
                  f"(y/y_true {np.round(est.y / y_true, 3)})")
            print("  noise-free, block model (8 px, affine, one grid, not cut by colour: a blend's floor): "
                  f"y/y_true {np.round(y_blocks / y_true, 3)} E {angle(y_blocks):.2f}°")
            print("  | radius (lobe sd) | degree | noise-free E ° | noise-free colours | capture E ° "
                  "| capture colours | capture χ²/value | one colour χ²/value | window pixels |")
            for R in radii:
                for deg in degrees:
                    s = fit_blend_interface(A, Bt, Msyn, var, px, y_true, radius=R, degree=deg)
                    c = fit_blend_interface(A, B, M, var, px, est.y, radius=R, degree=deg)
                    why = f" ({c.reason})" if c.reason else ""
                    print(f"  | {R:g} | {deg} | {angle(s.y):.2f} | {s.colours} | {angle(c.y):.2f} | {c.colours} | "
                          f"{c.chi2:.2f} | {c.chi2_one:.2f} | {c.pixels}{why} |", flush=True)


if __name__ == "__main__":
    main()
