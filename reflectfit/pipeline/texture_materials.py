"""A reflectance texture regularised towards K materials: K reflectance spectra and per-texel mixing weights
(``reflectfit estimate --textured --materials K``, issue 9).

Defines :class:`MaterialFactorisation` and :func:`factorise_materials` (the factorisation of texel band values),
:class:`TextureMaterials` and :func:`apply_materials` (a :class:`~.texture.TextureEstimate` whose texture is
rebuilt from K materials), :func:`check_count`, and the constants of the method.

Model
-----
A painted object is a few pigments side by side; a texel on a boundary, or under a soft blend, holds an area
mixture of them. Each seen texel t is modelled as a convex mixture of M material reflectances S_m:

    S_t = Σ_m w_tm S_m,      w_tm ≥ 0,  Σ_m w_tm = 1.

Band values are linear in S, so the same mixture holds for the texels' body band values
x_tk = α ∫ E S_t c_k dλ (step 6 of :mod:`.texture`): x_t = Σ_m w_tm X_m with X_mk = α ∫ E S_m c_k dλ. The weights
on the simplex keep every mixture inside 0..1 when the materials are.

Method
------
1. **factorisation in band space** (:func:`factorise_materials`), on the texels' body band values x_t with the
   noise variances v_tk of their pooled values before denoising (``TextureEstimate.texel_var``: texels seen by
   more, better-lit pixels count more). Initialised by k-means++ (Arthur & Vassilvitskii 2007,
   ``scipy.cluster.vq.kmeans2`` with a fixed seed) on the texels' log band values in units of their median
   noise, over the texels measured at least half as well as the median (the noisiest, grazing ones do not seed
   a material); X_m is the precision-weighted mean of its cluster. Then alternating:

   * **weights** — per texel, fully constrained least squares, argmin Σ_k (x_tk − Σ_m w_tm X_mk)² / v_tk on the
     simplex (non-negative least squares, ``scipy.optimize.nnls``, with the sum-to-one condition as an extra row
     weighted by :data:`SUM_WEIGHT`; Heinz & Chang 2001);
   * **materials** — each X_m is the precision-weighted median of the texels in which it has a weight of at
     least :data:`PURE_WEIGHT` (its nearly pure texels); a material with fewer than :data:`MIN_PURE_TEXELS` of
     them (a pigment seen only in mixtures) is fitted by least squares to what the other materials leave.

   Not least squares for the materials: with free materials the least-squares fit is not identified from noisy
   pure texels — moving a material outwards lets the weights fit the noise of the texels beyond it (the simplex
   of noisy points is larger than the true one) — so alternating least squares drifts outwards and does not
   converge. The mean of the nearly pure texels does not drift, but at soft boundaries the texels just inside
   the threshold are mixtures on one side of the material and bias it; their median follows the mass of pure
   texels (it assumes that most texels above the threshold are pure, as in painted regions). The comparison is
   in benchmarks/RESULTS_textures.md.

   The alternation runs on a fixed-seed sample of :data:`LEARN_TEXELS` seen texels until no material moves by
   more than :data:`TOLERANCE` (relative) or for :data:`MAX_ITERATIONS`; the materials are then polished on
   every seen texel and the weights of every seen texel solved with them.
2. **spectra** — each material's S_m is found from the free texture's spectra (the project's locally weighted
   Wiener estimate per texel, :mod:`reflectfit.spectral.reflectance`: 0..1 and as smooth as measured
   reflectances) by the same rule with the final weights — per wavelength, the median over its nearly pure
   texels weighted by their precision (inverse mean relative variance) — clipped to 0..1. The texture keeps the
   free texture's α.
3. **texture** — S_t = Σ_m w_tm S_m on the texture's wavelengths; it replaces the free texture as
   ``params.reflectance`` (written as reflectance.exr, SPEC §7), so rendering needs nothing new. Unseen texels take
   weights filled by the free texture's fill rule (the same fade length L and area weights,
   :func:`.texture_fill.fill_unseen`): the rule is linear in the values, so their spectrum is the K-material
   texture's seen spectra filled by that rule; they keep ``seen`` = 0.
4. **report** — each material's colour (sRGB under CIE D65, a reflectance of 1 is white), the share of the seen
   texels in which it has the largest weight, and how far the K-material texture departs from the free one:
   CIEDE2000 per seen texel under D65, median and 95th percentile.

References
----------
D. C. Heinz, C.-I Chang, "Fully constrained least squares linear spectral mixture analysis method for material
quantification in hyperspectral imagery", IEEE Trans. Geoscience and Remote Sensing 39(3), 529–545, 2001.
D. Arthur, S. Vassilvitskii, "k-means++: the advantages of careful seeding", SODA 2007.
"""

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..spectra import GRID_NM

