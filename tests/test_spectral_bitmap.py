"""The ``spectral_bitmap`` texture (SPEC §7): UV convention against Mitsuba's ``bitmap``, the file round trip
(write → plugin → render equals a per-texel evaluation in numpy), derivatives, and bad files."""

import math
import time

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from reflectfit.plugins.spectral_bitmap_texture import read_reflectance_texture, write_reflectance_texture
from reflectfit.sensors import default_camera
from reflectfit.sensors.exr import write_exr

WL = np.arange(400.0, 700.0 + 1e-9, 10.0)
#: The point light's radiant intensity: a sloped spectrum on its own nodes (so a wavelength mix-up shows).
_E_NM = np.linspace(360.0, 830.0, 48)
_E_VALUES = 50.0 + 100.0 * (_E_NM - 360.0) / 470.0


def _asymmetric_grey(rng, h=5, w=7):
    """An H×W pattern with no symmetry (random levels plus a ramp), so any flip or transpose shows."""
    g = rng.uniform(0.05, 0.6, (h, w)) + 0.3 * np.linspace(0, 1, w)[None, :] * np.linspace(0, 1, h)[:, None]
    return g.astype(np.float32)


def _grey_pair(tmp_path, grey):
    """The same grey pattern as a one-channel EXR for ``bitmap`` and as a flat-spectrum reflectance texture."""
    write_exr(tmp_path / "grey.exr", grey, ["Y"])
    write_reflectance_texture(tmp_path / "refl.exr", WL, np.repeat(grey[..., None], WL.size, axis=-1))
    return str(tmp_path / "grey.exr"), str(tmp_path / "refl.exr")


def _interactions(uv, wavelengths):
    n = uv.shape[0]
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.uv = mi.Point2f(mi.Float(uv[:, 0]), mi.Float(uv[:, 1]))
    si.wavelengths = type(si.wavelengths)(*[mi.Float(wavelengths[:, k]) for k in range(wavelengths.shape[1])])
    return si


@pytest.mark.parametrize("filter_type", ["bilinear", "nearest"])
@pytest.mark.parametrize("wrap_mode", ["repeat", "mirror", "clamp"])
def test_uv_convention_matches_bitmap(tmp_path, rng, filter_type, wrap_mode):
    """At 20 000 random UVs in [−1.5, 2.5]² (every wrap case) the texture equals ``bitmap`` (raw) on the same
    asymmetric pattern, for both filters; tolerance 2e-6 = a few float32 roundings of values ≤ 1."""
    grey_file, refl_file = _grey_pair(tmp_path, _asymmetric_grey(rng))
    common = {"filter_type": filter_type, "wrap_mode": wrap_mode}
    ours = mi.load_dict({"type": "spectral_bitmap", "filename": refl_file, **common})
    ref = mi.load_dict({"type": "bitmap", "filename": grey_file, "raw": True, **common})
    uv = rng.uniform(-1.5, 2.5, (20000, 2))
    si = _interactions(uv, rng.uniform(400, 700, (20000, 4)))
    a, b = ours.eval(si), ref.eval(si)
    for k in range(4):
        np.testing.assert_allclose(np.array(a[k]), np.array(b[k]), atol=2e-6, rtol=0)
    assert ours.mean() == pytest.approx(float(np.array(ref.mean()).ravel()[0]), rel=1e-5)


def _smooth_spectra(rng, n):
    """n smooth reflectance spectra on WL (sigmoid edges at random places plus a slope), 0.05..0.95."""
    edge = rng.uniform(450, 650, n)[:, None]
    width = rng.uniform(15, 50, n)[:, None]
    lo, hi = rng.uniform(0.05, 0.4, n)[:, None], rng.uniform(0.5, 0.9, n)[:, None]
    up = rng.random(n)[:, None] < 0.5
    s = 1.0 / (1.0 + np.exp(-(WL[None, :] - edge) / width))
    s = np.where(up, s, 1.0 - s)
    return np.clip(lo + (hi - lo) * s + 0.05 * (WL[None, :] - 550) / 150, 0.02, 0.98)


def test_spectral_lookup_is_linear_in_wavelength(tmp_path, rng):
    """At texel centres (nearest filter) the texture returns the texel's spectrum interpolated linearly between
    the file's wavelengths and held constant beyond them, at every one of the ray's wavelengths (1e-6)."""
    H, W = 3, 4
    spectra = _smooth_spectra(rng, H * W).reshape(H, W, WL.size)
    write_reflectance_texture(tmp_path / "r.exr", WL, spectra, np.ones((H, W)))
    tex = mi.load_dict({"type": "spectral_bitmap", "filename": str(tmp_path / "r.exr"), "filter_type": "nearest"})
    ys, xs = np.meshgrid(np.arange(H), np.arange(W), indexing="ij")
    uv = np.stack([(xs.ravel() + 0.5) / W, (ys.ravel() + 0.5) / H], axis=1)
    lam = rng.uniform(360, 830, (uv.shape[0], 4))
    out = tex.eval(_interactions(uv, lam))
    for k in range(4):
        expected = [np.interp(lam[i, k], WL, spectra[ys.ravel()[i], xs.ravel()[i]]) for i in range(uv.shape[0])]
        np.testing.assert_allclose(np.array(out[k]), expected, atol=1e-6)


