"""The interface band values y of a textured object whose highlight lies on a smooth colour blend (step 6c of
:mod:`.texture`, issue 9).

Defines :class:`BlendFit`, :func:`fit_blend_interface`, :func:`harmonic_basis` and the constants of the method.

Model
-----
Under the highlight the texels' body values are made with the current y (a blend texel keeps its own pixels'
values), and the segment fit's blocks are biased where the body colour varies on the highlight's own scale
(benchmarks/RESULTS_textures.md, "Illuminant of smooth blends": a noise-free floor of 1.6–1.9° on four-smooth).
Here the body of the pixels p in a window round the highlight is a mixture of a few colours c_j,

    m_pk = A_p Σ_j w_j(p) c_jk + B_p(γ, n) y_k,

with A_p, B_p the plugin's body and interface weights (:class:`.geometric.ModelWeights`, at the fitted γ, n) and
each weight w_j(p) a *harmonic* function of the pixel position (a harmonic polynomial of degree
:data:`BLEND_DEGREE`: Re and Im of z^d, z the position in the highlight's whitened image coordinates). A harmonic
function takes at every point the mean of its values on any circle round it, so the body under the highlight is
the continuation of the body around it; the interface lobe, a peak, is not harmonic and cannot be absorbed by the
body. The model is linear in (the weights' coefficients, y): one weighted least-squares solve.

The colours c_j span the body values (m − B y)/A of the pixels within twice the window's radius whose signal is
at most :data:`~.texture.DENOISE_INTERFACE_MAX` interface (their top principal directions, so the fit does not depend on
which mixture of them is called a colour); their number is chosen by the Bayesian information criterion
(Schwarz 1978) over 1 … K.

Use
---
:func:`.texture._estimate_texture` replaces the alternation's y by this one only when (i) the chosen number of
colours is above one (the body under the highlight is a blend: several colours fit better than one by BIC), and
(ii) the fit explains the window to within :data:`BLEND_MAX_CHI2` noise variances per value (a sharp boundary
through the highlight is not harmonic; there the texels' denoised body is already the better prediction).

References
----------
G. Schwarz, "Estimating the dimension of a model", Annals of Statistics 6(2), 461–464, 1978.
"""

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["BlendFit", "fit_blend_interface", "harmonic_basis", "BLEND_RADIUS", "BLEND_DEGREE", "BLEND_MAX_CHI2",
           "BLEND_MIN_LOBE_SHARE"]

#: Radius of the window round the highlight, in standard deviations of the lobe (the B²-weighted spread of the
#: pixel positions along each principal axis). Chosen on the dev cases four-smooth and stripes-smooth (capture E
#: 0.64° / 0.86° at 2.5, 0.72° / 1.76° at 3, 0.71° / 2.83° at 4; benchmarks/RESULTS_textures.md, "The body under
#: the highlight as a harmonic blend"); below ≈ 2.2 the window holds less than BLEND_MIN_LOBE_SHARE of the lobe.
BLEND_RADIUS = 2.5
#: Degree of the harmonic polynomials of the weights (2 d + 1 functions). Chosen on the same dev cases (degree 3
#: and 4 equal, 2 worse on stripes-smooth: 1.26°).
BLEND_DEGREE = 3
#: Largest mean squared residual (noise-model variances per value) at which the blend fit is used. Chosen on the
#: dev cases: the smooth ones 2.76 and 4.96 (3.60 at 96×72), the sharp ones 39.6 and 85.0 (30.6 at 96×72); 12 is
#: about the geometric middle of 4.96 and 30.6.
BLEND_MAX_CHI2 = 12.0
#: Least share of the highlight (Σ B² over the fitted pixels) that must fall inside the window: with two separate
#: lobes (two lights) one window is not the highlight, and the fit is not made.
BLEND_MIN_LOBE_SHARE = 0.9
#: Fraction of the peak interface weight down to which a highlight's lobe is followed (:func:`_peak_lobe`): a
#: second light's lobe, separate at this level, is left outside the window and fails the share above.
LOBE_FLOOR = 0.01


