"""Accuracy of ``reflectfit estimate`` on synthetic captures whose truth is known; prints a markdown table.

Test set: reflectances and illuminants held out of the estimators' training data (ColorChecker BabelColor
patches; CIE D50, A, FL2 and LED-B3, see :data:`reflectfit.spectral.illuminant.HELD_OUT_TEST_SPECTRA`), the
scenes in ``scenes/`` (sphere, cylinder, the vase mesh with interreflections) with two light positions, with and
without sensor noise (full well 5000 e⁻, read noise 4 e⁻), with clipped highlights, and two captures with the
light moved (n).

The scene files are given the true illuminant's luminance on their point emitters (the estimate's scale
convention, see :mod:`reflectfit.pipeline.estimate`), so α, β and α·S are comparable with the truth.

Metrics
-------
γ err      relative error of γ (final; "classical": before the autodiff refinement)
n err      |n − n_true| (only when determined)
body ΔE    CIEDE2000 and CIE 1976 ΔE*ab of the body colour (S under CIE D65, 2° observer, S best-scaled)
E smoothed angle between E and E_true after Gaussian smoothing σ = 20 nm; E white ΔE00: their white points
new view+light / new illuminant
           relative RMSE of the estimate's render against the truth's (same seed and spp) in a new camera
           position (NEW_VIEW) with the light moved (NEW_LIGHT), and in the capture view under a new illuminant
           (CIE A, or D65 when the truth is A) scaled to the same luminance
S RMSE     RMSE over 400–700 nm of S after the best positive scale onto S_true (the shape; the level of S is a
           convention shared with α)
αS err     RMSE over 400–700 nm of α·S − α_true·S_true, relative to the RMS of α_true·S_true
E angle    spectral angle (degrees, 400–700 nm) between estimated and true E
refined    whether the refinement's result was kept (better on both check renders)
E / S interval cover
           share of 400–700 nm where the truth (best-scaled onto the estimate) lies within two half-widths of
           params.json's 68 % interval (``illuminant_interval``, ``reflectance_interval``); — for a spectrum given
           or assumed (no interval)
re-render  relative RMSE of a render of the estimate against a render of the truth over the fitted pixels,
           both at 1024 spp **with the same seed** (common random numbers: the Monte Carlo noise the two share
           cancels, so this measures the model difference, not the renderer's noise)

Usage::

    .venv/bin/python benchmarks/accuracy_table.py [--quick] [--out benchmarks/RESULTS_estimate.md]
"""

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import reflectfit  # noqa: E402,F401  (selects the variant)
from reflectfit.params import ModelParams  # noqa: E402
from reflectfit.forward import load_scene, render_bands  # noqa: E402
from reflectfit.sensors import apply_sensor_noise, default_camera  # noqa: E402
from reflectfit.spectra import GRID_NM, Spectrum, luminance, named_illuminant  # noqa: E402

VIS = (GRID_NM >= 400) & (GRID_NM <= 700)
#: The prediction check's new camera position (looking at the origin) and light position.
NEW_VIEW = (4.2, 1.5, 4.2)
NEW_LIGHT = (-1.0, 4.0, 4.5)


def patch(name):
    import colour

    from reflectfit.colorimetry import from_sd

    return from_sd(colour.SDS_COLOURCHECKERS["BabelColor Average"][name], name=name).on_grid(GRID_NM)


def illuminant(name, peak=100.0):
    e = OUT_OF_LIBRARY_LAMPS[name]() if name in OUT_OF_LIBRARY_LAMPS else named_illuminant(name)(GRID_NM)
    return Spectrum(GRID_NM, e / e[VIS].max() * peak, name=name)


def reflectance(name):
    """A ColorChecker patch by name, or ``synthetic N``: the N-th synthetic smooth reflectance (humps and edges,
    ``benchmarks/synthetic_spectra.py``, seed 3 — in no shipped set and in no training data)."""
    if name.startswith("synthetic "):
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from synthetic_spectra import smooth_reflectances

        i = int(name.split()[1])
        return Spectrum(GRID_NM, smooth_reflectances(i + 1, 3)[i], name=name)
    return patch(name)


def _planck(T):
    from reflectfit.spectral.illuminant.planck import planck_spectrum

    return planck_spectrum(T)


def _halogen_blue_filter():
    """A 3100 K halogen behind a smooth bluish conversion filter (log transmittance falling by 1.2 over 450–650 nm)."""
    return _planck(3100.0) * np.exp(-1.2 / (1.0 + np.exp(-(GRID_NM - 550.0) / 45.0)))


