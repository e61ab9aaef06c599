"""Captures from camera frames: a filter-wheel camera's per-band frames, darks and flats (SPEC §6).

Defines :class:`Manifest`, :func:`read_manifest`, :func:`read_frame`, :func:`assemble`, :func:`band_shifts`,
:func:`read_capture`,
:func:`write_capture` and :data:`VALID_CHANNEL`.

A multi-band camera built from a monochrome sensor behind a filter wheel delivers one frame per filter, each
with its own exposure time (and gain), plus optional dark frames (shutter closed) and flat fields (a uniform
white field). A capture manifest (JSON) describes them; paths are relative to the manifest::

    {"camera": "camera.csv",
     "frames": {"F420": {"file": "f420.png", "exposure_s": 0.25, "gain": 1.0}, ...},
     "dark":   {"F420": "dark420.png", ...} | "dark.png",
     "flat":   {"F420": "flat420.png", ...} | "flat.png",
     "black_level": 0 | {"F420": 64, ...},
     "white_level": 65535}

Band value of band k at a pixel (SPEC §2 units up to one global factor — the sensor's conversion from
radiance to DN, which α and β absorb through the scale convention of the estimate):

    v_k = (raw_k − dark_k) / (flat_k · exposure_k · gain_k)

* ``dark_k``: the band's dark frame, else the common dark frame, else ``black_level`` (DN).
* ``flat_k``: the band's flat field minus ``dark_k``, normalised to mean 1 over the frame (1 without flats).
  Pixels where the normalised flat is below :data:`MIN_FLAT` (dust, vignetting to black) carry no signal:
  they are marked invalid and their band values set to 0.
* A pixel with ``raw_k ≥ white_level`` in any band is saturated: invalid (never fitted). ``white_level``
  defaults to the largest value of the frames' integer type (255 or 65535; no limit for float frames).

Frames are read with Pillow (PNG; 8-bit ``L`` and 16-bit ``I;16`` greyscale), tifffile (TIFF; 8/16-bit
integer or float32, one channel) and OpenEXR (one channel). The assembled capture is an EXR with one float
channel per band and a channel ``valid`` (1 usable, 0 saturated or masked by the flat); :func:`read_capture`
reads such an EXR — or a manifest directly — for every command that takes a capture.

Band-to-band registration: each filter of a wheel can displace the image by a fraction of a pixel (its
thickness and tilt, the optics' lateral colour). :func:`band_shifts` measures each band's displacement from the
reference band by phase correlation of their log edges (``skimage.registration.phase_cross_correlation``,
upsampled to 1/20 pixel; Guizar-Sicairos et al. 2008); :func:`assemble` warns when one exceeds :data:`REGISTRATION_WARN_PX` and, with
``register=True``, moves each band onto the reference (cubic spline) and marks the pixels the move leaves without
data invalid. A textured object needs it most: a displaced band paints a colour fringe along every boundary.

Bad input (a band missing or extra, frames of different sizes, an unreadable frame, a value above the white
level, a flat of zeros, an exposure or gain ≤ 0) raises a one-line :class:`~reflectfit.errors.InputError`.

References
----------
Guizar-Sicairos, M., Thurman, S. T. & Fienup, J. R. (2008). Efficient subpixel image registration algorithms.
Optics Letters 33(2), 156–158.
"""

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._files import require_readable
from ..errors import InputError

__all__ = ["Manifest", "FrameSpec", "AssembledCapture", "read_manifest", "read_frame", "assemble", "band_shifts",
           "REGISTRATION_WARN_PX", "REGISTRATION_MIN_GAIN", "REGISTRATION_MIN_PX",
           "read_capture", "write_capture", "is_manifest", "manifest_camera_of", "VALID_CHANNEL", "MIN_FLAT"]

#: Name of the EXR channel that marks usable pixels (1) and saturated or flat-masked ones (0).
VALID_CHANNEL = "valid"
#: Normalised flat-field value below which a pixel is masked (it receives almost no light through the optics).
MIN_FLAT = 0.02

_INTEGER_WHITE = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}


@dataclass
class FrameSpec:
    """One band's frame: file, exposure time (seconds) and gain (dimensionless, > 0)."""

    file: Path
    exposure_s: float
    gain: float = 1.0