@dataclass
class BlendFit:
    """Result of :func:`fit_blend_interface`.

    Attributes
    ----------
    y : array of shape (K,)
        Interface band values β ∫ E c_k dλ (capture units), NaN when no fit was made.
    colours : int
        Number of body colours chosen by BIC (0 when no fit was made).
    chi2 : float
        Mean squared residual of the chosen fit, in noise-model variances per value.
    chi2_one : float
        The same for one colour.
    pixels : int
        Pixels in the window.
    lobe_share : float
        Share of Σ B² inside the window.
    reason : str
        Why no fit was made ("" when one was).
    y_stderr : array of shape (K,)
        Standard errors of y from the least-squares covariance, scaled by ``chi2`` when it is above 1.
    trials : list of dict
        Every number of colours tried: ``colours``, ``chi2``, ``bic``, ``y``, ``y_stderr``, ``chi2_band`` (the
        mean squared residual per band).
    """

    y: np.ndarray
    colours: int = 0
    chi2: float = math.nan
    chi2_one: float = math.nan
    pixels: int = 0
    lobe_share: float = math.nan
    reason: str = ""
    y_stderr: np.ndarray = None
    trials: list = None

    def usable(self, max_chi2=None):
        """Whether the fit says the body under the highlight is a blend it explains (see the module docstring)."""
        limit = BLEND_MAX_CHI2 if max_chi2 is None else max_chi2
        return not self.reason and self.colours > 1 and self.chi2 <= limit

    def summary(self):
        """A JSON-safe dict (NaN as ``None``) for ``diagnostics["blend_interface"]``."""
        def num(v):
            return float(v) if math.isfinite(v) else None

        return {"colours": int(self.colours), "chi2": num(self.chi2), "chi2_one_colour": num(self.chi2_one),
                "pixels": int(self.pixels), "lobe_share": num(self.lobe_share), "reason": self.reason,
                "y": [num(v) for v in np.atleast_1d(self.y)],
                "y_stderr": None if self.y_stderr is None else [num(v) for v in np.atleast_1d(self.y_stderr)]}


def harmonic_basis(z, degree):
    """Harmonic polynomials 1, Re z^d, Im z^d (d = 1 … ``degree``) at complex positions ``z`` (N,).

    Returns an array of shape (N, 2 degree + 1)."""
    cols = [np.ones(z.shape[0])]
    zd = np.ones_like(z)
    for _ in range(int(degree)):
        zd = zd * z
        cols += [zd.real, zd.imag]
    return np.stack(cols, axis=1)


def _solve(A, B, M, sw, phi, C):
    """Weighted least squares of m = A Σ_j (φ a_j) c_j + B y: returns (y, residual (N, K), y's covariance (K, K)
    in noise-model variances)."""
    N, K = M.shape
    J, P = phi.shape[1], C.shape[0]
    X = np.empty((N, K, P * J + K))
    Aphi = A[:, None] * phi
    for j in range(P):
        X[:, :, j * J:(j + 1) * J] = Aphi[:, None, :] * C[j][None, :, None]
    X[:, :, P * J:] = B[:, None, None] * np.eye(K)[None]
    Xw = (X * sw[:, :, None]).reshape(N * K, -1)
    sol, *_ = np.linalg.lstsq(Xw, (M * sw).ravel(), rcond=None)
    cov = np.linalg.pinv(Xw.T @ Xw)[P * J:, P * J:]
    return sol[P * J:], M - (X @ sol), cov


def _peak_lobe(B, positions):
    """Which pixels are the lobe of the brightest highlight: the connected (8-neighbour) part of B ≥
    :data:`LOBE_FLOOR` max B that holds the peak."""
    from scipy.ndimage import label

    p = np.round(positions).astype(int)
    p -= p.min(axis=0)
    grid = np.zeros(tuple(p.max(axis=0) + 1), bool)
    on = B >= LOBE_FLOOR * B.max()
    grid[p[on, 0], p[on, 1]] = True
    lab, _ = label(grid, structure=np.ones((3, 3)))
    peak = int(np.argmax(B))
    return lab[p[:, 0], p[:, 1]] == lab[p[peak, 0], p[peak, 1]]


