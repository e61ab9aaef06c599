"""The spectral texture ``spectral_bitmap``: a body reflectance S(λ) that varies over the surface (SPEC §7).

A reflectance texture is an OpenEXR file with one float channel per wavelength, ``S400``, ``S410``, … (any
strictly increasing, evenly spaced list of wavelengths in nm) and a channel ``seen`` ∈ [0, 1] (the fraction of
the texel observed in the capture(s) it was estimated from; the plugin ignores it). Texel (x, y) of a W×H image
covers u ∈ [x/W, (x+1)/W], v ∈ [y/H, (y+1)/H] — the UV convention of Mitsuba's own ``bitmap`` texture (row 0 of
the file at v = 0), with its bilinear filter (texel centres at ((x + ½)/W, (y + ½)/H)) and wrap modes.

At a surface interaction the texture returns, for each of the ray's wavelengths, S(λ) interpolated bilinearly
in UV and linearly in λ between the file's wavelengths (constant beyond its first and last wavelength, like
reflectfit's tabulated spectra). The values are held exactly, one spectrum of C wavelengths per texel
(C = 31 for 400–700 nm every 10 nm: 32 MiB for a 512×512 texture in float32), as a differentiable tensor of
shape (H, W, C) — the parameter ``data`` of ``mi.traverse`` — so that a Dr.Jit optimisation can work in texture
space; a caller that wants a low-dimensional spectral basis per texel writes ``data = coefficients @ basisᵀ``.

Parameters (XML / ``mi.load_dict``)
-----------------------------------
filename : string
    The reflectance EXR (resolved by Mitsuba's file resolver, i.e. relative to the scene file).
filter_type : string, default ``"bilinear"``
    ``"bilinear"`` or ``"nearest"``, as for ``bitmap``.
wrap_mode : string, default ``"repeat"``
    ``"repeat"``, ``"mirror"`` or ``"clamp"``, as for ``bitmap``.

Example::

    <bsdf type="torrance_sparrow" id="object">
        <texture type="spectral_bitmap" name="reflectance">
            <string name="filename" value="reflectance.exr"/>
        </texture>
        ...
    </bsdf>

Functions :func:`read_reflectance_texture` and :func:`write_reflectance_texture` read and write the file format.
"""

import re

import drjit as dr
import mitsuba as mi
import numpy as np

from .variants import VariantPlugin

__all__ = ["PLUGIN_NAME", "SpectralBitmapTexture", "texture_class", "register", "read_reflectance_texture",
           "write_reflectance_texture", "channel_name", "SEEN_CHANNEL"]

PLUGIN_NAME = "spectral_bitmap"
#: Name of the channel holding the observed fraction of each texel.
SEEN_CHANNEL = "seen"
_CHANNEL = re.compile(r"^S(\d+(?:\.\d+)?)$")
_FILTERS = ("bilinear", "nearest")
_WRAPS = ("repeat", "mirror", "clamp")


def channel_name(wavelength_nm):
    """EXR channel name of wavelength ``wavelength_nm`` (nm): ``S400``, ``S402.5``, …"""
    w = float(wavelength_nm)
    return f"S{int(w)}" if w == int(w) else f"S{w:g}"


def read_reflectance_texture(path):
    """Read a reflectance texture EXR (SPEC §7).

    Parameters
    ----------
    path : str or Path
        The EXR file.

    Returns
    -------
    wavelengths_nm : array of shape (C,)
        The channels' wavelengths (nm), increasing.
    values : array of shape (H, W, C)
        S(λ) per texel (float32; row 0 is v = 0).
    seen : array of shape (H, W) or None
        The ``seen`` channel, when present.

    Raises
    ------
    reflectfit.InputError
        A one-line message when the file is unreadable, has no ``S<nm>`` channels, or holds NaN/inf or negative
        reflectances.
    """
    from ..errors import InputError
    from ..sensors.exr import read_exr

    channels = read_exr(path)
    found = sorted(((float(m.group(1)), name) for name in channels if (m := _CHANNEL.match(name))))
    if not found:
        raise InputError(f"{path}: no reflectance channels (expected S400, S410, …; has "
                         f"{', '.join(sorted(channels))})")
    wavelengths = np.array([w for w, _ in found])
    values = np.stack([channels[name] for _, name in found], axis=-1).astype(np.float32)
    if not np.all(np.isfinite(values)):
        raise InputError(f"{path}: reflectance channels hold NaN or infinite values")
    if np.any(values < 0):
        raise InputError(f"{path}: negative reflectance values")
    seen = channels.get(SEEN_CHANNEL)
    return wavelengths, values, seen


