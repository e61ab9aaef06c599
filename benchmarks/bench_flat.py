"""Flat painted objects through the command line (issue 9): tiles and disks, whose highlight is broad (benchmarks/
RESULTS_textures.md, "Flat painted objects").

A flat object under a point light near the camera shows a highlight about a hundred pixels wide on a 256×192
capture (≈ 20 on the bench's spheres). Each case is simulated (256 spp, full well 8000 e⁻, read noise 3 e⁻),
estimated with ``reflectfit estimate`` and its default options (the command decides uniform or textured), and
rendered with ``reflectfit render``, truth and estimate alike:

* **dev** — the cases the region fit of the highlight (docs/textures.md step 2c) was made on: ``tile-voronoi`` and
  ``disk-voronoi`` (40 Voronoi cells of 18 ColorChecker N Ohta colours, 4200 K; on Mitsuba's disk, whose UVs are
  polar, the cells become a swirl of thin rings near the centre), ``tile-cells`` (12 cells of CQS/TCS colours,
  5000 K, alt camera) and ``disk-cells`` (25 cells, 3000 K);
  and, run once as fresh cases and looked at since, ``tile-grid`` (a 5 × 4 grid of sharp patches of synthetic
  smooth reflectances, a smooth synthetic lamp, the shifted camera of the generalisation benchmark),
  ``disk-dots`` (30 sharp dots of three synthetic reflectances on a fourth, a phosphor LED, the alt camera) and
  ``panel-oblique`` (the tile seen more obliquely, with the light above the camera: sharp bands of five synthetic
  reflectances of unequal width and a diagonal line, a smooth synthetic lamp, the default camera);
* **fresh** — made after the last change to the method, run once: ``tile-text`` (text and a band, three synthetic
  reflectances, a smooth synthetic lamp, the alt camera), ``disk-rings`` (sharp rings of four synthetic
  reflectances, a phosphor LED, the shifted camera) and ``panel-cells`` (16 Voronoi cells on the oblique panel, a
  smooth synthetic lamp, the alt camera). The synthetic spectra are drawn with seeds 777–780, which no setting was
  chosen on (benchmarks/synthetic_spectra.py);
* **dev, the painted box** — an OBJ mesh with a UV atlas of six islands (``reflectfit.painted.write_box_obj``;
  each face a ground, a band and a disc of nine synthetic reflectances of seed 781, a smooth synthetic lamp, the
  default camera): ``box-lit`` (a highlight on the front face, the side faces at grazing view) and ``box-dark``
  (lit from the camera, no highlight: the command must say so rather than fit a lobe; E is then the scene file's
  placeholder). Run first as probes; they found the UV-seam footprint and the false lobe that were then fixed.

Printed per case: the command's decision and ``diagnostics.highlight_fit``, γ error, E's spectral angle and
white-point ΔE00, texel ΔE00 under D65 (one global scale; texels fully seen inside one colour region, then all
fully seen), the relative RMSE over the object of the render under CIE A in the capture view (new illuminant) and
of the render from a new view with the light moved (camera turned 30° about the vertical, light at
(−1.5, 1.5, 5)), and the command's wall-clock time.

    PYTHONPATH=. python benchmarks/bench_flat.py [--cases NAME,...] [--set dev|fresh] [--out DIR]

The command's code is the checkout the script sits in (``python -m reflectfit`` run in its root).
"""

import argparse
import json
import math
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from look_printed_sphere import WL, _object_rmse, _run, _spec, _texel_scores, _text_mask  # noqa: E402

from reflectfit.params import ModelParams, read_params, write_params  # noqa: E402
from reflectfit.sensors import load_camera  # noqa: E402
from reflectfit.spectra import GRID_NM, Spectrum  # noqa: E402
from reflectfit.spectral import common as sc  # noqa: E402
from reflectfit.textures import ReflectanceTexture  # noqa: E402

TILE = REPO / "scenes" / "painted_tile.xml"
CAMERAS = {"default": REPO / "scenes" / "cameras" / "default_six_band.csv",
           "alt": REPO / "scenes" / "cameras" / "alt_six_band.csv"}


# -- scenes ----------------------------------------------------------------------------------------------------
#: The painted boxes (an OBJ mesh with a UV atlas, :func:`reflectfit.painted.write_box_obj`): the box's rotation
#: (extrinsic x, y, z, degrees) and the light's position. ``box-lit``: the front face 15° from the mirror direction
#: (a highlight on it), the two side faces at grazing view; ``box-dark``: lit from the camera, the faces 31° and 71°
#: from the mirror direction, so no highlight at all.
BOXES = {"box-lit": ((6.03, -12.2, -167.09), (1.2, 0.3, 5.0)),
         "box-dark": ((16.8, -37.76, 44.08), (0.004, -1.489, 5.294))}


