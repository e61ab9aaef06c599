"""A user's look at a printed object through the command line (issue 9): text on a painted sphere, under a lamp
in no library, estimated by ``reflectfit estimate`` as a user runs it (benchmarks/RESULTS_textures.md, "A
printed sphere through the command line").

The object: ``scenes/painted_sphere.xml`` with a 512×256 texture — "ARCHIVE 1927" in bold sans-serif letters
(strokes ≈ 5 pixels in the capture) of *purplish blue* on a paper of half *neutral 8* and half *orange yellow*,
and a band of *moderate red* (ColorChecker N Ohta reflectances, a chart the bench cases do not use) — lit by a
3300 K Planckian behind a smooth bluish filter (in no family or library). Capture 256×192, 256 spp, full well
8000 e⁻, read noise 3 e⁻. Then, through the command line: ``simulate``, ``estimate`` (default options), ``render``
of truth and estimate under CIE A in the capture view, and the same for a uniform sphere of the paper colour (the
"uniform object of the same colour" the issue compares E with; the command decides uniform or textured itself).

Printed: γ, E's spectral angle and white-point ΔE00 (textured and uniform), per-texel body colour ΔE00 under D65
(one global scale; against the truth as rendered; texels fully seen and inside one colour region of the truth
raster, then all fully seen texels), the relative RMSE
over the object of the render under A, and the command's wall-clock time.

    PYTHONPATH=. python benchmarks/look_printed_sphere.py [--out DIR]
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from reflectfit.params import ModelParams, read_params, write_params  # noqa: E402
from reflectfit.sensors.exr import read_bands  # noqa: E402
from reflectfit.spectra import GRID_NM, Spectrum  # noqa: E402
from reflectfit.spectral import common as sc  # noqa: E402
from reflectfit.painted import raster_truth_function, texel_delta_e00  # noqa: E402
from reflectfit.textures import ReflectanceTexture  # noqa: E402

sys.path.insert(0, str(REPO / "benchmarks"))
from bench_textures import _rel_rmse  # noqa: E402

SCENE = REPO / "scenes" / "painted_sphere.xml"
WL = np.arange(380.0, 781.0, 10.0)


def _text_mask(width, height):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(width / 100, height / 100), dpi=100)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.axis("off")
    ax.text(0.5, 0.52, "ARCHIVE 1927", ha="center", va="center", fontsize=34, fontweight="bold",
            family="DejaVu Sans")
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., 0].astype(float) / 255.0
    plt.close(fig)
    return 1.0 - img


def _truth(d):
    import colour

    cc = colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"]

    def sd(name):
        return np.interp(WL, cc[name].wavelengths, cc[name].values)

    W, H = 512, 256
    ink = _text_mask(W, H)
    paper = 0.5 * sd("neutral 8 (.23 D)") + 0.5 * sd("orange yellow")
    v = (np.arange(H) + 0.5) / H
    band = ((v > 0.28) & (v < 0.36)).astype(float)[:, None] * np.ones((1, W))
    vals = paper * (1 - ink[..., None]) + sd("purplish blue") * ink[..., None]
    vals = vals * (1 - band[..., None]) + sd("moderate red") * band[..., None]
    E = np.interp(GRID_NM, np.arange(360, 831), colour.sd_blackbody(3300, colour.SpectralShape(360, 830, 1)).values)
    E = E * np.exp(-0.15 * ((GRID_NM - 470.0) / 90.0) ** 2)
    E = Spectrum(GRID_NM, E / np.interp(560.0, GRID_NM, E) * 60.0, name="3300 K behind a bluish filter")
    return _write_truths(d, (("printed", np.flipud(vals)), ("uniform", np.broadcast_to(paper, vals.shape).copy())),
                         E)


def _write_truths(d, textures, E):
    """Write ``NAME_truth.exr`` and ``NAME_truth.json`` (α 0.35, β 3, γ 0.1, n 1.5, illuminant ``E``) for each
    (name, texture values (H, W, len(WL))) in ``textures``; returns {name: ReflectanceTexture}."""
    out = {}
    for name, values in textures:
        tex = ReflectanceTexture(WL, values)
        tex.write(d / f"{name}_truth.exr")
        write_params(d / f"{name}_truth.json", ModelParams(alpha=0.35, beta=3.0, gamma=0.1, n=1.5,
                                                           reflectance=tex, illuminant=E))
        out[name] = tex
    return out


def _run(*args):
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "reflectfit", *map(str, args)], check=True, cwd=REPO,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _spec(p):
    return p.illuminant(GRID_NM)


def _texel_scores(truth, fit_dir):
    """Per-texel ΔE00 under D65 (:func:`reflectfit.painted.texel_delta_e00`, one global scale over the texels
    scored) against the truth as rendered (:func:`reflectfit.painted.raster_truth_function`): median and 95th
    percentile over the fully seen texels inside one region of the truth raster, then over all fully seen texels."""
    from scipy.ndimage import maximum_filter, minimum_filter

    fn = raster_truth_function(truth)
    if not (fit_dir / "reflectance.exr").exists():             # found uniform: its one S(λ) against the truth's
        S = read_params(fit_dir / "params.json").reflectance(WL)
        est = ReflectanceTexture(WL, np.broadcast_to(S, (1, 1, WL.size)).copy(), np.ones((1, 1)))
        de, _ = texel_delta_e00(est, fn, np.ones((1, 1), bool))
        return (float(de[0]),) * 4
    est = ReflectanceTexture.read(fit_dir / "reflectance.exr")
    key = np.asarray(truth.values[..., truth.values.shape[-1] // 2], float)
    uniform = (maximum_filter(key, size=5, mode="wrap") - minimum_filter(key, size=5, mode="wrap")) < 1e-6
    iv = ((np.arange(est.height) + 0.5) / est.height * truth.height).astype(int)
    iu = ((np.arange(est.width) + 0.5) / est.width * truth.width).astype(int)
    seen = est.seen >= 0.99
    out = []
    for mask in (seen & uniform[iv][:, iu], seen):
        de, _ = texel_delta_e00(est, fn, mask)
        out += [float(np.median(de)), float(np.percentile(de, 95))]
    return tuple(out)


def _object_rmse(a_path, b_path, names):
    """Relative RMSE of render b against render a over the object's pixels (:func:`bench_textures._rel_rmse`)."""
    a, b = np.asarray(read_bands(a_path, names)), np.asarray(read_bands(b_path, names))
    if a.shape[0] == len(names):
        a, b = np.moveaxis(a, 0, -1), np.moveaxis(b, 0, -1)
    return _rel_rmse(b, a, a[..., 3] > 0.05 * a[..., 3].max())


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=None, help="keep the files here (default: a temporary directory)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(args.out or tmp).resolve()
        d.mkdir(parents=True, exist_ok=True)
        truths = _truth(d)
        from reflectfit.sensors import default_camera

        names = list(default_camera().band_names)
        print("| object | γ err % | E angle ° | E white ΔE00 | ΔE00 inside regions median / p95 | ΔE00 all seen "
              "median / p95 | render under A, rel. RMSE over the object % | estimate s |")
        print("|---|---|---|---|---|---|---|---|")
        for name in ("printed", "uniform"):
            cap = d / f"{name}_capture.exr"
            _run("simulate", SCENE, "--params", d / f"{name}_truth.json", "--out", cap, "--full-well", 8000,
                 "--read-noise", 3)
            fit = d / f"{name}_fit"
            secs = _run("estimate", cap, "--scene", SCENE, "--out", fit)       # the default: decided by evidence
            for which, params in (("truth", d / f"{name}_truth.json"), ("fit", fit / "params.json")):
                _run("render", params, "--scene", SCENE, "--illuminant", "A", "--out", d / f"{name}_{which}_A.exr")
            t, e = read_params(d / f"{name}_truth.json"), read_params(fit / "params.json")
            a, w = sc.spectral_angle_deg(_spec(e), _spec(t)), sc.white_point_delta_e00(_spec(e), _spec(t))
            s = _texel_scores(truths[name], fit)
            r = _object_rmse(d / f"{name}_truth_A.exr", d / f"{name}_fit_A.exr", names)
            print(f"| {name} | {100 * (e.gamma / t.gamma - 1):+.2f} | {a:.2f} | {w:.2f} | {s[0]:.2f} / {s[1]:.2f} "
                  f"| {s[2]:.2f} / {s[3]:.2f} | {100 * r:.2f} | {secs:.1f} |", flush=True)
        print(f"\n(load average {os.getloadavg()[0]:.1f} at the end)")


if __name__ == "__main__":
    main()