def write_reflectance_texture(path, wavelengths_nm, values, seen=None):
    """Write a reflectance texture EXR (SPEC §7), atomically.

    Parameters
    ----------
    path : str or Path
        Output EXR file.
    wavelengths_nm : array of shape (C,)
        Wavelengths of the channels (nm), strictly increasing.
    values : array of shape (H, W, C)
        S(λ) per texel (0..1), row 0 at v = 0.
    seen : array of shape (H, W), optional
        Observed fraction of each texel (0..1); written as the ``seen`` channel (zeros when not given).
    """
    from ..sensors.exr import write_exr

    wl = np.asarray(wavelengths_nm, float).ravel()
    v = np.asarray(values, np.float32)
    if v.ndim != 3 or v.shape[-1] != wl.size:
        raise ValueError(f"values must have shape (H, W, {wl.size}), got {v.shape}")
    if np.any(np.diff(wl) <= 0):
        raise ValueError("wavelengths must be strictly increasing")
    s = np.zeros(v.shape[:2], np.float32) if seen is None else np.asarray(seen, np.float32)
    if s.shape != v.shape[:2]:
        raise ValueError(f"seen must have shape {v.shape[:2]}, got {s.shape}")
    image = np.concatenate([v, s[..., None]], axis=-1)
    names = [channel_name(w) for w in wl]
    write_exr(path, image, names + [SEEN_CHANNEL])
    # the file holds these float32 values losslessly: a scene that loads it next (the refinement's, the outputs')
    # takes them without decoding it — the wavelengths as a read parses them from the channel names, and only
    # values that a read would accept
    read_wl = np.array([float(_CHANNEL.match(n).group(1)) for n in names])
    if np.all(np.diff(read_wl) > 0) and np.all(np.isfinite(v)) and not np.any(v < 0):
        _remember(path, *_uniform_grid(read_wl, v))


def _uniform_grid(wavelengths, values):
    """The texture on an evenly spaced wavelength grid: as it is when evenly spaced, otherwise resampled (linear
    interpolation) on a grid whose step is the file's smallest spacing."""
    d = np.diff(wavelengths)
    if wavelengths.size < 2 or np.allclose(d, d[0], rtol=1e-6, atol=1e-6):
        return wavelengths, values
    step = float(d.min())
    grid = np.arange(wavelengths[0], wavelengths[-1] + 0.5 * step, step)
    flat = values.reshape(-1, values.shape[-1])
    out = np.empty((flat.shape[0], grid.size), np.float32)
    for i in range(grid.size):
        j = int(np.clip(np.searchsorted(wavelengths, grid[i]) - 1, 0, wavelengths.size - 2))
        t = (grid[i] - wavelengths[j]) / (wavelengths[j + 1] - wavelengths[j])
        out[:, i] = (1 - t) * flat[:, j] + t * flat[:, j + 1]
    return grid, out.reshape(values.shape[:2] + (grid.size,))


#: The last texture file the plugin read: ((path, inode, size, mtime ns, ctime ns), wavelengths, values on the
#: uniform grid).
_LAST_READ = [None]


def _read_for_plugin(path):
    """(wavelengths, values) of a reflectance texture file on the plugin's uniform wavelength grid. The last file
    read is kept (one entry, read-only arrays) and reused while it is unchanged on disk (same inode, size,
    modification and status-change times): ``estimate`` loads the scene of the same fitted texture several times for its output
    renders, and decoding a large multi-channel EXR costs about a second each time."""
    last = _LAST_READ[0]
    from .._files import require_readable

    require_readable(path, "image")           # a missing file: the one-line message, before stat
    key = _file_key(path)                      # taken before reading: a file replaced meanwhile is not kept
    if last is not None and last[0] == key:
        return last[1], last[2]
    wavelengths, values, _ = read_reflectance_texture(path)
    return _remember(path, *_uniform_grid(wavelengths, values), key=key)


