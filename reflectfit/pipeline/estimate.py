"""The estimation pipeline: multi-band capture(s) of a known scene in, spectral Torrance–Sparrow parameters out.

Defines :class:`EstimateResult`, :func:`estimate`, :func:`load_inputs` and :class:`Progress`.

Stages (each result is kept on :class:`EstimateResult` so that tests can inspect it):

1. **scenes** — :func:`reflectfit.forward.load_scene` for every scene file (initial guesses of γ and n from the
   object's BSDF in the file);
2. **geometry** — :func:`.geometry.pixel_geometry`: the object's pixels, normals, view/light directions,
   distances and shadows by ray casting through the sensor;
3. **regions** — :mod:`.regions`: object / background / shadowed / saturated / masked, then highlight / matte;
   and, when asked for, the **band noise** of each capture, :class:`reflectfit.sensors.NoiseModel` (the
   sensor's, given its full well and read noise, or fitted to the capture's fitted pixels): its inverse
   variances weight stages 4 and 6, and so the covariance of x and y that stage 5 uses;
4. **geometric** — :func:`.geometric.fit_geometric`: γ (and n from several captures) by variable projection,
   with the band values x_k = α ∫E S c_k and y_k = β ∫E c_k (weighted least squares with a noise model);
5. **spectra** — E(λ) from y (:func:`reflectfit.spectral.illuminant.estimate_illuminant`: candidates compared
   by their evidence under the band noise of the geometric fit; or a given shape,
   :func:`reflectfit.spectral.illuminant.fixed_illuminant`), S(λ) and α from x
   (:func:`reflectfit.spectral.reflectance.estimate_reflectance`, over E's posterior), and their 68 % intervals;
   on a scene whose integrator renders interreflections (``path`` with ``max_depth`` > 2, e.g. scenes/vase.xml),
   4–5 are repeated :data:`INDIRECT_ITERATIONS` times on the captures minus the interreflected light of the
   current estimate (**indirect-light correction**, below);
6. **refine** — :func:`.refine.refine`: all parameters together by differentiable rendering.

Large captures
--------------
Stages 2–6 run on the capture averaged over b × b bins of pixels (:mod:`.binning`: exact under the box filter,
b chosen from the object's pixel count, finer bins when the highlight covers too few; b = 1 for small
captures); the saturated and masked pixels are found at full resolution first, and a bin holding one is never
fitted. :class:`EstimateResult` keeps the full-resolution captures and regions for the outputs beside the
binned ones the fit used.

Indirect-light correction
-------------------------
The model of stage 4 holds direct light from the point sources only. On a concave object the captured
light also holds interreflections, mostly body-coloured; fitted as they are, they go into x and y and pull γ
and the illuminant's colour (the numbers measured on scenes/vase.xml are in ``benchmarks/RESULTS_estimate.md``,
"The vase: interreflections and the indirect-light correction"). The correction is a fixed point
(:func:`.indirect.correct_indirect`, shared with the textured pipeline): render the current estimate through the
plugin with the scene's own integrator and with the same integrator at ``max_depth`` 2 (direct light only) with
the same seed (:func:`reflectfit.forward.render_indirect`), subtract the difference from the captures and redo
stages 4–5, :data:`INDIRECT_ITERATIONS` times. Scenes with the ``direct`` integrator are not touched.

Scale convention (SPEC §3: only α·S·E and β·E are seen)
-------------------------------------------------------
E(λ) is scaled to the CIE 1931 luminance ∫E ȳ dλ of the first scene file's point-emitter intensity (so a
calibrated intensity in the scene file gives absolute α and β; a placeholder gives a placeholder scale); S(λ)
has the level :func:`.reflectance.estimate_reflectance` gives it (0..1, max ≤ 1 over 400–700 nm); α and β
carry the rest. With one capture n is held at the scene file's value (``determined: false``).
"""

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..forward.scene import object_initial_guess, reference_luminance, scene_illuminant
from ..params import ModelParams
from ..spectra import GRID_NM, Spectrum, luminance
from .indirect import INDIRECT_ITERATIONS, INDIRECT_SPP, correct_indirect

__all__ = ["EstimateResult", "TexturedObject", "estimate", "load_inputs", "Progress", "STAGES", "INDIRECT_ITERATIONS",
           "INDIRECT_SPP", "LIGHT_NFEV", "LIGHT_CHECK_NFEV"]

#: Least-squares evaluations of the light-position fit (``refine_light``) and of the consistency check.
LIGHT_NFEV = 60
LIGHT_CHECK_NFEV = 12
STAGES = ("scenes", "geometry", "regions", "geometric", "spectra", "refine")


class TexturedObject(Exception):
    """Raised by :func:`estimate` with ``texture_check=True`` when the uniform fit's residual shows a body colour
    that varies over the surface (:mod:`.texture_decision`); ``evidence`` is the
    :class:`~.texture_decision.TextureEvidence`. The caller estimates a texture instead
    (:func:`reflectfit.pipeline.texture.estimate_texture`)."""

    def __init__(self, evidence):
        super().__init__(evidence.describe())
        self.evidence = evidence


