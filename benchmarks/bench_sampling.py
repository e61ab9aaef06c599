"""Variance reduction of ``torrance_sparrow``'s importance sampling against cosine-only sampling, at equal time.

Scene: a glossy sphere (γ = 0.05 rad, α = 0.02, β = 100, n = 1.5; β·4πγ²/ln2 ≈ 4.5, so the interface lobe
carries about as much energy as the body lobe — with β ≲ 1 a lobe this narrow is invisible and the choice of
sampler cannot matter) under a constant environment and a rectangular
area light, rendered with the ``path`` integrator (max_depth 2: the sphere's direct lighting, with multiple
importance sampling between emitter and BSDF samples) into reflectfit's six-band specfilm, llvm_ad_spectral.

Two samplers of the *same* BSDF value (``eval`` is unchanged):

* ``torrance_sparrow`` — the plugin's mixture of cosine sampling (body) and half-vector sampling (interface);
* ``torrance_sparrow_cosine`` — defined only here: a subclass whose ``sample``/``pdf`` are cosine-weighted
  hemisphere sampling for both lobes (what one would have without a dedicated sampler).

For each, R independent renders at ``--spp`` give the per-pixel variance (sample variance over the R renders) and
the mean squared error against a high-spp reference (the plugin at ``--ref-spp``; its own variance, estimated
from the per-pixel variance divided by ref_spp/spp, is subtracted). Efficiency = 1 / (error × render time);
the figure reported is the ratio of efficiencies, i.e. the variance reduction at equal time.

    .venv/bin/python benchmarks/bench_sampling.py [--size 128] [--spp 32] [--renders 8] [--ref-spp 2048]
"""

import argparse
import statistics
import time

import numpy as np

import reflectfit  # noqa: F401  - selects llvm_ad_spectral and registers torrance_sparrow
import drjit as dr
import mitsuba as mi

from reflectfit.plugins.torrance_sparrow_bsdf import bsdf_class
from reflectfit.sensors import default_camera

GAMMA = 0.05


class CosineOnlyTorranceSparrow(bsdf_class()):
    """The same BSDF value, sampled from the cosine-weighted hemisphere only (benchmark baseline)."""

    def pdf(self, ctx, si, wo, active=True):
        ok = active & (mi.Frame3f.cos_theta(si.wi) > 0.0) & (mi.Frame3f.cos_theta(wo) > 0.0)
        return dr.select(ok, mi.warp.square_to_cosine_hemisphere_pdf(wo), 0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

    def sample(self, ctx, si, sample1, sample2, active=True):
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = mi.warp.square_to_cosine_hemisphere(sample2)
        bs.eta = 1.0
        bs.sampled_component = mi.UInt32(0)
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        value = self.eval(ctx, si, bs.wo, active)
        bs.pdf = self.pdf(ctx, si, bs.wo, active)
        ok = bs.pdf > 0.0
        return bs, dr.select(ok, value / dr.maximum(bs.pdf, 1e-30), 0.0)


mi.register_bsdf("torrance_sparrow_cosine", lambda props: CosineOnlyTorranceSparrow(props))


def scene_dict(bsdf_type, *, size, gamma=GAMMA):
    camera = default_camera()
    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 2},
        "sensor": {"type": "perspective", "fov": 24.0,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 6], target=[0, 0, 0], up=[0, 1, 0]),
                   "sampler": {"type": "independent"}, "film": camera.film_dict(size, size)},
        "sphere": {"type": "sphere",
                   "bsdf": {"type": bsdf_type, "alpha": 0.02, "beta": 100.0, "gamma": gamma, "n": 1.5,
                            "reflectance": {"type": "uniform", "value": 0.5}}},
        "area": {"type": "rectangle",
                 "to_world": mi.ScalarTransform4f().look_at(origin=[2.0, 3.0, 4.0], target=[0, 0, 0], up=[0, 1, 0])
                 .scale(0.6),
                 "emitter": {"type": "area", "radiance": {"type": "uniform", "value": 20.0}}},
        "env": {"type": "constant", "radiance": {"type": "uniform", "value": 1.0}},
    }


