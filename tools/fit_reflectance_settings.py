"""Choose the reflectance estimator's settings by cross-validation on held-in data.

Held-in reflectances (never the benchmark's test sets: no ColorChecker, CIE TCS or CQS VS spectrum, and synthetic
spectra drawn with the training seed 1000, not the benchmark's 3):

* Munsell chips, estimated with the basis *without* the Munsell set (leave that set out), and TM-30 samples with
  the basis without TM-30 — a random 100 of each (seed 1000);
* 100 synthetic smooth reflectances (humps and edges, ``benchmarks/synthetic_spectra.py``, seed 1000), full basis.

Held-in lamps (not the benchmark's D65, A, FL11, LED-B3): a 3000 K Planckian, CIE daylight 5500 K and two measured
lamps that are candidates by default (a fluorescent and a phosphor LED), each *estimated* from its own band
values with the default hold-out, as the pipeline does; the two shipped cameras alternating; noise-free band
values (the estimator's default 0.5 % noise floor).

Criterion: mean CIEDE2000 of the body colour under CIE D65 (best scale), over all held-in cases; shape RMSE beside
it.  Grid: the number of neighbours in the local statistics (``wiener.NEIGHBOURS``; "all" = the global Wiener
estimate) and the ridge added to the local covariance (``wiener._RIDGE``), by coordinate search (the count at the
shipped ridge first).

``--stage interval`` calibrates the posterior draws of S (``INTERVAL_INFLATION``, ``INTERVAL_ADAPTIVE`` in
``reflectfit/spectral/reflectance/__init__.py``; the estimate is not changed by them).  The same held-in
reflectances, lamps and cameras, the lamps now estimated *with* their posterior draws (carried into S, as the
pipeline does), noise-free and with 2 % Gaussian noise per band on the lamp's and the surface's band values (the
estimators told ``noise=0.02``).  Coverage per case as in ``benchmarks/bench_generalisation.py``: the share of
400–700 nm where the truth (best scale) lies within two half-widths of the 68 % interval.  Two rules, each over
a grid of the factor g: *global* (every posterior covariance × g²) and *adaptive* (× g² · max(1, s²), s² the
variance factor of the local prior's innovation, ``wiener.local_posterior``).  Criterion: per rule, the smallest
g with ≥ 80 % of cases at coverage ≥ 0.8 in every held-in set at both noise levels; between the rules, the one
with the smaller median relative half-width over all held-in cases at its g.

Usage: ``PYTHONPATH=. python tools/fit_reflectance_settings.py [--stage prior|interval]``
"""

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))

from bench_generalisation import coverage  # noqa: E402
from synthetic_spectra import smooth_reflectances  # noqa: E402

from reflectfit.sensors import load_camera  # noqa: E402
from reflectfit.spectra import GRID_NM, named_illuminant  # noqa: E402
from reflectfit.spectral import common as sc  # noqa: E402
from reflectfit.spectral.illuminant import estimate_illuminant  # noqa: E402
from reflectfit.spectral.illuminant.daylight import daylight_spectrum  # noqa: E402
from reflectfit.spectral.illuminant.library import measured_candidates  # noqa: E402
from reflectfit.spectral.illuminant.planck import planck_spectrum  # noqa: E402
from reflectfit.spectral import reflectance as refl_mod  # noqa: E402
from reflectfit.spectral.reflectance import estimate_reflectance, load_reflectance_basis, wiener  # noqa: E402

SEED = 1000


def held_in_lamps():
    measured = measured_candidates()
    fl = next(n for n in sorted(measured) if "F32T8" in n)
    led = next(n for n in sorted(measured) if "LED Phosphor Blue Pump" in n)
    return {"Planck 3000 K": planck_spectrum(3000.0), "daylight 5500 K": daylight_spectrum(5500.0),
            fl: measured[fl], led: measured[led]}


def held_in_reflectances():
    basis = load_reflectance_basis()
    rng = np.random.default_rng(SEED)
    R = basis.spectra()
    mun = R[rng.choice(np.flatnonzero(basis.source == 0), 100, replace=False)]
    tm = R[rng.choice(np.flatnonzero(basis.source == 1), 100, replace=False)]
    return [("Munsell", np.clip(mun, 0, 1), basis.without_source("Munsell")),
            ("TM-30", np.clip(tm, 0, 1), basis.without_source("TM-30")),
            ("synthetic", smooth_reflectances(100, SEED), basis)]