class Progress:
    """Progress display on stderr, shown only when stderr is a terminal (or ``force``).

    Call ``progress(stage, fraction, message)``; ``fraction`` in 0..1 within the stage.
    """

    def __init__(self, stream=None, *, force=False):
        self.stream = stream or sys.stderr
        self.enabled = force or (hasattr(self.stream, "isatty") and self.stream.isatty())
        self._last = 0.0

    def __call__(self, stage, fraction, message=""):
        if not self.enabled:
            return
        now = time.monotonic()
        if fraction < 1.0 and now - self._last < 0.1:
            return
        self._last = now
        i = STAGES.index(stage) if stage in STAGES else 0
        width = 20
        filled = int(round(width * max(0.0, min(1.0, fraction))))
        line = (f"\rreflectfit estimate [{i + 1}/{len(STAGES)}] {stage:<9} [{'#' * filled}{'.' * (width - filled)}]"
                f" {message[:40]:<40}")
        self.stream.write(line)
        self._open = True
        if stage == STAGES[-1] and fraction >= 1.0:
            self.close()
        self.stream.flush()

    def close(self):
        """End the progress line (so that what is printed next starts on a line of its own)."""
        if self.enabled and getattr(self, "_open", False):
            self.stream.write("\n")
            self.stream.flush()
        self._open = False


@dataclass
class EstimateResult:
    """Everything the pipeline computed.

    Attributes
    ----------
    params : ModelParams
        The final estimate (with ``stderr``, ``determined`` and diagnostics in ``extra``).
    classical : ModelParams
        The estimate before the autodiff refinement.
    scenes : list of LoadedScene
        As loaded for estimation (the file's initial guesses on the object).
    captures : list of arrays of shape (H, W, K)
        At full resolution.
    geometry : list of PixelGeometry
        Of the fitted images (the bins when ``bin_factors`` > 1, see :mod:`.binning`).
    regions : list of Regions
        At full resolution (a bin's regions cover its b × b pixels; ``saturated`` and ``excluded`` per pixel).
    geometric : GeometricFit
    illuminant, reflectance : IlluminantEstimate or None, ReflectanceEstimate
    refinement : RefineResult or None
    timings : dict
        Wall-clock seconds per stage.
    warnings : list of str
        Things the report must say (no highlight, n undetermined, saturation guessed, …).
    bin_factors : list of int
        Per capture, the bin size b the fit ran on (1: every pixel; :mod:`.binning`).
    fit_scenes, fit_captures, fit_regions : lists
        The scenes (film b times coarser), captures (b × b block means) and regions the fit ran on; ``geometry``
        and the refinement belong to them. The same as ``scenes``, ``captures``, ``regions`` where b = 1.
    noise_models : list of NoiseModel
        Per capture, the band noise model of the values the fit ran on (of the b × b block means), that
        weighted the fits; empty when they were unweighted.
    """

    params: ModelParams
    classical: ModelParams
    scenes: list
    scene_paths: list
    camera: object
    captures: list
    geometry: list
    regions: list
    geometric: object
    illuminant: object
    reflectance: object
    refinement: object
    timings: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    capture_names: list = field(default_factory=list)
    bin_factors: list = None
    fit_scenes: list = None
    fit_captures: list = None
    fit_regions: list = None
    noise_models: list = field(default_factory=list)

    def __post_init__(self):
        if self.bin_factors is None:
            self.bin_factors = [1] * len(self.captures)
        if self.fit_scenes is None:
            self.fit_scenes = list(self.scenes)
        if self.fit_captures is None:
            self.fit_captures = list(self.captures)
        if self.fit_regions is None:
            self.fit_regions = list(self.regions)


def _rel_stderr(v, cov):
    """Relative standard error of ‖v‖ for v with covariance ``cov`` (delta method)."""
    norm = float(np.linalg.norm(v))
    if norm <= 0:
        return math.inf
    g = v / norm
    return math.sqrt(max(float(g @ cov @ g), 0.0)) / norm


def load_inputs(capture_paths, scene_paths, camera, *, with_valid=False):
    """Read and check captures against their scenes.

    Parameters
    ----------
    capture_paths : list of str
        Capture EXRs (SPEC §3; a ``valid`` channel, when present, marks usable pixels) or capture manifests
        (``.json``, SPEC §6: assembled from the camera's frames by :func:`reflectfit.sensors.frames.assemble`).
    scene_paths : list of str
    camera : Camera
    with_valid : bool
        Also return the per-capture masks of usable pixels.

    Returns
    -------
    (captures, scenes[, valid]): list of arrays (H, W, K) in the camera's band order, list of LoadedScene
    [, list of (H, W) bool arrays or ``None`` — False where the capture marks a pixel saturated or unusable].
    """
    from ..forward.scene import load_scene
    from ..sensors.frames import read_capture

    if len(capture_paths) != len(scene_paths):
        raise InputError(f"{len(capture_paths)} capture(s) but {len(scene_paths)} scene file(s): give one scene "
                         "per capture, in the same order")
    scenes = [load_scene(p, camera) for p in scene_paths]
    read = [read_capture(c, camera.band_names, expected_size=(s.width, s.height))
            for c, s in zip(capture_paths, scenes)]
    captures = [r[0] for r in read]
    if with_valid:
        return captures, scenes, [r[1] for r in read]
    return captures, scenes


