"""What is seen: loading a Mitsuba XML scene for reflectfit (SPEC §3), and reloading it with other parameters.

* The object is the shape whose BSDF has ``id="object"``; with parameters, that BSDF is replaced by a
  ``torrance_sparrow`` BSDF carrying them.
* The sensor's film is replaced by a ``specfilm`` with the camera's bands, keeping width, height and the
  reconstruction filter (box when the scene gives none).
* Every point emitter gets the parameters' illuminant E(λ) as its radiant intensity.

Spectra enter the scene as ``regular`` spectra on :data:`reflectfit.spectra.GRID_NM`, so that their values are
differentiable parameters (``reflectance.values``, ``intensity.values``).

Defines :class:`LoadedScene`, :func:`load_scene`, :func:`reload_with_params` (the same view with other
parameters, optionally differentiable or limited to direct light), :func:`interreflection_depth`,
:func:`put_params`, :func:`bsdf_xml`, :func:`spectrum_xml`, :func:`load_xml`, :func:`distance_to_object`, and
:func:`channel_order` / :func:`to_band_array` (the film's channels in the camera's band order).
Rendering these scenes is :mod:`reflectfit.forward.render`.
"""

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._files import require_readable
from ..errors import InputError
from ..spectra import GRID_NM, Spectrum, luminance

__all__ = ["LoadedScene", "load_scene", "reload_with_params", "interreflection_depth", "integrator_of",
           "DIRECT_DEPTH", "put_params", "bsdf_xml", "spectrum_xml", "spectrum_dict", "load_xml", "distance_to_object",
           "channel_order", "to_band_array",
           "OBJECT_ID", "PATH_INTEGRATORS", "has_uv", "require_uv", "set_light_positions", "light_emitters", "INNER_ID",
           "ATTACHED_ID", "WRAPPERS", "object_initial_guess", "emitter_intensity", "reference_luminance",
           "scene_illuminant"]

OBJECT_ID = "object"


def _fmt(x):
    return f"{float(x):.9g}"


def spectrum_xml(name, spectrum, grid=GRID_NM):
    """A ``<spectrum type="regular">`` element on ``grid`` for a :class:`Spectrum` (constant beyond its ends)."""
    values = ", ".join(_fmt(v) for v in spectrum(grid))
    return (f'<spectrum type="regular" name="{name}">'
            f'<float name="wavelength_min" value="{_fmt(grid[0])}"/>'
            f'<float name="wavelength_max" value="{_fmt(grid[-1])}"/>'
            f'<string name="values" value="{values}"/></spectrum>')


def spectrum_dict(spectrum, grid=GRID_NM):
    """A Mitsuba ``regular`` spectrum dict (for ``mi.load_dict``) on ``grid`` for a :class:`Spectrum`, the same
    values as :func:`spectrum_xml` puts in a scene."""
    return {"type": "regular", "wavelength_min": float(grid[0]), "wavelength_max": float(grid[-1]),
            "values": ", ".join(_fmt(v) for v in spectrum(grid))}


def bsdf_xml(params, *, bsdf_id=OBJECT_ID, indent=None):
    """The Mitsuba XML ``<bsdf type="torrance_sparrow">`` element for :class:`~reflectfit.params.ModelParams`."""
    parts = [f'<bsdf type="torrance_sparrow" id="{bsdf_id}">',
             f'<float name="alpha" value="{_fmt(params.alpha)}"/>',
             f'<float name="beta" value="{_fmt(params.beta)}"/>',
             f'<float name="gamma" value="{_fmt(params.gamma)}"/>']
    if isinstance(params.n, Spectrum):
        parts.append(spectrum_xml("n", params.n))
    else:
        parts.append(f'<float name="n" value="{_fmt(params.n)}"/>')
    if getattr(params, "textured", False):
        parts.append(params.reflectance.xml("reflectance"))      # a spectral_bitmap texture (SPEC §7)
    else:
        parts.append(spectrum_xml("reflectance", params.reflectance))
    parts.append("</bsdf>")
    if indent is None:
        return "".join(parts)
    pad = " " * indent
    return "\n".join([parts[0]] + [pad + p for p in parts[1:-1]] + [parts[-1]])


