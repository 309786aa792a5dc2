"""ParaView export: VTK XML PolyData (.vtp) per frame and .pvd time series, numpy only.

Per frame k three files: ``particles_k.vtp`` (a vertex per particle with radius, velocity,
spin, material, id and every per-particle energy field; in ParaView, Glyph > Sphere with
Scale Array ``diameter`` and Scale Factor 1 draws the spheres, the glyph sphere having radius 0.5), ``contacts_k.vtp`` (a line per contact from
centre to centre, or centre to wall contact point, carrying the normal and tangential force
vectors and magnitudes, overlap, sliding flag, i, j, is_wall) and ``walls_k.vtp`` (a quad per
wall, with its index, velocity and force at the nearest sample). ``particles.pvd``,
``contacts.pvd``, ``walls.pvd`` are the time series, ``run.pvd`` all three as parts.

Arrays are stored as raw appended binary (little endian, UInt64 block headers), the compact
standard layout of the VTK XML formats; ``encoding="ascii"`` writes readable text instead.
"""
from __future__ import annotations

import os
import sys
from xml.sax.saxutils import quoteattr

import numpy as np

from energy._io import frame_contacts, frame_sample, has_contacts, n_particle, open_dataset

_VTK_TYPE = {np.dtype("float64"): "Float64", np.dtype("float32"): "Float32", np.dtype("int64"): "Int64",
             np.dtype("int32"): "Int32", np.dtype("int8"): "Int8", np.dtype("uint8"): "UInt8"}
_VTK_VERTEX, _VTK_LINE, _VTK_QUAD = 1, 3, 9


class _PolyData:
    """Builder of one .vtp file."""

    def __init__(self, points):
        self.points = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        self.point_data, self.cell_data, self.cells = {}, {}, {}

    def add_cells(self, kind, connectivity, sizes):
        conn = np.asarray(connectivity, dtype=np.int64).ravel()
        offs = np.cumsum(np.asarray(sizes, dtype=np.int64))
        self.cells[kind] = (conn, offs)

    def write(self, path, encoding="raw"):
        if encoding not in ("raw", "ascii"):
            raise ValueError("encoding must be 'raw' or 'ascii'")
        blocks = []
        offset = [0]

        def array(name, data, ncomp=None, indent="        "):
            a = np.asarray(data)
            if a.dtype == bool:
                a = a.astype(np.uint8)
            if a.dtype not in _VTK_TYPE:
                a = a.astype(np.float64 if a.dtype.kind == "f" else np.int64)
            a = np.ascontiguousarray(a.astype(a.dtype.newbyteorder("<")))
            nc = ncomp or (a.shape[1] if a.ndim > 1 else 1)
            head = (f'{indent}<DataArray type="{_VTK_TYPE[np.dtype(a.dtype.str.lstrip("<>|="))]}"'
                    + (f" Name={quoteattr(name)}" if name else "") + f' NumberOfComponents="{nc}"')
            if encoding == "ascii":
                fmt = "%.17g" if a.dtype.kind == "f" else "%d"
                body = " ".join(fmt % v for v in a.ravel()) if a.size else ""
                return f'{head} format="ascii">{body}</DataArray>\n'
            raw = a.tobytes()
            blocks.append(np.uint64(len(raw)).tobytes() + raw)
            text = f'{head} format="appended" offset="{offset[0]}"/>\n'
            offset[0] += 8 + len(raw)
            return text

        n_pts = self.points.shape[0]
        counts = {k: (v[1].size if v else 0) for k, v in self.cells.items()}
        xml = ['<?xml version="1.0"?>\n',
               '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n',
               "  <PolyData>\n",
               f'    <Piece NumberOfPoints="{n_pts}" NumberOfVerts="{counts.get("Verts", 0)}" '
               f'NumberOfLines="{counts.get("Lines", 0)}" NumberOfStrips="0" '
               f'NumberOfPolys="{counts.get("Polys", 0)}">\n']
        for tag, data in (("PointData", self.point_data), ("CellData", self.cell_data)):
            xml.append(f"      <{tag}>\n")
            for name, arr in data.items():
                xml.append(array(name, arr))
            xml.append(f"      </{tag}>\n")
        xml.append("      <Points>\n" + array("Points", self.points, 3) + "      </Points>\n")
        for kind in ("Verts", "Lines", "Polys"):
            if kind not in self.cells:
                continue
            conn, offs = self.cells[kind]
            xml.append(f"      <{kind}>\n" + array("connectivity", conn, 1) + array("offsets", offs, 1)
                       + f"      </{kind}>\n")
        xml.append("    </Piece>\n  </PolyData>\n")
        with open(path, "wb") as fh:
            fh.write("".join(xml).encode())
            if encoding == "raw":
                fh.write(b'  <AppendedData encoding="raw">\n   _')
                for blk in blocks:
                    fh.write(blk)
                fh.write(b"\n  </AppendedData>\n")
            fh.write(b"</VTKFile>\n")


