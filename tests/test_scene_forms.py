"""Any valid Mitsuba 3 scene (issue 8): the object is the shape whose BSDF has id="object" wherever that BSDF is
declared — at the top and referenced, nested in the shape, inside a ``twosided`` wrapper with the id on the
wrapper or on the inner BSDF — among other shapes, with transforms, meshes (PLY, OBJ, serialized), primitives,
several lights, a spot, ``direct`` or ``path``, any reconstruction filter.

Each form is simulated (``reflectfit.forward.simulate``, the code behind ``reflectfit simulate``) and estimated
back at 48×36 pixels (noise-free captures at 512 spp; a few refinement iterations at 4 spp so that the
refinement's parameter keys are exercised on every form). Tolerances: γ within 2 % of the truth (the classical
fit's accuracy on 48×36 noise-free captures; 1 % at 64×48, tests/test_pipeline_estimate.py) and, for the forms
that show the same object as the shipped form (the sphere with the BSDF at the top), within 1 % of that form's
estimate and the body colour α·S within 1 % RMS of it (issue 8's target).
"""

import struct
import zlib

import numpy as np
import pytest

from reflectfit.forward import load_scene, simulate
from reflectfit.forward.scene import ATTACHED_ID, INNER_ID
from reflectfit.pipeline.estimate import estimate
from reflectfit.sensors import default_camera
from reflectfit.spectra import GRID_NM

from test_pipeline_estimate import truth_params

pytestmark = pytest.mark.slow

VIS = (GRID_NM >= 400) & (GRID_NM <= 700)
TS = ('<bsdf type="torrance_sparrow"{id}><float name="alpha" value="0.3"/><float name="beta" value="0.5"/>'
      '<float name="gamma" value="0.15"/><float name="n" value="1.5"/></bsdf>')

FORMS = {
    # form: (top-level XML, the shape's BSDF XML)
    "ref": (TS.format(id=' id="object"'), '<ref id="object"/>'),
    "nested": ("", TS.format(id=' id="object"')),
    "twosided_outer": ("", '<bsdf type="twosided" id="object">' + TS.format(id="") + "</bsdf>"),
    "twosided_inner": ("", '<bsdf type="twosided">' + TS.format(id=' id="object"') + "</bsdf>"),
    "twosided_top": ('<bsdf type="twosided" id="object">' + TS.format(id="") + "</bsdf>", '<ref id="object"/>'),
}

SPHERE = '<shape type="sphere"{sid}><float name="radius" value="1"/>{bsdf}</shape>'
LIGHT = '<emitter type="point"><point name="position" x="{}" y="{}" z="{}"/><spectrum name="intensity" value="100"/></emitter>'
BACKDROP = ('<shape type="rectangle"><transform name="to_world"><scale value="4"/><translate z="-2"/></transform>'
            '<bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf></shape>')
# a "table edge" in front of the lower part of the sphere: it hides object pixels and shadows nothing lit
TABLE = ('<shape type="cube"><transform name="to_world"><scale x="2" y="0.3" z="0.3"/><translate y="-1.0" z="1.6"/>'
         '</transform><bsdf type="diffuse"><rgb name="reflectance" value="0.3"/></bsdf></shape>')


def scene_xml(shapes, *, top="", lights=((3, 2.5, 5),), integrator='<integrator type="direct"/>', rfilter="box",
              width=48, height=36, extra_lights=""):
    lights_xml = "".join(LIGHT.format(*p) for p in lights) + extra_lights
    return (f'<scene version="3.0.0">{integrator}'
            '<sensor type="perspective"><float name="fov" value="28"/><string name="fov_axis" value="x"/>'
            '<transform name="to_world"><lookat origin="0, 0, 6" target="0, 0, 0" up="0, 1, 0"/></transform>'
            f'<film type="hdrfilm"><integer name="width" value="{width}"/><integer name="height" value="{height}"/>'
            f'<rfilter type="{rfilter}"/></film></sensor>{top}{shapes}{lights_xml}</scene>')


def _sphere_mesh(subdivisions=4):
    """An icosphere of radius 1: vertices (V, 3) with their normals, faces (F, 3)."""
    t = (1 + 5 ** 0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
         (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6),
         (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10),
         (8, 6, 7), (9, 8, 1)]
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    for _ in range(subdivisions):
        cache, faces = {}, []

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            faces += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        f = faces
    return np.array(verts), np.array(f, np.uint32)