def _substitute_defaults(root, overrides):
    defaults = {}
    for el in list(root):
        if el.tag == "default":
            defaults[el.get("name")] = el.get("value")
    defaults.update({k: str(v) for k, v in (overrides or {}).items()})
    pattern = re.compile(r"\$(\w+)")
    for el in root.iter():
        for k, v in list(el.attrib.items()):
            if "$" in v:
                el.set(k, pattern.sub(lambda m: defaults.get(m.group(1), m.group(0)), v))
    for el in list(root):
        if el.tag == "default":
            root.remove(el)


def _one_emitter_sample(root, path):
    """Set the emitter samples of every ``direct`` integrator to 1 when the scene has point or spot lights.

    Mitsuba 3's ``direct`` integrator adds each of its ``emitter_samples`` samples of a delta light (point, spot)
    at full weight instead of 1/N (mitsuba3 issue #1861), so with N > 1 — set directly or through
    ``shading_samples`` — those lights render N times too bright: unlike a real capture and unlike reflectfit's
    classical model, so the renders, the re-render check and the refinement would disagree with the fit (on a
    sphere with N = 4: γ 38 % off, the re-render's relative RMSE 0.31). One sample is exact for a delta light;
    BSDF samples never hit one. Warns once (one line) when it changes a scene."""
    if not any(e.get("type") in ("point", "spot") for e in root.iter("emitter")):
        return
    for el in root.iter("integrator"):
        if el.get("type") != "direct":
            continue
        values = {c.get("name"): c for c in el if c.tag == "integer" and c.get("name") in
                  ("emitter_samples", "shading_samples", "bsdf_samples")}
        try:
            n = int(values.get("emitter_samples", values.get("shading_samples")).get("value")) \
                if ("emitter_samples" in values or "shading_samples" in values) else 1
        except (TypeError, ValueError):
            continue                                   # Mitsuba reports a malformed value itself
        if n <= 1:
            continue
        shading = values.pop("shading_samples", None)
        if shading is not None:                        # it stood for both: keep its BSDF half
            el.remove(shading)
            if "bsdf_samples" not in values:
                el.append(ET.fromstring(f'<integer name="bsdf_samples" value="{shading.get("value")}"/>'))
        if "emitter_samples" in values:
            values["emitter_samples"].set("value", "1")
        else:
            el.append(ET.fromstring('<integer name="emitter_samples" value="1"/>'))
        import warnings

        warnings.warn(f"{path}: the direct integrator's emitter samples ({n}) set to 1: Mitsuba 3 weights each "
                      "sample of a point or spot light fully (mitsuba3 issue #1861), which would render them "
                      f"{n} times too bright")


def _int_child(el, name, default):
    for child in el:
        if child.tag == "integer" and child.get("name") == name:
            try:
                return int(child.get("value"))
            except (TypeError, ValueError):
                raise InputError(f"film {name} '{child.get('value')}' is not an integer") from None
    return default


#: Id given to the object's ``torrance_sparrow`` BSDF when the scene's ``id="object"`` is on a wrapper around it
#: (``twosided``) and the inner BSDF has none.
INNER_ID = "object_torrance_sparrow"
#: Id given to the BSDF attached to the object's shape when it is nested in the shape without an id.
ATTACHED_ID = "object_attached_bsdf"
#: BSDF plugins that wrap the object's BSDF (the ``torrance_sparrow`` inside is the object's).
WRAPPERS = ("twosided",)


