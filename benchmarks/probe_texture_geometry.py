"""Textured captures nobody tuned on: random geometry, light, lamp, camera and pattern, through `reflectfit estimate`.

    python benchmarks/probe_texture_geometry.py [--n N] [--start K] [--seed S] [--out DIR] [--keep]

Every case of bench_textures.py has γ 0.12, β 3, α 0.35, n 1.5, the light at (3, 2.5, 5) and a boundary through
the highlight it makes, and most are under D65 through the default camera. A user's object has none of these. Each
case k here draws, from ``numpy.random.default_rng([S, k])`` (S = :data:`SEED`, used nowhere else):

* the pattern (two, four, stripes, disc, three, checker, gradient, mottle-b, cells — boundaries at the default
  light's highlight, which a moved light no longer falls on), sharp or soft, and its colours from the ColorChecker,
  CIE TCS and NIST CQS samples (all held out of the reflectance prior);
* γ log-uniform in 0.05–0.30 rad, β log-uniform in 1–8, α 0.2–0.6, n 1.4–1.7 (one capture: n is assumed);
* the light 25–70° from the camera's axis at any azimuth, 5.5–8 units from the object, intensity for a body of
  about a third of the full well;
* the lamp: CIE D65, D50, A, a synthetic smooth lamp or phosphor LED of benchmarks/synthetic_spectra.py drawn with
  this probe's seed (in no library);
* the camera: the default, the alternative, or synthetic_spectra.shifted_camera (shipped by neither).

The capture (256×192, 256 spp — 1024 under an LED — full well 8000 e⁻, read noise 3 e⁻) is written with its scene
and camera CSV, and estimated by the command line, ``python -m reflectfit estimate CAPTURE --scene SCENE --camera
CSV --saturation V --out DIR``, default options, as a user runs it. Each row: what the command decided, γ error,
E angle (and the illuminant estimator's own angle from the lamp's noise-free band values, its floor), per-texel
ΔE00 under D65 (bench_textures.score: fully seen texels wholly inside one region), renders from a new view with the
light moved and under a new illuminant (A; D65 when the lamp is A), the command's wall-clock time, and its warnings.
"""

import argparse
import json
import math
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

#: The probe's seed (used by no other script, bench or setting).
SEED = 60221

PATTERNS = (("two", 2, True), ("four", 4, True), ("stripes", 4, True), ("disc", 2, True), ("three", 3, False),
            ("checker", 3, False), ("gradient", 2, False), ("mottle-b", 2, None), ("cells", 4, False))


def _colour_names():
    import colour
    from colour.quality import SDS_TCS, SDS_VS

    cc = list(colour.SDS_COLOURCHECKERS["BabelColor Average"])
    return cc + sorted(SDS_TCS["CIE 1995"]) + sorted(SDS_VS["NIST CQS 9.0"])


def draw(k, seed=SEED):
    """Case ``k``: a dict of the pattern, colours, softness, geometry, light, lamp and camera."""
    rng = np.random.default_rng([seed, k])
    pattern, n_col, soft = PATTERNS[rng.integers(len(PATTERNS))]
    names = _colour_names()
    colours = [names[i] for i in rng.choice(len(names), n_col, replace=False)]
    if soft is None:
        softness = float(rng.choice([0.5, 1.0, 2.0]))
    elif soft:
        softness = float(rng.choice([0.0, rng.uniform(0.02, 0.06)]))
    else:
        softness = 0.0
    theta, phi = math.radians(rng.uniform(25, 70)), rng.uniform(0, 2 * math.pi)
    dist = rng.uniform(5.5, 8.0)
    light = (dist * math.sin(theta) * math.cos(phi), dist * math.sin(theta) * math.sin(phi), dist * math.cos(theta))
    lamp = ["D65", "D50", "A", "smooth", "led"][rng.integers(5)]
    if lamp in ("smooth", "led"):
        lamp = f"{lamp}:{int(rng.integers(50))}"
    return {"case": k, "pattern": pattern, "colours": colours, "softness": softness,
            "gamma": float(math.exp(rng.uniform(math.log(0.05), math.log(0.30)))),
            "beta": float(math.exp(rng.uniform(0.0, math.log(8.0)))), "alpha": float(rng.uniform(0.2, 0.6)),
            "n": float(rng.uniform(1.4, 1.7)), "light": light, "lamp": lamp,
            "camera": ["default", "alt", "shifted"][rng.integers(3)]}


def lamp_spectrum(spec, seed=SEED):
    """A lamp of the probe: a colour-science name, or ``smooth:K`` / ``led:K`` drawn with the probe's seed."""
    import bench_textures as bt

    return bt.probe_lamp(spec, seed)


def camera(name):
    from reflectfit.sensors import Camera, default_camera

    if name == "default":
        return default_camera()
    if name == "alt":
        return Camera.from_csv(REPO / "scenes" / "cameras" / "alt_six_band.csv")
    from synthetic_spectra import shifted_camera

    return shifted_camera()