def test_derivative_is_the_filter_weight(tmp_path):
    """d eval / d data at one UV and wavelength: the bilinear weights times the wavelength weights, exactly."""
    H, W = 4, 5
    write_reflectance_texture(tmp_path / "r.exr", WL, np.full((H, W, WL.size), 0.5, np.float32))
    tex = mi.load_dict({"type": "spectral_bitmap", "filename": str(tmp_path / "r.exr")})
    params = mi.traverse(tex)
    data = params["data"]
    dr.enable_grad(data)
    params.update()
    u, v, lam = 0.33, 0.61, 523.0
    si = _interactions(np.array([[u, v]]), np.full((1, 4), lam))
    dr.backward(tex.eval(si)[0])
    grad = np.array(dr.grad(data)).reshape(H, W, WL.size)
    px, py = u * W - 0.5, v * H - 0.5
    x0, y0 = int(math.floor(px)), int(math.floor(py))
    tx, ty = px - x0, py - y0
    c0 = int((lam - 400) // 10)
    tl = (lam - WL[c0]) / 10.0
    expected = np.zeros_like(grad)
    for dy, wy in ((0, 1 - ty), (1, ty)):
        for dx, wx in ((0, 1 - tx), (1, tx)):
            expected[(y0 + dy) % H, (x0 + dx) % W, c0] += wx * wy * (1 - tl)
            expected[(y0 + dy) % H, (x0 + dx) % W, c0 + 1] += wx * wy * tl
    np.testing.assert_allclose(grad, expected, atol=1e-6)


def _rectangle_scene(camera, reflectance, *, size, spp, orthographic=False, beta=0.0, light_z=40.0):
    """A torrance_sparrow rectangle (x ∈ [−1, 1], y ∈ [−h/w, h/w], z = 0, facing +z: exactly the view of the
    orthographic camera for a w×h film) with ``reflectance``; a point light on the axis at ``light_z``; the
    direct integrator (deterministic point-light sampling)."""
    w, h = size
    if orthographic:
        sensor = {"type": "orthographic",
                  "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 5], target=[0, 0, 0], up=[0, 1, 0])}
    else:
        sensor = {"type": "perspective", "fov": 50.0,
                  "to_world": mi.ScalarTransform4f().look_at(origin=[1.2, -0.8, 3.0], target=[0, 0, 0],
                                                             up=[0, 1, 0])}
    sensor.update({"sampler": {"type": "independent", "sample_count": spp}, "film": camera.film_dict(w, h)})
    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
        "sensor": sensor,
        "plane": {"type": "rectangle", "to_world": mi.ScalarTransform4f().scale([1.0, h / w, 1.0]),
                  "bsdf": {"type": "torrance_sparrow", "alpha": 0.4, "beta": beta, "gamma": 0.2, "n": 1.5,
                           "reflectance": reflectance}},
        "light": {"type": "point", "position": [0.0, 0.0, light_z], "intensity": {"type": "spectrum", "value": [(float(w), float(e)) for w, e in zip(_E_NM, _E_VALUES)]}},
    })


def _render(scene, seed):
    return np.array(mi.render(scene, seed=seed), dtype=np.float64)


def test_render_matches_bitmap(tmp_path, rng):
    """A slanted rectangle under a point light with a highlight, rendered through ``torrance_sparrow`` with the
    grey pattern as ``bitmap`` and as ``spectral_bitmap``: same seed, same samples, so the images agree to float
    rounding (relative 1e-4 of the image's maximum); a transposed or flipped texture would differ by ~30 %."""
    camera = default_camera()
    grey_file, refl_file = _grey_pair(tmp_path, _asymmetric_grey(rng, 6, 9))
    a = _render(_rectangle_scene(camera, {"type": "spectral_bitmap", "filename": refl_file}, size=(48, 36),
                                 spp=16, beta=0.3, light_z=3.0), seed=3)
    b = _render(_rectangle_scene(camera, {"type": "bitmap", "filename": grey_file, "raw": True}, size=(48, 36),
                                 spp=16, beta=0.3, light_z=3.0), seed=3)
    assert np.max(b) > 0
    np.testing.assert_allclose(a, b, atol=1e-4 * float(np.max(b)), rtol=0)


