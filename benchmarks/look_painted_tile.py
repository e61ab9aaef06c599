"""A user's look at a flat painted tile through the command line (issue 9): a shape, camera, lamp, pattern and
reflectances that no setting was chosen on (benchmarks/RESULTS_textures.md, "A painted tile").

The object: ``scenes/painted_tile.xml`` (Mitsuba's rectangle, tilted; the highlight falls on the tile's upper
right) with a 512×512 texture of NIST CQS VS reflectances: diagonal stripes of VS3 on VS11 with soft boundaries
(a logistic of width 0.08 in the stripes' sine, so the highlight sits on blends), a sharp disc of VS7 and a thin
line (0.012 of the tile) of VS14. Lit by a warm white phosphor LED (a 452 nm pump and a broad 590 nm phosphor; in
no library). Captured through the *alt* camera (``scenes/cameras/alt_six_band.csv``), 256×192, 256 spp, full well
8000 e⁻, read noise 3 e⁻. Then, through the command line: ``simulate``, ``estimate`` (default options), and
``render`` of truth and estimate under CIE A and D65 in the capture view. The same for a uniform tile of the
background colour (the "uniform object" the issue compares E with).

Printed: γ, E's spectral angle and white-point ΔE00, per-texel body colour ΔE00 under D65 (one global scale;
texels fully seen, inside one colour region, then all fully seen), the relative RMSE over the object of the
renders under A and D65, and the command's wall-clock time.

    PYTHONPATH=. python benchmarks/look_painted_tile.py [--out DIR]
"""

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from look_printed_sphere import WL, _object_rmse, _run, _spec, _texel_scores, _write_truths  # noqa: E402

from reflectfit.params import read_params  # noqa: E402
from reflectfit.sensors import load_camera  # noqa: E402
from reflectfit.spectra import GRID_NM, Spectrum  # noqa: E402
from reflectfit.spectral import common as sc  # noqa: E402

SCENE = REPO / "scenes" / "painted_tile.xml"
CAMERA = REPO / "scenes" / "cameras" / "alt_six_band.csv"


def _truth(d):
    from colour.quality.datasets import SDS_VS

    vs = SDS_VS["NIST CQS 9.0"]

    def sd(name):
        return np.interp(WL, vs[name].wavelengths, vs[name].values)

    W = H = 512
    U, V = np.meshgrid((np.arange(W) + 0.5) / W, (np.arange(H) + 0.5) / H)
    blend = 1.0 / (1.0 + np.exp(-np.sin(2 * np.pi * 3.0 * (U + V)) / 0.08))
    vals = sd("VS11") * (1 - blend[..., None]) + sd("VS3") * blend[..., None]
    vals[(U - 0.55) ** 2 + (V - 0.55) ** 2 < 0.18 ** 2] = sd("VS7")
    vals[np.abs(V - 0.2) < 0.006] = sd("VS14")
    E = np.exp(-0.5 * ((GRID_NM - 452.0) / 10.0) ** 2) + 0.75 * np.exp(-0.5 * ((GRID_NM - 590.0) / 55.0) ** 2)
    E = Spectrum(GRID_NM, E / E.max() * 60.0, name="warm white LED, 452 nm pump")
    return _write_truths(d, (("painted", vals), ("uniform", np.broadcast_to(sd("VS11"), vals.shape).copy())), E)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=None, help="keep the files here (default: a temporary directory)")
    args = ap.parse_args()
    names = list(load_camera(CAMERA).band_names)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(args.out or tmp).resolve()
        d.mkdir(parents=True, exist_ok=True)
        truths = _truth(d)
        print("| object | γ err % | E angle ° | E white ΔE00 | ΔE00 inside regions median / p95 | ΔE00 all seen "
              "median / p95 | render under A % | render under D65 % | estimate s |")
        print("|---|---|---|---|---|---|---|---|---|")
        for name in ("painted", "uniform"):
            cap = d / f"{name}_capture.exr"
            _run("simulate", SCENE, "--camera", CAMERA, "--params", d / f"{name}_truth.json", "--out", cap,
                 "--full-well", 8000, "--read-noise", 3)
            fit = d / f"{name}_fit"
            secs = _run("estimate", cap, "--scene", SCENE, "--camera", CAMERA, "--out", fit)
            r = {}
            for ill in ("A", "D65"):
                for which, params in (("truth", d / f"{name}_truth.json"), ("fit", fit / "params.json")):
                    _run("render", params, "--scene", SCENE, "--camera", CAMERA, "--illuminant", ill,
                         "--out", d / f"{name}_{which}_{ill}.exr")
                r[ill] = _object_rmse(d / f"{name}_truth_{ill}.exr", d / f"{name}_fit_{ill}.exr", names)
            t, e = read_params(d / f"{name}_truth.json"), read_params(fit / "params.json")
            a, w = sc.spectral_angle_deg(_spec(e), _spec(t)), sc.white_point_delta_e00(_spec(e), _spec(t))
            s = _texel_scores(truths[name], fit)
            print(f"| {name} | {100 * (e.gamma / t.gamma - 1):+.2f} | {a:.2f} | {w:.2f} | {s[0]:.2f} / {s[1]:.2f} "
                  f"| {s[2]:.2f} / {s[3]:.2f} | {100 * r['A']:.2f} | {100 * r['D65']:.2f} | {secs:.1f} |", flush=True)
        print(f"\n(load average {os.getloadavg()[0]:.1f} at the end)")


if __name__ == "__main__":
    main()
