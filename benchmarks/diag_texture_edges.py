"""Where does a painted sphere's render error sit: on the colour boundaries or inside the regions?

    python benchmarks/diag_texture_edges.py [CASE] [--image PATH]

For one case of bench_textures.py (default four-sharp; same capture, seeds and renders) it estimates the texture
(classical, with its sharp boundaries reconstructed, and refined by ``--refine-texture``) and two oracle textures
that carry the classical estimate's own region colours (each region's median over its fully seen, pure texels):

* ``oracle, true boundaries`` — on the truth's 512×256 raster with the truth's region weights, so its boundaries
  lie where the truth's do (the truth itself is a bilinearly filtered 512×256 raster);
* ``oracle, u boundary ½ px off`` — the same colours on a 1024×512 raster whose u boundary (the midpoint between
  the texel centres on either side) lies 1/1024 in u from the truth's, about half a pixel at the sphere's centre.

Each is rendered in three views (the bench's new view with the light moved, the capture's view under CIE A, the
capture's view), and the relative RMSE against the truth's render is split into the part from pixels within 6
texels (of a 1024×512 raster) of a true boundary and the part from the other pixels (the two add in quadrature).
With ``--image`` the per-pixel error of the classical and the edge texture in the new view is written side by
side (grey: |error| up to the 99.5th percentile of both).
"""

import argparse
import copy
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case", nargs="?", default="four-sharp")
    ap.add_argument("--image", default=None, help="write the new view's error images (PNG) here")
    args = ap.parse_args(argv)

    import bench_textures as bt
    from scipy.ndimage import binary_dilation

    from reflectfit import painted
    from reflectfit.colorimetry import write_png
    from reflectfit.forward import illuminant_for, load_scene, render_bands, simulate
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import named_illuminant
    from reflectfit.textures import ReflectanceTexture

    cases = {c[0]: c for c in bt.CASES}
    if args.case not in cases:
        ap.error(f"unknown case {args.case!r} (one of {', '.join(cases)})")
    _, pattern, colours, softness, _ = cases[args.case]
    cam = default_camera()
    scene = REPO / "scenes" / "painted_sphere.xml"
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        tex, w512 = painted.painted_texture(pattern, colours, size=(512, 256), softness=softness)
        truth = painted.textured_params(tmp / "truth.exr", tex)
        cap, _, info = simulate(scene, cam, truth, spp=256, seed=0, full_well=8000, read_noise=3)
        est = estimate_texture([cap], [scene], cam, saturation=info["saturation"])
        classical = bt._classical(est)
        refined = bt._refined(est, cap, cam)
        moved = tmp / "moved.xml"
        moved.write_text(bt._moved(scene.read_text()))

        def with_values(values, name):
            q = copy.copy(est.params)
            q.reflectance = ReflectanceTexture(est.params.reflectance.wavelengths_nm, values,
                                               np.ones(values.shape[:2]))
            q.reflectance.write(tmp / name)
            return q

        t = classical.params.reflectance
        purity, label = painted.region_purity(pattern, (t.width, t.height), softness=softness)
        good = (t.seen >= 0.99) & (purity >= 0.999)
        region = np.stack([np.median(t.values[good & (label == r)], axis=0) for r in range(len(colours))])
        Wf, Hf = 1024, 512
        U, V = np.meshgrid((np.arange(Wf) + 0.5) / Wf, (np.arange(Hf) + 0.5) / Hf)
        w1024 = painted._region_weights(pattern, U, V, softness)
        variants = [("classical", classical.params), ("edges", est.params), ("refined (+ edges)", refined.params),
                    ("oracle, true boundaries", with_values((w512 @ region).astype(np.float32), "o512.exr")),
                    ("oracle, u boundary ½ px off", with_values((w1024 @ region).astype(np.float32), "o1024.exr"))]
        for name, p in variants[:3]:
            p.reflectance.write(tmp / f"{name.split()[0]}.exr")
        lab = np.argmax(w1024, axis=-1)
        edge = np.zeros(lab.shape, bool)
        edge[:, 1:] |= lab[:, 1:] != lab[:, :-1]
        edge[1:, :] |= lab[1:, :] != lab[:-1, :]
        edge = binary_dilation(edge, iterations=6)

        def render(p, path, ill=None, spp=512):
            E = p.illuminant if ill is None else illuminant_for(p, named_illuminant(ill))
            return render_bands(load_scene(path, cam, p, illuminant=E), spp=spp, seed=5).astype(float)

        print("| view | texture | relative RMSE % | from boundary pixels % | from other pixels % | boundary pixels |")
        print("|---|---|---|---|---|---|")
        for view, path, ill in (("new view+light", moved, None), ("new illuminant A", scene, "A"),
                                ("capture view", scene, None)):
            r_true = render(truth, path, ill)
            m = r_true.sum(-1) > 0
            frac = []
            for name, vals in (("edge", np.repeat(edge[..., None], t.wavelengths_nm.size, -1)),
                               ("one", np.ones((Hf, Wf, t.wavelengths_nm.size)))):
                q = with_values(vals.astype(np.float32), f"{name}.exr")
                q.beta = 0.0
                frac.append(render(q, path, ill, spp=16).sum(-1))
            near = m & (np.where(frac[1] > 0, frac[0] / np.maximum(frac[1], 1e-30), 0.0) > 0.01)
            total = float(np.sum(r_true[m] ** 2))
            maps = {}
            for name, p in variants:
                d2 = np.sum((render(p, path, ill) - r_true) ** 2, axis=-1)
                maps[name] = np.sqrt(d2)
                print(f"| {view} | {name} | {100 * np.sqrt(d2[m].sum() / total):.2f} | "
                      f"{100 * np.sqrt(d2[near].sum() / total):.2f} | "
                      f"{100 * np.sqrt(d2[m & ~near].sum() / total):.2f} | {int(near.sum())} of {int(m.sum())} |",
                      flush=True)
            if args.image and view == "new view+light":
                a, b = maps["classical"], maps["edges"]
                top = max(np.percentile(a, 99.5), np.percentile(b, 99.5))
                row = np.concatenate([np.clip(a / top, 0, 1), np.clip(b / top, 0, 1)], axis=1)
                grey = (row * 255 + 0.5).astype(np.uint8)
                write_png(args.image, np.repeat(grey[..., None], 3, axis=-1))


if __name__ == "__main__":
    main()