def _high_cri_led():
    """A pc-LED with a 451 nm pump (FWHM 20 nm) and green (535 nm, σ 40 nm) and red (635 nm, σ 32 nm) phosphors."""
    g = lambda c, s: np.exp(-0.5 * ((GRID_NM - c) / s) ** 2)  # noqa: E731
    return 0.9 * g(451.0, 20.0 / 2.3548) + 0.8 * g(535.0, 40.0) + 0.7 * g(635.0, 32.0)


def _daylight_tungsten():
    """Equal-luminance-ish mix of CIE daylight 6500 K and a 2900 K tungsten lamp (window light and a desk lamp)."""
    from reflectfit.spectral.illuminant.daylight import daylight_spectrum

    d, a = daylight_spectrum(6500.0), _planck(2900.0)
    return 0.5 * d / d[VIS].mean() + 0.5 * a / a[VIS].mean()


#: Lamps in no shipped library and no family as such (the issue-7 examples), by case name.
OUT_OF_LIBRARY_LAMPS = {"halogen+blue filter": _halogen_blue_filter, "high-CRI LED": _high_cri_led,
                        "daylight+tungsten": _daylight_tungsten}


def scene_with(src, tmpdir, tag, *, light=None, illum=None, view=None):
    """A copy of scene ``src`` in ``tmpdir`` with the point light moved, its intensity set to ``illum`` and, with
    ``view``, the camera moved to that origin (same target); file names made absolute so meshes still resolve."""
    import xml.etree.ElementTree as ET

    from reflectfit.forward import spectrum_xml

    tree = ET.parse(src)
    root = tree.getroot()
    if view is not None:
        for el in root.iter("lookat"):
            el.set("origin", ", ".join(f"{v:g}" for v in view))
    for em in root.iter("emitter"):
        if em.get("type") != "point":
            continue
        for child in list(em):
            if child.get("name") == "intensity" or (light is not None and child.get("name") == "position"):
                em.remove(child)
        if light is not None:
            em.append(ET.fromstring(f'<point name="position" x="{light[0]}" y="{light[1]}" z="{light[2]}"/>'))
        em.append(ET.fromstring(spectrum_xml("intensity", illum)))
    for el in root.iter("string"):
        if el.get("name") == "filename":
            el.set("value", str((Path(src).parent / el.get("value")).resolve()))
    out = Path(tmpdir) / f"{tag}_{Path(src).name}"
    tree.write(out)
    return str(out)


