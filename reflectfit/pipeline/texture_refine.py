"""Dr.Jit refinement of a reflectance texture through the renderer (``estimate --refine-texture``, on by default for
a textured estimate; ``estimate_texture(..., refine_texture=True)`` or :func:`.texture.apply_texture_refinement` in
Python).

Defines :class:`TextureRefineResult`, :func:`refine_texture`, :func:`texture_basis` and the constants of the method.

The classical texture (:mod:`.texture`) pools each pixel's body values into the texels under its footprint, so a
sharp colour boundary is held blurred over about one pixel footprint. The renderer integrates every pixel over its
footprint (box filter, sub-pixel samples) through the same ``spectral_bitmap`` texture and ``torrance_sparrow`` BSDF
that render the result, so fitting the texture to the capture *through the renderer* can undo that blur where the
data support it. The geometry (α, β, γ, n) and E(λ) are held at the classical estimate.

Interreflections: when the estimate's indirect-light correction ran (step 11 of :mod:`.texture`, a scene whose
integrator renders interreflections), the classical texture models the captures minus the interreflected light it
found (:func:`.texture.direct_captures`). The refinement fits the same corrected captures, and renders those scenes
with the path tracer limited to direct light (``max_depth`` :data:`reflectfit.forward.scene.DIRECT_DEPTH`, as the
direct render of :func:`reflectfit.forward.render_indirect`): the model and the data are then the direct light
alone, and every render costs what it costs on a direct-lit scene. The interreflected light is held at the
classical texture's (its change with a boundary texel's colour is a small part of a small part of the signal).

Parameterisation
----------------
Per texel t, S_t(λ) = clip(S⁰_t(λ) + Σ_j c_tj P_j(λ), 0, 1), S⁰ the classical texture and P_j the first
:data:`COMPONENTS` principal components of the classical texture's own spectra (seen texels, weighted by
``seen``; :func:`texture_basis`). Why this basis: a texel on a boundary is an area mixture of the colours on
either side, and the difference of two of the texture's colours lies (to the accuracy of the PCA) in the span of
its principal components, so a texel can move from a mixture to either pure colour; six is the number of camera
bands — no more coordinates of a texel are seen by the data; and the components are as smooth as the classical
spectra. c = 0 is the classical texture. Only texels on or next to a colour boundary of the classical texture
(:func:`boundary_texels`) and seen at least :data:`SEEN_MIN` are optimised — the classical denoising has already
given a region's inner texels the region's colour, more precise than their own pixels — and unseen texels are
filled again afterwards by the estimate's fill rule (:mod:`.texture_fill`). The optimiser works in
whitened coordinates z, c_t = L_t z_t (:class:`_Coefficients`), in which one unit changes the texel's band
values by one standard deviation of their classical noise. Only the N optimised texels have coordinates (J·N),
L (J² arrays of N) and values computed at each step (N·C, written into a copy of the fixed texture); the texture
tensor itself is T·C floats — for a 512×512 texture with 41 wavelengths 41 floats per texel (41 MiB) and its
gradient, plus the render's graph (peak RSS measured in benchmarks/RESULTS_textures.md).

Loss
----
ℓ(z) = Σ_{p ∈ fit, k} r_pk² / σ²_pk + λ_R ‖z‖²,

over the fitted pixels (``TextureEstimate.rows``) less a held-out share :data:`HOLDOUT_SHARE` of them; σ² is the
classical estimate's noise model a m + b at the expected value m (the classical texture's reference render,
floored at :data:`FLOOR_SHARE` of the median: a capture value clipped at 0 would otherwise get a weight 10⁶ times
too large); λ_R (:data:`RIDGE`) is a Gaussian prior at the classical texture whose width is the texel's own
noise (‖z_t‖² = Σ_k (Δx_tk)²/var_tk).

Monte Carlo noise
-----------------
Renders of the six bands at a few spp carry spectral Monte Carlo noise tens of times the capture's noise
variance. Two measures keep it out of the fit. The residual uses a control variate:
r(z) = I_s(z) + (R̄⁰ − I_s(0)) − C, with I_s a render at a fixed seed and :data:`DEFAULT_SPP` spp and R̄⁰ the
classical texture's render at :data:`REFERENCE_SPP` spp — the difference I_s(z) − I_s(0) of two renders with the
same samples has the noise of the *change* only. The gradient comes from a differentiable render with a seed
independent of r's, through the surrogate Σ detach(2 w r) · I_b, so it is unbiased (as in :mod:`.refine`). Plain
gradient descent (``mi.ad.SGD``) in z, its step set once from the curvature along the first gradient (a second
difference of the fixed-seed loss, :func:`_curvature_step`) times :data:`LEARNING_RATE`, decaying linearly to
5 %; the result is the mean of the iterates after :data:`AVERAGE_FROM` of them (Polyak–Ruppert averaging).

Acceptance (a held-out check)
-----------------------------
With as many coordinates as data values per texel the fit could follow the capture's noise. So the held-out
pixels (a random share :data:`HOLDOUT_SHARE`, fixed seed) never enter the loss, and the refined texture is kept
only when the noise-weighted residual of those pixels *and* of the fitted ones is lower than the classical
texture's on each of two independent check renders (:data:`CHECK_SPP`, each with a seed common to both textures
so that their Monte Carlo noise cancels in the comparison). Residuals are reported as χ² per value (the render's
Monte Carlo variance adds to them).

References
----------
Nimier-David, M., Vicini, D., Zeltner, T. & Jakob, W. (2019), "Mitsuba 2: a retargetable forward and inverse
renderer", ACM TOG 38(6); Polyak, B. T. & Juditsky, A. B. (1992), "Acceleration of stochastic approximation by
averaging", SIAM J. Control Optim. 30(4).
"""