def estimate(captures, scenes, camera, *, saturation=None, mask=None, valid=None, progress=None, subsamples=3,
             refine_iterations=None, refine_spp=None, seed=1, capture_names=None, illuminant_exclude=None,
             indirect_iterations=None, bin_factor=None, noise=None, illuminant=None, refine_light=False,
             check_light=True, texture_check=False):
    """Estimate the spectral Torrance–Sparrow parameters from one or several captures.

    Parameters
    ----------
    captures : list of arrays of shape (H, W, K)
        Band values (SPEC §2) in ``camera.band_names`` order, one per scene.
    scenes : list of str or LoadedScene
        Scene XML files (or already loaded scenes), one per capture, same object and camera.
    camera : reflectfit.sensors.Camera
    saturation : float, optional
        Saturation level (band units): pixels ≥ it in any band are never fitted. ``None``: a clipping plateau
        is looked for (and reported) — otherwise nothing is treated as saturated.
    mask : array of shape (H, W), bool, or list of them, optional
        True where fitting is allowed (the same mask for every capture, or one per capture).
    valid : list of (arrays of shape (H, W), bool, or None), optional
        Per capture, False where the capture itself marks a pixel unusable (an assembled capture's ``valid``
        channel: saturated in some band, or masked by the flat field); such pixels count as saturated.
    progress : callable or bool, optional
        ``progress(stage, fraction, message)``; ``None`` shows :class:`Progress` on a terminal; ``False`` none.
    subsamples : int
        s × s sub-pixel rays per pixel for the geometry (box filter).
    refine_iterations, refine_spp : int, optional
        Autodiff refinement iterations (0: skip) and spp (defaults of :mod:`.refine`).
    seed : int
        Seed of the refinement's renders.
    capture_names : list of str, optional
        Names for messages (file names).
    illuminant_exclude : iterable of str, optional
        Passed to :func:`reflectfit.spectral.illuminant.estimate_illuminant` as ``exclude`` (default: its own
        default).
    illuminant : Spectrum, optional
        The illuminant's relative SPD, when it is known (a spectroradiometer reading, a CIE name): its shape is
        used as given and only its scale is estimated (from the highlight if there is one; otherwise from the
        scene file's point-emitter luminance, the scale convention below).  This is how a matte object gets a
        correct S.
    indirect_iterations : int, optional
        Steps of the indirect-light correction of the classical fit on scenes whose integrator renders
        interreflections (default :data:`INDIRECT_ITERATIONS`; 0: none). No effect on other scenes.
    bin_factor : int, optional
        Fit on b × b blocks of pixels (b must divide the film's width and height; 1: every pixel at full
        resolution). ``None`` (default): chosen by the rules of :mod:`.binning` (b = 1 for small captures).
    noise : NoiseModel, list of NoiseModel, "capture" or None
        The band noise that weights the classical fit and the refinement's loss (inverse variance of the
        model's predicted values, after one unweighted fit): a :class:`reflectfit.sensors.NoiseModel` of the
        full-resolution capture (e.g. :meth:`~reflectfit.sensors.NoiseModel.from_sensor` of the sensor's full
        well and read noise; divided by b² on b × b bins), one per capture, ``"capture"`` (fitted to each
        capture's fitted pixels or bins, :meth:`~reflectfit.sensors.NoiseModel.from_capture`; unweighted, with a
        warning, when too few) or ``None`` (default: unweighted, which measured as accurate as the weighted
        fits or more on the noisy captures of ``benchmarks/bench_noise_weighting.py``, see
        ``benchmarks/RESULTS_estimate.md``).
    refine_light : bool
        Fit the position of every light (point, spot; an area lamp's centre) together with γ
        (:mod:`.light`), and use the fitted positions from then on (reported as ``light_positions`` with
        standard errors, SPEC §3).
    check_light : bool
        Without ``refine_light``: run the same fit briefly and warn when the capture's highlight is inconsistent
        with the stated light positions.
    texture_check : bool
        After the classical fit, test its residual for a body colour that varies over the surface
        (:func:`.texture_decision.texture_evidence`; recorded in the diagnostics either way) and raise
        :class:`TexturedObject` when it does, before the light check and the refinement (with ``refine_light`` a
        warning instead: the refined lights belong to the uniform estimate).

    Returns
    -------
    EstimateResult

    Raises
    ------
    TexturedObject
        With ``texture_check``, when the evidence says the object is textured.
    """
    if progress is None:
        progress = Progress()
    elif progress is False:
        progress = None
    try:
        return _estimate(captures, scenes, camera, saturation=saturation, mask=mask, valid=valid, progress=progress,
                         subsamples=subsamples, refine_iterations=refine_iterations, refine_spp=refine_spp,
                         seed=seed, capture_names=capture_names, illuminant_exclude=illuminant_exclude,
                         indirect_iterations=INDIRECT_ITERATIONS if indirect_iterations is None
                         else int(indirect_iterations), bin_factor=bin_factor, noise=noise,
                         illuminant=illuminant, refine_light=bool(refine_light), check_light=bool(check_light),
                         texture_check=bool(texture_check))
    finally:
        if hasattr(progress, "close"):
            progress.close()


