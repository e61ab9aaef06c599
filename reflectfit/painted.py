"""Painted test objects for textured estimation: reflectance textures made of measured reflectances.

Defines :func:`painted_texture` (a texture of a few measured reflectances in a pattern of regions, with sharp or
smooth boundaries, and its region map), :func:`colourchecker_spectra`, :func:`textured_params` and
:func:`texel_delta_e00` (the per-texel body-colour error used by the tests, the benchmark and the demo).

The reflectances are the ColorChecker spectra of colour-science (BabelColor Average), which reflectfit's
reflectance prior holds out (:func:`reflectfit.spectral.reflectance.held_out_test_reflectances`): numbers measured
on these objects are not on spectra that shaped the prior. They did shape the textured method's settings (the
constants of :mod:`reflectfit.pipeline.texture`), which were chosen on the two- and four-colour spheres of the
tests; say so when quoting them.
"""

import numpy as np

from .spectra import GRID_NM, Spectrum
from .textures import ReflectanceTexture

__all__ = ["painted_texture", "colourchecker_spectra", "textured_params", "texel_delta_e00", "PATTERNS",
           "BLENDED_PATTERNS", "HIGHLIGHT_UV"]

#: (u, v) of the highlight's centre on scenes/painted_sphere.xml (the sphere point whose normal bisects the
#: directions to the light and to the camera): patterns put boundaries through it.
HIGHLIGHT_UV = (0.7905, 0.4343)
PATTERNS = ("two", "four", "stripes", "disc", "checker", "lines", "gradient", "three", "mottle", "mottle-b",
            "mottle-c", "cells")
#: Patterns whose colour is a blend everywhere (no texel lies wholly inside one region): compare every texel.
BLENDED_PATTERNS = ("gradient", "mottle", "mottle-b", "mottle-c")
#: "checker": squares of (360/CHECKER_SQUARES[0])° of azimuth × (180/CHECKER_SQUARES[1])° of polar angle
#: (equal arcs on the equator), colour (column + row) mod 3, so that each junction has three colours.
CHECKER_SQUARES = (12, 6)
#: "lines": lines of constant v (latitude), LINE_WIDTH_V wide (≈ 3 texels of the 256×192 capture's classical
#: texture, 1/275 in v) every LINE_PERIOD_V, one centred on the highlight.
LINE_WIDTH_V, LINE_PERIOD_V = 0.011, 0.055
#: "mottle": a smooth random field (MOTTLE_WAVES cosines, periodic in u) blends two colours everywhere, as in
#: stone, wood or a mottled glaze; up to 12 cycles round the sphere along u or v. "mottle-b" and
#: "mottle-c" are the same kind of field with other seeds (MOTTLE_SEEDS).
MOTTLE_WAVES = 12
MOTTLE_SEEDS = {"mottle": 2026, "mottle-b": 4711, "mottle-c": 9157}
#: "cells": a Voronoi tiling of CELLS_SITES random sites (equal-arc distance, wrapped in u; seed CELLS_SEED), site i
#: painted with colour i mod 4 — irregular patches with junctions anywhere, placed without regard to the highlight.
CELLS_SITES, CELLS_SEED = 40, 5077


def _mottle_field(u, v, seed):
    """A "mottle" pattern's field at (u, v): zero mean, unit variance, wrapped in u."""
    rng = np.random.default_rng(seed)
    m = rng.integers(-12, 13, MOTTLE_WAVES)              # cycles per unit u (the sphere's azimuth)
    n = rng.uniform(-6.0, 6.0, MOTTLE_WAVES)             # cycles per unit v (pole to pole: half a circumference)
    phase = rng.uniform(0.0, 2 * np.pi, MOTTLE_WAVES)
    f = sum(np.cos(2 * np.pi * (m[k] * u + n[k] * v) + phase[k]) for k in range(MOTTLE_WAVES))
    return f * np.sqrt(2.0 / MOTTLE_WAVES)


def colourchecker_spectra(names, wavelengths_nm):
    """ColorChecker (BabelColor Average) reflectances by patch name, array (len(names), C) on ``wavelengths_nm``
    (linear interpolation, held constant beyond 380/730 nm). A name ``TCS01`` … ``TCS14`` (CIE 1995 test colour
    samples) or ``VS1`` … ``VS15`` (NIST CQS 9.0) takes that sample, also held out of the reflectance prior."""
    import colour
    from colour.quality import SDS_TCS, SDS_VS

    chart = colour.SDS_COLOURCHECKERS["BabelColor Average"]
    other = {**SDS_TCS["CIE 1995"], **SDS_VS["NIST CQS 9.0"]}
    out = []
    for name in names:
        sd = chart[name] if name in chart else other[name]
        out.append(np.interp(wavelengths_nm, sd.wavelengths, sd.values))
    return np.array(out)


