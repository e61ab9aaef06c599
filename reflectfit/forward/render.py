"""Images from parameters: band renders, the indirect light, CIE XYZ and sRGB renders of a scene (SPEC §4).

Defines :func:`render_bands` (a loaded scene through its camera's specfilm), :func:`render_indirect` (the
interreflected part of a render), :func:`illuminant_for` (an illuminant scaled to the parameters' luminance),
:func:`render_bands_for`, :func:`render_xyz_for` and :func:`render_png_for` (parameters in a scene file, as bands,
XYZ or an sRGB PNG). Every image is made by ``mi.render`` through the ``torrance_sparrow`` plugin; the exposure
convention of the colour images is :mod:`reflectfit.colorimetry`'s.
"""

import numpy as np

from ..errors import InputError
from .scene import (DIRECT_DEPTH, distance_to_object, interreflection_depth, load_scene, reload_with_params,
                    to_band_array)

__all__ = ["render_bands", "render_indirect", "illuminant_for", "render_bands_for", "render_xyz_for",
           "render_png_for"]


def render_bands(loaded, *, spp=64, seed=0, params=None):
    """Render a scene through its camera.

    Parameters
    ----------
    loaded : LoadedScene
    spp : int
        Samples per pixel.
    seed : int
        Seed of the render's sampler.
    params : mitsuba.SceneParameters, optional
        Parameters to render with (as ``mi.render`` takes them, for differentiation).

    Returns
    -------
    array of shape (H, W, K), float32
        Band values (SPEC §2 units) in the camera's band order.
    """
    import mitsuba as mi

    image = mi.render(loaded.scene, params=params, spp=int(spp), seed=int(seed))
    return to_band_array(loaded, image).astype(np.float32)


def render_indirect(loaded, params, *, spp=64, seed=0):
    """The interreflected part of the scene's render with ``params``: the render with the scene's own integrator
    minus the same integrator limited to ``max_depth`` 2 (direct light only), both with the same seed, as a band
    image (H, W, K) in the camera's band order (float64), or ``None`` when the integrator renders no
    interreflections (:func:`~reflectfit.forward.scene.interreflection_depth`).

    With the same seed the two renders draw the same samples for the first path vertex (the direct light), so
    their difference holds only the Monte Carlo noise of the indirect light itself (checked by
    ``tests/test_pipeline_estimate.py::test_render_indirect_is_the_interreflected_light``).
    """
    if interreflection_depth(loaded) is None:
        return None
    full = render_bands(reload_with_params(loaded, params), spp=spp, seed=seed)
    direct = render_bands(reload_with_params(loaded, params, max_depth=DIRECT_DEPTH), spp=spp, seed=seed)
    return full.astype(np.float64) - direct.astype(np.float64)


def illuminant_for(params, illuminant=None):
    """The radiant intensity to render with: ``params.illuminant``, or the SPD ``illuminant`` (Spectrum, file
    path or name) scaled to the same CIE 1931 luminance ∫E ȳ dλ (SPEC §4)."""
    from ..spectra import Spectrum, luminance, resolve_illuminant

    if illuminant is None:
        return params.illuminant
    spd = illuminant if isinstance(illuminant, Spectrum) else resolve_illuminant(illuminant)
    target, own = luminance(params.illuminant), luminance(spd)
    if own <= 0:
        raise InputError(f"illuminant '{spd.name}': zero luminance, cannot scale it")
    return spd.scaled(target / own)


def render_bands_for(params, scene_path, camera, *, illuminant=None, spp=256, seed=0):
    """Band image (H, W, K) of ``params`` in ``scene_path`` through ``camera``, and the loaded scene.

    ``illuminant`` (Spectrum, file or name) replaces ``params.illuminant`` at the same luminance
    (:func:`illuminant_for`).
    """
    loaded = load_scene(scene_path, camera, params, illuminant=illuminant_for(params, illuminant))
    return render_bands(loaded, spp=spp, seed=seed), loaded


def render_xyz_for(params, scene_path, *, illuminant=None, spp=256, seed=0):
    """CIE XYZ image (H, W, 3) of the spectral radiance, and the white luminance used for PNG exposure
    (:func:`reflectfit.colorimetry.white_luminance` at the object's nearest point to the first light)."""
    from ..colorimetry import white_luminance
    from ..sensors import xyz_camera

    E = illuminant_for(params, illuminant)
    loaded = load_scene(scene_path, xyz_camera(), params, illuminant=E)
    xyz = render_bands(loaded, spp=spp, seed=seed)
    return xyz, white_luminance(E, distance_to_object(loaded))


def render_png_for(path, params, scene_path, *, illuminant=None, spp=256, seed=0, exposure=1.0):
    """Render and write an sRGB PNG at ``path`` (exposure multiplier ``exposure``); returns the XYZ image."""
    from ..colorimetry import write_png, xyz_to_srgb8

    xyz, y_white = render_xyz_for(params, scene_path, illuminant=illuminant, spp=spp, seed=seed)
    write_png(path, xyz_to_srgb8(xyz, y_white=y_white / exposure))
    return xyz