def _estimate(captures, scenes, camera, *, saturation, mask, valid, progress, subsamples, refine_iterations,
              refine_spp, seed, capture_names, illuminant_exclude, indirect_iterations, bin_factor, noise, illuminant,
              refine_light, check_light, texture_check):
    """The body of :func:`estimate` (``progress`` already resolved to a callable or ``None``)."""
    from ..forward.scene import LoadedScene, interreflection_depth, load_scene, reload_with_params
    from . import refine as refine_mod
    from .geometric import ModelWeights
    from .geometry import pixel_geometry
    from .binning import bin_any, bin_image, binned_scene, refine_bin_factor, upsample
    from .offsets import dark_pixels, estimate_offset, offset_warning
    from .regions import base_regions, detect_saturation, mark_highlights

    def report(stage, frac, msg=""):
        if progress:
            progress(stage, frac, msg)

    timings, warnings = {}, []
    captures = [np.asarray(c, np.float64) for c in captures]
    if not captures:
        raise InputError("no capture given")
    if len(captures) != len(scenes):
        raise InputError(f"{len(captures)} capture(s) but {len(scenes)} scene(s)")
    names = list(capture_names) if capture_names else [f"capture {i + 1}" for i in range(len(captures))]

    # 1. scenes ---------------------------------------------------------------------------------------------
    t0 = time.perf_counter()
    report("scenes", 0.0, "loading")
    loaded = [s if isinstance(s, LoadedScene) else load_scene(s, camera) for s in scenes]
    paths = [s.path for s in loaded]
    for name, c, s in zip(names, captures, loaded):
        if c.ndim != 3 or c.shape[-1] != camera.num_bands:
            raise InputError(f"{name}: expected {camera.num_bands} bands ({', '.join(camera.band_names)}), "
                             f"got an array of shape {c.shape}")
        if c.shape[:2] != (s.height, s.width):
            raise InputError(f"{name}: image is {c.shape[1]}×{c.shape[0]} pixels but the scene's film is "
                             f"{s.width}×{s.height}")
        if not np.all(np.isfinite(c)):
            raise InputError(f"{name}: {int(np.count_nonzero(~np.isfinite(c).all(-1)))} pixel(s) are NaN or "
                             "infinite")
    report("scenes", 1.0)

    # bins (large captures, see .binning): the fit runs on b × b blocks of pixels, exact under the box filter ----
    masks = list(mask) if isinstance(mask, (list, tuple)) else [mask] * len(captures)
    if len(masks) != len(captures):
        raise InputError(f"{len(masks)} masks for {len(captures)} captures")
    for name, m, s in zip(names, masks, loaded):
        if m is not None and np.shape(m) != (s.height, s.width):
            raise InputError(f"{name}: the mask is {np.shape(m)[1]}×{np.shape(m)[0]} pixels but the scene's "
                             f"film is {s.width}×{s.height}")
    if saturation is None:
        guesses = [detect_saturation(c) for c in captures]
        guesses = [g for g in guesses if g is not None]
        if guesses:
            saturation = min(guesses)
            warnings.append(f"no --saturation given; a clipping plateau at {saturation:.6g} was found and pixels "
                            "at or above it are not fitted")
    valids = list(valid) if valid is not None else [None] * len(captures)
    if len(valids) != len(captures):
        raise InputError(f"{len(valids)} valid masks for {len(captures)} captures")
    for name, v, s in zip(names, valids, loaded):
        if v is not None and np.shape(v) != (s.height, s.width):
            raise InputError(f"{name}: the valid mask is {np.shape(v)[1]}×{np.shape(v)[0]} pixels but the scene's "
                             f"film is {s.width}×{s.height}")
    # saturated and masked pixels at full resolution: a bin holding one of them is never fitted; a capture's own
    # `valid` mask (an assembled capture: saturated in some frame, or masked by the flat field) counts as saturated
    saturated_full = [np.any(c >= float(saturation) * (1.0 - 1e-5), axis=-1) if saturation is not None
                      else np.zeros(c.shape[:2], bool) for c in captures]
    saturated_full = [s if v is None else (s | ~np.asarray(v, bool)) for s, v in zip(saturated_full, valids)]
    excluded_full = [np.zeros(c.shape[:2], bool) if m is None else ~np.asarray(m, bool)
                     for c, m in zip(captures, masks)]
    factors = _bin_factors(loaded, bin_factor, names, warnings)
    timings["scenes"] = time.perf_counter() - t0

    def fit_at(factors):
        """Stages 2–5 on the captures binned by ``factors`` (one per capture)."""
        fit_scenes = [binned_scene(s, b) for s, b in zip(loaded, factors)]
        fit_captures = [bin_image(c, b) for c, b in zip(captures, factors)]
        # 2. geometry ---------------------------------------------------------------------------------------
        t0 = time.perf_counter()
        geometry = []
        for i, s in enumerate(fit_scenes):
            report("geometry", i / len(fit_scenes), f"ray casting {names[i]}")
            geometry.append(pixel_geometry(s, subsamples=subsamples))
        timings["geometry"] = timings.get("geometry", 0.0) + time.perf_counter() - t0

        # 3. regions ----------------------------------------------------------------------------------------
        t0 = time.perf_counter()
        report("regions", 0.0)
        regions = []
        for g, c, b, sat, exc in zip(geometry, fit_captures, factors, saturated_full, excluded_full):
            r = base_regions(g, c)
            r.saturated, r.excluded, r.saturation = bin_any(sat, b), bin_any(exc, b), saturation
            r.fitted = r.fitted & ~r.saturated & ~r.excluded
            regions.append(r)
        for name, c, r, b, sat in zip(names, fit_captures, regions, factors, saturated_full):
            obj_values = c[r.object]
            if obj_values.size == 0 or float(np.max(obj_values)) <= 0.0:
                raise InputError(f"{name}: the capture is black where the object is (all object pixels ≤ 0)")
            if not r.fitted.any():
                why = [f"{int(np.count_nonzero(m & r.object))} {label}"
                       for m, label in ((r.saturated, "saturated"), (r.shadowed, "in shadow"),
                                        (r.excluded, "masked out")) if np.any(m & r.object)]
                unit = "object pixels" if b == 1 else f"object bins of {b}×{b} pixels"
                raise InputError(f"{name}: no object pixel can be fitted ({', '.join(why)} of "
                                 f"{int(r.object.sum())} {unit})")
        # offsets (a black level left in, ambient light): from the pixels the scene predicts dark (.offsets), read
        # at full resolution (the mean of a bin of pixels clipped at zero is not zero)
        offsets = []
        for c, (s, r, b) in enumerate(zip(fit_scenes, regions, factors)):
            dark, sources = dark_pixels(s, r, interreflecting=interreflection_depth(s) is not None)
            off = estimate_offset(captures[c], upsample(dark, b), upsample(r.object & ~r.saturated, b),
                                  sources=sources)
            offsets.append(off)
            if off is not None and off.significant:
                fit_captures[c] = fit_captures[c] - off.offset[None, None, :]
        noise_models = _noise_models(noise, fit_captures, regions, factors, names, warnings)
        timings["regions"] = timings.get("regions", 0.0) + time.perf_counter() - t0

        # 4.–5. geometric fit and spectra (with the indirect-light correction on interreflecting scenes) ------
        rows = [r.rows(g) for r, g in zip(regions, geometry)]
        weights = [ModelWeights(g, rr) for g, rr in zip(geometry, rows)]
        values = [c[g.pixels[rr, 0], g.pixels[rr, 1]] for c, g, rr in zip(fit_captures, geometry, rows)]
        if all(np.all(w.body() <= 0) for w in weights):
            raise InputError(f"{names[0]}: no fitted pixel is lit by a point light")
        stage = dict(weights=weights, camera=camera, loaded=fit_scenes, names=names, gamma0=gamma0, n0=n0,
                     lum_ref=lum_ref, illuminant_exclude=illuminant_exclude, given_illuminant=illuminant,
                     saturation=saturation, regions=regions,
                     paths=paths, timings=timings, report=report)
        interreflecting = [interreflection_depth(s) is not None for s in fit_scenes]
        evidence = []

        def check(values):
            """Uniform or textured (texture_check): on the geometric fit, before the spectra are estimated."""
            def run(fit):
                from .texture_decision import texture_evidence

                ev = texture_evidence(values, fit, geometry, rows, [c.shape for c in fit_captures])
                evidence[:] = [ev]
                if ev.textured and not refine_light:
                    raise TexturedObject(ev)
            return run if texture_check else None

        # on an interreflecting scene the check waits for the values corrected for the indirect light (a
        # concavity's interreflected light has another colour)
        last_check = any(interreflecting) and indirect_iterations > 0
        fit, ill, refl, classical = _classical(values, check=None if last_check else check(values), **stage)
        fitted_values = values        # what the classical fit saw (the captures minus interreflections, if any)
        variances = None
        if noise_models is not None:
            # weighted least squares with the variances of the model's predicted values (not of the noisy values
            # themselves, whose weights would follow their own noise): one reweighted refit, warm-started
            noise_sd = [np.sqrt(nm.variance(fit.predicted(c))) for c, nm in enumerate(noise_models)]
            stage["noise_sd"] = noise_sd
            fit, ill, refl, classical = _classical(values, start=fit, **stage)
            variances = []
            for sd, c, g, rr in zip(noise_sd, fit_captures, geometry, rows):
                v = np.ones_like(c)
                v[g.pixels[rr, 0], g.pixels[rr, 1]] = sd ** 2
                variances.append(v)
        if any(interreflecting) and indirect_iterations > 0:
            # the classical model holds direct light only: subtract the interreflected light of the current
            # estimate from the captures and fit again, a fixed point (.indirect)
            def refit(st, corrected, last):                # warm-started from the previous step's fit
                return _classical(corrected, start=st[0], check=check(corrected) if last else None, **stage)

            def select(c, image):                              # the fitted pixels' rows of scene c's image
                return image[geometry[c].pixels[rows[c], 0], geometry[c].pixels[rows[c], 1]]

            state, fitted_values, _, summary = correct_indirect(
                (fit, ill, refl, classical), values, fit_scenes, refit, params_of=lambda st: st[3],
                iterations=indirect_iterations, seed=seed, select=select, timings=timings,
                report=lambda it, n: report("geometric", 0.0, f"indirect light {it + 1}/{n}"))
            fit, ill, refl, classical = state
            classical.extra["diagnostics"]["indirect_correction"] = summary
        return dict(fit_scenes=fit_scenes, fit_captures=fit_captures, geometry=geometry, regions=regions,
                    rows=rows, fit=fit, ill=ill, refl=refl, classical=classical, offsets=offsets,
                    values=fitted_values, noise_models=noise_models, variances=variances,
                    evidence=evidence[0] if evidence else None)

    gamma0, n0 = object_initial_guess(loaded[0])
    lum_ref = reference_luminance(loaded[0])
    st = fit_at(factors)
    # a highlight covering too few bins is resolved by finer bins (rule 2 of .binning)
    finer = factors if bin_factor is not None else [
        refine_bin_factor(s.width, s.height, b, int(np.count_nonzero(hl)))
        for s, b, hl in zip(loaded, factors, st["fit"].highlight)]
    if finer != factors:
        factors = finer
        st = fit_at(factors)

    # light positions: refined with refine_light (then stages 2–5 again with the lights moved), else checked ---
    light_fit, light_fit_seconds = None, 0.0
    if (refine_light or check_light) and st["fit"].determined["gamma"]:
        from .light import fit_light_positions

        t0 = time.perf_counter()
        report("geometric", 0.5, "light positions")
        # after the indirect-light correction, so that interreflections are not read as a displaced light
        light_fit = fit_light_positions(st["fit_scenes"], st["geometry"], st["rows"], st["values"],
                                        gamma_rad=st["fit"].gamma_rad, n=st["fit"].n, interface=st["fit"].interface,
                                        max_nfev=LIGHT_NFEV if refine_light else LIGHT_CHECK_NFEV)
        light_fit_seconds = time.perf_counter() - t0
        timings["geometric"] = timings.get("geometric", 0.0) + light_fit_seconds     # part of stage 4
        if refine_light:
            loaded = [reload_with_params(s, None, light_positions=p) for s, p in zip(loaded, light_fit.positions)]
            st = fit_at(factors)
        elif not light_fit.consistent:
            worst = max(float(np.max(s)) for s in light_fit.shift_fraction)
            warnings.append(f"the highlight does not fit the stated light position(s): the fit's residual drops "
                            f"{100 * (1 - light_fit.rss_fitted / light_fit.rss_stated):.0f} % with a light moved by "
                            f"{100 * worst:.1f} % of its distance; measure the light again or run with "
                            "--refine-light")
    elif refine_light:
        warnings.append("--refine-light: no highlight is visible, so the light positions cannot be refined; the "
                        "stated ones are used")
    fit, ill, refl, classical = st["fit"], st["ill"], st["refl"], st["classical"]
    offsets = st["offsets"]
    for c, (name, off) in enumerate(zip(names, offsets)):
        if off is not None and off.significant:
            captures[c] = captures[c] - off.offset[None, None, :]
            warnings.append(offset_warning(name, off))
    classical.extra["diagnostics"]["offsets"] = [None if o is None else o.to_json() for o in offsets]
    classical.extra["diagnostics"]["light_fit"] = None if light_fit is None else dict(
        light_fit.to_json(), applied=bool(refine_light), seconds=float(light_fit_seconds))
    classical.extra["light_positions"] = [[float(v) for v in p] for p in loaded[0].light_positions]
    if refine_light and light_fit is not None:
        # area lamps stay where their shapes are (their centre is not moved): no standard error for them
        classical.stderr["light_positions"] = [
            [float(v) for v in p] if info["kind"] != "area" else [math.nan] * 3
            for p, info in zip(light_fit.stderr[0], loaded[0].lights)]
    fit_scenes, fit_captures, geometry, regions = st["fit_scenes"], st["fit_captures"], st["geometry"], st["regions"]
    classical.extra["diagnostics"]["bin_factor"] = [int(b) for b in factors]
    if st["evidence"] is not None:
        classical.extra["diagnostics"]["texture_evidence"] = st["evidence"].to_json()
        if st["evidence"].textured:          # only with refine_light: otherwise TexturedObject was raised
            warnings.append("the body colour varies over the surface (" + st["evidence"].describe() + "), but "
                            "--refine-light asks for one reflectance; run without it for a reflectance texture")
    for name, r, b, sat in zip(names, regions, factors, saturated_full):
        sat_obj = int(np.count_nonzero(sat & upsample(r.object, b)))
        if sat_obj:
            warnings.append(f"{name}: {sat_obj} saturated object pixel(s) are not fitted")
    warnings.extend(fit.warnings)
    for r, g, rr, hl in zip(regions, geometry, st["rows"], fit.highlight):
        mark_highlights(r, g, rr, hl)
    determined = dict(classical.determined)

    # 6. refinement -----------------------------------------------------------------------------------------
    t0 = time.perf_counter()
    iters = refine_mod.DEFAULT_ITERATIONS if refine_iterations is None else int(refine_iterations)
    spp = refine_mod.DEFAULT_SPP if refine_spp is None else int(refine_spp)
    report("refine", 0.0, "rendering")
    ref = refine_mod.refine(fit_scenes, fit_captures, [r.fitted for r in regions], camera, classical,
                            fit_n=determined["n"], hold=[k for k in ("beta", "gamma") if not determined[k]],
                            iterations=iters, spp=spp, seed=seed,
                            progress=lambda f, m: report("refine", f, m), noise_variances=st["variances"])
    final = ref.params
    final.extra = dict(classical.extra)
    _recentre_intervals(final, classical)
    final.extra["diagnostics"] = dict(classical.extra["diagnostics"], refinement={
        "iterations": ref.iterations, "spp": ref.spp, "accepted": bool(ref.accepted),
        "initial_check_loss": float(ref.initial_check_loss), "final_check_loss": float(ref.final_check_loss)})
    if not determined["gamma"]:
        final.gamma = classical.gamma
    if not determined["n"]:
        final.n = classical.n
    # refinement moves α and β by at most a few per cent; scale the classical standard errors with them
    final.stderr = dict(classical.stderr)
    for k in ("alpha", "beta"):
        base = getattr(classical, k)
        if base > 0 and math.isfinite(final.stderr[k]):
            final.stderr[k] = final.stderr[k] * getattr(final, k) / base
    final.determined = dict(determined)
    timings["refine"] = time.perf_counter() - t0
    report("refine", 1.0, "done")

    full_regions = [_full_regions(r, b, sat, exc) for r, b, sat, exc in
                    zip(regions, factors, saturated_full, excluded_full)]
    return EstimateResult(params=final, classical=classical, scenes=loaded, scene_paths=paths, camera=camera,
                          captures=captures, geometry=geometry, regions=full_regions, geometric=fit, illuminant=ill,
                          reflectance=refl, refinement=ref, timings=timings, warnings=warnings,
                          capture_names=names, bin_factors=list(factors), fit_scenes=fit_scenes,
                          fit_captures=fit_captures, fit_regions=regions, noise_models=st["noise_models"] or [])


