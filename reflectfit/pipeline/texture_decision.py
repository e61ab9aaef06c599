"""Uniform or textured: the evidence of the uniform fit's residual (``reflectfit estimate``'s default for objects
with UV coordinates, SPEC §7 "decide by evidence").

The uniform pipeline's classical fit (:mod:`.geometric`) explains every fitted pixel by one body colour x and one
interface colour y, ``m_p ≈ A_p x + B_p y``. On a uniform object the ratio ``q_p = log(m_p / (A_p x + B_p y))``
(per band) is noise, plus small smooth model errors; on a painted object it carries the body colour's variation,
``log(x_p / x)``, in spatially coherent regions. The test, on the pixels the body dominates (``A_p`` at least
:data:`MIN_BODY_SHARE` of its maximum, the fitted interface below :data:`MAX_INTERFACE_SHARE` of the body, so that
neither the terminator nor an imperfectly fitted highlight enters):

1. **noise** — each band's pixel noise σ_k of q, from the differences of horizontally and vertically adjacent
   pixels, ``σ_k = 1.4826 · MAD / √2`` (robust to the few pairs that straddle a colour boundary; it includes
   photon, read and a rendered capture's Monte Carlo noise, whatever their form);
2. **local colour** — q averaged over a :data:`WINDOW_PX` × :data:`WINDOW_PX` window around each pixel (windows
   with at least half their pixels fitted), minus the dominant colour (mode seeking: the window with the most
   windows within the thresholds below, then medians of the windows within the thresholds of the centre; the
   plain per-band median would lie between two colours of equal shares);
3. **a window differs** when its deviation is significant (Σ_k (d_k / (σ_k/√n))² above the
   :data:`SIGNIFICANCE` quantile of χ² with K degrees of freedom) *and* large enough to matter: its chromatic part
   (the deviation minus its mean over bands, RMS over bands) above :data:`CHROMA_LOG_DIFF`, or its level (the mean
   over bands) above :data:`LEVEL_LOG_DIFF` in magnitude;
4. **textured** when more than :data:`MIN_SHARE` of the windows differ.

When no window is left (the uniform fit's highlight covers the whole object, as on a flat tile or disk under a
light near the camera), the test is made again on the pixels whose fitted interface is at most
:data:`FALLBACK_INTERFACE_SHARE` of their body; a uniform object's fit explains those pixels too, a painted one's
body variation shows there at half its contrast or more. When even that leaves no window (the uniform fit's
interface outweighs the body everywhere), the regions the image falls into (:func:`.texture._region_segments` on
log(m/A), each band's noise measured on the neighbour differences) are compared instead: each region of at least
:data:`REGION_MIN_SHARE` of the lit pixels has the median log(m/A) of its pixels as its colour, and the share of
the lit pixels in regions that differ from the largest, by the chromatic threshold or the level threshold
:data:`REGION_LEVEL_LOG_DIFF`, decides.

**A light stated off its true position** leaves a smooth level error in the uniform fit's shading (a point light
stated 10 % of its distance off: level deviation 0.22 at the 97th percentile, chromatic 0.010), which a level
threshold of ×1.5 was once set above, so that a grey-only pattern whose greys differed by less than that was called
uniform. Before the windows are formed, the level of log(m / model) (its mean over the bands) is cleared of what
moving the point lights explains to first order (:data:`PROJECT_LIGHT`, :func:`_light_level`: the change of
A_p = ⟨Σ V cosθ_i / d²⟩ with each light's position, d log A_p / dL, fitted with a constant by least squares on the
tested pixels and subtracted from every band). Lights stated 4–20 % off then leave level deviations of at most 0.06
at the 97th percentile, and the level threshold is ×1.22 (:data:`LEVEL_LOG_DIFF`; benchmarks/RESULTS_textures.md,
"Uniform or textured: a displaced light projected out"). A pattern covering less than 3 % of the lit surface is
called uniform.

Measured (benchmarks/bench_texture_decision.py, RESULTS_textures.md): 41 uniform captures (the accuracy table's
cases, noisy and clipped, two lights, a vase with interreflections, area lamps, lights stated 4–20 % off, frames
with a 10–20 % fall-off to the corners, the scaling benchmark's noisy 160×120 … 1392×1040 spheres): shares of at
most 0.009; the painted spheres textured. The thresholds were set on these captures.
"""

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["TextureEvidence", "texture_evidence", "WINDOW_PX", "CHROMA_LOG_DIFF", "LEVEL_LOG_DIFF",
           "REGION_LEVEL_LOG_DIFF", "PROJECT_LIGHT", "MIN_SHARE",
           "SIGNIFICANCE", "MIN_BODY_SHARE", "MAX_INTERFACE_SHARE", "FALLBACK_INTERFACE_SHARE", "REGION_MIN_SHARE"]