import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["TextureRefineResult", "refine_texture", "texture_basis", "COMPONENTS", "DEFAULT_ITERATIONS",
           "DEFAULT_SPP", "CHECK_SPP", "REFERENCE_SPP", "FLOOR_SHARE", "RIDGE", "LEARNING_RATE", "HOLDOUT_SHARE",
           "AVERAGE_FROM", "BOUNDARY_SIGMA", "BOUNDARY_DILATE", "boundary_texels"]

#: Principal components of the texture's own spectra per texel (the camera's band count).
COMPONENTS = 6
#: Gradient-descent iterations.
DEFAULT_ITERATIONS = 48
#: Samples per pixel of each of the two renders per iteration.
DEFAULT_SPP = 4
#: Samples per pixel of the classical texture's reference render (the control variate of the residual).
REFERENCE_SPP = 128
#: Floor of the expected value in the noise model, as a share of the median capture value of the fitted pixels.
FLOOR_SHARE = 0.05
#: Samples per pixel of each of the two check renders.
CHECK_SPP = 32
#: Ridge towards the classical texture, λ_R (per texel, per unit coefficient², relative to the χ² per value).
RIDGE = 1.0
#: Step of the (preconditioned) gradient descent: 0.5 / (1 + λ_R) is a Newton step; decays linearly to 5 %.
LEARNING_RATE = 0.3
#: Share of the iterations, from the start, whose iterates are not averaged.
AVERAGE_FROM = 0.5
#: A 4-neighbour pair of texels whose band values differ by more than this many noise standard deviations is a
#: colour boundary (:func:`boundary_texels`).
BOUNDARY_SIGMA = 3.0
#: Floor of a texel's data curvature, as a share of the median refined texel's (:class:`_Coefficients`).
CURVATURE_FLOOR = 0.25
#: Texels seen less than this (``seen``) are not refined.
SEEN_MIN = 0.5
#: Texels within this many texels of a boundary pair are refined too.
BOUNDARY_DILATE = 1
#: Share of the fitted pixels held out of the loss for the acceptance check.
HOLDOUT_SHARE = 0.125


