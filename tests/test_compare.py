"""``reflectfit compare``: band statistics and CIEDE2000 (:mod:`reflectfit.colour_compare`).

Reference data: the 34 CIEDE2000 test pairs of G. Sharma, W. Wu, E. N. Dalal, "The CIEDE2000 color-difference
formula: implementation notes, supplementary test data, and mathematical observations", Color Research &
Application 30(1), 21–30 (2005), Table 1 (L*, a*, b* of both samples and ΔE00, 4 decimals), typed in here.
"""

import json
import math

import numpy as np
import pytest

from cli_helpers import assert_one_line_error, run_cli
from reflectfit import colour_compare as cc
from reflectfit.errors import InputError
from reflectfit.sensors.exr import write_exr

# L1, a1, b1, L2, a2, b2, ΔE00 (Sharma, Wu & Dalal 2005, Table 1)
SHARMA_2005 = np.array([
    [50.0000, 2.6772, -79.7751, 50.0000, 0.0000, -82.7485, 2.0425],
    [50.0000, 3.1571, -77.2803, 50.0000, 0.0000, -82.7485, 2.8615],
    [50.0000, 2.8361, -74.0200, 50.0000, 0.0000, -82.7485, 3.4412],
    [50.0000, -1.3802, -84.2814, 50.0000, 0.0000, -82.7485, 1.0000],
    [50.0000, -1.1848, -84.8006, 50.0000, 0.0000, -82.7485, 1.0000],
    [50.0000, -0.9009, -85.5211, 50.0000, 0.0000, -82.7485, 1.0000],
    [50.0000, 0.0000, 0.0000, 50.0000, -1.0000, 2.0000, 2.3669],
    [50.0000, -1.0000, 2.0000, 50.0000, 0.0000, 0.0000, 2.3669],
    [50.0000, 2.4900, -0.0010, 50.0000, -2.4900, 0.0009, 7.1792],
    [50.0000, 2.4900, -0.0010, 50.0000, -2.4900, 0.0010, 7.1792],
    [50.0000, 2.4900, -0.0010, 50.0000, -2.4900, 0.0011, 7.2195],
    [50.0000, 2.4900, -0.0010, 50.0000, -2.4900, 0.0012, 7.2195],
    [50.0000, -0.0010, 2.4900, 50.0000, 0.0009, -2.4900, 4.8045],
    [50.0000, -0.0010, 2.4900, 50.0000, 0.0010, -2.4900, 4.8045],
    [50.0000, -0.0010, 2.4900, 50.0000, 0.0011, -2.4900, 4.7461],
    [50.0000, 2.5000, 0.0000, 50.0000, 0.0000, -2.5000, 4.3065],
    [50.0000, 2.5000, 0.0000, 73.0000, 25.0000, -18.0000, 27.1492],
    [50.0000, 2.5000, 0.0000, 61.0000, -5.0000, 29.0000, 22.8977],
    [50.0000, 2.5000, 0.0000, 56.0000, -27.0000, -3.0000, 31.9030],
    [50.0000, 2.5000, 0.0000, 58.0000, 24.0000, 15.0000, 19.4535],
    [50.0000, 2.5000, 0.0000, 50.0000, 3.1736, 0.5854, 1.0000],
    [50.0000, 2.5000, 0.0000, 50.0000, 3.2972, 0.0000, 1.0000],
    [50.0000, 2.5000, 0.0000, 50.0000, 1.8634, 0.5757, 1.0000],
    [50.0000, 2.5000, 0.0000, 50.0000, 3.2592, 0.3350, 1.0000],
    [60.2574, -34.0099, 36.2677, 60.4626, -34.1751, 39.4387, 1.2644],
    [63.0109, -31.0961, -5.8663, 62.8187, -29.7946, -4.0864, 1.2630],
    [61.2901, 3.7196, -5.3901, 61.4292, 2.2480, -4.9620, 1.8731],
    [35.0831, -44.1164, 3.7933, 35.0232, -40.0716, 1.5901, 1.8645],
    [22.7233, 20.0904, -46.6940, 23.0331, 14.9730, -42.5619, 2.0373],
    [36.4612, 47.8580, 18.3852, 36.2715, 50.5065, 21.2231, 1.4146],
    [90.8027, -2.0831, 1.4410, 91.1528, -1.6435, 0.0447, 1.4441],
    [90.9257, -0.5406, -0.9208, 88.6381, -0.8985, -0.7239, 1.5381],
    [6.7747, -0.2908, -2.4247, 5.8714, -0.0985, -2.2286, 0.6377],
    [2.0776, 0.0795, -1.1350, 0.9033, -0.0636, -0.5514, 0.9082],
])
# pairs 9–15 straddle the hue-angle discontinuity of CIEDE2000: a change of 1e-4 in a* or b* moves ΔE00 by 0.04,
# so they are checked only in float64, not after a float32 EXR round trip
DISCONTINUOUS = np.arange(8, 15)


