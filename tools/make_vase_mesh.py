"""Generate scenes/meshes/vase.ply: a closed vase-like surface of revolution (non-convex: a neck, a bulge and a
lip, so it has self-shadowing and a range of normals no sphere has), and scenes/meshes/vase_uv.ply, the same
surface with texture coordinates for a reflectance texture (SPEC §7; scenes/painted_vase.xml). Run from the
repository root:

    .venv/bin/python tools/make_vase_mesh.py            # both meshes
    .venv/bin/python tools/make_vase_mesh.py OUT.ply    # the mesh without UVs only, at OUT.ply

UVs of vase_uv.ply: on the side u = azimuth / 2π and v ∈ [V_CAP, 1 − V_CAP] linear in height (the seam's
vertices duplicated at u = 0 and u = 1); each cap is a polar map into the remaining v strip (v = 0 or 1 at its
centre, u = azimuth), its ring duplicated from the side's and its centre once per triangle, so every triangle has
a non-degenerate UV area. The positions are those of vase.ply.
"""

import sys
from pathlib import Path

import numpy as np

#: Share of the v range each cap's polar map takes at either end of vase_uv.ply's v range.
V_CAP = 0.05


def profile(n_profile=72):
    t = np.linspace(0.0, 1.0, n_profile)
    y = -1.0 + 2.0 * t                                           # height −1 … 1
    r = 0.55 + 0.28 * np.sin(np.pi * (1.25 * t - 0.1)) - 0.22 * np.exp(-((t - 0.78) / 0.09) ** 2) \
        + 0.12 * np.exp(-((t - 0.97) / 0.04) ** 2)
    return t, y, r


def vase(n_profile=72, n_around=96):
    t, y, r = profile(n_profile)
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


def vase_uv(n_profile=72, n_around=96):
    """The surface of :func:`vase` with texture coordinates: (positions (N, 3), UVs (N, 2), faces (F, 3))."""
    t, y, r = profile(n_profile)
    cols = n_around + 1                                          # the seam's column twice (u = 0 and u = 1)
    a = 2.0 * np.pi * np.arange(cols) / n_around
    verts, uvs, faces = [], [], []
    for i in range(n_profile):
        for j in range(cols):
            verts.append((r[i] * np.cos(a[j]), y[i], r[i] * np.sin(a[j])))
            uvs.append((j / n_around, V_CAP + (1.0 - 2.0 * V_CAP) * t[i]))
    for i in range(n_profile - 1):
        for j in range(n_around):
            v00, v01 = i * cols + j, i * cols + j + 1
            v10, v11 = v00 + cols, v01 + cols
            faces += [(v00, v10, v11), (v00, v11, v01)]
    for ring, v_edge, v_centre, flip in ((0, V_CAP, 0.0, False), (n_profile - 1, 1.0 - V_CAP, 1.0, True)):
        first = len(verts)
        for j in range(cols):                                    # the ring again, with the cap's v
            verts.append(verts[ring * cols + j])
            uvs.append((j / n_around, v_edge))
        for j in range(n_around):                                # a centre vertex per triangle
            centre = len(verts)
            verts.append((0.0, y[ring], 0.0))
            uvs.append(((j + 0.5) / n_around, v_centre))
            tri = (centre, first + j + 1, first + j) if flip else (centre, first + j, first + j + 1)
            faces.append(tri)
    return np.array(verts, np.float32), np.array(uvs, np.float32), np.array(faces, np.uint32)


def write_mesh(out, v, f, uv=None):
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    mesh = mi.Mesh("vase", vertex_count=len(v), face_count=len(f), has_vertex_normals=False,
                   has_vertex_texcoords=uv is not None)
    params = mi.traverse(mesh)
    params["vertex_positions"] = v.ravel()
    params["faces"] = f.ravel()
    if uv is not None:
        params["vertex_texcoords"] = uv.ravel()
    params.update()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    mesh.write_ply(str(out))
    print(f"wrote {out}: {len(v)} vertices, {len(f)} triangles" + (", with UVs" if uv is not None else ""))


def main(out=None):
    v, f = vase()
    write_mesh(out or "scenes/meshes/vase.ply", v, f)
    if out is None:
        v, uv, f = vase_uv()
        write_mesh("scenes/meshes/vase_uv.ply", v, f, uv)


if __name__ == "__main__":
    main(*sys.argv[1:])
