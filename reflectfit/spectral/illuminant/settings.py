"""Settings of the illuminant candidates (hyperparameters), in one place, with where each value comes from.

Every value here was chosen on *held-in* data only — the measured lamps that remain candidates by default
(:func:`reflectfit.spectral.illuminant.library.measured_candidates`, i.e. without the project's test spectra
:data:`~reflectfit.spectral.illuminant.library.HELD_OUT_TEST_SPECTRA` and their near-duplicates) and synthetic
lamps drawn with a training seed different from the benchmark's — by ``tools/fit_illuminant_settings.py``
(evidence maximisation: the summed log marginal likelihood of those lamps' band values on both shipped
cameras, over a grid).  Its output is recorded in ``benchmarks/RESULTS_generalisation.md``.
"""

__all__ = ["SMOOTH_AMPLITUDE", "SMOOTH_LENGTH_NM", "SMOOTH_LENGTH_SCALES", "CORRECTION_AMPLITUDE",
           "CORRECTION_LENGTH_NM", "CORRECTION_SCALES", "CORRECTION_SCALED_FAMILIES", "LIBRARY_TOP", "MIXTURE_TOP",
           "PHOSPHOR_EDGE_NM", "PHOSPHOR_COMPONENTS", "FAMILY_LOG_PRIOR", "INTERVAL_TEMPERATURE",
           "INTERVAL_INFLATION", "INTERVAL_INFLATION_MEASURED", "INTERVAL_GROUPS", "INTERVAL_BY_GROUP",
           "interval_calibration", "ENVELOPE_FAMILIES", "ENVELOPE_EDGE_NM", "ENVELOPE_WIDTH_NM", "ENVELOPE_PRIOR"]

#: Gaussian-process prior of the ``smooth`` candidate on ln E(λ): amplitude (natural-log units) and
#: squared-exponential length scale (nm).
SMOOTH_AMPLITUDE = 1.0
SMOOTH_LENGTH_NM = 120.0
#: A hyperprior on the ``smooth`` candidate's length scale, marginalised by summation as the correction's amplitude
#: is (:data:`CORRECTION_SCALES`): one candidate per factor f, length ``SMOOTH_LENGTH_NM`` × f, prior weight 1 / n.
#: (1,) is the single length, and stays: ``tools/fit_illuminant_settings.py --stage smooth-lengths --lamps 140
#: --daylights 20 --guard 0.05`` (lengths 60+120, 40+120, 60+120+240, 40+60+120 nm) refused every option — the
#: measured lamps' mean white ΔE00 falls (1.804 → 1.646–1.694) but the LEDs' rises (1.027 → 1.067–1.302) or the
#: synthetic smooth lamps' (0.063 → 0.068–0.077), past the guard; no option changes the count of held-in lamps worse
#: than the minimum-curvature baseline by more than 0.3 (22 → 21–22) (benchmarks/RESULTS_generalisation.md).
SMOOTH_LENGTH_SCALES = (1.0,)

#: Gaussian-process prior of the multiplicative correction exp(f) that every parametric or measured
#: candidate carries (f in natural-log units; length scale in nm).  ``--stage correction --guard 0.05`` (amplitude
#: 0.2/0.4/0.8 × length 60/100/150/250 nm on 140 held-in lamps) keeps 0.4 / 60: every longer length makes the
#: daylights and smooth lamps better (daylight mean white ΔE00 0.174 → 0.002–0.10) but the measured lamps' 90th
#: percentile worse by more than the guard (4.39 → 4.7–6.5), also when only the Planckian and daylight
#: candidates get the longer length (benchmarks/RESULTS_generalisation.md).
CORRECTION_AMPLITUDE = 0.4
CORRECTION_LENGTH_NM = 60.0

#: A hyperprior on the correction's amplitude, marginalised by summation: every candidate of the families in
#: ``CORRECTION_SCALED_FAMILIES`` is fitted once per factor in ``CORRECTION_SCALES`` (its correction's amplitude
#: ``CORRECTION_AMPLITUDE`` times that factor), each variant with prior weight 1 / (number of factors), so that a
#: lamp its family (or a measured spectrum) describes exactly is not charged for the broad correction a filtered or
#: aged one needs.  Chosen by the guarded held-in search (``tools/fit_illuminant_settings.py --stage scales
#: --lamps 140 --daylights 20 --guard 0.05``; scales (0.25, 1), (0.5, 1), (0.25, 0.5, 1) × families
#: planck+daylight, +led, +library, +library+mixture): (0.25, 0.5, 1) for planck, daylight, library and mixture,
#: criterion 0.825 (one amplitude) → 0.726, against 0.775 for the earlier (0.25, 1) on planck and daylight only
#: (measured mean white ΔE00 1.940 → 1.804, 90th 5.659 → 5.264; LED 1.091 → 1.027, 90th 2.331 → 2.221; smooth
#: 0.065 → 0.063; daylight 0.004 → 0.010).  The earlier search (60 lamps + 20 daylights, library not among the
#: options) had chosen (0.25, 1) for planck and daylight; with led as well the LEDs' 90th rose, refused
#: (benchmarks/RESULTS_generalisation.md).
CORRECTION_SCALES = (0.25, 0.5, 1.0)
CORRECTION_SCALED_FAMILIES = ("planck", "daylight", "library", "mixture")