@dataclass
class TextureRefineResult:
    """Result of :func:`refine_texture`.

    Attributes
    ----------
    texture : ReflectanceTexture
        The refined texture (or the classical one when the refinement was not accepted).
    refined_texture : ReflectanceTexture
        The refined texture whether accepted or not.
    accepted : bool
    loss_history : list of float
        ℓ's data term (χ² per fitted value, control-variate residual) at each iteration.
    check : dict
        χ² per value of the check renders: ``{"fit": {"classical": [..], "refined": [..]}, "held_out": {...}}``,
        one entry per check seed.
    iterations, spp, check_spp : int
    seconds : float
    components : int
    ridge : float
    refined_texels : int
        Texels optimised (boundary texels seen at least :data:`SEEN_MIN`).
    step_scale : float
        1/κ of :func:`_curvature_step`.
    integrators : list of dict
        Per capture, the integrator the refinement rendered with (:func:`reflectfit.forward.scene.integrator_of`:
        ``prb`` for a path tracer; ``max_depth`` :data:`reflectfit.forward.scene.DIRECT_DEPTH` after an
        indirect-light correction).
    direct_captures : bool
        Whether the captures were fitted minus the interreflected light the estimate's indirect-light correction
        subtracted (:func:`.texture.direct_captures`).
    """

    texture: object
    refined_texture: object = None
    accepted: bool = False
    loss_history: list = field(default_factory=list)
    check: dict = field(default_factory=dict)
    iterations: int = 0
    spp: int = 0
    check_spp: int = 0
    seconds: float = 0.0
    components: int = 0
    ridge: float = 0.0
    refined_texels: int = 0
    step_scale: float = 1.0
    integrators: list = field(default_factory=list)
    direct_captures: bool = False

    def summary(self):
        """A dict for params.json's diagnostics and the report."""
        return {"accepted": bool(self.accepted), "iterations": self.iterations, "spp": self.spp,
                "check_spp": self.check_spp, "components": self.components, "ridge": self.ridge,
                "refined_texels": self.refined_texels, "seconds": round(float(self.seconds), 2),
                "check_chi2_per_value": self.check, "integrators": self.integrators,
                "direct_captures": bool(self.direct_captures),
                "loss_first_last": [float(self.loss_history[0]), float(self.loss_history[-1])]
                if self.loss_history else []}


def texture_basis(texture, components=COMPONENTS):
    """The first ``components`` principal components of a texture's seen spectra.

    Parameters
    ----------
    texture : ReflectanceTexture
        Its ``seen`` weights the texels (all texels equally when none is seen).
    components : int
        Number of components (at most the number of wavelengths).

    Returns
    -------
    array of shape (C, J)
        Orthonormal columns over the texture's C wavelengths (J = ``components``), ordered by decreasing variance.
    """
    flat = texture.values.reshape(-1, texture.values.shape[-1]).astype(np.float64)
    w = texture.seen.astype(np.float64).ravel()
    if not np.any(w > 0):
        w = np.ones_like(w)
    sel = w > 0
    X, ws = flat[sel], w[sel]
    mean = ws @ X / ws.sum()
    D = (X - mean) * np.sqrt(ws)[:, None]
    _, _, vt = np.linalg.svd(D, full_matrices=False)
    J = int(min(components, vt.shape[0]))
    return vt[:J].T.copy()