def test_round_trip_render_equals_per_texel_evaluation(tmp_path, rng):
    """Write a 8×6 texture of distinct spectra → render it on a rectangle seen by an orthographic camera whose
    pixels are the texels (nearest filter) → every pixel equals α (h/d³) ∫E S_texel c_k dλ computed in numpy.

    Image row j shows texel row H−1−j (the rectangle's v grows with world y, image rows grow downwards).
    Tolerance: the Monte Carlo noise is only that of the sampled wavelengths and pixel positions; its relative
    standard error is measured from 8 seeds at 512 spp (pooled over pixels, per band) and each pixel must lie
    within 5 standard errors of the expectation (plus 0.2 % for the pixel-average of h/d³, computed on a 16×16
    midpoint grid), and the mean over pixels of each band within 0.5 %."""
    camera = default_camera()
    W, H = 8, 6
    spectra = _smooth_spectra(rng, H * W).reshape(H, W, WL.size)
    seen = rng.random((H, W)).astype(np.float32)
    path = tmp_path / "reflectance.exr"
    write_reflectance_texture(path, WL, spectra, seen)
    wl_back, values_back, seen_back = read_reflectance_texture(path)
    np.testing.assert_array_equal(wl_back, WL)
    np.testing.assert_allclose(values_back, spectra, atol=1e-7)
    np.testing.assert_allclose(seen_back, seen, atol=1e-7)

    scene = _rectangle_scene(camera, {"type": "spectral_bitmap", "filename": str(path), "filter_type": "nearest"},
                             size=(W, H), spp=512, orthographic=True)
    renders = np.stack([_render(scene, seed) for seed in range(8)])
    img = renders.mean(axis=0)
    # relative standard error of the 8-seed mean, pooled over the pixels per band (the noise is that of the
    # sampled wavelengths, about the same relative size at every pixel)
    rel_var = renders.var(axis=0, ddof=1) / renders.shape[0] / np.maximum(img, 1e-30) ** 2
    rel_se = np.sqrt(rel_var.mean(axis=(0, 1)))[None, None, :]

    h_light, m = 40.0, 16
    lam = np.arange(360.0, 830.0 + 1e-9, 0.5)
    E = np.interp(lam, _E_NM, _E_VALUES)
    c = np.stack([np.interp(lam, camera.wavelengths_nm, s, left=0, right=0) for s in camera.sensitivities])
    expected = np.empty((H, W, camera.num_bands))
    for j in range(H):
        for i in range(W):
            sx = -1 + 2 * (i + (np.arange(m) + 0.5) / m) / W
            sy = (1 - 2 * (j + (np.arange(m) + 0.5) / m) / H) * H / W
            X, Y = np.meshgrid(sx, sy)
            geom = np.mean(h_light / (X ** 2 + Y ** 2 + h_light ** 2) ** 1.5)
            S = np.interp(lam, WL, spectra[H - 1 - j, i])
            expected[j, i] = 0.4 * geom * np.trapezoid(E * S * c, lam, axis=1)
    rel = img / expected - 1.0
    assert np.all(np.abs(rel) <= 5 * rel_se + 2e-3), np.max(np.abs(rel))
    np.testing.assert_allclose(img.mean(axis=(0, 1)) / expected.mean(axis=(0, 1)), 1.0, atol=5e-3)


def test_bad_texture_file_is_one_line(tmp_path):
    """A file without S<nm> channels, or a missing file, is refused with one line naming the file."""
    write_exr(tmp_path / "rgb.exr", np.zeros((2, 2, 3), np.float32), ["R", "G", "B"])
    with pytest.raises(Exception) as info:
        mi.load_dict({"type": "spectral_bitmap", "filename": str(tmp_path / "rgb.exr")})
    assert "no reflectance channels" in str(info.value)
    with pytest.raises(Exception) as info:
        mi.load_dict({"type": "spectral_bitmap", "filename": str(tmp_path / "missing.exr")})
    assert "missing.exr" in str(info.value)


def test_object_keys_find_the_texture_tensor(tmp_path):
    """``LoadedScene.object_keys`` gives a textured reflectance's ``….reflectance.data`` tensor (the parameter an
    optimisation in texture space writes), a uniform one's spectrum values otherwise — the same lookup as α's."""
    from reflectfit import painted
    from reflectfit.forward import load_scene
    from reflectfit.sensors import default_camera

    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    scene = repo / "scenes" / "painted_sphere.xml"
    tex, _ = painted.painted_texture("two", ["dark skin", "foliage"], size=(16, 8))
    params = painted.textured_params(tmp_path / "tex.exr", tex)
    keys = load_scene(scene, default_camera(), params).object_keys()
    assert keys["reflectance"].endswith("reflectance.data"), keys
    assert keys["alpha"][: -len("alpha")] == keys["reflectance"][: -len("reflectance.data")]
    uniform = load_scene(repo / "scenes" / "sphere.xml", default_camera()).object_keys()
    assert not uniform["reflectance"].endswith(".data"), uniform


