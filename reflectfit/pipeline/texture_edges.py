"""Sub-texel reconstruction of sharp colour boundaries in a reflectance texture (``estimate --sharp-edges``).

Defines :class:`EdgeResult`, :func:`reconstruct_edges`, :func:`edge_coverage` and the constants of the method.

The classical texels (:mod:`.texture`) pool each pixel's body values into the texels under its footprint, so a
sharp colour boundary is held blurred over about two pixel footprints, and a render from another view shows the
blur. But a pixel that straddles a sharp boundary between two pure colours C₁ and C₂ measures, through its known
footprint, the share of it that lies on C₂'s side: a sub-pixel measurement of where the boundary runs. Fitting a
straight boundary to the pixels around each boundary texel recovers its position and direction to a small
fraction of a pixel, because a handful of parameters are fitted to tens of pixels (a deconvolution to a finer grid,
by contrast, has more unknowns than data and amplifies the noise; benchmarks/RESULTS_textures.md).

Model
-----
Texel coordinates (X, Y) = (u W − ½, v H − ½) of the W × H classical texture (texel centres at integers). Around a
boundary texel b the texture is modelled, on the texels of a fine raster (:data:`EDGE_FACTOR` texels per classical
texel along u and v, fewer when that would pass :data:`.texture.MAX_TEXTURE_SIZE` a side: :func:`default_factor`),
as

    S_t = S₁ + c_t (S₂ − S₁),     c_t = mean over texel t of φ(n·(q − q_b) − d),   φ(s) = clip(½ + s/w, 0, 1),

n = (cos θ, sin θ), i.e. a straight boundary at signed distance d from the texel's centre with a linear ramp of
width w (in classical texels; w also absorbs what blur the true edge has). Each pixel p sees, under the renderer's
box filter and the ``spectral_bitmap`` texture's bilinear filter, the footprint-weighted mean of the raster's
values: x̂_p = C₁ + (F_p · c)(C₂ − C₁) with F_p the pixel's bilinear footprint weights on the fine texels (its
footprint in UV from the 3 × 3 sub-samples, as :class:`.texture._Footprints`, sampled by :data:`FOOTPRINT_POINTS`²
points) and C_i = α ∫ E S_i c_k dλ the colours' body band values. So the fitted raster is what the renderer will
integrate, not a continuous model that the raster then blurs.

Steps
-----
1. **boundary texels** — :func:`.texture_refine.boundary_texels` of the classical texture (4-neighbours differing by
   more than 3 noise standard deviations, dilated by :data:`BOUNDARY_DILATE`), seen at least :data:`SEEN_MIN`.
2. **the two colours** — every seen non-boundary texel is labelled with its nearest colour cluster of the
   classical estimate; for boundary texel b the two labels with the most such texels within
   :data:`COLOUR_RADIUS` texels give (S₁, C₁) and (S₂, C₂): the medians of those texels' spectra and denoised band
   values (a region's colour, not the blurred boundary's). Fewer than :data:`MIN_COLOUR_TEXELS` texels of a second
   colour: not a boundary between two regions; b keeps its classical value.
3. **fit** — (θ, d, w) minimise the noise-weighted residual Σ_p Σ_k (x_pk − x̂_pk)²/σ²_pk over the fitted pixels
   whose footprint centre lies within :data:`NEIGHBOURHOOD_TEXELS` texels of b (x_p = (m_p − B_p y)/A_p the pixels'
   body values, σ² = (a m + b)/A² the classical noise model): θ from the direction of the classical texels'
   mixing gradient, d by a grid, then Levenberg–Marquardt on (θ, d, log w) with w in [:data:`MIN_WIDTH`,
   :data:`MAX_WIDTH`]. Only the component of the residual along C₂ − C₁ depends on the parameters, so the fit works
   on the pixels' mixing fractions a_p = ⟨x_p − C₁, C₂ − C₁⟩_σ / ‖C₂ − C₁‖²_σ.
3b. **thin features** (:data:`THIN_FEATURES`) — a line a few texels wide has no interior texel (all of its texels
   are boundary texels), so its colour is not found by step 2. Each boundary texel is therefore also fitted by a
   strip of a third colour across C₁, c_t = mean over texel t of φ(n·(q − q_b) − d + h) − φ(n·(q − q_b) − d − h)
   (:func:`strip_coverage`: the edge at d − h less the edge at d + h, half-width h ≥ :data:`MIN_STRIP_HALF_WIDTH`),
   (C₃, S₃) the medians of the window's texels (boundary ones included) of the colour cluster of its texel farthest
   from C₁ (more than 3 noise standard deviations); not where that cluster is the edge's C₂. Fitted as the edge
   (θ from the classical fraction's second moments, a grid over h, Levenberg–Marquardt on (θ, d, log h, log w) with
   the Jacobian in closed form); of edge and strip the one with the lower χ² + 2 × its number of parameters
   (Akaike) goes to step 4.
3c. **junctions** (:data:`JUNCTIONS`) — where three or more labels have at least :data:`MIN_COLOUR_TEXELS`
   non-boundary texels within :data:`JUNCTION_COLOUR_RADIUS` texels of b (up to :data:`JUNCTION_MAX_COLOURS`,
   their medians as in step 2), b is also fitted with **two crossing ramps** (θ₁, d₁, θ₂, d₂, one width w) whose
   four quadrants each hold one of those colours: S_t = Σ_q c_qt S_σ(q), c_qt the mean over texel t of the
   products φ₁ φ₂, φ₁ (1 − φ₂), … (:func:`junction_coverage`). This covers a checkerboard corner (two colours on
   opposite quadrants), four colours at a cross, a T (two quadrants of one colour), and two parallel boundaries
   (a stripe between two regions). Start: each classical texel within :data:`JUNCTION_VOTE_RADIUS` texels of b
   takes its nearest colour; of a grid of geometries (:func:`_junction_candidates`) the one whose quadrants hold
   the most texels of their majority colour gives the start and σ (fewer than three colours: no junction).
   Levenberg–Marquardt then fits the five parameters with σ held, on the pixels' body values in all bands,
   noise-weighted, through the same footprint weights.
4. **evidence, per boundary texel** — the edge (or strip) replaces b's classical value only when its residual over
   the same pixels is lower than that of the classical texels (χ²_edge < :data:`ACCEPT_RATIO` · χ²_classical, both
   through the same footprint weights) and w < :data:`MAX_WIDTH`: a smooth blend is explained better by the
   classical texels (which follow it) than by a ramp of at most :data:`MAX_WIDTH` texels, so it stays as it was.
   The junction is used instead when it passes the same test and beats the edge or strip of step 3b by the
   Bayesian information criterion (χ²_junction + (5 − k) ln N < χ², k = 3 parameters for an edge and 4 for a
   strip, N the fitted values; :func:`_decide`).
5. **texture** — accepted boundary texels get S₁ + c_t (S₂ − S₁) (S₁ + c_t (S₃ − S₁) for a strip; Σ_q c_qt S_σ(q)
   for a junction) on their own fine texels (from their own fit);
   every other fine texel is the classical texture sampled bilinearly at its centre (for EDGE_FACTOR = 1: the
   classical texel itself). ``seen`` is the classical texel's.
5b. **a texture of the classical size** (``keep_size``: ``--texture-size`` given, or the finer raster would pass
   :data:`.texture.MAX_TEXTURE_SIZE` a side) — the edges are still fitted on the finer raster; the accepted texels
   of the classical raster then take the values whose bilinear field best approximates, in least squares over the
   texels around them, the finer raster's bilinear field (a bilinear field cannot hold a step sharper than one
   texel; the least-squares values overshoot slightly on either side of it, which area averages do not), every
   other texel its classical value (benchmarks/RESULTS_textures.md, "Sharp edges at a fixed texture size").

Limits: at most four colours per boundary texel, meeting as two straight crossing lines (a Y junction of three
rays at 120° is held only approximately, as a T), or a strip of a third colour across a background; the
boundaries are straight over 2·NEIGHBOURHOOD_TEXELS + 1 texels;
the u seam is not wrapped in the neighbourhoods (texels next to it keep their classical values).
"""

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

