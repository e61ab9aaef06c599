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

``--stage family`` searches the families' prior log-weights (``--new-family F`` starts a registered family
absent, so that adding it is a change the search must accept); ``--stage correction`` searches the correction's
amplitude and length scale, ``--stage scales`` the hyperprior on its amplitude; with ``--guard`` they compare
lamp kinds (see their docstrings).  ``--stage interval`` calibrates the posterior draws (not the estimate);
``--stage envelope`` compares the Planckian (and daylight) candidates' short-wavelength envelope variant with none.
``--stage smooth-lengths`` compares hyperpriors on the ``smooth`` candidate's length scale with the single length.

Usage: ``PYTHONPATH=. python tools/fit_illuminant_settings.py [--lamps N]
[--stage gp|family|correction|scales|interval|envelope|smooth-lengths]``
"""

import argparse
import itertools
import math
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


def held_in(n, seed=1000, daylights=0):
    rng = np.random.default_rng(seed)
    measured = measured_candidates()
    names = sorted(measured)
    pick = rng.choice(len(names), min(n, len(names)), replace=False)
    lamps = [(names[i], measured[names[i]], True) for i in pick]
    lamps += [(f"smooth {i}", e, False) for i, e in enumerate(smooth_lamps(n // 2, seed))]
    lamps += [(f"led {i}", e, False) for i, e in enumerate(phosphor_leds(n // 2, seed + 1))]
    if daylights:
        from reflectfit.spectral.illuminant.daylight import daylight_spectrum

        lamps += [(f"daylight {T:.0f} K", daylight_spectrum(T), False)
                  for T in rng.uniform(4000.0, 10000.0, daylights)]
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
    ap.add_argument("--stage", choices=("gp", "family", "correction", "scales", "interval", "envelope",
                                        "smooth-lengths"), default="gp",
                    help="gp: the smooth candidate's and the correction's settings (default); family: the families' "
                    "prior log-weights (settings.FAMILY_LOG_PRIOR), the GP settings as shipped; correction: the "
                    "correction's amplitude and length scale on a grid, criterion and guard as the family stage's; "
                    "scales: the correction amplitude's hyperprior (settings.CORRECTION_SCALES); interval: the "
                    "calibration of the posterior draws (settings.INTERVAL_TEMPERATURE, INTERVAL_INFLATION(_MEASURED), "
                    "INTERVAL_BY_GROUP); envelope: the "
                    "short-wavelength envelope variant (settings.ENVELOPE_FAMILIES, ENVELOPE_EDGE_NM); "
                    "smooth-lengths: the smooth candidate's length-scale hyperprior (settings.SMOOTH_LENGTH_SCALES)")
    ap.add_argument("--daylights", type=int, default=0, help="also CIE daylights of random CCT (4000–10000 K) among "
                    "the held-in lamps")
    ap.add_argument("--guard", type=float, default=None, help="family stage: criterion the mean over lamp kinds, "
                    "refusing a change that raises any kind's mean or 90th percentile white ΔE00 by more than this "
                    "share (e.g. 0.05)")
    ap.add_argument("--new-family", action="append", default=[], help="family stage: a family that starts absent "
                    "(log-weight −inf), so that adding it must pass the criterion (and the guard)")
    ap.add_argument("--workers", type=int, default=1, help="correction stage: processes")
    args = ap.parse_args()
    cams = []
    for path in ("scenes/cameras/default_six_band.csv", "scenes/cameras/alt_six_band.csv"):
        cam = load_camera(path)
        cams.append((cam, sc.band_matrix(cam)))
    lamps = held_in(args.lamps, daylights=args.daylights)
    print(f"{len(lamps)} held-in lamps, cameras alternating\n")
    if args.stage == "interval":
        return interval_stage(lamps, cams, workers=args.workers)
    print("| stage | smooth amplitude | smooth length nm | correction amplitude | correction length nm "
          "| mean white ΔE00 (criterion) | Σ log evidence | median white ΔE00 | median smoothed angle ° |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")

    if args.stage == "family":
        return family_stage(lamps, cams, guard=args.guard, new_families=tuple(args.new_family))
    if args.stage == "scales":
        return scales_stage(lamps, cams, guard=args.guard, workers=args.workers)
    if args.stage == "envelope":
        return envelope_stage(lamps, cams, guard=args.guard, workers=args.workers)
    if args.stage == "correction":
        return correction_stage(lamps, cams, guard=args.guard, workers=args.workers)
    if args.stage == "smooth-lengths":
        return smooth_lengths_stage(lamps, cams, guard=args.guard, workers=args.workers)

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


def _all_fits(lamps, cams):
    """Every candidate's fit for every held-in lamp (the fits do not depend on the families' prior weights)."""
    from reflectfit.spectral.common import band_sigma
    from reflectfit.spectral.illuminant import ILLUMINANT_METHODS
    from reflectfit.spectral.illuminant._candidate import fit_candidate

    out = []
    allm = measured_candidates()
    for i, (name, e, is_measured) in enumerate(lamps):
        cam, A = cams[i % len(cams)]
        exclude = tuple(k for k, v in allm.items() if sc.spectral_angle_deg(v, e) < 3.0) if is_measured else None
        measured = measured_candidates(exclude, near_duplicate_deg=3.0) if is_measured else measured_candidates()
        s = A @ e
        sigma = band_sigma(s, None)
        cands = _candidate.candidate_variants([c for m in ILLUMINANT_METHODS.values()
                                                for c in m(A, s, sigma, measured=measured)])
        fits = [fit_candidate(c, A, s, sigma) for c in cands]
        out.append((e, [f.candidate.family for f in fits], np.array([f.log_evidence for f in fits]),
                    np.array([f.spectrum for f in fits])))
    return out


def _white_errors(fits, offsets):
    des = []
    for e, fam, logz, spectra in fits:
        z = logz + np.array([offsets.get(f, 0.0) for f in fam])
        w = np.exp(z - z.max())
        w /= w.sum()
        keep = w >= 1e-4
        E = (w[keep] @ spectra[keep]) / w[keep].sum()
        des.append(sc.white_point_delta_e00(E, e))
    return np.array(des)


def _kind(name, is_measured):
    return "measured" if is_measured else name.split()[0]


def family_stage(lamps, cams, guard=None, new_families=()):
    """Coordinate search over the families' prior log-weights (two passes over the families), criterion the mean
    white-point ΔE00 of the held-in lamps; a weight changes only if that lowers the criterion by ≥ 1 %.  The
    candidates are fitted once with the weights at 0 (their evidence does not otherwise depend on them).

    With ``guard`` (e.g. 0.05): the criterion is the mean over the lamp kinds (measured, smooth, led, daylight) of
    each kind's mean white ΔE00 — every kind a user meets counts equally, however many lamps it has — and a
    change is refused when it raises any kind's mean or 90th percentile by more than ``guard`` (relative) above
    its value with all weights at 0."""
    import pickle

    cache = os.environ.get("FAMILY_FITS_CACHE")
    if cache and os.path.exists(cache):
        with open(cache, "rb") as fh:
            fits = pickle.load(fh)
    else:
        fits = _all_fits(lamps, cams)
        if cache:
            with open(cache, "wb") as fh:
                pickle.dump(fits, fh)
    families = tuple(dict.fromkeys(f for _, fam, _, _ in fits for f in fam))   # as registered, in order
    offsets = {f: settings.FAMILY_LOG_PRIOR.get(f, 0.0) for f in families}
    for f in new_families:                  # a family not shipped yet starts absent: adding it is a change
        offsets[f] = -math.inf
    kinds = np.array([_kind(n, m) for n, _, m in lamps])
    groups = [("measured", [m for _, _, m in lamps]), ("synthetic", [not m for _, _, m in lamps])]
    groups += [(f"kind {k}", kinds == k) for k in sorted(set(kinds))]
    base = _white_errors(fits, offsets)
    if guard is not None:
        limits = {k: ((1 + guard) * base[kinds == k].mean(), (1 + guard) * np.percentile(base[kinds == k], 90))
                  for k in set(kinds)}

        def score(d):
            if any(d[kinds == k].mean() > lim[0] or np.percentile(d[kinds == k], 90) > lim[1]
                   for k, lim in limits.items()):
                return math.inf
            return float(np.mean([d[kinds == k].mean() for k in limits]))
    else:
        def score(d):
            return float(d.mean())
    print(f"\ncriterion: {'mean over kinds, guard ' + str(guard) if guard is not None else 'mean'}; "
          f"at 0: {score(base):.3f}")
    print("\n| pass | family | log-weight | mean white ΔE00 (criterion) | median | 90th |")
    print("|---|---|---:|---:|---:|---:|")
    print(f"| — | all | 0 | {base.mean():.3f} | {np.median(base):.3f} | {np.percentile(base, 90):.3f} |", flush=True)
    for p in (1, 2):
        for fam in families:
            current = _white_errors(fits, offsets)
            best = (offsets[fam], score(current), current)
            for v in (-math.inf, -8.0, -6.0, -4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0):
                d = _white_errors(fits, dict(offsets, **{fam: v}))
                if score(d) < best[1] - 1e-9:
                    best = (v, score(d), d)
            if best[1] > 0.99 * score(current):         # a tie: keep the current weight
                best = (offsets[fam], score(current), current)
            offsets[fam] = best[0]
            print(f"| {p} | {fam} | {best[0]:g} | {best[1]:.3f} | {np.median(best[2]):.3f} "
                  f"| {np.percentile(best[2], 90):.3f} |", flush=True)
    final = _white_errors(fits, offsets)
    for label, sel in groups:
        sel = np.array(sel)
        print(f"\n{label} held-in lamps: mean white ΔE00 {base[sel].mean():.3f} → {final[sel].mean():.3f}, 90th "
              f"{np.percentile(base[sel], 90):.3f} → {np.percentile(final[sel], 90):.3f}")
    print(f"\nchosen: FAMILY_LOG_PRIOR = {dict((k, v) for k, v in offsets.items() if v)}")


def _one_lamp(task):
    """White ΔE00, smoothed and plain angle of one held-in lamp's estimate under the given correction setting."""
    (name, e, is_measured), cam, ca, cl, *scaled = task
    settings.CORRECTION_AMPLITUDE, settings.CORRECTION_LENGTH_NM = ca, cl
    if scaled:
        settings.CORRECTION_SCALES, settings.CORRECTION_SCALED_FAMILIES = scaled
    _candidate.gp_basis.cache_clear()
    return _errors((name, e, is_measured), cam)