@dataclass
class Manifest:
    """A parsed capture manifest (SPEC §6); all paths resolved against the manifest's folder."""

    path: Path
    frames: dict
    dark: dict = field(default_factory=dict)
    dark_common: Path = None
    flat: dict = field(default_factory=dict)
    flat_common: Path = None
    black_level: dict = field(default_factory=dict)
    white_level: float = None
    camera: Path = None

    @property
    def bands(self):
        """Band names in the manifest's order."""
        return list(self.frames)


def is_manifest(path):
    """Whether ``path`` names a capture manifest (``.json``) rather than a capture EXR."""
    return Path(str(path)).suffix.lower() == ".json"


def _number(value, what, path, *, positive=False, nonneg=False):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{path}: {what} must be a number (got {value!r})") from None
    if not math.isfinite(v):
        raise InputError(f"{path}: {what} must be finite (got {value!r})")
    if positive and v <= 0:
        raise InputError(f"{path}: {what} must be > 0 (got {value!r})")
    if nonneg and v < 0:
        raise InputError(f"{path}: {what} must be >= 0 (got {value!r})")
    return v


def read_manifest(path):
    """Parse and check a capture manifest (SPEC §6).

    Parameters
    ----------
    path : str or Path
        The manifest JSON file.

    Returns
    -------
    Manifest
    """
    require_readable(path, "capture manifest")
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: a capture manifest must be a JSON object")
    base = path.resolve().parent
    known = {"camera", "frames", "dark", "flat", "black_level", "white_level"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise InputError(f"{path}: unknown manifest key(s) {', '.join(unknown)} (allowed: {', '.join(sorted(known))})")
    frames_in = data.get("frames")
    if not isinstance(frames_in, dict) or not frames_in:
        raise InputError(f"{path}: 'frames' must be an object with one entry per band")
    frames = {}
    for band, spec in frames_in.items():
        if isinstance(spec, str):
            raise InputError(f"{path}: frame {band}: give {{\"file\": ..., \"exposure_s\": ...}}, not just a file")
        if not isinstance(spec, dict) or "file" not in spec:
            raise InputError(f"{path}: frame {band}: needs a 'file'")
        if "exposure_s" not in spec:
            raise InputError(f"{path}: frame {band}: needs 'exposure_s' (seconds)")
        exposure = _number(spec["exposure_s"], f"frame {band} exposure_s", path, positive=True)
        gain = _number(spec.get("gain", 1.0), f"frame {band} gain", path, positive=True)
        extra = sorted(set(spec) - {"file", "exposure_s", "gain"})
        if extra:
            raise InputError(f"{path}: frame {band}: unknown key(s) {', '.join(extra)}")
        frames[str(band)] = FrameSpec(file=base / str(spec["file"]), exposure_s=exposure, gain=gain)
    m = Manifest(path=path, frames=frames)
    for key in ("dark", "flat"):
        value = data.get(key)
        if value is None:
            continue
        if isinstance(value, str):
            setattr(m, f"{key}_common", base / value)
        elif isinstance(value, dict):
            extra = sorted(set(value) - set(frames))
            if extra:
                raise InputError(f"{path}: '{key}' names band(s) without a frame: {', '.join(extra)}")
            setattr(m, key, {str(b): base / str(f) for b, f in value.items()})
        else:
            raise InputError(f"{path}: '{key}' must be a file name or an object band → file")
    bl = data.get("black_level", 0.0)
    if isinstance(bl, dict):
        extra = sorted(set(bl) - set(frames))
        if extra:
            raise InputError(f"{path}: 'black_level' names band(s) without a frame: {', '.join(extra)}")
        m.black_level = {b: _number(bl.get(b, 0.0), f"black_level of {b}", path, nonneg=True) for b in frames}
    else:
        v = _number(bl, "black_level", path, nonneg=True)
        m.black_level = {b: v for b in frames}
    if data.get("white_level") is not None:
        m.white_level = _number(data["white_level"], "white_level", path, positive=True)
    if data.get("camera") is not None:
        m.camera = base / str(data["camera"])
    return m


def read_frame(path, what="frame"):
    """One monochrome frame as float64 (H, W) and its white value by type (255, 65535, or ``inf`` for float).

    Parameters
    ----------
    path : str or Path
        8- or 16-bit greyscale PNG or TIFF, or a float32 TIFF/EXR with one channel.
    what : str
        What the frame is, for messages.
    """
    require_readable(path, what)
    suffix = Path(path).suffix.lower()
    try:
        if suffix == ".png":
            from PIL import Image

            with Image.open(path) as im:
                if im.mode not in ("L", "I;16", "I;16B", "I;16L", "I"):
                    raise InputError(f"{path}: {what} must be an 8- or 16-bit greyscale PNG (this one is mode "
                                     f"{im.mode})")
                arr = np.asarray(im)
                if im.mode == "I":        # Pillow opens some 16-bit PNGs as 32-bit 'I'
                    arr = arr.astype(np.uint16) if arr.min() >= 0 and arr.max() <= 65535 else arr
        elif suffix in (".tif", ".tiff"):
            import tifffile

            arr = np.asarray(tifffile.imread(str(path)))
        elif suffix == ".exr":
            from .exr import read_exr

            channels = read_exr(path)
            if len(channels) != 1:
                raise InputError(f"{path}: {what} must have one channel (has {', '.join(sorted(channels))})")
            arr = next(iter(channels.values()))
        else:
            raise InputError(f"{path}: {what} must be .png, .tif/.tiff or .exr (not '{suffix or '(none)'}')")
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - Pillow/tifffile raise many kinds for broken files
        raise InputError(f"{path}: cannot read {what} ({' '.join(str(exc).split())[:160]})") from None
    if arr.ndim == 3 and arr.shape[-1] == 1:
        arr = arr[..., 0]
    if arr.ndim != 2:
        raise InputError(f"{path}: {what} must be one greyscale channel (array of shape {arr.shape})")
    dtype = arr.dtype
    if dtype.kind in "ui" and dtype not in _INTEGER_WHITE:
        white = float(np.iinfo(dtype).max)
    elif dtype.kind in "ui":
        white = _INTEGER_WHITE[dtype]
    elif dtype.kind == "f":
        white = math.inf
    else:
        raise InputError(f"{path}: {what} has unsupported pixel type {dtype}")
    out = arr.astype(np.float64)
    if not np.all(np.isfinite(out)):
        raise InputError(f"{path}: {what} has NaN or infinite pixels")
    return out, white


@dataclass
class AssembledCapture:
    """Band values assembled from frames.

    Attributes
    ----------
    bands : array of shape (H, W, K), float64
        v_k in the requested band order (SPEC §2 units up to one global factor).
    valid : array of shape (H, W), bool
        False where a band is saturated (raw ≥ white level) or the flat field masks the pixel.
    band_names : list of str
    saturated, flat_masked : arrays of shape (H, W), bool
    white_level : float
    shifts : array of shape (K, 2)
        Each band's displacement from the reference band (:func:`band_shifts`), (rows, columns) in pixels: the
        shift that moves the band onto the reference.
    registered : bool
        Whether the bands were moved by ``shifts`` (``assemble(..., register=True)``).
    """

    bands: np.ndarray
    valid: np.ndarray
    band_names: list
    saturated: np.ndarray
    flat_masked: np.ndarray
    white_level: float
    shifts: np.ndarray = None
    registered: bool = False


def manifest_camera_of(paths):
    """The camera file named by the first capture manifest among ``paths`` (``None`` when none names one)."""
    for p in paths:
        if is_manifest(p):
            cam = read_manifest(p).camera
            if cam is not None:
                return cam
    return None


#: A band displaced from the reference band by more than this (pixels, along rows or columns) is reported.
REGISTRATION_WARN_PX = 0.2
#: A measured displacement counts only if moving the band's log edges by it removes at least this share of
#: their non-correlation with the reference's (1 − r); a real displacement of 0.6 px removes 33–65 % on simulated
#: captures, none removes ≤ 1 % (chosen on those eight captures, docs/scenes.md: not a held-out number).
REGISTRATION_MIN_GAIN = 0.2
#: Frames smaller than this along either side are not measured (too little structure for phase correlation).
REGISTRATION_MIN_PX = 32


def _log_edges(a):
    """Gradient magnitude (Sobel) of the log band values, floored at 10⁻³ of the band's maximum: colour edges
    are ratios, the same in every band whatever its contrast, and the silhouette is one large step."""
    from scipy.ndimage import sobel

    la = np.log(np.maximum(a, 1e-3 * max(float(np.max(a)), 1e-300)))
    return np.hypot(sobel(la, 0), sobel(la, 1))


def _correlation(a, c):
    a, c = a.ravel() - a.mean(), c.ravel() - c.mean()
    den = math.sqrt(float(a @ a) * float(c @ c))
    return float(a @ c) / den if den > 0 else 0.0


def band_shifts(bands, *, reference=None):
    """Each band's displacement from a reference band, by phase correlation (Guizar-Sicairos et al. 2008).

    The correlation is taken between the bands' log edges (:func:`_log_edges`, Hann-windowed), upsampled to
    1/20 pixel. A displacement counts only if moving the band's edges by it correlates them with the
    reference's better, by removing at least :data:`REGISTRATION_MIN_GAIN` of what did not correlate; on a frame
    without edges the correlation's peak is noise. Frames under :data:`REGISTRATION_MIN_PX` pixels along a side
    are not measured. On simulated captures (spheres, boxes, a tile; 160×120 to 256×192) a band moved by
    (0.6, −0.35) px is found to within 0.1–0.2 px, an unmoved one at ≤ 0.05 px.

    Parameters
    ----------
    bands : array of shape (H, W, K)
        Band values (any units, ≥ 0).
    reference : int, optional
        Index of the reference band; default the band with the largest total signal.

    Returns
    -------
    shifts : array of shape (K, 2)
        (rows, columns) in pixels: the shift that moves band k onto the reference (``scipy.ndimage.shift``
        convention); 0 for the reference and for a band whose displacement did not count.
    reference : int
    """
    from scipy.ndimage import shift as nd_shift
    from skimage.filters import window
    from skimage.registration import phase_cross_correlation

    b = np.asarray(bands, float)
    H, W, K = b.shape
    ref = int(np.argmax(b.reshape(-1, K).sum(0))) if reference is None else int(reference)
    out = np.zeros((K, 2))
    if min(H, W) < REGISTRATION_MIN_PX or not np.any(b[..., ref] > 0):
        return out, ref
    win = window("hann", (H, W))
    e_ref = _log_edges(b[..., ref])
    for k in range(K):
        if k == ref or not np.any(b[..., k] > 0):
            continue
        e = _log_edges(b[..., k])
        s, _, _ = phase_cross_correlation(e_ref * win, e * win, upsample_factor=20, normalization="phase")
        before = 1.0 - _correlation(e_ref, e)
        after = 1.0 - _correlation(e_ref, nd_shift(e, s, order=1, mode="nearest"))
        if after <= (1.0 - REGISTRATION_MIN_GAIN) * before:
            out[k] = s
    return out, ref


def _register(bands, valid, shifts):
    """``bands`` with each band moved by its shift (cubic spline) and ``valid`` without the pixels a move leaves
    without data (within the shift of the frame's edge) or that a saturated or masked pixel reaches."""
    from scipy.ndimage import shift as nd_shift

    H, W, K = bands.shape
    out = bands.copy()
    ok = valid.copy()
    for k in range(K):
        s = shifts[k]
        if not np.any(np.abs(s) > 1e-3):
            continue
        out[..., k] = nd_shift(bands[..., k], s, order=3, mode="constant", cval=0.0)
        reach = nd_shift((~valid).astype(float), s, order=1, mode="constant", cval=1.0)
        ok &= reach < 1e-6
    return out, ok


def assemble(manifest, band_names=None, *, register=False):
    """Assemble the band values of a capture from its frames (SPEC §6; see the module docstring).

    Parameters
    ----------
    manifest : str, Path or Manifest
    band_names : list of str, optional
        The camera's bands: the manifest must hold exactly these (default: the manifest's own bands).
    register : bool
        Move each band onto the reference band by its measured displacement (:func:`band_shifts`); without it
        a displacement above :data:`REGISTRATION_WARN_PX` is only warned about.

    Returns
    -------
    AssembledCapture
    """
    m = manifest if isinstance(manifest, Manifest) else read_manifest(manifest)
    path = m.path
    names = list(band_names) if band_names is not None else m.bands
    missing = [b for b in names if b not in m.frames]
    extra = [b for b in m.frames if b not in names]
    if missing:
        raise InputError(f"{path}: no frame for band(s) {', '.join(missing)} of the camera "
                         f"({', '.join(names)})")
    if extra:
        raise InputError(f"{path}: frame(s) for band(s) {', '.join(extra)} that the camera does not have "
                         f"({', '.join(names)})")
    size = None

    def load(file, what):
        nonlocal size
        arr, white = read_frame(file, what)
        if size is None:
            size = (arr.shape, file)
        elif arr.shape != size[0]:
            raise InputError(f"{file}: {what} is {arr.shape[1]}×{arr.shape[0]} pixels but {size[1].name} is "
                             f"{size[0][1]}×{size[0][0]}")
        return arr, white

    common_dark = load(m.dark_common, "dark frame")[0] if m.dark_common is not None else None
    common_flat = load(m.flat_common, "flat field")[0] if m.flat_common is not None else None
    raws, whites = {}, []
    for b in names:
        raws[b], white = load(m.frames[b].file, f"frame of band {b}")
        whites.append(white)
    white_level = m.white_level if m.white_level is not None else min(whites)
    H, W = size[0]
    bands = np.zeros((H, W, len(names)))
    saturated = np.zeros((H, W), bool)
    flat_masked = np.zeros((H, W), bool)
    for k, b in enumerate(names):
        raw = raws[b]
        spec = m.frames[b]
        above = raw > white_level
        if np.any(above):
            raise InputError(f"{spec.file}: {int(above.sum())} pixel(s) above the white level {white_level:g} "
                             f"(maximum {raw.max():g}); check 'white_level' in the manifest")
        saturated |= raw >= white_level
        if b in m.dark:
            dark = load(m.dark[b], f"dark frame of band {b}")[0]
        elif common_dark is not None:
            dark = common_dark
        else:
            dark = m.black_level[b]
        flat = None
        if b in m.flat:
            flat = load(m.flat[b], f"flat field of band {b}")[0]
            flat_file = m.flat[b]
        elif common_flat is not None:
            flat, flat_file = common_flat, m.flat_common
        if flat is not None:
            f = flat - dark
            mean = float(np.mean(f))
            if not mean > 0 or not np.any(f > 0):
                raise InputError(f"{flat_file}: flat field of band {b} is zero (or below the dark level) "
                                 "everywhere")
            f = f / mean
            low = f < MIN_FLAT
            flat_masked |= low
            f = np.where(low, 1.0, f)
        else:
            f = 1.0
        v = (raw - dark) / (f * spec.exposure_s * spec.gain)
        bands[..., k] = v
    bands[flat_masked] = 0.0
    valid = ~(saturated | flat_masked)
    shifts, ref = band_shifts(np.where(valid[..., None], bands, 0.0))
    if register:
        bands, valid = _register(bands, valid, shifts)
    else:
        worst = int(np.argmax(np.abs(shifts).max(axis=1)))
        if np.abs(shifts[worst]).max() > REGISTRATION_WARN_PX:
            import warnings

            dy, dx = shifts[worst]
            warnings.warn(f"{path}: the frame of band {names[worst]} is displaced from {names[ref]}'s by "
                          f"({-dy:+.2f}, {-dx:+.2f}) pixels (rows, columns); colours along edges are then wrong "
                          "(`reflectfit assemble --register` aligns the frames)")
    return AssembledCapture(bands=bands, valid=valid, band_names=names, saturated=saturated,
                            flat_masked=flat_masked, white_level=float(white_level), shifts=shifts,
                            registered=bool(register))


def write_capture(path, capture):
    """Write an :class:`AssembledCapture` as a band EXR with the ``valid`` channel (atomically)."""
    from .exr import write_exr

    img = np.concatenate([capture.bands, capture.valid[..., None].astype(np.float64)], axis=-1)
    write_exr(path, img, list(capture.band_names) + [VALID_CHANNEL])


def read_capture(path, band_names, *, expected_size=None):
    """A capture for the estimator: an EXR of band values (with an optional ``valid`` channel) or a manifest.

    Parameters
    ----------
    path : str or Path
        ``.exr`` (SPEC §3) or ``.json`` capture manifest (SPEC §6).
    band_names : list of str
        The camera's bands.
    expected_size : (int, int), optional
        (width, height) the capture must have.

    Returns
    -------
    (bands, valid) : array of shape (H, W, K), and array of shape (H, W) of bool or ``None`` (every pixel usable
    as far as the file says).
    """
    if is_manifest(path):
        cap = assemble(path, band_names)
        bands, valid = cap.bands, cap.valid
        if expected_size is not None:
            w, h = expected_size
            if bands.shape[:2] != (h, w):
                raise InputError(f"{path}: frames are {bands.shape[1]}×{bands.shape[0]} pixels but the scene's "
                                 f"film is {w}×{h}")
        return bands, valid
    from .exr import read_bands, read_exr

    bands = read_bands(path, band_names, expected_size=expected_size)
    channels = read_exr(path)
    valid = None
    if VALID_CHANNEL in channels:
        valid = np.asarray(channels[VALID_CHANNEL]) > 0.5
    return bands.astype(np.float64), valid
