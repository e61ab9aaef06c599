"""The fill of unseen texels: a prediction chosen per object by cross-validation on its own seen texels.

Defines :class:`FillRule`, :func:`choose_fill`, :func:`fill_unseen`, :func:`describe_fill` and the constants of
the method.

A texel that no fitted pixel saw (``seen`` = 0) has no data; its value is a prediction from the seen texels. With
d the Euclidean distance (texel units) from the unseen texel to the nearest seen texel, x_n that texel's value and
m̄ the area-weighted mean of the seen texels, the fill is

    x̂(d) = m̄ + w(d) (x_n − m̄),     w(0) = 1,   w non-increasing,

the best linear prediction from the nearest value and the mean of a stationary field whose correlation at lag d
is w(d) (one-neighbour simple kriging). w ≡ 1 is the nearest seen texel, w ≡ 0 (beyond d = 0) the mean. w is
exponential within distance bins (edges 0, 1.5, 3, 6, … texels, the last one open), with its own fade length L_b
in bin b and continuous at the edges: w(d) = w(e_b) exp(−(d − e_b)/L_b) for e_b ≤ d < e_{b+1}, L_b ∈
:data:`LENGTHS_TEXELS` (0: w drops to 0, the mean; ∞: w stays, the nearest texel).

**Choice of L_b** (:func:`choose_fill`) — by cross-validation on the object's own seen texels, in the direction in
which the fill extrapolates: the seen texels within D texels of the unseen ones (a band along the seen/unseen
boundary; D at most the median distance of the seen texels to the unseen ones, so that at least half of them
remain, and at most the largest distance of an unseen texel to the seen ones) are held out and predicted from
the remaining seen texels (their mean, their nearest texel and its distance). Bin by bin, from the nearest, the
L_b is taken that predicts the held-out texels of that bin best given w at its near edge (so that the rule chosen
is the rule applied); the error is the mean squared CIELAB difference under D65 (ΔE*ab², a perceptual error;
plain squared differences for values without wavelengths). Bins beyond the farthest held-out texel keep the last
bin's L. That bin-by-bin choice is greedy, so it is compared, by the error that the held-out texels predict for the
unseen ones (each bin's error weighted by the share of unseen texels at that distance), with the nearest texel
and with the mean, and the best of the three is the rule (ties to the per-bin one). The same rule and the same
area weights then fill the free texture, the refined one and the weights of ``--materials K``.

Nothing in one capture says what the unseen surface holds: the rule is the prediction that the seen surface
supports best; it does not recover a pattern that the seen part does not show.

References
----------
N. A. C. Cressie, *Statistics for Spatial Data*, rev. ed., Wiley 1993, §3.2 (simple kriging: the best linear
predictor with a known mean and covariance).
"""

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["FillRule", "choose_fill", "fill_unseen", "describe_fill", "LENGTHS_TEXELS", "BIN_EDGE_TEXELS",
           "NEAREST"]

#: L = ∞: the nearest seen texel (the rule before the cross-validation, and the fall-back when there are too few
#: seen texels to hold out).
NEAREST = math.inf
#: The candidate fade lengths L (texels): 0 (the mean), powers of two from 1 to 1024 (the largest classical
#: texture side, :data:`.texture.MAX_TEXTURE_SIZE`), ∞ (the nearest texel). A grid of the method, not tuned on any
#: case: the cross-validation chooses among them per object and per distance bin.
LENGTHS_TEXELS = (0.0,) + tuple(float(2 ** k) for k in range(11)) + (NEAREST,)
#: First inner edge of the distance bins (texels); the edges double from it (0, 1.5, 3, 6, …): the first bin holds
#: the texels next to the seen ones (d = 1), the second the diagonal and second neighbours (√2 … 2.9).
BIN_EDGE_TEXELS = 1.5
#: Fewest held-out texels for a cross-validated choice; with fewer the nearest texel is used.
MIN_HELD_OUT = 16
#: Most held-out texels scored (a deterministic evenly strided subset beyond it): keeps the choice fast.
MAX_SCORED = 60000