def _window(B, positions, radius):
    """The whitened positions (N, 2) of one capture's pixels about its brightest highlight (B²-weighted mean and
    covariance of that lobe, :func:`_peak_lobe`), and the share of the capture's Σ B² within ``radius``; ``None``
    when there is no lobe or it is degenerate."""
    w2 = np.where(B > 0, B, 0.0) ** 2
    if not np.sum(w2) > 0:
        return None
    total = float(np.sum(w2))
    w2 = np.where(_peak_lobe(B, positions), w2, 0.0)
    w2 = w2 / np.sum(w2)
    d = positions - w2 @ positions
    evals, evecs = np.linalg.eigh((d * w2[:, None]).T @ d)
    if not evals.min() > 1e-6:
        return None
    white = (d @ evecs) / np.sqrt(evals)[None, :]            # lobe covariance = identity
    inside = np.linalg.norm(white, axis=1) <= radius
    return white, float(np.sum(np.where(B > 0, B, 0.0)[inside] ** 2) / total)


def _body_round_lobe(A, B, M, y0, near, interface_max):
    """The body values x = (m − B y0) / A of the ``near`` pixels and which of them are body pixels (at most
    ``interface_max`` of their signal interface): the pixels the colours round a highlight are taken from."""
    x = (M[near] - B[near, None] * y0[None, :]) / np.maximum(A[near], 1e-300)[:, None]
    body = np.maximum(A[near] * np.maximum(x, 0).sum(axis=1), 0.0)
    iface = B[near] * max(float(np.sum(y0)), 0.0)
    return x, iface <= interface_max * np.maximum(iface + body, 1e-300)


def fit_blend_interface(A, B, M, variance, positions, y0, *, groups=None, radius=None, degree=None,
                        interface_max=0.05, colours=None):
    """Fit y with the body of the pixels round the highlight a harmonic mixture of a few colours (module docstring).

    Parameters
    ----------
    A, B : arrays of shape (N,)
        Body and interface weights of the fitted pixels (B at the fitted γ, n).
    M : array of shape (N, K)
        Their band values (capture units).
    variance : array of shape (N, K)
        Their noise variances (capture units², > 0).
    positions : array of shape (N, 2)
        Their image positions (pixels).
    y0 : array of shape (K,)
        The current y, which picks the pixels the colours are taken from (interface share of the signal).
    groups : array of int (N,), optional
        The capture of each pixel (default: one capture). Each capture has its own window and weights; y and the
        colours are shared. A capture whose highlight is not in one window (or that has none) is left out.
    radius : float, optional
        Window radius in lobe standard deviations (default :data:`BLEND_RADIUS`).
    degree : int, optional
        Degree of the harmonic weights (default :data:`BLEND_DEGREE`).
    interface_max : float
        Largest interface share of a pixel whose body values give the colours.
    colours : int, optional
        Use this number of colours instead of the one BIC chooses (for diagnostics).

    Returns
    -------
    BlendFit

    Examples
    --------
    A two-colour ramp under a Gaussian lobe, noise-free: y comes back exactly.

    >>> yy, xx = np.mgrid[0:40, 0:40].reshape(2, -1).astype(float)
    >>> lobe = np.exp(-((xx - 20) ** 2 + (yy - 20) ** 2) / (2 * 3.0 ** 2))
    >>> t = np.clip((xx - 10) / 20, 0, 1)[:, None]
    >>> body = (1 - t) * [0.2, 0.5, 0.1] + t * [0.6, 0.1, 0.3]
    >>> y_true = np.array([1.0, 0.9, 0.8])
    >>> M = body + lobe[:, None] * y_true
    >>> f = fit_blend_interface(np.ones(1600), lobe, M, np.full(M.shape, 1e-6), np.stack([yy, xx], 1), y_true)
    >>> f.colours, bool(np.allclose(f.y, y_true, rtol=1e-6))
    (2, True)
    """
    radius = BLEND_RADIUS if radius is None else float(radius)
    degree = BLEND_DEGREE if degree is None else int(degree)
    N, K = M.shape
    nan = np.full(K, np.nan)
    groups = np.zeros(N, int) if groups is None else np.asarray(groups, int)
    sel = np.zeros(N, bool)
    near = np.zeros(N, bool)
    z = np.zeros(N, complex)
    used, shares = [], []
    for g in np.unique(groups):
        idx = np.flatnonzero(groups == g)
        win = _window(B[idx], positions[idx], radius)
        if win is None:
            continue
        white, share = win
        shares.append(share)
        if share < BLEND_MIN_LOBE_SHARE:
            continue
        r = np.linalg.norm(white, axis=1)
        sel[idx] = r <= radius
        near[idx] = r <= 2.0 * radius                       # the colours: body pixels within twice the radius
        z[idx] = (white[:, 0] + 1j * white[:, 1]) / radius
        used.append(g)
    lobe_share = min(shares) if shares else math.nan
    if not used:
        return BlendFit(nan, lobe_share=lobe_share, reason="no highlight in one window" if shares
                        else "no interface signal")
    x, ring = _body_round_lobe(A, B, M, y0, near, interface_max)
    if ring.sum() < 4 * K:
        return BlendFit(nan, lobe_share=lobe_share, pixels=int(sel.sum()), reason="too few body pixels round it")
    _, _, Vt = np.linalg.svd(x[ring], full_matrices=False)
    # the weights' basis, one block of columns per capture
    basis = harmonic_basis(z[sel], degree)
    J = basis.shape[1]
    gs = groups[sel]
    phi = np.zeros((int(sel.sum()), J * len(used)))
    for i, g in enumerate(used):
        phi[gs == g, i * J:(i + 1) * J] = basis[gs == g]
    sw = 1.0 / np.sqrt(variance[sel])
    n_val = int(sel.sum()) * K
    best = None
    chi_one = math.nan
    trials = []
    for P in range(1, K + 1):
        y, res, cov = _solve(A[sel], B[sel], M[sel], sw, phi, Vt[:P])
        chi = float(np.sum((res * sw) ** 2))
        n_par = P * phi.shape[1] + K
        if n_val < 4 * n_par:                               # too few values for this many colours
            break
        bic = chi + n_par * math.log(n_val)
        chi2 = chi / max(n_val - n_par, 1)
        if P == 1:
            chi_one = chi2
        y_se = np.sqrt(np.maximum(np.diag(cov), 0.0) * max(chi2, 1.0))
        chi2_band = np.sum((res * sw) ** 2, axis=0) / max((n_val - n_par) / K, 1)
        trials.append({"colours": P, "chi2": chi2, "bic": bic, "y": y, "y_stderr": y_se, "chi2_band": chi2_band})
        if colours is not None:
            if P == int(colours):
                best = (bic, P, y, chi2, y_se)
        elif best is None or bic < best[0]:
            best = (bic, P, y, chi2, y_se)
    if best is None:
        return BlendFit(nan, lobe_share=lobe_share, pixels=int(sel.sum()), reason="too few pixels in the window",
                        trials=trials)
    _, P, y, chi2, y_se = best
    return BlendFit(y, colours=P, chi2=chi2, chi2_one=chi_one, pixels=int(sel.sum()), lobe_share=lobe_share,
                    y_stderr=y_se, trials=trials)