def _scene_text(kind):
    text = TILE.read_text()
    if kind in BOXES:                            # the OBJ box.obj beside the scene file
        text = re.sub(r'<shape type="rectangle">.*?</shape>', '<shape type="obj">\n        <string name="filename" '
                      'value="box.obj"/>\n        <boolean name="face_normals" value="true"/>\n        <ref '
                      'id="object"/>\n    </shape>', text, flags=re.S)
        x, y, z = BOXES[kind][1]
        text = re.sub(r'<point name="position"[^/]*/>', f'<point name="position" x="{x}" y="{y}" z="{z}"/>', text)
    elif kind == "disk":
        text = text.replace('<shape type="rectangle">', '<shape type="disk">')
    elif kind == "panel":                        # seen more obliquely, the light above the camera
        text = text.replace('origin="0, -1.5, 5.5"', 'origin="0, -3.2, 4.4"')
        text = re.sub(r'<point name="position"[^/]*/>', '<point name="position" x="-0.4" y="-1.2" z="5"/>', text)
    return text


def _new_view(text):
    """The camera turned 30° about the world's vertical (y) round the object, the light at (−1.5, 1.5, 5)."""
    m = re.search(r'origin="([^"]+)"', text)
    x, y, z = (float(v) for v in m.group(1).split(","))
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    text = text.replace(m.group(0), f'origin="{c * x + s * z:.6g}, {y:.6g}, {-s * x + c * z:.6g}"')
    return re.sub(r'<point name="position"[^/]*/>', '<point name="position" x="-1.5" y="1.5" z="5"/>', text)


# -- truths ----------------------------------------------------------------------------------------------------
def _planck(cct):
    import colour

    sd = colour.sd_blackbody(cct, colour.SpectralShape(360, 830, 1))
    return np.interp(GRID_NM, np.arange(360, 831), sd.values)


def _lamp(values, name):
    return Spectrum(GRID_NM, values / np.max(values) * 60.0, name=name)


def _voronoi(W, H, cells, rng, wrap_u):
    U, V = np.meshgrid((np.arange(W) + 0.5) / W, (np.arange(H) + 0.5) / H)
    pts = rng.random((cells, 2))
    du = np.abs(U[..., None] - pts[:, 0])
    if wrap_u:                                   # the sphere's u (the recipe of the dev cases)
        du = np.minimum(du, 1 - du)
        d2 = (2 * du) ** 2 + (V[..., None] - pts[:, 1]) ** 2
    else:
        d2 = du ** 2 + (V[..., None] - pts[:, 1]) ** 2
    return np.argmin(d2, -1)


def _chart_voronoi():
    import colour

    cc = colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"]
    names = list(cc)[:18]
    rng = np.random.default_rng(7)
    lab = _voronoi(512, 256, 40, rng, wrap_u=True)
    col = rng.integers(0, len(names), 40)
    spec = np.stack([np.interp(WL, cc[n].wavelengths, cc[n].values) for n in names])
    return spec[col[lab]], _lamp(_planck(4200), "4200 K"), dict(alpha=0.35, beta=3.0, gamma=0.12)


def _cells(seed, cells, cct, gamma):
    from colour.quality.datasets import SDS_TCS, SDS_VS

    pool = {**SDS_VS["NIST CQS 9.0"], **SDS_TCS["CIE 1995"]}
    names = sorted(pool)
    rng = np.random.default_rng(seed)
    lab = _voronoi(256, 256, cells, rng, wrap_u=False)
    pick = rng.choice(len(names), cells)
    spec = np.stack([np.interp(WL, pool[names[k]].wavelengths, pool[names[k]].values) for k in pick])
    return spec[lab], _lamp(_planck(cct), f"{cct} K"), dict(alpha=0.4, beta=2.5, gamma=gamma)


def _synthetic(n, offset=0):
    from synthetic_spectra import smooth_reflectances

    R = smooth_reflectances(n + offset, 777)[offset:]
    return np.stack([np.interp(WL, GRID_NM, r) for r in R])