class _Target:
    """One capture: its scene loaded with the classical texture, the keys, the data, weights and pixel sets."""

    def __init__(self, loaded, params, capture, camera, geometry, rows, noise, rng, *, max_depth=None):
        import drjit as dr
        import mitsuba as mi

        from ..forward.scene import channel_order, integrator_of, reload_with_params

        self.loaded = reload_with_params(loaded, params, differentiable=True, max_depth=max_depth)
        self.integrator = integrator_of(self.loaded)
        mi.render(self.loaded.scene, spp=1)               # prepares the film (its channel order)
        self.params = mi.traverse(self.loaded.scene)
        key = self.loaded.object_keys(self.params).get("reflectance") or ""
        if not key.endswith(".data"):
            raise InputError(f"{loaded.path}: the object's reflectance is not a spectral_bitmap texture in the "
                             "scene, so the texture cannot be refined")
        self.key = key
        order = channel_order(self.loaded)
        idx = [order.index(b) for b in camera.band_names]
        C = np.asarray(capture, np.float64)
        Hc, Wc, K = C.shape
        fitted = np.zeros((Hc, Wc), bool)
        px = geometry.pixels[rows]
        fitted[px[:, 0], px[:, 1]] = True
        held = fitted & (rng.random((Hc, Wc)) < HOLDOUT_SHARE)
        fit = fitted & ~held
        self.fitted, self.held, self.fit = fitted, held, fit
        self.idx, self.noise, self.capture = idx, noise, C
        self.n_fit = max(int(fit.sum()) * K, 1)
        self.n_held = max(int(held.sum()) * K, 1)

    def prepare(self, *, reference_spp, spp, seed):
        """With the classical texture in the scene: the reference render R̄⁰ (``reference_spp``), the weights
        1/σ² with σ² = a·max(R̄⁰, floor) + b (the noise model at the expected value, not at the noisy, clipped
        capture value), and the control variate R̄⁰ − I_s(0) of the fixed-seed render I_s (``spp``, ``seed``)
        used in every iteration: r(c) = I_s(c) + (R̄⁰ − I_s(0)) − C."""
        import drjit as dr
        import mitsuba as mi

        from ..forward.scene import to_band_array

        with dr.suspend_grad():
            ref = self.render(reference_spp, seed + 1)
            fixed0 = self.render(spp, seed)
        R = to_band_array(self.loaded, ref).astype(np.float64)
        a, b = self.noise
        C = self.capture
        floor = FLOOR_SHARE * float(np.median(C[self.fitted])) if self.fitted.any() else 0.0
        var = np.maximum(a * np.maximum(R, floor) + b, 1e-30)

        def weights(mask):
            w = np.where(mask[..., None], 1.0 / var, 0.0)
            out = np.zeros_like(w)
            out[..., self.idx] = w
            return out

        Cr = np.zeros_like(C)
        Cr[..., self.idx] = C
        self.C = mi.TensorXf(Cr.astype(np.float32))
        self.W_fit = mi.TensorXf(weights(self.fit).astype(np.float32))
        self.W_held = mi.TensorXf(weights(self.held).astype(np.float32))
        self.offset = ref - fixed0 - self.C
        self.fixed_seed, self.fixed_spp = int(seed), int(spp)
        dr.make_opaque(self.C, self.W_fit, self.W_held, self.offset)

    def set(self, data):
        self.params[self.key] = data
        self.params.update()

    def render(self, spp, seed):
        import mitsuba as mi

        return mi.render(self.loaded.scene, params=self.params, spp=int(spp), seed=int(seed))

    def chi2(self, image, which):
        """Σ w r² (dimensionless) over the ``which`` pixels ("fit" or "held")."""
        import drjit as dr

        W = self.W_fit if which == "fit" else self.W_held
        return float(dr.sum(W * dr.square(image - self.C), axis=None).array[0])


def _band_operator(estimate, camera, basis, wavelengths_nm):
    """M (K, J): the change of a texel's body band values x = α ∫ E S c_k dλ per unit coefficient of each basis
    spectrum (the classical model of :mod:`.texture`, whose texel noise ``texel_var`` is in the same units)."""
    from ..spectra import GRID_NM
    from ..spectral.common import band_matrix

    p = estimate.params
    G = band_matrix(camera) * p.illuminant(GRID_NM)[None, :]                       # (K, W_grid)
    P_grid = np.stack([np.interp(GRID_NM, wavelengths_nm, basis[:, j]) for j in range(basis.shape[1])], axis=1)
    return float(p.alpha) * G @ P_grid


def boundary_texels(texel_x, texel_var, seen_mask, *, threshold=None, dilate=None):
    """Texels on or next to a colour boundary of the classical texture.

    A pair of 4-neighbour seen texels is a boundary when their body band values differ by more than
    ``threshold`` (RMS over bands of the difference in units of its noise, √(var_t + var_t')); both texels and
    those within ``dilate`` texels of them are marked.

    Parameters
    ----------
    texel_x, texel_var : arrays of shape (H, W, K)
        The classical texels' body band values and their pooled noise variances (NaN where unseen).
    seen_mask : array of shape (H, W), bool

    Returns
    -------
    array of shape (H, W), bool
    """
    from scipy.ndimage import binary_dilation

    threshold = BOUNDARY_SIGMA if threshold is None else threshold
    dilate = BOUNDARY_DILATE if dilate is None else dilate
    x = np.nan_to_num(np.asarray(texel_x, float))
    v = np.nan_to_num(np.asarray(texel_var, float), nan=np.inf)
    m = np.asarray(seen_mask, bool) & np.all(np.isfinite(np.asarray(texel_var, float)), axis=-1)
    edge = np.zeros(m.shape, bool)
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        a, b = tuple(a), tuple(b)
        d = np.sqrt(np.mean((x[a] - x[b]) ** 2 / np.maximum(v[a] + v[b], 1e-300), axis=-1))
        e = (d > threshold) & m[a] & m[b]
        edge[a] |= e
        edge[b] |= e
    if dilate > 0 and edge.any():
        edge = binary_dilation(edge, iterations=int(dilate))
    return edge & m


