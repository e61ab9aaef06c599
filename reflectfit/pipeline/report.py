"""Outputs of ``reflectfit estimate`` (SPEC §4): parameters, re-rendered capture, residuals, plots and a report.

Defines :func:`write_outputs`, :func:`rerender`, :func:`fit_quality` and :data:`OUTPUT_FILES`.

DIR/params.json
    SPEC §3 (via :func:`reflectfit.params.write_params`) with ``stderr``, ``determined`` and ``diagnostics``.
DIR/fitted.exr (DIR/fitted_2.exr, … for further captures)
    The capture's view re-rendered from the estimate (bands, :data:`FITTED_SPP` samples per pixel).
    Its channels ``variance.<band>`` hold the re-render's Monte Carlo variance (two independent halves of the
    samples, (I₁ − I₂)²/4 per pixel: unbiased, to be averaged over pixels), which ``reflectfit compare`` uses.
DIR/residual.exr, DIR/residual.png
    capture − fitted per band; the PNG maps it in units of the expected noise, z = Σ_k (capture − fitted)_k /
    σ_k / √K (N(0, 1) where only noise is left; σ² from the sensor noise model when known, else fitted to the
    residuals, plus the re-render's Monte Carlo variance), with its histogram against N(0, 1).
DIR/spectra.png, DIR/convergence.png, DIR/regions.png
    Estimated S(λ) and E(λ) (shaded where the camera sees nothing; an illuminant taken from the scene file is
    marked assumed); the geometric fit's evaluations and the refinement's loss with the render's own Monte
    Carlo variance removed, so that the per-iteration loss and the higher-spp checks are comparable; the pixel
    regions (legend: classes that have pixels).
DIR/report.md
    Tables of the parameters, fit quality, regions, timings and warnings.

Every file is first written into a hidden staging folder inside DIR and moved into place only when all of
them are complete, so a failure leaves DIR as it was.
"""

import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .._files import ensure_out_dir
from ..params import write_params
from ..spectra import GRID_NM, Spectrum
from .binning import bin_image

__all__ = ["write_outputs", "rerender", "rerender_with_variance", "fit_quality", "fitted_spp_for", "residual_zscores",
           "camera_range_nm", "mark_camera_range",
           "residual_figure", "convergence_figure", "render_noise_loss", "colour_spread", "VARIANCE_PREFIX",
           "FITTED_SPP", "MIN_FITTED_SPP", "SPREAD_ILLUMINANTS", "ILLUMINANT_SOURCE_WORDS"]

#: Samples per pixel of the re-rendered capture (per bin when the fit ran on b × b bins: the full-resolution
#: render gets FITTED_SPP / b², at least :data:`MIN_FITTED_SPP`, so the output stage costs about what it costs
#: for a capture of the binned size).
FITTED_SPP = 1024
#: Fewest samples per pixel of a full-resolution re-render.
MIN_FITTED_SPP = 16
#: Prefix of the channels of fitted.exr that hold the Monte Carlo variance of each band (``variance.F420``, …).
VARIANCE_PREFIX = "variance."


def fitted_spp_for(b, fitted_spp=FITTED_SPP):
    """Samples per pixel of the full-resolution re-render of a capture fitted on b × b bins."""
    return int(fitted_spp) if b <= 1 else max(MIN_FITTED_SPP, int(round(fitted_spp / b ** 2)))


def _suffix(c):
    return "" if c == 0 else f"_{c + 1}"


def rerender(result, c=0, *, spp=FITTED_SPP, seed=12345):
    """Capture ``c``'s view rendered with ``result.params``, array of shape (H, W, K) in the camera's band order."""
    from ..forward import reload_with_params, render_bands

    loaded = reload_with_params(result.scenes[c], result.params)
    return render_bands(loaded, spp=spp, seed=seed)