def _write_ply(path, verts, faces):
    import mitsuba as mi

    mesh = mi.Mesh("sphere", len(verts), len(faces), has_vertex_normals=True)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(verts.astype(np.float32).ravel())
    params["vertex_normals"] = mi.Float(verts.astype(np.float32).ravel())
    params["faces"] = mi.UInt32(faces.ravel())
    params.update()
    mesh.write_ply(str(path))


def _write_obj(path, verts, faces):
    lines = [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in verts]
    lines += [f"vn {x:.7f} {y:.7f} {z:.7f}" for x, y, z in verts]
    lines += [f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {c + 1}//{c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


def _write_serialized(path, verts, faces):
    """Mitsuba's ``serialized`` format (one mesh, version 4: positions and normals in single precision)."""
    has_normals = 0x0001
    body = struct.pack("<I", has_normals) + b"sphere\0" + struct.pack("<QQ", len(verts), len(faces))
    body += verts.astype("<f4").tobytes() + verts.astype("<f4").tobytes() + faces.astype("<u4").tobytes()
    path.write_bytes(struct.pack("<HH", 0x041C, 4) + zlib.compress(body) + struct.pack("<QI", 0, 1))


@pytest.fixture(scope="module")
def camera():
    return default_camera()


@pytest.fixture(scope="module")
def truth():
    return truth_params()


def _roundtrip(tmp_path, camera, truth, xml, name):
    path = tmp_path / f"{name}.xml"
    path.write_text(xml)
    image, loaded, _ = simulate(str(path), camera, truth, spp=512, seed=3)
    result = estimate([image], [str(path)], camera, refine_iterations=4, refine_spp=4, progress=False)
    return result


def _body(params):
    return params.alpha * params.reflectance(GRID_NM)[VIS]


@pytest.fixture(scope="module")
def reference(tmp_path_factory, camera, truth):
    top, bsdf = FORMS["ref"]
    return _roundtrip(tmp_path_factory.mktemp("ref"), camera, truth, scene_xml(SPHERE.format(sid="", bsdf=bsdf),
                                                                              top=top), "ref")


def _check(result, truth, reference=None):
    assert abs(result.params.gamma / truth.gamma - 1) < 0.02, result.params.gamma
    if reference is not None:
        assert abs(result.params.gamma / reference.params.gamma - 1) < 0.01
        b, r = _body(result.params), _body(reference.params)
        assert np.sqrt(np.mean((b - r) ** 2)) / np.sqrt(np.mean(r ** 2)) < 0.01


@pytest.mark.parametrize("form", ["nested", "twosided_outer", "twosided_inner", "twosided_top"])
@pytest.mark.parametrize("shape_id", ["", ' id="ball"'])
def test_bsdf_declared_anywhere(tmp_path, camera, truth, reference, form, shape_id):
    top, bsdf = FORMS[form]
    result = _roundtrip(tmp_path, camera, truth, scene_xml(SPHERE.format(sid=shape_id, bsdf=bsdf), top=top), form)
    _check(result, truth, reference)
    assert result.refinement.iterations == 4            # the refinement ran on the nested keys


def test_object_ids_are_found(tmp_path, camera):
    top, bsdf = FORMS["twosided_inner"]
    path = tmp_path / "s.xml"
    path.write_text(scene_xml(SPHERE.format(sid="", bsdf=bsdf), top=top))
    loaded = load_scene(path, camera)
    assert loaded.object_bsdf_id == "object" and loaded.attached_bsdf_id == ATTACHED_ID
    keys = loaded.object_keys()
    assert keys["alpha"].endswith(".bsdf.brdf_0.alpha") and keys["n"].endswith("brdf_0.n.value")
    top, bsdf = FORMS["twosided_outer"]
    path.write_text(scene_xml(SPHERE.format(sid=' id="ball"', bsdf=bsdf), top=top))
    loaded = load_scene(path, camera)
    assert loaded.object_bsdf_id == INNER_ID and loaded.attached_bsdf_id == "object"
    assert loaded.object_keys()["gamma"] == "ball.bsdf.brdf_0.gamma"
    assert "TorranceSparrow" in type(loaded.object_bsdf).__name__


def test_backdrop_and_table(tmp_path, camera, truth, reference):
    """A grey backdrop (the object's shadow falls on it) and a box in front hiding the sphere's lower part: their
    pixels and the hidden object pixels are never fitted; γ and the colour as without them."""
    top, bsdf = FORMS["nested"]
    result = _roundtrip(tmp_path, camera, truth,
                        scene_xml(SPHERE.format(sid="", bsdf=bsdf) + BACKDROP + TABLE, top=top), "backdrop")
    _check(result, truth, reference)
    r = result.regions[0]
    assert r.fitted.sum() < reference.regions[0].fitted.sum()            # the table hides some of the sphere
    assert not np.any(r.fitted & ~result.geometry[0].object_mask)


def test_path_integrator_with_backdrop(tmp_path, camera, truth):
    """Under ``path`` the backdrop lights the object (interreflection): the indirect-light correction handles
    it."""
    top, bsdf = FORMS["twosided_outer"]
    xml = scene_xml(SPHERE.format(sid="", bsdf=bsdf) + BACKDROP, top=top,
                    integrator='<integrator type="path"><integer name="max_depth" value="3"/></integrator>')
    result = _roundtrip(tmp_path, camera, truth, xml, "path")
    _check(result, truth)


@pytest.mark.parametrize("kind", ["transform", "ply", "obj", "serialized"])
def test_transforms_and_meshes(tmp_path, camera, truth, reference, kind):
    top, bsdf = FORMS["nested"]
    if kind == "transform":
        # a sphere of radius 0.5 at (1, 0, 0) scaled ×2 and moved back to the origin
        shape = ('<shape type="sphere"><float name="radius" value="0.5"/><point name="center" x="1" y="0" z="0"/>'
                 '<transform name="to_world"><translate x="-1"/><scale value="2"/></transform>' + bsdf + "</shape>")
        result = _roundtrip(tmp_path, camera, truth, scene_xml(shape, top=top), kind)
        _check(result, truth, reference)
        return
    verts, faces = _sphere_mesh(5)
    name = {"ply": "ball.ply", "obj": "ball.obj", "serialized": "ball.serialized"}[kind]
    {"ply": _write_ply, "obj": _write_obj, "serialized": _write_serialized}[kind](tmp_path / name, verts, faces)
    # relative file name: resolved against the scene file's folder; a 90° turn about y and a translation
    shape = (f'<shape type="{kind}"><string name="filename" value="{name}"/>'
             '<transform name="to_world"><rotate y="1" angle="90"/><translate x="0.1"/></transform>'
             + bsdf + "</shape>")
    result = _roundtrip(tmp_path, camera, truth, scene_xml(shape, top=top), kind)
    _check(result, truth)


PRIMITIVES = {
    "cylinder": ('<shape type="cylinder"><point name="p0" x="0" y="-0.9" z="0"/><point name="p1" x="0" y="0.9" '
                 'z="0"/><float name="radius" value="0.8"/>{bsdf}</shape>', ((-3, 1.5, 5),)),
    # flat shapes facing the camera, tilted a little; the light near the camera puts the highlight on them
    "rectangle": ('<shape type="rectangle"><transform name="to_world"><rotate x="1" angle="-20"/></transform>'
                  '{bsdf}</shape>', ((0.8, 1.2, 5),)),
    "disk": ('<shape type="disk"><transform name="to_world"><rotate y="1" angle="15"/></transform>{bsdf}</shape>',
             ((1.0, 0.5, 5),)),
    "cube": ('<shape type="cube"><transform name="to_world"><scale value="0.8"/><rotate y="1" angle="20"/>'
             '</transform>{bsdf}</shape>', ((3.0, 1.0, 4.4),)),   # the highlight on the front face
}


@pytest.mark.parametrize("primitive", list(PRIMITIVES))
def test_primitives(tmp_path, camera, truth, primitive):
    top, bsdf = FORMS["twosided_inner"]
    shape, lights = PRIMITIVES[primitive]
    result = _roundtrip(tmp_path, camera, truth, scene_xml(shape.format(bsdf=bsdf), top=top, lights=lights),
                        primitive)
    assert result.params.determined["gamma"]
    _check(result, truth)


def test_two_point_lights_and_a_gaussian_filter(tmp_path, camera, truth):
    """Two highlights, and a reconstruction filter wider than the pixel (the geometry's sub-samples follow it).
    (A second light at (−4, 1, 4), whose highlight lies near the limb where 48×36 pixels resolve it poorly, gives
    γ +1.8 % even alone: a resolution limit, not one of the form.)"""
    top, bsdf = FORMS["nested"]
    result = _roundtrip(tmp_path, camera, truth,
                        scene_xml(SPHERE.format(sid="", bsdf=bsdf), top=top, lights=((3, 2.5, 5), (-3, -1, 5)),
                                  rfilter="gaussian"), "two")
    assert result.geometry[0].num_lights == 2
    _check(result, truth)


def test_spot_light(tmp_path, camera, truth):
    """A ``spot`` whose cone covers the object: the classical fit treats it as a point at its origin (its falloff
    is flat inside beam_width)."""
    top, bsdf = FORMS["nested"]
    spot = ('<emitter type="spot"><transform name="to_world"><lookat origin="3, 2.5, 5" target="0, 0, 0"/>'
            '</transform><float name="cutoff_angle" value="30"/><float name="beam_width" value="25"/>'
            '<spectrum name="intensity" value="100"/></emitter>')
    result = _roundtrip(tmp_path, camera, truth,
                        scene_xml(SPHERE.format(sid="", bsdf=bsdf), top=top, lights=(), extra_lights=spot), "spot")
    np.testing.assert_allclose(result.scenes[0].light_positions[0], (3, 2.5, 5), atol=1e-5)
    _check(result, truth)


def test_simulate_accepts_what_estimate_refuses_only_for_good_reasons(tmp_path, camera, truth):
    """``simulate``/``render`` replace any object BSDF (so a diffuse one inside twosided is fine there), while
    ``estimate`` needs a torrance_sparrow (its parameters are the initial guesses) and a light with a position;
    both say so in one line."""
    from reflectfit.errors import InputError

    diffuse = '<bsdf type="twosided" id="object"><bsdf type="diffuse"/></bsdf>'
    path = tmp_path / "diffuse.xml"
    path.write_text(scene_xml(SPHERE.format(sid="", bsdf=diffuse)))
    image, loaded, _ = simulate(str(path), camera, truth, spp=16, seed=1)
    assert image.max() > 0 and loaded.object_keys()["gamma"].endswith("brdf_0.gamma")
    with pytest.raises(InputError, match="must be of type torrance_sparrow"):
        estimate([image], [str(path)], camera, progress=False)
    top, bsdf = FORMS["nested"]
    directional = ('<emitter type="directional"><vector name="direction" x="-1" y="-1" z="-1"/>'
                   '<spectrum name="irradiance" value="1"/></emitter>')
    path = tmp_path / "directional.xml"
    path.write_text(scene_xml(SPHERE.format(sid="", bsdf=bsdf), top=top, lights=(), extra_lights=directional))
    image, _, _ = simulate(str(path), camera, truth, spp=16, seed=1)
    with pytest.raises(InputError, match="no light with a position"):
        estimate([image], [str(path)], camera, progress=False)
    path = tmp_path / "nolight.xml"
    path.write_text(scene_xml(SPHERE.format(sid="", bsdf=bsdf), top=top, lights=()))
    with pytest.raises(InputError, match="no emitter"):
        load_scene(path, camera)


@pytest.mark.parametrize("integrator", ['<integrator type="direct"><integer name="emitter_samples" value="4"/>'
                                        '</integrator>',
                                        '<integrator type="direct"><integer name="shading_samples" value="3"/>'
                                        '</integrator>'])
def test_direct_integrator_with_several_emitter_samples(tmp_path, camera, truth, reference, integrator):
    """A scene whose ``direct`` integrator takes several emitter samples (``emitter_samples`` or
    ``shading_samples``): Mitsuba 3 adds each sample of a point light at full weight (mitsuba3 issue #1861), so the
    scene rendered 4 or 3 times too bright and a real capture estimated with it came out wrong (a sphere: γ −38 %,
    re-render RMSE 0.31). reflectfit renders it with one emitter sample and says so in one warning; a capture made
    with the plain integrator is then estimated as with the plain scene (within :func:`_check`'s tolerances),
    and the scene renders as the plain one does (mean over the image within 2 %: 64 spp on 48×36 pixels, a Monte
    Carlo error of a few tenths of a percent; without the change the ratio is 4 or 3)."""
    from reflectfit.forward.render import render_bands

    top, bsdf = FORMS["ref"]
    plain = tmp_path / "plain.xml"
    plain.write_text(scene_xml(SPHERE.format(sid="", bsdf=bsdf), top=top))
    many = tmp_path / "many.xml"
    many.write_text(scene_xml(SPHERE.format(sid="", bsdf=bsdf), top=top, integrator=integrator))
    with pytest.warns(UserWarning, match=r"emitter samples \([34]\) set to 1.*#1861"):
        loaded = load_scene(str(many), camera, truth)
    ratio = float(np.mean(render_bands(loaded, spp=64))) / float(np.mean(render_bands(
        load_scene(str(plain), camera, truth), spp=64)))
    assert abs(ratio - 1) < 0.02, ratio
    image, _, _ = simulate(str(plain), camera, truth, spp=512, seed=3)
    result = estimate([image], [str(many)], camera, refine_iterations=4, refine_spp=4, progress=False)
    _check(result, truth, reference)