def _errors(lamp, cam):
    """White ΔE00, smoothed and plain angle of one held-in lamp's estimate under the current settings."""
    name, e, is_measured = lamp
    A = sc.band_matrix(cam)
    if is_measured:     # itself and every candidate within 3° left out, as the benchmark does
        exclude = tuple(k for k, v in measured_candidates().items() if sc.spectral_angle_deg(v, e) < 3.0)
        est = estimate_illuminant(A @ e, cam, exclude=exclude, near_duplicate_deg=3.0, n_samples=0)
    else:               # a synthetic lamp: the default hold-out (the test spectra)
        est = estimate_illuminant(A @ e, cam, n_samples=0)
    est = est.spectrum.values
    return (sc.white_point_delta_e00(est, e), sc.smoothed_angle_deg(est, e), sc.spectral_angle_deg(est, e))


def _smooth_lengths_lamp(task):
    """White ΔE00, smoothed and plain angle, and the minimum-curvature baseline's white ΔE00, of one held-in lamp's
    estimate with the smooth candidate's length-scale hyperprior ``scales``."""
    from reflectfit.spectral.illuminant.smooth import minimum_curvature

    lamp, cam, scales = task
    settings.SMOOTH_LENGTH_SCALES = scales
    base = minimum_curvature(sc.band_matrix(cam), sc.band_matrix(cam) @ lamp[1])
    return _errors(lamp, cam) + (sc.white_point_delta_e00(base, lamp[1]),)