def _bin_factors(loaded, bin_factor, names, warnings):
    """Per capture, the bin size b to fit on: ``bin_factor`` when given (checked), else rule 1 of
    :mod:`.binning` (b = 1 where binning would not be exact)."""
    from .binning import binnable, choose_bin_factor, common_divisors, object_pixel_count

    out = []
    for name, s in zip(names, loaded):
        if bin_factor is not None:
            b = int(bin_factor)
            if b < 1 or s.width % b or s.height % b:
                raise InputError(f"{name}: bin size {bin_factor} does not divide the film ({s.width}×{s.height}); "
                                 f"possible: {', '.join(map(str, common_divisors(s.width, s.height)))}")
            if b > 1 and binnable(s) is not None:
                raise InputError(f"{s.path}: cannot fit on bins: {binnable(s)}")
            out.append(b)
            continue
        b = choose_bin_factor(s.width, s.height, object_pixel_count(s))
        reason = binnable(s) if b > 1 else None
        if reason is not None:
            warnings.append(f"{name}: fitted at full resolution ({s.width}×{s.height}, slow) because {reason}")
            b = 1
        out.append(b)
    return out


def _full_regions(r, b, saturated, excluded):
    """Regions at full resolution from those of the b × b bins (each bin's value over its pixels); saturated and
    excluded pixels as they are."""
    from dataclasses import replace

    from .binning import upsample

    if b == 1:
        return r
    up = {name: (None if getattr(r, name) is None else upsample(getattr(r, name), b))
          for name in ("object", "edge", "background", "shadowed", "fitted", "shadow_edge", "highlight", "matte")}
    return replace(r, saturated=np.asarray(saturated, bool), excluded=np.asarray(excluded, bool), **up)


