"""Per-band offsets of a capture (a black level left in, ambient or stray light), from its dark pixels.

Defines :class:`OffsetEstimate`, :func:`dark_pixels` and :func:`estimate_offset`.

Eq. (1) predicts zero where no light of the scene reaches: pixels whose camera rays hit nothing (when the
scene has no environment light) and object pixels that no light reaches (in shadow or facing away; only when
the integrator renders no interreflections and every light is a point or spot, so nothing else lights them).
A capture whose *dark pixels* are not zero carries an offset the model cannot explain — a black level not
subtracted, ambient light, stray light in the optics. Left in, it is fitted as body reflection (the issue that
motivated this: a 2 % black-level offset gives α 12.5 % off, silently).

The dark pixels are those candidates at least :data:`MARGIN_PX` pixels away from any other pixel (so that a
reconstruction filter wider than the pixel does not spill light into them) and neither saturated nor masked
out. The offset of band k is the median over them, with standard error 1.2533 · σ̂_k / √N (σ̂_k = 1.4826 ·
MAD, the normal-consistent robust scale).

A sensor whose values are clipped at zero (a raw frame with its black level subtracted and negative values cut,
as :func:`reflectfit.sensors.apply_sensor_noise` does) leaves about half of the dark pixels at exactly zero and
the rest positive: their *mean* is σ/√(2π) though no light reaches them, so an offset must be read from single
pixels, never from bins (a bin's mean of clipped pixels is that bias; the estimator passes the full-resolution
pixels of its dark bins). When at least :data:`MIN_CLIPPED_SHARE` of a band's dark pixels sit at its lowest value,
that band is treated as a normal distribution censored there: the offset μ and scale σ come from two quantiles
above the clipped share (levels p₀ + (1 − p₀)/3 and p₀ + 2(1 − p₀)/3, μ = (z_b q_a − z_a q_b)/(z_b − z_a)), and
μ's standard error from the quantiles' asymptotic covariance, p_a(1 − p_b) / (N f(q_a) f(q_b)). Unclipped bands
keep the median and MAD. It is *significant* when it exceeds :data:`SIGNIFICANCE` standard
errors and :data:`MIN_RELATIVE` of the object's signal in that band (the 99th percentile over the object's
pixels) in some band; then every band's offset is subtracted from the whole capture before the fit, and the
estimate says so (warning and report.md). With fewer than :data:`MIN_DARK_PIXELS` dark pixels nothing is
estimated.
"""

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["OffsetEstimate", "dark_pixels", "estimate_offset", "offset_warning", "subtract_offsets", "MARGIN_PX",
           "MIN_DARK_PIXELS", "SIGNIFICANCE",
           "MIN_RELATIVE", "MIN_CLIPPED_SHARE"]

#: Distance (pixels) a dark pixel keeps from any pixel that sees something lit.
MARGIN_PX = 2
#: Fewest dark pixels for an offset estimate.
MIN_DARK_PIXELS = 30
#: An offset is significant beyond this many standard errors ...
SIGNIFICANCE = 5.0
#: ... and beyond this fraction of the object's signal in the band.
MIN_RELATIVE = 1e-3
#: A band whose dark pixels sit at its lowest value this often is read as clipped there (censored). Set once, not
#: tuned: an unclipped normal band of ≥ 30 pixels has one pixel at its minimum (a share ≤ 1/30).
MIN_CLIPPED_SHARE = 0.05


@dataclass
class OffsetEstimate:
    """A capture's per-band offset.

    Attributes
    ----------
    offset, stderr : arrays of shape (K,)
        Median of the dark pixels per band and its standard error (capture units).
    relative : array of shape (K,)
        ``offset`` over the object's signal level in the band (99th percentile of its pixels).
    count : int
        Number of dark pixels.
    significant : bool
        Whether the offset is inconsistent with zero (and was subtracted).
    sources : str
        Which pixels were used ("background", "unlit object", or both).
    """

    offset: np.ndarray
    stderr: np.ndarray
    relative: np.ndarray
    count: int
    significant: bool
    sources: str

    def to_json(self):
        return {"offset": [float(v) for v in self.offset], "stderr": [float(v) for v in self.stderr],
                "relative_to_object_signal": [float(v) for v in self.relative], "dark_pixels": int(self.count),
                "significant": bool(self.significant), "subtracted": bool(self.significant),
                "sources": self.sources}


def _empty_pixels(loaded, samples=3):
    """Pixels whose camera rays (an s × s grid reaching the pixel's borders) all miss every shape, (H, W)."""
    import mitsuba as mi

    width, height = int(loaded.width), int(loaded.height)
    sensor = loaded.scene.sensors()[0]
    u = np.linspace(0.002, 0.998, samples)
    ox, oy = np.meshgrid(u, u)
    ys, xs = np.mgrid[0:height, 0:width]
    px = (xs.ravel()[:, None] + ox.ravel()[None, :]) / width
    py = (ys.ravel()[:, None] + oy.ravel()[None, :]) / height
    ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(px.ravel().astype(np.float32), py.ravel().astype(np.float32)),
                               mi.Point2f(0.5, 0.5))
    hit = np.array(loaded.scene.ray_test(ray), dtype=bool).reshape(-1, ox.size)
    return ~hit.any(axis=1).reshape(height, width)


def _only_point_like_lights(loaded):
    """Whether every emitter is a delta light (point, spot): nothing but them lights the scene."""
    import mitsuba as mi

    for em in loaded.scene.emitters():
        if not mi.has_flag(em.flags(), mi.EmitterFlags.DeltaPosition):
            return False
    return True


