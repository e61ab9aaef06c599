"""Outputs of a textured ``reflectfit estimate`` (SPEC §7): the texture, what was seen, how well it fits, and
renders under other light and from another view.

Defines :func:`write_texture_outputs`, :func:`render_new_view` and the output file names.

DIR/params.json
    SPEC §3 with ``"reflectance": {"texture": "reflectance.exr", "wavelengths": [...]}`` (SPEC §7), ``stderr``,
    ``determined`` and diagnostics.
DIR/reflectance.exr
    S(λ) per texel (channels S380 … S780 every 10 nm) and ``seen``.
DIR/texture.png, DIR/seen.png
    The texture's colours as sRGB under CIE D65 (a reflectance of 1 is white); the ``seen`` fraction (black 0,
    white 1).
DIR/fitted.exr, DIR/delta_e.png
    The capture's view re-rendered from the estimate (bands, :data:`FITTED_SPP` spp); the CIEDE2000 between
    capture and re-render per pixel (both shown as XYZ through the camera's least-squares band → XYZ matrix, white
    = a white diffuser facing the light), colour scale 0–5.
DIR/render_A.png, DIR/render_FL11.png, DIR/new_view.png
    The estimate rendered in the capture's view under CIE A and FL11 (at the luminance of the estimated
    illuminant), and from a view turned by :data:`NEW_VIEW_DEG` about the object's centre (world up axis).
DIR/weights.exr, DIR/materials.png (with ``--materials K``, :mod:`.texture_materials`)
    Each texel's weight of each material (channels ``w0`` … ``w{K−1}``, same texel layout as reflectance.exr, and
    ``seen``); the materials' spectra and colours (sRGB under D65) above their weight maps. params.json gets a
    ``"materials"`` entry beside ``"reflectance"``: ``{"count": K, "wavelengths": [...], "spectra": [[...], ...],
    "weights": "weights.exr", "srgb_d65": ..., "dominant_share": ..., "residual_delta_e00": ...}``.
DIR/illuminant.png
    E(λ) with its 68 % interval (params.json's ``illuminant_interval``) and the wavelengths the camera does not
    see; labelled as given or assumed when it was not estimated.
DIR/report.md

Every file is written into a hidden staging folder inside DIR and moved into place when all are complete.
"""

import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .._files import ensure_out_dir

__all__ = ["write_texture_outputs", "render_new_view", "FITTED_SPP", "NEW_VIEW_DEG", "OTHER_ILLUMINANTS",
           "WEIGHTS_FILENAME"]

#: Samples per pixel of the re-rendered capture and of the colour renders.
FITTED_SPP = 256
#: Rotation of the new view about the object's centre (degrees, world y axis).
NEW_VIEW_DEG = 30.0
#: File name of the materials' weights next to params.json (with ``--materials``).
WEIGHTS_FILENAME = "weights.exr"
#: The two other illuminants of the colour renders.
OTHER_ILLUMINANTS = ("A", "FL11")


def _rotation_about(centre, angle_deg):
    """4×4 matrix rotating by ``angle_deg`` about the world y axis through ``centre``."""
    a = math.radians(angle_deg)
    R = np.eye(4)
    R[0, 0], R[0, 2], R[2, 0], R[2, 2] = math.cos(a), math.sin(a), -math.sin(a), math.cos(a)
    T, Ti = np.eye(4), np.eye(4)
    T[:3, 3], Ti[:3, 3] = centre, -np.asarray(centre)
    return T @ R @ Ti


def render_new_view(loaded, *, angle_deg=NEW_VIEW_DEG, spp=FITTED_SPP, seed=0):
    """Render ``loaded`` (a scene with parameters on it) from its sensor turned by ``angle_deg`` about the
    object's bounding-box centre (world y axis), through its film; returns the band array (H, W, K)."""
    import mitsuba as mi

    from ..forward import render_bands

    sensor = loaded.scene.sensors()[0]
    params = mi.traverse(sensor)
    key = next((k for k in params.keys() if k.endswith("to_world")), None)
    if key is None:
        raise ValueError("the sensor's to_world is not a scene parameter")
    M = np.array(params[key].matrix, dtype=float).reshape(4, 4)
    centre = np.array(loaded.object_shape.bbox().center(), dtype=float).ravel()[:3]
    params[key] = mi.ScalarTransform4f(_rotation_about(centre, angle_deg) @ M) if "Scalar" in type(
        params[key]).__name__ else mi.Transform4f(_rotation_about(centre, angle_deg) @ M)
    params.update()
    return render_bands(loaded, spp=spp, seed=seed)