#: ``--stage smooth-lengths``'s options (settings.SMOOTH_LENGTH_SCALES); the first, one length, is the start.
SMOOTH_LENGTH_OPTIONS = ((1.0,), (0.5, 1.0), (1 / 3, 1.0), (0.5, 1.0, 2.0), (1 / 3, 0.5, 1.0))


def smooth_lengths_stage(lamps, cams, guard=None, workers=1):
    """The ``smooth`` candidate's length-scale hyperprior against one length (the start), criterion and guard as
    the scales stage's; also the count of lamps whose white point is worse than the minimum-curvature baseline's
    by more than 0.3 ΔE00 (issue 7's "never" target), per kind."""
    kinds = np.array([_kind(n, m) for n, _, m in lamps])
    pmap = _pool_map(workers)
    print("\n| length factors | lengths nm | criterion | " + " | ".join(f"{k} mean / 90th" for k in sorted(set(kinds)))
          + " | worse than baseline by > 0.3 (" + ", ".join(sorted(set(kinds))) + ") | median angle ° (smooth kinds) |")
    print("|---|---|---:|" + "---|" * len(set(kinds)) + "---|---:|")
    results = {}
    for scales in SMOOTH_LENGTH_OPTIONS:
        rows = np.array(pmap(_smooth_lengths_lamp, [(lamp, cams[i % len(cams)][0], scales)
                                                    for i, lamp in enumerate(lamps)]))
        crit, per = _kind_table(rows, kinds)
        results[scales] = (crit, per)
        worse = rows[:, 0] - rows[:, 3] > 0.3
        smooth = np.isin(kinds, ("smooth", "daylight"))
        print(f"| {', '.join(f'{x:.3g}' for x in scales)} | "
              f"{', '.join(f'{settings.SMOOTH_LENGTH_NM * x:.0f}' for x in scales)} | {crit:.3f} | "
              + " | ".join(f"{a:.3f} / {b:.3f}" for a, b in per.values())
              + " | " + ", ".join(str(int(worse[kinds == k].sum())) for k in sorted(set(kinds)))
              + f" | {np.median(rows[smooth, 2]):.2f} |", flush=True)
    settings.SMOOTH_LENGTH_SCALES = SMOOTH_LENGTH_OPTIONS[0]
    best, crit0 = _choose(results, SMOOTH_LENGTH_OPTIONS[0], guard), results[SMOOTH_LENGTH_OPTIONS[0]][0]
    print(f"\nchosen: SMOOTH_LENGTH_SCALES = {best} (criterion {results[best][0]:.3f}; one length {crit0:.3f})")