def dark_pixels(loaded, regions, *, interreflecting):
    """Pixels where the scene predicts zero light (see the module docstring).

    Parameters
    ----------
    loaded : LoadedScene
    regions : Regions
        The capture's regions (object, shadowed, saturated, excluded).
    interreflecting : bool
        Whether the scene's integrator renders interreflections (then unlit object parts are not dark).

    Returns
    -------
    (mask, sources) : array of shape (H, W) of bool, and a description of the pixels used.
    """
    from scipy.ndimage import binary_erosion

    point_like = _only_point_like_lights(loaded)
    candidates = np.zeros_like(regions.object)
    sources = []
    has_environment = any(em.is_environment() for em in loaded.scene.emitters())
    if not has_environment:
        empty = _empty_pixels(loaded)
        if empty.any():
            candidates |= empty
            sources.append("background")
    if not interreflecting and point_like:
        unlit = regions.shadowed & ~regions.edge
        if regions.shadow_edge is not None:
            unlit &= ~regions.shadow_edge
        if unlit.any():
            candidates |= unlit
            sources.append("unlit object")
    structure = np.ones((2 * MARGIN_PX + 1, 2 * MARGIN_PX + 1), bool)
    dark = binary_erosion(candidates, structure=structure, border_value=1)
    dark &= ~regions.saturated & ~regions.excluded
    return dark, " and ".join(sources) or "none"


def estimate_offset(capture, dark, object_mask, *, sources=""):
    """The per-band offset of ``capture`` from its ``dark`` pixels, or ``None`` when too few are visible.

    Parameters
    ----------
    capture : array of shape (H, W, K)
        Band values.
    dark : array of shape (H, W), bool
        Dark pixels (:func:`dark_pixels`).
    object_mask : array of shape (H, W), bool
        The object's pixels (their signal level scales the significance threshold).

    Returns
    -------
    OffsetEstimate or None
    """
    count = int(np.count_nonzero(dark))
    if count < MIN_DARK_PIXELS:
        return None
    values = np.asarray(capture, float)[dark]                                  # (N, K)
    offset = np.median(values, axis=0)
    sigma = 1.4826 * np.median(np.abs(values - offset[None, :]), axis=0)
    stderr = 1.2533 * sigma / math.sqrt(count)
    for k in range(values.shape[1]):
        clipped = _censored(values[:, k])
        if clipped is not None:
            offset[k], stderr[k] = clipped
    level = np.percentile(np.asarray(capture, float)[object_mask], 99, axis=0) if object_mask.any() else \
        np.full(offset.shape, np.inf)
    level = np.maximum(np.abs(level), 1e-300)
    relative = offset / level
    significant = bool(np.any((np.abs(offset) > SIGNIFICANCE * stderr) & (np.abs(relative) > MIN_RELATIVE)))
    return OffsetEstimate(offset=offset, stderr=stderr, relative=relative, count=count, significant=significant,
                          sources=sources)


def _censored(v):
    """(μ, standard error of μ) of one band's dark values when at least :data:`MIN_CLIPPED_SHARE` of them sit at
    their lowest value (a normal distribution clipped there; the module docstring), else ``None``."""
    from scipy.stats import norm

    n = v.size
    p0 = float(np.count_nonzero(v <= v.min())) / n
    if p0 < MIN_CLIPPED_SHARE or p0 > 1.0 - 3.0 / math.sqrt(n):
        return None
    pa, pb = p0 + (1.0 - p0) / 3.0, p0 + 2.0 * (1.0 - p0) / 3.0
    qa, qb = np.quantile(v, [pa, pb])
    za, zb = norm.ppf(pa), norm.ppf(pb)
    sigma = max(float(qb - qa) / float(zb - za), 1e-300)
    mu = float(zb * qa - za * qb) / float(zb - za)
    fa, fb = norm.pdf(za) / sigma, norm.pdf(zb) / sigma
    var_a, var_b = pa * (1 - pa) / (n * fa * fa), pb * (1 - pb) / (n * fb * fb)
    cov = pa * (1 - pb) / (n * fa * fb)
    wa, wb = zb / (zb - za), -za / (zb - za)
    return mu, math.sqrt(max(wa * wa * var_a + wb * wb * var_b + 2 * wa * wb * cov, 0.0))


def subtract_offsets(captures, offsets):
    """The captures (float64) less the offsets an estimate subtracted before fitting: ``offsets`` its
    diagnostics' list of :meth:`OffsetEstimate.to_json` dicts (or None) per capture, or None."""
    offsets = list(offsets or [])
    offsets += [None] * (len(captures) - len(offsets))
    return [np.asarray(c, np.float64) if o is None or not o.get("subtracted") else
            np.asarray(c, np.float64) - np.asarray(o["offset"], np.float64)[None, None, :]
            for c, o in zip(captures, offsets)]


def offset_warning(name, off):
    """The warning for a significant offset ``off`` (:class:`OffsetEstimate`) of capture ``name``."""
    return (f"{name}: the {off.count} dark pixels ({off.sources}) are not consistent with zero: per-band offset "
            + ", ".join(f"{v:.3g}" for v in off.offset)
            + f" (up to {100 * float(np.max(np.abs(off.relative))):.2g} % of the object's signal; a black level left "
            "in, or ambient light); subtracted before fitting")