class _Coefficients:
    """Whitened coordinates z (J·N,) of the N optimised texels ↔ the texture tensor data (H, W, C): clip(S⁰ +
    c Pᵀ, 0, 1) at the optimised texels, clip(S⁰, 0, 1) elsewhere.

    Per texel c_t = L_t z_t with L_t = U_t⁻¹, U_t the Cholesky factor of h_t = Mᵀ V_t⁻¹ M (the texel's data
    curvature in noise units, V_t its pooled band-noise variances): a unit step in z changes the texel's band
    values by one standard deviation of its noise, the data term's curvature in z is about the identity (a
    preconditioner for plain gradient descent), and the ridge λ_R Σ_t ‖V_t^{-½} M c_t‖² is λ_R ‖z‖².

    Only the optimised (``active``) texels have coordinates: the others' c is 0 and their gradient too (L_t = 0
    there), so they are held at S⁰ without being computed. ``data`` evaluates N·C values and writes them into a
    copy of the fixed texture (a scatter, whose backward pass gathers the N·C gradients it needs), not the H·W·C
    values of the whole texture."""

    def __init__(self, texture, basis, active, M, texel_var):
        import drjit as dr
        import mitsuba as mi

        self.H, self.W, self.Cn = texture.values.shape
        self.T = self.H * self.W
        self.J = basis.shape[1]
        self.active = np.asarray(active, bool).ravel()
        act = np.flatnonzero(self.active)
        self.act = act
        self.N = int(act.size)
        inv_var = 1.0 / np.nan_to_num(np.asarray(texel_var, float).reshape(self.T, -1)[act], nan=np.inf)
        h = np.einsum("tk,kj,ki->tji", inv_var, M, M)                                  # (N, J, J)
        L = np.zeros_like(h)
        if act.size:
            # a floor on the curvature (a share of the median texel's): texels that few pixels see (at the edge
            # of the seen area) would otherwise get huge steps
            tr = np.trace(h, axis1=1, axis2=2) / self.J
            floor = CURVATURE_FLOOR * float(np.median(tr))
            ha = h + np.maximum(floor, 1e-9 * tr)[:, None, None] * np.eye(self.J)[None]
            U = np.linalg.cholesky(ha).transpose(0, 2, 1)                               # h = Uᵀ U
            L = np.linalg.inv(U)                                                         # Lᵀ h L = I
        self.L_np = L                                                                    # (N, J, J)
        values = np.ascontiguousarray(texture.values, np.float32).reshape(self.T, self.Cn)
        self.S0_np = values
        self.S0 = mi.Float(np.clip(values, 0.0, 1.0).ravel())                            # the fixed texels
        self.S0_act = mi.Float(values[act].ravel())
        self.L = [[mi.Float(L[:, j, i].astype(np.float32)) for i in range(self.J)] for j in range(self.J)]
        self.P = [mi.Float(basis[:, j].astype(np.float32)) for j in range(self.J)]
        i = dr.arange(mi.UInt32, self.N * self.Cn)
        self.texel = i // self.Cn                                                        # 0 … N−1
        self.channel = i - self.texel * self.Cn
        self.index = mi.UInt32((act[:, None] * self.Cn + np.arange(self.Cn)[None, :]).ravel().astype(np.uint32))
        dr.make_opaque(self.S0, self.S0_act, self.texel, self.channel, self.index, *self.P,
                       *[x for row in self.L for x in row])

    def zeros(self):
        """z = 0 (the classical texture)."""
        import drjit as dr
        import mitsuba as mi

        return dr.zeros(mi.Float, self.N * self.J)

    def c(self, z):
        """c_t = L_t z_t: J arrays of N coefficients."""
        import drjit as dr
        import mitsuba as mi

        zs = [dr.gather(mi.Float, z, dr.arange(mi.UInt32, self.N) + i * self.N) for i in range(self.J)]
        out = []
        for j in range(self.J):
            cj = self.L[j][0] * zs[0]
            for i in range(1, self.J):
                cj = cj + self.L[j][i] * zs[i]
            out.append(cj)
        return out

    def data(self, z):
        import drjit as dr
        import mitsuba as mi

        S = self.S0_act
        for j, cj in enumerate(self.c(z)):
            S = S + dr.gather(mi.Float, cj, self.texel) * dr.gather(mi.Float, self.P[j], self.channel)
        S = dr.clip(S, 0.0, 1.0)
        full = mi.Float(self.S0)                           # a new reference: the scatter copies the buffer
        dr.scatter(full, S, self.index)
        return mi.TensorXf(full, shape=(self.H, self.W, self.Cn))

    def regulariser(self, z, ridge):
        """λ_R ‖z‖² = λ_R Σ_t Σ_k ((M c_t)_k)² / var_tk (dimensionless, the χ² of the texels' band changes)."""
        import drjit as dr
        import mitsuba as mi

        return ridge * dr.sum(dr.square(z)) if ridge > 0 else mi.Float(0.0)

    def values(self, z_np):
        """The texture values (H, W, C) for numpy coordinates z (J·N,), float32."""
        S0 = self.S0_np.astype(np.float64)
        P = np.stack([np.array(p, np.float64) for p in self.P], axis=0)                 # (J, C)
        z = np.asarray(z_np, np.float64).reshape(self.J, self.N).T                       # (N, J)
        c = np.einsum("tji,ti->tj", self.L_np, z)
        out = S0.copy()
        out[self.act] += c @ P
        return np.clip(out, 0.0, 1.0).astype(np.float32).reshape(self.H, self.W, self.Cn)


