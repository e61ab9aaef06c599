"""Colour images from spectral radiance (CIE 1931 2°, colour-science).

A colour render is a specfilm render whose three bands are the CIE 1931 2° colour-matching functions
(:func:`reflectfit.sensors.xyz_camera`), so each pixel holds X = ∫ L x̄ dλ, Y = ∫ L ȳ dλ, Z = ∫ L z̄ dλ.

Exposure of PNG output (documented convention): XYZ is divided by Y_white, the luminance a white Lambertian
surface (α S = 1/π) would have at the object's nearest point to the first point light, facing it:
Y_white = ∫ E ȳ dλ / (π d²). So a white diffuser lit head-on is sRGB white, darker body colours stay below 1 and
highlights may clip. No chromatic adaptation is applied (what a colorimetric camera without white balance would
record); sRGB encoding via :func:`colour.XYZ_to_sRGB` with the D65 white point.
"""

import numpy as np

__all__ = ["white_luminance", "xyz_to_srgb8", "write_png"]


def white_luminance(illuminant, distance):
    """Y of a white Lambertian surface facing a point light of radiant intensity ``illuminant`` (Spectrum) at
    ``distance`` (scene units): ∫ E ȳ dλ / (π d²)."""
    from .spectra import luminance

    return luminance(illuminant) / (np.pi * distance ** 2)


def xyz_to_srgb8(xyz, *, y_white):
    """8-bit sRGB (H, W, 3) from CIE XYZ (H, W, 3), exposure Y/y_white (see module docstring)."""
    import colour

    d65 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]
    scaled = np.asarray(xyz, float) / float(y_white)
    rgb = colour.XYZ_to_sRGB(scaled, illuminant=d65, chromatic_adaptation_transform=None)
    return (np.clip(np.nan_to_num(rgb), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def write_png(path, rgb8):
    """Write an 8-bit RGB array (H, W, 3) as PNG (atomically)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg

    from ._files import atomic_path

    with atomic_path(path) as tmp:
        mpimg.imsave(tmp, rgb8, format="png")


def band_to_xyz_matrix(camera):
    """The 3 × K matrix M that best maps band values to CIE XYZ, M c(λ) ≈ (x̄, ȳ, z̄)(λ) in least squares over
    the camera's wavelengths (a Luther–Ives fit). Used only to *display* a multi-band capture in colour."""
    from .sensors import xyz_camera

    cmf = xyz_camera()
    target = np.array([np.interp(camera.wavelengths_nm, cmf.wavelengths_nm, c, left=0, right=0)
                       for c in cmf.sensitivities])
    M, *_ = np.linalg.lstsq(camera.sensitivities.T, target.T, rcond=None)
    return M.T


__all__.append("band_to_xyz_matrix")