__all__ = ["EdgeResult", "reconstruct_edges", "apply_edge_reconstruction", "edge_coverage", "junction_coverage",
           "strip_coverage", "default_factor", "EDGE_FACTOR", "NEIGHBOURHOOD_TEXELS", "JUNCTIONS",
           "JUNCTION_MAX_COLOURS", "JUNCTION_COLOUR_RADIUS", "JUNCTION_VOTE_RADIUS", "COLOUR_RADIUS",
           "MIN_COLOUR_TEXELS", "THIN_FEATURES", "MIN_STRIP_HALF_WIDTH", "MIN_WIDTH", "MAX_WIDTH", "ACCEPT_RATIO",
           "FOOTPRINT_POINTS",
           "BOUNDARY_DILATE", "SEEN_MIN"]

#: Fine texels per classical texel along u and along v of the output raster.
EDGE_FACTOR = 2
#: Pixels whose footprint centre lies within this many classical texels (Chebyshev) of a boundary texel are
#: fitted by its edge.
NEIGHBOURHOOD_TEXELS = 3
#: The two colours of a boundary texel are taken from non-boundary texels within this many texels (Chebyshev).
COLOUR_RADIUS = 5
#: Least number of non-boundary texels of the second colour within :data:`COLOUR_RADIUS`.
MIN_COLOUR_TEXELS = 4
#: Whether a boundary texel is also fitted by a strip of a third colour across C₁ (a line a few texels wide, whose
#: colour has no interior texel): :func:`strip_coverage`, its colour from the window's texels.
THIN_FEATURES = True
#: Least half-width of a strip (classical texels).
MIN_STRIP_HALF_WIDTH = 0.25
#: Bounds of the ramp width w (classical texels).
MIN_WIDTH = 0.1
MAX_WIDTH = 2.0
#: The edge is used when its χ² is below this share of the classical texels' χ² over the same pixels.
ACCEPT_RATIO = 1.0
#: Points per side of the grid that samples a pixel's footprint.
FOOTPRINT_POINTS = 8
#: Dilation (texels) of the boundary pairs (:func:`.texture_refine.boundary_texels`).
BOUNDARY_DILATE = 1
#: Texels seen less than this are not reconstructed.
SEEN_MIN = 0.5
#: Levenberg–Marquardt iterations of the edge fit.
LM_ITERATIONS = 10
#: Whether boundary texels with three or more colours around them also get a junction fit (step 3c).
JUNCTIONS = True
#: Most colours of a junction (two crossing lines: four quadrants).
JUNCTION_MAX_COLOURS = 4
#: The colours of a junction are taken from non-boundary texels within this many texels (Chebyshev; at least
#: :data:`MIN_COLOUR_TEXELS` of each). Chosen on the dev case checker-3 (5, 7, 9: ΔE00 p95 3.93, 2.90, 2.86 with
#: a vote radius of 4; RESULTS_textures.md, "Junctions of three colours").
JUNCTION_COLOUR_RADIUS = 7
#: Half side (classical texels, Chebyshev) of the box of classical texels whose labels start a junction fit.
#: Chosen on checker-3 (4, 5, 6: p95 2.90, 2.56, 2.48 with JUNCTION_COLOUR_RADIUS = 7 and a start grid of ±3).
JUNCTION_VOTE_RADIUS = 5
#: Sub-points per side per classical texel at which a texel's coverage is averaged.
_SUBPOINTS = 4
#: Boundary texels fitted at once (memory: chunk × pixels × box texels floats).
_CHUNK = 128


@dataclass
class EdgeResult:
    """Result of :func:`reconstruct_edges`.

    Attributes
    ----------
    texture : ReflectanceTexture
        The texture with the accepted edges (``factor`` times the classical size along u and v); the input texture
        itself when no edge was accepted.
    boundary_texels : int
        Boundary texels considered.
    fitted_texels : int
        Of those, the ones with two colours around them (fitted).
    accepted_texels : int
        Of those, the ones whose edge explains their pixels better than the classical texels.
    chi2 : dict
        Σ χ² over the fitted neighbourhoods, ``{"classical": .., "edge": ..}`` (accepted texels only).
    width_median : float
        Median fitted ramp width of the accepted texels (classical texels).
    accepted : array of shape (H, W), bool
        The accepted boundary texels (classical grid), with an edge or a junction.
    junction_fitted, junction_accepted : int
        Boundary texels with three or more colours around them given a junction fit, and those where the junction
        was used (counted in ``accepted_texels`` too).
    seconds : float
    """

    texture: object
    boundary_texels: int = 0
    fitted_texels: int = 0
    accepted_texels: int = 0
    #: Of those, the ones whose model is a strip (a thin feature, :data:`THIN_FEATURES`).
    strip_texels: int = 0
    chi2: dict = field(default_factory=dict)
    width_median: float = math.nan
    accepted: np.ndarray = None
    #: Fine texels per classical texel (along u and v) of the raster the edges were fitted on.
    factor: int = 1
    #: Texels per classical texel of the texture written (``factor``, or 1 with ``keep_size``).
    written_factor: int = 1
    #: How the texture written holds the edges: ``"fine"`` (the finer raster itself), ``"lsq"`` or ``"area"``
    #: (the classical raster, ``keep_size``).
    written_as: str = "fine"
    seconds: float = 0.0
    #: The texture the edges were reconstructed on (the classical or the refined one, at the classical size).
    base_texture: object = None
    junction_fitted: int = 0
    junction_accepted: int = 0

    def summary(self):
        """A dict for params.json's diagnostics and the report."""
        return {"factor": int(self.factor), "written_factor": int(self.written_factor), "written_as": self.written_as,
                "boundary_texels": int(self.boundary_texels),
                "fitted_texels": int(self.fitted_texels), "accepted_texels": int(self.accepted_texels),
                "junction_fitted": int(self.junction_fitted), "junction_accepted": int(self.junction_accepted),
                "strip_texels": int(self.strip_texels),
                "chi2": {k: float(v) for k, v in self.chi2.items()},
                "width_median_texels": None if not np.isfinite(self.width_median) else float(self.width_median),
                "seconds": round(float(self.seconds), 2)}