#: Measured spectra given a full (Laplace) fit: the best ``LIBRARY_TOP`` by their scale-only χ²; pairwise
#: mixtures are formed among the best ``MIXTURE_TOP`` of the same lamp technology.  The others' evidence is
#: negligible by construction (their χ² is far larger), so this only saves time.
LIBRARY_TOP = 6
MIXTURE_TOP = 5

#: Phosphor-LED model: Gaussian edge (σ, nm) given to a measured pc-LED's phosphor band where its blue line hides
#: it, and the number of principal components of the phosphor band (a held-in leave-one-lamp-out
#: cross-validation over the measured pc-LEDs preferred 40 nm and 4 components; see RESULTS_spectral_priors.md).
PHOSPHOR_EDGE_NM = 40.0
PHOSPHOR_COMPONENTS = 4

#: Prior log-weights of the candidate families (natural log, added to every candidate of the family; a family not
#: listed has 0): the complexity weights between families.  ``tools/fit_illuminant_settings.py --stage family``
#: (coordinate search over −4…8 per family on 120 held-in lamps, two passes, an option kept only if it lowers their
#: mean white-point ΔE00 by ≥ 1 %) chose daylight −1, library −4, mixture +8: held-in mean 0.998 → 0.833 (measured
#: held-in lamps' 90th percentile 4.39 → 3.27; synthetic 1.50 → 1.66).  On the project's daylight test spectra,
#: which no held-in lamp resembles, it is much worse (default camera: D65 0.52° → 2.32°, white ΔE00 0.20 → 0.69;
#: D75 0.64° → 7.66°, 0.21 → 1.67), though FL7 improves (3.71 → 1.20).  A first pass with the grid capped at +4
#: chose library +4 (D65 6.21°).  So it is **not** applied: all weights are 0.  The held-in criterion does not see
#: the commonest lamp's loss.  With 20 CIE daylights (4000–10000 K) added to the held-in lamps (``--daylights 20``)
#: it chose daylight +1, planck −2, library −4, mixture +8 (held-in mean 0.880 → 0.765): D65 unchanged (0.52°),
#: D50 0.61° → 0.18°, but D75 0.64° → 2.12°, HP4 white 0.47 → 1.85, LED-B5 1.59° → 2.53°; not applied either
#: (numbers in benchmarks/RESULTS_generalisation.md).  With a guard (``--guard 0.05``: criterion the mean over the
#: lamp kinds measured / smooth / LED / daylight, a change refused if any kind's mean or 90th percentile white ΔE00
#: rises by more than 5 %) no weight of any family passes on 140 held-in lamps, so the weights stay at 0.
FAMILY_LOG_PRIOR = {}

#: Calibration of the posterior draws of E (not of the estimate, nor of the reported posterior): the draws take
#: the candidates in proportion to ``evidence ** INTERVAL_TEMPERATURE`` (a tempered, "safe Bayes" model posterior:
#: under misspecification — a lamp in no family or library — the exact posterior concentrates on one candidate
#: that is wrong with confidence), and each candidate's Laplace covariance is multiplied by
#: ``INTERVAL_INFLATION²``, the measured and mixture candidates' by ``INTERVAL_INFLATION_MEASURED²`` (a lamp held
#: out of the library is explained by a neighbour, confidently).  Chosen by ``tools/fit_illuminant_settings.py
#: --stage interval``: on the held-in lamps (measured LOO, synthetic smooth, synthetic LEDs; noise-free and 2 %),
#: the option with the smallest median relative half-width among those with ≥ 80 % of each kind's lamps at
#: coverage ≥ 0.8 (benchmarks/RESULTS_generalisation.md, "Settings: illuminant interval calibration").  (1, 1, 1)
#: is the uncalibrated Laplace posterior.  Rerun after the measured candidates got the correction's hyperprior
#: (which made their posteriors narrower: no option of the earlier grid, τ ≥ 0.2 and one inflation ≤ 2, passed
#: any more): on 140 held-in measured lamps (each with every candidate within 3° left out), 70 smooth lamps and 70
#: LEDs, the two shipped cameras alternating, the measured lamps covered went 49 % → 80 % noise-free and 64 % →
#: 91 % at 2 % noise (smooth 96 → 100 %, LEDs 94 → 96 %), the median relative half-width 0.052 → 0.138 (LEDs
#: 0.188, measured 0.123, smooth 0.066).  Before that change the stage had chosen τ 0.2 and one inflation 1.25.
#: Rerun with 20 CIE daylights among the held-in lamps and the grid extended to τ 1 and a measured inflation of
#: 1 (144 options): the same option (median relative half-width 0.133).  It is now the calibration of the groups that
#: :data:`INTERVAL_BY_GROUP` leaves out.
INTERVAL_TEMPERATURE = 0.05
INTERVAL_INFLATION = 1.0
INTERVAL_INFLATION_MEASURED = 4.0

