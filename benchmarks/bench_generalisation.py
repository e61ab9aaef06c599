"""Generalisation benchmark of the spectral estimators (issue 7): lamps and surfaces in no library.

Works on band values directly (no rendering): a lamp's band values ``s = A E`` (the highlight), a surface's
``b = A (E S)`` (the body), optionally with 2 % Gaussian noise per band (the estimators are told ``noise=0.02``).
Every estimate is set beside the **minimum-curvature baseline** on the same band values
(:func:`reflectfit.spectral.illuminant.smooth.minimum_curvature`; for a reflectance, the minimum-curvature S
through ``b`` under the baseline's own E, clipped to 0..1).

Lamps
    * ``measured LOO`` — every measured lamp shipped (colour-science's illuminants and light sources, the IES
      TM-30-15 library), each estimated with itself **and every candidate within 3°** removed from the library
      (and from the LED model's phosphor basis); ``smooth measured`` is the subset whose angle to its own
      10 nm-smoothed spectrum is < 1° (incandescent, daylight-like).
    * ``synthetic smooth`` — Planckians 2000–10000 K times random smooth filters, daylight+tungsten mixtures.
    * ``synthetic LED`` — pump 440–465 nm, one or two phosphors of random position and width.
    For the synthetic lamps the project's test lamps (``HELD_OUT_TEST_SPECTRA``) and every candidate within 3°
    of them are removed from the library, as in the pipeline's default hold-out but with the benchmark's 3°.
Reflectances (leave one *set* out: the basis's training spectra of that set are dropped for its fold)
    ColorChecker (3 charts), CIE TCS01–14 + CQS VS1–15, Munsell (training spectra as reconstructed by the
    20-component basis), TM-30 R4880 (a subset), synthetic smooth reflectances with humps and edges; each under
    one of CIE D65, A, FL11, LED-B3 in turn, **end to end with the estimated illuminant** (from the lamp's band
    values, test lamps excluded from the candidates) and its posterior carried into S.
Cameras: the two shipped ones and a third with different filter positions (``synthetic_spectra.shifted_camera``).
``--cameras`` runs others instead: three more designs nobody chose a setting on (``narrow``: FWHM 25 nm with gaps
between the bands; ``box``: flat-topped band-pass filters; ``wide``: FWHM 90 nm, strongly overlapping), or a
camera CSV of your own — how well will *your* filter set recover lamps and surfaces?

Metrics: spectral angle (400–700 nm), angle after σ = 20 nm smoothing, white-point ΔE00; reflectance shape RMSE
(best scale, 400–700 nm), body-colour ΔE00 under D65 and under A; median and 90th percentile.  Intervals:
coverage = fraction of 400–700 nm wavelengths where the truth (scaled to the band values) lies within two
half-widths of the estimate; width = median half-width relative to the estimate.  Predicted colour spread (the
consequence report.md states): the ΔE00 under D65 of each posterior draw of S from the estimate (both best-scaled,
as the body ΔE00 against the truth is); "within p90" = share of surfaces whose actual ΔE00 D65 is within the 90th
percentile of that spread (calibrated: about 90 %).

Usage::

    PYTHONPATH=. python benchmarks/bench_generalisation.py [--quick] [--workers N] > benchmarks/RESULTS_generalisation.md
    PYTHONPATH=. python benchmarks/bench_generalisation.py --quick --noise-free --cameras narrow,box,wide,my_camera.csv

``--quick`` uses a small subset (15–30 spectra per set; a few minutes with 2 workers on an idle 2-core machine).
"""

import argparse
import os
import sys
import time

# one BLAS thread per process: the estimators' matrices are small, and on a 2-core machine threaded BLAS in two
# worker processes oversubscribes the cores (measured: the same reflectance estimate 0.065 s single-threaded,
# seconds with the default threads under load)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from synthetic_spectra import (box_camera, narrow_camera, phosphor_leds, shifted_camera, smooth_lamps,  # noqa: E402
                               smooth_reflectances, wide_camera)