def default_factor(width, height):
    """The raster factor for a classical texture of ``width`` × ``height`` texels: :data:`EDGE_FACTOR`, lowered (to
    1 at least) so that the finer raster stays within :data:`.texture.MAX_TEXTURE_SIZE` texels per side (its
    values are factor² times the classical texture's memory, in every render that loads it)."""
    from .texture import MAX_TEXTURE_SIZE

    return int(max(1, min(EDGE_FACTOR, MAX_TEXTURE_SIZE // max(int(width), int(height), 1))))


def edge_coverage(q, theta, d, w):
    """Mean of φ(n·q − d) over sub-points: q (T, S, 2) texel coordinates relative to the edge's texel, θ, d, w
    arrays (B,) → coverage (B, T) in 0..1 (φ(s) = clip(½ + s/w, 0, 1), n = (cos θ, sin θ))."""
    s = _ramp(q, theta, d, w)
    total = s[:, :, 0].copy()                                  # the mean over the sub-points, summed in order
    for k in range(1, s.shape[2]):
        total += s[:, :, k]
    total /= s.shape[2]
    return total


def _ramp(q, theta, d, w):
    """φ(n·q − d) at every sub-point: q (T, S, 2), θ, d, w arrays (B,) → (B, T, S) in 0..1 (the one ramp of the
    edge, the junction's two lines and, through its own closed-form layout, the strip)."""
    s = q[None, :, :, 0] * np.cos(theta)[:, None, None]        # in place: the same operations, fewer temporaries
    s += q[None, :, :, 1] * np.sin(theta)[:, None, None]
    s -= d[:, None, None]
    s /= w[:, None, None]
    s += 0.5
    return np.clip(s, 0.0, 1.0, out=s)


def junction_coverage(q, theta1, d1, theta2, d2, w):
    """Coverages of the four quadrants of two crossing ramps: q (T, S, 2) texel coordinates relative to the edge's
    texel, θ₁, d₁, θ₂, d₂, w arrays (B,) → (B, T, 4) in 0..1, summing to 1; quadrant 2 a + b is the side a of line
    1 (a = 1: φ₁ = 1) and b of line 2, with φ as in :func:`edge_coverage`: the products φ₁ φ₂, φ₁ (1 − φ₂), …
    averaged over the sub-points."""
    a, b = _ramp(q, theta1, d1, w), _ramp(q, theta2, d2, w)
    return np.stack([((1 - a) * (1 - b)).mean(axis=2), ((1 - a) * b).mean(axis=2), (a * (1 - b)).mean(axis=2),
                     (a * b).mean(axis=2)], axis=-1)


def strip_coverage(q, theta, d, h, w):
    """Mean over sub-points of φ(s − d + h) − φ(s − d − h), s = n·q: a strip of half-width h ≥ 0 centred at signed
    distance d, the same ramp φ (width w) on both sides — the edge at d − h less the edge at d + h (φ is
    non-decreasing, so the difference lies in 0..1). q (T, S, 2), θ, d, h, w arrays (B,) → coverage (B, T)."""
    p = np.stack([theta, d, np.log(np.maximum(h, 1e-300)), np.log(w)], axis=1)
    return _strip_parts(q, p)[0]


def _strip_parts(q, p):
    """The arrays of :func:`strip_coverage` and :func:`_strip_jacobian` at p = (θ, d, log h, log w) (B, 4), laid
    out (S, B, T) so that the means over the S sub-points are sums of S planes: (c (B, T), u, u + r, u − r)."""
    dt = q.dtype
    theta, d, h, w = (np.asarray(x, dt) for x in (p[:, 0], p[:, 1], np.exp(p[:, 2]), np.exp(p[:, 3])))
    qx, qy = q[:, :, 0].T[:, None, :], q[:, :, 1].T[:, None, :]                 # (S, 1, T)
    wi = (1.0 / w)[None, :, None]
    u = qx * np.cos(theta)[None, :, None] + qy * np.sin(theta)[None, :, None]
    u -= d[None, :, None]
    u *= wi
    u += 0.5
    r = (h / w)[None, :, None]
    hi, lo = u + r, u - r
    c = (np.clip(hi, 0.0, 1.0) - np.clip(lo, 0.0, 1.0)).sum(axis=0) / q.shape[1]
    return c, u, hi, lo


def _strip_jacobian(q, p):
    """:func:`strip_coverage` at parameters p = (θ, d, log h, log w) (B, 4) and its derivatives: (c (B, T),
    ∂c/∂p (B, T, 4)). With u = ½ + (n·q − d)/w, r = h/w and I± the indicators of 0 < u ± r < 1 (where the
    ramps are not clipped): ∂c/∂θ = ⟨(I₊ − I₋) n′·q⟩/w, ∂c/∂d = −⟨I₊ − I₋⟩/w, ∂c/∂log h = r ⟨I₊ + I₋⟩,
    ∂c/∂log w = −⟨(I₊ − I₋)(u − ½)⟩ − r ⟨I₊ + I₋⟩ (⟨·⟩ the mean over sub-points, n′ = (−sin θ, cos θ))."""
    c, u, hi, lo = _strip_parts(q, p)
    S = q.shape[1]
    theta, w, r = (np.asarray(x, q.dtype) for x in (p[:, 0], np.exp(p[:, 3]), np.exp(p[:, 2] - p[:, 3])))
    ip = ((hi > 0) & (hi < 1)).astype(q.dtype)
    im = ((lo > 0) & (lo < 1)).astype(q.dtype)
    m_both = (ip.sum(axis=0) + im.sum(axis=0)) * (r / S)[:, None]
    diff = ip - im
    qx, qy = q[:, :, 0].T[:, None, :], q[:, :, 1].T[:, None, :]
    qn = qy * np.cos(theta)[None, :, None] - qx * np.sin(theta)[None, :, None]
    m_diff = diff.sum(axis=0) / S
    J = np.stack([(diff * qn).sum(axis=0) / (S * w[:, None]), -m_diff / w[:, None], m_both,
                  -(diff * u).sum(axis=0) / S + 0.5 * m_diff - m_both], axis=-1)
    return c, J


def _footprint_grid(geometry, rows, size, n):
    """Each pixel's footprint sampled by n × n points: texel coordinates X, Y (N, n²) of the W × H grid ``size``
    (texel centres at integers) and the pixel centres (N, 2)."""
    from .texture import _pixel_uv_jacobian

    W, H = size
    s = int(round(math.sqrt(geometry.num_subsamples)))
    centre = geometry.uv[rows][:, (s * s) // 2, :]
    ddx, ddy = _pixel_uv_jacobian(geometry, rows)
    o = (np.arange(n) + 0.5) / n - 0.5
    ox, oy = [a.ravel() for a in np.meshgrid(o, o)]
    u = centre[:, 0:1] + ddx[:, 0:1] * ox[None, :] + ddy[:, 0:1] * oy[None, :]
    v = centre[:, 1:2] + ddx[:, 1:2] * ox[None, :] + ddy[:, 1:2] * oy[None, :]
    return u * W - 0.5, v * H - 0.5, np.stack([centre[:, 0] * W - 0.5, centre[:, 1] * H - 0.5], axis=1)


def _local_operator(Xf, Yf, origin, side):
    """Bilinear weights of points (P, Q) in fine texel coordinates on a side × side box of fine texels whose
    corner texel is ``origin`` (2,): dense (P, side²), each row the mean over the pixel's Q points (weights that
    fall outside the box are dropped)."""
    P, Q = Xf.shape
    x = Xf - origin[0]
    y = Yf - origin[1]
    x0, y0 = np.floor(x), np.floor(y)
    tx, ty = x - x0, y - y0
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    out = np.zeros(P * side * side)
    prow = np.repeat(np.arange(P), Q).reshape(P, Q) * side * side
    for dx, wx in ((0, 1.0 - tx), (1, tx)):
        for dy, wy in ((0, 1.0 - ty), (1, ty)):
            xi, yi = x0 + dx, y0 + dy
            ok = (xi >= 0) & (xi < side) & (yi >= 0) & (yi < side)
            idx = prow + yi * side + xi
            out += np.bincount(idx[ok], (wx * wy)[ok] / Q, minlength=out.size)
    return out.reshape(P, side * side)


def reconstruct_edges(estimate, captures, camera, *, factor=None, keep_size=False, progress=None):
    """Sharp colour boundaries of a classical textured estimate reconstructed below the texel size (module
    docstring).

    Parameters
    ----------
    estimate : TextureEstimate
        The classical estimate (:func:`.texture.estimate_texture`); its α, β, γ, n, E and colours are held.
    captures : list of arrays of shape (H, W, K)
        The captures it was estimated from (band values in the camera's band order).
    camera : reflectfit.sensors.Camera
    factor : int, optional
        Fine texels per classical texel along u and v of the raster the edges are fitted on, 1 … 4 (default
        :func:`default_factor`, or :data:`EDGE_FACTOR` with ``keep_size``).
    keep_size : bool or {"lsq", "area"}
        Write the texture at the classical size (True: ``"lsq"``): the edges are fitted on the finer raster as
        always, and the accepted texels take the values whose bilinear field — what the renderer interpolates —
        is the least-squares approximation of the finer raster's field (step 5b, :func:`_antialias_lsq`); with
        ``"area"`` each accepted texel is instead the area average of its fitted fine texels. Every other texel
        keeps its classical value. False: the texture is ``factor`` times finer wherever an edge is accepted.
    progress : callable, optional
        ``progress(fraction, message)``.

    Returns
    -------
    EdgeResult
    """
    from scipy.ndimage import binary_dilation
    from scipy.spatial import cKDTree

    from ..textures import ReflectanceTexture
    from .geometric import ModelWeights
    from .texture_refine import boundary_texels

    t_start = time.perf_counter()
    f = factor
    if f is not None and (not isinstance(f, (int, np.integer)) or isinstance(f, bool) or not 1 <= int(f) <= 4):
        raise InputError(f"the edge factor must be an integer from 1 to 4, got {factor!r}")
    if getattr(estimate.params, "textured", False) is False or estimate.texel_var is None:
        raise InputError("the edge reconstruction needs a textured estimate (a reflectance texture)")
    if keep_size not in (False, True, "lsq", "area"):
        raise InputError(f"keep_size must be False, True, 'lsq' or 'area', got {keep_size!r}")
    keep_size = "lsq" if keep_size is True else keep_size
    if f is None:
        f = EDGE_FACTOR if keep_size else default_factor(estimate.params.reflectance.width,
                                                         estimate.params.reflectance.height)
    f = int(f)
    if len(captures) != len(estimate.geometry):
        raise InputError(f"{len(captures)} capture(s) for an estimate of {len(estimate.geometry)} capture(s)")
    tex0 = estimate.params.reflectance
    H, W = tex0.height, tex0.width
    K = estimate.texel_x.shape[-1]
    if estimate.texel_x.shape[:2] != (H, W):
        raise InputError(f"the texture ({W}×{H}) is not the classical estimate's ({estimate.texel_x.shape[1]}×"
                         f"{estimate.texel_x.shape[0]} texels): reconstruct the edges of the classical texture")
    seen = np.asarray(tex0.seen, float)
    seen_mask = seen > 0
    tx = np.asarray(estimate.texel_x, float)
    tv = np.asarray(estimate.texel_var, float)
    boundary = boundary_texels(tx, tv, seen_mask, dilate=BOUNDARY_DILATE) & (seen >= SEEN_MIN)

    # labels of the non-boundary texels: nearest colour cluster in log band values
    centres = np.log(np.maximum(np.asarray(estimate.colours, float), 1e-300))
    valid = seen_mask & np.all(np.isfinite(tx), axis=-1) & np.all(tx > 0, axis=-1)
    logt = np.log(np.where(valid[..., None], tx, 1.0))
    lab = np.zeros((H, W), int)
    best = np.full((H, W), np.inf)
    for i, ctr in enumerate(centres):                      # one cluster at a time (memory: H·W, not H·W·C·K)
        d2 = np.sum((logt - ctr) ** 2, axis=-1)
        lab = np.where(d2 < best, i, lab)
        best = np.minimum(best, d2)
    interior = valid & ~boundary
    lab_all = np.where(valid, lab, -1)
    lab = np.where(interior, lab, -1)
    # texel noise standard deviations: for a thin feature the window's texel farthest from its main colour (RMS over
    # bands in these units) names the feature's colour
    sd = np.sqrt(np.where(valid[..., None], np.maximum(tv, 1e-300), np.inf))

    # pixels: body values, variances, footprints in fine texel coordinates -------------------------------------
    a_n, b_n = estimate.noise
    fine = (W * f, H * f)
    # only the pixels whose centre lies near a boundary texel enter any fit
    R = NEIGHBOURHOOD_TEXELS
    near = binary_dilation(boundary, structure=np.ones((3, 3), bool), iterations=R + 1) if boundary.any() \
        else boundary
    xs, vs, Xs, Ys, cen = [], [], [], [], []
    for c, (g, rows) in enumerate(zip(estimate.geometry, estimate.rows)):
        s_ = int(round(math.sqrt(g.num_subsamples)))
        uvc = g.uv[rows][:, (s_ * s_) // 2, :]
        cx = np.clip(np.round(uvc[:, 0] * W - 0.5).astype(int), 0, W - 1)
        cy = np.clip(np.round(uvc[:, 1] * H - 0.5).astype(int), 0, H - 1)
        A = ModelWeights(g, rows).body()
        good = (A > 0.02 * float(np.max(A))) & near[cy, cx]
        m = np.asarray(captures[c], float)[g.pixels[rows, 0], g.pixels[rows, 1]]
        x = np.asarray(estimate.pixel_x[c], float)
        var = (a_n * np.maximum(m, 0.0) + b_n) / np.maximum(A, 1e-300)[:, None] ** 2
        good &= np.all(np.isfinite(x), axis=1)
        Xf, Yf, ctr = _footprint_grid(g, rows[good], fine, FOOTPRINT_POINTS)
        xs.append(x[good]), vs.append(np.maximum(var[good], 1e-300)), Xs.append(Xf), Ys.append(Yf)
        cen.append((ctr + 0.5) / f - 0.5)                   # classical texel coordinates
    x_pix, v_pix = np.concatenate(xs), np.concatenate(vs)
    X_pix, Y_pix, centre = np.concatenate(Xs), np.concatenate(Ys), np.concatenate(cen)
    tree = cKDTree(centre) if len(centre) else None

    values0 = np.asarray(tex0.values, np.float64)
    out_values = values0.copy() if keep_size else _upsample(values0, f)
    tx_fine = _upsample(np.where(valid[..., None], tx, 0.0), f).astype(np.float64)
    accepted = np.zeros((H, W), bool)
    widths, chi_cl_sum, chi_e_sum = [], 0.0, 0.0
    blocks = {}

    margin = 1
    side = f * (2 * (R + margin) + 1)
    # sub-points of the box's fine texels, in classical texel coordinates relative to the centre texel
    sp = max(2, _SUBPOINTS // f)
    o = (np.arange(sp) + 0.5) / sp - 0.5                                           # within a fine texel
    fi = np.arange(side)
    fx, fy = np.meshgrid(fi, fi)                                                  # [row = y, col = x]
    ox, oy = np.meshgrid(o, o)
    qx = (fx.ravel()[:, None] + ox.ravel()[None, :] + 0.5) / f - 0.5 - (R + margin)
    qy = (fy.ravel()[:, None] + oy.ravel()[None, :] + 0.5) / f - 0.5 - (R + margin)
    q_sub = np.stack([qx, qy], axis=-1)                                            # (side², sp², 2)
    q_cen = np.stack([(fx.ravel() + 0.5) / f - 0.5 - (R + margin), (fy.ravel() + 0.5) / f - 0.5 - (R + margin)],
                     axis=-1)                                                      # (side², 2)
    own = (np.abs(q_cen[:, 0]) < 0.5) & (np.abs(q_cen[:, 1]) < 0.5)                # b's own fine texels

    cand = np.argwhere(boundary) if tree is not None else np.zeros((0, 2), int)
    fitted = strips = junction_fitted = junction_accepted = 0
    for start in range(0, len(cand), _CHUNK):
        chunk = cand[start:start + _CHUNK]
        jobs, strip_jobs, jjobs = [], [], []
        for by, bx in chunk:
            y0, y1 = max(by - COLOUR_RADIUS, 0), min(by + COLOUR_RADIUS + 1, H)
            x0, x1 = max(bx - COLOUR_RADIUS, 0), min(bx + COLOUR_RADIUS + 1, W)
            win = lab[y0:y1, x0:x1]
            counts = np.bincount(win[win >= 0].ravel(), minlength=len(centres))
            order = np.argsort(counts)[::-1]
            if counts[order[0]] == 0:
                continue
            l1 = order[0]
            sel1 = win == l1
            jy0, jy1 = max(by - JUNCTION_COLOUR_RADIUS, 0), min(by + JUNCTION_COLOUR_RADIUS + 1, H)
            jx0, jx1 = max(bx - JUNCTION_COLOUR_RADIUS, 0), min(bx + JUNCTION_COLOUR_RADIUS + 1, W)
            jwin = lab[jy0:jy1, jx0:jx1]
            jcounts = np.bincount(jwin[jwin >= 0].ravel(), minlength=len(centres))
            labels = [int(l) for l in np.argsort(jcounts)[::-1][:JUNCTION_MAX_COLOURS]
                      if jcounts[l] >= MIN_COLOUR_TEXELS]
            C1 = np.median(tx[y0:y1, x0:x1][sel1], axis=0)
            S1 = np.median(values0[y0:y1, x0:x1][sel1], axis=0)
            edge_colour = len(order) >= 2 and counts[order[1]] >= MIN_COLOUR_TEXELS
            # a thin feature (THIN_FEATURES): its own colour has no interior texels; it is named by the window's
            # texel farthest from C₁ (noise units), and held by the window's texels of that texel's colour
            dist = np.sqrt(np.mean(((tx[y0:y1, x0:x1] - C1) / sd[y0:y1, x0:x1]) ** 2, axis=-1))
            dist = np.where(lab_all[y0:y1, x0:x1] >= 0, np.nan_to_num(dist), -1.0)
            l3 = lab_all[y0:y1, x0:x1].ravel()[int(np.argmax(dist))]
            # (not where that colour is the second region's: a boundary between two regions is the edge's)
            thin_colour = (THIN_FEATURES and l3 >= 0 and l3 != l1 and float(np.max(dist)) > 3.0
                           and not (edge_colour and l3 == order[1]))
            if not edge_colour and not thin_colour:
                continue
            pix = tree.query_ball_point([bx, by], r=R + 0.5, p=np.inf)
            if len(pix) < 6:
                continue
            pix = np.asarray(pix)
            origin = np.array([f * (bx - R - margin), f * (by - R - margin)], float)
            if origin[0] < 0 or origin[1] < 0 or origin[0] + side > fine[0] or origin[1] + side > fine[1]:
                continue                                       # at the texture's border (the u seam): not fitted
            Fb = _local_operator(X_pix[pix], Y_pix[pix], origin, side)
            box_x = tx_fine[int(origin[1]):int(origin[1]) + side, int(origin[0]):int(origin[0]) + side].reshape(-1, K)
            if edge_colour:
                sel2 = win == order[1]
                C2 = np.median(tx[y0:y1, x0:x1][sel2], axis=0)
                S2 = np.median(values0[y0:y1, x0:x1][sel2], axis=0)
                jobs.append((by, bx, pix, Fb, C1, C2, S1, S2, box_x))
                if JUNCTIONS and len(labels) >= 3:
                    # step 3c: the colours of a junction, and the classical texels' nearest colour around b (to start)
                    Cs = np.stack([np.median(tx[jy0:jy1, jx0:jx1][jwin == l], axis=0) for l in labels])
                    Ss = np.stack([np.median(values0[jy0:jy1, jx0:jx1][jwin == l], axis=0) for l in labels])
                    jjobs.append((len(jobs) - 1, Cs, Ss, _nearest_colour_votes(tx, valid, Cs, by, bx)))
            if thin_colour:
                sel3 = lab_all[y0:y1, x0:x1] == l3
                C3 = np.median(tx[y0:y1, x0:x1][sel3], axis=0)
                S3 = np.median(values0[y0:y1, x0:x1][sel3], axis=0)
                strip_jobs.append((by, bx, pix, Fb, C1, C3, S1, S3, box_x))
        if not jobs and not strip_jobs:
            continue
        # per boundary texel the better of its edge and its strip (Akaike: a strip has one parameter more)
        best = {}
        for kind, todo in (("edge", jobs), ("strip", strip_jobs)):
            if not todo:
                continue
            res = _fit_chunk(todo, x_pix, v_pix, q_sub, q_cen, strip=kind == "strip")
            for job, r in zip(todo, res):
                score = r[3] + (2.0 if kind == "strip" else 0.0)
                key = (job[0], job[1])
                if key not in best or score < best[key][0]:
                    best[key] = (score, job, r, kind)
        jres = {}
        if jjobs:
            for (i, Cs, Ss, _), r in zip(jjobs, _fit_junction_chunk(jobs, jjobs, x_pix, v_pix, q_sub)):
                jres[(jobs[i][0], jobs[i][1])] = (Ss,) + r
                junction_fitted += math.isfinite(r[5])      # not where the start found fewer than three colours
        fitted += len(best)
        for _, (by, bx, pix, Fb, C1, C2, S1, S2, box_x), model, kind in best.values():
            chosen = _decide(S1, S2, model, kind, jres.get((by, bx)), q_sub[own])
            if chosen is None:
                continue
            kind, block, chi, w = chosen
            accepted[by, bx] = True
            chi_cl_sum += model[4]
            chi_e_sum += chi
            widths.append(w)
            strips += kind == "strip"
            junction_accepted += kind == "junction"
            if keep_size:                              # the fine texels' area average: the texel's coverage
                out_values[by, bx] = block.mean(axis=0)
                if keep_size == "lsq":                 # replaced by the least-squares values below
                    blocks[(by, bx)] = block.reshape(f, f, -1)
            else:
                out_values[f * by:f * by + f, f * bx:f * bx + f] = block.reshape(f, f, -1)
        if progress:
            progress(min(1.0, (start + len(chunk)) / max(len(cand), 1)), f"edges {start + len(chunk)}/{len(cand)}")

    if keep_size == "lsq" and accepted.any():
        out_values = _antialias_lsq(values0, accepted, blocks, f)
    written = 1 if keep_size else f
    if accepted.any():
        seen_out = np.repeat(np.repeat(seen, written, axis=0), written, axis=1)
        texture = ReflectanceTexture(tex0.wavelengths_nm, np.clip(out_values, 0.0, 1.0), seen_out,
                                     name="reflectance texture with reconstructed edges")
    else:
        texture = tex0                                 # nothing sharp: the texture as it was, at its own size
    return EdgeResult(base_texture=tex0, texture=texture, boundary_texels=int(boundary.sum()), fitted_texels=int(fitted),
                      accepted_texels=int(accepted.sum()), strip_texels=int(strips),
                      chi2={"classical": chi_cl_sum, "edge": chi_e_sum},
                      width_median=float(np.median(widths)) if widths else math.nan, accepted=accepted, factor=f,
                      written_factor=written, written_as=keep_size or "fine", junction_fitted=int(junction_fitted),
                      junction_accepted=int(junction_accepted), seconds=time.perf_counter() - t_start)


def apply_edge_reconstruction(result, captures, camera, *, progress=None, **options):
    """``result`` with the sharp boundaries of its texture reconstructed (:func:`reconstruct_edges`).

    When ``result`` already has reconstructed edges (``result.edges``), they are made again from the texture they
    were made on (``result.edges.base_texture``). The edges are always fitted on a raster :data:`EDGE_FACTOR`
    times finer than the classical one; the texture written is that raster, unless its size was given
    (``estimate_texture``'s ``texture_size``: the size asked for is the size written) or the finer raster would
    pass :data:`.texture.MAX_TEXTURE_SIZE` a side — then it keeps the classical size, the accepted texels the
    least-squares bilinear approximation of the finer raster (``keep_size``, module docstring step 5b). ``factor`` and ``keep_size`` in ``options`` override this.
    ``captures`` are those the estimate was made from; the interreflected light that its indirect-light correction
    subtracted (``result.indirect_light``) is subtracted from them here too.
    ``params.reflectance`` becomes the new texture (unchanged when no edge is accepted), ``result.edges`` the
    :class:`EdgeResult`; ``diagnostics["edge_reconstruction"]`` holds its summary, ``diagnostics["texture_size"]``
    and ``["texels_seen"]`` describe the texture written, and ``timings["edges"]`` the time.
    """
    def report(fraction, message):
        if progress:
            progress("edges", fraction, message)

    if result.edges is not None:
        result.params.reflectance = result.edges.base_texture
    if "keep_size" not in options and "factor" not in options:
        base = result.params.reflectance
        if result.diagnostics.get("texture_size_given") or default_factor(base.width, base.height) < EDGE_FACTOR:
            options["keep_size"] = True
    from .texture import direct_captures

    # the edges are fitted through the direct-light model: to the captures minus the interreflected light that
    # the estimate's indirect-light correction subtracted, if any
    edges = reconstruct_edges(result, direct_captures(result, captures), camera, progress=report, **options)
    result.params.reflectance = edges.texture
    result.edges = edges
    t = edges.texture
    result.diagnostics["edge_reconstruction"] = edges.summary()
    result.diagnostics["texture_size"] = [t.width, t.height]
    result.diagnostics["texels_seen"] = int(np.count_nonzero(np.asarray(t.seen) > 0))
    result.timings["edges"] = edges.seconds
    result.timings["total"] = result.timings.get("total", 0.0) + edges.seconds
    return result


def _bilinear_weights(X, Y, W, H):
    """Indices (P, 4) into a W × H raster (flattened, row-major) and weights (P, 4) of bilinear interpolation at
    texel coordinates X, Y (texel centres at integers; clamped at the borders)."""
    x0, y0 = np.floor(X), np.floor(Y)
    tx, ty = X - x0, Y - y0
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    idx, wt = [], []
    for dx, wx in ((0, 1.0 - tx), (1, tx)):
        for dy, wy in ((0, 1.0 - ty), (1, ty)):
            idx.append(np.clip(y0 + dy, 0, H - 1) * W + np.clip(x0 + dx, 0, W - 1))
            wt.append(wx * wy)
    return np.stack(idx, axis=1), np.stack(wt, axis=1)


def _antialias_lsq(values0, accepted, blocks, f, n=4):
    """The classical raster whose accepted texels are chosen so that its bilinear field is the least-squares
    approximation (over the texels around them, n × n points per texel) of the f× finer raster's bilinear field
    (the accepted texels' fitted fine blocks, elsewhere the classical texels upsampled); other texels keep their
    classical values."""
    from scipy.ndimage import binary_dilation
    from scipy.sparse import csr_matrix, diags
    from scipy.sparse.linalg import splu

    H, W, C = values0.shape
    region = binary_dilation(accepted, structure=np.ones((3, 3), bool))
    ty, tx = np.nonzero(region)
    o = (np.arange(n) + 0.5) / n - 0.5
    oy, ox = [a.ravel() for a in np.meshgrid(o, o, indexing="ij")]
    X = (tx[:, None] + ox[None, :]).ravel()
    Y = (ty[:, None] + oy[None, :]).ravel()
    P = len(X)
    rows = np.repeat(np.arange(P), 4)
    # the fine raster's bilinear operator at the points, on the fine texels it reaches (sparse: memory)
    fidx, fw = _bilinear_weights((X + 0.5) * f - 0.5, (Y + 0.5) * f - 0.5, W * f, H * f)
    uniq, inv = np.unique(fidx.ravel(), return_inverse=True)
    Bf = csr_matrix((fw.ravel(), (rows, inv.ravel())), shape=(P, uniq.size))
    fy, fx = np.divmod(uniq, W * f)
    up_idx, up_w = _bilinear_weights((fx + 0.5) / f - 0.5, (fy + 0.5) / f - 0.5, W, H)
    flat = values0.reshape(-1, C)
    fine_vals = np.einsum("uk,ukc->uc", up_w, flat[up_idx])          # the classical texels upsampled
    parent_y, parent_x = fy // f, fx // f
    for j in np.flatnonzero(accepted[parent_y, parent_x]):
        fine_vals[j] = blocks[(int(parent_y[j]), int(parent_x[j]))][fy[j] % f, fx[j] % f]
    # the classical raster's bilinear operator at the points, split into the free (accepted) and fixed texels
    cidx, cw = _bilinear_weights(X, Y, W, H)
    Bc = csr_matrix((cw.ravel(), (rows, cidx.ravel())), shape=(P, H * W)).tocsc()
    free = np.flatnonzero(accepted.ravel())
    fixed = np.ones(H * W)
    fixed[free] = 0.0
    B = Bc[:, free]
    Bt = B.T.tocsr()
    rhs = (Bt @ Bf) @ fine_vals - (Bt @ (Bc @ diags(fixed))) @ flat
    x = splu((Bt @ B).tocsc()).solve(np.asarray(rhs))
    out = values0.copy()
    out.reshape(-1, C)[free] = x
    return out


def _upsample(values, f):
    """(H, W, C) → (fH, fW, C) float32: the values sampled bilinearly at the fine texels' centres (edges clamped),
    separably (rows, then columns)."""
    values = np.asarray(values, np.float32)
    if f == 1:
        return values.copy()

    def along(a, axis):
        n = a.shape[axis]
        t = (np.arange(n * f) + 0.5) / f - 0.5
        i0 = np.clip(np.floor(t).astype(int), 0, n - 1)
        i1 = np.minimum(i0 + 1, n - 1)
        w = np.clip(t - i0, 0.0, 1.0).astype(np.float32)
        shape = [1] * a.ndim
        shape[axis] = -1
        w = w.reshape(shape)
        out = np.take(a, i0, axis=axis)                        # in place: a₀ (1 − w) + a₁ w, fewer temporaries
        out *= 1 - w
        hi = np.take(a, i1, axis=axis)
        hi *= w
        out += hi
        return out

    return along(along(values, 0), 1)


def _fit_chunk(jobs, x_pix, v_pix, q_sub, q_cen, *, strip=False):
    """(θ, d, w, χ²_model, χ²_classical, h) per job, fitted together (padded to the largest neighbourhood): a
    straight edge (h NaN), or with ``strip`` a strip of C₂ on C₁ (:func:`strip_coverage`)."""
    from scipy.sparse import csr_matrix

    nb = len(jobs)
    P = max(len(j[2]) for j in jobs)
    T = q_sub.shape[0]
    # the footprint weights of all jobs as one block-diagonal sparse matrix (nb·P, nb·T): a pixel's footprint
    # reaches a few tens of the box's T fine texels, so a dense (nb, P, T) product would be mostly zeros
    f_rows, f_cols, f_vals = [], [], []
    a = np.zeros((nb, P))
    h = np.zeros((nb, P))
    chi_orth = np.zeros(nb)
    chi_c = np.zeros(nb)
    a_cl = np.zeros((nb, T))
    for i, (_, _, pix, Fb, C1, C2, _, _, box_x) in enumerate(jobs):
        n = len(pix)
        x, v = x_pix[pix], v_pix[pix]
        D = C2 - C1
        hp = np.sum(D ** 2 / v, axis=1)
        ap = np.sum(D * (x - C1) / v, axis=1) / np.maximum(hp, 1e-300)
        orth = x - C1 - ap[:, None] * D
        chi_orth[i] = float(np.sum(orth ** 2 / v))
        pred_c = Fb @ box_x
        # the classical texels through the same footprint weights (a pixel's weights outside the box are
        # dropped for both models; rows are renormalised)
        rs = np.maximum(Fb.sum(axis=1, keepdims=True), 1e-12)
        chi_c[i] = float(np.sum((x - pred_c / rs) ** 2 / v))
        rr, cc = np.nonzero(Fb)
        f_rows.append(rr + i * P), f_cols.append(cc + i * T), f_vals.append((Fb / rs)[rr, cc])
        a[i, :n], h[i, :n] = ap, hp
        # the classical texels' mixing fraction (for the initial direction)
        dd = float(D @ D)
        a_cl[i] = (box_x - C1) @ D / max(dd, 1e-300)

    # single precision for the strip: its many fits are memory-bound
    f_dtype = np.float32 if strip else np.float64
    Fs = csr_matrix((np.concatenate(f_vals).astype(f_dtype), (np.concatenate(f_rows), np.concatenate(f_cols))),
                    shape=(nb * P, nb * T))
    if strip:
        q_sub = q_sub.astype(np.float32)

    def coverage(p):
        if strip:
            return _strip_parts(q_sub, p)[0]
        return edge_coverage(q_sub, p[:, 0], p[:, 1], np.exp(p[:, 2]))

    def loss(p):
        pred = (Fs @ coverage(p).ravel()).reshape(nb, P).astype(float)
        r = a - pred
        np.square(r, out=r)
        r *= h
        return np.sum(r, axis=1), pred

    am = np.clip(a_cl, 0, 1)
    if strip:
        # initial direction: the strip's normal is the minor axis of the classical fraction's second moments about
        # its centroid (a strip spreads along itself); its centre the centroid's offset along the normal
        wsum = np.maximum(am.sum(axis=1), 1e-12)
        mx, my = (am @ q_cen[:, 0]) / wsum, (am @ q_cen[:, 1]) / wsum
        dx, dy = q_cen[None, :, 0] - mx[:, None], q_cen[None, :, 1] - my[:, None]
        cxx, cyy, cxy = (am * dx * dx).sum(1) / wsum, (am * dy * dy).sum(1) / wsum, (am * dx * dy).sum(1) / wsum
        theta = 0.5 * np.arctan2(2 * cxy, cxx - cyy) + 0.5 * math.pi         # the minor axis
        dc0 = mx * np.cos(theta) + my * np.sin(theta)
        starts = [np.stack([theta, dc0, np.full(nb, math.log(hh)), np.full(nb, math.log(0.5))], 1)
                  for hh in (0.5, 1.0, 1.5, 2.0)]
        lo = np.array([-np.inf, -3.0, math.log(MIN_STRIP_HALF_WIDTH), math.log(MIN_WIDTH)])
        hi = np.array([np.inf, 3.0, math.log(NEIGHBOURHOOD_TEXELS), math.log(MAX_WIDTH)])
    else:
        # initial direction: from the classical fraction's first moment over the box, towards C₂
        dm = am - am.mean(axis=1, keepdims=True)
        theta = np.arctan2(dm @ q_cen[:, 1], dm @ q_cen[:, 0])
        starts = [np.stack([theta + dt, np.full(nb, d0), np.full(nb, math.log(0.5))], 1)
                  for dt in (-0.35, 0.0, 0.35) for d0 in np.linspace(-2.0, 2.0, 9)]
        lo = np.array([-np.inf, -3.0, math.log(MIN_WIDTH)])
        hi = np.array([np.inf, 3.0, math.log(MAX_WIDTH)])
    best_l, p = np.full(nb, np.inf), None
    for q in starts:
        l, _ = loss(q)
        if p is None:
            p = q.copy()
        better = l < best_l
        best_l[better], p[better] = l[better], q[better]
    p = np.clip(p, lo, hi)
    npar = p.shape[1]
    lam = np.full(nb, 1e-2)
    cur, pred0 = loss(p)
    eps = 1e-3
    for _ in range(LM_ITERATIONS):
        if strip:                                    # the strip's Jacobian in closed form (_strip_jacobian)
            _, Jc = _strip_jacobian(q_sub, p)
            J = (Fs @ Jc.reshape(nb * T, -1)).reshape(nb, P, -1).astype(float)
        else:                                        # the edge's by forward differences
            J = np.zeros((nb, P, npar))
            for k in range(npar):
                q = p.copy()
                q[:, k] += eps
                _, pk = loss(q)
                J[:, :, k] = (pk - pred0) / eps
        r = a - pred0
        JtJ = np.einsum("bpi,bp,bpj->bij", J, h, J)
        Jtr = np.einsum("bpi,bp,bp->bi", J, h, r)
        step = np.linalg.solve(JtJ + lam[:, None, None] * (np.einsum("bii->bi", JtJ)[:, :, None] * np.eye(npar)
                                                            + 1e-9 * np.eye(npar)), Jtr[:, :, None])[:, :, 0]
        new = np.clip(p + step, lo, hi)
        l_new, pred_new = loss(new)
        ok = l_new < cur
        p[ok], cur[ok], pred0[ok] = new[ok], l_new[ok], pred_new[ok]
        lam = np.where(ok, lam * 0.3, lam * 10.0)
    chi_e = cur + chi_orth
    w_col = 3 if strip else 2
    return [(float(p[i, 0]), float(p[i, 1]), float(math.exp(p[i, w_col])), float(chi_e[i]), float(chi_c[i]),
             float(math.exp(p[i, 2])) if strip else math.nan) for i in range(nb)]


def _nearest_colour_votes(tx, valid, Cs, by, bx):
    """The nearest of the colours ``Cs`` (L, K) (in log band values) of each classical texel of the
    (2V + 1)² box around (by, bx), V = :data:`JUNCTION_VOTE_RADIUS`, flattened row by row; −1 where a texel is
    outside the texture or not valid (``tx`` (H, W, K) band values, ``valid`` (H, W))."""
    H, W = valid.shape
    V = JUNCTION_VOTE_RADIUS
    ys, xs = np.mgrid[by - V:by + V + 1, bx - V:bx + V + 1]
    inside = (ys >= 0) & (ys < H) & (xs >= 0) & (xs < W)
    ysc, xsc = np.clip(ys, 0, H - 1), np.clip(xs, 0, W - 1)
    ok = inside & valid[ysc, xsc]
    lt = np.log(np.maximum(tx[ysc, xsc], 1e-300))
    d2 = np.sum((lt[:, :, None, :] - np.log(np.maximum(Cs, 1e-300))[None, None]) ** 2, axis=-1)
    return np.where(ok, np.argmin(d2, axis=-1), -1).ravel()


def _decide(S1, S2, model, kind, junction, q_own):
    """Step 4 for one boundary texel: ("edge", "strip" or "junction", its own fine texels' values (n_own, C), χ²,
    w), or None to keep the classical texels.

    ``model`` is :func:`_fit_chunk`'s (θ, d, w, χ²_model, χ²_classical, h) for the better of the texel's edge and
    strip (``kind``; for a strip S2 is the strip's colour); ``junction`` None or (S (L, C),
    :func:`_fit_junction_chunk`'s result). The edge or strip is used when χ²_model < ACCEPT_RATIO · χ²_classical and
    w < MAX_WIDTH; the junction when it passes the same test and beats the edge or strip by the Bayesian
    information criterion (χ²_junction + (5 − k) ln N < χ²_model, k = 3 parameters for an edge, 4 for a strip, N
    the fitted values), whether or not that model itself passed. ``q_own`` (n_own, S, 2): the texel's fine
    texels' sub-points (:func:`edge_coverage`)."""
    theta, d, w, chi_e, chi_c, hw = model
    if junction is not None:
        Ss, t1, d1, t2, d2, wj, chi_j, sigma, n_values = junction
        extra = 5 - (4 if kind == "strip" else 3)
        if (chi_j < ACCEPT_RATIO * chi_c and wj < MAX_WIDTH * 0.999
                and chi_j + extra * math.log(max(n_values, 2.0)) < chi_e):
            cov = junction_coverage(q_own, *(np.array([v]) for v in (t1, d1, t2, d2, wj)))[0]
            return "junction", cov @ np.asarray(Ss)[sigma], chi_j, wj
    if chi_e < ACCEPT_RATIO * chi_c and w < MAX_WIDTH * 0.999:
        if kind == "strip":
            cov = strip_coverage(q_own, np.array([theta]), np.array([d]), np.array([hw]), np.array([w]))[0]
        else:
            cov = edge_coverage(q_own, np.array([theta]), np.array([d]), np.array([w]))[0]
        return kind, S1[None, :] + cov[:, None] * (S2 - S1)[None, :], chi_e, w
    return None


def _junction_candidates():
    """Starting geometries of the junction fit: (θ₁, d₁, θ₂, d₂) rows — θ₁ every 30°, the second line 60°, 90° or
    120° from it, each line's offset on a 1-texel grid within ±4 texels (the vote box's half side is 5)."""
    rows = []
    for t1 in np.radians(np.arange(0, 180, 30)):
        for dt in np.radians((60.0, 90.0, 120.0)):
            for d1 in np.arange(-4.0, 4.01, 1.0):
                for d2 in np.arange(-4.0, 4.01, 1.0):
                    rows.append((t1, d1, t1 + dt, d2))
    return np.array(rows)


@functools.lru_cache(maxsize=4)
def _junction_start_set(V):
    """The candidates of :func:`_junction_candidates`, the vote box's texel offsets (Tv, 2) within ±``V`` and the
    quadrant-membership matrix (4N, Tv) of every candidate: constant, so built once per vote radius (read-only)."""
    cands = _junction_candidates()
    gy, gx = np.mgrid[-V:V + 1, -V:V + 1]
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1).astype(float)
    side1 = (pts[None, :, 0] * np.cos(cands[:, 0:1]) + pts[None, :, 1] * np.sin(cands[:, 0:1]) - cands[:, 1:2]) > 0
    side2 = (pts[None, :, 0] * np.cos(cands[:, 2:3]) + pts[None, :, 1] * np.sin(cands[:, 2:3]) - cands[:, 3:4]) > 0
    quad = 2 * side1.astype(int) + side2.astype(int)                                  # (N, Tv)
    M = np.concatenate([(quad == k) for k in range(4)], axis=0).astype(float)          # (4N, Tv)
    for a in (cands, pts, M):
        a.setflags(write=False)
    return cands, pts, M


def _fit_junction_chunk(jobs, jjobs, x_pix, v_pix, q_sub):
    """Step 3c: two crossing ramps (θ₁, d₁, θ₂, d₂, w) with a colour per quadrant, per junction job, fitted to the
    pixels' body values in all bands (noise-weighted). The quadrants' colours and the start come from the
    classical texels' nearest colours around the texel (the candidate of :func:`_junction_candidates` whose
    quadrants hold the fewest texels of another colour than their majority); Levenberg–Marquardt then fits the
    geometry with those colours held. Returns (θ₁, d₁, θ₂, d₂, w, χ², quadrant colours (4,), values) per job;
    where the quadrants' colours are fewer than three (a two-colour boundary) the start is returned unfitted, with
    χ² = +inf."""
    nb = len(jjobs)
    T = q_sub.shape[0]
    K = x_pix.shape[1]
    Lmax = max(len(Cs) for _, Cs, _, _ in jjobs)
    # the start: label votes of the classical texels around b, for every candidate geometry at once
    cands, pts, M = _junction_start_set(JUNCTION_VOTE_RADIUS)
    onehot = np.zeros((pts.shape[0], nb, Lmax))
    for j, (_, _, _, vote) in enumerate(jjobs):
        okv = vote >= 0
        onehot[np.flatnonzero(okv), j, vote[okv]] = 1.0
    counts = (M @ onehot.reshape(pts.shape[0], -1)).reshape(4, len(cands), nb, Lmax)
    score = counts.max(axis=-1).sum(axis=0)                                           # (N, nb)
    best = np.argmax(score, axis=0)
    sigma = np.argmax(counts[:, best, np.arange(nb), :], axis=-1).T                    # (nb, 4)
    p0 = np.concatenate([cands[best], np.full((nb, 1), math.log(0.5))], axis=1)
    few = np.array([len(np.unique(sg)) < 3 for sg in sigma])
    out = [(*(float(v) for v in p0[j, :4]), 0.5, math.inf, sigma[j].copy(), 0.0) for j in range(nb)]
    keep = np.flatnonzero(~few)                     # fewer than three colours: a two-colour boundary, not fitted
    if keep.size == 0:
        return out
    p = p0[keep]
    sigma_k = sigma[keep]
    jj = [jjobs[j] for j in keep]
    nb = len(jj)
    P = max(len(jobs[i][2]) for i, *_ in jj)

    Fm = np.zeros((nb, P, T))
    x = np.zeros((nb, P, K))
    wgt = np.zeros((nb, P, K))
    Cq = np.zeros((nb, 4, K))
    nval = np.zeros(nb)
    for j, (i, Cs, _, _) in enumerate(jj):
        pix, Fb = jobs[i][2], jobs[i][3]
        n = len(pix)
        rs = np.maximum(Fb.sum(axis=1, keepdims=True), 1e-12)
        Fm[j, :n] = Fb / rs
        x[j, :n] = x_pix[pix]
        wgt[j, :n] = 1.0 / v_pix[pix]
        Cq[j] = Cs[np.minimum(sigma_k[j], len(Cs) - 1)]
        nval[j] = n * K

    def predict(q):
        c = junction_coverage(q_sub, q[:, 0], q[:, 1], q[:, 2], q[:, 3], np.exp(q[:, 4]))   # (nb, T, 4)
        return np.matmul(np.matmul(Fm, c), Cq)                                            # (nb, P, K)

    def chi2(pred):
        return np.sum(wgt * (x - pred) ** 2, axis=(1, 2))

    lo = np.array([-np.inf, -5.0, -np.inf, -5.0, math.log(MIN_WIDTH)])
    hi = np.array([np.inf, 5.0, np.inf, 5.0, math.log(MAX_WIDTH)])
    lam = np.full(nb, 1e-2)
    pred0 = predict(p)
    cur = chi2(pred0)
    eps = 1e-3
    sw = np.sqrt(wgt)
    for _ in range(LM_ITERATIONS):
        J = np.zeros((nb, P * K, 5))
        for k in range(5):
            q = p.copy()
            q[:, k] += eps
            J[:, :, k] = ((predict(q) - pred0) * sw).reshape(nb, -1) / eps
        r = ((x - pred0) * sw).reshape(nb, -1)
        JtJ = np.einsum("bpi,bpj->bij", J, J)
        Jtr = np.einsum("bpi,bp->bi", J, r)
        step = np.linalg.solve(JtJ + lam[:, None, None] * (np.einsum("bii->bi", JtJ)[:, :, None] * np.eye(5)
                                                            + 1e-9 * np.eye(5)), Jtr[:, :, None])[:, :, 0]
        new = np.clip(p + step, lo, hi)
        pred_new = predict(new)
        l_new = chi2(pred_new)
        ok = l_new < cur
        p[ok], cur[ok], pred0[ok] = new[ok], l_new[ok], pred_new[ok]
        lam = np.where(ok, lam * 0.3, lam * 10.0)
    for j, k in enumerate(keep):
        out[k] = (float(p[j, 0]), float(p[j, 1]), float(p[j, 2]), float(p[j, 3]), float(math.exp(p[j, 4])),
                  float(cur[j]), sigma[k].copy(), float(nval[j]))
    return out