@dataclass
class LoadedScene:
    """A scene ready for reflectfit: the Mitsuba scene plus what the pipeline needs to know about it.

    Attributes
    ----------
    object_bsdf_id : str
        Id of the object's ``torrance_sparrow`` BSDF (``"object"``, or :data:`INNER_ID` inside a wrapper).
    attached_bsdf_id : str
        Id of the BSDF attached to the object's shape(s): the object's BSDF or the wrapper around it.
    light_positions : array of shape (L, 3)
        Positions of the lights the classical fit treats as points, in the order of :attr:`lights`.
    lights : list of dict
        Per light with a position: ``kind`` (``point``, ``spot``, ``area``), and for area lights
        ``projected_area`` (scene units²: radiant intensity = radiance × it).
    """

    scene: object
    camera: object
    path: str
    width: int
    height: int
    xml: str
    light_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    _band_order: list = None
    object_bsdf_id: str = OBJECT_ID
    attached_bsdf_id: str = OBJECT_ID
    lights: list = field(default_factory=list)
    _object_bsdf: object = None
    _object_prefix: str = None

    @property
    def object_shapes(self):
        """The shapes whose BSDF is the object's (found by the BSDF object's id, SPEC §3)."""
        return [sh for sh in self.scene.shapes()
                if sh.bsdf() is not None and sh.bsdf().id() == self.attached_bsdf_id]

    @property
    def object_shape(self):
        shapes = self.object_shapes
        return shapes[0] if shapes else None

    def _find_object_bsdf(self):
        import mitsuba as mi

        if self._object_bsdf is None:
            p = mi.traverse(self.scene)
            for k in p.keys():
                node = p.properties[k][2]
                if isinstance(node, mi.BSDF) and node.id() == self.object_bsdf_id:
                    self._object_bsdf = node
                    self._object_prefix = k[: len(k) - len(k.split(".")[-1])]
                    break
        return self._object_bsdf

    @property
    def object_bsdf(self):
        """The object's ``torrance_sparrow`` BSDF object (inside its wrapper, if any), or ``None``."""
        return self._find_object_bsdf()

    def object_keys(self, params=None):
        """Keys of the object's parameters in ``mi.traverse(self.scene)`` (``params``, when given), found from
        the BSDF object itself — Mitsuba names them by the BSDF's place in the scene (``object.alpha``,
        ``<shape id>.bsdf.alpha``, ``object.brdf_0.alpha``, …).

        Returns
        -------
        dict : ``alpha``, ``beta``, ``gamma``, ``n`` and ``reflectance`` → key (``None`` where absent).
        """
        import mitsuba as mi

        params = params if params is not None else mi.traverse(self.scene)
        bsdf = self._find_object_bsdf()
        prefix = None
        for k in params.keys():
            if params.properties[k][2] is bsdf:
                prefix = k[: len(k) - len(k.split(".")[-1])]
                break
        if prefix is None:
            raise InputError(f"{self.path}: the object's BSDF has no parameters in the scene")
        from ..plugins.torrance_sparrow_bsdf import PARAMETERS, traverse_keys

        found = traverse_keys(params, prefix=prefix)
        return {name: found.get(name) for name in PARAMETERS}

    def light_keys(self, params=None):
        """Per light with a position (:attr:`lights` order): the key of its spectrum in ``mi.traverse`` —
        ``intensity.values`` (point, spot) or ``radiance.values`` (area) — and the factor from radiant intensity
        to that spectrum (1, or 1 / projected area). Entries are ``(key or None, factor)``."""
        import mitsuba as mi

        params = params if params is not None else mi.traverse(self.scene)
        out = []
        for em, info in zip(light_emitters(self.scene), self.lights):
            prefix = None
            for k in params.keys():
                if params.properties[k][2] is em:
                    prefix = k[: len(k) - len(k.split(".")[-1])]
                    break
            name = "radiance.values" if info["kind"] == "area" else "intensity.values"
            key = prefix + name if prefix is not None and prefix + name in params.keys() else None
            factor = 1.0 / info["projected_area"] if info["kind"] == "area" else 1.0
            out.append((key, factor))
        return out


def _light_kind(emitter):
    """``point``, ``spot`` or ``area`` for a Mitsuba emitter the classical fit can place; else ``None``."""
    import mitsuba as mi

    if emitter.is_environment():
        return None
    if emitter.get_shape() is not None:
        return "area"
    if not mi.has_flag(emitter.flags(), mi.EmitterFlags.DeltaPosition):
        return None
    keys = mi.traverse(emitter).keys()
    if "position" in keys:
        return "point"
    if "cutoff_angle" in keys:
        return "spot"
    return None


def light_emitters(scene):
    """The emitters of ``scene`` that have a position (point, spot, area lamps), in ``scene.emitters()`` order —
    the order of :attr:`LoadedScene.light_positions`."""
    return [em for em in scene.emitters() if _light_kind(em) is not None]


