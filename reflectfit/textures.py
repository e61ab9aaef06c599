"""Spatially varying body reflectance: the reflectance texture of a textured object (SPEC §7).

Defines :class:`ReflectanceTexture` — S(λ) per texel in the object's UV space, with the fraction of each texel
seen in the capture(s) — its file (``reflectance.exr``, read and written by
:mod:`reflectfit.plugins.spectral_bitmap_texture`), its place in params.json
(``"reflectance": {"texture": "reflectance.exr", "wavelengths": [...]}``, the path relative to params.json), its
Mitsuba XML (a ``spectral_bitmap`` texture), and :func:`texture_srgb`, the texture's colours as sRGB under an
illuminant.

A :class:`ReflectanceTexture` can stand where a uniform reflectance :class:`~reflectfit.spectra.Spectrum` is
expected for summaries: calling it gives the mean spectrum of the seen texels.
"""

import os
from pathlib import Path

import numpy as np

from .errors import InputError
from .spectra import Spectrum

__all__ = ["ReflectanceTexture", "texture_srgb", "texture_xyz", "reflectance_lab", "reflectance_delta_e00",
           "TEXTURE_WAVELENGTHS_NM", "DEFAULT_FILENAME"]

#: Wavelengths (nm) of the channels of a texture written by reflectfit: 400–700 nm every 10 nm (SPEC §7).
TEXTURE_WAVELENGTHS_NM = np.arange(400.0, 700.0 + 1e-9, 10.0)
#: File name of the texture next to params.json.
DEFAULT_FILENAME = "reflectance.exr"


