"""Step 6c's decision, case by case: the alternation's y against the harmonic blend's y (diagnosis).

    python benchmarks/diag_texture_blend_gate.py CASE [CASE ...] [--gain G]

CASE is a case of bench_textures.py (its capture under D65, seed 0) or ``probeK``, case K of
probe_texture_geometry.py (random geometry, light, lamp, camera; the capture is simulated again under a temp dir).
Each is estimated by ``estimate_texture`` (sharp edges off); step 6c's call of ``fit_blend_interface`` is
intercepted, and the row gives the spectral angle to the true band vector of the y it was given (the
alternation's, step 6b) and of the blend's y, the blend fit's χ² per value, the one-colour fit's χ² over it, whether
the gate used the blend, and whether it would with the further condition χ² one colour ≥ G × χ² (``--gain``, default
3; benchmarks/RESULTS_textures.md, "Random geometry": a condition tried and not merged).
"""

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))


def one(name, tmp):
    """(y given to step 6c, BlendFit or None, true band vector) for one case."""
    import probe_texture_geometry as pt

    from reflectfit.pipeline import texture
    from reflectfit.spectral import common as sc

    seen = {}
    original = texture.fit_blend_interface

    def spy(*args, **kwargs):
        seen["y0"] = np.array(args[5], float)
        seen["fit"] = original(*args, **kwargs)
        return seen["fit"]

    m = pt.diag_capture(name, tmp)
    cap, scene, cam, sat, E = (m[k] for k in ("cap", "scene", "cam", "saturation", "E"))
    texture.fit_blend_interface = spy
    try:
        texture.estimate_texture([cap], [scene], cam, saturation=sat, sharp_edges=False)
    finally:
        texture.fit_blend_interface = original
    return seen.get("y0"), seen.get("fit"), sc.band_matrix(cam) @ E


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="+")
    ap.add_argument("--gain", type=float, default=3.0, help="the further condition's ratio (default 3)")
    args = ap.parse_args(argv)
    import reflectfit  # noqa: F401

    def angle(a, b):
        return float(np.degrees(np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0))))

    print("| case | y of 6b ° | blend's y ° | χ² per value | one colour χ² / χ² | colours | used | used with the "
          "ratio condition |")
    print("|---" * 8 + "|")
    with tempfile.TemporaryDirectory() as t:
        for name in args.cases:
            y0, f, truth = one(name, Path(t))
            if f is None:
                print(f"| {name} | — | — | — | — | — | step 6c not run | — |", flush=True)
                continue
            blend = angle(f.y, truth) if np.all(np.isfinite(f.y)) else float("nan")
            ratio = f.chi2_one / f.chi2 if f.chi2 > 0 else float("nan")
            used = f.usable()
            print(f"| {name} | {angle(y0, truth):.2f} | {blend:.2f} | {f.chi2:.2f} | {ratio:.2f} | "
                  f"{f.colours} | {'yes' if used else 'no'} | {'yes' if used and ratio >= args.gain else 'no'} |",
                  flush=True)


if __name__ == "__main__":
    main()