def _lights_of(scene):
    """(positions (L, 3), infos) of the lights with a position, in ``scene.emitters()`` order."""
    import mitsuba as mi

    positions, infos = [], []
    for em in scene.emitters():
        kind = _light_kind(em)
        if kind is None:
            continue
        p = mi.traverse(em)
        if kind == "point":
            pos = np.array(p["position"], dtype=float).ravel()[:3]
            infos.append({"kind": kind})
        elif kind == "spot":
            m = np.array(p["to_world"].matrix, dtype=float).reshape(4, 4)
            pos = m[:3, 3]
            infos.append({"kind": kind})
        else:
            shape = em.get_shape()
            bbox = shape.bbox()
            pos = np.array(bbox.center(), dtype=float).ravel()[:3]
            area = float(np.array(shape.surface_area()).ravel()[0])
            flat = str(shape).split("[")[0].strip() in ("Rectangle", "Disk")
            # radiant intensity of a small lamp of radiance L: L × its projected area — the whole area for a
            # flat one seen along its normal, a quarter of the surface for a sphere (or any convex lamp, on
            # average over directions)
            infos.append({"kind": kind, "projected_area": area if flat else area / 4.0,
                          "radius": float(np.sqrt((area if flat else area / 4.0) / np.pi)),   # of a disk as large
                          "shape": "flat" if flat else "solid"})
        positions.append(pos)
    return np.array(positions, dtype=float).reshape(-1, 3), infos


def _object_elements(root, path):
    """The scene's object in its XML: (the element with ``id="object"``, the ``torrance_sparrow`` element inside
    it or it itself, the element attached to the object's shape). Gives the inner and attached elements an id
    when they have none (:data:`INNER_ID`, :data:`ATTACHED_ID`), so that the loaded objects can be found."""
    ids = {el.get("id"): el for el in root.iter() if el.get("id")}
    parent = {c: p for p in root.iter() for c in p}
    marked = [el for el in root.iter("bsdf") if el.get("id") == OBJECT_ID]
    if not marked:
        raise InputError(f'{path}: no BSDF with id="{OBJECT_ID}" (the object to estimate or render)')
    if len(marked) > 1:
        raise InputError(f'{path}: more than one BSDF with id="{OBJECT_ID}"')
    marked = marked[0]
    inner = marked
    while inner.get("type") in WRAPPERS:
        children = [c for c in inner if c.tag in ("bsdf", "ref")]
        if not children:
            break
        child = children[0]
        if child.tag == "ref":
            child = ids.get(child.get("id"))
            if child is None or child.tag != "bsdf":
                raise InputError(f'{path}: the wrapper BSDF with id="{OBJECT_ID}" refers to no BSDF')
        inner = child
    if inner is not marked and not inner.get("id"):
        inner.set("id", INNER_ID)
    # the element attached to the shape: the outermost BSDF around the marked one, following references from
    # top-level wrappers (<bsdf type="twosided" id="coat"><ref id="object"/></bsdf>)
    attached = marked
    for _ in range(16):
        while parent.get(attached) is not None and parent[attached].tag == "bsdf":
            attached = parent[attached]
        if parent.get(attached) is root and attached.get("id"):
            refs = [p for p in root.iter("bsdf") if any(c.tag == "ref" and c.get("id") == attached.get("id")
                                                         for c in p)]
            if refs:
                attached = refs[0]
                continue
        break
    if not attached.get("id"):
        attached.set("id", ATTACHED_ID)
    return marked, inner, attached


def put_params(root, params=None, *, illuminant=None, lights=None):
    """Edit a scene's XML tree in place: ``params`` as the object's ``torrance_sparrow`` BSDF (in place of the BSDF
    with ``id="object"``, or of the BSDF inside it when that is a wrapper such as ``twosided``), and
    ``illuminant`` (default ``params.illuminant``) as the radiant intensity of every point and spot emitter.
    Either may be ``None`` (left as it is).

    Parameters
    ----------
    lights : list of dict, optional
        :attr:`LoadedScene.lights` of the scene: area emitters (radiance = intensity / projected area) get the
        illuminant too, in the order of their ``<emitter type="area">`` elements.
    """
    if params is not None:
        parent = {c: p for p in root.iter() for c in p}
        marked, inner, _ = _object_elements(root, "scene")
        if inner is marked and marked.get("type") in WRAPPERS:       # a wrapper with its default BSDF inside
            marked.insert(0, ET.fromstring(bsdf_xml(params, bsdf_id=INNER_ID)))
        else:
            p = parent[inner]
            i = list(p).index(inner)
            p.remove(inner)
            p.insert(i, ET.fromstring(bsdf_xml(params, bsdf_id=inner.get("id"))))
    intensity = illuminant if illuminant is not None else (params.illuminant if params is not None else None)
    if intensity is not None:
        for em in [e for e in root.iter("emitter") if e.get("type") in ("point", "spot")]:
            for child in [c for c in em if c.get("name") == "intensity"]:
                em.remove(child)
            em.append(ET.fromstring(spectrum_xml("intensity", intensity)))
        areas = [info for info in (lights or []) if info["kind"] == "area"]
        for em, info in zip([e for e in root.iter("emitter") if e.get("type") == "area"], areas):
            for child in [c for c in em if c.get("name") == "radiance"]:
                em.remove(child)
            em.append(ET.fromstring(spectrum_xml("radiance", intensity.scaled(1.0 / info["projected_area"]))))


