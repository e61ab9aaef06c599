"""Where the new-illuminant render error of a textured estimate comes from: step 6c off against on (issue 9).

For benchmark cases of bench_textures.py (same capture: 256×192, 256 spp, seed 0, full well 8000 e⁻, read 3 e⁻;
same renders: capture view under CIE A at the estimated illuminant's luminance, 512 spp, seed 5) this estimates
each case twice, with ``texture.BLEND_INTERFACE`` off (main's path before step 6c) and on, and splits the
relative RMSE of the render under A against the truth's (benchmarks/RESULTS_textures.md, "The new-illuminant
render of four-colour blends"):

* into the body and the interface part (each render again with β = 0; the interface part is the difference);
* into the highlight window (pixels where the truth's interface is ≥ 2 % of its signal in the capture) and the
  rest;
* per band;
* by swaps: the estimate's texture with the other estimate's E, with the E estimated from the true y and with
  the true E (the texture rescaled per wavelength so that S E, hence each texel's band values, stay the
  estimate's), and the estimate's interface level (β) with the other's;
* the E of each estimate against the true one at the bands' peaks (same luminance), and y against the true
  y = β ∫ E c_k dλ;
* the blend fit of step 6c redone on its own inputs for every number of colours (y ± its standard error, χ² per
  band, E angle, and the render under A with step 6c's texture and that E).

Also the share of each band in the sum of squares of the true render under A (the weight of each band's error in
the metric).

    python benchmarks/diag_texture_ni.py [--cases four-smooth-3,four-smooth-2,four-smooth] [--save DIR]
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

from reflectfit.spectral import common as sc  # noqa: E402


def _render(p, path, cam, ill, beta=None):
    from reflectfit.forward import illuminant_for, load_scene, render_bands
    from reflectfit.spectra import named_illuminant

    q = copy.copy(p)
    if beta is not None:
        q.beta = beta
    if getattr(q.reflectance, "path", None) is None:
        _render.count = getattr(_render, "count", 0) + 1
        q.reflectance.write(Path(_render.tmp) / f"texture_{_render.count}.exr")
    E = q.illuminant if ill is None else illuminant_for(q, named_illuminant(ill))
    return render_bands(load_scene(path, cam, q, illuminant=E), spp=512, seed=5).astype(float)


def _rel(a, b, m):
    from bench_textures import _rel_rmse

    return _rel_rmse(a, b, m)


def _share(a, b, m, part):
    """Share of the squared error over ``m`` that lies in ``part``."""
    d2 = np.sum((a - b) ** 2, axis=-1)
    return float(np.sum(d2[m & part]) / max(np.sum(d2[m]), 1e-300))


def run(name, tmp, save=None):
    import bench_textures as bt
    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.pipeline import texture as T
    from reflectfit.pipeline.texture import estimate_texture
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import GRID_NM

    _render.tmp = tmp
    case = next(c for c in bt.CASES if c[0] == name)
    pattern, colours, softness = case[1:4]
    cam = default_camera()
    scene = REPO / "scenes" / (case[5] if len(case) > 5 else "painted_sphere.xml")
    tex, _ = painted.painted_texture(pattern, colours, size=(512, 256), softness=softness)
    truth = painted.textured_params(tmp / f"{name}_truth.exr", tex)
    cap, _, info = simulate(scene, cam, truth, spp=256, seed=0, full_well=8000, read_noise=3)
    est = {}
    flag0, fit0 = T.BLEND_INTERFACE, T.fit_blend_interface
    seen_args = []

    def recording(*a, **kw):                         # the blend fit's own inputs, to try each number of colours
        seen_args.append((a, kw))
        return fit0(*a, **kw)

    try:
        T.fit_blend_interface = recording
        for flag in (False, True):
            T.BLEND_INTERFACE = flag
            est[flag] = estimate_texture([cap], [scene], cam, saturation=info["saturation"])
    finally:
        T.BLEND_INTERFACE, T.fit_blend_interface = flag0, fit0
    r_t = _render(truth, scene, cam, "A")
    rb_t = _render(truth, scene, cam, "A", beta=0.0)
    cap_t = _render(truth, scene, cam, None)
    capb_t = _render(truth, scene, cam, None, beta=0.0)
    m = r_t.sum(-1) > 0
    iface_share = (cap_t - capb_t).sum(-1) / np.maximum(cap_t.sum(-1), 1e-300)
    hl = iface_share >= 0.02
    Et = truth.illuminant(GRID_NM)
    print(f"\n## {name}: {int(m.sum())} object pixels, highlight window {int((m & hl).sum())} pixels")
    ss = np.mean(r_t[m] ** 2, axis=0)
    print("share of each band in the true render's sum of squares under A: "
          + " ".join(f"{v:.3f}" for v in ss / ss.sum()))
    rows, maps = [], {"truth_A": r_t, "truth_A_body": rb_t, "highlight": hl}
    for flag, e in est.items():
        p = e.params
        r = _render(p, scene, cam, "A")
        rb = _render(p, scene, cam, "A", beta=0.0)
        rc = _render(p, scene, cam, None)
        E = p.illuminant(GRID_NM)
        angle = sc.spectral_angle_deg(E, Et)
        bi = e.diagnostics.get("blend_interface") or {}
        row = {"6c": "on" if flag else "off", "E": angle, "A": 100 * _rel(r, r_t, m),
               "A_body": 100 * _rel(rb, rb_t, m), "A_iface": 100 * _rel(r - rb, r_t - rb_t, m) * float(
                   np.sqrt(np.mean((r_t - rb_t)[m] ** 2)) / np.sqrt(np.mean(r_t[m] ** 2))),
               "hl_share": _share(r, r_t, m, hl), "A_out_hl": 100 * _rel(r, r_t, m & ~hl),
               "A_in_hl": 100 * _rel(r, r_t, m & hl), "capture": 100 * _rel(rc, cap_t, m),
               "bands": [100 * _rel(r[..., k], r_t[..., k], m) for k in range(r.shape[-1])],
               "bias": [float(np.mean((r - r_t)[..., k][m]) / np.mean(r_t[..., k][m]) * 100)
                        for k in range(r.shape[-1])],
               "alpha": p.alpha, "beta": p.beta, "gamma": p.gamma, "y": list(e.y),
               "used": bi.get("used"), "chi2": bi.get("chi2"), "colours": bi.get("colours")}
        rows.append(row)
        maps[f"est_{row['6c']}_A"] = r
        maps[f"est_{row['6c']}_A_body"] = rb
    print("| 6c | E ° | A % | A body-only % | A interface part (% of total) | A outside window % | A inside window % "
          "| window share of sq. error | capture view % | α | β | blend |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['6c']} | {r['E']:.2f} | {r['A']:.2f} | {r['A_body']:.2f} | {r['A_iface']:.2f} | "
              f"{r['A_out_hl']:.2f} | {r['A_in_hl']:.2f} | {r['hl_share']:.2f} | {r['capture']:.2f} | "
              f"{r['alpha']:.4g} | {r['beta']:.4g} | {r['used']} {r['colours']} χ² {r['chi2']} |")
    print("\nper band rel RMSE % / mean bias %:", cam.band_names)
    for r in rows:
        print(f"  {r['6c']}: " + " ".join(f"{a:.2f}/{b:+.2f}" for a, b in zip(r["bands"], r["bias"])))
        print(f"     y: " + " ".join(f"{v:.4g}" for v in r["y"]))
    # swaps: one estimate's texture and interface with the other's E -------------------------------------------
    from reflectfit.spectra import Spectrum, luminance
    from reflectfit.spectral.common import band_matrix
    from reflectfit.spectral.illuminant import estimate_illuminant

    y_true = truth.beta * band_matrix(cam) @ Et
    print(f"  y_true: " + " ".join(f"{v:.4g}" for v in y_true))
    for flag, e in est.items():
        q = e.y / y_true
        print(f"  6c {'on' if flag else 'off'}: y / y_true / mean " + " ".join(f"{v:.4f}" for v in q / q.mean()))

    def as_E(spectrum, like):
        E = Spectrum(GRID_NM, spectrum(GRID_NM), name="swapped illuminant")
        return E.scaled(luminance(like.illuminant) / luminance(E))

    E_from_true_y = as_E(estimate_illuminant(y_true, cam).spectrum, truth)
    E_true_scaled = as_E(truth.illuminant, truth)
    centres = [float(GRID_NM[np.argmax(row)]) for row in band_matrix(cam)]
    for label, E in (("true", E_true_scaled), ("from y_true", E_from_true_y), ("6c off", est[False].params.illuminant),
                     ("6c on", est[True].params.illuminant)):
        s_ = as_E(E, truth)
        print(f"  E {label} / E_true (same luminance) at the bands' peaks {np.round(centres)}: "
              + " ".join(f"{v:.4f}" for v in np.interp(centres, GRID_NM, s_(GRID_NM) / Et)))
    if seen_args:
        a, kw = seen_args[-1]
        f = fit0(*a, **kw)
        p_on = est[True].params
        print(f"\n  blend fit per number of colours (BIC's choice {f.colours}); y / y_true / mean ± stderr / mean, "
              "then χ² per band, E angle ° and the render under A with on's texture and this E (rel RMSE %):")
        for t in f.trials:
            q = t["y"] / y_true
            E_t = as_E(estimate_illuminant(np.maximum(t["y"], 0), cam).spectrum, p_on)
            Ev = E_t(GRID_NM)
            ang = sc.spectral_angle_deg(Ev, Et)
            rA = 100 * _rel(_render(_with_E(p_on, _illum(p_on, E_t), cam), scene, cam, "A"), r_t, m)
            print(f"  P={t['colours']} χ² {t['chi2']:.2f} BIC {t['bic']:.0f}: "
                  + " ".join(f"{v:.3f}±{e:.3f}" for v, e in zip(q / q.mean(), t["y_stderr"] / y_true / q.mean()))
                  + " | χ² " + " ".join(f"{v:.2f}" for v in t["chi2_band"])
                  + f" | E {ang:.2f}° | A {rA:.2f} %", flush=True)
    print("\nswaps (render under A, rel RMSE %):")
    p_off, p_on = est[False].params, est[True].params
    for label, q in (("on's texture+α, off's E and β", _with_E(p_on, p_off, cam)),
                     ("off, E from y_true", _with_E(p_off, _illum(p_off, as_E(E_from_true_y, p_off)), cam)),
                     ("on, E from y_true", _with_E(p_on, _illum(p_on, as_E(E_from_true_y, p_on)), cam)),
                     ("off, E true", _with_E(p_off, _illum(p_off, as_E(E_true_scaled, p_off)), cam)),
                     ("on, E true", _with_E(p_on, _illum(p_on, as_E(E_true_scaled, p_on)), cam)),
                     ("off's texture+α, on's E and β", _with_E(p_off, p_on, cam)),
                     ("on, β of off", _beta(p_on, p_off.beta)),
                     ("off, β of on", _beta(p_off, p_on.beta))):
        print(f"  {label}: {100 * _rel(_render(q, scene, cam, 'A'), r_t, m):.2f}")
    if save is not None:
        d = Path(save)
        d.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(d / f"{name}.npz", **maps,
                            texel_off=est[False].texel_x, texel_on=est[True].texel_x,
                            E_off=p_off.illuminant(GRID_NM), E_on=p_on.illuminant(GRID_NM), E_true=Et,
                            S_off=p_off.reflectance.values, S_on=p_on.reflectance.values,
                            S_true_probe=np.asarray(truth.reflectance.values))
    return rows


def _illum(p, E):
    q = copy.copy(p)
    q.illuminant = E
    return q


def _beta(p, beta):
    q = copy.copy(p)
    q.beta = beta
    return q


def _with_E(p, other, cam):
    """``p`` with ``other``'s E and β; its texture rescaled per wavelength by E_p/E_other so that S E keeps p's
    spectrum (so the body band values under the capture's light are p's, to the texture's λ sampling)."""
    from reflectfit.textures import ReflectanceTexture

    q = copy.copy(p)
    wl = p.reflectance.wavelengths_nm
    ratio = np.asarray(p.illuminant(wl), float) / np.maximum(np.asarray(other.illuminant(wl), float), 1e-300)
    t = p.reflectance
    q.reflectance = ReflectanceTexture(wl, (np.asarray(t.values) * ratio[None, None, :]).astype(np.float32), t.seen)
    q.illuminant = other.illuminant
    q.beta = other.beta
    return q


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="four-smooth-3,four-smooth-2,four-smooth")
    ap.add_argument("--save", default=None, help="write each case's render maps and estimates to DIR/NAME.npz")
    args = ap.parse_args(argv)
    from bench_textures import CASES

    known = [c[0] for c in CASES]
    for name in args.cases.split(","):
        if name not in known:
            raise SystemExit(f"unknown case {name!r} (one of {', '.join(known)})")
    from reflectfit._variant import ensure_variant

    ensure_variant()
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.cases.split(","):
            run(name, Path(tmp), args.save)


if __name__ == "__main__":
    main()
