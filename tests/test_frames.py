"""Captures from a filter-wheel camera's frames (SPEC §6): manifest, darks, flats, exposures, saturation."""

import json

import numpy as np
import pytest
from PIL import Image

from cli_helpers import assert_one_line_error, run_cli
from reflectfit.errors import InputError
from reflectfit.sensors import read_exr, write_exr
from reflectfit.sensors.frames import VALID_CHANNEL, assemble, read_capture, read_frame

BANDS = ["F420", "F465", "F515", "F565", "F615", "F665"]


def _write_png16(path, arr):
    Image.fromarray(np.asarray(arr, np.uint16)).save(path)


def _make_frames(tmp_path, rng, *, fmt="png", H=24, W=32, saturate=()):
    """Synthetic frames of known band values: raw = dark + K · v · flat · exposure · gain + noise, quantised."""
    import tifffile

    yy, xx = np.mgrid[0:H, 0:W]
    truth = np.stack([(1.0 + k) * (0.3 + 0.7 * np.exp(-((xx - 16) ** 2 + (yy - 12) ** 2) / (60.0 + 10 * k)))
                      for k in range(len(BANDS))], axis=-1)                     # band values, arbitrary units
    vignette = 1.0 - 0.3 * (((xx - W / 2) / W) ** 2 + ((yy - H / 2) / H) ** 2)
    K = 2000.0                                                                # DN per (unit · s) at gain 1
    exposures = [0.5, 0.25, 0.2, 0.2, 0.3, 0.6]
    gains = [1.0, 2.0, 1.0, 1.5, 1.0, 1.0]
    black = 64.0
    frames, dark, flat = {}, {}, {}
    for k, b in enumerate(BANDS):
        dark_frame = black + 3.0 * exposures[k] + rng.normal(0, 0.5, (H, W))   # bias + dark current
        signal = K * truth[..., k] * vignette * exposures[k] * gains[k]
        raw = dark_frame + signal + rng.normal(0, 1.0, (H, W))
        flat_raw = dark_frame + 30000.0 * vignette + rng.normal(0, 2.0, (H, W))
        for (r, c) in saturate:
            raw[r, c] = 70000.0
        raw = np.clip(np.round(raw), 0, 65535)
        name = f"f{b[1:]}"
        if fmt == "png":
            _write_png16(tmp_path / f"{name}.png", raw)
            _write_png16(tmp_path / f"dark{b[1:]}.png", np.round(dark_frame))
            _write_png16(tmp_path / f"flat{b[1:]}.png", np.round(flat_raw))
            ext = "png"
        else:
            tifffile.imwrite(tmp_path / f"{name}.tif", raw.astype(np.uint16))
            tifffile.imwrite(tmp_path / f"dark{b[1:]}.tif", np.round(dark_frame).astype(np.uint16))
            tifffile.imwrite(tmp_path / f"flat{b[1:]}.tif", np.round(flat_raw).astype(np.uint16))
            ext = "tif"
        frames[b] = {"file": f"{name}.{ext}", "exposure_s": exposures[k], "gain": gains[k]}
        dark[b] = f"dark{b[1:]}.{ext}"
        flat[b] = f"flat{b[1:]}.{ext}"
    manifest = {"frames": frames, "dark": dark, "flat": flat, "white_level": 65535}
    path = tmp_path / "manifest.json"
    path.write_text(json.dumps(manifest))
    return path, truth, manifest


