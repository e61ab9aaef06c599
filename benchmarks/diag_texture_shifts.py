"""The block grid's placement and γ: one grid against the median over :data:`BLOCK_SHIFTS` (cycle spinning).

For each lamp, capture seed and case of ``bench_textures.CASES`` (painted sphere or cylinder, 256×192, full well
8000 e⁻, read noise 3 e⁻; 256 spp, 1024 under an LED), the same capture is estimated by ``estimate_texture``
(sharp edges off, as the lamps probe of benchmarks/RESULTS_textures.md) twice: with one block grid
(``BLOCK_SHIFTS = ((0, 0),)``, the code before the shifts) and with the shifts of the grid. Printed per row: γ's
error and the z of it under the reported standard error, the block fit's γ per shift, the angle of the highlight's
colour y to the truth's band values (the texture's part of E's error), E's angle, the highlight fit that decided,
and the estimate's time. A summary per lamp follows.

Usage::

    PYTHONPATH=. python benchmarks/diag_texture_shifts.py D65,A 0,1,2 [case,case,...] > table.md
"""

import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
sys.path.insert(0, str(REPO))


def _angle(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    c = float(a @ b / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-300))
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    import bench_textures as bt
    import reflectfit.pipeline.texture as T
    import reflectfit.spectral.illuminant as I
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import GRID_NM, named_illuminant
    from reflectfit.spectral import common as sc

    lamps = argv[0].split(",")
    seeds = [int(s) for s in argv[1].split(",")]
    only = set(argv[2].split(",")) if len(argv) > 2 else None
    seen, estimate = [], I.estimate_illuminant
    I.estimate_illuminant = lambda y, camera, **kw: seen.append(np.array(y, float)) or estimate(y, camera, **kw)
    cam = default_camera()
    Amat = sc.band_matrix(cam)
    shifts = T.BLOCK_SHIFTS
    rows = []
    print(f"shifts: {shifts}\n")
    print("| lamp | seed | case | γ err % (one grid → shifts) | z (one → shifts) | block γ err % per shift | y angle ° "
          "| E angle ° | highlight fit | estimate s |")
    print("|---|---:|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for lamp in lamps:
            L = bt.probe_lamp(lamp)
            E = (named_illuminant(L) if isinstance(L, str) else L)(GRID_NM)
            spp = 1024 if lamp.startswith("led") else 256
            for seed in seeds:
                for case in [c for c in bt.CASES if only is None or c[0] in only]:
                    name = case[0]
                    scene, _, truth, cap, info = bt.capture(
                        *case[:4], tmp, scene_name=case[5] if len(case) > 5 else "painted_sphere.xml",
                        illuminant=lamp, spp=spp, seed=seed, camera=cam)
                    out = {}
                    for label, sh in (("one", ((0, 0),)), ("shifts", shifts)):
                        T.BLOCK_SHIFTS = sh
                        seen.clear()
                        t0 = time.perf_counter()
                        est = T.estimate_texture([cap], [scene], cam, saturation=info["saturation"], sharp_edges=False)
                        dt = time.perf_counter() - t0
                        d = (est.diagnostics or {}).get("highlight_regions", {})
                        err = 100 * (est.params.gamma / truth.gamma - 1)
                        se = est.stderr.get("gamma", math.nan)
                        out[label] = dict(
                            err=err, z=(est.params.gamma - truth.gamma) / se if se and se > 0 else math.nan,
                            shifts=[100 * (g / truth.gamma - 1) for g in d.get("gamma_block_shifts", [])],
                            y=_angle(seen[-1], Amat @ E) if seen else math.nan,
                            E=sc.spectral_angle_deg(est.params.illuminant(GRID_NM), E),
                            fit=(est.diagnostics or {}).get("highlight_fit", "?"), s=dt)
                    T.BLOCK_SHIFTS = shifts
                    a, b = out["one"], out["shifts"]
                    rows.append((lamp, seed, name, a, b))
                    print(f"| {lamp} | {seed} | {name} | {a['err']:+.2f} → {b['err']:+.2f} | {a['z']:+.1f} → {b['z']:+.1f} "
                          f"| {' '.join(f'{v:+.1f}' for v in b['shifts'])} | {a['y']:.2f} → {b['y']:.2f} "
                          f"| {a['E']:.2f} → {b['E']:.2f} | {a['fit']} → {b['fit']} | {a['s']:.1f} → {b['s']:.1f} |",
                          flush=True)
    print("\n| lamp | rows | mean \\|γ\\| % | rows over 2 % | largest \\|γ\\| % | \\|z\\| ≤ 2 | y angle median ° "
          "| E angle median ° | estimate s median |")
    print("|---|---:|---|---|---|---|---|---|---|")
    for lamp in lamps + ["all"]:
        rr = [r for r in rows if lamp == "all" or r[0] == lamp]
        if not rr:
            continue

        def two(f, fmt="{:.2f}"):
            return " → ".join(fmt.format(f([r[3 + i] for r in rr])) for i in (0, 1))

        print(f"| {lamp} | {len(rr)} | {two(lambda v: np.mean([abs(x['err']) for x in v]))} "
              f"| {two(lambda v: sum(abs(x['err']) > 2 for x in v), '{:d}')} "
              f"| {two(lambda v: max(abs(x['err']) for x in v))} "
              f"| {two(lambda v: np.mean([abs(x['z']) <= 2 for x in v]), '{:.0%}')} "
              f"| {two(lambda v: np.median([x['y'] for x in v]))} | {two(lambda v: np.median([x['E'] for x in v]))} "
              f"| {two(lambda v: np.median([x['s'] for x in v]), '{:.1f}')} |", flush=True)


if __name__ == "__main__":
    main()
