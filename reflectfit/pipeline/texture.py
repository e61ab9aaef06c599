"""Estimation of a reflectance texture: a spatially varying S(λ) under one clear coat, from multi-band capture(s).

Defines :class:`TextureEstimate`, :func:`estimate_texture`, :func:`texture_size_for` and the constants of the
method. The object must have UV coordinates (SPEC §7); α·S(λ) varies over its surface, while E(λ), β, γ and n are
single values (one clear coat, one light).

Method
------
For a fitted pixel p of capture c, eq. (1) averaged over the pixel and integrated against band k is

    m_pk = A_p x_pk + B_p(γ, n) y_k,     x_pk = α ∫ E S_p c_k dλ,   y_k = β ∫ E c_k dλ,

with A_p, B_p the plugin's own body and interface weights (:class:`.geometric.ModelWeights`, the same as the
uniform fit). With one x per pixel the model is not identified, so the geometric stage groups pixels:

1. **segments** — the pixels are cut into image blocks of :data:`BLOCK_PX` × :data:`BLOCK_PX` pixels; after the
   first fit each block is further cut by body colour (step 3), so that a segment holds one colour. Each segment
   s has its own body band values x_s; y, γ (and n) are shared. The affine bodies take a share of the lobe that
   depends on where the block edges cross it, so the fit is made on every shift of the block grid in
   :data:`BLOCK_SHIFTS` (cycle spinning) and the median γ kept; every grid is solved again at that γ, y is their
   median per band, and the fit of the shift nearest the median γ gives the bodies, segments and weights that
   follow; the body colours of step 3 are found once from that consensus and cut every grid alike.
2. **variable projection** — for fixed (γ, n) the model is linear in (x_s, y) for each band; x_s are eliminated in
   closed form (Schur complement: y_k = [Σ B m − Σ_s (Σ_s AB)(Σ_s Am)/Σ_s A²] / [Σ B² − Σ_s (Σ_s AB)²/Σ_s A²]) and
   the projected residual is minimised over log γ (a grid, then a bounded scalar search), and over (log γ, n)
   when the highlights span ≥ :data:`~.geometric.MIN_THETA_Q_SPAN_DEG` of θQ, as in :mod:`.geometric`.
   Segments the model does not explain (a colour boundary inside a block, a blend) are down-weighted by
   iteratively reweighted least squares: weight min(1, :data:`ROBUST_CHI2` / χ²_s), χ²_s the segment's mean
   squared residual in units of the noise model (step 4).
   2b. **level fit** — the same fit with one constant body per chromaticity cluster of the whole surface
   (:func:`_level_fit`), where a wide lobe shows as a level excess over its region's body; its γ, n, y are used
   when the block fit finds no highlight or the body under the highlight is neutral (band-space angle to y at
   most :data:`NEUTRAL_BODY_DEG` by both fits: the level fit's constant bodies are biased on a smooth blend and
   alone would call it neutral; with several captures the largest angle over the captures' highlights, since
   one highlight on a chromatic body is seen by the blocks).
   2c. **region fit** — the same fit with one constant body per *region*: connected pixels whose log body ratios
   log(m/A) agree with their neighbours' within noise (a χ² test over the bands at tail :data:`REGION_EDGE_P`,
   each band's noise scale calibrated on the neighbour differences themselves), pixels on a colour edge (whose two
   neighbours along a row or column disagree) cut out (:func:`_region_segments`, :func:`_region_fit`). A lobe
   much wider than a block — a flat object's, ≈ 100 pixels on a 256×192 tile — changes m/A little from pixel to
   pixel and stays inside its region, which sees it against its own body outside it; the blocks' affine bodies
   take such a lobe whole. Once it decides, and the block fit had found a highlight, the regions are grown again
   on m less the block fit's interface (growing a sphere's steep lobe on the raw values cuts pixels out by their
   noise, which biases y), and that fit is kept if it passes the χ² gate and determines γ better. It decides when
   its bodies explain the regions (median χ² per value at most
   :data:`REGION_MAX_CHI2` in the block fit's noise model; a smooth blend inside a region fails this) and either
   the block fit found no highlight, or its γ's standard error is :data:`REGION_SE_RATIO` times smaller than the
   block fit's. Its y then stands: steps 6b and 6c, which correct the block fit's y, are not run after it.
   2d. **a lobe must be a highlight** — a fit's lobe is refused when its y has a band below
   −:data:`INTERFACE_NEGATIVE_SHARE` of its largest (y_k = β∫E c_k ≥ 0), and a block or level fit's lobe when
   the region fit explains the image without a highlight and the regions grown again on m less that lobe find
   none either (a real lobe returns once its pixels are no longer regions of their own). With every lobe
   refused the capture is fitted without a highlight (γ, β undetermined; ``highlight_regions["refused"]`` says
   which and why).
3. **body colours** — with (γ, n, y) fixed, every pixel's body band values are x_p = (m_p − B_p y)/A_p: the
   dichromatic separation with the shared illuminant colour, which also holds for highlights on any body colour.
   Pixels are clustered by log x_p (k-means, :data:`MAX_COLOURS` clusters, then clusters closer than
   :data:`MERGE_SIGMA` pixel-noise standard deviations are merged); the clusters cut the blocks (step 1) and the
   fit is repeated once.
4. **noise model** — var(m_pk) = a m_pk + b (photon + read noise), a, b ≥ 0 fitted to the binned median squared
   residuals of the segment fit.
5. **texels** — each pixel's footprint in UV (its centre and the UV Jacobian from its 3×3 sub-samples, taken on
   one island where the pixel spans a UV seam, :func:`_pixel_uv_jacobian`) is covered by an n × n grid of
   points dense enough to hit every texel under it; a pixel gives its x_p to those texels in proportion to the
   points. A texel's x_t is the inverse-variance weighted mean of its pixels' (it can
   be deconvolved — each pixel sees the mean of the texels under its footprint, so pooling blurs a boundary over
   a pixel — by :data:`DECONV_ITERATIONS` SIRT iterations x_t ← x_t + pool(x_p − mean of x_t under p), Gilbert
   1972; off by default, see there); ``seen`` is the UV area those pixels cover in it over the texel's area, at
   most 1. The texture size follows the capture's footprint on the
   surface (:func:`texture_size_for`: :data:`TEXELS_PER_FOOTPRINT` texels per median pixel footprint along u and
   along v) or is given.
6. **denoising** (empirical Bayes in two levels, spatially local) — per merged colour cluster, with z_t = log x_t
   and N_t its noise variance:
   a. *local plane*: μ_t, the inverse-variance weighted plane (1, Δv, Δu) fitted to the *other* texels of the
      same cluster in the (2h+1) × (2h+1) texel window around t (h = :data:`DENOISE_HALF_WIDTH`; separable
      ``scipy.ndimage`` window sums of the weighted moments, a thousandth-texel² ridge on the slopes), and its
      variance V_t;
   b. *planes towards the cluster's mean*: the planes scatter about the cluster's robust mean μ_c by its smooth
      variation Σ_g plus V_t; Σ_g is their robust excess covariance (:func:`_robust_excess_cov`, less
      :data:`DENOISE_FLOOR` per principal direction) and each plane moves to its posterior mean
      μ̃_t = μ_c + Σ_g (Σ_g + V_t)⁻¹ (μ_t − μ_c), with posterior covariance Ṽ_t;
   c. *texels towards their plane*: d_t = z_t − μ̃_t scatters by the texel-scale variation Σ_c plus N_t + Ṽ_t;
      Σ_c is the robust excess covariance of d, and each texel moves to μ̃_t + (Σ_c + Ṽ_t)(Σ_c + Ṽ_t + N_t)⁻¹ d_t.
   A uniform region (Σ_g ≈ 0, Σ_c ≈ 0) thus gets its mean colour μ_c, also where a highlight's residue bends the
   planes locally; a smooth gradient — which k-means cuts into several clusters, each a band of the ramp — has
   Σ_g ≫ V_t and keeps its planes, which follow a ramp up to its curvature (shrinking towards the band's mean
   alone would pull each band flat); a texel far from its plane (χ² with K degrees of freedom above
   :data:`OUTLIER_CHI2`, e.g. on a boundary) keeps its value.
   (6b) Steps 5–6 alternate :data:`Y_ITERATIONS` times with y = Σ B (m − A x̂) / Σ B², x̂ each pixel's view of the
   denoised texels (:data:`GAMMA_FROM_TEXELS`: γ too is fitted to the highlights with that body in each pass; with
   several captures the texels under one capture's highlight are seen without it in another, with one the body
   under the highlight is the planes' prediction from the body around it); in these
   passes the planes leave out texels whose signal is more than :data:`DENOISE_INTERFACE_MAX` interface, so that
   the body under a highlight is predicted from the body around it rather than from values made with the current
   y.
   (6c′) Before the last pass, with one capture, γ is also fitted where no body colour reaches: the body colours
   round the highlight span a subspace of the band space, and in its complement only the lobe is left, whatever
   the body does under it (:func:`.texture_blend.gamma_perpendicular`). It is reported in the diagnostics only
   (averaging it with the texels' γ was tried and not merged: the comment above :data:`BLEND_INTERFACE`).
   (6c) On a smooth blend under the highlight those predictions are still biased (a blend texel keeps its own
   pixels' values). So before the last pass y is refitted on a window round the highlight with the body there a
   mixture of a few colours whose weights are harmonic in the image (:mod:`.texture_blend`), and that y is kept
   when several colours fit better than one (BIC) and the fit explains the window to within
   :data:`.texture_blend.BLEND_MAX_CHI2` noise variances per value (a sharp boundary through the highlight is
   not harmonic and keeps the alternation's y). With one capture only: with several (the light or the view
   moved), the texels under one capture's highlight are seen without it in another, so the alternation's
   prediction of their body is a measurement, and the blend's spatial model would only bias it (two captures of
   the smooth bench cases: E 0.14–0.79° without 6c, 0.35–7.50° with it).
   (6d) **γ's standard error** is the curvature of the chosen fit's cost combined in quadrature (in log γ) with
   how far the estimator's own γ fits disagree (:func:`gamma_stderr_terms`): the texel refit's movement from its
   first pass, a level or region fit's distance from the block grids' median, and the perpendicular fit's
   distance beyond its own standard error. The curvature alone measures the noise only.
7. **spectra** — E(λ) from y (:func:`reflectfit.spectral.illuminant.estimate_illuminant`, scaled as the uniform
   pipeline does);
   its 68 % interval is the envelope of the intervals of E from y and from the estimator's other estimates of y
   (the geometric fit's, the alternation's last, the harmonic blend's; :func:`_highlight_alternatives`), since a
   body varying under the highlight biases y beyond its noise. S(λ)
   per texel: the texel colours are quantised (k-means, :data:`SPECTRAL_CENTRES` centres in log x), the
   locally weighted Wiener estimate :func:`reflectfit.spectral.reflectance.estimate_reflectance` is made at each centre, and each
   texel's S is its centre's plus the global Wiener update C Gᵀ (G C Gᵀ + N)⁻¹ (x_t/α − G S_centre) with C the
   training reflectances' covariance (G = camera bands × E); clipped to 0..1. One α for the texture: the
   count-weighted geometric mean of the centres' scales, raised if needed so that max S ≤ 1 (400–700 nm).
8. **fill** — texels with ``seen`` = 0 keep ``seen`` = 0 and take m̄ + w(d) (x_n − m̄): x_n the spectrum of the
   nearest seen texel at distance d (Euclidean, texel units, ``scipy.ndimage.distance_transform_edt``; the u seam
   is not wrapped), m̄ the surface-area-weighted mean spectrum of the seen texels (each texel's area from its
   pixels' footprints on the surface), w(d) non-increasing from 1, exponential within distance bins with a fade
   length per bin (0 — the mean —, 1 … 1024 texels, or ∞ — the nearest texel) chosen per object by
   cross-validation on its own seen texels: a band along the seen/unseen boundary held out and predicted from the
   rest, in ΔE*ab² (:mod:`.texture_fill`).

9. **materials** (optional, ``materials=K``) — the texture is regularised towards K reflectances and per-texel
   mixing weights, :mod:`.texture_materials`.

**Uniform or textured** is not decided here: this pipeline always estimates a texture. ``reflectfit estimate``
and ``batch`` decide before it runs, from the uniform fit's residual against the capture's own noise
(:mod:`.texture_decision`; in Python :func:`.uniform_or_textured.estimate_object` with ``kind="auto"``).

10. **refinement** (optional, ``refine_texture=True``) — the texels on colour boundaries refined by
    differentiable rendering with the geometry held, accepted only when held-out pixels fit better,
    :mod:`.texture_refine`.

11. **indirect-light correction** — on a scene whose integrator renders interreflections (a concave object,
    e.g. scenes/painted_vase.xml) steps 1–8 are repeated :data:`.indirect.INDIRECT_ITERATIONS` times on the
    captures minus the interreflected light of the current estimate, rendered through the ``spectral_bitmap``
    texture (:func:`.indirect.correct_indirect`, the uniform pipeline's fixed point). The sharp-boundary fit then
    sees the same corrected captures (:func:`direct_captures`), and so does the Dr.Jit refinement (step 10), which
    renders those scenes with direct light only (``max_depth`` 2, :mod:`.texture_refine`).

Limits: the Dr.Jit refinement of the texture changes only texels on colour boundaries; one light colour E for
all lights.
"""

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..forward.scene import object_initial_guess, reference_luminance, scene_illuminant
from ..spectra import GRID_NM, Spectrum, luminance
from .texture_blend import fit_blend_interface, gamma_perpendicular
from .texture_fill import choose_fill, fill_unseen

__all__ = ["TextureEstimate", "estimate_texture", "apply_texture_refinement", "direct_captures", "texture_size_for",
           "gamma_stderr_terms",
           "BLOCK_PX", "BLOCK_SHIFTS", "AFFINE", "WEIGHTED",
           "HIGHLIGHT_FIT", "NEUTRAL_BODY_DEG", "LEVEL_ITERATIONS", "REGION_FIT", "REGION_EDGE_P", "REGION_MAX_CHI2",
           "REGION_MIN_PIXELS", "REGION_SE_RATIO", "INTERFACE_NEGATIVE_SHARE", "UV_SEAM_RATIO",
           "Y_ITERATIONS", "BLEND_INTERFACE", "GAMMA_FROM_TEXELS", "DECONV_ITERATIONS", "MAX_COLOURS",
           "MERGE_SIGMA", "ROBUST_CHI2", "OUTLIER_CHI2",
           "DENOISE_HALF_WIDTH", "DENOISE_FLOOR", "DENOISE_INTERFACE_MAX", "SPECTRAL_CENTRES",
           "TEXELS_PER_FOOTPRINT", "MAX_TEXTURE_SIZE", "TEXTURE_WAVELENGTHS_NM"]