def set_light_positions(root, positions, kinds=None):
    """Move the point and spot emitters of a scene's XML tree (in document order) to ``positions`` (L, 3),
    scene units; a spot keeps its orientation.

    Parameters
    ----------
    kinds : list of str, optional
        The kind of each light of ``positions`` (:attr:`LoadedScene.lights`): entries of area lamps are skipped
        (an area lamp stays where its shape is). Default: every entry is a point or spot emitter.
    """
    positions = np.asarray(positions, float).reshape(-1, 3)
    if kinds is not None:
        positions = positions[[k in ("point", "spot") for k in kinds]]
    emitters = [em for em in root.iter("emitter") if em.get("type") in ("point", "spot")]
    for em, (x, y, z) in zip(emitters, positions):
        if em.get("type") == "point":
            for child in [c for c in em if c.get("name") in ("position", "to_world")]:
                em.remove(child)
            em.append(ET.fromstring(f'<point name="position" x="{_fmt(x)}" y="{_fmt(y)}" z="{_fmt(z)}"/>'))
            continue
        m = np.eye(4)
        for tw in [c for c in em if c.get("name") == "to_world"]:
            m = _matrix_of(tw)
            em.remove(tw)
        m[:3, 3] = (x, y, z)
        em.append(ET.fromstring('<transform name="to_world"><matrix value="'
                                + " ".join(_fmt(v) for v in m.ravel()) + '"/></transform>'))


def _matrix_of(transform_element):
    """The 4×4 matrix of a ``<transform>`` element (evaluated by Mitsuba)."""
    import mitsuba as mi

    xml = ('<scene version="3.0.0"><emitter type="spot">' + ET.tostring(transform_element, encoding="unicode")
           + '</emitter></scene>')
    em = mi.load_string(xml).emitters()[0]
    return np.array(mi.traverse(em)["to_world"].matrix, dtype=float).reshape(4, 4)