def _classical(values, *, weights, camera, loaded, names, gamma0, n0, lum_ref, illuminant_exclude, saturation,
               regions, paths, timings, report, start=None, noise_sd=None, given_illuminant=None, check=None):
    """Stages 4 (geometric fit) and 5 (spectra) on the fitted pixels' band ``values`` (one array per capture).

    ``check(fit)``, when given, runs on the geometric fit before the spectra (estimate's texture_check).
    Returns (GeometricFit, IlluminantEstimate or None, ReflectanceEstimate, ModelParams); the warnings of the
    geometric fit stay on it; timings accumulate (the stages run again for the indirect-light correction).
    """
    from ..spectral.illuminant import estimate_illuminant, fixed_illuminant
    from ..spectral.reflectance import estimate_reflectance
    from .geometric import fit_geometric

    warnings = []
    t0 = time.perf_counter()
    fit = fit_geometric(weights, values, gamma0=gamma0, n0=n0, start=start, noise_sd=noise_sd,
                        progress=lambda f, m: report("geometric", f, m))
    timings["geometric"] = timings.get("geometric", 0.0) + time.perf_counter() - t0
    report("geometric", 1.0, f"γ = {fit.gamma_rad:.4g} rad")
    if check is not None:
        check(fit)                        # may raise TexturedObject (estimate's texture_check)

    t0 = time.perf_counter()
    report("spectra", 0.0, "illuminant")
    x, y = fit.x, fit.y                    # ≥ 0: the fit's linear part is non-negative least squares
    if not np.any(x > 0):
        raise InputError(f"{names[0]}: the fit finds no body reflection (all x_k ≤ 0); the capture does not "
                         "look like the scene")
    sd_x = np.sqrt(np.maximum(np.diag(fit.cov_block("x")), 0.0))
    sd_y = np.sqrt(np.maximum(np.diag(fit.cov_block("y")), 0.0))
    ill = None
    illuminant_determined = bool(fit.determined["beta"] and np.any(y > 0))
    if given_illuminant is not None:
        # the illuminant's shape is given: only its scale is estimated (from the highlight if there is one)
        ill = fixed_illuminant(given_illuminant, camera, y if illuminant_determined else None, noise=sd_y)
        s = lum_ref / max(luminance(ill.spectrum), 1e-300)
        E = ill.spectrum.scaled(s)
        beta = 1.0 / s if illuminant_determined else 0.0
        source = "given"
        if not illuminant_determined:
            fit.warnings.append("no highlight: β = 0 and the given illuminant's scale is the scene file's "
                                "point-emitter luminance")
        elif not ill.explained:
            fit.warnings.append("the given illuminant does not explain the highlight's band values (χ² per band "
                                + ", ".join(f"{c:.3g}" for c in ill.chi2) + ")")
    elif illuminant_determined:
        kw = {} if illuminant_exclude is None else {"exclude": tuple(illuminant_exclude)}
        ill = estimate_illuminant(y, camera, noise=sd_y, **kw)
        E_y = ill.spectrum.on_grid(GRID_NM)
        s = lum_ref / max(luminance(E_y), 1e-300)
        E = E_y.scaled(s)
        beta = 1.0 / s
        source = "estimated"
        if not ill.explained:
            fit.warnings.append("no illuminant candidate explains the highlight's band values within their noise "
                                "(χ² per band " + ", ".join(f"{c:.3g}" for c in ill.chi2) + ")")
    else:
        # no highlight: the illuminant's colour is not seen; the scene file's intensity is assumed
        E = scene_illuminant(loaded[0])
        s = 1.0
        beta = 0.0
        source = "assumed"
        fit.warnings.append("the illuminant's spectrum is not determined (no highlight): the scene file's "
                            "point-emitter intensity is assumed, and β = 0; give its spectrum with --illuminant "
                            "for a correct S")
    report("spectra", 0.5, "reflectance")
    e_samples = None if ill is None or ill.samples is None else ill.samples * s
    refl = estimate_reflectance(x, E, camera, noise=sd_x, illuminant_samples=e_samples)
    alpha = float(refl.scale)
    stderr = {"alpha": alpha * _rel_stderr(fit.x, fit.cov_block("x")),
              "beta": beta * _rel_stderr(fit.y, fit.cov_block("y")) if fit.determined["beta"] else math.nan,
              "gamma": fit.stderr_gamma if fit.determined["gamma"] else math.nan,
              "n": fit.stderr_n if fit.determined["n"] else math.nan}
    determined = {"alpha": True, "beta": bool(fit.determined["beta"]), "gamma": bool(fit.determined["gamma"]),
                  "n": bool(fit.determined["n"])}
    S_lo, S_hi = refl.interval()
    if e_samples is not None:
        E_lo, E_hi = (b * s for b in ill.interval())
    else:
        E_lo = E_hi = E(GRID_NM)
    wl = [float(w) for w in GRID_NM]
    extra = {"reflectance_interval": {"wavelengths": wl, "lower": [float(v) for v in S_lo],
                                      "upper": [float(v) for v in S_hi]},
             "illuminant_interval": {"wavelengths": wl, "lower": [float(v) for v in E_lo],
                                     "upper": [float(v) for v in E_hi]},
             "spectra_source": {"illuminant": source, "reflectance": "estimated"},
             "diagnostics": {
        "convention": "E scaled to the CIE luminance of the scene file's point-emitter intensity; S level from "
                      "the reflectance estimator (max <= 1 over 400-700 nm); alpha, beta carry the rest",
        "gamma_assumed_rad": float(gamma0), "n_assumed": float(n0),
        "illuminant_determined": illuminant_determined,
        "illuminant_family": ill.family if ill else None,
        "illuminant_parameters": _jsonable(ill.parameters) if ill else None,
        "illuminant_band_residual": float(ill.residual) if ill else None,
        "illuminant_chi2_per_band": [float(c) for c in ill.chi2] if ill is not None and ill.chi2 is not None
        else None,
        "illuminant_explained": bool(ill.explained) if ill is not None and ill.chi2 is not None else None,
        "illuminant_posterior": [[n, float(p)] for n, p in ill.posterior[:5]] if ill else None,
        "reflectance_band_residual": float(refl.residual),
        "band_values_x": [float(v) for v in fit.x], "band_values_y": [float(v) for v in fit.y],
        "geometric_rms": float(fit.rms), "residual_sigma": float(fit.sigma),
        "theta_q_span_deg": float(fit.theta_q_span_deg),
        "saturation": None if saturation is None else float(saturation),
        "regions": [r.counts() for r in regions],
        "captures": names, "scenes": paths,
        "noise_weighted": noise_sd is not None,
    }}
    classical = ModelParams(alpha=alpha, beta=float(beta), gamma=float(fit.gamma_rad), n=float(fit.n),
                            reflectance=Spectrum(GRID_NM, refl.spectrum(GRID_NM), name="estimated reflectance"),
                            illuminant=Spectrum(GRID_NM, E(GRID_NM), name="estimated illuminant"),
                            stderr=stderr, determined=determined, extra=extra)
    timings["spectra"] = timings.get("spectra", 0.0) + time.perf_counter() - t0
    report("spectra", 1.0)
    return fit, ill, refl, classical


