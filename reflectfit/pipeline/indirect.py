"""The indirect-light correction: a direct-light fit of captures that hold interreflections.

Defines :func:`indirect_images`, :func:`correct_indirect`, :data:`INDIRECT_ITERATIONS` and :data:`INDIRECT_SPP`.
Both pipelines use it: the uniform one (:mod:`.estimate`, on the fitted pixels' values) and the textured one
(:mod:`.texture`, on the whole captures).

The classical stages of both model direct light from the point sources only. On a concave object the captured
light also holds interreflections, mostly body-coloured; fitted as they are, they go into the body and interface
band values and pull γ and the illuminant's colour (and, for a texture, the texels that the object's own inside
lights). The correction is a fixed point: render the current estimate through the plugin with the scene's own
integrator and with the same integrator at ``max_depth`` 2 (direct light only) with the same seed
(:func:`reflectfit.forward.render_indirect`), subtract the difference from the captures and fit again. The
indirect light is a small part of the signal and depends smoothly on the parameters, so the error contracts
fast, at two renders per step. Only the last step's images are subtracted from what the final fit sees, so only
they carry :data:`INDIRECT_SPP` spp; the earlier steps render a quarter of it (their Monte Carlo noise reaches the
final fit only through the estimate they produce, whose interreflected light is a smooth average over the surface). Scenes whose integrator renders no interreflections
(:func:`reflectfit.forward.scene.interreflection_depth`) are not touched.
"""

import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["indirect_images", "correct_indirect", "INDIRECT_ITERATIONS", "INDIRECT_SPP"]

#: Steps of the indirect-light correction (scenes with interreflections only).
INDIRECT_ITERATIONS = 3
#: Samples per pixel of each of the two renders of the last step (the earlier steps get a quarter). Chosen by the
#: Monte Carlo variance of the indirect image against the capture's noise variance (a·m + b) on the painted vase's
#: stripes-2 capture (256×192, full well 8000 e⁻; benchmarks/RESULTS_textures.md, "The painted vase's command in
#: 60 s"): over the object's pixels 0.26 / 0.068 / 0.016 of it at 16 / 64 / 256 spp on average, but 4.3 / 1.1 /
#: 0.33 at the 99th percentile (the neck, where the vase lights itself): 256 keeps the worst pixels' added
#: variance at a third of the capture's own.
INDIRECT_SPP = 256


def _step_spp(step, last=True):
    return INDIRECT_SPP if last else max(INDIRECT_SPP // 4, 1)


def indirect_images(scenes, params, *, step=0, seed=0, last=True):
    """The interreflected light of ``params`` in each scene, for step ``step`` of the correction.

    Parameters
    ----------
    scenes : list of LoadedScene
    params : ModelParams
        Uniform, or with a :class:`~reflectfit.textures.ReflectanceTexture` (written to a temporary file for the
        renders when it has none; rendered through the ``spectral_bitmap`` plugin).
    step : int
        Step of the correction, which sets the seeds.
    last : bool
        Whether it is the correction's last step (:data:`INDIRECT_SPP` spp; otherwise a quarter of it).
    seed : int
        Base seed; scene c of step i renders with ``seed + 7 i + 1000 c``.

    Returns
    -------
    list of (array of shape (H, W, K), float64, or None)
        Per scene, :func:`reflectfit.forward.render_indirect` (``None`` where the integrator renders no
        interreflections).
    """
    from ..forward.render import render_indirect
    from ..forward.scene import interreflection_depth

    if not any(interreflection_depth(s) is not None for s in scenes):
        return [None] * len(scenes)
    spp = _step_spp(step, last)
    with tempfile.TemporaryDirectory(prefix="reflectfit-indirect-") as tmp:
        if getattr(params, "textured", False) and params.reflectance.path is None:
            import copy

            texture = copy.copy(params.reflectance)
            texture.write(Path(tmp) / "texture.exr")
            params = copy.copy(params)
            params.reflectance = texture
        return [render_indirect(s, params, spp=spp, seed=seed + 7 * step + 1000 * c) for c, s in enumerate(scenes)]


def correct_indirect(state, observed, scenes, refit, *, params_of, iterations=INDIRECT_ITERATIONS, seed=0,
                     select=None, timings=None, report=None):
    """Run the fixed point of the indirect-light correction (module docstring).

    Parameters
    ----------
    state
        The fit of the uncorrected ``observed`` values (whatever ``refit`` returns).
    observed : list of arrays
        Per scene, what was fitted: band values, (N_c, K) or (H, W, K).
    scenes : list of LoadedScene
    refit : callable
        ``refit(state, corrected, last)`` → the new state (warm-started from ``state``), fitted to ``corrected``
        (``observed`` minus the interreflected light of the current state); ``last`` is True on the final step.
    params_of : callable
        ``params_of(state)`` → its :class:`~reflectfit.params.ModelParams`, whose interreflected light is rendered.
    iterations : int
        Steps.
    seed : int
        Base seed of the renders (:func:`indirect_images`).
    select : callable, optional
        ``select(c, image)`` → the part of scene c's indirect image (H, W, K) that ``observed[c]`` holds (the fitted
        pixels' rows); default the whole image.
    timings : dict, optional
        ``timings["indirect"]`` accumulates the seconds of the renders.
    report : callable, optional
        ``report(step, iterations)`` before each step (progress).

    Returns
    -------
    (state, corrected, images, summary)
        The last state; the values it was fitted to (``observed`` itself when no step ran); the last indirect
        images (per scene, or ``None``); and a JSON-able summary ``{"iterations", "spp", "log"}``, the log holding
        per step the indirect light's share of the observed signal per scene and γ before and after.
    """
    corrected, images, log = list(observed), [None] * len(observed), []
    for it in range(int(iterations)):
        if report:
            report(it, int(iterations))
        t0 = time.perf_counter()
        params = params_of(state)
        images = indirect_images(scenes, params, step=it, seed=seed, last=it == int(iterations) - 1)
        corrected, share = [], []
        for c, (v, ind) in enumerate(zip(observed, images)):
            if ind is None:
                corrected.append(v)
                continue
            part = ind if select is None else select(c, ind)
            share.append(float(np.sum(part)) / max(float(np.sum(v)), 1e-300))
            corrected.append(v - part)
        if timings is not None:
            timings["indirect"] = timings.get("indirect", 0.0) + time.perf_counter() - t0
        state = refit(state, corrected, it == int(iterations) - 1)
        log.append({"iteration": it + 1, "indirect_share": share, "gamma_before": float(params.gamma),
                    "gamma_after": float(params_of(state).gamma)})
    return state, corrected, images, {"iterations": int(iterations), "spp": INDIRECT_SPP,
                                      "spp_earlier_steps": _step_spp(None, last=False), "log": log}