def metrics(result, truth, truth_scenes, camera, defaults, spp=1024, seed=4242):
    from reflectfit.forward import reload_with_params

    p = result.params
    S_t, S_e = truth.reflectance(GRID_NM)[VIS], p.reflectance(GRID_NM)[VIS]
    k = float(S_e @ S_t) / max(float(S_e @ S_e), 1e-30)
    E_t, E_e = truth.illuminant(GRID_NM)[VIS], p.illuminant(GRID_NM)[VIS]
    cosang = float(E_t @ E_e) / (np.linalg.norm(E_t) * np.linalg.norm(E_e))
    aS_t, aS_e = truth.alpha * S_t, p.alpha * S_e
    rer = []
    for c, (path, reg) in enumerate(zip(truth_scenes, result.regions)):
        Lt = load_scene(path, camera, truth, defaults=defaults)
        it = render_bands(Lt, spp=spp, seed=seed)
        ie = render_bands(reload_with_params(result.scenes[c], p), spp=spp, seed=seed)
        m = reg.fitted
        rer.append(float(np.sqrt(np.mean((ie[m] - it[m]) ** 2)) / np.sqrt(np.mean(it[m] ** 2))))
    c = result.classical
    # predictions: a new view and light, and a new illuminant (same view), against the truth rendered the same way
    from reflectfit.forward import illuminant_for
    from reflectfit.spectral import body_colour_delta_e00, smoothed_angle_deg, white_point_delta_e00

    def rel_rmse(a, b):
        m = (a.max(axis=-1) > 0) | (b.max(axis=-1) > 0)
        return float(np.sqrt(np.mean((a[m] - b[m]) ** 2)) / np.sqrt(np.mean(a[m] ** 2)))

    new_view = scene_with(truth_scenes[0], Path(truth_scenes[0]).parent, "newview", light=NEW_LIGHT,
                          illum=truth.illuminant, view=NEW_VIEW)
    it = render_bands(load_scene(new_view, camera, truth, defaults=defaults), spp=spp, seed=seed)
    ie = render_bands(load_scene(new_view, camera, p, defaults=defaults), spp=spp, seed=seed)
    new_name = "A" if truth.illuminant.name != "A" else "D65"
    it2 = render_bands(load_scene(truth_scenes[0], camera, truth, illuminant=illuminant_for(truth, new_name),
                                  defaults=defaults), spp=spp, seed=seed)
    ie2 = render_bands(load_scene(truth_scenes[0], camera, p, illuminant=illuminant_for(p, new_name),
                                  defaults=defaults), spp=spp, seed=seed)
    return {
        "body_de00": body_colour_delta_e00(p.reflectance(GRID_NM), truth.reflectance(GRID_NM)),
        "body_de76": body_colour_delta_e00(p.reflectance(GRID_NM), truth.reflectance(GRID_NM), method="CIE 1976"),
        "E_white_de00": white_point_delta_e00(p.illuminant(GRID_NM), truth.illuminant(GRID_NM)),
        "E_smoothed": smoothed_angle_deg(p.illuminant(GRID_NM), truth.illuminant(GRID_NM)),
        "new_view": rel_rmse(it, ie),
        "new_illuminant": rel_rmse(it2, ie2),
        "gamma_err": abs(p.gamma - truth.gamma) / truth.gamma if p.determined.get("gamma") else math.nan,
        "gamma_err_classical": abs(c.gamma - truth.gamma) / truth.gamma if p.determined.get("gamma") else math.nan,
        "n_err": abs(p.n - truth.n) if p.determined.get("n") else math.nan,
        "S_rmse": float(np.sqrt(np.mean((k * S_e - S_t) ** 2))),
        "aS_err": float(np.sqrt(np.mean((aS_e - aS_t) ** 2)) / np.sqrt(np.mean(aS_t ** 2))),
        "E_angle": math.degrees(math.acos(min(1.0, cosang))),
        "rerender": max(rer),
        "beta_err": abs(p.beta - truth.beta) / truth.beta if truth.beta > 0 else math.nan,
        "E_cover": _cover(p, "illuminant", truth.illuminant),
        "S_cover": _cover(p, "reflectance", truth.reflectance),
    }


def _cover(p, name, truth):
    """Share of 400–700 nm where the truth (scaled to the estimate by least squares) lies within two half-widths
    of params.json's 68 % interval (``<name>_interval``); NaN where the interval is a point (a given or assumed
    spectrum)."""
    iv = p.extra.get(f"{name}_interval")
    if not iv or p.extra.get("spectra_source", {}).get(name, "estimated") != "estimated":
        return math.nan
    wl = np.asarray(iv["wavelengths"], float)
    vis = (wl >= 400.0) & (wl <= 700.0)
    lo, hi = np.asarray(iv["lower"], float)[vis], np.asarray(iv["upper"], float)[vis]
    est, t = getattr(p, name)(wl[vis]), truth(wl[vis])
    if np.all(hi - lo <= 0):
        return math.nan
    t = t * float(t @ est) / max(float(t @ t), 1e-30)
    return float(np.mean(np.abs(t - est) <= (hi - lo) + 1e-12))


def case_captures(case, camera, tmpdir):
    """The case's truth, camera, scene files, loaded scenes, captures and saturation level (simulated)."""
    if case.get("camera") and case["camera"] != "shifted":
        from reflectfit.sensors import Camera

        camera = Camera.from_csv(ROOT / case["camera"])

    if case.get("camera") == "shifted":
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from synthetic_spectra import shifted_camera

        camera = shifted_camera()
    truth = ModelParams(alpha=case.get("alpha", 0.3), beta=case.get("beta", 0.5), gamma=case.get("gamma", 0.12),
                        n=case.get("n", 1.5), reflectance=reflectance(case["patch"]),
                        illuminant=illuminant(case["illum"]))
    defaults = {"width": case["size"][0], "height": case["size"][1]}
    lights = case["lights"]
    paths = [scene_with(ROOT / "scenes" / case["scene"], tmpdir, f"{case['id']}_{i}", light=l,
                        illum=truth.illuminant) for i, l in enumerate(lights)]
    captures = []
    for i, path in enumerate(paths):
        L = load_scene(path, camera, truth, defaults=defaults)
        img = render_bands(L, spp=case.get("truth_spp", 2048), seed=11 + i)
        sat = None
        if case.get("clip"):
            # clip the highlight, not the body: saturation between the brightest body value and the peak
            import dataclasses

            body = render_bands(load_scene(path, camera, dataclasses.replace(truth, beta=0.0), defaults=defaults),
                                spp=256, seed=5)
            b = float(body.max())
            sat = b + case["clip"] * (float(img.max()) - b)
        if case.get("noise"):
            sat = sat or 1.2 * float(img.max())      # with clip: the sensor saturates at the clip level
            img = apply_sensor_noise(img, saturation=sat, full_well_e=5000, read_noise_e=4, seed=100 + i)
        elif sat is not None:
            img = np.minimum(img, sat)
        captures.append(img)
    scenes = [load_scene(p, camera, defaults=defaults) for p in paths]
    return dict(truth=truth, camera=camera, paths=paths, scenes=scenes, captures=captures, saturation=sat,
                defaults=defaults)


