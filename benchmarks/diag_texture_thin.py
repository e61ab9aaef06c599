"""Where a thin feature loses its colour: the error of one region's texels after each step of the texture pipeline.

    python benchmarks/diag_texture_thin.py [CASE] [--no-refine]

For a case of bench_textures.py (default ``lines-thin``: purplish-blue lines ≈ 3 pixels wide on a white sphere) the
capture is simulated as the bench does (seed 0, 256 spp, full well 8000 e⁻, read noise 3 e⁻) and estimated by
``estimate_texture`` with the texture refinement and the sharp edges (the command's textured path), recording the
intermediate values of the last texel pass. For each region of the truth (pixels and texels lying wholly inside it)
it prints, after each step:

* ``contrast`` — how much of the true colour difference between that region and the first (background) region
  the estimate keeps, in log band space: ⟨log x̂ − log x_bg, log x_region − log x_bg⟩ / |log x_region − log x_bg|²
  with x the true body band values ∫E S c_k dλ (true E and S) and one global scale of x̂ fitted on the background
  (median over its texels of the mean log ratio); 1 = the region's colour, 0 = the background's. Median over the
  region's texels (pixels).
* ``ΔE00`` — median / 95th percentile of the CIEDE2000 under D65 against the true S, one global scale (as the
  bench). The band-value steps (pixels, pooled and denoised texels) are turned into S by the pipeline's own
  Wiener step (``_texel_spectra``) under the **true** E, and the texture steps are scored with Ŝ·Ê/E, so every row
  is free of the illuminant's error (diag_texture_fresh.py's second column).

Steps: 1 pixels — each fitted pixel's body values x_p = (m − B y)/A (final y); 2 pooled texels — the inverse-
variance weighted mean of the pixels over each texel (step 5, the input of the last denoising); 3 denoised texels
(step 6's output, ``texel_x``); 4 classical texture (step 7, its S); 5 refined texture (``--refine-texture``; skipped
with ``--no-refine``); 6 sharp edges (the written texture). Also the colour clusters (step 3) that the region's
texels fall into. Diagnosis only (RESULTS_textures.md, "Thin features").
"""

import argparse
import copy
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))


def _scores(x_hat, x_true, S_true, labels, E_true, camera, wl):
    """Contrast per region and ΔE00 (via the Wiener step under the true E) of band values x_hat (N, K)."""
    from reflectfit.pipeline.texture import _texel_spectra
    from reflectfit.spectra import GRID_NM
    from reflectfit.textures import reflectance_delta_e00

    lh, lt = np.log(np.maximum(x_hat, 1e-300)), np.log(x_true)
    k = np.median(np.mean(lh[labels == 0] - lt[labels == 0], axis=1))
    lh = lh - k
    bg = np.median(lt[labels == 0], axis=0)
    S, _ = _texel_spectra(np.maximum(x_hat, 1e-300), E_true, camera, 0.02)
    S = np.stack([np.interp(wl, GRID_NM, s) for s in S])
    vis = (wl >= 400) & (wl <= 700)
    kk = float(np.sum(S[:, vis] * S_true[:, vis]) / np.sum(S[:, vis] ** 2))
    de = reflectance_delta_e00(kk * S, S_true, wl, "D65")
    out = {}
    for r in np.unique(labels):
        s = labels == r
        dr = np.median(lt[s], axis=0) - bg
        c = (lh[s] - bg) @ dr / max(float(dr @ dr), 1e-300) if r > 0 else np.full(s.sum(), np.nan)
        out[r] = (int(s.sum()), float(np.median(c)), float(np.median(de[s])), float(np.percentile(de[s], 95)))
    return out


def _texture_scores(tex, fn, pattern, softness, ratio, wl):
    from reflectfit import painted
    from reflectfit.textures import ReflectanceTexture

    purity, label = painted.region_purity(pattern, (tex.width, tex.height), softness=softness)
    mask = (tex.seen >= 0.99) & (purity >= 0.999)
    tc = ReflectanceTexture(tex.wavelengths_nm, tex.values * ratio, tex.seen)
    de, _ = painted.texel_delta_e00(tc, fn, mask)
    lab = label[mask]
    return {int(r): (int((lab == r).sum()), float("nan"), float(np.median(de[lab == r])),
                     float(np.percentile(de[lab == r], 95))) for r in np.unique(lab)}


