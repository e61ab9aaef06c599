"""Synthetic spectra and cameras for the generalisation benchmark and for choosing the estimators' settings.

Lamps (on :data:`reflectfit.spectra.GRID_NM`, peak 1):

* :func:`smooth_lamps` — Planckian radiators of 2000–10000 K (uniform in mired) times a random smooth filter
  (exp of a sum of 1–3 Gaussian bumps in log transmittance, amplitude ±0.6, σ 30–150 nm), and, for a third of
  them, mixtures of CIE daylight (5000–7500 K) and a tungsten (2700–3200 K) Planckian with a random share;
* :func:`phosphor_leds` — a pump line (Gaussian, peak 440–465 nm, FWHM 15–30 nm) plus one or two phosphor bands
  (skewed Gaussians, peaks 520–650 nm, σ 25–70 nm) of random height.

Reflectances: :func:`smooth_reflectances` — 0.05–0.9 plateaus with 1–3 random humps (σ 15–80 nm) and, for half,
a logistic edge (position 430–680 nm, width 5–40 nm).

Cameras: :func:`shifted_camera` — the model CCD behind six Gaussian filters (FWHM 50 nm, peak 0.85) centred at
410, 455, 500, 555, 610 and 690 nm: filter positions unlike either shipped camera.

The benchmark draws with ``seed=1``; ``tools/fit_illuminant_settings.py`` draws with ``seed=1000`` (training).
"""

import numpy as np

from reflectfit.spectra import GRID_NM

__all__ = ["smooth_lamps", "phosphor_leds", "smooth_reflectances", "shifted_camera"]


def _planck(T):
    from reflectfit.spectral.illuminant.planck import planck_spectrum

    return planck_spectrum(T)


def smooth_lamps(n, seed):
    from reflectfit.spectral.illuminant.daylight import daylight_spectrum

    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        if i % 3 == 2:
            d = daylight_spectrum(rng.uniform(5000, 7500))
            a = _planck(rng.uniform(2700, 3200))
            f = rng.uniform(0.15, 0.85)
            e = f * d / d.max() + (1 - f) * a / a.max()
        else:
            T = 1e6 / rng.uniform(100.0, 500.0)
            logf = np.zeros(GRID_NM.size)
            for _ in range(rng.integers(1, 4)):
                logf += rng.uniform(-0.6, 0.6) * np.exp(-0.5 * ((GRID_NM - rng.uniform(380, 720))
                                                               / rng.uniform(30, 150)) ** 2)
            e = _planck(T) * np.exp(logf)
        out.append(e / e.max())
    return np.array(out)


def phosphor_leds(n, seed):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        fwhm = rng.uniform(15, 30)
        e = rng.uniform(0.3, 2.0) * np.exp(-0.5 * ((GRID_NM - rng.uniform(440, 465)) / (fwhm / 2.3548)) ** 2)
        for _ in range(rng.integers(1, 3)):
            c, s, skew = rng.uniform(520, 650), rng.uniform(25, 70), rng.uniform(1.0, 1.8)
            sd = np.where(GRID_NM < c, s / skew, s)
            e = e + rng.uniform(0.3, 1.0) * np.exp(-0.5 * ((GRID_NM - c) / sd) ** 2)
        out.append(e / e.max())
    return np.array(out)


def smooth_reflectances(n, seed):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        r = np.full(GRID_NM.size, rng.uniform(0.05, 0.5))
        for _ in range(rng.integers(1, 4)):
            r += rng.uniform(0.05, 0.4) * np.exp(-0.5 * ((GRID_NM - rng.uniform(400, 700)) / rng.uniform(15, 80)) ** 2)
        if i % 2:
            r += rng.uniform(0.1, 0.5) / (1 + np.exp(-(GRID_NM - rng.uniform(430, 680)) / rng.uniform(5, 40)))
        out.append(np.clip(r, 0.01, 0.95))
    return np.array(out)


def shifted_camera():
    from reflectfit.sensors import Camera, ccd_quantum_efficiency

    wl = np.arange(380.0, 780.0 + 1e-9, 5.0)
    qe = ccd_quantum_efficiency(wl)
    s = 50.0 / (2.0 * np.sqrt(2.0 * np.log(2.0)))
    centres = (410.0, 455.0, 500.0, 555.0, 610.0, 690.0)
    sens = np.array([qe * 0.85 * np.exp(-0.5 * ((wl - c) / s) ** 2) for c in centres])
    return Camera(wl, sens, [f"S{i + 1}" for i in range(6)], name="shifted six-band camera (benchmark)")


def _camera(centres, sens_fn, prefix, name):
    from reflectfit.sensors import Camera, ccd_quantum_efficiency

    wl = np.arange(380.0, 780.0 + 1e-9, 5.0)
    qe = ccd_quantum_efficiency(wl)
    return Camera(wl, np.array([qe * sens_fn(wl, c) for c in centres]), [f"{prefix}{i + 1}" for i in range(6)],
                  name=name)


def narrow_camera():
    """Six narrow interference filters (Gaussian, FWHM 25 nm, peak 0.8) at 430–680 nm every 50 nm: gaps between
    the bands (a filter-wheel design that no setting was chosen on)."""
    s = 25.0 / (2.0 * np.sqrt(2.0 * np.log(2.0)))
    return _camera((430.0, 480.0, 530.0, 580.0, 630.0, 680.0),
                   lambda wl, c: 0.8 * np.exp(-0.5 * ((wl - c) / s) ** 2), "N", "narrow-band camera (benchmark)")


def box_camera():
    """Six flat-topped band-pass filters (logistic cut-on / cut-off edges, 2 nm scale, 0.9 in the pass band),
    overlapping by 10 nm, 400–720 nm."""
    edges = {425.0: (400, 450), 470.0: (440, 500), 520.0: (490, 550), 570.0: (540, 600), 620.0: (590, 650),
             680.0: (640, 720)}

    def t(wl, c):
        lo, hi = edges[c]
        return 0.9 / (1 + np.exp(-(wl - lo) / 2.0)) / (1 + np.exp((wl - hi) / 2.0))
    return _camera(tuple(edges), t, "B", "band-pass camera (benchmark)")


def wide_camera():
    """Six broad, strongly overlapping filters (Gaussian, FWHM 90 nm, peak 0.8) at 440–690 nm."""
    s = 90.0 / (2.0 * np.sqrt(2.0 * np.log(2.0)))
    return _camera((440.0, 490.0, 540.0, 590.0, 640.0, 690.0),
                   lambda wl, c: 0.8 * np.exp(-0.5 * ((wl - c) / s) ** 2), "W", "wide-band camera (benchmark)")