__all__ = ["MaterialFactorisation", "factorise_materials", "TextureMaterials", "apply_materials", "check_count",
           "material_delta_e00", "LEARN_TEXELS", "MAX_ITERATIONS", "TOLERANCE", "PURE_WEIGHT", "MIN_PURE_TEXELS", "SUM_WEIGHT",
           "SEED"]

#: Seen texels (a fixed-seed sample) on which the materials are learnt; every seen texel then gets its weights.
LEARN_TEXELS = 4000
#: Most alternations of weights and materials.
MAX_ITERATIONS = 100
#: The alternation stops when no material's band value moves by more than this fraction of the largest one.
TOLERANCE = 1e-6
#: A texel whose largest weight is at least this counts as pure for that material (materials step).
PURE_WEIGHT = 0.9
#: A material with fewer pure texels than this is fitted by least squares to the mixtures instead.
MIN_PURE_TEXELS = 5
#: Weight of the sum-to-one row in each texel's non-negative least squares (Heinz & Chang's δ), relative to band
#: values scaled to O(1): the weights sum to 1 within ~1/δ² of the texel's residual before they are renormalised.
SUM_WEIGHT = 1e3
#: Seed of the k-means++ initialisation and of the learning sample.
SEED = 0


def check_count(count):
    """``count`` as an int ≥ 1, or a one-line :class:`InputError`."""
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise InputError(f"materials: the number of materials must be an integer >= 1, got {count!r}")
    return int(count)


@dataclass
class MaterialFactorisation:
    """Result of :func:`factorise_materials`.

    Attributes
    ----------
    weights : array of shape (T, M)
        Each texel's mixing weights (≥ 0, rows sum to 1).
    materials : array of shape (M, K)
        The materials' band values (≥ 0, the units of ``x``).
    stderr : array of shape (M, K)
        Standard errors of ``materials`` under the noise variances given (band units; NaN for a material no
        texel uses).
    objective : list of float
        Σ (x − w X)² / v over the learning sample (band values scaled to O(1), variances normalised by their
        median) after each alternation; the first entry: the initialisation.
    iterations : int
    converged : bool
        Whether the relative decrease fell below :data:`TOLERANCE` within :data:`MAX_ITERATIONS`.
    initial : array of shape (M, K)
        The k-means++ materials the alternation started from.
    pure : array of shape (M,) of bool
        Whether each material was estimated from its nearly pure texels (else by least squares from mixtures).
    """

    weights: np.ndarray
    materials: np.ndarray
    stderr: np.ndarray
    objective: list = field(default_factory=list)
    iterations: int = 0
    converged: bool = False
    initial: np.ndarray = None
    pure: np.ndarray = None