@pytest.mark.parametrize("fmt", ["png", "tif"])
def test_assembled_bands_equal_truth_up_to_one_factor(tmp_path, rng, fmt):
    path, truth, _ = _make_frames(tmp_path, rng, fmt=fmt, saturate=[(3, 4), (10, 20)])
    cap = assemble(path, BANDS)
    assert cap.bands.shape == truth.shape
    ok = cap.valid
    ratio = cap.bands[ok] / truth[ok]
    factor = float(np.median(ratio))
    # one global factor for all bands (K · mean flat); the scatter is the read noise (1 DN) and the
    # rounding (0.3 DN) of signals of ≥ 100 DN, and the flat's own noise (2 DN of 30000): well below 2 %
    assert np.all(np.abs(ratio / factor - 1) < 0.02)
    per_band = np.median(cap.bands[ok] / truth[ok], axis=0)
    np.testing.assert_allclose(per_band / factor, 1.0, atol=2e-3)
    # saturated pixels are flagged, and nothing else is
    assert not cap.valid[3, 4] and not cap.valid[10, 20]
    assert int((~cap.valid).sum()) == 2


def test_black_level_without_darks_and_float_frames(tmp_path):
    import tifffile

    H, W = 8, 10
    v = np.linspace(1, 2, H * W).reshape(H, W)
    frames = {}
    for k, b in enumerate(BANDS):
        raw = 100.0 + 1000.0 * v * (k + 1) * 0.1
        if k % 2:
            tifffile.imwrite(tmp_path / f"{b}.tif", raw.astype(np.float32))
            frames[b] = {"file": f"{b}.tif", "exposure_s": 0.1}
        else:
            write_exr(tmp_path / f"{b}.exr", raw[..., None].astype(np.float32), ["Y"])
            frames[b] = {"file": f"{b}.exr", "exposure_s": 0.1}
    (tmp_path / "m.json").write_text(json.dumps({"frames": frames, "black_level": 100}))
    cap = assemble(tmp_path / "m.json", BANDS)
    for k in range(len(BANDS)):
        np.testing.assert_allclose(cap.bands[..., k], 1000.0 * v * (k + 1) * 0.1 / 0.1, rtol=1e-5)
    assert cap.valid.all()          # float frames: no white level unless the manifest gives one


def test_assemble_command_writes_bands_and_valid(tmp_path, rng):
    path, truth, _ = _make_frames(tmp_path, rng, saturate=[(5, 5)])
    out = tmp_path / "capture.exr"
    r = run_cli("assemble", path, "--out", out)
    assert r.returncode == 0, r.stderr
    ch = read_exr(out)
    assert set(ch) == set(BANDS) | {VALID_CHANNEL}
    assert ch[VALID_CHANNEL][5, 5] == 0 and ch[VALID_CHANNEL].sum() == truth.shape[0] * truth.shape[1] - 1
    bands, valid = read_capture(out, BANDS)
    direct, valid2 = read_capture(path, BANDS)
    np.testing.assert_allclose(bands, direct, rtol=1e-6)
    assert np.array_equal(valid, valid2)


def _break(tmp_path, rng, edit):
    path, _, manifest = _make_frames(tmp_path, rng, H=6, W=8)
    edit(manifest, tmp_path)
    path.write_text(json.dumps(manifest))
    return path


@pytest.mark.parametrize("case,expected", [
    ("size", "pixels but"),
    ("missing", "no frame for band(s) F665"),
    ("extra", "does not have"),
    ("unreadable", "cannot read"),
    ("above_white", "above the white level"),
    ("zero_flat", "is zero"),
    ("negative_exposure", "exposure_s must be > 0"),
    ("not_found", "not found"),
])
def test_bad_frames_give_one_line_errors(tmp_path, rng, case, expected):
    def edit(m, d):
        if case == "size":
            _write_png16(d / "f465.png", np.zeros((7, 8)))
        elif case == "missing":
            del m["frames"]["F665"], m["dark"]["F665"], m["flat"]["F665"]
        elif case == "extra":
            m["frames"]["F700"] = dict(m["frames"]["F665"])
        elif case == "unreadable":
            (d / "f515.png").write_bytes(b"not a png at all")
        elif case == "above_white":
            m["white_level"] = 1000
        elif case == "zero_flat":
            _write_png16(d / "flat565.png", np.zeros((6, 8)))
        elif case == "negative_exposure":
            m["frames"]["F420"]["exposure_s"] = -0.1
        elif case == "not_found":
            m["frames"]["F420"]["file"] = "nowhere.png"

    path = _break(tmp_path, rng, edit)
    with pytest.raises(InputError) as exc:
        assemble(path, BANDS)
    assert expected in str(exc.value) and "\n" not in str(exc.value)
    r = run_cli("assemble", path, "--out", tmp_path / "out.exr")
    assert_one_line_error(r, expected)
    assert not (tmp_path / "out.exr").exists()