def _scene_text(light):
    text = (REPO / "scenes" / "painted_sphere.xml").read_text()
    out = re.sub(r'<point name="position" x="[^"]+" y="[^"]+" z="[^"]+"/>',
                 '<point name="position" x="{:.4f}" y="{:.4f}" z="{:.4f}"/>'.format(*light), text)
    assert out != text
    return out


def make_capture(c, tmp):
    """Case ``c``'s capture, written under ``tmp/case<k>/`` with its scene, the moved scene and the camera CSV.
    Returns a dict: dir, cam, scene, moved, lamp, tex, truth, cap, info."""
    import bench_textures as bt
    from reflectfit import painted
    from reflectfit.forward import simulate
    from reflectfit.sensors import write_exr

    cam = camera(c["camera"])
    d = tmp / f"case{c['case']}"
    d.mkdir(parents=True, exist_ok=True)
    scene = d / "scene.xml"
    scene.write_text(_scene_text(c["light"]))
    moved_light = (-c["light"][0], c["light"][1] * 0.5 + 1.5, c["light"][2])
    moved = d / "moved.xml"
    moved.write_text(bt._moved((REPO / "scenes" / "painted_sphere.xml").read_text()).replace(
        'x="-2" y="3" z="5"', 'x="{:.4f}" y="{:.4f}" z="{:.4f}"'.format(*moved_light)))
    lamp = lamp_spectrum(c["lamp"])
    tex, _ = painted.painted_texture(c["pattern"], c["colours"], size=(512, 256), softness=c["softness"])
    # the body at about a third of the full well whatever the light's distance (inverse square)
    dist2 = sum(x * x for x in c["light"])
    truth = painted.textured_params(d / "truth.exr", tex, illuminant=lamp, alpha=c["alpha"], beta=c["beta"],
                                    gamma=c["gamma"], n=c["n"], intensity_560=60.0 * dist2 / 40.25)
    spp = 1024 if c["lamp"].startswith("led") else 256
    cap, _, info = simulate(scene, cam, truth, spp=spp, seed=c["case"], full_well=8000, read_noise=3)
    write_exr(d / "capture.exr", cap, cam.band_names)
    cam.to_csv(d / "camera.csv")
    return {"dir": d, "cam": cam, "scene": scene, "moved": moved, "lamp": lamp, "tex": tex, "truth": truth,
            "cap": cap, "info": info}


def diag_capture(name, tmp):
    """The capture of a diagnosis script's CASE: ``probeK`` (this probe's case K, :func:`make_capture`) or a case
    of bench_textures.py (under D65, seed 0). Returns a dict: cap, scene, cam, saturation, gamma (the truth's γ),
    E (the true lamp on GRID_NM)."""
    from reflectfit.sensors import default_camera
    from reflectfit.spectra import GRID_NM, named_illuminant

    if name.startswith("probe"):
        c = draw(int(name[5:]))
        m = make_capture(c, tmp)
        E = (named_illuminant(m["lamp"]) if isinstance(m["lamp"], str) else m["lamp"])(GRID_NM)
        return {"cap": m["cap"], "scene": m["scene"], "cam": m["cam"], "saturation": m["info"]["saturation"],
                "gamma": c["gamma"], "E": E}
    import bench_textures as bt

    case = next(c for c in bt.CASES if c[0] == name)
    cam = default_camera()
    scene, _, truth, cap, info = bt.capture(name, case[1], case[2], case[3], tmp,
                                            scene_name=case[5] if len(case) > 5 else "painted_sphere.xml", camera=cam)
    return {"cap": cap, "scene": scene, "cam": cam, "saturation": info["saturation"], "gamma": float(truth.gamma),
            "E": truth.illuminant(GRID_NM)}