def _weights_step(x, q, X):
    """Fully constrained least squares per texel: argmin_w Σ_k q_tk (x_tk − w·X_:k)², w ≥ 0, Σ w = 1 (rows of
    ``x`` (T, K) and relative band precisions ``q`` (T, K); ``X`` (M, K)). Returns (T, M)."""
    from scipy.optimize import nnls

    T, K = x.shape
    M = X.shape[0]
    if M == 1:
        return np.ones((T, 1))
    sq = np.sqrt(q)
    A = np.empty((K + 1, M))
    b = np.empty(K + 1)
    A[K] = SUM_WEIGHT
    b[K] = SUM_WEIGHT
    Xt = X.T
    W = np.empty((T, M))
    for t in range(T):
        A[:K] = Xt * sq[t][:, None]
        b[:K] = x[t] * sq[t]
        W[t] = nnls(A, b)[0]
    s = W.sum(axis=1, keepdims=True)
    bad = s[:, 0] <= 0
    W[bad] = 1.0 / M
    s[bad] = 1.0
    return W / s


def _weighted_median(x, p):
    """Per column, the median of ``x`` (N, K) with weights ``p`` (N, K) (the inverted-CDF definition)."""
    return np.array([np.quantile(x[:, k], 0.5, weights=p[:, k], method="inverted_cdf") for k in range(x.shape[1])])


def _materials_step(x, p, W, X):
    """Materials from the weights (step 1 of the module docstring): each material the precision-weighted median
    of the texels in which it has a weight ≥ :data:`PURE_WEIGHT`; a material with fewer than
    :data:`MIN_PURE_TEXELS` such texels is fitted by least squares to what the other materials leave,
    X_mk = Σ_t p_tk w_tm r_tk / Σ_t p_tk w_tm² (r = x − Σ_{n≠m} w_n X_n), clipped at 0; a material no texel uses
    keeps its row of ``X``. Returns (X (M, K), stderr (M, K), pure (M,) bool); the median's standard error is
    √(π/2) times the weighted mean's."""
    M, K = X.shape
    X = X.copy()
    se = np.full((M, K), np.nan)
    pure = np.zeros(M, bool)
    top = np.argmax(W, axis=1)
    is_pure = np.max(W, axis=1) >= PURE_WEIGHT
    for m in range(M):
        sel = is_pure & (top == m)
        if sel.sum() >= MIN_PURE_TEXELS:
            X[m] = _weighted_median(x[sel], p[sel])
            se[m] = math.sqrt(math.pi / 2.0) / np.sqrt(np.sum(p[sel], axis=0))
            pure[m] = True
    for m in np.flatnonzero(~pure):
        w = W[:, m]
        if np.sum(w) <= 1e-9 * W.shape[0]:
            continue
        r = x - W @ X + w[:, None] * X[m][None, :]
        den = np.sum(p * w[:, None] ** 2, axis=0)
        X[m] = np.maximum(np.sum(p * w[:, None] * r, axis=0) / den, 0.0)
        se[m] = 1.0 / np.sqrt(den)
    return X, se, pure


def _objective(x, p, W, X):
    return float(np.sum(p * (x - W @ X) ** 2))


def _initial_materials(x, p, count, seed):
    """k-means++ on log x in units of the median log-noise per band, over the texels measured at least half as
    well as the median; each material the precision-weighted mean band values of its cluster (M, K)."""
    import warnings

    from scipy.cluster.vq import kmeans2

    floor = 1e-6 * max(float(np.max(x)), 1e-300)
    xf = np.maximum(x, floor)
    log_sd = np.sqrt(1.0 / (p * xf ** 2))                            # δ-method sd of log x (T, K)
    unit = np.median(log_sd, axis=0)
    z = np.log(xf) / unit[None, :]
    noise = np.sqrt(np.mean((log_sd / unit[None, :]) ** 2, axis=1))
    good = noise <= 2.0 * np.median(noise)
    if good.sum() < count:
        good = np.ones(x.shape[0], bool)
    if count == 1:
        labels = np.zeros(x.shape[0], int)
        centres = z[good].mean(axis=0, keepdims=True)
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")        # an empty cluster is handled below
            centres, _ = kmeans2(z[good], count, iter=30, minit="++", seed=seed)
        labels = np.argmin(np.sum((z[:, None, :] - centres[None, :, :]) ** 2, axis=2), axis=1)
    X = np.empty((count, x.shape[1]))
    for m in range(count):
        sel = labels == m
        if sel.any():
            X[m] = np.sum(p[sel] * x[sel], axis=0) / np.sum(p[sel], axis=0)
        else:                                           # an empty cluster: its centre, back in band units
            X[m] = np.exp(centres[m] * unit)
    return X