from reflectfit.errors import InputError  # noqa: E402
from reflectfit.sensors import load_camera  # noqa: E402
from reflectfit.spectra import GRID_NM, Spectrum, named_illuminant  # noqa: E402
from reflectfit.spectral import common as sc  # noqa: E402
from reflectfit.spectral.illuminant import estimate_illuminant  # noqa: E402
from reflectfit.spectral.illuminant.library import HELD_OUT_TEST_SPECTRA, all_measured  # noqa: E402
from reflectfit.spectral.illuminant.smooth import minimum_curvature  # noqa: E402
from reflectfit.spectral.reflectance import (estimate_reflectance, held_out_test_reflectances,  # noqa: E402
                                             load_reflectance_basis)

VIS = sc.VISIBLE
SEED = 1
NOISE_LEVELS = (0.0, 0.02)


#: The cameras of the default run (the two shipped ones and the benchmark's shifted one); ``--cameras`` may add
#: the designs below or a user's own camera CSV.
DEFAULT_CAMERAS = ("default", "alt", "shifted")
DESIGNS = {"shifted": shifted_camera, "narrow": narrow_camera, "box": box_camera, "wide": wide_camera}


def cameras(names=DEFAULT_CAMERAS):
    """name -> Camera for shipped names (default, alt), benchmark designs (:data:`DESIGNS`) or CSV paths (SPEC §2,
    named by the file's stem)."""
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scenes", "cameras")
    out = {}
    for name in names:
        if name in ("default", "alt"):
            out[name] = load_camera(os.path.join(here, f"{name}_six_band.csv"))
        elif name in DESIGNS:
            out[name] = DESIGNS[name]()
        else:
            out[os.path.splitext(os.path.basename(name))[0]] = load_camera(name)
    return out


def _noisy(v, noise, rng):
    return v * (1.0 + noise * rng.standard_normal(v.size)) if noise > 0 else v.copy()


def coverage(truth, est, lo, hi):
    """Fraction of 400–700 nm where |truth − est| ≤ 2 half-widths, and the median relative half-width."""
    half = 0.5 * (hi - lo)
    inside = np.abs(truth - est)[VIS] <= 2.0 * half[VIS] + 1e-12
    return float(np.mean(inside)), float(np.median(half[VIS] / np.maximum(np.abs(est[VIS]), 1e-12)))


def lamp_case(args):
    """One lamp on one camera at one noise level: metrics of the estimate and of the baseline."""
    E, cam, noise, exclude, seed = args
    A = sc.band_matrix(cam)
    rng = np.random.default_rng(seed)
    s = np.maximum(_noisy(A @ E, noise, rng), 1e-12)
    t0 = time.perf_counter()
    est = estimate_illuminant(s, cam, noise=noise if noise > 0 else None, exclude=exclude,
                              near_duplicate_deg=3.0 if exclude else 1.5)
    dt = time.perf_counter() - t0
    e = est.spectrum.values
    base = minimum_curvature(A, s)
    pE = A @ E
    truth = E * float(pE @ s) / float(pE @ pE)
    cov, width = coverage(truth, e, *est.interval())
    return {"angle": sc.spectral_angle_deg(e, E), "smoothed": sc.smoothed_angle_deg(e, E),
            "white": sc.white_point_delta_e00(e, E), "b_angle": sc.spectral_angle_deg(base, E),
            "b_smoothed": sc.smoothed_angle_deg(base, E), "b_white": sc.white_point_delta_e00(base, E),
            "coverage": cov, "width": width, "family": est.family, "explained": est.explained, "seconds": dt}