def load_scene(path, camera, params=None, *, illuminant=None, defaults=None, integrator=None):
    """Load a Mitsuba XML scene for the ``camera`` (a :class:`~reflectfit.sensors.Camera`).

    Parameters
    ----------
    path : str or Path
        Mitsuba 3 XML scene with one sensor, a shape whose BSDF has ``id="object"`` and point emitter(s).
    camera : Camera
        Its bands replace the scene's film (width, height and rfilter kept; box filter when none).
    params : ModelParams, optional
        Put on the object (BSDF) and on every point emitter (illuminant as radiant intensity).
    illuminant : Spectrum, optional
        Radiant intensity for the point emitters instead of ``params.illuminant``.
    defaults : dict, optional
        Values for the scene's ``$name`` defaults.
    integrator : str or None
        Replace the scene's integrator by this type (e.g. ``"direct"``) when given.
    """
    import mitsuba as mi

    from .._variant import ensure_variant

    ensure_variant()
    require_readable(path, "scene file")
    try:
        tree = ET.parse(str(path))
    except ET.ParseError as exc:
        raise InputError(f"{path}: not valid XML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read scene ({exc})") from None
    root = tree.getroot()
    if root.tag != "scene":
        raise InputError(f"{path}: root element must be <scene>")
    _substitute_defaults(root, defaults)

    # -- the object and the lights --------------------------------------------------------------------------
    _object_elements(root, path)                      # one BSDF with id="object" (errors otherwise)
    if not list(root.iter("emitter")):
        raise InputError(f"{path}: no emitter (e.g. <emitter type=\"point\">) in the scene")
    put_params(root, params, illuminant=illuminant)
    _, inner, attached = _object_elements(root, path)
    if inner.get("type") != "torrance_sparrow":
        raise InputError(f'{path}: the BSDF with id="{OBJECT_ID}" must be of type torrance_sparrow (or a '
                         f'twosided wrapping one), not {inner.get("type")}')

    # -- the sensor / film ---------------------------------------------------------------------------------
    sensors = [el for el in root.iter("sensor")]
    if len(sensors) != 1:
        raise InputError(f"{path}: expected exactly one <sensor>, found {len(sensors)}")
    films = [c for c in sensors[0] if c.tag == "film"]
    width, height, rfilter = 768, 576, None
    if films:
        width = _int_child(films[0], "width", width)
        height = _int_child(films[0], "height", height)
        rf = [c for c in films[0] if c.tag == "rfilter"]
        rfilter = rf[0] if rf else None
        sensors[0].remove(films[0])
    film = ET.fromstring(f'<film type="specfilm"><integer name="width" value="{width}"/>'
                         f'<integer name="height" value="{height}"/>'
                         f'<string name="component_format" value="float32"/>'
                         + "".join(camera.film_xml_children()) + "</film>")
    film.append(rfilter if rfilter is not None else ET.fromstring('<rfilter type="box"/>'))
    sensors[0].append(film)

    if integrator is not None:
        for el in [c for c in root if c.tag == "integrator"]:
            root.remove(el)
        root.insert(0, ET.fromstring(f'<integrator type="{integrator}"/>'))
    _one_emitter_sample(root, path)

    xml = ET.tostring(root, encoding="unicode")
    try:
        scene = load_xml(xml, Path(path).resolve().parent)
    except Exception as exc:  # noqa: BLE001 - Mitsuba raises RuntimeError with multi-line messages
        msg = " ".join(str(exc).split())
        msg = re.sub(r"^\[[^\]]*\]\s*", "", msg)
        raise InputError(f"{path}: Mitsuba cannot load the scene ({msg[:300]})") from None

    loaded = LoadedScene(scene=scene, camera=camera, path=str(path), width=width, height=height, xml=xml,
                         object_bsdf_id=inner.get("id"), attached_bsdf_id=attached.get("id"))
    if loaded.object_shape is None:
        raise InputError(f'{path}: the BSDF with id="{OBJECT_ID}" is not attached to any shape')
    if _object_is_textured(root):
        require_uv(loaded)
    loaded.light_positions, loaded.lights = _lights_of(scene)
    intensity = illuminant if illuminant is not None else (params.illuminant if params is not None else None)
    if intensity is not None and any(info["kind"] == "area" for info in loaded.lights):
        # area lamps get the illuminant as radiance = radiant intensity / projected area (known once loaded)
        root = ET.fromstring(xml)
        put_params(root, None, illuminant=intensity, lights=loaded.lights)
        loaded = _reloaded(loaded, ET.tostring(root, encoding="unicode"))
    return loaded


def _reloaded(loaded, xml):
    """``loaded`` with its scene loaded again from ``xml`` (same view, film and path)."""
    scene = load_xml(xml, Path(loaded.path).resolve().parent)
    out = LoadedScene(scene=scene, camera=loaded.camera, path=loaded.path, width=loaded.width,
                      height=loaded.height, xml=xml, object_bsdf_id=loaded.object_bsdf_id,
                      attached_bsdf_id=loaded.attached_bsdf_id)
    out.light_positions, out.lights = _lights_of(scene)
    return out


def _object_is_textured(root):
    """Whether the object's BSDF in the XML tree takes its reflectance from a ``spectral_bitmap`` texture."""
    for el in root.iter("bsdf"):
        if el.get("id") == OBJECT_ID:
            return any(t.get("type") == "spectral_bitmap" for t in el.iter("texture"))
    return False


def has_uv(loaded):
    """Whether the object shape has UV coordinates: Mitsuba's analytic shapes (sphere, rectangle, cylinder, disk)
    always do; a mesh only when its file holds per-vertex texture coordinates."""
    import mitsuba as mi

    shape = loaded.object_shape
    return not (isinstance(shape, mi.Mesh) and not shape.has_vertex_texcoords())