#: Side of the image blocks that group pixels for the geometric fit (pixels).
BLOCK_PX = 8
#: Shifts (rows, columns; pixels) of the block grid whose fits are combined (cycle spinning, Coifman & Donoho 1995):
#: the affine bodies of the blocks take a share of the lobe that depends on where the grid's edges cross it, so one
#: grid's γ depends on the grid's placement — on a smooth blend under CIE A by up to 9.6 points between shifts of
#: the same capture (two-smooth), and a sharp boundary near the highlight can lose the lobe (four-sharp: the block
#: fit −51 %). The geometric stage fits every shift and keeps the median γ (benchmarks/RESULTS_textures.md, "The
#: block grid's placement"); ``((0, 0),)`` is one grid, the code before.
BLOCK_SHIFTS = ((0, 0), (0, BLOCK_PX // 2), (BLOCK_PX // 2, 0), (BLOCK_PX // 2, BLOCK_PX // 2))
#: Whether each segment's body values may vary linearly over it (a colour gradient) rather than be constant.
AFFINE = True
#: Experiment (off; benchmarks/RESULTS_textures.md, "Per-band noise of the bench captures"): fit the noise model
#: var = a m + b per band instead of one (a, b) for all bands. Off: the sensor's own noise has one (a, b); the bench
#: captures' band dependence is the render's Monte Carlo noise.
PER_BAND_NOISE = False

#: Whether the segment fit weights pixels by their inverse noise variance (noise model of step 4).
WEIGHTED = False
#: Alternations of (texels, y) after the segment fit (step 6b).
Y_ITERATIONS = 3
#: Step 6c′ — γ the inverse-variance mean of the texels' γ and :func:`.texture_blend.gamma_perpendicular`'s — was
#: tried (its code at commit 121f8c3, switch ``GAMMA_PERPENDICULAR``) and not merged: judged on 48 random captures
#: nobody had looked at (``benchmarks/probe_texture_geometry.py`` cases 32–79, three sets, a rule set before each
#: run) it fixed the bodies that vary on the lobe's scale (a broad lobe on a soft disc +5.05 → +0.26 %,
#: disc-smooth +1.81 → +0.69 %, the one-capture mottle −2.41 → −1.19 %) but made one case of each set worse by
#: 1.2–7 points (benchmarks/RESULTS_textures.md, "γ where no body colour reaches"). The perpendicular γ is
#: reported only.
#: Whether y is refitted with the body under the highlight a harmonic blend of the colours round it, where the
#: evidence says it is one (step 6c, :mod:`.texture_blend`).
BLEND_INTERFACE = True
#: Whether γ is also fitted in the alternation of step 6b, with the body the texels predict (one capture or
#: several; benchmarks/RESULTS_textures.md, "γ from the texels" and "Lamps in no library").
GAMMA_FROM_TEXELS = True
#: SIRT iterations that undo the blur of the pixels' footprints on the texels (step 5). Off: measured on the
#: benchmark's seven 256×192 cases, 8 iterations lower the render errors (new illuminant 1.6–3.9 % → 2.4–3.6 %) but
#: raise the texels' ΔE00 95th percentile (0.2–1.3 → 1.1–2.1), and on 96×72 captures the median too (two colours:
#: 0.55 → 1.13): it amplifies the texels' noise, which the denoising's noise model does not know.
DECONV_ITERATIONS = 0
#: Where γ and y come from: ``"blocks"`` — the block/colour segment fit (step 2), the region fit (step 2c) when
#: it passes its tests, and otherwise the level fit (step 2b) when the block fit finds no highlight or the body
#: under the highlight is neutral (:data:`NEUTRAL_BODY_DEG`); ``"level"`` — the level fit whenever it finds one
#: (on a chromatic body its y is biased: the lobe's pixels of a coloured body leave its chromaticity cluster);
#: ``"regions"`` — the region fit whenever it finds one.
HIGHLIGHT_FIT = "blocks"
#: Band-space angle (degrees) between the body under the highlight and the highlight's colour y at or below
#: which the body counts as neutral and the level fit decides — by both fits' bodies and y when the block fit
#: found a highlight (the larger angle counts), by the level fit's otherwise. Measured (2026-12-17,
#: benchmarks/RESULTS_textures.md): 1.6–3.4° for highlights on ColorChecker neutrals under D65 (block fit 3.6°
#: on checker-3), 10.9° and 12.1° on two small captures whose highlight straddles a chromatic body; on the
#: four-colour blend with a grey (four-smooth-2) 7.3–10.5° by the block fit but ≤ 5° by the level fit.
NEUTRAL_BODY_DEG = 5.0
#: Whether the region fit of the highlight (step 2c) is tried (with :data:`HIGHLIGHT_FIT` ``"blocks"``).
REGION_FIT = True
#: Tail probability of the χ² test (over the bands, in units of the pixel noise) by which two neighbouring pixels
#: count as one body colour when regions are grown for the region fit of the highlight (step 2c).
REGION_EDGE_P = 1e-6
#: The region fit (step 2c) decides only if the median squared residual per value of the pixels in its regions
#: of at least REGION_MIN_PIXELS pixels is at most this many noise variances (the block fit's noise model).
REGION_MAX_CHI2 = 2.0
#: Regions of at least this many pixels count in that median (smaller ones, edge pixels, fit themselves).
REGION_MIN_PIXELS = 20
#: The region fit decides only if γ's standard error is this many times smaller than the block fit's, when the
#: block fit found a highlight (its rigid bodies' error is not in its standard error). On the bench's spheres
#: where both fits pass, the ratio is 0.3–3.4, and 9.3 on checker-3, whose block fit's γ is 7 % off; on the flat
#: dev cases with a block highlight, 5–65.
REGION_SE_RATIO = 3.0
#: Within a pixel, consecutive sub-sample UV differences longer than this many times the shortest of their row
#: (column) cross a UV seam (:func:`_pixel_uv_jacobian`); on a smooth map they differ by well under 2×.
UV_SEAM_RATIO = 4.0
#: A fit's highlight counts only if its colour y could be an interface reflection: y_k = β ∫E c_k dλ ≥ 0, so no
#: band may be below −this share of the largest (the noise and the bodies' misfit allow a little). A lobe fitted
#: to shading or texture that the bodies miss has no such constraint: on a painted box whose faces show no
#: highlight the block fit found a broad lobe (γ 0.68 rad) with y = (997, 4648, 1627, −2684, −33, 439). Block
#: fits of a real highlight on the bench have min/max 0.41–0.53 (benchmarks/RESULTS_textures.md, "A painted box").
INTERFACE_NEGATIVE_SHARE = 0.1
#: Robust reweightings of the level fit of the highlight (step 2b), as for the block fit.
LEVEL_ITERATIONS = 2
#: Colour clusters tried by k-means before merging.
MAX_COLOURS = 12
#: Clusters whose centres differ by less than this many pixel-noise standard deviations (RMS over bands of the
#: difference of log x, each band in units of its own median pixel noise) are merged.
MERGE_SIGMA = 3.0
#: A segment whose mean squared residual exceeds this many noise variances is down-weighted.
ROBUST_CHI2 = 3.0
#: A texel whose χ² (K degrees of freedom) from its cluster exceeds this is not denoised (0.999 quantile, K = 6).
OUTLIER_CHI2 = 22.5
#: Half-width (texels) of the window over which step 6 fits each texel's local plane from the other texels of its
#: colour cluster: 6, a 13 × 13 window. A full window averages 168 other texels, so on a gradient the planes carry
#: about a thirteenth of one texel's independent noise inside a region (more in the truncated windows at its edges;
#: tests/test_texture_denoise.py bounds both); a linear ramp is followed exactly. A wider window averages more but
#: bends more with a gradient's curvature and reaches further across gaps.
DENOISE_HALF_WIDTH = 6
#: Smooth variation of a colour cluster (log units, per principal direction of its local planes' scatter) that
#: step 6 does not keep: below it a cluster is taken as uniform and its texels go to its mean colour. The planes of
#: the uniform regions of the dev case two-sharp scatter by 0.002-0.003 beyond their noise (the shading model's
#: residue, e.g. near the highlight), a gradient's bands by 0.04-0.10 (benchmarks/RESULTS_textures.md).
DENOISE_FLOOR = 0.005
#: In the alternation of texels and y (step 6b) the local planes of step 6 leave out texels whose pixels' signal is
#: more than this share interface reflection (B Σy over B Σy + A Σx): their body values are made with the current y
#: and would hand its error back to the next y. So the body under a highlight is predicted from the body around it
#: (or, where the window holds none, from its cluster's mean). The final texture's planes use every texel.
DENOISE_INTERFACE_MAX = 0.05
#: Colour centres at which the Wiener reflectance estimate is made.
SPECTRAL_CENTRES = 48
#: Texels per median pixel footprint along each of u and v (``--texture-size`` overrides). 2 places a sharp
#: boundary better (renders of the four-colour sphere's estimate in the capture's view: 2.5 % → 1.5 % relative
#: RMSE) but made the body colours of two of the seven benchmark cases worse (benchmarks/RESULTS_textures.md).
TEXELS_PER_FOOTPRINT = 1
#: Largest texture side (texels).
MAX_TEXTURE_SIZE = 1024
#: Wavelengths of the texture's channels (nm): 380–780 every 10 nm, the range of the camera tables and of CIE
#: colorimetry, so that renders through any of the camera's bands see the estimated S, not its held end values.
TEXTURE_WAVELENGTHS_NM = np.arange(380.0, 780.0 + 1e-9, 10.0)


@dataclass
class TextureEstimate:
    """Result of :func:`estimate_texture`.

    Attributes
    ----------
    params : ModelParams
        α, β, γ, n, E(λ) and the :class:`~reflectfit.textures.ReflectanceTexture` (not yet written to a file).
    gamma_rad, n : float
    y : array of shape (K,)
        Interface band values β ∫E c_k dλ.
    pixel_x : list of arrays of shape (N_c, K)
        Per capture, each fitted pixel's body band values x_p = (m_p − B_p y)/A_p.
    pixel_labels : list of arrays of int (N_c,)
        Per capture, each fitted pixel's colour cluster.
    colours : array of shape (C, K)
        The merged colour clusters' body band values (geometric means).
    texel_x : array of shape (H, W, K)
        Denoised texel body band values (NaN where not seen).
    texel_var : array of shape (H, W, K)
        Noise variance of each texel's pooled body band values before denoising (band units², the inverse of the
        summed inverse pixel variances; NaN where not seen): the precision :mod:`.texture_materials` weights by.
    noise : tuple (a, b)
        Noise model var(m) = a m + b (capture units).
    rows : list of arrays of int
        Per capture, the geometry rows of the fitted pixels.
    geometry : list of PixelGeometry
    scenes : list of LoadedScene
    determined : dict
    stderr : dict
    timings : dict
    warnings : list of str
    diagnostics : dict
    materials : TextureMaterials or None
        The K-material regularisation (:func:`.texture_materials.apply_materials`) when asked for; then
        ``params.reflectance`` is the regularised texture and ``materials.free_texture`` the free one.
    indirect_light : list or None
        Per capture, the interreflected light the indirect-light correction subtracted (step 11).
    """

    params: object
    gamma_rad: float
    n: float
    y: np.ndarray
    pixel_x: list
    pixel_labels: list
    colours: np.ndarray
    texel_x: np.ndarray
    noise: tuple
    rows: list
    determined: dict
    stderr: dict
    geometry: list = field(default_factory=list)
    scenes: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    diagnostics: dict = field(default_factory=dict)
    texel_var: np.ndarray = None
    materials: object = None
    #: The :class:`~.texture_refine.TextureRefineResult` when the refinement was asked for.
    refinement: object = None
    #: The :class:`~.texture_edges.EdgeResult` when the sharp boundaries were reconstructed (``params.reflectance``
    #: is then its texture, ``edges.base_texture`` the texture before).
    edges: object = None
    #: Per capture, the interreflected light subtracted from it by the indirect-light correction (array (H, W, K),
    #: or ``None``; :func:`direct_captures`); ``None`` when no correction ran.
    indirect_light: list = None
    #: The :class:`~.texture_fill.FillRule` that filled the unseen texels (step 8); the refinement and the
    #: materials fill with it too.
    fill: object = None
    #: Each seen texel's surface area (array (H, W), scene units²; NaN where unseen): the fill's area weights.
    texel_area: np.ndarray = None


# -- texture size ------------------------------------------------------------------------------------------------
def _wrap_delta(d):
    """UV differences folded into [−½, ½] (the u seam of a sphere or cylinder)."""
    return d - np.round(d)


def _subsample_derivatives(geometry, rows, values, delta=lambda d: d):
    """(∂v/∂x, ∂v/∂y) per pixel, per unit of pixel, of a per-sub-sample quantity ``values`` (N_all, s·s, D) of
    ``geometry`` (its rows ``rows``), from the differences across the s × s sub-samples (``delta`` maps each
    difference, e.g. :func:`_wrap_delta` for u); zeros when there is one sub-sample. Arrays (N, D) each."""
    s = int(round(math.sqrt(geometry.num_subsamples)))
    v = values[rows].reshape(len(rows), s, s, values.shape[-1])     # [iy, ix]
    if s < 2:
        return np.zeros((len(rows), v.shape[-1])), np.zeros((len(rows), v.shape[-1]))
    span = (s - 1) / s
    return (delta(v[:, :, -1, :] - v[:, :, 0, :]).mean(axis=1) / span,
            delta(v[:, -1, :, :] - v[:, 0, :, :]).mean(axis=1) / span)


def _pixel_uv_jacobian(geometry, rows):
    """(∂(u, v)/∂x, ∂(u, v)/∂y) per pixel in UV units per pixel, from the s × s sub-samples, arrays (N, 2) each.

    A pixel across a UV seam (the edge of an island of a mesh's UV atlas, a box's edge) has sub-samples on two
    islands far apart in UV; the difference across the seam is not a derivative, and would make the pixel's
    footprint a parallelogram over everything between the islands. So in a row (column) of sub-samples whose
    consecutive differences differ by more than :data:`UV_SEAM_RATIO` in length, the longer ones are replaced by
    the shortest: the footprint is that of the pixel's part on one island."""
    ddx, ddy = _subsample_derivatives(geometry, rows, geometry.uv, _wrap_delta)
    s = int(round(math.sqrt(geometry.num_subsamples)))
    if s < 3:
        return ddx, ddy
    v = geometry.uv[rows].reshape(len(rows), s, s, 2)                  # [iy, ix]
    for axis, out in ((2, ddx), (1, ddy)):
        d = _wrap_delta(np.diff(v, axis=axis))                          # consecutive differences along x or y
        if axis == 1:
            d = np.swapaxes(d, 1, 2)                                    # [pixel, line, step, 2]
        norm = np.linalg.norm(d, axis=-1)
        short = np.min(norm, axis=2, keepdims=True)
        seam = norm > UV_SEAM_RATIO * short + 1e-12
        bad = np.flatnonzero(seam.any(axis=(1, 2)))
        if bad.size:
            k = np.argmin(norm[bad], axis=2)                            # the shortest step of each line
            ref = np.take_along_axis(d[bad], k[:, :, None, None], axis=2)
            fixed = np.where(seam[bad][..., None], ref, d[bad])
            out[bad] = fixed.sum(axis=2).mean(axis=1) / ((s - 1) / s)
    return ddx, ddy


def texture_size_for(geometries, rows_list):
    """Texture size (W, H) that follows the captures' footprint on the surface: :data:`TEXELS_PER_FOOTPRINT`
    texels per median pixel footprint along u and along v (footprint along u: |∂u/∂x| + |∂u/∂y|), between 4 and
    :data:`MAX_TEXTURE_SIZE`."""
    ext_u, ext_v = [], []
    for g, rows in zip(geometries, rows_list):
        ddx, ddy = _pixel_uv_jacobian(g, rows)
        ext_u.append(np.abs(ddx[:, 0]) + np.abs(ddy[:, 0]))
        ext_v.append(np.abs(ddx[:, 1]) + np.abs(ddy[:, 1]))
    eu, ev = np.median(np.concatenate(ext_u)), np.median(np.concatenate(ext_v))
    size = [int(np.clip(math.ceil(TEXELS_PER_FOOTPRINT / max(e, 1e-9)), 4, MAX_TEXTURE_SIZE)) for e in (eu, ev)]
    return size[0], size[1]


# -- the segment fit ----------------------------------------------------------------------------------------------
def _block_ids(geometry, rows, shift=(0, 0)):
    """Block index of each fitted pixel, the block grid moved by ``shift`` = (rows, columns) pixels."""
    px = geometry.pixels[rows] + np.asarray(shift, dtype=geometry.pixels.dtype)
    nbx = (geometry.width + BLOCK_PX + BLOCK_PX - 1) // BLOCK_PX
    return (px[:, 0] // BLOCK_PX) * nbx + px[:, 1] // BLOCK_PX


def _relabel(ids):
    _, inv = np.unique(ids, return_inverse=True)
    return inv.ravel()


def _segment_solve(A, B, M, seg, w, D=None, y=None):
    """Weighted least squares of m = A x_seg + B y per band, x eliminated in closed form (Schur complement).

    With ``D`` (N, 2) — pixel offsets from the segment's centre — each segment's body values are affine in them,
    x_p = x_s + D_p g_s (a colour gradient), eliminated the same way with 3×3 normal matrices. With ``y`` (K,)
    given, only the bodies are solved for.

    Returns (x at each pixel (N, K), y (K,), residual (N, K), x per segment (S, K))."""
    nseg = int(seg.max()) + 1
    K = M.shape[1]
    cols = [A] if D is None else [A, A * D[:, 0], A * D[:, 1]]
    P = len(cols)
    F = np.stack(cols, axis=1)                                         # (N, P) design of one segment's x
    wF = w[:, None] * F
    FtF = np.zeros((nseg, P, P))
    for i in range(P):
        for j in range(i, P):
            FtF[:, i, j] = FtF[:, j, i] = np.bincount(seg, wF[:, i] * F[:, j], nseg)
    FtB = np.stack([np.bincount(seg, wF[:, i] * B, nseg) for i in range(P)], axis=1)            # (S, P)
    FtM = np.stack([np.stack([np.bincount(seg, wF[:, i] * M[:, k], nseg) for k in range(K)], axis=1)
                    for i in range(P)], axis=1)                                                    # (S, P, K)
    scale = np.maximum(FtF[:, 0, 0], 1e-300)
    ridge = np.zeros((P, P))
    if P > 1:
        ridge[1:, 1:] = np.eye(P - 1) * 1e-3                           # keeps 1–2-pixel segments solvable
    reg = FtF + ridge[None] * scale[:, None, None] + 1e-12 * scale[:, None, None] * np.eye(P)[None]
    empty = FtF[:, 0, 0] <= 0
    reg[empty] = np.eye(P)
    inv = np.linalg.inv(reg)
    inv[empty] = 0.0
    iFB = np.einsum("spq,sq->sp", inv, FtB)                              # (S, P)
    if y is None:
        den = float(np.sum(w * B * B) - np.sum(FtB * iFB))
        num = (w * B) @ M - np.einsum("sp,spk->k", iFB, FtM)
        y = num / den if den > 1e-12 * max(float(np.sum(w * B * B)), 1e-300) else np.zeros(K)
    coef = np.einsum("spq,sqk->spk", inv, FtM - FtB[:, :, None] * y[None, None, :])   # (S, P, K)
    x_pix = np.einsum("np,npk->nk", F / np.maximum(A, 1e-300)[:, None], coef[seg])
    r = M - A[:, None] * x_pix - B[:, None] * y[None, :]
    return x_pix, y, r, coef[:, 0, :]


def _noise_model(M, r, seg):
    """Fit var(m) = a m + b to the binned median squared residuals (segments of ≥ 4 pixels, dof-corrected): one
    (a, b) for all bands, or with :data:`PER_BAND_NOISE` one per band (arrays of shape (K,))."""
    counts = np.bincount(seg)
    n = counts[seg]
    use = n >= 4
    if use.sum() < 20:
        use = np.ones_like(use)
    r2 = r[use] ** 2 * (n[use] / np.maximum(n[use] - 1, 1))[:, None]
    if not PER_BAND_NOISE:
        return _affine_variance(M[use].ravel(), r2.ravel())
    ab = np.array([_affine_variance(M[use][:, k], r2[:, k]) for k in range(M.shape[1])])
    return ab[:, 0], ab[:, 1]


def _affine_variance(m, r2):
    """(a, b) ≥ 0 of var = a m + b from values m and their squared residuals r2 (20 value bins, medians)."""
    edges = np.quantile(m, np.linspace(0, 1, 21))
    idx = np.clip(np.searchsorted(edges, m, side="right") - 1, 0, 19)
    mm, vv, ww = [], [], []
    for i in range(20):
        sel = idx == i
        if sel.sum() >= 10:
            mm.append(np.mean(m[sel]))
            vv.append(np.median(r2[sel]) / 0.4549)         # median of χ²₁ is 0.4549
            ww.append(sel.sum())
    if len(mm) < 2:
        return 0.0, max(float(np.mean(r2)), 1e-30)
    from scipy.optimize import nnls

    X = np.stack([np.array(mm), np.ones(len(mm))], axis=1)
    sw = np.sqrt(np.array(ww, float)) / np.maximum(np.array(vv), 1e-300)     # relative errors
    (a, b), _ = nnls(X * sw[:, None], np.array(vv) * sw)
    floor = 1e-6 * max(float(np.median(vv)), 1e-300)
    return float(a), float(max(b, floor))


class _SegmentFit:
    """The variable-projection fit of (γ, n) with per-segment body values (steps 1, 2 and 4)."""

    def __init__(self, weights, values):
        self.weights = weights
        self.M = np.concatenate(values, axis=0)
        self.A = np.concatenate([w.body() for w in weights])
        self.scale = max(float(np.sqrt(np.mean(self.M ** 2))), 1e-30)
        self.calls = 0
        self.D = None

    def set_offsets(self, pixels, seg):
        """Pixel offsets (N, 2) from their segment's mean position, in units of :data:`BLOCK_PX` (affine x)."""
        n = np.maximum(np.bincount(seg), 1)
        centre = np.stack([np.bincount(seg, pixels[:, i]) / n for i in range(2)], axis=1)
        self.D = (pixels - centre[seg]) / BLOCK_PX

    def B(self, gamma, n):
        self.calls += 1
        return np.concatenate([w.interface(gamma, n) for w in self.weights])

    def cost(self, gamma, n, seg, w):
        _, _, r, _ = _segment_solve(self.A, self.B(gamma, n), self.M, seg, w, self.D)
        return float(np.sum(w[:, None] * r ** 2)) / self.scale ** 2

    def fit(self, seg, w, *, gamma0, n0, fit_n, warm=None):
        from scipy.optimize import minimize, minimize_scalar

        from .geometric import GAMMA_BOUNDS_RAD, N_BOUNDS

        lo, hi = math.log(GAMMA_BOUNDS_RAD[0]), math.log(GAMMA_BOUNDS_RAD[1])
        if warm is None:
            grid = np.linspace(math.log(GAMMA_BOUNDS_RAD[0] * 2), math.log(GAMMA_BOUNDS_RAD[1] * 0.8), 24)
            costs = [self.cost(math.exp(g), n0, seg, w) for g in grid]
            i = int(np.argmin(costs))
            a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
        else:
            a, b = max(math.log(warm) - 0.3, lo), min(math.log(warm) + 0.3, hi)
        res = minimize_scalar(lambda t: self.cost(math.exp(t), n0, seg, w), bounds=(a, b), method="bounded",
                              options={"xatol": 1e-5})
        gamma, n = math.exp(float(res.x)), float(n0)
        if fit_n:
            res2 = minimize(lambda p: self.cost(math.exp(p[0]), p[1], seg, w), [math.log(gamma), n0],
                            method="L-BFGS-B", bounds=[(lo, hi), N_BOUNDS], options={"eps": 1e-5})
            gamma, n = math.exp(float(res2.x[0])), float(res2.x[1])
        B = self.B(gamma, n)
        x, y, r, _ = _segment_solve(self.A, B, self.M, seg, w, self.D)
        return gamma, n, x, y, r, B


@dataclass
class _GridFit:
    """The state of :func:`_grid_fit` on one segmentation: its γ, segments, the weights of its last fit
    (``w_fit``) and those after it (``w``), the noise model, and the affine offsets ``D``."""

    gamma: float
    seg: np.ndarray
    w_fit: np.ndarray
    w: np.ndarray
    noise: tuple
    D: np.ndarray


def _grid_fit(fit, pixels, seg, lit, *, gamma0, n0, warm, iterations=2):
    """``iterations`` fits of the segment model on segments ``seg`` (steps 2 and 4), each reweighted by the last
    one's residuals (IRLS), the first started at ``warm`` (a grid search where None): a :class:`_GridFit`."""
    if AFFINE:
        fit.set_offsets(pixels, seg)
    w = lit.astype(float)
    gamma = warm
    noise = None
    for _ in range(iterations):
        w_fit = w
        gamma, _, _, _, r, _ = fit.fit(seg, w, gamma0=gamma0, n0=n0, fit_n=False, warm=gamma)
        noise = _noise_model(fit.M[w > 0], r[w > 0], seg[w > 0])
        w = lit * _robust_weights(r, fit.M, seg, noise) * _precision(fit.M, noise)
    return _GridFit(float(gamma), seg, w_fit, w, noise, fit.D)


def _median_grid_fit(fits):
    """The median γ of the grids' fits (:data:`BLOCK_SHIFTS`), the fit whose γ is nearest it, and every γ."""
    gammas = np.array([f.gamma for f in fits])
    gamma = float(np.median(gammas))
    return gamma, fits[int(np.argmin(np.abs(gammas - gamma)))], [float(g) for g in gammas]


def _grids_at(fit, fits, chosen, gamma, n):
    """Every grid's fit solved again at ``gamma`` (its segments and last weights) and y their median per band (as
    γ is: a grid whose own fit lost the lobe has weights that misplace it, and its y would pull a mean); the
    bodies, residual and weights of the ``chosen`` one given that y: (x per pixel, y, residual, B, segments,
    weights for the next fit, noise model). ``fit.D`` is left at the chosen grid's offsets."""
    B = fit.B(gamma, n)
    ys = []
    for f in fits:
        fit.D = f.D
        ys.append(_segment_solve(fit.A, B, fit.M, f.seg, f.w_fit, fit.D)[1])
    y = np.median(ys, axis=0)
    fit.D = chosen.D
    xs, _, r, _ = _segment_solve(fit.A, B, fit.M, chosen.seg, chosen.w_fit, fit.D, y=y)
    return xs, y, r, B, chosen.seg, chosen.w, chosen.noise


def _gamma_from_texels(fit, use, w, resid, gamma, n):
    """γ minimising Σ w (m − A x̂ − B(γ) y(γ))² over the pixels ``use``, x̂ the body predicted by the texels
    (``resid`` = m − A x̂) and y(γ) its least-squares value; searched within a factor e^±0.3 of ``gamma``.
    Returns (γ, B at γ for every fitted pixel); γ stays where it was when no pixel has a texel body or the cost is
    flat."""
    from scipy.optimize import minimize_scalar

    if not np.any(use):
        return gamma, fit.B(gamma, n)
    ww = w[use]
    seen = {}                                   # log γ → (cost, B): each B evaluated once

    def cost(t):
        if t not in seen:
            B = fit.B(math.exp(t), n)
            Bt = B[use]
            yk = (ww * Bt) @ resid / max(float(np.sum(ww * Bt ** 2)), 1e-300)
            seen[t] = (float(np.sum(ww[:, None] * (resid - Bt[:, None] * yk[None, :]) ** 2)), B)
        return seen[t][0]

    g = math.log(gamma)
    c0 = cost(g)
    res = minimize_scalar(cost, bounds=(g - 0.3, g + 0.3), method="bounded", options={"xatol": 1e-5})
    t = float(res.x) if cost(float(res.x)) < c0 else g      # a flat cost leaves γ where it was
    return math.exp(t), seen[t][1]


def _robust_weights(r, M, seg, noise):
    a, b = noise
    z2 = np.mean(r ** 2 / (a * np.maximum(M, 0) + b), axis=1)
    counts = np.bincount(seg)
    chi2 = np.bincount(seg, z2) / np.maximum(counts, 1) * (counts / np.maximum(counts - 1, 1))
    seg_w = np.minimum(1.0, ROBUST_CHI2 / np.maximum(chi2, 1e-12))
    pix_w = np.minimum(1.0, 3.0 * ROBUST_CHI2 / np.maximum(z2, 1e-12))
    return seg_w[seg] * pix_w


def _precision(M, noise):
    """Inverse noise variance of each pixel (mean over bands) under the noise model, normalised to mean 1."""
    if not WEIGHTED:
        return np.ones(M.shape[0])
    a, b = noise
    if np.ndim(a) == 0:
        p = 1.0 / (a * np.maximum(M, 0).mean(axis=1) + b)
    else:                                                            # per band (PER_BAND_NOISE)
        p = 1.0 / np.mean(a * np.maximum(M, 0) + b, axis=1)
    return p / np.mean(p)


def _gamma_stderr(fit, seg, w, gamma, n, sigma2):
    """Standard error of γ from the curvature of the projected cost (σ̂² (JᵀJ)⁻¹ in one dimension)."""
    h = 1e-3
    c0 = fit.cost(gamma, n, seg, w)
    cp = fit.cost(gamma * math.exp(h), n, seg, w)
    cm = fit.cost(gamma * math.exp(-h), n, seg, w)
    curv = (cp - 2 * c0 + cm) / h ** 2 * fit.scale ** 2 / 2.0       # ≈ JᵀJ in log γ
    if curv <= 0:
        return math.nan
    return gamma * math.sqrt(sigma2 / curv)


def _highlight_alternatives(y_log, blend_used):
    """The estimator's other estimates of the highlight's band values whose E widen E's interval (step 7): the
    geometric fit's (``y_log[0]``), the alternation's last, and the harmonic blend's when step 6c used it (then
    the last entry)."""
    if len(y_log) < 2:
        return []
    last = len(y_log) - 1
    return [np.asarray(y_log[i], float) for i in sorted({0, last - 1 if blend_used else last, last})]


def gamma_stderr_terms(gamma, se_curvature, *, passes, grids, highlight_fit, perpendicular):
    """γ's standard error with the disagreement of the estimator's own γ fits (step 6d of the module docstring).

    The curvature of the chosen fit's cost measures only the noise: on 44 captures of bench_textures.py and
    probe_texture_geometry.py (cases 0–31) its actual error was more than 2 of them on 11 (up to 80), where a body
    varies under the lobe or the light grazes it. Added in quadrature, in log γ: the movement of the refit from
    the texels (|ln γ − ln γ of its first pass|), for a level or region fit the distance to the block grids'
    median γ (when every grid lies within ×1.5 of γ), and the excess of the perpendicular fit's distance over its
    own standard error (:func:`.texture_blend.gamma_perpendicular`). Returns (standard error, dict of the terms as
    relative values)."""
    lg = math.log(gamma)
    terms = {"curvature": se_curvature / gamma if math.isfinite(se_curvature) else math.nan, "texel_refit": 0.0,
             "fit_choice": 0.0, "perpendicular": 0.0}
    if passes:
        terms["texel_refit"] = abs(lg - math.log(passes[0]))
    grids = [float(g) for g in grids or () if g is not None and math.isfinite(g) and g > 0]
    if highlight_fit in ("level", "regions") and grids and all(abs(math.log(g) - lg) < math.log(1.5) for g in grids):
        terms["fit_choice"] = abs(lg - math.log(float(np.median(grids))))
    if perpendicular is not None:
        g_p, se_p = perpendicular.get("gamma"), perpendicular.get("rel_se")
        if g_p is not None and se_p is not None and math.isfinite(g_p) and g_p > 0 and math.isfinite(se_p):
            terms["perpendicular"] = max(0.0, abs(lg - math.log(g_p)) - se_p)
    if not math.isfinite(terms["curvature"]):
        return math.nan, terms
    return gamma * math.sqrt(sum(v * v for v in terms.values())), terms


def _gamma_rel_se(fit, seg, w, r, gamma, n, per_segment):
    """γ's relative standard error (:func:`_gamma_stderr`) with σ̂² the weighted residual variance per value,
    ``per_segment`` body coefficients per segment and band (1 constant, 3 affine), for comparing fits: infinite
    where the cost has no curvature at γ (γ not determined; a NaN would lose every comparison it should win)."""
    dof = max(r.size - (int(seg.max()) + 1) * per_segment * r.shape[1], 1)
    sigma2 = float(np.sum(w[:, None] * r ** 2) / dof)
    se = _gamma_stderr(fit, seg, w, gamma, n, sigma2) / gamma
    return se if se > 0 else math.inf


def _level_fit(fit, lit, noise, *, gamma0, n0, fit_n=False, warm=None):
    """The highlight as a level excess over a rigid body model (step 2b): segments are the pixels' chromaticity
    clusters over the whole surface (log of the raw body ratio m/A minus its mean over bands, so that the brighter
    pixels of a highlight on any body, a neutral one included, stay in their region's cluster), each with one
    constant x; γ and y by the same variable projection, with robust weights (:data:`LEVEL_ITERATIONS`).

    The block segments' affine bodies follow most of a lobe that is wide against a block (on the benchmark
    spheres, γ = 0.12 rad, ≈ 99.7 % of Σ B² lies in their span), so y rests on the lobe's curvature inside the
    blocks, and a misfit there (a thin line through the highlight) can turn it negative. Here the lobe is seen
    against the body of its whole region, from which the pixels outside the lobe fix the body level.

    Returns (γ, n, x (N, K), y (K,), r (N, K), B (N,), seg (N,), w (N,))."""
    A = fit.A
    xr = fit.M / np.maximum(A, 1e-300)[:, None]
    logx = np.log(np.maximum(xr, 1e-6 * np.max(np.abs(xr))))
    chrom = logx - logx.mean(axis=1, keepdims=True)
    var_x = (noise[0] * np.maximum(fit.M, 0) + noise[1]) / np.maximum(A, 1e-300)[:, None] ** 2
    sig = np.sqrt(var_x) / np.maximum(np.abs(xr), 1e-300)
    bright = lit & (A >= np.quantile(A[lit], 0.3))
    sigma_log = np.median(sig[bright], axis=0) if bright.any() else np.median(sig, axis=0)
    _, labels = _colour_clusters(chrom, np.maximum(sigma_log, 1e-4), bright)
    seg = _relabel(labels)
    D, fit.D = fit.D, None                       # one constant body per cluster
    try:
        w = lit.astype(float)
        gamma = warm
        for _ in range(LEVEL_ITERATIONS):
            gamma, n, x, y, r, B = fit.fit(seg, w, gamma0=gamma0, n0=n0, fit_n=fit_n, warm=gamma)
            nz = _noise_model(fit.M[w > 0], r[w > 0], seg[w > 0])
            w = lit * _robust_weights(r, fit.M, seg, nz) * _precision(fit.M, nz)
    finally:
        fit.D = D
    return gamma, n, x, y, r, B, seg, w


def _region_segments(geometry, rows, X, V, lit):
    """Regions of one body colour, found from the image without a colour model (step 2c): 4-neighbour pixels are
    joined when their log body ratios log(m/A) agree within noise (χ² over the bands below its
    :data:`REGION_EDGE_P` tail), except where either pixel lies on a colour edge (its two neighbours along a row or
    column disagree by that test: a pixel that mixes two colours); the regions are the connected components.

    A highlight wider than a few pixels changes m/A by much less than noise from one pixel to the next, so it stays
    inside its region, while a colour boundary, however like its neighbour's colour, cuts it; the pixels on the
    boundary become regions of their own, which carry no weight in the fit. ``X`` (N, K) are the log body ratios
    of the concatenated captures' fitted pixels (``rows`` of each capture's ``geometry``, which gives ``pixels``,
    ``height`` and ``width``), ``V`` (N, K) or (K,) their noise variances, ``lit`` (N,) the pixels that take part.
    Returns labels (N,)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.stats import chi2

    K = X.shape[1]
    thr = float(chi2.isf(REGION_EDGE_P, K))
    V = np.broadcast_to(V, X.shape)
    labels = np.empty(X.shape[0], np.int64)
    start, base = 0, 0
    for g, rr in zip(geometry, rows):
        n = rr.size
        sl = slice(start, start + n)
        idx = -np.ones((g.height, g.width), np.int64)
        px = g.pixels[rr]
        idx[px[:, 0], px[:, 1]] = np.where(lit[sl], np.arange(n), -1)
        Xc, Vc = X[sl], V[sl]
        # each band's noise scale calibrated on the neighbour differences themselves (most pairs lie inside one
        # region: the median of their squared differences in noise units is that of χ²₁, 0.4549, when the noise
        # model is right; a render's Monte Carlo noise or a band the model misses is absorbed here)
        pairs = []                                  # the 4-neighbour pairs (i, j) and their per-band (ΔX)²/(V_i + V_j)
        for di, dj in ((0, 1), (1, 0)):
            a, b = idx[:g.height - di, :g.width - dj].ravel(), idx[di:, dj:].ravel()
            ok = (a >= 0) & (b >= 0)
            a, b = a[ok], b[ok]
            pairs.append((a, b, (Xc[a] - Xc[b]) ** 2 / (Vc[a] + Vc[b])))
        diffs = np.concatenate([q for _, _, q in pairs], axis=0)
        calib = np.maximum(np.median(diffs, axis=0) / 0.4549, 1.0) if diffs.shape[0] >= 20 else np.ones(K)
        Vc = Vc * calib[None, :]

        def agree(a, b):
            ok = (a >= 0) & (b >= 0)
            d2 = np.full(a.shape, np.inf)
            d2[ok] = np.sum((Xc[a[ok]] - Xc[b[ok]]) ** 2 / (Vc[a[ok]] + Vc[b[ok]]), axis=1)
            return d2 < thr

        edge = np.zeros(n, bool)
        for di, dj in ((0, 1), (1, 0)):
            a, c, b = (idx[:g.height - 2 * di, :g.width - 2 * dj], idx[di:g.height - di, dj:g.width - dj],
                       idx[2 * di:, 2 * dj:])
            bad = ~agree(a, b) & (a >= 0) & (b >= 0) & (c >= 0)
            edge[c[bad]] = True
        I, J = [], []
        for a, b, q in pairs:                      # the neighbours' χ² with the calibrated noise, from the same ratios
            keep = (np.sum(q / calib[None, :], axis=1) < thr) & ~edge[a] & ~edge[b]
            I.append(a[keep])
            J.append(b[keep])
        I, J = np.concatenate(I), np.concatenate(J)
        graph = coo_matrix((np.ones(I.size), (I, J)), shape=(n, n))
        count, lab = connected_components(graph, directed=False)
        labels[sl] = lab + base
        start, base = start + n, base + count
    return _relabel(labels)


def _region_fit(fit, lit, noise, geometry, rows, *, gamma0, n0, fit_n=False, warm=None, interface=None):
    """The highlight over regions of one body colour (step 2c, :func:`_region_segments`), each with one constant
    x; γ and y by the same variable projection with robust weights (:data:`LEVEL_ITERATIONS`). On a flat object the
    lobe is broad (≈ 100 pixels on a 256×192 capture of a tile, against ≈ 20 on a sphere): an 8-pixel block's affine
    body then takes nearly all of it, while a region sees the lobe against its own body outside it.

    With ``interface`` (N, K) the regions are grown on the body values m − interface (the fit itself sees m).
    Returns (γ, n, x (N, K), y (K,), r (N, K), B (N,), seg (N,), w (N,), χ², γ's relative standard error) with χ²
    the median squared residual per value, in units of ``noise`` (the block fit's noise model: the region fit's
    own would absorb its misfit), of the pixels in regions of at least :data:`REGION_MIN_PIXELS`."""
    D, fit.D = fit.D, None
    try:
        gamma = warm
        floor = 1e-6 * max(float(np.max(np.abs(fit.M))), 1e-300)
        body = fit.M if interface is None else fit.M - interface
        X = np.log(np.maximum(body, floor) / np.maximum(fit.A, 1e-300)[:, None])
        V = (noise[0] * np.maximum(fit.M, 0) + noise[1]) / np.maximum(body, floor) ** 2      # var of log body
        seg = _region_segments(geometry, rows, X, V, lit)
        w = lit.astype(float)
        for _ in range(LEVEL_ITERATIONS):
            gamma, n, x, y, r, B = fit.fit(seg, w, gamma0=gamma0, n0=n0, fit_n=fit_n, warm=gamma)
            nz = _noise_model(fit.M[w > 0], r[w > 0], seg[w > 0])
            w = lit * _robust_weights(r, fit.M, seg, nz) * _precision(fit.M, nz)
        rel_se = _gamma_rel_se(fit, seg, w, r, gamma, n, 1)
    finally:
        fit.D = D
    z2 = np.mean(r ** 2 / (noise[0] * np.maximum(fit.M, 0) + noise[1]), axis=1)
    big = lit & (np.bincount(seg)[seg] >= REGION_MIN_PIXELS)
    chi2 = float(np.median(z2[big])) if big.any() else math.inf
    return gamma, n, x, y, r, B, seg, w, chi2, rel_se


# -- colours ---------------------------------------------------------------------------------------------------
def _kmeans(data, k, seed=0, weights=None):
    import warnings

    from scipy.cluster.vq import kmeans2

    k = int(max(1, min(k, data.shape[0])))
    if k == 1:
        return data.mean(axis=0, keepdims=True), np.zeros(data.shape[0], int)
    rng = np.random.default_rng(seed)
    init = data[rng.choice(data.shape[0], size=k, replace=False)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # an empty cluster is dropped by the callers
        centres, labels = kmeans2(data, init, iter=25, minit="matrix", seed=seed)
    return centres, labels


def _merge(centres, counts, sigma):
    """Agglomerative merging of cluster centres closer than :data:`MERGE_SIGMA` σ (RMS over bands)."""
    groups = [[i] for i in range(len(centres))]
    c = [np.array(x, float) for x in centres]
    n = [float(x) for x in counts]
    while len(c) > 1:
        best, pair = math.inf, None
        for i in range(len(c)):
            for j in range(i + 1, len(c)):
                d = float(np.sqrt(np.mean((c[i] - c[j]) ** 2))) / sigma
                if d < best:
                    best, pair = d, (i, j)
        if best >= MERGE_SIGMA:
            break
        i, j = pair
        tot = n[i] + n[j]
        c[i] = (c[i] * n[i] + c[j] * n[j]) / max(tot, 1e-12)
        n[i] = tot
        groups[i] += groups[j]
        del c[j], n[j], groups[j]
    mapping = np.empty(len(centres), int)
    for g, members in enumerate(groups):
        mapping[members] = g
    return np.array(c), mapping


def _body_clusters(M, A, B, y, noise, lit):
    """Colour clusters (:func:`_colour_clusters`) of the pixels' dichromatic body values x_p = (m_p − B_p y)/A_p,
    k-means on the lit pixels of the brighter 70 % of A whose signal is less than half interface (step 3).
    Returns (centres (C, K) in log units, labels (N,))."""
    xp = (M - B[:, None] * y[None, :]) / np.maximum(A, 1e-300)[:, None]
    var_x = (noise[0] * np.maximum(M, 0) + noise[1]) / np.maximum(A, 1e-300)[:, None] ** 2
    logx = np.log(np.maximum(xp, 1e-6 * np.max(np.abs(xp))))
    sig = np.sqrt(var_x) / np.maximum(np.abs(xp), 1e-300)
    bright = lit & (A >= np.quantile(A[lit], 0.3)) & (B * y.sum() < 0.5 * A * np.maximum(xp.sum(1), 0))
    sigma_log = np.median(sig[bright], axis=0) if bright.any() else np.median(sig, axis=0)
    return _colour_clusters(logx, np.maximum(sigma_log, 1e-4), bright & lit)


def _colour_clusters(logx, sigma_log, bright):
    """Colour clusters of the pixels' log body values, in units of each band's pixel noise ``sigma_log`` (K,):
    k-means on the well-exposed pixels, merged; every pixel then goes to the nearest merged centre.
    Returns (centres (C, K) in log units, labels (N,))."""
    white = logx / sigma_log[None, :]
    data = white[bright] if bright.sum() >= MAX_COLOURS * 4 else white
    centres, labels = _kmeans(data, MAX_COLOURS)
    counts = np.bincount(labels, minlength=len(centres))
    keep = counts > 0
    centres, counts = centres[keep], counts[keep]
    merged, _ = _merge(centres, counts, 1.0)
    d = np.sum((white[:, None, :] - merged[None, :, :]) ** 2, axis=2)
    return merged * sigma_log[None, :], np.argmin(d, axis=1)


# -- texels ----------------------------------------------------------------------------------------------------
def _footprint_points(geometry, rows, size):
    """Points covering each pixel's footprint in UV densely enough that every texel under it is hit: an n × n grid
    over the parallelogram uv_centre + ∂uv/∂x (ox − ½) + ∂uv/∂y (oy − ½), n ≥ 3 and ≥ twice the footprint's
    extent in texels. Returns (pixel index (P,), u (P,), v (P,), share (P,))."""
    W, H = size
    s = int(round(math.sqrt(geometry.num_subsamples)))
    centre = geometry.uv[rows][:, (s * s) // 2, :]                   # the middle sub-sample: the pixel centre
    ddx, ddy = _pixel_uv_jacobian(geometry, rows)
    ext = np.maximum(np.abs(ddx[:, 0]) + np.abs(ddy[:, 0]), 0) * W
    ext = np.maximum(ext, (np.abs(ddx[:, 1]) + np.abs(ddy[:, 1])) * H)
    n_p = np.clip(np.ceil(2.0 * ext).astype(int), 3, 64)
    idx, us, vs, sh = [], [], [], []
    for n in np.unique(n_p):
        sel = np.flatnonzero(n_p == n)
        o = (np.arange(n) + 0.5) / n - 0.5
        ox, oy = [a.ravel() for a in np.meshgrid(o, o)]
        u = centre[sel, 0][:, None] + ddx[sel, 0][:, None] * ox[None, :] + ddy[sel, 0][:, None] * oy[None, :]
        v = centre[sel, 1][:, None] + ddx[sel, 1][:, None] * ox[None, :] + ddy[sel, 1][:, None] * oy[None, :]
        idx.append(np.repeat(sel, n * n))
        us.append(u.ravel())
        vs.append(v.ravel())
        sh.append(np.full(sel.size * n * n, 1.0 / (n * n)))
    return np.concatenate(idx), np.concatenate(us), np.concatenate(vs), np.concatenate(sh)


def _texel_index(u, v, size):
    W, H = size
    tx = np.mod(np.floor(u * W).astype(np.int64), W)
    ty = np.mod(np.floor(np.clip(v, 0.0, 1.0 - 1e-9) * H).astype(np.int64), H)
    return ty * W + tx


class _Footprints:
    """The sparse matrix F (pixels × texels) of one capture: F[p, t] = the share of pixel p's footprint that lies
    in texel t (rows sum to 1), and each pixel's UV area. Pooling into texels is Fᵀ, a pixel's view of the
    texture is F (mean of the texels under it)."""

    def __init__(self, geometry, rows, size):
        from scipy.sparse import csr_matrix

        W, H = size
        pix, u, v, share = _footprint_points(geometry, rows, size)
        t = _texel_index(u, v, size)
        self.F = csr_matrix((share, (pix, t)), shape=(len(rows), W * H))
        self.FT = self.F.T.tocsr()
        ddx, ddy = _pixel_uv_jacobian(geometry, rows)
        self.area = np.abs(ddx[:, 0] * ddy[:, 1] - ddx[:, 1] * ddy[:, 0])
        self.T = W * H
        self.geometry, self.rows = geometry, rows

    def texel_area(self):
        """(Σ_p F[p, t] a_p / A_p, Σ_p F[p, t]) per texel (T,): a_p / A_p is the surface area per UV area at pixel
        p (its footprint's area on the surface, from the sub-samples' positions, over its UV area); their ratio
        times 1/T is texel t's surface area (the fill's area weights, step 8)."""
        if self.geometry.num_subsamples < 4:
            return np.zeros(self.T), np.zeros(self.T)
        dpx, dpy = _subsample_derivatives(self.geometry, self.rows, self.geometry.position)
        world = np.linalg.norm(np.cross(dpx, dpy), axis=1)
        ok = self.area > 0
        density = np.where(ok, world / np.where(ok, self.area, 1.0), 0.0)
        return self.FT @ density, self.FT @ ok.astype(float)

    def pool(self, x, var):
        """(Σ w x (T, K), Σ w (T, K), seen area fraction (T,)) with w = share / var."""
        w = 1.0 / var
        return self.FT @ (w * x), self.FT @ w, (self.FT @ self.area) * self.T

    def view(self, texel_x):
        """Each pixel's mean of the texels under its footprint, (N, K)."""
        return self.F @ np.nan_to_num(texel_x)


def _texels(footprints, xs, vs, size, centres, *, deconvolve=True, interface=None):
    """Pooled, deconvolved and denoised texel body values (steps 5–6) from each capture's pixel body values
    ``xs`` and variances ``vs`` (lists of (N_c, K), the pixels of ``footprints``; ``interface``, optional, a list of
    each pixel's interface share (N_c,): texels above :data:`DENOISE_INTERFACE_MAX` are left out of the denoising's
    local planes): (texel_x (T, K) with NaN where
    unseen, seen mask (T,), seen fraction (T,), log-noise variances of the seen texels, band-noise variances of
    the seen texels before denoising)."""
    Wt, Ht = size
    T, K = Wt * Ht, xs[0].shape[1]
    wx, ww, seen = np.zeros((T, K)), np.zeros((T, K)), np.zeros(T)
    for fp, x_c, v_c in zip(footprints, xs, vs):
        a_, b_, s_ = fp.pool(x_c, v_c)
        wx += a_
        ww += b_
        seen += s_
    has = np.all(ww > 0, axis=1)
    texel_x = np.full((T, K), np.nan)
    if not has.any():
        return texel_x, has, seen, np.zeros((0, K)), np.zeros((0, K))
    full = np.zeros((T, K))
    full[has] = wx[has] / ww[has]
    # deconvolution of the pixels' footprints (SIRT): each pixel sees the mean of the texels under it, so
    # pooling alone blurs a boundary over a pixel; iterate x_t ← x_t + pool(x_p − mean of x_t under p)
    for _ in range(DECONV_ITERATIONS if deconvolve else 0):
        dx = np.zeros((T, K))
        for fp, x_c, v_c in zip(footprints, xs, vs):
            dx += fp.FT @ ((x_c - fp.F @ full) / v_c)
        full[has] += dx[has] / ww[has]
    xt = full[has]
    vt = 1.0 / ww[has]
    positive = np.all(xt > 0, axis=1)
    floor = 1e-4 * np.max(xt[positive]) if positive.any() else 1e-300
    xt = np.maximum(xt, floor)
    z = np.log(xt)
    nz = vt / xt ** 2
    labels = np.argmin(np.sum((z[:, None, :] - centres[None, :, :]) ** 2, axis=2), axis=1)
    exclude = None
    if interface is not None:
        num, den = np.zeros(T), np.zeros(T)
        for fp, s_c in zip(footprints, interface):
            num += fp.FT @ s_c
            den += fp.FT @ np.ones_like(s_c)
        exclude = (num / np.maximum(den, 1e-300))[has] > DENOISE_INTERFACE_MAX
    texel_x[has] = np.exp(_denoise(z, nz, labels, has.reshape(Ht, Wt), exclude=exclude))
    return texel_x, has, seen, nz, vt


def _window_sum(a, h):
    """Σ of ``a`` (H, W, …) over the (2h+1) × (2h+1) texel window centred on each texel (zero outside the grid)."""
    from scipy.ndimage import uniform_filter1d

    n = 2 * h + 1
    s = uniform_filter1d(a, n, axis=0, mode="constant")
    return uniform_filter1d(s, n, axis=1, mode="constant") * n * n


def _local_plane(zg, wg, h):
    """Leave-one-out local linear fit of each texel's value from the other texels of its (2h+1)² window.

    ``zg``, ``wg`` (H, W, K): values and weights (0 outside the cluster). Returns the fit at each texel μ (H, W, K)
    and its variance 1/(Σ w) × e₀ᵀ M̃⁻¹ e₀ (H, W, K), M̃ the window's normalised weighted moment matrix of
    (1, Δy, Δx); both NaN where the window holds no other weight."""
    H, W, K = zg.shape
    yy, xx = np.meshgrid(np.arange(H, dtype=float), np.arange(W, dtype=float), indexing="ij")
    yy, xx = yy[:, :, None], xx[:, :, None]
    # moments about the grid origin, then shifted to each texel (exact in float64 at these sizes)
    S = {}
    for key, f in (("1", 1.0), ("y", yy), ("x", xx), ("yy", yy * yy), ("xy", xx * yy), ("xx", xx * xx),
                   ("z", zg), ("yz", yy * zg), ("xz", xx * zg)):
        S[key] = _window_sum(wg * f, h) - wg * f     # leave the texel itself out
    s1 = S["1"]
    ok = s1 > 1e-12 * np.max(s1, initial=0.0)
    s1s = np.where(ok, s1, 1.0)
    my, mx = S["y"] / s1s - yy, S["x"] / s1s - xx                   # mean offsets Δy, Δx
    cyy = S["yy"] / s1s - (S["y"] / s1s) ** 2
    cxx = S["xx"] / s1s - (S["x"] / s1s) ** 2
    cxy = S["xy"] / s1s - (S["x"] / s1s) * (S["y"] / s1s)
    mz = S["z"] / s1s
    cyz = S["yz"] / s1s - (S["y"] / s1s) * mz
    cxz = S["xz"] / s1s - (S["x"] / s1s) * mz
    # slopes from the centred 2×2 system, ridged by a thousandth of a texel² so that a window whose texels lie
    # on a line (a one-texel strip) gets zero slope across it instead of a singular solve
    ridge = 1e-3
    a, b, d = cyy + ridge, cxy, cxx + ridge
    det = a * d - b * b
    gy = (d * cyz - b * cxz) / det
    gx = (a * cxz - b * cyz) / det
    mu = mz - gy * my - gx * mx                      # the plane at offset 0: mean − slope · mean offset
    # variance of the plane at offset 0: (1 + m̄ᵀ C⁻¹ m̄) / Σw, m̄ the mean offset, C the offsets' covariance
    q = (d * my * my - 2 * b * my * mx + a * mx * mx) / det
    var = (1.0 + q) / s1s
    mu[~ok], var[~ok] = np.nan, np.nan
    return mu, var


def _robust_excess_cov(d, nv, floor=0.0):
    """Covariance of deviations d (N, K) in excess of their noise variances nv (N, K): Σ w (d dᵀ − diag nv) / Σ w
    over their central 80 % (χ² in noise units), w = 1 / (mean over bands of nv), clipped to be positive
    semi-definite. Unbiased for any weights when E[d dᵀ] = Σ + diag nv; the weights keep a few very noisy texels (at
    the limb, at a window's edge) from dominating the noise term. The central 80 % under-states a Gaussian's spread
    by ≈ 0.6 per dimension in variance; a colour region's variation is small, so keeping the under-statement is the
    conservative side of shrinkage. ``floor`` (log units) is removed from every principal standard deviation as
    well (variance floor²): a variation that small is not told apart from the estimate's systematic error."""
    K = d.shape[1]
    chi = np.sum(d ** 2 / nv, axis=1)
    core = chi <= np.quantile(chi, 0.8)
    dc, nvc = d[core], nv[core]
    w = 1.0 / np.mean(nvc, axis=1)
    cov = (dc * w[:, None]).T @ dc / np.sum(w) - np.diag(w @ nvc / np.sum(w))
    evals, evecs = np.linalg.eigh(0.5 * (cov + cov.T))
    return (evecs * np.maximum(evals - floor ** 2, 0.0)) @ evecs.T + 1e-12 * np.eye(K)


def _denoise(z, nz, labels, seen_mask, *, half_width=None, exclude=None):
    """Empirical-Bayes shrinkage of texel log colours towards their local plane, and of the plane towards their colour
    cluster's mean (step 6 of the module docstring).

    Parameters
    ----------
    z : array of shape (T, K)
        Log body band values of the seen texels, in the C order of ``seen_mask``'s True entries.
    nz : array of shape (T, K)
        Their noise variances (log units²).
    labels : array of int (T,)
        Colour cluster of each texel.
    seen_mask : array of bool (H, W)
        Which texels of the texture grid the rows of ``z`` are.
    half_width : int, optional
        Window half-width in texels (default :data:`DENOISE_HALF_WIDTH`).
    exclude : array of bool (T,), optional
        Texels left out of every local plane (they are still denoised, towards the plane of the others).

    Returns the denoised log colours, shape (T, K)."""
    h = DENOISE_HALF_WIDTH if half_width is None else int(half_width)
    out = z.copy()
    T, K = z.shape
    Hg, Wg = seen_mask.shape
    flat = np.flatnonzero(seen_mask.ravel())
    ty, tx = np.divmod(flat, Wg)
    for c in np.unique(labels):
        sel = np.flatnonzero(labels == c)
        if sel.size < 8:
            continue
        # the filters run on the cluster's bounding box alone (no texel of the cluster lies outside it)
        y0, y1 = ty[sel].min(), ty[sel].max() + 1
        x0, x1 = tx[sel].min(), tx[sel].max() + 1
        zg = np.zeros((y1 - y0, x1 - x0, K))
        wg = np.zeros_like(zg)
        zg[ty[sel] - y0, tx[sel] - x0] = z[sel]
        wg[ty[sel] - y0, tx[sel] - x0] = 1.0 / nz[sel] * (1.0 if exclude is None else ~exclude[sel, None])
        mu_g, v_g = _local_plane(zg, wg, h)
        zc, nc = z[sel], nz[sel]
        mu_t, v_t = mu_g[ty[sel] - y0, tx[sel] - x0], v_g[ty[sel] - y0, tx[sel] - x0]
        fit = np.all(np.isfinite(mu_t) & np.isfinite(v_t), axis=1)
        if fit.sum() < 8:
            continue
        # level 1: the cluster's robust mean μ_c (as a region's colour)
        mu_c = np.median(zc, axis=0)
        for _ in range(2):                           # drop the far tail, re-estimate
            chi = np.sum((zc - mu_c) ** 2 / nc, axis=1)
            core = chi <= np.quantile(chi, 0.8)
            w = 1.0 / nc[core]
            mu_c = np.sum(w * zc[core], axis=0) / np.sum(w, axis=0)
        # level 2: the local planes scatter about μ_c by the cluster's smooth variation Σ_g plus their own
        # variance V_t; each plane moves to its posterior mean. A uniform region (Σ_g ≈ 0) thus gets μ_c, also
        # where a highlight's residue bends the planes locally; a gradient (Σ_g ≫ V_t) keeps its planes.
        # Texels without a plane (no other texel of the cluster in the window) take the prior, μ_c and Σ_g.
        mu_t[~fit], v_t[~fit] = mu_c, 1e6
        Sigma_g = _robust_excess_cov(mu_t[fit] - mu_c, v_t[fit], floor=DENOISE_FLOOR)
        Vt = v_t[:, :, None] * np.eye(K)[None]
        G = np.linalg.solve(Sigma_g[None] + Vt, np.broadcast_to(Sigma_g, Vt.shape)).transpose(0, 2, 1)
        mu = mu_c + np.einsum("tij,tj->ti", G, mu_t - mu_c)           # Σ_g (Σ_g + V_t)⁻¹ (μ_t − μ_c)
        V = Sigma_g[None] - np.einsum("tij,jk->tik", G, Sigma_g)     # its posterior covariance
        # level 3: the texel about its plane, variation Σ_c, noise N_t; a texel far from its plane keeps its value
        d = zc - mu
        Sigma = _robust_excess_cov(d, nc + np.diagonal(V, axis1=1, axis2=2))
        chi_all = np.sum(d ** 2 / (nc + np.diagonal(V, axis1=1, axis2=2) + np.diag(Sigma)[None, :]), axis=1)
        inlier = chi_all <= OUTLIER_CHI2
        P = Sigma[None] + V                          # prior of the texel's true log colour: N(μ, Σ_c + V)
        Nt = nc[:, :, None] * np.eye(K)[None]
        gain = np.linalg.solve(P + Nt, d[:, :, None])[:, :, 0]
        post = mu + np.einsum("tij,tj->ti", P, gain)
        out[sel[inlier]] = post[inlier]
    return out


# -- spectra ---------------------------------------------------------------------------------------------------
def _texel_spectra(xt, E, camera, noise_rel):
    """S (T, W) on GRID_NM and the common α for texel body band values xt (T, K) under E (step 7)."""
    from ..spectral.common import band_matrix
    from ..spectral.reflectance import estimate_reflectance
    from ..spectral.reflectance.data import load_reflectance_basis

    G = band_matrix(camera) * E(GRID_NM)[None, :]                         # (K, W)
    logx = np.log(np.maximum(xt, 1e-300))
    rng = np.random.default_rng(2)
    sample = logx[rng.choice(logx.shape[0], size=min(logx.shape[0], 20000), replace=False)]
    centres, _ = _kmeans(sample, SPECTRAL_CENTRES, seed=1)
    labels = np.argmin(np.sum((logx[:, None, :] - centres[None, :, :]) ** 2, axis=2), axis=1)
    S_c, t_c, n_c = [], [], []
    for j in range(len(centres)):
        sel = labels == j
        if not sel.any():
            S_c.append(None), t_c.append(None), n_c.append(0)
            continue
        xc = np.exp(np.mean(logx[sel], axis=0))
        est = estimate_reflectance(xc, E, camera, noise=noise_rel)
        S_c.append(est.spectrum(GRID_NM)), t_c.append(est.scale), n_c.append(int(sel.sum()))
    used = [j for j in range(len(centres)) if n_c[j] > 0]
    n_arr = np.array([n_c[j] for j in used], float)
    t_arr = np.array([t_c[j] for j in used])
    alpha = float(np.exp(np.sum(n_arr * np.log(t_arr)) / n_arr.sum()))
    vis = (GRID_NM >= 400) & (GRID_NM <= 700)
    peak = max(float(np.max(S_c[j][vis]) * t_c[j] / alpha) for j in used)
    if peak > 1.0:
        alpha *= peak
    basis = load_reflectance_basis()
    R = basis.spectra()
    C = np.cov(R.T) + 1e-6 * np.eye(R.shape[1])
    S = np.empty((xt.shape[0], GRID_NM.size))
    for j in used:
        sel = labels == j
        S0 = S_c[j] * t_c[j] / alpha
        b = xt[sel] / alpha                                                 # (n, K)
        g0 = G @ S0
        N = np.diag((noise_rel * np.maximum(g0, 1e-3 * g0.max())) ** 2)
        gain = C @ G.T @ np.linalg.inv(G @ C @ G.T + N)                    # (W, K)
        S[sel] = S0[None, :] + (b - g0[None, :]) @ gain.T
    return np.clip(S, 0.0, 1.0), alpha


# -- the estimator ---------------------------------------------------------------------------------------------
def estimate_texture(captures, scenes, camera, *, materials=None, refine_texture=False, refine_options=None,
                     sharp_edges=None, edge_options=None, indirect_iterations=None, seed=1, **kwargs):
    """Estimate α, β, γ, n, E(λ) and a reflectance texture S(λ; u, v) from capture(s) of a textured object.

    Parameters
    ----------
    captures : list of arrays of shape (H, W, K)
        Band images (SPEC §2 units), one per scene.
    scenes : list of LoadedScene or paths
        The scene of each capture; the object must have UV coordinates.
    camera : reflectfit.sensors.Camera
    saturation : float, optional
        Band value at which the sensor saturates (pixels at or above it are not fitted).
    mask : array of shape (H, W) of bool, or a list of them, optional
        Pixels to fit.
    valid : list of (array of shape (H, W) of bool, or None), optional
        Per capture, False where the capture marks a pixel unusable (an assembled capture's ``valid`` channel,
        SPEC §6); such pixels are never fitted.
    texture_size : (int, int), optional
        Texture width and height (texels); default :func:`texture_size_for`.
    mode : {"textured"}, optional
        Accepted for older callers; the only mode. Whether the object is uniform or textured is decided by
        :func:`.uniform_or_textured.estimate_object` (``kind="auto"``, the command's default); ``"auto"`` is refused.
    progress : callable, optional
        ``progress(stage, fraction, message)`` as :class:`.estimate.Progress`.
    capture_names : list of str, optional
        Names for messages.
    illuminant_exclude : iterable of str, optional
        Passed to :func:`reflectfit.spectral.illuminant.estimate_illuminant`.
    illuminant : Spectrum, optional
        The illuminant's relative SPD (``estimate --illuminant SPD.csv|NAME``), as in the uniform pipeline: only its
        scale is estimated, from the highlight if one is seen (else the scene file's point-emitter luminance,
        β = 0). Without it and without a highlight, E is the scene file's emitter, with a warning.
    materials : int, optional
        Regularise the texture towards this many material reflectances
        (:func:`.texture_materials.apply_materials`); ``None``: the free texture.
    refine_texture : bool
        Refine the texture by differentiable rendering (:func:`.texture_refine.refine_texture`; off here, the
        command's default for a textured estimate; not with ``materials``); the result's
        ``diagnostics["texture_refinement"]`` says whether it was accepted.
    refine_options : dict, optional
        Keywords for :func:`.texture_refine.refine_texture` (iterations, spp, seed, ...).
    sharp_edges : bool, optional
        Reconstruct sharp colour boundaries below the texel size (:func:`.texture_edges.apply_edge_reconstruction`,
        after the refinement); default: yes unless ``materials`` is given (the materials' weights describe the
        classical texels), with which it cannot be combined. The edges are fitted on a raster
        :data:`.texture_edges.EDGE_FACTOR` times finer; with ``texture_size`` (or when that raster would pass
        :data:`MAX_TEXTURE_SIZE` a side) they are projected onto the classical raster (its accepted texels take the
        least-squares bilinear approximation of the finer raster), so the size asked for is the size written
        (:func:`.texture_edges.apply_edge_reconstruction`).
    edge_options : dict, optional
        Keywords for :func:`.texture_edges.reconstruct_edges` (``factor``, ``keep_size``).
    indirect_iterations : int, optional
        Steps of the indirect-light correction on scenes whose integrator renders interreflections (step 11;
        default :data:`.indirect.INDIRECT_ITERATIONS`; 0: none). No effect on other scenes.
    seed : int
        Base seed of the indirect-light renders.

    Returns
    -------
    TextureEstimate
    """
    from .texture_materials import apply_materials, check_count

    mode = kwargs.pop("mode", "textured")
    if mode != "textured":
        raise InputError(f"estimate_texture(mode={mode!r}): estimate_texture always estimates a texture; the uniform-"
                         "or-textured decision is estimate_object(kind='auto') in reflectfit.pipeline."
                         "uniform_or_textured (the command's default)")
    if sharp_edges is None:
        sharp_edges = materials is None
    if materials is not None:
        check_count(materials)
        if sharp_edges:
            raise InputError("the edge reconstruction and --materials cannot be combined (the materials' weights "
                             "describe the classical texels); give one of them")
        if refine_texture:
            raise InputError("the texture refinement and --materials cannot be combined (the materials' weights "
                             "describe the classical texture); give one of them")
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        result = _estimate_texture_direct(captures, scenes, camera, indirect_iterations=indirect_iterations,
                                          seed=seed, **kwargs)
    result.diagnostics["texture_size_given"] = kwargs.get("texture_size") is not None
    if refine_texture:
        result = apply_texture_refinement(result, captures, camera, progress=kwargs.get("progress"),
                                          **(refine_options or {}))
    if sharp_edges:
        from .texture_edges import apply_edge_reconstruction

        result = apply_edge_reconstruction(result, captures, camera, progress=kwargs.get("progress"),
                                           **(edge_options or {}))
    return result if materials is None else apply_materials(result, materials)


def _estimate_texture_direct(captures, scenes, camera, *, indirect_iterations=None, seed=1, **kwargs):
    """:func:`_estimate_texture`, with the indirect-light correction (step 11) on interreflecting scenes."""
    from ..forward import LoadedScene, load_scene
    from ..forward.scene import interreflection_depth
    from .indirect import INDIRECT_ITERATIONS, correct_indirect

    iterations = INDIRECT_ITERATIONS if indirect_iterations is None else int(indirect_iterations)
    if iterations < 0:
        raise InputError(f"indirect_iterations {iterations}: give 0 (no correction) or more")
    if len(captures) != len(scenes) or not captures:
        raise InputError(f"{len(captures)} capture(s) but {len(scenes)} scene(s)")
    loaded = [s if isinstance(s, LoadedScene) else load_scene(s, camera) for s in scenes]
    result = _estimate_texture(captures, loaded, camera, **kwargs)
    if iterations == 0 or not any(interreflection_depth(s) is not None for s in loaded):
        return result
    t_start = time.perf_counter()
    raw = [np.asarray(c, np.float64) for c in captures]
    # the refits see the captures minus interreflections: the pixels saturated (or marked invalid) in the captures
    # as they are stay out, at the saturation level the first fit used (given, or detected on them)
    saturation = result.diagnostics["saturation"]
    valid = kwargs.get("valid") or [None] * len(raw)
    valid = [(np.ones(c.shape[:2], bool) if v is None else np.asarray(v, bool))
             & (True if saturation is None else ~np.any(c >= saturation * (1.0 - 1e-5), axis=-1))
             for c, v in zip(raw, valid)]
    refit_kwargs = dict(kwargs, saturation=saturation, valid=valid)
    progress = kwargs.get("progress")
    timings = {}

    def refit(previous, corrected, last):                 # same scenes: the ray-cast pixel geometry is reused
        return _estimate_texture(corrected, loaded, camera, geometry=result.geometry, **refit_kwargs)

    final, _, images, summary = correct_indirect(
        result, raw, loaded, refit, params_of=lambda r: r.params, iterations=iterations, seed=seed,
        timings=timings, report=lambda it, n: progress("geometric", 0.0, f"indirect light {it + 1}/{n}")
        if progress else None)
    final.indirect_light = images
    final.warnings = list(dict.fromkeys(result.warnings + final.warnings))
    final.diagnostics["saturation"] = saturation
    final.diagnostics["indirect_correction"] = summary
    final.params.extra["diagnostics"] = final.diagnostics
    final.timings["indirect"] = timings.get("indirect", 0.0)
    final.timings["total"] = result.timings.get("total", 0.0) + time.perf_counter() - t_start
    return final


def direct_captures(result, captures):
    """The captures as the direct-light model of ``result`` sees them (float64): less the offsets it subtracted
    (``diagnostics["offsets"]``, :func:`.offsets.subtract_offsets`) and minus the interreflected light its
    indirect-light correction subtracted (:attr:`TextureEstimate.indirect_light`)."""
    from .offsets import subtract_offsets

    captures = subtract_offsets(captures, result.diagnostics.get("offsets"))
    if result.indirect_light is None:
        return captures
    return [c if ind is None else c - ind for c, ind in zip(captures, result.indirect_light)]


def apply_texture_refinement(result, captures, camera, *, progress=None, **options):
    """``result`` with its texture refined by differentiable rendering when the refinement is accepted
    (:func:`.texture_refine.refine_texture`); the refinement's summary goes to
    ``diagnostics["texture_refinement"]`` and its time to ``timings["refine"]`` either way. When ``result`` has
    reconstructed edges (``result.edges``) the texture they were made on is refined and the edges are made again
    on the result."""
    from .texture_refine import refine_texture

    if result.edges is not None:
        from .texture_edges import apply_edge_reconstruction

        edges, result.edges = result.edges, None
        result.params.reflectance = edges.base_texture
        result = apply_texture_refinement(result, captures, camera, progress=progress, **options)
        return apply_edge_reconstruction(result, captures, camera, progress=progress, factor=edges.factor,
                                         keep_size=edges.written_factor != edges.factor)

    def report(fraction, message):
        if progress:
            progress("refine", fraction, message)

    captures = [np.asarray(c, np.float64) for c in captures]
    refined = refine_texture(result, captures, camera, progress=report, **options)
    if refined.accepted:
        result.params.reflectance = refined.texture
    result.diagnostics["texture_refinement"] = refined.summary()
    result.timings["refine"] = refined.seconds
    result.timings["total"] = result.timings.get("total", 0.0) + refined.seconds
    result.refinement = refined
    if not refined.accepted:
        result.warnings.append("the texture refinement did not lower the held-out pixels' residual on both check "
                               "renders; the classical texture is kept")
    return result


def _estimate_texture(captures, scenes, camera, *, saturation=None, mask=None, valid=None, texture_size=None,
                      progress=None, capture_names=None, illuminant_exclude=None, illuminant=None, geometry=None):
    """The body of :func:`estimate_texture` (numpy floating-point warnings silenced: logs of zero are floored);
    ``geometry``, when given, is the scenes' :func:`.geometry.pixel_geometry` of an earlier call (it depends on the
    scenes only, not on the captures)."""
    from ..forward import LoadedScene, load_scene
    from ..forward.scene import interreflection_depth, require_uv
    from ..params import ModelParams
    from ..textures import ReflectanceTexture
    from .geometric import MIN_THETA_Q_SPAN_DEG, ModelWeights
    from .geometry import pixel_geometry
    from .offsets import dark_pixels, estimate_offset, offset_warning
    from ..spectral.illuminant import estimate_illuminant
    from .regions import base_regions, detect_saturation

    def report(stage, frac, msg=""):
        if progress:
            progress(stage, frac, msg)

    timings, warnings = {}, []
    t_start = time.perf_counter()
    captures = [np.asarray(c, np.float64) for c in captures]
    names = list(capture_names) if capture_names else [f"capture {i + 1}" for i in range(len(captures))]
    if len(captures) != len(scenes) or not captures:
        raise InputError(f"{len(captures)} capture(s) but {len(scenes)} scene(s)")
    loaded = [s if isinstance(s, LoadedScene) else load_scene(s, camera) for s in scenes]
    for s in loaded:
        require_uv(s)
    for name, c, s in zip(names, captures, loaded):
        if c.ndim != 3 or c.shape[-1] != camera.num_bands or c.shape[:2] != (s.height, s.width):
            raise InputError(f"{name}: expected an image of {s.width}×{s.height} pixels and {camera.num_bands} "
                             f"bands, got shape {c.shape}")
        if not np.all(np.isfinite(c)):
            raise InputError(f"{name}: NaN or infinite pixel values")
    gamma0, n0 = object_initial_guess(loaded[0])

    # geometry, regions, weights ---------------------------------------------------------------------------------
    t0 = time.perf_counter()
    report("geometry", 0.0, "ray casting")
    if geometry is None:
        geometry = [pixel_geometry(s, subsamples=3) for s in loaded]
    timings["geometry"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    if saturation is None:
        guesses = [g for g in (detect_saturation(c) for c in captures) if g is not None]
        if guesses:
            saturation = min(guesses)
            warnings.append(f"no --saturation given; a clipping plateau at {saturation:.6g} was found and pixels "
                            "at or above it are not fitted")
    masks = list(mask) if isinstance(mask, (list, tuple)) else [mask] * len(captures)
    # a capture's own `valid` channel (an assembled capture: saturated in some frame, or a flat of ~0): counted as
    # saturated by base_regions, never fitted
    valids = list(valid) if valid is not None else [None] * len(captures)
    if len(valids) != len(captures):
        raise InputError(f"{len(valids)} valid masks for {len(captures)} captures")
    regions = [base_regions(g, c, saturation=saturation, mask=m, valid=v)
               for g, c, m, v in zip(geometry, captures, masks, valids)]
    # offsets (a black level left in, ambient light) from the pixels the scene predicts dark, subtracted as the
    # uniform pipeline does (.offsets)
    capture_offsets = []
    for i, (s, r) in enumerate(zip(loaded, regions)):
        dark, sources = dark_pixels(s, r, interreflecting=interreflection_depth(s) is not None)
        off = estimate_offset(captures[i], dark, r.object & ~r.saturated, sources=sources)
        capture_offsets.append(off)
        if off is not None and off.significant:
            captures[i] = captures[i] - off.offset[None, None, :]
            warnings.append(offset_warning(names[i], off))
    rows = [r.rows(g) for r, g in zip(regions, geometry)]
    for name, c, r in zip(names, captures, regions):
        obj_values = c[r.object]
        if obj_values.size == 0 or float(np.max(obj_values)) <= 0.0:
            raise InputError(f"{name}: the capture is black where the object is (all object pixels ≤ 0)")
    for name, rr in zip(names, rows):
        if rr.size < 4 * BLOCK_PX:
            raise InputError(f"{name}: only {rr.size} object pixel(s) can be fitted; too few for a texture")
    weights = [ModelWeights(g, rr) for g, rr in zip(geometry, rows)]
    values = [c[g.pixels[rr, 0], g.pixels[rr, 1]] for c, g, rr in zip(captures, geometry, rows)]
    lit = np.concatenate([w.body() for w in weights]) > 0
    timings["regions"] = time.perf_counter() - t0

    # segment fit (steps 1–4) --------------------------------------------------------------------------------------
    t0 = time.perf_counter()
    report("geometric", 0.0, "blocks")
    fit = _SegmentFit(weights, values)
    offsets = np.cumsum([0] + [rr.size for rr in rows])
    grids = [np.concatenate([_block_ids(g, rr, shift) + 10 ** 7 * c for c, (g, rr) in enumerate(zip(geometry, rows))])
             for shift in BLOCK_SHIFTS]
    pixels = np.concatenate([g.pixels[rr] for g, rr in zip(geometry, rows)]).astype(float)
    n = n0
    # blocks only, with IRLS, on every shift of the grid; the median γ
    grid_fits = [_grid_fit(fit, pixels, _relabel(b), lit, gamma0=gamma0, n0=n0, warm=None) for b in grids]
    gamma, chosen, gamma_shifts = _median_grid_fit(grid_fits)
    xs, y, r, B, seg, w, noise = _grids_at(fit, grid_fits, chosen, gamma, n0)
    report("geometric", 0.4, f"γ = {gamma:.4g} rad (blocks)")

    A = fit.A
    labels = None
    centres = None
    for it in range(2):                                              # blocks ∩ colours, the same colours on every grid
        centres, labels = _body_clusters(fit.M, A, B, y, noise, lit)
        grid_fits = [_grid_fit(fit, pixels, _relabel(b * (MAX_COLOURS + 1) + labels), lit, gamma0=gamma0, n0=n0,
                               warm=gamma) for b in grids]
        gamma, chosen, gamma_shifts = _median_grid_fit(grid_fits)
        xs, y, r, B, seg, w, noise = _grids_at(fit, grid_fits, chosen, gamma, n0)
    report("geometric", 0.8, f"γ = {gamma:.4g} rad ({len(centres)} colours)")

    # highlights, θQ span, n ------------------------------------------------------------------------------------
    sig_noise = math.sqrt(float(np.sum(np.broadcast_to(noise[0] * float(np.median(fit.M)) + noise[1],
                                                        (camera.num_bands,)))))

    def highlight_pixels(B_, y_, x_):
        """Pixels whose interface signal is above 5 noise σ and 5 % of their body signal."""
        signal = B_ * float(np.sum(y_))
        return (signal > 5.0 * sig_noise) & (signal > 0.05 * A * np.maximum(x_.sum(1), 0))

    def interface_colour(y_):
        """Whether y could be an interface reflection's band values (:data:`INTERFACE_NEGATIVE_SHARE`)."""
        return float(np.sum(y_)) > 0 and float(np.min(y_)) >= -INTERFACE_NEGATIVE_SHARE * float(np.max(y_))

    def regrown(B_, y_):
        """The region fit with its regions grown on the values less this fit's interface (step 2c): (its result as
        :func:`_region_fit` returns it, the interface (N, K), its highlight pixels, and whether it found a
        highlight — ≥ 5 pixels of an interface colour)."""
        iface = B_[:, None] * np.maximum(y_, 0.0)[None, :]
        alt_ = _region_fit(fit, lit, noise, geometry, rows, gamma0=gamma0, n0=n0, interface=iface)
        hl_ = highlight_pixels(alt_[5], alt_[3], alt_[2])
        return alt_, iface, hl_, int(hl_.sum()) >= 5 and interface_colour(alt_[3])

    def lobe_confirmed(B_, y_):
        """Whether the regions grown without this fit's lobe show a highlight. Asked when the raw-grown regions
        explain the image (χ² gate) and find none: a real lobe then returns once its pixels are no longer regions
        of their own; a lobe fitted to what the bodies miss does not. An alternative that fails the χ² gate says
        nothing, and the lobe stands."""
        alt_, _, _, found = regrown(B_, y_)
        return found or not alt_[8] <= REGION_MAX_CHI2

    def negative_band(y_):
        k = int(np.argmin(y_))
        return f"its colour is negative in {camera.band_names[k]} ({y_[k] / max(float(np.max(y_)), 1e-300):.0%} " \
               "of its largest band)"

    refused = []                      # lobes found but not taken as a highlight, and why
    hl = highlight_pixels(B, y, xs)
    y_share_blocks = float(np.min(y) / np.max(y)) if float(np.max(y)) > 0 else math.nan
    gamma_ok = int(hl.sum()) >= 5 and interface_colour(y)
    if int(hl.sum()) >= 5 and float(np.sum(y)) > 0 and not gamma_ok:
        refused.append(f"the block fit's (γ {gamma:.3g} rad): {negative_band(y)}")
    highlight_fit = "blocks"

    # step 2b: the lobe as a level excess over each region's body; it decides when the block fit finds no
    # highlight, or when the body under the highlight has the highlight's own colour (a neutral body). The body
    # counts as neutral only if both fits say so: the level fit's own bodies are biased on a smooth blend (not
    # constant there), and that bias makes them look like its y (a four-colour blend with a grey gave 10.3° by
    # the block fit and ≤ 5° by the level fit, which then took E 8.3° off). So the level fit is not even run when
    # the block fit found a highlight on a chromatic body.
    def _angle(xb_, y_, h_):
        # per capture (the body under each capture's highlight), the largest: with the light moved the highlights
        # lie on different bodies, and one on a chromatic body is seen by the blocks by its colour
        if not h_.any() or float(np.sum(y_)) <= 0:
            return math.nan
        out = math.nan
        for c in range(len(rows)):
            hc = np.zeros_like(h_)
            hc[offsets[c]:offsets[c + 1]] = h_[offsets[c]:offsets[c + 1]]
            if not hc.any():
                continue
            xc = np.sum(A[hc, None] * np.maximum(xb_[hc], 0), axis=0)
            a = float(np.degrees(np.arccos(np.clip(xc @ y_ / max(np.linalg.norm(xc) * np.linalg.norm(y_), 1e-300),
                                                   -1, 1))))
            out = a if math.isnan(out) else max(out, a)
        return out

    angle_blocks = _angle(xs, y, hl) if gamma_ok else math.nan
    angle_level = body_angle = math.nan
    level = None

    # step 2c: the highlight over regions of one body colour. It decides when it finds a highlight (≥ 5 pixels, as
    # for the block fit), its rigid bodies explain the regions' pixels (median χ² per value at most REGION_MAX_CHI2
    # noise variances), and either the blocks found no highlight or it determines γ REGION_SE_RATIO times better
    # than they do (a broad lobe, as on a flat object, which the blocks' affine bodies take)
    se_blocks = se_regions = chi2_regions = gamma_regions = math.nan
    n_hl_regions = 0
    gamma_blocks = float(gamma) if gamma_ok else None
    region = region_interface = None
    regions_silent = False            # the region fit explains the image and finds no highlight
    if HIGHLIGHT_FIT == "regions" or (HIGHLIGHT_FIT == "blocks" and REGION_FIT):
        se_blocks = _gamma_rel_se(fit, seg, w, r, gamma, n, 3 if AFFINE else 1) if gamma_ok else math.inf
        region = _region_fit(fit, lit, noise, geometry, rows, gamma0=gamma0, n0=n0)
        gamma_regions, nr, xr, yr, rr_, Br, seg_r, w_r, chi2_regions, se_regions = region
        hl_r = highlight_pixels(Br, yr, xr)
        n_hl_regions = int(hl_r.sum())
        better = not gamma_ok or REGION_SE_RATIO * se_regions < se_blocks
        if n_hl_regions >= 5 and interface_colour(yr) and (HIGHLIGHT_FIT == "regions" or (
                chi2_regions <= REGION_MAX_CHI2 and better)):
            if gamma_ok:
                # the regions grown again on the values less the block fit's interface: a sphere's steep lobe cuts
                # pixels out of the raw-grown regions by their noise, which biases y; kept when it passes the χ²
                # gate and determines γ better (a false block lobe, as on a flat disk, makes it worse)
                alt, iface, hl_a, found = regrown(B, y)
                if alt[8] <= REGION_MAX_CHI2 and alt[9] < se_regions and found:
                    region, region_interface, hl_r = alt, iface, hl_a
                    gamma_regions, nr, xr, yr, rr_, Br, seg_r, w_r, chi2_regions, se_regions = region
                    n_hl_regions = int(hl_r.sum())
            gamma, n, xs, y, r, B, hl, gamma_ok = gamma_regions, nr, xr, yr, rr_, Br, hl_r, True
            highlight_fit = "regions"
        else:
            region = None
            regions_silent = chi2_regions <= REGION_MAX_CHI2 and n_hl_regions < 5
            if gamma_ok and regions_silent and not lobe_confirmed(B, y):
                refused.append(f"the block fit's (γ {gamma:.3g} rad): not seen by the regions grown without it")
                gamma_ok = False
    region_summary = {"gamma_blocks": gamma_blocks, "gamma_block_shifts": gamma_shifts,
                      "y_min_share_blocks": y_share_blocks,
                      "gamma_regions": gamma_regions, "gamma_rel_se_blocks": se_blocks,
                      "gamma_rel_se_regions": se_regions, "regions_chi2": chi2_regions,
                      "highlight_pixels_regions": n_hl_regions, "refused": refused,
                      "regions_grown_on": "raw" if region_interface is None else "body (less the block fit's interface)"}
    if region is not None:
        body_angle = _angle(xs, y, hl)
    elif not gamma_ok or HIGHLIGHT_FIT == "level" or not angle_blocks > NEUTRAL_BODY_DEG:
        level = _level_fit(fit, lit, noise, gamma0=gamma0, n0=n0, warm=None)
        gl, nl, xl, yl, rl, Bl, seg_l, w_l = level
        hl_l = highlight_pixels(Bl, yl, xl)
        angle_level = _angle(xl, yl, hl_l)
        body_angle = angle_level if math.isnan(angle_blocks) else max(angle_level, angle_blocks)
        if (not gamma_ok or HIGHLIGHT_FIT == "level" or body_angle <= NEUTRAL_BODY_DEG) \
                and int(hl_l.sum()) >= 5 and float(np.sum(yl)) > 0:
            if not interface_colour(yl):
                refused.append(f"the level fit's (γ {gl:.3g} rad): {negative_band(yl)}")
                level = None
            elif regions_silent and not lobe_confirmed(Bl, yl):
                refused.append(f"the level fit's (γ {gl:.3g} rad): not seen by the regions grown without it")
                level = None
            else:
                gamma, n, xs, y, r, B, hl, gamma_ok = gl, nl, xl, yl, rl, Bl, hl_l, True
                highlight_fit = "level"
        else:
            level = None
    else:
        body_angle = angle_blocks
    tq = []
    for c, (g, rr) in enumerate(zip(geometry, rows)):
        h = hl[offsets[c]:offsets[c + 1]]
        if h.any():
            tq.append(np.where(g.visible[rr[h]], g.theta_q()[rr[h]], np.nan).ravel())
    span = float(np.degrees(np.nanmax(np.concatenate(tq)) - np.nanmin(np.concatenate(tq)))) if tq else 0.0
    n_ok = False
    if gamma_ok and span >= MIN_THETA_Q_SPAN_DEG:
        if region is not None:
            g2, n2, xs2, y2, r2, B2, seg_r, w_r, _, _ = _region_fit(fit, lit, noise, geometry, rows, gamma0=gamma0,
                                                                 n0=n0, fit_n=True, warm=gamma,
                                                                 interface=region_interface)
        elif level is not None:
            g2, n2, xs2, y2, r2, B2, seg_l, w_l = _level_fit(fit, lit, noise, gamma0=gamma0, n0=n0, fit_n=True,
                                                              warm=gamma)
        else:
            g2, n2, xs2, y2, r2, B2 = fit.fit(seg, w, gamma0=gamma0, n0=n0, fit_n=True, warm=gamma)
        if abs(n2 - n0) > 1e-6:
            gamma, n, xs, y, r, B = g2, n2, xs2, y2, r2, B2
            n_ok = True
    elif gamma_ok:
        warnings.append(f"n is not determined: the highlight spans only {span:.1f}° of θQ "
                        f"(< {MIN_THETA_Q_SPAN_DEG:g}°), so only β·F is seen; n = {n0:g} assumed")
    if not gamma_ok:
        if refused:
            warnings.append("no highlight: the lobes fitted are taken as shading or texture that the bodies miss, "
                            "not an interface reflection (" + "; ".join(refused) + "); γ and β are not "
                            f"determined, γ = {gamma0:g} rad assumed, β = 0")
        else:
            warnings.append(f"no highlight visible ({int(hl.sum())} highlight pixel(s)): γ and β are not "
                            f"determined; γ = {gamma0:g} rad assumed, β = 0")
        if refused:
            hl = np.zeros_like(hl)
        highlight_fit = "none"
        gamma, n = gamma0, n0
        B = fit.B(gamma, n)
        y = np.zeros(camera.num_bands)
    if region is not None:                       # the region fit's segments, weights and constant bodies
        seg_g, w_g, D, fit.D = seg_r, w_r, fit.D, None
        n_coef = (int(seg_g.max()) + 1) * camera.num_bands
    elif level is not None:                      # the level fit's segments, weights and constant bodies
        seg_g, w_g, D, fit.D = seg_l, w_l, fit.D, None
        n_coef = (int(seg_g.max()) + 1) * camera.num_bands
    else:
        seg_g, w_g, D = seg, w, fit.D
        n_coef = (int(seg.max()) + 1) * (3 if AFFINE else 1) * camera.num_bands
    sigma2 = float(np.sum(w_g[:, None] * r ** 2) / max(r.size - n_coef - y.size - 1, 1))
    se_gamma = _gamma_stderr(fit, seg_g, w_g, gamma, n, sigma2) if gamma_ok else math.nan
    fit.D = D
    timings["geometric"] = time.perf_counter() - t0
    report("geometric", 1.0, f"γ = {gamma:.4g} rad")

    # body colours per pixel ---------------------------------------------------------------------------------
    t0 = time.perf_counter()
    report("spectra", 0.0, "texels")
    good = lit & (A > 0.02 * np.max(A))

    # texels (steps 5, 6), alternating with y (step 6b) ----------------------------------------------------------
    footprint_size = texture_size_for(geometry, rows)
    size = tuple(int(s) for s in texture_size) if texture_size is not None else footprint_size
    Wt, Ht = size
    # γ from the texels (GAMMA_FROM_TEXELS) with one capture: the body under the highlight is the planes' prediction
    # from the texels round it, so only where texels resolve the capture's pixel footprint (a coarser texture pools
    # the lobe into the texels and γ drifts in each pass: 96×72, 32×16 texels, +22 %), and not after the level fit
    # (a neutral body, whose texels have the lobe's colour: lines, +14 %)
    refit_gamma = GAMMA_FROM_TEXELS and (len(rows) > 1 or (
        highlight_fit != "level" and Wt >= footprint_size[0] and Ht >= footprint_size[1]))
    T = Wt * Ht
    K = camera.num_bands
    var_x = (noise[0] * np.maximum(fit.M, 0) + noise[1]) / np.maximum(A, 1e-300)[:, None] ** 2
    y_log = [y.copy()]
    gamma_log = [float(gamma)]
    sel_c = [good[offsets[c]:offsets[c + 1]] for c in range(len(rows))]
    footprints = [_Footprints(g, rr[u], size) for g, rr, u in zip(geometry, rows, sel_c)]
    vs = [np.maximum(var_x[offsets[c]:offsets[c + 1]][u], 1e-300) for c, u in enumerate(sel_c)]
    blend = perp = None
    # the region fit's y (step 2c) already has each region's own body under the lobe: steps 6b and 6c, which
    # predict the body under the highlight from the texels around it for the block fit's y, are not run after it
    rigid_y = highlight_fit == "regions"
    for it in range(Y_ITERATIONS + 1):
        last = it == Y_ITERATIONS or not gamma_ok or rigid_y
        if last and gamma_ok and BLEND_INTERFACE and not rigid_y and len(rows) == 1:
            # step 6c: y with the body under the highlight a harmonic blend of the colours round it, when the
            # evidence says it is a blend that model explains (.texture_blend). One capture only: with several,
            # the texels under one capture's highlight are seen without it in another, and the alternation's y
            # (step 6b) already has their body; the blend's spatial model would replace that measurement
            capture_of = np.repeat(np.arange(len(rows)), np.diff(offsets))
            var_m = noise[0] * np.maximum(fit.M, 0) + noise[1]
            # γ where no body colour round the highlight reaches (reported, not used: see above BLEND_INTERFACE)
            perp = gamma_perpendicular(A[good], fit.M[good], np.maximum(var_m[good], 1e-300), pixels[good], y,
                                       lambda g: fit.B(g, n)[good], gamma)
            blend = fit_blend_interface(A[good], B[good], fit.M[good], np.maximum(var_m[good], 1e-300),
                                        pixels[good], y, groups=capture_of[good])
            if blend.usable():
                y = np.maximum(blend.y, 0.0)
                y_log.append(y.copy())
        xp = (fit.M - B[:, None] * y[None, :]) / np.maximum(A, 1e-300)[:, None]
        xs_c = [xp[offsets[c]:offsets[c + 1]][u] for c, u in enumerate(sel_c)]
        share_c = None
        if not last:                                 # interface share of each pixel's signal (DENOISE_INTERFACE_MAX)
            share = B * np.sum(y) / np.maximum(B * np.sum(y) + A * np.sum(np.maximum(xp, 0.0), axis=1), 1e-300)
            share_c = [share[offsets[c]:offsets[c + 1]][u] for c, u in enumerate(sel_c)]
        texel_x, has, seen, nz, vt = _texels(footprints, xs_c, vs, size, centres, deconvolve=last,
                                             interface=share_c)
        if last:
            break
        # y from the highlights with every pixel's body colour predicted by its denoised texels (the regions'
        # colours, not the pixel's own): y = Σ B (m − A x̂) / Σ B²
        xhat = np.full_like(xp, np.nan)
        for c, (fp, u) in enumerate(zip(footprints, sel_c)):
            xhat[offsets[c] + np.flatnonzero(u)] = fp.view(texel_x)
        use = good & np.all(np.isfinite(xhat), axis=1)
        resid = fit.M[use] - A[use, None] * xhat[use]
        if refit_gamma:
            # γ too is fitted to the highlights with that body (a 1-D search about the current γ): with several
            # captures the texels under one highlight are seen without it in another; with one, the body under
            # it is the planes' prediction from the body round it, which follows a body varying inside the block
            # fit's blocks better than their affine bodies do. γ's standard error is the block fit's curvature
            # term (se_gamma above) with the refit's movement among the disagreements of step 6d
            gamma, B = _gamma_from_texels(fit, use, w, resid, gamma, n)
            gamma_log.append(float(gamma))
        y = np.maximum((w[use] * B[use]) @ resid / max(float(np.sum(w[use] * B[use] ** 2)), 1e-300), 0.0)
        y_log.append(y.copy())
    if not has.any():
        raise InputError(f"{names[0]}: no texel is seen by a lit pixel")
    timings["texels"] = time.perf_counter() - t0

    # spectra (step 7) ----------------------------------------------------------------------------------------
    t0 = time.perf_counter()
    report("spectra", 0.4, "illuminant")
    lum_ref = reference_luminance(loaded[0])
    ill = None
    seen_y = bool(gamma_ok and np.any(y > 0))
    if illuminant is not None:
        # the illuminant's shape is given (as in the uniform pipeline): only its scale, from the highlight if any
        from ..spectral.illuminant import fixed_illuminant

        ill = fixed_illuminant(illuminant, camera, np.maximum(y, 0.0) if seen_y else None)
        s_lum = lum_ref / max(luminance(ill.spectrum), 1e-300)
        E = ill.spectrum.scaled(s_lum)
        beta = 1.0 / s_lum if seen_y else 0.0
        if not seen_y:
            warnings.append("no highlight: β = 0 and the given illuminant's scale is the scene file's "
                            "point-emitter luminance")
    elif seen_y:
        kw = {} if illuminant_exclude is None else {"exclude": tuple(illuminant_exclude)}
        # y carries no standard errors here (the uniform pipeline passes the geometric fit's) and a model bias of a
        # few per cent per band on blends: the pooled calibration of E's draws, not the family-conditional one,
        # which trusts the stated noise where a family fits (benchmarks/RESULTS_textures.md, "E's 68 % interval")
        ill = estimate_illuminant(np.maximum(y, 0.0), camera, conditional=False, **kw)
        E_y = ill.spectrum.on_grid(GRID_NM)
        s_lum = lum_ref / max(luminance(E_y), 1e-300)
        E = E_y.scaled(s_lum)
        beta = 1.0 / s_lum
    else:
        E = scene_illuminant(loaded[0])
        beta = 0.0
        warnings.append("the illuminant's spectrum is not determined (no highlight): the scene file's "
                        "point-emitter intensity is assumed, and β = 0; give its spectrum with --illuminant "
                        "for a correct S")
    report("spectra", 0.6, "reflectance texture")
    rel_noise = float(np.clip(np.median(np.sqrt(nz)), 1e-3, 0.5))
    S_grid, alpha = _texel_spectra(texel_x[has], E, camera, rel_noise)
    wl = TEXTURE_WAVELENGTHS_NM
    S_tex = np.zeros((T, wl.size), np.float32)
    interp = np.stack([np.interp(wl, GRID_NM, row) for row in np.eye(GRID_NM.size)], axis=0)   # (W_grid, C)
    S_tex[has] = (S_grid @ interp).astype(np.float32)
    seen_frac = np.clip(np.where(has, seen, 0.0), 0.0, 1.0).reshape(Ht, Wt)
    seen_mask = has.reshape(Ht, Wt)
    timings["spectra"] = time.perf_counter() - t0

    # fill (step 8) ---------------------------------------------------------------------------------------------
    t0 = time.perf_counter()
    report("spectra", 0.9, "unseen texels")
    area_num, area_den = np.zeros(T), np.zeros(T)
    for fp in footprints:
        a_n, a_d = fp.texel_area()
        area_num += a_n
        area_den += a_d
    texel_area = (np.where(area_den > 0, area_num / np.maximum(area_den, 1e-300), np.nan) / T).reshape(Ht, Wt)
    fill = choose_fill(S_tex.reshape(Ht, Wt, wl.size), seen_mask, wavelengths_nm=wl, area=texel_area)
    values = fill_unseen(S_tex.reshape(Ht, Wt, wl.size), seen_mask, fill, area=texel_area)
    texture = ReflectanceTexture(wl, values, seen_frac, name="estimated reflectance texture")
    timings["fill"] = time.perf_counter() - t0

    determined = {"alpha": True, "beta": bool(gamma_ok), "gamma": bool(gamma_ok), "n": bool(n_ok)}
    se_terms = None
    if gamma_ok:
        se_gamma, se_terms = gamma_stderr_terms(gamma, se_gamma, passes=gamma_log, grids=gamma_shifts,
                                                highlight_fit=highlight_fit, perpendicular=perp)
    stderr = {"alpha": math.nan, "beta": math.nan, "gamma": se_gamma, "n": math.nan}
    diagnostics = {
        "convention": "E scaled to the CIE luminance of the scene file's point-emitter intensity; one alpha for the "
                      "texture (count-weighted geometric mean of the colour centres' Wiener scales, max S <= 1 "
                      "over 400-700 nm); the texture holds S",
        "method": "textured: segment variable projection, dichromatic body colours, empirical-Bayes texels",
        "texture_size": [Wt, Ht], "texels_seen": int(seen_mask.sum()), "unseen_fill": fill.summary(),
        "colour_clusters": int(len(centres)),
        "illuminant_determined": ill is not None and illuminant is None,
        "illuminant_source": "given" if illuminant is not None else ("estimated" if ill is not None else "assumed"),
        "illuminant_family": ill.family if ill is not None and illuminant is None else None,
        "band_values_y": [float(v) for v in y], "noise_model": {"a": np.asarray(noise[0]).tolist(),
                                                                 "b": np.asarray(noise[1]).tolist()},
        "theta_q_span_deg": span, "highlight_pixels": int(hl.sum()), "highlight_fit": highlight_fit,
        "highlight_body_angle_deg": body_angle, "highlight_body_angle_block_deg": angle_blocks,
        "highlight_body_angle_level_deg": angle_level,
        "highlight_regions": region_summary,
        "gamma_assumed_rad": float(gamma0), "n_assumed": float(n0),
        "saturation": None if saturation is None else float(saturation),
        "regions": [rg.counts() for rg in regions], "captures": names, "scenes": [s.path for s in loaded],
        "model_evaluations": fit.calls,
        "blend_interface": None if blend is None else dict(blend.summary(), used=bool(blend.usable())),
        "gamma_stderr_terms": se_terms,
        "offsets": [None if o is None else o.to_json() for o in capture_offsets],
        "gamma_perpendicular": None if perp is None else {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in perp.items()},
    }
    # E's 68 % interval (SPEC §3) as the uniform pipeline gives it: the estimate's calibrated posterior draws on the
    # same luminance scale; a point where E is given or assumed. A texture has no per-texel interval.
    if illuminant is None and ill is not None and ill.samples is not None:
        E_lo, E_hi = (b * s_lum for b in ill.interval())
        # widened to the intervals of E from the estimator's other estimates of y (step 7): the noise alone does
        # not hold a bias of y from the body under the highlight
        from ..spectral.common import spectral_angle_deg

        angles = []
        for y_alt in _highlight_alternatives(y_log, blend is not None and blend.usable()):
            if np.allclose(y_alt, y) or not np.any(y_alt > 0):
                continue
            alt = estimate_illuminant(np.maximum(y_alt, 0.0), camera, conditional=False, **kw)
            s_alt = lum_ref / max(luminance(alt.spectrum.on_grid(GRID_NM)), 1e-300)
            lo_alt, hi_alt = (b * s_alt for b in alt.interval())
            E_lo, E_hi = np.minimum(E_lo, lo_alt), np.maximum(E_hi, hi_alt)
            angles.append(float(spectral_angle_deg(alt.spectrum.on_grid(GRID_NM).values, E(GRID_NM))))
        diagnostics["illuminant_interval_alternatives_deg"] = angles
    else:
        E_lo = E_hi = E(GRID_NM)
    extra = {"diagnostics": diagnostics,
             "illuminant_interval": {"wavelengths": [float(w) for w in GRID_NM], "lower": [float(v) for v in E_lo],
                                     "upper": [float(v) for v in E_hi]},
             "spectra_source": {"illuminant": diagnostics["illuminant_source"], "reflectance": "estimated"}}
    params = ModelParams(alpha=float(alpha), beta=float(beta), gamma=float(gamma), n=float(n), reflectance=texture,
                         illuminant=Spectrum(GRID_NM, E(GRID_NM), name="estimated illuminant"), stderr=stderr,
                         determined=determined, extra=extra)
    texel_var = np.full((T, K), np.nan)
    texel_var[has] = vt
    timings["total"] = time.perf_counter() - t_start
    report("spectra", 1.0, "done")
    diagnostics["y_iterations"] = [[float(v) for v in yy] for yy in y_log]
    # γ before and after each refit to the texels' body (GAMMA_FROM_TEXELS; one entry when it was not made)
    diagnostics["gamma_iterations"] = gamma_log
    return TextureEstimate(params=params, gamma_rad=float(gamma), n=float(n), y=y,
                           pixel_x=[xp[offsets[c]:offsets[c + 1]] for c in range(len(rows))],
                           pixel_labels=[labels[offsets[c]:offsets[c + 1]] for c in range(len(rows))],
                           colours=np.exp(centres), texel_x=texel_x.reshape(Ht, Wt, K), noise=noise, rows=rows,
                           determined=determined, stderr=stderr, geometry=geometry, scenes=loaded,
                           timings=timings, warnings=warnings,
                           diagnostics=diagnostics, texel_var=texel_var.reshape(Ht, Wt, K), fill=fill,
                           texel_area=texel_area)