#: Side of the averaging window (pixels of the fitted image; a binned fit's bins).
WINDOW_PX = 5
#: A window's chromatic deviation (RMS over bands of log x minus its band mean) that counts as another colour
#: (≈ 5 %: about one to two CIEDE2000 units).
CHROMA_LOG_DIFF = 0.05
#: A window's level deviation (mean over bands of log x, after :data:`PROJECT_LIGHT`) that counts as another
#: colour (×1.22): the smallest of 0.3, 0.25 and 0.2 at least twice the largest 97th-percentile level deviation of
#: the uniform captures of bench_texture_decision.py with the projection (0.019; rule set before they ran).
LEVEL_LOG_DIFF = 0.2
#: The level threshold of the region comparison (no projection there: its colours are medians of log(m/A)) (×1.5).
REGION_LEVEL_LOG_DIFF = 0.4
#: Share of the windows that must differ for the object to count as textured.
MIN_SHARE = 0.03
#: Quantile of χ²(K) a window's deviation must exceed, in units of its noise.
SIGNIFICANCE = 0.999
#: Windows tried as the dominant colour (evenly spaced over the object).
DOMINANT_CANDIDATES = 200
#: Median steps of the mode seeking.
MODE_STEPS = 5
#: Pixels whose body weight A_p is below this share of the largest are left out (the terminator).
MIN_BODY_SHARE = 0.25
#: Pixels whose fitted interface signal exceeds this share of their body signal are left out (the highlight).
MAX_INTERFACE_SHARE = 0.05
#: When that leaves no window (the uniform fit's highlight covers the object: a flat object under a light near the
#: camera), the test is made again on the pixels whose interface is at most this share of their body.
FALLBACK_INTERFACE_SHARE = 1.0
#: When even that leaves no window, regions of the image (of at least this share of the lit pixels) are compared.
REGION_MIN_SHARE = 0.005
#: Whether the level of log(m / model) is first cleared of what a displaced light explains (its first-order change
#: of the shading, fitted by least squares on the tested pixels).
PROJECT_LIGHT = True