def _kind_table(rows, kinds):
    d = rows[:, 0]
    per = {k: (d[kinds == k].mean(), np.percentile(d[kinds == k], 90)) for k in sorted(set(kinds))}
    return float(np.mean([v[0] for v in per.values()])), per


def _passes(per, per0, guard):
    return guard is None or all(per[k][0] <= (1 + guard) * per0[k][0] and per[k][1] <= (1 + guard) * per0[k][1]
                                for k in per0)


def _choose(results, start, guard):
    """The option with the lowest criterion among those that pass the guard against ``start``; ``start`` itself
    unless that lowers the criterion by ≥ 1 %.  ``results``: option -> (criterion, per-kind (mean, 90th))."""
    crit0, per0 = results[start]
    ok = {o: r for o, r in results.items() if _passes(r[1], per0, guard)}
    best = min(ok, key=lambda o: ok[o][0])
    return start if ok[best][0] > 0.99 * crit0 else best


def _pool_map(workers):
    if workers > 1:
        from multiprocessing import Pool

        pool = Pool(workers)
        return lambda f, t: pool.map(f, t, chunksize=2)
    return lambda f, t: [f(x) for x in t]


def scales_stage(lamps, cams, guard=None, workers=1):
    """The correction amplitude's hyperprior (``settings.CORRECTION_SCALES`` over
    ``settings.CORRECTION_SCALED_FAMILIES``) against a single amplitude (``(1.0,)``, the start), criterion and
    guard as the family stage's; an option replaces the start only if it lowers the criterion by ≥ 1 %."""
    kinds = np.array([_kind(n, m) for n, _, m in lamps])
    options = [((1.0,), ())]
    options += [(sc_, fam) for fam in (("planck", "daylight", "led"), ("planck", "daylight"),
                                       ("planck", "daylight", "library"), ("planck", "daylight", "library", "mixture"))
                for sc_ in ((0.25, 1.0), (0.5, 1.0), (0.25, 0.5, 1.0))]
    pmap = _pool_map(workers)
    ca, cl = settings.CORRECTION_AMPLITUDE, settings.CORRECTION_LENGTH_NM
    print("\n| scales | families | criterion | " + " | ".join(f"{k} mean / 90th" for k in sorted(set(kinds)))
          + " | median angle ° (smooth kinds) |")
    print("|---|---|---:|" + "---|" * len(set(kinds)) + "---:|")
    results = {}
    for scales, fams in options:
        rows = np.array(pmap(_one_lamp, [(lamp, cams[i % len(cams)][0], ca, cl, scales, fams)
                                         for i, lamp in enumerate(lamps)]))
        crit, per = _kind_table(rows, kinds)
        results[(scales, fams)] = (crit, per)
        smooth = np.isin(kinds, ("smooth", "daylight"))
        print(f"| {', '.join(f'{x:g}' for x in scales)} | {', '.join(fams) or '—'} | {crit:.3f} | "
              + " | ".join(f"{a:.3f} / {b:.3f}" for a, b in per.values())
              + f" | {np.median(rows[smooth, 2]):.2f} |", flush=True)
    best, crit0 = _choose(results, options[0], guard), results[options[0]][0]
    print(f"\nchosen: CORRECTION_SCALES = {best[0]}, CORRECTION_SCALED_FAMILIES = {best[1]} "
          f"(criterion {results[best][0]:.3f}; single amplitude {crit0:.3f})")