class ReflectanceTexture:
    """S(λ) per texel of a W×H texture in Mitsuba's UV convention (SPEC §7).

    Parameters
    ----------
    wavelengths_nm : array of shape (C,)
        Wavelengths of the spectral samples (nm), strictly increasing.
    values : array of shape (H, W, C)
        Reflectance per texel (0..1); row 0 is v = 0.
    seen : array of shape (H, W), optional
        Fraction of each texel observed in the capture(s) (0..1); zeros when not given.
    path : str or Path, optional
        Where the texture's EXR file is (set by :meth:`write` and :meth:`read`).
    name : str
        Used in messages.
    """

    def __init__(self, wavelengths_nm, values, seen=None, *, path=None, name="reflectance texture"):
        wl = np.asarray(wavelengths_nm, float).ravel()
        v = np.asarray(values, np.float32)
        if v.ndim != 3 or v.shape[-1] != wl.size:
            raise InputError(f"{name}: values must have shape (H, W, {wl.size}), got {v.shape}")
        if wl.size < 2 or np.any(np.diff(wl) <= 0):
            raise InputError(f"{name}: needs at least two strictly increasing wavelengths")
        s = np.zeros(v.shape[:2], np.float32) if seen is None else np.asarray(seen, np.float32)
        if s.shape != v.shape[:2]:
            raise InputError(f"{name}: seen must have shape {v.shape[:2]}, got {s.shape}")
        self.wavelengths_nm, self.values, self.seen = wl, v, s
        self.path = None if path is None else Path(path)
        self.name = name

    # -- shape ---------------------------------------------------------------------------------------------
    @property
    def width(self):
        return int(self.values.shape[1])

    @property
    def height(self):
        return int(self.values.shape[0])

    def at(self, wavelengths_nm):
        """S at ``wavelengths_nm`` for every texel, array of shape (H, W, len(wavelengths_nm)) (linear
        interpolation, constant beyond the ends — as the plugin evaluates it)."""
        wl = np.asarray(wavelengths_nm, float).ravel()
        flat = self.values.reshape(-1, self.wavelengths_nm.size).astype(np.float64)
        idx = np.clip(np.searchsorted(self.wavelengths_nm, wl) - 1, 0, self.wavelengths_nm.size - 2)
        lo, hi = self.wavelengths_nm[idx], self.wavelengths_nm[idx + 1]
        t = np.clip((wl - lo) / (hi - lo), 0.0, 1.0)
        out = flat[:, idx] * (1 - t) + flat[:, idx + 1] * t
        return out.reshape(self.values.shape[:2] + (wl.size,))

    def mean_spectrum(self):
        """The mean spectrum of the seen texels weighted by ``seen`` (of all texels when none is seen)."""
        w = self.seen.astype(np.float64).ravel()
        if not np.any(w > 0):
            w = np.ones_like(w)
        flat = self.values.reshape(-1, self.wavelengths_nm.size).astype(np.float64)
        return Spectrum(self.wavelengths_nm, w @ flat / w.sum(), name=f"{self.name} (mean of seen texels)")

    def __call__(self, wavelengths_nm):
        """Values of :meth:`mean_spectrum` at ``wavelengths_nm`` (so that summaries of a uniform reflectance —
        plots, the body colour's mean — also work for a texture)."""
        return self.mean_spectrum()(wavelengths_nm)

    # -- files ---------------------------------------------------------------------------------------------
    def write(self, path):
        """Write the texture as a reflectance EXR at ``path`` (atomically) and remember the path."""
        from .plugins.spectral_bitmap_texture import write_reflectance_texture

        write_reflectance_texture(path, self.wavelengths_nm, self.values, self.seen)
        self.path = Path(path)
        return self.path

    @classmethod
    def read(cls, path, *, name=None):
        """Read a reflectance EXR (SPEC §7) or raise a one-line :class:`InputError`."""
        from .plugins.spectral_bitmap_texture import read_reflectance_texture

        wl, values, seen = read_reflectance_texture(path)
        if wl.size < 2:
            raise InputError(f"{path}: a reflectance texture needs at least two wavelength channels")
        return cls(wl, values, seen, path=path, name=name or str(path))

    def to_json(self, base_dir=None):
        """The params.json entry: ``{"texture": PATH, "wavelengths": [...]}``, PATH relative to ``base_dir`` (the
        folder of params.json) when given."""
        if self.path is None:
            raise ValueError("write the texture (ReflectanceTexture.write) before its params.json entry")
        p = str(self.path)
        if base_dir is not None:
            p = os.path.relpath(os.path.abspath(p), os.path.abspath(str(base_dir)))
        return {"texture": p, "wavelengths": [float(w) for w in self.wavelengths_nm]}

    @classmethod
    def from_json(cls, obj, *, base_dir=".", name="reflectance"):
        """Read the texture named by a params.json entry ``{"texture": PATH, "wavelengths": [...]}`` (PATH relative
        to ``base_dir``); the file's wavelengths must be the listed ones."""
        tex = obj.get("texture")
        if not isinstance(tex, str) or not tex:
            raise InputError(f"{name}: 'texture' must be the path of a reflectance EXR")
        path = Path(base_dir) / tex
        out = cls.read(path, name=f"{name} texture {tex}")
        listed = obj.get("wavelengths")
        if listed is not None:
            try:
                listed = np.asarray(listed, float).ravel()
            except (TypeError, ValueError):
                raise InputError(f"{name}: 'wavelengths' must be a list of numbers") from None
            if listed.shape != out.wavelengths_nm.shape or not np.allclose(listed, out.wavelengths_nm):
                raise InputError(f"{path}: its channels' wavelengths differ from the {listed.size} listed in "
                                 f"{name}")
        return out

    @classmethod
    def from_regions(cls, weights, spectra, wavelengths_nm=TEXTURE_WAVELENGTHS_NM, *, name="painted texture"):
        """A texture painted with R reflectances: ``weights`` (H, W, R), each texel's share of each (rows sum to
        1; fractional at soft boundaries), ``spectra`` (R, C) on ``wavelengths_nm``; every texel ``seen`` = 1."""
        w = np.asarray(weights, float)
        S = np.asarray(spectra, float)
        if w.ndim != 3 or S.ndim != 2 or w.shape[-1] != S.shape[0]:
            raise ValueError("weights (H, W, R) and spectra (R, C) do not match")
        return cls(wavelengths_nm, w @ S, np.ones(w.shape[:2]), name=name)

    def xml(self, name="reflectance"):
        """The Mitsuba XML ``<texture type="spectral_bitmap">`` element for this texture (absolute path)."""
        if self.path is None:
            raise ValueError("write the texture (ReflectanceTexture.write) before putting it in a scene")
        filename = str(Path(self.path).resolve()).replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")
        return (f'<texture type="spectral_bitmap" name="{name}">'
                f'<string name="filename" value="{filename}"/></texture>')

    def __repr__(self):
        return (f"ReflectanceTexture({self.name!r}, {self.width}×{self.height} texels, "
                f"{self.wavelengths_nm[0]:g}–{self.wavelengths_nm[-1]:g} nm, {self.wavelengths_nm.size} samples)")