def _loss_fixed(targets, coef, z, ridge):
    """The fixed-seed loss Σ w r² + λ_R ‖z‖² (control variate residuals, no derivatives)."""
    import drjit as dr

    total = ridge * float(dr.sum(dr.square(z)).array[0])
    with dr.suspend_grad():
        data = coef.data(z)
        for t in targets:
            t.set(data)
            r = t.render(t.fixed_spp, t.fixed_seed) + t.offset
            total += float(dr.sum(t.W_fit * dr.square(r), axis=None).array[0])
    return total


def _curvature_step(targets, coef, opt, spp, ridge, seed):
    """1/κ, κ = gᵀHg / gᵀg the loss's curvature along its gradient g at z = 0 (the gradient from a render with
    an independent seed, the curvature from a second difference of the fixed-seed loss along it): the step of plain gradient
    descent along g that reaches the minimum of the quadratic."""
    import drjit as dr
    import mitsuba as mi

    z0 = dr.detach(opt["c"])
    data = coef.data(opt["c"])
    for ti, t in enumerate(targets):
        t.set(data)
        with dr.suspend_grad():
            resid = dr.detach(t.W_fit * (t.render(t.fixed_spp, t.fixed_seed) + t.offset))
        img_b = t.render(spp, (3_000_017 * (int(seed) + 1) + ti) & 0x7FFFFFFF)
        dr.backward(2.0 * dr.sum(resid * img_b, axis=None))
        data = coef.data(opt["c"]) if ti + 1 < len(targets) else data
    g = dr.grad(opt["c"])
    dr.set_grad(opt["c"], 0.0)
    gg = float(dr.sum(dr.square(g)).array[0])
    if not gg > 0:
        return 1.0
    l0 = _loss_fixed(targets, coef, z0, ridge)
    eps = 1.0 / math.sqrt(gg) * 0.5                 # a probe of half a unit of z along −g
    l_minus = _loss_fixed(targets, coef, z0 - eps * g, ridge)
    l_plus = _loss_fixed(targets, coef, z0 + eps * g, ridge)
    # the second difference ε² gᵀHg (the linear term, which the gradient's Monte Carlo noise dominates, cancels)
    kappa = (l_plus + l_minus - 2.0 * l0) / (eps ** 2 * gg)
    return float(1.0 / np.clip(kappa, 1e-3, 1e6))