#: ``--stage envelope``'s options: (families given an envelope variant, the edge's prior (mean, sd, lower, upper;
#: nm)); the first, no envelope, is the start.
ENVELOPE_OPTIONS = (((), None), (("planck",), (395.0, 20.0, 340.0, 460.0)),
                    (("planck",), (380.0, 30.0, 330.0, 460.0)), (("planck",), (410.0, 15.0, 360.0, 460.0)),
                    (("planck", "daylight"), (395.0, 20.0, 340.0, 460.0)))


def _envelope_lamp(task):
    lamp, cam, (fams, edge) = task
    settings.ENVELOPE_FAMILIES = fams
    if edge is not None:
        settings.ENVELOPE_EDGE_NM = edge
    return _errors(lamp, cam)


def envelope_stage(lamps, cams, guard=None, workers=1):
    """The envelope variant (``settings.ENVELOPE_FAMILIES``, ``settings.ENVELOPE_EDGE_NM``; the width's prior as
    shipped) against none, criterion and guard as the scales stage's; an option replaces the start only if it
    lowers the criterion by ≥ 1 %.  The median angles are shown beside it (not part of the criterion)."""
    kinds = np.array([_kind(n, m) for n, _, m in lamps])
    pmap = _pool_map(workers)
    print("\n| families | edge prior nm (mean, sd) | criterion | "
          + " | ".join(f"{k} mean / 90th" for k in sorted(set(kinds)))
          + " | median / 90th angle ° per kind |")
    print("|---|---|---:|" + "---|" * len(set(kinds)) + "---|")
    results = {}
    for fams, edge in ENVELOPE_OPTIONS:
        rows = np.array(pmap(_envelope_lamp, [(lamp, cams[i % len(cams)][0], (fams, edge))
                                              for i, lamp in enumerate(lamps)]))
        crit, per = _kind_table(rows, kinds)
        results[(fams, edge)] = (crit, per)
        angles = "; ".join(f"{k} {np.median(rows[kinds == k, 2]):.2f} / {np.percentile(rows[kinds == k, 2], 90):.2f}"
                           for k in sorted(set(kinds)))
        print(f"| {', '.join(fams) or '—'} | {'—' if edge is None else f'{edge[0]:g}, {edge[1]:g}'} | {crit:.3f} | "
              + " | ".join(f"{a:.3f} / {b:.3f}" for a, b in per.values()) + f" | {angles} |", flush=True)
    best, crit0 = _choose(results, ENVELOPE_OPTIONS[0], guard), results[ENVELOPE_OPTIONS[0]][0]
    print(f"\nchosen: ENVELOPE_FAMILIES = {best[0]}, ENVELOPE_EDGE_NM = {best[1]} "
          f"(criterion {results[best][0]:.3f}; no envelope {crit0:.3f})")