def main_prior():
    cams = [load_camera(p) for p in ("scenes/cameras/default_six_band.csv", "scenes/cameras/alt_six_band.csv")]
    lamps = held_in_lamps()
    ests = {}
    for ci, cam in enumerate(cams):
        A = sc.band_matrix(cam)
        for name, e in lamps.items():
            ests[(ci, name)] = estimate_illuminant(A @ e, cam, n_samples=0).spectrum
    sets = held_in_reflectances()
    d65 = named_illuminant("D65")
    print(f"held-in lamps: {', '.join(lamps)}; sets: " + ", ".join(f"{n} ({len(s)})" for n, s, _ in sets) + "\n")
    print("| neighbours | ridge | mean ΔE00 D65 (criterion) | 90th ΔE00 D65 | median RMSE | 90th RMSE |")
    print("|---|---:|---:|---:|---:|---:|")
    saved = wiener.NEIGHBOURS, wiener._RIDGE
    results = {}

    def run(k, ridge):
        label = "all" if k >= 10 ** 9 else str(k)
        if (label, ridge) in results:
            return results[(label, ridge)]
        wiener.NEIGHBOURS, wiener._RIDGE = k, ridge
        de, rm = [], []
        i = 0
        for _, spectra, basis in sets:
            for S in spectra:
                ci = i % len(cams)
                name = list(lamps)[(i // len(cams)) % len(lamps)]
                i += 1
                cam = cams[ci]
                b = sc.band_matrix(cam) @ (lamps[name] * S)
                est = estimate_reflectance(b, ests[(ci, name)], cam, basis=basis, n_samples=0)
                v = est.spectrum.values
                de.append(sc.body_colour_delta_e00(v, S, d65))
                rm.append(sc.shape_rmse(v, S))
        print(f"| {label} | {ridge:g} | {np.mean(de):.3f} | {np.percentile(de, 90):.3f} | {np.median(rm):.4f} "
              f"| {np.percentile(rm, 90):.4f} |", flush=True)
        results[(label, ridge)] = float(np.mean(de))
        return results[(label, ridge)]

    # coordinate search: the neighbour count at the shipped ridge, then the ridge at the best count
    def pick(options, score, shipped):
        """The best option, unless it beats the shipped value by less than 1 % (a tie: keep the shipped one)."""
        best = min(options, key=score)
        return best if score(best) < 0.99 * score(shipped) else shipped

    k_best = pick((50, 150, 400, 10 ** 9), lambda k: run(k, saved[1]), saved[0])
    r_best = pick((1e-6, saved[1], 1e-4), lambda r: run(k_best, r), saved[1])
    wiener.NEIGHBOURS, wiener._RIDGE = saved
    print(f"\nchosen: NEIGHBOURS = {'all' if k_best >= 10 ** 9 else k_best}, _RIDGE = {r_best:g} "
          f"(shipped: {saved[0]}, {saved[1]:g}; an option must beat the shipped value by ≥ 1 % of the criterion)")

GLOBAL_GRID = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0)
ADAPTIVE_GRID = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0)
NOISES = (0.0, 0.02)


def _memo(fn):
    """``fn`` remembering its last results per (b, sigma_b, G, bounded): the settings of one case share them."""
    cache = {}

    def wrapped(b, sigma_b, G, basis, **kw):
        key = (b.tobytes(), sigma_b.tobytes(), G.tobytes(), id(basis), kw.get("bounded", True))
        if key not in cache:
            cache[key] = fn(b, sigma_b, G, basis, **kw)
        return cache[key]

    wrapped.clear = cache.clear
    return wrapped


