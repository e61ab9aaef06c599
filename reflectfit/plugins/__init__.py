"""Mitsuba plugins of reflectfit: the spectral Torrance–Sparrow BSDF (SPEC §1)."""

from .torrance_sparrow_bsdf import PLUGIN_NAME, TorranceSparrowBSDF, register

__all__ = ["PLUGIN_NAME", "TorranceSparrowBSDF", "register"]
