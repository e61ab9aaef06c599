"""Helpers shared by the sub-commands: argument checks and scene/camera loading with one-line errors."""

from pathlib import Path

from ..errors import InputError

__all__ = ["positive_int", "nonneg_int", "positive_float", "nonneg_float", "check_out_path", "distance_to_object"]


def _argument(convert, ok, requirement, kind):
    """An argparse ``type``: ``convert`` the text, then require ``ok(value)`` (one-line message otherwise)."""
    import argparse
    import math

    def parse(text):
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not {kind}") from None
        if not (ok(value) and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"'{text}' must be {requirement}")
        return value

    return parse


positive_int = _argument(int, lambda v: v > 0, "> 0", "an integer")
nonneg_int = _argument(int, lambda v: v >= 0, ">= 0", "an integer")
positive_float = _argument(float, lambda v: v > 0, "a finite number > 0", "a number")
nonneg_float = _argument(float, lambda v: v >= 0, "a finite number >= 0", "a number")


def check_out_path(path, suffixes):
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise InputError(f"{path}: output must end in {' or '.join(suffixes)}")
    if not (p.parent if str(p.parent) else Path(".")).is_dir():
        raise InputError(f"{path}: directory '{p.parent}' does not exist")
    return p


def distance_to_object(loaded):
    """Distance from the first point light to the nearest point of the object's bounding sphere."""
    import numpy as np

    bbox = loaded.object_shape.bbox()
    centre = np.array(bbox.center(), dtype=float).ravel()[:3]
    radius = 0.5 * float(np.linalg.norm(np.array(bbox.extents(), dtype=float).ravel()[:3]))
    if loaded.light_positions.size == 0:
        return 1.0
    d = float(np.linalg.norm(loaded.light_positions[0] - centre))
    return max(d - radius, 1e-3 * max(d, 1.0))