def sphere_mask(size, fov_deg=24.0, distance=6.0):
    """Pixels whose whole footprint lies on the unit sphere (ray through each pixel corner hits it)."""
    t = np.tan(np.radians(fov_deg) / 2.0)
    edges = (2.0 * np.arange(size + 1) / size - 1.0) * t          # image-plane coordinates of pixel corners
    X, Y = np.meshgrid(edges, edges)
    # a ray (x, y, -1)/|.| from (0, 0, d) hits the unit sphere iff its distance from the centre is < 1
    hit = distance ** 2 * (X ** 2 + Y ** 2) / (1.0 + X ** 2 + Y ** 2) < 1.0
    return hit[:-1, :-1] & hit[1:, :-1] & hit[:-1, 1:] & hit[1:, 1:]


def render(scene, spp, seed):
    t0 = time.perf_counter()
    img = mi.render(scene, spp=spp, seed=seed)
    arr = np.array(img, dtype=np.float64)
    return time.perf_counter() - t0, arr


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--renders", type=int, default=8)
    ap.add_argument("--ref-spp", type=int, default=2048)
    ap.add_argument("--gamma", type=float, default=GAMMA, help="roughness γ in radians (issue #2: 0.05)")
    args = ap.parse_args(argv)

    scenes = {name: mi.load_dict(scene_dict(name, size=args.size, gamma=args.gamma))
              for name in ("torrance_sparrow", "torrance_sparrow_cosine")}
    for scene in scenes.values():                                    # warm-up: tracing + compilation
        render(scene, args.spp, 0)
    ref_time, ref = render(scenes["torrance_sparrow"], args.ref_spp, 12345)

    mask = None
    results = {}
    for name, scene in scenes.items():
        times, imgs = [], []
        for r in range(args.renders):
            t, img = render(scene, args.spp, 1 + r)
            times.append(t)
            imgs.append(img)
        imgs = np.stack(imgs)
        var_pix = imgs.var(axis=0, ddof=1)                            # per-pixel variance at spp
        if mask is None:
            mask = sphere_mask(args.size)
        mse = np.mean((imgs - ref[None]) ** 2, axis=0)
        results[name] = {"time": statistics.median(times), "var": float(var_pix[mask].mean()),
                         "mse": float(mse[mask].mean()), "var_pix": var_pix, "mean": float(imgs.mean())}
    # the reference's own variance: the plugin's per-pixel variance scaled from spp to ref_spp
    ref_var = results["torrance_sparrow"]["var_pix"][mask].mean() * args.spp / args.ref_spp
    for r in results.values():
        r["mse_corr"] = r["mse"] - ref_var

    a, b = results["torrance_sparrow"], results["torrance_sparrow_cosine"]
    vr_var = (b["var"] * b["time"]) / (a["var"] * a["time"])
    vr_mse = (b["mse_corr"] * b["time"]) / (a["mse_corr"] * a["time"])
    print(f"variant {mi.variant()}, {args.size}x{args.size} px, {args.spp} spp x {args.renders} renders, "
          f"gamma = {args.gamma} rad, path max_depth 2; reference {args.ref_spp} spp ({ref_time:.1f} s); "
          f"{int(mask.sum())} sphere pixels")
    for name, r in results.items():
        print(f"  {name:24s} median time {r['time']:.3f} s, per-pixel variance {r['var']:.4g}, "
              f"MSE vs reference {r['mse_corr']:.4g}, image mean {r['mean']:.4f}")
    print(f"variance reduction at equal time (plugin sampling vs cosine-only): {vr_var:.2f}x from the variance, "
          f"{vr_mse:.2f}x from the MSE against the reference")
    return vr_var, vr_mse


if __name__ == "__main__":
    main()