def correction_stage(lamps, cams, guard=None, workers=1):
    """Grid search over the correction's amplitude and length scale (the families' weights as shipped).

    Criterion: the mean over lamp kinds of each kind's mean white-point ΔE00; with ``guard``, a setting that raises
    any kind's mean or 90th percentile by more than ``guard`` (relative) above the shipped setting's is refused,
    and a setting replaces the shipped one only if it lowers the criterion by ≥ 1 %."""
    kinds = np.array([_kind(n, m) for n, _, m in lamps])
    grid = [(settings.CORRECTION_AMPLITUDE, settings.CORRECTION_LENGTH_NM)]
    grid += [p for p in itertools.product((0.2, 0.4, 0.8), (60.0, 100.0, 150.0, 250.0)) if p != grid[0]]
    pmap = _pool_map(workers)
    print("\n| correction amplitude | correction length nm | criterion | "
          + " | ".join(f"{k} mean / 90th" for k in sorted(set(kinds))) + " | median angle ° (smooth kinds) |")
    print("|---:|---:|---:|" + "---|" * len(set(kinds)) + "---:|")
    results = {}
    for ca, cl in grid:
        rows = np.array(pmap(_one_lamp, [(lamp, cams[i % len(cams)][0], ca, cl) for i, lamp in enumerate(lamps)]))
        crit, per = _kind_table(rows, kinds)
        results[(ca, cl)] = (crit, per)
        smooth = np.isin(kinds, ("smooth", "daylight"))
        print(f"| {ca} | {cl:g} | {crit:.3f} | " + " | ".join(f"{a:.3f} / {b:.3f}" for a, b in per.values())
              + f" | {np.median(rows[smooth, 2]):.2f} |", flush=True)
    best, crit0 = _choose(results, grid[0], guard), results[grid[0]][0]
    print(f"\nchosen: CORRECTION_AMPLITUDE = {best[0]}, CORRECTION_LENGTH_NM = {best[1]:g} "
          f"(criterion {results[best][0]:.3f}; shipped {crit0:.3f})")



#: ``--stage interval``'s grid: (INTERVAL_TEMPERATURE, INTERVAL_INFLATION, INTERVAL_INFLATION_MEASURED); (1, 1, 1) is
#: the plain posterior.
INTERVAL_GRID = tuple(itertools.product((1.0, 0.5, 0.3, 0.2, 0.1, 0.05), (1.0, 1.25, 1.5, 2.0),
                                         (1.0, 1.25, 1.5, 2.0, 3.0, 4.0)))
INTERVAL_NOISES = (0.0, 0.02)


def _interval_lamp(task):
    """Coverage and median relative half-width of one held-in lamp's 68 % interval under every grid option.

    The candidates are fitted once; each option only redraws (the estimate does not depend on it)."""
    from reflectfit.spectral.illuminant import N_SAMPLES, _fit_candidates, _summarise
    from reflectfit.spectral.illuminant.library import HELD_OUT_TEST_SPECTRA, NEAR_DUPLICATE_DEG

    (name, e, is_measured), cam, noise, seed = task
    A = sc.band_matrix(cam)
    s = A @ e
    if noise > 0:
        s = s * (1.0 + noise * np.random.default_rng(seed).standard_normal(s.size))
    s = np.maximum(s, 1e-12)
    if is_measured:     # itself and every candidate within 3° left out, as the benchmark does
        exclude = tuple(k for k, v in measured_candidates().items() if sc.spectral_angle_deg(v, e) < 3.0)
        near = 3.0
    else:
        exclude, near = HELD_OUT_TEST_SPECTRA, NEAR_DUPLICATE_DEG
    from reflectfit.spectral.illuminant import ILLUMINANT_METHODS

    fits, A, s, sigma = _fit_candidates(s, cam, noise if noise > 0 else None, exclude, tuple(ILLUMINANT_METHODS), near)
    out = []
    for option in INTERVAL_GRID:
        est = _summarise(fits, A, s, sigma, N_SAMPLES, 0, option)
        v = est.spectrum.values
        p = A @ e
        truth = e * float(p @ s) / float(p @ p)
        lo, hi = est.interval()
        half = 0.5 * (hi - lo)
        vis = sc.VISIBLE
        out.append((float(np.mean(np.abs(truth - v)[vis] <= 2.0 * half[vis] + 1e-12)),
                    float(np.median(half[vis] / np.maximum(np.abs(v[vis]), 1e-12)))))
    return fits[0].candidate.family, out