@dataclass
class TextureEvidence:
    """Result of :func:`texture_evidence`.

    Attributes
    ----------
    textured : bool
        More than :data:`MIN_SHARE` of the windows differ from the dominant colour.
    share : float
        Share of the windows that differ.
    windows : int
        Windows tested (0: too few body pixels to tell; then ``textured`` is False).
    chroma_p97, level_p97 : float
        97th percentiles of the windows' chromatic and (absolute) level deviations (log units).
    noise : list of float
        Per band, the pixel noise σ_k of log m (pooled over captures).
    interface_share_max : float
        The largest fitted interface share of the body a tested pixel had: :data:`MAX_INTERFACE_SHARE`, or
        :data:`FALLBACK_INTERFACE_SHARE` when no window could be tested with it (NaN for ``"regions"``).
    basis : str
        ``"windows"``, or ``"regions"`` when not even the fallback left a window and the regions of the image were
        compared instead (then ``windows`` counts the regions compared, and the percentiles are maxima).
    """

    textured: bool
    share: float
    windows: int
    chroma_p97: float
    level_p97: float
    noise: list
    interface_share_max: float = MAX_INTERFACE_SHARE
    basis: str = "windows"

    def to_json(self):
        return {"textured": bool(self.textured), "share_differing": float(self.share), "windows": int(self.windows),
                "chroma_log_p97": float(self.chroma_p97), "level_log_p97": float(self.level_p97),
                "pixel_noise_log": [float(v) for v in self.noise],
                "interface_share_max": float(self.interface_share_max), "basis": self.basis,
                "rule": {"window_px": WINDOW_PX, "chroma_log_diff": CHROMA_LOG_DIFF,
                         "level_log_diff": LEVEL_LOG_DIFF, "min_share": MIN_SHARE, "significance": SIGNIFICANCE}}

    @classmethod
    def from_json(cls, d):
        """The evidence from its :meth:`to_json` form (params.json's ``diagnostics["texture_evidence"]``)."""
        return cls(bool(d["textured"]), float(d["share_differing"]), int(d["windows"]), float(d["chroma_log_p97"]),
                   float(d["level_log_p97"]), [float(v) for v in d["pixel_noise_log"]],
                   float(d.get("interface_share_max", MAX_INTERFACE_SHARE)), str(d.get("basis", "windows")))

    def describe(self):
        """One line for the command's output and the report."""
        return (f"{100 * self.share:.1f} % of the lit surface differs from its dominant body colour (by > "
                f"{100 * CHROMA_LOG_DIFF:.0f} % in chromaticity or ×{math.exp(LEVEL_LOG_DIFF):.1f} in level, beyond "
                f"the noise; textured above {100 * MIN_SHARE:.0f} %)")


def _log_ratio_images(values, fit, geometry, rows, shapes, max_interface=MAX_INTERFACE_SHARE):
    """Per capture, an (H, W, K) image of log(m / model) on the body-dominated pixels (NaN elsewhere): the fitted
    interface at most ``max_interface`` of the body."""
    images = []
    for c, (v, g, rr, shape) in enumerate(zip(values, geometry, rows, shapes)):
        v = np.asarray(v, np.float64)
        A, B = np.asarray(fit.body[c], np.float64), np.asarray(fit.interface[c], np.float64)
        pred = A[:, None] * fit.x[None, :] + B[:, None] * fit.y[None, :]
        body = A * float(np.sum(fit.x))
        ok = (A >= MIN_BODY_SHARE * float(np.max(A, initial=0.0))) & (A > 0)
        ok &= B * float(np.sum(fit.y)) <= max_interface * body
        ok &= np.all(v > 0, axis=1) & np.all(pred > 0, axis=1)
        img = np.full((shape[0], shape[1], v.shape[1]), np.nan)
        pix = g.pixels[rr][ok]
        q = np.log(v[ok] / pred[ok])
        if PROJECT_LIGHT and np.count_nonzero(ok) > 20 and hasattr(g, "light_dir"):
            q = q - _light_level(g, rr, A, ok, q.mean(axis=1))[:, None]
        img[pix[:, 0], pix[:, 1]] = q
        images.append(img)
    return images


def _light_level(g, rr, A, ok, level):
    """The part of ``level`` (the mean over bands of log(m / model) on the pixels ``ok``) that moving the point
    lights explains to first order: d log A_p / dL · δL, with A_p = ⟨Σ_l V cosθ_i / d²⟩ and
    ∂(cosθ_i / d²)/∂L = (n − 3 cosθ_i l̂) / d³, δL (3 per light) and a constant fitted by least squares. This is the
    derivative of the point light's irradiance factor only, not of the BSDF (eq. (1) stays in the plugin); a spot
    light's angular profile and an area lamp's extent are not in it (they are treated as point lights here)."""
    n = np.asarray(g.normal[rr][ok], np.float64)                         # (N, S, 3)
    l = np.asarray(g.light_dir[rr][ok], np.float64)                      # (N, S, L, 3)
    d = np.asarray(g.light_distance[rr][ok], np.float64)                 # (N, S, L)
    vis = np.asarray(g.visible[rr][ok], bool)
    cos = np.einsum("nsk,nslk->nsl", n, l)
    dA = np.where(vis[..., None], (n[:, :, None, :] - 3.0 * cos[..., None] * l) / np.maximum(d, 1e-12)[..., None] ** 3,
                  0.0).mean(axis=1)                                       # (N, L, 3)
    J = dA.reshape(dA.shape[0], -1) / np.maximum(A[ok], 1e-300)[:, None]
    X = np.column_stack([np.ones(J.shape[0]), J])
    scale = np.maximum(np.abs(X).max(axis=0), 1e-300)
    coef, *_ = np.linalg.lstsq(X / scale, level, rcond=None)
    return (J / scale[1:]) @ coef[1:]


