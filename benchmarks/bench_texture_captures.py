"""Textured estimates from one, two and three captures of the painted sphere, the light moved between them.

A body whose colour varies under the highlight on the highlight's own scale (bench_textures.py's smooth blends
and mottled cases) leaves the highlight's colour y, hence E(λ) and every texel's colour, to a spatial model of
the body when there is one capture. With several captures (the light moved) the texels under one highlight are
seen without it in another. This prints, per case of bench_textures.py and number of captures, γ's error, E's
spectral angle (400–700 nm) and the per-texel body colour ΔE00 under D65 (median / 95th percentile; texels fully
seen and wholly inside one region, every fully seen texel for a blended pattern; one global scale), with which
fit gave the highlight and whether step 6c (the harmonic blend) was used.

Captures: scenes/painted_sphere.xml, 256×192, 256 spp, full well 8000 e⁻, read noise 3 e⁻, CIE D65; the lights
at (3, 2.5, 5) (the bench's), (−2, 1, 5) and (1, −2, 5); capture i has noise seed i.

    PYTHONPATH=. python benchmarks/bench_texture_captures.py [--cases mottle,four-smooth] [--captures 1,2,3]

Results: benchmarks/RESULTS_textures.md, "Mottled objects: several captures".
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

LIGHTS = ('x="3" y="2.5" z="5"', 'x="-2" y="1" z="5"', 'x="1" y="-2" z="5"')
DEFAULT_CASES = ("mottle,mottle-soft,mottle-b,mottle-c,mottle-c-sharp,four-smooth,four-smooth-2,stripes-smooth,"
                 "two-smooth-2,four-smooth-3,gradient-v,two-sharp,four-sharp")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=DEFAULT_CASES)
    ap.add_argument("--captures", default="1,2,3", help="comma-separated numbers of captures (1–3)")
    args = ap.parse_args(argv)

    from bench_textures import CASES
    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import GRID_NM
    from reflectfit.spectral import common as sc

    known = {c[0]: c for c in CASES}
    names = args.cases.split(",")
    counts = [int(k) for k in args.captures.split(",")]
    if any(n not in known for n in names) or any(not 1 <= k <= len(LIGHTS) for k in counts):
        raise SystemExit(f"cases: from bench_textures.py ({', '.join(known)}); captures: 1 to {len(LIGHTS)}")
    cam = default_camera()
    text = (REPO / "scenes" / "painted_sphere.xml").read_text()
    assert LIGHTS[0] in text
    print("| case | captures | highlight fit | step 6c | γ err % | E angle ° | ΔE00 median | ΔE00 p95 | estimate s |")
    print("|---|---:|---|---|---|---|---|---|---|")
    for name in names:
        _, pattern, colours, softness = known[name][:4]
        with tempfile.TemporaryDirectory() as d:
            tex, _ = painted.painted_texture(pattern, colours, size=(512, 256), softness=softness)
            truth = painted.textured_params(Path(d) / "truth.exr", tex)
            caps, scenes, sats = [], [], []
            for i, light in enumerate(LIGHTS[:max(counts)]):
                scene = Path(d) / f"light{i}.xml"
                scene.write_text(text.replace(LIGHTS[0], light))
                cap, _, info = simulate(scene, cam, truth, spp=256, seed=i, full_well=8000, read_noise=3)
                caps.append(cap)
                scenes.append(scene)
                sats.append(info["saturation"])
            for k in counts:
                t0 = time.perf_counter()
                est = estimate_texture(caps[:k], scenes[:k], cam, saturation=min(sats[:k]))
                secs = time.perf_counter() - t0
                p, dg = est.params, est.diagnostics
                t = p.reflectance
                purity, _ = painted.region_purity(pattern, (t.width, t.height), softness=softness)
                if pattern in painted.BLENDED_PATTERNS:
                    purity = np.ones_like(purity)
                mask = (t.seen >= 0.99) & (purity >= 0.999)
                de, _ = painted.texel_delta_e00(t, painted.truth_function(pattern, colours, softness=softness), mask)
                angle = sc.spectral_angle_deg(p.illuminant(GRID_NM), truth.illuminant(GRID_NM))
                blend = dg.get("blend_interface")
                used = "—" if blend is None else ("used" if blend.get("used") else "not used")
                print(f"| {name} | {k} | {dg.get('highlight_fit')} | {used} | {100 * (p.gamma / truth.gamma - 1):+.2f} "
                      f"| {angle:.2f} | {np.median(de):.2f} | {np.percentile(de, 95):.2f} | {secs:.1f} |", flush=True)


if __name__ == "__main__":
    main()
