"""E's 68 % interval on textured captures: the family-conditional calibration of E's draws against the pooled one.

    python benchmarks/diag_texture_interval.py D65,A,smooth:2,led:2 [CASE,CASE,...]

For each lamp (a colour-science name, or ``smooth:K`` / ``led:K`` as in ``bench_textures.py``) and each case of
``bench_textures.CASES`` (or those named), simulates the bench's capture (seed 0, 256 spp; 1024 under an LED),
runs ``estimate_texture`` without the sharp edges, records the highlight band values y it passes to the illuminant
estimate, and estimates E from them with both calibrations of the draws (the estimate is the same): coverage (the
truth best-scaled onto the estimate within two half-widths of the 68 % interval, share of 400–700 nm) and the
median relative half-width. Diagnosis only (RESULTS_textures.md, "E's interval on textured captures with the
family-conditional calibration").
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))


def _cover(E, est):
    from reflectfit.spectral import common as sc

    v = est.spectrum.values
    lo, hi = est.interval()
    half, vis = 0.5 * (hi - lo), sc.VISIBLE
    t = E * sc.best_scale(E, v)
    cover = float(np.mean(np.abs(t - v)[vis] <= 2 * half[vis] + 1e-12))
    return cover, float(np.median(half[vis] / np.maximum(v[vis], 1e-12)))


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    import bench_textures as bt
    import reflectfit.spectral.illuminant as I
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import GRID_NM, named_illuminant
    from reflectfit.spectral import common as sc

    lamps = argv[0].split(",")
    only = set(argv[1].split(",")) if len(argv) > 1 else None
    seen, estimate = [], I.estimate_illuminant
    I.estimate_illuminant = lambda y, camera, **kw: seen.append((np.array(y, float), kw)) or estimate(y, camera, **kw)
    cam = default_camera()
    print("| lamp | case | best family | angle ° | cover (by family) | width | cover (pooled) | width |")
    print("|---|---|---|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for lamp in lamps:
            for case in [c for c in bt.CASES if only is None or c[0] in only]:
                name = case[0]
                L = bt.probe_lamp(lamp)
                scene, _, truth, cap, info = bt.capture(
                    *case[:4], tmp, scene_name=case[5] if len(case) > 5 else "painted_sphere.xml",
                    illuminant=lamp, spp=1024 if lamp.startswith("led") else 256, camera=cam)
                seen.clear()
                estimate_texture([cap], [scene], cam, saturation=info["saturation"], sharp_edges=False)
                if not seen:
                    print(f"| {lamp} | {name} | — (no highlight) | | | | | |", flush=True)
                    continue
                y, kw = seen[-1]
                E = (named_illuminant(L) if isinstance(L, str) else L)(GRID_NM)
                a = estimate(y, cam, **{**kw, "conditional": True})
                b = estimate(y, cam, **{**kw, "conditional": False})
                assert np.array_equal(a.spectrum.values, b.spectrum.values)
                (ca, wa), (cb, wb) = _cover(E, a), _cover(E, b)
                print(f"| {lamp} | {name} | {a.family} | {sc.spectral_angle_deg(a.spectrum.values, E):.2f} | {ca:.2f} "
                      f"| {wa:.3f} | {cb:.2f} | {wb:.3f} |", flush=True)


if __name__ == "__main__":
    main()