def test_rgb_png_refused(tmp_path):
    Image.fromarray(np.zeros((4, 4, 3), np.uint8)).save(tmp_path / "rgb.png")
    with pytest.raises(InputError, match="greyscale"):
        read_frame(tmp_path / "rgb.png")


def test_compare_takes_a_manifest(tmp_path, rng):
    path, _, _ = _make_frames(tmp_path, rng, H=6, W=8)
    out = tmp_path / "capture.exr"
    assert run_cli("assemble", path, "--out", out).returncode == 0
    r = run_cli("compare", path, out, "--out", tmp_path / "cmp")
    assert r.returncode == 0, r.stderr
    stats = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    assert set(stats["bands"]) == set(BANDS)
    assert all(s["max_abs_diff"] <= 1e-3 * max(abs(s["mean_a"]), 1e-9) for s in stats["bands"].values())


@pytest.mark.slow
def test_estimate_from_frames_never_fits_saturated_pixels(tmp_path, rng):
    """A rendered capture turned into 16-bit frames with per-band exposures (the highlight clipped in the
    brightest band) and estimated from the manifest: γ as from the capture itself (within 2 %: the frames add
    read noise and 16-bit rounding), and the clipped pixels are never fitted."""
    from test_pipeline_estimate import capture, scene_file, truth_params

    from reflectfit.pipeline.estimate import estimate, load_inputs
    from reflectfit.sensors import default_camera

    camera = default_camera()
    truth = truth_params()
    scene = scene_file(tmp_path / "s.xml", illum=truth.illuminant, size={"width": 48, "height": 36})
    img = capture(scene, camera, truth)
    frames = {}
    exposures = np.array([0.02, 0.01, 0.01, 0.01, 0.01, 0.01])
    peak = max(float(img[..., k].max()) * exposures[k] for k in range(len(BANDS)))
    scale = 1.03 * 65535.0 / peak                                      # the brightest band's highlight clips
    black = 50.0
    for k, b in enumerate(BANDS):
        raw = black + scale * img[..., k] * exposures[k] + rng.normal(0, 2.0, img.shape[:2])
        raw = np.clip(np.round(raw), 0, 65535)
        _write_png16(tmp_path / f"{b}.png", raw)
        frames[b] = {"file": f"{b}.png", "exposure_s": float(exposures[k])}
    (tmp_path / "m.json").write_text(json.dumps({"frames": frames, "black_level": black, "white_level": 65535}))
    captures, scenes, valid = load_inputs([str(tmp_path / "m.json")], [str(scene)], camera, with_valid=True)
    clipped = ~valid[0]
    assert 1 <= clipped.sum() <= 20, clipped.sum()
    result = estimate(captures, scenes, camera, valid=valid, refine_iterations=0, progress=False)
    assert not np.any(result.regions[0].fitted & clipped)
    assert abs(result.params.gamma / truth.gamma - 1) < 0.02


