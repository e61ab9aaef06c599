"""γ's standard error on textured captures against its actual error (diagnosis of the SE's honesty).

    python benchmarks/diag_texture_gamma_se.py CASE [CASE ...] [--json FILE]

CASE is a case of bench_textures.py (its capture under D65, seed 0) or ``probeK``, case K of
probe_texture_geometry.py (random geometry, light, lamp, camera; simulated again under a temp dir). Each is
estimated by ``estimate_texture`` (default options) and the row gives the true γ, the estimate, its reported
standard error, the actual error in standard errors (z; also in units of the curvature term alone, the standard
error before step 6d of pipeline/texture.py), and what each of the estimator's γ fits found: the block
grids (cycle spinning, their range), the level and region fits where run, the passes of the refit from the texels,
and the perpendicular fit with its own standard error. ``--json`` appends each case's numbers as a line.
"""

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))


def one(name, tmp):
    """The numbers of one case (a dict)."""
    import probe_texture_geometry as pt

    from reflectfit.pipeline import texture

    m = pt.diag_capture(name, tmp)
    cap, scene, cam, sat, gamma_true = (m[k] for k in ("cap", "scene", "cam", "saturation", "gamma"))
    est = texture.estimate_texture([cap], [scene], cam, saturation=sat)
    p, d = est.params, est.diagnostics
    hr = d.get("highlight_regions", {})
    perp = d.get("gamma_perpendicular") or {}
    return {"case": name, "gamma_true": gamma_true, "gamma": float(p.gamma), "se": p.stderr.get("gamma"),
            "highlight_fit": d.get("highlight_fit"), "gamma_blocks": hr.get("gamma_blocks"),
            "gamma_block_shifts": hr.get("gamma_block_shifts"), "gamma_rel_se_blocks": hr.get("gamma_rel_se_blocks"),
            "gamma_regions": hr.get("gamma_regions"), "gamma_rel_se_regions": hr.get("gamma_rel_se_regions"),
            "gamma_iterations": d.get("gamma_iterations"), "gamma_perpendicular": perp.get("gamma"),
            "perpendicular_rel_se": perp.get("rel_se"), "gamma_stderr_terms": d.get("gamma_stderr_terms")}


def _fmt(v, f="{:.4f}"):
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f.format(v)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="+")
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args(argv)
    import reflectfit  # noqa: F401

    print("| case | γ true | γ | SE % | error % | z | z of the curvature SE | fit | block grids (range) | regions | "
          "texel passes | perpendicular (SE %) |")
    print("|---" * 12 + "|")
    with tempfile.TemporaryDirectory() as t:
        for name in args.cases:
            r = one(name, Path(t))
            err = r["gamma"] / r["gamma_true"] - 1
            se = r["se"] if r["se"] is not None else math.nan
            rel = se / r["gamma"] if r["gamma"] else math.nan
            curv = (r["gamma_stderr_terms"] or {}).get("curvature", rel)
            shifts = [v for v in (r["gamma_block_shifts"] or []) if v is not None]
            grids = f"{min(shifts):.4f}–{max(shifts):.4f}" if shifts else "—"
            passes = ", ".join(f"{v:.4f}" for v in (r["gamma_iterations"] or []))
            print(f"| {name} | {r['gamma_true']:.4f} | {r['gamma']:.4f} | {_fmt(100 * rel, '{:.2f}')} | "
                  f"{100 * err:+.2f} | {_fmt(math.log(1 + err) / rel if rel else math.nan, '{:+.1f}')} | "
                  f"{_fmt(math.log(1 + err) / curv if curv else math.nan, '{:+.1f}')} | "
                  f"{r['highlight_fit']} | {grids} | {_fmt(r['gamma_regions'])} | {passes} | "
                  f"{_fmt(r['gamma_perpendicular'])} "
                  f"({_fmt(100 * (r['perpendicular_rel_se'] or math.nan), '{:.1f}')}) |",
                  flush=True)
            if args.json:
                with open(args.json, "a") as f:
                    f.write(json.dumps(r) + "\n")


if __name__ == "__main__":
    main()