def texture_xyz(texture, illuminant="D65"):
    """CIE XYZ (H, W, 3) of each texel's reflectance under ``illuminant`` (a colour-science name or a
    :class:`~reflectfit.spectra.Spectrum`), normalised so that a perfect white has Y = 1 (CIE 1931 2°)."""
    from .colorimetry import XYZ_on_grid
    from .spectra import named_illuminant

    wl = np.arange(380.0, 780.0 + 1e-9, 5.0)
    E = illuminant if isinstance(illuminant, Spectrum) else named_illuminant(illuminant)
    e = E(wl)
    white = XYZ_on_grid(e, wl)[1]
    # in blocks of rows, so that a large texture's spectra on the 5-nm grid are never all in memory at once
    H, W = texture.height, texture.width
    step = max(1, 65536 // max(W, 1))
    out = np.empty((H, W, 3))
    for y0 in range(0, H, step):
        rows = ReflectanceTexture(texture.wavelengths_nm, texture.values[y0:y0 + step], None)
        out[y0:y0 + step] = XYZ_on_grid(rows.at(wl), wl, illuminant=e) / white
    return out


def reflectance_lab(values, wavelengths_nm, illuminant="D65"):
    """CIE L*a*b* (N, 3) of reflectances ``values`` (N, C) on ``wavelengths_nm`` under ``illuminant`` (a
    colour-science name or a Spectrum; CIE 1931 2°), the reference white being a perfect reflector under it."""
    import colour

    tex = ReflectanceTexture(wavelengths_nm, np.asarray(values, float)[None, :, :], None)
    white = ReflectanceTexture(wavelengths_nm, np.ones((1, 1, len(wavelengths_nm))), None)
    white_xy = colour.XYZ_to_xy(texture_xyz(white, illuminant)[0, 0])
    return colour.XYZ_to_Lab(texture_xyz(tex, illuminant)[0], white_xy)


def reflectance_delta_e00(a, b, wavelengths_nm, illuminant="D65"):
    """CIEDE2000 (N,) between reflectances ``a`` and ``b`` (N, C) on ``wavelengths_nm`` under ``illuminant``."""
    import colour

    return np.asarray(colour.delta_E(reflectance_lab(a, wavelengths_nm, illuminant),
                                     reflectance_lab(b, wavelengths_nm, illuminant), method="CIE 2000"), float)


def texture_srgb(texture, illuminant="D65"):
    """8-bit sRGB (H, W, 3) of each texel's reflectance under ``illuminant`` (default CIE D65, the sRGB white, so
    no chromatic adaptation is needed): a reflectance of 1 everywhere is sRGB white."""
    import colour

    xyz = texture_xyz(texture, illuminant)
    d65 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]
    rgb = colour.XYZ_to_sRGB(xyz, illuminant=d65, chromatic_adaptation_transform=None)
    return (np.clip(np.nan_to_num(rgb), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