#: The draws' calibration conditional on the family of the best candidate (the MAP, which is known at estimation
#: time): a "Mondrian" calibration, one (temperature, inflation, measured inflation) per group of
#: :data:`INTERVAL_GROUPS`, and the pooled triple above for a group not in :data:`INTERVAL_BY_GROUP`.  A single
#: pooled calibration is set by the cases hardest to cover — measured lamps held out of the library, explained
#: confidently by a neighbour — and widens every other case's draws with them: a CIE daylight recovered by the
#: daylight family to 0.07° got draws spread over every candidate, and the predicted colour spread that report.md
#: states from them was about twice the actual error (100 % of the benchmark's surfaces within its 90th
#: percentile).  Chosen by ``tools/fit_illuminant_settings.py --stage interval --lamps 140 --daylights 20``: the
#: held-in lamps above and 20 CIE daylights; each group with ≥ 20 cases at each noise level (planck+daylight 91 / 93
#: noise-free / 2 %, led 142 / 132, library+mixture 53 / 61; smooth 14 / 14 keeps the pooled one) takes the
#: option of the grid with its own smallest median relative half-width that keeps ≥ 80 % of its cases *and* of
#: every lamp kind's covered at both noise levels.  A Planckian or daylight best: τ 0.5, g 1.25 (width 0.035, its
#: cases 95 % / 98 % covered); an LED best: τ 0.1, measured g 1.5 (0.164; 82 % / 85 %); a measured or mixture best
#: keeps the pooled option, which the measured kind needs (80 % / 84 % covered with the groups' options).  Median
#: relative half-width over all cases 0.133 → 0.103.  The numbers are in benchmarks/RESULTS_generalisation.md,
#: "Settings: illuminant interval calibration by the best candidate's family".
INTERVAL_GROUPS = (("planck", "daylight"), ("led",), ("library", "mixture"), ("smooth",))
INTERVAL_BY_GROUP = {("planck", "daylight"): (0.5, 1.25, 4.0), ("led",): (0.1, 1.0, 1.5)}


def interval_calibration(family=None):
    """(temperature, inflation, measured inflation) of the draws when the best candidate is of ``family``; the
    pooled calibration for ``None`` or a family in no group of :data:`INTERVAL_BY_GROUP`."""
    for group in INTERVAL_GROUPS:
        if family in group and group in INTERVAL_BY_GROUP:
            return INTERVAL_BY_GROUP[group]
    return (INTERVAL_TEMPERATURE, INTERVAL_INFLATION, INTERVAL_INFLATION_MEASURED)


#: An envelope's short-wavelength cut-off (:func:`._candidate.envelope_variants`): the families whose candidates
#: are fitted with and without a logistic edge, the edge's prior (mean, sd, lower, upper bound; nm), the width's
#: (median w₀ nm, sd of ln w, lower, upper bound; nm), and the prior probability of the variant with the edge.
#: Many measured incandescent and halogen lamps fall to 0.2–0.6 of their best Planckian below 400–410 nm (UV-stop
#: quartz, glass, the instrument), which the 60 nm correction cannot follow.  **Not applied**: ``--stage envelope
#: --lamps 140 --guard 0.05`` (with the correction hyperprior of then, (0.25, 1) on planck and daylight) refused
#: every option — none: criterion 1.032, smooth synthetic mean / 90th white ΔE00 0.065 / 0.135; planck with the
#: edge prior N(395, 20) nm: 1.041, 0.095 / 0.219; N(380, 30): 1.037, 0.083 / 0.189; N(410, 15): 1.040, 0.089 /
#: 0.199; planck and daylight: 1.048, 0.111 / 0.289 — the synthetic smooth lamps (Planckians behind broad filters)
#: take the edge for a filter's blue slope; the held-in measured lamps include one smooth lamp.  A prior
#: probability of 0.2 / 0.1 / 0.05 instead of 0.5 (a probe, not in the stage) still raises their 90th to 0.164 /
#: 0.144 / 0.143, over the guard's 0.142 (benchmarks/RESULTS_generalisation.md).
ENVELOPE_FAMILIES = ()
ENVELOPE_EDGE_NM = (395.0, 20.0, 340.0, 460.0)
ENVELOPE_WIDTH_NM = (12.0, 0.5, 3.0, 40.0)
ENVELOPE_PRIOR = 0.5
