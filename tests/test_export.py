"""``reflectfit export PARAMS.json``: the printed ``<bsdf>`` element loads in a scene and carries the parameters."""

import numpy as np
import pytest

import mitsuba as mi

from cli_helpers import assert_one_line_error, run_cli
from reflectfit.params import ModelParams, write_params
from reflectfit.spectra import GRID_NM, Spectrum

WL = np.linspace(380.0, 780.0, 9)
S = Spectrum(WL, 0.1 + 0.8 * (WL - 380.0) / 400.0, name="S")
N_SPECTRAL = Spectrum(WL, 1.45 + 6000.0 / WL ** 2, name="n")


def _params(n):
    return ModelParams(alpha=0.25, beta=2.5, gamma=0.12, n=n, reflectance=S,
                       illuminant=Spectrum(WL, np.full(WL.size, 100.0), name="E"))


def _scene_with(bsdf_text):
    return mi.load_string(f"""<scene version="3.0.0">
    {bsdf_text}
    <shape type="sphere"><ref id="object"/></shape>
    <emitter type="point"><point name="position" x="0" y="0" z="5"/></emitter>
</scene>""")


@pytest.mark.parametrize("n", [1.6, N_SPECTRAL], ids=["n_scalar", "n_spectrum"])
def test_exported_xml_loads_and_matches(tmp_path, n):
    path = tmp_path / "params.json"
    write_params(path, _params(n))
    result = run_cli("export", path)
    assert result.returncode == 0, result.stderr
    xml = result.stdout.strip()
    assert xml.startswith('<bsdf type="torrance_sparrow" id="object">') and xml.endswith("</bsdf>")
    assert "\n    <float" in xml  # indented for pasting
    assert '<float name="gamma" value="0.12"/>' in xml  # radians, as in the parameters file
    scene = _scene_with(xml)
    bsdf = scene.shapes()[0].bsdf()
    assert bsdf.id() == "object"
    p = mi.traverse(bsdf)
    for key, want in (("alpha", 0.25), ("beta", 2.5), ("gamma", 0.12)):
        assert p[key][0] == pytest.approx(want, rel=1e-6)
    # the reflectance is a regular spectrum on the 5 nm grid (float32 values)
    np.testing.assert_allclose(np.array(p["reflectance.values"]), S(GRID_NM), rtol=1e-6)
    if isinstance(n, Spectrum):
        np.testing.assert_allclose(np.array(p["n.values"]), n(GRID_NM), rtol=1e-6)
    else:
        assert p["n.value"][0] == pytest.approx(1.6, rel=1e-6)
    # and it evaluates: a white-ish body at normal incidence and view, f·cosθ = α S + β D G F (D = G = 1)
    si = mi.SurfaceInteraction3f()
    si.wi = mi.Vector3f(0, 0, 1)
    si.wavelengths = mi.Spectrum(580.0, 580.0, 580.0, 580.0)
    value = np.array(bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(0, 0, 1))).ravel()[0]
    n580 = n(580.0) if isinstance(n, Spectrum) else n
    fresnel = ((n580 - 1) / (n580 + 1)) ** 2
    assert value == pytest.approx(0.25 * S(580.0) + 2.5 * fresnel, rel=1e-4)


def test_export_id_option(tmp_path):
    path = tmp_path / "params.json"
    write_params(path, _params(1.5))
    result = run_cli("export", path, "--id", "glaze", "--indent", "2")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith('<bsdf type="torrance_sparrow" id="glaze">\n  <float')


def test_export_bad_file_is_one_line_error(tmp_path):
    path = tmp_path / "params.json"
    path.write_text('{"model": "torrance_sparrow", "alpha": 1}')
    result = run_cli("export", path)
    assert_one_line_error(result, str(path), "missing")
    assert result.stdout == ""
    assert_one_line_error(run_cli("export", tmp_path / "absent.json"), "not found")