def test_new_texture_values_reuse_the_render_kernel(tmp_path, rng):
    """Changing the texture's values (its mean too) through ``mi.traverse``, as the texture refinement does at
    every step, reuses the compiled render kernel: the BSDF's lobe-sampling mean and α, β, γ are opaque, not
    constants compiled into the kernel. Before they were, each new mean compiled a new kernel (1–2 per step of a
    refinement; benchmarks/RESULTS_textures.md, "The painted vase's command in 60 s"), so the second render here
    would have had no cache hit."""
    camera = default_camera()
    _, refl_file = _grey_pair(tmp_path, _asymmetric_grey(rng, 6, 9))
    scene = _rectangle_scene(camera, {"type": "spectral_bitmap", "filename": refl_file}, size=(24, 18), spp=4,
                             beta=0.3, light_z=3.0)
    params = mi.traverse(scene)
    key = next(k for k in params.keys() if k.endswith("reflectance.data"))
    path = mi.load_dict({"type": "path", "max_depth": 2})           # samples the BSDF (the lobe choice)
    mi.render(scene, integrator=path, seed=1)
    values = np.array(params[key], dtype=np.float32)
    with dr.scoped_set_flag(dr.JitFlag.KernelHistory, True):
        # scales never used before (a kernel of an earlier run's mean would be found in the disk cache)
        seed = time.time_ns() % 2 ** 32                                  # printed on failure, to reproduce it
        for scale in np.random.default_rng(seed).uniform(0.3, 0.9, 2):
            dr.kernel_history_clear()
            params[key] = mi.TensorXf(values * scale)
            params.update()
            dr.eval(mi.render(scene, integrator=path, seed=1))
            renders = [k for k in dr.kernel_history() if k.get("type") == dr.KernelType.JIT
                       and k.get("operation_count", 0) > 200]           # the render, not small update kernels
            assert renders, f"no render kernel launched (seed {seed})"
            assert all(k["cache_hit"] for k in renders), (seed, [k["operation_count"] for k in renders])


def test_texture_file_reused_while_unchanged_and_mean_on_the_device(tmp_path, rng):
    """The plugin keeps the last texture file it read or that was written (one entry): a second scene of the same
    unchanged file reuses its values (``estimate``'s output renders load the fitted texture four times), and the
    values kept at writing are exactly what decoding the file gives (float32, lossless); a file changed on disk by
    anything else is read again. The texture's mean, used by the BSDF's lobe choice, is a one-value Dr.Jit array
    equal to the values' mean (float32 rounding), and after an update through ``mi.traverse`` it is the new values'
    mean without a read-back."""
    import os

    from reflectfit.plugins import spectral_bitmap_texture as SB

    grey = _asymmetric_grey(rng, 6, 9)
    _, refl_file = _grey_pair(tmp_path, grey)
    first = SB._LAST_READ[0]
    assert first is not None and first[0][0] == os.path.realpath(refl_file)
    wl, values, _ = read_reflectance_texture(refl_file)
    assert np.array_equal(first[1], wl) and np.array_equal(first[2], values)          # what a read gives
    tex = mi.load_dict({"type": "spectral_bitmap", "filename": refl_file})
    tex2 = mi.load_dict({"type": "spectral_bitmap", "filename": refl_file})
    assert SB._LAST_READ[0] is first                                                   # not decoded again
    assert tex.mean() == pytest.approx(float(np.mean(grey)), rel=1e-5)
    assert tex2.mean() == tex.mean()
    # changed on disk by another writer (not through write_reflectance_texture): read again
    image = np.concatenate([np.repeat(0.5 * grey[..., None], WL.size, axis=-1), np.zeros_like(grey)[..., None]], -1)
    write_exr(refl_file, image, [SB.channel_name(w) for w in WL] + [SB.SEEN_CHANNEL])
    tex3 = mi.load_dict({"type": "spectral_bitmap", "filename": refl_file})
    assert SB._LAST_READ[0] is not first
    assert tex3.mean() == pytest.approx(0.5 * float(np.mean(grey)), rel=1e-5)
    assert isinstance(tex.mean_array(), mi.Float) and dr.width(tex.mean_array()) == 1
    params = mi.traverse(tex)
    params["data"] = mi.TensorXf(np.repeat(0.25 * grey[..., None], WL.size, axis=-1))
    params.update()
    assert float(tex.mean_array()[0]) == pytest.approx(0.25 * float(np.mean(grey)), rel=1e-5)
    assert tex.max() == pytest.approx(0.25 * float(np.max(grey)), rel=1e-6)