def _edges(n_bins):
    e = np.concatenate([[0.0], BIN_EDGE_TEXELS * 2.0 ** np.arange(n_bins - 1), [np.inf]])
    return e


def _decay(d, L):
    """exp(−d/L) for d ≥ 0, with L = 0 (0 for d > 0) and L = ∞ (1)."""
    if math.isinf(L):
        return np.ones_like(d)
    if L == 0:
        return np.where(d > 0, 0.0, 1.0)
    return np.exp(-d / L)


@dataclass
class FillRule:
    """How unseen texels are filled: x̂(d) = m̄ + w(d) (x_n − m̄), w piecewise exponential (module docstring).

    Attributes
    ----------
    lengths_texels : tuple of float
        L_b per distance bin (texels; 0 the mean, ``math.inf`` the nearest texel); bin b is
        [e_b, e_{b+1}) with e = 0, :data:`BIN_EDGE_TEXELS`, 2 × that, …, the last bin open. One entry: one L
        for every distance.
    cross_validation : dict
        How the L_b were chosen (held-out band width, texels held out, errors); a ``note`` instead when they were
        not chosen by cross-validation.
    """

    lengths_texels: tuple = (NEAREST,)
    cross_validation: dict = field(default_factory=dict)

    @classmethod
    def constant(cls, length_texels):
        """One fade length L for every distance: w(d) = exp(−d/L)."""
        return cls((float(length_texels),))

    @property
    def name(self):
        """``"nearest"`` (w ≡ 1), ``"mean"`` (w = 0 beyond d = 0) or ``"blend"``."""
        if all(math.isinf(L) for L in self.lengths_texels):
            return "nearest"
        return "mean" if self.lengths_texels[0] == 0 else "blend"

    def edges(self):
        """Bin edges (texels), len(lengths_texels) + 1 of them, the last ∞."""
        return _edges(len(self.lengths_texels))

    def weight(self, d):
        """w(d): the weight of the nearest seen texel at distance ``d`` (texels, ≥ 0); the mean has 1 − w."""
        d = np.asarray(d, float)
        e = self.edges()
        b = np.clip(np.searchsorted(e, d, side="right") - 1, 0, len(self.lengths_texels) - 1)
        w_edge = np.ones(len(self.lengths_texels))
        for j in range(1, len(self.lengths_texels)):
            w_edge[j] = w_edge[j - 1] * float(_decay(np.array(e[j] - e[j - 1]), self.lengths_texels[j - 1]))
        out = np.empty_like(d)
        for j, L in enumerate(self.lengths_texels):
            sel = b == j
            out[sel] = w_edge[j] * _decay(d[sel] - e[j], L)
        return out

    def summary(self):
        """JSON-safe description (params.json diagnostics ``unseen_fill``)."""
        e = self.edges()
        bins = [{"from_texels": float(e[j]), "to_texels": None if math.isinf(e[j + 1]) else float(e[j + 1]),
                 "length_texels": None if math.isinf(L) else float(L)} for j, L in enumerate(self.lengths_texels)]
        return {"rule": self.name, "bins": bins, **self.cross_validation}

    def describe(self):
        """What unseen texels take, in words (:func:`describe_fill` of :meth:`summary`)."""
        return describe_fill(self.summary())


def describe_fill(summary, *, brief=False):
    """What unseen texels take, in words, from a rule's :meth:`FillRule.summary` (as params.json holds it); with
    ``brief``, a few words for a summary line."""
    rule = summary.get("rule")
    if brief:
        return {"nearest": "nearest seen texel", "mean": "mean of seen texels"}.get(
            rule, "nearest seen texel fading with distance to the seen texels' mean")
    if rule == "nearest":
        what = "the spectrum of the nearest seen texel"
    elif rule == "mean":
        what = "the area-weighted mean spectrum of the seen texels"
    else:
        parts = []
        for b in summary.get("bins", []):
            L = "∞" if b["length_texels"] is None else f"{b['length_texels']:g}"
            to = "∞" if b["to_texels"] is None else f"{b['to_texels']:g}"
            parts.append(f"{b['from_texels']:g}–{to}: {L}")
        what = ("the nearest seen texel's spectrum fading with its distance d to the area-weighted mean of the seen "
                "texels, w(d) piecewise exp(−d/L), L per distance bin (texels) " + ", ".join(parts))
    if summary.get("held_out_texels"):
        how = (f"chosen by cross-validation: {summary['held_out_texels']} seen texels within "
               f"{summary['band_texels']:g} texels of the unseen ones held out and predicted from the rest")
        err = summary.get("expected_error")
        if err:
            how += (f"; predicted ΔE*ab² on the unseen texels {err['chosen']:.3g} (nearest texel "
                    f"{err['nearest']:.3g}, mean {err['mean']:.3g})")
    else:
        how = summary.get("note", "not cross-validated")
    return f"{what} ({how})"


