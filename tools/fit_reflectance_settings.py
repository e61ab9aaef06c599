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

Usage: ``PYTHONPATH=. python tools/fit_reflectance_settings.py``
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))

from synthetic_spectra import smooth_reflectances  # noqa: E402

from reflectfit.sensors import load_camera  # noqa: E402
from reflectfit.spectra import GRID_NM, named_illuminant  # noqa: E402
from reflectfit.spectral import common as sc  # noqa: E402
from reflectfit.spectral.illuminant import estimate_illuminant  # noqa: E402
from reflectfit.spectral.illuminant.daylight import daylight_spectrum  # noqa: E402
from reflectfit.spectral.illuminant.library import measured_candidates  # noqa: E402
from reflectfit.spectral.illuminant.planck import planck_spectrum  # noqa: E402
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


def main():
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

if __name__ == "__main__":
    main()