def require_uv(loaded):
    """Raise a one-line :class:`InputError` when the object has no UV coordinates (a reflectance texture, SPEC §7,
    lives in the object's UV space)."""
    if not has_uv(loaded):
        raise InputError(f"{loaded.path}: the object's mesh has no UV coordinates (texture coordinates), which a "
                         "reflectance texture needs; export the mesh with UVs")


def load_xml(xml, directory):
    """Load a Mitsuba XML string with relative file paths (meshes, textures) resolved against ``directory``.

    Parameters
    ----------
    xml : str
        A complete ``<scene>`` document.
    directory : str or Path
        The folder relative paths in ``xml`` refer to (the scene file's folder).

    Returns
    -------
    mitsuba.Scene
    """
    import mitsuba as mi

    resolver = mi.file_resolver()
    resolver.prepend(str(directory))
    try:
        return mi.load_string(xml)
    finally:
        try:
            resolver.remove(str(directory))
        except Exception:  # noqa: BLE001
            pass


def reload_with_params(loaded, params, *, differentiable=False, max_depth=None, light_positions=None):
    """The scene of ``loaded`` (same view, film and ``$defaults`` as it was loaded with) with ``params`` on the
    object and their illuminant on every point emitter, as a new :class:`LoadedScene`.

    Parameters
    ----------
    loaded : LoadedScene
    params : ModelParams
    differentiable : bool
        Replace a ``path`` integrator by ``prb`` (same settings), which Dr.Jit can differentiate.
    max_depth : int, optional
        Set the integrator's ``max_depth`` to this (2: direct light only, see
        :func:`reflectfit.forward.render.render_indirect`).
    light_positions : array of shape (L, 3), optional
        Move the point and spot emitters there (:func:`set_light_positions`).
    """
    root = ET.fromstring(loaded.xml)
    put_params(root, params, lights=loaded.lights)
    if light_positions is not None:
        set_light_positions(root, light_positions, kinds=[info["kind"] for info in loaded.lights])
    if differentiable:
        for el in root:
            if el.tag == "integrator" and el.get("type") == "path":
                el.set("type", "prb")
    if max_depth is not None:
        for el in root:
            if el.tag == "integrator":
                for child in [c for c in el if c.get("name") == "max_depth"]:
                    el.remove(child)
                el.append(ET.fromstring(f'<integer name="max_depth" value="{int(max_depth)}"/>'))
    return _reloaded(loaded, ET.tostring(root, encoding="unicode"))


#: Integrators whose ``max_depth`` counts path segments from the camera (2: direct light only) and which render
#: interreflections when it is larger (or −1, unbounded).
PATH_INTEGRATORS = ("path", "prb", "volpath", "volpathmis", "prbvolpath")
#: The ``max_depth`` of a path integrator that renders direct light only (camera → object → light), what the
#: classical fits model (:func:`reflectfit.forward.render.render_indirect`, the texture refinement).
DIRECT_DEPTH = 2


def integrator_of(loaded):
    """The scene's integrator as ``{"type": str, "max_depth": int or None}`` (``max_depth`` as the scene states it;
    ``None`` when it states none), or ``None`` when the scene has no integrator element."""
    root = ET.fromstring(loaded.xml)
    for el in root:
        if el.tag != "integrator":
            continue
        depth = None
        for child in el:
            if child.get("name") == "max_depth":
                try:
                    depth = int(child.get("value"))
                except (TypeError, ValueError):
                    depth = None
        return {"type": el.get("type"), "max_depth": depth}
    return None


def interreflection_depth(loaded):
    """The ``max_depth`` of the scene's integrator when it renders interreflections (a path tracer with
    ``max_depth`` −1 or > :data:`DIRECT_DEPTH`; a path tracer that states none is unbounded), else ``None``
    (``direct`` and the like: what the classical fit models exactly)."""
    integrator = integrator_of(loaded)
    if integrator is None or integrator["type"] not in PATH_INTEGRATORS:
        return None
    depth = -1 if integrator["max_depth"] is None else integrator["max_depth"]
    return depth if depth < 0 or depth > DIRECT_DEPTH else None