def _xyz(lab):
    import colour

    return colour.Lab_to_XYZ(lab, illuminant=cc.D65_XY)


def test_delta_e00_reproduces_sharma_2005():
    """XYZ → Lab (D65) → ΔE00, as the comparison does, gives the published values to their 4 decimals."""
    xyz_a, xyz_b = _xyz(SHARMA_2005[:, 0:3]), _xyz(SHARMA_2005[:, 3:6])
    de = cc.delta_e00_map(xyz_a, xyz_b)
    np.testing.assert_allclose(de, SHARMA_2005[:, 6], atol=5e-5)  # the table is rounded to 1e-4


def _image_pair(tmp_path):
    """EXR XYZ images holding the Sharma pairs (one pixel each) and 99 pixels of the D65 white (Y = 1), so
    that the 99th percentile of Y — the normalisation — is exactly 1 in both images."""
    keep = np.setdiff1d(np.arange(len(SHARMA_2005)), DISCONTINUOUS)
    white = np.tile(_xyz(np.array([100.0, 0.0, 0.0])), (99, 1))
    a = np.concatenate([_xyz(SHARMA_2005[keep, 0:3]), white]).reshape(9, 14, 3)
    b = np.concatenate([_xyz(SHARMA_2005[keep, 3:6]), white]).reshape(9, 14, 3)
    write_exr(tmp_path / "a.exr", a, ["X", "Y", "Z"])
    write_exr(tmp_path / "b.exr", b, ["X", "Y", "Z"])
    return tmp_path / "a.exr", tmp_path / "b.exr", SHARMA_2005[keep, 6]


def test_compare_images_end_to_end_on_sharma_pairs(tmp_path):
    pa, pb, want = _image_pair(tmp_path)
    result, arrays = cc.compare_images(pa, pb)
    assert result["kind"] == "xyz"
    assert result["delta_e00"]["scale"] == pytest.approx(1.0, rel=1e-6)
    de = arrays["delta_e"].ravel()
    # float32 storage of XYZ changes L*, a*, b* by ~1e-5 (the darkest pair, L* ≈ 0.9, the most): 2e-3 is ample
    np.testing.assert_allclose(de[:want.size], want, atol=2e-3)
    np.testing.assert_allclose(de[want.size:], 0.0, atol=1e-3)
    assert result["delta_e00"]["max"] == pytest.approx(want.max(), abs=2e-3)
    assert result["delta_e00"]["median"] == pytest.approx(float(np.median(de)), abs=1e-9)


def test_identical_images_give_zero_and_shifted_images_do_not(tmp_path, rng):
    xyz = rng.uniform(0.05, 0.9, (24, 32, 3))
    write_exr(tmp_path / "a.exr", xyz, ["X", "Y", "Z"])
    write_exr(tmp_path / "b.exr", xyz * np.array([1.04, 1.0, 0.96]), ["X", "Y", "Z"])  # a chromatic shift
    same, _ = cc.compare_images(tmp_path / "a.exr", tmp_path / "a.exr")
    assert same["delta_e00"]["max"] == 0.0
    assert all(s["rmse"] == 0.0 for s in same["bands"].values())
    shifted, _ = cc.compare_images(tmp_path / "a.exr", tmp_path / "b.exr")
    assert shifted["delta_e00"]["mean"] > 0.5
    # a pure exposure change of both images together does not change ΔE (common normalisation) ...
    write_exr(tmp_path / "a10.exr", 10 * xyz, ["X", "Y", "Z"])
    write_exr(tmp_path / "b10.exr", 10 * xyz * np.array([1.04, 1.0, 0.96]), ["X", "Y", "Z"])
    scaled, _ = cc.compare_images(tmp_path / "a10.exr", tmp_path / "b10.exr")
    assert scaled["delta_e00"]["mean"] == pytest.approx(shifted["delta_e00"]["mean"], rel=1e-4)
    # ... but an exposure difference between them does
    write_exr(tmp_path / "c.exr", 1.2 * xyz, ["X", "Y", "Z"])
    assert cc.compare_images(tmp_path / "a.exr", tmp_path / "c.exr")[0]["delta_e00"]["mean"] > 1.0


