"""E's 68 % interval on textured captures against the truth, with the estimator's other highlight colours (diagnosis).

    python benchmarks/diag_texture_e_interval.py CASE [CASE ...] [--json FILE]

CASE is a case of bench_textures.py (under D65, seed 0) or ``probeK`` (probe_texture_geometry.py's case K). Each
is estimated by ``estimate_texture`` (default options). The estimator makes several estimates of the highlight's
band values y on the way (``diagnostics.y_iterations``: the geometric fit's, each pass of the alternation with the
texels, the harmonic blend's when step 6c uses it). For the final y and each other one, E is estimated from it as
the pipeline does (pooled calibration) and scaled to unit luminance; a row gives, for the final interval and for
its envelope with the other y's intervals, the share of 400–700 nm where the truth (best scaled onto the final
estimate) lies within two half-widths, and the median relative half-width. ``--json`` appends each case's numbers.
"""

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))


def _unit(ill):
    """(E, lower, upper) on GRID_NM, scaled to unit luminance of E."""
    from reflectfit.spectra import GRID_NM, luminance

    E = ill.spectrum.on_grid(GRID_NM)
    s = 1.0 / max(luminance(E), 1e-300)
    lo, hi = ill.interval()
    return E.values * s, np.asarray(lo.values if hasattr(lo, "values") else lo) * s, \
        np.asarray(hi.values if hasattr(hi, "values") else hi) * s


def coverage(E_true, E, lo, hi, wl):
    """(share of 400–700 nm within two half-widths of the truth best-scaled onto E, median relative half-width)."""
    vis = (wl >= 400) & (wl <= 700)
    t = E_true * float(E[vis] @ E_true[vis] / (E_true[vis] @ E_true[vis]))
    half = (hi - lo) / 2                                     # as bench_generalisation.coverage
    inside = np.abs(t - E) <= 2 * half + 1e-12
    return float(np.mean(inside[vis])), float(np.median(half[vis] / np.maximum(E[vis], 1e-300)))


def one(name, tmp):
    import probe_texture_geometry as pt

    from reflectfit.pipeline import texture
    from reflectfit.spectra import GRID_NM
    from reflectfit.spectral import common as sc
    from reflectfit.spectral.illuminant import estimate_illuminant

    m = pt.diag_capture(name, tmp)
    cap, scene, cam, sat, E_true = (m[k] for k in ("cap", "scene", "cam", "saturation", "E"))
    est = texture.estimate_texture([cap], [scene], cam, saturation=sat)
    d = est.diagnostics
    ys = [np.asarray(v, float) for v in d.get("y_iterations") or []]
    y = np.asarray(d["band_values_y"], float)
    t = sc.band_matrix(cam) @ E_true

    def angle(a):
        return float(np.degrees(np.arccos(np.clip(a @ t / (np.linalg.norm(a) * np.linalg.norm(t)), -1, 1))))

    out = {"case": name, "y_angles": [angle(v) for v in ys], "y_angle": angle(y),
           "blend_used": bool((d.get("blend_interface") or {}).get("used")), "highlight_fit": d.get("highlight_fit"),
           "intervals": []}
    if not np.any(y > 0):
        return out
    wl = np.asarray(GRID_NM, float)
    for v in [y] + ys:
        if not np.any(v > 0):
            continue
        E, lo, hi = _unit(estimate_illuminant(np.maximum(v, 0.0), cam, conditional=False))
        out["intervals"].append({"E": E.tolist(), "lower": lo.tolist(), "upper": hi.tolist(),
                                 "angle_e": sc.spectral_angle_deg(E, E_true)})
    out["E_true"] = E_true.tolist()
    out["wavelengths"] = wl.tolist()
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="+")
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args(argv)
    import reflectfit  # noqa: F401

    print("| case | fit | blend used | y angles ° (fit, passes, blend) | E ° | covered (final) | half-width | "
          "covered (envelope) | half-width |")
    print("|---" * 9 + "|")
    with tempfile.TemporaryDirectory() as tdir:
        for name in args.cases:
            r = one(name, Path(tdir))
            iv = r["intervals"]
            if not iv:
                print(f"| {name} | {r['highlight_fit']} | — | — | — | — | — | — | — |", flush=True)
                continue
            wl, Et = np.asarray(r["wavelengths"]), np.asarray(r["E_true"])
            E, lo, hi = (np.asarray(iv[0][k]) for k in ("E", "lower", "upper"))
            c0, w0 = coverage(Et, E, lo, hi, wl)
            lo_all = np.min([np.asarray(i["lower"]) for i in iv], axis=0)
            hi_all = np.max([np.asarray(i["upper"]) for i in iv], axis=0)
            c1, w1 = coverage(Et, E, lo_all, hi_all, wl)
            print(f"| {name} | {r['highlight_fit']} | {'yes' if r['blend_used'] else 'no'} | "
                  + ", ".join(f"{a:.2f}" for a in r["y_angles"]) + f" | {iv[0]['angle_e']:.2f} | {c0:.2f} | "
                  f"{w0:.3f} | {c1:.2f} | {w1:.3f} |", flush=True)
            if args.json:
                with open(args.json, "a") as f:
                    f.write(json.dumps(r) + "\n")


if __name__ == "__main__":
    main()