def distance_to_object(loaded):
    """Distance from the first point light to the nearest point of the object's bounding sphere (scene units;
    1 when the scene has no point light)."""
    bbox = loaded.object_shape.bbox()
    centre = np.array(bbox.center(), dtype=float).ravel()[:3]
    radius = 0.5 * float(np.linalg.norm(np.array(bbox.extents(), dtype=float).ravel()[:3]))
    if loaded.light_positions.size == 0:
        return 1.0
    d = float(np.linalg.norm(loaded.light_positions[0] - centre))
    return max(d - radius, 1e-3 * max(d, 1.0))


def channel_order(loaded):
    """The band names in the order of the rendered tensor's channels (specfilm may reorder them)."""
    if loaded._band_order is None:
        film = loaded.scene.sensors()[0].film()
        try:
            bitmap = film.bitmap()
        except RuntimeError:      # no storage before the first render: allocate it (a render re-prepares)
            film.prepare([])
            bitmap = film.bitmap()
        loaded._band_order = list(bitmap.struct_().dtype().names)
    return loaded._band_order


def to_band_array(loaded, image):
    """Reorder a rendered specfilm tensor (H, W, K) into the camera's band order, as numpy."""
    order = channel_order(loaded)
    arr = np.array(image)
    idx = [order.index(b) for b in loaded.camera.band_names]
    return arr[..., idx]


def object_initial_guess(loaded):
    """(γ, n) initial guesses from the scene file's object BSDF (n a number; spectra → their mean)."""
    import mitsuba as mi

    from ..plugins.torrance_sparrow_bsdf import traverse_keys

    p = mi.traverse(loaded.object_bsdf)
    keys = traverse_keys(p)
    gamma = float(np.array(p[keys["gamma"]]).ravel()[0]) if "gamma" in keys else 0.1
    n = float(np.mean(np.array(p[keys["n"]]).ravel())) if "n" in keys else 1.5
    return gamma, n

def emitter_intensity(loaded):
    """Radiant intensity I(λ) on :data:`GRID_NM` of the scene file's first light with a position, evaluated by
    the emitter itself (any Mitsuba spectrum type: uniform, tabulated, blackbody, …), as a :class:`Spectrum`.

    ``sample_direction`` from a point at distance d returns I(λ)/d² for the wavelengths of the interaction: for a
    point light from any direction, for a spot along its axis, for a small area lamp (radiance × projected area)
    from far away along its normal (flat lamps) or from any direction (a sphere).
    """
    import drjit as dr
    import mitsuba as mi

    
    for em, info, pos in zip(light_emitters(loaded.scene), loaded.lights, loaded.light_positions):
        direction, distance = np.array([0.0, 0.0, 1.0]), 1.0
        if info["kind"] == "spot":
            direction = np.array(mi.traverse(em)["to_world"].matrix, float).reshape(4, 4)[:3, 2]
        elif info["kind"] == "area":
            distance = 100.0 * max(info["radius"], 1e-6)
            if info["shape"] == "flat":
                direction = np.array(mi.traverse(em.get_shape())["to_world"].matrix, float).reshape(4, 4)[:3, 2]
        direction = direction / max(float(np.linalg.norm(direction)), 1e-30)
        n = GRID_NM.size
        it = dr.zeros(mi.Interaction3f, n)
        it.p = mi.Point3f(*[float(c) for c in pos + distance * direction])
        wl = GRID_NM.astype(np.float32)
        it.wavelengths = type(it.wavelengths)(*[mi.Float(wl)] * len(it.wavelengths))
        ds, weight = em.sample_direction(it, mi.Point2f(0.5, 0.5))
        values = np.broadcast_to(np.array(weight[0], float).ravel(), (n,)) * np.square(
            np.broadcast_to(np.array(ds.dist, float).ravel(), (n,)))
        if np.all(np.isfinite(values)) and np.any(values > 0):
            return Spectrum(GRID_NM, np.maximum(values, 0.0), name=f"scene file's {info['kind']}-light intensity")
    return Spectrum(GRID_NM, np.ones(GRID_NM.size), name="unit intensity (no usable light spectrum)")

def reference_luminance(loaded):
    """CIE luminance ∫E ȳ dλ of the first point emitter's intensity as written in the scene file."""
    return luminance(emitter_intensity(loaded))

def scene_illuminant(loaded):
    """The first point emitter's intensity in the scene file (assumed when no highlight shows the illuminant)."""
    e = emitter_intensity(loaded)
    return Spectrum(GRID_NM, e(GRID_NM), name="assumed illuminant (scene file)")