def _split(d):
    """Level (mean over bands) and chromatic deviation (RMS over bands of the rest) of log-colour differences."""
    level = d.mean(axis=-1)
    return level, np.sqrt(np.mean((d - level[..., None]) ** 2, axis=-1))


def _dominant(means):
    """The dominant colour of the windows' mean log colours, by mode seeking: of up to
    :data:`DOMINANT_CANDIDATES` evenly spaced windows, the one with the most windows within the thresholds; then
    the per-band median of the windows within the thresholds of the current centre, :data:`MODE_STEPS` times
    (each step moves towards the densest colour). Not the plain median: with two colours in equal shares it lies
    between them, and each would seem only half as different."""

    def near(c):
        level, chroma = _split(means - c[None, :])
        return (chroma <= CHROMA_LOG_DIFF) & (np.abs(level) <= LEVEL_LOG_DIFF)

    idx = np.unique(np.linspace(0, len(means) - 1, min(DOMINANT_CANDIDATES, len(means))).astype(int))
    centre = means[max(idx, key=lambda i: int(near(means[i]).sum()))]
    for _ in range(MODE_STEPS):
        centre = np.median(means[near(centre)], axis=0)
    return centre


def texture_evidence(values, fit, geometry, rows, shapes):
    """Whether the uniform fit's residual shows a body colour that varies over the surface.

    Parameters
    ----------
    values : list of arrays of shape (N_c, K)
        Per capture, the band values the classical fit saw (its fitted pixels, after any interreflection
        correction).
    fit : reflectfit.pipeline.geometric.GeometricFit
        The uniform classical fit (its ``x``, ``y``, ``body`` and ``interface``).
    geometry : list of PixelGeometry
        Per capture, the fitted image's pixel geometry (``pixels`` gives each row's (row, column)).
    rows : list of arrays of int
        Per capture, the rows of ``geometry`` that were fitted (the order of ``values``).
    shapes : list of tuple
        Per capture, the fitted image's shape (H, W, ...).

    Returns
    -------
    TextureEvidence
    """
    K = len(fit.x)
    evidence = _evidence(_log_ratio_images(values, fit, geometry, rows, shapes), K)
    if evidence.windows == 0:
        # the fitted highlight covers the object (a flat one under a light near the camera): test the pixels where
        # the body is at least as strong as the interface
        images = _log_ratio_images(values, fit, geometry, rows, shapes, max_interface=FALLBACK_INTERFACE_SHARE)
        evidence = _evidence(images, K)
        evidence.interface_share_max = FALLBACK_INTERFACE_SHARE
    if evidence.windows == 0:
        # the interface outweighs the body everywhere (the uniform fit took a painted surface's colour variation
        # for a broad highlight): compare the colours of the regions the image itself falls into
        evidence = _region_evidence(values, fit, geometry, rows, shapes, K)
    return evidence


