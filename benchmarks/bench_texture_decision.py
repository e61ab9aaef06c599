"""Uniform or textured: the decision of ``reflectfit estimate`` (reflectfit.pipeline.texture_decision) on uniform
and painted captures (benchmarks/RESULTS_textures.md).

Uniform captures, which must be called uniform:

* every case of benchmarks/accuracy_table.py (the default set and ``--set out-of-library``: 96×72 spheres,
  cylinders and the interreflecting vase; noisy, clipped, two lights, matte, three cameras);
* the light-skin sphere of benchmarks/bench_lights.py under sphere lamps of 5 and 20 cm (treated as a point), and
  under a point light stated 4 % and 10 % of its distance off its true place (64×48 and 160×120, 256 spp);
* benchmarks/bench_scaling.py's noisy sphere at 160×120, 256×192, 640×480 and 1392×1040 (32–256 spp: per-band
  Monte Carlo noise of up to 14 % per pixel at 32 spp).

Painted captures, which must be called textured: benchmarks/bench_textures.py's painted spheres (256×192,
256 spp, full well 8000 e⁻, read 3 e⁻) and three more with small colour differences: two similar reds (moderate red
/ red), four light warm colours with smooth boundaries, and four greys of one chromaticity (neutral 5 … white 9.5);
and five patterns of greys only (×1.5–×3 apart, most of them soft).

Frames not flat-fielded (the noisy 256×192 sphere with a radial fall-off of 10 % and 20 % at the corners) and a
light stated 15 % and 20 % off are uniform captures too.

Each capture goes through ``estimate(..., texture_check=True)`` with the refinement and the light check off (the
decision comes before both); the table gives the decision, the share of windows that differ, the 97th percentiles of
their chromatic and level deviations, the bin factor of the fit and the time to the decision (the classical fit
included; the test itself is a few tens of milliseconds).

    python benchmarks/bench_texture_decision.py [--quick] [--only uniform|textured]
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tests"))

import reflectfit  # noqa: E402,F401

EXTRA_PAINTED = [
    ("similar-reds", "two", ["moderate red", "red"], 0.0, "extra"),
    ("light-warm-smooth", "four", ["light skin", "orange yellow", "yellow", "orange"], 0.05, "extra"),
    ("greys", "stripes", ["neutral 5 (.70 D)", "neutral 6.5 (.44 D)", "neutral 8 (.23 D)", "white 9.5 (.05 D)"],
     0.0, "extra"),
    # level-only patterns (greys of one chromaticity, ×1.5–×3 apart), soft: added with the displaced-light
    # projection (fifteenth session), after a soft mottle of two dark greys was called uniform
    ("greys-mottle-soft", "mottle-b", ["neutral 5 (.70 D)", "neutral 6.5 (.44 D)"], 2.0, "grey-level"),
    ("dark-greys-mottle", "mottle-b", ["black 2 (1.5 D)", "neutral 3.5 (1.05 D)"], 1.0, "grey-level"),
    ("greys-disc-soft", "disc", ["neutral 6.5 (.44 D)", "neutral 8 (.23 D)"], 0.05, "grey-level"),
    ("greys-stripes-soft", "stripes", ["neutral 3.5 (1.05 D)", "neutral 5 (.70 D)", "neutral 3.5 (1.05 D)",
                                       "neutral 5 (.70 D)"], 0.05, "grey-level"),
    ("whites-two", "two", ["white 9.5 (.05 D)", "neutral 8 (.23 D)"], 0.0, "grey-level"),
]


def decide(captures, scenes, camera, saturation):
    from reflectfit.pipeline.estimate import TexturedObject, estimate

    t0 = time.perf_counter()
    try:
        r = estimate(captures, scenes, camera, saturation=saturation, progress=False, refine_iterations=0,
                     check_light=False, texture_check=True)
        ev = r.classical.extra["diagnostics"]["texture_evidence"]
        bins = r.classical.extra["diagnostics"]["bin_factor"]
    except TexturedObject as found:
        ev, bins = found.evidence.to_json(), ["?"]
    return ev, bins, time.perf_counter() - t0


def uniform_captures(tmp, quick):
    import accuracy_table as at
    import bench_lights as bl
    from bench_scaling import make_capture, scene_at, truth_params as scaling_truth
    from test_pipeline_estimate import truth_params

    from reflectfit.forward import load_scene, simulate
    from reflectfit.sensors import default_camera, read_bands

    cam = default_camera()
    for case in (at.cases(quick) + at.out_of_library_cases(quick)):
        c = at.case_captures(case, cam, tmp)
        yield case["id"], c["captures"], c["scenes"], c["camera"], c["saturation"]
    truth = truth_params()
    truth.illuminant = truth.illuminant.scaled(20.0)
    light = bl.DIRECTION * np.linalg.norm([3.0, 2.5, 5.0])
    near = truth_params()
    near.illuminant = near.illuminant.scaled(20.0 * (np.linalg.norm(light) / 30.0) ** 2)
    for W, H in ((64, 48),) if quick else ((64, 48), (160, 120)):
        for label, radius in (("sphere lamp 5 cm", 0.5), ("sphere lamp 20 cm", 2.0)):
            p = tmp / f"lamp{radius}_{W}.xml"
            p.write_text(bl.scene(W, H, lamp_radius=radius))
            img, _, _ = simulate(str(p), cam, truth, spp=256, seed=5)
            yield f"{label} {W}×{H}", [img], [str(p)], cam, None
        true_path = tmp / f"true_{W}.xml"
        true_path.write_text(bl.scene(W, H, light=light))
        img, _, _ = simulate(str(true_path), cam, near, spp=256, seed=5)
        for frac in (0.04, 0.10) if quick else (0.04, 0.10, 0.15, 0.20):
            off = frac * np.linalg.norm(light) * np.array([0.6, -0.6, 0.53]) / np.linalg.norm([0.6, -0.6, 0.53])
            wrong = tmp / f"wrong_{frac}_{W}.xml"
            wrong.write_text(bl.scene(W, H, light=light + off))
            yield f"light stated {100 * frac:.0f} % off {W}×{H}", [img], [str(wrong)], cam, None
    st = scaling_truth()
    for W, H in ((160, 120), (256, 192)) if quick else ((160, 120), (256, 192), (640, 480), (1392, 1040)):
        scene = scene_at(ROOT / "scenes" / "sphere.xml", W, H, st, tmp / f"scaling_{W}.xml")
        spp = make_capture(scene, cam, st, tmp / f"scaling_{W}.exr", seed=1)
        img = read_bands(tmp / f"scaling_{W}.exr", cam.band_names).astype(np.float64)
        yield f"noisy sphere {W}×{H} ({spp} spp)", [img], [load_scene(str(scene), cam)], cam, None
        if W == 256 and not quick:
            # a frame not flat-fielded: the lens's fall-off, 1 − v (r / r_corner)², v the corners' loss
            yy, xx = np.mgrid[0:H, 0:W]
            r2 = ((xx + 0.5 - W / 2) ** 2 + (yy + 0.5 - H / 2) ** 2) / ((W / 2) ** 2 + (H / 2) ** 2)
            for v in (0.1, 0.2):
                yield (f"noisy sphere {W}×{H}, vignetting {100 * v:.0f} % at the corners",
                       [img * (1 - v * r2)[..., None]], [load_scene(str(scene), cam)], cam, None)


def painted_captures(tmp, quick):
    from bench_textures import CASES

    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.sensors import default_camera

    cam = default_camera()
    for name, pattern, colours, softness, _, *scene_name in (CASES[:2] + EXTRA_PAINTED[:1] if quick
                                                              else CASES + EXTRA_PAINTED):
        scene = ROOT / "scenes" / (scene_name[0] if scene_name else "painted_sphere.xml")
        tex, _ = painted.painted_texture(pattern, colours, size=(512, 256), softness=softness)
        truth = painted.textured_params(tmp / f"{name}_truth.exr", tex)
        cap, _, info = simulate(scene, cam, truth, spp=256, seed=0, full_well=8000, read_noise=3)
        yield f"painted {name}", [cap], [str(scene)], cam, info["saturation"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the quick accuracy set and fewer sizes")
    ap.add_argument("--only", choices=("uniform", "textured"), default=None,
                    help="run only the captures that should be called this")
    args = ap.parse_args(argv)
    print("| capture | should be | called | share differing | chroma p97 | level p97 | bins | s |")
    print("|---|---|---|---|---|---|---|---|")
    wrong = 0
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for kind, source in (("uniform", uniform_captures), ("textured", painted_captures)):
            if args.only not in (None, kind):
                continue
            for name, caps, scenes, cam, sat in source(tmp, args.quick):
                ev, bins, dt = decide(caps, scenes, cam, sat)
                called = "textured" if ev["textured"] else "uniform"
                wrong += called != kind
                print(f"| {name} | {kind} | {called}{'' if called == kind else ' **(wrong)**'} | "
                      f"{ev['share_differing']:.3f} | {ev['chroma_log_p97']:.3f} | {ev['level_log_p97']:.3f} | "
                      f"{','.join(str(b) for b in bins)} | {dt:.1f} |", flush=True)
    print(f"\nwrong decisions: {wrong}")
    return 1 if wrong else 0


if __name__ == "__main__":
    sys.exit(main())
