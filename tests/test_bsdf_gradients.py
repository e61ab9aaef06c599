"""Gradients of ``mi.render`` with respect to the ``torrance_sparrow`` parameters against central finite
differences.

Scene: the unit sphere under a point light, a 24 × 18 six-band image, ``direct`` integrator with one emitter
sample and no BSDF sample. The only randomness is the pixel position and the wavelengths, and neither depends on
the BSDF parameters, so a render with a fixed seed is a smooth deterministic function of them. Mitsuba refuses
``seed_grad == seed``; its gradient pass with ``seed_grad = s`` draws the same samples as a primal render with
``seed = s``, so the finite differences render with ``seed = SEED_GRAD`` and the MC noise cancels exactly.

Loss: L = Σ_pixels,bands w · v with fixed positive random weights w (so every pixel and band counts, without
cancellation), accumulated in float64 on the numpy side for the finite differences.

Tolerance: relative 1e-3. The central difference with step h = 1 % of the value has truncation error
≈ (FD(h) − FD(2h))/3, which the test measures, requires to be < 3e-4 relative (measured ≤ 1.1e-4, for scalar n)
and removes (Richardson extrapolation, leaving O(h⁴)); float32 rounding of the
image (≈ 6e-8 relative per pixel) contributes ≈ 6e-8·L/(2h·dL/dθ) ≲ 1e-5. Measured agreement is 1e-4 or better
(the n entries) and a few 1e-6 for the parameters the image is linear in (α, β, S).
"""

import numpy as np
import pytest

import drjit as dr
import mitsuba as mi

from reflectfit.sensors import default_camera

WIDTH, HEIGHT, SPP = 24, 18, 16
SEED, SEED_GRAD = 1001, 3
NODES_NM = np.linspace(360.0, 830.0, 48)
S_NODES = 0.2 + 0.6 / (1.0 + np.exp(-(NODES_NM - 560.0) / 30.0))
N_NODES = 1.45 + 6000.0 / NODES_NM ** 2
# spectrum entries tested: nodes at 460, 560 and 660 nm (inside the camera's bands)
ENTRIES = [int(np.argmin(np.abs(NODES_NM - w))) for w in (460.0, 560.0, 660.0)]


def _pairs(values):
    return [(float(w), float(v)) for w, v in zip(NODES_NM, values)]


def _scene(spectral_n):
    camera = default_camera()
    n = {"type": "spectrum", "value": _pairs(N_NODES)} if spectral_n else 1.5
    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
        "sensor": {"type": "perspective", "fov": 28.0, "fov_axis": "x",
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 6], target=[0, 0, 0], up=[0, 1, 0]),
                   "sampler": {"type": "independent", "sample_count": SPP},
                   "film": camera.film_dict(WIDTH, HEIGHT)},
        "sphere": {"type": "sphere",
                   "bsdf": {"type": "torrance_sparrow", "alpha": 0.3, "beta": 0.5, "gamma": 0.2, "n": n,
                            "reflectance": {"type": "spectrum", "value": _pairs(S_NODES)}}},
        "light": {"type": "point", "position": [3.0, 2.5, 5.0], "intensity": 100.0},
    })


def _ad_gradients(scene, params, keys, weights):
    for k in keys:
        dr.enable_grad(params[k])
    params.update()
    image = mi.render(scene, params, spp=SPP, seed=SEED, seed_grad=SEED_GRAD)
    dr.backward(dr.sum(image * mi.TensorXf(weights.astype(np.float32)), axis=None))
    grads = {k: np.array(dr.grad(params[k]), dtype=np.float64).ravel() for k in keys}
    for k in keys:
        dr.disable_grad(params[k])
    params.update()
    return grads


def _loss(scene, weights):
    return float(np.sum(np.array(mi.render(scene, spp=SPP, seed=SEED_GRAD), dtype=np.float64) * weights))


def _central_difference(scene, params, key, index, h, weights):
    base = np.array(params[key], dtype=np.float64).ravel().copy()
    out = []
    for sign in (+1.0, -1.0):
        value = base.copy()
        value[index] += sign * h
        params[key] = mi.Float(value.astype(np.float32))
        params.update()
        out.append(_loss(scene, weights))
    params[key] = mi.Float(base.astype(np.float32))
    params.update()
    return (out[0] - out[1]) / (2.0 * h)


@pytest.mark.slow
@pytest.mark.parametrize("spectral_n", [True, False], ids=["spectral-n", "scalar-n"])
def test_render_gradients_match_finite_differences(variant, spectral_n):
    scene = _scene(spectral_n)
    params = mi.traverse(scene)
    prefix = "sphere.bsdf."
    n_key = prefix + ("n.values" if spectral_n else "n.value")
    keys = [prefix + "alpha", prefix + "beta", prefix + "gamma", n_key, prefix + "reflectance.values"]
    missing = [k for k in keys if k not in params.keys()]
    assert not missing, f"parameters not exposed by traverse: {missing}"
    weights = np.random.default_rng(5).uniform(0.5, 1.5, size=(HEIGHT, WIDTH, default_camera().num_bands))
    grads = _ad_gradients(scene, params, keys, weights)

    cases = [(k, 0) for k in keys[:3]]
    cases += [(n_key, i) for i in (ENTRIES if spectral_n else [0])]
    cases += [(prefix + "reflectance.values", i) for i in ENTRIES]
    for key, index in cases:
        value = float(np.array(params[key]).ravel()[index])
        h = 0.01 * abs(value)
        fd = _central_difference(scene, params, key, index, h, weights)
        fd2 = _central_difference(scene, params, key, index, 2.0 * h, weights)
        ad = grads[key][index]
        # the parameter matters: a 1 % change moves the loss by more than 1e-6 of itself
        assert abs(fd) * h > 1e-6 * abs(_loss(scene, weights)), f"{key}[{index}]: gradient unexpectedly ~0"
        # Richardson: the O(h²) error of FD(h) is ≈ (FD(h) − FD(2h))/3; remove it and check it was small
        truncation = (fd - fd2) / 3.0
        assert abs(truncation) < 3e-4 * abs(fd), f"{key}[{index}]: FD truncation too large ({fd}, {fd2})"
        fd_extrapolated = fd + truncation
        assert abs(ad - fd_extrapolated) <= 1e-3 * abs(fd), f"{key}[{index}]: AD {ad} vs FD {fd_extrapolated}"
    # entries of the spectra outside every band (360 nm: the camera starts at 380 nm) have no gradient at all
    assert grads[prefix + "reflectance.values"][0] == 0.0