def run_case(case, camera, tmpdir):
    from reflectfit.pipeline.estimate import estimate

    c = case_captures(case, camera, tmpdir)
    truth, camera, paths, scenes, captures, sat, defaults = (c[k] for k in ("truth", "camera", "paths", "scenes",
                                                                             "captures", "saturation", "defaults"))
    t0 = time.perf_counter()
    given = truth.illuminant if case.get("given_illuminant") else None
    result = estimate(captures, scenes, camera, saturation=sat, progress=False,
                      refine_iterations=case.get("iterations"), illuminant=given, texture_check=True)
    elapsed = time.perf_counter() - t0
    m = metrics(result, truth, paths, camera, defaults)
    m["camera"] = case.get("camera_name", "default")
    m["time_s"] = elapsed
    m["determined"] = "".join(k[0] for k, v in result.params.determined.items() if v)
    m["warnings"] = len(result.warnings)
    m["clipped_fitted"] = int(sum(np.count_nonzero(r.saturated & r.fitted) for r in result.regions))
    m["refined"] = bool(result.refinement.accepted)
    return m


def cases(quick=False):
    size = (64, 48) if quick else (96, 72)
    L1, L2, L3 = (3, 2.5, 5), (-2, 3, 4), (6, 1, -1)
    out = [
        dict(id="sph-lightskin-D50", scene="sphere.xml", patch="light skin", illum="D50", lights=[L1]),
        dict(id="sph-foliage-A", scene="sphere.xml", patch="foliage", illum="A", lights=[L2]),
        dict(id="sph-red-FL2", scene="sphere.xml", patch="moderate red", illum="FL2", lights=[L1]),
        dict(id="sph-bluesky-LEDB3", scene="sphere.xml", patch="blue sky", illum="LED-B3", lights=[L2]),
        dict(id="sph-lightskin-D50-noise", scene="sphere.xml", patch="light skin", illum="D50", lights=[L1],
             noise=True),
        dict(id="sph-foliage-A-noise", scene="sphere.xml", patch="foliage", illum="A", lights=[L2], noise=True),
        dict(id="sph-purplishblue-D65-clipped", scene="sphere.xml", patch="purplish blue", illum="D65", lights=[L1],
             clip=0.15),
        dict(id="sph-yellow-D65-2lights-n1.6", scene="sphere.xml", patch="yellow", illum="D65", lights=[L1, L3],
             n=1.6),
        dict(id="sph-yellow-D65-2lights-n1.6-noise", scene="sphere.xml", patch="yellow", illum="D65",
             lights=[L1, L3], n=1.6, noise=True),
        dict(id="sph-purplishblue-D65-clipped-noise", scene="sphere.xml", patch="purplish blue", illum="D65",
             lights=[L1], clip=0.15, noise=True),
        dict(id="sph-foliage-D50-matte", scene="sphere.xml", patch="foliage", illum="D50", lights=[L1], beta=0.0),
        dict(id="cyl-orange-D50", scene="cylinder.xml", patch="orange", illum="D50", lights=[(-3, 1.5, 5)]),
        dict(id="cyl-purple-A-noise", scene="cylinder.xml", patch="purple", illum="A", lights=[(2, 2, 5)],
             noise=True),
        dict(id="vase-bluishgreen-D65", scene="vase.xml", patch="bluish green", illum="D65", lights=[(2.5, 3, 5)]),
        dict(id="sph-darkskin-A-altcam", scene="sphere.xml", patch="dark skin", illum="A", lights=[L1],
             camera="scenes/cameras/alt_six_band.csv", camera_name="alt"),
        dict(id="sph-magenta-LEDB3-altcam-noise-clipped", scene="sphere.xml", patch="magenta", illum="LED-B3",
             lights=[L2], camera="scenes/cameras/alt_six_band.csv", camera_name="alt", noise=True, clip=0.15),
    ]
    if quick:
        out = out[:3] + out[6:8]
    for c in out:
        c["size"] = size
    return out


