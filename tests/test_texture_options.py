"""Texture options that the machine cannot carry are refused before anything is read (issue 9, bad input)."""

import pytest

from reflectfit.errors import InputError
from reflectfit.pipeline import uniform_or_textured as uot


def test_texture_size_beyond_memory_is_refused(monkeypatch):
    """A --texture-size whose predicted peak memory (an upper bound per texel) exceeds the available memory gets a
    one-line InputError naming the sizes; one that fits is accepted. The available memory is fixed at 8 GiB so
    that the test does not depend on the machine."""
    monkeypatch.setattr(uot, "available_memory_bytes", lambda: 8 * 2 ** 30)
    with pytest.raises(InputError, match=r"--texture-size 5000 5000: a texture of 25\.0 M texels needs about "
                                         r"\d+ GiB of memory and 8 GiB is available; ask for at most about \d+×\d+"):
        uot.check_options("textured", texture_size=(5000, 5000))
    assert uot.check_options("auto", texture_size=(512, 512)) == ["--texture-size"]
    # the largest square the message suggests does fit
    side = int(((8 * 2 ** 30 - uot.TEXTURE_BASE_BYTES) / uot.TEXTURE_BYTES_PER_TEXEL) ** 0.5)
    assert uot.texture_memory_bytes(side, side) <= 8 * 2 ** 30 < uot.texture_memory_bytes(side + 1, side + 1)
    # unknown memory: nothing refused on that ground
    monkeypatch.setattr(uot, "available_memory_bytes", lambda: None)
    with pytest.warns(UserWarning, match="about 82 GiB"):
        assert uot.check_options("textured", texture_size=(5000, 5000)) == ["--texture-size"]


def test_texture_size_refusal_through_the_command(monkeypatch, tmp_path, capsys):
    """Through ``reflectfit estimate``: exit status 2, one line on stderr, no output directory created (the
    check runs before the capture is read, so a capture that does not exist is never reached)."""
    from reflectfit.cli import main

    monkeypatch.setattr(uot, "available_memory_bytes", lambda: 4 * 2 ** 30)
    out = tmp_path / "fit"
    rc = main(["estimate", str(tmp_path / "missing.exr"), "--scene", "scenes/painted_sphere.xml", "--out", str(out),
               "--texture-size", "4096", "4096"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "4096 4096" in err[0] and "GiB" in err[0], err
    assert not out.exists()


def test_available_memory_is_read():
    """The machine's available memory is found (Linux /proc/meminfo or the physical memory), and is plausible."""
    import sys

    have = uot.available_memory_bytes()
    assert (have is None and sys.platform != "linux") or 2 ** 26 < have < 2 ** 50, have


def test_large_texture_size_is_warned_about(monkeypatch):
    """A size that fits the memory but passes the 4 GiB budget is run, with a warning naming the memory."""
    monkeypatch.setattr(uot, "available_memory_bytes", lambda: 64 * 2 ** 30)
    gib = round(uot.texture_memory_bytes(2048, 2048) / 2 ** 30)
    assert 8 <= gib <= 20                       # 1024² measured 3.0 GiB; four times the texels, an upper bound
    with pytest.warns(UserWarning, match=rf"--texture-size 2048 2048: the estimate will need about {gib} GiB"):
        assert uot.check_options("textured", texture_size=(2048, 2048)) == ["--texture-size"]
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        uot.check_options("textured", texture_size=(846, 550))      # the default size of the benchmark captures


def test_undecided_texture_is_warned_about(monkeypatch):
    """When the uniform fit leaves no body-dominated pixel to compare (its highlight covers the object: seen on a
    flat painted disk under a broad highlight), the decision cannot be made; the uniform estimate then carries a
    warning that says so and names --textured. With windows to judge, no such warning."""
    from types import SimpleNamespace

    import reflectfit.forward.scene as scene_mod
    import reflectfit.pipeline.estimate as est_mod

    def fake(windows):
        def estimate(*args, **kwargs):
            ev = {"textured": False, "share_differing": 0.0, "windows": windows}
            return SimpleNamespace(params=SimpleNamespace(extra={"diagnostics": {"texture_evidence": ev}}),
                                   warnings=[])
        return estimate

    monkeypatch.setattr(scene_mod, "has_uv", lambda s: True)
    monkeypatch.setattr(est_mod, "estimate", fake(0))
    result = uot.estimate_object([None], [None], None)
    assert result.warnings and "could not tell whether the body colour varies" in result.warnings[0]
    assert "--textured" in result.warnings[0]
    monkeypatch.setattr(est_mod, "estimate", fake(500))
    assert uot.estimate_object([None], [None], None).warnings == []
