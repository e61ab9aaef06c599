"""OpenEXR files of named band channels (SPEC §3): one float channel per band, linear values."""

import numpy as np

from .._files import atomic_path, require_readable
from ..errors import InputError

__all__ = ["read_exr", "write_exr", "read_bands"]


def read_exr(path):
    """All channels of an EXR file as a dict name → float32 array of shape (H, W). Never modifies the file."""
    import OpenEXR

    require_readable(path, "image")
    try:
        with OpenEXR.File(str(path), separate_channels=True) as f:
            channels = {name: np.array(ch.pixels, dtype=np.float32) for name, ch in f.channels().items()}
    except Exception as exc:  # noqa: BLE001 - OpenEXR raises RuntimeError/OSError with long messages
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"{path}: not a readable OpenEXR file ({first})") from None
    return channels


def read_bands(path, band_names, *, expected_size=None, allow_nonfinite=False):
    """The named bands of an EXR capture stacked as an array of shape (H, W, K), in ``band_names`` order.

    Raises a one-line :class:`InputError` for a missing channel, a size other than ``expected_size``
    ((width, height)) or NaN/inf pixels. Extra channels are ignored (SPEC §3)."""
    channels = read_exr(path)
    missing = [b for b in band_names if b not in channels]
    if missing:
        raise InputError(f"{path}: missing channel(s) {', '.join(missing)} (has {', '.join(sorted(channels))})")
    img = np.stack([channels[b] for b in band_names], axis=-1)
    if expected_size is not None:
        w, h = expected_size
        if img.shape[:2] != (h, w):
            raise InputError(f"{path}: image is {img.shape[1]}×{img.shape[0]} pixels but the scene's film is "
                             f"{w}×{h}")
    if not allow_nonfinite and not np.all(np.isfinite(img)):
        bad = int(np.count_nonzero(~np.isfinite(img).all(axis=-1)))
        raise InputError(f"{path}: {bad} pixel(s) are NaN or infinite")
    return img


def write_exr(path, image, band_names, *, half=False):
    """Write an array of shape (H, W, K) as an EXR with channels ``band_names`` (atomically)."""
    import OpenEXR

    img = np.asarray(image)
    if img.ndim == 2:
        img = img[..., None]
    if img.shape[-1] != len(band_names):
        raise ValueError("number of channels and band names differ")
    dtype = np.float16 if half else np.float32
    channels = {name: np.ascontiguousarray(img[..., k].astype(dtype)) for k, name in enumerate(band_names)}
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_path(path) as tmp:
        with OpenEXR.File(header, channels) as f:
            f.write(tmp)