def lamp_sets(quick):
    n_syn = 20 if quick else 300
    allm = all_measured()
    names = sorted(allm)
    if quick:
        names = names[::12]
    smooth_names = {n for n in names
                    if sc.spectral_angle_deg(allm[n], sc.gaussian_smooth(allm[n], 10.0)) < 1.0}
    measured = [(n, allm[n], tuple([n])) for n in names]
    return {"measured LOO": measured,
            "smooth measured": [m for m in measured if m[0] in smooth_names],
            "synthetic smooth": [(f"smooth {i}", e, ()) for i, e in enumerate(smooth_lamps(n_syn, SEED))],
            "synthetic LED": [(f"LED {i}", e, ()) for i, e in enumerate(phosphor_leds(n_syn, SEED + 1))]}


def run_lamps(quick, pool_map, cams):
    sets = lamp_sets(quick)
    results = {}
    for set_name, lamps in sets.items():
        if set_name == "smooth measured":
            continue
        for cam_name, cam in cams.items():
            for noise in NOISE_LEVELS:
                # a synthetic lamp is in no library: the default hold-out (test spectra) applies; a measured lamp
                # is held out with every candidate within 3°
                tasks = [(E, cam, noise, excl if excl else HELD_OUT_TEST_SPECTRA, SEED + 7 * i)
                         for i, (_, E, excl) in enumerate(lamps)]
                rows = pool_map(lamp_case, tasks)
                print(f"lamps: {set_name}, {cam_name}, noise {noise:.0%}: {len(rows)} done", file=sys.stderr,
                      flush=True)
                results[(set_name, cam_name, noise)] = dict(zip([n for n, _, _ in lamps], rows))
    for cam_name in cams:
        for noise in NOISE_LEVELS:
            full = results[("measured LOO", cam_name, noise)]
            results[("smooth measured", cam_name, noise)] = {n: full[n] for n, _, _ in sets["smooth measured"]}
    return results


def _pct(rows, key, q):
    v = [r[key] for r in rows]
    return float(np.percentile(v, q)) if v else float("nan")


def print_lamps(results):
    print("## Illuminants\n")
    print("Estimate | minimum-curvature baseline, median / 90th percentile. Coverage: share of 400–700 nm where "
          "the truth lies within two half-widths of the 68 % interval (median over lamps, and share of lamps "
          "with coverage ≥ 0.8); width: median relative half-width.\n")
    print("| lamps | camera | noise | n | angle ° | smoothed ° | white ΔE00 | baseline angle ° | baseline smoothed ° "
          "| baseline white ΔE00 | worse than baseline by > 0.3 ΔE00 | coverage (≥ 0.8) | width | s/estimate |")
    print("|---|---|---|---:|---|---|---|---|---|---|---:|---|---:|---:|")
    for (set_name, cam, noise), rows in results.items():
        r = list(rows.values())
        if not r:
            continue
        worse = sum(x["white"] > x["b_white"] + 0.3 for x in r)
        f = lambda k: f"{_pct(r, k, 50):.2f} / {_pct(r, k, 90):.2f}"  # noqa: E731
        print(f"| {set_name} | {cam} | {noise:.0%} | {len(r)} | {f('angle')} | {f('smoothed')} | {f('white')} "
              f"| {f('b_angle')} | {f('b_smoothed')} | {f('b_white')} | {worse} "
              f"| {_pct(r, 'coverage', 50):.2f} ({np.mean([x['coverage'] >= 0.8 for x in r]):.0%}) "
              f"| {_pct(r, 'width', 50):.2f} | {_pct(r, 'seconds', 50):.2f} |")
    print()


# ------------------------------------------------------------------------------------------------------------
# reflectances

LIGHTS = ("D65", "A", "FL11", "LED-B3")