def run(c, tmp, *, timeout=900):
    """Case ``c`` through the command line (:func:`make_capture`, then ``reflectfit estimate``), scored."""
    import bench_textures as bt
    from reflectfit.params import read_params
    from reflectfit.spectra import GRID_NM, named_illuminant
    from reflectfit.spectral import common as sc
    from reflectfit.spectral.illuminant import estimate_illuminant

    m = make_capture(c, tmp)
    d, cam, scene, moved, lamp, tex, truth, info = (m[k] for k in ("dir", "cam", "scene", "moved", "lamp", "tex",
                                                                   "truth", "info"))
    out = d / "fit"
    cmd = [sys.executable, "-m", "reflectfit", "estimate", str(d / "capture.exr"), "--scene", str(scene),
           "--camera", str(d / "camera.csv"), "--saturation", repr(float(info["saturation"])), "--out", str(out)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=REPO)
    seconds = time.perf_counter() - t0
    warnings = [ln.strip() for ln in (proc.stderr + proc.stdout).splitlines() if "warning" in ln.lower()]
    if proc.returncode != 0:
        return {**c, "error": (proc.stderr.strip().splitlines() or ["?"])[-1], "seconds": seconds}
    p = read_params(out / "params.json")
    decision = "textured" if p.textured else "uniform"

    class _Est:
        pass

    est = _Est()
    est.params = p if p.textured else bt._uniform_as_texture(p)
    est.diagnostics = {"texture_size": [est.params.reflectance.width, est.params.reflectance.height]}
    rows = bt.score(f"case{c['case']}", c["pattern"], c["colours"], c["softness"], d, scene, cam, truth, tex,
                    [("command", est, seconds)], moved=moved,
                    new_illuminant="D65" if c["lamp"] == "A" else "A")
    E = (named_illuminant(lamp) if isinstance(lamp, str) else lamp)(GRID_NM)
    floor = sc.spectral_angle_deg(estimate_illuminant(sc.band_matrix(cam) @ E, cam, noise=0.005).spectrum.values, E)
    return {**c, **rows[0], "case": c["case"], "decision": decision, "floor_deg": floor, "warnings": warnings,
            "seconds": seconds}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=12, help="number of cases (default 12)")
    ap.add_argument("--start", type=int, default=0, help="first case index (default 0)")
    ap.add_argument("--seed", type=int, default=SEED, help=f"the draw's seed (default {SEED})")
    ap.add_argument("--out", default=None, metavar="DIR", help="keep captures and fits in DIR (default: a temp dir)")
    ap.add_argument("--json", default=None, metavar="FILE", help="also append each row as a JSON line to FILE")
    args = ap.parse_args(argv)
    import reflectfit  # noqa: F401

    print("| case | pattern (softness) | γ | β | lamp | camera | decision | γ err % | E angle ° (floor) | texels | "
          "ΔE00 median / p95 | new view+light % | new view+light, seen surface % | new illuminant % | estimate s | "
          "warnings |")
    print("|---" * 16 + "|")
    rows = []
    with tempfile.TemporaryDirectory() as t:
        base = Path(args.out) if args.out else Path(t)
        for k in range(args.start, args.start + args.n):
            c = draw(k, args.seed)
            r = run(c, base)
            if "error" in r:
                print(f"| {k} | {c['pattern']} | {c['gamma']:.3f} | {c['beta']:.2f} | {c['lamp']} | {c['camera']} | "
                      f"**error**: {r['error']} |" + " — |" * 9, flush=True)
            else:
                print(f"| {k} | {c['pattern']} ({c['softness']:g}) | {c['gamma']:.3f} | {c['beta']:.2f} | "
                      f"{c['lamp']} | {c['camera']} | {r['decision']} | {r['gamma_err_pct']:+.2f} | "
                      f"{r['E_angle_deg']:.2f} ({r['floor_deg']:.2f}) | {r['texels']} | {r['dE_median']:.2f} / "
                      f"{r['dE_p95']:.2f} | {r['new_view_pct']:.2f} | {r['new_view_seen_pct']:.2f} | "
                      f"{r['new_illuminant_pct']:.2f} | "
                      f"{r['seconds']:.1f} | {len(r['warnings'])}: {' / '.join(r['warnings'])[:300]} |", flush=True)
            rows.append(r)
            if args.json:
                with open(args.json, "a") as f:
                    f.write(json.dumps({k2: v for k2, v in r.items() if k2 not in ("edges", "fill", "refinement")},
                                       default=str) + "\n")
    summary(rows)


#: The issue's targets per row (name, test): per-texel ΔE00 median ≤ 1 and p95 ≤ 3, γ within 2 %, the new view
#: and light ≤ 2 % (on the surface the capture saw), the new illuminant ≤ 4 %, the estimate ≤ 60 s.
TARGETS = (("ΔE00 median ≤ 1", lambda r: r["dE_median"] <= 1.0), ("ΔE00 p95 ≤ 3", lambda r: r["dE_p95"] <= 3.0),
           ("|γ| ≤ 2 %", lambda r: abs(r["gamma_err_pct"]) <= 2.0),
           ("new view, seen ≤ 2 %", lambda r: r["new_view_seen_pct"] <= 2.0),
           ("new illuminant ≤ 4 %", lambda r: r["new_illuminant_pct"] <= 4.0),
           ("estimate ≤ 60 s", lambda r: r["seconds"] <= 60.0))


def summary(rows):
    """Print how many rows meet each target, and all of them (a row whose command failed meets none)."""
    ok = [r for r in rows if "error" not in r]
    met = {name: sum(bool(test(r)) for r in ok) for name, test in TARGETS}
    every = sum(all(test(r) for _, test in TARGETS) for r in ok)
    print(f"\n{len(rows)} cases, {len(rows) - len(ok)} failed to run; "
          + "; ".join(f"{name}: {n}" for name, n in met.items()) + f"; every target: {every}")


if __name__ == "__main__":
    main()