def rerender_with_variance(result, c=0, *, spp=FITTED_SPP, seed=12345):
    """Capture ``c``'s view rendered with ``result.params`` as two independent halves of ``spp`` // 2 samples
    (seeds ``seed`` and ``seed + 1``).

    Returns
    -------
    mean : array of shape (H, W, K), float64
        Their mean (a ``spp``-sample render).
    variance : array of shape (H, W, K), float64
        (I₁ − I₂)² / 4: an unbiased one-sample estimate, per pixel and band, of the Monte Carlo variance of
        ``mean`` (band units²). Average it over pixels before use.
    """
    half = max(int(spp) // 2, 1)
    a = rerender(result, c, spp=half, seed=seed).astype(np.float64)
    b = rerender(result, c, spp=half, seed=seed + 1).astype(np.float64)
    return 0.5 * (a + b), 0.25 * (a - b) ** 2


def fit_quality(capture, fitted, mask):
    """Relative RMSE ‖fitted − capture‖ / ‖capture‖ over the ``mask`` pixels and all bands (dimensionless)."""
    m = np.asarray(mask, bool)
    if not m.any():
        return math.nan
    d = np.asarray(fitted, float)[m] - np.asarray(capture, float)[m]
    return float(np.sqrt(np.mean(d ** 2)) / max(np.sqrt(np.mean(np.asarray(capture, float)[m] ** 2)), 1e-300))


def _figure(w=6.4, h=4.0):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def camera_range_nm(camera, *, threshold=0.01):
    """(low, high) wavelengths (nm) outside which every band's sensitivity is below ``threshold`` × the largest
    sensitivity of the camera: the range in which a capture says anything about a spectrum."""
    wl = np.asarray(camera.wavelengths_nm, float)
    total = np.max(np.asarray(camera.sensitivities, float), axis=0)
    seen = total >= threshold * max(float(total.max()), 1e-300)
    if not seen.any():
        return float(wl[0]), float(wl[-1])
    return float(wl[seen][0]), float(wl[seen][-1])


def mark_camera_range(ax, camera, *, label=True):
    """Shade, on a wavelength axis, where the camera sees nothing (the spectra there come from the priors)."""
    lo, hi = camera_range_nm(camera)
    kw = dict(color="0.85", zorder=0, lw=0)
    first = True
    for a, b in ((GRID_NM[0], lo), (hi, GRID_NM[-1])):
        if b > a:
            ax.axvspan(a, b, label=("camera blind: prior only" if (label and first) else None), **kw)
            first = False
    ax.set_xlim(GRID_NM[0], GRID_NM[-1])


#: Legend of an illuminant taken from the scene file (no highlight, no --illuminant), drawn dotted in grey.
ASSUMED_ILLUMINANT_LABEL = "ASSUMED (scene file's intensity):\nno highlight, not estimated"


def draw_interval(ax, interval):
    """Shade a 68 % interval of params.json (``{"wavelengths", "lower", "upper"}``) on a wavelength axis."""
    ax.fill_between(interval["wavelengths"], interval["lower"], interval["upper"], color="C1", alpha=0.25, lw=0,
                    label="68 % posterior interval")


def _plot_spectra(path, result):
    fig = _figure(8.8, 3.8)
    ax1, ax2 = fig.subplots(1, 2)
    # no highlight: E is not estimated but taken from the scene file (drawn as such, grey)
    assumed_E = result.illuminant is None
    for ax, key in ((ax1, "reflectance_interval"), (ax2, "illuminant_interval")):
        iv = result.params.extra.get(key)
        if iv and not (assumed_E and ax is ax2):
            draw_interval(ax, iv)
    for p, style, label in ((result.classical, "--", "classical"), (result.params, "-", "final")):
        ax1.plot(GRID_NM, p.reflectance(GRID_NM), style, label=label)
        if not assumed_E:
            ax2.plot(GRID_NM, p.illuminant(GRID_NM), style, label=label)
    if assumed_E:
        ax2.plot(GRID_NM, result.params.illuminant(GRID_NM), ":", color="0.4", label=ASSUMED_ILLUMINANT_LABEL)
    for ax in (ax1, ax2):
        mark_camera_range(ax, result.camera)
    ax1.set(xlabel="wavelength (nm)", ylabel="S(λ)", title="body reflectance", ylim=(0, 1.05))
    ax2.set(xlabel="wavelength (nm)", ylabel="E(λ) (scene units)",
            title="illuminant (radiant intensity)" + (" — assumed" if assumed_E else ""))
    ax2.set_ylim(bottom=0)
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def _plot_convergence(path, result, render_noise=None):
    convergence_figure(result, render_noise).savefig(path)


def convergence_figure(result, render_noise=None):
    """The figure of convergence.png: the geometric fit's evaluations, and the refinement's loss on a scale
    comparable with its check renders.

    Parameters
    ----------
    result : EstimateResult
    render_noise : (float, int), optional
        (v, spp): the part of the normalised loss that is the render's own Monte Carlo variance at ``spp``
        samples per pixel (:func:`render_noise_loss`); it scales as 1/spp and is removed from every loss drawn.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = _figure(10.0, 3.9)
    ax_g, ax_r = fig.subplots(1, 2)
    h = np.asarray(result.geometric.history, float)
    it = np.arange(1, h.size + 1)
    ax_g.plot(it, h, ".", ms=3, color="0.6", label="each evaluation")
    ax_g.plot(it, np.minimum.accumulate(h), "-", color="C0", label="best so far")
    ax_g.set(xlabel="evaluation (a grid over γ, then least squares)", ylabel="mean squared residual (band units²)",
             title="geometric fit (variable projection)")
    if h.size and np.all(h > 0) and h.max() > 3 * h.min():
        ax_g.set_yscale("log")
    ax_g.legend(fontsize=8)
    ref = result.refinement
    if ref is not None and ref.loss_history:
        loss = np.asarray(ref.loss_history, float)
        x = np.arange(1, loss.size + 1)
        check_spp = getattr(ref, "check_spp", 0) or None
        if render_noise is not None and render_noise[0] > 0:
            v, v_spp = render_noise
            noise_at = lambda spp: v * v_spp / spp  # noqa: E731 - Monte Carlo variance ∝ 1/spp
            ax_r.plot(x, loss, color="0.75", lw=0.8, label=f"loss of each {ref.spp}-spp render (raw)")
            corrected = loss - noise_at(ref.spp)
            ax_r.plot(x, corrected, color="C0", lw=0.6, alpha=0.5, label="same, its render noise removed")
            win = max(1, min(10, loss.size // 5))
            if win > 1:
                smooth = np.convolve(corrected, np.ones(win) / win, mode="valid")
                ax_r.plot(x[win - 1:], smooth, color="C0", lw=2, label=f"same, running mean of {win}")
            note = (f"Each iteration's loss includes the Monte Carlo variance of its own {ref.spp}-spp render "
                    f"(grey); that variance, measured from 4 renders with different seeds and scaled as 1/spp, is "
                    f"removed from the blue lines and the {check_spp}-spp checks, so all are on one scale. "
                    "Per-iteration values sit above the checks: Adam's iterates jitter, the result is their mean.")
            ci = ref.initial_check_loss - (noise_at(check_spp) if check_spp else 0.0)
            cf = ref.final_check_loss - (noise_at(check_spp) if check_spp else 0.0)
            ylabel = "loss, render noise removed"
        else:
            ax_r.plot(x, loss, color="C0", lw=1.2, label=f"loss of each {ref.spp}-spp render (incl. its noise)")
            ci, cf = ref.initial_check_loss, ref.final_check_loss
            ylabel = "normalised squared error"
            note = f"The per-iteration loss includes its {ref.spp}-spp render's Monte Carlo noise; the checks less."
        kept = "kept" if ref.accepted else "rejected"
        xe = loss.size * 1.04
        ax_r.plot([xe], [ci], "o", ms=7, mfc="none", mec="k", mew=1.5,
                  label=f"check{f' ({check_spp} spp)' if check_spp else ''}: classical {ci:.4g}")
        ax_r.plot([xe * 1.04], [cf], "x", ms=8, color="C3", mew=2,
                  label=f"check: refined {cf:.4g} ({100 * (cf / ci - 1):+.2f} %, {kept})")
        ax_r.set(xlabel="Adam iteration", ylabel=ylabel,
                 title="autodiff refinement\nloss = mean of ((render − capture) / s)², s = RMS(capture)")
        ax_r.title.set_fontsize(10)
        ax_r.set_yscale("log")
        ax_r.legend(fontsize=7, loc="upper right")
    else:
        note = ""
        ax_r.text(0.5, 0.5, "no refinement", ha="center", va="center", transform=ax_r.transAxes)
        ax_r.set_axis_off()
    if note:
        fig.text(0.01, 0.01, note, fontsize=7, ha="left", va="bottom", wrap=True)
    fig.tight_layout(rect=(0, 0.08 if note else 0, 1, 1))
    return fig


def render_noise_loss(result, *, seed=424242):
    """The Monte Carlo variance in the refinement's loss at its spp: the per-pixel sample variance of four renders
    of the final parameters with different seeds, averaged over the fitted pixels and bands and divided by s²
    (s the capture's RMS there, as in the loss), summed over the captures. Returns (v, spp) or ``None`` when there was no refinement."""
    ref = result.refinement
    if ref is None or not ref.loss_history or not ref.spp:
        return None
    from ..forward import reload_with_params, render_bands

    scenes = getattr(result, "fit_scenes", None) or result.scenes      # what the refinement rendered (bins)
    captures = getattr(result, "fit_captures", None) or result.captures
    regions_list = getattr(result, "fit_regions", None) or result.regions
    total = 0.0
    for c, (capture, regions) in enumerate(zip(captures, regions_list)):
        m = regions.fitted
        if not m.any():
            continue
        s2 = float(np.mean(np.asarray(capture, float)[m] ** 2))
        loaded = reload_with_params(scenes[c], result.params)
        renders = np.stack([render_bands(loaded, spp=ref.spp, seed=seed + 4 * c + j).astype(np.float64)[m]
                            for j in range(4)])
        total += float(np.mean(np.var(renders, axis=0, ddof=1))) / max(s2, 1e-300)
    return total, int(ref.spp)


def _smooth_in(mask, image, size=5):
    """Box-filter ``image`` (H, W, K) over ``size``² pixels using only the pixels of ``mask`` (normalised)."""
    from scipy.ndimage import uniform_filter

    w = uniform_filter(mask.astype(float), size=size, mode="constant")
    out = np.empty_like(image, dtype=np.float64)
    for k in range(image.shape[-1]):
        out[..., k] = uniform_filter(np.where(mask, image[..., k], 0.0), size=size, mode="constant")
    return out / np.maximum(w, 1e-12)[..., None]


def residual_zscores(capture, fitted, fitted_variance, regions, *, noise=None):
    """Residuals in units of their expected noise: z_k = (capture − fitted)/σ_k, and z = Σ_k z_k / √K.

    Parameters
    ----------
    capture, fitted : arrays of shape (H, W, K)
        Band values (SPEC §2 units).
    fitted_variance : array of shape (H, W, K)
        Monte Carlo variance of ``fitted`` (band units²; a one-sample estimate per pixel, smoothed here over
        5 × 5 object pixels).
    regions : Regions
    noise : dict, optional
        The sensor model (``saturation``, ``full_well_e``, ``read_noise_e``) of
        :func:`reflectfit.sensors.noise.noise_variance`. Without it σ²(v) = a + b·v (read + shot noise) is fitted
        to the squared residuals of the fitted pixels (:func:`reflectfit.sensors.noise.fit_noise_variance`,
        robust to a minority of misfit pixels; a misfit over most of the object is partly taken for noise).

    Returns
    -------
    z : array of shape (H, W)
        NaN outside ``regions.fitted``; N(0, 1) where the residual is noise only.
    how : str
        The noise model used, in words.
    """
    from ..sensors.noise import fit_noise_variance, noise_variance

    C, F = np.asarray(capture, np.float64), np.asarray(fitted, np.float64)
    m = np.asarray(regions.fitted, bool)
    mc = _smooth_in(m, np.asarray(fitted_variance, np.float64)) if fitted_variance is not None else 0.0 * F
    if noise:
        sensor = noise_variance(F, **noise)
        how = (f"sensor model (full well {noise['full_well_e']:g} e⁻, read noise {noise['read_noise_e']:g} e⁻) "
               f"+ re-render's Monte Carlo variance")
    else:
        r2 = (C - F) ** 2 - mc
        a, b = fit_noise_variance(F[m].ravel(), r2[m].ravel()) if m.any() else (0.0, 0.0)
        sensor = a + b * np.clip(F, 0, None)
        how = (f"σ² = a + b·v fitted to the residuals (read + shot noise; a = {a:.3g}, b = {b:.3g}) "
               f"+ re-render's Monte Carlo variance")
    var = np.maximum(sensor + mc, 1e-300)
    zk = (C - F) / np.sqrt(var)
    z = np.full(m.shape, np.nan)
    z[m] = zk[m].sum(axis=-1) / math.sqrt(zk.shape[-1])
    return z, how


def _plot_residual(path, capture, fitted, regions, fitted_variance=None, noise=None):
    residual_figure(capture, fitted, regions, fitted_variance, noise).savefig(path)


def residual_figure(capture, fitted, regions, fitted_variance=None, noise=None):
    """The figure of residual.png: :func:`residual_zscores` as a map (ticks every σ, −4…4) and as a histogram
    against N(0, 1); the legend names only the pixel classes present. Returns a matplotlib Figure."""
    from matplotlib import colormaps
    from matplotlib.patches import Patch

    z, how = residual_zscores(capture, fitted, fitted_variance, regions, noise=noise)
    m = regions.fitted
    fig = _figure(9.6, 4.6)
    gs = fig.add_gridspec(1, 2, width_ratios=(2.2, 1))
    ax = fig.add_subplot(gs[0])
    lim = 4.0
    cmap = colormaps["RdBu_r"]
    rgb = np.full(m.shape + (3,), 0.0)                           # background: black
    rgb[regions.object & ~m] = (0.55, 0.55, 0.55)
    rgb[m] = cmap(np.clip((z[m] + lim) / (2 * lim), 0, 1))[:, :3]
    classes = [("fitted: z colour scale", None, m),
               ("object, not fitted (shadowed, edge)", (0.55, 0.55, 0.55), regions.object & ~m
                & ~regions.saturated & ~regions.excluded),
               ("saturated (never fitted)", (1.0, 0.0, 1.0), regions.saturated),
               ("masked out", (0.6, 0.3, 0.1), regions.excluded),
               ("background", (0.0, 0.0, 0.0), regions.background)]
    for _, colour, mask in classes[2:4]:
        rgb[mask] = colour
    ax.imshow(rgb, interpolation="nearest")
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    cb = fig.colorbar(ScalarMappable(Normalize(-lim, lim), cmap), ax=ax, ticks=np.arange(-4, 5, 1), fraction=0.05)
    cb.set_label("z = Σₖ (capture − fitted)ₖ / σₖ / √K  (noise σ units)")
    handles = [Patch(facecolor=c, edgecolor="0.5", label=f"{n} ({int(np.count_nonzero(mk))} px)")
               for n, c, mk in classes[1:] if np.any(mk)]
    ax.legend(handles=handles, loc="lower left", fontsize=7, framealpha=0.85)
    ax.set_title("residual in units of the expected noise\n(red: capture brighter than the fit)", fontsize=10)
    ax.set_axis_off()
    axh = fig.add_subplot(gs[1])
    zz = z[m]
    if zz.size:
        bins = np.linspace(-6, 6, 61)
        axh.hist(np.clip(zz, -6, 6), bins=bins, density=True, color="C0", alpha=0.7, label="fitted pixels")
        t = np.linspace(-6, 6, 200)
        axh.plot(t, np.exp(-t * t / 2) / math.sqrt(2 * math.pi), "k-", lw=1, label="N(0, 1): noise only")
        axh.set(xlabel="z", ylabel="density", title=f"mean z² = {float(np.mean(zz ** 2)):.2f} (1: noise only)")
        axh.legend(fontsize=7)
        axh.title.set_fontsize(9)
    fig.text(0.01, 0.01, "noise model: " + how, fontsize=7, ha="left", va="bottom", wrap=True)
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    return fig


def _plot_regions(path, regions):
    fig = _figure(6.4, 5.0)
    ax = fig.subplots()
    colours = {"background": (0.1, 0.1, 0.1), "edge": (0.4, 0.4, 0.4), "shadowed": (0.2, 0.2, 0.6),
               "shadow_edge": (0.5, 0.5, 0.9),
               "matte": (0.3, 0.7, 0.3), "highlight": (1.0, 0.9, 0.2), "excluded": (0.6, 0.3, 0.1),
               "saturated": (1.0, 0.0, 1.0)}
    rgb = np.zeros(regions.object.shape + (3,))
    for name, colour in colours.items():
        m = getattr(regions, name)
        if m is not None:
            rgb[m] = colour
    ax.imshow(rgb, interpolation="nearest")
    from matplotlib.patches import Patch

    present = [(n, c) for n, c in colours.items() if getattr(regions, n) is not None and getattr(regions, n).any()]
    ax.legend(handles=[Patch(color=c, label=f"{n} ({int(np.count_nonzero(getattr(regions, n)))} px)")
                       for n, c in present], loc="lower left", fontsize=7)
    ax.set_axis_off()
    ax.set(title="pixel regions")
    fig.tight_layout()
    fig.savefig(path)


def _fmt(v, digits=4):
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    v = float(v)
    if not math.isfinite(v):
        return "—"
    return f"{v:.{digits}g}"


def _report_md(result, quality, files, fitted_spp=(FITTED_SPP,)):
    p, c = result.params, result.classical
    lines = ["# reflectfit estimate", ""]
    lines += [f"Captures: {', '.join(f'`{n}`' for n in result.capture_names)}  ",
              f"Scenes: {', '.join(f'`{s}`' for s in result.scene_paths)}  ",
              f"Camera: {result.camera.name} ({result.camera.num_bands} bands: {', '.join(result.camera.band_names)})",
              ""]
    if result.warnings:
        lines += ["## Warnings", ""] + [f"- {w}" for w in result.warnings] + [""]
    lines += ["## Parameters", "",
              "| parameter | estimate | std. error | determined | classical |",
              "|---|---|---|---|---|"]
    n_final = p.n if not isinstance(p.n, Spectrum) else float(np.mean(p.n.values))
    n_class = c.n if not isinstance(c.n, Spectrum) else float(np.mean(c.n.values))
    rows = [("α (body weight)", p.alpha, "alpha", c.alpha), ("β (interface weight)", p.beta, "beta", c.beta),
            ("γ (roughness, rad)", p.gamma, "gamma", c.gamma), ("n (refractive index)", n_final, "n", n_class)]
    for label, v, key, cv in rows:
        det = p.determined.get(key, True)
        note = "" if det else " (assumed)"
        lines.append(f"| {label} | {_fmt(v)}{note} | {_fmt(p.stderr.get(key))} | {_fmt(bool(det))} | {_fmt(cv)} |")
    se_deg = math.degrees(p.stderr.get("gamma") or math.nan)
    lines.append(f"| γ (degrees) | {_fmt(math.degrees(p.gamma))} | {_fmt(se_deg)}"
                 " | | |")
    diag = p.extra.get("diagnostics", {})
    lines += ["", f"Scale convention: {diag.get('convention', '')}.", ""]
    if result.illuminant is not None:
        lines += [f"Illuminant: family `{result.illuminant.family}`, parameters "
                  f"`{_short(result.illuminant.parameters)}`, band residual {_fmt(result.illuminant.residual, 3)}.",
                  ""]
    lines += _offset_lines(result, diag)
    lines += _light_lines(result, diag)
    lines += _spectra_md(result)
    lines += [f"Reflectance band residual {_fmt(result.reflectance.residual, 3)}.", "",
              "## Fit quality", "", "| capture | fitted pixels | highlight pixels | saturated | re-render rel. RMSE |",
              "|---|---|---|---|---|"]
    for name, r, q in zip(result.capture_names, result.regions, quality):
        cnt = r.counts()
        lines.append(f"| `{name}` | {cnt.get('fitted', 0)} | {cnt.get('highlight', 0)} | {cnt.get('saturated', 0)} "
                     f"| {_fmt(q, 3)} |")
    g = result.geometric
    spp_text = ", ".join(str(v) for v in fitted_spp)
    lines += ["", f"Re-render relative RMSE: ‖fitted − capture‖ / ‖capture‖ over the fitted pixels; it includes the "
              f"capture's own noise and the re-render's Monte Carlo noise ({spp_text} spp)."]
    bins = getattr(result, "bin_factors", None) or [1]
    if any(b > 1 for b in bins):
        lines += ["", "Fitted on bins of b × b pixels (b = " + ", ".join(str(b) for b in bins) + " per capture; "
                  "exact under the box filter, see `reflectfit.pipeline.binning`): the fit quality and the residual and "
                  "regions plots are per bin (the pixel counts above are pixels); fitted.exr and residual.exr are at full "
                  "resolution, rendered at FITTED_SPP / b² spp."]
    lines += ["", f"Geometric fit: residual σ = {_fmt(g.sigma)}, θQ span of highlight pixels "
              f"{_fmt(g.theta_q_span_deg, 3)}°.", ""]
    ref = result.refinement
    if ref is not None:
        lines += [f"Refinement: {ref.iterations} Adam iterations at {ref.spp} spp (two decorrelated renders per "
                  f"iteration); check loss {_fmt(ref.initial_check_loss)} → {_fmt(ref.final_check_loss)}, "
                  f"{'kept' if ref.accepted else 'rejected (the classical estimate fits as well or better)'}.", ""]
    lines += ["## Time per stage", "", "| stage | seconds |", "|---|---|"]
    lines += [f"| {k} | {v:.2f} |" for k, v in result.timings.items()]
    lines += ["", "## Files", ""] + [f"- `{f}`" for f in files] + [""]
    return "\n".join(lines)


def _offset_lines(result, diag):
    """report.md's lines on the per-band offsets found in the captures' dark pixels (:mod:`.offsets`)."""
    lines = []
    for name, off in zip(result.capture_names, diag.get("offsets") or []):
        if off is None:
            lines.append(f"Offsets of `{name}`: not estimated (fewer than the needed dark pixels — background or "
                         "unlit object — are visible).")
        elif off["subtracted"]:
            lines.append(f"Offsets of `{name}`: its {off['dark_pixels']} dark pixels ({off['sources']}) show a "
                         "per-band offset of " + ", ".join(_fmt(v, 3) for v in off["offset"]) + " (± "
                         + ", ".join(_fmt(v, 2) for v in off["stderr"]) + "), inconsistent with zero; it was "
                         "subtracted from the capture before fitting.")
        else:
            lines.append(f"Offsets of `{name}`: its {off['dark_pixels']} dark pixels ({off['sources']}) are "
                         "consistent with zero; nothing subtracted.")
    return lines + ([""] if lines else [])


def _vec(v, digits=4):
    return "(" + ", ".join(_fmt(x, digits) for x in v) + ")"


def _light_lines(result, diag):
    """report.md's lines on the lights: positions as used (refined or checked) and how non-point lamps are
    treated."""
    lines = []
    lf = diag.get("light_fit")
    p = result.params
    used = p.extra.get("light_positions") or []
    if lf is not None and lf.get("applied"):
        se = p.stderr.get("light_positions") or [[math.nan] * 3] * len(used)
        for j, (q, s, st, sh) in enumerate(zip(used, se, lf["stated"][0], lf["shift_fraction_of_distance"][0])):
            lines.append(f"Light {j + 1}: refined (`--refine-light`) to {_vec(q)} ± {_vec(s, 2)} from the stated "
                         f"{_vec(st)} — moved by {100 * sh:.2g} % of its distance to the object.")
    elif lf is not None:
        worst = max((max(s) for s in lf["shift_fraction_of_distance"]), default=0.0)
        verdict = ("consistent with them" if lf["consistent"] else
                   "**not** consistent with them (see the warning; `--refine-light` refines them)")
        lines.append(f"Lights at the stated positions {', '.join(_vec(q) for q in used)}; the highlight is "
                     f"{verdict}: a fit of the positions moves them by at most {100 * worst:.2g} % of their distance "
                     f"and lowers the residual by {100 * (1 - lf['rss_fitted'] / max(lf['rss_stated'], 1e-300)):.2g} %.")
    elif used:
        lines.append(f"Lights at the stated positions {', '.join(_vec(q) for q in used)} (not checked: no highlight).")
    for j, info in enumerate(getattr(result.scenes[0], "lights", []) or []):
        if info.get("kind") == "area":
            lines.append(f"Light {j + 1} is an area lamp ({info.get('shape')}, radius {_fmt(info.get('radius'), 3)}): "
                         "the classical stage treats it as a point at its centre (radiant intensity = radiance × "
                         f"projected area {_fmt(info.get('projected_area'), 3)}); the refinement and the re-renders "
                         "render the real emitter.")
        elif info.get("kind") == "spot":
            lines.append(f"Light {j + 1} is a spot: the classical stage treats it as a point at its origin (its "
                         "angular falloff is not modelled there); the refinement and the re-renders render it.")
    return lines + ([""] if lines else [])


#: How report.md words ``spectra_source["illuminant"]`` (params.json).
ILLUMINANT_SOURCE_WORDS = {
    "given": "given (--illuminant; only its scale estimated)", "estimated": "estimated from the highlight",
    "assumed": "assumed (the scene file's point-emitter intensity: no highlight and no --illuminant)"}

#: Illuminants under which report.md predicts the spread of the object's colour (colour-science names).
SPREAD_ILLUMINANTS = (("D65", "CIE D65"), ("A", "CIE A"), ("FL11", "CIE F11"), ("LED-B3", "CIE LED-B3"))


def colour_spread(result):
    """Predicted ΔE00 spread of the object's body colour over the posterior of S, under a few illuminants.

    For each of :data:`SPREAD_ILLUMINANTS`: CIEDE2000 between the colour of each posterior draw of S
    (``result.reflectance.samples``) and of the classical point estimate (same absolute level; CIE 1931 2°,
    white = the illuminant), summarised by its median and 90th percentile.  Returns a list of
    ``(label, median, p90)``; empty when there are no draws.
    """
    from ..spectra import named_illuminant
    from ..spectral import body_colour_delta_e00

    refl = result.reflectance
    if refl is None or refl.samples is None or len(refl.samples) < 2:
        return []
    point = refl.spectrum(GRID_NM)
    out = []
    for name, label in SPREAD_ILLUMINANTS:
        d = body_colour_delta_e00(refl.samples, point, named_illuminant(name), scale=False)
        out.append((label, float(np.median(d)), float(np.percentile(d, 90))))
    return out


def _spectra_md(result):
    src = result.params.extra.get("spectra_source", {})
    ill_src = src.get("illuminant", "estimated")
    lines = ["## Spectra", "", f"- Illuminant E(λ): {ILLUMINANT_SOURCE_WORDS.get(ill_src, ill_src)}.",
             "- Reflectance S(λ): estimated from the body reflection"
             + (" under the illuminant's posterior." if ill_src == "estimated" else "."), ""]
    ill = result.illuminant
    if ill is not None and ill.posterior:
        lines += ["Illuminant candidates (posterior probability from the evidence of the highlight's band values):",
                  ""] + [f"- {name}: {p:.3f}" for name, p in ill.posterior[:4] if p >= 1e-3] + [""]
    if ill is not None and ill.chi2 is not None:
        verdict = ("reproduces the band values within their noise" if ill.explained else
                   "**does not reproduce the band values within their noise: no candidate explains them**")
        lines += [f"The returned illuminant {verdict} (χ² per band: "
                  + ", ".join(f"{c:.3g}" for c in ill.chi2) + f"; Σ = {float(np.sum(ill.chi2)):.3g}).", ""]
    spread = colour_spread(result)
    if spread:
        lines += ["Predicted spread of the object's body colour over the posterior of S (ΔE00 from the estimate; "
                  "the 68 % intervals of S and E are in params.json and drawn in spectra.png):", "",
                  "| illuminant | median ΔE00 | 90th percentile ΔE00 |", "|---|---|---|"]
        lines += [f"| {label} | {m:.2f} | {p:.2f} |" for label, m, p in spread] + [""]
    return lines


def _short(d):
    s = ", ".join(f"{k}={_fmt(v) if isinstance(v, (int, float)) else v}" for k, v in d.items())
    return s[:200]


def write_outputs(result, out_dir, *, fitted_spp=FITTED_SPP, noise=None):
    """Write every output of ``reflectfit estimate`` into ``out_dir`` (created if needed).

    Parameters
    ----------
    result : EstimateResult
    out_dir : str or Path
    fitted_spp : int
        Samples per pixel of the re-rendered captures (two independent halves: fitted.exr also holds their
        Monte Carlo variance, channels ``variance.<band>``).
    noise : dict, optional
        The capture's sensor noise model (``saturation``, ``full_well_e``, ``read_noise_e``, as
        :func:`reflectfit.sensors.noise.noise_variance`), when known; otherwise residual.png fits one.

    Returns
    -------
    (files, quality): the file names written, and the re-render relative RMSE per capture.
    """
    from ..sensors import write_exr

    out = ensure_out_dir(out_dir)
    stage = Path(tempfile.mkdtemp(prefix=".reflectfit-estimate-", dir=out))
    try:
        files, quality = [], []
        names = result.camera.band_names
        spps = []
        result.fitted_renders = []
        for c, (capture, regions) in enumerate(zip(result.captures, result.regions)):
            # a fit on b × b bins (.binning): the full-resolution render at a sample count per bin like that of a
            # capture of the binned size; the fit quality and the plots on the bins the fit saw (Monte Carlo
            # noise per bin as for such a capture)
            b = result.bin_factors[c]
            spps.append(fitted_spp_for(b, fitted_spp))
            fitted, variance = rerender_with_variance(result, c, spp=spps[-1])
            result.fitted_renders.append((fitted, variance))
            fitted_bins = bin_image(fitted, b)
            variance_bins = bin_image(variance, b) / (b * b)      # the variance of a mean of b² pixels
            fit_capture, fit_regions = result.fit_captures[c], result.fit_regions[c]
            quality.append(fit_quality(fit_capture, fitted_bins, fit_regions.fitted))
            sfx = _suffix(c)
            write_exr(stage / f"fitted{sfx}.exr", np.concatenate([fitted, variance], axis=-1),
                      list(names) + [VARIANCE_PREFIX + n for n in names])
            residual = np.where(regions.object[..., None], capture - fitted, 0.0)
            write_exr(stage / f"residual{sfx}.exr", residual, names)
            # the sensor model is per pixel: on bins the noise level is fitted to the residuals instead
            _plot_residual(stage / f"residual{sfx}.png", fit_capture, fitted_bins, fit_regions, variance_bins,
                           noise if b == 1 else None)
            _plot_regions(stage / f"regions{sfx}.png", fit_regions)
            files += [f"fitted{sfx}.exr", f"residual{sfx}.exr", f"residual{sfx}.png", f"regions{sfx}.png"]
        params = result.params
        diag = dict(params.extra.get("diagnostics", {}))
        diag["rerender_relative_rmse"] = [float(q) for q in quality]
        diag["timings_s"] = {k: float(v) for k, v in result.timings.items()}
        diag["warnings"] = list(result.warnings)
        params.extra = dict(params.extra, diagnostics=diag)
        write_params(stage / "params.json", params)
        _plot_spectra(stage / "spectra.png", result)
        _plot_convergence(stage / "convergence.png", result, render_noise_loss(result))
        files = ["params.json"] + files + ["spectra.png", "convergence.png", "report.md"]
        (stage / "report.md").write_text(_report_md(result, quality, files, spps))
        # params.json last: a folder with params.json holds a finished estimate (``reflectfit batch`` resumes so)
        for f in sorted(files, key=lambda f: f == "params.json"):
            os.replace(stage / f, out / f)
        return files, quality
    finally:
        shutil.rmtree(stage, ignore_errors=True)