def _region_evidence(values, fit, geometry, rows, shapes, K):
    """The evidence from the regions of one body colour (:func:`.texture._region_segments`, grown on log(m/A) with
    each band's noise measured on the neighbour differences), without the uniform fit's interface: each region of
    at least :data:`REGION_MIN_SHARE` of the lit pixels has the median log(m/A) of its pixels as its colour, and a
    region differs from the largest by the window test's chromatic threshold or :data:`REGION_LEVEL_LOG_DIFF`."""
    from types import SimpleNamespace

    from .texture import _region_segments

    X, lit, geo, rws = [], [], [], []
    for c, (v, g, rr, shape) in enumerate(zip(values, geometry, rows, shapes)):
        v = np.asarray(v, np.float64)
        A = np.asarray(fit.body[c], np.float64)
        ok = (A >= MIN_BODY_SHARE * float(np.max(A, initial=0.0))) & (A > 0) & np.all(v > 0, axis=1)
        X.append(np.where(ok[:, None], np.log(np.where(ok[:, None], v, 1.0) / np.where(ok, A, 1.0)[:, None]), 0.0))
        lit.append(ok)
        geo.append(SimpleNamespace(pixels=np.asarray(g.pixels), height=int(shape[0]), width=int(shape[1])))
        rws.append(np.asarray(rr))
    X, lit = np.concatenate(X), np.concatenate(lit)
    none = TextureEvidence(False, 0.0, 0, math.nan, math.nan, [math.nan] * K, math.nan, "regions")
    if lit.sum() < WINDOW_PX * WINDOW_PX:
        return none
    # a tiny variance, raised by the calibration to what the neighbour differences show, band by band
    labels = _region_segments(geo, rws, X, np.full(K, 1e-12), lit)
    counts = np.bincount(labels, weights=lit.astype(float))
    big = np.flatnonzero(counts >= max(REGION_MIN_SHARE * lit.sum(), 1.0))
    if big.size == 0:
        return none
    colours = np.stack([np.median(X[(labels == b) & lit], axis=0) for b in big])
    dev = colours - colours[int(np.argmax(counts[big]))][None, :]
    level, chroma = _split(dev)
    differs = (chroma > CHROMA_LOG_DIFF) | (np.abs(level) > REGION_LEVEL_LOG_DIFF)
    share = float(np.sum(counts[big][differs]) / lit.sum())
    return TextureEvidence(share > MIN_SHARE, share, int(big.size), float(np.max(chroma)),
                           float(np.max(np.abs(level))), [math.nan] * K, math.nan, "regions")


def _evidence(images, K):
    """:func:`texture_evidence` on the log-ratio images."""
    from scipy import ndimage
    from scipy.stats import chi2

    diffs = []
    for img in images:
        for d in (img[:, 1:] - img[:, :-1], img[1:] - img[:-1]):
            d = d.reshape(-1, K)
            diffs.append(d[np.all(np.isfinite(d), axis=1)])
    diffs = np.concatenate(diffs) if diffs else np.zeros((0, K))
    pooled = np.concatenate([img[np.isfinite(img[..., 0])] for img in images])
    if diffs.shape[0] < 10 or pooled.shape[0] < WINDOW_PX * WINDOW_PX:
        return TextureEvidence(False, 0.0, 0, math.nan, math.nan, [math.nan] * K)
    sigma = 1.4826 * np.median(np.abs(diffs - np.median(diffs, axis=0)), axis=0) / math.sqrt(2.0)
    sigma = np.maximum(sigma, 1e-6)
    kernel = np.ones((WINDOW_PX, WINDOW_PX))
    dev, count = [], []
    for img in images:
        have = np.isfinite(img[..., 0])
        n = ndimage.convolve(have.astype(float), kernel, mode="constant")
        z = np.where(have[..., None], img, 0.0)
        mean = np.stack([ndimage.convolve(z[..., k], kernel, mode="constant") for k in range(K)], axis=-1)
        sel = have & (n >= 0.5 * kernel.size)
        dev.append(mean[sel] / n[sel][:, None])
        count.append(n[sel])
    dev, count = np.concatenate(dev), np.concatenate(count)
    if dev.shape[0] == 0:
        return TextureEvidence(False, 0.0, 0, math.nan, math.nan, [float(s) for s in sigma])
    dev = dev - _dominant(dev)[None, :]
    level, chroma = _split(dev)
    z2 = np.sum((dev / (sigma[None, :] / np.sqrt(count)[:, None])) ** 2, axis=1)
    differs = (z2 > chi2.ppf(SIGNIFICANCE, K)) & ((chroma > CHROMA_LOG_DIFF) | (np.abs(level) > LEVEL_LOG_DIFF))
    share = float(np.mean(differs))
    return TextureEvidence(share > MIN_SHARE, share, int(dev.shape[0]), float(np.quantile(chroma, 0.97)),
                           float(np.quantile(np.abs(level), 0.97)), [float(s) for s in sigma])
