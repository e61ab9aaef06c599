"""Per-band variance of a bench capture about its noise-free expectation, against the textured pipeline's noise
model (issue 9; benchmarks/RESULTS_textures.md, "Per-band noise of the bench captures").

For bench_textures.py's cases (painted sphere 256×192, 256 spp seed 0, full well 8000 e⁻, read 3 e⁻, saturation
1.25 × the brightest noise-free value, sensor seed 7919 — the bench's capture exactly) this renders the truth
noise-free at 256 spp with seed 0 (the capture before the sensor) and seed 1, and the truth with β = 0 (body only,
seed 0), and splits the capture's variance per band over the object's pixels into

* sensor noise: capture − render(seed 0), against the sensor model's own variance v / g + (σ_read / g)²;
* Monte Carlo noise of the render: (render(seed 0) − render(seed 1))² / 2;

and compares their sum with the variance a·m + b that estimate_texture's noise model (one a, b for all bands,
fitted to its segment residuals) assigns, per band, over all object pixels and over the highlight window (pixels
whose interface is ≥ 2 % of the noise-free signal, as diag_texture_ni.py defines it). The Monte Carlo variance is
also split into a part proportional to m (pixel-area sampling of the shading) and one proportional to m²
(relative noise, e.g. the wavelength sampling) by a per-band least-squares fit of var = c1 m + c2 m².

    python benchmarks/diag_texture_noiseband.py [--cases gradient-v,four-smooth,two-sharp] [--no-estimate]
    python benchmarks/diag_texture_noiseband.py --bench [--per-band] [--cases ...]

With ``--bench`` it prints bench_textures.py's metrics of each case from its capture at 256 spp and at 4096 spp
(``--per-band``: the 256-spp capture with ``texture.PER_BAND_NOISE`` off and on), alternating.
"""

import argparse
import copy
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

#: Samples per pixel of the near-noise-free render (Monte Carlo variance 16× below the bench capture's).
HIGH_SPP = 4096

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))


def _fmt(v, f="{:.3g}"):
    return " | ".join(f.format(x) for x in v)


def wavelength_sampling_sd(camera, spp=256, pdf="srf"):
    """Relative standard deviation (per band, fraction) of a band value of a constant spectrum estimated from
    ``spp`` rays of four wavelengths each, drawn at u0 + i/4 (i = 0…3, u0 uniform on [0, 1/4)) in the CDF of
    ``pdf``: "srf" the sum of the camera's band sensitivities, "visible" sech²(0.0072 (λ − 538 nm)) over 360–830 nm.
    A model of the spectral Monte Carlo noise of the render, to compare with the measured relative part."""
    wl = np.linspace(360.0, 830.0, 4701)
    S = np.array([np.interp(wl, camera.wavelengths_nm, s, left=0.0, right=0.0)
                  for s in np.asarray(camera.sensitivities)])
    p = S.sum(0) if pdf == "srf" else 1.0 / np.cosh(0.0072 * (wl - 538.0)) ** 2
    p = p / np.trapezoid(p, wl)
    cdf = np.concatenate([[0.0], np.cumsum((p[1:] + p[:-1]) / 2 * np.diff(wl))])
    cdf /= cdf[-1]
    u0 = (np.arange(20000) + 0.5) / 20000 / 4
    est = 0.0
    for i in range(4):
        lam = np.interp(u0 + i / 4, cdf, wl)
        est = est + np.array([np.interp(lam, wl, s) for s in S]) / np.interp(lam, wl, p) / 4
    return est.std(1) / np.trapezoid(S, wl, axis=1) / math.sqrt(spp)