def gamma_perpendicular(A, M, variance, positions, y0, B_of, gamma, *, radius=None, interface_max=0.05,
                        max_chi2=1.5, span=0.5, iterations=3):
    """γ from the part of the highlight's pixels that no body colour round it can take.

    The body colours of the pixels round the highlight (within twice the window's radius, at most
    ``interface_max`` interface) span a subspace C of the band space (its dimension P: the fewest principal
    directions that explain them to ``max_chi2`` noise variances per value, at most K − 2; 1.5 was set before any
    run, not tuned). In its orthogonal
    complement Q the body of every pixel whose colour lies in C vanishes, whatever its spatial variation, and what
    is left is interface reflection: Qᵀ m_p = B_p(γ) Qᵀ y. So γ is fitted there with no spatial model of the body
    (the weakness of the block, region and blend fits under a body that varies on the lobe's scale): a 1-D search
    of ln γ within ± ``span`` of ``gamma``, Qᵀ y its least-squares value at each γ. The body colours are made with
    the lobe at the current γ, and a lobe at the wrong γ leaves its residue in them (its colour would enter C), so
    the colours and the fit are made again at the fitted γ, ``iterations`` times at most.

    ``A``, ``M``, ``variance``, ``positions``: the fitted pixels' body weights, band values, noise variances and
    image positions; ``y0`` the current y (which picks the body pixels); ``B_of(γ)`` the interface weights of those
    pixels at γ. Returns a dict: ``gamma`` (NaN when there is no window or no complement), ``rel_se`` its relative
    standard error — the noise's (``rel_se_noise``, from the cost's curvature, scaled by ``chi2`` when above 1)
    and the choice of P's (|ln γ − ln γ′|, γ′ = ``gamma_one_more_colour`` the fit with P + 1 colours) added in
    quadrature —, ``chi2`` the fit's χ² per value,
    ``colours`` P, ``perpendicular_share`` (‖Qᵀ y‖ / ‖y‖ in the whitened metric: the signal the fit rests on),
    ``pixels``."""
    out = {"gamma": math.nan, "colours": 0, "perpendicular_share": math.nan, "pixels": 0}
    g = float(gamma)
    for _ in range(int(iterations)):
        step = _gamma_perpendicular_once(A, M, variance, positions, y0, B_of, g, radius, interface_max, max_chi2,
                                         span)
        if not math.isfinite(step["gamma"]):
            break                                       # the last pass that made a fit stands (or none)
        out = step
        if abs(math.log(step["gamma"] / g)) < 1e-4:
            break
        g = step["gamma"]
    return out