def out_of_library_cases(quick=False):
    """Lamps and surfaces in no shipped library (issue 7), one camera not shipped, and a matte object whose lamp
    the user measured (``estimate --illuminant``)."""
    size = (64, 48) if quick else (96, 72)
    L1, L2 = (3, 2.5, 5), (-2, 3, 4)
    out = [
        dict(id="ool-sph-syn0-halogenblue", scene="sphere.xml", patch="synthetic 0", illum="halogen+blue filter",
             lights=[L1]),
        dict(id="ool-sph-syn1-hicriLED", scene="sphere.xml", patch="synthetic 1", illum="high-CRI LED", lights=[L2]),
        dict(id="ool-sph-syn2-daytungsten", scene="sphere.xml", patch="synthetic 2", illum="daylight+tungsten",
             lights=[L1]),
        dict(id="ool-sph-syn3-halogenblue-noise", scene="sphere.xml", patch="synthetic 3",
             illum="halogen+blue filter", lights=[L2], noise=True),
        dict(id="ool-sph-syn4-hicriLED-shiftedcam", scene="sphere.xml", patch="synthetic 4", illum="high-CRI LED",
             lights=[L1], camera="shifted", camera_name="shifted"),
        dict(id="ool-cyl-syn5-daytungsten-noise", scene="cylinder.xml", patch="synthetic 5", illum="daylight+tungsten",
             lights=[(-3, 1.5, 5)], noise=True),
        dict(id="ool-sph-syn6-FL11-given-matte", scene="sphere.xml", patch="synthetic 6", illum="FL11", lights=[L1],
             beta=0.0, given_illuminant=True),
    ]
    if quick:
        out = out[:3]
    for c in out:
        c["size"] = size
    return out


COLUMNS = [("case", None), ("γ err %", "gamma_err"), ("γ err classical %", "gamma_err_classical"), ("n err", "n_err"),
           ("S RMSE", "S_rmse"), ("αS err %", "aS_err"),
           ("body ΔE00", "body_de00"), ("body ΔE*ab", "body_de76"), ("β err %", "beta_err"), ("E angle °", "E_angle"),
           ("E smoothed °", "E_smoothed"), ("E white ΔE00", "E_white_de00"), ("re-render %", "rerender"),
           ("new view+light %", "new_view"), ("new illuminant %", "new_illuminant"),
           ("E interval cover", "E_cover"), ("S interval cover", "S_cover"), ("camera", "camera"),
           ("determined", "determined"),
           ("refined", "refined"), ("time s", "time_s")]


def fmt(key, v):
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return "yes" if v else "no"
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if key in ("gamma_err", "gamma_err_classical", "aS_err", "beta_err", "rerender", "new_view", "new_illuminant"):
        return f"{100 * v:.2f}"
    if key == "time_s":
        return f"{v:.1f}"
    return f"{v:.3f}" if key not in ("E_angle", "E_smoothed", "body_de00", "body_de76", "E_white_de00", "E_cover",
                                     "S_cover") else f"{v:.2f}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer, smaller cases")
    ap.add_argument("--out", default=None, help="also write the table into this markdown file")
    ap.add_argument("--set", choices=("library", "out-of-library"), default="library",
                    help="library: the held-out test spectra (default); out-of-library: lamps and surfaces in no "
                    "shipped library, a camera not shipped, a given lamp on a matte object")
    args = ap.parse_args(argv)
    case_list = cases(args.quick) if args.set == "library" else out_of_library_cases(args.quick)
    camera = default_camera()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in case_list:
            m = run_case(case, camera, tmp)
            m["case"] = case["id"]
            rows.append(m)
            print(" | ".join(fmt(k, m[k]) if k else m["case"] for _, k in COLUMNS), file=sys.stderr)
    size = case_list[0]["size"]
    lines = [f"Accuracy of `reflectfit estimate` ({size[0]}×{size[1]} captures, truth at 2048 spp; "
             "noise: full well 5000 e⁻, read 4 e⁻; clipped: saturation at body max + 0.15 × (peak − body max); "
             "determined: a=α b=β g=γ n=n)", "",
             "| " + " | ".join(c for c, _ in COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for m in rows:
        lines.append("| " + " | ".join(fmt(k, m[k]) if k else m["case"] for _, k in COLUMNS) + " |")
    table = "\n".join(lines)
    print(table)
    if args.out:
        Path(args.out).write_text(table + "\n")
    return rows


if __name__ == "__main__":
    main()
