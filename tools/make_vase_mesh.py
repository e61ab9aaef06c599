"""Generate scenes/meshes/vase.ply: a closed vase-like surface of revolution (non-convex: a neck, a bulge and a
lip, so it has self-shadowing and a range of normals no sphere has). Run from the repository root:

    .venv/bin/python tools/make_vase_mesh.py
"""

import sys
from pathlib import Path

import numpy as np


def vase(n_profile=72, n_around=96):
    t = np.linspace(0.0, 1.0, n_profile)
    y = -1.0 + 2.0 * t                                           # height −1 … 1
    r = 0.55 + 0.28 * np.sin(np.pi * (1.25 * t - 0.1)) - 0.22 * np.exp(-((t - 0.78) / 0.09) ** 2) \
        + 0.12 * np.exp(-((t - 0.97) / 0.04) ** 2)
    a = np.linspace(0.0, 2.0 * np.pi, n_around, endpoint=False)
    verts = [(r[i] * np.cos(a[j]), y[i], r[i] * np.sin(a[j])) for i in range(n_profile) for j in range(n_around)]
    faces = []
    for i in range(n_profile - 1):
        for j in range(n_around):
            v00, v01 = i * n_around + j, i * n_around + (j + 1) % n_around
            v10, v11 = v00 + n_around, v01 + n_around
            faces += [(v00, v10, v11), (v00, v11, v01)]
    # caps (bottom and top), fanned around a centre vertex each
    bottom, top = len(verts), len(verts) + 1
    verts += [(0.0, y[0], 0.0), (0.0, y[-1], 0.0)]
    last = (n_profile - 1) * n_around
    for j in range(n_around):
        faces.append((bottom, j, (j + 1) % n_around))
        faces.append((top, last + (j + 1) % n_around, last + j))
    return np.array(verts, np.float32), np.array(faces, np.uint32)


def main(out="scenes/meshes/vase.ply"):
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    v, f = vase()
    mesh = mi.Mesh("vase", vertex_count=len(v), face_count=len(f), has_vertex_normals=False,
                   has_vertex_texcoords=False)
    params = mi.traverse(mesh)
    params["vertex_positions"] = v.ravel()
    params["faces"] = f.ravel()
    params.update()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    mesh.write_ply(out)
    print(f"wrote {out}: {len(v)} vertices, {len(f)} triangles")


if __name__ == "__main__":
    main(*sys.argv[1:])