def _xyz_png(path, params, scene_path, *, illuminant=None, new_view=False, spp=FITTED_SPP):
    from ..colorimetry import white_luminance, write_png, xyz_to_srgb8
    from ..forward import distance_to_object, illuminant_for, load_scene, render_bands
    from ..sensors import xyz_camera

    E = illuminant_for(params, illuminant)
    loaded = load_scene(scene_path, xyz_camera(), params, illuminant=E)
    xyz = render_new_view(loaded, spp=spp) if new_view else render_bands(loaded, spp=spp)
    write_png(path, xyz_to_srgb8(xyz, y_white=white_luminance(E, distance_to_object(loaded))))
    return xyz


def _delta_e_map(capture, fitted, camera, params, loaded, mask):
    from ..colorimetry import band_to_xyz_matrix, white_luminance
    from ..colour_compare import delta_e00_map
    from ..forward import distance_to_object

    M = band_to_xyz_matrix(camera)
    y_white = white_luminance(params.illuminant, distance_to_object(loaded))
    a = np.asarray(capture, float) @ M.T / y_white
    b = np.asarray(fitted, float) @ M.T / y_white
    de = delta_e00_map(a, b)
    return np.where(mask, de, np.nan)


def _plot_delta_e(path, de):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .._files import atomic_path

    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    im = ax.imshow(de, cmap="magma", vmin=0.0, vmax=5.0)
    ax.set_axis_off()
    ax.set_title("ΔE00 capture vs re-render")
    ax.set_facecolor("0.5")
    fig.colorbar(im, ax=ax, label="ΔE00")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def _plot_illuminant(path, params, camera):
    """E(λ) on its scene scale, its 68 % interval shaded, the camera-blind wavelengths marked."""
    from ..spectra import GRID_NM
    from .report import ASSUMED_ILLUMINANT_LABEL, _figure, draw_interval, mark_camera_range

    source = params.extra.get("spectra_source", {}).get("illuminant", "estimated")
    fig = _figure(5.6, 3.6)
    ax = fig.subplots()
    iv = params.extra.get("illuminant_interval")
    if iv and source == "estimated":
        draw_interval(ax, iv)
    label = {"estimated": "estimated", "given": "given (--illuminant)",
             "assumed": ASSUMED_ILLUMINANT_LABEL}.get(source, source)
    ax.plot(GRID_NM, params.illuminant(GRID_NM), "-" if source == "estimated" else ":",
            color="C0" if source == "estimated" else "0.4", label=label)
    mark_camera_range(ax, camera)
    ax.set(xlabel="wavelength (nm)", ylabel="E(λ) (scene units)", title="illuminant (radiant intensity)")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def _plot_materials(path, materials):
    """The materials' spectra (each in its sRGB colour) above their weight maps (0 black … 1 white, row 0 = v = 0
    at the top, as texture.png; unseen texels, filled by the estimate's fill rule, shown in 0.25–0.75 grey)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .._files import atomic_path

    M = materials.count
    cols = max(M, 2)
    fig = plt.figure(figsize=(3.0 * cols, 5.6))
    grid = fig.add_gridspec(2, cols, height_ratios=[1.0, 1.2])
    ax = fig.add_subplot(grid[0, :])
    wl = materials.wavelengths_nm
    for m in range(M):
        colour = materials.srgb[m] / 255.0
        ax.plot(wl, materials.spectra[m], color=colour, lw=2.5, label=f"material {m}")
        ax.plot(wl, materials.spectra[m], color="0.2", lw=0.6)
    ax.set_xlabel("wavelength (nm)")
    ax.set_ylabel("S(λ)")
    ax.set_ylim(0, 1.02)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{M} materials (texture = weights × spectra)")
    for m in range(M):
        a = fig.add_subplot(grid[1, m])
        w = np.where(materials.seen, materials.weights[..., m], 0.25 + 0.5 * materials.weights[..., m])
        a.imshow(w, cmap="gray", vmin=0.0, vmax=1.0, interpolation="nearest")
        a.set_xticks([])
        a.set_yticks([])
        for side in a.spines.values():
            side.set_edgecolor(materials.srgb[m] / 255.0)
            side.set_linewidth(6)
        a.set_title(f"w{m}: dominates {100 * materials.dominant_share[m]:.1f} % of seen texels", fontsize=8)
        if m == 0:
            a.set_xlabel("unseen texels (filled) greyed", fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def _materials_md(materials):
    lines = ["## Materials", "",
             f"The texture is regularised towards {materials.count} materials (--materials): each texel's "
             "reflectance is a mixture of them with weights >= 0 summing to 1 (weights.exr, materials.png; "
             "spectra in params.json under \"materials\").", "",
             "| material | sRGB under D65 | share of seen texels it dominates | from |", "|---|---|---|---|"]
    fac = materials.factorisation
    for m in range(materials.count):
        r, g, b = (int(c) for c in materials.srgb[m])
        src = "its nearly pure texels" if fac.pure is None or fac.pure[m] else "mixtures only (least squares)"
        lines.append(f"| {m} | #{r:02x}{g:02x}{b:02x} ({r}, {g}, {b}) | {100 * materials.dominant_share[m]:.1f} % "
                     f"| {src} |")
    res = materials.residual_delta_e00
    lines += ["", f"Departure from the free (per-texel) texture, ΔE00 under D65 over the seen texels: median "
              f"{res['median']:.2f}, 95th percentile {res['p95']:.2f}. Factorisation: {fac.iterations} "
              f"iteration(s), {'converged' if fac.converged else 'not converged'}.", ""]
    return lines


def _report_md(result, quality, de_stats, files):
    p = result.params
    d = result.diagnostics
    lines = ["# reflectfit estimate — textured object", "",
             "| parameter | value | stderr | determined |", "|---|---|---|---|"]
    for k in ("alpha", "beta", "gamma", "n"):
        se = p.stderr.get(k)
        lines.append(f"| {k} | {getattr(p, k):.6g} | {'—' if se is None or not math.isfinite(se) else f'{se:.3g}'} "
                     f"| {p.determined.get(k)} |")
    g_log = d.get("gamma_iterations") or []
    if len(g_log) > 1 and g_log[-1] != g_log[0]:
        lines += ["", f"γ: {g_log[0]:.5g} rad from the highlight fit, refitted to the body the texels predict under "
                  f"the highlight: {g_log[-1]:.5g} rad ({100 * (g_log[-1] / g_log[0] - 1):+.2f} %)."]
    terms = d.get("gamma_stderr_terms")
    if terms:
        words = {"curvature": "the fit's noise", "texel_refit": "the refit's movement",
                 "fit_choice": "the block grids' distance", "perpendicular": "the perpendicular fit's excess"}
        lines += ["", "γ's standard error above combines, in quadrature (relative): "
                  + ", ".join(f"{words[k]} {100 * v:.2f} %" for k, v in terms.items()
                              if k in words and v is not None and v == v)
                  + " (the disagreement of the estimator's own γ fits; docs/textures.md)."]
    W, H = d["texture_size"]
    evidence = d.get("texture_evidence", p.extra.get("diagnostics", {}).get("texture_evidence"))
    if evidence is not None:
        from .texture_decision import TextureEvidence

        decision = f"Uniform or textured: textured by the evidence: {TextureEvidence.from_json(evidence).describe()}."
    else:
        decision = "Uniform or textured: a texture was asked for (--textured, or estimate_texture); the evidence was not tested."
    lines += ["", f"Reflectance texture: {W}×{H} texels (reflectance.exr), {d['texels_seen']} seen; "
              f"{d['colour_clusters']} body-colour clusters."]
    if d.get("unseen_fill") is not None:
        from .texture_fill import describe_fill

        lines += [f"Unseen texels (seen = 0) take {describe_fill(d['unseen_fill'])}."]
    blend = d.get("blend_interface") or {}
    body_note = []
    if blend.get("used"):
        # step 6c decided y: the body under the highlight is a model's continuation of the body round it
        body_note = [f"The highlight lies on a blend of body colours ({blend.get('colours')} colours fit round it): "
                     "its colour, hence E(λ) and every texel's colour, rests on a model of the body under it (a "
                     "harmonic blend, docs/textures.md). A body that varies on the highlight's own scale (a mottled "
                     "glaze, stone) is where that model is wrong; a second capture with the light moved measures "
                     "the body under the highlight instead, or give the lamp with --illuminant."]
    from .report import ILLUMINANT_SOURCE_WORDS

    source = d.get("illuminant_source", "estimated")
    lines += [decision,
              f"Illuminant E(λ): {ILLUMINANT_SOURCE_WORDS.get(source, source)}"
              + ("; its 68 % interval is params.json's illuminant_interval" + _alternatives_words(d) + "."
                 if source == "estimated" else ".")
              + " Reflectance: the texture, estimated (no per-texel interval).",
              f"Illuminant family: {d.get('illuminant_family')}. Highlight pixels: {d['highlight_pixels']}, "
              f"θQ span {d['theta_q_span_deg']:.1f}°."] + body_note + ["",
              "Re-render relative RMSE (fitted pixels): " + ", ".join(f"{q:.4f}" for q in quality) + ".",
              f"ΔE00 capture vs re-render (fitted pixels): median {de_stats['median']:.2f}, 95th percentile "
              f"{de_stats['p95']:.2f}.", "", "Timings (s): " + ", ".join(f"{k} {v:.1f}" for k, v in
                                                                         result.timings.items()), ""]
    if getattr(result, "materials", None) is not None:
        lines += _materials_md(result.materials)
    e = d.get("edge_reconstruction")
    if e is not None:
        lines += ["## Sharp boundaries", "",
                  f"{e['accepted_texels']} of {e['boundary_texels']} boundary texels of the classical texture hold a "
                  f"reconstructed sharp edge (fitted: {e['fitted_texels']}; "
                  + (f"{e['strip_texels']} of them a thin strip of a third colour; " if e.get("strip_texels") else "")
                  + (f"{e['junction_accepted']} a junction of three or more colours, of {e['junction_fitted']} "
                     "fitted; " if e.get("junction_fitted") else "")
                  + "median ramp width "
                  + ("—" if e["width_median_texels"] is None else f"{e['width_median_texels']:.2f}")
                  + " classical texels); "
                  + (f"texture {e['factor']}× finer along u and v where any edge is accepted"
                     if e.get("written_factor", e["factor"]) == e["factor"] else
                     f"fitted on a {e['factor']}× finer raster and written on the classical texels (the size asked "
                     "for, or the size limit) as "
                     + ("the area averages of its texels" if e.get("written_as") == "area" else
                        "the least-squares approximation of its bilinear field"))
                  + " (docs/textures.md).", ""]
    offsets = (result.params.extra or {}).get("diagnostics", {}).get("offsets")
    if offsets:
        from types import SimpleNamespace

        from .report import _offset_lines

        names = result.diagnostics.get("captures") or [f"capture {i + 1}" for i in range(len(offsets))]
        lines += _offset_lines(SimpleNamespace(capture_names=names), {"offsets": offsets})
    if result.warnings:
        lines += ["Warnings:", ""] + [f"- {w}" for w in result.warnings] + [""]
    lines += ["Files: " + ", ".join(files), ""]
    return "\n".join(lines)


def _alternatives_words(d):
    """report.md's words on the estimator's other highlight colours that widened E's interval (step 7)."""
    angles = d.get("illuminant_interval_alternatives_deg") or []
    if not angles:
        return ""
    return (", widened to hold E from the estimator's other estimates of the highlight colour ("
            + ", ".join(f"{a:.1f}°" for a in angles) + " from this E: a body varying under the highlight shows as "
            "their disagreement)")