def main_interval():
    cams = [load_camera(p) for p in ("scenes/cameras/default_six_band.csv", "scenes/cameras/alt_six_band.csv")]
    lamps = held_in_lamps()
    sets = held_in_reflectances()
    settings = [("global", g) for g in GLOBAL_GRID] + [("adaptive", g) for g in ADAPTIVE_GRID]
    saved = refl_mod.INTERVAL_INFLATION, refl_mod.INTERVAL_ADAPTIVE, refl_mod.REFLECTANCE_METHODS["wiener_local"]
    memo = _memo(saved[2])
    refl_mod.REFLECTANCE_METHODS["wiener_local"] = memo
    # rows[(set, noise)] = list of per-case {setting: (coverage, width)} plus the case's s²
    rows = {}
    try:
        for ni, noise in enumerate(NOISES):
            rng = np.random.default_rng(SEED + 10 * ni)
            ests = {}
            for ci, cam in enumerate(cams):
                A = sc.band_matrix(cam)
                for name, e in lamps.items():
                    s = A @ e
                    s = np.maximum(s * (1.0 + noise * rng.standard_normal(s.size)), 1e-12) if noise else s
                    ests[(ci, name)] = estimate_illuminant(s, cam, noise=noise or None)
            i = 0
            for set_name, spectra, basis in sets:
                out = rows.setdefault((set_name, noise), [])
                for S in spectra:
                    ci = i % len(cams)
                    name = list(lamps)[(i // len(cams)) % len(lamps)]
                    cam = cams[ci]
                    b = sc.band_matrix(cam) @ (lamps[name] * S)
                    if noise:
                        b = np.maximum(b * (1.0 + noise * rng.standard_normal(b.size)), 1e-12)
                    est_E = ests[(ci, name)]
                    case, point = {}, None
                    memo.clear()
                    for rule, g in settings:
                        refl_mod.INTERVAL_INFLATION, refl_mod.INTERVAL_ADAPTIVE = g, rule == "adaptive"
                        est = estimate_reflectance(b, est_E.spectrum, cam, noise=noise or None, basis=basis,
                                                   illuminant_samples=est_E.samples, seed=SEED + i)
                        v = est.spectrum.values
                        assert point is None or np.array_equal(point, v), "the calibration changed the estimate"
                        point = v
                        case[(rule, g)] = coverage(S * sc.best_scale(S, v), v, *est.interval())
                    out.append(case)
                    i += 1
                print(f"held-in: {set_name}, noise {noise:.0%}: {len(out)} done", file=sys.stderr, flush=True)
    finally:
        refl_mod.INTERVAL_INFLATION, refl_mod.INTERVAL_ADAPTIVE, refl_mod.REFLECTANCE_METHODS["wiener_local"] = \
            saved
    cells = list(rows)
    print(f"held-in lamps (estimated, with their posterior draws): {', '.join(lamps)}; sets: "
          + ", ".join(f"{n} ({len(s)})" for n, s, _ in sets) + "; noise 0 % and 2 %\n")
    print("Share of cases with coverage ≥ 0.8 per held-in set and noise (median relative half-width); "
          "last column: median relative half-width over all held-in cases.\n")
    print("| rule | g | " + " | ".join(f"{s} {n:.0%}" for s, n in cells) + " | all: width |")
    print("|---|---:|" + "---|" * len(cells) + "---:|")
    chosen = {}
    for rule, g in settings:
        share = [np.mean([c[(rule, g)][0] >= 0.8 for c in rows[k]]) for k in cells]
        width = [np.median([c[(rule, g)][1] for c in rows[k]]) for k in cells]
        pooled = float(np.median([c[(rule, g)][1] for k in cells for c in rows[k]]))
        print(f"| {rule} | {g:g} | " + " | ".join(f"{a:.0%} ({w:.3f})" for a, w in zip(share, width))
              + f" | {pooled:.3f} |", flush=True)
        if rule not in chosen and min(share) >= 0.8:
            chosen[rule] = (g, pooled)
    print()
    for rule in ("global", "adaptive"):
        print(f"{rule}: " + (f"smallest passing g = {chosen[rule][0]:g} (median relative half-width "
                             f"{chosen[rule][1]:.3f})" if rule in chosen else "no g on the grid passes"))
    if chosen:
        rule = min(chosen, key=lambda r: chosen[r][1])
        print(f"\nchosen: INTERVAL_ADAPTIVE = {rule == 'adaptive'}, INTERVAL_INFLATION = {chosen[rule][0]:g} "
              f"(shipped: {saved[1]}, {saved[0]:g}; criterion: ≥ 80 % of cases at coverage ≥ 0.8 in every held-in "
              "set and noise level, then the smaller median half-width)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--stage", choices=("prior", "interval"), default="prior",
                    help="prior: neighbour count and ridge (default); interval: calibration of the draws")
    stage = ap.parse_args().stage
    main_prior() if stage == "prior" else main_interval()
