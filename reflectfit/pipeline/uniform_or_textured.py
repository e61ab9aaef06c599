"""One reflectance or a reflectance texture: what ``reflectfit estimate`` and ``reflectfit batch`` run.

:func:`estimate_object` runs the uniform pipeline (:func:`.estimate.estimate`) and, for an object with UV
coordinates whose body colour the uniform fit's residual shows varying over the surface
(:mod:`.texture_decision`), the textured one instead (:func:`.texture.estimate_texture`, refined through the
renderer by default, :mod:`.texture_refine`, then its sharp boundaries reconstructed below the texel size by
default, :mod:`.texture_edges`); ``kind`` forces either. :func:`write_object_outputs` writes the files
of whichever it is.
"""

from ..errors import InputError

__all__ = ["estimate_object", "write_object_outputs", "check_options", "texture_memory_bytes", "KINDS",
           "TEXTURE_BYTES_PER_TEXEL", "TEXTURE_BASE_BYTES"]

#: Peak memory of a textured estimate per texel (bytes), with the default refinement and sharp edges: an upper
#: bound from ``reflectfit estimate --textured --texture-size S S`` on the 256×192 capture of a painted sphere
#: (peak RSS 3.0 GiB at 1024², past 9.9 GiB at 2048² when stopped after 400 s; about 1.1 GiB at the default
#: 846×550; benchmarks/RESULTS_textures.md, "Texture size and memory"). Used to refuse a ``--texture-size`` that
#: the machine's memory cannot hold, before anything is read.
TEXTURE_BYTES_PER_TEXEL = 3500
#: Memory of a textured estimate besides its texels (bytes): the renderer, the capture and the uniform fit.
TEXTURE_BASE_BYTES = 600 * 2 ** 20
#: A ``--texture-size`` predicted to need more than this (the issue's 4 GiB budget) is warned about.
TEXTURE_WARN_BYTES = 4 * 2 ** 30


def texture_memory_bytes(width, height):
    """Peak memory (bytes) that a textured estimate of a ``width`` × ``height`` texture needs, an upper bound
    (:data:`TEXTURE_BYTES_PER_TEXEL`, :data:`TEXTURE_BASE_BYTES`)."""
    return TEXTURE_BASE_BYTES + TEXTURE_BYTES_PER_TEXEL * int(width) * int(height)