def _write_pvd(path, entries):
    """entries: (time, part, file name)."""
    lines = ['<?xml version="1.0"?>\n',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n', "  <Collection>\n"]
    for t, part, fname in entries:
        lines.append(f'    <DataSet timestep="{t:.17g}" group="" part="{part}" file={quoteattr(fname)}/>\n')
    lines.append("  </Collection>\n</VTKFile>\n")
    with open(path, "w") as fh:
        fh.write("".join(lines))


def _particles(ds, k):
    fr = ds.isel(frame=k)
    pos = np.asarray(fr["position"].values, dtype=float)
    n = pos.shape[0]
    pd = _PolyData(pos)
    pd.add_cells("Verts", np.arange(n), np.ones(n, np.int64))
    pd.point_data["id"] = np.arange(n, dtype=np.int64)
    pd.point_data["radius"] = np.asarray(ds["radius"].values, dtype=float)
    pd.point_data["diameter"] = 2.0 * pd.point_data["radius"]
    if "material" in ds:
        pd.point_data["material"] = np.asarray(ds["material"].values, dtype=np.int32)
    for name in ("velocity", "spin"):
        if name in fr:
            v = np.asarray(fr[name].values, dtype=float)
            pd.point_data[name] = v
            pd.point_data[f"{name}_magnitude"] = np.linalg.norm(v, axis=1)
    total = np.zeros(n)
    have_diss = False
    for name, var in ds.data_vars.items():
        if str(name).startswith("particle_") and var.dims == ("frame", "particle"):
            v = np.asarray(fr[name].values, dtype=float)
            pd.point_data[str(name)[len("particle_"):]] = v
            if str(name).startswith("particle_dissipated_"):
                total += v
                have_diss = True
    if have_diss:
        pd.point_data["dissipated_total"] = total
    return pd


def _contacts(ds, k):
    pos = np.asarray(ds["position"].isel(frame=k).values, dtype=float)
    npart = n_particle(ds)
    if has_contacts(ds):
        c = frame_contacts(ds, k)
        i = np.asarray(c["contact_i"].values, dtype=np.int64)
        j = np.asarray(c["contact_j"].values, dtype=np.int64)
        point = np.asarray(c["contact_point"].values, dtype=float).reshape(-1, 3)
        fn = np.asarray(c["contact_force_normal"].values, dtype=float).reshape(-1, 3)
        ft = np.asarray(c["contact_force_tangential"].values, dtype=float).reshape(-1, 3)
        ov = np.asarray(c["contact_overlap"].values, dtype=float)
        sl = np.asarray(c["contact_sliding"].values).astype(np.uint8)
    else:
        i = j = np.zeros(0, np.int64)
        point = fn = ft = np.zeros((0, 3))
        ov = np.zeros(0)
        sl = np.zeros(0, np.uint8)
    wall = j >= npart
    m = i.size
    ends = np.empty((2 * m, 3))
    ends[0::2] = pos[i] if m else ends[0::2]
    ends[1::2] = np.where(wall[:, None], point, pos[np.where(wall, 0, j)]) if m else ends[1::2]
    pd = _PolyData(ends)
    pd.add_cells("Lines", np.arange(2 * m), np.full(m, 2, np.int64))
    cd = pd.cell_data
    cd["force_normal"], cd["force_tangential"] = fn, ft
    cd["force_normal_magnitude"] = np.linalg.norm(fn, axis=1)
    cd["force_tangential_magnitude"] = np.linalg.norm(ft, axis=1)
    cd["overlap"], cd["sliding"] = ov, sl
    cd["i"], cd["j"], cd["is_wall"] = i, j, wall.astype(np.uint8)
    if "contact_elastic_energy" in ds and m:
        cd["elastic_energy"] = np.asarray(frame_contacts(ds, k)["contact_elastic_energy"].values, dtype=float)
    return pd


def _walls(ds, k):
    nw = int(ds.sizes.get("wall", 0))
    centre = np.asarray(ds["frame_wall_position"].isel(frame=k).values, dtype=float).reshape(nw, 3)
    a1 = np.asarray(ds["wall_axis1"].values, dtype=float).reshape(nw, 3)
    a2 = np.asarray(ds["wall_axis2"].values, dtype=float).reshape(nw, 3)
    h = np.asarray(ds["wall_half_extents"].values, dtype=float).reshape(nw, 2)
    e1, e2 = a1 * h[:, :1], a2 * h[:, 1:]
    corners = np.stack([centre - e1 - e2, centre + e1 - e2, centre + e1 + e2, centre - e1 + e2], axis=1)
    pd = _PolyData(corners.reshape(-1, 3))
    pd.add_cells("Polys", np.arange(4 * nw), np.full(nw, 4, np.int64))
    pd.cell_data["wall"] = np.arange(nw, dtype=np.int64)
    pd.cell_data["normal"] = np.asarray(ds["wall_normal"].values, dtype=float).reshape(nw, 3)
    s = frame_sample(ds, k)
    for name, out in (("wall_velocity", "velocity"), ("wall_force", "force_on_wall"), ("wall_work", "work")):
        if name in ds:
            pd.cell_data[out] = np.asarray(ds[name].isel(time=s).values, dtype=float)
    return pd


def export_vtk(ds, outdir, *, frames=None, encoding="raw", prefix=""):
    """Write ParaView files for ``frames`` (default: all) of a dataset into ``outdir``.

    Returns a dict with the written paths: ``particles``, ``contacts``, ``walls`` (lists) and
    ``pvd`` (the run.pvd path). Each frame is read on its own, so a lazily opened file larger
    than memory exports frame by frame.
    """
    ds = open_dataset(ds, chunks="lazy") if isinstance(ds, (str, os.PathLike)) else open_dataset(ds)
    os.makedirs(outdir, exist_ok=True)
    nf = int(ds.sizes.get("frame", 0))
    if nf == 0:
        raise ValueError("the dataset has no frames to export")
    ks = list(range(nf)) if frames is None else [int(f) % nf for f in frames]
    ft = np.asarray(ds["frame_time"].values, dtype=float)
    written = {"particles": [], "contacts": [], "walls": []}
    entries = {key: [] for key in written}
    for k in ks:
        for part, (key, build) in enumerate((("particles", _particles), ("contacts", _contacts), ("walls", _walls))):
            fname = f"{prefix}{key}_{k:04d}.vtp"
            build(ds, k).write(os.path.join(outdir, fname), encoding=encoding)
            written[key].append(os.path.join(outdir, fname))
            entries[key].append((float(ft[k]), part, fname))
    for key, ent in entries.items():
        _write_pvd(os.path.join(outdir, f"{prefix}{key}.pvd"), [(t, 0, f) for t, _p, f in ent])
    allent = sorted(sum(entries.values(), []), key=lambda e: (e[0], e[1]))
    pvd = os.path.join(outdir, f"{prefix}run.pvd")
    _write_pvd(pvd, allent)
    written["pvd"] = pvd
    return written


def read_vtp(path):
    """Read a .vtp written by this module (raw appended or ascii) into a dict
    {section/name: array}; for tests and quick checks, not a general VTK reader."""
    import re

    with open(path, "rb") as fh:
        data = fh.read()
    marker = data.find(b'<AppendedData encoding="raw">')
    head = data[:marker].decode() if marker >= 0 else data.decode()
    blob_start = data.find(b"_", marker) + 1 if marker >= 0 else -1
    out = {}
    section = None
    dtypes = {v: k for k, v in _VTK_TYPE.items()}
    for m in re.finditer(r"<(PointData|CellData|Points|Verts|Lines|Polys)>|<DataArray ([^>]*?)(/>|>([^<]*)</DataArray>)", head):
        if m.group(1):
            section = m.group(1)
            continue
        attrs = dict(re.findall(r'(\w+)="([^"]*)"', m.group(2)))
        dt = dtypes[attrs["type"]].newbyteorder("<")
        nc = int(attrs.get("NumberOfComponents", 1))
        if attrs.get("format") == "ascii":
            txt = (m.group(4) or "").split()
            arr = np.array([float(x) for x in txt]).astype(dt)
        else:
            off = blob_start + int(attrs["offset"])
            nbytes = int(np.frombuffer(data[off:off + 8], dtype="<u8")[0])
            arr = np.frombuffer(data[off + 8:off + 8 + nbytes], dtype=dt)
        if nc > 1:
            arr = arr.reshape(-1, nc)
        out[f"{section}/{attrs.get('Name', '')}"] = arr
    piece = re.search(r"<Piece ([^>]*)>", head)
    out["piece"] = {k: int(v) for k, v in re.findall(r'(\w+)="(\d+)"', piece.group(1))}
    return out


if __name__ == "__main__":  # pragma: no cover - python -m postprocess.vtk RUN.nc OUTDIR
    print(export_vtk(sys.argv[1], sys.argv[2])["pvd"])