def test_linear_rgb_and_png(tmp_path, rng):
    from PIL import Image

    rgb = rng.uniform(0.0, 1.0, (10, 12, 3))
    write_exr(tmp_path / "a.exr", rgb, ["R", "G", "B"])
    result, arrays = cc.compare_images(tmp_path / "a.exr", tmp_path / "a.exr")
    assert result["kind"] == "rgb" and result["delta_e00"]["max"] == 0.0
    # linear sRGB white (1, 1, 1) is D65 at Y = 1: its XYZ is the D65 white point
    np.testing.assert_allclose(cc.xyz_of(cc.Image("w", "rgb", "RGB", np.ones((1, 1, 3))))[0, 0],
                               [0.95046, 1.0, 1.08906], atol=2e-4)
    png = (rng.uniform(0, 1, (10, 12, 3)) * 255).astype(np.uint8)
    png[0, 0] = 255
    Image.fromarray(png).save(tmp_path / "a.png")
    png[5:, :, 0] = np.clip(png[5:, :, 0].astype(int) + 20, 0, 255)
    Image.fromarray(png).save(tmp_path / "b.png")
    same, arrays = cc.compare_images(tmp_path / "a.png", tmp_path / "a.png")
    assert same["kind"] == "srgb8" and same["delta_e00"]["max"] == 0.0
    assert arrays["xyz_a"][0, 0, 1] == pytest.approx(1.0, abs=1e-4)  # display white → Y = 1 (L* = 100)
    diff, arrays = cc.compare_images(tmp_path / "a.png", tmp_path / "b.png")
    assert np.all(arrays["delta_e"][:5] == 0) and diff["delta_e00"]["max"] > 1.0


def test_band_statistics(tmp_path):
    a = np.ones((6, 8, 2))
    b = a.copy()
    b[..., 0] += 0.1
    b[0, 0, 1] = 3.0
    write_exr(tmp_path / "a.exr", a, ["u", "v"])
    write_exr(tmp_path / "b.exr", b, ["u", "v"])
    result, _ = cc.compare_images(tmp_path / "a.exr", tmp_path / "b.exr")
    assert result["kind"] == "bands" and "delta_e00" not in result
    u, v = result["bands"]["u"], result["bands"]["v"]
    assert u["rmse"] == pytest.approx(0.1, rel=1e-6) and u["relative_rmse"] == pytest.approx(0.1, rel=1e-6)
    assert u["max_abs_diff"] == pytest.approx(0.1, rel=1e-6)
    assert v["rmse"] == pytest.approx(2.0 / math.sqrt(48)) and v["max_abs_diff"] == 2.0
    assert v["mean_b"] == pytest.approx(1.0 + 2.0 / 48)


def test_mismatched_images_are_refused(tmp_path):
    write_exr(tmp_path / "a.exr", np.ones((6, 8, 3)), ["X", "Y", "Z"])
    write_exr(tmp_path / "small.exr", np.ones((6, 7, 3)), ["X", "Y", "Z"])
    write_exr(tmp_path / "bands.exr", np.ones((6, 8, 3)), ["b1", "b2", "b3"])
    with pytest.raises(InputError, match="7×6 pixels"):
        cc.compare_images(tmp_path / "a.exr", tmp_path / "small.exr")
    with pytest.raises(InputError, match="channels"):
        cc.compare_images(tmp_path / "a.exr", tmp_path / "bands.exr")
    nan = np.ones((6, 8, 3))
    nan[2, 3, 1] = np.nan
    write_exr(tmp_path / "nan.exr", nan, ["X", "Y", "Z"])
    with pytest.raises(InputError, match="1 pixel"):
        cc.compare_images(tmp_path / "a.exr", tmp_path / "nan.exr")
    (tmp_path / "x.jpg").write_bytes(b"not an image")
    with pytest.raises(InputError, match="unsupported"):
        cc.compare_images(tmp_path / "x.jpg", tmp_path / "a.exr")


@pytest.mark.slow
def test_compare_command(tmp_path):
    pa, pb, want = _image_pair(tmp_path)
    out = tmp_path / "out"
    result = run_cli("compare", pa, pb, "--out", out)
    assert result.returncode == 0, result.stderr
    assert "ΔE00" in result.stdout
    obj = json.loads((out / "compare.json").read_text())
    assert obj["delta_e00"]["max"] == pytest.approx(want.max(), abs=2e-3)
    for png in ("delta_e.png", "side_by_side.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # band images: compare.json and side_by_side.png
    write_exr(tmp_path / "c.exr", np.ones((5, 5, 2)), ["b1", "b2"])
    write_exr(tmp_path / "d.exr", 2 * np.ones((5, 5, 2)), ["b1", "b2"])
    result = run_cli("compare", tmp_path / "c.exr", tmp_path / "d.exr", "--out", tmp_path / "out2")
    assert result.returncode == 0, result.stderr
    assert json.loads((tmp_path / "out2" / "compare.json").read_text())["bands"]["b2"]["rmse"] == 1.0
    assert (tmp_path / "out2" / "side_by_side.png").exists()


@pytest.mark.slow
def test_compare_command_different_sizes_is_one_line_error(tmp_path):
    write_exr(tmp_path / "a.exr", np.ones((6, 8, 3)), ["X", "Y", "Z"])
    write_exr(tmp_path / "b.exr", np.ones((7, 8, 3)), ["X", "Y", "Z"])
    out = tmp_path / "out"
    result = run_cli("compare", tmp_path / "a.exr", tmp_path / "b.exr", "--out", out)
    assert_one_line_error(result, "b.exr", "8×7")
    assert not out.exists()
