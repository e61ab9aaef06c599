"""``reflectfit assemble MANIFEST.json --out CAPTURE.exr`` — a band EXR from a filter-wheel camera's frames
(SPEC §6): one channel per band, v_k = (raw − dark) / (flat · exposure · gain), and a ``valid`` channel
(1 usable, 0 saturated or masked by the flat field)."""

import sys

from ._common import check_out_path

__all__ = ["add_parser", "run"]


def add_parser(sub):
    p = sub.add_parser("assemble", help="assemble a band EXR from per-band camera frames (capture manifest)",
                       description="Read the frames, dark frames and flat fields a capture manifest (SPEC §6) "
                       "names, and write the band values v_k = (raw - dark) / (flat * exposure * gain) as an EXR "
                       "with a 'valid' channel (0 where a band is saturated or the flat masks the pixel).")
    p.add_argument("manifest", metavar="MANIFEST.json")
    p.add_argument("--out", metavar="CAPTURE.exr", required=True)
    p.add_argument("--camera", metavar="CAMERA.csv", default=None,
                   help="camera CSV whose bands the manifest must hold (default: the manifest's 'camera', else "
                        "the built-in six-band camera)")
    p.add_argument("--register", action="store_true",
                   help="move each band's frame onto the reference band (the brightest) by its displacement, "
                        "measured by phase correlation to 1/20 pixel (a filter wheel's filters displace the image "
                        "by fractions of a pixel); pixels left without data become invalid")
    p.set_defaults(func=run)
    return p


def run(args):
    import numpy as np

    from ..sensors import load_camera
    from ..sensors.frames import assemble, read_manifest, write_capture

    out = check_out_path(args.out, (".exr",))
    manifest = read_manifest(args.manifest)
    camera = load_camera(args.camera if args.camera is not None else manifest.camera)
    capture = assemble(manifest, camera.band_names, register=args.register)
    write_capture(out, capture)
    H, W = capture.valid.shape
    print(f"reflectfit assemble: wrote {out} ({W}×{H}, bands {','.join(capture.band_names)} + valid; "
          f"{int(np.count_nonzero(capture.saturated))} saturated, {int(np.count_nonzero(capture.flat_masked))} "
          f"masked by the flat field; white level {capture.white_level:g})", file=sys.stdout)
    moved = np.abs(capture.shifts).max(axis=1)
    if args.register and np.any(moved > 0):
        print("reflectfit assemble: bands moved onto the reference by (rows, columns) px: "
              + ", ".join(f"{b} ({-s[0]:+.2f}, {-s[1]:+.2f})" for b, s in zip(capture.band_names, capture.shifts)
                          if np.any(s != 0)), file=sys.stdout)
    return 0