def available_memory_bytes():
    """Memory this process may still use (bytes): ``MemAvailable`` of /proc/meminfo, else the physical memory;
    None when neither is known."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        import os

        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


#: ``auto``: the evidence decides (objects with UVs; others are uniform); ``uniform``: one S(λ) (SPEC §3);
#: ``textured``: a reflectance texture (SPEC §7; the object needs UVs).
KINDS = ("auto", "uniform", "textured")


def estimate_object(captures, scenes, camera, *, kind="auto", texture_size=None, materials=None,
                    refine_texture=None, sharp_edges=None, progress=None, notices=None, **options):
    """The uniform or the textured estimate of the object, as ``kind`` and the evidence say.

    Parameters
    ----------
    captures, scenes, camera
        As for :func:`.estimate.estimate` (scenes loaded).
    kind : {"auto", "uniform", "textured"}
    texture_size : (int, int), optional
        Texture size (texels) of a textured estimate.
    materials : int, optional
        Regularise a texture towards this many reflectances (:mod:`.texture_materials`; no refinement then).
    refine_texture : bool, optional
        Refine a texture by differentiable rendering; default: yes, unless ``materials``.
    sharp_edges : bool, optional
        Reconstruct a texture's sharp colour boundaries below the texel size (:mod:`.texture_edges`, after the
        refinement); default: yes, unless ``materials``.
    progress : callable or bool, optional
        As for :func:`.estimate.estimate`.
    notices : list, optional
        Receives one-line notices for the user (that the object was found textured, and why).
    **options
        Keywords of :func:`.estimate.estimate` (saturation, mask, valid, capture_names, refine_iterations,
        refine_spp, seed, refine_light, noise, illuminant).

    Returns
    -------
    EstimateResult or TextureEstimate
        ``result.params.textured`` for a texture.
    """
    from ..forward.scene import has_uv
    from .estimate import TexturedObject, estimate

    notices = notices if notices is not None else []
    texture_options = check_options(kind, texture_size=texture_size, materials=materials,
                                    refine_texture=refine_texture, refine_light=options.get("refine_light"),
                                    sharp_edges=sharp_edges)
    with_uv = all(has_uv(s) for s in scenes)
    if kind != "textured" and not with_uv and texture_options:
        raise InputError(f"{texture_options[0]} applies to a textured estimate (the object needs UV coordinates)")
    evidence = None
    if kind != "textured":
        try:
            result = estimate(captures, scenes, camera, progress=progress,
                              texture_check=with_uv and kind == "auto", **options)
        except TexturedObject as found:
            evidence = found.evidence
            notices.append(f"textured object: {evidence.describe()}; estimating a reflectance texture (--uniform "
                           "for one reflectance)")
        else:
            ev = result.params.extra.get("diagnostics", {}).get("texture_evidence") if result.params.extra else None
            if with_uv and kind == "auto" and isinstance(ev, dict) and int(ev.get("windows", 1)) == 0:
                result.warnings.insert(0, "could not tell whether the body colour varies: the uniform fit's highlight "
                                          "covers the whole object (no body-dominated pixels to compare), so one "
                                          "reflectance was estimated; if the object is painted, run with --textured")
            if texture_options and with_uv:
                result.warnings.insert(0, f"{texture_options[0]} not applied: the object is estimated as uniform "
                                          "(one reflectance; its body colour does not vary beyond the noise); give "
                                          "--textured to force a texture")
            return result
    try:
        tex = _texture(captures, scenes, camera, texture_size, materials, refine_texture, progress, options,
                       sharp_edges=sharp_edges)
    except InputError as e:
        if kind == "textured":
            raise
        # not analysable as a texture (e.g. too few pixels): the uniform estimate, with the reason
        result = estimate(captures, scenes, camera, progress=progress, **options)
        result.warnings.insert(0, f"the body colour varies over the surface, but the capture cannot be analysed as "
                                  f"a texture ({e}); one reflectance was estimated")
        return result
    if evidence is not None:
        tex.params.extra.setdefault("diagnostics", {})["texture_evidence"] = evidence.to_json()
    if materials is not None:
        from .texture_materials import apply_materials

        tex = apply_materials(tex, materials)       # an impossible K stops here, before any output
    return tex


def check_options(kind, *, texture_size=None, materials=None, refine_texture=None, refine_light=False,
                  sharp_edges=None, warn=True):
    """Refuse impossible combinations with a one-line :class:`InputError` (before anything is read or estimated);
    returns the texture options given (their flags). With ``warn``, a ``--texture-size`` predicted past
    :data:`TEXTURE_WARN_BYTES` gets a warning (:func:`estimate_object` gives it; a caller that checks early passes
    False so that it is not given twice)."""
    if kind not in KINDS:
        raise InputError(f"kind '{kind}': choose from {', '.join(KINDS)}")
    texture_options = [name for name, given in (("--texture-size", texture_size is not None),
                                                ("--materials", materials is not None),
                                                ("--refine-texture", bool(refine_texture)),
                                                ("--sharp-edges", bool(sharp_edges))) if given]
    if texture_options and (kind == "uniform" or refine_light):
        raise InputError(f"{texture_options[0]} applies to a textured estimate (SPEC §7); "
                         + ("--uniform asks" if kind == "uniform" else "--refine-light asks")
                         + " for one reflectance (SPEC §3)")
    if kind == "textured" and refine_light:
        raise InputError("--refine-light applies to a uniform estimate (SPEC §3); it cannot be combined with "
                         "--textured")
    if materials is not None and refine_texture:
        raise InputError("--refine-texture and --materials cannot be combined (the materials' weights describe the "
                         "classical texture); give one of them")
    if materials is not None and sharp_edges:
        raise InputError("--sharp-edges and --materials cannot be combined (the materials' weights describe the "
                         "classical texels); give one of them")
    if texture_size is not None and kind != "uniform":
        need, have = texture_memory_bytes(*texture_size), available_memory_bytes()
        if have is not None and need > have:
            gib = 2 ** 30
            side = int(((have - TEXTURE_BASE_BYTES) / TEXTURE_BYTES_PER_TEXEL) ** 0.5) if have > TEXTURE_BASE_BYTES else 0
            raise InputError(f"--texture-size {texture_size[0]} {texture_size[1]}: a texture of "
                             f"{texture_size[0] * texture_size[1] / 1e6:.1f} M texels needs about {need / gib:.0f} GiB "
                             f"of memory and {have / gib:.0f} GiB is available; ask for at most about {side}×{side} "
                             "texels, or leave --texture-size out (the size then follows the capture's footprint)")
        if warn and need > TEXTURE_WARN_BYTES:
            import warnings

            warnings.warn(f"--texture-size {texture_size[0]} {texture_size[1]}: the estimate will need about "
                          f"{need / 2 ** 30:.0f} GiB of memory and take minutes (the default size follows the "
                          "capture's footprint)")
    if materials is not None and texture_size is not None and materials > texture_size[0] * texture_size[1]:
        raise InputError(f"--materials {materials}: more materials than the {texture_size[0] * texture_size[1]} "
                         "texels of --texture-size")
    return texture_options


def _texture(captures, scenes, camera, texture_size, materials, refine_texture, progress, options, *,
             sharp_edges=None):
    from .estimate import Progress
    from .texture import apply_texture_refinement, estimate_texture
    from .texture_edges import apply_edge_reconstruction

    refine = refine_texture if refine_texture is not None else materials is None
    edges = sharp_edges if sharp_edges is not None else materials is None
    own = progress is None
    report = Progress() if own else (progress or None)
    try:
        tex = estimate_texture(captures, scenes, camera, saturation=options.get("saturation"),
                               mask=options.get("mask"), valid=options.get("valid"), texture_size=texture_size,
                               progress=report, capture_names=options.get("capture_names"),
                               illuminant=options.get("illuminant"), sharp_edges=False, seed=options.get("seed", 1))
        if refine:
            tex = apply_texture_refinement(tex, captures, camera, progress=report, seed=options.get("seed", 1))
        if edges:                                    # last: on the refined texture, once
            tex = apply_edge_reconstruction(tex, captures, camera, progress=report)
    finally:
        if own:
            report.close()
    return tex


def write_object_outputs(result, captures, camera, out):
    """Write the output files of :func:`estimate_object`'s result into ``out``: (file names, re-render relative
    RMSE per capture)."""
    if result.params.textured:
        from .offsets import subtract_offsets
        from .texture_report import write_texture_outputs

        # the captures as fitted: less the offsets subtracted before the fit (diagnostics "offsets")
        captures = subtract_offsets(captures, (result.params.extra or {}).get("diagnostics", {}).get("offsets"))
        return write_texture_outputs(result, captures, result.scenes, camera, out)
    from .report import write_outputs

    return write_outputs(result, out)