def interval_stage(lamps, cams, workers=1):
    """The calibration of the posterior draws (``settings.INTERVAL_TEMPERATURE``, ``INTERVAL_INFLATION``,
    ``INTERVAL_INFLATION_MEASURED``: the last for the measured and mixture candidates).

    Every held-in lamp noise-free and with 2 % noise per band (seed 1000 + index). Criterion, as for the
    reflectance draws (``tools/fit_reflectance_settings.py --stage interval``): among the options with ≥ 80 % of
    each lamp kind's lamps at coverage ≥ 0.8 (the truth within two half-widths of the 68 % interval at ≥ 80 % of
    400–700 nm) at both noise levels, the one with the smallest median relative half-width over all cases (the
    pooled calibration); then the calibration conditional on the best candidate's family
    (``settings.INTERVAL_BY_GROUP``, :func:`_interval_by_group`).  Run with ``--daylights 20`` so that the
    Planckian/daylight group holds lamps its families describe exactly."""
    kinds = np.array([_kind(n, m) for n, _, m in lamps])
    tasks = [(lamp, cams[i % len(cams)][0], noise, 1000 + i) for noise in INTERVAL_NOISES
             for i, lamp in enumerate(lamps)]
    out = _pool_map(workers)(_interval_lamp, tasks)
    best_family = np.array([f for f, _ in out])
    res = np.array([r for _, r in out])                               # (cases, options, 2)
    case_kind = np.concatenate([kinds] * len(INTERVAL_NOISES))
    case_noise = np.repeat(INTERVAL_NOISES, len(lamps))
    cols = [(k, nz) for nz in INTERVAL_NOISES for k in sorted(set(kinds))]
    print("\nShare of lamps with coverage ≥ 0.8 per kind and noise (median relative half-width); last column: "
          "median relative half-width over all cases.\n")
    print("| temperature | inflation | inflation (measured) | " + " | ".join(f"{k} {nz:.0%}" for k, nz in cols) + " | all: width |")
    print("|---:|---:|---:|" + "---|" * len(cols) + "---:|")
    ok = []
    for j, (tau, g, gm) in enumerate(INTERVAL_GRID):
        cells = []
        for k, nz in cols:
            sel = (case_kind == k) & (case_noise == nz)
            cells.append(f"{np.mean(res[sel, j, 0] >= 0.8):.0%} ({np.median(res[sel, j, 1]):.3f})")
        width = float(np.median(res[:, j, 1]))
        if _covered(res[:, j, 0], [case_kind == k for k in set(case_kind)], case_noise):
            ok.append((width, tau, g, gm))
        print(f"| {tau:g} | {g:g} | {gm:g} | " + " | ".join(cells) + f" | {width:.3f} |", flush=True)
    if not ok:
        print("\nno option meets the criterion; INTERVAL_TEMPERATURE, INTERVAL_INFLATION(_MEASURED) stay (1, 1, 1)")
        return
    width, tau, g, gm = min(ok)
    print(f"\nchosen: INTERVAL_TEMPERATURE = {tau:g}, INTERVAL_INFLATION = {g:g}, INTERVAL_INFLATION_MEASURED = {gm:g} "
          f"(median relative half-width "
          f"{width:.3f}; plain posterior {float(np.median(res[:, 0, 1])):.3f})")
    _interval_by_group(res, best_family, case_kind, case_noise, INTERVAL_GRID.index((tau, g, gm)))


def _covered(coverage, sets, case_noise):
    """The interval stage's rule: in every set of cases (a boolean mask) and at every noise level, ≥ 80 % of the
    cases have coverage ≥ 0.8."""
    return all(np.mean(coverage[sel & (case_noise == nz)] >= 0.8) >= 0.8 for sel in sets for nz in INTERVAL_NOISES)