def _line_distance(v, H):
    """Signed distance (classical texels of a texture H high) of v from the nearest line's centre ("lines")."""
    from reflectfit import painted

    hv, P = painted.HIGHLIGHT_UV[1], painted.LINE_PERIOD_V
    return (np.mod(v - hv + P / 2, P) - P / 2) * H


def _profile(values, dist, bins):
    """Median of ``values`` per half-texel bin of ``dist``."""
    b = np.round(dist * 2) / 2
    return [float(np.median(values[b == x])) if np.any(b == x) else float("nan") for x in bins]


def _spectral_contrast(tex, ratio, spectra, wl, H):
    """Per seen texel of ``tex`` (seen ≥ 0.99): its distance from the line centre (classical texels of height H)
    and the share of the line's colour it holds in S (400–700 nm, Ŝ·Ê/E, one least-squares scale over the
    texels more than 3 classical texels from a line, the background)."""
    Ht, Wt = tex.seen.shape
    ys, xs = np.nonzero(np.asarray(tex.seen) >= 0.99)
    vis = (wl >= 400) & (wl <= 700)
    est = (tex.at(wl) * ratio)[ys, xs][:, vis]
    dist = _line_distance((ys + 0.5) / Ht, H)
    bgs, lns = spectra[0, vis], spectra[1, vis]
    far = np.abs(dist) > 3
    k = float(np.sum(est[far] * bgs[None]) / np.sum(est[far] ** 2))
    d = lns - bgs
    return dist, (k * est - bgs) @ d / float(d @ d)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case", nargs="?", default="lines-thin")
    ap.add_argument("--no-refine", action="store_true", help="skip the texture refinement (step 5)")
    ap.add_argument("--truth", choices=("pattern", "raster"), default="pattern",
                    help="score against the sharp pattern (the bench's default) or against the truth texture as it "
                         "was rendered (its 512×256 raster's bilinear field, painted.raster_truth_function)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="set a constant of reflectfit.pipeline.texture for this run (an experiment)")
    args = ap.parse_args(argv)
    import bench_textures as bt
    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.pipeline import texture as tx
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import GRID_NM
    from reflectfit.spectral.common import band_matrix

    known = {c[0]: c for c in bt.CASES}
    if args.case not in known:
        ap.error(f"unknown case {args.case!r} (one of {', '.join(known)})")
    case = known[args.case]
    name, pattern, colours, softness = case[:4]
    cam = default_camera()
    scene = REPO / "scenes" / (case[5] if len(case) > 5 else "painted_sphere.xml")
    calls = []
    real = tx._denoise

    def recording(z, nz, labels, seen_mask, **kw):
        out = real(z, nz, labels, seen_mask, **kw)
        calls.append(dict(z=z.copy(), out=out.copy(), labels=labels.copy(), seen=seen_mask.copy()))
        return out

    tx._denoise = recording
    from reflectfit.pipeline import texture_edges as te

    for item in args.set:
        key, sep, value = item.partition("=")
        mod = tx if hasattr(tx, key) else te
        if not sep or not hasattr(mod, key):
            ap.error(f"--set {item!r}: expected NAME=VALUE with NAME a constant of {tx.__name__} or {te.__name__}")
        old = getattr(mod, key)
        try:
            setattr(mod, key, (value not in ("0", "False", "false")) if isinstance(old, bool) else type(old)(value))
        except (TypeError, ValueError):
            ap.error(f"--set {item!r}: {value!r} is not a {type(old).__name__}")
        print(f"{mod.__name__}.{key} = {getattr(mod, key)!r}")
    with tempfile.TemporaryDirectory() as d:
        tex, _ = painted.painted_texture(pattern, colours, size=(512, 256), softness=softness)
        truth = painted.textured_params(Path(d) / "truth.exr", tex)
        cap, _, info = simulate(scene, cam, truth, spp=256, seed=0, full_well=8000, read_noise=3)
        est = estimate_texture([cap], [scene], cam, saturation=info["saturation"], sharp_edges=False)
    tx._denoise = real
    wl = np.arange(380.0, 780.0 + 1e-9, 10.0)
    fn = (painted.truth_function(pattern, colours, softness=softness) if args.truth == "pattern"
          else painted.raster_truth_function(tex))
    E_true = truth.illuminant
    Gt = band_matrix(cam) * E_true(GRID_NM)[None, :]
    p = est.params
    Ee = p.illuminant(wl)
    Et = E_true(wl)
    ratio = (Ee / np.interp(560, wl, Ee)) / (Et / np.interp(560, wl, Et))
    print(f"{name}: γ {p.gamma:.4f} (truth {truth.gamma:.4f}), highlight fit {est.diagnostics['highlight_fit']}, "
          f"{est.diagnostics['colour_clusters']} colour clusters, texture {p.reflectance.width}×{p.reflectance.height}")
    rows = []

    # 1 pixels: pure = every 3×3 sub-sample in one region; truth = the footprint's mean band values
    g, rr = est.geometry[0], est.rows[0]
    uv = g.uv[rr]                                                       # (N, 9, 2)
    w = painted._region_weights(pattern, uv[..., 0], uv[..., 1], softness)   # (N, 9, R)
    lab_p = np.argmax(w.mean(axis=1), axis=-1)
    pure_p = np.take_along_axis(w, lab_p[:, None, None], axis=-1)[..., 0].min(axis=1) >= 0.999
    good = np.all(np.isfinite(est.pixel_x[0]), axis=1) & np.all(est.pixel_x[0] > 0, axis=1) & pure_p
    S_pix = fn(uv[good, 4, 0], uv[good, 4, 1], GRID_NM)
    S_pix_wl = np.stack([np.interp(wl, GRID_NM, s) for s in S_pix])
    rows.append(("1 pixels x_p", _scores(est.pixel_x[0][good], S_pix @ Gt.T, S_pix_wl, lab_p[good], E_true, cam,
                                         wl)))

    # 2, 3: texels of the last pass
    last = calls[-1]
    Ht, Wt = last["seen"].shape
    flat = np.flatnonzero(last["seen"].ravel())
    ty, txx = np.divmod(flat, Wt)
    purity, label = painted.region_purity(pattern, (Wt, Ht), softness=softness)
    pure_t = (purity[ty, txx] >= 0.999) & (np.asarray(p.reflectance.seen)[ty, txx] >= 0.99)
    S_t = fn((txx[pure_t] + 0.5) / Wt, (ty[pure_t] + 0.5) / Ht, GRID_NM)
    S_t_wl = np.stack([np.interp(wl, GRID_NM, s) for s in S_t])
    lab_t = label[ty[pure_t], txx[pure_t]]
    for title, key in (("2 pooled texels", "z"), ("3 denoised texels", "out")):
        rows.append((title, _scores(np.exp(last[key][pure_t]), S_t @ Gt.T, S_t_wl, lab_t, E_true, cam, wl)))
    cl = last["labels"][pure_t]
    for r in np.unique(lab_t):
        s = lab_t == r
        cnt = np.bincount(cl[s])
        top = np.argsort(cnt)[::-1][:3]
        others = [(int(c), int(np.sum(last["labels"] == c)), int(cnt[c])) for c in top if cnt[c] > 0]
        print(f"  region {colours[r]!r}: {s.sum()} pure texels; their clusters (cluster, texels in it, of this "
              f"region's): {others}")

    # 4–6: textures
    rows.append(("4 classical texture", _texture_scores(p.reflectance, fn, pattern, softness, ratio, wl)))
    profiles = [("4 classical texture", p.reflectance)]
    e = est
    if not args.no_refine:
        from reflectfit.pipeline.texture import apply_texture_refinement

        e = copy.copy(est)
        e.params = copy.copy(est.params)
        e.diagnostics, e.timings, e.warnings = dict(est.diagnostics), dict(est.timings), list(est.warnings)
        e = apply_texture_refinement(e, [cap], cam)
        acc = e.refinement.accepted if getattr(e, "refinement", None) is not None else None
        rows.append((f"5 refined texture (accepted: {acc})",
                     _texture_scores(e.params.reflectance, fn, pattern, softness, ratio, wl)))
        profiles.append(("5 refined texture", e.params.reflectance))
    from reflectfit.pipeline.texture_edges import apply_edge_reconstruction

    e = apply_edge_reconstruction(e, [cap], cam)
    rows.append((f"6 sharp edges ({e.edges.accepted_texels} texels accepted)",
                 _texture_scores(e.params.reflectance, fn, pattern, softness, ratio, wl)))
    profiles.append(("6 sharp edges", e.params.reflectance))
    print(f"edges: {e.edges.boundary_texels} boundary texels, {e.edges.fitted_texels} fitted (two colours found), "
          f"{e.edges.accepted_texels} accepted ({getattr(e.edges, 'strip_texels', 0)} strips)")
    if pattern == "lines":
        bins = np.arange(-3.0, 3.01, 0.5)
        print("\nShare of the line's colour across a line, by distance from its centre (classical texels; the "
              "line is ±%.2f); median over seen texels (bands: log contrast; textures: S contrast)"
              % (painted.LINE_WIDTH_V / 2 * Ht))
        print("| step | " + " | ".join(f"{b:+.1f}" for b in bins) + " |")
        print("|---|" + "---|" * len(bins))
        dist_all = _line_distance((ty + 0.5) / Ht, Ht)
        truth_w = painted._region_weights(pattern, (txx + 0.5) / Wt, (ty + 0.5) / Ht, softness)[:, 1]
        if args.truth == "raster":
            w_grid = painted._region_weights(pattern, *np.meshgrid((np.arange(512) + 0.5) / 512,
                                                                   (np.arange(256) + 0.5) / 256), softness)[..., 1]
            from reflectfit.textures import ReflectanceTexture

            wtex = ReflectanceTexture(np.array([500.0, 600.0]), np.repeat(w_grid[..., None], 2, -1))
            truth_w = painted.raster_truth_function(wtex)((txx + 0.5) / Wt, (ty + 0.5) / Ht,
                                                          np.array([500.0, 600.0]))[:, 0]
        print("| truth (texel centre) | " + " | ".join(f"{v:.2f}" for v in _profile(truth_w, dist_all, bins)) + " |")
        spectra_grid = painted.colourchecker_spectra(colours, GRID_NM)
        lt_bg, lt_ln = np.log(Gt @ spectra_grid[0]), np.log(Gt @ spectra_grid[1])
        dl = lt_ln - lt_bg
        for title, key in (("2 pooled texels", "z"), ("3 denoised texels", "out")):
            z = last[key]
            kz = np.median(z[np.abs(dist_all) > 3] - lt_bg, axis=0).mean()
            c = (z - kz - lt_bg) @ dl / float(dl @ dl)
            print(f"| {title} | " + " | ".join(f"{v:.2f}" for v in _profile(c, dist_all, bins)) + " |")
        for title, tex in profiles:
            dist, c = _spectral_contrast(tex, ratio, painted.colourchecker_spectra(colours, wl), wl, Ht)
            print(f"| {title} | " + " | ".join(f"{v:.2f}" for v in _profile(c, dist, bins)) + " |")
    regions = sorted({r for _, sc in rows for r in sc})
    print("| step | " + " | ".join(f"{colours[r]}: n, contrast, ΔE00 median / p95" for r in regions) + " |")
    print("|---|" + "---|" * len(regions))
    for title, sc in rows:
        cells = []
        for r in regions:
            if r not in sc:
                cells.append("—")
                continue
            n_, c_, m_, p_ = sc[r]
            cells.append(f"{n_}, {'—' if np.isnan(c_) else f'{c_:.2f}'}, {m_:.2f} / {p_:.2f}")
        print(f"| {title} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