def _region_weights(pattern, u, v, softness):
    """Weights (…, R) of the regions at (u, v): hard (softness 0) or blended over ``softness`` in UV."""
    def step(t):
        if softness <= 0:
            return (t > 0).astype(float)
        return 1.0 / (1.0 + np.exp(-t / (softness / 4.0)))       # 10–90 % over ≈ softness

    hu, hv = HIGHLIGHT_UV
    if pattern == "two":
        a = step(u - hu)
        return np.stack([1 - a, a], axis=-1)
    if pattern == "four":
        a, b = step(u - hu), step(v - hv)
        return np.stack([(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b], axis=-1)
    if pattern == "stripes":
        # four stripes across v, the second boundary through the highlight
        edges = hv + np.array([-0.25, 0.0, 0.2])
        s = [step(v - e) for e in edges]
        return np.stack([1 - s[0], s[0] - s[1], s[1] - s[2], s[2]], axis=-1).clip(0, 1)
    if pattern == "disc":
        r = np.hypot((u - hu) * 2.0, v - hv)          # u spans 2π, v spans π: equal arc lengths
        a = step(0.12 - r)
        return np.stack([1 - a, a], axis=-1)
    if pattern == "lines":
        d = np.abs(np.mod(v - hv + LINE_PERIOD_V / 2, LINE_PERIOD_V) - LINE_PERIOD_V / 2)
        a = step(LINE_WIDTH_V / 2 - d)
        return np.stack([1 - a, a], axis=-1)
    if pattern == "gradient":
        # a linear blend in v from pole to pole (softness does not apply)
        a = np.clip(v, 0.0, 1.0)
        return np.stack([1 - a, a], axis=-1)
    if pattern in MOTTLE_SEEDS:
        # softness: the field's width of the blend (0 → 0.5); a blend everywhere, sharp nowhere
        a = 0.5 + 0.5 * np.tanh(_mottle_field(u, v, MOTTLE_SEEDS[pattern]) / (softness if softness > 0 else 0.5))
        return np.stack([1 - a, a], axis=-1)
    if pattern == "cells":
        if softness > 0:
            raise ValueError("pattern 'cells' is sharp only (softness 0)")
        rng = np.random.default_rng(CELLS_SEED)
        su, sv = rng.uniform(0.0, 1.0, CELLS_SITES), rng.uniform(0.05, 0.95, CELLS_SITES)
        du = np.abs(np.mod(u[..., None] - su + 0.5, 1.0) - 0.5) * 2.0
        k = np.argmin(du ** 2 + (v[..., None] - sv) ** 2, axis=-1) % 4
        return (k[..., None] == np.arange(4)).astype(float)
    if pattern in ("checker", "three"):
        if softness > 0:
            raise ValueError(f"pattern {pattern!r} is sharp only (softness 0)")
        if pattern == "checker":
            nu, nv = CHECKER_SQUARES
            k = (np.floor(np.mod(u, 1.0) * nu) + np.floor(np.clip(v, 0, 1 - 1e-12) * nv)).astype(int) % 3
        else:
            # three sectors of 120° meeting at the highlight (a Y junction), in equal-arc coordinates
            theta = np.arctan2(v - hv, (u - hu) * 2.0)
            k = np.floor(np.mod(theta + np.pi / 2, 2 * np.pi) / (2 * np.pi / 3)).astype(int) % 3
        return (k[..., None] == np.arange(3)).astype(float)
    raise ValueError(f"unknown pattern {pattern!r} (one of {', '.join(PATTERNS)})")


def painted_texture(pattern, colours, *, size=(512, 256), softness=0.0, wavelengths_nm=None):
    """A reflectance texture painted with ColorChecker reflectances.

    Parameters
    ----------
    pattern : {"two", "four", "stripes", "disc", "checker", "lines", "gradient", "three", "mottle", "cells"}
        Region layout in UV; boundaries pass through :data:`HIGHLIGHT_UV` ("checker": a 12 × 6 checkerboard of
        three colours; "lines": thin lines of constant v on a background; "gradient": a linear blend in v over
        the whole object; "three": three 120° sectors meeting at the highlight; "mottle": a smooth random field
        blending two colours everywhere; "cells": irregular Voronoi patches of four colours, placed anywhere).
    colours : sequence of str
        ColorChecker patch names (or TCS/VS sample names), one per region (2 for "two"/"disc"/"lines"/"gradient"/
        "mottle", 3 for "checker"/"three", 4 for "four"/"stripes"/"cells"; "lines": background, then lines).
    size : (int, int)
        Texture width and height (texels).
    softness : float
        Width of the boundaries in UV units (0: sharp).
    wavelengths_nm : array, optional
        Channel wavelengths (default :data:`reflectfit.textures.TEXTURE_WAVELENGTHS_NM`).

    Returns
    -------
    (ReflectanceTexture, weights)
        The texture (``seen`` = 1) and the region weights at the texel centres, array (H, W, R).
    """
    from .textures import TEXTURE_WAVELENGTHS_NM

    wl = TEXTURE_WAVELENGTHS_NM if wavelengths_nm is None else np.asarray(wavelengths_nm, float)
    W, H = size
    u = (np.arange(W) + 0.5) / W
    v = (np.arange(H) + 0.5) / H
    U, V = np.meshgrid(u, v)
    weights = _region_weights(pattern, U, V, softness)
    if weights.shape[-1] != len(colours):
        raise ValueError(f"pattern {pattern!r} has {weights.shape[-1]} regions, got {len(colours)} colours")
    spectra = colourchecker_spectra(colours, wl)
    return ReflectanceTexture.from_regions(weights, spectra, wl, name=f"painted {pattern}"), weights


def region_purity(pattern, size, *, softness=0.0, n=4):
    """Largest region weight over an n × n grid inside each texel of a W×H texture, minimum over the grid, and
    the region: arrays (H, W) (purity 1 = the texel lies wholly inside one region)."""
    W, H = size
    off = (np.arange(n) + 0.5) / n
    u = (np.arange(W)[:, None] + off[None, :]).ravel() / W
    v = (np.arange(H)[:, None] + off[None, :]).ravel() / H
    U, V = np.meshgrid(u, v)
    w = _region_weights(pattern, U, V, softness).reshape(H, n, W, n, -1)
    label = np.argmax(w.mean(axis=(1, 3)), axis=-1)
    top = np.take_along_axis(w, label[:, None, :, None, None], axis=-1)[..., 0]
    return top.min(axis=(1, 3)), label


__all__.append("region_purity")


def textured_params(texture_path, texture, *, alpha=0.35, beta=3.0, gamma=0.12, n=1.5, illuminant="D65",
                    intensity_560=60.0):
    """True parameters for a painted object: ``texture`` written to ``texture_path``; E a colour-science
    illuminant (by name) or a :class:`Spectrum`, scaled to ``intensity_560`` at 560 nm."""
    from .params import ModelParams
    from .spectra import named_illuminant

    texture.write(texture_path)
    spd = illuminant if isinstance(illuminant, Spectrum) else named_illuminant(illuminant)
    E = spd(GRID_NM)
    E = E / np.interp(560.0, GRID_NM, E) * intensity_560
    return ModelParams(alpha=alpha, beta=beta, gamma=gamma, n=n, reflectance=texture,
                       illuminant=Spectrum(GRID_NM, E, name=spd.name))


def texel_delta_e00(estimate, truth_fn, mask, *, illuminant="D65"):
    """Per-texel CIEDE2000 of the estimated body colour against the truth under ``illuminant`` (CIE 1931 2°),
    after one global scale of the estimate (least squares over the ``mask`` texels, 400–700 nm).

    Parameters
    ----------
    estimate : ReflectanceTexture
    truth_fn : callable
        ``truth_fn(u, v, wavelengths_nm)`` → true S, array (N, C), at texel centres.
    mask : array (H, W) of bool
        Texels to compare (seen, wholly inside one region).

    Returns
    -------
    (delta_e (M,), scale)
    """
    from .textures import reflectance_delta_e00

    W, H = estimate.width, estimate.height
    ys, xs = np.nonzero(mask)
    wl = np.arange(380.0, 780.0 + 1e-9, 10.0)
    est = estimate.at(wl)[ys, xs]
    true = truth_fn((xs + 0.5) / W, (ys + 0.5) / H, wl)
    vis = (wl >= 400) & (wl <= 700)
    k = float(np.sum(est[:, vis] * true[:, vis]) / np.sum(est[:, vis] ** 2))
    return reflectance_delta_e00(k * est, true, wl, illuminant), k


def truth_function(pattern, colours, *, softness=0.0):
    """``truth_fn(u, v, wavelengths_nm)`` for :func:`texel_delta_e00`: the painted reflectance at (u, v)."""
    def fn(u, v, wavelengths_nm):
        w = _region_weights(pattern, np.asarray(u, float), np.asarray(v, float), softness)
        return w @ colourchecker_spectra(colours, wavelengths_nm)
    return fn


__all__.append("truth_function")


def raster_truth_function(texture):
    """``truth_fn(u, v, wavelengths_nm)`` for :func:`texel_delta_e00`: the reflectance a render of ``texture``
    (a :class:`~reflectfit.textures.ReflectanceTexture`, e.g. :func:`painted_texture`'s) shows at (u, v) — its
    bilinear field, texel centres at ((x + ½)/W, (y + ½)/H), wrapped in u and v, as the ``spectral_bitmap`` plugin
    filters it (its default filter and wrap mode).

    A pattern sampled at texel centres is held at the raster's resolution: a boundary ramps over one texel of the
    raster, a line a few texels wide (``"lines"``) keeps its full colour only between its first and last texel
    centres. Against this truth an estimate is scored on what the capture could show, :func:`truth_function`'s
    sharp pattern on what was meant."""
    W, H = texture.width, texture.height
    resampled = {}                              # the raster at each wavelength grid asked for (as the plugin: linear)

    def fn(u, v, wavelengths_nm):
        wl = np.asarray(wavelengths_nm, float).ravel()
        key = wl.tobytes()
        if key not in resampled:
            resampled[key] = texture.at(wl)
        values = resampled[key]
        x = np.asarray(u, float) * W - 0.5
        y = np.asarray(v, float) * H - 0.5
        x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
        tx, ty = x - x0, y - y0
        out = 0.0
        for dx, wx in ((0, 1.0 - tx), (1, tx)):
            for dy, wy in ((0, 1.0 - ty), (1, ty)):
                out = out + (wx * wy)[:, None] * values[np.mod(y0 + dy, H), np.mod(x0 + dx, W)]
        return out
    return fn


__all__.append("raster_truth_function")


#: The island of face k of :func:`write_box_obj`'s UV atlas: column k mod 3, row k // 3 of a 3 × 2 grid (in the
#: OBJ's vt coordinates, which Mitsuba's loader flips in v), each a square within a margin of BOX_UV_MARGIN.
BOX_UV_MARGIN = 0.02
#: Face k's outward normal, then its two edge directions (s, t) with s × t = normal (the box's local frame).
BOX_FACES = (((0, 0, 1), (1, 0, 0), (0, 1, 0)), ((1, 0, 0), (0, 0, -1), (0, 1, 0)),
             ((0, 1, 0), (1, 0, 0), (0, 0, -1)), ((-1, 0, 0), (0, 0, 1), (0, 1, 0)),
             ((0, -1, 0), (1, 0, 0), (0, 0, 1)), ((0, 0, -1), (-1, 0, 0), (0, 1, 0)))


def write_box_obj(path, euler_xyz_deg, *, half_size=0.75):
    """Write a box (a cube of side 2 ``half_size``, scene units, centred at the origin) as a Wavefront OBJ with a
    UV atlas of six islands (:data:`BOX_FACES`, :data:`BOX_UV_MARGIN`), turned by the extrinsic x, y, z rotation
    ``euler_xyz_deg`` (degrees): a painted package, whose UV seams run along every edge. Load it in Mitsuba
    with ``face_normals`` true (flat faces)."""
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_euler("xyz", euler_xyz_deg, degrees=True)
    m = BOX_UV_MARGIN
    v, vt, f = [], [], []
    for k, (n, a, b) in enumerate(BOX_FACES):
        n, a, b = (np.array(e, float) for e in (n, a, b))
        u0, v0 = (k % 3) / 3 + m, (k // 3) / 2 + m
        du, dv = 1 / 3 - 2 * m, 1 / 2 - 2 * m
        for s, t in ((0, 0), (1, 0), (1, 1), (0, 1)):
            v.append(rot.apply(half_size * (n + (2 * s - 1) * a + (2 * t - 1) * b)))
            vt.append((u0 + s * du, v0 + t * dv))
        f += [(4 * k, 4 * k + 1, 4 * k + 2), (4 * k, 4 * k + 2, 4 * k + 3)]
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v] + [f"vt {s:.6f} {t:.6f}" for s, t in vt]
    lines += ["f " + " ".join(f"{i + 1}/{i + 1}" for i in tri) for tri in f]
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


def box_atlas_faces(width, height):
    """Face index (0–5, −1 in the margins) and the face's own coordinates (s, t) in 0..1 of each texel of a
    ``width`` × ``height`` texture on :func:`write_box_obj`'s atlas, in the texture array's rows (arrays (H, W))."""
    U, V = np.meshgrid((np.arange(width) + 0.5) / width, (np.arange(height) + 0.5) / height)
    V = 1.0 - V                                       # array row 0 is the OBJ's vt = 1 (measured on a render)
    face = np.full(U.shape, -1)
    s, t = np.zeros(U.shape), np.zeros(U.shape)
    m = BOX_UV_MARGIN
    for k in range(6):
        ls = (U - (k % 3) / 3 - m) / (1 / 3 - 2 * m)
        lt = (V - (k // 3) / 2 - m) / (1 / 2 - 2 * m)
        inside = (ls >= 0) & (ls < 1) & (lt >= 0) & (lt < 1)
        face[inside], s[inside], t[inside] = k, ls[inside], lt[inside]
    return face, s, t


__all__ += ["write_box_obj", "box_atlas_faces", "BOX_FACES", "BOX_UV_MARGIN"]