def _recentre_intervals(final, classical):
    """Carry the classical stage's 68 % intervals of S and E over to the refined spectra: each bound is scaled by
    final(λ) / classical(λ) (the refinement moves the spectra by a smooth factor; the relative width is kept),
    and widened where needed to contain the final value."""
    for key, name in (("reflectance_interval", "reflectance"), ("illuminant_interval", "illuminant")):
        iv = final.extra.get(key)
        if not iv:
            continue
        wl = np.asarray(iv["wavelengths"], float)
        c, f = getattr(classical, name)(wl), getattr(final, name)(wl)
        ratio = np.where(c > 0, f / np.where(c > 0, c, 1.0), 1.0)
        lo = np.minimum(np.asarray(iv["lower"], float) * ratio, f)
        hi = np.maximum(np.asarray(iv["upper"], float) * ratio, f)
        final.extra[key] = {"wavelengths": [float(w) for w in wl], "lower": [float(v) for v in lo],
                            "upper": [float(v) for v in hi]}


def _noise_models(noise, captures, regions, factors, names, warnings):
    """One NoiseModel per (binned) capture from ``estimate``'s ``noise`` argument, or ``None`` (unweighted)."""
    from ..sensors import NoiseModel

    if noise is None or noise is False:
        return None
    if isinstance(noise, NoiseModel):
        noise = [noise] * len(captures)
    if isinstance(noise, (list, tuple)):
        if len(noise) != len(captures) or not all(isinstance(n, NoiseModel) for n in noise):
            raise InputError(f"noise: expected one NoiseModel per capture ({len(captures)})")
        return [n.binned(b) for n, b in zip(noise, factors)]
    if noise != "capture":
        raise InputError(f"noise: expected a NoiseModel, 'capture' or None, got {noise!r}")
    models = [NoiseModel.from_capture(c, r.fitted) for c, r in zip(captures, regions)]
    if any(m is None for m in models):
        bad = [n for n, m in zip(names, models) if m is None]
        msg = f"{', '.join(bad)}: too few fitted pixels to estimate the band noise; the fits are unweighted"
        if msg not in warnings:
            warnings.append(msg)
        return None
    return models


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    return obj