def _area_mean(values, mask, area):
    """Σ a x / Σ a over the texels of ``mask`` (uniform a when ``area`` is None), in float64, in blocks."""
    w = np.ones(int(mask.sum())) if area is None else np.nan_to_num(np.asarray(area, float)[mask], nan=0.0)
    if not np.any(w > 0):
        w = np.ones_like(w)
    x = values[mask]
    total = np.zeros(x.shape[-1])
    for i in range(0, x.shape[0], 65536):
        total += w[i:i + 65536] @ x[i:i + 65536].astype(np.float64)
    return total / np.sum(w)


def _lab(xyz, white):
    import colour

    return np.asarray(colour.XYZ_to_Lab(np.maximum(xyz, 0.0), colour.XYZ_to_xy(white)), float)


def choose_fill(values, seen_mask, *, wavelengths_nm=None, area=None, lengths=LENGTHS_TEXELS):
    """The fill rule chosen by cross-validation on the seen texels (module docstring).

    Parameters
    ----------
    values : array of shape (H, W, C)
        Texel values: reflectances on ``wavelengths_nm`` (0..1), or any values when ``wavelengths_nm`` is None.
    seen_mask : array of bool, shape (H, W)
        The texels that have data.
    wavelengths_nm : array of shape (C,), optional
        When given, errors are ΔE*ab² under CIE D65; otherwise squared differences summed over C.
    area : array of shape (H, W), optional
        Each seen texel's surface area (any unit) for the mean; uniform when None.
    lengths : sequence of float
        Candidate L (texels), 0 and ``math.inf`` allowed.

    Returns
    -------
    FillRule
    """
    from scipy.ndimage import distance_transform_edt

    seen_mask = np.asarray(seen_mask, bool)
    values = np.asarray(values)
    if seen_mask.all() or not seen_mask.any():
        return FillRule(cross_validation={"note": "no unseen texel" if seen_mask.all() else "no seen texel"})
    d_unseen = distance_transform_edt(~seen_mask)[~seen_mask]          # unseen → nearest seen
    d_seen = distance_transform_edt(seen_mask)                        # seen → nearest unseen
    band = float(min(np.max(d_unseen), np.median(d_seen[seen_mask])))
    held = seen_mask & (d_seen <= band)
    rest = seen_mask & ~held
    n_held = int(held.sum())
    if n_held < MIN_HELD_OUT or not rest.any():
        return FillRule(cross_validation={"note": f"too few seen texels to cross-validate ({n_held} held out)"})
    d_rest, (iy, ix) = distance_transform_edt(~rest, return_indices=True)
    hy, hx = np.nonzero(held)
    if hy.size > MAX_SCORED:                                          # deterministic subset
        keep = np.linspace(0, hy.size - 1, MAX_SCORED).round().astype(np.int64)
        hy, hx = hy[keep], hx[keep]
    d = d_rest[hy, hx]
    lab = wavelengths_nm is not None
    if lab:
        from ..textures import ReflectanceTexture, texture_xyz

        # XYZ is linear in S: the XYZ of each wavelength's unit spectrum, once (C, 3)
        C = len(wavelengths_nm)
        to_xyz = texture_xyz(ReflectanceTexture(wavelengths_nm, np.eye(C)[None], None))[0]
        white = to_xyz.sum(axis=0)
        vals = np.asarray(values, float) @ to_xyz                                      # (H, W, 3)
        target = _lab(vals[hy, hx], white)
    else:
        vals = values.astype(float)
        target = vals[hy, hx]
    mean = _area_mean(vals, rest, area)
    near = vals[iy[hy, hx], ix[hy, hx]]

    def error(w, sel=slice(None)):
        pred = mean[None, :] + w[:, None] * (near[sel] - mean[None, :])
        return np.sum(((_lab(pred, white) if lab else pred) - target[sel]) ** 2, axis=1)

    # distance bins: enough to hold the farthest held-out texel; the last one open
    n_bins = max(1, int(math.ceil(math.log2(max(float(d.max()), BIN_EDGE_TEXELS) / BIN_EDGE_TEXELS))) + 1)
    edges = _edges(n_bins)
    b_held = np.clip(np.searchsorted(edges, d, side="right") - 1, 0, n_bins - 1)
    chosen, w_edge = [], 1.0
    for b in range(n_bins):                           # bin by bin from the nearest, given w at the near edge
        sel = b_held == b
        if not sel.any():
            chosen.append(chosen[-1] if chosen else NEAREST)
        else:
            errs = [float(np.mean(error(w_edge * _decay(d[sel] - edges[b], L), sel))) for L in lengths]
            chosen.append(float(lengths[int(np.argmin(errs))]))
        if b + 1 < n_bins:
            w_edge *= float(_decay(np.array(edges[b + 1] - edges[b]), chosen[-1]))
    rule = FillRule(tuple(chosen))
    # the error the held-out texels predict for the unseen texels: per bin, weighted by the unseen texels' shares
    b_unseen = np.clip(np.searchsorted(edges, d_unseen, side="right") - 1, 0, n_bins - 1)
    count = np.bincount(b_held, minlength=n_bins)
    share = np.bincount(b_unseen, minlength=n_bins).astype(float)
    for b in np.flatnonzero((count == 0) & (share > 0)):              # to the nearest bin that has held-out texels
        filled = np.flatnonzero(count > 0)
        share[filled[np.argmin(np.abs(filled - b))]] += share[b]
        share[b] = 0.0
    share /= share.sum()

    def expected(w):
        e = np.bincount(b_held, weights=error(w), minlength=n_bins) / np.maximum(count, 1)
        return float(np.sum(share * e))

    err = {"per_bin": expected(rule.weight(d)), "nearest": expected(np.ones_like(d)),
           "mean": expected(np.zeros_like(d))}
    # the bin-by-bin choice is greedy: where the nearest texel or the mean predicts the unseen texels better as a
    # whole (by the same held-out error, weighted by the unseen texels' distances), that rule is taken
    pick = min(err, key=lambda k: (err[k], k != "per_bin"))
    lengths_out = {"per_bin": tuple(chosen), "nearest": (NEAREST,), "mean": (0.0,)}[pick]
    cv = {"band_texels": band, "held_out_texels": n_held, "scored_texels": int(d.size),
          "error": "mean squared CIELAB difference under D65" if lab else "mean squared difference",
          "expected_error": {"chosen": err[pick], **err}, "chosen_from": pick,
          "unseen_share_per_bin": [float(s) for s in share]}
    return FillRule(lengths_out, cv)


def fill_unseen(values, seen_mask, rule=None, *, area=None):
    """``values`` (H, W, C) with every unseen texel predicted by ``rule`` (a :class:`FillRule`; None: the nearest
    seen texel) from the seen ones; seen texels unchanged. ``area`` (H, W) weights the mean (uniform when None)."""
    from scipy.ndimage import distance_transform_edt

    seen_mask = np.asarray(seen_mask, bool)
    if seen_mask.all() or not seen_mask.any():
        return values
    rule = FillRule() if rule is None else rule
    d, (iy, ix) = distance_transform_edt(~seen_mask, return_indices=True)
    if rule.name == "nearest":
        return values[iy, ix]
    out = np.array(values, copy=True)
    un = ~seen_mask
    mean = _area_mean(values, seen_mask, area).astype(values.dtype)
    w = rule.weight(d[un]).astype(values.dtype)[:, None]
    out[un] = mean + w * (values[iy[un], ix[un]] - mean)
    return out