def reflectance_sets(quick):
    basis = load_reflectance_basis()
    held = held_out_test_reflectances()
    step = 4 if quick else 1
    cc = [v for k, v in held.items() if k.startswith(("BabelColor", "ColorChecker", "ISO"))][::step]
    tcs = [v for k, v in held.items() if k.startswith(("TCS", "VS"))][::step]
    R = basis.spectra()
    rng = np.random.default_rng(SEED)
    n_big = 15 if quick else 200
    mun = R[rng.choice(np.flatnonzero(basis.source == 0), n_big, replace=False)]
    tm = R[rng.choice(np.flatnonzero(basis.source == 1), n_big, replace=False)]
    syn = smooth_reflectances(15 if quick else 300, SEED + 2)
    return [("ColorChecker", cc, basis), ("CIE TCS + CQS VS", tcs, basis),
            ("Munsell", list(np.clip(mun, 0, 1)), basis.without_source("Munsell")),
            ("TM-30 R4880", list(np.clip(tm, 0, 1)), basis.without_source("TM-30")),
            ("synthetic", list(syn), basis)]


def reflectance_case(args):
    S, light, cam, noise, basis, seed, ill_cache = args
    A = sc.band_matrix(cam)
    rng = np.random.default_rng(seed)
    E = named_illuminant(light)(GRID_NM)
    est_E, base_E = ill_cache
    b = np.maximum(_noisy(A @ (E * S), noise, rng), 1e-12)
    est = estimate_reflectance(b, est_E.spectrum, cam, noise=noise if noise > 0 else None, basis=basis,
                               illuminant_samples=est_E.samples, seed=seed)
    v = est.spectrum.values
    G = A * base_E[None, :]
    W = GRID_NM.size
    D = np.diff(np.eye(W), 2, axis=0)
    M = np.block([[D.T @ D + 1e-8 * np.eye(W), G.T], [G, np.zeros((A.shape[0], A.shape[0]))]])
    base = np.clip(np.linalg.solve(M, np.concatenate([np.zeros(W), b]))[:W], 0.0, 1.0)
    d65, a = named_illuminant("D65"), named_illuminant("A")
    lo, hi = est.interval()
    truth = S * sc.best_scale(S, v)
    cov, width = coverage(truth, v, lo, hi)
    out = {"rmse": sc.shape_rmse(v, S), "d65": sc.body_colour_delta_e00(v, S, d65),
           "a": sc.body_colour_delta_e00(v, S, a), "coverage": cov, "width": width}
    spread = sc.body_colour_delta_e00(est.samples, v, d65) if est.samples is not None else np.zeros(1)
    out.update(spread90=float(np.percentile(spread, 90)), in90=bool(out["d65"] <= np.percentile(spread, 90)))
    if np.any(base[VIS] > 0):
        out.update(b_rmse=sc.shape_rmse(base, S), b_d65=sc.body_colour_delta_e00(base, S, d65),
                   b_a=sc.body_colour_delta_e00(base, S, a))
    else:
        out.update(b_rmse=np.nan, b_d65=np.nan, b_a=np.nan)
    return out


def run_reflectances(quick, pool_map, cams):
    sets = reflectance_sets(quick)
    results = {}
    for cam_name, cam in cams.items():
        A = sc.band_matrix(cam)
        for noise in NOISE_LEVELS:
            ill = {}
            for j, light in enumerate(LIGHTS):
                E = named_illuminant(light)(GRID_NM)
                rng = np.random.default_rng(SEED + 100 + j)
                s = np.maximum(_noisy(A @ E, noise, rng), 1e-12)
                ill[light] = (estimate_illuminant(s, cam, noise=noise if noise > 0 else None), minimum_curvature(A, s))
            for set_name, spectra, basis in sets:
                tasks = [(S, LIGHTS[i % len(LIGHTS)], cam, noise, basis, SEED + i, ill[LIGHTS[i % len(LIGHTS)]])
                         for i, S in enumerate(spectra)]
                results[(set_name, cam_name, noise)] = pool_map(reflectance_case, tasks)
                print(f"reflectances: {set_name}, {cam_name}, noise {noise:.0%}: {len(tasks)} done",
                      file=sys.stderr, flush=True)
    return results


