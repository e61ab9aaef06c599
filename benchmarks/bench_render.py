"""Render time of the Python BSDF ``torrance_sparrow`` against Mitsuba's C++ ``roughplastic`` (Beckmann).

Same scene (a sphere under a point light and a constant environment, so that the ``path`` integrator both
evaluates and samples the BSDF), same camera (reflectfit's six-band specfilm), same spp, same variant
(llvm_ad_spectral). Each BSDF is rendered once to warm up (tracing + LLVM compilation, then cached), then the two
are rendered alternately ``--reps`` times; the reported figures are the ratio of the median times and the median
of the per-repetition ratios (the two renders of a repetition run back to back, which cancels most of the drift
when the machine is shared).

    .venv/bin/python benchmarks/bench_render.py [--size 256] [--spp 64] [--reps 7] [--max-depth 3]

Target (issue #2): ratio ≤ 1.25.
"""

import argparse
import statistics
import time

import numpy as np

import reflectfit  # noqa: F401  - selects llvm_ad_spectral and registers torrance_sparrow
import drjit as dr
import mitsuba as mi

from reflectfit.sensors import default_camera


def scene_dict(bsdf, *, size, spp, max_depth):
    camera = default_camera()
    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": max_depth},
        "sensor": {"type": "perspective", "fov": 28.0,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 6], target=[0, 0, 0], up=[0, 1, 0]),
                   "sampler": {"type": "independent", "sample_count": spp},
                   "film": camera.film_dict(size, size)},
        "sphere": {"type": "sphere", "bsdf": bsdf},
        "floor": {"type": "rectangle", "to_world": mi.ScalarTransform4f().translate([0, -1, 0])
                  .rotate([1, 0, 0], -90).scale(5), "bsdf": {"type": "diffuse"}},
        "light": {"type": "point", "position": [3.0, 2.5, 5.0], "intensity": 100.0},
        "env": {"type": "constant", "radiance": {"type": "uniform", "value": 0.5}},
    }


BSDFS = {
    "torrance_sparrow": {"type": "torrance_sparrow", "alpha": 0.3, "beta": 0.5, "gamma": 0.15, "n": 1.5,
                         "reflectance": {"type": "uniform", "value": 0.5}},
    "roughplastic": {"type": "roughplastic", "distribution": "beckmann", "alpha": 0.15, "int_ior": 1.5,
                     "diffuse_reflectance": {"type": "uniform", "value": 0.5}},
}


def timed_render(scene, spp, seed):
    t0 = time.perf_counter()
    img = mi.render(scene, spp=spp, seed=seed)
    dr.eval(img)
    dr.sync_thread()
    return time.perf_counter() - t0, img


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--max-depth", type=int, default=3)
    args = ap.parse_args(argv)

    scenes = {name: mi.load_dict(scene_dict(b, size=args.size, spp=args.spp, max_depth=args.max_depth))
              for name, b in BSDFS.items()}
    times = {name: [] for name in scenes}
    warm = {}
    for name, scene in scenes.items():
        warm[name], img = timed_render(scene, args.spp, 0)            # tracing + compilation (then cached)
        warm[name + "_mean"] = float(np.array(img).mean())
    for rep in range(args.reps):
        for name, scene in scenes.items():                           # alternate, so load drifts hit both
            t, _ = timed_render(scene, args.spp, 1 + rep)
            times[name].append(t)
    med = {name: statistics.median(ts) for name, ts in times.items()}
    ratio = med["torrance_sparrow"] / med["roughplastic"]
    # the two renders of one repetition run back to back, so their ratio is less sensitive to machine load
    pair = statistics.median(a / b for a, b in zip(times["torrance_sparrow"], times["roughplastic"]))
    print(f"variant {mi.variant()}, {args.size}x{args.size} px, {args.spp} spp, path max_depth {args.max_depth}, "
          f"{args.reps} repetitions after warm-up")
    for name in scenes:
        ts = ", ".join(f"{t:.3f}" for t in times[name])
        print(f"  {name:17s} first render {warm[name]:.2f} s; median {med[name]:.3f} s  [{ts}]  "
              f"(image mean {warm[name + '_mean']:.3f})")
    print(f"ratio torrance_sparrow / roughplastic = {ratio:.3f} (ratio of medians), {pair:.3f} (median of "
          f"back-to-back pairs)  (target <= 1.25)")
    return ratio, pair


if __name__ == "__main__":
    main()
