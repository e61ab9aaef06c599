"""Textured parameters (SPEC §7) through params.json, ``simulate`` and ``render``; a mesh without UVs is refused."""

import json

import numpy as np
import pytest

from cli_helpers import REPO, assert_one_line_error, run_cli

SCENE = REPO / "scenes" / "painted_sphere.xml"


def _small_scene(tmp_path, w=48, h=36):
    text = SCENE.read_text().replace('name="width" value="256"', f'name="width" value="{w}"') \
        .replace('name="height" value="192"', f'name="height" value="{h}"')
    path = tmp_path / "painted_small.xml"
    path.write_text(text)
    return path


def _two_colour_params(directory):
    """A sphere painted red on the left half of the texture's visible u range and blue on the right half."""
    from reflectfit.params import ModelParams, write_params
    from reflectfit.spectra import GRID_NM, Spectrum
    from reflectfit.textures import TEXTURE_WAVELENGTHS_NM as WL, ReflectanceTexture

    H, W = 16, 32
    u = (np.arange(W) + 0.5) / W
    left = (u < 0.75).astype(float)
    weights = np.stack([np.broadcast_to(left, (H, W)), np.broadcast_to(1 - left, (H, W))], axis=-1)
    red = 0.05 + 0.75 / (1 + np.exp(-(WL - 600) / 15))
    blue = 0.05 + 0.6 / (1 + np.exp((WL - 480) / 20))
    tex = ReflectanceTexture.from_regions(weights, np.stack([red, blue]))
    (directory / "tex").mkdir()
    tex.write(directory / "tex" / "reflectance.exr")
    params = ModelParams(alpha=0.3, beta=2.0, gamma=0.12, n=1.5, reflectance=tex,
                         illuminant=Spectrum(GRID_NM, np.full(GRID_NM.size, 80.0)))
    write_params(directory / "params.json", params)
    return directory / "params.json", tex


def test_params_json_round_trip(tmp_path):
    """params.json holds the texture's path relative to itself and its wavelengths; reading it back gives the
    same texels (float32) and the seen map."""
    from reflectfit.params import read_params

    path, tex = _two_colour_params(tmp_path)
    obj = json.loads(path.read_text())
    assert obj["reflectance"] == {"texture": "tex/reflectance.exr", "wavelengths": list(tex.wavelengths_nm)}
    back = read_params(path)
    assert back.textured
    np.testing.assert_array_equal(back.reflectance.values, tex.values)
    np.testing.assert_array_equal(back.reflectance.seen, tex.seen)


def test_simulate_and_render_a_textured_object(tmp_path):
    """``simulate`` and ``render`` take textured params: the left of the visible sphere is red (F615/F465 band
    ratio > 2), the right blue (< 0.5); the same seed renders the same bands."""
    from reflectfit.sensors import default_camera, read_bands

    scene = _small_scene(tmp_path)
    params, _ = _two_colour_params(tmp_path)
    cap = tmp_path / "capture.exr"
    r = run_cli("simulate", scene, "--params", params, "--out", cap, "--spp", 16)
    assert r.returncode == 0, r.stderr
    cam = default_camera()
    img = read_bands(cap, cam.band_names, expected_size=(48, 36))
    red, blue = cam.band_names.index("F615"), cam.band_names.index("F465")
    left, right = img[18, 14], img[18, 34]
    assert left[red] / left[blue] > 2 and right[red] / right[blue] < 0.5, (left, right)
    out = tmp_path / "render.exr"
    r = run_cli("render", params, "--scene", scene, "--out", out, "--spp", 16)
    assert r.returncode == 0, r.stderr
    np.testing.assert_allclose(read_bands(out, cam.band_names), img, rtol=1e-6, atol=1e-7)
    r = run_cli("render", params, "--scene", scene, "--out", tmp_path / "view.png", "--spp", 4)
    assert r.returncode == 0, r.stderr


def test_mesh_without_uvs_is_one_line_error(tmp_path):
    """The vase mesh has no texture coordinates: rendering a texture on it is refused with one line."""
    params, _ = _two_colour_params(tmp_path)
    out = tmp_path / "vase.exr"
    r = run_cli("render", params, "--scene", REPO / "scenes" / "vase.xml", "--out", out, "--spp", 1)
    assert_one_line_error(r, "vase.xml", "no UV coordinates")
    assert not out.exists()


def test_missing_texture_file_is_one_line_error(tmp_path):
    params, _ = _two_colour_params(tmp_path)
    (tmp_path / "tex" / "reflectance.exr").unlink()
    r = run_cli("render", params, "--scene", _small_scene(tmp_path), "--out", tmp_path / "x.exr", "--spp", 1)
    assert_one_line_error(r, "reflectance.exr", "not found")


def test_cells_pattern_paints_four_colours_in_patches():
    """The benchmarks' "cells" pattern (painted.py): every texel one of four colours (sharp), each colour on a
    share of the surface, in patches (most texels' neighbours share their colour)."""
    from reflectfit import painted

    tex, w = painted.painted_texture("cells", ["red", "blue sky", "yellow", "neutral 5 (.70 D)"], size=(128, 64))
    assert w.shape == (64, 128, 4) and np.allclose(w.sum(-1), 1.0) and set(np.unique(w)) == {0.0, 1.0}
    k = np.argmax(w, axis=-1)
    shares = np.bincount(k.ravel(), minlength=4) / k.size
    assert shares.min() > 0.05
    assert np.mean(k[:, 1:] == k[:, :-1]) > 0.9
    with pytest.raises(ValueError, match="sharp only"):
        painted.painted_texture("cells", ["red"] * 4, size=(16, 8), softness=0.1)