def _file_key(path):
    import os

    st = os.stat(path)
    return (os.path.realpath(path), st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


def _remember(path, wavelengths, values, key=None):
    """Keep (wavelengths, values) as the plugin's last read of ``path`` (read-only copies) under ``key`` (its
    :func:`_file_key` when it was read; now when None, e.g. just written); returns them."""
    wavelengths = np.array(wavelengths, float)
    values = np.array(values, np.float32, order="C")
    wavelengths.setflags(write=False)
    values.setflags(write=False)
    _LAST_READ[0] = (_file_key(path) if key is None else key, wavelengths, values)
    return wavelengths, values


class _SpectralBitmapMethods:
    """The methods of the texture, independent of the Mitsuba variant (copied into a subclass of the current
    variant's ``mi.Texture`` by :func:`texture_class`, as for the BSDF)."""

    def __init__(self, props):
        mi.Texture.__init__(self, props)
        if "filename" not in props:
            raise ValueError("spectral_bitmap: the 'filename' of a reflectance EXR is required")
        filename = str(props["filename"])
        resolved = str(mi.file_resolver().resolve(filename))
        self.m_filter = str(props["filter_type"]) if "filter_type" in props else "bilinear"
        self.m_wrap = str(props["wrap_mode"]) if "wrap_mode" in props else "repeat"
        if self.m_filter not in _FILTERS:
            raise ValueError(f"spectral_bitmap: filter_type must be one of {', '.join(_FILTERS)}")
        if self.m_wrap not in _WRAPS:
            raise ValueError(f"spectral_bitmap: wrap_mode must be one of {', '.join(_WRAPS)}")
        try:
            wavelengths, values = _read_for_plugin(resolved)
        except Exception as exc:  # noqa: BLE001 - InputError and OpenEXR errors: Mitsuba wraps the message
            raise ValueError(f"spectral_bitmap: {exc}") from None
        self.m_filename = filename
        self.m_wavelengths = wavelengths
        self.m_lambda0 = float(wavelengths[0])
        self.m_dlambda = float(wavelengths[1] - wavelengths[0]) if wavelengths.size > 1 else 1.0
        self.m_height, self.m_width, self.m_channels = (int(s) for s in values.shape)
        self.m_data = mi.TensorXf(np.ascontiguousarray(values, np.float32))
        self._update_stats()

    # -- helpers ------------------------------------------------------------------------------------------
    def _update_stats(self):
        """The mean of the values as a Dr.Jit array of one value: reduced where the data are, not read back here
        (a texture refinement updates the data at every step; :meth:`mean` reads it back when asked for, and
        :meth:`max` is reduced only when asked for)."""
        data = dr.detach(self.m_data.array)
        self.m_mean_array = dr.mean(data) if dr.width(data) else mi.Float(0.0)
        self.m_mean = self.m_max = None

    def _wrap(self, i, n):
        """Texel index ``i`` (Int32, any value) folded into 0..n−1 by the wrap mode."""
        if self.m_wrap == "clamp":
            return dr.clip(i, 0, n - 1)
        if self.m_wrap == "repeat":
            r = i % n
            return dr.select(r < 0, r + n, r)
        period = 2 * n
        r = i % period
        r = dr.select(r < 0, r + period, r)
        return dr.select(r >= n, period - 1 - r, r)

    def _texels(self, uv):
        """(texel indices, weights): the 4 texels of the bilinear filter (1 for ``nearest``) at ``uv``."""
        W, H = self.m_width, self.m_height
        if self.m_filter == "nearest":
            x = mi.Int32(dr.floor(uv.x * W))
            y = mi.Int32(dr.floor(uv.y * H))
            return [(self._wrap(y, H) * W + self._wrap(x, W), mi.Float(1.0))]
        px, py = uv.x * W - 0.5, uv.y * H - 0.5
        fx0, fy0 = dr.floor(px), dr.floor(py)
        tx, ty = px - fx0, py - fy0
        x0, y0 = mi.Int32(fx0), mi.Int32(fy0)
        xs = (self._wrap(x0, W), self._wrap(x0 + 1, W))
        ys = (self._wrap(y0, H), self._wrap(y0 + 1, H))
        wx, wy = (1.0 - tx, tx), (1.0 - ty, ty)
        return [(ys[j] * W + xs[i], wx[i] * wy[j]) for j in range(2) for i in range(2)]

    def _lookup(self, texels, channel_lo, channel_hi, t, active):
        """Σ_texels w · ((1−t) data[texel, lo] + t data[texel, hi])."""
        C = self.m_channels
        data = self.m_data.array
        out = mi.Float(0.0)
        for index, weight in texels:
            base = mi.UInt32(index) * C
            lo = dr.gather(mi.Float, data, base + channel_lo, active)
            if channel_hi is None:
                out += weight * lo
            else:
                hi = dr.gather(mi.Float, data, base + channel_hi, active)
                out += weight * dr.lerp(lo, hi, t)
        return out

    # -- Texture interface --------------------------------------------------------------------------------
    def eval(self, si, active=True):
        texels = self._texels(si.uv)
        C = self.m_channels
        values = []
        for k in range(len(si.wavelengths)):
            if C == 1:
                values.append(self._lookup(texels, mi.UInt32(0), None, None, active))
                continue
            pos = dr.clip((si.wavelengths[k] - self.m_lambda0) / self.m_dlambda, 0.0, float(C - 1))
            lo = dr.minimum(mi.UInt32(dr.floor(pos)), C - 2)
            values.append(self._lookup(texels, lo, lo + 1, pos - mi.Float(lo), active))
        return mi.UnpolarizedSpectrum(*values)

    def eval_1(self, si, active=True):
        """The mean of S over the file's wavelengths at the hit (used where a scalar is asked for)."""
        texels = self._texels(si.uv)
        out = mi.Float(0.0)
        for c in range(self.m_channels):
            out += self._lookup(texels, mi.UInt32(c), None, None, active)
        return out / self.m_channels

    def mean(self):
        if self.m_mean is None:
            self.m_mean = float(self.m_mean_array[0])
        return self.m_mean

    def mean_array(self):
        """The mean of the values as a Dr.Jit ``Float`` of width 1 (no read-back: what a BSDF that uses it inside
        its kernels asks for)."""
        return self.m_mean_array

    def max(self):
        if self.m_max is None:
            data = dr.detach(self.m_data.array)
            self.m_max = float(dr.max(data)[0]) if dr.width(data) else 0.0
        return self.m_max

    def is_spatially_varying(self):
        return True

    def resolution(self):
        return mi.ScalarVector2i(self.m_width, self.m_height)

    def traverse(self, callback):
        callback.put("data", self.m_data, mi.ParamFlags.Differentiable)

    def parameters_changed(self, keys):
        shape = tuple(self.m_data.shape)
        if shape != (self.m_height, self.m_width, self.m_channels):
            raise ValueError(f"spectral_bitmap: 'data' must keep its shape "
                             f"{(self.m_height, self.m_width, self.m_channels)}, got {shape}")
        self._update_stats()

    def to_string(self):
        return (f"SpectralBitmapTexture[filename={self.m_filename!r}, {self.m_width}x{self.m_height} texels, "
                f"{self.m_channels} wavelengths {self.m_wavelengths[0]:g}-{self.m_wavelengths[-1]:g} nm, "
                f"filter={self.m_filter}, wrap={self.m_wrap}]")


_PLUGIN = VariantPlugin(_SpectralBitmapMethods, base="Texture", plugin_name=PLUGIN_NAME,
                        class_name="SpectralBitmapTexture", module=__name__,
                        doc="Spectral reflectance texture (SPEC §7). See the module docstring for parameters.")


def texture_class():
    """The ``spectral_bitmap`` texture class of the current Mitsuba variant (a subclass of its ``mi.Texture``)."""
    return _PLUGIN.cls()


#: The texture class of the variant active when this module was imported (see :func:`texture_class`).
SpectralBitmapTexture = texture_class()


def register():
    """Register ``spectral_bitmap`` with Mitsuba for the current variant (idempotent)."""
    _PLUGIN.register()
