"""Where a fresh case's body-colour error comes from: the illuminant, or the texture itself?

    python benchmarks/diag_texture_fresh.py CASE FIT_DIR

For a case of bench_textures.py (its capture estimated by ``reflectfit estimate``, whose params.json is in
FIT_DIR) it prints the per-texel ΔE00 under D65 of the bench (fully seen texels wholly inside one region, one
global scale), per truth region (or, for a blended pattern, per tenth of v), and the same with the estimate's
texture multiplied by Ê(λ)/E(λ) (estimated over true illuminant, each normalised at 560 nm): the body product
S·E is what the capture's body reflection measures, so an error of Ê shows in Ŝ as its inverse; what is left after
that correction is the texture's own error. Also the per-region median body values' error against the truth in
the same units. Diagnosis only (RESULTS_textures.md, "Fresh cases").

    python benchmarks/diag_texture_fresh.py CASE FIT_DIR --where [R ...]

``--where`` splits the same per-texel ΔE00 by what lies around each texel in the truth: the number of distinct true
regions within R classical texels (Chebyshev; default R = 3, the edge fit's neighbourhood, and 6): 1 = interior,
2 = along a two-colour boundary, ≥ 3 = near a junction. Per class: texels, median / p95, and the share of the
texels above the overall 95th percentile that lie in it (where the p95 comes from). The classical texel size is
the texture's divided by the edge reconstruction's written factor (params.json diagnostics). Diagnosis only
(RESULTS_textures.md, "Junctions of three colours").
"""

import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    name, fit = argv[0], Path(argv[1])
    if "--where" in argv[2:]:
        radii = [int(a) for a in argv[argv.index("--where") + 1:]] or [3, 6]
        return where(name, fit, radii)
    import bench_textures as bt
    from reflectfit import painted
    from reflectfit.params import read_params
    from reflectfit.textures import ReflectanceTexture

    case = next(c for c in bt.CASES if c[0] == name)
    _, pattern, colours, softness = case[:4]
    p = read_params(fit / "params.json")
    truth = read_params(fit.parent / "truth.json")
    t = p.reflectance
    purity, label = painted.region_purity(pattern, (t.width, t.height), softness=softness)
    H, W = t.seen.shape
    if pattern in painted.BLENDED_PATTERNS:
        purity = np.ones_like(purity)
        label = np.minimum(((np.arange(H) + 0.5) / H * 10).astype(int), 9)[:, None].repeat(W, 1)
    mask = (t.seen >= 0.99) & (purity >= 0.999)
    fn = painted.truth_function(pattern, colours, softness=softness)
    de, k = painted.texel_delta_e00(t, fn, mask)
    wl = t.wavelengths_nm
    Ee, Et = p.illuminant(wl), truth.illuminant(wl)
    ratio = (Ee / np.interp(560, wl, Ee)) / (Et / np.interp(560, wl, Et))
    tc = ReflectanceTexture(wl, t.values * ratio, t.seen)
    dec, _ = painted.texel_delta_e00(tc, fn, mask)
    lab = label[mask]
    print(f"{name}: γ {p.gamma:.4f} (truth {truth.gamma:.4f}), texels {mask.sum()}, scale {k:.3f}")
    print(f"  Ê/E over 400–700 nm: min {ratio[(wl >= 400) & (wl <= 700)].min():.3f} "
          f"max {ratio[(wl >= 400) & (wl <= 700)].max():.3f}")
    print("| region | texels | ΔE00 median / p95 | with Ŝ·Ê/E: median / p95 |")
    print("|---|---|---|---|")
    names = ([f"v {i / 10:.1f}–{(i + 1) / 10:.1f}" for i in range(10)] if pattern in painted.BLENDED_PATTERNS
             else colours)
    for r in np.unique(lab):
        s = lab == r
        print(f"| {names[r]} | {s.sum()} | {np.median(de[s]):.2f} / {np.percentile(de[s], 95):.2f} | "
              f"{np.median(dec[s]):.2f} / {np.percentile(dec[s], 95):.2f} |")
    print(f"| all | {mask.sum()} | {np.median(de):.2f} / {np.percentile(de, 95):.2f} | "
          f"{np.median(dec):.2f} / {np.percentile(dec, 95):.2f} |")


def where(name, fit, radii):
    """The per-texel ΔE00 split by the number of true regions within R classical texels (module docstring)."""
    import bench_textures as bt
    from scipy.ndimage import maximum_filter

    from reflectfit import painted
    from reflectfit.params import read_params

    case = next(c for c in bt.CASES if c[0] == name)
    _, pattern, colours, softness = case[:4]
    p = read_params(fit / "params.json")
    t = p.reflectance
    edges = (p.extra.get("diagnostics") or {}).get("edge_reconstruction") or {}
    f = int(edges.get("written_factor") or 1) if edges.get("accepted_texels") else 1
    purity, label = painted.region_purity(pattern, (t.width, t.height), softness=softness)
    mask = (t.seen >= 0.99) & (purity >= 0.999)
    de, _ = painted.texel_delta_e00(t, painted.truth_function(pattern, colours, softness=softness), mask)
    p95 = float(np.percentile(de, 95))
    print(f"{name}: texture {t.width}×{t.height} (factor {f}), texels {mask.sum()}, ΔE00 median "
          f"{np.median(de):.2f}, p95 {p95:.2f}; {np.sum(de > p95)} texels above the p95")
    print("| R (classical texels) | true regions within R | texels | ΔE00 median / p95 | share of the texels above the "
          "overall p95 |")
    print("|---|---|---|---|---|")
    for R in radii:
        size = 2 * R * f + 1
        count = sum(maximum_filter((label == r).astype(np.uint8), size=size, mode="wrap")
                    for r in range(len(colours)))[mask]
        for k, text in ((1, "1 (interior)"), (2, "2 (two-colour boundary)"), (3, "≥ 3 (junction)")):
            s = count == k if k < 3 else count >= 3
            if not s.any():
                continue
            print(f"| {R} | {text} | {s.sum()} | {np.median(de[s]):.2f} / {np.percentile(de[s], 95):.2f} | "
                  f"{np.sum(de[s] > p95) / max(np.sum(de > p95), 1) * 100:.0f} % |")


if __name__ == "__main__":
    main()