def print_reflectances(results):
    print("## Reflectances (leave one set out, end to end with the estimated illuminant)\n")
    print("Estimate | minimum-curvature baseline (its own E), median / 90th percentile.\n")
    print("| set | camera | noise | n | RMSE | ΔE00 D65 | ΔE00 A | baseline RMSE | baseline ΔE00 D65 | baseline ΔE00 A "
          "| coverage (≥ 0.8) | width | predicted ΔE00 D65 spread, p90 (median) | actual within p90 |")
    print("|---|---|---|---:|---|---|---|---|---|---|---|---:|---:|---:|")
    for (set_name, cam, noise), r in results.items():
        f = lambda k: f"{np.nanpercentile([x[k] for x in r], 50):.3f} / {np.nanpercentile([x[k] for x in r], 90):.3f}"  # noqa: E731
        print(f"| {set_name} | {cam} | {noise:.0%} | {len(r)} | {f('rmse')} | {f('d65')} | {f('a')} | {f('b_rmse')} "
              f"| {f('b_d65')} | {f('b_a')} | {np.median([x['coverage'] for x in r]):.2f} "
              f"({np.mean([x['coverage'] >= 0.8 for x in r]):.0%}) | {np.median([x['width'] for x in r]):.3f} "
              f"| {np.median([x['spread90'] for x in r]):.2f} | {np.mean([x['in90'] for x in r]):.0%} |")
    print()


