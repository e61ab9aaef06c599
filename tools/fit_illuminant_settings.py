"""Choose the illuminant candidates' Gaussian-process settings by cross-validation on held-in data.

Held-in lamps: the measured candidates that remain by default (``measured_candidates()``: the project's test
spectra and their near-duplicates removed), each estimated with itself and every candidate within 3° removed
(as the benchmark does), plus synthetic smooth lamps and phosphor LEDs drawn with a training seed (1000; the
benchmark uses 1).  Both shipped cameras (alternating), noise-free band values (the model floor only).
Criterion: the mean white-point ΔE00 of the held-out estimates (leave-one-lamp-out cross-validation); a
coordinate search over a grid, the smooth candidate's settings first.  The table also shows the summed log
marginal likelihood ``Σ_i ln Σ_c p(s_i | c) p(c)`` (type-II maximum likelihood): it was tried first as the
criterion and rejected because it is dominated by line-spectrum lamps that no candidate fits to the 0.2 %
model floor, and prefers a very flexible smooth prior (amplitude 2, length 40 nm) that reconstructs white
points worse (median ΔE00 0.90 against 0.44) — recorded in benchmarks/RESULTS_generalisation.md.

Usage: ``PYTHONPATH=. python tools/fit_illuminant_settings.py [--lamps N]``
"""

import argparse
import itertools
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))

from synthetic_spectra import phosphor_leds, smooth_lamps  # noqa: E402

from reflectfit.sensors import load_camera  # noqa: E402
from reflectfit.spectral import common as sc  # noqa: E402
from reflectfit.spectral.illuminant import _candidate, estimate_illuminant, settings  # noqa: E402
from reflectfit.spectral.illuminant.library import measured_candidates  # noqa: E402


def held_in(n, seed=1000):
    rng = np.random.default_rng(seed)
    measured = measured_candidates()
    names = sorted(measured)
    pick = rng.choice(len(names), min(n, len(names)), replace=False)
    lamps = [(names[i], measured[names[i]], True) for i in pick]
    lamps += [(f"smooth {i}", e, False) for i, e in enumerate(smooth_lamps(n // 2, seed))]
    lamps += [(f"led {i}", e, False) for i, e in enumerate(phosphor_leds(n // 2, seed + 1))]
    return lamps


def objective(lamps, cams):
    from scipy.special import logsumexp

    total, des, sms = 0.0, [], []
    for i, (name, e, is_measured) in enumerate(lamps):
        cam, A = cams[i % len(cams)]
        exclude = ()
        if is_measured:
            allm = measured_candidates()
            exclude = tuple(k for k, v in allm.items() if sc.spectral_angle_deg(v, e) < 3.0)
        est = estimate_illuminant(A @ e, cam, exclude=exclude, n_samples=0)
        total += float(logsumexp([z for _, z in est.candidates]))
        des.append(sc.white_point_delta_e00(est.spectrum.values, e))
        sms.append(sc.smoothed_angle_deg(est.spectrum.values, e))
    return total, float(np.mean(des)), float(np.median(des)), float(np.median(sms))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--lamps", type=int, default=20, help="measured held-in lamps (and half as many of each "
                    "synthetic kind)")
    args = ap.parse_args()
    cams = []
    for path in ("scenes/cameras/default_six_band.csv", "scenes/cameras/alt_six_band.csv"):
        cam = load_camera(path)
        cams.append((cam, sc.band_matrix(cam)))
    lamps = held_in(args.lamps)
    print(f"{len(lamps)} held-in lamps, cameras alternating\n")
    print("| stage | smooth amplitude | smooth length nm | correction amplitude | correction length nm "
          "| mean white ΔE00 (criterion) | Σ log evidence | median white ΔE00 | median smoothed angle ° |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")

    seen = {}

    def run(stage, sa, sl, ca, cl):
        if (sa, sl, ca, cl) in seen:
            return seen[(sa, sl, ca, cl)]
        settings.SMOOTH_AMPLITUDE, settings.SMOOTH_LENGTH_NM = sa, sl
        settings.CORRECTION_AMPLITUDE, settings.CORRECTION_LENGTH_NM = ca, cl
        _candidate.gp_basis.cache_clear()
        obj, mean_de, de, sm = objective(lamps, cams)
        print(f"| {stage} | {sa} | {sl} | {ca} | {cl} | {mean_de:.3f} | {obj:.1f} | {de:.3f} | {sm:.2f} |",
              flush=True)
        seen[(sa, sl, ca, cl)] = -mean_de
        return -mean_de

    ca, cl = settings.CORRECTION_AMPLITUDE, settings.CORRECTION_LENGTH_NM
    best = max(itertools.product((0.5, 1.0), (40.0, 70.0, 120.0)),
               key=lambda p: run("smooth", p[0], p[1], ca, cl))
    sa, sl = best
    best2 = max(itertools.product((0.05, 0.1, 0.2, 0.4), (60.0,)),
                key=lambda p: run("correction", sa, sl, p[0], p[1]))
    print(f"\nchosen: SMOOTH_AMPLITUDE = {sa}, SMOOTH_LENGTH_NM = {sl}, CORRECTION_AMPLITUDE = {best2[0]}, "
          f"CORRECTION_LENGTH_NM = {best2[1]}")


if __name__ == "__main__":
    main()