def write_texture_outputs(result, captures, scenes, camera, out_dir):
    """Write every output of a textured estimate into ``out_dir`` (created if needed; see the module docstring).

    Parameters
    ----------
    result : TextureEstimate
    captures : list of arrays of shape (H, W, K)
    scenes : list of LoadedScene
        As estimated (their ``path`` is the scene file).
    camera : reflectfit.sensors.Camera
    out_dir : str or Path

    Returns
    -------
    (files, quality): the file names written, and the re-render relative RMSE per capture.
    """
    from ..colorimetry import write_png
    from ..forward import reload_with_params, render_bands
    from ..params import write_params
    from ..sensors import write_exr
    from ..textures import DEFAULT_FILENAME, texture_srgb
    from .report import fit_quality

    out = ensure_out_dir(out_dir)
    stage = Path(tempfile.mkdtemp(prefix=".reflectfit-estimate-", dir=out))
    try:
        params = result.params
        texture = params.reflectance
        texture.write(stage / DEFAULT_FILENAME)
        files = [DEFAULT_FILENAME]
        write_png(stage / "texture.png", texture_srgb(texture, "D65"))
        grey = (np.clip(texture.seen, 0, 1) * 255 + 0.5).astype(np.uint8)
        write_png(stage / "seen.png", np.repeat(grey[..., None], 3, axis=-1))
        files += ["texture.png", "seen.png"]
        materials = getattr(result, "materials", None)
        if materials is not None:
            w = np.concatenate([materials.weights, texture.seen[..., None]], axis=-1)
            write_exr(stage / WEIGHTS_FILENAME, w, materials.weight_channels())
            _plot_materials(stage / "materials.png", materials)
            files += [WEIGHTS_FILENAME, "materials.png"]
        quality, de_all = [], []
        for c, (capture, loaded, rows) in enumerate(zip(captures, scenes, result.rows)):
            sfx = "" if c == 0 else f"_{c + 1}"
            fitted = render_bands(reload_with_params(loaded, params), spp=FITTED_SPP, seed=12345).astype(float)
            g_pixels = np.zeros((loaded.height, loaded.width), bool)
            geometry = result.geometry[c]
            g_pixels[geometry.pixels[rows, 0], geometry.pixels[rows, 1]] = True
            quality.append(fit_quality(capture, fitted, g_pixels))
            write_exr(stage / f"fitted{sfx}.exr", fitted, camera.band_names)
            de = _delta_e_map(capture, fitted, camera, params, loaded, g_pixels)
            de_all.append(de[g_pixels])
            _plot_delta_e(stage / f"delta_e{sfx}.png", de)
            files += [f"fitted{sfx}.exr", f"delta_e{sfx}.png"]
        scene_path = scenes[0].path
        for name in OTHER_ILLUMINANTS:
            _xyz_png(stage / f"render_{name}.png", params, scene_path, illuminant=name)
            files.append(f"render_{name}.png")
        _xyz_png(stage / "new_view.png", params, scene_path, new_view=True)
        files.append("new_view.png")
        _plot_illuminant(stage / "illuminant.png", params, camera)
        files.append("illuminant.png")
        de_cat = np.concatenate(de_all)
        de_stats = {"median": float(np.median(de_cat)), "p95": float(np.percentile(de_cat, 95))}
        diag = dict(params.extra.get("diagnostics", {}))
        diag["rerender_relative_rmse"] = [float(q) for q in quality]
        diag["rerender_delta_e00"] = de_stats
        diag["timings_s"] = {k: float(v) for k, v in result.timings.items()}
        diag["warnings"] = list(result.warnings)
        params.extra = dict(params.extra, diagnostics=diag)
        if materials is not None:
            params.extra["materials"] = materials.to_json(WEIGHTS_FILENAME)
        write_params(stage / "params.json", params)
        files = ["params.json"] + files + ["report.md"]
        (stage / "report.md").write_text(_report_md(result, quality, de_stats, files))
        for f in files:
            os.replace(stage / f, out / f)
        texture.path = out / DEFAULT_FILENAME
        return files, quality
    finally:
        shutil.rmtree(stage, ignore_errors=True)