def _grid():
    from synthetic_spectra import smooth_lamps

    spec = _synthetic(20)
    W = H = 256
    iu = (np.arange(W) * 5 // W)[None, :]
    iv = (np.arange(H) * 4 // H)[:, None]
    return spec[iv * 5 + iu], _lamp(smooth_lamps(3, 777)[2], "synthetic smooth lamp (seed 777, #3)"), \
        dict(alpha=0.3, beta=2.0, gamma=0.10)


def _dots():
    from synthetic_spectra import phosphor_leds

    spec = _synthetic(4, offset=20)
    rng = np.random.default_rng(778)
    W = H = 256
    U, V = np.meshgrid((np.arange(W) + 0.5) / W, (np.arange(H) + 0.5) / H)
    lab = np.zeros((H, W), int)
    for k in range(30):
        cu, cv, r = rng.random(), rng.random(), 0.03 + 0.04 * rng.random()
        lab[(U - cu) ** 2 + (V - cv) ** 2 < r ** 2] = 1 + k % 3
    return spec[lab], _lamp(phosphor_leds(1, 777)[0], "synthetic phosphor LED (seed 777, #1)"), \
        dict(alpha=0.35, beta=3.0, gamma=0.16)


def _bands():
    from synthetic_spectra import smooth_lamps

    spec = _synthetic(5, offset=24)
    W = H = 256
    v = (np.arange(H) + 0.5) / H
    edges = np.array([0.0, 0.12, 0.4, 0.52, 0.83, 1.0])
    lab = np.broadcast_to((np.searchsorted(edges, v, side="right") - 1)[:, None], (H, W)).copy()
    U, V = np.meshgrid((np.arange(W) + 0.5) / W, v)
    lab[np.abs(U - V) < 0.015] = 2
    return spec[np.clip(lab, 0, 4)], _lamp(smooth_lamps(8, 777)[7], "synthetic smooth lamp (seed 777, #8)"), \
        dict(alpha=0.35, beta=3.0, gamma=0.08)


def _text():
    from synthetic_spectra import smooth_lamps

    spec = _synthetic(3, offset=40)
    ink = _text_mask(512, 512)
    v = (np.arange(512) + 0.5) / 512
    lab = np.where(ink > 0.5, 1, 0)
    lab[(v > 0.7) & (v < 0.78)] = 2
    values = spec[lab]
    return np.flipud(values), _lamp(smooth_lamps(12, 779)[11], "synthetic smooth lamp (seed 779, #12)"), \
        dict(alpha=0.35, beta=3.0, gamma=0.11)


def _rings():
    from synthetic_spectra import phosphor_leds

    spec = _synthetic(4, offset=43)
    v = (np.arange(256) + 0.5) / 256
    lab = np.broadcast_to(((v * 9).astype(int) % 4)[:, None], (256, 256)).copy()
    return spec[lab], _lamp(phosphor_leds(2, 779)[1], "synthetic phosphor LED (seed 779, #2)"), \
        dict(alpha=0.3, beta=2.5, gamma=0.12)


def _box():
    """The box's six faces painted each with a ground, a band and a disc, of nine synthetic reflectances (seed
    781), on the atlas of :func:`reflectfit.painted.box_atlas_faces`; a smooth synthetic lamp (seed 781)."""
    from synthetic_spectra import smooth_lamps, smooth_reflectances

    from reflectfit.painted import box_atlas_faces

    spec = np.stack([np.interp(WL, GRID_NM, r) for r in smooth_reflectances(9, 781)])
    face, s, t = box_atlas_faces(768, 512)
    lab = np.where(face >= 0, face % 4, 0)
    lab[(face >= 0) & (t > 0.62) & (t < 0.74)] = 4 + face[(face >= 0) & (t > 0.62) & (t < 0.74)] % 2
    disc = (face >= 0) & ((s - 0.35) ** 2 + (t - 0.35) ** 2 < 0.15 ** 2)
    lab[disc] = 6 + face[disc] % 3
    return spec[lab], _lamp(smooth_lamps(4, 781)[3], "synthetic smooth lamp (seed 781, #4)"), \
        dict(alpha=0.35, beta=2.5, gamma=0.12)


def _panel_cells():
    from synthetic_spectra import smooth_lamps

    spec = _synthetic(16, offset=47)
    lab = _voronoi(256, 256, 16, np.random.default_rng(780), wrap_u=False)
    return spec[lab], _lamp(smooth_lamps(20, 779)[19], "synthetic smooth lamp (seed 779, #20)"), \
        dict(alpha=0.4, beta=2.0, gamma=0.13)


CASES = [
    # name, set, object, camera, truth
    ("tile-voronoi", "dev", "tile", "default", _chart_voronoi),
    ("disk-voronoi", "dev", "disk", "default", _chart_voronoi),
    ("tile-cells", "dev", "tile", "alt", lambda: _cells(11, 12, 5000, 0.09)),
    ("disk-cells", "dev", "disk", "default", lambda: _cells(23, 25, 3000, 0.14)),
    # run once as fresh cases with step 2c (commit 40a7f37), and looked at since: dev
    ("tile-grid", "dev", "tile", "shifted", _grid),
    ("disk-dots", "dev", "disk", "alt", _dots),
    ("panel-oblique", "dev", "panel", "default", _bands),
    # made after the decision and region-fit changes that followed (commit ccfca33), run once
    ("tile-text", "fresh", "tile", "alt", _text),
    ("disk-rings", "fresh", "disk", "shifted", _rings),
    ("panel-cells", "fresh", "panel", "alt", _panel_cells),
    # a painted box (probes that found the UV-seam footprint and the false lobe without a highlight; dev)
    ("box-lit", "dev", "box-lit", "default", _box),
    ("box-dark", "dev", "box-dark", "default", _box),
]


def run_case(name, kind, camera_name, make, d):
    d.mkdir(parents=True, exist_ok=True)
    if camera_name == "shifted":
        from synthetic_spectra import shifted_camera

        cam_path = d / "camera.csv"
        shifted_camera().to_csv(cam_path)
    else:
        cam_path = CAMERAS[camera_name]
    names = list(load_camera(str(cam_path)).band_names)
    values, E, geo = make()
    tex = ReflectanceTexture(WL, values)
    tex.write(d / "truth.exr")
    write_params(d / "truth.json", ModelParams(n=1.5, reflectance=tex, illuminant=E, **geo))
    scene, view = d / "scene.xml", d / "view.xml"
    if kind in BOXES:
        from reflectfit.painted import write_box_obj

        write_box_obj(d / "box.obj", BOXES[kind][0])
    scene.write_text(_scene_text(kind))
    view.write_text(_new_view(scene.read_text()))
    cam = ["--camera", cam_path]
    _run("simulate", scene, *cam, "--params", d / "truth.json", "--out", d / "capture.exr", "--spp", 256,
         "--full-well", 8000, "--read-noise", 3)
    t_est = _run("estimate", d / "capture.exr", "--scene", scene, *cam, "--out", d / "fit")
    truth, est = read_params(d / "truth.json"), read_params(d / "fit" / "params.json")
    diag = json.loads((d / "fit" / "params.json").read_text()).get("diagnostics", {})
    textured = (d / "fit" / "reflectance.exr").exists()
    row = {"case": name, "decision": "textured" if textured else "uniform",
           "highlight_fit": diag.get("highlight_fit", "-"),
           "gamma_err_pct": 100 * (est.gamma / truth.gamma - 1),
           "E_angle_deg": sc.spectral_angle_deg(_spec(est), _spec(truth)),
           "white_dE00": sc.white_point_delta_e00(_spec(est), _spec(truth))}
    row["texel_dE00"] = _texel_scores(tex, d / "fit")
    for tag, sc_path, extra in (("new_illuminant", scene, ["--illuminant", "A"]), ("new_view", view, [])):
        for who, p in (("truth", d / "truth.json"), ("fit", d / "fit" / "params.json")):
            _run("render", p, "--scene", sc_path, *cam, *extra, "--out", d / f"{who}_{tag}.exr")
        row[tag + "_pct"] = 100 * _object_rmse(d / f"truth_{tag}.exr", d / f"fit_{tag}.exr", names)
    row["estimate_s"] = t_est
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", default=None, help="comma-separated case names (default: all)")
    ap.add_argument("--set", default=None, help="dev or fresh (default: both)")
    ap.add_argument("--out", default=None, help="keep the files here (default: a temporary directory)")
    args = ap.parse_args(argv)
    known = {c[0] for c in CASES}
    wanted = None if args.cases is None else args.cases.split(",")
    if wanted is not None and set(wanted) - known:
        ap.error(f"unknown case(s): {', '.join(sorted(set(wanted) - known))}; known: {', '.join(sorted(known))}")
    if args.set is not None and args.set not in ("dev", "fresh"):
        ap.error(f"--set must be dev or fresh, got {args.set!r}")
    print("| case | set | decision | highlight fit | γ err % | E angle ° | white ΔE00 | texel ΔE00 median / p95 "
          "(regions) | (all seen) | new illuminant (A) % | new view + light % | estimate s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="reflectfit-flat-") as tmp:
        root = Path(args.out) if args.out else Path(tmp)
        for name, which, kind, camera_name, make in CASES:
            if (wanted is not None and name not in wanted) or (args.set is not None and which != args.set):
                continue
            r = run_case(name, kind, camera_name, make, root / name)
            t = r["texel_dE00"]
            print(f"| {name} | {which} | {r['decision']} | {r['highlight_fit']} | {r['gamma_err_pct']:+.2f} | "
                  f"{r['E_angle_deg']:.2f} | {r['white_dE00']:.2f} | {t[0]:.2f} / {t[1]:.2f} | {t[2]:.2f} / "
                  f"{t[3]:.2f} | {r['new_illuminant_pct']:.2f} | {r['new_view_pct']:.2f} | {r['estimate_s']:.1f} |",
                  flush=True)


if __name__ == "__main__":
    main()