def refine_texture(estimate, captures, camera, *, iterations=DEFAULT_ITERATIONS, spp=DEFAULT_SPP,
                   check_spp=CHECK_SPP, reference_spp=REFERENCE_SPP, ridge=RIDGE, boundary_only=True, components=COMPONENTS,
                   learning_rate=LEARNING_RATE, seed=1, progress=None):
    """Refine the texture of a classical textured estimate by differentiable rendering (module docstring).

    Parameters
    ----------
    estimate : TextureEstimate
        The classical estimate (:func:`.texture.estimate_texture`); its α, β, γ, n and E are held.
    captures : list of arrays of shape (H, W, K)
        The captures it was estimated from (band values in the camera's band order). When the estimate's
        indirect-light correction ran (``estimate.indirect_light``), the interreflected light it subtracted is
        subtracted here too and those scenes are rendered with direct light only (module docstring).
    camera : reflectfit.sensors.Camera
    iterations : int
        Gradient-descent iterations (0: only the check, which then keeps the classical texture).
    spp : int
        Samples per pixel of each of the two renders per iteration.
    check_spp : int
        Samples per pixel of each of the two check renders.
    reference_spp : int
        Samples per pixel of the classical texture's reference render.
    ridge : float
        λ_R of the loss (≥ 0).
    boundary_only : bool
        Refine only the texels on and next to colour boundaries (:func:`boundary_texels`); otherwise every seen
        texel.
    components : int
        Principal components of the texture's spectra per texel (1 … number of wavelengths).
    learning_rate : float
        Initial step as a share of the Newton step along the first gradient.
    seed : int
        Base seed of the renders and of the held-out pixel draw.
    progress : callable, optional
        ``progress(fraction, message)``.

    Returns
    -------
    TextureRefineResult
    """
    import drjit as dr
    import mitsuba as mi

    from ..forward.scene import DIRECT_DEPTH
    from ..textures import ReflectanceTexture
    from .texture import direct_captures
    from .texture_fill import fill_unseen

    if getattr(estimate.params, "textured", False) is False:
        raise InputError("the texture refinement needs a textured estimate (a reflectance texture)")
    if int(components) < 1:
        raise InputError(f"components must be ≥ 1, got {components}")
    if ridge < 0:
        raise InputError(f"ridge must be ≥ 0, got {ridge}")
    if len(captures) != len(estimate.scenes):
        raise InputError(f"{len(captures)} capture(s) for an estimate of {len(estimate.scenes)} scene(s)")
    t_start = time.perf_counter()
    params = estimate.params
    tex0 = params.reflectance
    if estimate.texel_x is not None and estimate.texel_x.shape[:2] != (tex0.height, tex0.width):
        raise InputError(f"the texture ({tex0.width}×{tex0.height}) is not the classical estimate's: refine the "
                         "classical texture (apply_texture_refinement does, before the edges are made again)")
    seen_mask = np.asarray(tex0.seen) > 0
    if not seen_mask.any():
        raise InputError("no texel of the texture is seen: nothing to refine")
    basis = texture_basis(tex0, components)
    rng = np.random.default_rng(int(seed) + 7)
    result = TextureRefineResult(texture=tex0, iterations=int(iterations), spp=int(spp), check_spp=int(check_spp),
                                 components=int(basis.shape[1]), ridge=float(ridge))
    with tempfile.TemporaryDirectory(prefix="reflectfit-texrefine-") as tmp:
        # the scenes load the classical texture from a file (the plugin's only input); its data is then replaced
        # through mi.traverse at every iteration
        if tex0.path is None or not Path(tex0.path).is_file():
            tex_file = ReflectanceTexture(tex0.wavelengths_nm, tex0.values, tex0.seen, name=tex0.name)
            tex_file.write(Path(tmp) / "classical.exr")
            import copy

            params = copy.copy(params)
            params.reflectance = tex_file
        # after an indirect-light correction the direct-light model is fitted to the captures minus the light it
        # found interreflected, so the interreflecting scenes are rendered with direct light only
        indirect = getattr(estimate, "indirect_light", None) or [None] * len(captures)
        captures = direct_captures(estimate, captures)
        targets = [_Target(s, params, c, camera, g, r, estimate.noise, rng,
                           max_depth=None if ind is None else DIRECT_DEPTH)
                   for s, c, g, r, ind in zip(estimate.scenes, captures, estimate.geometry, estimate.rows, indirect)]
        result.integrators = [t.integrator for t in targets]
        result.direct_captures = any(ind is not None for ind in indirect)
        well_seen = np.asarray(tex0.seen) >= SEEN_MIN
        active = (boundary_texels(estimate.texel_x, estimate.texel_var, seen_mask) if boundary_only
                  else seen_mask) & well_seen
        if not active.any():                    # no colour boundary (a smooth blend, one colour): keep the classical
            result.seconds = time.perf_counter() - t_start
            if progress:
                progress(1.0, "no boundary texel to refine (kept the classical texture)")
            return result
        M = _band_operator(estimate, camera, basis, tex0.wavelengths_nm)
        coef = _Coefficients(tex0, basis, active, M, estimate.texel_var)
        n_fit = sum(t.n_fit for t in targets)
        n_held = sum(t.n_held for t in targets)

        def check(data_np):
            data = mi.TensorXf(data_np)
            out = {"fit": [], "held_out": []}
            for s in range(2):
                cs = 7919 * (int(seed) + 1) + 104729 * s
                f = h = 0.0
                for ti, t in enumerate(targets):
                    t.set(data)
                    with dr.suspend_grad():
                        img = t.render(check_spp, cs + 31 * ti)
                    f += t.chi2(img, "fit")
                    h += t.chi2(img, "held")
                out["fit"].append(f / n_fit)
                out["held_out"].append(h / n_held)
            return out

        result.refined_texels = int(active.sum())
        if progress:
            progress(0.0, "check renders (classical)")
        for ti, t in enumerate(targets):
            t.prepare(reference_spp=reference_spp, spp=spp, seed=(1_000_003 * (int(seed) + 1) + 17 * ti) & 0x7FFFFFFF)
        before = check(tex0.values)
        if int(iterations) <= 0 or coef.N == 0:          # nothing to optimise: the classical texture, checked
            result.check = {"fit": {"classical": before["fit"], "refined": before["fit"]},
                            "held_out": {"classical": before["held_out"], "refined": before["held_out"]}}
            result.refined_texture = tex0
            result.seconds = time.perf_counter() - t_start
            return result

        opt = mi.ad.SGD(lr=float(learning_rate))
        opt["c"] = coef.zeros()
        lr_scale = _curvature_step(targets, coef, opt, spp, float(ridge), seed)
        result.step_scale = lr_scale
        history = []
        averaged = None
        average_from = int(AVERAGE_FROM * int(iterations))
        for it in range(int(iterations)):
            frac = it / max(int(iterations) - 1, 1)
            opt.set_learning_rate({"c": float(learning_rate) * lr_scale * (1.0 - 0.95 * frac)})
            loss_value = 0.0
            for ti, t in enumerate(targets):
                data = coef.data(opt["c"])
                t.set(data)
                with dr.suspend_grad():
                    r = t.render(t.fixed_spp, t.fixed_seed) + t.offset
                    resid = dr.detach(t.W_fit * r)
                    loss_value += float(dr.sum(resid * r, axis=None).array[0]) / n_fit
                seed_b = (2_000_003 * (int(seed) + 1) + it * len(targets) + ti) & 0x7FFFFFFF
                img_b = t.render(spp, seed_b)
                surrogate = 2.0 * dr.sum(resid * img_b, axis=None)
                if ti == 0:
                    surrogate = surrogate + coef.regulariser(opt["c"], float(ridge))
                dr.backward(surrogate)
            opt.step()
            history.append(loss_value)
            if it >= average_from:
                current = np.array(opt["c"], dtype=np.float64)
                n_avg = it - average_from + 1
                averaged = current if averaged is None else averaged + (current - averaged) / n_avg
            if progress:
                progress((it + 1) / (int(iterations) + 2), f"texture {it + 1}/{iterations}  χ² {loss_value:.3g}")
        values = coef.values(averaged)
        values = fill_unseen(values, seen_mask, estimate.fill, area=estimate.texel_area)
        refined = ReflectanceTexture(tex0.wavelengths_nm, values, tex0.seen, name="refined reflectance texture")
        if progress:
            progress((int(iterations) + 1) / (int(iterations) + 2), "check renders (refined)")
        after = check(values)
        result.loss_history = history
        result.refined_texture = refined
        result.check = {"fit": {"classical": before["fit"], "refined": after["fit"]},
                        "held_out": {"classical": before["held_out"], "refined": after["held_out"]}}
        better_held = all(a < b for a, b in zip(after["held_out"], before["held_out"]))
        better_fit = all(a < b for a, b in zip(after["fit"], before["fit"]))
        if better_held and better_fit:
            result.texture = refined
            result.accepted = True
        result.seconds = time.perf_counter() - t_start
        if progress:
            progress(1.0, "accepted" if result.accepted else "not accepted (kept the classical texture)")
        return result