#: A group of ``settings.INTERVAL_GROUPS`` gets a calibration of its own only with at least this many held-in cases
#: at each noise level (fewer: the pooled one).
INTERVAL_GROUP_MIN_CASES = 20


def _interval_by_group(res, best_family, case_kind, case_noise, pooled):
    """The draws' calibration conditional on the best candidate's family (``settings.INTERVAL_BY_GROUP``).

    Every group starts at the pooled option; then, group by group (largest first, two passes), the option with the
    smallest median relative half-width over the group's cases among those that keep ≥ 80 % of the cases covered
    (coverage ≥ 0.8) in that group *and* in every lamp kind, at both noise levels (the pooled criterion, now also
    conditional on what the estimator can see)."""
    groups = settings.INTERVAL_GROUPS
    case_group = np.array([next((i for i, gr in enumerate(groups) if f in gr), -1) for f in best_family])
    print("\nCases by the best candidate's family (noise-free / 2 %): "
          + ", ".join(f"{'+'.join(gr)} {np.sum((case_group == i) & (case_noise == 0))} / "
                      f"{np.sum((case_group == i) & (case_noise > 0))}" for i, gr in enumerate(groups)))
    own = [i for i in range(len(groups))
           if all(np.sum((case_group == i) & (case_noise == nz)) >= INTERVAL_GROUP_MIN_CASES for nz in INTERVAL_NOISES)]
    choice = {i: pooled for i in range(len(groups))}
    rows = np.arange(res.shape[0])

    def per_case(ch):
        j = np.array([ch.get(c, pooled) for c in case_group])
        return res[rows, j, 0], res[rows, j, 1]

    def passes(ch):
        return _covered(per_case(ch)[0], [case_kind == k for k in set(case_kind)] + [case_group == i for i in own],
                        case_noise)

    order = sorted(own, key=lambda i: -np.sum(case_group == i))
    for _ in range(2):
        for i in order:
            trials = [(float(np.median(per_case({**choice, i: j})[1][case_group == i])), j)
                      for j in range(len(INTERVAL_GRID)) if passes({**choice, i: j})]
            if trials:
                choice[i] = min(trials)[1]
    print("\n| best candidate's family | cases | temperature | inflation | inflation (measured) | "
          + " | ".join(f"covered {nz:.0%}" for nz in INTERVAL_NOISES) + " | width |")
    print("|---|---:|---:|---:|---:|" + "---:|" * len(INTERVAL_NOISES) + "---:|")
    cov, wid = per_case(choice)
    for i, gr in enumerate(groups):
        sel = case_group == i
        if not sel.any():
            continue
        tau, g, gm = INTERVAL_GRID[choice[i] if i in own else pooled]
        cells = [f"{np.mean(cov[sel & (case_noise == nz)] >= 0.8):.0%}" for nz in INTERVAL_NOISES]
        print(f"| {'+'.join(gr)}{'' if i in own else ' (pooled: too few cases)'} | {sel.sum()} | {tau:g} | {g:g} | "
              f"{gm:g} | " + " | ".join(cells) + f" | {np.median(wid[sel]):.3f} |")
    print("\n| lamp kind | " + " | ".join(f"covered {nz:.0%}" for nz in INTERVAL_NOISES) + " | width |")
    print("|---|" + "---:|" * len(INTERVAL_NOISES) + "---:|")
    for k in sorted(set(case_kind)):
        sel = case_kind == k
        print(f"| {k} | " + " | ".join(f"{np.mean(cov[sel & (case_noise == nz)] >= 0.8):.0%}" for nz in INTERVAL_NOISES)
              + f" | {np.median(wid[sel]):.3f} |")
    by_group = {groups[i]: INTERVAL_GRID[choice[i]] for i in own if choice[i] != pooled}
    print(f"\nchosen: INTERVAL_BY_GROUP = {by_group} (median relative half-width over all cases "
          f"{float(np.median(wid)):.3f}; pooled {float(np.median(res[:, pooled, 1])):.3f})")


if __name__ == "__main__":
    main()