def _painted_disc_frames(tmp_path, displacement, band=2, H=72, W=96, seed=5):
    """Float-TIFF frames of a painted disc on black (Voronoi cells of random colours, Lambertian shading, box-
    filtered at 3× so edges are antialiased), band ``band`` displaced by ``displacement`` (rows, columns; cubic
    spline) as a filter wheel's filter would; the manifest and the undisplaced band values."""
    import tifffile
    from scipy.ndimage import shift as nd_shift

    rng = np.random.default_rng(seed)
    s = 3
    yy, xx = np.mgrid[0:H * s, 0:W * s] / s
    r2 = ((xx - W / 2) ** 2 + (yy - H / 2) ** 2) / (0.42 * H) ** 2
    pts = rng.random((14, 2)) * (H, W)
    cell = np.argmin((yy[..., None] - pts[:, 0]) ** 2 + (xx[..., None] - pts[:, 1]) ** 2, axis=-1)
    colours = 0.1 + 0.8 * rng.random((14, len(BANDS)))
    shade = np.sqrt(np.clip(1 - r2, 0, 1))
    fine = np.where((r2 < 1)[..., None], colours[cell] * shade[..., None], 0.0)
    truth = fine.reshape(H, s, W, s, len(BANDS)).mean(axis=(1, 3)) * 1000.0
    frames = {}
    for k, b in enumerate(BANDS):
        v = truth[..., k] if k != band else nd_shift(truth[..., k], displacement, order=3, mode="constant")
        tifffile.imwrite(tmp_path / f"{b}.tif", np.maximum(v, 0).astype(np.float32))
        frames[b] = {"file": f"{b}.tif", "exposure_s": 1.0}
    (tmp_path / "m.json").write_text(json.dumps({"frames": frames, "black_level": 0}))
    return tmp_path / "m.json", truth


def test_a_displaced_band_is_measured_warned_and_registered(tmp_path):
    """A filter wheel's filter displaces its band's image by a fraction of a pixel, which paints colour fringes
    along a texture's boundaries. A band displaced by (0.6, −0.35) px: assemble measures it (to 0.15 px: phase
    correlation of log edges upsampled to 1/20 px: (0.55, −0.45) on this frame), warns in one line, and with
    ``register=True`` moves it back, so that its RMS error against the undisplaced band values over the disc's
    interior falls below half (measured 25.9 → 10.2; moving it back by the exact displacement leaves 7.3, the
    cubic spline's error on antialiased edges); the other bands, and frames without a displacement, are not
    moved (≤ 0.1 px)."""
    import warnings

    path, truth = _painted_disc_frames(tmp_path, (0.6, -0.35))
    with pytest.warns(UserWarning, match=r"band F515 is displaced from .* by \(\+0\.[4-8]\d?, -0\.[2-5]\d?\) "
                                         r"pixels.*--register"):
        cap = assemble(path, BANDS)
    np.testing.assert_allclose(-cap.shifts[2], (0.6, -0.35), atol=0.15)
    assert np.abs(np.delete(cap.shifts, 2, axis=0)).max() <= 0.1, cap.shifts
    reg = assemble(path, BANDS, register=True)
    inner = reg.valid & (truth[..., 3] > 0.3 * truth[..., 3].max())
    err = lambda c: np.sqrt(np.mean((c.bands[..., 2] - truth[..., 2])[inner] ** 2))   # noqa: E731
    assert err(reg) < err(cap) / 2, (err(reg), err(cap))
    (tmp_path / "still").mkdir()
    still, _ = _painted_disc_frames(tmp_path / "still", (0, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")               # no displacement, no warning
        plain = assemble(still, BANDS)
    assert np.abs(plain.shifts).max() <= 0.1, plain.shifts


def test_assemble_register_command_says_what_it_moved(tmp_path):
    path, _ = _painted_disc_frames(tmp_path, (0.6, -0.35))
    out = tmp_path / "registered.exr"
    r = run_cli("assemble", path, "--out", out, "--register")
    assert r.returncode == 0, r.stderr
    assert "bands moved onto the reference" in r.stdout and "F515 (+0." in r.stdout, r.stdout
    assert "displaced" not in r.stderr, r.stderr
    ch = read_exr(out)
    assert set(ch) == set(BANDS) | {VALID_CHANNEL}