def factorise_materials(x, variance, count, *, learn=LEARN_TEXELS, seed=SEED):
    """Factorise texel body band values into ``count`` materials and per-texel weights on the simplex.

    Parameters
    ----------
    x : array of shape (T, K)
        Body band values of T texels (finite, ≥ 0; band units).
    variance : array of shape (T, K) or (T,)
        Their noise variances (band units², > 0); the fit weights each value by its inverse.
    count : int
        Number of materials M, 1 ≤ M ≤ T.
    learn : int
        Texels (a fixed-seed sample) the materials are learnt on; every texel then gets its weights.
    seed : int
        Seed of the initialisation and of the sample.

    Returns
    -------
    MaterialFactorisation

    Raises
    ------
    reflectfit.errors.InputError
        ``count`` not an integer ≥ 1 or more than T; shapes that do not match; NaN, infinite or negative values;
        variances ≤ 0.

    Examples
    --------
    >>> X = np.array([[1.0, 0.2, 0.1], [0.1, 0.3, 1.0]])
    >>> w = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5], [0.25, 0.75]] * 5)
    >>> f = factorise_materials(w @ X, np.full((20, 3), 1e-4), 2)
    >>> bool(np.allclose(f.weights.sum(axis=1), 1.0)), sorted(np.round(f.materials[:, 0], 3).tolist())
    (True, [0.1, 1.0])
    """
    count = check_count(count)
    x = np.asarray(x, float)
    v = np.asarray(variance, float)
    if x.ndim != 2:
        raise InputError(f"materials: band values must have shape (T, K), got {x.shape}")
    if v.ndim == 1:
        v = np.repeat(v[:, None], x.shape[1], axis=1)
    if v.shape != x.shape:
        raise InputError(f"materials: variances of shape {v.shape} for band values of shape {x.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
        raise InputError("materials: NaN or infinite band values or variances")
    if np.any(x < 0) or np.any(v <= 0):
        raise InputError("materials: band values must be >= 0 and variances > 0")
    T = x.shape[0]
    if count > T:
        raise InputError(f"materials: {count} materials requested, but only {T} texel(s) are seen (at most one "
                         "material per seen texel)")
    scale = max(float(np.median(x[x > 0])) if np.any(x > 0) else 1.0, 1e-300)
    xs = x / scale
    p = 1.0 / (v / scale ** 2)
    p = p / float(np.median(p))
    q = p / p.mean(axis=1, keepdims=True)

    rng = np.random.default_rng(seed)
    sample = np.sort(rng.choice(T, size=min(T, int(learn)), replace=False)) if T > learn else np.arange(T)
    xl, pl, ql = xs[sample], p[sample], q[sample]
    X = _initial_materials(xl, pl, count, seed)
    initial = X.copy()
    W = _weights_step(xl, ql, X)
    history = [_objective(xl, pl, W, X)]
    converged = False
    it = 0
    for it in range(1, MAX_ITERATIONS + 1):
        X_new, _, _ = _materials_step(xl, pl, W, X)
        W = _weights_step(xl, ql, X_new)
        history.append(_objective(xl, pl, W, X_new))
        change = float(np.max(np.abs(X_new - X)) / max(float(np.max(np.abs(X_new))), 1e-300))
        X = X_new
        if change <= TOLERANCE:
            converged = True
            break
    if sample.size < T:                      # polish on every texel: materials from all weights, then weights
        X, _, _ = _materials_step(xs, p, _weights_step(xs, q, X), X)
    W_all = _weights_step(xs, q, X)
    _, se, pure = _materials_step(xs, p, W_all, X)
    # p was normalised by its median: undo it for the standard errors, in band units
    p_norm = float(np.median(1.0 / (v / scale ** 2)))
    se = se / math.sqrt(p_norm) * scale
    return MaterialFactorisation(weights=W_all, materials=X * scale, stderr=se, objective=history,
                                 iterations=it, converged=converged, initial=initial * scale, pure=pure)


# -- the texture ---------------------------------------------------------------------------------------------
@dataclass
class TextureMaterials:
    """The K-material regularisation of a texture (:func:`apply_materials`).

    Attributes
    ----------
    count : int
    wavelengths_nm : array of shape (C,)
        The texture's wavelengths (nm).
    spectra : array of shape (M, C)
        The materials' reflectances S_m (0..1, the scale of the regularised texture: body colour α S_m).
    band_values : array of shape (M, K)
        Their body band values X_m (the units of ``TextureEstimate.texel_x``).
    weights : array of shape (H, W, M)
        Each texel's mixing weights (≥ 0, summing to 1; unseen texels: filled by the estimate's fill rule,
        :mod:`.texture_fill`).
    seen : array of shape (H, W) of bool
        The texels with a measured colour (the free texture's ``seen`` > 0).
    free_texture : ReflectanceTexture
        The texture before regularisation (the same α).
    dominant_share : array of shape (M,)
        Share of the seen texels in which each material has the largest weight.
    srgb : array of shape (M, 3) of uint8
        Each material's colour as sRGB under CIE D65 (a reflectance of 1 is white).
    residual_delta_e00 : dict
        ``median``, ``p95``: CIEDE2000 under D65 between the regularised and the free texture's body colours over
        the seen texels.
    factorisation : MaterialFactorisation
    """

    count: int
    wavelengths_nm: np.ndarray
    spectra: np.ndarray
    band_values: np.ndarray
    weights: np.ndarray
    seen: np.ndarray
    free_texture: object
    dominant_share: np.ndarray
    srgb: np.ndarray
    residual_delta_e00: dict
    factorisation: MaterialFactorisation

    def to_json(self, weights_file="weights.exr"):
        """The params.json entry ``"materials"``: the spectra, their colours and shares, the residual against
        the free texture, and ``weights_file`` (the weights EXR, relative to params.json)."""
        return {"count": int(self.count), "wavelengths": [float(w) for w in self.wavelengths_nm],
                "spectra": [[float(v) for v in row] for row in self.spectra],
                "weights": str(weights_file),
                "srgb_d65": [[int(c) for c in row] for row in self.srgb],
                "dominant_share": [float(s) for s in self.dominant_share],
                "residual_delta_e00": {k: float(v) for k, v in self.residual_delta_e00.items()},
                "iterations": int(self.factorisation.iterations), "converged": bool(self.factorisation.converged)}

    def weight_channels(self):
        """Channel names of the weights EXR: ``w0`` … ``w{M−1}`` and ``seen``."""
        return [f"w{m}" for m in range(self.count)] + ["seen"]


def material_delta_e00(a, b, wavelengths_nm, illuminant="D65"):
    """CIEDE2000 (N,) between reflectances ``a`` and ``b`` (N, C) (:func:`reflectfit.textures.reflectance_delta_e00`)."""
    from ..textures import reflectance_delta_e00

    return reflectance_delta_e00(a, b, wavelengths_nm, illuminant)


def apply_materials(estimate, count):
    """A copy of ``estimate`` whose texture is regularised towards ``count`` materials (see the module docstring).

    Parameters
    ----------
    estimate : TextureEstimate
        A free textured estimate (:func:`.texture.estimate_texture`); not modified.
    count : int
        Number of materials, 1 ≤ count ≤ the seen texels.

    Returns
    -------
    TextureEstimate
        With ``params.reflectance`` the regularised texture (α unchanged), ``materials`` a
        :class:`TextureMaterials` and a ``materials`` entry in the diagnostics.

    Raises
    ------
    reflectfit.errors.InputError
        ``count`` not an integer ≥ 1, or more than the texels seen.
    """
    import dataclasses

    from ..textures import ReflectanceTexture, texture_srgb
    from .texture_fill import fill_unseen

    count = check_count(count)
    if estimate.materials is not None:
        raise ValueError("apply_materials: the estimate is already regularised (start from the free estimate)")
    # the materials describe the classical texels: an estimate with reconstructed edges gives up its edges
    free = estimate.edges.base_texture if estimate.edges is not None else estimate.params.reflectance
    Ht, Wt, K = estimate.texel_x.shape
    flat_x = estimate.texel_x.reshape(-1, K)
    flat_v = estimate.texel_var.reshape(-1, K)
    has = np.all(np.isfinite(flat_x), axis=1) & np.all(np.isfinite(flat_v) & (flat_v > 0), axis=1)
    n_seen = int(has.sum())
    if count > n_seen:
        raise InputError(f"materials: {count} materials requested, but only {n_seen} texel(s) are seen (at most "
                         "one material per seen texel)")
    fac = factorise_materials(np.maximum(flat_x[has], 0.0), flat_v[has], count)

    # spectra of the materials from the free texture's spectra, by the rule of the band values (step 2)
    wl = free.wavelengths_nm
    free_flat = free.values.reshape(-1, wl.size)[has].astype(float)                # (T_seen, C)
    rel_var = np.mean(flat_v[has] / np.maximum(flat_x[has], 1e-300) ** 2, axis=1)
    rho = 1.0 / np.maximum(rel_var, 1e-300)
    rho = np.repeat((rho / np.median(rho))[:, None], wl.size, axis=1)
    start = np.repeat((np.sum(rho[:, :1] * free_flat, axis=0) / np.sum(rho[:, 0]))[None, :], count, axis=0)
    spectra, _, _ = _materials_step(free_flat, rho, fac.weights, start)
    spectra = np.clip(spectra, 0.0, 1.0)                                            # (M, C)
    # weights and texture (step 3)
    W_flat = np.zeros((Ht * Wt, count))
    W_flat[has] = fac.weights
    seen_mask = has.reshape(Ht, Wt)
    weights = fill_unseen(W_flat.reshape(Ht, Wt, count), seen_mask, estimate.fill, area=estimate.texel_area)
    values = weights @ spectra
    texture = ReflectanceTexture(wl, values, free.seen, name=f"reflectance texture of {count} materials")

    # report (step 4)
    dominant = np.argmax(fac.weights, axis=1)
    share = np.bincount(dominant, minlength=count) / max(n_seen, 1)
    srgb = texture_srgb(ReflectanceTexture(wl, spectra[None], None), "D65")[0]
    de = material_delta_e00(values.reshape(-1, wl.size)[has], free_flat, wl)
    residual = {"median": float(np.median(de)), "p95": float(np.percentile(de, 95))}

    mats = TextureMaterials(count=count, wavelengths_nm=wl, spectra=spectra, band_values=fac.materials,
                            weights=weights.astype(np.float32), seen=seen_mask, free_texture=free,
                            dominant_share=share, srgb=srgb, residual_delta_e00=residual,
                            factorisation=fac)
    params = copy.copy(estimate.params)
    params.reflectance = texture
    diagnostics = dict(estimate.diagnostics)
    diagnostics["convention"] = (diagnostics.get("convention", "") + f"; regularised towards {count} materials: "
                                 "the texture is the weights times the materials' spectra (the free texture's "
                                 "alpha)")
    diagnostics["materials"] = {"count": count, "iterations": fac.iterations, "converged": fac.converged,
                                "residual_delta_e00": residual}
    if diagnostics.pop("edge_reconstruction", None) is not None:
        diagnostics["texture_size"] = [Wt, Ht]
        diagnostics["texels_seen"] = int(np.count_nonzero(free.seen > 0))
    params.extra = dict(params.extra, diagnostics=diagnostics)
    return dataclasses.replace(estimate, params=params, materials=mats, diagnostics=diagnostics, edges=None)