def run(name, tmp, estimate=True):
    from bench_textures import CASES
    from reflectfit import painted
    from reflectfit.forward import load_scene, render_bands
    from reflectfit.sensors import apply_sensor_noise, default_camera
    from reflectfit.sensors.noise import noise_variance

    case = {c[0]: c for c in CASES}[name]
    _, pattern, colours, softness = case[:4]
    scene_name = case[5] if len(case) > 5 and str(case[5]).endswith(".xml") else "painted_sphere.xml"
    cam = default_camera()
    scene = REPO / "scenes" / scene_name
    tex, _ = painted.painted_texture(pattern, colours, size=(512, 256), softness=softness)
    truth = painted.textured_params(tmp / f"{name}_truth.exr", tex)
    v0 = render_bands(load_scene(scene, cam, truth), spp=256, seed=0).astype(np.float64)
    v1 = render_bands(load_scene(scene, cam, truth), spp=256, seed=1).astype(np.float64)
    body = copy.copy(truth)
    body.beta = 0.0
    vb = render_bands(load_scene(scene, cam, body), spp=256, seed=0).astype(np.float64)
    sat = 1.25 * float(v0.max())
    cap = apply_sensor_noise(v0.astype(np.float32), saturation=sat, full_well_e=8000, read_noise_e=3,
                             seed=7919).astype(np.float64)
    obj = (v0.sum(-1) > 0) & (cap.max(-1) < sat)
    window = obj & ((v0 - vb).sum(-1) >= 0.02 * v0.sum(-1))
    K = cam.num_bands
    m = v0[obj]
    sens = (cap - v0)[obj]
    mc = ((v0 - v1)[obj]) ** 2 / 2.0
    model_sens = noise_variance(m, saturation=sat, full_well_e=8000, read_noise_e=3)
    print(f"\n## {name}  (object pixels {int(obj.sum())}, window {int(window.sum())}, saturation {sat:.4g})")
    print("band | " + " | ".join(cam.band_names))
    print("mean m | " + _fmt(m.mean(0)))
    print("sensor var measured / sensor model | " + _fmt((sens ** 2).mean(0) / model_sens.mean(0), "{:.3f}"))
    print("MC var / sensor var (object) | " + _fmt(mc.mean(0) / model_sens.mean(0), "{:.3f}"))
    wm = window[obj]
    print("MC var / sensor var (window) | " + _fmt(mc[wm].mean(0) / model_sens[wm].mean(0), "{:.3f}"))
    c = []
    for k in range(K):
        X = np.stack([m[:, k], m[:, k] ** 2], 1)
        c.append(np.linalg.lstsq(X, mc[:, k], rcond=None)[0])
    c = np.array(c)
    print("MC fit c1 (∝ m) / sensor slope | " + _fmt(c[:, 0] / (sat / 8000), "{:.3f}"))
    print("MC fit sqrt(c2) (relative sd, %) | " + _fmt(100 * np.sqrt(np.maximum(c[:, 1], 0)), "{:.3f}"))
    for pdf in ("srf", "visible"):
        print(f"model: 4 shifted wavelengths per ray, pdf {pdf}, relative sd % | "
              + _fmt(100 * wavelength_sampling_sd(cam, pdf=pdf), "{:.3f}"))
    out = {"m": m, "total": model_sens + mc, "window": wm}
    if estimate:
        import reflectfit.pipeline.texture as T

        hi = render_bands(load_scene(scene, cam, truth), spp=HIGH_SPP, seed=0).astype(np.float64)
        cap_hi = apply_sensor_noise(hi.astype(np.float32), saturation=sat, full_well_e=8000, read_noise_e=3,
                                    seed=7919).astype(np.float64)
        mc_hi = ((hi - v0)[obj]) ** 2 * (16.0 / 17.0)   # var(v0 − hi) = var256 (1 + 1/16)
        print(f"MC var of the 256-spp render about the {HIGH_SPP}-spp one / sensor var (object) | "
              + _fmt(mc_hi.mean(0) / model_sens.mean(0), "{:.3f}"))
        for label, c_ in ((f"256 spp + sensor (the bench capture)", cap), (f"{HIGH_SPP} spp + sensor", cap_hi)):
            seen = []
            fit0 = T.fit_blend_interface

            def recording(*a, **kw):
                f = fit0(*a, **kw)
                seen.append(f)
                return f

            T.fit_blend_interface = recording
            try:
                est = T.estimate_texture([c_.astype(np.float32)], [scene], cam, saturation=sat)
            finally:
                T.fit_blend_interface = fit0
            diag = est.params.extra.get("diagnostics", {})
            nm = diag["noise_model"]
            a, b = nm["a"], nm["b"]
            model = a * np.maximum(m, 0) + b
            tot = model_sens + (mc if c_ is cap else mc_hi / 16.0)
            print(f"[{label}] pipeline noise model a = {a:.4g} (sensor slope {sat / 8000:.4g}), b = {b:.3g} "
                  f"(sensor offset {(3 * sat / 8000) ** 2:.3g})")
            print(f"[{label}] (sensor + MC) / pipeline model, object | " + _fmt(tot.mean(0) / model.mean(0),
                                                                                 "{:.3f}"))
            print(f"[{label}] (sensor + MC) / pipeline model, window | "
                  + _fmt(tot[wm].mean(0) / model[wm].mean(0), "{:.3f}"))
            if seen:
                f = seen[-1]
                t = [t for t in f.trials if t["colours"] == f.colours]
                band = t[0]["chi2_band"] if t else [math.nan] * K
                print(f"[{label}] blend fit: usable {f.usable()}, colours {f.colours}, chi2 {f.chi2:.2f}, "
                      "chi2 per band | " + _fmt(band, "{:.2f}"))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="gradient-v,four-smooth,two-sharp")
    ap.add_argument("--no-estimate", action="store_true", help="only the renders' variances")
    ap.add_argument("--per-band", action="store_true",
                    help="with --bench: each case's bench capture (256 spp) estimated with texture.PER_BAND_NOISE "
                         "off and on, alternating (an experiment)")
    ap.add_argument("--bench", action="store_true",
                    help="instead: bench_textures.py's metrics of each case from its capture rendered at 256 spp "
                         f"(the bench) and at {HIGH_SPP} spp (same sensor noise model and seeds), alternating")
    args = ap.parse_args(argv)
    from bench_textures import CASES

    names = [c.strip() for c in args.cases.split(",") if c.strip()]
    known = {c[0] for c in CASES}
    bad = [n for n in names if n not in known]
    if bad:
        sys.exit(f"diag_texture_noiseband: unknown case(s) {', '.join(bad)}; known: {', '.join(sorted(known))}")
    if args.bench:
        from bench_textures import run_case

        spec = {c[0]: c for c in CASES}
        print("| case | capture spp | γ err % | E angle ° | ΔE00 median | ΔE00 p95 | new view % | new illuminant A % |")
        print("|---|---|---|---|---|---|---|---|")
        for n in names:
            c = spec[n]
            kw = {"scene_name": c[5]} if len(c) > 5 else {}
            runs = [(256, False), (256, True)] if args.per_band else [(256, False), (HIGH_SPP, False)]
            for spp, per_band in runs:
                import reflectfit.pipeline.texture as T

                T.PER_BAND_NOISE = per_band
                with tempfile.TemporaryDirectory() as d:
                    r = run_case(n, c[1], c[2], c[3], Path(d), spp=spp, **kw)[0]
                T.PER_BAND_NOISE = False
                label = f"{spp}" + (" per-band noise" if per_band else "")
                print(f"| {n} | {label} | {r['gamma_err_pct']:+.2f} | {r['E_angle_deg']:.2f} | {r['dE_median']:.2f} | "
                      f"{r['dE_p95']:.2f} | {r['new_view_pct']:.2f} | {r['new_illuminant_pct']:.2f} |", flush=True)
        return
    with tempfile.TemporaryDirectory() as d:
        for n in names:
            run(n, Path(d), estimate=not args.no_estimate)


if __name__ == "__main__":
    main()
