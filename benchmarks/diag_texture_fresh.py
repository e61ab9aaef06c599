"""Where a fresh case's body-colour error comes from: the illuminant, or the texture itself?

    python benchmarks/diag_texture_fresh.py CASE FIT_DIR

For a case of bench_textures.py (its capture estimated by ``reflectfit estimate``, whose params.json is in
FIT_DIR) it prints the per-texel ΔE00 under D65 of the bench (fully seen texels wholly inside one region, one
global scale), per truth region (or, for a blended pattern, per tenth of v), and the same with the estimate's
texture multiplied by Ê(λ)/E(λ) (estimated over true illuminant, each normalised at 560 nm): the body product
S·E is what the capture's body reflection measures, so an error of Ê shows in Ŝ as its inverse; what is left after
that correction is the texture's own error. Also the per-region median body values' error against the truth in
the same units. Diagnosis only (RESULTS_textures.md, "Fresh cases").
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


if __name__ == "__main__":
    main()