def _gamma_perpendicular_once(A, M, variance, positions, y0, B_of, gamma, radius, interface_max, max_chi2, span):
    """One pass of :func:`gamma_perpendicular` with the body colours made at ``gamma``."""
    from scipy.optimize import minimize_scalar

    radius = BLEND_RADIUS if radius is None else float(radius)
    out = {"gamma": math.nan, "colours": 0, "perpendicular_share": math.nan, "pixels": 0}
    B0 = B_of(gamma)
    win = _window(B0, positions, radius)
    if win is None:
        return out
    white, _ = win
    r = np.linalg.norm(white, axis=1)
    sel, near = r <= radius, r <= 2.0 * radius
    x, ring = _body_round_lobe(A, B0, M, y0, near, interface_max)
    K = M.shape[1]
    if ring.sum() < 4 * K:
        return out
    sx = np.sqrt(variance[near][ring]) / np.maximum(A[near][ring], 1e-300)[:, None]
    s = np.median(sx, axis=0)                                   # the band metric: the body's typical noise
    xr = x[ring] / s
    _, _, Vt = np.linalg.svd(xr, full_matrices=False)
    P = None
    for p in range(1, K - 1):
        C = Vt[:p]
        res = xr - (xr @ C.T) @ C
        if np.mean((res * s / sx) ** 2) <= max_chi2:
            P = p
            break
    if P is None:
        return out
    Ms = M[sel] / s
    Vs = variance[sel] / s ** 2
    g = math.log(gamma)

    def fit_with(p):
        """(γ, relative standard error from the noise, χ² per value, share of y outside the span) with P = p."""
        Q = Vt[p:]                                              # the complement, orthonormal rows (K − p, K)
        U = Ms @ Q.T                                            # (N, K − p): interface only, if C holds the body
        wq = 1.0 / np.maximum(Vs @ (Q.T ** 2), 1e-300)          # its noise (bands independent)
        share = float(np.linalg.norm(Q @ (y0 / s)) / max(np.linalg.norm(y0 / s), 1e-300))
        cache = {}

        def cost(t):
            if t not in cache:
                b = B_of(math.exp(t))[sel]
                v = np.sum(wq * b[:, None] * U, axis=0) / np.maximum(np.sum(wq * b[:, None] ** 2, axis=0), 1e-300)
                cache[t] = float(np.sum(wq * (U - b[:, None] * v[None, :]) ** 2))
            return cache[t]

        fit = minimize_scalar(cost, bounds=(g - span, g + span), method="bounded", options={"xatol": 1e-5})
        t, h = float(fit.x), 0.01
        c0 = cost(t)
        curv = (cost(t + h) - 2.0 * c0 + cost(t - h)) / h ** 2
        dof = max(U.size - U.shape[1] - 1, 1)
        se = math.sqrt(2.0 * max(c0 / dof, 1.0) / curv) if curv > 0 else math.inf
        return math.exp(t), se, c0 / dof, share

    gamma_p, se_p, chi2_p, share = fit_with(P)
    # the choice of P is itself uncertain: a colour weak round the highlight and strong under it is left out of the
    # span at P and taken in at P + 1; the difference of the two γ's is added to the standard error
    gamma_next = fit_with(P + 1)[0]                             # P ≤ K − 2: one direction at least is left
    model = abs(math.log(gamma_p / gamma_next))
    out.update(gamma=float(gamma_p), rel_se=float(math.hypot(se_p, model)), rel_se_noise=float(se_p),
               gamma_one_more_colour=float(gamma_next), chi2=float(chi2_p), colours=int(P),
               perpendicular_share=share, pixels=int(sel.sum()))
    return out