def print_targets(lamps, refl, cams=DEFAULT_CAMERAS):
    """The issue's targets against the results (noise-free unless stated; every camera run)."""
    print("## Targets\n")
    print(f"| target | value | camera: {' / '.join(cams)} | met |")
    print("|---|---|---|:---:|")

    def row(label, limit, values):
        ok = all(v <= limit for v in values)
        print(f"| {label} | ≤ {limit:g} | {' / '.join(f'{v:.2f}' for v in values)} | {'yes' if ok else 'no'} |")

    levels = [(n, 1.0 if n == 0 else 2.0) for n in NOISE_LEVELS]
    for noise, factor in levels if lamps is not None else ():
        sfx = "" if noise == 0 else " (2 % noise, twice the limit)"
        for set_name in ("synthetic smooth", "smooth measured"):
            r = {c: list(lamps[(set_name, c, noise)].values()) for c in cams}
            row(f"{set_name}: angle median{sfx}", 0.5 * factor, [_pct(r[c], "angle", 50) for c in cams])
            row(f"{set_name}: angle 90th{sfx}", 1.5 * factor, [_pct(r[c], "angle", 90) for c in cams])
            row(f"{set_name}: white ΔE00 90th{sfx}", 0.5 * factor, [_pct(r[c], "white", 90) for c in cams])
            row(f"{set_name}: lamps worse than baseline white by > 0.3{sfx}", 0,
                [sum(x["white"] > x["b_white"] + 0.3 for x in r[c]) for c in cams])
        r = {c: list(lamps[("measured LOO", c, noise)].values()) for c in cams}
        row(f"measured LOO: white ΔE00 median{sfx}", 0.3 * factor, [_pct(r[c], "white", 50) for c in cams])
        row(f"measured LOO: white ΔE00 90th{sfx}", 1.0 * factor, [_pct(r[c], "white", 90) for c in cams])
        row(f"measured LOO: smoothed angle 90th{sfx}", 3.0 * factor, [_pct(r[c], "smoothed", 90) for c in cams])
        r = {c: list(lamps[("synthetic LED", c, noise)].values()) for c in cams}
        row(f"synthetic LED: white ΔE00 90th{sfx}", 0.7 * factor, [_pct(r[c], "white", 90) for c in cams])
        row(f"synthetic LED: smoothed angle 90th{sfx}", 2.0 * factor, [_pct(r[c], "smoothed", 90) for c in cams])
    for noise, factor in levels if refl is not None else ():
        sfx = "" if noise == 0 else " (2 % noise, twice the limit)"
        rr = {c: [x for (s, cc, n), v in refl.items() if cc == c and n == noise for x in v] for c in cams}
        row(f"reflectances (all sets): RMSE median{sfx}", 0.02 * factor,
            [float(np.median([x["rmse"] for x in rr[c]])) for c in cams])
        row(f"reflectances (all sets): RMSE 90th{sfx}", 0.045 * factor,
            [float(np.percentile([x["rmse"] for x in rr[c]], 90)) for c in cams])
        row(f"reflectances (all sets): ΔE00 D65 90th{sfx}", 0.8 * factor,
            [float(np.percentile([x["d65"] for x in rr[c]], 90)) for c in cams])
    allr = ([x for v in lamps.values() for x in v.values()] if lamps else []) + \
        ([x for v in refl.values() for x in v] if refl else [])
    cov = float(np.mean([x["coverage"] >= 0.8 for x in allr]))
    pooled = float(np.mean([x["coverage"] for x in allr]))
    print(f"| intervals: cases with the truth within two half-widths at ≥ 80 % of wavelengths | — "
          f"| {cov:.0%} of cases; {pooled:.0%} of (case, wavelength) pairs | — |")
    if refl:
        rr = [x for v in refl.values() for x in v]
        print(f"| predicted colour spread: surfaces whose ΔE00 D65 is within the 90th percentile of their posterior's "
              f"| — | {np.mean([x['in90'] for x in rr]):.0%} (calibrated: about 90 %) | — |")
    print()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a small subset (about a minute)")
    ap.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    ap.add_argument("--only", choices=("lamps", "reflectances"), default=None,
                    help="run one part (each part's tables are printed as soon as it is done)")
    ap.add_argument("--cameras", default=",".join(DEFAULT_CAMERAS),
                    help="comma-separated cameras: default, alt (shipped), shifted, narrow, box, wide (benchmark "
                         f"designs), or paths to camera CSVs (SPEC §2); default {','.join(DEFAULT_CAMERAS)}")
    ap.add_argument("--noise-free", action="store_true", help="noise-free band values only (no 2 %% rows)")
    args = ap.parse_args()
    global NOISE_LEVELS
    if args.noise_free:
        NOISE_LEVELS = (0.0,)
    names = [c.strip() for c in args.cameras.split(",") if c.strip()]
    try:
        cams = cameras(names)
    except InputError as exc:
        sys.exit(f"bench_generalisation: {exc}")
    if not cams or len(cams) != len(names):
        sys.exit("bench_generalisation: --cameras needs at least one camera, and distinct names (a CSV is named by "
                 "its file's stem)")
    t0 = time.perf_counter()
    if args.workers > 1:
        from multiprocessing import Pool

        pool = Pool(args.workers)
        pool_map = lambda f, tasks: pool.map(f, tasks, chunksize=4)  # noqa: E731
    else:
        pool_map = lambda f, tasks: [f(t) for t in tasks]  # noqa: E731
    lamps = refl = None
    if args.only in (None, "lamps"):
        lamps = run_lamps(args.quick, pool_map, cams)
        print_lamps(lamps)
        sys.stdout.flush()
    if args.only in (None, "reflectances"):
        refl = run_reflectances(args.quick, pool_map, cams)
        print_reflectances(refl)
    print(f"<!-- Produced by: PYTHONPATH=. python benchmarks/bench_generalisation.py{' --quick' if args.quick else ''}"
          f"{' --only ' + args.only if args.only else ''}"
          f"{' --cameras ' + args.cameras if args.cameras != ','.join(DEFAULT_CAMERAS) else ''}"
          f"{' --noise-free' if args.noise_free else ''} ({time.perf_counter() - t0:.0f} s, {args.workers} "
          "worker(s), shared 2-core machine) -->\n")
    print_targets(lamps, refl, tuple(cams))


if __name__ == "__main__":
    main()
